//! `unigesture profile`.

use std::process::ExitCode;

use clap::Subcommand;
use ug_motion::profile::{BUILTIN_PROFILES, ProfileSource};

use super::Context;

#[derive(Debug, Subcommand)]
pub enum ProfileCommand {
    /// List the known profiles and where they come from.
    List,
    /// Print a profile's TOML.
    Show {
        /// Profile name or .toml path.
        name: String,
    },
    /// Write a starting profile for an unknown rig from one of its BVH takes: the joints to
    /// keep, end effectors and contact joints guessed from the hierarchy and the names (each
    /// guess commented), and the rig's unified rest skeleton as `[rest]`. Edit it, then pass it
    /// to `add-skeleton --profile`, `synth --profile` or `prepare`.
    Init {
        /// A BVH take of the rig.
        take: std::path::PathBuf,
        /// The profile's name (default: the file's stem).
        #[arg(long)]
        name: Option<String>,
        /// Where to write the TOML (default: standard output).
        #[arg(long, value_name = "TOML")]
        out: Option<std::path::PathBuf>,
    },
}

pub fn run(cmd: ProfileCommand, ctx: &Context) -> anyhow::Result<ExitCode> {
    match cmd {
        ProfileCommand::List => {
            for (p, source) in ctx.profiles.iter() {
                println!("{:<10} {:>3} joints  {:<10}  {}", p.name, p.joints.len(), source.to_string(), p.description);
            }
        }
        ProfileCommand::Show { name } => {
            // A file is shown as written; a known profile as its file or built-in text.
            let text = if std::path::Path::new(&name).is_file() {
                std::fs::read_to_string(&name)?
            } else {
                let profile = ctx.profiles.resolve(&name)?;
                match ctx.profiles.iter().find(|(p, _)| p.name == profile.name).map(|(_, s)| s) {
                    Some(ProfileSource::File(path)) => std::fs::read_to_string(path)?,
                    _ => BUILTIN_PROFILES
                        .iter()
                        .find(|(n, _)| *n == profile.name)
                        .map_or_else(String::new, |(_, t)| t.to_string()),
                }
            };
            print!("{text}");
        }
        ProfileCommand::Init { take, name, out } => {
            let file = ug_motion::read_bvh(&take, &ug_motion::ReadOptions::default())?;
            let stem = take.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "rig".into());
            let name = name.unwrap_or(stem);
            let source = take.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let (text, profile) =
                ug_motion::profile_init::guess_profile(&file.motion, &name, &source).map_err(anyhow::Error::msg)?;
            match out {
                Some(path) => {
                    ug_motion::fsutil::write_atomic(&path, |w| std::io::Write::write_all(w, text.as_bytes()))
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                    if !ctx.quiet {
                        println!(
                            "wrote {} ({} of {} joints; check the guesses in its comments)",
                            path.display(),
                            profile.joints.len(),
                            file.motion.skeleton().len()
                        );
                    }
                }
                None => print!("{text}"),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
