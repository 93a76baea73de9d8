//! Learning results on Pendulum-v1 (Gaussian policy) and Acrobot-v1, measured on the
//! shipped presets (`presets/<algo>/<env>.toml`, loaded with `include_str!`, so the files
//! are what is measured).
//!
//! The `#[ignore]`d tests are the 5-seed measurements behind the README table (run them
//! with `cargo test --release -p rlforge-agents --test continuous -- --ignored
//! --nocapture`); they print one Markdown row per seed. The short tests run each env's
//! preset on one fixed seed in CI.
//!
//! Protocol, per seed: a periodic evaluation every 10 k env steps (the first update that
//! ends at or past each multiple of 10 k; 20 deterministic episodes, a clone of the policy,
//! the frozen normalisation statistics) records the first env step at which the mean
//! reaches the target; at the end, 100 deterministic episodes give the final mean.
//! Evaluation episodes are reset with seeds disjoint from the training envs' seeds.
//!
//! Ground truth for the thresholds: a uniformly random policy scores about −1 200 on
//! Pendulum-v1 and −500 (the time limit, never reaching the goal) on Acrobot-v1; the
//! issue's targets are −250 and −100 (Acrobot's registry threshold).

use rlforge_agents::algo::Algorithm;
use std::time::Instant;

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::eval::evaluate;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{AgentView, Callback, Control, RunOptions, TrainResult, UpdateMetrics};

const PPO_PENDULUM: &str = include_str!("../../rlforge-run/presets/ppo/Pendulum-v1.toml");
const PPO_ACROBOT: &str = include_str!("../../rlforge-run/presets/ppo/Acrobot-v1.toml");
const A2C_PENDULUM: &str = include_str!("../../rlforge-run/presets/a2c/Pendulum-v1.toml");

/// Seeds of the measurements.
const SEEDS: [u64; 5] = [0, 1, 2, 3, 4];
/// Periodic evaluation interval in env steps.
const EVAL_EVERY: u64 = 10_000;
/// Episodes of each periodic evaluation.
const EVAL_EPISODES: usize = 20;
/// Episodes of the final evaluation.
const FINAL_EPISODES: usize = 100;

fn ppo_preset(text: &str) -> PpoConfig {
    toml::from_str(text).expect("preset parses as PpoConfig")
}

fn a2c_preset(text: &str) -> A2cConfig {
    toml::from_str(text).expect("preset parses as A2cConfig")
}

/// Seed of the periodic evaluations of training seed `seed` (training envs use `seed..`).
fn periodic_eval_seed(seed: u64) -> u64 {
    10_000 + 1_000 * seed
}

/// Seed of the final evaluation of training seed `seed`.
fn final_eval_seed(seed: u64) -> u64 {
    1_000_000 + 1_000 * seed
}

/// Evaluates a clone of the policy every [`EVAL_EVERY`] env steps and records the first
/// step at which the mean return reaches `target`.
struct PeriodicEval {
    env_id: String,
    target: f64,
    seed: u64,
    next: u64,
    first_hit: Option<u64>,
    curve: Vec<(u64, f64)>,
    eval_secs: f64,
}

impl PeriodicEval {
    fn new(env_id: &str, target: f64, seed: u64) -> Self {
        Self {
            env_id: env_id.to_owned(),
            target,
            seed,
            next: EVAL_EVERY,
            first_hit: None,
            curve: Vec::new(),
            eval_secs: 0.0,
        }
    }
}

impl Callback for PeriodicEval {
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        if m.global_step < self.next {
            return Ok(Control::Continue);
        }
        while self.next <= m.global_step {
            self.next += EVAL_EVERY;
        }
        let t = Instant::now();
        let mut policy = agent.policy.clone();
        let e = evaluate(
            &mut policy,
            &self.env_id,
            EVAL_EPISODES,
            true,
            periodic_eval_seed(self.seed),
            Some(agent.normalizer),
        )
        .expect("periodic evaluation");
        self.eval_secs += t.elapsed().as_secs_f64();
        self.curve.push((m.global_step, e.mean));
        if self.first_hit.is_none() && e.mean >= self.target {
            self.first_hit = Some(m.global_step);
        }
        Ok(Control::Continue)
    }
}

/// One measured run.
struct Run {
    seed: u64,
    first_hit: Option<u64>,
    final_mean: f64,
    final_std: f64,
    train_secs: f64,
    steps: u64,
}

/// Trains every seed with `train` (which must pass the callback on), evaluates, and prints
/// a Markdown table.
fn measure(
    name: &str,
    env_id: &str,
    target: f64,
    train: impl Fn(u64, &mut PeriodicEval) -> TrainResult,
) -> Vec<Run> {
    let mut runs = Vec::new();
    println!("\n{name}\n");
    println!(
        "| seed | first periodic eval >= {target} at step | final eval ({FINAL_EPISODES} ep.) | train wall s |"
    );
    println!("|---|---|---|---|");
    for seed in SEEDS {
        let mut cb = PeriodicEval::new(env_id, target, seed);
        let t = Instant::now();
        let mut r = train(seed, &mut cb);
        let train_secs = t.elapsed().as_secs_f64() - cb.eval_secs;
        let e = evaluate(
            &mut r.policy,
            env_id,
            FINAL_EPISODES,
            true,
            final_eval_seed(seed),
            Some(&r.normalizer),
        )
        .expect("final evaluation");
        let run = Run {
            seed,
            first_hit: cb.first_hit,
            final_mean: e.mean,
            final_std: e.std,
            train_secs,
            steps: r.global_step,
        };
        let hit = run
            .first_hit
            .map_or_else(|| "not reached".to_owned(), |s| s.to_string());
        println!(
            "| {} | {hit} | {:.1} ± {:.1} | {:.1} |",
            run.seed, run.final_mean, run.final_std, run.train_secs
        );
        let curve: Vec<String> = cb
            .curve
            .iter()
            .map(|(s, m)| format!("{}k:{m:.0}", s / 1000))
            .collect();
        eprintln!(
            "  seed {seed} curve ({} steps): {}",
            run.steps,
            curve.join(" ")
        );
        runs.push(run);
    }
    let mut finals: Vec<f64> = runs.iter().map(|r| r.final_mean).collect();
    finals.sort_by(f64::total_cmp);
    let mut hits: Vec<u64> = runs.iter().filter_map(|r| r.first_hit).collect();
    hits.sort_unstable();
    println!(
        "\n{name}: {}/{} seeds reached {target}; median first step {}; median final {:.1}; total train wall {:.1} s",
        hits.len(),
        runs.len(),
        hits.get(hits.len() / 2)
            .map_or_else(|| "-".to_owned(), |s| s.to_string()),
        finals[finals.len() / 2],
        runs.iter().map(|r| r.train_secs).sum::<f64>()
    );
    runs
}

fn run_ppo(config: &PpoConfig, seed: u64, cb: &mut PeriodicEval) -> TrainResult {
    ppo::Ppo::train_with(
        config,
        seed,
        RunOptions {
            callback: Some(cb),
            ..RunOptions::default()
        },
    )
    .expect("ppo training")
}

fn run_a2c(config: &A2cConfig, seed: u64, cb: &mut PeriodicEval) -> TrainResult {
    a2c::A2c::train_with(
        config,
        seed,
        RunOptions {
            callback: Some(cb),
            ..RunOptions::default()
        },
    )
    .expect("a2c training")
}

/// The lowest final evaluation mean of the runs.
fn min_final(runs: &[Run]) -> f64 {
    runs.iter()
        .map(|r| r.final_mean)
        .fold(f64::INFINITY, f64::min)
}

// ---------------------------------------------------------------------------------------
// Presets
// ---------------------------------------------------------------------------------------

#[test]
fn presets_parse_validate_and_name_their_env() {
    for (text, env) in [(PPO_PENDULUM, "Pendulum-v1"), (PPO_ACROBOT, "Acrobot-v1")] {
        let c = ppo_preset(text);
        assert_eq!(c.env_id, env);
        c.validate().expect("ppo preset validates");
    }
    let c = a2c_preset(A2C_PENDULUM);
    assert_eq!(c.env_id, "Pendulum-v1");
    c.validate().expect("a2c preset validates");
    // The zoo batch sizes: 4 x 1024 rows in minibatches of 64; 16 x 256 rows likewise.
    let s = ppo_preset(PPO_PENDULUM).validate().unwrap();
    assert_eq!((s.batch_size, s.minibatch_size), (4096, 64));
    let s = ppo_preset(PPO_ACROBOT).validate().unwrap();
    assert_eq!((s.batch_size, s.minibatch_size), (4096, 64));
}

// ---------------------------------------------------------------------------------------
// Short fixed-seed CI tests
// ---------------------------------------------------------------------------------------

/// The Pendulum-v1 preset as shipped (100 k steps), seed 0: the 5 measured seeds end at
/// −149..−171, so −250 (the target) leaves a margin of about 80.
#[test]
fn ppo_pendulum_preset_reaches_minus_250() {
    let config = ppo_preset(PPO_PENDULUM);
    let mut r = ppo::Ppo::train(&config, 0).unwrap();
    let e = evaluate(
        &mut r.policy,
        "Pendulum-v1",
        EVAL_EPISODES,
        true,
        final_eval_seed(0),
        Some(&r.normalizer),
    )
    .unwrap();
    eprintln!("ppo Pendulum-v1 preset seed 0: eval mean {:.1}", e.mean);
    assert!(e.mean >= -250.0, "eval mean {} < -250", e.mean);
}

/// The Acrobot-v1 preset cut to 81 920 steps (20 updates), seed 0: every measured seed's
/// periodic evaluation is at −76..−96 from 73 k steps on (the registry threshold is −100).
#[test]
fn ppo_acrobot_preset_learns_in_82k_steps() {
    let mut config = ppo_preset(PPO_ACROBOT);
    config.total_timesteps = 81_920;
    let mut r = ppo::Ppo::train(&config, 0).unwrap();
    let e = evaluate(
        &mut r.policy,
        "Acrobot-v1",
        EVAL_EPISODES,
        true,
        final_eval_seed(0),
        Some(&r.normalizer),
    )
    .unwrap();
    eprintln!("ppo Acrobot-v1 preset 82k seed 0: eval mean {:.1}", e.mean);
    assert!(e.mean >= -100.0, "eval mean {} < -100", e.mean);
}

// ---------------------------------------------------------------------------------------
// 5-seed measurements
// ---------------------------------------------------------------------------------------

#[test]
#[ignore]
fn measure_ppo_pendulum() {
    let config = ppo_preset(PPO_PENDULUM);
    assert!(config.total_timesteps <= 300_000);
    let runs = measure("PPO Pendulum-v1", "Pendulum-v1", -250.0, |seed, cb| {
        run_ppo(&config, seed, cb)
    });
    // README: 5/5 seeds reach -250, and every final evaluation is above it.
    let reached = runs.iter().filter(|r| r.first_hit.is_some()).count();
    assert_eq!(reached, 5, "{reached}/5 seeds reached -250");
    assert!(
        min_final(&runs) >= -250.0,
        "lowest final {}",
        min_final(&runs)
    );
}

#[test]
#[ignore]
fn measure_a2c_pendulum() {
    let config = a2c_preset(A2C_PENDULUM);
    let runs = measure("A2C Pendulum-v1", "Pendulum-v1", -250.0, |seed, cb| {
        run_a2c(&config, seed, cb)
    });
    // README: every seed reaches -250 within 1 M steps (a random policy scores about
    // -1200), and every final evaluation is above it.
    let reached = runs.iter().filter(|r| r.first_hit.is_some()).count();
    assert_eq!(reached, 5, "{reached}/5 seeds reached -250");
    assert!(
        min_final(&runs) >= -250.0,
        "lowest final {}",
        min_final(&runs)
    );
}

#[test]
#[ignore]
fn measure_ppo_acrobot() {
    let config = ppo_preset(PPO_ACROBOT);
    assert!(config.total_timesteps <= 200_000);
    let runs = measure("PPO Acrobot-v1", "Acrobot-v1", -100.0, |seed, cb| {
        run_ppo(&config, seed, cb)
    });
    // README: 5/5 seeds reach -100, and every final evaluation is above it.
    let reached = runs.iter().filter(|r| r.first_hit.is_some()).count();
    assert_eq!(reached, 5, "{reached}/5 seeds reached -100");
    assert!(
        min_final(&runs) >= -100.0,
        "lowest final {}",
        min_final(&runs)
    );
}
