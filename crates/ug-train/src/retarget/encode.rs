//! Encoding a whole corpus to primal latents for the next stages (SPEC §4.9).
//!
//! ```text
//! OUT/latents.json                  index: run, corpus, channel ranges, takes
//! OUT/<skeleton>__<take>.safetensors   `latent` (T/4 × L) and `aux` (T/4 × 27)
//! ```
//! Latents are kept unnormalised. `aux` holds the 27 foot-contact features at 7.5 fps (motion
//! frames 0, 4, 8, …; the velocities stay one-motion-frame differences).

use std::path::{Path, PathBuf};
use ug_generate::run::RunError;

use ug_data::Corpus;
use ug_data::corpus::tensors_to_bytes;
use ug_motion::fsutil::write_atomic;

use ug_generate::retarget::RetargetRun;

pub use ug_generate::latents::{LatentIndex, LatentTake};

/// Encodes every take of `corpus` whose skeleton the run knows into `out` (only the takes of
/// `skeletons` when that is not empty: latents for a single-skeleton diffusion model).
pub fn encode_corpus(
    run: &RetargetRun,
    run_path: &Path,
    corpus: &Corpus,
    out: &Path,
    skeletons: &[String],
    on_take: &(dyn Fn(&str) + Sync),
) -> Result<LatentIndex, RunError> {
    let only = skeletons
        .iter()
        .map(|s| {
            run.skeleton_index(s).ok_or_else(|| {
                RunError::Other(format!("the run has no skeleton '{s}' (it has {})", run.skeleton_names()))
            })
        })
        .collect::<Result<Vec<usize>, RunError>>()?;
    if corpus.index.unification != run.unification() {
        return Err(RunError::Other(format!(
            "{} expects motion brought to the rest pose by the {} unification, but {} was prepared with the {}: \
             prepare it again with --unification {}",
            run_path.display(),
            run.unification().name(),
            corpus.dir.display(),
            corpus.index.unification.name(),
            run.unification().name()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| RunError::Other(format!("{}: {e}", out.display())))?;
    let node = run.latent_channels() / 7;
    let mut takes = Vec::new();
    for t in &corpus.index.takes {
        let Some(k) = run.skeleton_index(&t.skeleton) else { continue };
        if !only.is_empty() && !only.contains(&k) {
            continue;
        }
        let data = corpus.load_take(t).map_err(|e| RunError::Other(e.to_string()))?;
        let c = data.channels;
        let frames = data.frames() / 4 * 4;
        let latent = run.encode(k, &data.motion[..frames * c]);
        let latent_frames = frames / 4;
        let aux: Vec<f32> =
            (0..latent_frames).flat_map(|i| data.contact[i * 4 * 27..i * 4 * 27 + 27].to_vec()).collect();
        let file = format!("{}__{}.safetensors", t.skeleton, t.name);
        let bytes = tensors_to_bytes(
            &[("latent", vec![latent_frames, run.latent_channels()], &latent), ("aux", vec![latent_frames, 27], &aux)],
            &t.name,
        )
        .map_err(RunError::Other)?;
        let path: PathBuf = out.join(&file);
        write_atomic(&path, |w| w.write_all(&bytes))
            .map_err(|e| RunError::Other(format!("{}: {e}", path.display())))?;
        takes.push(LatentTake {
            name: t.name.clone(),
            skeleton: t.skeleton.clone(),
            style: t.style,
            split: t.split,
            frames: latent_frames,
            file,
            shard: t.shard.clone(),
        });
        on_take(&t.name);
    }
    let index = LatentIndex {
        run: run_path.display().to_string(),
        step: run.step,
        corpus: corpus.dir.display().to_string(),
        channels: run.latent_channels(),
        fps: 7.5,
        lower: [0, 2 * node],
        upper: [2 * node, 6 * node],
        root: [6 * node, 7 * node],
        takes,
    };
    let json = serde_json::to_string_pretty(&index).map_err(|e| RunError::Other(e.to_string()))?;
    let path = out.join("latents.json");
    write_atomic(&path, |w| w.write_all(json.as_bytes()))
        .map_err(|e| RunError::Other(format!("{}: {e}", path.display())))?;
    Ok(index)
}
