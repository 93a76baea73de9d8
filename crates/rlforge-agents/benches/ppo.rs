//! Criterion benches: rollout collection on CartPole-v1 (4 envs x 128 steps, 8 x 5); one
//! PPO iteration (setup + rollout + 4 epochs x 4 minibatches) at CleanRL/PureJaxRL
//! settings, one at rl-zoo's CartPole settings (8 x 32, 20 epochs of one batch), each also
//! with the minibatch gradient split over two threads by rows (`update_shards = 2`) and by
//! network (`update_threads = 2`, the actor and the critic at once); 25 A2C
//! updates at SB3/rl-zoo settings (8 x 5); and time to threshold: PPO on CartPole-v1 from
//! the start of `train` to the first periodic evaluation (20 deterministic episodes every
//! 10k steps, evaluation time included) with a mean of at least 475.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p rlforge-agents --bench ppo`. Wall time: on a
//! loaded machine compare figures taken under similar load (`uptime`).

use rlforge_agents::algo::Algorithm;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::eval::evaluate;
use rlforge_agents::policy::{Policy, PolicyConfig};
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::rollout::{Collector, Normalizer};
use rlforge_agents::train::{
    AgentView, Callback, Control, RunOptions, UpdateMetrics, make_vector_env,
};
use rlforge_core::Rng;

fn rollout(c: &mut Criterion) {
    for (envs, steps) in [(4usize, 128usize), (8, 5)] {
        let mut venv = make_vector_env("CartPole-v1", None, envs, 1).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let mut policy = Policy::new(
            venv.single_observation_space(),
            venv.single_action_space(),
            &PolicyConfig::default(),
            &mut rng,
        )
        .unwrap();
        let norm = Normalizer::new(4, envs, false, false, 0.99);
        let mut col = Collector::new(venv.as_ref(), steps, 1, norm).unwrap();
        col.reset(venv.as_mut(), Some(0)).unwrap();
        c.bench_function(&format!("rollout CartPole {envs}x{steps}"), |b| {
            b.iter(|| {
                col.collect(venv.as_mut(), &mut policy, &mut rng).unwrap();
                black_box(col.buffer.rewards[0]);
            })
        });
    }
}

fn a2c_updates(c: &mut Criterion) {
    let zoo = A2cConfig {
        total_timesteps: 40 * 25,
        ..A2cConfig::zoo_cartpole()
    };
    c.bench_function("a2c 25 updates zoo 8x5", |b| {
        b.iter(|| black_box(a2c::A2c::train(&zoo, 0).unwrap().global_step))
    });
}

/// Stops the run at the first evaluation (every 10k steps, 20 deterministic episodes) with
/// a mean of at least 475.
struct SolveStop {
    next: u64,
    solved: bool,
}

impl Callback for SolveStop {
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        if m.global_step < self.next {
            return Ok(Control::Continue);
        }
        self.next += 10_000;
        let mut policy = agent.policy.clone();
        let e = evaluate(
            &mut policy,
            "CartPole-v1",
            20,
            true,
            10_000 + m.global_step,
            Some(agent.normalizer),
        )
        .unwrap();
        if e.mean >= 475.0 {
            self.solved = true;
            Ok(Control::Stop)
        } else {
            Ok(Control::Continue)
        }
    }
}

fn time_to_threshold(c: &mut Criterion) {
    let mut g = c.benchmark_group("ppo time to 475");
    g.sample_size(10);
    let cleanrl = PpoConfig {
        total_timesteps: 200_000,
        ..PpoConfig::default()
    };
    for seed in [0u64, 3] {
        g.bench_function(format!("CleanRL 4x128 seed {seed}"), |b| {
            b.iter(|| {
                let mut cb = SolveStop {
                    next: 10_000,
                    solved: false,
                };
                let r = ppo::Ppo::train_with(
                    &cleanrl,
                    seed,
                    RunOptions {
                        callback: Some(&mut cb),
                        ..RunOptions::default()
                    },
                )
                .unwrap();
                assert!(cb.solved, "seed {seed} did not reach 475");
                black_box(r.global_step)
            })
        });
    }
    g.finish();
}

fn one_iteration(c: &mut Criterion) {
    let cleanrl = PpoConfig {
        total_timesteps: 512,
        ..PpoConfig::default()
    };
    c.bench_function("ppo iteration CleanRL 4x128 4x4", |b| {
        b.iter(|| black_box(ppo::Ppo::train(&cleanrl, 0).unwrap().global_step))
    });
    let zoo = PpoConfig {
        total_timesteps: 256,
        ..PpoConfig::zoo_cartpole()
    };
    c.bench_function("ppo iteration zoo 8x32 20x1", |b| {
        b.iter(|| black_box(ppo::Ppo::train(&zoo, 0).unwrap().global_step))
    });
    for (name, base) in [("CleanRL 4x128 4x4", cleanrl), ("zoo 8x32 20x1", zoo)] {
        let two = PpoConfig {
            update_shards: 2,
            ..base.clone()
        };
        c.bench_function(&format!("ppo iteration {name} 2 update shards"), |b| {
            b.iter(|| black_box(ppo::Ppo::train(&two, 0).unwrap().global_step))
        });
        let threads = PpoConfig {
            update_threads: 2,
            ..base
        };
        c.bench_function(&format!("ppo iteration {name} 2 update threads"), |b| {
            b.iter(|| black_box(ppo::Ppo::train(&threads, 0).unwrap().global_step))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = rollout, one_iteration, a2c_updates, time_to_threshold
}
criterion_main!(benches);
