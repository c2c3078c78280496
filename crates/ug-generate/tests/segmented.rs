//! Generation in segments against the whole-file pipeline on the embedded demo model: the same
//! frames, the same motion to within the decoder's rounding, with and without the VQ-VAE, for
//! 16 kHz and 48 kHz files, and the speech held at once bounded by one window.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ug_data::Style;
use ug_data::synth::speech::{Voice, procedural_speech};
use ug_generate::segmented::{SpeechReader, generate_segmented};
use ug_generate::{Generator, Request, Speech};
use ug_models::diffusion::Sampler;
use ug_motion::Motion;

fn write_wav(dir: &std::path::Path, name: &str, samples: &[f32], rate: u32) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, ug_audio::wav_pcm16_bytes(samples, rate)).unwrap();
    path
}

/// The largest distance between the same joint in the same frame of `whole` and of the
/// segments put end to end (cm); the segments must cover `whole`'s frames exactly.
fn max_position_gap(parts: &[Motion], whole: &Motion) -> f64 {
    assert_eq!(parts.iter().map(|m| m.frames()).sum::<usize>(), whole.frames());
    let fw = whole.fk();
    let (mut gap, mut first): (f64, usize) = (0.0, 0);
    for part in parts {
        let fp = part.fk();
        for t in 0..part.frames() {
            for j in 0..whole.skeleton().len() {
                gap = gap.max((fp.position(t, j) - fw.position(first + t, j)).norm());
            }
        }
        first += part.frames();
    }
    gap
}

/// The segments' motions, and the most speech held at once.
fn segmented(generator: &Generator, path: &std::path::Path, request: &Request, segment: usize) -> (Vec<Motion>, usize) {
    let mut speech = SpeechReader::open(path).unwrap();
    let mut parts: Vec<Motion> = Vec::new();
    let summary = generate_segmented(generator, &mut speech, request, segment, &|_, _| {}, &mut |m| {
        parts.push(m.clone());
        Ok(())
    })
    .unwrap();
    assert_eq!(summary.frames, parts.iter().map(|m| m.frames()).sum::<usize>());
    assert_eq!(summary.segments, parts.len());
    (parts, summary.peak_samples)
}

#[test]
fn segments_give_the_whole_file_motion() {
    let generator = Generator::demo().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let samples = procedural_speech(31.0, Voice::new(160.0, Style::Happy), 5);
    let path = write_wav(dir.path(), "speech.wav", &samples, 16_000);
    let mut request = Request::new(generator.skeleton("zeggs").unwrap());
    request.options.sampler = Sampler::Ddim { steps: 4, eta: 0.0 };
    request.options.seed = 11;
    let whole_speech = Speech::from_wav(&path).unwrap();
    for use_vq in [true, false] {
        request.options.use_vq = use_vq;
        let whole = generator.generate(&whole_speech, &request, &|_, _| {}).unwrap();
        // 16 latent frames (2.1 s) a segment: 15 segments, each seam decoded with its context.
        let (parts, peak) = segmented(&generator, &path, &request, 16);
        assert_eq!(whole.motion.frames(), (31.0f64 * 30.0).round() as usize);
        assert_eq!(parts.len(), 15);
        let gap = max_position_gap(&parts, &whole.motion);
        assert!(gap < 1e-3, "use_vq {use_vq}: segments differ from the whole file by {gap} cm");
        // One window's speech (4.8 s) and a block, not the 31 s.
        assert!(peak < 16_000 * 6, "held {peak} samples at once");
    }
    // One segment holding everything is the whole-file decode itself.
    request.options.use_vq = true;
    let whole = generator.generate(&whole_speech, &request, &|_, _| {}).unwrap();
    let (parts, _) = segmented(&generator, &path, &request, 1000);
    assert_eq!(parts.len(), 1);
    assert_eq!(max_position_gap(&parts, &whole.motion), 0.0);
}

#[test]
fn a_48_khz_file_in_segments_follows_the_whole_file() {
    let generator = Generator::demo().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let at16 = procedural_speech(12.0, Voice::new(140.0, Style::Neutral), 9);
    let at48 = ug_audio::resample(&at16, 16_000, 48_000).unwrap();
    let path = write_wav(dir.path(), "speech48.wav", &at48, 48_000);
    let mut request = Request::new(generator.skeleton("trinity").unwrap());
    request.options.sampler = Sampler::Ddim { steps: 4, eta: 0.0 };
    let whole = generator.generate(&Speech::from_wav(&path).unwrap(), &request, &|_, _| {}).unwrap();
    let reader = SpeechReader::open(&path).unwrap();
    assert_eq!(reader.samples(), Speech::from_wav(&path).unwrap().samples.len());
    let (parts, _) = segmented(&generator, &path, &request, 16);
    // The block resampler and the whole-file one agree to far below what moves a gesture.
    let gap = max_position_gap(&parts, &whole.motion);
    assert!(gap < 0.5, "48 kHz: segments differ from the whole file by {gap} cm");
}

#[test]
fn what_needs_the_whole_motion_is_refused() {
    let generator = Generator::demo().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = write_wav(dir.path(), "s.wav", &procedural_speech(2.0, Voice::new(150.0, Style::Neutral), 1), 16_000);
    let mut request = Request::new(0);
    request.ik = true;
    let err =
        generate_segmented(&generator, &mut SpeechReader::open(&path).unwrap(), &request, 16, &|_, _| {}, &mut |_| {
            Ok(())
        })
        .unwrap_err();
    assert!(err.to_string().contains("foot-contact IK needs the whole motion"), "{err}");
}
