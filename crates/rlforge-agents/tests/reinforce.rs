//! REINFORCE contract tests: CartPole learning with a small budget, validation, determinism,
//! resume, truncation bootstrap, continuous actions, the lecture's grid world against the
//! exact solvers, the gradient variance of the baselines, and (ignored) the 5-seed table.

mod common;

use rlforge_agents::algo::Algorithm;
use std::time::Instant;

use rlforge_agents::eval::{evaluate, evaluate_env};
use rlforge_agents::policy::Policy;
use rlforge_agents::reinforce::{self, Baseline, ReinforceConfig, ReturnMode};
use rlforge_agents::reinforce::{EpisodeBatch, EpisodeCollector, Scratch, reinforce_gradient};
use rlforge_agents::rollout::Normalizer;
use rlforge_agents::tabular::{compare_with_exact, observation};
use rlforge_agents::train::{Control, RunOptions, UpdateMetrics, make_vector_env};
use rlforge_core::Env;
use rlforge_core::Rng;
use rlforge_core::testing::IdentityEnvBox;
use rlforge_core::wrappers::TimeLimit;
use rlforge_envs::toy_text::{MdpEnv, ObsEncoding};
use rlforge_nn::Parameters;

use common::{assert_bit_identical, assert_resume_is_bit_identical, mean_100_reached, temp_dir};

/// Steps until the mean of the last 100 training episodes first reaches 475 (the
/// CartPole-v1 registry threshold), if it does.
fn steps_to_threshold(config: &ReinforceConfig, seed: u64) -> (Option<u64>, f64, u64, f64) {
    let mut window: Vec<f64> = Vec::new();
    let mut first: Option<u64> = None;
    let mut cb = |m: &UpdateMetrics| {
        if mean_100_reached(&mut window, m) && first.is_none() {
            first = Some(m.global_step);
        }
        Control::Continue
    };
    let t = Instant::now();
    let mut r = reinforce::Reinforce::train_with(
        config,
        seed,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let secs = t.elapsed().as_secs_f64();
    let e = evaluate(
        &mut r.policy,
        &config.env_id,
        100,
        true,
        10_000 + seed,
        None,
    )
    .unwrap();
    (first, e.mean, r.global_step, secs)
}

#[test]
#[ignore]
fn measure_reinforce_cartpole_5_seeds() {
    let config = ReinforceConfig::default();
    println!(
        "| seed | steps to mean 475 (last 100 episodes) | final eval mean (100 ep, deterministic) | steps | s |"
    );
    println!("|---|---|---|---|---|");
    let mut solved = 0;
    for seed in 0..5u64 {
        let (first, eval, steps, secs) = steps_to_threshold(&config, seed);
        solved += usize::from(first.is_some());
        println!(
            "| {seed} | {} | {eval:.1} | {steps} | {secs:.1} |",
            first.map_or("not reached".to_owned(), |s| s.to_string())
        );
    }
    println!("solved {solved} / 5");
    // README's claim: 5/5 within the budget.
    assert_eq!(solved, 5, "only {solved} of 5 seeds reached 475");
}

/// The CI learning test: 150k steps, seed 0 (a random policy scores ~22, the threshold is
/// 475).
#[test]
fn reinforce_with_value_baseline_learns_cartpole() {
    let config = ReinforceConfig {
        total_timesteps: 150_000,
        ..ReinforceConfig::default()
    };
    let mut r = reinforce::Reinforce::train(&config, 0).unwrap();
    let e = evaluate(&mut r.policy, "CartPole-v1", 20, true, 123, None).unwrap();
    eprintln!("reinforce 150k: eval mean {} std {}", e.mean, e.std);
    assert!(e.mean >= 400.0, "REINFORCE eval mean {}", e.mean);
}

#[test]
fn validation_names_field_and_value_before_any_work() {
    let cases: Vec<(&str, &str, &str)> = vec![
        ("learning_rate", "0.0", "learning_rate = 0"),
        ("learning_rate", "-1e-3", "learning_rate = -0.001"),
        ("gamma", "1.5", "gamma = 1.5"),
        ("gamma", "-0.1", "gamma = -0.1"),
        ("num_envs", "0", "num_envs = 0"),
        ("episodes_per_update", "0", "episodes_per_update = 0"),
        ("total_timesteps", "0", "total_timesteps = 0"),
        ("vf_coef", "-1", "vf_coef = -1"),
        ("ent_coef", "-0.01", "ent_coef = -0.01"),
        ("max_grad_norm", "0", "max_grad_norm = 0"),
        ("adam_eps", "0", "adam_eps = 0"),
        ("policy.hidden", "[64, 0]", "policy.hidden"),
    ];
    for (k, v, needle) in cases {
        let mut c = ReinforceConfig {
            env_id: "NoSuchEnv-v0".into(),
            ..ReinforceConfig::default()
        };
        c.set(k, v).unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(needle), "{k}={v}: {e}");
        // train() rejects it before building the (unknown) env.
        let e = reinforce::Reinforce::train(&c, 0).unwrap_err().to_string();
        assert!(e.contains(needle), "{k}={v}: {e}");
    }
    let mut c = ReinforceConfig {
        baseline: Baseline::None,
        normalize_advantage: true,
        ..ReinforceConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("normalize_advantage")
    );
    c.normalize_advantage = false;
    c.validate().unwrap();
    let c = ReinforceConfig {
        return_mode: ReturnMode::Full,
        episodes_per_update: 1,
        ..ReinforceConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("episodes_per_update = 1")
    );
    // Enum values and optional fields through overrides; unknown keys are errors.
    let mut c = ReinforceConfig::default();
    c.set("baseline", "optimal_scalar").unwrap();
    c.set("return_mode", "full").unwrap();
    c.set("max_grad_norm", "0.5").unwrap();
    assert_eq!(
        (c.baseline, c.return_mode, c.max_grad_norm),
        (Baseline::OptimalScalar, ReturnMode::Full, Some(0.5))
    );
    assert!(c.set("baseline", "median").is_err());
    assert!(c.set("learning_rat", "1").is_err());
    assert!(toml::from_str::<ReinforceConfig>("bogus = 1").is_err());
    ReinforceConfig::default().validate().unwrap();
}

/// 4 envs and 6 episodes per update, so some envs idle at the end of every batch.
fn small() -> ReinforceConfig {
    ReinforceConfig {
        total_timesteps: 6_000,
        num_envs: 4,
        episodes_per_update: 6,
        ..ReinforceConfig::default()
    }
}

#[test]
fn training_is_bit_identical_for_a_seed_and_any_thread_count() {
    for baseline in [Baseline::Value, Baseline::Optimal] {
        let c = ReinforceConfig {
            baseline,
            ..small()
        };
        let a = assert_bit_identical(&format!("{baseline:?}"), 7, |seed, env_threads| {
            let c = ReinforceConfig {
                env_threads,
                ..c.clone()
            };
            reinforce::Reinforce::train(&c, seed).unwrap()
        });
        assert!(a.updates > 5);
    }
}

#[test]
fn resuming_from_a_checkpoint_is_bit_identical_to_never_stopping() {
    let dir = temp_dir("reinforce-resume");
    let path = dir.join("part.safetensors");
    let base = ReinforceConfig {
        checkpoint_every: 3,
        normalize_observation: true,
        checkpoint_path: Some(path.clone()),
        ..small()
    };
    let r = assert_resume_is_bit_identical("reinforce", &path, 6, |opts| {
        reinforce::Reinforce::train_with(&base, 5, opts).unwrap()
    });
    let (full, resumed) = (r.full, r.resumed);
    assert_eq!(resumed.global_step, full.global_step);
    assert_eq!(resumed.normalizer, full.normalizer);
    // A checkpoint of another architecture is refused, naming what differs.
    let mut wide = base.clone();
    wide.policy.hidden = vec![32, 32];
    let e = reinforce::Reinforce::train_with(
        &wide,
        5,
        RunOptions {
            resume_from: Some(path),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("network"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The REINFORCE critic on the phase env: Monte Carlo reward-to-go (λ = 1) of whole
/// episodes, bootstrapped at truncation from V(final obs) when handling time-outs.
fn phase_values(handle_timeout: bool) -> [f64; common::PHASES] {
    let mut config = ReinforceConfig {
        env_id: "PhaseEnv".into(),
        total_timesteps: 30_000,
        num_envs: 2,
        episodes_per_update: 4,
        gamma: common::PHASE_GAMMA,
        learning_rate: 3e-3,
        handle_timeout_termination: handle_timeout,
        ..ReinforceConfig::default()
    };
    config.policy.hidden = vec![64];
    common::phase_values(|opts| reinforce::Reinforce::train_with(&config, 0, opts).unwrap())
}

/// Truncations bootstrap from V(final observation) (see
/// `common::assert_truncation_bootstrap`).
#[test]
fn truncation_bootstraps_from_the_final_observation() {
    common::assert_truncation_bootstrap("reinforce", 1.0, 0.03, phase_values);
}

fn identity_box(_: usize) -> rlforge_agents::Result<Box<dyn Env>> {
    Ok(Box::new(
        IdentityEnvBox::new(-1.0, 1.0, 1, 0.2, 20).map_err(rlforge_agents::AgentsError::from)?,
    ))
}

/// A Gaussian policy on SB3's continuous identity env (reward 1 when the action is within
/// 0.2 of the observed target; a random policy scores about 2 of 20): γ = 0 makes it a
/// contextual bandit, and the learned mean must track the target.
#[test]
fn gaussian_policy_learns_the_continuous_identity_env() {
    let config = ReinforceConfig {
        env_id: "IdentityEnvBox".into(),
        total_timesteps: 40_000,
        episodes_per_update: 4,
        gamma: 0.0,
        learning_rate: 3e-3,
        ..ReinforceConfig::default()
    };
    let opts = RunOptions {
        env_factory: Some(&identity_box),
        ..RunOptions::default()
    };
    let mut r = reinforce::Reinforce::train_with(&config, 0, opts).unwrap();
    let mut env = identity_box(0).unwrap();
    let e = evaluate_env(&mut r.policy, env.as_mut(), 20, true, 9, None).unwrap();
    let first = r.history[0].episode_returns[0];
    eprintln!("identity box: first episode {first}, eval mean {}", e.mean);
    assert!(e.mean >= 16.0, "eval mean {} of 20", e.mean);
}

fn grid() -> MdpEnv {
    let g = rlforge_mdp::grid::preset("lecture-3x4").unwrap();
    MdpEnv::from_grid(&g)
        .unwrap()
        .with_encoding(ObsEncoding::OneHot)
        .unwrap()
}

/// The grid world with exploring starts: every episode starts in a uniformly drawn
/// non-terminal state (drawn from the reset seed), so the rarely reached corner below the
/// fire is visited as often as the rest; `V^π` and the greedy policy are per-state, so the
/// comparison is unchanged.
struct ExploringStarts {
    env: MdpEnv,
    rng: Rng,
}

impl Env for ExploringStarts {
    fn observation_space(&self) -> &rlforge_core::Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &rlforge_core::Space {
        self.env.action_space()
    }
    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        info: &mut rlforge_core::Info,
    ) -> rlforge_core::error::Result<()> {
        if let Some(s) = seed {
            self.rng = Rng::seed_from_u64(s);
        }
        self.env.reset_into(seed, obs, info)?;
        let mdp = self.env.mdp();
        let states: Vec<usize> = (0..mdp.n_states())
            .filter(|&s| !mdp.is_terminal(s))
            .collect();
        let s = states[self.rng.index(states.len())];
        self.env.set_state(s).expect("a valid state");
        obs.copy_from_slice(&observation(&self.env, s).expect("one-hot"));
        Ok(())
    }
    fn step_into(
        &mut self,
        action: rlforge_core::ActionRef<'_>,
        obs: &mut [f32],
        info: &mut rlforge_core::Info,
    ) -> rlforge_core::error::Result<rlforge_core::StepInfo> {
        self.env.step_into(action, obs, info)
    }
}

fn grid_factory(i: usize) -> rlforge_agents::Result<Box<dyn Env>> {
    let starts = ExploringStarts {
        env: grid(),
        rng: Rng::seed_from_u64(i as u64),
    };
    // A generous time limit (bootstrapped) so a bad early policy cannot wander forever.
    Ok(Box::new(
        TimeLimit::new(starts, 100).map_err(rlforge_agents::AgentsError::from)?,
    ))
}

/// The lecture's 3x4 world (γ = 0.9): the greedy policy equals value iteration's in every
/// non-terminal state without ties, and the critic matches the exact V^π of the learned
/// policy within 0.05.
#[test]
fn grid_world_matches_the_exact_solvers() {
    let mut config = ReinforceConfig {
        env_id: "lecture-3x4".into(),
        total_timesteps: 150_000,
        episodes_per_update: 16,
        gamma: 0.9,
        learning_rate: 3e-3,
        anneal_lr: true,
        ..ReinforceConfig::default()
    };
    config.policy.hidden = vec![32];
    let opts = RunOptions {
        env_factory: Some(&grid_factory),
        ..RunOptions::default()
    };
    let mut r = reinforce::Reinforce::train_with(&config, 0, opts).unwrap();
    let env = grid();
    let rep = compare_with_exact(&mut r.policy, &env, 1e-6).unwrap();
    eprintln!(
        "grid: compared {:?}, ties {:?}, mismatches {:?}, critic max error {} at {}",
        rep.compared, rep.ties, rep.greedy_mismatches, rep.critic_max_error, rep.critic_worst_state
    );
    eprintln!("critic {:?}\nexact  {:?}", rep.critic, rep.exact_v);
    assert!(rep.greedy_matches(), "{:?}", rep.greedy_mismatches);
    assert!(!rep.compared.is_empty());
    assert!(
        rep.critic_max_error < 0.05,
        "critic error {}",
        rep.critic_max_error
    );
}

/// Per-parameter variance, over `batches` batches of `n` episodes of a fixed policy, of the
/// gradient estimate of each baseline (all computed on the same batches).
fn gradient_variances(
    policy: &mut Policy,
    mode: ReturnMode,
    n: usize,
    batches: usize,
) -> Vec<(Baseline, Vec<f64>)> {
    let baselines = [
        Baseline::None,
        Baseline::Mean,
        Baseline::Optimal,
        Baseline::OptimalScalar,
        Baseline::Value,
    ];
    let mut venv = make_vector_env("CartPole-v1", None, 1, 1).unwrap();
    let norm = Normalizer::new(4, 1, false, false, 0.99);
    let mut collector = EpisodeCollector::new(venv.as_ref(), 1, norm).unwrap();
    collector.handle_timeout_termination = true;
    let mut rng = Rng::seed_from_u64(11);
    let np = policy.net().num_params();
    let mut sums = vec![(vec![0.0f64; np], vec![0.0f64; np]); baselines.len()];
    let mut scratch = Scratch::default();
    for k in 0..batches {
        collector.reset(venv.as_mut(), 1000 + k as u64).unwrap();
        collector
            .collect(venv.as_mut(), policy, &mut rng, n, 1_000_000)
            .unwrap();
        for (bi, &baseline) in baselines.iter().enumerate() {
            let c = ReinforceConfig {
                baseline,
                return_mode: mode,
                normalize_advantage: false,
                vf_coef: 0.0,
                ent_coef: 0.0,
                ..ReinforceConfig::default()
            };
            reinforce_gradient(policy, &collector.batch, &c, &mut scratch).unwrap();
            for (j, &g) in policy.net().grads().iter().enumerate() {
                sums[bi].0[j] += g as f64;
                sums[bi].1[j] += (g as f64) * (g as f64);
            }
        }
    }
    let k = batches as f64;
    baselines
        .iter()
        .zip(sums)
        .map(|(&b, (s, sq))| {
            let var = s
                .iter()
                .zip(&sq)
                .map(|(s, q)| q / k - (s / k).powi(2))
                .collect();
            (b, var)
        })
        .collect()
}

/// A partly trained CartPole policy (20k steps, value baseline), with its fitted critic.
fn fixed_cartpole_policy() -> Policy {
    let warm = ReinforceConfig {
        total_timesteps: 20_000,
        ..ReinforceConfig::default()
    };
    reinforce::Reinforce::train(&warm, 0).unwrap().policy
}

/// The lecture's claim, per parameter: `b_j = E[g_j² r] / E[g_j²]` minimises
/// `E[(g_j (r − b))²]`, the part of the variance that depends on `b`. On 400 episodes of a
/// fixed policy, the baseline `reinforce_gradient` computes (`optimal`, full returns) gives
/// every policy parameter an empirical second moment no larger than the batch-mean
/// baseline's or no baseline's. The per-episode gradients `g_i` are recovered from
/// single-episode no-baseline gradients, `−(1/T_i) R_i g_i`.
#[test]
fn optimal_baseline_minimises_the_per_parameter_second_moment() {
    let mut policy = fixed_cartpole_policy();
    let mut venv = make_vector_env("CartPole-v1", None, 1, 1).unwrap();
    let mut collector =
        EpisodeCollector::new(venv.as_ref(), 1, Normalizer::new(4, 1, false, false, 0.99)).unwrap();
    collector.reset(venv.as_mut(), 77).unwrap();
    let mut rng = Rng::seed_from_u64(5);
    collector
        .collect(venv.as_mut(), &mut policy, &mut rng, 400, 1_000_000)
        .unwrap();
    let batch = collector.batch.clone();
    let config = |baseline| ReinforceConfig {
        baseline,
        return_mode: ReturnMode::Full,
        normalize_advantage: false,
        ..ReinforceConfig::default()
    };
    let mut scratch = Scratch::default();
    reinforce_gradient(
        &mut policy,
        &batch,
        &config(Baseline::Optimal),
        &mut scratch,
    )
    .unwrap();
    let b_opt = scratch.baseline.clone();
    let mut g_rets = Vec::new();
    batch.rewards_to_go(0.99, &mut g_rets);
    let (np, n) = (policy.net().num_params(), batch.episodes());
    let mut per_episode = Vec::with_capacity(n);
    for i in 0..n {
        let (lo, hi) = (batch.starts[i], batch.starts[i + 1]);
        let (od, t) = (batch.obs_dim, hi - lo);
        let one = EpisodeBatch {
            obs: batch.obs[lo * od..hi * od].to_vec(),
            actions: batch.actions[lo..hi].to_vec(),
            rewards: batch.rewards[lo..hi].to_vec(),
            starts: vec![0, t],
            ends: vec![batch.ends[i]],
            tail_values: vec![batch.tail_values[i]],
            ..batch.clone()
        };
        reinforce_gradient(&mut policy, &one, &config(Baseline::None), &mut scratch).unwrap();
        let r = g_rets[lo];
        let g: Vec<f64> = policy
            .net()
            .grads()
            .iter()
            .map(|&x| -(x as f64) * t as f64 / r)
            .collect();
        per_episode.push((g, r));
    }
    let mean_r = per_episode.iter().map(|(_, r)| r).sum::<f64>() / n as f64;
    let second = |j: usize, b: f64| {
        per_episode
            .iter()
            .map(|(g, r)| (g[j] * (r - b)).powi(2))
            .sum::<f64>()
    };
    let (mut compared, mut gain_mean, mut gain_none) = (0, 0.0f64, 0.0f64);
    for j in 0..np {
        if per_episode.iter().all(|(g, _)| g[j] == 0.0) {
            continue; // the critic's weights
        }
        compared += 1;
        let (o, m, z) = (second(j, b_opt[j]), second(j, mean_r), second(j, 0.0));
        assert!(o <= m * (1.0 + 1e-6), "param {j}: optimal {o} > mean {m}");
        assert!(o <= z * (1.0 + 1e-6), "param {j}: optimal {o} > none {z}");
        gain_mean += o / m;
        gain_none += o / z;
    }
    eprintln!(
        "{compared} parameters; mean second-moment ratio optimal/mean {:.3}, optimal/none {:.4}",
        gain_mean / compared as f64,
        gain_none / compared as f64
    );
    assert!(compared > 1000);
}

/// The variance of the training estimator itself over 100 batches of 16 episodes of the
/// same fixed policy (the batch baselines estimated in-batch): the per-parameter optimal
/// baseline gives the lowest total variance, below the mean baseline's and far below no
/// baseline's; per parameter it is the lowest for nearly every parameter (the in-batch
/// estimate of `b_j` adds noise of order `1/N`).
#[test]
fn optimal_baseline_gives_the_lowest_estimator_variance() {
    let mut policy = fixed_cartpole_policy();
    let vars = gradient_variances(&mut policy, ReturnMode::Full, 16, 100);
    let get = |b: Baseline| &vars.iter().find(|(x, _)| *x == b).unwrap().1;
    let (none, mean, opt) = (
        get(Baseline::None),
        get(Baseline::Mean),
        get(Baseline::Optimal),
    );
    let total = |v: &Vec<f64>| v.iter().sum::<f64>();
    let (mut compared, mut lowest) = (0usize, 0usize);
    for j in 0..none.len() {
        if none[j] <= 0.0 {
            continue;
        }
        compared += 1;
        lowest += usize::from(opt[j] <= mean[j].min(none[j]));
    }
    for (b, v) in &vars {
        eprintln!("{b:?}: total variance {:.4e}", total(v));
    }
    eprintln!("optimal lowest for {lowest} of {compared} parameters");
    assert!(total(opt) < total(mean) && total(mean) < total(none));
    assert!(
        lowest as f64 >= 0.9 * compared as f64,
        "{lowest} of {compared}"
    );
}

/// The baselines at a fixed budget (`--ignored`): mean of the last 100 training episodes
/// and a deterministic 100-episode evaluation, and the total (summed over parameters)
/// gradient variance of each baseline on the fixed policy of the variance test.
#[test]
#[ignore]
fn measure_baselines_at_a_fixed_budget() {
    let mut policy = fixed_cartpole_policy();
    for mode in [ReturnMode::Full, ReturnMode::RewardToGo] {
        let vars = gradient_variances(&mut policy, mode, 16, 200);
        for (b, v) in &vars {
            println!("variance {mode:?} {b:?}: {:.4e}", v.iter().sum::<f64>());
        }
    }
    println!("| baseline | return mode | seed | last-100 training mean | eval mean |");
    println!("|---|---|---|---|---|");
    for baseline in [
        Baseline::None,
        Baseline::Mean,
        Baseline::Optimal,
        Baseline::OptimalScalar,
        Baseline::Value,
    ] {
        for seed in 0..2u64 {
            let c = ReinforceConfig {
                total_timesteps: 200_000,
                baseline,
                normalize_advantage: baseline != Baseline::None,
                ..ReinforceConfig::default()
            };
            let mut window = Vec::new();
            let mut cb = |m: &UpdateMetrics| {
                window.extend(&m.episode_returns);
                Control::Continue
            };
            let mut r = reinforce::Reinforce::train_with(
                &c,
                seed,
                RunOptions {
                    callback: Some(&mut cb),
                    ..RunOptions::default()
                },
            )
            .unwrap();
            let e = evaluate(&mut r.policy, "CartPole-v1", 100, true, 10_000 + seed, None).unwrap();
            let last = &window[window.len().saturating_sub(100)..];
            println!(
                "| {baseline:?} | {:?} | {seed} | {:.1} | {:.1} |",
                c.return_mode,
                last.iter().sum::<f64>() / last.len() as f64,
                e.mean
            );
        }
    }
}
