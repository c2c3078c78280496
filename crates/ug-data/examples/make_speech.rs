//! Writes `assets/speech/speech.wav`, the project's own speech-like clip for the README's first
//! command: 4 s of the synthetic corpus's procedural speech (voiced syllables with formants and
//! a falling pitch contour, pauses between phrases), 16 kHz mono PCM16. It is made here from
//! nothing; no recording is involved.
//!
//! ```text
//! cargo run --release -p ug-data --example make_speech -- assets/speech/speech.wav
//! ```

use ug_data::Style;
use ug_data::synth::speech::{Voice, procedural_speech};

/// The clip's samples.
pub fn speech() -> Vec<f32> {
    procedural_speech(4.0, Voice::new(140.0, Style::Neutral), 7)
}

/// The clip as WAV bytes.
pub fn speech_wav() -> Vec<u8> {
    ug_audio::wav_pcm16_bytes(&speech(), 16_000)
}

#[allow(dead_code)] // The test that includes this file uses only the functions above.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "assets/speech/speech.wav".into());
    ug_motion::fsutil::write_atomic(std::path::Path::new(&out), |w| w.write_all(&speech_wav()))?;
    println!("wrote {out}");
    Ok(())
}
