//! Generation in bounded memory: speech of any length read block by block, motion handed on
//! segment by segment as it is made.
//!
//! [`Generator::generate`](crate::Generator::generate) holds the whole speech, every window's
//! prediction and the whole motion; for an hour of speech that is hundreds of megabytes.
//! [`generate_segmented`] runs the same windows in the same order with the same noise and
//! splices them the same way, but keeps only the speech of the current window and the latent
//! frames not yet decoded. The latent is decoded (and re-quantised by the run's VQ-VAE, when it
//! has one) `segment` frames at a time, each segment with [`CONTEXT`] latent frames on both
//! sides so that the decoder's convolutions see what a whole-file decode gives them, and each
//! segment's motion is handed to the caller, who writes it out ([`ug_motion::BvhStream`]).
//!
//! ```
//! use ug_generate::segmented::{SpeechReader, generate_segmented};
//! use ug_generate::{Generator, Request};
//!
//! let generator = Generator::demo()?;
//! let request = Request::new(generator.skeleton("zeggs")?);
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/speech/speech.wav");
//! let mut speech = SpeechReader::open(path)?;
//! let mut frames = 0;
//! let summary = generate_segmented(&generator, &mut speech, &request, 16, &|_, _| {}, &mut |motion| {
//!     frames += motion.frames(); // write it out here
//!     Ok(())
//! })?;
//! assert_eq!(frames, 120); // 4 s at 30 fps
//! assert_eq!(summary.frames, 120);
//! # Ok::<(), ug_generate::GenerateError>(())
//! ```

pub use ug_audio::SpeechReader;
use ug_data::representation::edge_motion;
use ug_models::diffusion::{splice_compat_window, splice_window};
use ug_motion::Motion;

use crate::diffusion::{WindowStream, latent_frames_for};
use crate::{GenerateError, Generator, Request};

/// Latent frames (133 ms each) decoded on each side of a segment besides its own: more than the
/// reach of the retargeting decoder's and the VQ-VAE's convolutions.
pub const CONTEXT: usize = 32;

/// What [`generate_segmented`] made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SegmentedSummary {
    /// Motion frames (30 fps) handed on.
    pub frames: usize,
    /// Diffusion windows sampled.
    pub windows: usize,
    /// Segments decoded.
    pub segments: usize,
    /// The most 16 kHz samples of speech held at once.
    pub peak_samples: usize,
}

/// Generates motion for the speech `speech` reads, as [`Generator::generate`] does, holding
/// only the current window's speech and the latent frames not yet decoded; the motion is handed
/// to `emit` `segment` latent frames (4 motion frames each) at a time, in order. `on_window(i,
/// of)` reports progress. The foot-contact IK, forced gesture-unit codes and speech features
/// precomputed for the whole file need the whole motion or speech: they are refused here.
pub fn generate_segmented(
    generator: &Generator,
    speech: &mut SpeechReader,
    request: &Request,
    segment: usize,
    on_window: &dyn Fn(usize, usize),
    emit: &mut dyn FnMut(&Motion) -> Result<(), GenerateError>,
) -> Result<SegmentedSummary, GenerateError> {
    let refuse = |what: &str| Err(GenerateError::Input(format!("{what} needs the whole motion: generate it whole")));
    if request.ik {
        return refuse("the foot-contact IK");
    }
    if !request.options.force_codes.is_empty() {
        return refuse("forcing gesture-unit codes");
    }
    if request.options.audio_features.is_some() {
        return refuse("speech features computed for the whole file");
    }
    let segment = segment.max(2).div_ceil(2) * 2;
    let run = generator.run();
    let options = &request.options;
    let k = options.skeleton;
    let spec = &run
        .retarget
        .skeletons
        .get(k)
        .ok_or_else(|| GenerateError::Input(format!("skeleton {k}: the model has {}", run.retarget.skeletons.len())))?
        .spec;
    let target = spec.skeleton().map_err(crate::run::RunError::from)?;
    let channels = spec.channels();
    let c = &run.config.model;
    let (x_dim, window, seed, new) = (c.x_dim, c.window, c.seed_frames, c.new_frames());
    let l = run.retarget.latent_channels();
    let total = speech.samples();
    let windows = run.windows_for(total);
    let compat = run.is_compat();
    // As the whole-file path: compat keeps every window's new frames (Q30), paper the speech's.
    let latent_total = if compat { windows * new } else { latent_frames_for(total) };
    let frame_limit = if compat { usize::MAX } else { ((total as f64 / 16_000.0 * 30.0).round() as usize).max(1) };
    let use_vq = run.vq.as_ref().filter(|_| options.use_vq);

    let mut stream = WindowStream::new(run, run.model(), options)?;
    let mut audio: Vec<f32> = Vec::new();
    let (mut offset, mut received, mut ended) = (0i64, 0usize, false);
    let mut previous: Option<Vec<f32>> = None;
    // Latent frames from absolute frame `latent_from`; `spliced` frames made so far.
    let mut latent: Vec<f32> = Vec::new();
    let (mut latent_from, mut spliced) = (0usize, 0usize);
    let (mut decoded, mut frames, mut segments, mut peak) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..windows {
        on_window(i, windows);
        let needed = usize::try_from(stream.samples_needed()).unwrap_or(0);
        while !ended && received < needed {
            match speech.next_block()? {
                Some(block) => {
                    received += block.len();
                    audio.extend_from_slice(&block);
                }
                None => ended = true,
            }
        }
        peak = peak.max(audio.len());
        let w = stream.next_window_from(&audio, offset)?.x0;
        // Splicing, as `splice` and `splice_compat` do for the whole list of windows.
        let mut x0 = if compat {
            splice_compat_window(previous.as_deref(), &w, x_dim, new)
        } else {
            splice_window(previous.as_deref(), &w, x_dim, seed, window, i + 1 == windows)
        };
        previous = Some(w);
        x0.truncate((latent_total - spliced).min(x0.len() / x_dim) * x_dim);
        spliced += x0.len() / x_dim;
        run.unstandardise(&mut x0);
        latent.extend(x0.chunks_exact(x_dim).flat_map(|f| f[..l].iter().copied()));
        // The speech before the next window's first sample is not read again.
        let next = stream.start_sample();
        if next > offset {
            let drop = usize::try_from(next - offset).unwrap_or(0).min(audio.len());
            audio.drain(..drop);
            offset += drop as i64;
        }
        // Decode every segment whose context after it has been made.
        let last = i + 1 == windows;
        while decoded < latent_total && (last || spliced >= decoded + segment + CONTEXT) {
            let end = (decoded + segment).min(latent_total);
            let from = decoded.saturating_sub(CONTEXT) & !1; // even: where the VQ-VAE's codes start
            let to = (end + CONTEXT).min(spliced);
            let mut part = latent[(from - latent_from) * l..(to - latent_from) * l].to_vec();
            if let Some(vq) = use_vq {
                run.requantise(vq, &mut part, &[])?;
            }
            let rows = run.retarget.decode(k, &part, None);
            let first = 4 * (decoded - from);
            let stop = (4 * (end - from)).min(rows.len() / channels).min(first.saturating_add(frame_limit - frames));
            if stop > first {
                let motion = edge_motion(&rows[first * channels..stop * channels], &target, request.layout)?;
                frames += motion.frames();
                emit(&motion)?;
            }
            segments += 1;
            decoded = end;
            let keep = decoded.saturating_sub(CONTEXT) & !1;
            if keep > latent_from {
                latent.drain(..(keep - latent_from) * l);
                latent_from = keep;
            }
        }
    }
    on_window(windows, windows);
    Ok(SegmentedSummary { frames, windows, segments, peak_samples: peak })
}
