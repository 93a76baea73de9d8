//! [`Agent`]: a model the way Stable-Baselines3 shapes one — built from an algorithm, an
//! env and hyperparameters, then `learn`, `predict`, `save`, `load` — over the training
//! loops of `rlforge-agents`. The Python package's `rlforge.PPO` & co. are thin bindings of
//! it; its files are the CLI's.
//!
//! * A new agent's config is the CLI's for the same pair: the preset of `(algo, env)` if
//!   one ships (else the algorithm's defaults), then the caller's overrides, with the
//!   CLI's checkpoint spacing. So `Agent::new(Ppo, "CartPole-v1", ..)` followed by
//!   `learn(100_000)` ends with the weights of `rlforge train ppo CartPole-v1 --steps
//!   100000` at the same seed (tested in the Python package).
//! * `learn(n)` trains `n` more env steps: the first call from the seed's initial weights,
//!   later calls continue from the last update's full state (optimizer, generator,
//!   normaliser, counters), as `rlforge resume` continues a run (the total step count of
//!   the run grows by `n`, so annealed rates continue over the longer run).
//! * `save` writes that state as a training checkpoint (the CLI's `checkpoints/*.safetensors`
//!   format, which `rlforge eval` and `render` read); an agent without one (loaded from a
//!   policy file) writes a policy file
//!   (the CLI's `final.safetensors` format). `load` reads either, or a run folder.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::checkpoint::FORMAT_VERSION;
use rlforge_agents::error::{AgentsError, Result, invalid};
use rlforge_agents::policy::Policy;
use rlforge_agents::rollout::Normalizer;
use rlforge_agents::train::{Callback, EnvFactory, RunOptions, TrainResult, UpdateMetrics};
use rlforge_core::fs::write_atomic;
use rlforge_core::{Action, Rng, Space, VectorEnv};
use rlforge_envs::registry::{self, MakeOptions};

use crate::presets;
use crate::runlog::{self, PolicyMeta, RunDir};

/// Checkpoint boundaries about every this many env steps, as `rlforge train` spaces them.
pub const CHECKPOINT_STEPS: u64 = 10_000;

/// Where a new agent's config starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// The shipped preset for `(algo, env)` if there is one, else the defaults (what
    /// `rlforge train` does).
    Preset,
    /// The algorithm's defaults.
    Defaults,
}

/// A model: an algorithm's config, its policy and, once trained, its full training state.
#[derive(Clone, Debug)]
pub struct Agent {
    config: AlgoConfig,
    seed: u64,
    policy: Policy,
    normalizer: Normalizer,
    /// Checkpoint bytes of the last update (what `save` writes), if the agent has them.
    state: Option<Vec<u8>>,
    global_step: u64,
    updates: u64,
    /// The generator of stochastic `predict` (stream 2 of the seed; training uses 0 and 1).
    predict_rng: Rng,
    history: Vec<UpdateMetrics>,
}

/// The spaces of env `id`: the registry's, or the caller's (for envs outside it).
fn env_spaces(id: &str, spaces: Option<(&Space, &Space)>) -> Result<(Space, Space)> {
    match spaces {
        Some((o, a)) => Ok((o.clone(), a.clone())),
        None => {
            let env = registry::make(id, &MakeOptions::default())?;
            Ok((env.observation_space().clone(), env.action_space().clone()))
        }
    }
}

impl Agent {
    /// A new agent of `algo` on env `env_id` (a registry id; with `spaces`, any name for
    /// envs the caller builds, whose observation and action spaces they are), its config
    /// from `start` with the TOML `overrides` on top (unknown keys and bad values are
    /// errors naming them), validated. The policy holds the initial weights of `seed`.
    pub fn new(
        algo: Algo,
        env_id: &str,
        spaces: Option<(&Space, &Space)>,
        start: Start,
        overrides: &str,
        seed: u64,
    ) -> Result<Agent> {
        let mut config = match (start, spaces) {
            (Start::Preset, None) => presets::resolve(algo, env_id)?.0,
            _ => {
                let mut c = algo.default_config();
                c.set_env_id(env_id);
                c
            }
        };
        if !overrides.trim().is_empty() {
            config.merge_toml(overrides)?;
        }
        if config.env_id() != env_id {
            return Err(invalid(
                "env_id",
                format!("{:?}", config.env_id()),
                &format!("the agent's env {env_id:?} (leave env_id out of the hyperparameters)"),
            ));
        }
        // The CLI's boundary spacing, unless the caller chose one (boundaries reset the
        // envs, so they are part of what makes two runs equal).
        let chosen = toml::from_str::<toml::Table>(overrides)
            .map(|t| t.contains_key("checkpoint_every"))
            .unwrap_or(false);
        let every = if chosen {
            config.checkpoint_every()
        } else {
            config.updates_per(CHECKPOINT_STEPS)
        };
        config.set_checkpoint(every, None);
        config.validate()?;
        let (obs, act) = env_spaces(env_id, spaces)?;
        let policy = Policy::new(&obs, &act, config.policy(), &mut Rng::child(seed, 0))?;
        // Untrained: no statistics yet, observations pass through.
        let normalizer = Normalizer::new(obs_dim(&policy), 1, false, false, 1.0);
        Ok(Agent {
            config,
            seed,
            policy,
            normalizer,
            state: None,
            global_step: 0,
            updates: 0,
            predict_rng: Rng::child(seed, 2),
            history: Vec::new(),
        })
    }

    /// Changes hyperparameters of the agent (TOML `overrides` in the config's vocabulary)
    /// for its next `learn` calls, as a loaded checkpoint continued with new rates (Ray
    /// Tune's PBT). What the trained state fixes cannot change: the env, the network
    /// (`policy`), the number of envs, the time (`total_timesteps`, which `learn` sets);
    /// unknown keys and bad values are errors naming them, and leave the agent unchanged.
    pub fn set_hyperparameters(&mut self, overrides: &str) -> Result<()> {
        let table: toml::Table = toml::from_str(overrides)
            .map_err(|e| invalid("hyperparameters", overrides.trim(), &e.to_string()))?;
        for key in [
            "env_id",
            "policy",
            "total_timesteps",
            "num_envs",
            "envs_per_worker",
        ] {
            if table.contains_key(key) {
                return Err(invalid(
                    key,
                    table[key].to_string(),
                    "unchanged: the trained state fixes it (train a new model to change it)",
                ));
            }
        }
        let mut config = self.config.clone();
        config.merge_toml(overrides)?;
        config.validate()?;
        self.config = config;
        Ok(())
    }

    /// Trains `steps` more env steps (see the module docs), calling `callback` after each
    /// update (`Control::Stop` ends the run early and keeps what it learned). `factory`
    /// builds the envs when they are not the registry's, or `vector_env` is the vector env
    /// to step (a `SameStep` one of the config's `num_envs` envs). Returns the metrics of this
    /// call's updates.
    pub fn learn<'a>(
        &mut self,
        steps: u64,
        callback: Option<&'a mut dyn Callback>,
        factory: Option<EnvFactory<'a>>,
        vector_env: Option<Box<dyn VectorEnv + 'a>>,
    ) -> Result<&[UpdateMetrics]> {
        if steps == 0 {
            return Err(invalid("total_timesteps", 0, "at least 1 env step"));
        }
        let mut config = self.config.clone();
        let resume = match &self.state {
            Some(bytes) => Some(TempFile::write(bytes)?),
            None if self.global_step > 0 => {
                return Err(invalid(
                    "learn",
                    "a policy without training state",
                    "an agent trained in this process or loaded from a training checkpoint \
                     (a policy file holds weights only: load the run's checkpoint to train \
                     on)",
                ));
            }
            None => None,
        };
        let mut total = self.global_step.saturating_add(steps);
        // At least one update per call, as SB3's `learn` collects at least one rollout: an
        // algorithm of fixed-size updates runs `total / steps_per_update` of them in all, so
        // a call of fewer steps than the rest of an update would otherwise run none.
        let spu = config.steps_per_update();
        if spu > 0
            && self.global_step == self.updates.saturating_mul(spu)
            && total / spu <= self.updates
        {
            total = (self.updates + 1).saturating_mul(spu);
        }
        config.set_total_timesteps(total);
        config.validate()?;
        let opts = RunOptions {
            callback,
            env_factory: factory,
            resume_from: resume.as_ref().map(|t| t.path.clone()),
            keep_final_state: true,
            vector_env,
            fault: None,
        };
        let result = config.train_with(self.seed, opts)?;
        drop(resume);
        self.absorb(config, result);
        Ok(&self.history)
    }

    fn absorb(&mut self, config: AlgoConfig, r: TrainResult) {
        self.config = config;
        self.policy = r.policy;
        self.normalizer = r.normalizer;
        self.global_step = r.global_step;
        self.updates = r.updates;
        // A run that made no update (stopped before its first) keeps the previous state.
        if r.final_checkpoint.is_some() {
            self.state = r.final_checkpoint;
        }
        self.history = r.history;
    }

    /// The actions for `n` observations laid end to end in `obs` (raw: the agent applies
    /// its observation normalisation), the most likely ones if `deterministic`, else
    /// sampled from the agent's own generator.
    pub fn predict(&mut self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<Action>> {
        let dim = obs_dim(&self.policy);
        if obs.len() != n * dim {
            return Err(invalid(
                "observation",
                format!("{} values", obs.len()),
                &format!("{n} observation(s) of {dim} values"),
            ));
        }
        let mut normed = vec![0.0f32; dim];
        obs.chunks(dim.max(1))
            .take(n)
            .map(|o| {
                self.normalizer.normalize_obs(o, &mut normed);
                self.policy
                    .predict(&normed, deterministic, &mut self.predict_rng)
            })
            .collect()
    }

    /// Writes the agent atomically: its training checkpoint if it has one, else a policy
    /// file (see the module docs).
    pub fn save(&self, path: &Path) -> Result<()> {
        match &self.state {
            Some(bytes) => write_atomic(path, bytes).map_err(|source| AgentsError::Io {
                path: path.to_path_buf(),
                source,
            }),
            None => runlog::save_policy(
                path,
                &self.policy,
                &PolicyMeta {
                    format_version: FORMAT_VERSION,
                    library_version: env!("CARGO_PKG_VERSION").to_owned(),
                    algorithm: self.config.algo().name().to_owned(),
                    env_id: self.config.env_id().to_owned(),
                    observation_space: self.policy.observation_space().to_string(),
                    action_space: self.policy.action_space().to_string(),
                    network: self.policy.describe(),
                    policy: self.config.policy().clone(),
                    normalizer: self.normalizer.clone(),
                    seed: self.seed,
                    global_step: self.global_step,
                    updates: self.updates,
                },
            ),
        }
    }

    /// Loads a training checkpoint, a policy file or a run folder (its `final.safetensors`,
    /// else its latest checkpoint). `spaces` are the env's when it is not in the registry
    /// (checked against the file's). `expect` names the algorithm the caller loads as
    /// (`PPO.load` of an A2C file is an error naming both).
    pub fn load(
        path: &Path,
        spaces: Option<(&Space, &Space)>,
        expect: Option<Algo>,
    ) -> Result<Agent> {
        let file = if path.is_dir() {
            RunDir::open(path)?.policy_file()?
        } else {
            path.to_path_buf()
        };
        let loaded = runlog::load_policy_with(&file, spaces)?;
        let algo: Algo = loaded.algorithm.parse()?;
        if let Some(e) = expect
            && e != algo
        {
            return Err(AgentsError::CheckpointMismatch {
                path: file,
                field: "algorithm",
                expected: e.name().to_owned(),
                found: algo.name().to_owned(),
            });
        }
        let (config, state) = match loaded.training {
            Some(t) => (algo.config_from_checkpoint(&t.config)?, Some(t.bytes)),
            None => {
                let mut config = algo.default_config();
                config.set_env_id(&loaded.env_id);
                (config, None)
            }
        };
        let (seed, updates) = (loaded.seed, loaded.updates);
        Ok(Agent {
            config,
            seed,
            normalizer: loaded.normalizer,
            policy: loaded.policy,
            state,
            global_step: loaded.global_step,
            updates,
            predict_rng: Rng::child(seed, 2),
            history: Vec::new(),
        })
    }

    /// The agent's config (after the last `learn`, its `total_timesteps` is the run's).
    pub fn config(&self) -> &AlgoConfig {
        &self.config
    }

    /// The policy network.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The observation normalisation.
    pub fn normalizer(&self) -> &Normalizer {
        &self.normalizer
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Env steps trained so far.
    pub fn num_timesteps(&self) -> u64 {
        self.global_step
    }

    /// Updates trained so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Whether the agent holds a full training state (`learn` can continue, `save` writes
    /// a checkpoint).
    pub fn has_training_state(&self) -> bool {
        self.state.is_some()
    }

    /// The metrics of the last `learn` call's updates.
    pub fn history(&self) -> &[UpdateMetrics] {
        &self.history
    }
}

fn obs_dim(policy: &Policy) -> usize {
    policy.observation_space().buffer_len()
}

/// A checkpoint written to the temp dir for a resumed `learn`, removed when dropped.
struct TempFile {
    path: PathBuf,
}

impl TempFile {
    fn write(bytes: &[u8]) -> Result<TempFile> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let path = std::env::temp_dir().join(format!(
            "rlforge-learn-{}-{}.safetensors",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        write_atomic(&path, bytes).map_err(|source| AgentsError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(TempFile { path })
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
