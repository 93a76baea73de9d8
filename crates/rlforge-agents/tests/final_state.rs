//! `RunOptions::keep_final_state`: the run hands back its last update's checkpoint bytes,
//! equal to the file a checkpoint boundary at that update writes, without changing the run.

mod common;

use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::checkpoint;
use rlforge_agents::train::{RunOptions, TrainResult};

/// Every algorithm (A3C with one worker, whose checkpoints are written in update order)
/// with short CartPole runs.
fn configs() -> Vec<AlgoConfig> {
    [
        Algo::Ppo,
        Algo::A2c,
        Algo::A3c,
        Algo::ActorCritic,
        Algo::Reinforce,
    ]
    .into_iter()
    .map(|a| {
        let mut c = a.default_config();
        if let AlgoConfig::A3c(a3c) = &mut c {
            a3c.workers = 1;
        }
        c.set_env_id("CartPole-v1");
        c.set_total_timesteps(3 * c.steps_per_update().max(200));
        c
    })
    .collect()
}

fn train(c: &AlgoConfig, keep: bool, callback: Option<u64>) -> TrainResult {
    let mut stop = callback.map(common::stop_at);
    let opts = RunOptions {
        keep_final_state: keep,
        callback: stop
            .as_mut()
            .map(|s| s as &mut dyn rlforge_agents::train::Callback),
        ..RunOptions::default()
    };
    c.train_with(5, opts).unwrap()
}

#[test]
fn the_final_state_is_the_checkpoint_of_the_last_update() {
    let dir = common::temp_dir("final-state");
    for mut c in configs() {
        let name = c.algo().name();
        let path = dir.join(format!("{name}.safetensors"));
        // A boundary at every update: the file on disk is the last update's checkpoint.
        c.set_checkpoint(1, Some(path.clone()));
        let kept = train(&c, true, None);
        let bytes = kept.final_checkpoint.as_deref().expect("final state kept");
        assert_eq!(bytes, std::fs::read(&path).unwrap(), "{name}");
        let ck = checkpoint::load::<serde_json::Value>(&path).unwrap();
        assert_eq!(ck.state.update, kept.updates, "{name}");
        assert_eq!(ck.state.global_step, kept.global_step, "{name}");
        // Keeping the state changes nothing in the run.
        let plain = train(&c, false, None);
        assert!(plain.final_checkpoint.is_none(), "{name}");
        assert_eq!(plain.params_hash(), kept.params_hash(), "{name}");
        assert_eq!(
            common::strip(&plain.history),
            common::strip(&kept.history),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_early_stop_keeps_the_state_of_the_update_it_stopped_after() {
    let dir = common::temp_dir("final-state-stop");
    for mut c in configs() {
        let name = c.algo().name();
        let path = dir.join(format!("{name}.safetensors"));
        c.set_checkpoint(1, Some(path.clone()));
        let r = train(&c, true, Some(2));
        assert!(r.stopped_early, "{name}");
        assert_eq!(r.updates, 2, "{name}");
        assert_eq!(
            r.final_checkpoint.as_deref().unwrap(),
            std::fs::read(&path).unwrap(),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a3c_with_two_workers_keeps_the_state_of_its_last_applied_update() {
    let mut c = Algo::A3c.default_config();
    if let AlgoConfig::A3c(a3c) = &mut c {
        a3c.workers = 2;
    }
    c.set_env_id("CartPole-v1");
    c.set_total_timesteps(6 * c.steps_per_update());
    let r = train(&c, true, None);
    let dir = common::temp_dir("final-state-a3c2");
    let path = dir.join("final.safetensors");
    std::fs::write(
        &path,
        r.final_checkpoint.as_deref().expect("final state kept"),
    )
    .unwrap();
    let ck = checkpoint::load::<serde_json::Value>(&path).unwrap();
    assert_eq!(
        (ck.state.update, ck.state.global_step),
        (r.updates, r.global_step)
    );
    assert_eq!(r.updates, 6);
    let _ = std::fs::remove_dir_all(&dir);
}
