//! Benchmarks of the hand-written engine at CleanRL's CartPole sizes:
//! - `mlp_forward/B`, `mlp_forward_backward/B`: a 4-64-64-2 tanh MLP at batch B;
//! - `ppo_update/B`: one synthetic PPO minibatch step at batch B — forward of the policy
//!   (4-64-64-2) and value (4-64-64-1) networks, categorical log-probs and entropies, the
//!   clipped surrogate + value loss + entropy bonus gradients, backward, global-norm clip,
//!   Adam;
//! - `inference/8`: actor-critic forward and a categorical sample at batch 8.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p rlforge-nn --bench mlp`.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use rlforge_core::Rng;
use rlforge_nn::optim::{Adam, AdamConfig, Optimizer, clip_grad_norm};
use rlforge_nn::{
    Activation, ActorCritic, ActorCriticSpec, Categorical, Mlp, MlpSpec, Module, Parameters,
};

/// CPU time of the benchmarking thread (`CLOCK_THREAD_CPUTIME_ID`), in ns: on a shared,
/// loaded machine wall time mostly measures the other processes; set `RLFORGE_BENCH_WALL=1`
/// to measure wall time instead.
struct ThreadCpuTime {
    wall: bool,
}

impl ThreadCpuTime {
    fn new() -> Self {
        Self {
            wall: std::env::var_os("RLFORGE_BENCH_WALL").is_some(),
        }
    }

    fn now_ns(&self) -> u64 {
        let clock = if self.wall {
            libc::CLOCK_MONOTONIC
        } else {
            libc::CLOCK_THREAD_CPUTIME_ID
        };
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; the clock ids are valid on Linux.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }
}

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else {
            (1e-6, "ms")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }

    fn scale_throughputs(
        &self,
        _typical: f64,
        _t: &Throughput,
        _values: &mut [f64],
    ) -> &'static str {
        "-"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        self.now_ns()
    }
    fn end(&self, i: u64) -> u64 {
        self.now_ns().saturating_sub(i)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

type C = Criterion<ThreadCpuTime>;

fn randn(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.normal() as f32).collect()
}

fn bench_mlp(c: &mut C) {
    let mut rng = Rng::seed_from_u64(0);
    let spec = MlpSpec::new(&[4, 64, 64, 2], Activation::Tanh, Activation::Identity);
    let mut net = Mlp::new_orthogonal(spec, 0.01, &mut rng).unwrap();
    let mut g = c.benchmark_group("mlp_forward");
    for &b in &[1usize, 8, 64, 256, 2048] {
        let x = randn(b * 4, &mut rng);
        g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bench, &b| {
            bench.iter(|| {
                black_box(net.forward(black_box(&x), b).unwrap());
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("mlp_forward_backward");
    for &b in &[1usize, 8, 64, 256, 2048] {
        let x = randn(b * 4, &mut rng);
        let gy = randn(b * 2, &mut rng);
        g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bench, &b| {
            bench.iter(|| {
                net.zero_grad();
                net.forward(black_box(&x), b).unwrap();
                net.backward(black_box(&gy), None).unwrap();
                black_box(net.grads());
            })
        });
    }
    g.finish();
}

/// Everything one PPO minibatch step touches, preallocated.
struct PpoStep {
    ac: ActorCritic,
    adam: Adam,
    cat: Categorical,
    obs: Vec<f32>,
    actions: Vec<usize>,
    old_logp: Vec<f32>,
    adv: Vec<f32>,
    returns: Vec<f32>,
    logp: Vec<f32>,
    ent: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_logits: Vec<f32>,
    d_v: Vec<f32>,
}

impl PpoStep {
    fn new(batch: usize, rng: &mut Rng) -> Self {
        let ac = ActorCritic::new(ActorCriticSpec::default(), rng).unwrap();
        let adam = Adam::new(AdamConfig::cleanrl(2.5e-4), ac.num_params()).unwrap();
        Self {
            adam,
            ac,
            cat: Categorical::new(2).unwrap(),
            obs: randn(batch * 4, rng),
            actions: (0..batch).map(|_| rng.index(2)).collect(),
            old_logp: (0..batch)
                .map(|_| -0.69 + 0.05 * rng.normal() as f32)
                .collect(),
            adv: randn(batch, rng),
            returns: randn(batch, rng),
            logp: vec![0.0; batch],
            ent: vec![0.0; batch],
            d_logp: vec![0.0; batch],
            d_ent: vec![0.0; batch],
            d_logits: vec![0.0; batch * 2],
            d_v: vec![0.0; batch],
        }
    }

    /// CleanRL ppo.py's loss: pg_loss - 0.01 entropy + 0.5 v_loss (unclipped value loss
    /// 0.5 mean((V - R)²)), clip 0.2, max_grad_norm 0.5.
    fn step(&mut self) {
        let b = self.obs.len() / 4;
        let inv_b = 1.0 / b as f32;
        let (clip, ent_coef, vf_coef) = (0.2f32, 0.01f32, 0.5f32);
        self.ac.zero_grad();
        let (logits, values) = self.ac.forward(&self.obs, b).unwrap();
        self.cat
            .log_prob_entropy(logits, &self.actions, &mut self.logp, &mut self.ent)
            .unwrap();
        for i in 0..b {
            let ratio = (self.logp[i] - self.old_logp[i]).exp();
            let a = self.adv[i];
            // max(-A r, -A clip(r)): the gradient flows only through the unclipped branch.
            let unclipped = -a * ratio;
            let clipped = -a * ratio.clamp(1.0 - clip, 1.0 + clip);
            self.d_logp[i] = if unclipped >= clipped {
                -a * ratio * inv_b
            } else {
                0.0
            };
            self.d_ent[i] = -ent_coef * inv_b;
            self.d_v[i] = vf_coef * (values[i] - self.returns[i]) * inv_b;
        }
        self.cat
            .backward(
                logits,
                &self.actions,
                Some(&self.d_logp),
                Some(&self.d_ent),
                &mut self.d_logits,
            )
            .unwrap();
        self.ac
            .backward(Some(&self.d_logits), Some(&self.d_v))
            .unwrap();
        let (p, g) = self.ac.params_and_grads_mut();
        clip_grad_norm(g, 0.5);
        self.adam.step(p, g).unwrap();
    }
}

fn bench_ppo(c: &mut C) {
    let mut rng = Rng::seed_from_u64(1);
    let mut g = c.benchmark_group("ppo_update");
    for &b in &[64usize, 2048] {
        let mut s = PpoStep::new(b, &mut rng);
        g.bench_function(BenchmarkId::from_parameter(b), |bench| {
            bench.iter(|| s.step())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("inference");
    let b = 8;
    let mut ac = ActorCritic::new(ActorCriticSpec::default(), &mut rng).unwrap();
    let cat = Categorical::new(2).unwrap();
    let obs = randn(b * 4, &mut rng);
    let mut actions = vec![0usize; b];
    g.bench_function(BenchmarkId::from_parameter(b), |bench| {
        bench.iter(|| {
            let (logits, values) = ac.forward(black_box(&obs), b).unwrap();
            cat.sample(logits, &mut rng, &mut actions).unwrap();
            black_box((values, &actions));
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .with_measurement(ThreadCpuTime::new())
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30);
    targets = bench_mlp, bench_ppo
}
/// `RLFORGE_BENCH_MIN=1`: instead of criterion, print the minimum per-call thread CPU time
/// over 200 batches of calls for the headline cases — on a shared, loaded box the minimum is
/// the most reproducible figure.
fn min_report() {
    let clock = ThreadCpuTime { wall: false };
    let min_us = |mut f: Box<dyn FnMut() + '_>, reps: usize| {
        for _ in 0..reps {
            f();
        }
        let mut best = u64::MAX;
        for _ in 0..200 {
            let t = clock.now_ns();
            for _ in 0..reps {
                f();
            }
            best = best.min(clock.now_ns() - t);
        }
        best as f64 / reps as f64 / 1e3
    };
    let mut rng = Rng::seed_from_u64(1);
    for b in [64usize, 128, 2048] {
        let mut s = PpoStep::new(b, &mut rng);
        let reps = if b <= 128 { 20 } else { 2 };
        println!(
            "ppo_update/{b}: {:.1} us",
            min_us(Box::new(|| s.step()), reps)
        );
    }
    // Parts of the batch-128 minibatch step.
    let mut s = PpoStep::new(128, &mut rng);
    let fwd = min_us(
        Box::new(|| {
            black_box(s.ac.forward(&s.obs, 128).unwrap());
        }),
        20,
    );
    let mut s2 = PpoStep::new(128, &mut rng);
    s2.ac.forward(&s2.obs, 128).unwrap();
    let d_logits = randn(256, &mut rng);
    let d_v = randn(128, &mut rng);
    let bwd = min_us(
        Box::new(|| {
            s2.ac.backward(Some(&d_logits), Some(&d_v)).unwrap();
        }),
        20,
    );
    let n = s.ac.num_params();
    let mut params = randn(n, &mut rng);
    let grads = randn(n, &mut rng);
    let mut adam = Adam::new(AdamConfig::cleanrl(2.5e-4), n).unwrap();
    let ad = min_us(
        Box::new(|| {
            adam.step(&mut params, &grads).unwrap();
        }),
        20,
    );
    let mut g2 = grads.clone();
    let cl = min_us(
        Box::new(|| {
            black_box(clip_grad_norm(&mut g2, 1e9));
        }),
        20,
    );
    println!(
        "batch 128 parts: actor-critic forward {fwd:.2} us, backward {bwd:.2} us, adam ({n} params) {ad:.2} us, grad norm {cl:.2} us"
    );
    let mut ac = ActorCritic::new(ActorCriticSpec::default(), &mut rng).unwrap();
    let cat = Categorical::new(2).unwrap();
    let obs = randn(8 * 4, &mut rng);
    let mut actions = vec![0usize; 8];
    let mut r2 = Rng::seed_from_u64(2);
    let t = min_us(
        Box::new(|| {
            let (logits, values) = ac.forward(black_box(&obs), 8).unwrap();
            cat.sample(logits, &mut r2, &mut actions).unwrap();
            black_box(values);
        }),
        50,
    );
    println!("inference/8: {t:.2} us");
    let spec = MlpSpec::new(&[4, 64, 64, 2], Activation::Tanh, Activation::Identity);
    let mut net = Mlp::new_orthogonal(spec, 0.01, &mut rng).unwrap();
    for b in [1usize, 8, 64, 256, 2048] {
        let x = randn(b * 4, &mut rng);
        let gy = randn(b * 2, &mut rng);
        let reps = (4096 / b).max(2);
        let f = min_us(
            Box::new(|| {
                black_box(net.forward(&x, b).unwrap());
            }),
            reps,
        );
        let fb = min_us(
            Box::new(|| {
                net.zero_grad();
                net.forward(&x, b).unwrap();
                net.backward(&gy, None).unwrap();
            }),
            reps,
        );
        println!("mlp 4-64-64-2 batch {b}: forward {f:.2} us, forward+backward {fb:.2} us");
    }
}

fn main() {
    if std::env::var_os("RLFORGE_BENCH_MIN").is_some() {
        min_report();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
