//! `unigesture bvh …`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use rayon::prelude::*;
use serde::Serialize;
use ug_motion::Units;
use ug_motion::bvh::Channel;
use ug_motion::ops::{self, RetargetOptions, UnifyReport};
use ug_motion::{BvhFile, ChannelLayout, Motion, Profile, ReadOptions, WriteOptions, read_bvh, write_bvh};

use super::{Context, Found, abbreviate, collect_bvh};

#[derive(Debug, Subcommand)]
pub enum BvhCommand {
    /// Print joints, channels, frames, rate, duration, units, height and matching profile of BVH
    /// files. Folders are searched for *.bvh; every failing file is reported and the exit status
    /// is non-zero if any failed.
    Info(InfoArgs),
    /// Convert a BVH file (or a folder of them): keep a profile's joints, unify the rest pose,
    /// resample, change units or channel layout.
    Convert(ConvertArgs),
    /// Retarget a motion onto another skeleton by joint names (the classical baseline): rest
    /// poses are unified, local rotations copied with rest-pose alignment, and the root
    /// translation scaled by the height ratio.
    RetargetClassic(RetargetArgs),
    /// Print world joint positions (cm) of chosen frames as JSON, computed by forward kinematics.
    Positions(PositionsArgs),
}

/// Length unit of an input file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnitsIn {
    /// Guess from the rest pose's size (under 10 units tall: metres; over 1000: millimetres).
    Auto,
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
}

impl UnitsIn {
    pub fn units(self) -> Option<Units> {
        match self {
            UnitsIn::Auto => None,
            other => Some(UnitsOut::from(other).units()),
        }
    }
}

/// Length unit of an output file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnitsOut {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
}

impl From<UnitsIn> for UnitsOut {
    fn from(u: UnitsIn) -> Self {
        match u {
            UnitsIn::Mm => UnitsOut::Mm,
            UnitsIn::M => UnitsOut::M,
            UnitsIn::In => UnitsOut::In,
            UnitsIn::Cm | UnitsIn::Auto => UnitsOut::Cm,
        }
    }
}

impl UnitsOut {
    pub fn units(self) -> Units {
        match self {
            UnitsOut::Mm => Units::Millimeters,
            UnitsOut::Cm => Units::Centimeters,
            UnitsOut::M => Units::Meters,
            UnitsOut::In => Units::Inches,
        }
    }
}

/// Channel layout of written files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// Keep each joint's Euler order from the input.
    Preserve,
    /// XYZ rotation channels everywhere, position channels on the root.
    Standard,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// BVH files or folders to inspect.
    #[arg(required = true, value_name = "PATH")]
    pub paths: Vec<PathBuf>,
    /// Print one JSON array instead of text.
    #[arg(long)]
    pub json: bool,
    /// List every joint with its parent, channels and offset.
    #[arg(long)]
    pub joints: bool,
    /// Length unit of the files.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units: UnitsIn,
}

#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input BVH file, or a folder (searched recursively for *.bvh).
    pub input: PathBuf,
    /// Output BVH file, or a folder when the input is a folder.
    pub output: PathBuf,
    /// Resample to this rate (integer ratios such as 60 → 30 keep every k-th frame).
    #[arg(long, value_name = "FPS")]
    pub fps: Option<f64>,
    /// Keep only this profile's joints, in its order (a name such as zeggs, or a .toml path).
    #[arg(long, value_name = "NAME|FILE")]
    pub profile: Option<String>,
    /// Unify the rest pose: T-pose, facing +z, feet on y = 0, root re-centred. Uses --profile, or
    /// the profile that matches the file.
    #[arg(long)]
    pub unify: bool,
    /// Length unit of the input.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units_in: UnitsIn,
    /// Length unit of the output.
    #[arg(long, value_enum, default_value_t = UnitsOut::Cm)]
    pub units_out: UnitsOut,
    /// Channel layout of the output.
    #[arg(long, value_enum, default_value_t = Layout::Preserve)]
    pub layout: Layout,
}

#[derive(Debug, Args)]
pub struct RetargetArgs {
    /// The motion to retarget.
    pub input: PathBuf,
    /// The target skeleton: a BVH file whose rest pose is used, or a profile (name or .toml)
    /// whose joints the input contains.
    #[arg(long, value_name = "PROFILE_OR_BVH")]
    pub to: String,
    /// Where to write the result.
    pub output: PathBuf,
    /// Profile of the input (default: the one that matches it).
    #[arg(long, value_name = "NAME|FILE")]
    pub source_profile: Option<String>,
    /// Profile of the target BVH (default: the one that matches it).
    #[arg(long, value_name = "NAME|FILE")]
    pub target_profile: Option<String>,
    /// Length unit of the input files.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units_in: UnitsIn,
    /// Length unit of the output.
    #[arg(long, value_enum, default_value_t = UnitsOut::Cm)]
    pub units_out: UnitsOut,
}

#[derive(Debug, Args)]
pub struct PositionsArgs {
    /// The BVH file.
    pub file: PathBuf,
    /// 0-based frames to print (default: the first, middle and last).
    #[arg(long, value_delimiter = ',', value_name = "N,N,…")]
    pub frames: Vec<usize>,
    /// Length unit of the file.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units: UnitsIn,
}

pub fn run(cmd: BvhCommand, ctx: &Context) -> anyhow::Result<ExitCode> {
    match cmd {
        BvhCommand::Info(args) => info(&args, ctx),
        BvhCommand::Convert(args) => convert(&args, ctx),
        BvhCommand::RetargetClassic(args) => retarget(&args, ctx),
        BvhCommand::Positions(args) => positions(&args),
    }
}

fn read(path: &Path, options: &ReadOptions) -> anyhow::Result<BvhFile> {
    Ok(read_bvh(path, options)?)
}

// ---------------------------------------------------------------------------------------------
// info

#[derive(Serialize)]
struct Info {
    path: PathBuf,
    joints: usize,
    end_sites: usize,
    root: String,
    channels: usize,
    channel_groups: Vec<ChannelGroup>,
    frames: usize,
    fps: f64,
    frame_time: f64,
    duration_s: f64,
    units: String,
    units_detected: bool,
    /// The file's up axis (the motion is reported y up whichever it is).
    up: &'static str,
    up_detected: bool,
    rest_extent_cm: f64,
    profile: Option<ProfileMatch>,
    closest_profile: Option<ClosestProfile>,
    #[serde(skip_serializing_if = "Option::is_none")]
    joint_list: Option<Vec<JointInfo>>,
}

#[derive(Serialize)]
struct ChannelGroup {
    joints: usize,
    channels: Vec<&'static str>,
}

#[derive(Serialize)]
struct ProfileMatch {
    name: String,
    height_cm: f64,
    kept_joints: usize,
    /// Arm elevation after unification, or why the rest pose cannot be unified.
    arm_elevation_degrees: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    unify_error: Option<String>,
}

#[derive(Serialize)]
struct ClosestProfile {
    name: String,
    missing: Vec<String>,
}

#[derive(Serialize)]
struct JointInfo {
    name: String,
    parent: Option<String>,
    channels: Vec<&'static str>,
    offset_cm: [f64; 3],
}

fn info(args: &InfoArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let files = collect_bvh(&args.paths)?;
    let options = ReadOptions { units: args.units.units(), ..ReadOptions::default() };
    let results: Vec<anyhow::Result<Info>> =
        files.par_iter().map(|f| info_of(&f.path, &options, args.joints, ctx)).collect();
    let failed = results.iter().filter(|r| r.is_err()).count();
    if args.json {
        let values: Vec<serde_json::Value> = results
            .iter()
            .zip(&files)
            .map(|(r, f)| match r {
                Ok(info) => serde_json::to_value(info).unwrap_or_default(),
                Err(e) => serde_json::json!({ "path": f.path, "error": format!("{e:#}") }),
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&values)?);
    } else {
        for (i, r) in results.iter().enumerate() {
            match r {
                Ok(info) => print_info(info, i > 0),
                Err(e) => eprintln!("error: {e:#}"),
            }
        }
    }
    Ok(finish(failed, files.len(), ctx))
}

/// Exit status for a batch: failure if any file failed, with a summary line.
fn finish(failed: usize, total: usize, ctx: &Context) -> ExitCode {
    if failed == 0 {
        return ExitCode::SUCCESS;
    }
    if total > 1 && !ctx.quiet {
        eprintln!("{failed} of {total} files failed");
    }
    ExitCode::FAILURE
}

fn channel_names(chs: &[Channel]) -> Vec<&'static str> {
    chs.iter().map(|c| c.name()).collect()
}

fn info_of(path: &Path, options: &ReadOptions, list_joints: bool, ctx: &Context) -> anyhow::Result<Info> {
    let file = read(path, options)?;
    let m = &file.motion;
    let s = m.skeleton();
    let mut channel_groups: Vec<ChannelGroup> = Vec::new();
    for chs in &file.channels {
        let names = channel_names(chs);
        match channel_groups.iter_mut().find(|g| g.channels == names) {
            Some(g) => g.joints += 1,
            None => channel_groups.push(ChannelGroup { joints: 1, channels: names }),
        }
    }
    let profile = match ctx.profiles.matching(s).first() {
        Some(p) => Some(profile_match(m, p)?),
        None => None,
    };
    let closest_profile = match profile {
        Some(_) => None,
        None => ctx.closest(s).map(|(name, missing)| ClosestProfile { name, missing }),
    };
    let joint_list = list_joints.then(|| {
        s.joints()
            .iter()
            .zip(&file.channels)
            .map(|(j, chs)| JointInfo {
                name: j.name.clone(),
                parent: j.parent.map(|p| s.name(p).to_string()),
                channels: channel_names(chs),
                offset_cm: [j.offset.x, j.offset.y, j.offset.z],
            })
            .collect()
    });
    Ok(Info {
        path: path.to_path_buf(),
        joints: s.len(),
        end_sites: s.joints().iter().map(|j| j.end_sites.len()).sum(),
        root: s.name(0).to_string(),
        channels: file.channel_count(),
        channel_groups,
        frames: m.frames(),
        fps: m.fps(),
        frame_time: m.frame_time(),
        duration_s: m.duration(),
        units: file.units.to_string(),
        units_detected: file.units_detected,
        up: file.up.name(),
        up_detected: file.up_detected,
        rest_extent_cm: s.rest_extent(),
        profile,
        closest_profile,
        joint_list,
    })
}

fn profile_match(m: &Motion, profile: &Profile) -> anyhow::Result<ProfileMatch> {
    let kept = ops::apply_profile(m, profile)?;
    let (arm_elevation_degrees, unify_error) = match ops::unify(&kept, profile) {
        Ok((_, report)) => (Some(report.arm_elevation_degrees), None),
        Err(e) => (None, Some(e.to_string())),
    };
    Ok(ProfileMatch {
        name: profile.name.clone(),
        height_cm: profile.height(kept.skeleton())?,
        kept_joints: kept.joints(),
        arm_elevation_degrees,
        unify_error,
    })
}

fn print_info(info: &Info, gap: bool) {
    if gap {
        println!();
    }
    println!("{}", info.path.display());
    println!("  joints     {} (+ {} End Sites), root '{}'", info.joints, info.end_sites, info.root);
    let groups: Vec<String> = info
        .channel_groups
        .iter()
        .map(|g| {
            format!(
                "{} on {} joint{} ({})",
                g.channels.len(),
                g.joints,
                if g.joints == 1 { "" } else { "s" },
                g.channels.join(" ")
            )
        })
        .collect();
    println!("  channels   {}: {}", info.channels, groups.join("; "));
    println!(
        "  frames     {} at {:.3} fps (frame time {:.8} s), {:.2} s",
        info.frames, info.fps, info.frame_time, info.duration_s
    );
    let how = if info.units_detected { "detected from the rest pose" } else { "given" };
    println!("  units      {} ({how}); rest pose spans {:.1} cm", info.units, info.rest_extent_cm);
    let how = if info.up_detected { "detected from the rest pose" } else { "given" };
    let turned = if info.up == "z" { "; read turned to y up" } else { "" };
    println!("  up axis    {} ({how}{turned})", info.up);
    match (&info.profile, &info.closest_profile) {
        (Some(p), _) => {
            println!("  profile    {} ({} joints kept), height {:.2} cm", p.name, p.kept_joints, p.height_cm);
            match (p.arm_elevation_degrees, &p.unify_error) {
                (Some([l, r]), _) => {
                    let pose = if l.abs() < 15.0 && r.abs() < 15.0 { "T-pose" } else { "not a T-pose" };
                    println!("  rest pose  after unification: {pose} (arms {l:+.1}° and {r:+.1}° from horizontal)");
                }
                (None, Some(e)) => println!("  rest pose  cannot be unified: {e}"),
                (None, None) => {}
            }
        }
        (None, Some(c)) => println!("  profile    none (closest: '{}', lacking {})", c.name, abbreviate(&c.missing, 5)),
        (None, None) => println!("  profile    none"),
    }
    if let Some(list) = &info.joint_list {
        for j in list {
            let [x, y, z] = j.offset_cm;
            let parent = j.parent.as_deref().unwrap_or("-");
            println!(
                "    {:<28} parent {:<24} offset ({x:9.4}, {y:9.4}, {z:9.4})  {}",
                j.name,
                parent,
                j.channels.join(" ")
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// convert

fn convert(args: &ConvertArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    if let Some(fps) = args.fps {
        anyhow::ensure!(fps.is_finite() && fps > 0.0, "--fps must be a positive number, not {fps}");
    }
    if !args.input.is_dir() {
        let summary = convert_one(&args.input, &args.output, args, ctx)?;
        if !ctx.quiet {
            println!("{}", summary);
        }
        return Ok(ExitCode::SUCCESS);
    }
    anyhow::ensure!(
        !args.output.is_file(),
        "{}: the input is a folder, so the output must be a folder too",
        args.output.display()
    );
    let files = collect_bvh(std::slice::from_ref(&args.input))?;
    let bar = ctx.progress(files.len(), "converting");
    let results: Vec<anyhow::Result<String>> = files
        .par_iter()
        .map(|f: &Found| {
            let out = args.output.join(&f.relative);
            let r = out
                .parent()
                .map_or(Ok(()), std::fs::create_dir_all)
                .with_context(|| format!("creating the folder of {}", out.display()))
                .and_then(|()| convert_one(&f.path, &out, args, ctx));
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let failed = results.iter().filter(|r| r.is_err()).count();
    for r in &results {
        if let Err(e) = r {
            eprintln!("error: {e:#}");
        }
    }
    if !ctx.quiet {
        println!("converted {} of {} files into {}", files.len() - failed, files.len(), args.output.display());
    }
    Ok(finish(failed, files.len(), ctx))
}

fn convert_one(input: &Path, output: &Path, args: &ConvertArgs, ctx: &Context) -> anyhow::Result<String> {
    if output.exists() && same_file(input, output) {
        anyhow::bail!("{}: the output would overwrite the input; choose another path", output.display());
    }
    let file = read(input, &ReadOptions { units: args.units_in.units(), ..ReadOptions::default() })?;
    let profile = ctx
        .choose_profile(args.profile.as_deref(), file.motion.skeleton(), args.unify)
        .with_context(|| input.display().to_string())?;
    let (mut motion, mut notes) = (file.motion, Vec::new());
    if let Some(p) = &profile {
        let (m, mut n) = prepare(&motion, p, args.unify).with_context(|| input.display().to_string())?;
        motion = m;
        notes.append(&mut n);
    }
    if let Some(fps) = args.fps {
        motion = ops::resample(&motion, fps)?;
    }
    let layout = match args.layout {
        Layout::Preserve => ChannelLayout::Preserve,
        Layout::Standard => ChannelLayout::Standard,
    };
    write_bvh(output, &motion, &WriteOptions { units: args.units_out.units(), layout, ..Default::default() })?;
    let mut summary = format!(
        "{} → {}: {} joints, {} frames at {:.3} fps ({:.2} s)",
        input.display(),
        output.display(),
        motion.joints(),
        motion.frames(),
        motion.fps(),
        motion.duration()
    );
    for n in notes {
        summary.push_str("; ");
        summary.push_str(&n);
    }
    Ok(summary)
}

/// Keeps the profile's joints and optionally unifies the rest pose; returns notes for the user.
fn prepare(motion: &Motion, profile: &Profile, unify: bool) -> anyhow::Result<(Motion, Vec<String>)> {
    let kept = ops::apply_profile(motion, profile)?;
    let mut notes = vec![format!("profile '{}' ({} joints kept)", profile.name, kept.joints())];
    if !unify {
        return Ok((kept, notes));
    }
    let (unified, report) = ops::unify(&kept, profile)?;
    notes.push(describe_unify(&report));
    Ok((unified, notes))
}

fn describe_unify(r: &UnifyReport) -> String {
    let turns: Vec<String> =
        r.t_pose_degrees.iter().filter(|(_, d)| *d != 0.0).map(|(j, d)| format!("{j} {d:+.0}°")).collect();
    let t_pose =
        if turns.is_empty() { "already a T-pose".to_string() } else { format!("T-pose by {}", turns.join(", ")) };
    format!(
        "unified: {t_pose}, heading {:+.0}°, hip height {:.2} cm, root re-centred by ({:.2}, {:.2}) cm",
        r.heading_degrees, r.hip_height, r.recentred_by.x, r.recentred_by.z
    )
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

// ---------------------------------------------------------------------------------------------
// retarget-classic

/// The target of `bvh retarget --to`: a BVH file of the target skeleton, or a profile (the
/// input's own body when it has the profile's joints, else the profile's rest skeleton).
fn retarget_target(
    args: &RetargetArgs,
    ctx: &Context,
    source_file: &ug_motion::BvhFile,
    source: &Motion,
) -> anyhow::Result<(Motion, ug_motion::Profile)> {
    let options = ReadOptions { units: args.units_in.units(), ..ReadOptions::default() };
    let target_path = Path::new(&args.to);
    if target_path.is_file() && !args.to.ends_with(".toml") {
        let file = read(target_path, &options)?;
        let profile = ctx
            .choose_profile(args.target_profile.as_deref(), file.motion.skeleton(), true)?
            .context("a target profile is required")?;
        let (m, _) = prepare(&file.motion, &profile, true).with_context(|| args.to.clone())?;
        return Ok((m, profile));
    }
    let profile = ctx.profiles.resolve(&args.to)?;
    let skeleton_source = source_file.motion.skeleton();
    let m = if profile.missing_joints(skeleton_source).is_empty() {
        // The input has the profile's joints: the target is the input's own body.
        prepare(&source_file.motion, &profile, true)?.0
    } else if let Some(rest) = profile.rest_skeleton() {
        let order = profile.rest.as_ref().map_or(ug_motion::RotationOrder::Zyx, |r| r.rotation_order);
        Motion::new(
            rest,
            vec![order; profile.joints.len()],
            source.frame_time(),
            Vec::new(),
            vec![None; profile.joints.len()],
        )?
    } else {
        anyhow::bail!(
            "profile '{}' has no [rest] skeleton and {} lacks its joints {}; pass a BVH file of the target skeleton to --to",
            profile.name,
            args.input.display(),
            abbreviate(&profile.missing_joints(skeleton_source), 5)
        );
    };
    Ok((m, profile))
}

fn retarget(args: &RetargetArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let options = ReadOptions { units: args.units_in.units(), ..ReadOptions::default() };
    let source_file = read(&args.input, &options)?;
    let source_profile = ctx
        .choose_profile(args.source_profile.as_deref(), source_file.motion.skeleton(), true)?
        .context("a source profile is required")?;
    let (source, _) =
        prepare(&source_file.motion, &source_profile, true).with_context(|| args.input.display().to_string())?;
    let (target, target_profile) = retarget_target(args, ctx, &source_file, &source)?;
    let (h_source, h_target) = (source_profile.height(source.skeleton())?, target_profile.height(target.skeleton())?);
    let scale = h_target / h_source;
    let opts = RetargetOptions { root_scale: scale, rotation_orders: Some(target.rotation_orders().to_vec()) };
    let out = ops::retarget_classic(&source, target.skeleton(), &opts)?;
    write_bvh(&args.output, &out, &WriteOptions { units: args.units_out.units(), ..Default::default() })?;
    if !ctx.quiet {
        let unmatched: Vec<String> = (1..out.joints())
            .map(|j| out.skeleton().name(j))
            .filter(|n| source.skeleton().find(n).is_none())
            .map(str::to_string)
            .collect();
        println!(
            "{} → {}: {} frames from '{}' (height {h_source:.2} cm) to '{}' (height {h_target:.2} cm), root translation ×{scale:.4}",
            args.input.display(),
            args.output.display(),
            out.frames(),
            source_profile.name,
            target_profile.name,
        );
        if !unmatched.is_empty() {
            println!(
                "  target joints without a source joint of the same name keep their rest rotation: {}",
                abbreviate(&unmatched, 8)
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------------
// positions

fn positions(args: &PositionsArgs) -> anyhow::Result<ExitCode> {
    let file = read(&args.file, &ReadOptions { units: args.units.units(), ..ReadOptions::default() })?;
    let m = &file.motion;
    anyhow::ensure!(m.frames() > 0, "{}: the file has no frames", args.file.display());
    let frames = if args.frames.is_empty() { vec![0, m.frames() / 2, m.frames() - 1] } else { args.frames.clone() };
    if let Some(bad) = frames.iter().find(|&&f| f >= m.frames()) {
        anyhow::bail!("frame {bad} is out of range: the file has {} frames (0 to {})", m.frames(), m.frames() - 1);
    }
    let fk = m.fk();
    let joints: Vec<&str> = m.skeleton().joints().iter().map(|j| j.name.as_str()).collect();
    let rows: Vec<serde_json::Value> = frames
        .iter()
        .map(|&f| {
            let p: Vec<[f64; 3]> = fk.frame_positions(f).iter().map(|v| [v.x, v.y, v.z]).collect();
            serde_json::json!({ "frame": f, "positions_cm": p })
        })
        .collect();
    let out = serde_json::json!({ "file": args.file, "joints": joints, "frames": rows });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}
