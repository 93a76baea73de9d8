//! `rlforge chain`: the Markov chain a policy induces on a model — μ_k after k steps
//! (μ_{t+1} = T μ_t, as in the lecture), the stationary distribution, or the discounted
//! state-visitation distribution.

use std::fmt::Write as _;
use std::process::ExitCode;

use rlforge_mdp::Policy;
use rlforge_mdp::chain::MarkovChain;
use rlforge_mdp::solve::{self, SolveOptions};
use serde_json::json;

use crate::load;
use crate::output::{num, print, print_json};

/// Arguments of `rlforge chain`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A preset name, a grid map file or an MDP file.
    target: String,
    /// The policy: `uniform`, `optimal` (value iteration's greedy policy) or a policy file.
    #[arg(long, default_value = "uniform")]
    policy: String,
    /// Number of steps k to propagate the start distribution.
    #[arg(long, default_value_t = 1)]
    steps: usize,
    /// Start in this state (index or label) instead of the model's start distribution.
    #[arg(long)]
    start: Option<String>,
    /// Print the stationary distribution instead of μ_k.
    #[arg(long, conflicts_with = "discounted")]
    stationary: bool,
    /// Print the discounted state-visitation distribution (1−γ) Σ_t γ^t μ_t instead of μ_k.
    #[arg(long)]
    discounted: bool,
    /// Override the model's discount γ.
    #[arg(long)]
    gamma: Option<f64>,
    /// Decimals shown.
    #[arg(long, default_value_t = 4)]
    decimals: usize,
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
}

/// Runs `rlforge chain`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let loaded = load::load(&args.target, args.gamma)?;
    let mdp = &loaded.mdp;
    let policy = if args.policy == "optimal" {
        let sol = solve::value_iteration(mdp, &SolveOptions::default())?;
        Policy::greedy(mdp, &sol.q)
    } else {
        load::policy(&args.policy, mdp)?
    };
    let chain = MarkovChain::from_policy(mdp, &policy)?;
    let mu0 = match &args.start {
        Some(spec) => {
            let s = load::state(Some(spec), mdp)?;
            let mut d = vec![0.0; mdp.n_states()];
            d[s] = 1.0;
            d
        }
        None => mdp.start().to_vec(),
    };
    let (what, mu) = if args.stationary {
        ("stationary distribution".to_string(), chain.stationary()?)
    } else if args.discounted {
        (
            format!("discounted visitation (gamma {})", mdp.gamma()),
            chain.discounted_visitation(&mu0, mdp.gamma())?,
        )
    } else {
        (
            format!("mu_{} (after {} steps)", args.steps, args.steps),
            chain.propagate(&mu0, args.steps)?,
        )
    };
    if args.json {
        print_json(&json!({
            "model": loaded.name,
            "policy": args.policy,
            "what": what,
            "steps": args.steps,
            "distribution": mu.iter().map(|&x| num(x)).collect::<Vec<_>>(),
            "state_labels": mdp.state_labels(),
        }))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = format!("{}: {what} under policy {}\n", loaded.name, args.policy);
    match &loaded.grid {
        Some(g) => s += &grid_layout(g, &mu, args.decimals),
        None => {
            for (i, p) in mu.iter().enumerate() {
                let l = mdp
                    .state_labels()
                    .map_or_else(|| i.to_string(), |l| l[i].clone());
                let _ = writeln!(s, "{i:>6}  {l:<12} {p:.*}", args.decimals);
            }
        }
    }
    print(&s)?;
    Ok(ExitCode::SUCCESS)
}

/// A distribution laid out as the grid: one number per cell, walls as `#`.
fn grid_layout(g: &rlforge_mdp::GridWorld, mu: &[f64], decimals: usize) -> String {
    let cells: Vec<String> = (0..g.n_rows())
        .flat_map(|r| (0..g.n_cols()).map(move |c| (r, c)))
        .map(|(r, c)| match g.state_at(r, c) {
            Some(s) => format!("{:.*}", decimals, mu[s]),
            None => "#".to_string(),
        })
        .collect();
    let width = cells.iter().map(|c| c.chars().count()).max().unwrap_or(1);
    let mut out = String::new();
    for row in cells.chunks(g.n_cols().max(1)) {
        let line: Vec<String> = row.iter().map(|c| format!("{c:>width$}")).collect();
        out += line.join("  ").trim_end();
        out.push('\n');
    }
    out
}
