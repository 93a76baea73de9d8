//! `rlforge train <q_learning|sarsa|expected_sarsa|n_step_sarsa> <env>`: tabular TD
//! control ([`rlforge_agents::td`]) on a toy-text env (FrozenLake-v1, FrozenLake8x8-v1,
//! CliffWalking-v1, Taxi-v3) or a grid preset, printing the learned values, greedy policy
//! and Q table the way `rlforge solve` prints an exact solution.
//!
//! A separate path from the network algorithms' `train`: no run folder, checkpoints or
//! periodic evaluation (a tabular run takes well under a second); the config is a
//! [`TdConfig`] filled by `--config`, `--set` and `--steps`.

use std::fmt::Write as _;
use std::process::ExitCode;
use std::str::FromStr;

use anyhow::{Context, bail};
use rlforge_agents::td::{self, Control, TdConfig};
use rlforge_envs::registry;
use rlforge_envs::toy_text::{MdpEnv, ObsEncoding};
use rlforge_mdp::Mdp;
use rlforge_mdp::grid::{self, Glyphs};

use crate::output::print;

/// A tabular TD control method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// [`td::q_learning`].
    QLearning,
    /// [`td::sarsa`].
    Sarsa,
    /// [`td::expected_sarsa`].
    ExpectedSarsa,
    /// [`td::n_step_sarsa`].
    NStepSarsa,
}

/// The names `train` accepts for the tabular methods.
pub const NAMES: &str = "q_learning, sarsa, expected_sarsa, n_step_sarsa";

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().replace('-', "_").as_str() {
            "q_learning" | "qlearning" => Ok(Method::QLearning),
            "sarsa" => Ok(Method::Sarsa),
            "expected_sarsa" => Ok(Method::ExpectedSarsa),
            "n_step_sarsa" => Ok(Method::NStepSarsa),
            _ => Err(format!("unknown tabular method {s:?} (expected {NAMES})")),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::QLearning => "q_learning",
            Method::Sarsa => "sarsa",
            Method::ExpectedSarsa => "expected_sarsa",
            Method::NStepSarsa => "n_step_sarsa",
        })
    }
}

/// The env `id` names as an [`MdpEnv`] with index observations, and its registry time
/// limit (grid presets have none).
fn tabular_env(id: &str) -> anyhow::Result<(MdpEnv, Option<u64>)> {
    let env = match id {
        "FrozenLake-v1" => MdpEnv::frozen_lake("4x4", true)?,
        "FrozenLake8x8-v1" => MdpEnv::frozen_lake("8x8", true)?,
        "CliffWalking-v1" => MdpEnv::cliff_walking(false)?,
        "Taxi-v3" => MdpEnv::taxi()?,
        _ if grid::resolve_preset(id).is_some() => {
            return Ok((MdpEnv::grid_preset(id, ObsEncoding::Index)?, None));
        }
        _ => bail!(
            "{id}: the tabular methods train on FrozenLake-v1, FrozenLake8x8-v1, CliffWalking-v1, \
             Taxi-v3 or a grid preset ({})",
            grid::presets().join(", ")
        ),
    };
    Ok((env, registry::spec(id)?.max_episode_steps))
}

/// Trains `method` on `env_id` and prints the result.
pub fn run(
    method: Method,
    env_id: &str,
    config_file: Option<&std::path::Path>,
    set: &[(String, String)],
    steps: Option<u64>,
    seed: u64,
    quiet: bool,
) -> anyhow::Result<ExitCode> {
    let (env, limit) = tabular_env(env_id)?;
    let mut config = TdConfig {
        max_episode_steps: limit,
        ..TdConfig::default()
    };
    if let Some(path) = config_file {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading --config {}", path.display()))?;
        let table: toml::Table =
            toml::from_str(&text).with_context(|| format!("in --config {}", path.display()))?;
        for (k, v) in table {
            config
                .set(&k, &v.to_string())
                .with_context(|| format!("in --config {}", path.display()))?;
        }
    }
    for (k, v) in set {
        config.set(k, v).context("in --set")?;
    }
    if let Some(s) = steps {
        config.total_timesteps = s;
    }
    let gamma = config.validate(env.mdp())?;
    if !quiet {
        eprintln!(
            "training {method} on {env_id} (seed {seed}, {} steps, gamma {gamma})",
            config.total_timesteps
        );
    }
    let t0 = std::time::Instant::now();
    let r = match method {
        Method::QLearning => td::q_learning(&env, &config, seed)?,
        Method::Sarsa => td::sarsa(&env, &config, seed)?,
        Method::ExpectedSarsa => td::expected_sarsa(&env, &config, seed)?,
        Method::NStepSarsa => td::n_step_sarsa(&env, &config, seed)?,
    };
    let elapsed = t0.elapsed();
    print(&report(method, env_id, &env, &r, elapsed)?)?;
    Ok(ExitCode::SUCCESS)
}

fn report(
    method: Method,
    env_id: &str,
    env: &MdpEnv,
    r: &Control,
    elapsed: std::time::Duration,
) -> anyhow::Result<String> {
    let mdp = env.mdp();
    let mut s = String::new();
    let terminal = mdp.terminal().iter().filter(|t| **t).count();
    let _ = writeln!(
        s,
        "{env_id}: {} states ({terminal} terminal), {} actions, gamma {}",
        mdp.n_states(),
        mdp.n_actions(),
        r.gamma
    );
    let n = r.episodes.returns.len();
    let last = &r.episodes.returns[n.saturating_sub(100)..];
    let mean = last.iter().sum::<f64>() / last.len().max(1) as f64;
    let _ = writeln!(
        s,
        "{method}: {} steps, {n} episodes, mean return of the last {} episodes {mean:.3}, {}\n",
        r.timesteps,
        last.len(),
        crate::output::duration(elapsed)
    );
    if let Some(g) = env.grid() {
        let _ = writeln!(s, "V = max_a Q");
        s += &grid::render_values(g, &r.v, 3)?;
        let _ = writeln!(s, "\ngreedy policy");
        s += &grid::render_policy_with(g, &r.greedy, Glyphs::Unicode)?;
    }
    let _ = writeln!(s, "\nQ");
    q_table(&mut s, mdp, r);
    Ok(s)
}

/// One line per state: its label, Q of every action, V and the greedy action.
fn q_table(s: &mut String, mdp: &Mdp, r: &Control) {
    let labels = mdp.action_labels();
    let _ = write!(s, "{:>6}  {:<12}", "state", "label");
    for l in labels {
        let _ = write!(s, " {l:>9}");
    }
    let _ = writeln!(s, " {:>9}  action", "V");
    for st in 0..mdp.n_states() {
        let label = mdp
            .state_labels()
            .map_or_else(|| st.to_string(), |l| l[st].clone());
        let _ = write!(s, "{st:>6}  {label:<12}");
        for a in 0..mdp.n_actions() {
            match mdp.row(st, a) {
                Some(row) => {
                    let _ = write!(s, " {:>9.3}", r.q[row]);
                }
                None => {
                    let _ = write!(s, " {:>9}", "-");
                }
            }
        }
        let action = r.greedy[st].map_or("(terminal)".to_string(), |a| labels[a].clone());
        let _ = writeln!(s, " {:>9.3}  {action}", r.v[st]);
    }
}
