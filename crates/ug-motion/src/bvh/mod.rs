//! BVH (Biovision Hierarchy) files: reading what real files contain, and writing files that
//! Blender's importer loads.
//!
//! Conventions: a rotation channel list `A B C` means `R = R_A·R_B·R_C`, angles in degrees.
//! Position channels, on any joint, give that joint's translation from its parent and replace
//! its OFFSET (so the root OFFSET does not move an animated root), as Blender's importer does.

mod lexer;
mod read;
mod write;

use std::path::PathBuf;

pub use read::{BvhFile, BvhReader, ReadOptions, parse_bvh, read_bvh};
pub use write::{BvhStream, ChannelLayout, WriteOptions, write_bvh, write_bvh_to};

use crate::motion::MotionError;
use crate::skeleton::SkeletonError;

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `Xposition`.
    Xposition,
    /// `Yposition`.
    Yposition,
    /// `Zposition`.
    Zposition,
    /// `Xrotation`.
    Xrotation,
    /// `Yrotation`.
    Yrotation,
    /// `Zrotation`.
    Zrotation,
}

impl Channel {
    /// Parses a channel name, ignoring case.
    pub fn parse(name: &str) -> Option<Channel> {
        const ALL: [(&str, Channel); 6] = [
            ("xposition", Channel::Xposition),
            ("yposition", Channel::Yposition),
            ("zposition", Channel::Zposition),
            ("xrotation", Channel::Xrotation),
            ("yrotation", Channel::Yrotation),
            ("zrotation", Channel::Zrotation),
        ];
        ALL.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(_, c)| *c)
    }

    /// The name as BVH files write it.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// True for the three rotation channels.
    pub fn is_rotation(self) -> bool {
        matches!(self, Channel::Xrotation | Channel::Yrotation | Channel::Zrotation)
    }
}

/// What is wrong at a place in a BVH file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseErrorKind {
    /// A different token than the grammar allows here.
    #[error("expected {expected}, found {found}")]
    Expected {
        /// What the grammar allows.
        expected: String,
        /// What is there (quoted), or "end of file".
        found: String,
    },
    /// A number that does not parse.
    #[error("expected a number, found '{0}'")]
    Number(String),
    /// NaN or infinity.
    #[error("{what} '{text}' is not a finite number")]
    NonFinite {
        /// Where the value sits.
        what: String,
        /// The text of the value.
        text: String,
    },
    /// A frame line with the wrong number of values.
    #[error("frame {frame} has {found} values, expected {expected} (one per channel)")]
    FrameLength {
        /// 0-based frame index.
        frame: usize,
        /// Values on the line.
        found: usize,
        /// Channels in the hierarchy.
        expected: usize,
    },
    /// Fewer frame lines than `Frames:` declares.
    #[error("file ends after {found} of the {declared} frames that 'Frames:' declares (truncated?)")]
    Truncated {
        /// The declared count.
        declared: usize,
        /// Frames present.
        found: usize,
    },
    /// A channel listed twice on one joint.
    #[error("channel {0} is listed twice for joint '{1}'")]
    DuplicateChannel(&'static str, String),
    /// A joint without an OFFSET line.
    #[error("joint '{0}' has no OFFSET")]
    MissingOffset(String),
    /// A second OFFSET or CHANNELS line in one joint.
    #[error("joint '{joint}' has a second {keyword} line")]
    Repeated {
        /// OFFSET or CHANNELS.
        keyword: &'static str,
        /// The joint.
        joint: String,
    },
    /// More than one ROOT.
    #[error("a second ROOT '{0}': files with several hierarchies are not supported")]
    MultipleRoots(String),
    /// A name used by two joints.
    #[error("joint name '{0}' is used twice (first at line {1}); joint names must be unique")]
    DuplicateName(String, usize),
    /// No channels anywhere.
    #[error("the hierarchy has no channels, so it cannot hold motion")]
    NoChannels,
    /// A frame time that is not positive.
    #[error("Frame Time {0} is not a positive number of seconds")]
    FrameTime(String),
}

/// An error reading or writing a BVH file, naming the file and, for parse errors, the line.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    /// The file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The text is not a valid BVH file.
    #[error("{path}:{line}: {kind}", path = path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        kind: ParseErrorKind,
    },
    /// The hierarchy is not a valid skeleton.
    #[error("{path}: {source}", path = path.display())]
    Skeleton {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: SkeletonError,
    },
    /// The motion is not valid.
    #[error("{path}: {source}", path = path.display())]
    Motion {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: MotionError,
    },
}

impl BvhError {
    /// The line of a parse error.
    pub fn line(&self) -> Option<usize> {
        match self {
            BvhError::Parse { line, .. } => Some(*line),
            _ => None,
        }
    }
}
