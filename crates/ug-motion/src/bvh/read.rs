//! The BVH reader.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::lexer::{Lexer, Token};
use super::{BvhError, Channel, ParseErrorKind};
use crate::motion::Motion;
use crate::rotation::{Axis, Quat, RotationOrder, Vec3};
use crate::skeleton::{Joint, Skeleton};
use crate::units::Units;
use crate::up::UpAxis;

/// How to read a BVH file.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// The file's length unit; `None` guesses it from the rest pose's size ([`Units::detect`]).
    pub units: Option<Units>,
    /// The file's up axis; `None` takes the process default ([`crate::up::set_default_up`]) or
    /// else guesses it from the rest pose ([`UpAxis::detect`]). A z-up file is turned to y up.
    pub up: Option<UpAxis>,
}

/// A BVH file as read: the motion (converted to centimetres) and what the file declared.
#[derive(Clone, Debug)]
pub struct BvhFile {
    /// The animation, in centimetres.
    pub motion: Motion,
    /// The channels of each joint, in the order the file lists them.
    pub channels: Vec<Vec<Channel>>,
    /// The unit the file is written in.
    pub units: Units,
    /// Whether `units` was guessed rather than given.
    pub units_detected: bool,
    /// The up axis the file is written with (the motion is y up whichever it is).
    pub up: UpAxis,
    /// Whether `up` was guessed rather than given.
    pub up_detected: bool,
}

impl BvhFile {
    /// Total number of channels (values per frame line).
    pub fn channel_count(&self) -> usize {
        self.channels.iter().map(Vec::len).sum()
    }
}

/// Reads and parses a BVH file.
pub fn read_bvh(path: impl AsRef<Path>, options: &ReadOptions) -> Result<BvhFile, BvhError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| BvhError::Io { path: path.into(), source })?;
    parse_bvh(&String::from_utf8_lossy(&bytes), path, options)
}

/// Parses BVH text; `path` is only used in error messages.
pub fn parse_bvh(text: &str, path: &Path, options: &ReadOptions) -> Result<BvhFile, BvhError> {
    let mut parser = Parser { lex: Lexer::new(text), path };
    let Header { joints, channels, width, declared, frame_time } = parser.header()?;
    let (rest, first_line) = parser.lex.remainder();
    let values = parse_frames(rest, first_line, width, declared, path)?;
    let Placed { skeleton, units, units_detected, up, up_detected } = place(joints, path, options)?;
    let mut motion = build_motion(skeleton, &channels, &values, frame_time, units.to_cm())
        .map_err(|source| BvhError::Motion { path: path.into(), source })?;
    if up == UpAxis::Z {
        crate::up::z_up_to_y_up(&mut motion);
    }
    Ok(BvhFile { motion, channels, units, units_detected, up, up_detected })
}

/// What a BVH header declares.
struct Header {
    joints: Vec<RawJoint>,
    channels: Vec<Vec<Channel>>,
    /// Values per frame line.
    width: usize,
    declared: usize,
    frame_time: f64,
}

/// The skeleton of a header in centimetres, with its units and up axis.
struct Placed {
    skeleton: Skeleton,
    units: Units,
    units_detected: bool,
    up: UpAxis,
    up_detected: bool,
}

/// The skeleton of `joints`, scaled to centimetres by the given or detected units, and its up
/// axis (given, the process default, or detected).
fn place(joints: Vec<RawJoint>, path: &Path, options: &ReadOptions) -> Result<Placed, BvhError> {
    let mut skeleton = Skeleton::new(joints.into_iter().map(RawJoint::into_joint).collect())
        .map_err(|source| BvhError::Skeleton { path: path.into(), source })?;
    let (units, units_detected) = match options.units {
        Some(u) => (u, false),
        None => (Units::detect(skeleton.rest_extent()), true),
    };
    skeleton.scale(units.to_cm());
    let (up, up_detected) = match options.up.or_else(crate::up::default_up) {
        Some(u) => (u, false),
        None => (UpAxis::detect(&skeleton), true),
    };
    Ok(Placed { skeleton, units, units_detected, up, up_detected })
}

struct RawJoint {
    name: String,
    parent: Option<usize>,
    offset: Option<Vec3>,
    channels: Vec<Channel>,
    has_channels: bool,
    end_sites: Vec<Vec3>,
}

impl RawJoint {
    fn into_joint(self) -> Joint {
        Joint {
            name: self.name,
            parent: self.parent,
            offset: self.offset.unwrap_or_default(),
            end_sites: self.end_sites,
        }
    }
}

struct Parser<'a> {
    lex: Lexer<'a>,
    path: &'a Path,
}

fn quoted(t: Option<Token<'_>>) -> String {
    match t {
        Some(t) => format!("'{}'", t.text.chars().take(60).collect::<String>()),
        None => "end of file".into(),
    }
}

impl<'a> Parser<'a> {
    fn error(&self, line: usize, kind: ParseErrorKind) -> BvhError {
        BvhError::Parse { path: PathBuf::from(self.path), line, kind }
    }

    fn expected(&self, found: Option<Token<'_>>, expected: impl Into<String>) -> BvhError {
        let line = found.map_or(self.lex.last_token_line(), |t| t.line);
        self.error(line, ParseErrorKind::Expected { expected: expected.into(), found: quoted(found) })
    }

    /// The next token, which must be `word` (ignoring case).
    fn keyword(&mut self, word: &str) -> Result<Token<'a>, BvhError> {
        match self.lex.next_token() {
            Some(t) if t.text.eq_ignore_ascii_case(word) => Ok(t),
            other => Err(self.expected(other, format!("'{word}'"))),
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, BvhError> {
        let Some(t) = self.lex.next_token() else {
            return Err(self.expected(None, format!("a number ({what})")));
        };
        let v: f64 = t.text.parse().map_err(|_| self.error(t.line, ParseErrorKind::Number(t.text.into())))?;
        if !v.is_finite() {
            let kind = ParseErrorKind::NonFinite { what: what.into(), text: t.text.into() };
            return Err(self.error(t.line, kind));
        }
        Ok(v)
    }

    fn vec3(&mut self, what: &str) -> Result<Vec3, BvhError> {
        Ok(Vec3::new(self.number(what)?, self.number(what)?, self.number(what)?))
    }

    /// `HIERARCHY`, then one `ROOT` block; returns the joints in file order.
    fn hierarchy(&mut self) -> Result<Vec<RawJoint>, BvhError> {
        self.keyword("HIERARCHY")?;
        let root = self.keyword("ROOT")?;
        let mut joints = Vec::new();
        let mut names = HashMap::new();
        let mut stack = vec![self.open_joint(&mut joints, &mut names, None, root.line)?];
        while let Some(&(cur, opened)) = stack.last() {
            let tok = self.lex.next_token();
            let Some(tok) = tok else {
                let what = format!("'}}' closing joint '{}' (opened at line {opened})", joints[cur].name);
                return Err(self.expected(None, what));
            };
            match tok.text.to_ascii_uppercase().as_str() {
                "OFFSET" => {
                    if joints[cur].offset.is_some() {
                        let joint = joints[cur].name.clone();
                        return Err(self.error(tok.line, ParseErrorKind::Repeated { keyword: "OFFSET", joint }));
                    }
                    joints[cur].offset = Some(self.vec3("OFFSET value")?);
                }
                "CHANNELS" => self.channels(&mut joints[cur], tok.line)?,
                "JOINT" => stack.push(self.open_joint(&mut joints, &mut names, Some(cur), tok.line)?),
                "END" | "ENDSITE" => {
                    let site = self.end_site(tok)?;
                    joints[cur].end_sites.push(site);
                }
                "}" => {
                    if joints[cur].offset.is_none() {
                        let kind = ParseErrorKind::MissingOffset(joints[cur].name.clone());
                        return Err(self.error(tok.line, kind));
                    }
                    stack.pop();
                }
                _ => return Err(self.expected(Some(tok), "'OFFSET', 'CHANNELS', 'JOINT', 'End Site' or '}'")),
            }
        }
        Ok(joints)
    }

    /// Reads a joint name (the rest of the line, spaces allowed) and its opening brace.
    fn open_joint(
        &mut self,
        joints: &mut Vec<RawJoint>,
        names: &mut HashMap<String, usize>,
        parent: Option<usize>,
        line: usize,
    ) -> Result<(usize, usize), BvhError> {
        let name_tok = self.lex.rest_of_line();
        let (name, braced) = match name_tok.text.strip_suffix('{') {
            Some(n) => (n.trim_end(), true),
            None => (name_tok.text, false),
        };
        if name.is_empty() || name == "{" || name == "}" {
            let found = (!name_tok.text.is_empty()).then_some(name_tok);
            let found = found.map_or_else(|| "end of line".into(), |t| quoted(Some(t)));
            let kind = ParseErrorKind::Expected { expected: "a joint name".into(), found };
            return Err(self.error(line, kind));
        }
        if !braced {
            match self.lex.next_token() {
                Some(t) if t.text == "{" => {}
                other => return Err(self.expected(other, format!("'{{' after joint '{name}'"))),
            }
        }
        if let Some(&first) = names.get(name) {
            return Err(self.error(line, ParseErrorKind::DuplicateName(name.into(), first)));
        }
        names.insert(name.to_string(), line);
        joints.push(RawJoint {
            name: name.to_string(),
            parent,
            offset: None,
            channels: Vec::new(),
            has_channels: false,
            end_sites: Vec::new(),
        });
        Ok((joints.len() - 1, line))
    }

    fn channels(&mut self, joint: &mut RawJoint, line: usize) -> Result<(), BvhError> {
        if joint.has_channels {
            let kind = ParseErrorKind::Repeated { keyword: "CHANNELS", joint: joint.name.clone() };
            return Err(self.error(line, kind));
        }
        joint.has_channels = true;
        let count = match self.lex.next_token() {
            Some(t) => t
                .text
                .parse::<usize>()
                .ok()
                .filter(|n| *n <= 6)
                .ok_or_else(|| self.expected(Some(t), "a channel count from 0 to 6"))?,
            None => return Err(self.expected(None, "a channel count")),
        };
        for _ in 0..count {
            let tok = self.lex.next_token();
            let Some(ch) = tok.and_then(|t| Channel::parse(t.text)) else {
                return Err(self.expected(tok, "a channel name (Xposition … Zrotation)"));
            };
            if joint.channels.contains(&ch) {
                let kind = ParseErrorKind::DuplicateChannel(ch.name(), joint.name.clone());
                return Err(self.error(tok.map_or(line, |t| t.line), kind));
            }
            joint.channels.push(ch);
        }
        Ok(())
    }

    /// `End Site { OFFSET x y z }` (also `End site`), after the `End` token.
    fn end_site(&mut self, end: Token<'a>) -> Result<Vec3, BvhError> {
        if end.text.eq_ignore_ascii_case("End") {
            self.keyword("Site")?;
        }
        self.keyword("{")?;
        self.keyword("OFFSET")?;
        let offset = self.vec3("End Site OFFSET value")?;
        self.keyword("}")?;
        Ok(offset)
    }

    /// The hierarchy and the motion header; a hierarchy without channels is refused.
    fn header(&mut self) -> Result<Header, BvhError> {
        let joints = self.hierarchy()?;
        let channels: Vec<Vec<Channel>> = joints.iter().map(|j| j.channels.clone()).collect();
        let width: usize = channels.iter().map(Vec::len).sum();
        let header_line = self.lex.line();
        let (declared, frame_time) = self.motion_header()?;
        if width == 0 {
            return Err(self.error(header_line, ParseErrorKind::NoChannels));
        }
        Ok(Header { joints, channels, width, declared, frame_time })
    }

    /// `MOTION`, `Frames: N`, `Frame Time: dt`.
    fn motion_header(&mut self) -> Result<(usize, f64), BvhError> {
        match self.lex.next_token() {
            Some(t) if t.text.eq_ignore_ascii_case("MOTION") => {}
            Some(t) if t.text.eq_ignore_ascii_case("ROOT") => {
                let name = self.lex.rest_of_line().text.to_string();
                return Err(self.error(t.line, ParseErrorKind::MultipleRoots(name)));
            }
            other => return Err(self.expected(other, "'MOTION'")),
        }
        let frames_tok = self.labelled("Frames:")?;
        let frames: usize = frames_tok.text.parse().map_err(|_| self.expected(Some(frames_tok), "a frame count"))?;
        self.keyword("Frame")?;
        let dt_tok = self.labelled("Time:")?;
        let dt: f64 =
            dt_tok.text.parse().map_err(|_| self.error(dt_tok.line, ParseErrorKind::Number(dt_tok.text.into())))?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(self.error(dt_tok.line, ParseErrorKind::FrameTime(dt_tok.text.into())));
        }
        let rest = self.lex.rest_of_line();
        if !rest.text.is_empty() {
            return Err(self.expected(Some(rest), "the end of the 'Frame Time' line"));
        }
        Ok((frames, dt))
    }

    /// The value after a label such as `Frames:`, which may be glued to it (`Frames:455`).
    fn labelled(&mut self, label: &str) -> Result<Token<'a>, BvhError> {
        let Some(t) = self.lex.next_token() else {
            return Err(self.expected(None, format!("'{label}'")));
        };
        let head = t.text.get(..label.len());
        if !head.is_some_and(|h| h.eq_ignore_ascii_case(label)) {
            return Err(self.expected(Some(t), format!("'{label}'")));
        }
        if t.text.len() > label.len() {
            return Ok(Token { text: &t.text[label.len()..], line: t.line });
        }
        self.lex.next_token().ok_or_else(|| self.expected(None, format!("a value after '{label}'")))
    }
}

/// The runs of bytes between ASCII whitespace (what `split_ascii_whitespace` yields, on bytes).
fn ascii_tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// A plain decimal (`[+-]digits[.digits]`, at most 19 significant digits and 22 after the point)
/// at the start of `b`, with the bytes it took; `None` for anything else (exponents, long
/// mantissas, words), which the general parser then reads. Correctly rounded, as the general
/// parser is: the digits form an integer below 2⁵³ and 10ᵏ (k ≤ 22) is exact in f64, so the one
/// division rounds once (Clinger's fast path). BVH frame values are almost all of this form.
#[inline]
fn plain_decimal(b: &[u8]) -> Option<(f64, usize)> {
    const POW10: [f64; 23] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19,
        1e20, 1e21, 1e22,
    ];
    // The sign without branches (signs of frame values are as good as random).
    let first = b.first().copied().unwrap_or(0);
    let negative = first == b'-';
    let mut i = usize::from(negative || first == b'+');
    let (mut mantissa, mut digits, mut fraction) = (0u64, 0usize, 0usize);
    while let Some(d) = b.get(i).map(|c| c.wrapping_sub(b'0')).filter(|d| *d < 10) {
        mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
        digits += 1;
        i += 1;
    }
    if b.get(i) == Some(&b'.') {
        i += 1;
        while let Some(d) = b.get(i).map(|c| c.wrapping_sub(b'0')).filter(|d| *d < 10) {
            mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
            digits += 1;
            fraction += 1;
            i += 1;
        }
    }
    if digits == 0 || digits > 19 || fraction > 22 || mantissa >= 1 << 53 || matches!(b.get(i), Some(b'e' | b'E')) {
        return None;
    }
    let v = mantissa as f64 / POW10[fraction];
    Some((f64::from_bits(v.to_bits() | (u64::from(negative) << 63)), i))
}

/// Frames parsed per parallel task.
const FRAMES_PER_TASK: usize = 64;

/// Reads the frame lines: one frame per non-blank line, exactly `width` numbers each. The lines
/// are found in one pass, then parsed in parallel (plain decimals by [`plain_decimal`], the rest
/// by `fast_float2`, both correctly rounded like `str::parse`); the first bad line in file order
/// is the one reported.
fn parse_frames(
    text: &str,
    first_line: usize,
    width: usize,
    declared: usize,
    path: &Path,
) -> Result<Vec<f64>, BvhError> {
    let (values, found, extra, last_line) = parse_frame_lines(text, first_line, width, declared, 0, path)?;
    if found < declared {
        return Err(BvhError::Parse {
            path: path.into(),
            line: last_line,
            kind: ParseErrorKind::Truncated { declared, found },
        });
    }
    if extra > 0 {
        tracing::warn!("{}: ignoring {extra} lines after the {declared} declared frames", path.display());
    }
    Ok(values)
}

/// Parses at most `wanted` non-blank frame lines of `text` (the first on line `first_line`,
/// frame number `first_frame` in messages), returning the values, the lines parsed, the
/// non-blank lines past `wanted` and the number of the text's last line.
fn parse_frame_lines(
    text: &str,
    first_line: usize,
    width: usize,
    declared: usize,
    first_frame: usize,
    path: &Path,
) -> Result<(Vec<f64>, usize, usize, usize), BvhError> {
    use rayon::prelude::*;
    let error = |line, kind| BvhError::Parse { path: path.into(), line, kind };
    // The declared count is untrusted: reserve no more than the text could hold.
    let mut lines: Vec<(usize, &str)> = Vec::with_capacity(declared.min(text.len() / (2 * width.max(1)) + 1));
    let (mut extra, mut last_line) = (0usize, first_line);
    for (i, line) in text.split('\n').enumerate() {
        last_line = first_line + i;
        if line.bytes().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        if lines.len() == declared {
            extra += 1;
            continue;
        }
        lines.push((first_line + i, line));
    }
    let mut values = vec![0.0; lines.len() * width];
    let parse_line = |frame: usize, (line_no, line): (usize, &str), out: &mut [f64]| -> Result<(), BvhError> {
        // One pass over the line: skip whitespace, parse a number where it starts, check that
        // it ends at whitespace (so `1.5abc` is reported whole, as a bad number).
        let bytes = line.as_bytes();
        let (mut at, mut found) = (0, 0);
        loop {
            while at < bytes.len() && bytes[at].is_ascii_whitespace() {
                at += 1;
            }
            if at == bytes.len() {
                break;
            }
            let rest = &bytes[at..];
            let parsed: Option<(f64, usize)> = plain_decimal(rest).or_else(|| fast_float2::parse_partial(rest).ok());
            let (v, len) = match parsed {
                Some((v, len)) if rest.get(len).is_none_or(u8::is_ascii_whitespace) => (v, len),
                _ => {
                    let tok = ascii_tokens(rest).next().unwrap_or(rest);
                    return Err(error(line_no, ParseErrorKind::Number(String::from_utf8_lossy(tok).into_owned())));
                }
            };
            if !v.is_finite() {
                let what = format!("value {} of frame {frame}", found + 1);
                let text = String::from_utf8_lossy(&rest[..len]).into_owned();
                return Err(error(line_no, ParseErrorKind::NonFinite { what, text }));
            }
            if let Some(slot) = out.get_mut(found) {
                *slot = v;
            }
            found += 1;
            at += len;
        }
        if found != width {
            return Err(error(line_no, ParseErrorKind::FrameLength { frame, found, expected: width }));
        }
        Ok(())
    };
    let failures: Vec<BvhError> = values
        .par_chunks_mut((width * FRAMES_PER_TASK).max(1))
        .zip(lines.par_chunks(FRAMES_PER_TASK))
        .enumerate()
        .filter_map(|(task, (out, group))| {
            group
                .iter()
                .zip(out.chunks_mut(width.max(1)))
                .enumerate()
                .find_map(|(k, (line, row))| parse_line(first_frame + task * FRAMES_PER_TASK + k, *line, row).err())
        })
        .collect();
    // Tasks are in file order, so the first failure is the file's first bad line.
    if let Some(first) = failures.into_iter().next() {
        return Err(first);
    }
    Ok((values, lines.len(), extra, last_line))
}

/// Converts the channel values into local rotations and translations.
fn build_motion(
    skeleton: Skeleton,
    channels: &[Vec<Channel>],
    values: &[f64],
    frame_time: f64,
    scale: f64,
) -> Result<Motion, crate::motion::MotionError> {
    let joints = skeleton.len();
    let width: usize = channels.iter().map(Vec::len).sum();
    let frames = values.len() / width.max(1);
    let orders: Vec<RotationOrder> = channels
        .iter()
        .map(|chs| {
            let axes: Vec<Axis> = chs.iter().filter_map(|c| rotation_axis(*c)).collect();
            // Duplicates were rejected while parsing, so completing cannot fail.
            RotationOrder::completing(&axes).unwrap_or(RotationOrder::Zyx)
        })
        .collect();
    let starts: Vec<usize> = channels
        .iter()
        .scan(0, |acc, chs| {
            let s = *acc;
            *acc += chs.len();
            Some(s)
        })
        .collect();
    use rayon::prelude::*;
    let tracked: Vec<bool> = channels.iter().map(|chs| chs.iter().any(|c| !c.is_rotation())).collect();
    let moving = tracked.iter().filter(|&&t| t).count();
    // Frame by frame in parallel: every joint's rotation, then the translations of the joints
    // with position channels.
    let mut rotations = vec![Quat::identity(); frames * joints];
    let mut moved = vec![Vec3::zeros(); frames * moving.max(1)];
    rotations
        .par_chunks_mut(joints.max(1))
        .zip(moved.par_chunks_mut(moving.max(1)))
        .zip(values.par_chunks_exact(width.max(1)))
        .for_each_init(
            || (vec![0.0; width], vec![0.0; width]),
            |(sin, cos), ((rot, tr), row)| {
                // The half-angle sines and cosines of the whole frame in one vectorised pass
                // (position channels included: cheaper than picking the rotations out).
                crate::rotation::half_angle_sin_cos_all(row, sin, cos);
                let mut m = 0;
                for j in 0..joints {
                    let mut q = Quat::identity();
                    let mut t = skeleton.joint(j).offset;
                    for (k, ch) in channels[j].iter().enumerate() {
                        let at = starts[j] + k;
                        match (rotation_axis(*ch), position_axis(*ch)) {
                            (Some(axis), _) => q = axis.then_rotate_by_half(q, sin[at], cos[at]),
                            (_, Some(i)) => t[i] = row[at] * scale,
                            _ => {}
                        }
                    }
                    rot[j] = q;
                    if tracked[j] {
                        tr[m] = t;
                        m += 1;
                    }
                }
            },
        );
    let mut translations: Vec<Option<Vec<Vec3>>> =
        tracked.iter().map(|&t| t.then(|| Vec::with_capacity(frames))).collect();
    for frame in moved.chunks_exact(moving.max(1)).take(if moving == 0 { 0 } else { frames }) {
        for (track, t) in translations.iter_mut().flatten().zip(frame) {
            track.push(*t);
        }
    }
    Motion::new(skeleton, orders, frame_time, rotations, translations)
}

fn rotation_axis(c: Channel) -> Option<Axis> {
    match c {
        Channel::Xrotation => Some(Axis::X),
        Channel::Yrotation => Some(Axis::Y),
        Channel::Zrotation => Some(Axis::Z),
        _ => None,
    }
}

fn position_axis(c: Channel) -> Option<usize> {
    match c {
        Channel::Xposition => Some(0),
        Channel::Yposition => Some(1),
        Channel::Zposition => Some(2),
        _ => None,
    }
}

/// The most header text [`BvhReader::open`] reads looking for the `Frame Time` line.
const MAX_HEADER: usize = 64 << 20;

/// A BVH file read block by block: the hierarchy and motion header when opened, then the frames
/// in blocks of a chosen size, each a [`Motion`] of the file's skeleton. Units, up axis, channel
/// orders and errors are [`read_bvh`]'s, and the blocks joined are its motion; only the block
/// being read is held, so a file of any length is read in bounded memory.
pub struct BvhReader {
    path: PathBuf,
    input: std::io::BufReader<std::fs::File>,
    skeleton: Skeleton,
    channels: Vec<Vec<Channel>>,
    width: usize,
    declared: usize,
    frame_time: f64,
    units: Units,
    units_detected: bool,
    up: UpAxis,
    up_detected: bool,
    /// Number of the next line to read.
    line: usize,
    /// Frames read so far.
    read: usize,
    text: Vec<u8>,
}

impl std::fmt::Debug for BvhReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BvhReader").field("path", &self.path).field("read", &self.read).finish_non_exhaustive()
    }
}

impl BvhReader {
    /// Opens `path` and reads its header.
    pub fn open(path: impl AsRef<Path>, options: &ReadOptions) -> Result<BvhReader, BvhError> {
        use std::io::BufRead;
        let path = path.as_ref().to_path_buf();
        let io = |source| BvhError::Io { path: path.clone(), source };
        let mut input = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(&path).map_err(io)?);
        // Lines up to the one that holds the `Frame Time` value (`Frame`, `Time:`, the value: the
        // tokens the parser reads, wherever the lines break).
        let mut header = Vec::new();
        let mut lines = 0;
        let mut state = 0u8;
        'lines: loop {
            let start = header.len();
            if input.read_until(b'\n', &mut header).map_err(io)? == 0 {
                break;
            }
            lines += 1;
            for word in ascii_tokens(&header[start..]) {
                let starts = |w: &[u8], p: &[u8]| w.len() >= p.len() && w[..p.len()].eq_ignore_ascii_case(p);
                state = match state {
                    1 if starts(word, b"Time:") && word.len() > 5 => break 'lines,
                    1 if starts(word, b"Time") => 2,
                    2 => break 'lines,
                    _ => u8::from(word.eq_ignore_ascii_case(b"Frame")),
                };
            }
            if header.len() > MAX_HEADER {
                break;
            }
        }
        let text = String::from_utf8_lossy(&header);
        let Header { joints, channels, width, declared, frame_time } =
            Parser { lex: Lexer::new(&text), path: &path }.header()?;
        let Placed { skeleton, units, units_detected, up, up_detected } = place(joints, &path, options)?;
        // The frame lines start on the line after `Frame Time`.
        let line = lines + usize::from(header.ends_with(b"\n"));
        Ok(BvhReader {
            path,
            input,
            skeleton,
            channels,
            width,
            declared,
            frame_time,
            units,
            units_detected,
            up,
            up_detected,
            line: line.max(1),
            read: 0,
            text: Vec::new(),
        })
    }

    /// The frame count the header declares.
    pub fn declared_frames(&self) -> usize {
        self.declared
    }

    /// Frames read so far.
    pub fn frames_read(&self) -> usize {
        self.read
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f64 {
        self.frame_time
    }

    /// The channels of each joint, in the order the file lists them.
    pub fn channels(&self) -> &[Vec<Channel>] {
        &self.channels
    }

    /// The unit the file is written in, and whether it was guessed.
    pub fn units(&self) -> (Units, bool) {
        (self.units, self.units_detected)
    }

    /// The up axis the file is written with, and whether it was guessed.
    pub fn up(&self) -> (UpAxis, bool) {
        (self.up, self.up_detected)
    }

    /// The next at most `frames` frames (at least one is read), or `None` after the last
    /// declared frame. A file that ends early gives [`read_bvh`]'s error once its frames are
    /// read; lines past the declared frames are ignored with a warning, as there.
    pub fn next_block(&mut self, frames: usize) -> Result<Option<Motion>, BvhError> {
        use std::io::BufRead;
        let wanted = frames.max(1).min(self.declared - self.read);
        if wanted == 0 {
            return Ok(None);
        }
        let io = |source| BvhError::Io { path: self.path.clone(), source };
        self.text.clear();
        let (first_line, mut got, mut ended) = (self.line, 0, false);
        while got < wanted {
            let start = self.text.len();
            if self.input.read_until(b'\n', &mut self.text).map_err(io)? == 0 {
                ended = true;
                break;
            }
            // A last line without a newline keeps its number (parse_bvh's numbering).
            self.line += usize::from(self.text.ends_with(b"\n"));
            if !self.text[start..].iter().all(u8::is_ascii_whitespace) {
                got += 1;
            }
        }
        let text = String::from_utf8_lossy(&self.text);
        let (values, found, _, _) = parse_frame_lines(&text, first_line, self.width, wanted, self.read, &self.path)?;
        self.read += found;
        if ended && found < wanted {
            let kind = ParseErrorKind::Truncated { declared: self.declared, found: self.read };
            return Err(BvhError::Parse { path: self.path.clone(), line: self.line, kind });
        }
        if self.read == self.declared {
            self.warn_extra_lines()?;
        }
        self.motion_of(&values).map(Some)
    }

    /// The file's skeleton, rotation orders and frame time, with no frames: what the blocks are
    /// appended to.
    pub fn empty_motion(&self) -> Result<Motion, BvhError> {
        self.motion_of(&[])
    }

    fn motion_of(&self, values: &[f64]) -> Result<Motion, BvhError> {
        let mut motion =
            build_motion(self.skeleton.clone(), &self.channels, values, self.frame_time, self.units.to_cm())
                .map_err(|source| BvhError::Motion { path: self.path.clone(), source })?;
        if self.up == UpAxis::Z {
            crate::up::z_up_to_y_up(&mut motion);
        }
        Ok(motion)
    }

    /// Counts the non-blank lines after the declared frames, as [`read_bvh`] warns of them.
    fn warn_extra_lines(&mut self) -> Result<(), BvhError> {
        use std::io::BufRead;
        let mut extra = 0usize;
        let mut line = Vec::new();
        loop {
            line.clear();
            let n = self
                .input
                .read_until(b'\n', &mut line)
                .map_err(|source| BvhError::Io { path: self.path.clone(), source })?;
            if n == 0 {
                break;
            }
            extra += usize::from(!line.iter().all(u8::is_ascii_whitespace));
        }
        if extra > 0 {
            tracing::warn!(
                "{}: ignoring {extra} lines after the {} declared frames",
                self.path.display(),
                self.declared
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::plain_decimal;

    /// The fast path against the general parser, bit for bit, on decimals of every length the
    /// fast path takes and on the forms it leaves to the general parser.
    #[test]
    fn plain_decimals_parse_as_the_general_parser_does() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = |n: u64| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % n
        };
        let mut taken = 0;
        for _ in 0..200_000 {
            let mut s = String::new();
            match next(3) {
                0 => s.push('-'),
                1 => s.push('+'),
                _ => {}
            }
            for _ in 0..next(12) {
                s.push(char::from(b'0' + next(10) as u8));
            }
            if next(4) > 0 {
                s.push('.');
                for _ in 0..next(16) {
                    s.push(char::from(b'0' + next(10) as u8));
                }
            }
            let want = fast_float2::parse_partial::<f64, _>(s.as_bytes()).ok();
            match plain_decimal(s.as_bytes()) {
                Some((v, len)) => {
                    let (w, wlen) = want.unwrap_or_else(|| panic!("{s}: the general parser rejects it"));
                    assert_eq!((v.to_bits(), len), (w.to_bits(), wlen), "{s}");
                    taken += 1;
                }
                None => {
                    let digits: String = s.chars().filter(char::is_ascii_digit).collect();
                    let big = digits.len() > 19 || digits.parse::<u64>().is_ok_and(|m| m >= 1 << 53);
                    assert!(digits.is_empty() || big, "{s}: left to the general parser");
                }
            }
        }
        assert!(taken > 150_000, "{taken}");
        for s in ["1e5", "-2.5E-3", "inf", "nan", "-", ".", "", "12345678901234567890.5", "9007199254740993"] {
            assert_eq!(plain_decimal(s.as_bytes()), None, "{s}");
        }
        assert_eq!(plain_decimal(b"-0.000000 1"), Some((-0.0, 9)));
        assert_eq!(plain_decimal(b"12.5abc"), Some((12.5, 4)));
        assert_eq!(plain_decimal(b"0.1").map(|p| p.0), Some(0.1));
    }
}
