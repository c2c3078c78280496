//! `unigesture ik` and `generate --ik`: the foot-contact IK post-processing, with the foot
//! skating of the evaluation suite measured before and after.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use ug_eval::load::positions_of_motion;
use ug_eval::skating::{Skating, foot_joints, foot_skating};
use ug_motion::ops::{FootIkOptions, FootIkReport, foot_ik};
use ug_motion::{Motion, Profile, ReadOptions, WriteOptions, read_bvh, write_bvh};

use super::Context;

#[derive(Debug, Args)]
pub struct IkArgs {
    /// The BVH file to fix.
    #[arg(value_name = "IN.bvh")]
    pub input: PathBuf,
    /// Where to write the result.
    #[arg(value_name = "OUT.bvh")]
    pub output: PathBuf,
    /// Skeleton profile naming the foot joints (default: the best match).
    #[arg(long, value_name = "NAME|FILE")]
    pub profile: Option<String>,
    /// Reference height h in cm that normalises foot speeds (default: the skeleton's own height;
    /// the reference implementation uses 181.409 for every skeleton).
    #[arg(long, value_name = "CM")]
    pub height: Option<f64>,
    /// Also move the Hips onto their smoothed trajectory (Savitzky–Golay 41/2). This moves the
    /// whole body, hands and head included, by the smoothing correction.
    #[arg(long)]
    pub smooth_root: bool,
}

/// Foot skating (cm/s) of a motion, as `unigesture eval` measures it.
pub fn skating(m: &Motion) -> Skating {
    let p = positions_of_motion(m);
    foot_skating(&p, &foot_joints(&p), m.fps())
}

/// Runs the IK with the profile's height unless `height` is given.
pub fn apply(
    motion: &Motion,
    profile: &Profile,
    height: Option<f64>,
    smooth_root: bool,
) -> anyhow::Result<(Motion, FootIkReport)> {
    let height = match height {
        Some(h) => h,
        None => profile.height(motion.skeleton())?,
    };
    Ok(foot_ik(motion, profile, &FootIkOptions { height, smooth_root })?)
}

/// One line: contacts, skating before → after, residual.
pub fn summary(report: &FootIkReport, before: &Skating, after: &Skating) -> String {
    let contact: Vec<String> = report
        .joints
        .iter()
        .zip(report.contact_frames)
        .map(|(n, c)| format!("{n} {:.0}%", 100.0 * c as f64 / report.frames.max(1) as f64))
        .collect();
    format!(
        "foot skating {:.2} → {:.2} cm/s; contact {}; largest miss {:.2} cm{}",
        before.speed,
        after.speed,
        contact.join(", "),
        report.max_residual,
        if report.smoothed_root { "; root smoothed" } else { "" }
    )
}

pub fn run(args: &IkArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let file = read_bvh(&args.input, &ReadOptions::default())?;
    let motion = &file.motion;
    let profile = ctx
        .choose_profile(args.profile.as_deref(), motion.skeleton(), true)?
        .context("a profile is needed to find the feet")?;
    let (fixed, report) = apply(motion, &profile, args.height, args.smooth_root)
        .with_context(|| format!("{} (profile '{}')", args.input.display(), profile.name))?;
    let options = WriteOptions { units: file.units, ..WriteOptions::default() };
    write_bvh(&args.output, &fixed, &options)?;
    if !ctx.quiet {
        println!(
            "{} → {}: {} frames; {}",
            args.input.display(),
            args.output.display(),
            fixed.frames(),
            summary(&report, &skating(motion), &skating(&fixed))
        );
    }
    Ok(ExitCode::SUCCESS)
}
