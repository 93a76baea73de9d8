//! `rlforge bench-env <id>`: vector-env throughput with random actions and autoreset.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::bail;
use clap::ValueEnum;
use rlforge_core::{
    ActionsRef, AutoresetMode, Env, Rng, Space, SyncVectorEnv, ThreadedVectorEnv, VectorEnv,
};
use rlforge_envs::registry::{self, EnvKind, MakeOptions};
use rlforge_envs::{CartPole, CartPoleVec};

use crate::output::{duration, print};

/// How the envs are stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// `SyncVectorEnv`: every env on the calling thread.
    Sync,
    /// `ThreadedVectorEnv`: contiguous chunks on `--threads` threads.
    Threaded,
    /// `CartPoleVec`: the struct-of-arrays batch (CartPole-v0/v1 only), one thread.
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
    /// Threads for `--mode threaded` (the calling thread included).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..))]
    threads: u64,
    /// Vector steps to time (each steps every env once).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Stepping mode.
    #[arg(long, value_enum, default_value_t = Mode::Sync)]
    mode: Mode,
    /// Seed of the envs and the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Random actions for every env, drawn from one generator.
struct Actions {
    rng: Rng,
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
            rng: Rng::seed_from_u64(seed),
            discrete: vec![0; n],
            continuous: vec![0.0; n * dim],
            space: space.clone(),
        })
    }

    fn next(&mut self) -> ActionsRef<'_> {
        match &self.space {
            Space::Discrete(d) if d.n() == 2 => {
                // One u64 gives 64 binary actions.
                for chunk in self.discrete.chunks_mut(64) {
                    let bits = self.rng.next_u64();
                    for (j, a) in chunk.iter_mut().enumerate() {
                        *a = d.start() + ((bits >> j) & 1) as i64;
                    }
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

fn time<V: VectorEnv>(mut venv: V, args: &Args) -> anyhow::Result<(f64, std::time::Duration)> {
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
    let t0 = Instant::now();
    for _ in 0..args.steps {
        venv.step(actions.next())?;
    }
    let dt = t0.elapsed();
    let total = (args.steps * args.num_envs) as f64;
    Ok((total / dt.as_secs_f64(), dt))
}

fn bench<E: Env + 'static>(
    envs: Vec<E>,
    args: &Args,
) -> anyhow::Result<(f64, std::time::Duration)> {
    match args.mode {
        Mode::Sync => time(SyncVectorEnv::new(envs, AutoresetMode::NextStep)?, args),
        Mode::Threaded => time(
            ThreadedVectorEnv::new(envs, AutoresetMode::NextStep, args.threads as usize)?,
            args,
        ),
        Mode::Batched => bail!("--mode batched is only available for CartPole-v0/v1"),
    }
}

/// Runs `rlforge bench-env`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec = registry::spec(&args.id)?;
    let n = args.num_envs as usize;
    let opts = MakeOptions::default();
    // CartPole gets the monomorphised `TimeLimit<CartPole>` path; the rest run boxed.
    let (rate, dt, path) = if args.mode == Mode::Batched && spec.kind == EnvKind::CartPole {
        let limit = spec.max_episode_steps.unwrap_or(500);
        let venv = CartPoleVec::with_params(n, Default::default(), limit)?;
        let (r, d) = time(venv, &args)?;
        (r, d, "CartPoleVec")
    } else if spec.kind == EnvKind::CartPole {
        let envs = (0..n)
            .map(|_| registry::make_typed::<CartPole>(spec.id, &opts))
            .collect::<Result<Vec<_>, _>>()?;
        let (r, d) = bench(envs, &args)?;
        (r, d, "TimeLimit<CartPole>")
    } else {
        let boxed = MakeOptions {
            disable_order_enforcing: true,
            ..MakeOptions::default()
        };
        let envs = (0..n)
            .map(|_| registry::make(spec.id, &boxed))
            .collect::<Result<Vec<_>, _>>()?;
        let (r, d) = bench(envs, &args)?;
        (r, d, "Box<dyn Env>")
    };
    let mode = match args.mode {
        Mode::Sync => "sync".to_owned(),
        Mode::Threaded => format!("threaded, {} threads", args.threads),
        Mode::Batched => "batched".to_owned(),
    };
    print(&format!(
        "{}: {} envs ({path}, {mode}), {} steps in {}: {:.3} M steps/s\n",
        spec.id,
        n,
        args.steps * args.num_envs,
        duration(dt),
        rate / 1e6
    ))?;
    Ok(ExitCode::SUCCESS)
}
