//! Measurements behind `#[ignore]` (run with `--ignored --nocapture`): learning curves and
//! training throughput of the presets on CartPole-v1.

use rlforge_agents::algo::Algorithm;
use std::time::Instant;

use rlforge_agents::eval::evaluate;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{AgentView, Callback, Control, RunOptions, UpdateMetrics};

fn run_ppo(name: &str, config: &PpoConfig, seeds: &[u64]) {
    for &seed in seeds {
        let mut first_475: Option<u64> = None;
        let mut window: Vec<f64> = Vec::new();
        let mut cb = |m: &UpdateMetrics| {
            window.extend(&m.episode_returns);
            let k = window.len().saturating_sub(20);
            let recent = &window[k..];
            if first_475.is_none()
                && recent.len() >= 10
                && recent.iter().sum::<f64>() / recent.len() as f64 >= 475.0
            {
                first_475 = Some(m.global_step);
            }
            Control::Continue
        };
        let t = Instant::now();
        let mut r = ppo::Ppo::train_with(
            config,
            seed,
            RunOptions {
                callback: Some(&mut cb),
                ..RunOptions::default()
            },
        )
        .unwrap();
        let secs = t.elapsed().as_secs_f64();
        let e = evaluate(
            &mut r.policy,
            &config.env_id,
            20,
            true,
            1000 + seed,
            Some(&r.normalizer),
        )
        .unwrap();
        println!(
            "{name} seed {seed}: {} steps in {secs:.2}s = {:.0} steps/s; eval mean {:.1} std {:.1}; first 20-episode mean >= 475 at {:?}",
            r.global_step,
            r.global_step as f64 / secs,
            e.mean,
            e.std,
            first_475
        );
    }
}

#[test]
#[ignore]
fn measure_ppo_cartpole() {
    let zoo = PpoConfig::zoo_cartpole();
    run_ppo("zoo", &zoo, &[0, 1, 2]);
    let cleanrl = PpoConfig {
        total_timesteps: 100_000,
        ..PpoConfig::default()
    };
    run_ppo("cleanrl/purejaxrl 4x128", &cleanrl, &[0, 1, 2]);
}

#[test]
#[ignore]
fn measure_a2c_cartpole() {
    use rlforge_agents::a2c::{self, A2cConfig};
    for seed in [0u64, 1, 2] {
        for total in [100_000u64, 300_000] {
            let c = A2cConfig {
                total_timesteps: total,
                ..A2cConfig::zoo_cartpole()
            };
            let t = Instant::now();
            let mut r = a2c::A2c::train(&c, seed).unwrap();
            let secs = t.elapsed().as_secs_f64();
            let e = evaluate(&mut r.policy, "CartPole-v1", 20, true, 1000 + seed, None).unwrap();
            println!(
                "a2c zoo seed {seed} {total} steps: {secs:.2}s = {:.0} steps/s; eval mean {:.1} std {:.1}",
                r.global_step as f64 / secs,
                e.mean,
                e.std
            );
        }
    }
}

/// CPU time of the calling thread in seconds (`/proc/thread-self/schedstat`, Linux; NaN
/// elsewhere).
fn thread_cpu_secs() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// CPU time of the whole process (all threads, including finished ones) in seconds, from
/// `/proc/self/stat` (`utime + stime`, 10 ms ticks; Linux; NaN elsewhere).
fn process_cpu_secs() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // Fields after the parenthesised command name; utime and stime are 14 and 15.
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let (u, st) = (
                f.get(11)?.parse::<f64>().ok()?,
                f.get(12)?.parse::<f64>().ok()?,
            );
            Some((u + st) / 100.0)
        })
        .unwrap_or(f64::NAN)
}

/// Training throughput (env steps per second of wall time, whole `train` call including
/// setup) of the three benchmark settings of the performance goals, best of `reps` short
/// runs. `cargo test --release -p rlforge-agents --test measure throughput -- --ignored --nocapture`
#[test]
#[ignore]
fn throughput() {
    use rlforge_agents::a2c::{self, A2cConfig};
    let reps = 3;
    // (wall steps/s, CPU-time steps/s), best of `reps`: on a loaded box the CPU-time
    // figure is what the code costs, the wall figure what the other processes leave; the
    // process figure counts the update helper thread too.
    let best = |f: &dyn Fn() -> u64| {
        let (mut wall, mut cpu, mut proc_cpu) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..reps {
            let (t, c, pc) = (Instant::now(), thread_cpu_secs(), process_cpu_secs());
            let steps = f() as f64;
            wall = wall.max(steps / t.elapsed().as_secs_f64());
            cpu = cpu.max(steps / (thread_cpu_secs() - c));
            proc_cpu = proc_cpu.max(steps / (process_cpu_secs() - pc));
        }
        format!(
            "{wall:.0} steps/s wall, {cpu:.0} steps/s of thread CPU time, {proc_cpu:.0} of process CPU time"
        )
    };
    // RLFORGE_UPDATE_SHARDS=2 splits each PPO minibatch gradient over two threads.
    let update_shards = std::env::var("RLFORGE_UPDATE_SHARDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    // RLFORGE_UPDATE_THREADS=1|2 sets `update_threads` (default: the presets').
    let threads = std::env::var("RLFORGE_UPDATE_THREADS")
        .ok()
        .and_then(|s| s.parse().ok());
    let zoo = PpoConfig {
        total_timesteps: 25_600,
        update_shards,
        update_threads: threads.unwrap_or(PpoConfig::zoo_cartpole().update_threads),
        ..PpoConfig::zoo_cartpole()
    };
    let purejax = PpoConfig {
        total_timesteps: 102_400,
        update_shards,
        update_threads: threads.unwrap_or(PpoConfig::default().update_threads),
        ..PpoConfig::default()
    };
    let a2c_cfg = A2cConfig {
        total_timesteps: 200_000,
        ..A2cConfig::zoo_cartpole()
    };
    // RLFORGE_MEASURE_ONLY=zoo|purejaxrl|a2c runs one setting (for profiling).
    let only = std::env::var("RLFORGE_MEASURE_ONLY").ok();
    let run = |name: &str| only.as_deref().is_none_or(|o| o == name);
    if run("zoo") {
        let z = best(&|| ppo::Ppo::train(&zoo, 0).unwrap().global_step);
        println!("ppo zoo 8x32, 20 epochs of 256: {z}");
    }
    if run("purejaxrl") {
        let p = best(&|| ppo::Ppo::train(&purejax, 0).unwrap().global_step);
        println!("ppo purejaxrl 4x128, 4 epochs x 4 minibatches: {p}");
    }
    if run("a2c") {
        let a = best(&|| a2c::A2c::train(&a2c_cfg, 0).unwrap().global_step);
        println!("a2c zoo 8x5: {a}");
    }
}

/// Evaluates every `every` steps with `episodes` deterministic episodes; stops the run at
/// the first evaluation whose mean reaches `threshold`.
struct EvalStop {
    every: u64,
    next: u64,
    episodes: usize,
    threshold: f64,
    /// (steps, wall seconds, thread CPU seconds) at the solving evaluation.
    solved_at: Option<(u64, f64, f64)>,
    started: Instant,
    started_cpu: f64,
    eval_secs: f64,
}

impl Callback for EvalStop {
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        if m.global_step < self.next {
            return Ok(Control::Continue);
        }
        self.next += self.every;
        let t = Instant::now();
        let mut policy = agent.policy.clone();
        let e = evaluate(
            &mut policy,
            "CartPole-v1",
            self.episodes,
            true,
            10_000 + m.global_step,
            Some(agent.normalizer),
        )
        .unwrap();
        self.eval_secs += t.elapsed().as_secs_f64();
        if e.mean >= self.threshold {
            self.solved_at = Some((
                m.global_step,
                self.started.elapsed().as_secs_f64(),
                thread_cpu_secs() - self.started_cpu,
            ));
            Ok(Control::Stop)
        } else {
            Ok(Control::Continue)
        }
    }
}

/// Time to solve: wall time from the start of `train` to the first periodic evaluation (20
/// deterministic episodes every 10k steps, evaluation time included) with a mean >= 475,
/// PPO on CartPole-v1, 5 seeds, for the CleanRL/PureJaxRL and rl-zoo settings.
/// (`RLFORGE_UPDATE_THREADS=2` for the two-thread update.)
/// `cargo test --release -p rlforge-agents --test measure time_to_solve -- --ignored --nocapture`
#[test]
#[ignore]
fn time_to_solve() {
    // RLFORGE_UPDATE_THREADS=1|2 sets `update_threads` (same results, other timing).
    let threads = std::env::var("RLFORGE_UPDATE_THREADS")
        .ok()
        .and_then(|s| s.parse().ok());
    let cleanrl = PpoConfig {
        total_timesteps: 200_000,
        update_threads: threads.unwrap_or(PpoConfig::default().update_threads),
        ..PpoConfig::default()
    };
    let zoo = PpoConfig {
        update_threads: threads.unwrap_or(PpoConfig::zoo_cartpole().update_threads),
        ..PpoConfig::zoo_cartpole()
    };
    for (name, config) in [("cleanrl 4x128", cleanrl), ("zoo 8x32", zoo)] {
        let (mut secs, mut cpu) = (Vec::new(), Vec::new());
        for seed in 0..5u64 {
            let mut cb = EvalStop {
                every: 10_000,
                next: 10_000,
                episodes: 20,
                threshold: 475.0,
                solved_at: None,
                started: Instant::now(),
                started_cpu: thread_cpu_secs(),
                eval_secs: 0.0,
            };
            ppo::Ppo::train_with(
                &config,
                seed,
                RunOptions {
                    callback: Some(&mut cb),
                    ..RunOptions::default()
                },
            )
            .unwrap();
            let total = cb.started.elapsed().as_secs_f64();
            println!(
                "{name} seed {seed}: solved at {:?} (steps, wall s, CPU s); eval {:.3}s; run {total:.3}s",
                cb.solved_at, cb.eval_secs
            );
            secs.push(cb.solved_at.map_or(f64::INFINITY, |s| s.1));
            cpu.push(cb.solved_at.map_or(f64::INFINITY, |s| s.2));
        }
        secs.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        println!(
            "{name}: median time to solve {:.3}s wall, {:.3}s thread CPU",
            secs[2], cpu[2]
        );
    }
}

/// Thread CPU time per env step of rollout collection alone (inference, sampling, env
/// steps, bookkeeping) at the benchmark settings' shapes.
/// `cargo test --release -p rlforge-agents --test measure rollout_cost -- --ignored --nocapture`
#[test]
#[ignore]
fn rollout_cost() {
    use rlforge_agents::policy::{Policy, PolicyConfig};
    use rlforge_agents::rollout::{Collector, Normalizer};
    use rlforge_agents::train::make_vector_env;
    use rlforge_core::Rng;
    for (envs, steps) in [(4usize, 128usize), (8, 32), (8, 5)] {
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
        let reps = 400_000 / (envs * steps);
        let (t, c) = (Instant::now(), thread_cpu_secs());
        for _ in 0..reps {
            col.collect(venv.as_mut(), &mut policy, &mut rng).unwrap();
        }
        let n = (reps * envs * steps) as f64;
        println!(
            "rollout {envs}x{steps}: {:.3} us/env step CPU, {:.3} wall",
            (thread_cpu_secs() - c) / n * 1e6,
            t.elapsed().as_secs_f64() / n * 1e6
        );
    }
}
