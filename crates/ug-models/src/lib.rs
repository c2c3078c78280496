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

/// The largest any one size of a network's configuration may be: a configuration over it is
/// damaged or not this program's, and is refused before anything is allocated.
pub const MAX_DIMENSION: usize = 1 << 16;

/// Refuses a configuration one of whose `sizes` (name, value) exceeds [`MAX_DIMENSION`].
pub fn check_sizes(what: &str, sizes: &[(&str, usize)]) -> Result<(), ModelError> {
    match sizes.iter().find(|(_, v)| *v > MAX_DIMENSION) {
        Some((name, v)) => Err(ModelError::Config(format!(
            "{what}: {name} = {v} is over {MAX_DIMENSION}; the configuration is damaged or not this program's"
        ))),
        None => Ok(()),
    }
}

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
