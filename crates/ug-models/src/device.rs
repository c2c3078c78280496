//! Which device the networks run on, chosen at run time.
//!
//! A device is named by a short string (`--device`, or `UNIGESTURE_DEVICE` in the environment):
//!
//! | name | device |
//! |---|---|
//! | `cpu` | burn's Flex CPU backend (the default), with the CPU inference engines for sampling |
//! | `gpu` | the GPU wgpu picks (a high-power adapter first; Vulkan, Metal or DX12) |
//! | `gpu:N` | the N-th discrete GPU |
//! | `gpu:integrated` / `gpu:integrated:N` | the (N-th) integrated GPU |
//! | `gpu:software` | the software adapter (SwiftShader, llvmpipe, WARP) |
//!
//! The GPU names need a build with the `gpu` feature (burn's wgpu backend); without it they are
//! refused with a line that says so. `gpu` and `gpu:software` are different devices to burn
//! even where they reach the same adapter: two logical devices of one machine.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use burn::tensor::Device;

/// A device by name: see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceName {
    /// burn's Flex CPU backend.
    Cpu,
    /// wgpu's own choice of adapter.
    Gpu,
    /// The N-th discrete GPU.
    Discrete(usize),
    /// The N-th integrated GPU.
    Integrated(usize),
    /// The software adapter.
    Software,
}

/// A device name that cannot be used.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DeviceError {
    /// Not a device name.
    #[error("unknown device '{0}': use cpu, gpu, gpu:N, gpu:integrated[:N] or gpu:software")]
    Unknown(String),
    /// A GPU name in a build without the `gpu` feature.
    #[error(
        "device '{0}' needs a GPU build: this unigesture was built without the `gpu` feature (cargo build --release --features gpu)"
    )]
    NoGpuBuild(String),
    /// An empty list of devices.
    #[error("no device given")]
    Empty,
    /// A device listed twice.
    #[error("device '{0}' is listed twice")]
    Repeated(String),
    /// A second, different choice of the process's device.
    #[error(
        "device '{0}' asked for, but this process already runs on '{1}' (--device and the first of --devices must agree)"
    )]
    Conflict(String, String),
}

impl FromStr for DeviceName {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<DeviceName, DeviceError> {
        let unknown = || DeviceError::Unknown(s.to_string());
        let index = |n: &str| n.parse::<usize>().map_err(|_| unknown());
        let lower = s.trim().to_ascii_lowercase();
        let parts: Vec<&str> = lower.split(':').collect();
        match parts.as_slice() {
            ["cpu"] => Ok(DeviceName::Cpu),
            ["gpu"] => Ok(DeviceName::Gpu),
            ["gpu", "software"] => Ok(DeviceName::Software),
            ["gpu", "integrated"] => Ok(DeviceName::Integrated(0)),
            ["gpu", "integrated", n] => Ok(DeviceName::Integrated(index(n)?)),
            ["gpu", n] => Ok(DeviceName::Discrete(index(n)?)),
            _ => Err(unknown()),
        }
    }
}

impl fmt::Display for DeviceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceName::Cpu => write!(f, "cpu"),
            DeviceName::Gpu => write!(f, "gpu"),
            DeviceName::Discrete(n) => write!(f, "gpu:{n}"),
            DeviceName::Integrated(n) => write!(f, "gpu:integrated:{n}"),
            DeviceName::Software => write!(f, "gpu:software"),
        }
    }
}

impl DeviceName {
    /// Whether this is burn's CPU backend.
    pub fn is_cpu(self) -> bool {
        self == DeviceName::Cpu
    }

    /// The burn device; a GPU name fails in a build without the `gpu` feature.
    pub fn device(self) -> Result<Device, DeviceError> {
        #[cfg(feature = "gpu")]
        {
            use burn::tensor::DeviceKind;
            let kind = match self {
                DeviceName::Cpu => return Ok(Device::flex()),
                DeviceName::Gpu => DeviceKind::DefaultDevice,
                DeviceName::Discrete(n) => DeviceKind::DiscreteGpu(n),
                DeviceName::Integrated(n) => DeviceKind::IntegratedGpu(n),
                DeviceName::Software => DeviceKind::Cpu,
            };
            Ok(Device::wgpu(kind))
        }
        #[cfg(not(feature = "gpu"))]
        match self {
            DeviceName::Cpu => Ok(Device::flex()),
            gpu => Err(DeviceError::NoGpuBuild(gpu.to_string())),
        }
    }
}

/// Parses a comma-separated list of devices (`gpu:0,gpu:1`), each usable in this build and none
/// twice.
pub fn parse_devices(list: &str) -> Result<Vec<DeviceName>, DeviceError> {
    let mut names = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let name: DeviceName = part.parse()?;
        name.device()?;
        if names.contains(&name) {
            return Err(DeviceError::Repeated(name.to_string()));
        }
        names.push(name);
    }
    if names.is_empty() {
        return Err(DeviceError::Empty);
    }
    Ok(names)
}

static CHOSEN: OnceLock<DeviceName> = OnceLock::new();

/// Chooses the process's device (the command line's `--device`), once, before any network is
/// built; checks that this build can use it. A second call with another name is refused.
pub fn choose(name: DeviceName) -> Result<(), DeviceError> {
    name.device()?;
    let set = *CHOSEN.get_or_init(|| name);
    if set != name {
        return Err(DeviceError::Conflict(name.to_string(), set.to_string()));
    }
    Ok(())
}

/// The process's device name: the one [`choose`]n, else `UNIGESTURE_DEVICE`, else `cpu`. An
/// unusable `UNIGESTURE_DEVICE` falls back to the CPU with a warning (the command line checks
/// it first and refuses it).
pub fn chosen() -> DeviceName {
    *CHOSEN.get_or_init(|| match environment() {
        Ok(name) => name,
        Err(e) => {
            tracing::warn!("UNIGESTURE_DEVICE: {e}; using the CPU");
            DeviceName::Cpu
        }
    })
}

/// `UNIGESTURE_DEVICE`, parsed and checked (`cpu` when unset).
pub fn environment() -> Result<DeviceName, DeviceError> {
    match std::env::var("UNIGESTURE_DEVICE") {
        Ok(v) if !v.trim().is_empty() => {
            let name: DeviceName = v.parse()?;
            name.device()?;
            Ok(name)
        }
        _ => Ok(DeviceName::Cpu),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for (text, name) in [
            ("cpu", DeviceName::Cpu),
            ("GPU", DeviceName::Gpu),
            ("gpu:1", DeviceName::Discrete(1)),
            ("gpu:integrated", DeviceName::Integrated(0)),
            ("gpu:integrated:2", DeviceName::Integrated(2)),
            ("gpu:software", DeviceName::Software),
        ] {
            let parsed: DeviceName = text.parse().unwrap();
            assert_eq!(parsed, name);
            assert_eq!(parsed.to_string().parse::<DeviceName>().unwrap(), name);
        }
        for bad in ["", "tpu", "gpu:", "gpu:x", "gpu:-1", "cpu:0", "gpu:integrated:a"] {
            assert!(matches!(bad.parse::<DeviceName>(), Err(DeviceError::Unknown(_))), "{bad}");
        }
    }

    #[test]
    fn device_lists_refuse_repeats_and_empty_lists() {
        assert_eq!(parse_devices("cpu").unwrap(), vec![DeviceName::Cpu]);
        assert_eq!(parse_devices("cpu,cpu"), Err(DeviceError::Repeated("cpu".into())));
        assert_eq!(parse_devices(" , "), Err(DeviceError::Empty));
    }

    #[cfg(not(feature = "gpu"))]
    #[test]
    fn gpu_names_need_the_gpu_build() {
        let e = DeviceName::Gpu.device().unwrap_err();
        assert!(e.to_string().contains("--features gpu"), "{e}");
        assert!(parse_devices("gpu:0,gpu:1").is_err());
    }
}
