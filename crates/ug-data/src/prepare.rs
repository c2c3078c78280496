//! `prepare`: folders of BVH + WAV from several skeleton standards → one corpus.
//!
//! Per take (a BVH and a WAV with the same file stem): apply the profile (joint subset, rest-pose
//! unification), resample to 30 fps, truncate motion and audio to a common length of whole
//! latent frames (4 motion frames), then compute the per-edge representation, the foot-contact
//! features, the 16 kHz audio and its FBANK96 features. Shards are named by the SHA-256 of their
//! inputs, so a re-run only computes takes whose files or profile changed, and writes the same
//! bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use sha2::{Digest, Sha256};
use ug_audio::{Fbank96, decode_wav, to_16k};
use ug_motion::bvh::parse_bvh;
use ug_motion::fsutil::write_atomic;
use ug_motion::ops::{CONTACT_FEATURES, Unification, apply_profile, contact_features, resample, unify_with};
use ug_motion::{Motion, Profile, ReadOptions};

use crate::corpus::{
    CorpusIndex, FORMAT_VERSION, FeatureInfo, INDEX_FILE, SkeletonEntry, SkippedEntry, TakeEntry, tensors_from_bytes,
    tensors_to_bytes,
};
use crate::representation::{channels, edge_frames};
use crate::split::assign_splits;
use crate::stats::Moments;
use crate::styles::Style;

/// Bumped whenever preparation changes what it writes, so old shards are recomputed.
const PREPARE_VERSION: &str = "unigesture-prepare-1";
/// Motion frames per latent frame.
const LATENT: usize = 4;

/// What to do with takes whose style label is not one of the seven.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnknownStyle {
    /// Leave them out (the paper's protocol).
    Skip,
    /// Keep them as Neutral (the reference implementation's behaviour).
    Neutral,
}

/// Settings of [`prepare`].
#[derive(Clone, Debug)]
pub struct PrepareOptions {
    /// (profile, folder) pairs; a folder is searched recursively.
    pub sources: Vec<(Profile, PathBuf)>,
    /// The corpus folder to write.
    pub out: PathBuf,
    /// Handling of unknown style labels.
    pub unknown_style: UnknownStyle,
    /// The rest-pose unification: the paper's (default) or the reference's, for the networks of
    /// an imported compat run (SPEC §2.4).
    pub unification: Unification,
}

/// Progress callbacks (a progress bar in the binary).
pub trait Progress: Sync {
    /// The number of takes found.
    fn start(&self, takes: usize);
    /// One take finished.
    fn done(&self, name: &str);
}

/// No progress output.
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: usize) {}
    fn done(&self, _: &str) {}
}

/// What [`prepare`] did.
#[derive(Clone, Debug)]
pub struct PrepareReport {
    /// The index written.
    pub index: CorpusIndex,
    /// Takes computed in this run.
    pub computed: usize,
    /// Takes reused from their cached shards.
    pub cached: usize,
    /// Wall time.
    pub seconds: f64,
}

/// Why preparation as a whole failed (single takes that fail are skipped instead).
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// A file could not be written or a folder read.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Nothing could be prepared.
    #[error("no take could be prepared ({0} files skipped; see the list above)")]
    Empty(usize),
    /// A shard could not be written.
    #[error("{0}")]
    Shard(String),
}

/// A BVH/WAV pair to prepare.
struct Job {
    skeleton: usize,
    stem: String,
    bvh: PathBuf,
    wav: PathBuf,
}

/// The result of one take.
struct Done {
    entry: TakeEntry,
    offsets: Vec<[f64; 3]>,
    parents: Vec<i64>,
    height: f64,
    moments: Moments,
    cached: bool,
}

/// One take prepared in memory.
#[derive(Clone, Debug)]
pub struct PreparedTake {
    /// The processed motion (profile joints, unified, 30 fps, truncated to whole latent frames).
    pub motion: Motion,
    /// Its per-edge representation, `frames × channels`.
    pub edges: Vec<f32>,
    /// Foot-contact features, `frames × 27`.
    pub contact: Vec<f32>,
    /// 16 kHz audio cropped to the motion.
    pub audio: Vec<f32>,
    /// FBANK96 of `audio`, `frames × 96`.
    pub fbank96: ug_audio::Features,
    /// Seconds by which the longer of motion and audio exceeded the shorter.
    pub trimmed_s: f64,
    /// Skeleton height h (cm).
    pub height: f64,
}

/// Prepares one take from its file contents.
pub fn prepare_take(
    bvh_text: &str,
    bvh_path: &Path,
    wav: Vec<u8>,
    wav_path: &Path,
    profile: &Profile,
    unification: Unification,
) -> Result<PreparedTake, String> {
    let file = parse_bvh(bvh_text, bvh_path, &ReadOptions::default()).map_err(|e| e.to_string())?;
    let kept = apply_profile(&file.motion, profile).map_err(|e| format!("{}: {e}", bvh_path.display()))?;
    let (unified, _) = unify_with(&kept, profile, unification).map_err(|e| format!("{}: {e}", bvh_path.display()))?;
    let mut motion = resample(&unified, 30.0).map_err(|e| e.to_string())?;
    let audio = decode_wav(wav, wav_path).map_err(|e| e.to_string())?;
    let mut samples = to_16k(&audio).map_err(|e| format!("{}: {e}", wav_path.display()))?;
    let latent = (motion.frames() / LATENT).min((samples.len() as f64 * 7.5 / 16_000.0).floor() as usize);
    if latent == 0 {
        return Err(format!(
            "too short: {} motion frames and {:.3} s of audio, less than one latent frame (4 frames, 0.133 s)",
            motion.frames(),
            samples.len() as f64 / 16_000.0
        ));
    }
    let trimmed_s = (motion.duration() - samples.len() as f64 / 16_000.0).abs();
    let frames = latent * LATENT;
    motion.truncate(frames);
    samples.truncate(frames * 16_000 / 30);
    let height = profile.height(motion.skeleton()).map_err(|e| e.to_string())?;
    let contact: Vec<f32> = contact_features(&motion, profile)
        .map_err(|e| e.to_string())?
        .iter()
        .flat_map(|row| row.iter().map(|&x| x as f32))
        .collect();
    let fbank96 = Fbank96::new().compute(&samples);
    Ok(PreparedTake { edges: edge_frames(&motion), motion, contact, audio: samples, fbank96, trimmed_s, height })
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> PrepareError + '_ {
    move |source| PrepareError::Io { path: path.to_path_buf(), source }
}

/// Finds BVH/WAV pairs by file stem below `dir`.
fn discover(skeleton: usize, dir: &Path, skipped: &mut Vec<SkippedEntry>) -> Result<Vec<Job>, PrepareError> {
    if !dir.is_dir() {
        return Err(PrepareError::Io { path: dir.into(), source: std::io::Error::other("not a folder") });
    }
    let mut by_stem: BTreeMap<String, (Vec<PathBuf>, Vec<PathBuf>)> = BTreeMap::new();
    for entry in walkdir::WalkDir::new(dir).follow_links(true).into_iter().filter_map(Result::ok) {
        let path = entry.path();
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else { continue };
        let slot = by_stem.entry(stem.to_string()).or_default();
        match ext.as_deref() {
            Some("bvh") => slot.0.push(path.to_path_buf()),
            Some("wav") => slot.1.push(path.to_path_buf()),
            _ => {}
        }
    }
    let mut jobs = Vec::new();
    for (stem, (bvhs, wavs)) in by_stem {
        let skip = |path: &PathBuf, reason: String| SkippedEntry { path: path.display().to_string(), reason };
        match (bvhs.as_slice(), wavs.as_slice()) {
            ([], []) => {}
            ([bvh], [wav]) => jobs.push(Job { skeleton, stem, bvh: bvh.clone(), wav: wav.clone() }),
            ([bvh], []) => skipped.push(skip(bvh, format!("no WAV named '{stem}.wav' beside it"))),
            ([], [wav]) => skipped.push(skip(wav, format!("no BVH named '{stem}.bvh' beside it"))),
            (b, w) => {
                for p in b.iter().chain(w) {
                    skipped.push(skip(p, format!("the stem '{stem}' names {} BVH and {} WAV files", b.len(), w.len())));
                }
            }
        }
    }
    Ok(jobs)
}

fn input_hash(profile_toml: &str, stem: &str, bvh: &[u8], wav: &[u8], unification: Unification) -> String {
    let mut h = Sha256::new();
    // The paper's unification keeps the hashes of corpora made before the choice existed.
    let how = if unification == Unification::Paper { "" } else { unification.name() };
    for part in [PREPARE_VERSION.as_bytes(), profile_toml.as_bytes(), stem.as_bytes(), bvh, wav, how.as_bytes()] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[derive(serde::Serialize, serde::Deserialize)]
struct ShardMeta {
    name: String,
    skeleton: String,
    trimmed_s: f64,
    height_cm: f64,
    parents: Vec<i64>,
}

/// Prepares one job: from its cached shard when the inputs are unchanged, else from scratch.
fn run_job(
    job: &Job,
    profile: &Profile,
    profile_toml: &str,
    out: &Path,
    unification: Unification,
) -> Result<Done, String> {
    let bvh = std::fs::read(&job.bvh).map_err(|e| format!("{}: {e}", job.bvh.display()))?;
    let wav = std::fs::read(&job.wav).map_err(|e| format!("{}: {e}", job.wav.display()))?;
    let hash = input_hash(profile_toml, &job.stem, &bvh, &wav, unification);
    let shard = format!("shards/{}.safetensors", &hash[..32]);
    let path = out.join(&shard);
    let entry = |frames: usize, audio: usize, features: usize, trimmed_s: f64| TakeEntry {
        name: job.stem.clone(),
        skeleton: profile.name.clone(),
        style_label: String::new(),
        style: 0,
        split: crate::split::Split::Train,
        frames,
        duration_s: frames as f64 / 30.0,
        audio_samples: audio,
        feature_frames: features,
        trimmed_s,
        shard: shard.clone(),
        hash: hash.clone(),
        bvh: job.bvh.display().to_string(),
        wav: job.wav.display().to_string(),
    };
    if let Some(done) = from_cache(&path, profile, &entry) {
        return Ok(done);
    }
    let take = prepare_take(&String::from_utf8_lossy(&bvh), &job.bvh, wav, &job.wav, profile, unification)?;
    let s = take.motion.skeleton();
    let (frames, c) = (take.motion.frames(), channels(s.len()));
    let flat_offsets: Vec<f32> =
        s.joints().iter().flat_map(|j| j.offset.iter().map(|&x| x as f32).collect::<Vec<_>>()).collect();
    // The index lists the offsets as stored (f32), so cached and fresh runs write the same index.
    let offsets: Vec<[f64; 3]> = flat_offsets.chunks_exact(3).map(|o| [o[0], o[1], o[2]].map(f64::from)).collect();
    let meta = ShardMeta {
        name: job.stem.clone(),
        skeleton: profile.name.clone(),
        trimmed_s: take.trimmed_s,
        height_cm: take.height,
        parents: s.parent_array(),
    };
    let meta_json = serde_json::to_string(&meta).map_err(|e| e.to_string())?;
    let bytes = tensors_to_bytes(
        &[
            ("motion", vec![frames, c], &take.edges),
            ("contact", vec![frames, CONTACT_FEATURES], &take.contact),
            ("audio", vec![take.audio.len()], &take.audio),
            ("fbank96", vec![take.fbank96.frames, ug_audio::fbank::DIMS], &take.fbank96.data),
            ("offsets", vec![s.len(), 3], &flat_offsets),
        ],
        &meta_json,
    )?;
    write_atomic(&path, |w| w.write_all(&bytes)).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Done {
        entry: entry(frames, take.audio.len(), take.fbank96.frames, take.trimmed_s),
        offsets,
        parents: meta.parents,
        height: take.height,
        moments: Moments::of_take(&take.edges, c),
        cached: false,
    })
}

fn from_cache(path: &Path, profile: &Profile, entry: &dyn Fn(usize, usize, usize, f64) -> TakeEntry) -> Option<Done> {
    let bytes = std::fs::read(path).ok()?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).ok()?;
    let meta: ShardMeta = serde_json::from_str(header.metadata().as_ref()?.get("unigesture")?).ok()?;
    let mut t = tensors_from_bytes(&bytes).ok()?;
    let (shape, motion) = t.remove("motion")?;
    let (&frames, &c) = (shape.first()?, shape.get(1)?);
    let audio = t.remove("audio")?.0.first().copied()?;
    let features = t.remove("fbank96")?.0.first().copied()?;
    let offsets = t.remove("offsets")?.1.chunks_exact(3).map(|o| [o[0], o[1], o[2]].map(f64::from)).collect();
    (meta.skeleton == profile.name).then(|| Done {
        entry: entry(frames, audio, features, meta.trimmed_s),
        offsets,
        parents: meta.parents,
        height: meta.height_cm,
        moments: Moments::of_take(&motion, c),
        cached: true,
    })
}

/// Prepares a corpus. Takes that fail are skipped and listed in the index with their reason.
pub fn prepare(options: &PrepareOptions, progress: &dyn Progress) -> Result<PrepareReport, PrepareError> {
    let start = Instant::now();
    let out = &options.out;
    let shards = out.join("shards");
    let stats_dir = out.join("stats");
    for dir in [&shards, &stats_dir] {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let mut skipped = Vec::new();
    let mut jobs = Vec::new();
    for (i, (_, dir)) in options.sources.iter().enumerate() {
        jobs.extend(discover(i, dir, &mut skipped)?);
    }
    // Styles decide which takes are used at all.
    let mut styled = Vec::new();
    for job in jobs {
        let profile = &options.sources[job.skeleton].0;
        let label = profile.style.label(&job.stem).unwrap_or_default();
        match (Style::from_label(&label), options.unknown_style) {
            (Some(style), _) => styled.push((job, label, style)),
            (None, UnknownStyle::Neutral) => styled.push((job, label, Style::Neutral)),
            (None, UnknownStyle::Skip) => skipped.push(SkippedEntry {
                path: job.bvh.display().to_string(),
                reason: format!(
                    "style '{label}' is not one of the seven ({}); --unknown-style neutral keeps it as Neutral",
                    Style::ALL.map(|s| s.name()).join(", ")
                ),
            }),
        }
    }
    progress.start(styled.len());
    let toml_of: Vec<String> = options.sources.iter().map(|(p, _)| toml::to_string(p).unwrap_or_default()).collect();
    let results: Vec<(usize, Result<Done, String>)> = styled
        .par_iter()
        .enumerate()
        .map(|(i, (job, _, _))| {
            let r = run_job(job, &options.sources[job.skeleton].0, &toml_of[job.skeleton], out, options.unification);
            progress.done(&job.stem);
            (i, r)
        })
        .collect();
    let mut done: Vec<(Done, String, Style)> = Vec::new();
    for (i, r) in results {
        let (job, label, style) = &styled[i];
        match r {
            Ok(d) => done.push((d, label.clone(), *style)),
            Err(reason) => skipped.push(SkippedEntry { path: job.bvh.display().to_string(), reason }),
        }
    }
    if done.is_empty() {
        return Err(PrepareError::Empty(skipped.len()));
    }
    let cached = done.iter().filter(|(d, _, _)| d.cached).count();
    let index = assemble(options, done, skipped, out)?;
    Ok(PrepareReport { computed: index.takes.len() - cached, cached, seconds: start.elapsed().as_secs_f64(), index })
}

/// Splits, statistics and the index; removes shards no take refers to any more.
fn assemble(
    options: &PrepareOptions,
    mut done: Vec<(Done, String, Style)>,
    mut skipped: Vec<SkippedEntry>,
    out: &Path,
) -> Result<CorpusIndex, PrepareError> {
    done.sort_by(|a, b| (&a.0.entry.skeleton, &a.0.entry.name).cmp(&(&b.0.entry.skeleton, &b.0.entry.name)));
    let mut skeletons = Vec::new();
    let mut takes = Vec::new();
    let mut names: Vec<&str> = done.iter().map(|(d, _, _)| d.entry.skeleton.as_str()).collect();
    names.dedup();
    let names: Vec<String> = names.into_iter().map(str::to_string).collect();
    for name in &names {
        let group: Vec<&(Done, String, Style)> = done.iter().filter(|(d, _, _)| &d.entry.skeleton == name).collect();
        let splits = assign_splits(&group.iter().map(|(d, _, _)| d.entry.name.clone()).collect::<Vec<_>>());
        let profile = options
            .sources
            .iter()
            .map(|(p, _)| p)
            .find(|p| &p.name == name)
            .cloned()
            .ok_or_else(|| PrepareError::Shard(format!("internal: no profile named '{name}'")))?;
        let first = &group[0].0;
        let c = channels(first.offsets.len());
        let mut moments = Moments::new(c);
        let mut all = Moments::new(c);
        for ((d, _, _), split) in group.iter().zip(&splits) {
            if *split == crate::split::Split::Train {
                moments.merge(&d.moments);
            }
            all.merge(&d.moments);
        }
        let stats = if moments == Moments::new(c) { all.finish() } else { moments.finish() };
        let stats_rel = format!("stats/{name}.safetensors");
        let bytes = tensors_to_bytes(&[("mean", vec![c], &stats.mean), ("std", vec![c], &stats.std)], name)
            .map_err(PrepareError::Shard)?;
        let stats_path = out.join(&stats_rel);
        write_atomic(&stats_path, |w| w.write_all(&bytes)).map_err(io(&stats_path))?;
        let minutes = group.iter().map(|(d, _, _)| d.entry.duration_s).sum::<f64>() / 60.0;
        skeletons.push(SkeletonEntry {
            name: name.clone(),
            profile,
            parents: first.parents.clone(),
            offsets: first.offsets.clone(),
            edges: first.offsets.len().saturating_sub(1),
            channels: c,
            height_cm: first.height,
            takes: group.len(),
            minutes,
            stats: stats_rel,
        });
        for ((d, label, style), split) in group.into_iter().zip(splits) {
            takes.push(TakeEntry { style_label: label.clone(), style: style.index(), split, ..d.entry.clone() });
        }
    }
    skipped.sort_by(|a, b| a.path.cmp(&b.path));
    let index = CorpusIndex {
        format: FORMAT_VERSION,
        motion_fps: 30.0,
        sample_rate: 16_000,
        audio_features: FeatureInfo {
            name: "fbank96".into(),
            dims: ug_audio::fbank::DIMS,
            rate_hz: 50.0,
            frame: ug_audio::fbank::FRAME,
            hop: ug_audio::fbank::HOP,
        },
        skeletons,
        takes,
        skipped,
        unification: options.unification,
    };
    let json = serde_json::to_string_pretty(&index).map_err(|e| PrepareError::Shard(e.to_string()))?;
    let index_path = out.join(INDEX_FILE);
    write_atomic(&index_path, |w| w.write_all(json.as_bytes())).map_err(io(&index_path))?;
    remove_unreferenced(out, &index)?;
    Ok(index)
}

/// Deletes shards and statistics files the index does not mention (left by earlier runs).
fn remove_unreferenced(out: &Path, index: &CorpusIndex) -> Result<(), PrepareError> {
    let keep: std::collections::HashSet<PathBuf> = index
        .takes
        .iter()
        .map(|t| out.join(&t.shard))
        .chain(index.skeletons.iter().map(|s| out.join(&s.stats)))
        .collect();
    for dir in [out.join("shards"), out.join("stats")] {
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))?.filter_map(Result::ok) {
            let p = entry.path();
            if p.extension().is_some_and(|e| e == "safetensors") && !keep.contains(&p) {
                std::fs::remove_file(&p).map_err(io(&p))?;
            }
        }
    }
    Ok(())
}
