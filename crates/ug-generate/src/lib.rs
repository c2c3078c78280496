//! Speech to gesture motion with trained unigesture runs.
//!
//! [`Generator`] is the pipeline: open a run (or the embedded demo model), give it [`Speech`]
//! and a [`Request`], get an [`Output`] to write as BVH. [`diffusion::WindowStream`] is its
//! window-by-window core; [`stream::Streamer`] generates while the speech is still arriving, with
//! a bounded lookahead.
//!
//! The crate below the training stages: everything that reads a run and uses it. Run
//! directories and their weights ([`run`], [`weights`]), the speech features the networks are
//! conditioned on ([`features`]), the trained retargeting, diffusion and VQ-VAE runs in use
//! ([`retarget`], [`diffusion`], [`vq`]) and the latents folder the later stages read
//! ([`latents`]).

pub mod demo;
pub mod diffusion;
pub mod features;
pub mod import;
pub mod latents;
pub mod pipeline;
pub mod retarget;
pub mod run;
pub mod segmented;
pub mod stream;
pub mod vq;
pub mod weights;

pub use pipeline::{GenerateError, Generator, IkResult, Layout, Output, Request, Speech};
