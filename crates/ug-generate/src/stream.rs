//! Streaming generation: motion while the speech is still arriving.
//!
//! A [`Streamer`] takes 16 kHz speech as it arrives ([`Streamer::push`]) and gives back motion
//! as soon as the speech it may use is there. It samples a sliding window of the diffusion model
//! (4.8 s for the paper's sizes) every `hop` latent frames (133 ms each), seeded with the
//! frames it has already given out, and commits the `hop` frames after the seed:
//!
//! - **Bounded lookahead.** The pose at instant τ is made from the speech before τ + `lookahead`
//!   and nothing later: the window that commits latent frame n (poses n/7.5 … n/7.5 + 0.1 s) runs
//!   when the speech has reached n/7.5 + `lookahead`, on the speech cut there: what follows the
//!   cut reads as silence, as a run trained with `stream_cut` has learnt.
//! - **One noise per frame.** Every window starts each absolute latent frame from the same
//!   noise, so the windows that overlap agree where their speech does.
//! - **Cross-fade.** A committed frame is the blend of the predictions of the last `crossfade`
//!   windows that saw it (the newest weighs most).
//! - **Decoding on a sliding segment.** The committed frames are decoded (and re-quantised by
//!   the VQ-VAE, when the run has one) with `decode_context` committed frames before them and
//!   the window's own prediction of the frames after, so the decoder's convolutions see the same
//!   neighbourhood as in a whole-file decode.
//!
//! Memory is constant for input of any length: the speech of one window, a few windows'
//! predictions and the decoding context are all that is kept.
//!
//! ```
//! use ug_generate::diffusion::GenerateOptions;
//! use ug_generate::stream::{StreamConfig, Streamer, default_sampler};
//! use ug_generate::{Generator, Layout, Speech};
//!
//! let generator = Generator::demo()?;
//! let options = GenerateOptions { sampler: default_sampler(generator.run()), ..GenerateOptions::default() };
//! let mut stream = Streamer::new(generator.run(), options, Layout::Virtual, StreamConfig::default())?;
//! let speech = Speech::from_wav(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/speech/speech.wav"))?;
//! let mut frames = 0;
//! for piece in speech.samples.chunks(320) {
//!     // Speech as it arrives, 20 ms at a time; motion as soon as the lookahead allows.
//!     for chunk in stream.push(piece)? {
//!         assert_eq!(chunk.first_frame, frames);
//!         frames += chunk.motion.frames();
//!     }
//! }
//! frames += stream.finish()?.iter().map(|c| c.motion.frames()).sum::<usize>();
//! assert_eq!(frames, 120); // 4 s at 30 fps
//! # Ok::<(), ug_generate::GenerateError>(())
//! ```

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_audio::Fbank96;
use ug_data::representation::{Layout, edge_motion};
use ug_models::diffusion::{CosineSchedule, Sampler};
use ug_motion::{Motion, Skeleton};

use crate::GenerateError;
use crate::diffusion::{DiffusionRun, GenerateOptions};
use crate::features::{FeatureSpec, SAMPLES_PER_FRAME, window_speech};
use crate::run::RunError;

/// How a [`Streamer`] slides its window.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamConfig {
    /// Seconds of speech after a pose's instant that the pose may use.
    pub lookahead: f64,
    /// Latent frames (133 ms each) committed per window.
    pub hop: usize,
    /// Windows whose predictions of a frame are blended (1: the newest only).
    pub crossfade: usize,
    /// Committed latent frames decoded before the new ones.
    pub decode_context: usize,
}

impl Default for StreamConfig {
    /// 0.4 s of lookahead, a window every latent frame, the last three windows blended, 16 frames
    /// (2.1 s) of decoding context.
    fn default() -> Self {
        StreamConfig { lookahead: 0.4, hop: 1, crossfade: 3, decode_context: 16 }
    }
}

/// Motion frames a [`Streamer`] gave out.
#[derive(Clone, Debug)]
pub struct StreamChunk {
    /// The index of the first frame (30 fps, from the start of the speech).
    pub first_frame: usize,
    /// The frames, on the chosen skeleton and layout.
    pub motion: Motion,
    /// The decoder's per-edge rows of the frames (`frames × channels`), as in
    /// [`crate::diffusion::Generated::motion`].
    pub rows: Vec<f32>,
}

/// Streaming generation on a diffusion run; see the module documentation.
pub struct Streamer<'a> {
    run: &'a DiffusionRun,
    options: GenerateOptions,
    config: StreamConfig,
    target: Skeleton,
    layout: Layout,
    fb: Fbank96,
    schedule: CosineSchedule,
    /// Speech kept, from absolute sample `offset`.
    audio: Vec<f32>,
    offset: i64,
    received: i64,
    finished: bool,
    /// Latent frames committed.
    committed: usize,
    /// The last committed frames (network units, `x_dim` each), oldest first; before the
    /// first frame, the initial seed.
    history: VecDeque<Vec<f32>>,
    /// Recent windows' predictions: (first latent frame, `window × x_dim`).
    predictions: VecDeque<(i64, Vec<f32>)>,
    emitted: usize,
    windows: usize,
}

impl<'a> Streamer<'a> {
    /// A stream on `run` for `options` (skeleton, style, seed, sampler, seed gesture, VQ-VAE),
    /// writing `layout`.
    pub fn new(
        run: &'a DiffusionRun,
        options: GenerateOptions,
        layout: Layout,
        config: StreamConfig,
    ) -> Result<Streamer<'a>, GenerateError> {
        if run.is_compat() || !matches!(run.config.features, FeatureSpec::Fbank96) {
            return Err(GenerateError::Input(format!(
                "streaming needs a run on FBANK96 speech features; this one was trained on {}",
                run.config.features.describe()
            )));
        }
        if !options.force_codes.is_empty() {
            return Err(GenerateError::Input("streaming does not take forced gesture units".into()));
        }
        let c = &run.config.model;
        if config.hop == 0 || config.hop > c.new_frames() {
            return Err(GenerateError::Input(format!(
                "the hop must be 1 to {} latent frames, not {}",
                c.new_frames(),
                config.hop
            )));
        }
        if config.crossfade == 0 || !(0.0..=3.0).contains(&config.lookahead) {
            return Err(GenerateError::Input(format!(
                "the cross-fade must be at least 1 window and the lookahead 0 to 3 s (given {} and {} s)",
                config.crossfade, config.lookahead
            )));
        }
        run.check_sampler(options.sampler)?;
        let skeletons = &run.retarget.skeletons;
        let spec = &skeletons
            .get(options.skeleton)
            .ok_or_else(|| {
                GenerateError::Input(format!("skeleton {}: the model has {}", options.skeleton, skeletons.len()))
            })?
            .spec;
        let target = spec.skeleton().map_err(RunError::from)?;
        let seed = run.initial_seed(&options)?;
        let history = seed.chunks_exact(c.x_dim).map(<[f32]>::to_vec).collect();
        Ok(Streamer {
            run,
            options,
            config,
            target,
            layout,
            fb: Fbank96::new(),
            schedule: CosineSchedule::new(),
            audio: Vec::new(),
            offset: 0,
            received: 0,
            finished: false,
            committed: 0,
            history,
            predictions: VecDeque::new(),
            emitted: 0,
            windows: 0,
        })
    }

    /// The samples of speech received (16 kHz).
    pub fn received(&self) -> u64 {
        self.received as u64
    }

    /// Motion frames given out so far.
    pub fn emitted(&self) -> usize {
        self.emitted
    }

    /// Windows sampled so far.
    pub fn windows(&self) -> usize {
        self.windows
    }

    /// Speech samples held (constant for a stream of any length).
    pub fn buffered(&self) -> usize {
        self.audio.len()
    }

    /// Takes the next 16 kHz mono samples and returns the motion they complete.
    pub fn push(&mut self, samples: &[f32]) -> Result<Vec<StreamChunk>, GenerateError> {
        if self.finished {
            return Err(GenerateError::Input("speech pushed after the end of the stream".into()));
        }
        self.audio.extend_from_slice(samples);
        self.received += samples.len() as i64;
        let mut out = Vec::new();
        while self.received >= self.cut(self.committed) {
            out.push(self.step()?);
        }
        Ok(out)
    }

    /// Ends the speech: returns the rest of the motion, up to the speech's duration.
    pub fn finish(&mut self) -> Result<Vec<StreamChunk>, GenerateError> {
        self.finished = true;
        let mut out = Vec::new();
        while self.committed < self.total_latent() && self.emitted < self.total_frames() {
            out.push(self.step()?);
        }
        Ok(out)
    }

    /// Latent frames the speech received covers.
    fn total_latent(&self) -> usize {
        (self.received as f64 / 16_000.0 * 7.5).ceil() as usize
    }

    /// Motion frames of the speech received.
    fn total_frames(&self) -> usize {
        (self.received as f64 / 16_000.0 * 30.0).round() as usize
    }

    /// The first speech sample the pose of latent frame `n` may not use.
    fn cut(&self, n: usize) -> i64 {
        ((n as f64 * SAMPLES_PER_FRAME).round() + self.config.lookahead * 16_000.0).round() as i64
    }

    /// The noise each window starts absolute latent frame `f` from.
    fn start_noise(&self, f: i64) -> Vec<f32> {
        let key =
            self.options.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (f as u64).wrapping_add(0x5851_F42D_4C95_7F2D);
        ug_models::diffusion::sampler::normal(&mut ChaCha8Rng::seed_from_u64(key), self.run.config.model.x_dim)
    }

    /// Samples the window after the committed frames and commits its next frames.
    fn step(&mut self) -> Result<StreamChunk, GenerateError> {
        let run = self.run;
        let c = &run.config.model;
        let (x_dim, window, seed_frames) = (c.x_dim, c.window, c.seed_frames);
        let n = self.committed;
        let first = n as i64 - seed_frames as i64;
        let start =
            (n as f64 * SAMPLES_PER_FRAME).round() as i64 - (seed_frames as f64 * SAMPLES_PER_FRAME).round() as i64;
        // The speech this window may read: up to the cut, or all of it at the end.
        let cut = if self.finished { self.received } else { self.cut(n).min(self.received) };
        let given = &self.audio[..usize::try_from(cut - self.offset).unwrap_or(0).min(self.audio.len())];
        // Speech not yet given reads as silence, as in training with `stream_cut`.
        let mut features = window_speech(
            &self.fb,
            given,
            None,
            start - self.offset,
            window,
            run.config.pool_audio,
            run.config.onset_audio,
        );
        run.standardise_audio(&mut features);
        let seed: Vec<f32> =
            self.history.iter().skip(self.history.len() - seed_frames).flat_map(|f| f.iter().copied()).collect();
        // The starting noise, x_dim × window.
        let columns: Vec<Vec<f32>> = (0..window as i64).map(|j| self.start_noise(first + j)).collect();
        let start: Vec<f32> = (0..x_dim).flat_map(|d| columns.iter().map(move |col| col[d])).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed ^ (n as u64).wrapping_mul(0xD134_2543_DE82_EF95));
        let (frames, _) =
            run.sample_window(run.model(), &self.options, &features, &seed, Some(&start), &self.schedule, &mut rng)?;
        self.windows += 1;
        let commit = if self.finished { (self.total_latent() - n).min(window - seed_frames) } else { self.config.hop };
        // The committed frames: the newest window's prediction blended with the earlier ones'.
        for j in 0..commit {
            let f = (n + j) as i64;
            let weight = self.config.crossfade as f32;
            let mut value: Vec<f32> =
                frames[(seed_frames + j) * x_dim..(seed_frames + j + 1) * x_dim].iter().map(|v| v * weight).collect();
            let mut total = weight;
            for (age, (p_first, p)) in self.predictions.iter().rev().enumerate() {
                let w = weight - 1.0 - age as f32;
                let at = f - p_first;
                if w <= 0.0 || at < seed_frames as i64 || at >= window as i64 {
                    continue;
                }
                let row = &p[at as usize * x_dim..(at as usize + 1) * x_dim];
                value.iter_mut().zip(row).for_each(|(v, r)| *v += w * r);
                total += w;
            }
            value.iter_mut().for_each(|v| *v /= total);
            self.history.push_back(value);
        }
        // The committed frames decoded with their context.
        let end = n + commit;
        // The segment starts at an even frame, where the VQ-VAE's codes start.
        let mut context = n.min(self.config.decode_context);
        if (n - context) % 2 == 1 {
            context -= 1;
        }
        let ahead = if self.finished { 0 } else { window - seed_frames - commit };
        let mut x0: Vec<f32> = self
            .history
            .iter()
            .skip(self.history.len() - commit - context)
            .flat_map(|f| f.iter().copied())
            .chain(frames[(seed_frames + commit) * x_dim..(seed_frames + commit + ahead) * x_dim].iter().copied())
            .collect();
        let limit = (end + ahead).min(if self.finished { self.total_latent() } else { usize::MAX });
        x0.truncate((limit - (n - context)) * x_dim);
        self.predictions.push_back((first, frames));
        while self.predictions.len() >= self.config.crossfade {
            self.predictions.pop_front();
        }
        let rows = self.decode(&mut x0)?;
        let channels = run.retarget.skeletons[self.options.skeleton].spec.channels();
        let from = 4 * context;
        let mut to = 4 * (context + commit);
        if self.finished {
            to = to.min(from + self.total_frames().saturating_sub(self.emitted));
        }
        let rows = rows[from * channels..to * channels].to_vec();
        let motion = edge_motion(&rows, &self.target, self.layout)?;
        let chunk = StreamChunk { first_frame: self.emitted, motion, rows };
        self.emitted += to - from;
        self.committed = end;
        let keep = seed_frames.max(self.config.decode_context + 2);
        while self.history.len() > keep {
            self.history.pop_front();
        }
        // The speech the next window reads starts at its first frame.
        let next =
            (end as f64 * SAMPLES_PER_FRAME).round() as i64 - (seed_frames as f64 * SAMPLES_PER_FRAME).round() as i64;
        let drop = usize::try_from(next - self.offset).unwrap_or(0).min(self.audio.len());
        if drop > 0 {
            self.audio.drain(..drop);
            self.offset += drop as i64;
        }
        Ok(chunk)
    }

    /// `frames × x_dim` x0 frames (network units, starting at an even latent frame) to
    /// `4·frames × channels` raw motion of the stream's skeleton.
    fn decode(&self, x0: &mut [f32]) -> Result<Vec<f32>, GenerateError> {
        let run = self.run;
        run.unstandardise(x0);
        let l = run.retarget.latent_channels();
        let mut latent: Vec<f32> = x0.chunks_exact(run.config.model.x_dim).flat_map(|f| f[..l].to_vec()).collect();
        if let (Some(vq), true) = (&run.vq, self.options.use_vq) {
            run.requantise(vq, &mut latent, &[])?;
        }
        Ok(run.retarget.decode(self.options.skeleton, &latent, None))
    }
}

/// The sampler a stream uses by default: the run's distilled student when it has one, else
/// DDIM with 10 deterministic steps.
pub fn default_sampler(run: &DiffusionRun) -> Sampler {
    run.distilled_sampler().unwrap_or(Sampler::Ddim { steps: 10, eta: 0.0 })
}
