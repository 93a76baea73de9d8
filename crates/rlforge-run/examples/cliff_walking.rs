//! Sutton & Barto's Figure 6.4 (Example 6.6, cliff walking): the online return of SARSA and
//! Q-learning per episode with ε = 0.1, α = 0.5, γ = 1, averaged over 50 seeds and
//! smoothed over 10 episodes; written to `docs/cliff-walking.png` (or the path given).
//!
//! `cargo run --release -p rlforge-run --example cliff_walking [out.png]`

use std::path::PathBuf;

use rlforge_agents::td::{self, TdConfig};
use rlforge_envs::toy_text::MdpEnv;
use rlforge_run::plot::{LineChart, PALETTE, Series};

const SEEDS: u64 = 50;
const EPISODES: usize = 500;
const SMOOTH: usize = 10;

/// A control method of `rlforge_agents::td`.
type Method = fn(&MdpEnv, &TdConfig, u64) -> rlforge_agents::Result<td::Control>;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/cliff-walking.png"),
        PathBuf::from,
    );
    let env = MdpEnv::cliff_walking(false)?;
    let config = TdConfig {
        gamma: Some(1.0),
        learning_rate: 0.5,
        epsilon: 0.1,
        total_timesteps: u64::MAX,
        total_episodes: Some(EPISODES as u64),
        ..TdConfig::default()
    };
    let mut chart = LineChart::new(
        format!("CliffWalking-v1: eps 0.1 alpha 0.5 - mean of {SEEDS} seeds"),
        "episode",
        "sum of rewards during episode (10-episode mean)",
    );
    let methods: [(&str, Method); 2] = [("SARSA", td::sarsa), ("Q-learning", td::q_learning)];
    for (i, (name, method)) in methods.into_iter().enumerate() {
        let mut mean = vec![0.0; EPISODES];
        for seed in 0..SEEDS {
            let r = method(&env, &config, seed)?;
            for (m, x) in mean.iter_mut().zip(&r.episodes.returns) {
                *m += x / SEEDS as f64;
            }
        }
        // S&B plot from -100: the first episodes' returns are far below.
        let points = (SMOOTH..=EPISODES)
            .map(|e| {
                let w = &mean[e - SMOOTH..e];
                let y = w.iter().sum::<f64>() / SMOOTH as f64;
                (e as f64, y.max(-100.0))
            })
            .collect();
        let last: f64 = mean[EPISODES - 100..].iter().sum::<f64>() / 100.0;
        println!("{name}: mean return of the last 100 episodes {last:.1}");
        chart.series.push(Series::new(name, PALETTE[i], points));
    }
    chart.write_png(&out)?;
    println!("wrote {}", out.display());
    Ok(())
}
