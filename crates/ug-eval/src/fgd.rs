//! FGD features of motion (SPEC §9.3): a trained FGD network ([`ug_models::fgd::FgdNet`],
//! trained by `ug_train::fgd`) loaded from its run, reading windows of joint positions.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Device;
use ug_generate::run::{RunDir, RunError};
use ug_models::fgd::batch;
pub use ug_models::fgd::{FEATURES, FgdConfig, FgdNet, MIN_INPUT_STD, seeded_net, window_starts};

use crate::Positions;

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// A trained FGD network, ready to compute features.
pub struct FgdRun {
    /// Its configuration.
    pub config: FgdConfig,
    /// Its folder.
    pub path: PathBuf,
    /// Step of the loaded weights.
    pub step: usize,
    model: FgdNet,
    device: Device,
}

impl FgdRun {
    /// Loads the run made by `unigesture train fgd` (its exported weights or newest checkpoint).
    pub fn open(path: &Path) -> Result<FgdRun, RunError> {
        let run = RunDir::open_stage(path, "fgd", "an FGD network")?;
        let config: FgdConfig = run.read_toml("config.toml")?;
        config.validate().map_err(other)?;
        let device = ug_models::default_device();
        let (model, step) = ug_generate::weights::load_latest(seeded_net(&config, &device, 0), &run, "fgd.bpk")?;
        Ok(FgdRun { config, path: path.to_path_buf(), step, model, device })
    }

    /// A network with random weights (seeded), for benchmarks and tests.
    pub fn untrained(config: FgdConfig, seed: u64) -> FgdRun {
        let device = ug_models::default_device();
        let model = seeded_net(&config, &device, seed);
        FgdRun { config, path: PathBuf::new(), step: 0, model, device }
    }

    /// Checks that a sequence has this network's joints.
    pub fn check(&self, p: &Positions) -> Result<(), crate::EvalError> {
        if p.joints() != self.config.joints {
            return Err(crate::EvalError::Input(format!(
                "the FGD network {} was trained on {} joints ({}, layout {:?}), this motion has {}",
                self.path.display(),
                self.config.joints,
                if self.config.skeleton.is_empty() { "BVH folder" } else { &self.config.skeleton },
                self.config.layout,
                p.joints()
            )));
        }
        Ok(())
    }

    /// The 32-d features of a sequence's windows (stride `eval_stride`; none for a sequence no
    /// longer than the window, Q57). A sequence in the virtual-joint layout of `generate` (the
    /// network's joints plus `_virtual` ones) is read at the network's joints.
    pub fn features(&self, p: &Positions) -> Result<Vec<Vec<f64>>, crate::EvalError> {
        let names = &self.config.joint_names;
        let selected;
        // Only the virtual joints may be left out: another skeleton that shares joint names is
        // still another skeleton.
        let virtual_only = p.names.iter().all(|n| n.ends_with("_virtual") || names.contains(n));
        let p = if p.names != *names && !names.is_empty() && virtual_only && names.iter().all(|n| p.find(n).is_some()) {
            let joints: Vec<usize> = names.iter().filter_map(|n| p.find(n)).collect();
            selected = crate::load::select_joints(p, &joints);
            &selected
        } else {
            p
        };
        self.check(p)?;
        let c = &self.config;
        let w = 3 * p.joints();
        let windows: Vec<Vec<f32>> = window_starts(p.frames(), c.window, c.eval_stride)
            .into_iter()
            .map(|s| c.input(&p.data[s * w..(s + c.window) * w]))
            .collect();
        let mut out = Vec::with_capacity(windows.len());
        for chunk in (0..windows.len()).collect::<Vec<_>>().chunks(64) {
            let x = batch(&windows, chunk, c, &self.device);
            let f = self
                .model
                .encode(x)
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| crate::EvalError::Input(format!("{e:?}")))?;
            out.extend(f.chunks_exact(FEATURES).map(|r| r.iter().map(|&v| f64::from(v)).collect()));
        }
        Ok(out)
    }

    /// Parameters of the network.
    pub fn parameters(&self) -> usize {
        self.model.num_params()
    }
}
