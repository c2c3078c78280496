//! `unigesture`: parses the command line and dispatches to the commands.

mod cli;
mod commands;
mod render;

use std::process::ExitCode;

use clap::Parser;

/// The system allocator; training loops switch on its reuse of freed large blocks while they
/// run (`ug_train::alloc`), every other command allocates exactly as with the system's.
#[global_allocator]
static ALLOC: ug_train::alloc::ReuseAlloc = ug_train::alloc::ReuseAlloc;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    if let Err(e) = init_environment(cli.threads).and_then(|()| init_device(cli.device)) {
        eprintln!("error: {}", one_line(&e));
        return ExitCode::FAILURE;
    }
    init_logging(cli.verbose, cli.quiet);
    if let Some(up) = cli.up {
        ug_motion::up::set_default_up(up);
    }
    match cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            if let Some(hint) = hint(&e) {
                eprintln!("hint: {hint}");
            }
            ExitCode::FAILURE
        }
    }
}

/// What to type to get past a failure the libraries report as a typed error: the libraries
/// name the problem, the command line knows the flags.
fn hint(e: &anyhow::Error) -> Option<&'static str> {
    use ug_generate::GenerateError;
    use ug_generate::features::FeatureError;
    use ug_generate::run::RunError;
    const FEATURES: &str = "make them with `unigesture prepare --features wavlm:PATH` on the corpus (the checkpoint the run was trained with)";
    e.chain().find_map(|c| {
        let run = c.downcast_ref::<RunError>().or(match c.downcast_ref::<GenerateError>() {
            Some(GenerateError::Run(r)) => Some(r),
            _ => None,
        });
        match (run, c.downcast_ref::<FeatureError>()) {
            (Some(RunError::Features(FeatureError::Missing { .. })), _) | (_, Some(FeatureError::Missing { .. })) => {
                Some(FEATURES)
            }
            (Some(RunError::UnwantedFeatures { .. }), _) => Some("leave out --features"),
            (Some(RunError::NoVq), _) => Some("give the run a VQ-VAE (RUN/vqvae or --vq RUN) and leave out --no-vq"),
            _ => None,
        }
    })
}

/// The error and its causes on one line, leaving out causes whose text the message already holds
/// (error types that print their source would otherwise repeat it).
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line.replace('\n', " ")
}

fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, _) => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .without_time()
        .with_target(false)
        .init();
}

/// The process environment the libraries read: `--threads N` sets RAYON_NUM_THREADS, which every
/// rayon-based stage (and burn's CPU backend) reads; without it, all cores are used. Also
/// points burn's default device at the CPU unless BURN_DEVICE says otherwise, and ignores
/// SIGXFSZ.
fn init_environment(threads: Option<usize>) -> anyhow::Result<()> {
    // burn's own default device (where it materialises a loaded optimiser state before moving
    // it to each parameter's device) is the CPU, whichever backends the build has, so that a
    // GPU build resumes on a machine without a GPU.
    let burn_device = std::env::var_os("BURN_DEVICE").is_none();
    if let Some(n) = threads {
        anyhow::ensure!(n > 0, "--threads must be at least 1");
    }
    // SAFETY: called first thing in `main`, before any thread exists, so nothing can read the
    // environment concurrently.
    #[allow(unsafe_code)]
    unsafe {
        if let Some(n) = threads {
            std::env::set_var("RAYON_NUM_THREADS", n.to_string());
        }
        if burn_device {
            std::env::set_var("BURN_DEVICE", "flex");
        }
        // A write past the file-size limit (`ulimit -f`) fails with EFBIG, which the command
        // reports in one line with the file's name, instead of killing the process.
        #[cfg(unix)]
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    Ok(())
}

/// Chooses the networks' device: `--device`, else a checked `UNIGESTURE_DEVICE`.
fn init_device(device: Option<ug_models::device::DeviceName>) -> anyhow::Result<()> {
    use ug_models::device;
    match device {
        Some(name) => device::choose(name)?,
        // Checked now, chosen when first used (a command's --devices may choose first).
        None => drop(device::environment().map_err(|e| anyhow::anyhow!("UNIGESTURE_DEVICE: {e}"))?),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ug_generate::run::RunError;

    #[test]
    fn typed_errors_get_the_flag_that_fixes_them() {
        let missing = ug_generate::features::FeatureError::Missing { what: "take a".into(), features: "WavLM".into() };
        assert!(
            hint(&anyhow::Error::from(RunError::from(missing))).is_some_and(|h| h.contains("--features wavlm:PATH"))
        );
        let wrapped = ug_generate::GenerateError::Run(RunError::NoVq);
        assert!(hint(&anyhow::Error::from(wrapped)).is_some_and(|h| h.contains("--no-vq")));
        assert_eq!(hint(&anyhow::anyhow!("something else")), None);
        assert_eq!(hint(&anyhow::Error::from(RunError::Other("x".into()))), None);
    }
}
