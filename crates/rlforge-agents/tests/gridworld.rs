//! The lecture's 3x4 grid world, checked against the exact solvers: after training, each
//! algorithm's greedy policy equals value iteration's in every non-terminal state without
//! tied optimal actions, and its critic matches the exact `V^π` of its own stochastic
//! policy within 0.05 (`rlforge_agents::tabular`).
//!
//! Training uses exploring starts (every free cell is a start cell, uniformly) so that every
//! state is visited; the optimal policy and `V^π` do not depend on the start distribution.
//! One-hot observations, γ = 0.9 as the model, a 100-step time limit (bootstrapped).

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::algo::Algorithm;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::tabular::{TabularReport, compare_with_exact};
use rlforge_agents::train::{RunOptions, TrainResult};
use rlforge_agents::{AgentsError, Result};
use rlforge_core::Env;
use rlforge_core::wrappers::TimeLimit;
use rlforge_envs::toy_text::{MdpEnv, ObsEncoding};
use rlforge_mdp::GridWorld;
use rlforge_mdp::grid::preset_source;

/// The lecture's 3x4 world with every free cell a start cell.
fn exploring_starts_grid() -> GridWorld {
    let src = preset_source("lecture-3x4").unwrap();
    let (header, map) = src.split_once("---\n").unwrap();
    let text = format!("{header}---\n{}", map.replace('.', "S"));
    GridWorld::parse(&text).unwrap()
}

fn grid_env() -> MdpEnv {
    MdpEnv::from_grid(&exploring_starts_grid())
        .unwrap()
        .with_encoding(ObsEncoding::OneHot)
        .unwrap()
}

fn factory(_: usize) -> Result<Box<dyn Env>> {
    Ok(Box::new(
        TimeLimit::new(grid_env(), 100).map_err(AgentsError::from)?,
    ))
}

fn check(name: &str, mut result: TrainResult) -> TabularReport {
    let env = grid_env();
    let r = compare_with_exact(&mut result.policy, &env, 1e-6).unwrap();
    eprintln!(
        "{name}: {} states compared ({} ties), mismatches {:?}, critic max error {:.4} at state {}",
        r.compared.len(),
        r.ties.len(),
        r.greedy_mismatches,
        r.critic_max_error,
        r.critic_worst_state
    );
    assert!(r.compared.len() >= 8, "{name}: {:?}", r.compared);
    assert!(r.greedy_matches(), "{name}: {:?}", r.greedy_mismatches);
    assert!(
        r.critic_max_error <= 0.05,
        "{name}: critic {:?} vs exact {:?}",
        r.critic,
        r.exact_v
    );
    r
}

fn opts() -> RunOptions<'static> {
    RunOptions {
        env_factory: Some(&factory),
        ..RunOptions::default()
    }
}

fn ppo_run(seed: u64) -> TrainResult {
    let mut config = PpoConfig {
        env_id: "lecture-3x4".into(),
        total_timesteps: 60_000,
        num_envs: 8,
        n_steps: 64,
        gamma: 0.9,
        gae_lambda: 0.95,
        learning_rate: 3e-3,
        ent_coef: 0.003,
        ..PpoConfig::default()
    };
    config.policy.hidden = vec![64];
    ppo::Ppo::train_with(&config, seed, opts()).unwrap()
}

fn a2c_run(seed: u64) -> TrainResult {
    let mut config = A2cConfig {
        env_id: "lecture-3x4".into(),
        total_timesteps: 200_000,
        num_envs: 8,
        gamma: 0.9,
        learning_rate: 2e-3,
        anneal_lr: true,
        ent_coef: 0.003,
        ..A2cConfig::default()
    };
    config.policy.hidden = vec![64];
    a2c::A2c::train_with(&config, seed, opts()).unwrap()
}

#[test]
fn ppo_matches_value_iteration_on_the_lecture_grid() {
    check("ppo seed 0", ppo_run(0));
}

#[test]
fn a2c_matches_value_iteration_on_the_lecture_grid() {
    check("a2c seed 0", a2c_run(0));
}

/// Seeds 0-4 of every algorithm (`--ignored --nocapture` prints one line per run).
#[test]
#[ignore]
fn five_seeds_on_the_lecture_grid() {
    for seed in 0..5 {
        check(&format!("ppo seed {seed}"), ppo_run(seed));
        check(&format!("a2c seed {seed}"), a2c_run(seed));
    }
}
