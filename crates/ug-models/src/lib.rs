//! The networks of unigesture on burn 0.22 (Flex CPU backend; GPUs through wgpu with the `gpu`
//! feature, see [`device`]):
//! the skeleton-aware retargeting network, tensor forward kinematics, and the speech-driven
//! diffusion denoiser with its schedule and samplers, the VQ-VAE of upper-body gesture units, the
//! reward transformer, the FGD feature autoencoder, and WavLM for speech features loaded from
//! published checkpoints; and the denoiser's CPU inference engine for sampling
//! ([`diffusion::DenoiserEngine`], on [`kernels`]).

pub mod checkpoint;
pub mod device;
pub mod diffusion;
pub mod dropout;
pub mod fgd;
pub mod fk;
pub mod gelu;
mod init;
pub mod kernels;
pub mod reference;
pub mod retarget;
pub mod reward;
pub mod vqvae;
pub mod wavlm;

pub use burn;
pub use init::seeded;
pub use ug_config::{MAX_DIMENSION, ModelError, RunProfile, check_sizes};

/// The device everything runs on: the one [`device::choose`]n (`--device`), else
/// `UNIGESTURE_DEVICE`, else burn's Flex CPU backend.
pub fn default_device() -> burn::tensor::Device {
    device::chosen().device().unwrap_or_else(|_| burn::tensor::Device::flex())
}

/// A tensor's values as f32, row-major (what the inference engines copy weights from).
pub(crate) fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap_or_default()
}

/// Whether sampling runs on the CPU inference engine ([`diffusion::DenoiserEngine`]): yes on
/// the CPU device, unless `UNIGESTURE_ENGINE=burn` asks for burn's own forward pass.
pub fn engine_wanted() -> bool {
    device::chosen().is_cpu() && !std::env::var("UNIGESTURE_ENGINE").is_ok_and(|v| v.eq_ignore_ascii_case("burn"))
}
