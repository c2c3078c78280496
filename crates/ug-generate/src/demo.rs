//! The embedded demo model (retargeting + diffusion for the zeggs and trinity skeletons, trained
//! on a synthetic corpus by `scripts/train_demo.sh`): [`crate::Generator::demo`], and
//! `unigesture generate` without `--run`. The files of `models/demo/` are compiled into the
//! library, so a fresh clone generates without any download.

use std::path::PathBuf;

use crate::GenerateError;

macro_rules! embed {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_bytes!(concat!("../../../models/demo/", $path)) as &[u8])),*]
    };
}

/// Every file of the demo runs, by path under `models/demo/`.
const FILES: &[(&str, &[u8])] = embed!(
    "retarget/config.toml",
    "retarget/meta.json",
    "retarget/skeletons.json",
    "retarget/stats/trinity.safetensors",
    "retarget/stats/zeggs.safetensors",
    "retarget/weights.safetensors",
    "retarget/weights.toml",
    "diffusion/config.toml",
    "diffusion/meta.json",
    "diffusion/audio_stats.safetensors",
    "diffusion/x0_mean.safetensors",
    "diffusion/weights.safetensors",
    "diffusion/weights.toml",
    "diffusion/distilled/config.toml",
    "diffusion/distilled/meta.json",
    "diffusion/distilled/weights.safetensors",
    "diffusion/distilled/weights.toml",
);

/// Unpacks the demo model into a temporary folder; returns it (the folder is removed when it is
/// dropped) and the diffusion run's path.
pub fn unpack() -> Result<(tempfile::TempDir, PathBuf), GenerateError> {
    let io = |path: &std::path::Path| {
        let path = path.to_path_buf();
        move |source| GenerateError::Io { path, source }
    };
    let tmp = std::env::temp_dir();
    let dir = tempfile::Builder::new().prefix("unigesture-demo-").tempdir().map_err(io(&tmp))?;
    for (path, bytes) in FILES {
        let out = dir.path().join(path);
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        std::fs::write(&out, bytes).map_err(io(&out))?;
    }
    let run = dir.path().join("diffusion");
    Ok((dir, run))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_of_the_demo_folder_is_embedded() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo");
        let on_disk: Vec<String> = walkdir::WalkDir::new(&root)
            .into_iter()
            .flatten()
            .filter(|e| e.file_type().is_file())
            .map(|e| e.path().strip_prefix(&root).unwrap_or(e.path()).to_string_lossy().replace('\\', "/"))
            .filter(|p| !p.ends_with("losses.csv"))
            .collect();
        for p in &on_disk {
            assert!(FILES.iter().any(|(f, _)| f == p), "models/demo/{p} is not embedded");
        }
    }
}
