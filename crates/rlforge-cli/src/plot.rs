//! `rlforge plot <run>... --out file.png`: the evaluation curves of several runs (mean
//! with min-max band against env steps) in one chart.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use rlforge_run::plot::{LineChart, PALETTE, Series};
use rlforge_run::runlog::RunDir;

use crate::output::print;

/// Arguments of `rlforge plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folders (each needs an eval.csv).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long, short)]
    out: PathBuf,
    /// Chart title [default: the env of the first run].
    #[arg(long)]
    title: Option<String>,
    /// Leave out the min-max bands.
    #[arg(long)]
    no_band: bool,
}

/// Runs `rlforge plot`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut chart = LineChart::new("", "env steps", "eval return");
    let mut envs = Vec::new();
    for (i, run) in args.runs.iter().enumerate() {
        let dir = RunDir::open(run)?;
        let info = dir.read_info()?;
        let evals = dir
            .read_evals()
            .with_context(|| format!("reading the evaluations of {}", run.display()))?;
        anyhow::ensure!(
            !evals.is_empty(),
            "{} has no evaluations in eval.csv yet",
            run.display()
        );
        let name = run.file_name().map_or_else(
            || run.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let pts = evals
            .iter()
            .map(|e| (e.global_step as f64, e.mean))
            .collect();
        let mut s = Series::new(name, PALETTE[i % PALETTE.len()], pts);
        if !args.no_band {
            s = s.with_band(
                evals
                    .iter()
                    .map(|e| (e.global_step as f64, e.min, e.max))
                    .collect(),
            );
        }
        chart.series.push(s);
        if !envs.contains(&info.env_id) {
            envs.push(info.env_id);
        }
    }
    chart.title = args.title.unwrap_or_else(|| envs.join(" / "));
    chart
        .write_png(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    print(&format!(
        "wrote {} ({} run(s))\n",
        args.out.display(),
        args.runs.len()
    ))?;
    Ok(ExitCode::SUCCESS)
}
