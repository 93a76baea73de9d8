//! Vector-env stepping throughput on a trivial env (4 floats of state, a handful of flops
//! per step, episodes of 200 steps), sync and threaded, at 1, 8, 64 and 1024 envs.
//! Reported as env-steps per second (criterion "elements").

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rlforge_core::error::Result;
use rlforge_core::{
    ActionRef, ActionsRef, AutoresetMode, Env, Info, Rng, Space, Status, StepInfo, SyncVectorEnv,
    ThreadedVectorEnv, VectorEnv,
};

/// About the cost of CartPole without the trigonometry.
#[derive(Debug, Clone)]
struct TrivialEnv {
    obs_space: Space,
    act_space: Space,
    s: [f32; 4],
    t: u32,
    rng: Rng,
}

impl TrivialEnv {
    fn new() -> Self {
        Self {
            obs_space: Space::box_uniform(f64::NEG_INFINITY, f64::INFINITY, &[4]).unwrap(),
            act_space: Space::discrete(2).unwrap(),
            s: [0.0; 4],
            t: 0,
            rng: Rng::seed_from_u64(0),
        }
    }
}

impl Env for TrivialEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _: &mut Info) -> Result<()> {
        if let Some(s) = seed {
            self.rng = Rng::seed_from_u64(s);
        }
        for x in &mut self.s {
            *x = self.rng.uniform_f32() * 0.1 - 0.05;
        }
        self.t = 0;
        obs.copy_from_slice(&self.s);
        Ok(())
    }
    #[inline]
    fn step_into(&mut self, a: ActionRef<'_>, obs: &mut [f32], _: &mut Info) -> Result<StepInfo> {
        let a = match a {
            ActionRef::Discrete(a @ 0..=1) => a,
            other => {
                self.act_space.check_action(other)?;
                0
            }
        };
        let force = if a == 1 { 1.0 } else { -1.0 };
        let dt = 0.02;
        // Work on locals and store once: element-wise updates of `self.s` followed by a
        // 16-byte copy would stall on store forwarding.
        let [mut x, mut v, mut th, mut w] = self.s;
        v += dt * (force - 0.1 * th);
        x += dt * v;
        w += dt * (0.5 * th - force);
        th += dt * w;
        self.s = [x, v, th, w];
        self.t += 1;
        obs.copy_from_slice(&[x, v, th, w]);
        let status = if self.t >= 200 {
            Status::Truncated
        } else {
            Status::Running
        };
        Ok(StepInfo::new(1.0, status))
    }
}

fn bench_vector(c: &mut Criterion) {
    let mut group = c.benchmark_group("vector_step");
    group
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .sample_size(20);
    for n in [1usize, 8, 64, 1024] {
        let actions: Vec<i64> = (0..n).map(|i| (i % 2) as i64).collect();
        group.throughput(Throughput::Elements(n as u64));
        let mut sync = SyncVectorEnv::new(
            (0..n).map(|_| TrivialEnv::new()).collect(),
            AutoresetMode::NextStep,
        )
        .unwrap();
        sync.reset(Some(0)).unwrap();
        group.bench_with_input(BenchmarkId::new("sync", n), &n, |b, _| {
            b.iter(|| {
                sync.step(ActionsRef::Discrete(&actions)).unwrap();
                black_box(sync.observations()[0]);
            })
        });
        let mut thr = ThreadedVectorEnv::new(
            (0..n).map(|_| TrivialEnv::new()).collect(),
            AutoresetMode::NextStep,
            2,
        )
        .unwrap();
        thr.reset(Some(0)).unwrap();
        group.bench_with_input(BenchmarkId::new("threaded2", n), &n, |b, _| {
            b.iter(|| {
                thr.step(ActionsRef::Discrete(&actions)).unwrap();
                black_box(thr.observations()[0]);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_vector);
criterion_main!(benches);
