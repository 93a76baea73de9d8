//! Single-env step cost of each classic-control env, through the `Env` hot path
//! (`step_into` with caller-owned buffers, reset when an episode ends) and for the bare
//! dynamics. Run: `cargo bench -p rlforge-envs --bench step`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use rlforge_core::{ActionRef, Env, Info, Rng};
use rlforge_envs::acrobot::AcrobotDynamics;
use rlforge_envs::cartpole::CartPoleDynamics;
use rlforge_envs::pendulum::PendulumDynamics;
use rlforge_envs::{Acrobot, CartPole, MountainCar, MountainCarContinuous, Pendulum};

/// Steps `env` with actions from `action`, resetting at episode ends.
fn bench_env<E: Env>(c: &mut Criterion, name: &str, mut env: E, action: impl Fn(&mut Rng) -> Act) {
    let mut obs = vec![0.0f32; env.obs_len()];
    let mut info = Info::new();
    let mut rng = Rng::seed_from_u64(1);
    env.reset_into(Some(0), &mut obs, &mut info).unwrap();
    let actions: Vec<Act> = (0..1024).map(|_| action(&mut rng)).collect();
    let mut i = 0usize;
    c.bench_function(&format!("env_step/{name}"), |b| {
        b.iter(|| {
            let a = &actions[i & 1023];
            i = i.wrapping_add(1);
            let r = match a {
                Act::D(a) => env.step_into(ActionRef::Discrete(*a), &mut obs, &mut info),
                Act::C(a) => env.step_into(
                    ActionRef::Continuous(std::slice::from_ref(a)),
                    &mut obs,
                    &mut info,
                ),
            }
            .unwrap();
            if r.status.is_done() {
                env.reset_into(None, &mut obs, &mut info).unwrap();
            }
            black_box(&obs);
        })
    });
}

enum Act {
    D(i64),
    C(f32),
}

fn envs(c: &mut Criterion) {
    bench_env(
        c,
        "CartPole",
        CartPole::new(),
        |r| Act::D(r.below(2) as i64),
    );
    bench_env(c, "MountainCar", MountainCar::new(), |r| {
        Act::D(r.below(3) as i64)
    });
    bench_env(
        c,
        "MountainCarContinuous",
        MountainCarContinuous::new(),
        |r| Act::C(r.uniform_range(-1.0, 1.0) as f32),
    );
    bench_env(c, "Acrobot", Acrobot::new(), |r| Act::D(r.below(3) as i64));
    bench_env(c, "Pendulum", Pendulum::new(), |r| {
        Act::C(r.uniform_range(-2.0, 2.0) as f32)
    });
}

fn dynamics(c: &mut Criterion) {
    c.bench_function("dynamics/CartPole", |b| {
        let mut d = CartPoleDynamics::default();
        let mut k = 0u32;
        b.iter(|| {
            k = k.wrapping_add(1);
            if d.step_dynamics(k & 1 == 0) {
                d.state = [0.01, 0.0, 0.01, 0.0];
            }
            black_box(&d.state);
        })
    });
    c.bench_function("dynamics/Acrobot", |b| {
        let mut d = AcrobotDynamics::at([0.05, -0.03, 0.0, 0.0]);
        let mut k = 0u32;
        b.iter(|| {
            k = k.wrapping_add(1);
            if d.step_dynamics((k % 3) as f64 - 1.0) {
                d.state = [0.05, -0.03, 0.0, 0.0];
            }
            black_box(&d.state);
        })
    });
    c.bench_function("dynamics/Pendulum", |b| {
        let mut d = PendulumDynamics::at([2.0, 0.0]);
        b.iter(|| black_box(d.step_dynamics(black_box(1.0))))
    });
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30)
}

criterion_group! {
    name = benches;
    config = config();
    targets = envs, dynamics
}
criterion_main!(benches);
