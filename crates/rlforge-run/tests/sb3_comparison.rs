//! Sample efficiency against Stable-Baselines3 on CartPole-v1 (`#[ignore]`: a few minutes):
//! PPO and A2C with rl-baselines3-zoo's settings (the same hyperparameters SB3 ran with in
//! `scripts/sb3_reference.py`), a deterministic 20-episode evaluation at every 10k env steps,
//! against SB3's curves in `tests/data/sb3/cartpole_curves.json`, on every seed recorded there
//! for that algorithm (seeds 0..n, 0-39 for both now); our side runs the same seeds.
//!
//! The evaluated policy at each 10k mark is the one SB3's evaluation sees: its callback fires
//! from `collect_rollouts` when `num_timesteps` reaches the mark, before the update of the
//! rollout that reaches it, so the policy is that of the last update strictly before the mark.
//! For PPO's 256-step rollouts that is the policy after 39 updates (9,984 steps) at 10k and
//! after 390 (99,840 steps) at 100k; for A2C's 40-step rollouts, after 249 updates (9,960
//! steps) at 10k.
//!
//! Prints, per algorithm and for the first 5, 20 and 40 seeds (as far as recorded), the
//! median (min-max) per mark of both libraries and a percentile-bootstrap 90% interval of the
//! difference of medians (ours - SB3; seeds resampled independently on each side, since seed
//! k of one library has nothing in common with seed k of the other), then one table of the
//! three views side by side. A mark is "ours >=" when the whole interval is at or above 0
//! ("(tie)" when it is exactly 0, both medians at the 500 ceiling in every resample), "ours <"
//! when it is below 0, and "within noise" otherwise. With 10 marks per algorithm at 90% each,
//! about one mark in ten is expected outside "within noise" by chance alone, so each view
//! also compares the whole curve in one number per seed, its mean eval return over the 10
//! marks (difference of means and of medians, 90% bootstrap intervals). Writes the
//! medians over all recorded seeds with interquartile bands to `docs/cartpole-vs-sb3.png`.
//!
//! `cargo test --release -p rlforge-run --test sb3_comparison -- --ignored --nocapture`
//!
//! The one test that is not ignored, `recorded_sb3_curves_are_complete`, only reads the JSON
//! (milliseconds): every recorded seed of both algorithms has an evaluation at each mark.

use rlforge_agents::algo::Algorithm;
use std::path::Path;

use rlforge_agents::a2c::{self, A2cConfig};
use rlforge_agents::eval::evaluate;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{AgentView, Callback, Control, RunOptions, UpdateMetrics};
use rlforge_core::rng::Rng;
use rlforge_run::plot::{LineChart, PALETTE, Series};

const EVERY: u64 = 10_000;
const LAST: u64 = 100_000;
const EPISODES: usize = 20;
/// Seed counts compared on their own (the first `k` seeds), as far as the data reaches:
/// the original 5-seed comparison, the 20-seed one, and 40 seeds.
const VIEWS: [usize; 3] = [5, 20, 40];
/// Seeds 0-4 get their own first-solved line, as in the original 5-seed comparison.
const FEW: usize = 5;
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
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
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
        Ok(Control::Continue)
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
        "ppo" => ppo_config.num_envs * ppo_config.n_steps,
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
            ppo::Ppo::train_with(&ppo_config, seed, opts).unwrap();
        }
        _ => {
            a2c::A2c::train_with(&a2c_config, seed, opts).unwrap();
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
    bootstrap_difference(a, b, median, rng)
}

/// Percentile-bootstrap 90% interval of `stat(a) - stat(b)`, `a` and `b` resampled
/// independently.
fn bootstrap_difference(
    a: &[f64],
    b: &[f64],
    stat: fn(&[f64]) -> f64,
    rng: &mut Rng,
) -> (f64, f64) {
    let mut diffs: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            let ra: Vec<f64> = (0..a.len()).map(|_| a[rng.index(a.len())]).collect();
            let rb: Vec<f64> = (0..b.len()).map(|_| b[rng.index(b.len())]).collect();
            stat(&ra) - stat(&rb)
        })
        .collect();
    diffs.sort_by(f64::total_cmp);
    (quantile(&diffs, 0.05), quantile(&diffs, 0.95))
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Each curve's mean eval return over the marks (area under the curve / span): one number
/// per seed, so the whole curve is compared in one test instead of ten.
fn curve_means(curves: &[Vec<(u64, f64)>]) -> Vec<f64> {
    curves
        .iter()
        .map(|c| mean(&c.iter().map(|p| p.1).collect::<Vec<_>>()))
        .collect()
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

/// The number of seeds recorded for `algo`, checking that they are `0..n`.
fn recorded_seeds(data: &serde_json::Value, algo: &str) -> usize {
    let seeds: Vec<u64> = data[algo]["seeds"]
        .as_array()
        .unwrap_or_else(|| panic!("no SB3 {algo} seed list"))
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    let want: Vec<u64> = (0..seeds.len() as u64).collect();
    assert_eq!(seeds, want, "SB3 {algo} seeds: expected 0..{}", seeds.len());
    seeds.len()
}

/// SB3's curves of seeds `0..n`, cut at `LAST`, in seed order.
fn sb3_curves(data: &serde_json::Value, algo: &str, n: usize) -> Vec<Vec<(u64, f64)>> {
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

fn marks() -> Vec<u64> {
    (1..=LAST / EVERY).map(|k| k * EVERY).collect()
}

fn read_sb3() -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("tests/data/sb3/cartpole_curves.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// One mark of one view: medians, their difference and its bootstrap interval.
struct Row {
    /// Median (min-max) of ours and of SB3's.
    ours: String,
    theirs: String,
    ours_median: f64,
    theirs_median: f64,
    diff: f64,
    lo: f64,
    hi: f64,
}

impl Row {
    fn of(a: &[f64], b: &[f64], rng: &mut Rng) -> Self {
        let (lo, hi) = bootstrap_median_difference(a, b, rng);
        Row {
            ours: median_range(a),
            theirs: median_range(b),
            ours_median: median(a),
            theirs_median: median(b),
            diff: median(a) - median(b),
            lo,
            hi,
        }
    }

    fn verdict(&self) -> &'static str {
        if self.lo == 0.0 && self.hi == 0.0 {
            "ours >= (tie)"
        } else if self.lo >= 0.0 {
            "ours >="
        } else if self.hi < 0.0 {
            "ours <"
        } else {
            "within noise"
        }
    }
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
fn recorded_sb3_curves_are_complete() {
    let data = read_sb3();
    for algo in ["ppo", "a2c"] {
        let n = recorded_seeds(&data, algo);
        assert!(
            n >= 20,
            "SB3 {algo}: {n} seeds recorded, expected at least 20"
        );
        for (seed, c) in sb3_curves(&data, algo, n).iter().enumerate() {
            let steps: Vec<u64> = c.iter().map(|p| p.0).collect();
            assert_eq!(steps, marks(), "SB3 {algo} seed {seed}: eval marks");
            for &(step, mean) in c {
                // CartPole-v1 returns lie in [1, 500] (every step rewards 1, TimeLimit 500).
                assert!(
                    (1.0..=500.0).contains(&mean),
                    "SB3 {algo} seed {seed} at {step}: mean return {mean} outside [1, 500]"
                );
            }
        }
    }
    // A2C's per-mark comparison needs 40 seeds to tell its noise from a difference.
    let a2c = recorded_seeds(&data, "a2c");
    assert!(
        a2c >= 40,
        "SB3 a2c: {a2c} seeds recorded, expected at least 40"
    );
}

#[test]
#[ignore]
fn cartpole_curves_against_sb3() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = read_sb3();
    let marks = marks();
    let mut series = Vec::new();
    let mut title_counts = Vec::new();
    for (i, algo) in ["ppo", "a2c"].into_iter().enumerate() {
        let n = recorded_seeds(&data, algo);
        let ours: Vec<_> = (0..n as u64).map(|seed| curve(algo, seed)).collect();
        let theirs = sb3_curves(&data, algo, n);
        for (who, curves) in [("rlforge", &ours), ("SB3", &theirs)] {
            for (seed, c) in curves.iter().enumerate() {
                let steps: Vec<u64> = c.iter().map(|p| p.0).collect();
                assert_eq!(steps, marks, "{who} {algo} seed {seed}: eval marks");
            }
        }
        let last = n - 1;
        let (ours_solved, theirs_solved) = (solved(&ours), solved(&theirs));
        println!("\n## {algo}\n");
        println!(
            "first eval >= 475, seeds 0-{}: rlforge {}; SB3 {}",
            FEW - 1,
            fmt_solved(&ours_solved[..FEW]),
            fmt_solved(&theirs_solved[..FEW])
        );
        println!(
            "first eval >= 475, seeds 0-{last}: rlforge {}; SB3 {}",
            fmt_solved(&ours_solved),
            fmt_solved(&theirs_solved)
        );
        println!(
            "seeds 0-{last} below 475 again after first reaching it (lowest later eval): \
             rlforge {}; SB3 {}",
            relapses(&ours),
            relapses(&theirs)
        );

        // The first k seeds for every view k that the data reaches, and all n seeds.
        let mut views: Vec<usize> = VIEWS.iter().copied().filter(|&k| k < n).collect();
        views.push(n);
        let mut tables: Vec<Vec<Row>> = Vec::new();
        for (v, &k) in views.iter().enumerate() {
            // One bootstrap stream per (algorithm, view): a view's intervals do not depend
            // on which other views are printed.
            let mut rng = Rng::child(BOOTSTRAP_SEED, (100 * i + v) as u64);
            let rows: Vec<Row> = (0..marks.len())
                .map(|m| Row::of(&at(&ours[..k], m), &at(&theirs[..k], m), &mut rng))
                .collect();
            println!("\n{algo}, seeds 0-{}:\n", k - 1);
            println!(
                "| step | rlforge median (min-max) | SB3 median (min-max) | median diff | \
                 90% bootstrap interval | verdict |"
            );
            println!("|---|---|---|---|---|---|");
            for (mark, r) in marks.iter().zip(&rows) {
                println!(
                    "| {mark} | {} | {} | {:+.1} | [{:+.1}, {:+.1}] | {} |",
                    r.ours,
                    r.theirs,
                    r.diff,
                    r.lo,
                    r.hi,
                    r.verdict()
                );
            }
            let at_least = rows.iter().filter(|r| r.diff >= 0.0).count();
            let above = rows.iter().filter(|r| r.lo >= 0.0 && r.hi > 0.0).count();
            let below = rows.iter().filter(|r| r.hi < 0.0).count();
            println!(
                "\n{algo}, {k} seeds: rlforge median >= SB3 median at {at_least} of {} marks; \
                 above beyond noise at {above}, below beyond noise at {below}",
                marks.len()
            );
            // The whole curve at once: each seed's mean over the 10 marks.
            let (a, b) = (curve_means(&ours[..k]), curve_means(&theirs[..k]));
            let (mlo, mhi) = bootstrap_difference(&a, &b, mean, &mut rng);
            let (dlo, dhi) = bootstrap_median_difference(&a, &b, &mut rng);
            println!(
                "{algo}, {k} seeds, per-seed mean over the marks: rlforge mean {:.1} median \
                 {:.1}; SB3 mean {:.1} median {:.1}; difference of means {:+.1} \
                 [{mlo:+.1}, {mhi:+.1}], of medians {:+.1} [{dlo:+.1}, {dhi:+.1}] (90%)",
                mean(&a),
                median(&a),
                mean(&b),
                median(&b),
                mean(&a) - mean(&b),
                median(&a) - median(&b)
            );
            tables.push(rows);
        }

        println!("\n{algo}, medians rlforge / SB3 [90% interval of the difference]:\n");
        let heads: Vec<String> = views.iter().map(|k| format!("{k} seeds")).collect();
        println!("| step | {} |", heads.join(" | "));
        println!("|---|{}", "---|".repeat(views.len()));
        for (m, mark) in marks.iter().enumerate() {
            let cells: Vec<String> = tables
                .iter()
                .map(|rows| {
                    let r = &rows[m];
                    format!(
                        "{:.1} / {:.1} [{:+.1}, {:+.1}]",
                        r.ours_median, r.theirs_median, r.lo, r.hi
                    )
                })
                .collect();
            println!("| {mark} | {} |", cells.join(" | "));
        }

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
        title_counts.push(format!("{} {n}", algo.to_uppercase()));
    }
    // The bitmap font has no comma or semicolon; the title fits the 900-pixel chart.
    let mut chart = LineChart::new(
        format!(
            "CartPole-v1: median of {} seeds (bands: quartiles)",
            title_counts.join(" / ")
        ),
        "env steps",
        "mean return of 20 deterministic episodes",
    );
    chart.series = series;
    let out = root.join("../../docs/cartpole-vs-sb3.png");
    chart.write_png(&out).unwrap();
    println!("\nwrote {}", out.display());
}
