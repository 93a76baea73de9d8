//! Hyperparameter presets per (algorithm, environment), like rl-baselines3-zoo's
//! `hyperparams/<algo>.yml`: one TOML file per pair, `presets/<algo>/<EnvId>.toml`, in the
//! config's own TOML form (any key may be left out: it then takes the algorithm's default).
//! `build.rs` embeds every file found there, so a new preset needs no code.
//!
//! With no preset for a pair, [`resolve`] falls back to the algorithm's defaults with the
//! env id set.

use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::error::{Result, invalid};

include!(concat!(env!("OUT_DIR"), "/presets_table.rs"));

/// One embedded preset file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Preset {
    /// The algorithm directory name (`"ppo"`, ...).
    pub algo: &'static str,
    /// The env id (the file name without `.toml`).
    pub env_id: &'static str,
    /// The file's text.
    pub text: &'static str,
}

impl Preset {
    /// The first comment line of the file (where the values come from), without `#`.
    pub fn summary(&self) -> &'static str {
        self.text
            .lines()
            .find_map(|l| l.trim().strip_prefix('#'))
            .map_or("", str::trim)
    }

    /// The preset as a config: parsed, with `env_id` forced to the file's env id.
    pub fn config(&self) -> Result<AlgoConfig> {
        let algo: Algo = self.algo.parse()?;
        let mut c = algo.config_from_toml(self.text)?;
        if c.env_id() != self.env_id {
            return Err(invalid(
                "env_id",
                format!(
                    "{:?} in presets/{}/{}.toml",
                    c.env_id(),
                    self.algo,
                    self.env_id
                ),
                "the file's env id (or no env_id key)",
            ));
        }
        c.set_env_id(self.env_id);
        Ok(c)
    }
}

/// Every embedded preset, sorted by algorithm then env id.
pub fn list() -> Vec<Preset> {
    EMBEDDED
        .iter()
        .map(|&(algo, env_id, text)| Preset { algo, env_id, text })
        .collect()
}

/// The preset for `(algo, env_id)`, if one ships.
pub fn find(algo: Algo, env_id: &str) -> Option<Preset> {
    list()
        .into_iter()
        .find(|p| p.algo == algo.name() && p.env_id == env_id)
}

/// Where a resolved config came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// An embedded preset file.
    Preset(Preset),
    /// The algorithm's defaults (no preset for the pair).
    Defaults,
}

/// The starting config of `algo` on `env_id`: its preset if one ships, otherwise the
/// algorithm's defaults with `env_id` set.
pub fn resolve(algo: Algo, env_id: &str) -> Result<(AlgoConfig, Source)> {
    match find(algo, env_id) {
        Some(p) => Ok((p.config()?, Source::Preset(p))),
        None => {
            let mut c = algo.default_config();
            c.set_env_id(env_id);
            Ok((c, Source::Defaults))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_agents::{a2c, ppo};

    #[test]
    fn every_preset_parses_validates_and_names_its_env() {
        let all = list();
        assert!(all.len() >= 2, "{all:?}");
        for p in &all {
            let c = p
                .config()
                .unwrap_or_else(|e| panic!("presets/{}/{}.toml: {e}", p.algo, p.env_id));
            c.validate()
                .unwrap_or_else(|e| panic!("presets/{}/{}.toml: {e}", p.algo, p.env_id));
            assert_eq!(c.env_id(), p.env_id);
            assert!(
                rlforge_envs::registry::spec(p.env_id).is_ok(),
                "{} is not registered",
                p.env_id
            );
            assert!(!p.summary().is_empty(), "{p:?} has no header comment");
        }
    }

    #[test]
    fn cartpole_presets_are_the_zoo_settings() {
        let (c, src) = resolve(Algo::Ppo, "CartPole-v1").unwrap();
        assert!(matches!(src, Source::Preset(_)));
        assert_eq!(c, AlgoConfig::Ppo(ppo::PpoConfig::zoo_cartpole()));
        let (c, _) = resolve(Algo::A2c, "CartPole-v1").unwrap();
        assert_eq!(c, AlgoConfig::A2c(a2c::A2cConfig::zoo_cartpole()));
    }

    /// The actor-critic preset is the configuration the ignored 5-seed measurement runs
    /// (`ActorCriticConfig::default()`, batch); switching its form through `set` or a
    /// merged file gives the online form's settings, not the batch ones stepping online.
    #[test]
    fn actor_critic_preset_is_the_measured_batch_form_and_switches_to_online() {
        use rlforge_agents::actor_critic::{ActorCriticConfig, Mode};
        let (c, src) = resolve(Algo::ActorCritic, "CartPole-v1").unwrap();
        assert!(matches!(src, Source::Preset(p) if p.algo == "actor_critic"));
        assert_eq!(c, AlgoConfig::ActorCritic(ActorCriticConfig::default()));
        let online = AlgoConfig::ActorCritic(ActorCriticConfig::online());
        let mut by_set = c.clone();
        by_set.set("mode", "online").unwrap();
        assert_eq!(by_set, online);
        let mut by_file = c.clone();
        by_file.merge_toml("mode = \"online\"\n").unwrap();
        assert_eq!(by_file, online);
        // Keys given with the switch (or after it) win; a no-op switch changes nothing.
        let mut four = c.clone();
        four.merge_toml("mode = \"online\"\nnum_envs = 4\n")
            .unwrap();
        four.set("mode", "online").unwrap();
        four.set("critic_learning_rate", "3e-3").unwrap();
        let AlgoConfig::ActorCritic(f) = &four else {
            panic!("not actor_critic")
        };
        assert_eq!((f.mode, f.num_envs, f.n_steps), (Mode::Online, 4, 500));
        assert_eq!((f.learning_rate, f.critic_learning_rate), (1e-4, 3e-3));
        assert_eq!(f.max_grad_norm, None);
        four.validate().unwrap();
        // And back: the batch form again.
        let mut back = online.clone();
        back.set("mode", "batch").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn missing_presets_fall_back_to_defaults_with_the_env_set() {
        let (c, src) = resolve(Algo::A2c, "MountainCar-v0").unwrap();
        assert_eq!(src, Source::Defaults);
        let want = a2c::A2cConfig {
            env_id: "MountainCar-v0".into(),
            ..a2c::A2cConfig::default()
        };
        assert_eq!(c, AlgoConfig::A2c(want));
    }
}
