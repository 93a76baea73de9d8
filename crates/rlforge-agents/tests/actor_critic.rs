//! Actor-critic (batch and online, separate and shared networks): CartPole learning,
//! truncation, determinism, resume, continuous actions, the lecture's grid world against the
//! exact solvers, and the ignored 5-seed CartPole measurement.

mod common;

use rlforge_agents::algo::Algorithm;
use std::time::Instant;

use rlforge_agents::actor_critic::{self, ActorCriticConfig, CriticTarget, Mode};
use rlforge_agents::eval::evaluate;
use rlforge_agents::train::{Control, RunOptions, TrainResult, UpdateMetrics};

use common::{
    assert_bit_identical, assert_matches_exact, assert_resume_is_bit_identical, lecture_grid,
    lecture_grid_factory, mean_100_reached, temp_dir,
};

/// Steps until the mean of the last 100 finished training episodes first reaches 475
/// (CartPole-v1's registry threshold), and the trained result (stopped there).
fn run_to_threshold(config: &ActorCriticConfig, seed: u64) -> (Option<u64>, TrainResult) {
    let mut first: Option<u64> = None;
    let mut window: Vec<f64> = Vec::new();
    let mut cb = |m: &UpdateMetrics| {
        if first.is_none() && mean_100_reached(&mut window, m) {
            first = Some(m.global_step);
            // Stop at the threshold (the budget is the upper bound): the final evaluation
            // is of the policy that reached it.
            return Control::Stop;
        }
        Control::Continue
    };
    let r = actor_critic::ActorCritic::train_with(
        config,
        seed,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    (first, r)
}

fn measure(name: &str, config: &ActorCriticConfig, seeds: &[u64]) {
    println!("{name}");
    println!(
        "| seed | steps to mean 475 (last 100 episodes) | final eval (100 episodes, greedy) | wall s |"
    );
    println!("|---|---|---|---|");
    let mut solved = 0;
    for &seed in seeds {
        let t = Instant::now();
        let (first, mut r) = run_to_threshold(config, seed);
        let secs = t.elapsed().as_secs_f64();
        let e = evaluate(&mut r.policy, "CartPole-v1", 100, true, 10_000 + seed, None).unwrap();
        solved += first.is_some() as usize;
        println!(
            "| {seed} | {} | {:.1} ± {:.1} | {secs:.1} |",
            first.map_or("not reached".to_owned(), |s| s.to_string()),
            e.mean,
            e.std
        );
    }
    println!("reached in {solved} of {} seeds\n", seeds.len());
    // README's claim: every seed reaches the threshold within the budget.
    assert_eq!(
        solved,
        seeds.len(),
        "{name}: {solved} of {} seeds reached 475",
        seeds.len()
    );
}

#[test]
#[ignore]
fn measure_actor_critic_cartpole_five_seeds() {
    let seeds = [0, 1, 2, 3, 4];
    let which = std::env::var("AC_MEASURE").unwrap_or_default();
    if which.is_empty() || which.contains("batch") {
        measure("batch (defaults)", &ActorCriticConfig::default(), &seeds);
    }
    if which.is_empty() || which.contains("mc") {
        let c = ActorCriticConfig {
            critic_target: CriticTarget::MonteCarlo,
            ..ActorCriticConfig::default()
        };
        measure("batch, monte_carlo targets", &c, &seeds);
    }
    if which.is_empty() || which.contains("online") {
        measure(
            "online (ActorCriticConfig::online)",
            &ActorCriticConfig::online(),
            &seeds,
        );
    }
    let _ = Mode::Batch;
}

// ---------------------------------------------------------------------------------------
// CI tests
// ---------------------------------------------------------------------------------------

use rlforge_agents::{AgentsError, Result};
use rlforge_core::Env;
use rlforge_core::testing::IdentityEnvBox;
use rlforge_nn::Architecture;

fn eval_cartpole(r: &mut TrainResult) -> f64 {
    evaluate(&mut r.policy, "CartPole-v1", 10, true, 123, None)
        .unwrap()
        .mean
}

/// CartPole-v1 is solved at 475; a random policy scores about 22.
#[test]
fn batch_actor_critic_learns_cartpole() {
    let config = ActorCriticConfig {
        total_timesteps: 150_000,
        ..ActorCriticConfig::default()
    };
    let mut r = actor_critic::ActorCritic::train(&config, 0).unwrap();
    let e = eval_cartpole(&mut r);
    eprintln!("batch 150k: eval mean {e}");
    assert!(e >= 300.0, "batch actor-critic eval mean {e}");
}

#[test]
fn shared_trunk_and_online_learn_cartpole() {
    let mut shared = ActorCriticConfig {
        total_timesteps: 150_000,
        critic_steps: 1,
        ..ActorCriticConfig::default()
    };
    shared.policy.architecture = Architecture::Shared;
    let mut r = actor_critic::ActorCritic::train(&shared, 0).unwrap();
    let e = eval_cartpole(&mut r);
    eprintln!("shared batch 150k: eval mean {e}");
    assert!(e >= 150.0, "shared-trunk eval mean {e}");

    let online = ActorCriticConfig {
        total_timesteps: 60_000,
        ..ActorCriticConfig::online()
    };
    let mut r = actor_critic::ActorCritic::train(&online, 0).unwrap();
    let e = eval_cartpole(&mut r);
    eprintln!("online 60k: eval mean {e}");
    assert!(e >= 100.0, "online eval mean {e}");
}

fn phase_values(mut config: ActorCriticConfig, handle_timeout: bool) -> [f64; common::PHASES] {
    config.env_id = "PhaseEnv".into();
    config.gamma = common::PHASE_GAMMA;
    config.handle_timeout_termination = handle_timeout;
    config.policy.hidden = vec![64];
    common::phase_values(|opts| actor_critic::ActorCritic::train_with(&config, 0, opts).unwrap())
}

/// Truncations bootstrap from V(final observation) in the batch form (TD(0) and Monte
/// Carlo targets, rollouts of 28 steps = 4 whole episodes) and the online form (TD(0));
/// see `common::assert_truncation_bootstrap`.
#[test]
fn truncation_bootstraps_from_the_final_observation() {
    let batch = ActorCriticConfig {
        total_timesteps: 40_000,
        num_envs: 4,
        n_steps: 4 * common::PHASE_LIMIT as usize,
        critic_learning_rate: 3e-3,
        ..ActorCriticConfig::default()
    };
    let mc = ActorCriticConfig {
        critic_target: CriticTarget::MonteCarlo,
        ..batch.clone()
    };
    let online = ActorCriticConfig {
        total_timesteps: 20_000,
        critic_learning_rate: 3e-3,
        ..ActorCriticConfig::online()
    };
    for (name, lambda, c) in [
        ("batch", 0.0, batch),
        ("monte_carlo", 1.0, mc),
        ("online", 0.0, online),
    ] {
        common::assert_truncation_bootstrap(name, lambda, 0.03, |handle| {
            phase_values(c.clone(), handle)
        });
    }
}

fn small_batch() -> ActorCriticConfig {
    ActorCriticConfig {
        total_timesteps: 4 * 8 * 32,
        ..ActorCriticConfig::default()
    }
}

fn small_online() -> ActorCriticConfig {
    ActorCriticConfig {
        total_timesteps: 2 * 6 * 50,
        num_envs: 2,
        n_steps: 50,
        ..ActorCriticConfig::online()
    }
}

#[test]
fn training_is_bit_identical_for_a_seed_and_any_thread_count() {
    let mut shared = small_batch();
    shared.critic_steps = 1;
    shared.policy.architecture = Architecture::Shared;
    for (name, c) in [
        ("batch", small_batch()),
        ("online", small_online()),
        ("shared", shared),
    ] {
        let a = assert_bit_identical(name, 7, |seed, env_threads| {
            let c = ActorCriticConfig {
                env_threads,
                ..c.clone()
            };
            actor_critic::ActorCritic::train(&c, seed).unwrap()
        });
        assert_eq!(a.global_step, c.total_timesteps);
    }
}

#[test]
fn resuming_from_a_checkpoint_is_bit_identical_to_never_stopping() {
    let dir = temp_dir("ac-resume");
    let mut shared_online = small_online();
    shared_online.policy.architecture = Architecture::Shared;
    let cases = [("batch", small_batch()), ("online_shared", shared_online)];
    for (name, base) in cases {
        let path = dir.join(format!("{name}.safetensors"));
        let base = ActorCriticConfig {
            checkpoint_every: 2,
            checkpoint_path: Some(path.clone()),
            ..base
        };
        assert_resume_is_bit_identical(name, &path, 2, |opts| {
            actor_critic::ActorCritic::train_with(&base, 5, opts).unwrap()
        });
    }
    // A checkpoint of the other architecture is refused, naming the network.
    let e = actor_critic::ActorCritic::train_with(
        &small_batch(),
        5,
        RunOptions {
            resume_from: Some(dir.join("online_shared.safetensors")),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("network"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn invalid_config_fails_before_any_work() {
    let c = ActorCriticConfig {
        gamma: 1.5,
        env_id: "NoSuchEnv-v0".into(),
        ..ActorCriticConfig::default()
    };
    let e = actor_critic::ActorCritic::train(&c, 0).unwrap_err();
    assert!(e.to_string().contains("gamma = 1.5"), "{e}");
    let c = ActorCriticConfig {
        mode: Mode::Online,
        critic_target: CriticTarget::MonteCarlo,
        env_id: "NoSuchEnv-v0".into(),
        ..ActorCriticConfig::default()
    };
    let e = actor_critic::ActorCritic::train(&c, 0).unwrap_err();
    assert!(e.to_string().contains("critic_target"), "{e}");
    let e = actor_critic::ActorCritic::train(
        &ActorCriticConfig {
            env_id: "NoSuchEnv-v0".into(),
            ..small_batch()
        },
        0,
    )
    .unwrap_err();
    assert!(matches!(e, AgentsError::Envs(_)), "{e}");
}

fn identity_box(_: usize) -> Result<Box<dyn Env>> {
    Ok(Box::new(
        IdentityEnvBox::new(-1.0, 1.0, 1, 0.25, 20).map_err(AgentsError::from)?,
    ))
}

/// Gaussian policy on SB3's continuous identity env (reward 1 when the action is within
/// 0.25 of the observed target): the initial N(0, 1) policy hits about 20% of the time.
#[test]
fn continuous_actions_learn_the_identity_env() {
    let mut rates: Vec<(f64, f64)> = Vec::new();
    for mode in [Mode::Batch, Mode::Online] {
        let base = match mode {
            Mode::Batch => ActorCriticConfig::default(),
            Mode::Online => ActorCriticConfig {
                num_envs: 4,
                learning_rate: 1e-3,
                ..ActorCriticConfig::online()
            },
        };
        let config = ActorCriticConfig {
            env_id: "IdentityEnvBox".into(),
            total_timesteps: 60_000,
            gamma: 0.5,
            ..base
        };
        let opts = RunOptions {
            env_factory: Some(&identity_box),
            ..RunOptions::default()
        };
        let r = actor_critic::ActorCritic::train_with(&config, 0, opts).unwrap();
        let first: f64 = r.history[..3]
            .iter()
            .flat_map(|m| &m.episode_returns)
            .sum::<f64>();
        let n_first = r.history[..3]
            .iter()
            .map(|m| m.episode_returns.len())
            .sum::<usize>();
        let tail = &r.history[r.history.len() - 5..];
        let last: f64 = tail.iter().flat_map(|m| &m.episode_returns).sum::<f64>();
        let n_last = tail.iter().map(|m| m.episode_returns.len()).sum::<usize>();
        let (early, late) = (first / n_first as f64 / 20.0, last / n_last as f64 / 20.0);
        eprintln!("{mode:?}: hit rate {early:.3} -> {late:.3}");
        rates.push((early, late));
    }
    // The first 768 batch-mode steps are (nearly) the untrained policy; online mode has
    // learned much within its first iterations already.
    let baseline = rates[0].0;
    assert!(baseline < 0.3, "untrained hit rate {baseline}");
    for (mode, (_, late)) in ["batch", "online"].iter().zip(&rates) {
        assert!(
            *late > 0.35 && *late > 1.5 * baseline,
            "{mode}: hit rate {baseline} -> {late}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Observation normalisation
// ---------------------------------------------------------------------------------------

use std::sync::{Arc, Mutex};

use common::{Recorder, assert_statistics_of, stop_at};
use rlforge_agents::actor_critic::CheckpointConfig;
use rlforge_agents::checkpoint;
use rlforge_agents::rollout::Normalizer;
use rlforge_agents::train::{AgentView, Callback};
use rlforge_envs::registry::{MakeOptions, make};

/// Records the normalisation state the callback sees after each update, and stops after
/// update `stop`.
struct Views {
    seen: Vec<Normalizer>,
    stop: u64,
}

impl Callback for Views {
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        self.seen.push(agent.normalizer.clone());
        if m.update == self.stop {
            Ok(Control::Stop)
        } else {
            Ok(Control::Continue)
        }
    }
}

/// With `normalize_observation`: the statistics are those of every observation the agent
/// saw (recorded by a wrapper, checked against a two-pass mean and variance), the
/// checkpoint holds those seen up to its boundary (before the boundary's env reset), the
/// callback sees the current ones, and resuming is bit-identical, statistics included.
#[test]
fn observation_normalisation_tracks_the_observations_and_resumes_bit_identically() {
    let dir = temp_dir("ac-norm");
    for (name, base) in [("batch", small_batch()), ("online", small_online())] {
        let path = dir.join(format!("{name}.safetensors"));
        let config = ActorCriticConfig {
            normalize_observation: true,
            checkpoint_every: 2,
            checkpoint_path: Some(path.clone()),
            ..base
        };
        let seen = Arc::new(Mutex::new(Vec::new()));
        let factory = |_: usize| -> Result<Box<dyn Env>> {
            let opts = MakeOptions {
                disable_order_enforcing: true,
                ..MakeOptions::default()
            };
            Ok(Box::new(Recorder::new(
                make("CartPole-v1", &opts)?,
                seen.clone(),
            )))
        };
        let mut views = Views {
            seen: Vec::new(),
            stop: 2,
        };
        let part = actor_critic::ActorCritic::train_with(
            &config,
            5,
            RunOptions {
                callback: Some(&mut views),
                env_factory: Some(&factory),
                ..RunOptions::default()
            },
        )
        .unwrap();
        assert_eq!(part.updates, 2, "{name}");
        let all = seen.lock().unwrap().clone();
        let rms = part.normalizer.obs_rms.as_ref().unwrap();
        assert_statistics_of(name, rms, &all, 4);
        assert_eq!(views.seen.last(), Some(&part.normalizer), "{name}");
        assert_ne!(views.seen[0], views.seen[1], "{name}");
        let ck = checkpoint::load::<CheckpointConfig>(&path).unwrap();
        let before_reset = &all[..all.len() - config.num_envs * 4];
        let saved = ck.state.normalizer.obs_rms.as_ref().unwrap();
        assert_statistics_of(name, saved, before_reset, 4);

        let r = assert_resume_is_bit_identical(name, &path, 2, |opts| {
            actor_critic::ActorCritic::train_with(&config, 5, opts).unwrap()
        });
        assert_eq!(r.resumed.normalizer, r.full.normalizer, "{name}");
        // The statistics are used: the run differs from the unnormalised one.
        let plain = ActorCriticConfig {
            normalize_observation: false,
            ..config.clone()
        };
        let p = actor_critic::ActorCritic::train(&plain, 5).unwrap();
        assert_ne!(p.params_hash(), r.full.params_hash(), "{name}");
        assert!(p.normalizer.obs_rms.is_none());
    }
    // A checkpoint without statistics is refused by a run that normalises.
    let plain_path = dir.join("plain.safetensors");
    let plain = ActorCriticConfig {
        checkpoint_every: 2,
        checkpoint_path: Some(plain_path.clone()),
        ..small_batch()
    };
    let mut cb = stop_at(2);
    actor_critic::ActorCritic::train_with(
        &plain,
        5,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let e = actor_critic::ActorCritic::train_with(
        &ActorCriticConfig {
            normalize_observation: true,
            ..plain
        },
        5,
        RunOptions {
            resume_from: Some(plain_path),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("normalize_observation"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Batch actor-critic with normalised observations learns CartPole-v1 like without (the
/// policy is evaluated through the run's final statistics).
#[test]
fn batch_actor_critic_learns_cartpole_with_normalised_observations() {
    let config = ActorCriticConfig {
        total_timesteps: 150_000,
        normalize_observation: true,
        ..ActorCriticConfig::default()
    };
    let mut r = actor_critic::ActorCritic::train(&config, 0).unwrap();
    let e = evaluate(
        &mut r.policy,
        "CartPole-v1",
        10,
        true,
        123,
        Some(&r.normalizer),
    )
    .unwrap()
    .mean;
    eprintln!("batch 150k, normalised observations: eval mean {e}");
    assert!(e >= 300.0, "batch actor-critic eval mean {e}");
}

// ---------------------------------------------------------------------------------------
// The lecture's 3x4 grid world against the exact solvers
// ---------------------------------------------------------------------------------------

use rlforge_agents::tabular::{TabularReport, compare_with_exact};

fn grid_run(mut config: ActorCriticConfig, seed: u64) -> TabularReport {
    config.env_id = "lecture-3x4".into();
    config.gamma = 0.9;
    config.policy.hidden = vec![64];
    let opts = RunOptions {
        env_factory: Some(&lecture_grid_factory),
        ..RunOptions::default()
    };
    let mut r = actor_critic::ActorCritic::train_with(&config, seed, opts).unwrap();
    compare_with_exact(&mut r.policy, &lecture_grid(), 1e-6).unwrap()
}

fn grid_batch() -> ActorCriticConfig {
    ActorCriticConfig {
        total_timesteps: 100_000,
        learning_rate: 2e-3,
        critic_learning_rate: 3e-3,
        ent_coef: 0.003,
        anneal_lr: true,
        ..ActorCriticConfig::default()
    }
}

#[test]
fn batch_actor_critic_matches_value_iteration_on_the_lecture_grid() {
    assert_matches_exact("batch seed 0", &grid_run(grid_batch(), 0));
}

/// Learning-curve printout for tuning (`AC_CURVE=batch|online`, `AC_STEPS`).
#[test]
#[ignore]
fn curve() {
    let mut c = match std::env::var("AC_CURVE").as_deref() {
        Ok("online") => ActorCriticConfig::online(),
        _ => ActorCriticConfig::default(),
    };
    if let Ok(kv) = std::env::var("AC_SET") {
        for pair in kv.split(',') {
            let (k, v) = pair.split_once('=').unwrap();
            c.set(k, v).unwrap();
        }
    }
    let seed: u64 = std::env::var("AC_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut window: Vec<f64> = Vec::new();
    let mut last_print = 0u64;
    let mut cb = |m: &UpdateMetrics| {
        window.extend(&m.episode_returns);
        if m.global_step - last_print >= 25_000 {
            last_print = m.global_step;
            let k = window.len().saturating_sub(100);
            let recent = &window[k..];
            println!(
                "{:>8} mean100 {:6.1} pl {:8.4} vl {:8.4} ent {:.3} ev {:.3} gn {:.3}",
                m.global_step,
                recent.iter().sum::<f64>() / recent.len().max(1) as f64,
                m.policy_loss,
                m.value_loss,
                m.entropy,
                m.explained_variance,
                m.grad_norm
            );
        }
        Control::Continue
    };
    actor_critic::ActorCritic::train_with(
        &c,
        seed,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
}
