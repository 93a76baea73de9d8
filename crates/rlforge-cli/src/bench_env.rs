//! `rlforge bench-env <id>`: vector-env throughput with random actions and autoreset.
//!
//! Binary actions come 64 to a `u64` draw, so drawing them costs little next to a step. By
//! default (`--mode auto`) CartPole-v0/v1 run on the struct-of-arrays `CartPoleVec` with
//! `--threads` threads and every other env on `SyncVectorEnv` (1 thread) or
//! `ThreadedVectorEnv`; the output names the vector env used. `--repeat R` times the run
//! `R` times and also prints the best, for shared machines, where the steps per second of
//! CPU time (all threads, Linux only) are also telling: other processes taking turns on the
//! cores lower the wall rate, not that one.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::ValueEnum;
use rlforge_core::numpy_random::Generator;
use rlforge_core::{
    ActionsRef, AutoresetMode, Env, Space, SyncVectorEnv, ThreadedVectorEnv, VectorEnv,
};
use rlforge_envs::cartpole_vec::CartPoleVecOptions;
use rlforge_envs::registry::{self, EnvKind, MakeOptions};
use rlforge_envs::{CartPole, CartPoleVec};

use crate::output::{duration, print};

/// How the envs are stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// `batched` for CartPole, else `sync` with one thread and `threaded` with more.
    Auto,
    /// `SyncVectorEnv`: every env on the calling thread.
    Sync,
    /// `ThreadedVectorEnv`: contiguous chunks on `--threads` threads.
    Threaded,
    /// `CartPoleVec`: the struct-of-arrays batch (CartPole-v0/v1 only) on `--threads`.
    Batched,
}

/// Arguments of `rlforge bench-env`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A registered id, e.g. `CartPole-v1`.
    id: String,
    /// Number of envs in the vector env.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    num_envs: u64,
    /// Threads for `--mode threaded` and `batched` (the calling thread included).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..))]
    threads: u64,
    /// Vector steps to time (each steps every env once).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Stepping mode.
    #[arg(long, value_enum, default_value_t = Mode::Auto)]
    mode: Mode,
    /// Timed runs; with more than one, each rate and the best are printed.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    repeat: u64,
    /// Seed of the envs and the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `out[j] = start + bit j of bits` (`out.len() <= 64`), vectorised with AVX-512 or AVX2
/// where the CPU has them (the binary is built for baseline x86-64). With 2 threads and
/// 1,024 CartPole envs the baseline build's fill from a 256 x 8 table took 4.1% of the
/// samples of `perf record` over the whole run (0.9 µs of an 11 µs step, during which the
/// worker thread waits for the next step).
fn fill_binary(bits: u64, start: i64, out: &mut [i64]) {
    #[inline(always)]
    fn fill(bits: u64, start: i64, out: &mut [i64]) {
        for (j, a) in out.iter_mut().enumerate() {
            *a = start + ((bits >> j) & 1) as i64;
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx2")]
    fn fill_avx512(bits: u64, start: i64, out: &mut [i64]) {
        fill(bits, start, out)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn fill_avx2(bits: u64, start: i64, out: &mut [i64]) {
        fill(bits, start, out)
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
        {
            // SAFETY: the CPU has the features the function is compiled for.
            return unsafe { fill_avx512(bits, start, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { fill_avx2(bits, start, out) };
        }
    }
    fill(bits, start, out)
}

/// Random actions for every env, drawn from one generator.
struct Actions {
    rng: Generator,
    discrete: Vec<i64>,
    continuous: Vec<f32>,
    space: Space,
}

impl Actions {
    fn new(space: &Space, n: usize, seed: u64) -> anyhow::Result<Self> {
        let dim = space.action_len();
        match space {
            Space::Discrete(_) | Space::Box(_) => {}
            other => bail!(
                "bench-env supports Discrete and Box action spaces, found {}",
                other.kind_name()
            ),
        }
        Ok(Self {
            rng: Generator::new(u128::from(seed)),
            discrete: vec![0; n],
            continuous: vec![0.0; n * dim],
            space: space.clone(),
        })
    }

    fn next(&mut self) -> ActionsRef<'_> {
        match &self.space {
            Space::Discrete(d) if d.n() == 2 => {
                // One u64 gives 64 binary actions (this runs on the thread that steps the
                // vector env, between steps, so it delays every thread's next step).
                let start = d.start();
                for chunk in self.discrete.chunks_mut(64) {
                    fill_binary(self.rng.bit_generator().next_u64(), start, chunk);
                }
                ActionsRef::Discrete(&self.discrete)
            }
            Space::Discrete(d) => {
                for a in self.discrete.iter_mut() {
                    *a = d.sample(&mut self.rng);
                }
                ActionsRef::Discrete(&self.discrete)
            }
            Space::Box(b) => {
                for row in self.continuous.chunks_mut(b.len()) {
                    b.sample_into(&mut self.rng, row);
                }
                ActionsRef::Continuous(&self.continuous)
            }
            // Rejected in `new`.
            _ => ActionsRef::Discrete(&self.discrete),
        }
    }
}

/// CPU time of every thread of this process so far (Linux `/proc/self/task/*/schedstat`).
fn cpu_time() -> Option<Duration> {
    let mut ns = 0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        ns += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(Duration::from_nanos(ns))
}

/// One timed run: steps per second of wall time, the wall time, and steps per CPU-second.
type Run = (f64, Duration, Option<f64>);

/// Each of `--repeat` timed runs of `--steps` steps (after a short warm-up).
fn time<V: VectorEnv>(mut venv: V, args: &Args) -> anyhow::Result<Vec<Run>> {
    let mut actions = Actions::new(
        venv.single_action_space(),
        venv.num_envs(),
        args.seed ^ 0x5eed,
    )?;
    venv.reset(Some(args.seed))?;
    // Warm up caches and the pool before timing.
    for _ in 0..args.steps.min(10) {
        venv.step(actions.next())?;
    }
    let mut runs = Vec::new();
    for _ in 0..args.repeat {
        let c0 = cpu_time();
        let t0 = Instant::now();
        for _ in 0..args.steps {
            venv.step(actions.next())?;
        }
        let dt = t0.elapsed();
        let total = (args.steps * args.num_envs) as f64;
        let cpu = match (c0, cpu_time()) {
            (Some(a), Some(b)) if b > a => Some(total / (b - a).as_secs_f64()),
            _ => None,
        };
        runs.push((total / dt.as_secs_f64(), dt, cpu));
    }
    Ok(runs)
}

fn bench<E: Env + 'static>(envs: Vec<E>, mode: Mode, args: &Args) -> anyhow::Result<Vec<Run>> {
    match mode {
        Mode::Threaded => time(
            ThreadedVectorEnv::new(envs, AutoresetMode::NextStep, args.threads as usize)?,
            args,
        ),
        Mode::Batched => bail!("--mode batched is only available for CartPole-v0/v1"),
        Mode::Sync | Mode::Auto => time(SyncVectorEnv::new(envs, AutoresetMode::NextStep)?, args),
    }
}

/// Runs `rlforge bench-env`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec = registry::spec(&args.id)?;
    let n = args.num_envs as usize;
    let opts = MakeOptions::default();
    let cartpole = spec.kind == EnvKind::CartPole;
    let mode = match args.mode {
        Mode::Auto if cartpole => Mode::Batched,
        Mode::Auto if args.threads > 1 => Mode::Threaded,
        Mode::Auto => Mode::Sync,
        m => m,
    };
    let (runs, path) = if mode == Mode::Batched && cartpole {
        let venv = CartPoleVec::with_options(
            n,
            CartPoleVecOptions {
                max_episode_steps: spec.max_episode_steps.unwrap_or(500),
                threads: args.threads as usize,
                ..CartPoleVecOptions::default()
            },
        )?;
        let path = format!(
            "CartPoleVec, {:?} kernel, {} thread{}",
            venv.kernel(),
            venv.threads(),
            if venv.threads() == 1 { "" } else { "s" }
        );
        (time(venv, &args)?, path)
    } else if cartpole {
        let envs = (0..n)
            .map(|_| registry::make_typed::<CartPole>(spec.id, &opts))
            .collect::<Result<Vec<_>, _>>()?;
        (bench(envs, mode, &args)?, "TimeLimit<CartPole>".to_owned())
    } else {
        let boxed = MakeOptions {
            disable_order_enforcing: true,
            ..MakeOptions::default()
        };
        let envs = (0..n)
            .map(|_| registry::make(spec.id, &boxed))
            .collect::<Result<Vec<_>, _>>()?;
        (bench(envs, mode, &args)?, "Box<dyn Env>".to_owned())
    };
    let mode = match mode {
        Mode::Threaded => format!("ThreadedVectorEnv, {} threads", args.threads),
        Mode::Batched => "batched".to_owned(),
        Mode::Sync | Mode::Auto => "SyncVectorEnv".to_owned(),
    };
    let mut text = String::new();
    for (rate, dt, cpu) in &runs {
        let cpu = cpu
            .map(|c| format!(" ({:.3} M per CPU-second)", c / 1e6))
            .unwrap_or_default();
        text.push_str(&format!(
            "{}: {} envs ({path}, {mode}), {} steps in {}: {:.3} M steps/s{cpu}\n",
            spec.id,
            n,
            args.steps * args.num_envs,
            duration(*dt),
            rate / 1e6
        ));
    }
    if runs.len() > 1 {
        let best = runs.iter().map(|r| r.0).fold(0.0, f64::max);
        text.push_str(&format!(
            "best of {} runs: {:.3} M steps/s\n",
            runs.len(),
            best / 1e6
        ));
    }
    print(&text)?;
    Ok(ExitCode::SUCCESS)
}
