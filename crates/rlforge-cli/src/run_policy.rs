//! A trained policy from a run folder, ready to act: `final.safetensors` (or, for a run
//! that has not finished, `checkpoints/latest.safetensors`) with its observation
//! normaliser applied. `eval` and `render --policy <run>` use it.

use std::path::{Path, PathBuf};

use anyhow::Context;
use rlforge_agents::{policy::Policy, rollout::Normalizer};
use rlforge_core::{Action, Rng};
use rlforge_run::runlog::{self, RunDir};

/// A policy loaded from a run folder.
#[derive(Clone, Debug)]
pub struct RunPolicy {
    policy: Policy,
    normalizer: Normalizer,
    env_id: String,
    algorithm: String,
    global_step: u64,
    file: PathBuf,
    normed: Vec<f32>,
    rng: Rng,
}

/// Loads the policy of the run folder `run_dir` (stochastic actions seeded with 0).
#[cfg(test)]
pub fn load_run_policy(run_dir: &Path) -> anyhow::Result<RunPolicy> {
    load_run_policy_seeded(run_dir, 0)
}

/// Loads the policy of the run folder `run_dir` (or of a policy or checkpoint file), with
/// the seed of its stochastic actions.
pub fn load_run_policy_seeded(run_dir: &Path, seed: u64) -> anyhow::Result<RunPolicy> {
    // A file is a policy file or a checkpoint (what the Python package's `save` writes).
    let file = if run_dir.is_file() {
        run_dir.to_path_buf()
    } else {
        RunDir::open(run_dir)
            .with_context(|| format!("opening run folder {}", run_dir.display()))?
            .policy_file()?
    };
    let loaded = runlog::load_policy(&file)
        .with_context(|| format!("loading the policy {}", file.display()))?;
    let normed = vec![0.0; loaded.policy.obs_dim()];
    Ok(RunPolicy {
        policy: loaded.policy,
        normalizer: loaded.normalizer,
        env_id: loaded.env_id,
        algorithm: loaded.algorithm,
        global_step: loaded.global_step,
        file,
        normed,
        rng: Rng::seed_from_u64(seed),
    })
}

impl RunPolicy {
    /// The action for the raw observation `obs` (normalised as in training): the mode
    /// when `deterministic`, a sample otherwise.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> anyhow::Result<Action> {
        anyhow::ensure!(
            obs.len() == self.normed.len(),
            "observation of {} values for a policy of {} inputs ({})",
            obs.len(),
            self.normed.len(),
            self.policy.observation_space()
        );
        self.normalizer.normalize_obs(obs, &mut self.normed);
        Ok(self
            .policy
            .predict(&self.normed, deterministic, &mut self.rng)?)
    }

    /// The env id it was trained on.
    pub fn env_id(&self) -> &str {
        &self.env_id
    }

    /// The algorithm that trained it.
    pub fn algorithm(&self) -> &str {
        &self.algorithm
    }

    /// Env steps of training.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// The file it came from.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The network and the normaliser (for `rlforge_agents::eval`).
    pub fn parts_mut(&mut self) -> (&mut Policy, &Normalizer) {
        (&mut self.policy, &self.normalizer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_agents::algo::Algo;
    use rlforge_agents::train::RunOptions;
    use rlforge_core::Env;
    use rlforge_envs::registry::{MakeOptions, make};
    use rlforge_run::runlog::{EvalSettings, RunInfo, RunLogger};

    /// Trains a tiny PPO run into a folder, then checks that the loaded policy's actions
    /// equal the trained policy's on a rollout, and that its evaluation matches the run's.
    #[test]
    fn run_policy_acts_like_the_trained_policy() {
        let root = std::env::temp_dir().join(format!("rlforge-runpolicy-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = RunDir::create(&root).unwrap();
        let mut config = Algo::Ppo.default_config();
        config.set_total_timesteps(1024);
        config.set("normalize_observation", "true").unwrap();
        config.set_checkpoint(1, Some(dir.file(runlog::LATEST_CHECKPOINT)));
        dir.write_config(&config).unwrap();
        let eval = EvalSettings {
            every: 0,
            episodes: 2,
            ..EvalSettings::default_for(5)
        };
        dir.write_info(&RunInfo::new(Algo::Ppo, "CartPole-v1", 5, eval, vec![]))
            .unwrap();
        let mut logger = RunLogger::new(&dir, &config, eval).unwrap();
        let mut result = config
            .train_with(
                5,
                RunOptions {
                    callback: Some(&mut logger),
                    ..RunOptions::default()
                },
            )
            .unwrap();
        let final_eval = logger.finish(&config, 5, &result).unwrap();

        // Only the latest checkpoint first (a run still in progress), then final.
        let mut p = load_run_policy(&root).unwrap();
        assert!(p.file().ends_with("final.safetensors"));
        assert_eq!(
            (p.env_id(), p.algorithm(), p.global_step()),
            ("CartPole-v1", "ppo", 1024)
        );
        let mut env = make("CartPole-v1", &MakeOptions::default()).unwrap();
        let (mut obs, _) = env.reset(Some(9)).unwrap();
        let mut normed = vec![0.0; obs.len()];
        let mut rng = Rng::seed_from_u64(0);
        for _ in 0..50 {
            result.normalizer.normalize_obs(&obs, &mut normed);
            let want = result.policy.predict(&normed, true, &mut rng).unwrap();
            assert_eq!(p.act(&obs, true).unwrap(), want);
            let s = env.step(want.as_ref()).unwrap();
            obs = s.obs;
            if s.status.is_done() {
                obs = env.reset(None).unwrap().0;
            }
        }
        let (policy, normalizer) = p.parts_mut();
        let again = rlforge_agents::eval::evaluate(
            policy,
            "CartPole-v1",
            2,
            true,
            eval.seed,
            Some(normalizer),
        )
        .unwrap();
        assert_eq!(again.mean, final_eval.mean);
        assert!(p.act(&[0.0; 3], true).is_err());

        std::fs::remove_file(dir.file(runlog::FINAL_FILE)).unwrap();
        let mut q = load_run_policy(&root).unwrap();
        assert!(q.file().ends_with("latest.safetensors"));
        let _ = q.act(&obs, false).unwrap();
        std::fs::remove_dir_all(&root).unwrap();
        assert!(load_run_policy(&root).is_err());
    }
}
