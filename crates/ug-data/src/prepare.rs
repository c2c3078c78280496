//! `prepare`: folders of BVH + WAV from several skeleton standards → one corpus.
//!
//! Per take (a BVH and a WAV with the same file stem): apply the profile (joint subset, rest-pose
//! unification), resample to 30 fps, truncate motion and audio to a common length of whole
//! latent frames (4 motion frames), then compute the per-edge representation, the foot-contact
//! features, the 16 kHz audio and its FBANK96 features. Shards are named by the SHA-256 of their
//! inputs, so a re-run only computes takes whose files or profile changed, and writes the same
//! bytes.
//!
//! A take longer than [`PrepareOptions::part_seconds`] (motion or speech) is read block by block
//! and prepared as consecutive parts of that length, each a take of the corpus ([`Part`]) in the
//! split of the whole file: preparation then holds one part at a time, whatever the length of
//! the recording, and no shard is larger than a part's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use sha2::{Digest, Sha256};
use ug_audio::{Fbank96, SpeechReader, decode_wav, to_16k};
use ug_motion::bvh::{BvhReader, parse_bvh};
use ug_motion::fsutil::write_atomic;
use ug_motion::ops::{CONTACT_FEATURES, Unification, apply_profile, contact_features, resample, unify_with};
use ug_motion::{Motion, Profile, ReadOptions};

use crate::corpus::{
    CorpusIndex, FORMAT_VERSION, FeatureInfo, INDEX_FILE, Part, SkeletonEntry, SkippedEntry, TakeEntry,
    tensors_from_bytes, tensors_to_bytes,
};
use crate::representation::{channels, edge_frames};
use crate::split::assign_splits;
use crate::stats::Moments;
use crate::styles::Style;

/// Bumped whenever preparation changes what it writes, so old shards are recomputed.
const PREPARE_VERSION: &str = "unigesture-prepare-1";
/// Motion frames per latent frame.
const LATENT: usize = 4;
/// The default [`PrepareOptions::part_seconds`]: five minutes.
pub const PART_SECONDS: f64 = 300.0;
/// Frames of a long take read at a time (each block is cut to the profile's joints at once).
const BLOCK_FRAMES: usize = 1024;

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
    /// Takes longer than this (motion or speech, in seconds) are prepared as consecutive parts of
    /// this length ([`PART_SECONDS`] by default; infinite or 0: never cut).
    pub part_seconds: f64,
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
    let motion = conform(&kept, bvh_path, profile, unification)?;
    let audio = decode_wav(wav, wav_path).map_err(|e| e.to_string())?;
    let samples = to_16k(&audio).map_err(|e| format!("{}: {e}", wav_path.display()))?;
    take_of(motion, samples, profile)
}

/// The profile's joints of a motion brought to the common rest pose at 30 fps.
fn conform(kept: &Motion, bvh_path: &Path, profile: &Profile, unification: Unification) -> Result<Motion, String> {
    let (unified, _) = unify_with(kept, profile, unification).map_err(|e| format!("{}: {e}", bvh_path.display()))?;
    resample(&unified, 30.0).map_err(|e| e.to_string())
}

/// A take from its 30 fps motion and 16 kHz speech: both cut to whole latent frames of the
/// shorter, and the features of each.
fn take_of(mut motion: Motion, mut samples: Vec<f32>, profile: &Profile) -> Result<PreparedTake, String> {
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

/// The SHA-256 of a take's inputs, as [`input_hash`] gives it, reading the files block by block.
fn input_hash_of_files(
    profile_toml: &str,
    stem: &str,
    bvh: &Path,
    wav: &Path,
    unification: Unification,
) -> Result<String, String> {
    use std::io::Read;
    let mut h = Sha256::new();
    let how = if unification == Unification::Paper { "" } else { unification.name() };
    for part in [PREPARE_VERSION, profile_toml, stem] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    for path in [bvh, wav] {
        let fail = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut file = std::fs::File::open(path).map_err(fail)?;
        let len = file.metadata().map_err(fail)?.len();
        h.update(len.to_le_bytes());
        let (mut buf, mut read) = (vec![0u8; 1 << 20], 0u64);
        loop {
            let n = file.read(&mut buf).map_err(fail)?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
            read += n as u64;
        }
        if read != len {
            return Err(format!("{}: the file changed while it was read ({len} bytes, then {read})", path.display()));
        }
    }
    h.update((how.len() as u64).to_le_bytes());
    h.update(how.as_bytes());
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

#[derive(serde::Serialize, serde::Deserialize)]
struct ShardMeta {
    name: String,
    skeleton: String,
    trimmed_s: f64,
    height_cm: f64,
    parents: Vec<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    part: Option<PartMeta>,
}

/// Where a part's shard lies in its take.
#[derive(Clone, Copy, serde::Serialize, serde::Deserialize)]
struct PartMeta {
    index: usize,
    last: bool,
    start_s: f64,
}

/// A take's index entry as prepared (its style and split are set when the corpus is assembled).
struct EntryOf<'a> {
    job: &'a Job,
    profile: &'a Profile,
    name: String,
    shard: String,
    hash: String,
    part: Option<Part>,
}

impl EntryOf<'_> {
    fn entry(&self, frames: usize, audio: usize, features: usize, trimmed_s: f64) -> TakeEntry {
        TakeEntry {
            name: self.name.clone(),
            skeleton: self.profile.name.clone(),
            style_label: String::new(),
            style: 0,
            split: crate::split::Split::Train,
            frames,
            duration_s: frames as f64 / 30.0,
            audio_samples: audio,
            feature_frames: features,
            trimmed_s,
            shard: self.shard.clone(),
            hash: self.hash.clone(),
            bvh: self.job.bvh.display().to_string(),
            wav: self.job.wav.display().to_string(),
            part: self.part.clone(),
        }
    }
}

/// Prepares one job: from its cached shards when the inputs are unchanged, else from scratch;
/// a long take as its parts.
fn run_job(
    job: &Job,
    profile: &Profile,
    profile_toml: &str,
    out: &Path,
    unification: Unification,
    part_seconds: f64,
) -> Result<Vec<Done>, String> {
    if let Some(per_part) = part_frames(job, part_seconds)? {
        return run_parts(job, profile, profile_toml, out, unification, per_part);
    }
    let bvh = std::fs::read(&job.bvh).map_err(|e| format!("{}: {e}", job.bvh.display()))?;
    let wav = std::fs::read(&job.wav).map_err(|e| format!("{}: {e}", job.wav.display()))?;
    let hash = input_hash(profile_toml, &job.stem, &bvh, &wav, unification);
    let shard = format!("shards/{}.safetensors", &hash[..32]);
    let path = out.join(&shard);
    let of = EntryOf { job, profile, name: job.stem.clone(), shard, hash, part: None };
    if let Some((done, _)) = from_cache(&path, profile, &of) {
        return Ok(vec![done]);
    }
    let take = prepare_take(&String::from_utf8_lossy(&bvh), &job.bvh, wav, &job.wav, profile, unification)?;
    Ok(vec![store(&take, &path, &of, None)?])
}

/// Source frames per part when the take runs longer than `part_seconds` (from the headers).
fn part_frames(job: &Job, part_seconds: f64) -> Result<Option<usize>, String> {
    if !(part_seconds.is_finite() && part_seconds > 0.0) {
        return Ok(None);
    }
    let bvh = BvhReader::open(&job.bvh, &ReadOptions::default()).map_err(|e| e.to_string())?;
    let motion_s = bvh.declared_frames() as f64 * bvh.frame_time();
    // A WAV whose header cannot be read is reported by the whole-file reader.
    let speech_s = SpeechReader::open(&job.wav).map_or(0.0, |s| s.seconds());
    let per_part = ((part_seconds / bvh.frame_time()).round() as usize).max(LATENT);
    Ok((motion_s.max(speech_s) > part_seconds).then_some(per_part))
}

/// Prepares a long take as consecutive parts of `per_part` source frames, reading the BVH and
/// the WAV block by block; each part's shard is written when the next part is known to exist.
fn run_parts(
    job: &Job,
    profile: &Profile,
    profile_toml: &str,
    out: &Path,
    unification: Unification,
    per_part: usize,
) -> Result<Vec<Done>, String> {
    let hash = input_hash_of_files(profile_toml, &job.stem, &job.bvh, &job.wav, unification)?;
    let entry_of = |index: usize, start_s: f64| {
        let mut h = Sha256::new();
        h.update(hash.as_bytes());
        h.update((index as u64).to_le_bytes());
        h.update((per_part as u64).to_le_bytes());
        let part_hash: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        EntryOf {
            job,
            profile,
            name: format!("{}.part{index:02}", job.stem),
            shard: format!("shards/{}.safetensors", &part_hash[..32]),
            hash: part_hash,
            part: Some(Part { take: job.stem.clone(), index, of: 0, start_s }),
        }
    };
    let finish = |mut done: Vec<Done>| {
        let of = done.len();
        for d in &mut done {
            if let Some(p) = &mut d.entry.part {
                p.of = of;
            }
        }
        done
    };
    let mut cached = Vec::new();
    loop {
        let of = entry_of(cached.len() + 1, 0.0);
        let Some((mut done, meta)) = from_cache(&out.join(&of.shard), profile, &of) else { break };
        let Some(part) = meta.part else { break };
        if let Some(p) = &mut done.entry.part {
            p.start_s = part.start_s;
        }
        cached.push(done);
        if part.last {
            return Ok(finish(cached));
        }
    }
    let mut bvh = BvhReader::open(&job.bvh, &ReadOptions::default()).map_err(|e| e.to_string())?;
    let mut speech = SpeechReader::open(&job.wav).map_err(|e| e.to_string())?;
    let ft = bvh.frame_time();
    let mut done = Vec::new();
    let mut pending: Option<(PreparedTake, EntryOf<'_>)> = None;
    let mut frames_read = 0usize;
    let mut samples_read = 0usize;
    loop {
        let mut motion: Option<Motion> = None;
        let mut frames = 0;
        while frames < per_part {
            let Some(block) = bvh.next_block(BLOCK_FRAMES.min(per_part - frames)).map_err(|e| e.to_string())? else {
                break;
            };
            frames += block.frames();
            let kept = apply_profile(&block, profile).map_err(|e| format!("{}: {e}", job.bvh.display()))?;
            match &mut motion {
                Some(m) => m.append(&kept).map_err(|e| e.to_string())?,
                None => motion = Some(kept),
            }
        }
        let Some(kept) = motion else { break };
        let start_s = frames_read as f64 * ft;
        frames_read += frames;
        let wanted = (frames_read as f64 * ft * 16_000.0).round() as usize - samples_read;
        let samples = speech.read(wanted).map_err(|e| e.to_string())?;
        samples_read += samples.len();
        let audio_ended = samples.len() < wanted;
        let index = done.len() + usize::from(pending.is_some()) + 1;
        let take = match take_of(conform(&kept, &job.bvh, profile, unification)?, samples, profile) {
            Ok(take) => take,
            // A tail shorter than a latent frame is left out.
            Err(_) if index > 1 => break,
            Err(e) => return Err(e),
        };
        if let Some((take, of)) = pending.take() {
            done.push(store(&take, &out.join(&of.shard), &of, Some(false))?);
        }
        pending = Some((take, entry_of(index, start_s)));
        if audio_ended {
            break;
        }
    }
    let (mut take, of) = pending.ok_or_else(|| format!("{}: no frames", job.bvh.display()))?;
    // What was not read of the longer file counts as trimmed.
    let motion_left = (bvh.declared_frames() - bvh.frames_read()) as f64 * ft;
    let speech_left = speech.seconds() - samples_read as f64 / 16_000.0;
    take.trimmed_s += motion_left.max(speech_left).max(0.0);
    done.push(store(&take, &out.join(&of.shard), &of, Some(true))?);
    Ok(finish(done))
}

/// Writes a take's shard and returns what the index needs of it; `last` says whether a part is
/// its take's last.
fn store(take: &PreparedTake, path: &Path, of: &EntryOf<'_>, last: Option<bool>) -> Result<Done, String> {
    let s = take.motion.skeleton();
    let (frames, c) = (take.motion.frames(), channels(s.len()));
    let flat_offsets: Vec<f32> =
        s.joints().iter().flat_map(|j| j.offset.iter().map(|&x| x as f32).collect::<Vec<_>>()).collect();
    // The index lists the offsets as stored (f32), so cached and fresh runs write the same index.
    let offsets: Vec<[f64; 3]> = flat_offsets.chunks_exact(3).map(|o| [o[0], o[1], o[2]].map(f64::from)).collect();
    let part = of.part.as_ref().zip(last).map(|(p, last)| PartMeta { index: p.index, last, start_s: p.start_s });
    let meta = ShardMeta {
        name: of.name.clone(),
        skeleton: of.profile.name.clone(),
        trimmed_s: take.trimmed_s,
        height_cm: take.height,
        parents: s.parent_array(),
        part,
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
    write_atomic(path, |w| w.write_all(&bytes)).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Done {
        entry: of.entry(frames, take.audio.len(), take.fbank96.frames, take.trimmed_s),
        offsets,
        parents: meta.parents,
        height: take.height,
        moments: Moments::of_take(&take.edges, c),
        cached: false,
    })
}

fn from_cache(path: &Path, profile: &Profile, of: &EntryOf<'_>) -> Option<(Done, ShardMeta)> {
    let bytes = std::fs::read(path).ok()?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).ok()?;
    let meta: ShardMeta = serde_json::from_str(header.metadata().as_ref()?.get("unigesture")?).ok()?;
    let mut t = tensors_from_bytes(&bytes).ok()?;
    let (shape, motion) = t.remove("motion")?;
    let (&frames, &c) = (shape.first()?, shape.get(1)?);
    let audio = t.remove("audio")?.0.first().copied()?;
    let features = t.remove("fbank96")?.0.first().copied()?;
    let offsets = t.remove("offsets")?.1.chunks_exact(3).map(|o| [o[0], o[1], o[2]].map(f64::from)).collect();
    let done = Done {
        entry: of.entry(frames, audio, features, meta.trimmed_s),
        offsets,
        parents: meta.parents.clone(),
        height: meta.height_cm,
        moments: Moments::of_take(&motion, c),
        cached: true,
    };
    (meta.skeleton == profile.name).then_some((done, meta))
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
    let results: Vec<(usize, Result<Vec<Done>, String>)> = styled
        .par_iter()
        .enumerate()
        .map(|(i, (job, _, _))| {
            let (profile, toml) = (&options.sources[job.skeleton].0, &toml_of[job.skeleton]);
            let r = run_job(job, profile, toml, out, options.unification, options.part_seconds);
            progress.done(&job.stem);
            (i, r)
        })
        .collect();
    let mut done: Vec<(Done, String, Style)> = Vec::new();
    for (i, r) in results {
        let (job, label, style) = &styled[i];
        match r {
            Ok(parts) => done.extend(parts.into_iter().map(|d| (d, label.clone(), *style))),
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
        // Split by file: the parts of a long take go where the take goes.
        let file_of = |d: &Done| d.entry.part.as_ref().map_or(&d.entry.name, |p| &p.take).clone();
        let files: Vec<String> =
            group.iter().map(|(d, _, _)| file_of(d)).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
        let file_splits = assign_splits(&files);
        let splits: Vec<crate::split::Split> = group
            .iter()
            .map(|(d, _, _)| {
                let f = file_of(d);
                files.iter().position(|x| *x == f).map_or(crate::split::Split::Train, |i| file_splits[i])
            })
            .collect();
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

/// Deletes shards and statistics files the index does not mention (left by earlier runs), and
/// temporary files of killed writes.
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
            // Hidden temporary files are what a write killed between its link and its rename
            // leaves behind.
            let name = entry.file_name().to_string_lossy().into_owned();
            let stale = name.starts_with(".unigesture-") && name.ends_with(".tmp");
            if stale || (p.extension().is_some_and(|e| e == "safetensors") && !keep.contains(&p)) {
                std::fs::remove_file(&p).map_err(io(&p))?;
            }
        }
    }
    Ok(())
}
