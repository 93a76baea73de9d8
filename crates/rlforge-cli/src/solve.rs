//! `rlforge solve`: values, greedy policy, Q and A of a tabular MDP, as text, JSON or a PNG.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::ValueEnum;
use rlforge_mdp::grid::{self, Glyphs};
use rlforge_mdp::solve::{self, SolveOptions};
use rlforge_mdp::{Mdp, Policy};
use serde_json::json;

use crate::load::{self, Loaded};
use crate::output::{duration, num, print, print_json};

/// Arguments of `rlforge solve`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Presets: russell-norvig-4x3, lecture-3x4, frozenlake-4x4[-slippery], \
frozenlake-8x8[-slippery], cliffwalking (see `rlforge solve --list`)."
)]
pub struct Args {
    /// A preset name, a grid map file (.map/.txt/.grid) or an MDP file (.json/.toml).
    #[arg(required_unless_present = "list")]
    target: Option<String>,
    /// Algorithm: value iteration, Gauss–Seidel VI, policy iteration, modified PI, or
    /// evaluation of --policy.
    #[arg(long, value_enum, default_value_t = Algo::Vi)]
    algo: Algo,
    /// Policy to evaluate with --algo eval: `uniform` or a policy file (JSON/TOML with
    /// `actions = [...]` one per state, or `table = [[...]]` of π(a|s)).
    #[arg(long)]
    policy: Option<String>,
    /// Override the model's discount γ (0 ≤ γ ≤ 1).
    #[arg(long)]
    gamma: Option<f64>,
    /// Accuracy ε of the solve: the policy is ε-optimal and ‖V − V*‖∞ < ε.
    #[arg(long, default_value_t = 1e-6)]
    epsilon: f64,
    /// Solve a finite horizon of H steps by backward induction (prints V_0 and π_0).
    #[arg(long)]
    horizon: Option<usize>,
    /// State whose Q and A to print: an index, a label such as "(2,0)", or `start`.
    #[arg(long)]
    state: Option<String>,
    /// Worker threads for sweeps (results are identical for any count; 0 = all cores).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Decimals shown in the value table.
    #[arg(long, default_value_t = 3)]
    decimals: usize,
    /// Plain ASCII arrows (^ > v <) instead of Unicode.
    #[arg(long)]
    ascii: bool,
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
    /// Draw a heatmap of V with policy arrows to this PNG file (grid worlds only).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// List the presets and exit.
    #[arg(long)]
    list: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Algo {
    /// Value iteration (Jacobi).
    Vi,
    /// Gauss–Seidel value iteration.
    Gs,
    /// Policy iteration (exact evaluation).
    Pi,
    /// Modified policy iteration.
    Mpi,
    /// Evaluate --policy (default uniform).
    Eval,
}

/// What a solve produced, whichever way it was computed.
struct Outcome {
    method: String,
    v: Vec<f64>,
    q: Vec<f64>,
    policy: Vec<Option<usize>>,
    /// The policy whose advantages are reported (the greedy one, or the evaluated one).
    eval_policy: Policy,
    iterations: Option<usize>,
    residual: Option<f64>,
    elapsed: std::time::Duration,
}

/// Runs `rlforge solve`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.list {
        let mut s = String::new();
        for p in grid::presets() {
            let g = grid::preset(p)?;
            let _ = writeln!(
                s,
                "{p:<26} {}x{} grid, {} states, gamma {}",
                g.n_rows(),
                g.n_cols(),
                g.n_states(),
                g.gamma()
            );
        }
        print(&s)?;
        return Ok(ExitCode::SUCCESS);
    }
    let target = args.target.as_deref().unwrap_or_default();
    let Loaded {
        name,
        mdp,
        grid: world,
    } = load::load(target, args.gamma)?;
    if args.policy.is_some() && args.algo != Algo::Eval {
        anyhow::bail!(
            "--policy is only used with --algo eval (got --algo {:?})",
            args.algo
        );
    }
    if args.horizon.is_some() && args.algo != Algo::Vi {
        anyhow::bail!("--horizon solves by backward induction; it does not combine with --algo");
    }
    let opts = SolveOptions {
        epsilon: args.epsilon,
        threads: args.threads,
        ..Default::default()
    };
    opts.validate()?;
    let state = load::state(args.state.as_deref(), &mdp)?;

    if let Some(h) = args.horizon {
        return finite(&args, &name, &mdp, world.as_ref(), h);
    }
    let out = compute(&args, &mdp, &opts)?;
    let adv = solve::advantages(&mdp, &out.eval_policy, &out.v)?;

    if let (Some(path), Some(g)) = (&args.plot, &world) {
        rlforge_mdp::plot::heatmap_png(g, &out.v, Some(&out.policy), path)
            .with_context(|| format!("writing --plot {}", path.display()))?;
    } else if args.plot.is_some() {
        anyhow::bail!("--plot draws grid worlds only; {name} is not a grid world");
    }

    if args.json {
        print_json(&json_report(&name, &mdp, &out, &adv, state))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = String::new();
    header(&mut s, &name, &mdp);
    let _ = write!(s, "{}", out.method);
    if let (Some(it), Some(res)) = (out.iterations, out.residual) {
        let _ = write!(s, ": {it} iterations, residual {res:.2e}");
    }
    let _ = writeln!(
        s,
        ", {} (epsilon {:e})\n",
        duration(out.elapsed),
        args.epsilon
    );
    let glyphs = if args.ascii {
        Glyphs::Ascii
    } else {
        Glyphs::Unicode
    };
    match &world {
        Some(g) => {
            let _ = writeln!(s, "V");
            s += &grid::render_values(g, &out.v, args.decimals)?;
            let _ = writeln!(s, "\npolicy");
            s += &grid::render_policy_with(g, &out.policy, glyphs)?;
        }
        None => table(&mut s, &mdp, &out.v, &out.policy, args.decimals),
    }
    state_detail(&mut s, &mdp, &out.q, &adv, state, args.decimals)?;
    if let Some(p) = &args.plot {
        let _ = writeln!(s, "\nheatmap written to {}", p.display());
    }
    print(&s)?;
    Ok(ExitCode::SUCCESS)
}

fn compute(args: &Args, mdp: &Mdp, opts: &SolveOptions) -> anyhow::Result<Outcome> {
    if args.algo == Algo::Eval {
        let spec = args.policy.as_deref().unwrap_or("uniform");
        let policy = load::policy(spec, mdp)?;
        let t0 = std::time::Instant::now();
        let (v, iterations, residual, method) = if mdp.n_states() <= solve::EXACT_EVAL_MAX_STATES {
            (
                solve::evaluate_exact(mdp, &policy)?,
                None,
                None,
                "exact policy evaluation".to_string(),
            )
        } else {
            let e = solve::evaluate_iterative(mdp, &policy, opts.epsilon, opts.max_iterations)?;
            (
                e.v,
                Some(e.iterations),
                Some(e.residual),
                "iterative policy evaluation".to_string(),
            )
        };
        let elapsed = t0.elapsed();
        let q = solve::q_values(mdp, &v)?;
        let mode = policy.mode(mdp);
        return Ok(Outcome {
            method: format!("{method} of policy {spec}"),
            v,
            q,
            policy: mode,
            eval_policy: policy,
            iterations,
            residual,
            elapsed,
        });
    }
    let sol = match args.algo {
        Algo::Vi => solve::value_iteration(mdp, opts)?,
        Algo::Gs => solve::gauss_seidel(mdp, opts)?,
        Algo::Pi => solve::policy_iteration(mdp, opts)?,
        Algo::Mpi => solve::modified_policy_iteration(mdp, opts)?,
        Algo::Eval => unreachable!("handled above"),
    };
    let greedy = Policy::greedy(mdp, &sol.q);
    Ok(Outcome {
        method: sol.method.to_string(),
        v: sol.v,
        q: sol.q,
        policy: sol.policy,
        eval_policy: greedy,
        iterations: Some(sol.iterations),
        residual: Some(sol.residual),
        elapsed: sol.elapsed,
    })
}

fn header(s: &mut String, name: &str, mdp: &Mdp) {
    let terminal = mdp.terminal().iter().filter(|t| **t).count();
    let _ = writeln!(
        s,
        "{name}: {} states ({terminal} terminal), {} actions, gamma {}",
        mdp.n_states(),
        mdp.n_actions(),
        mdp.gamma()
    );
}

fn label(mdp: &Mdp, s: usize) -> String {
    mdp.state_labels()
        .map_or_else(|| s.to_string(), |l| l[s].clone())
}

fn table(s: &mut String, mdp: &Mdp, v: &[f64], policy: &[Option<usize>], decimals: usize) {
    let _ = writeln!(s, "{:>6}  {:<12} {:>12}  action", "state", "label", "V");
    for st in 0..mdp.n_states() {
        let a = policy[st].map_or("(terminal)".to_string(), |a| mdp.action_labels()[a].clone());
        let _ = writeln!(
            s,
            "{st:>6}  {:<12} {:>12.*}  {a}",
            label(mdp, st),
            decimals,
            v[st]
        );
    }
}

fn state_detail(
    s: &mut String,
    mdp: &Mdp,
    q: &[f64],
    adv: &[f64],
    state: usize,
    decimals: usize,
) -> anyhow::Result<()> {
    let _ = writeln!(s, "\nQ and A at state {state} {}", label(mdp, state));
    if mdp.is_terminal(state) {
        let _ = writeln!(s, "  (terminal: no actions)");
        return Ok(());
    }
    let qs = solve::state_view(mdp, q, state)?;
    let advs = solve::state_view(mdp, adv, state)?;
    let _ = writeln!(s, "  {:<10} {:>12} {:>12}", "action", "Q", "A");
    for ((a, qv), (_, av)) in qs.iter().zip(&advs) {
        let _ = writeln!(
            s,
            "  {:<10} {:>12.*} {:>12.*}",
            mdp.action_labels()[*a],
            decimals,
            qv,
            decimals,
            av
        );
    }
    Ok(())
}

fn per_state_table(mdp: &Mdp, per_row: &[f64]) -> serde_json::Value {
    (0..mdp.n_states())
        .map(|s| {
            let mut row = vec![serde_json::Value::Null; mdp.n_actions()];
            for r in mdp.rows(s) {
                row[mdp.row_action(r)] = num(per_row[r]);
            }
            serde_json::Value::Array(row)
        })
        .collect()
}

fn json_report(
    name: &str,
    mdp: &Mdp,
    out: &Outcome,
    adv: &[f64],
    state: usize,
) -> serde_json::Value {
    json!({
        "model": {
            "name": name,
            "states": mdp.n_states(),
            "actions": mdp.n_actions(),
            "gamma": mdp.gamma(),
            "state_labels": mdp.state_labels(),
            "action_labels": mdp.action_labels(),
            "terminal": mdp.terminal(),
        },
        "method": out.method,
        "iterations": out.iterations,
        "residual": out.residual.map(num),
        "seconds": out.elapsed.as_secs_f64(),
        "v": out.v.iter().map(|&x| num(x)).collect::<Vec<_>>(),
        "policy": out.policy,
        "q": per_state_table(mdp, &out.q),
        "advantage": per_state_table(mdp, adv),
        "state": state,
    })
}

fn finite(
    args: &Args,
    name: &str,
    mdp: &Mdp,
    world: Option<&grid::GridWorld>,
    h: usize,
) -> anyhow::Result<ExitCode> {
    let fh = solve::finite_horizon(mdp, h)?;
    if args.json {
        print_json(&json!({
            "model": { "name": name, "states": mdp.n_states(), "actions": mdp.n_actions(), "gamma": mdp.gamma() },
            "method": "finite-horizon backward induction",
            "horizon": h,
            "seconds": fh.elapsed.as_secs_f64(),
            "v": fh.v.iter().map(|v| v.iter().map(|&x| num(x)).collect::<Vec<_>>()).collect::<Vec<_>>(),
            "policy": fh.policy,
        }))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = String::new();
    header(&mut s, name, mdp);
    let _ = writeln!(
        s,
        "finite-horizon backward induction, H = {h}, {}\n",
        duration(fh.elapsed)
    );
    let v0 = &fh.v[0];
    let empty = vec![None; mdp.n_states()];
    let p0 = fh.policy.first().unwrap_or(&empty);
    let glyphs = if args.ascii {
        Glyphs::Ascii
    } else {
        Glyphs::Unicode
    };
    match world {
        Some(g) => {
            let _ = writeln!(s, "V_0");
            s += &grid::render_values(g, v0, args.decimals)?;
            let _ = writeln!(s, "\npolicy at t = 0");
            s += &grid::render_policy_with(g, p0, glyphs)?;
        }
        None => table(&mut s, mdp, v0, p0, args.decimals),
    }
    print(&s)?;
    Ok(ExitCode::SUCCESS)
}
