//! Measurements behind `#[ignore]` (run with `--ignored --nocapture`): learning curves and
//! training throughput of the presets on CartPole-v1.

use std::time::Instant;

use rlforge_agents::eval::evaluate;
use rlforge_agents::ppo::{self, PpoConfig};
use rlforge_agents::train::{Control, RunOptions, UpdateMetrics};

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
        let mut r = ppo::train_with(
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
            let mut r = a2c::train(&c, seed).unwrap();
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
