//! Helpers shared by the typed configs: `key=value` overrides through a TOML round trip,
//! range checks that name the field and value ([`check_common`] for the hyperparameters
//! every algorithm has), and the resume check of the normalisation state.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{AgentsError, Result, invalid};
use crate::rollout::Normalizer;

/// Sets the dotted `key` (e.g. `"learning_rate"` or `"policy.hidden"`) of `config` to
/// `value`, parsed as a TOML value (`3e-4`, `true`, `[64, 64]`, `"tanh"`; a bare word that
/// is not valid TOML is taken as a string). The config is re-deserialised, so unknown keys
/// and wrong types are errors and `config` is unchanged on error.
pub fn set_field<T: Serialize + DeserializeOwned>(
    config: &mut T,
    key: &str,
    value: &str,
) -> Result<()> {
    let typed = key;
    let key = canonical_key(key);
    // Errors name the key as typed (and the new name it stands for).
    let shown = if typed == key {
        key.to_owned()
    } else {
        format!("{typed} ({key})")
    };
    let err = |message: String| AgentsError::Override {
        key: shown.clone(),
        value: value.to_owned(),
        message,
    };
    let mut root = toml::Value::try_from(&*config).map_err(|e| err(e.to_string()))?;
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(value.to_owned())),
        Err(_) => toml::Value::String(value.to_owned()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = &mut root;
    for (i, part) in parts.iter().enumerate() {
        let table = cur
            .as_table_mut()
            .ok_or_else(|| err(format!("{} is not a table", parts[..i].join("."))))?;
        if i + 1 == parts.len() {
            // Optional fields that are unset are absent from the table: allow adding them
            // and let deserialisation reject truly unknown keys.
            table.insert((*part).to_owned(), parsed.clone());
            break;
        }
        cur = table
            .get_mut(*part)
            .ok_or_else(|| err(format!("unknown table {part:?}")))?;
    }
    let text = toml::to_string(&root).map_err(|e| err(e.to_string()))?;
    let new: T = toml::from_str(&text).map_err(|e| err(e.message().to_owned()))?;
    *config = new;
    Ok(())
}

/// Old or peer names of config keys and the one name rlforge uses for each concept (SB3's
/// where SB3 and CleanRL differ). This table maps `--set` keys and the top-level keys of
/// TOML configs (whole or merged) onto the new names; PPO's and actor-critic's fields also
/// carry the old names as serde aliases, for checkpoints written before the rename.
pub const KEY_ALIASES: &[(&str, &str)] = &[
    ("norm_adv", "normalize_advantage"),
    ("num_steps", "n_steps"),
    ("update_epochs", "n_epochs"),
    ("clip_coef", "clip_range"),
    ("bootstrap_truncation", "handle_timeout_termination"),
];

/// The name rlforge uses for the config key `key` (see [`KEY_ALIASES`]); `key` itself if
/// it is not an old name.
pub fn canonical_key(key: &str) -> &str {
    KEY_ALIASES
        .iter()
        .find(|(old, _)| *old == key)
        .map_or(key, |(_, new)| new)
}

/// Renames the old top-level keys of `table` to their new names (see [`KEY_ALIASES`]);
/// returns whether any was renamed. An old name given together with its new name is an
/// error naming both.
pub fn canonicalize_keys(table: &mut toml::Table) -> Result<bool> {
    let mut renamed = false;
    for (old, new) in KEY_ALIASES {
        if let Some(v) = table.remove(*old) {
            if table.contains_key(*new) {
                return Err(invalid(
                    old,
                    "given together with its new name",
                    &format!("one of {old} (old name) or {new}"),
                ));
            }
            table.insert((*new).to_owned(), v);
            renamed = true;
        }
    }
    Ok(renamed)
}

/// The fields every algorithm's config has, under the same names (the run harness, the CLI
/// and the Python package reach them through this trait). Implemented by
/// [`run_config!`](crate::run_config) for each config type.
pub trait RunConfig:
    Serialize + DeserializeOwned + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync
{
    /// Registry id of the env.
    fn env_id(&self) -> &str;
    /// Sets the env id.
    fn set_env_id(&mut self, env_id: &str);
    /// Total env steps of the run.
    fn total_timesteps(&self) -> u64;
    /// Sets the total env steps.
    fn set_total_timesteps(&mut self, steps: u64);
    /// Checkpoint boundary every this many updates (0: never).
    fn checkpoint_every(&self) -> u64;
    /// Where checkpoints are written at each boundary, if anywhere.
    fn checkpoint_path(&self) -> Option<&Path>;
    /// Sets the checkpoint boundary and path.
    fn set_checkpoint(&mut self, every: u64, path: Option<std::path::PathBuf>);
    /// The network shape.
    fn policy(&self) -> &crate::policy::PolicyConfig;
    /// Sets the dotted `key` to `value` (a `--set key=value` override), see [`set_field`].
    fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }
}

/// The env fields of a single-learner config (one vector env of `num_envs` envs stepped
/// on `env_threads` threads).
pub trait EnvConfig: RunConfig {
    /// Parallel envs.
    fn num_envs(&self) -> usize;
    /// Threads stepping the envs.
    fn env_threads(&self) -> usize;
}

/// Implements [`RunConfig`] for a config struct with the common fields `env_id`,
/// `total_timesteps`, `checkpoint_every`, `checkpoint_path` and `policy` (and, with `envs`,
/// [`EnvConfig`] from `num_envs` and `env_threads`; with `rollout` also `collector_settings`,
/// the [`CollectorSettings`](crate::rollout::CollectorSettings) of its fields `n_steps`,
/// `gamma`, `normalize_observation`, `normalize_reward` and `handle_timeout_termination`).
#[macro_export]
#[doc(hidden)]
macro_rules! run_config {
    ($t:ty, envs, rollout) => {
        $crate::run_config!($t, envs);
        impl $t {
            /// The rollout collector's settings from this config.
            pub fn collector_settings(&self) -> $crate::rollout::CollectorSettings {
                $crate::rollout::CollectorSettings {
                    n_steps: self.n_steps,
                    gamma: self.gamma,
                    normalize_observation: self.normalize_observation,
                    normalize_reward: self.normalize_reward,
                    handle_timeout_termination: self.handle_timeout_termination,
                }
            }
        }
    };
    ($t:ty, envs) => {
        $crate::run_config!($t);
        impl $crate::config::EnvConfig for $t {
            fn num_envs(&self) -> usize {
                self.num_envs
            }
            fn env_threads(&self) -> usize {
                self.env_threads
            }
        }
    };
    ($t:ty) => {
        impl $crate::config::RunConfig for $t {
            fn env_id(&self) -> &str {
                &self.env_id
            }
            fn set_env_id(&mut self, env_id: &str) {
                self.env_id = env_id.to_owned();
            }
            fn total_timesteps(&self) -> u64 {
                self.total_timesteps
            }
            fn set_total_timesteps(&mut self, steps: u64) {
                self.total_timesteps = steps;
            }
            fn checkpoint_every(&self) -> u64 {
                self.checkpoint_every
            }
            fn checkpoint_path(&self) -> Option<&std::path::Path> {
                self.checkpoint_path.as_deref()
            }
            fn set_checkpoint(&mut self, every: u64, path: Option<std::path::PathBuf>) {
                self.checkpoint_every = every;
                self.checkpoint_path = path;
            }
            fn policy(&self) -> &$crate::policy::PolicyConfig {
                &self.policy
            }
        }
    };
}

/// `value > 0` and finite.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, value, "a finite value > 0"))
    }
}

/// `value >= 0` and finite.
pub fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if value >= 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, value, "a finite value >= 0"))
    }
}

/// `value` in `[0, 1]`.
pub fn check_unit(field: &str, value: f64) -> Result<()> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(invalid(field, value, "a value in [0, 1]"))
    }
}

/// `value >= 1`.
pub fn check_at_least_one(field: &str, value: u64) -> Result<()> {
    if value >= 1 {
        Ok(())
    } else {
        Err(invalid(field, value, "at least 1"))
    }
}

/// `env_id` names an env (is not empty).
pub fn check_env_id(env_id: &str) -> Result<()> {
    if env_id.is_empty() {
        Err(invalid(
            "env_id",
            "\"\"",
            "a registry id such as CartPole-v1",
        ))
    } else {
        Ok(())
    }
}

/// The hyperparameters every algorithm's config shares, checked by [`check_common`].
#[derive(Clone, Copy, Debug)]
pub struct Common<'a> {
    /// Registry id of the env (not empty).
    pub env_id: &'a str,
    /// Named counts that must be at least 1 (`num_envs`, `n_steps`, ...), in check order.
    pub counts: &'a [(&'a str, u64)],
    /// The learning rate (`> 0`).
    pub learning_rate: f64,
    /// The discount factor (in `[0, 1]`).
    pub gamma: f64,
    /// The entropy coefficient (`>= 0`).
    pub ent_coef: f64,
    /// The value-loss coefficient (`>= 0`).
    pub vf_coef: f64,
    /// The global gradient-norm limit (`> 0`), `None` when the config has no clipping.
    pub max_grad_norm: Option<f64>,
    /// Adam's epsilon (`> 0`), `None` when the config has none.
    pub adam_eps: Option<f64>,
}

/// Checks the shared hyperparameters in this order: `env_id`, the counts, `learning_rate`,
/// `gamma`, `ent_coef`, `vf_coef`, `max_grad_norm`, `adam_eps`; the error names the first
/// bad field, its value and what was expected.
pub fn check_common(c: &Common<'_>) -> Result<()> {
    check_env_id(c.env_id)?;
    for &(field, value) in c.counts {
        check_at_least_one(field, value)?;
    }
    check_positive("learning_rate", c.learning_rate)?;
    check_unit("gamma", c.gamma)?;
    check_non_negative("ent_coef", c.ent_coef)?;
    check_non_negative("vf_coef", c.vf_coef)?;
    if let Some(g) = c.max_grad_norm {
        check_positive("max_grad_norm", g)?;
    }
    if let Some(e) = c.adam_eps {
        check_positive("adam_eps", e)?;
    }
    Ok(())
}

/// The number of updates `total_timesteps` env steps make at `per_update` steps each
/// (`what` names that product in the error): at least one.
pub fn check_num_updates(total_timesteps: u64, per_update: usize, what: &str) -> Result<u64> {
    match total_timesteps / per_update as u64 {
        0 => Err(invalid(
            "total_timesteps",
            total_timesteps,
            &format!("at least {what} = {per_update}"),
        )),
        n => Ok(n),
    }
}

/// Advantages are normalised over the `rows` of a gradient (`rows_of`: "a rollout", "a
/// minibatch", ...) only if there are at least two: the std of one is undefined. The error
/// names `field = value`, the setting that made the rows.
pub fn check_normalizable(
    normalize_advantage: bool,
    rows: usize,
    (field, value): (&str, usize),
    rows_of: &str,
) -> Result<()> {
    if normalize_advantage && rows == 1 {
        return Err(invalid(
            field,
            value,
            &format!(
                "{rows_of} of at least 2 rows when normalize_advantage = true (the std of one \
                 advantage is undefined)"
            ),
        ));
    }
    Ok(())
}

/// The gradient engine's settings: `update_threads` (where the config has it) 1 or 2, one
/// thread per network; `update_shards` at most the `rows` of a gradient (`what` names them),
/// one row per shard.
pub fn check_engine(
    update_shards: usize,
    update_threads: Option<usize>,
    rows: usize,
    what: &str,
) -> Result<()> {
    if let Some(t) = update_threads.filter(|&t| t > 2) {
        return Err(invalid(
            "update_threads",
            t,
            "1 or 2 (one thread per network: the actor and the critic)",
        ));
    }
    if update_shards > rows {
        return Err(invalid(
            "update_shards",
            update_shards,
            &format!("at most {what} = {rows} (one row per shard)"),
        ));
    }
    Ok(())
}

/// RMSprop's `rms_prop_alpha` in `[0, 1)` (at 1 the square average never moves from 0) and
/// `rms_prop_eps > 0`.
pub fn check_rms_prop(alpha: f64, eps: f64) -> Result<()> {
    if !(0.0..1.0).contains(&alpha) {
        return Err(invalid("rms_prop_alpha", alpha, "a value in [0, 1)"));
    }
    check_positive("rms_prop_eps", eps)
}

/// On resume: the checkpoint's normalisation state must be the one the config asks for
/// (observation statistics present exactly when `normalize_observation`), so that a run
/// never silently continues without, or with someone else's, statistics.
pub(crate) fn check_resumed_normalizer(
    path: &Path,
    normalize_observation: bool,
    normalizer: &Normalizer,
) -> Result<()> {
    let found = normalizer.obs_rms.is_some();
    if found == normalize_observation {
        Ok(())
    } else {
        Err(AgentsError::CheckpointMismatch {
            path: path.to_path_buf(),
            field: "normalize_observation",
            expected: normalize_observation.to_string(),
            found: found.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        hidden: Vec<usize>,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        lr: f64,
        name: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        kl: Option<f64>,
        inner: Inner,
    }

    #[test]
    fn common_checks_name_the_first_bad_field() {
        let ok = Common {
            env_id: "CartPole-v1",
            counts: &[("num_envs", 8), ("n_steps", 5)],
            learning_rate: 7e-4,
            gamma: 0.99,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: Some(0.5),
            adam_eps: None,
        };
        check_common(&ok).unwrap();
        let err = |c: Common<'_>| check_common(&c).unwrap_err().to_string();
        let e = err(Common { env_id: "", ..ok });
        assert!(e.contains("env_id") && e.contains("registry id"), "{e}");
        let e = err(Common {
            counts: &[("num_envs", 8), ("n_steps", 0)],
            ..ok
        });
        assert!(e.contains("n_steps = 0") && e.contains("at least 1"), "{e}");
        for (c, needle) in [
            (
                Common {
                    learning_rate: 0.0,
                    ..ok
                },
                "learning_rate = 0",
            ),
            (
                Common {
                    learning_rate: f64::INFINITY,
                    ..ok
                },
                "learning_rate = inf",
            ),
            (Common { gamma: 1.5, ..ok }, "gamma = 1.5"),
            (
                Common {
                    ent_coef: -0.1,
                    ..ok
                },
                "ent_coef = -0.1",
            ),
            (
                Common {
                    vf_coef: -1.0,
                    ..ok
                },
                "vf_coef = -1",
            ),
            (
                Common {
                    max_grad_norm: Some(0.0),
                    ..ok
                },
                "max_grad_norm = 0",
            ),
            (
                Common {
                    adam_eps: Some(0.0),
                    ..ok
                },
                "adam_eps = 0",
            ),
            // The first bad field in check order is the one reported.
            (
                Common {
                    gamma: 2.0,
                    learning_rate: -1.0,
                    ..ok
                },
                "learning_rate = -1",
            ),
        ] {
            let e = err(c);
            assert!(
                e.contains(needle) && e.contains("expected"),
                "{needle}: {e}"
            );
        }
        // Absent options are not checked.
        check_common(&Common {
            max_grad_norm: None,
            adam_eps: None,
            ..ok
        })
        .unwrap();
    }

    #[test]
    fn overrides_round_trip_through_toml() {
        let mut c = Cfg {
            lr: 1.0,
            name: "a".into(),
            kl: None,
            inner: Inner { hidden: vec![1] },
        };
        set_field(&mut c, "lr", "3e-4").unwrap();
        set_field(&mut c, "name", "CartPole-v1").unwrap();
        set_field(&mut c, "kl", "0.02").unwrap();
        set_field(&mut c, "inner.hidden", "[64, 32]").unwrap();
        assert_eq!(c.lr, 3e-4);
        assert_eq!(c.name, "CartPole-v1");
        assert_eq!(c.kl, Some(0.02));
        assert_eq!(c.inner.hidden, vec![64, 32]);
        let before = c.clone();
        let e = set_field(&mut c, "nope", "1").unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
        assert!(set_field(&mut c, "lr", "fast").is_err());
        assert!(set_field(&mut c, "missing.x", "1").is_err());
        assert_eq!(c, before);
    }
}
