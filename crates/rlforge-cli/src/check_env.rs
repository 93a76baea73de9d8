//! `rlforge check-env <id>`: runs the environment checker and reports each finding.

use std::process::ExitCode;

use rlforge_core::{CheckOptions, check_env};
use rlforge_envs::MdpEnv;
use rlforge_envs::registry::{self, EnvKind, MakeOptions, RegisteredEnv};

use crate::output::print;

/// Arguments of `rlforge check-env`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A registered id, e.g. `CartPole-v1` (see `rlforge envs`).
    id: String,
    /// Seed of the checker's rollouts.
    #[arg(long, default_value_t = 123)]
    seed: u64,
    /// Steps per rollout.
    #[arg(long, default_value_t = 100)]
    steps: usize,
}

/// Runs `rlforge check-env`: exit 0 if nothing is found, 2 otherwise.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec = registry::spec(&args.id)?;
    let options = MakeOptions::default();
    let mut env = registry::make(spec.id, &options)?;
    // An env without randomness (CliffWalking-v1) rightly ignores its seed: don't flag it.
    let seed_sensitive = match spec.kind {
        EnvKind::FrozenLake | EnvKind::CliffWalking | EnvKind::Taxi => {
            MdpEnv::from_kwargs(spec, &options.kwargs)?.is_stochastic()
        }
        _ => true,
    };
    let check = CheckOptions {
        seed: args.seed,
        steps: args.steps,
        seed_sensitive,
    };
    let findings = check_env(&mut *env, &check);
    let mut out = String::new();
    if findings.is_empty() {
        out.push_str(&format!("{}: ok (no findings)\n", spec.id));
        print(&out)?;
        return Ok(ExitCode::SUCCESS);
    }
    out.push_str(&format!("{}: {} finding(s)\n", spec.id, findings.len()));
    for f in &findings {
        out.push_str(&format!("  - {f}\n"));
    }
    print(&out)?;
    Ok(ExitCode::from(2))
}
