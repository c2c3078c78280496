//! The networks of unigesture on burn 0.22 (Flex CPU backend; CUDA with the `cuda` feature):
//! the skeleton-aware retargeting network, tensor forward kinematics, and the speech-driven
//! diffusion denoiser with its schedule and samplers, the VQ-VAE of upper-body gesture units, the
//! reward transformer, the FGD feature autoencoder, and WavLM for speech features loaded from
//! published checkpoints; and the denoiser's CPU inference engine for sampling
//! ([`diffusion::DenoiserEngine`], on [`kernels`]).

pub mod checkpoint;
pub mod diffusion;
mod error;
pub mod fgd;
pub mod fk;
mod init;
pub mod kernels;
mod profile;
pub mod reference;
pub mod retarget;
pub mod reward;
pub mod vqvae;
pub mod wavlm;

pub use burn;
pub use error::ModelError;
pub use init::seeded;
pub use profile::RunProfile;

/// The device everything runs on: burn's Flex CPU backend, or CUDA device 0 with the `cuda`
/// feature when `UNIGESTURE_DEVICE=cuda` is set.
pub fn default_device() -> burn::tensor::Device {
    #[cfg(feature = "cuda")]
    if std::env::var("UNIGESTURE_DEVICE").is_ok_and(|v| v == "cuda") {
        return burn::tensor::Device::cuda(0);
    }
    burn::tensor::Device::flex()
}

/// A tensor's values as f32, row-major (what the inference engines copy weights from).
pub(crate) fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap_or_default()
}

/// Whether sampling runs on the CPU inference engine ([`diffusion::DenoiserEngine`]): yes on
/// the CPU device, unless `UNIGESTURE_ENGINE=burn` asks for burn's own forward pass.
pub fn engine_wanted() -> bool {
    #[cfg(feature = "cuda")]
    if std::env::var("UNIGESTURE_DEVICE").is_ok_and(|v| v == "cuda") {
        return false;
    }
    !std::env::var("UNIGESTURE_ENGINE").is_ok_and(|v| v.eq_ignore_ascii_case("burn"))
}
