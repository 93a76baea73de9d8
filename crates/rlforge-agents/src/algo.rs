//! One front for every training algorithm: [`Algo`] (a name, parsed from the command line)
//! and [`AlgoConfig`] (that algorithm's typed config), so the CLI and the run folder can
//! load a preset, apply `--set` overrides, validate, write `config.toml` and train without
//! knowing which algorithm it is.
//!
//! The contract is the [`Algorithm`] trait: each algorithm module implements it on a unit
//! type (its config type implements [`RunConfig`], usually through `run_config!`). Adding
//! an algorithm is that impl, a variant of [`Algo`] (in `ALL` and in the `name`,
//! `description` and `default_config` matches) and of [`AlgoConfig`] (in `algo` and the two
//! arms of `dispatch!`), and its presets in `rlforge-run`'s `presets/<name>/`.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::config::RunConfig;
use crate::error::{AgentsError, Result, invalid};
use crate::train::{RunOptions, TrainResult};
use crate::{a2c, a3c, actor_critic, dqn, ppo, reinforce};

/// Merges the table `over` into `base`, recursively (keys of `over` win).
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A TOML parse or deserialisation error of `text` as an [`AgentsError::Override`] naming
/// the offending line's key and value (from the error's span) and its line number.
fn toml_error(text: &str, e: &toml::de::Error) -> AgentsError {
    let (mut key, mut value, mut at) = (String::from("config"), String::new(), String::new());
    if let Some(span) = e.span() {
        let start = span.start.min(text.len());
        let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
        let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
        let line = text[line_start..line_end].trim();
        let line_no = text[..start].matches('\n').count() + 1;
        at = format!(" (line {line_no})");
        match line.split_once('=') {
            Some((k, v)) => (key, value) = (k.trim().to_owned(), v.trim().to_owned()),
            None => key = line.to_owned(),
        }
    }
    AgentsError::Override {
        key,
        value,
        message: format!("{}{at}", e.message().trim()),
    }
}

/// One training algorithm: its typed config, its name and what it is, how many env steps
/// an update takes, and its training function. Every algorithm module defines a unit type
/// implementing it (`ppo::Ppo`, `a2c::A2c`, ...); [`Algo`] and [`AlgoConfig`] dispatch to
/// these impls, so the CLI, the run folder and the Python package train any algorithm
/// through one contract. Presets live in `presets/<NAME>/<EnvId>.toml`.
pub trait Algorithm {
    /// The typed config (serde, `deny_unknown_fields`, documented defaults).
    type Config: RunConfig;
    /// The lower-case name used on the command line, in checkpoints and in `presets/`.
    const NAME: &'static str;
    /// One line saying what the algorithm is.
    const DESCRIPTION: &'static str;
    /// Checks every field of `config`; run before any work.
    fn validate(config: &Self::Config) -> Result<()>;
    /// Env steps (all envs) one update consumes (an estimate where updates are whole
    /// episodes; used to space checkpoints and round progress bars).
    fn steps_per_update(config: &Self::Config) -> u64;
    /// Trains from `config` and `seed` with the given run options (callback, env factory,
    /// resume point): a pure function of `(config, seed)` unless the algorithm's docs say
    /// otherwise (A3C with several workers).
    fn train_with(config: &Self::Config, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult>;
    /// Trains from scratch with the default run options: [`Algorithm::train_with`].
    fn train(config: &Self::Config, seed: u64) -> Result<TrainResult> {
        Self::train_with(config, seed, RunOptions::default())
    }
}

/// Calls `$body` with `$c` bound to the typed config inside an [`AlgoConfig`] (and `$A`,
/// if given, to its [`Algorithm`] type).
macro_rules! dispatch {
    ($self:expr, $c:ident => $body:expr) => {
        match $self {
            AlgoConfig::Ppo($c) => $body,
            AlgoConfig::A2c($c) => $body,
            AlgoConfig::A3c($c) => $body,
            AlgoConfig::ActorCritic($c) => $body,
            AlgoConfig::Reinforce($c) => $body,
            AlgoConfig::Dqn($c) => $body,
        }
    };
    ($self:expr, $c:ident, $A:ident => $body:expr) => {
        match $self {
            AlgoConfig::Ppo($c) => {
                type $A = ppo::Ppo;
                $body
            }
            AlgoConfig::A2c($c) => {
                type $A = a2c::A2c;
                $body
            }
            AlgoConfig::A3c($c) => {
                type $A = a3c::A3c;
                $body
            }
            AlgoConfig::ActorCritic($c) => {
                type $A = actor_critic::ActorCritic;
                $body
            }
            AlgoConfig::Reinforce($c) => {
                type $A = reinforce::Reinforce;
                $body
            }
            AlgoConfig::Dqn($c) => {
                type $A = dqn::Dqn;
                $body
            }
        }
    };
}

/// A training algorithm, by name (`"ppo"`, `"a2c"`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Algo {
    /// Proximal Policy Optimization ([`ppo::Ppo`]).
    Ppo,
    /// Advantage Actor-Critic ([`a2c::A2c`]).
    A2c,
    /// Asynchronous Advantage Actor-Critic ([`a3c::A3c`]).
    A3c,
    /// The lecture's actor-critic ([`actor_critic::ActorCritic`]).
    ActorCritic,
    /// REINFORCE ([`reinforce::Reinforce`]).
    Reinforce,
    /// Deep Q-Network ([`dqn::Dqn`]).
    Dqn,
}

/// The typed config of one algorithm.
#[derive(Clone, Debug, PartialEq)]
pub enum AlgoConfig {
    /// PPO.
    Ppo(ppo::PpoConfig),
    /// A2C.
    A2c(a2c::A2cConfig),
    /// A3C.
    A3c(a3c::A3cConfig),
    /// Actor-critic.
    ActorCritic(actor_critic::ActorCriticConfig),
    /// REINFORCE.
    Reinforce(reinforce::ReinforceConfig),
    /// DQN.
    Dqn(dqn::DqnConfig),
}

impl Algo {
    /// Every algorithm.
    pub const ALL: &'static [Algo] = &[
        Algo::Ppo,
        Algo::A2c,
        Algo::A3c,
        Algo::ActorCritic,
        Algo::Reinforce,
        Algo::Dqn,
    ];

    /// The lower-case name used on the command line and in `presets/<name>/`.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ppo => ppo::Ppo::NAME,
            Algo::A2c => a2c::A2c::NAME,
            Algo::A3c => a3c::A3c::NAME,
            Algo::ActorCritic => actor_critic::ActorCritic::NAME,
            Algo::Reinforce => reinforce::Reinforce::NAME,
            Algo::Dqn => dqn::Dqn::NAME,
        }
    }

    /// One line saying what the algorithm is.
    pub fn description(self) -> &'static str {
        match self {
            Algo::Ppo => ppo::Ppo::DESCRIPTION,
            Algo::A2c => a2c::A2c::DESCRIPTION,
            Algo::A3c => a3c::A3c::DESCRIPTION,
            Algo::ActorCritic => actor_critic::ActorCritic::DESCRIPTION,
            Algo::Reinforce => reinforce::Reinforce::DESCRIPTION,
            Algo::Dqn => dqn::Dqn::DESCRIPTION,
        }
    }

    /// The algorithm's default config (its documented published defaults).
    pub fn default_config(self) -> AlgoConfig {
        match self {
            Algo::Ppo => AlgoConfig::Ppo(Default::default()),
            Algo::A2c => AlgoConfig::A2c(Default::default()),
            Algo::A3c => AlgoConfig::A3c(Default::default()),
            Algo::ActorCritic => AlgoConfig::ActorCritic(Default::default()),
            Algo::Reinforce => AlgoConfig::Reinforce(Default::default()),
            Algo::Dqn => AlgoConfig::Dqn(Default::default()),
        }
    }

    /// Parses a whole config from TOML text (unknown keys are errors; missing keys take
    /// the algorithm's defaults; old key names are accepted, see
    /// [`KEY_ALIASES`](crate::config::KEY_ALIASES)).
    pub fn config_from_toml(self, text: &str) -> Result<AlgoConfig> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        // With old names renamed, parse the renamed table (its errors then point into it);
        // else the text itself, so errors carry its line numbers.
        let renamed = crate::config::canonicalize_keys(&mut table)?
            .then(|| toml::to_string(&table))
            .transpose()
            .map_err(|e| AgentsError::Override {
                key: "config".into(),
                value: String::new(),
                message: e.to_string(),
            })?;
        let text = renamed.as_deref().unwrap_or(text);
        let mut c = self.default_config();
        dispatch!(&mut c, c => {
            *c = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        });
        Ok(c)
    }
}

impl Algo {
    /// The config a training checkpoint records (its state's `config`, as JSON): the typed
    /// config, unwrapped from actor-critic's [`actor_critic::CheckpointConfig`].
    pub fn config_from_checkpoint(self, value: &serde_json::Value) -> Result<AlgoConfig> {
        let value = match (self, value.get("config")) {
            (Algo::ActorCritic, Some(inner)) => inner,
            _ => value,
        };
        let mut c = self.default_config();
        dispatch!(&mut c, c => {
            *c = serde_json::from_value(value.clone()).map_err(|e| AgentsError::Override {
                key: "config".into(),
                value: String::new(),
                message: format!("the checkpoint's {self} config: {e}"),
            })?;
        });
        Ok(c)
    }
}

impl AlgoConfig {
    /// Which algorithm this config is for.
    pub fn algo(&self) -> Algo {
        match self {
            AlgoConfig::Ppo(_) => Algo::Ppo,
            AlgoConfig::A2c(_) => Algo::A2c,
            AlgoConfig::A3c(_) => Algo::A3c,
            AlgoConfig::ActorCritic(_) => Algo::ActorCritic,
            AlgoConfig::Reinforce(_) => Algo::Reinforce,
            AlgoConfig::Dqn(_) => Algo::Dqn,
        }
    }

    /// Sets the dotted `key` to `value` (a `--set key=value` override); unknown keys and
    /// wrong types are errors naming the key and value.
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        dispatch!(self, c => {
            c.set(key, value)
        })
    }

    /// Checks every field (the algorithm's `validate`); run before any work.
    pub fn validate(&self) -> Result<()> {
        dispatch!(self, c, A => A::validate(c))
    }

    /// Registry id of the env.
    pub fn env_id(&self) -> &str {
        dispatch!(self, c => {
            RunConfig::env_id(c)
        })
    }

    /// Sets the env id.
    pub fn set_env_id(&mut self, env_id: &str) {
        dispatch!(self, c => {
            c.set_env_id(env_id)
        })
    }

    /// The network's shape.
    pub fn policy(&self) -> &crate::policy::PolicyConfig {
        dispatch!(self, c => {
            RunConfig::policy(c)
        })
    }

    /// Total env steps of the run.
    pub fn total_timesteps(&self) -> u64 {
        dispatch!(self, c => {
            RunConfig::total_timesteps(c)
        })
    }

    /// Sets the total env steps.
    pub fn set_total_timesteps(&mut self, steps: u64) {
        dispatch!(self, c => {
            c.set_total_timesteps(steps)
        })
    }

    /// Checkpoint boundary every this many updates (0: never).
    pub fn checkpoint_every(&self) -> u64 {
        dispatch!(self, c => {
            RunConfig::checkpoint_every(c)
        })
    }

    /// Where checkpoints are written at each boundary, if anywhere.
    pub fn checkpoint_path(&self) -> Option<&Path> {
        dispatch!(self, c => {
            RunConfig::checkpoint_path(c)
        })
    }

    /// Sets the checkpoint boundary and path.
    pub fn set_checkpoint(&mut self, every: u64, path: Option<PathBuf>) {
        dispatch!(self, c => {
            c.set_checkpoint(every, path)
        })
    }

    /// Env steps (all envs) one update consumes.
    pub fn steps_per_update(&self) -> u64 {
        dispatch!(self, c, A => A::steps_per_update(c))
    }

    /// The config as TOML (the form of `config.toml` and of the presets).
    pub fn to_toml(&self) -> Result<String> {
        let text = dispatch!(self, c => {
            toml::to_string(c)
        });
        text.map_err(|e| AgentsError::Override {
            key: "config".into(),
            value: String::new(),
            message: e.to_string(),
        })
    }

    /// The config as a TOML table.
    fn to_table(&self) -> Result<toml::Table> {
        let v = dispatch!(self, c => {
            toml::Table::try_from(c)
        });
        v.map_err(|e| AgentsError::Override {
            key: "config".into(),
            value: String::new(),
            message: e.to_string(),
        })
    }

    /// Trains from this config (the algorithm's [`Algorithm::train_with`]).
    pub fn train_with(&self, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
        dispatch!(self, c, A => A::train_with(c, seed, opts))
    }
}

impl fmt::Display for Algo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The names of every algorithm, comma-separated.
pub fn algo_names() -> String {
    Algo::ALL
        .iter()
        .map(|a| a.name())
        .collect::<Vec<_>>()
        .join(", ")
}

impl FromStr for Algo {
    type Err = AgentsError;

    /// Parses a name, case-insensitively; the error lists the valid names.
    fn from_str(s: &str) -> Result<Self> {
        Algo::ALL
            .iter()
            .copied()
            .find(|a| a.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                invalid(
                    "algo",
                    format!("{s:?}"),
                    &format!("one of {}", algo_names()),
                )
            })
    }
}

impl AlgoConfig {
    /// Overlays the (possibly partial) TOML `text` on this config: keys present in `text`
    /// replace this config's values (tables merge key by key), the rest are kept. Unknown
    /// keys and wrong types are errors; on error `self` is unchanged. For actor-critic, a
    /// `mode` in `text` that changes the form first switches the form's own settings
    /// ([`actor_critic::ActorCriticConfig::switch_mode`], as `--set mode=...` does); the
    /// other keys of `text` then apply on top.
    pub fn merge_toml(&mut self, text: &str) -> Result<()> {
        // Parse `text` alone first, so that errors point into it (not into the merge).
        let alone = self.algo().config_from_toml(text)?;
        let mut over: toml::Table = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        crate::config::canonicalize_keys(&mut over)?;
        let mut start = self.clone();
        if let (AlgoConfig::ActorCritic(c), AlgoConfig::ActorCritic(a)) = (&mut start, &alone)
            && over.contains_key("mode")
        {
            c.switch_mode(a.mode);
        }
        let mut base = start.to_table()?;
        merge_tables(&mut base, over);
        let merged = toml::to_string(&base).map_err(|e| AgentsError::Override {
            key: "config".into(),
            value: String::new(),
            message: e.to_string(),
        })?;
        *self = self.algo().config_from_toml(&merged)?;
        Ok(())
    }

    /// The value at the dotted `key` (e.g. `"num_envs"`, `"policy.hidden"`), if the
    /// config has it.
    pub fn get(&self, key: &str) -> Option<toml::Value> {
        let mut cur = toml::Value::Table(self.to_table().ok()?);
        let (first, rest) = key
            .split_once('.')
            .map_or((key, None), |(a, b)| (a, Some(b)));
        let first = crate::config::canonical_key(first);
        for part in std::iter::once(first).chain(rest.into_iter().flat_map(|r| r.split('.'))) {
            cur = cur.as_table()?.get(part)?.clone();
        }
        Some(cur)
    }

    /// Number of parallel envs, if the algorithm has a `num_envs` field.
    pub fn num_envs(&self) -> Option<u64> {
        self.get("num_envs")
            .and_then(|v| v.as_integer())
            .and_then(|n| u64::try_from(n).ok())
    }

    /// Sets `num_envs` (an error naming the key for algorithms without one).
    pub fn set_num_envs(&mut self, n: u64) -> Result<()> {
        self.set("num_envs", &n.to_string())
    }

    /// A checkpoint boundary (in updates) about every `steps` env steps (at least 1).
    pub fn updates_per(&self, steps: u64) -> u64 {
        let spu = self.steps_per_update().max(1);
        ((steps as f64 / spu as f64).round() as u64).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_errors_list_them() {
        for &a in Algo::ALL {
            assert_eq!(a.name().parse::<Algo>().unwrap(), a);
            assert_eq!(a.default_config().algo(), a);
        }
        assert_eq!("PPO".parse::<Algo>().unwrap(), Algo::Ppo);
        let e = "ddpg".parse::<Algo>().unwrap_err().to_string();
        assert!(
            e.contains("\"ddpg\"") && e.contains("ppo") && e.contains("a2c"),
            "{e}"
        );
    }

    #[test]
    fn accessors_reach_the_typed_fields() {
        let mut c = Algo::Ppo.default_config();
        c.set_env_id("Acrobot-v1");
        c.set_total_timesteps(12_345);
        c.set_num_envs(3).unwrap();
        c.set_checkpoint(7, Some("x.safetensors".into()));
        let AlgoConfig::Ppo(p) = &c else {
            panic!("not ppo")
        };
        assert_eq!(p.env_id, "Acrobot-v1");
        assert_eq!(p.total_timesteps, 12_345);
        assert_eq!(p.num_envs, 3);
        assert_eq!(p.checkpoint_every, 7);
        assert_eq!(c.num_envs(), Some(3));
        assert_eq!(c.steps_per_update(), 3 * 128);
        assert_eq!(c.checkpoint_path(), Some(Path::new("x.safetensors")));
        assert_eq!(
            c.get("policy.hidden"),
            Some(toml::Value::from(vec![64, 64]))
        );
        // 10k steps at 384 steps per update: 26 updates (9984 steps).
        assert_eq!(c.updates_per(10_000), 26);
        let a = AlgoConfig::A2c(a2c::A2cConfig::default());
        assert_eq!(a.steps_per_update(), 40);
        assert_eq!(a.updates_per(10_000), 250);
    }

    #[test]
    fn toml_round_trip_and_partial_merge() {
        for &a in Algo::ALL {
            let c = a.default_config();
            let text = c.to_toml().unwrap();
            assert_eq!(a.config_from_toml(&text).unwrap(), c);
        }
        let mut c = AlgoConfig::Ppo(ppo::PpoConfig::zoo_cartpole());
        c.merge_toml("gamma = 0.9\n[policy]\nhidden = [32]\n")
            .unwrap();
        let AlgoConfig::Ppo(p) = &c else {
            panic!("not ppo")
        };
        // Merged keys change, the rest keep the preset's values (not the defaults).
        assert_eq!(p.gamma, 0.9);
        assert_eq!(p.policy.hidden, vec![32]);
        assert_eq!(p.n_steps, 32);
        assert_eq!(p.n_epochs, 20);
        let before = c.clone();
        let e = c.merge_toml("gama = 0.9").unwrap_err().to_string();
        assert!(e.contains("gama"), "{e}");
        let e = c.merge_toml("gamma = \"high\"").unwrap_err().to_string();
        assert!(e.contains("gamma") || e.contains("float"), "{e}");
        assert_eq!(c, before);
    }

    /// One vocabulary: the new names everywhere, the old ones still accepted by `--set`,
    /// merged TOML and whole-config TOML (old config.toml files and checkpoints).
    #[test]
    fn old_key_names_are_aliases_of_the_new_ones() {
        let mut c = Algo::Ppo.default_config();
        c.set("norm_adv", "false").unwrap();
        c.set("num_steps", "16").unwrap();
        c.set("update_epochs", "3").unwrap();
        c.set("clip_coef", "0.3").unwrap();
        c.set("bootstrap_truncation", "false").unwrap();
        let AlgoConfig::Ppo(p) = &c else {
            panic!("not ppo")
        };
        assert!(!p.normalize_advantage && !p.handle_timeout_termination);
        assert_eq!((p.n_steps, p.n_epochs, p.clip_range), (16, 3, 0.3));
        let text = c.to_toml().unwrap();
        for old in ["norm_adv", "num_steps", "update_epochs", "clip_coef"] {
            assert!(!text.contains(old), "{old} in {text}");
        }
        let mut m = Algo::ActorCritic.default_config();
        m.merge_toml("num_steps = 7\nbootstrap_truncation = false\n")
            .unwrap();
        assert_eq!(m.get("n_steps"), Some(toml::Value::from(7)));
        assert_eq!(
            m.get("handle_timeout_termination"),
            Some(toml::Value::from(false))
        );
        let old = Algo::Ppo
            .config_from_toml("num_steps = 9\nnorm_adv = false\nupdate_epochs = 2\n")
            .unwrap();
        assert_eq!(old.get("n_steps"), Some(toml::Value::from(9)));
        assert_eq!(old.get("n_epochs"), Some(toml::Value::from(2)));
        // Every algorithm, every path: `--set`, merged TOML and whole-config TOML.
        for &algo in Algo::ALL {
            let have = algo.default_config().to_toml().unwrap();
            for (old, new) in crate::config::KEY_ALIASES {
                let Some(v) = algo.default_config().get(new) else {
                    continue;
                };
                let line = format!("{old} = {v}\n");
                let mut s = algo.default_config();
                s.set(old, &v.to_string()).unwrap();
                let mut m = algo.default_config();
                m.merge_toml(&line).unwrap();
                let whole = algo.config_from_toml(&line).unwrap();
                for c in [&s, &m, &whole] {
                    assert_eq!(c.get(new), Some(v.clone()), "{algo} {old}");
                    assert_eq!(c.get(old), Some(v.clone()), "get through the old name");
                }
                // Both names at once are refused, naming both.
                let both = format!("{line}{new} = {v}\n");
                let e = algo.config_from_toml(&both).unwrap_err().to_string();
                assert!(e.contains(old) && e.contains(new), "{e}");
                assert!(have.contains(new) && !have.contains(&format!("\n{old} =")));
            }
        }
        // Errors name the key as typed.
        let e = Algo::Reinforce
            .default_config()
            .set("num_steps", "3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("num_steps (n_steps)"), "{e}");
    }

    #[test]
    fn validate_and_set_forward_to_the_algorithm() {
        let mut c = Algo::A2c.default_config();
        c.set("learning_rate", "-1").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("learning_rate = -1"), "{e}");
        assert!(c.set("nope", "1").is_err());
    }
}
