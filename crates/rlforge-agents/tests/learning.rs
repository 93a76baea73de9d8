//! Learning, truncation, determinism and resume tests with fixed seeds and small budgets.

mod common;

use rlforge_agents::AgentsError;
use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::algo::Algorithm;
use rlforge_agents::eval::evaluate;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{Control, RunOptions, UpdateMetrics};

/// CartPole-v1 is solved at 475; a random policy scores ~22.
#[test]
fn ppo_learns_cartpole_in_50k_steps() {
    let config = PpoConfig {
        total_timesteps: 50_000,
        ..PpoConfig::default()
    };
    let mut r = ppo::Ppo::train(&config, 1).unwrap();
    let e = evaluate(&mut r.policy, "CartPole-v1", 10, true, 123, None).unwrap();
    eprintln!("ppo 50k: eval mean {} std {}", e.mean, e.std);
    assert!(e.mean >= 300.0, "PPO eval mean {} after 50k steps", e.mean);
}

#[test]
fn a2c_learns_cartpole() {
    let config = A2cConfig {
        total_timesteps: 300_000,
        ..A2cConfig::zoo_cartpole()
    };
    let mut r = a2c::A2c::train(&config, 0).unwrap();
    let e = evaluate(&mut r.policy, "CartPole-v1", 10, true, 123, None).unwrap();
    eprintln!("a2c 300k: eval mean {} std {}", e.mean, e.std);
    // Seeds 0, 1, 2 all evaluate at 500 after 300k steps (about 1 s).
    assert!(e.mean >= 400.0, "A2C eval mean {}", e.mean);
}

/// PPO's critic on the phase env (see `common::assert_truncation_bootstrap`): GAE with
/// λ = 0.95, rollouts of 28 steps = 4 whole episodes per env.
fn phase_values_ppo(handle_timeout: bool) -> [f64; common::PHASES] {
    let mut config = PpoConfig {
        env_id: "PhaseEnv".into(),
        total_timesteps: 40_000,
        num_envs: 4,
        n_steps: 4 * common::PHASE_LIMIT as usize,
        num_minibatches: 4,
        gamma: common::PHASE_GAMMA,
        gae_lambda: 0.95,
        learning_rate: 3e-3,
        anneal_lr: true,
        ent_coef: 0.0,
        clip_vloss: false,
        handle_timeout_termination: handle_timeout,
        ..PpoConfig::default()
    };
    config.policy.hidden = vec![64];
    common::phase_values(|opts| ppo::Ppo::train_with(&config, 0, opts).unwrap())
}

/// Truncations bootstrap from V(final observation), not from the reset or the pre-step
/// observation, and treating them as terminations (SB3 issue #633) converges where that
/// rule's fixed point says.
#[test]
fn truncation_bootstraps_from_the_final_observation() {
    common::assert_truncation_bootstrap("ppo", 0.95, 0.03, phase_values_ppo);
}

/// A2C's critic on the phase env: n-step returns (λ = 1) over rollouts of 7 steps, one
/// whole episode per env.
fn phase_values_a2c(handle_timeout: bool) -> [f64; common::PHASES] {
    let mut config = A2cConfig {
        env_id: "PhaseEnv".into(),
        total_timesteps: 60_000,
        num_envs: 4,
        n_steps: common::PHASE_LIMIT as usize,
        gamma: common::PHASE_GAMMA,
        learning_rate: 3e-3,
        anneal_lr: true,
        handle_timeout_termination: handle_timeout,
        ..A2cConfig::default()
    };
    config.policy.hidden = vec![64];
    common::phase_values(|opts| a2c::A2c::train_with(&config, 0, opts).unwrap())
}

#[test]
fn a2c_truncation_bootstraps_from_the_final_observation() {
    common::assert_truncation_bootstrap("a2c", 1.0, 0.03, phase_values_a2c);
}

fn small_ppo() -> PpoConfig {
    PpoConfig {
        total_timesteps: 8 * 4 * 64,
        n_steps: 64,
        ..PpoConfig::default()
    }
}

fn strip(h: &[UpdateMetrics]) -> Vec<UpdateMetrics> {
    h.iter().map(UpdateMetrics::deterministic_part).collect()
}

#[test]
fn training_is_bit_identical_for_a_seed_and_any_thread_count() {
    let c = small_ppo();
    let a = ppo::Ppo::train(&c, 7).unwrap();
    let b = ppo::Ppo::train(&c, 7).unwrap();
    let threaded = ppo::Ppo::train(
        &PpoConfig {
            env_threads: 2,
            ..c.clone()
        },
        7,
    )
    .unwrap();
    assert_eq!(a.params_hash(), b.params_hash());
    assert_eq!(a.params_hash(), threaded.params_hash());
    assert_eq!(strip(&a.history), strip(&b.history));
    assert_eq!(strip(&a.history), strip(&threaded.history));
    let other = ppo::Ppo::train(&c, 8).unwrap();
    assert_ne!(a.params_hash(), other.params_hash());
    let ca = A2cConfig {
        total_timesteps: 2_000,
        ..A2cConfig::default()
    };
    assert_eq!(
        a2c::A2c::train(&ca, 3).unwrap().params_hash(),
        a2c::A2c::train(&ca, 3).unwrap().params_hash()
    );
}

/// With the minibatch gradient split into two row shards on two threads, a run is still a
/// pure function of (config, seed): bit-identical run to run and at any env thread count.
#[test]
fn sharded_update_is_bit_identical_run_to_run() {
    let c = PpoConfig {
        update_shards: 2,
        ..small_ppo()
    };
    let a = ppo::Ppo::train(&c, 7).unwrap();
    let b = ppo::Ppo::train(
        &PpoConfig {
            env_threads: 2,
            ..c.clone()
        },
        7,
    )
    .unwrap();
    assert_eq!(a.params_hash(), b.params_hash());
    assert_eq!(strip(&a.history), strip(&b.history));
    // A different summation order than the one-pass update, so different bits.
    assert_ne!(
        a.params_hash(),
        ppo::Ppo::train(&small_ppo(), 7).unwrap().params_hash()
    );
}

/// The sharded update learns like the one-pass one (same budget as the PPO learning test).
#[test]
fn ppo_with_two_update_shards_learns_cartpole_in_50k_steps() {
    let config = PpoConfig {
        total_timesteps: 50_000,
        update_shards: 2,
        ..PpoConfig::default()
    };
    let mut r = ppo::Ppo::train(&config, 1).unwrap();
    let e = evaluate(&mut r.policy, "CartPole-v1", 10, true, 123, None).unwrap();
    eprintln!(
        "ppo 50k, 2 update shards: eval mean {} std {}",
        e.mean, e.std
    );
    assert!(e.mean >= 300.0, "PPO eval mean {} after 50k steps", e.mean);
}

#[test]
fn resuming_from_a_checkpoint_is_bit_identical_to_never_stopping() {
    let dir = std::env::temp_dir().join(format!("rlforge-agents-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let full_path = dir.join("full.safetensors");
    let part_path = dir.join("part.safetensors");
    let base = PpoConfig {
        checkpoint_every: 4,
        normalize_observation: true,
        normalize_reward: true,
        ..small_ppo()
    };
    let full = ppo::Ppo::train(
        &PpoConfig {
            checkpoint_path: Some(full_path),
            ..base.clone()
        },
        5,
    )
    .unwrap();
    let part_cfg = PpoConfig {
        checkpoint_path: Some(part_path.clone()),
        ..base.clone()
    };
    let mut stop_at_4 = |m: &UpdateMetrics| {
        if m.update == 4 {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    let part = ppo::Ppo::train_with(
        &part_cfg,
        5,
        RunOptions {
            callback: Some(&mut stop_at_4),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert!(part.stopped_early && part.updates == 4);
    let resumed = ppo::Ppo::train_with(
        &part_cfg,
        5,
        RunOptions {
            resume_from: Some(part_path.clone()),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert_eq!(resumed.updates, full.updates);
    assert_eq!(resumed.params_hash(), full.params_hash());
    assert_eq!(strip(&resumed.history), strip(&full.history[4..]));
    assert_eq!(resumed.normalizer, full.normalizer);

    // A2C too.
    let a_base = A2cConfig {
        total_timesteps: 40 * 12,
        checkpoint_every: 6,
        checkpoint_path: Some(dir.join("a2c.safetensors")),
        ..A2cConfig::default()
    };
    let a_full = a2c::A2c::train(&a_base, 2).unwrap();
    let mut stop_at_6 = |m: &UpdateMetrics| {
        if m.update == 6 {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    a2c::A2c::train_with(
        &a_base,
        2,
        RunOptions {
            callback: Some(&mut stop_at_6),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let a_res = a2c::A2c::train_with(
        &a_base,
        2,
        RunOptions {
            resume_from: a_base.checkpoint_path.clone(),
            ..RunOptions::default()
        },
    )
    .unwrap();
    assert_eq!(a_res.params_hash(), a_full.params_hash());

    // Mismatches are named.
    let wrong_env = PpoConfig {
        env_id: "Acrobot-v1".into(),
        ..part_cfg.clone()
    };
    let e = ppo::Ppo::train_with(
        &wrong_env,
        5,
        RunOptions {
            resume_from: Some(part_path.clone()),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("env_id"), "{e}");
    let mut wide = part_cfg.clone();
    wide.policy.hidden = vec![32, 32];
    let e = ppo::Ppo::train_with(
        &wide,
        5,
        RunOptions {
            resume_from: Some(part_path.clone()),
            ..RunOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("network"), "{e}");
    let e = a2c::A2c::train_with(
        &a_base,
        2,
        RunOptions {
            resume_from: Some(part_path),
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

#[test]
fn invalid_config_fails_before_any_work() {
    let c = PpoConfig {
        gamma: 1.5,
        env_id: "NoSuchEnv-v0".into(),
        ..PpoConfig::default()
    };
    let e = ppo::Ppo::train(&c, 0).unwrap_err();
    assert!(e.to_string().contains("gamma = 1.5"), "{e}");
    let e = ppo::Ppo::train(
        &PpoConfig {
            env_id: "NoSuchEnv-v0".into(),
            ..small_ppo()
        },
        0,
    )
    .unwrap_err();
    assert!(matches!(e, AgentsError::Envs(_)), "{e}");
}

/// A NaN observation or reward is caught in the rollout that sees it, as a `Diverged`
/// error naming the site and the update (not later as a non-finite gradient), by every
/// algorithm: `NanEnv` emits it at step 100 of each env, inside update 4 of 32-step
/// rollouts (steps 97-128), and inside REINFORCE's first batch of episodes.
#[test]
fn a_nan_observation_or_reward_is_named_with_its_update() {
    use rlforge_agents::a3c::{self, A3cConfig};
    use rlforge_agents::actor_critic::{self, ActorCriticConfig};
    use rlforge_agents::reinforce::{self, ReinforceConfig};
    use rlforge_core::testing::{NanEnv, NanTarget};
    fn obs(_: usize) -> rlforge_agents::Result<Box<dyn rlforge_core::Env>> {
        Ok(Box::new(NanEnv::new(100, NanTarget::Observation)?))
    }
    fn reward(_: usize) -> rlforge_agents::Result<Box<dyn rlforge_core::Env>> {
        Ok(Box::new(NanEnv::new(100, NanTarget::Reward)?))
    }
    type Factory = fn(usize) -> rlforge_agents::Result<Box<dyn rlforge_core::Env>>;
    let cases: [(&str, Factory); 2] = [("observation", obs), ("reward", reward)];
    for (site, factory) in cases {
        let opts = || RunOptions {
            env_factory: Some(&factory),
            ..RunOptions::default()
        };
        let ppo_cfg = PpoConfig {
            env_id: "NanEnv".into(),
            num_envs: 2,
            n_steps: 32,
            total_timesteps: 2 * 32 * 10,
            ..PpoConfig::default()
        };
        let a2c_cfg = A2cConfig {
            env_id: "NanEnv".into(),
            num_envs: 2,
            n_steps: 32,
            total_timesteps: 2 * 32 * 10,
            ..A2cConfig::default()
        };
        let a3c_cfg = A3cConfig {
            env_id: "NanEnv".into(),
            workers: 1,
            envs_per_worker: 2,
            n_steps: 32,
            total_timesteps: 2 * 32 * 10,
            ..A3cConfig::default()
        };
        let ac_cfg = ActorCriticConfig {
            env_id: "NanEnv".into(),
            num_envs: 2,
            n_steps: 32,
            total_timesteps: 2 * 32 * 10,
            ..ActorCriticConfig::default()
        };
        // REINFORCE's first update collects whole episodes, which never end here.
        let reinforce_cfg = ReinforceConfig {
            env_id: "NanEnv".into(),
            num_envs: 2,
            total_timesteps: 10_000,
            ..ReinforceConfig::default()
        };
        let errors = [
            (
                "ppo",
                4,
                ppo::Ppo::train_with(&ppo_cfg, 0, opts()).unwrap_err(),
            ),
            (
                "a2c",
                4,
                a2c::A2c::train_with(&a2c_cfg, 0, opts()).unwrap_err(),
            ),
            (
                "a3c",
                4,
                a3c::A3c::train_with(&a3c_cfg, 0, opts()).unwrap_err(),
            ),
            (
                "actor-critic",
                4,
                actor_critic::ActorCritic::train_with(&ac_cfg, 0, opts()).unwrap_err(),
            ),
            (
                "reinforce",
                1,
                reinforce::Reinforce::train_with(&reinforce_cfg, 0, opts()).unwrap_err(),
            ),
        ];
        for (name, want, e) in errors {
            match &e {
                AgentsError::Diverged { update, what, .. } => {
                    assert_eq!((*what, *update), (site, want), "{name}: {e}");
                }
                other => panic!("{name}: {other}"),
            }
        }
    }
}

/// A NaN injected at each internal site (value target, advantage, loss, gradient,
/// parameters, optimizer state; `RunOptions::fault`) stops every algorithm at that update
/// with a `Diverged` error naming the site, and no checkpoint of that update or later is
/// written: with a boundary after every update, the latest file holds the update before.
#[test]
fn a_nan_at_each_internal_site_stops_the_run_before_its_checkpoint() {
    use rlforge_agents::algo::Algo;
    const AT: u64 = 3;
    for algo in [
        Algo::Ppo,
        Algo::A2c,
        Algo::A3c,
        Algo::ActorCritic,
        Algo::Reinforce,
    ] {
        for site in rlforge_core::fault::SITES {
            let dir = common::temp_dir("fault");
            let path = dir.join("latest.safetensors");
            let mut c = algo.default_config();
            c.set("total_timesteps", "4000").unwrap();
            if algo == Algo::A3c {
                c.set("workers", "1").unwrap();
            }
            c.set_checkpoint(1, Some(path.clone()));
            let opts = RunOptions {
                fault: Some((site, AT)),
                ..RunOptions::default()
            };
            let e = c.train_with(0, opts).unwrap_err();
            let want = if site == "gradient" {
                "gradient norm"
            } else {
                site
            };
            match &e {
                AgentsError::Diverged {
                    update,
                    what,
                    value,
                } => {
                    assert_eq!((*update, *what), (AT, want), "{algo:?} {site}: {e}");
                    assert!(value.is_nan(), "{algo:?} {site}: {e}");
                }
                other => panic!("{algo:?} {site}: {other}"),
            }
            let ck = rlforge_agents::checkpoint::load::<serde_json::Value>(&path).unwrap();
            assert_eq!(ck.state.update, AT - 1, "{algo:?} {site}");
            std::fs::remove_dir_all(&dir).ok();
        }
    }
    // Unknown sites and update 0 are refused up front.
    let mut c = Algo::Ppo.default_config();
    c.set("total_timesteps", "4000").unwrap();
    for fault in [("weights", 3), ("loss", 0)] {
        let opts = RunOptions {
            fault: Some(fault),
            ..RunOptions::default()
        };
        let e = c.train_with(0, opts).unwrap_err().to_string();
        assert!(
            e.contains("fault") && e.contains("one of value target"),
            "{e}"
        );
    }
}
