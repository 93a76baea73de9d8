//! `rlforge resume <run>`: continues a run folder from its latest checkpoint through the
//! same session code as `rlforge train`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::checkpoint;
use rlforge_run::runlog::{self, RunDir, RunLogger, RunStatus};

use crate::train::{Session, session};

/// Arguments of `rlforge resume`.
#[derive(Debug, clap::Args)]
pub struct ResumeArgs {
    /// The run folder.
    run: PathBuf,
    /// New total env steps (default: the config's total_timesteps).
    #[arg(long)]
    steps: Option<u64>,
    /// No progress bar or progress lines.
    #[arg(long, short)]
    quiet: bool,
    /// Pause again at this many env steps (see `train --stop-after-steps`).
    #[arg(long, hide = true)]
    stop_after_steps: Option<u64>,
}

/// Runs `rlforge resume`.
pub fn run(args: ResumeArgs) -> anyhow::Result<ExitCode> {
    let dir = RunDir::open(&args.run)?;
    let mut info = dir.read_info()?;
    let algo: Algo = info.algo.parse()?;
    let mut config = dir.read_config(algo)?;
    if let Some(s) = args.steps {
        config.set_total_timesteps(s);
    }
    config.validate()?;
    let latest = dir.file(runlog::LATEST_CHECKPOINT);
    if !latest.is_file() {
        bail!(
            "{} has no checkpoint yet (checkpoints/latest.safetensors); start it again with `rlforge train`",
            dir.path().display()
        );
    }
    let ck = checkpoint::load::<serde_json::Value>(&latest)?;
    let (update, step) = (ck.state.update, ck.state.global_step);
    if !args.quiet {
        eprintln!(
            "resuming {} from update {update} ({step} steps) to {} steps",
            dir.path().display(),
            config.total_timesteps()
        );
    }
    if let AlgoConfig::A3c(c) = &config {
        if c.workers > 1 {
            // Printed even with --quiet: it qualifies what the resumed run is.
            eprintln!(
                "note: A3C with {} workers is not bit-identical to an uninterrupted run \
                 (its workers' updates apply in the order they finish); with workers = 1 it is",
                c.workers
            );
        }
    }
    info.command_line.push(std::env::args().collect());
    info.status = RunStatus::Running;
    info.error = None;
    info.finished_utc = None;
    dir.write_info(&info)?;
    // Wall time so far is carried by the logs; resumes add to it.
    let logger = RunLogger::resume(&dir, &config, info.eval, update, step)?;
    let seed = info.seed;
    session(Session {
        dir,
        config,
        seed,
        info,
        logger,
        resume_from: Some(latest),
        quiet: args.quiet,
        pause_at: args.stop_after_steps,
        fault: None,
    })
}
