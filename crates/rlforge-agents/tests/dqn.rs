//! DQN: determinism, bit-identical resume (replay buffer and target network included),
//! truncation handling, learning on CartPole-v1 with rl-baselines3-zoo's preset, and
//! (ignored) the 5-seed solves.

mod common;

use std::time::Instant;

use rlforge_agents::dqn::{self, DqnConfig, replay_state_path};
use rlforge_agents::eval::evaluate;
use rlforge_agents::replay::ReplayBuffer;
use rlforge_agents::train::{RunOptions, TrainResult};

/// A small CartPole config: 2 envs, rollouts of 16 vector steps, learning from step 64,
/// a Polyak target (its state matters between updates) and Double DQN with the dueling
/// head, so every part of the state is exercised.
fn small(total: u64) -> DqnConfig {
    let mut c = DqnConfig {
        total_timesteps: total,
        num_envs: 2,
        learning_rate: 1e-3,
        buffer_size: 300,
        learning_starts: 64,
        batch_size: 16,
        tau: 0.5,
        train_freq: 16,
        gradient_steps: 4,
        target_update_interval: 8,
        exploration_fraction: 0.5,
        double_q: true,
        dueling: true,
        ..DqnConfig::default()
    };
    c.policy.hidden = vec![16, 16];
    c
}

#[test]
fn same_seed_same_bits_at_any_env_thread_count() {
    let c = small(1_600);
    common::assert_bit_identical("dqn", 3, |seed, threads| {
        dqn::train(
            &DqnConfig {
                env_threads: threads,
                ..c.clone()
            },
            seed,
        )
        .unwrap()
    });
}

/// Stopped at update 20 (a boundary, 640 steps: the 300-row buffer has wrapped) and
/// resumed from the checkpoint: the weights and every later update's metrics equal the
/// uninterrupted run's; the replay state file holds the buffer of that boundary.
#[test]
fn resume_is_bit_identical_including_the_replay_buffer() {
    let dir = common::temp_dir("dqn-resume");
    let path = dir.join("dqn.safetensors");
    let c = DqnConfig {
        checkpoint_every: 20,
        checkpoint_path: Some(path.clone()),
        ..small(1_600)
    };
    let train = |opts: RunOptions<'_>| dqn::train_with(&c, 7, opts).unwrap();
    let r = common::assert_resume_is_bit_identical("dqn", &path, 20, train);
    assert_eq!(r.full.updates, 50);
    // Resume once more from the (rewritten, final) checkpoint's boundary 40: the replay
    // state at 40 is what the run left, and losing it is refused by name.
    let bytes = std::fs::read(replay_state_path(&path)).unwrap();
    let (buf, extra, meta) = ReplayBuffer::from_bytes(&bytes, &path).unwrap();
    assert!(buf.is_full() && buf.len() == 300);
    assert_eq!(meta["update"], 40);
    assert!(extra.contains_key("target"));
    // A replay state from another boundary is refused.
    let stale = DqnConfig {
        checkpoint_every: 20,
        checkpoint_path: Some(dir.join("other.safetensors")),
        ..small(1_600)
    };
    let mut cb = common::stop_at(20);
    dqn::train_with(
        &stale,
        7,
        RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        },
    )
    .unwrap();
    std::fs::copy(
        replay_state_path(&path),
        replay_state_path(&dir.join("other.safetensors")),
    )
    .unwrap();
    let e = dqn::train_with(
        &stale,
        7,
        RunOptions {
            resume_from: Some(dir.join("other.safetensors")),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("update"), "{e}");
    std::fs::remove_file(replay_state_path(&path)).unwrap();
    let e = dqn::train_with(
        &c,
        7,
        RunOptions {
            resume_from: Some(path),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("replay"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bad config fails before any env is built, naming field, value and expectation.
#[test]
fn bad_config_is_a_clear_error_before_any_work() {
    for (k, v, needle) in [
        ("gradient_steps", "-3", "gradient_steps = -3"),
        ("tau", "2", "tau = 2"),
        (
            "exploration_initial_eps",
            "-1",
            "exploration_initial_eps = -1",
        ),
    ] {
        let mut c = DqnConfig::zoo_cartpole();
        c.set(k, v).unwrap();
        let e = dqn::train(&c, 0).unwrap_err().to_string();
        assert!(e.contains(needle), "{k}={v}: {e}");
    }
}

/// Trains the zoo preset on CartPole-v1 and evaluates 10 deterministic episodes.
fn cartpole(seed: u64) -> (TrainResult, f64, f64) {
    let text = include_str!("../../rlforge-run/presets/dqn/CartPole-v1.toml");
    let c: DqnConfig = toml::from_str(text).unwrap();
    assert_eq!(c, DqnConfig::zoo_cartpole());
    let t = Instant::now();
    let mut r = dqn::train(&c, seed).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let e = evaluate(&mut r.policy, "CartPole-v1", 10, true, 1_000 + seed, None).unwrap();
    eprintln!(
        "dqn CartPole-v1 seed {seed}: {} steps in {secs:.1} s, eval mean {} std {}",
        r.global_step, e.mean, e.std
    );
    (r, e.mean, secs)
}

/// The zoo preset solves CartPole-v1 (eval ≥ 475) with seed 0.
#[test]
fn dqn_solves_cartpole_with_the_zoo_preset() {
    let (r, mean, _) = cartpole(0);
    assert_eq!(r.global_step, 50_176, "196 rollouts of 256 steps");
    assert!(mean >= 475.0, "eval mean {mean}");
}

/// Five seeds, each solving CartPole-v1 (eval ≥ 475). About a minute per seed.
#[test]
#[ignore]
fn dqn_solves_cartpole_five_seeds() {
    let means: Vec<f64> = (0..5).map(|s| cartpole(s).1).collect();
    eprintln!("dqn CartPole-v1 5 seeds: {means:?}");
    assert!(means.iter().all(|&m| m >= 475.0), "{means:?}");
}

/// Five seeds, each solving Acrobot-v1 (eval ≥ −100) with the zoo preset.
#[test]
#[ignore]
fn dqn_solves_acrobot_five_seeds() {
    let text = include_str!("../../rlforge-run/presets/dqn/Acrobot-v1.toml");
    let c: DqnConfig = toml::from_str(text).unwrap();
    let mut means = Vec::new();
    for seed in 0..5 {
        let t = Instant::now();
        let mut r = dqn::train(&c, seed).unwrap();
        let e = evaluate(&mut r.policy, "Acrobot-v1", 10, true, 1_000 + seed, None).unwrap();
        eprintln!(
            "dqn Acrobot-v1 seed {seed}: {:.1} s, eval mean {} std {}",
            t.elapsed().as_secs_f64(),
            e.mean,
            e.std
        );
        means.push(e.mean);
    }
    assert!(means.iter().all(|&m| m >= -100.0), "{means:?}");
}

#[test]
#[ignore]
fn debug_curve() {
    let c = DqnConfig::zoo_cartpole();
    let r = dqn::train(&c, 0).unwrap();
    for chunk in r.history.chunks(10) {
        let rets: Vec<f64> = chunk
            .iter()
            .flat_map(|m| m.episode_returns.clone())
            .collect();
        let mean = rets.iter().sum::<f64>() / rets.len().max(1) as f64;
        let last = chunk.last().unwrap();
        eprintln!(
            "upd {} step {} eps {} mean ret {mean:.1} loss {:.4} gnorm {:.3}",
            last.update,
            last.global_step,
            rets.len(),
            last.value_loss,
            last.grad_norm
        );
    }
}
