//! A3C: its one-worker run against A2C bit for bit, determinism, resume, truncation, early
//! stop, failure propagation, the lecture grid world against the exact solvers, CartPole
//! learning with two workers; measurements behind `#[ignore]`.

mod common;

use rlforge_agents::algo::Algorithm;
use std::time::Instant;

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::a3c::{self, A3cConfig, A3cOptimizer};
use rlforge_agents::eval::evaluate;
use rlforge_agents::tabular::compare_with_exact;
use rlforge_agents::train::{Control, RunOptions, TrainResult, UpdateMetrics};
use rlforge_agents::{AgentsError, Result};
use rlforge_core::Env;
use rlforge_core::testing::{InfiniteEnv, NanEnv, NanTarget};
use rlforge_core::wrappers::TimeLimit;
use rlforge_nn::Parameters;

use std::sync::{Arc, Mutex};

use rlforge_agents::checkpoint;
use rlforge_agents::rollout::Normalizer;
use rlforge_agents::train::{AgentView, Callback};
use rlforge_envs::registry::{MakeOptions, make};

use common::{
    Recorder, assert_bit_identical, assert_matches_exact, assert_resume_is_bit_identical,
    assert_statistics_of, infinite, lecture_grid, lecture_grid_factory, mean_100_reached, stop_at,
    strip, temp_dir,
};

/// A3C's per-worker computation is A2C's: one worker of 8 envs reproduces A2C's run with
/// 8 envs exactly (weights and every metric), checkpoint boundaries included, on a
/// discrete and a continuous env.
#[test]
fn one_worker_is_a2c_bit_for_bit() {
    // Pendulum's episodes last 200 steps: 45 updates of 5 steps, one boundary at 44.
    for (env_id, steps, every) in [("CartPole-v1", 40 * 30, 7), ("Pendulum-v1", 40 * 45, 44)] {
        let a2c_cfg = A2cConfig {
            env_id: env_id.into(),
            total_timesteps: steps,
            checkpoint_every: every,
            ent_coef: 0.01,
            ..A2cConfig::default()
        };
        let a3c_cfg = A3cConfig {
            env_id: env_id.into(),
            total_timesteps: steps,
            workers: 1,
            envs_per_worker: 8,
            checkpoint_every: every,
            ent_coef: 0.01,
            ..A3cConfig::default()
        };
        let a = a2c::A2c::train(&a2c_cfg, 11).unwrap();
        let b = a3c::A3c::train(&a3c_cfg, 11).unwrap();
        assert_eq!(b.updates, steps / 40);
        assert_eq!(b.global_step, steps);
        assert_eq!(a.params_hash(), b.params_hash(), "{env_id}");
        assert_eq!(strip(&a.history), strip(&b.history), "{env_id}");
        assert!(b.history.iter().any(|m| !m.episode_returns.is_empty()));
    }
}

/// Records the normalisation state the callback sees after each update.
#[derive(Default)]
struct Views(Vec<Normalizer>);

impl Callback for Views {
    fn on_update(
        &mut self,
        _: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        self.0.push(agent.normalizer.clone());
        Ok(Control::Continue)
    }
}

/// With observation normalisation too, one worker is A2C bit for bit: weights, metrics,
/// the final statistics (boundary resets included) and the statistics the callback sees
/// after every update (with and without a callback, which changes how the worker waits).
#[test]
fn one_worker_with_normalised_observations_is_a2c_bit_for_bit() {
    let a2c_cfg = A2cConfig {
        env_id: "Pendulum-v1".into(),
        total_timesteps: 40 * 45,
        checkpoint_every: 22,
        normalize_observation: true,
        ..A2cConfig::default()
    };
    let a3c_cfg = A3cConfig {
        env_id: "Pendulum-v1".into(),
        total_timesteps: 40 * 45,
        workers: 1,
        envs_per_worker: 8,
        checkpoint_every: 22,
        normalize_observation: true,
        ..A3cConfig::default()
    };
    fn with(cb: &mut Views) -> RunOptions<'_> {
        RunOptions {
            callback: Some(cb),
            ..RunOptions::default()
        }
    }
    let (mut va, mut vb) = (Views::default(), Views::default());
    let a = a2c::A2c::train_with(&a2c_cfg, 11, with(&mut va)).unwrap();
    let b = a3c::A3c::train_with(&a3c_cfg, 11, with(&mut vb)).unwrap();
    let c = a3c::A3c::train(&a3c_cfg, 11).unwrap();
    assert_eq!(a.params_hash(), b.params_hash());
    assert_eq!(a.params_hash(), c.params_hash());
    assert_eq!(strip(&a.history), strip(&b.history));
    assert_eq!(strip(&a.history), strip(&c.history));
    assert_eq!(a.normalizer, b.normalizer);
    assert_eq!(a.normalizer, c.normalizer);
    assert_eq!(va.0.len(), 45);
    assert_eq!(va.0, vb.0);
    // Two boundaries reset the 8 envs: 45 * 40 + 3 * 8 observations in the statistics.
    let rms = a.normalizer.obs_rms.as_ref().unwrap();
    assert!(
        (rms.count - (1800.0 + 24.0 + 1e-4)).abs() < 1e-6,
        "{}",
        rms.count
    );
    // Without normalisation the run is another one.
    let plain = a3c::A3c::train(
        &A3cConfig {
            normalize_observation: false,
            ..a3c_cfg.clone()
        },
        11,
    )
    .unwrap();
    assert_ne!(plain.params_hash(), c.params_hash());
}

/// Two workers share one set of statistics: at the end they are those of every
/// observation the workers saw (recorded by a wrapper, checked against a two-pass mean and
/// variance), though most merges are increments of a worker that synced before another
/// worker merged. One worker resumes bit-identically, statistics included; a checkpoint
/// without statistics is refused by a run that normalises.
#[test]
fn shared_observation_statistics_are_those_seen_and_resume() {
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
    let two = A3cConfig {
        total_timesteps: 20 * 300,
        workers: 2,
        checkpoint_every: 100,
        normalize_observation: true,
        ..A3cConfig::default()
    };
    let run = a3c::train_with_stats(
        &two,
        3,
        RunOptions {
            env_factory: Some(&factory),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let rms = run.result.normalizer.obs_rms.as_ref().unwrap();
    assert_statistics_of("a3c 2 workers", rms, &seen.lock().unwrap(), 4);
    let stale: u64 = run.workers.iter().map(|w| w.staleness_sum).sum();
    eprintln!("2 workers: staleness sum {stale}");

    let dir = temp_dir("a3c-norm");
    let path = dir.join("one.safetensors");
    let one = A3cConfig {
        total_timesteps: 20 * 24,
        workers: 1,
        checkpoint_every: 8,
        checkpoint_path: Some(path.clone()),
        normalize_observation: true,
        ..A3cConfig::default()
    };
    let r = assert_resume_is_bit_identical("a3c normalised", &path, 8, |opts| {
        a3c::A3c::train_with(&one, 9, opts).unwrap()
    });
    assert_eq!(r.resumed.normalizer, r.full.normalizer);
    let ck = checkpoint::load::<A3cConfig>(&path).unwrap();
    assert!(ck.state.normalizer.obs_rms.is_some());
    let e = a3c::A3c::train_with(
        &A3cConfig {
            normalize_observation: false,
            ..one
        },
        9,
        RunOptions {
            resume_from: Some(path),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("normalize_observation"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// With one worker: bit-identical run to run and at any env thread count, and a
/// different seed gives a different run.
#[test]
fn one_worker_is_deterministic_at_any_env_threads() {
    let c = A3cConfig {
        total_timesteps: 20 * 60,
        workers: 1,
        optimizer: A3cOptimizer::Adam,
        anneal_lr: true,
        ..A3cConfig::default()
    };
    let a = assert_bit_identical("a3c", 3, |seed, env_threads| {
        let c = A3cConfig {
            env_threads,
            ..c.clone()
        };
        a3c::A3c::train(&c, seed).unwrap()
    });
    // Linear annealing over the updates, as A2C / PPO.
    assert_eq!(a.history[0].learning_rate, c.learning_rate);
    let last = a.history.last().unwrap();
    assert!((last.learning_rate - c.learning_rate / 60.0).abs() < 1e-12);
}

/// Several workers: exactly `total_timesteps / batch` gradients are applied, metrics come
/// in application order with `global_step` growing by one rollout each, and the workers'
/// statistics add up.
#[test]
fn several_workers_apply_exactly_the_budget() {
    let c = A3cConfig {
        total_timesteps: 20 * 200 + 7,
        workers: 3,
        ..A3cConfig::default()
    };
    let run = a3c::train_with_stats(&c, 5, RunOptions::default()).unwrap();
    let r = &run.result;
    assert_eq!(r.updates, 200);
    assert_eq!(r.global_step, 20 * 200);
    assert!(!r.stopped_early);
    for (i, m) in r.history.iter().enumerate() {
        assert_eq!(m.update, i as u64 + 1);
        assert_eq!(m.global_step, 20 * (i as u64 + 1));
    }
    assert_eq!(run.workers.len(), 3);
    assert_eq!(run.workers.iter().map(|w| w.applied).sum::<u64>(), 200);
    assert!(run.workers.iter().all(|w| w.discarded == 0));
    assert!(r.policy.net().params().iter().all(|p| p.is_finite()));
    for w in &run.workers {
        eprintln!(
            "worker {}: {} applied, lock wait mean {:?} max {:?}, hold mean {:?} max {:?}, staleness mean {:.2} max {}",
            w.worker,
            w.applied,
            w.mean_wait(),
            w.max_wait,
            w.mean_hold(),
            w.max_hold,
            w.mean_staleness(),
            w.max_staleness
        );
        assert_eq!(w.acquisitions, w.applied + 1);
    }
    let one = a3c::train_with_stats(
        &A3cConfig {
            workers: 1,
            ..c.clone()
        },
        5,
        RunOptions::default(),
    )
    .unwrap();
    assert_eq!(one.workers[0].max_staleness, 0);
}

/// A callback's stop lands exactly with one worker and within one update per other worker
/// with several; the history holds every applied update.
#[test]
fn callback_stops_the_run() {
    for workers in [1usize, 2] {
        let c = A3cConfig {
            total_timesteps: 20 * 100,
            workers,
            ..A3cConfig::default()
        };
        let mut seen = Vec::new();
        let mut cb = |m: &UpdateMetrics| {
            seen.push(m.update);
            if m.update == 10 {
                Control::Stop
            } else {
                Control::Continue
            }
        };
        let r = a3c::A3c::train_with(
            &c,
            1,
            RunOptions {
                callback: Some(&mut cb),
                ..RunOptions::default()
            },
        )
        .unwrap();
        assert!(r.stopped_early);
        assert_eq!(seen, (1..=10).collect::<Vec<_>>());
        assert!(
            (10..10 + workers as u64).contains(&r.updates),
            "{workers} workers: {} updates",
            r.updates
        );
        assert_eq!(r.history.len() as u64, r.updates);
        assert_eq!(r.global_step, 20 * r.updates);
    }
}

/// The callback's view is the shared policy after each update: with one worker, the
/// policy it sees after the last update is the result's.
#[test]
fn callback_sees_the_shared_policy() {
    use rlforge_agents::train::{AgentView, Callback};
    struct Last(u64);
    impl Callback for Last {
        fn on_update(
            &mut self,
            _: &UpdateMetrics,
            agent: AgentView<'_>,
        ) -> rlforge_agents::Result<Control> {
            self.0 = rlforge_agents::train::params_hash(agent.policy.net().params());
            Ok(Control::Continue)
        }
    }
    let c = A3cConfig {
        total_timesteps: 20 * 15,
        workers: 1,
        ..A3cConfig::default()
    };
    let mut last = Last(0);
    let r = a3c::A3c::train_with(
        &c,
        2,
        RunOptions {
            callback: Some(&mut last),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert_eq!(last.0, r.params_hash());
    assert_eq!(
        r.params_hash(),
        a3c::A3c::train(&c, 2).unwrap().params_hash()
    );
}

/// Resuming a one-worker run is bit-identical to never stopping; resuming a two-worker run
/// (or with another worker count) completes the budget; mismatches are named.
#[test]
fn resume_is_bit_identical_with_one_worker() {
    let dir = temp_dir("a3c-resume");
    let one = dir.join("one.safetensors");
    let base = A3cConfig {
        total_timesteps: 20 * 24,
        workers: 1,
        checkpoint_every: 8,
        checkpoint_path: Some(one.clone()),
        ..A3cConfig::default()
    };
    let r = assert_resume_is_bit_identical("a3c", &one, 8, |opts| {
        a3c::A3c::train_with(&base, 9, opts).unwrap()
    });
    assert_eq!(r.resumed.updates, 24);
    assert_eq!(r.resumed.global_step, r.full.global_step);
    let resume = || RunOptions {
        resume_from: base.checkpoint_path.clone(),
        ..RunOptions::default()
    };

    // Two workers, then resumed with two and with three: the budget is completed.
    let two = A3cConfig {
        workers: 2,
        checkpoint_path: Some(dir.join("two.safetensors")),
        ..base.clone()
    };
    let mut cb = stop_at(8);
    let part = a3c::A3c::train_with(
        &two,
        9,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(part.stopped_early);
    for workers in [2, 3] {
        let r = a3c::A3c::train_with(
            &A3cConfig {
                workers,
                checkpoint_path: None,
                ..two.clone()
            },
            9,
            RunOptions {
                resume_from: two.checkpoint_path.clone(),
                ..RunOptions::default()
            },
        )
        .unwrap();
        assert_eq!(r.updates, 24);
        assert_eq!(r.global_step, 20 * 24);
        assert_eq!(r.history.first().unwrap().update, 9);
    }

    // Mismatches.
    let e = a3c::A3c::train_with(
        &A3cConfig {
            envs_per_worker: 2,
            ..base.clone()
        },
        9,
        resume(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("num_envs"), "{e}");
    let e = a3c::A3c::train_with(&base, 10, resume()).unwrap_err();
    assert!(e.to_string().contains("seed"), "{e}");
    let e = a3c::A3c::train_with(
        &A3cConfig {
            optimizer: A3cOptimizer::Adam,
            ..base.clone()
        },
        9,
        resume(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("optimizer"), "{e}");
    let a2c_ck = dir.join("a2c.safetensors");
    a2c::A2c::train(
        &A2cConfig {
            total_timesteps: 40 * 2,
            num_envs: 4,
            checkpoint_every: 1,
            checkpoint_path: Some(a2c_ck.clone()),
            ..A2cConfig::default()
        },
        9,
    )
    .unwrap();
    let e = a3c::A3c::train_with(
        &base,
        9,
        RunOptions {
            resume_from: Some(a2c_ck),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            AgentsError::CheckpointFormat { .. } | AgentsError::CheckpointMismatch { .. }
        ),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A3C's critic on the phase env with two workers: n-step returns (λ = 1) over rollouts of
/// 7 steps, one whole episode per env.
fn phase_values(handle_timeout: bool) -> [f64; common::PHASES] {
    let mut config = A3cConfig {
        env_id: "PhaseEnv".into(),
        total_timesteps: 60_000,
        workers: 2,
        envs_per_worker: 4,
        n_steps: common::PHASE_LIMIT as usize,
        gamma: common::PHASE_GAMMA,
        learning_rate: 3e-3,
        // Annealed, so that a last gradient made stale by a preempted worker cannot move
        // the final value far (two workers are not deterministic).
        anneal_lr: true,
        handle_timeout_termination: handle_timeout,
        ..A3cConfig::default()
    };
    config.policy.hidden = vec![64];
    common::phase_values(|opts| a3c::A3c::train_with(&config, 0, opts).unwrap())
}

/// Truncations bootstrap from V(final observation) with two workers (see
/// `common::assert_truncation_bootstrap`).
#[test]
fn truncation_bootstraps_from_the_final_observation() {
    common::assert_truncation_bootstrap("a3c", 1.0, 0.03, phase_values);
}

/// A worker failing (here: worker 1's env emits a NaN reward, so its gradient diverges)
/// stops every worker and the error reaches the caller; no thread is left waiting.
#[test]
fn a_failing_worker_stops_the_run_with_its_error() {
    fn factory(i: usize) -> Result<Box<dyn Env>> {
        if i >= 2 {
            Ok(Box::new(
                NanEnv::new(30, NanTarget::Reward).map_err(AgentsError::from)?,
            ))
        } else {
            infinite(i)
        }
    }
    for callback in [false, true] {
        let c = A3cConfig {
            env_id: "InfiniteEnv".into(),
            total_timesteps: 20 * 1000,
            workers: 2,
            envs_per_worker: 2,
            n_steps: 10,
            ..A3cConfig::default()
        };
        let mut cb = |_: &UpdateMetrics| Control::Continue;
        let opts = RunOptions {
            env_factory: Some(&factory),
            callback: if callback { Some(&mut cb) } else { None },
            ..RunOptions::default()
        };
        let e = a3c::A3c::train_with(&c, 0, opts).unwrap_err();
        assert!(matches!(e, AgentsError::Diverged { .. }), "{e}");
    }
    // Invalid configs and unknown envs fail before any step.
    let e = a3c::A3c::train(
        &A3cConfig {
            gamma: 1.5,
            env_id: "NoSuchEnv-v0".into(),
            ..A3cConfig::default()
        },
        0,
    )
    .unwrap_err();
    assert!(e.to_string().contains("gamma = 1.5"), "{e}");
    let e = a3c::A3c::train(
        &A3cConfig {
            env_id: "NoSuchEnv-v0".into(),
            ..A3cConfig::default()
        },
        0,
    )
    .unwrap_err();
    assert!(matches!(e, AgentsError::Envs(_)), "{e}");
}

/// Wraps an env and panics at its `k`-th step (a stand-in for a bug in user code).
struct PanicAt {
    inner: TimeLimit<InfiniteEnv>,
    k: u64,
    t: u64,
}

impl Env for PanicAt {
    fn observation_space(&self) -> &rlforge_core::Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &rlforge_core::Space {
        self.inner.action_space()
    }
    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        info: &mut rlforge_core::env::Info,
    ) -> rlforge_core::error::Result<()> {
        self.inner.reset_into(seed, obs, info)
    }
    fn step_into(
        &mut self,
        action: rlforge_core::env::ActionRef<'_>,
        obs: &mut [f32],
        info: &mut rlforge_core::env::Info,
    ) -> rlforge_core::error::Result<rlforge_core::env::StepInfo> {
        self.t += 1;
        assert!(self.t < self.k, "env bug at step {}", self.t);
        self.inner.step_into(action, obs, info)
    }
}

/// A panic inside a worker (with a callback, so the other worker waits for verdicts)
/// reaches the caller instead of leaving the run hanging.
#[test]
#[should_panic(expected = "env bug")]
fn a_panicking_worker_propagates_its_panic() {
    fn factory(i: usize) -> Result<Box<dyn Env>> {
        let inner = TimeLimit::new(InfiniteEnv::new(), 8).map_err(AgentsError::from)?;
        let k = if i == 3 { 50 } else { u64::MAX };
        Ok(Box::new(PanicAt { inner, k, t: 0 }))
    }
    let c = A3cConfig {
        env_id: "InfiniteEnv".into(),
        total_timesteps: 20 * 1000,
        workers: 2,
        envs_per_worker: 2,
        n_steps: 10,
        ..A3cConfig::default()
    };
    let mut cb = |_: &UpdateMetrics| Control::Continue;
    let opts = RunOptions {
        env_factory: Some(&factory),
        callback: Some(&mut cb),
        ..RunOptions::default()
    };
    let _ = a3c::A3c::train_with(&c, 0, opts);
}

/// CartPole-v1 with the default 2 workers x 4 envs: the mean of the last 100 training
/// episodes reaches the registry threshold 475 within 500k steps (A2C's budget; 27 runs of
/// this test and of the 5-seed measurement below reached it at 75k-387k steps, median
/// ~130k), then the stopped policy evaluates at >= 400. Several
/// workers are not deterministic, hence a criterion with a wide margin and early stop at
/// the threshold (A2C-style training without entropy bonus oscillates after solving, so a
/// fixed-budget final evaluation would be a noisier test).
#[test]
fn two_workers_learn_cartpole() {
    let config = A3cConfig {
        total_timesteps: 500_000,
        ..A3cConfig::default()
    };
    let mut window: Vec<f64> = Vec::new();
    let mut cb = |m: &UpdateMetrics| {
        if mean_100_reached(&mut window, m) {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    let t = Instant::now();
    let mut r = a3c::A3c::train_with(
        &config,
        0,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let e = evaluate(&mut r.policy, "CartPole-v1", 10, true, 123, None).unwrap();
    eprintln!(
        "a3c 2 workers: threshold reached: {} at {} steps ({:.2}s); eval mean {} std {}",
        r.stopped_early,
        r.global_step,
        t.elapsed().as_secs_f64(),
        e.mean,
        e.std
    );
    assert!(r.stopped_early, "no 100-episode mean of 475 in 500k steps");
    assert!(e.mean >= 400.0, "A3C eval mean {}", e.mean);
}

// --- The lecture's 3x4 grid world against the exact solvers -----------------------------

fn grid_run(seed: u64, workers: usize) -> TrainResult {
    let mut config = A3cConfig {
        env_id: "lecture-3x4".into(),
        total_timesteps: 200_000,
        workers,
        envs_per_worker: 8 / workers,
        gamma: 0.9,
        learning_rate: 2e-3,
        anneal_lr: true,
        ent_coef: 0.003,
        ..A3cConfig::default()
    };
    config.policy.hidden = vec![64];
    let opts = RunOptions {
        env_factory: Some(&lecture_grid_factory),
        ..RunOptions::default()
    };
    a3c::A3c::train_with(&config, seed, opts).unwrap()
}

fn grid_check(name: &str, mut result: TrainResult) {
    let r = compare_with_exact(&mut result.policy, &lecture_grid(), 1e-6).unwrap();
    assert_matches_exact(name, &r);
}

/// Greedy policy = value iteration's where there are no ties; critic = exact V^π of the
/// learned policy within 0.05 (two workers of four envs, γ = 0.9).
#[test]
fn two_workers_match_value_iteration_on_the_lecture_grid() {
    grid_check("a3c 2 workers seed 0", grid_run(0, 2));
}

// --- Measurements (`cargo test --release -p rlforge-agents --test a3c -- --ignored --nocapture`)

/// The first update at which the mean of the last 100 training episodes reaches 475, as
/// `(global_step, wall seconds)` (the wall time from the metrics' steps/s).
fn threshold_crossing(history: &[UpdateMetrics]) -> Option<(u64, f64)> {
    let mut window: Vec<f64> = Vec::new();
    history
        .iter()
        .find(|m| mean_100_reached(&mut window, m))
        .map(|m| (m.global_step, m.global_step as f64 / m.fps))
}

/// Steps and wall time until the mean of the last 100 episodes reaches 475 on
/// CartPole-v1 with 2 workers, 5 seeds, then a 100-episode deterministic evaluation of
/// the final policy (no callback: nobody waits for verdicts).
#[test]
#[ignore]
fn five_seeds_to_the_cartpole_threshold() {
    let config = A3cConfig {
        total_timesteps: 500_000,
        ..A3cConfig::default()
    };
    println!(
        "| seed | steps to mean 475 (last 100 ep.) | wall s to it | total s | final eval mean (100 ep.) |"
    );
    println!("|---|---|---|---|---|");
    for seed in 0..5u64 {
        let t = Instant::now();
        let mut r = a3c::A3c::train(&config, seed).unwrap();
        let total = t.elapsed().as_secs_f64();
        let e = evaluate(&mut r.policy, "CartPole-v1", 100, true, 1000 + seed, None).unwrap();
        let (steps, secs) = match threshold_crossing(&r.history) {
            Some((s, w)) => (s.to_string(), format!("{w:.2}")),
            None => ("not reached".into(), "-".into()),
        };
        println!("| {seed} | {steps} | {secs} | {total:.2} | {:.1} |", e.mean);
        // README's claim, per seed: the threshold is reached and the final policy is
        // solved (500 on the recorded run; asserted >= 475, as two workers interleave
        // differently run to run).
        assert!(
            threshold_crossing(&r.history).is_some(),
            "seed {seed}: 475 not reached"
        );
        assert!(e.mean >= 475.0, "seed {seed}: final eval {}", e.mean);
    }
}

/// Training throughput (env steps per second, no callback) at 1 and 2 workers, with each
/// worker's lock wait / hold times and gradient staleness.
#[test]
#[ignore]
fn throughput_and_lock_figures() {
    for workers in [1usize, 2] {
        let config = A3cConfig {
            total_timesteps: 400_000,
            workers,
            ..A3cConfig::default()
        };
        for seed in 0..3 {
            let run = a3c::train_with_stats(&config, seed, RunOptions::default()).unwrap();
            let secs = run.wall.as_secs_f64();
            println!(
                "{workers} worker(s) seed {seed}: {} steps in {secs:.2}s = {:.0} steps/s, {} updates",
                run.result.global_step,
                run.result.global_step as f64 / secs,
                run.result.updates
            );
            for w in &run.workers {
                println!(
                    "  worker {}: {} applied; lock wait total {:?} mean {:?} p50 <{:?} p99 <{:?} max {:?}; hold total {:?} mean {:?} p50 <{:?} p99 <{:?} max {:?}; staleness mean {:.2} max {}",
                    w.worker,
                    w.applied,
                    w.wait,
                    w.mean_wait(),
                    w.wait_quantile(0.5),
                    w.wait_quantile(0.99),
                    w.max_wait,
                    w.hold,
                    w.mean_hold(),
                    w.hold_quantile(0.5),
                    w.hold_quantile(0.99),
                    w.max_hold,
                    w.mean_staleness(),
                    w.max_staleness
                );
            }
        }
    }
}
