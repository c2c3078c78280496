//! `unigesture profile`.

use std::process::ExitCode;

use ug_motion::profile::{BUILTIN_PROFILES, ProfileSource};

use super::Context;
use crate::cli::ProfileCommand;

pub fn run(cmd: ProfileCommand, ctx: &Context) -> anyhow::Result<ExitCode> {
    match cmd {
        ProfileCommand::List => {
            for (p, source) in ctx.profiles.iter() {
                println!("{:<10} {:>3} joints  {:<10}  {}", p.name, p.joints.len(), source.to_string(), p.description);
            }
        }
        ProfileCommand::Show { name } => {
            let profile = ctx.profiles.resolve(&name)?;
            let source = ctx.profiles.iter().find(|(p, _)| p.name == profile.name).map(|(_, s)| s.clone());
            let text = match source {
                Some(ProfileSource::File(path)) => std::fs::read_to_string(path)?,
                Some(ProfileSource::Builtin) if std::path::Path::new(&name).is_file() => {
                    std::fs::read_to_string(&name)?
                }
                Some(ProfileSource::Builtin) => BUILTIN_PROFILES
                    .iter()
                    .find(|(n, _)| *n == profile.name)
                    .map_or_else(String::new, |(_, t)| t.to_string()),
                None => std::fs::read_to_string(&name)?,
            };
            print!("{text}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
