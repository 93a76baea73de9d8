//! Sample efficiency against Stable-Baselines3 on CartPole-v1 (`#[ignore]`: a few minutes):
//! PPO and A2C with rl-baselines3-zoo's settings (the same hyperparameters SB3 ran with in
//! `scripts/sb3_reference.py`), seeds 0-19, a deterministic 20-episode evaluation at every
//! 10k env steps, against SB3's curves for seeds 0-19 in `tests/data/sb3/cartpole_curves.json`.
//!
//! The evaluated policy at each 10k mark is the one SB3's evaluation sees: its callback fires
//! from `collect_rollouts` when `num_timesteps` reaches the mark, before the update of the
//! rollout that reaches it, so the policy is that of the last update strictly before the mark.
//! For PPO's 256-step rollouts that is the policy after 39 updates (9,984 steps) at 10k and
//! after 390 (99,840 steps) at 100k; for A2C's 40-step rollouts, after 249 updates (9,960
//! steps) at 10k.
//!
//! Prints, per algorithm, the median (min-max) per mark of both libraries over seeds 0-4 (the
//! original 5-seed view) and over seeds 0-19, and for the 20 seeds a percentile-bootstrap 90%
//! interval of the difference of medians (ours - SB3; seeds resampled independently on each
//! side, since seed k of one library has nothing in common with seed k of the other). A mark
//! is "ours >=" when the whole interval is at or above 0 ("(tie)" when it is exactly 0, both
//! medians at the 500 ceiling in every resample), "ours <" when it is below 0, and "within
//! noise" otherwise. With 10 marks per algorithm at 90% each, about one mark in ten is
//! expected outside "within noise" by chance alone. Writes the 20-seed medians with
//! interquartile bands to `docs/cartpole-vs-sb3.png`.
//!
//! `cargo test --release -p rlforge-agents --test sb3_comparison -- --ignored --nocapture`

use std::path::Path;

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::eval::evaluate;
use rlforge_agents::plot::{LineChart, PALETTE, Series};
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{AgentView, Callback, Control, RunOptions, UpdateMetrics};
use rlforge_core::rng::Rng;

const EVERY: u64 = 10_000;
const LAST: u64 = 100_000;
const EPISODES: usize = 20;
const SEEDS: u64 = 20;
/// The first seeds, compared on their own as the original 5-seed comparison was.
const FEW: u64 = 5;
const BOOTSTRAP_RESAMPLES: usize = 10_000;
const BOOTSTRAP_SEED: u64 = 20_240_917;

/// Records `(mark, eval mean)` for each 10k mark, evaluating the policy of the last update
/// strictly before the mark (the one whose next rollout, `rollout` steps, reaches it).
struct Curve {
    next: u64,
    rollout: u64,
    seed: u64,
    points: Vec<(u64, f64)>,
}

impl Callback for Curve {
    fn on_update(&mut self, m: &UpdateMetrics, agent: AgentView<'_>) -> Control {
        while self.next <= LAST
            && m.global_step < self.next
            && self.next <= m.global_step + self.rollout
        {
            let mut policy = agent.policy.clone();
            // Own episode seeds per training seed and mark, so the 20 runs are independent.
            let e = evaluate(
                &mut policy,
                "CartPole-v1",
                EPISODES,
                true,
                77_000 + 1_000_000 * self.seed + self.next,
                Some(agent.normalizer),
            )
            .unwrap();
            self.points.push((self.next, e.mean));
            self.next += EVERY;
        }
        Control::Continue
    }
}

fn curve(algo: &str, seed: u64) -> Vec<(u64, f64)> {
    let ppo_config = PpoConfig::zoo_cartpole();
    // A2C's zoo run is 5e5 steps at a constant learning rate, so its first 1e5 steps are
    // a 1e5-step run (the SB3 side stops there too for seeds >= 5).
    let a2c_config = A2cConfig {
        total_timesteps: LAST,
        ..A2cConfig::zoo_cartpole()
    };
    let rollout = match algo {
        "ppo" => ppo_config.num_envs * ppo_config.num_steps,
        _ => a2c_config.num_envs * a2c_config.n_steps,
    } as u64;
    let mut cb = Curve {
        next: EVERY,
        rollout,
        seed,
        points: Vec::new(),
    };
    let opts = RunOptions {
        callback: Some(&mut cb),
        ..RunOptions::default()
    };
    match algo {
        "ppo" => {
            ppo::train_with(&ppo_config, seed, opts).unwrap();
        }
        _ => {
            a2c::train_with(&a2c_config, seed, opts).unwrap();
        }
    }
    cb.points
}

/// The `q`-quantile of `xs` (linear interpolation between order statistics).
fn quantile(xs: &[f64], q: f64) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let h = q * (v.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

fn median(xs: &[f64]) -> f64 {
    quantile(xs, 0.5)
}

/// Percentile-bootstrap 90% interval of `median(a) - median(b)`, `a` and `b` resampled
/// independently.
fn bootstrap_median_difference(a: &[f64], b: &[f64], rng: &mut Rng) -> (f64, f64) {
    let mut diffs: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            let ra: Vec<f64> = (0..a.len()).map(|_| a[rng.index(a.len())]).collect();
            let rb: Vec<f64> = (0..b.len()).map(|_| b[rng.index(b.len())]).collect();
            median(&ra) - median(&rb)
        })
        .collect();
    diffs.sort_by(f64::total_cmp);
    (quantile(&diffs, 0.05), quantile(&diffs, 0.95))
}

/// The eval means of every curve at mark `k`.
fn at(curves: &[Vec<(u64, f64)>], k: usize) -> Vec<f64> {
    curves.iter().map(|c| c[k].1).collect()
}

fn median_range(xs: &[f64]) -> String {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{:.1} ({lo:.0}-{hi:.0})", median(xs))
}

/// SB3's curves of seeds `0..n`, cut at `LAST`, in seed order.
fn sb3_curves(data: &serde_json::Value, algo: &str, n: u64) -> Vec<Vec<(u64, f64)>> {
    (0..n)
        .map(|seed| {
            let c = data[algo]["curves"][seed.to_string()]
                .as_array()
                .unwrap_or_else(|| panic!("no SB3 {algo} curve for seed {seed}"));
            c.iter()
                .map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap()))
                .filter(|&(s, _)| s <= LAST)
                .collect()
        })
        .collect()
}

/// Seeds whose eval mean fell below 475 again after first reaching it, with the lowest
/// later value.
fn relapses(curves: &[Vec<(u64, f64)>]) -> String {
    let parts: Vec<String> = curves
        .iter()
        .enumerate()
        .filter_map(|(seed, c)| {
            let first = c.iter().position(|p| p.1 >= 475.0)?;
            let low = c[first..].iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
            (low.1 < 475.0).then(|| format!("{seed} ({:.0} at {}k)", low.1, low.0 / 1000))
        })
        .collect();
    format!("{} of {}: {}", parts.len(), curves.len(), parts.join(", "))
}

/// First mark with eval mean >= 475, per curve.
fn solved(curves: &[Vec<(u64, f64)>]) -> Vec<Option<u64>> {
    curves
        .iter()
        .map(|c| c.iter().find(|p| p.1 >= 475.0).map(|p| p.0))
        .collect()
}

fn fmt_solved(s: &[Option<u64>]) -> String {
    let parts: Vec<String> = s
        .iter()
        .map(|x| x.map_or("-".into(), |v| format!("{}k", v / 1000)))
        .collect();
    parts.join(", ")
}

#[test]
#[ignore]
fn cartpole_curves_against_sb3() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("tests/data/sb3/cartpole_curves.json")).unwrap();
    let data: serde_json::Value = serde_json::from_str(&text).unwrap();
    let marks: Vec<u64> = (1..=LAST / EVERY).map(|k| k * EVERY).collect();
    let mut rng = Rng::seed_from_u64(BOOTSTRAP_SEED);
    let mut series = Vec::new();
    for (i, algo) in ["ppo", "a2c"].into_iter().enumerate() {
        let ours: Vec<_> = (0..SEEDS).map(|seed| curve(algo, seed)).collect();
        let theirs = sb3_curves(&data, algo, SEEDS);
        for (who, curves) in [("rlforge", &ours), ("SB3", &theirs)] {
            for (seed, c) in curves.iter().enumerate() {
                let steps: Vec<u64> = c.iter().map(|p| p.0).collect();
                assert_eq!(steps, marks, "{who} {algo} seed {seed}: eval marks");
            }
        }
        let few = FEW as usize;
        let (ours_solved, theirs_solved) = (solved(&ours), solved(&theirs));
        println!("\n## {algo}\n");
        println!(
            "first eval >= 475, seeds 0-4: rlforge {}; SB3 {}",
            fmt_solved(&ours_solved[..few]),
            fmt_solved(&theirs_solved[..few])
        );
        println!(
            "first eval >= 475, seeds 0-19: rlforge {}; SB3 {}",
            fmt_solved(&ours_solved),
            fmt_solved(&theirs_solved)
        );
        println!(
            "seeds 0-19 below 475 again after first reaching it (lowest later eval): \
             rlforge {}; SB3 {}",
            relapses(&ours),
            relapses(&theirs)
        );

        println!("\n{algo}, seeds 0-4:\n");
        println!("| step | rlforge median (min-max) | SB3 median (min-max) |");
        println!("|---|---|---|");
        for (k, mark) in marks.iter().enumerate() {
            println!(
                "| {mark} | {} | {} |",
                median_range(&at(&ours[..few], k)),
                median_range(&at(&theirs[..few], k))
            );
        }

        println!("\n{algo}, seeds 0-19:\n");
        println!(
            "| step | rlforge median (min-max) | SB3 median (min-max) | median diff | \
             90% bootstrap interval | verdict |"
        );
        println!("|---|---|---|---|---|---|");
        let (mut at_least, mut below) = (0, 0);
        for (k, mark) in marks.iter().enumerate() {
            let (a, b) = (at(&ours, k), at(&theirs, k));
            let diff = median(&a) - median(&b);
            let (lo, hi) = bootstrap_median_difference(&a, &b, &mut rng);
            let verdict = if lo == 0.0 && hi == 0.0 {
                "ours >= (tie)"
            } else if lo >= 0.0 {
                "ours >="
            } else if hi < 0.0 {
                "ours <"
            } else {
                "within noise"
            };
            at_least += usize::from(diff >= 0.0);
            below += usize::from(hi < 0.0);
            println!(
                "| {mark} | {} | {} | {diff:+.1} | [{lo:+.1}, {hi:+.1}] | {verdict} |",
                median_range(&a),
                median_range(&b)
            );
        }
        println!(
            "\n{algo}, 20 seeds: rlforge median >= SB3 median at {at_least} of {} marks; \
             below beyond noise at {below}",
            marks.len()
        );

        let line = |c: &[Vec<(u64, f64)>]| -> Vec<(f64, f64)> {
            (0..marks.len())
                .map(|k| (marks[k] as f64, median(&at(c, k))))
                .collect()
        };
        let band = |c: &[Vec<(u64, f64)>]| -> Vec<(f64, f64, f64)> {
            (0..marks.len())
                .map(|k| {
                    let v = at(c, k);
                    (marks[k] as f64, quantile(&v, 0.25), quantile(&v, 0.75))
                })
                .collect()
        };
        series.push(
            Series::new(format!("rlforge {algo}"), PALETTE[2 * i], line(&ours))
                .with_band(band(&ours)),
        );
        series.push(
            Series::new(format!("SB3 {algo}"), PALETTE[2 * i + 1], line(&theirs))
                .with_band(band(&theirs)),
        );
    }
    let mut chart = LineChart::new(
        "CartPole-v1: median eval return of 20 seeds (bands: quartiles)",
        "env steps",
        "mean return of 20 deterministic episodes",
    );
    chart.series = series;
    let out = root.join("../../docs/cartpole-vs-sb3.png");
    chart.write_png(&out).unwrap();
    println!("\nwrote {}", out.display());
}
