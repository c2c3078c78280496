//! The BVH writer. Output follows the layout Blender's importer expects: one keyword per line,
//! `OFFSET` then `CHANNELS` right after each joint's opening brace, an `End Site` on every leaf.

use std::io::Write;
use std::path::Path;

use super::BvhError;
use crate::fsutil::write_atomic;
use crate::motion::Motion;
use crate::rotation::{RotationOrder, quat_to_euler, unwrap_degrees};
use crate::units::Units;

/// Which channels each joint is written with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ChannelLayout {
    /// Each joint keeps its Euler order; joints with animated translation get position channels.
    #[default]
    Preserve,
    /// `Xposition Yposition Zposition Xrotation Yrotation Zrotation` on the root and
    /// `Xrotation Yrotation Zrotation` elsewhere (position channels too where translation is
    /// animated).
    Standard,
}

/// How to write a BVH file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WriteOptions {
    /// Length unit of the output (the motion is held in centimetres).
    pub units: Units,
    /// Channel layout.
    pub layout: ChannelLayout,
    /// Decimals of every value (the frame time gets two more).
    pub decimals: usize,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions { units: Units::Centimeters, layout: ChannelLayout::Preserve, decimals: 6 }
    }
}

/// Writes `motion` to `path` atomically (a temporary file in the same folder, then a rename), so
/// an interrupted write never leaves a partial file.
pub fn write_bvh(path: impl AsRef<Path>, motion: &Motion, options: &WriteOptions) -> Result<(), BvhError> {
    let path = path.as_ref();
    write_atomic(path, |w| write_bvh_to(w, motion, options))
        .map_err(|source| BvhError::Io { path: path.into(), source })
}

struct Plan {
    /// Joints in depth-first file order.
    order: Vec<usize>,
    translated: Vec<bool>,
    rotation_orders: Vec<RotationOrder>,
}

fn plan(motion: &Motion, layout: ChannelLayout) -> Plan {
    let children = motion.skeleton().children();
    let mut order = Vec::with_capacity(motion.joints());
    let mut stack = vec![0usize];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend(children[j].iter().rev());
    }
    let translated = (0..motion.joints())
        .map(|j| motion.translation_track(j).is_some() || (layout == ChannelLayout::Standard && j == 0))
        .collect();
    let rotation_orders = match layout {
        ChannelLayout::Preserve => motion.rotation_orders().to_vec(),
        ChannelLayout::Standard => vec![RotationOrder::Xyz; motion.joints()],
    };
    Plan { order, translated, rotation_orders }
}

/// Writes `motion` as BVH text to any writer.
pub fn write_bvh_to(w: &mut dyn Write, motion: &Motion, options: &WriteOptions) -> std::io::Result<()> {
    let plan = plan(motion, options.layout);
    let scale = 1.0 / options.units.to_cm();
    let d = options.decimals;
    write_hierarchy(w, motion, &plan, scale, d)?;
    writeln!(w, "MOTION")?;
    writeln!(w, "Frames: {}", motion.frames())?;
    writeln!(w, "Frame Time: {:.*}", d + 2, motion.frame_time())?;
    // Euler angles of every written joint in every frame (in parallel), made continuous along
    // each joint's curve (in order), then the frame lines formatted in parallel chunks.
    use rayon::prelude::*;
    let joints = &plan.order;
    let n = joints.len();
    let mut angles = vec![[0.0; 3]; motion.frames() * n];
    angles.par_chunks_mut(n.max(1)).enumerate().for_each(|(f, row)| {
        for (slot, &j) in row.iter_mut().zip(joints) {
            *slot = quat_to_euler(plan.rotation_orders[j], &motion.rotation(f, j));
        }
    });
    let mut previous = vec![[0.0; 3]; n];
    for row in angles.chunks_mut(n.max(1)) {
        for (a, p) in row.iter_mut().zip(previous.iter_mut()) {
            *a = unwrap_degrees(*a, *p);
            *p = *a;
        }
    }
    const FRAMES_PER_TASK: usize = 64;
    let chunks: Vec<Vec<u8>> = (0..motion.frames().div_ceil(FRAMES_PER_TASK))
        .into_par_iter()
        .map(|task| {
            let mut text = Vec::new();
            for f in task * FRAMES_PER_TASK..((task + 1) * FRAMES_PER_TASK).min(motion.frames()) {
                frame_line(&mut text, motion, f, &plan, &angles[f * n..(f + 1) * n], scale, d);
            }
            text
        })
        .collect();
    for chunk in chunks {
        w.write_all(&chunk)?;
    }
    Ok(())
}

/// Appends frame `f`'s line: each written joint's position channels (where it has them) and
/// its Euler `angles`.
fn frame_line(text: &mut Vec<u8>, motion: &Motion, f: usize, plan: &Plan, angles: &[[f64; 3]], scale: f64, d: usize) {
    for (k, &j) in plan.order.iter().enumerate() {
        if plan.translated[j] {
            let t = motion.translation(f, j) * scale;
            for v in [t.x, t.y, t.z] {
                push_fixed(text, v, d);
                text.push(b' ');
            }
        }
        for v in angles[k] {
            push_fixed(text, v, d);
            text.push(b' ');
        }
    }
    text.pop();
    text.push(b'\n');
}

/// A BVH file written while its motion is still being made: [`BvhStream::append`] takes
/// frames as they come (kept in an unnamed temporary file beside the output, not in memory,
/// which a killed process leaves nothing of) and
/// [`BvhStream::finish`] writes the whole file atomically, its header counting the frames.
/// Every piece must have the skeleton, rotation orders and translated joints of the first.
pub struct BvhStream {
    path: std::path::PathBuf,
    frames_file: std::fs::File,
    options: WriteOptions,
    header: Vec<u8>,
    plan: Option<Plan>,
    previous: Vec<[f64; 3]>,
    frames: usize,
    frame_time: f64,
}

impl BvhStream {
    /// A stream to `path` (nothing is written there until [`BvhStream::finish`]).
    pub fn new(path: impl AsRef<Path>, options: WriteOptions) -> Result<BvhStream, BvhError> {
        let path = path.as_ref().to_path_buf();
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => std::path::PathBuf::from("."),
        };
        let frames_file = tempfile::tempfile_in(&dir).map_err(|source| BvhError::Io { path: path.clone(), source })?;
        Ok(BvhStream {
            path,
            frames_file,
            options,
            header: Vec::new(),
            plan: None,
            previous: Vec::new(),
            frames: 0,
            frame_time: 1.0 / 30.0,
        })
    }

    /// Appends the frames of `motion`.
    pub fn append(&mut self, motion: &Motion) -> Result<(), BvhError> {
        let io = |source| BvhError::Io { path: self.path.clone(), source };
        let scale = 1.0 / self.options.units.to_cm();
        let d = self.options.decimals;
        if self.plan.is_none() {
            let plan = plan(motion, self.options.layout);
            write_hierarchy(&mut self.header, motion, &plan, scale, d).map_err(io)?;
            self.previous = vec![[0.0; 3]; plan.order.len()];
            self.frame_time = motion.frame_time();
            self.plan = Some(plan);
        }
        let Some(plan) = &self.plan else { return Ok(()) };
        let mut text = Vec::new();
        for f in 0..motion.frames() {
            let angles: Vec<[f64; 3]> = plan
                .order
                .iter()
                .zip(self.previous.iter_mut())
                .map(|(&j, p)| {
                    let a = unwrap_degrees(quat_to_euler(plan.rotation_orders[j], &motion.rotation(f, j)), *p);
                    *p = a;
                    a
                })
                .collect();
            frame_line(&mut text, motion, f, plan, &angles, scale, d);
        }
        self.frames += motion.frames();
        self.frames_file.write_all(&text).map_err(io)
    }

    /// Frames appended so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Writes the file: the hierarchy, the frame count and every frame appended.
    pub fn finish(self) -> Result<(), BvhError> {
        use std::io::Seek;
        let io = |source| BvhError::Io { path: self.path.clone(), source };
        let mut frames = &self.frames_file;
        frames.flush().map_err(io)?;
        frames.seek(std::io::SeekFrom::Start(0)).map_err(io)?;
        let d = self.options.decimals;
        write_atomic(&self.path, |w| {
            w.write_all(&self.header)?;
            writeln!(w, "MOTION")?;
            writeln!(w, "Frames: {}", self.frames)?;
            writeln!(w, "Frame Time: {:.*}", d + 2, self.frame_time)?;
            std::io::copy(&mut frames, w).map(|_| ())
        })
        .map_err(io)
    }
}

fn write_hierarchy(w: &mut dyn Write, motion: &Motion, plan: &Plan, scale: f64, d: usize) -> std::io::Result<()> {
    let skeleton = motion.skeleton();
    let children = skeleton.children();
    let depth = |mut j: usize| {
        let mut n = 0;
        while let Some(p) = skeleton.parent(j) {
            n += 1;
            j = p;
        }
        n
    };
    writeln!(w, "HIERARCHY")?;
    for (k, &j) in plan.order.iter().enumerate() {
        let joint = skeleton.joint(j);
        let level = depth(j);
        let pad = "\t".repeat(level);
        let keyword = if level == 0 { "ROOT" } else { "JOINT" };
        let o = joint.offset * scale;
        writeln!(w, "{pad}{keyword} {}", joint.name)?;
        writeln!(w, "{pad}{{")?;
        writeln!(w, "{pad}\tOFFSET {:.*} {:.*} {:.*}", d, o.x, d, o.y, d, o.z)?;
        let mut names: Vec<String> = Vec::with_capacity(6);
        if plan.translated[j] {
            names.extend(["Xposition", "Yposition", "Zposition"].map(String::from));
        }
        names.extend(plan.rotation_orders[j].axes().map(|a| format!("{}rotation", a.letter())));
        writeln!(w, "{pad}\tCHANNELS {} {}", names.len(), names.join(" "))?;
        let sites: Vec<_> = if joint.end_sites.is_empty() && children[j].is_empty() {
            vec![nalgebra::Vector3::zeros()]
        } else {
            joint.end_sites.iter().map(|e| e * scale).collect()
        };
        for e in sites {
            writeln!(w, "{pad}\tEnd Site\n{pad}\t{{")?;
            writeln!(w, "{pad}\t\tOFFSET {:.*} {:.*} {:.*}", d, e.x, d, e.y, d, e.z)?;
            writeln!(w, "{pad}\t}}")?;
        }
        // Close this joint and every ancestor whose subtree ends here.
        let next_level = plan.order.get(k + 1).map_or(0, |&n| depth(n));
        for l in (next_level..=level).rev() {
            writeln!(w, "{}}}", "\t".repeat(l))?;
        }
    }
    Ok(())
}

/// Appends `v` with `d` decimals exactly as `format!("{v:.d$}")` writes it. Most values take an
/// integer path (v·10^d rounded, its digits written out); a value whose rounding the scaled
/// product cannot decide (within its rounding error of a tie), a large one, or a non-finite
/// one goes through `std::fmt`.
pub(crate) fn push_fixed(out: &mut Vec<u8>, v: f64, d: usize) {
    const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
    let fallback = |out: &mut Vec<u8>| {
        use std::io::Write as _;
        let _ = write!(out, "{v:.d$}");
    };
    if d >= POW10.len() || !v.is_finite() || v.abs() >= 1e9 {
        return fallback(out);
    }
    let scaled = v.abs() * POW10[d];
    // scaled < 10¹⁸, so the truncation is the floor; above 2⁵³ scaled is an integer already and
    // the difference is exactly 0.
    let floor = scaled as u64;
    let frac = scaled - floor as f64;
    // The product is within half an ulp of v·10^d; keep well clear of a tie.
    if (frac - 0.5).abs() <= scaled * 1e-15 + 1e-300 {
        return fallback(out);
    }
    let n = floor + u64::from(frac > 0.5);
    // Digits right to left into one buffer, two at a time: the fraction's d (zero-padded), the
    // point, then the integer part (at least one digit) and the sign.
    let mut buf = [b'0'; 32];
    let mut i = buf.len();
    let unit = 10u64.pow(d as u32);
    let (int, fraction) = (n / unit, n % unit);
    if d > 0 {
        let start = i - d;
        write_digits(&mut buf[..i], fraction);
        i = start - 1;
        buf[i] = b'.';
    }
    i -= write_digits(&mut buf[..i], int).max(1);
    if v.is_sign_negative() {
        i -= 1;
        buf[i] = b'-';
    }
    out.extend_from_slice(&buf[i..]);
}

/// Writes the decimal digits of `n` right-aligned at the end of `buf` (which must hold them and
/// is left as it was above them), two at a time; returns how many were written (0 for 0).
fn write_digits(buf: &mut [u8], mut n: u64) -> usize {
    const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
        2021222324252627282930313233343536373839\
        4041424344454647484950515253545556575859\
        6061626364656667686970717273747576777879\
        8081828384858687888990919293949596979899";
    let mut i = buf.len();
    while n >= 100 {
        let p = (n % 100) as usize * 2;
        n /= 100;
        i -= 2;
        buf[i..i + 2].copy_from_slice(&PAIRS[p..p + 2]);
    }
    if n >= 10 {
        let p = n as usize * 2;
        i -= 2;
        buf[i..i + 2].copy_from_slice(&PAIRS[p..p + 2]);
    } else if n > 0 {
        i -= 1;
        buf[i] = b'0' + n as u8;
    }
    buf.len() - i
}

#[cfg(test)]
mod tests {
    use super::push_fixed;
    use proptest::prelude::*;

    proptest! {
        /// Any finite value, of any magnitude, and values a hair from a rounding tie.
        #[test]
        fn fixed_is_std_formatting(x in any::<f64>(), m in -1e6f64..1e6, k in -1_000_000i64..1_000_000, d in 0usize..10) {
            let tie = (k as f64 + 0.5) / 10f64.powi(d as i32);
            for v in [x, m, tie, tie.next_up(), tie.next_down(), m / 1e7] {
                prop_assert_eq!(fixed(v, d), format!("{v:.d$}"));
            }
        }
    }

    fn fixed(v: f64, d: usize) -> String {
        let mut s = Vec::new();
        push_fixed(&mut s, v, d);
        String::from_utf8(s).expect("ASCII")
    }

    #[test]
    fn fixed_matches_std_formatting() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.5,
            0.5,
            2.5,
            0.125,
            0.0000004,
            -0.0000004,
            0.0000005,
            123.4567895,
            1e9,
            -1e12,
            f64::NAN,
            f64::INFINITY,
            1e-300,
        ] {
            for d in [0, 1, 2, 6, 8, 9, 12] {
                assert_eq!(fixed(v, d), format!("{v:.d$}"), "{v} with {d} decimals");
            }
        }
    }
}
