//! `unigesture import`: models made elsewhere, as unigesture runs.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use ug_generate::import::{ImportError, ImportOptions, import_reference};

use super::Context;

#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// The reference implementation's released models (YoungSeng/UnifiedGesture): its diffusion
    /// model, VQ-VAE, retargeting networks, statistics and skeleton files, laid out as its README
    /// says, become one run (profile "compat") that generate, retarget, encode, serve, render and
    /// eval use like any other.
    Reference(ImportReferenceArgs),
}

#[derive(Debug, Args)]
pub struct ImportReferenceArgs {
    /// The reference's folder with the downloaded files in place (diffusion_latent/,
    /// codebook/, retargeting/; see the README's "Using the released models").
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// The run to write (a new folder).
    #[arg(long, value_name = "RUN")]
    pub out: PathBuf,
    /// Self-attention heads of the denoiser (the released model has 4; the checkpoint's shapes
    /// cannot tell, so a wrong value loads but computes something else).
    #[arg(long, default_value_t = ug_models::reference::REFERENCE_HEADS)]
    pub heads: usize,
    /// The diffusion checkpoint (default: the released one under
    /// diffusion_latent/experiments/, or the only .pt there).
    #[arg(long, value_name = "FILE")]
    pub diffusion: Option<PathBuf>,
    /// The WavLM checkpoint (default: diffusion_latent/wavlm_cache/WavLM-Large.pt).
    #[arg(long, value_name = "FILE")]
    pub wavlm: Option<PathBuf>,
}

pub fn run(cmd: ImportCommand, ctx: &Context) -> anyhow::Result<ExitCode> {
    let ImportCommand::Reference(args) = cmd;
    let options = ImportOptions {
        dir: args.dir.clone(),
        out: args.out.clone(),
        heads: args.heads,
        diffusion: args.diffusion.clone(),
        wavlm: args.wavlm.clone(),
    };
    let clock = std::time::Instant::now();
    match import_reference(&options) {
        Ok(report) => {
            if !ctx.quiet {
                let [d, v, r] = report.parameters;
                println!(
                    "{}: denoiser {d} parameters, VQ-VAE {v}, retargeting {r}; speech features {}; profile compat ({:.1} s)",
                    report.out.display(),
                    report.features.describe(),
                    clock.elapsed().as_secs_f64()
                );
                for (file, key) in &report.unused {
                    println!("  not used: '{key}' of {}", file.display());
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(ImportError::Files(lines)) => {
            for line in &lines {
                eprintln!("error: {line}");
            }
            Ok(ExitCode::FAILURE)
        }
        Err(e) => Err(e.into()),
    }
}
