//! `rlforge eval <run>`: evaluate a run's policy (final, or latest checkpoint) over N
//! episodes with its normaliser, deterministically (the mode) or by sampling.

use std::path::PathBuf;
use std::process::ExitCode;

use rlforge_agents::eval::evaluate;
use rlforge_envs::registry;
use rlforge_run::runlog::EvalSummary;
use serde_json::json;

use crate::output::{num, print, print_json};
use crate::run_policy::load_run_policy_seeded;

/// Arguments of `rlforge eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run folder, or a policy or checkpoint file (`.safetensors`, e.g. from the Python
    /// package's `model.save`).
    run: PathBuf,
    /// Episodes (the registry's thresholds are means over 100).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    episodes: u64,
    /// Episode k is reset with seed + k; sampling (--stochastic) is seeded with it too.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample actions from the policy instead of taking its mode.
    #[arg(long)]
    stochastic: bool,
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
}

/// Runs `rlforge eval`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut p = load_run_policy_seeded(&args.run, args.seed)?;
    let env_id = p.env_id().to_owned();
    let file = p.file().to_path_buf();
    let step = p.global_step();
    let (policy, normalizer) = p.parts_mut();
    let r = evaluate(
        policy,
        &env_id,
        args.episodes as usize,
        !args.stochastic,
        args.seed,
        Some(normalizer),
    )?;
    let e = EvalSummary::of(&r, step, 0.0);
    let threshold = registry::spec(&env_id)
        .ok()
        .and_then(|s| s.reward_threshold);
    if args.json {
        print_json(&json!({
            "run": args.run,
            "policy_file": file,
            "env_id": env_id,
            "global_step": step,
            "deterministic": !args.stochastic,
            "episodes": e.episodes,
            "mean": num(e.mean),
            "std": num(e.std),
            "min": num(e.min),
            "max": num(e.max),
            "returns": r.returns,
            "lengths": r.lengths,
            "reward_threshold": threshold,
            "solved": threshold.map(|t| e.mean >= t),
        }))?;
        return Ok(ExitCode::SUCCESS);
    }
    let verdict = match threshold {
        Some(t) if e.mean >= t => format!(" (solved: threshold {t})"),
        Some(t) => format!(" (threshold {t} not reached)"),
        None => String::new(),
    };
    let mean_len = r.lengths.iter().sum::<u64>() as f64 / r.lengths.len() as f64;
    print(&format!(
        "policy  {} ({env_id}, {step} training steps)\nreturn  {:.2} ± {:.2} over {} {} episodes, min {}, max {}{verdict}\nlength  {mean_len:.1} steps on average\n",
        file.display(),
        e.mean,
        e.std,
        e.episodes,
        if args.stochastic {
            "stochastic"
        } else {
            "deterministic"
        },
        e.min,
        e.max,
    ))?;
    Ok(ExitCode::SUCCESS)
}
