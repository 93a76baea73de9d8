//! Checkpoints of a whole training state in one safetensors file, written atomically:
//! the network weights as named tensors (readable by any safetensors tool) and, in the
//! header's `__metadata__` under [`STATE_KEY`], a JSON [`TrainState`]: optimizer moments,
//! normalisation statistics, the RNG state, counters, the config, env id, spaces, network
//! description and library version.
//!
//! # What a resume restores
//! Everything but the envs' internal state (the `Env` trait has no state accessor): the
//! training loops therefore reset their envs at every checkpoint boundary
//! (`checkpoint_every` updates, seeded with [`crate::train::boundary_seed`]) whether or not
//! they stop there, so a resumed run is bit-identical to one that never stopped.

use std::collections::HashMap;
use std::path::Path;

use serde::Deserialize;
use serde::Serialize;
use serde::de::DeserializeOwned;

use rlforge_core::Rng;
use rlforge_nn::io::{load_safetensors_bytes, to_safetensors_bytes, verify, write_atomic};
use rlforge_nn::optim::AnyOptimizer;

use crate::error::{AgentsError, Result};
use crate::policy::Policy;
use crate::rollout::Normalizer;

/// The metadata key holding the JSON training state.
pub const STATE_KEY: &str = "rlforge.train_state";
/// Version of the checkpoint layout.
pub const FORMAT_VERSION: u32 = 1;

/// Everything but the weights needed to continue a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState<C> {
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// `rlforge-agents` version of the writer.
    pub library_version: String,
    /// `"ppo"`, `"a2c"`, ...
    pub algorithm: String,
    /// Registry id of the env.
    pub env_id: String,
    /// Observation space, formatted.
    pub observation_space: String,
    /// Action space, formatted.
    pub action_space: String,
    /// [`Policy::describe`] of the network.
    pub network: String,
    /// Number of envs.
    pub num_envs: usize,
    /// The algorithm's config.
    pub config: C,
    /// The run's seed.
    pub seed: u64,
    /// Updates done.
    pub update: u64,
    /// Env steps done.
    pub global_step: u64,
    /// The training RNG (actions, shuffles).
    pub rng: Rng,
    /// The optimizer with its moments.
    pub optimizer: AnyOptimizer,
    /// Normalisation statistics.
    pub normalizer: Normalizer,
}

fn format_err(path: &Path, message: impl ToString) -> AgentsError {
    AgentsError::CheckpointFormat {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Writes `policy`'s weights and `state` to `path` atomically.
pub fn save<C: Serialize>(path: &Path, policy: &Policy, state: &TrainState<C>) -> Result<()> {
    let bytes = to_bytes(policy, state).map_err(|e| match e {
        AgentsError::CheckpointFormat { message, .. } => format_err(path, message),
        e => e,
    })?;
    write_atomic(path, &bytes)?;
    Ok(())
}

/// The bytes [`save`] writes: `policy`'s weights as safetensors with `state` as its one
/// metadata entry (a pure function of both: equal inputs give equal bytes).
pub fn to_bytes<C: Serialize>(policy: &Policy, state: &TrainState<C>) -> Result<Vec<u8>> {
    let json = serde_json::to_string(state).map_err(|e| format_err(Path::new(""), e))?;
    // One metadata key only: safetensors serialises the map in its iteration order, and a
    // HashMap's order varies between processes, so two keys would make the bytes differ.
    let mut meta = HashMap::new();
    meta.insert(STATE_KEY.to_owned(), json);
    Ok(to_safetensors_bytes(policy.net(), Some(meta))?)
}

/// A loaded checkpoint: the state and the file's bytes (for [`Checkpoint::load_weights`]).
#[derive(Clone, Debug)]
pub struct Checkpoint<C> {
    /// The training state.
    pub state: TrainState<C>,
    bytes: Vec<u8>,
    path: std::path::PathBuf,
}

/// Reads a checkpoint written by [`save`].
pub fn load<C: DeserializeOwned>(path: &Path) -> Result<Checkpoint<C>> {
    let bytes = std::fs::read(path).map_err(|source| AgentsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    verify(&bytes, path, &[&[STATE_KEY]]).map_err(|e| match e {
        rlforge_nn::NnError::Format { message, .. } => format_err(path, message),
        other => other.into(),
    })?;
    let (_, meta) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| format_err(path, e))?;
    let json = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(STATE_KEY))
        .ok_or_else(|| {
            format_err(
                path,
                format!("no {STATE_KEY:?} metadata (not an rlforge-agents checkpoint)"),
            )
        })?;
    let state: TrainState<C> = serde_json::from_str(json).map_err(|e| format_err(path, e))?;
    Ok(Checkpoint {
        state,
        bytes,
        path: path.to_path_buf(),
    })
}

impl<C> Checkpoint<C> {
    /// Checks that the checkpoint fits this run (algorithm, env, spaces, network, number of
    /// envs, seed), naming the first field that differs.
    pub fn check_compatible(
        &self,
        algorithm: &str,
        env_id: &str,
        policy: &Policy,
        num_envs: usize,
        seed: u64,
    ) -> Result<()> {
        let s = &self.state;
        let checks: [(&'static str, String, String); 7] = [
            ("algorithm", algorithm.to_owned(), s.algorithm.clone()),
            ("env_id", env_id.to_owned(), s.env_id.clone()),
            (
                "observation_space",
                policy.observation_space().to_string(),
                s.observation_space.clone(),
            ),
            (
                "action_space",
                policy.action_space().to_string(),
                s.action_space.clone(),
            ),
            ("network", policy.describe(), s.network.clone()),
            ("num_envs", num_envs.to_string(), s.num_envs.to_string()),
            ("seed", seed.to_string(), s.seed.to_string()),
        ];
        for (field, expected, found) in checks {
            if expected != found {
                return Err(AgentsError::CheckpointMismatch {
                    path: self.path.clone(),
                    field,
                    expected,
                    found,
                });
            }
        }
        if s.format_version != FORMAT_VERSION {
            return Err(AgentsError::CheckpointMismatch {
                path: self.path.clone(),
                field: "format_version",
                expected: FORMAT_VERSION.to_string(),
                found: s.format_version.to_string(),
            });
        }
        Ok(())
    }

    /// Copies the checkpoint's weights into `policy` (strict: names and shapes must match).
    pub fn load_weights(&self, policy: &mut Policy) -> Result<()> {
        load_safetensors_bytes(policy.net_mut(), &self.bytes, &self.path)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::PolicyConfig;
    use rlforge_core::Space;
    use rlforge_nn::Parameters;
    use rlforge_nn::optim::{Adam, AdamConfig};

    #[test]
    fn round_trip_and_mismatch_errors() {
        let dir = std::env::temp_dir().join(format!("rlforge-agents-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.safetensors");
        let obs = Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        let act = Space::discrete(2).unwrap();
        let mut rng = Rng::seed_from_u64(9);
        let p = Policy::new(&obs, &act, &PolicyConfig::default(), &mut rng).unwrap();
        let state = TrainState {
            format_version: FORMAT_VERSION,
            library_version: env!("CARGO_PKG_VERSION").to_owned(),
            algorithm: "ppo".into(),
            env_id: "CartPole-v1".into(),
            observation_space: obs.to_string(),
            action_space: act.to_string(),
            network: p.describe(),
            num_envs: 2,
            config: vec![1.5f64, 2.0],
            seed: 3,
            update: 7,
            global_step: 70,
            rng: rng.clone(),
            optimizer: AnyOptimizer::Adam(
                Adam::new(AdamConfig::cleanrl(1e-3), p.net().num_params()).unwrap(),
            ),
            normalizer: Normalizer::new(4, 2, true, true, 0.99),
        };
        save(&path, &p, &state).unwrap();
        let ck: Checkpoint<Vec<f64>> = load(&path).unwrap();
        assert_eq!(ck.state, state);
        let mut q = Policy::new(
            &obs,
            &act,
            &PolicyConfig::default(),
            &mut Rng::seed_from_u64(1),
        )
        .unwrap();
        ck.check_compatible("ppo", "CartPole-v1", &q, 2, 3).unwrap();
        ck.load_weights(&mut q).unwrap();
        assert_eq!(q.net().params(), p.net().params());

        let e = ck
            .check_compatible("ppo", "Acrobot-v1", &q, 2, 3)
            .unwrap_err();
        assert!(
            e.to_string().contains("env_id") && e.to_string().contains("Acrobot-v1"),
            "{e}"
        );
        let wide = PolicyConfig {
            hidden: vec![32],
            ..PolicyConfig::default()
        };
        let mut r = Policy::new(&obs, &act, &wide, &mut rng).unwrap();
        let e = ck
            .check_compatible("ppo", "CartPole-v1", &r, 2, 3)
            .unwrap_err();
        assert!(e.to_string().contains("network"), "{e}");
        assert!(ck.load_weights(&mut r).is_err());
        let e = ck
            .check_compatible("a2c", "CartPole-v1", &q, 2, 3)
            .unwrap_err();
        assert!(e.to_string().contains("algorithm"), "{e}");

        std::fs::write(dir.join("bad"), b"not a checkpoint").unwrap();
        assert!(matches!(
            load::<Vec<f64>>(&dir.join("bad")),
            Err(AgentsError::CheckpointFormat { .. })
        ));
        assert!(matches!(
            load::<Vec<f64>>(&dir.join("missing")),
            Err(AgentsError::Io { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
