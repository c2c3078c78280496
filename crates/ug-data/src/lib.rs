//! Datasets on disk for unigesture: turning folders of BVH + WAV from several skeleton
//! standards into one corpus (per-edge motion representation, foot-contact features, 16 kHz
//! audio and its features, style labels, splits, normalisation statistics), reading it back, and
//! generating a synthetic speech–gesture corpus whose rules are known.

pub mod corpus;
pub mod prepare;
pub mod representation;
pub mod split;
pub mod stats;
pub mod styles;
pub mod synth;

pub use corpus::{Corpus, CorpusError, CorpusIndex, TakeData, TakeEntry};
pub use prepare::{PrepareOptions, PrepareReport, UnknownStyle, prepare, prepare_take};
pub use split::Split;
pub use styles::Style;
