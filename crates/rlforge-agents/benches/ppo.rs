//! Criterion benches: rollout collection on CartPole-v1 (4 envs x 128 steps) and one PPO
//! iteration (setup + rollout + 4 epochs x 4 minibatches) at CleanRL/PureJaxRL settings,
//! and one iteration at rl-zoo's CartPole settings (8 x 32, 20 epochs of one batch).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

use rlforge_agents::policy::{Policy, PolicyConfig};
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::rollout::{Collector, Normalizer};
use rlforge_agents::train::make_vector_env;
use rlforge_core::Rng;

fn rollout(c: &mut Criterion) {
    let mut venv = make_vector_env("CartPole-v1", None, 4, 1).unwrap();
    let mut rng = Rng::seed_from_u64(0);
    let mut policy = Policy::new(
        venv.single_observation_space(),
        venv.single_action_space(),
        &PolicyConfig::default(),
        &mut rng,
    )
    .unwrap();
    let norm = Normalizer::new(4, 4, false, false, 0.99);
    let mut col = Collector::new(venv.as_ref(), 128, 1, norm).unwrap();
    col.reset(venv.as_mut(), Some(0)).unwrap();
    c.bench_function("rollout CartPole 4x128", |b| {
        b.iter(|| {
            col.collect(venv.as_mut(), &mut policy, &mut rng).unwrap();
            black_box(col.buffer.rewards[0]);
        })
    });
}

fn one_iteration(c: &mut Criterion) {
    let cleanrl = PpoConfig {
        total_timesteps: 512,
        ..PpoConfig::default()
    };
    c.bench_function("ppo iteration CleanRL 4x128 4x4", |b| {
        b.iter(|| black_box(ppo::train(&cleanrl, 0).unwrap().global_step))
    });
    let zoo = PpoConfig {
        total_timesteps: 256,
        ..PpoConfig::zoo_cartpole()
    };
    c.bench_function("ppo iteration zoo 8x32 20x1", |b| {
        b.iter(|| black_box(ppo::train(&zoo, 0).unwrap().global_step))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = rollout, one_iteration
}
criterion_main!(benches);
