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
    }
    Ok(ExitCode::SUCCESS)
}
