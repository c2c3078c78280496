//! The streaming generator on the embedded demo model: the lookahead bound (speech past it
//! never changes a pose), frames in order for the speech's whole duration, memory that does not
//! grow with the input, and its refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ug_data::Style;
use ug_data::synth::speech::{Voice, procedural_speech};
use ug_generate::diffusion::GenerateOptions;
use ug_generate::stream::{StreamConfig, Streamer, default_sampler};
use ug_generate::{Generator, Layout};

/// Streams `audio` in `piece`-sample pieces; returns every frame's rows and the most speech the
/// streamer held at once.
fn stream(g: &Generator, config: &StreamConfig, audio: &[f32], piece: usize) -> (Vec<Vec<f32>>, usize) {
    let options = GenerateOptions { sampler: default_sampler(g.run()), use_vq: false, ..GenerateOptions::default() };
    let mut s = Streamer::new(g.run(), options, Layout::Virtual, config.clone()).unwrap();
    let channels = g.run().retarget.skeletons[0].spec.channels();
    let (mut frames, mut held) = (Vec::new(), 0);
    let take = |chunks: Vec<ug_generate::stream::StreamChunk>, frames: &mut Vec<Vec<f32>>| {
        for c in chunks {
            assert_eq!(c.first_frame, frames.len(), "frames in order without gaps");
            assert_eq!(c.rows.len(), c.motion.frames() * channels);
            frames.extend(c.rows.chunks_exact(channels).map(<[f32]>::to_vec));
        }
    };
    for p in audio.chunks(piece) {
        let chunks = s.push(p).unwrap();
        held = held.max(s.buffered());
        take(chunks, &mut frames);
    }
    take(s.finish().unwrap(), &mut frames);
    assert!(s.push(&[0.0]).is_err(), "speech after the end is refused");
    (frames, held)
}

#[test]
fn speech_past_the_lookahead_never_changes_a_pose() {
    let g = Generator::demo().unwrap();
    let config = StreamConfig::default();
    let a = procedural_speech(6.0, Voice::new(150.0, Style::Neutral), 1);
    // The same speech until 3 s, other speech after.
    let mut b = a.clone();
    let other = procedural_speech(3.0, Voice::new(220.0, Style::Angry), 2);
    b[48_000..].copy_from_slice(&other);
    let (fa, _) = stream(&g, &config, &a, 800);
    let (fb, _) = stream(&g, &config, &b, 1_100);
    assert_eq!((fa.len(), fb.len()), (180, 180), "6 s at 30 fps");
    // A pose at instant t reads speech before t + lookahead: frames before 3 s − 0.4 s are the same.
    let unchanged = ((3.0 - config.lookahead) * 30.0).floor() as usize;
    for f in 0..unchanged {
        assert_eq!(fa[f], fb[f], "frame {f} ({:.2} s) changed with speech after 3 s", f as f64 / 30.0);
    }
    // And the speech does matter afterwards.
    let later: f32 =
        (unchanged + 12..180).map(|f| fa[f].iter().zip(&fb[f]).map(|(x, y)| (x - y).abs()).sum::<f32>()).sum();
    assert!(later > 1e-3, "the other speech changed nothing ({later})");
}

#[test]
fn a_long_stream_holds_constant_memory() {
    let g = Generator::demo().unwrap();
    let config = StreamConfig { hop: 3, ..StreamConfig::default() };
    let short = procedural_speech(8.0, Voice::new(150.0, Style::Happy), 3);
    let long = procedural_speech(40.0, Voice::new(150.0, Style::Happy), 3);
    let (fs, held_short) = stream(&g, &config, &short, 1_600);
    let (fl, held_long) = stream(&g, &config, &long, 1_600);
    assert_eq!((fs.len(), fl.len()), (240, 1_200));
    // One window of speech (4.8 s) and a piece, however long the input.
    assert!(held_long <= 76_800 + 1_600 && held_long == held_short, "held {held_short} vs {held_long} samples");
}

#[test]
fn bad_settings_are_refused() {
    let g = Generator::demo().unwrap();
    let options = GenerateOptions { sampler: default_sampler(g.run()), ..GenerateOptions::default() };
    for config in [
        StreamConfig { hop: 0, ..StreamConfig::default() },
        StreamConfig { hop: 31, ..StreamConfig::default() },
        StreamConfig { lookahead: 5.0, ..StreamConfig::default() },
        StreamConfig { crossfade: 0, ..StreamConfig::default() },
    ] {
        assert!(Streamer::new(g.run(), options.clone(), Layout::Virtual, config.clone()).is_err(), "{config:?}");
    }
    let forced = GenerateOptions { force_codes: vec![(0, 1)], ..options };
    assert!(Streamer::new(g.run(), forced, Layout::Virtual, StreamConfig::default()).is_err());
}
