//! Speech to a BVH file with the embedded demo model, in a few lines.
//!
//! ```text
//! cargo run --release --example generate -- [SPEECH.wav] [OUT.bvh] [SKELETON]
//! ```
//! Defaults: the shipped clip `assets/speech/speech.wav`, `generated.bvh`, the `zeggs` skeleton.

use ug_generate::{GenerateError, Generator, Request, Speech};

fn main() -> Result<(), GenerateError> {
    let mut args = std::env::args().skip(1);
    let speech =
        args.next().unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/speech/speech.wav").into());
    let out = args.next().unwrap_or_else(|| "generated.bvh".into());
    let skeleton = args.next().unwrap_or_else(|| "zeggs".into());

    let generator = Generator::demo()?;
    let speech = Speech::from_wav(&speech)?;
    let request = Request::new(generator.skeleton(&skeleton)?);
    let output = generator.generate(&speech, &request, &|window, of| eprint!("\rwindow {window}/{of}"))?;
    output.write_bvh(&out)?;
    eprintln!(
        "\r{out}: {} frames for '{}' from {:.1} s of speech",
        output.motion.frames(),
        output.skeleton,
        speech.seconds()
    );
    Ok(())
}
