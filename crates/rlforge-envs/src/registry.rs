//! The environment registry (Gymnasium's `gymnasium.make` / `gymnasium.envs.registry`):
//! versioned ids, [`EnvSpec`]s with time limits and reward thresholds, [`make`] for a boxed
//! env and [`make_typed`] for the concrete, monomorphisable type.
//!
//! `make` wraps like Gymnasium (`TimeLimit(OrderEnforcing(env))`), except that
//! `OrderEnforcing` goes outside `TimeLimit` so that stepping a truncated episode is also
//! caught. Unknown ids get an error listing the registered ids, with a "did you mean" for a
//! near-miss name or a wrong version.
//!
//! # Ids beyond Gymnasium's
//! * `LectureGrid-v0`: the lecture's 3x4 grid world (preset `lecture-3x4` of
//!   `rlforge_mdp::grid`: diamond +1, fire -1, -0.01 a move, 80% intended move), and
//!   `RussellNorvig4x3-v0`: AIMA's 4x3 world (preset `russell-norvig-4x3`, -0.04 a move,
//!   80% intended, 10% each perpendicular). Both have one-hot observations
//!   (`Box(0, 1, (12,))`, keyword `encoding` = `"one_hot"`, `"index"`, `"coords"` or
//!   `"coords_multi_discrete"`) and a 100-step time limit, so agents can train on them by id.
//! * `CartPoleNoVel-v1`: CartPole-v1 with the velocities masked.
//!
//! # Taxi options
//! `Taxi-v4` takes Gymnasium 1.4's `is_rainy`, `rainy_probability`, `fickle_passenger` and
//! `fickle_probability` ([`TaxiOptions`]); `Taxi-v3` takes
//! none (Gymnasium 1.2's v3 options had the bugs v4 fixed).

use std::collections::BTreeMap;
use std::fmt;

use rlforge_core::Env;
use rlforge_core::wrappers::{OrderEnforcing, TimeLimit};

use crate::acrobot::{Acrobot, AcrobotDynamicsVariant, AcrobotParams};
use crate::cartpole::{CartPole, CartPoleParams};
use crate::error::EnvsError;
use crate::mountain_car::{MountainCar, MountainCarParams};
use crate::mountain_car_continuous::{MountainCarContinuous, MountainCarContinuousParams};
use crate::partial::MaskVelocity;
use crate::pendulum::{Pendulum, PendulumParams};
use crate::toy_text::{MdpEnv, ObsEncoding, TaxiOptions};

/// Which constructor an id uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EnvKind {
    /// [`CartPole`].
    CartPole,
    /// [`MountainCar`].
    MountainCar,
    /// [`MountainCarContinuous`].
    MountainCarContinuous,
    /// [`Acrobot`].
    Acrobot,
    /// [`Pendulum`].
    Pendulum,
    /// [`MaskVelocity`]`<`[`CartPole`]`>`: CartPole with the velocities zeroed.
    CartPoleNoVel,
    /// [`MdpEnv::frozen_lake`].
    FrozenLake,
    /// [`MdpEnv::cliff_walking`].
    CliffWalking,
    /// [`MdpEnv::taxi`] (v3) or [`MdpEnv::taxi_with`] (v4).
    Taxi,
    /// [`MdpEnv::grid_preset`]: a tabular grid world of `rlforge_mdp::grid`.
    GridPreset,
}

/// A registered environment (Gymnasium's `EnvSpec`).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    /// Full versioned id, e.g. `"CartPole-v1"`.
    pub id: &'static str,
    /// Name part of the id, e.g. `"CartPole"`.
    pub name: &'static str,
    /// Version number, e.g. 1.
    pub version: u32,
    /// The constructor.
    pub kind: EnvKind,
    /// Steps after which `make` truncates episodes (`TimeLimit`), if any.
    pub max_episode_steps: Option<u64>,
    /// Average return over 100 episodes at which the task counts as solved, if any.
    pub reward_threshold: Option<f64>,
    /// Whether the env is stochastic given the seed (none of these are).
    pub nondeterministic: bool,
    /// Keywords accepted in [`MakeOptions::kwargs`].
    pub kwargs: &'static [&'static str],
    /// One-line description.
    pub description: &'static str,
}

impl fmt::Display for EnvSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.id)?;
        if let Some(n) = self.max_episode_steps {
            write!(f, " (max_episode_steps={n}")?;
            if let Some(r) = self.reward_threshold {
                write!(f, ", reward_threshold={r}")?;
            }
            write!(f, ")")?;
        }
        Ok(())
    }
}

impl EnvSpec {
    /// Frames per second at which a viewer should show this env's renders (Gymnasium's
    /// `metadata["render_fps"]` of the same env: 50 for CartPole, 30 for MountainCar,
    /// MountainCarContinuous and Pendulum, 15 for Acrobot, 4 for the toy-text suite).
    pub fn render_fps(&self) -> u32 {
        match self.kind {
            EnvKind::CartPole | EnvKind::CartPoleNoVel => 50,
            EnvKind::MountainCar | EnvKind::MountainCarContinuous | EnvKind::Pendulum => 30,
            EnvKind::Acrobot => 15,
            EnvKind::FrozenLake | EnvKind::CliffWalking | EnvKind::Taxi | EnvKind::GridPreset => 4,
        }
    }
}

const REGISTRY: &[EnvSpec] = &[
    EnvSpec {
        id: "CartPole-v0",
        name: "CartPole",
        version: 0,
        kind: EnvKind::CartPole,
        max_episode_steps: Some(200),
        reward_threshold: Some(195.0),
        nondeterministic: false,
        kwargs: &["sutton_barto_reward"],
        description: "balance a pole on a cart (200-step episodes)",
    },
    EnvSpec {
        id: "CartPole-v1",
        name: "CartPole",
        version: 1,
        kind: EnvKind::CartPole,
        max_episode_steps: Some(500),
        reward_threshold: Some(475.0),
        nondeterministic: false,
        kwargs: &["sutton_barto_reward"],
        description: "balance a pole on a cart",
    },
    EnvSpec {
        id: "MountainCar-v0",
        name: "MountainCar",
        version: 0,
        kind: EnvKind::MountainCar,
        max_episode_steps: Some(200),
        reward_threshold: Some(-110.0),
        nondeterministic: false,
        kwargs: &["goal_velocity"],
        description: "drive an underpowered car up a hill (3 discrete actions)",
    },
    EnvSpec {
        id: "MountainCarContinuous-v0",
        name: "MountainCarContinuous",
        version: 0,
        kind: EnvKind::MountainCarContinuous,
        max_episode_steps: Some(999),
        reward_threshold: Some(90.0),
        nondeterministic: false,
        kwargs: &["goal_velocity"],
        description: "drive an underpowered car up a hill (continuous force)",
    },
    EnvSpec {
        id: "Acrobot-v1",
        name: "Acrobot",
        version: 1,
        kind: EnvKind::Acrobot,
        max_episode_steps: Some(500),
        reward_threshold: Some(-100.0),
        nondeterministic: false,
        kwargs: &["book_or_nips"],
        description: "swing a two-link arm's tip above a line",
    },
    EnvSpec {
        id: "Pendulum-v1",
        name: "Pendulum",
        version: 1,
        kind: EnvKind::Pendulum,
        max_episode_steps: Some(200),
        reward_threshold: None,
        nondeterministic: false,
        kwargs: &["g"],
        description: "swing a pendulum up and keep it upright",
    },
    EnvSpec {
        id: "CartPoleNoVel-v1",
        name: "CartPoleNoVel",
        version: 1,
        kind: EnvKind::CartPoleNoVel,
        max_episode_steps: Some(500),
        reward_threshold: Some(475.0),
        nondeterministic: false,
        kwargs: &["sutton_barto_reward"],
        description: "CartPole-v1 with the velocities (obs 1 and 3) zeroed: partially observed",
    },
    EnvSpec {
        id: "FrozenLake-v1",
        name: "FrozenLake",
        version: 1,
        kind: EnvKind::FrozenLake,
        max_episode_steps: Some(100),
        reward_threshold: Some(0.70),
        nondeterministic: false,
        kwargs: &["map_name", "is_slippery"],
        description: "cross a frozen lake to the goal without falling into a hole (4x4)",
    },
    EnvSpec {
        id: "FrozenLake8x8-v1",
        name: "FrozenLake8x8",
        version: 1,
        kind: EnvKind::FrozenLake,
        max_episode_steps: Some(200),
        reward_threshold: Some(0.85),
        nondeterministic: false,
        kwargs: &["map_name", "is_slippery"],
        description: "cross a frozen lake to the goal without falling into a hole (8x8)",
    },
    EnvSpec {
        id: "CliffWalking-v1",
        name: "CliffWalking",
        version: 1,
        kind: EnvKind::CliffWalking,
        max_episode_steps: None,
        reward_threshold: None,
        nondeterministic: false,
        kwargs: &["is_slippery"],
        description: "walk along a cliff to the goal; the cliff costs -100 and sends you back",
    },
    EnvSpec {
        id: "CliffWalkingSlippery-v1",
        name: "CliffWalkingSlippery",
        version: 1,
        kind: EnvKind::CliffWalking,
        max_episode_steps: None,
        reward_threshold: None,
        nondeterministic: false,
        kwargs: &["is_slippery"],
        description: "CliffWalking-v1 with slippery moves (is_slippery=True)",
    },
    EnvSpec {
        id: "Taxi-v3",
        name: "Taxi",
        version: 3,
        kind: EnvKind::Taxi,
        max_episode_steps: Some(200),
        reward_threshold: Some(8.0),
        nondeterministic: false,
        kwargs: &[],
        description: "pick up a passenger and drop them at their destination (500 states; \
                      options: see Taxi-v4)",
    },
    EnvSpec {
        id: "Taxi-v4",
        name: "Taxi",
        version: 4,
        kind: EnvKind::Taxi,
        max_episode_steps: Some(200),
        reward_threshold: Some(8.0),
        nondeterministic: false,
        kwargs: &[
            "is_rainy",
            "rainy_probability",
            "fickle_passenger",
            "fickle_probability",
        ],
        description: "Taxi-v3 with Gymnasium 1.4's rainy moves and fickle passenger options",
    },
    EnvSpec {
        id: "LectureGrid-v0",
        name: "LectureGrid",
        version: 0,
        kind: EnvKind::GridPreset,
        max_episode_steps: Some(100),
        reward_threshold: None,
        nondeterministic: false,
        kwargs: &["encoding"],
        description: "the lecture's 3x4 grid world (diamond +1, fire -1), one-hot observations",
    },
    EnvSpec {
        id: "RussellNorvig4x3-v0",
        name: "RussellNorvig4x3",
        version: 0,
        kind: EnvKind::GridPreset,
        max_episode_steps: Some(100),
        reward_threshold: None,
        nondeterministic: false,
        kwargs: &["encoding"],
        description: "Russell & Norvig's 4x3 grid world (AIMA Fig. 17.1), one-hot observations",
    },
];

/// The `rlforge_mdp::grid` preset behind a [`EnvKind::GridPreset`] spec name.
fn grid_preset_of(name: &str) -> Option<&'static str> {
    match name {
        "LectureGrid" => Some("lecture-3x4"),
        "RussellNorvig4x3" => Some("russell-norvig-4x3"),
        _ => None,
    }
}

/// Every registered spec, in registration order (for `rlforge list`).
pub fn list() -> &'static [EnvSpec] {
    REGISTRY
}

/// A keyword value for [`MakeOptions::kwargs`].
#[derive(Clone, Debug, PartialEq)]
pub enum KwargValue {
    /// A flag.
    Bool(bool),
    /// A number.
    Float(f64),
    /// Text.
    Text(String),
}

impl KwargValue {
    /// Parses command-line text: `true`/`false`, a number, otherwise text.
    pub fn parse(s: &str) -> Self {
        match s {
            "true" | "True" => KwargValue::Bool(true),
            "false" | "False" => KwargValue::Bool(false),
            _ => s
                .parse::<f64>()
                .map(KwargValue::Float)
                .unwrap_or_else(|_| KwargValue::Text(s.to_owned())),
        }
    }
}

impl fmt::Display for KwargValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KwargValue::Bool(b) => write!(f, "{b}"),
            KwargValue::Float(x) => write!(f, "{x}"),
            KwargValue::Text(t) => write!(f, "{t:?}"),
        }
    }
}

/// Options of [`make`] (Gymnasium's `make(id, max_episode_steps=..., **kwargs)`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MakeOptions {
    /// Overrides the spec's time limit (must be >= 1).
    pub max_episode_steps: Option<u64>,
    /// Builds without the `TimeLimit` wrapper.
    pub disable_time_limit: bool,
    /// Builds without the `OrderEnforcing` wrapper.
    pub disable_order_enforcing: bool,
    /// Env keywords (see [`EnvSpec::kwargs`]), e.g. `g = 9.81` for Pendulum.
    pub kwargs: BTreeMap<String, KwargValue>,
}

impl MakeOptions {
    /// Adds one keyword.
    pub fn kwarg(mut self, key: &str, value: KwargValue) -> Self {
        self.kwargs.insert(key.to_owned(), value);
        self
    }
}

/// The spec of `id`, or an error listing the registered ids (with a suggestion).
pub fn spec(id: &str) -> Result<&'static EnvSpec, EnvsError> {
    if let Some(s) = REGISTRY.iter().find(|s| s.id == id) {
        return Ok(s);
    }
    let available = REGISTRY.iter().map(|s| s.id).collect::<Vec<_>>().join(", ");
    let Some((name, version)) = split_id(id) else {
        // No `-vN`: suggest the latest version of a matching name.
        let suggestion = closest_name(id)
            .and_then(latest)
            .map(|s| format!("; did you mean `{}`?", s.id))
            .unwrap_or_default();
        return Err(EnvsError::MalformedId {
            id: id.to_owned(),
            suggestion,
        });
    };
    if let Some(latest_spec) = latest(name) {
        let versions = REGISTRY
            .iter()
            .filter(|s| s.name == name)
            .map(|s| format!("v{}", s.version))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(EnvsError::UnknownVersion {
            name: name.to_owned(),
            version,
            suggestion: latest_spec.id.to_owned(),
            versions,
        });
    }
    let suggestion = closest_name(name)
        .map(|n| {
            let with_version = REGISTRY
                .iter()
                .find(|s| s.name == n && s.version == version)
                .or_else(|| latest(n));
            match with_version {
                Some(s) => format!("; did you mean `{}`?", s.id),
                None => format!("; did you mean `{n}`?"),
            }
        })
        .unwrap_or_default();
    Err(EnvsError::UnknownId {
        id: id.to_owned(),
        suggestion,
        available,
    })
}

/// `"Name-v3"` to `("Name", 3)`.
fn split_id(id: &str) -> Option<(&str, u32)> {
    let (name, v) = id.rsplit_once("-v")?;
    if name.is_empty() || v.is_empty() || !v.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((name, v.parse().ok()?))
}

fn latest(name: &str) -> Option<&'static EnvSpec> {
    REGISTRY
        .iter()
        .filter(|s| s.name == name)
        .max_by_key(|s| s.version)
}

/// The registered name closest to `name`: equal ignoring case, or within a small edit
/// distance (Gymnasium uses `difflib.get_close_matches`).
fn closest_name(name: &str) -> Option<&'static str> {
    let lower = name.to_ascii_lowercase();
    let mut best: Option<(usize, &'static str)> = None;
    for s in REGISTRY {
        let cand = s.name.to_ascii_lowercase();
        let d = if cand == lower {
            0
        } else {
            1 + edit_distance(&lower, &cand)
        };
        let limit = 1 + (s.name.len() / 3).max(2);
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, s.name));
        }
    }
    best.map(|(_, n)| n)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// A concrete env type that the registry can build from keywords.
pub trait RegisteredEnv: Env + Sized + 'static {
    /// The constructor kind this type implements.
    const KIND: EnvKind;

    /// Whether specs of `kind` build this type (`kind == KIND` unless a type serves several).
    fn builds_kind(kind: EnvKind) -> bool {
        kind == Self::KIND
    }

    /// Builds the env for `spec` from its keywords (already checked to be accepted ones).
    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError>;
}

fn bool_kwarg(
    spec: &EnvSpec,
    kwargs: &BTreeMap<String, KwargValue>,
    key: &str,
    default: bool,
) -> Result<bool, EnvsError> {
    match kwargs.get(key) {
        None => Ok(default),
        Some(KwargValue::Bool(b)) => Ok(*b),
        Some(other) => Err(invalid_kwarg(spec, key, other, "true or false")),
    }
}

fn f64_kwarg(
    spec: &EnvSpec,
    kwargs: &BTreeMap<String, KwargValue>,
    key: &str,
    default: f64,
) -> Result<f64, EnvsError> {
    match kwargs.get(key) {
        None => Ok(default),
        Some(KwargValue::Float(x)) if x.is_finite() => Ok(*x),
        Some(other) => Err(invalid_kwarg(spec, key, other, "a finite number")),
    }
}

fn invalid_kwarg(spec: &EnvSpec, key: &str, value: &KwargValue, expected: &str) -> EnvsError {
    EnvsError::InvalidParam {
        id: spec.id.to_owned(),
        field: key.to_owned(),
        value: value.to_string(),
        expected: expected.to_owned(),
    }
}

impl RegisteredEnv for CartPole {
    const KIND: EnvKind = EnvKind::CartPole;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        CartPole::with_params(CartPoleParams {
            sutton_barto_reward: bool_kwarg(spec, kwargs, "sutton_barto_reward", false)?,
            ..CartPoleParams::default()
        })
    }
}

impl RegisteredEnv for MountainCar {
    const KIND: EnvKind = EnvKind::MountainCar;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        MountainCar::with_params(MountainCarParams {
            goal_velocity: f64_kwarg(spec, kwargs, "goal_velocity", 0.0)?,
            ..MountainCarParams::default()
        })
    }
}

impl RegisteredEnv for MountainCarContinuous {
    const KIND: EnvKind = EnvKind::MountainCarContinuous;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        MountainCarContinuous::with_params(MountainCarContinuousParams {
            goal_velocity: f64_kwarg(spec, kwargs, "goal_velocity", 0.0)?,
            ..MountainCarContinuousParams::default()
        })
    }
}

impl RegisteredEnv for Acrobot {
    const KIND: EnvKind = EnvKind::Acrobot;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        let variant = match kwargs.get("book_or_nips") {
            None => AcrobotDynamicsVariant::Book,
            Some(KwargValue::Text(t)) if t == "book" => AcrobotDynamicsVariant::Book,
            Some(KwargValue::Text(t)) if t == "nips" => AcrobotDynamicsVariant::Nips,
            Some(other) => {
                return Err(invalid_kwarg(
                    spec,
                    "book_or_nips",
                    other,
                    "\"book\" or \"nips\"",
                ));
            }
        };
        Acrobot::with_params(AcrobotParams {
            variant,
            ..AcrobotParams::default()
        })
    }
}

impl RegisteredEnv for Pendulum {
    const KIND: EnvKind = EnvKind::Pendulum;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        Pendulum::with_params(PendulumParams {
            g: f64_kwarg(spec, kwargs, "g", 10.0)?,
            ..PendulumParams::default()
        })
    }
}

impl RegisteredEnv for MaskVelocity<CartPole> {
    const KIND: EnvKind = EnvKind::CartPoleNoVel;

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        MaskVelocity::cartpole(CartPole::from_kwargs(spec, kwargs)?)
    }
}

impl RegisteredEnv for MdpEnv {
    const KIND: EnvKind = EnvKind::FrozenLake;

    fn builds_kind(kind: EnvKind) -> bool {
        matches!(
            kind,
            EnvKind::FrozenLake | EnvKind::CliffWalking | EnvKind::Taxi | EnvKind::GridPreset
        )
    }

    fn from_kwargs(
        spec: &EnvSpec,
        kwargs: &BTreeMap<String, KwargValue>,
    ) -> Result<Self, EnvsError> {
        match spec.kind {
            EnvKind::FrozenLake => {
                let default_map = if spec.name == "FrozenLake8x8" {
                    "8x8"
                } else {
                    "4x4"
                };
                let map = match kwargs.get("map_name") {
                    None => default_map.to_owned(),
                    Some(KwargValue::Text(t)) if t == "4x4" || t == "8x8" => t.clone(),
                    Some(other) => {
                        return Err(invalid_kwarg(spec, "map_name", other, "\"4x4\" or \"8x8\""));
                    }
                };
                MdpEnv::frozen_lake(&map, bool_kwarg(spec, kwargs, "is_slippery", true)?)
            }
            EnvKind::CliffWalking => {
                let default = spec.name == "CliffWalkingSlippery";
                MdpEnv::cliff_walking(bool_kwarg(spec, kwargs, "is_slippery", default)?)
            }
            EnvKind::Taxi if spec.version >= 4 => {
                let d = TaxiOptions::default();
                MdpEnv::taxi_with(TaxiOptions {
                    is_rainy: bool_kwarg(spec, kwargs, "is_rainy", d.is_rainy)?,
                    rainy_probability: f64_kwarg(
                        spec,
                        kwargs,
                        "rainy_probability",
                        d.rainy_probability,
                    )?,
                    fickle_passenger: bool_kwarg(
                        spec,
                        kwargs,
                        "fickle_passenger",
                        d.fickle_passenger,
                    )?,
                    fickle_probability: f64_kwarg(
                        spec,
                        kwargs,
                        "fickle_probability",
                        d.fickle_probability,
                    )?,
                })
            }
            EnvKind::Taxi => MdpEnv::taxi(),
            EnvKind::GridPreset => {
                let encoding = match kwargs.get("encoding") {
                    None => ObsEncoding::OneHot,
                    Some(KwargValue::Text(t)) if t == "one_hot" => ObsEncoding::OneHot,
                    Some(KwargValue::Text(t)) if t == "index" => ObsEncoding::Index,
                    Some(KwargValue::Text(t)) if t == "coords" => ObsEncoding::CoordsBox,
                    Some(KwargValue::Text(t)) if t == "coords_multi_discrete" => {
                        ObsEncoding::CoordsMultiDiscrete
                    }
                    Some(other) => {
                        return Err(invalid_kwarg(
                            spec,
                            "encoding",
                            other,
                            "\"one_hot\", \"index\", \"coords\" or \"coords_multi_discrete\"",
                        ));
                    }
                };
                let preset = grid_preset_of(spec.name).ok_or_else(|| EnvsError::InvalidParam {
                    id: spec.id.to_owned(),
                    field: "preset".to_owned(),
                    value: spec.name.to_owned(),
                    expected: "a registered grid preset".to_owned(),
                })?;
                MdpEnv::grid_preset(preset, encoding)
            }
            other => Err(EnvsError::WrongType {
                id: spec.id.to_owned(),
                expected: std::any::type_name::<MdpEnv>(),
                found: kind_name(other),
            }),
        }
    }
}

fn check_kwargs(spec: &EnvSpec, options: &MakeOptions) -> Result<(), EnvsError> {
    for key in options.kwargs.keys() {
        if !spec.kwargs.contains(&key.as_str()) {
            let accepted = if spec.kwargs.is_empty() {
                "none".to_owned()
            } else {
                spec.kwargs.join(", ")
            };
            return Err(EnvsError::UnknownKwarg {
                id: spec.id.to_owned(),
                key: key.clone(),
                accepted,
            });
        }
    }
    Ok(())
}

fn time_limit(spec: &EnvSpec, options: &MakeOptions) -> Result<Option<u64>, EnvsError> {
    match options.max_episode_steps {
        Some(0) => Err(EnvsError::InvalidParam {
            id: spec.id.to_owned(),
            field: "max_episode_steps".to_owned(),
            value: "0".to_owned(),
            expected: "at least 1".to_owned(),
        }),
        Some(n) => Ok(Some(n)),
        None => Ok(spec.max_episode_steps),
    }
}

/// Builds the concrete env type `E` registered as `id`, wrapped in its `TimeLimit` (no
/// `OrderEnforcing`: vector envs and agents that reset on every end use this hot path).
///
/// Errors if `id` is unknown, is not an `E`, has no time limit, or a keyword is invalid.
pub fn make_typed<E: RegisteredEnv>(
    id: &str,
    options: &MakeOptions,
) -> Result<TimeLimit<E>, EnvsError> {
    let spec = spec(id)?;
    if !E::builds_kind(spec.kind) {
        return Err(EnvsError::WrongType {
            id: id.to_owned(),
            expected: std::any::type_name::<E>(),
            found: kind_name(spec.kind),
        });
    }
    check_kwargs(spec, options)?;
    let env = E::from_kwargs(spec, &options.kwargs)?;
    let steps = time_limit(spec, options)?.ok_or_else(|| EnvsError::InvalidParam {
        id: id.to_owned(),
        field: "max_episode_steps".to_owned(),
        value: "none".to_owned(),
        expected: "a time limit (the spec has none; pass max_episode_steps)".to_owned(),
    })?;
    Ok(TimeLimit::new(env, steps)?)
}

fn kind_name(kind: EnvKind) -> &'static str {
    match kind {
        EnvKind::CartPole => std::any::type_name::<CartPole>(),
        EnvKind::MountainCar => std::any::type_name::<MountainCar>(),
        EnvKind::MountainCarContinuous => std::any::type_name::<MountainCarContinuous>(),
        EnvKind::Acrobot => std::any::type_name::<Acrobot>(),
        EnvKind::Pendulum => std::any::type_name::<Pendulum>(),
        EnvKind::CartPoleNoVel => std::any::type_name::<MaskVelocity<CartPole>>(),
        EnvKind::FrozenLake | EnvKind::CliffWalking | EnvKind::Taxi | EnvKind::GridPreset => {
            std::any::type_name::<MdpEnv>()
        }
    }
}

fn wrap<E: Env + 'static>(
    env: E,
    steps: Option<u64>,
    options: &MakeOptions,
) -> Result<Box<dyn Env>, EnvsError> {
    let steps = if options.disable_time_limit {
        None
    } else {
        steps
    };
    Ok(match (steps, options.disable_order_enforcing) {
        (Some(n), false) => Box::new(OrderEnforcing::new(TimeLimit::new(env, n)?)),
        (Some(n), true) => Box::new(TimeLimit::new(env, n)?),
        (None, false) => Box::new(OrderEnforcing::new(env)),
        (None, true) => Box::new(env),
    })
}

fn build<E: RegisteredEnv>(
    spec: &EnvSpec,
    options: &MakeOptions,
) -> Result<Box<dyn Env>, EnvsError> {
    let env = E::from_kwargs(spec, &options.kwargs)?;
    wrap(env, time_limit(spec, options)?, options)
}

/// Builds the env registered as `id` (Gymnasium's `gymnasium.make`), wrapped in
/// `OrderEnforcing(TimeLimit(env))` unless `options` disable them.
///
/// ```
/// use rlforge_envs::registry::{make, MakeOptions};
/// let mut env = make("CartPole-v1", &MakeOptions::default()).unwrap();
/// let (obs, _) = env.reset(Some(42)).unwrap();
/// assert_eq!(obs.len(), 4);
/// let Err(err) = make("CartPole-v9", &MakeOptions::default()) else { unreachable!() };
/// assert!(err.to_string().contains("did you mean `CartPole-v1`"));
/// ```
pub fn make(id: &str, options: &MakeOptions) -> Result<Box<dyn Env>, EnvsError> {
    let spec = spec(id)?;
    check_kwargs(spec, options)?;
    match spec.kind {
        EnvKind::CartPole => build::<CartPole>(spec, options),
        EnvKind::MountainCar => build::<MountainCar>(spec, options),
        EnvKind::MountainCarContinuous => build::<MountainCarContinuous>(spec, options),
        EnvKind::Acrobot => build::<Acrobot>(spec, options),
        EnvKind::Pendulum => build::<Pendulum>(spec, options),
        EnvKind::CartPoleNoVel => build::<MaskVelocity<CartPole>>(spec, options),
        EnvKind::FrozenLake | EnvKind::CliffWalking | EnvKind::Taxi | EnvKind::GridPreset => {
            build::<MdpEnv>(spec, options)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_core::{ActionRef, Status};

    #[test]
    fn ids_are_unique_and_well_formed() {
        for (i, s) in REGISTRY.iter().enumerate() {
            assert_eq!(split_id(s.id), Some((s.name, s.version)), "{}", s.id);
            assert!(
                REGISTRY[..i].iter().all(|o| o.id != s.id),
                "duplicate {}",
                s.id
            );
        }
    }

    #[test]
    fn specs_match_gymnasium_registry() {
        let want = [
            ("CartPole-v1", Some(500), Some(475.0)),
            ("CartPole-v0", Some(200), Some(195.0)),
            ("MountainCar-v0", Some(200), Some(-110.0)),
            ("MountainCarContinuous-v0", Some(999), Some(90.0)),
            ("Acrobot-v1", Some(500), Some(-100.0)),
            ("Pendulum-v1", Some(200), None),
            ("FrozenLake-v1", Some(100), Some(0.70)),
            ("FrozenLake8x8-v1", Some(200), Some(0.85)),
            ("CliffWalking-v1", None, None),
            ("CliffWalkingSlippery-v1", None, None),
            ("Taxi-v3", Some(200), Some(8.0)),
            ("Taxi-v4", Some(200), Some(8.0)),
        ];
        for (id, steps, thr) in want {
            let s = spec(id).unwrap();
            assert_eq!(s.max_episode_steps, steps, "{id}");
            assert_eq!(s.reward_threshold, thr, "{id}");
        }
    }

    #[test]
    fn render_fps_match_gymnasium_metadata() {
        for (id, fps) in [
            ("CartPole-v1", 50),
            ("MountainCar-v0", 30),
            ("MountainCarContinuous-v0", 30),
            ("Acrobot-v1", 15),
            ("Pendulum-v1", 30),
            ("FrozenLake-v1", 4),
            ("CliffWalking-v1", 4),
            ("Taxi-v3", 4),
        ] {
            assert_eq!(spec(id).unwrap().render_fps(), fps, "{id}");
        }
    }

    #[test]
    fn wrong_version_suggests_latest() {
        let e = spec("CartPole-v7").unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(e, EnvsError::UnknownVersion { version: 7, .. }),
            "{msg}"
        );
        assert!(msg.contains("did you mean `CartPole-v1`"), "{msg}");
        assert!(msg.contains("v0, v1"), "{msg}");
    }

    #[test]
    fn near_miss_name_suggests_and_lists() {
        let msg = spec("Cartpole-v1").unwrap_err().to_string();
        assert!(msg.contains("did you mean `CartPole-v1`"), "{msg}");
        assert!(msg.contains("Pendulum-v1"), "{msg}");
        let msg = spec("Acrobat-v1").unwrap_err().to_string();
        assert!(msg.contains("did you mean `Acrobot-v1`"), "{msg}");
        let msg = spec("Humanoid-v4").unwrap_err().to_string();
        assert!(!msg.contains("did you mean"), "{msg}");
        assert!(msg.contains("MountainCar-v0"), "{msg}");
        let msg = spec("Pendulum").unwrap_err().to_string();
        assert!(msg.contains("did you mean `Pendulum-v1`"), "{msg}");
    }

    #[test]
    fn kwargs_are_checked() {
        let bad = MakeOptions::default().kwarg("gravity", KwargValue::Float(1.0));
        assert!(matches!(
            make("Pendulum-v1", &bad),
            Err(EnvsError::UnknownKwarg { .. })
        ));
        let bad = MakeOptions::default().kwarg("g", KwargValue::Text("x".into()));
        assert!(matches!(
            make("Pendulum-v1", &bad),
            Err(EnvsError::InvalidParam { .. })
        ));
        let ok = MakeOptions::default().kwarg("g", KwargValue::parse("9.81"));
        let env = make_typed::<Pendulum>("Pendulum-v1", &ok).unwrap();
        assert_eq!(env.inner().dynamics.params.g, 9.81);
        let nips = MakeOptions::default().kwarg("book_or_nips", KwargValue::parse("nips"));
        let env = make_typed::<Acrobot>("Acrobot-v1", &nips).unwrap();
        assert_eq!(
            env.inner().dynamics.params.variant,
            AcrobotDynamicsVariant::Nips
        );
    }

    #[test]
    fn make_typed_checks_the_type() {
        let e = make_typed::<CartPole>("Pendulum-v1", &MakeOptions::default()).unwrap_err();
        assert!(matches!(e, EnvsError::WrongType { .. }), "{e}");
        let env = make_typed::<CartPole>("CartPole-v0", &MakeOptions::default()).unwrap();
        assert_eq!(env.max_episode_steps(), 200);
    }

    #[test]
    fn make_truncates_and_enforces_order() {
        let opts = MakeOptions {
            max_episode_steps: Some(3),
            ..MakeOptions::default()
        };
        let mut env = make("Pendulum-v1", &opts).unwrap();
        assert!(
            env.step(ActionRef::Continuous(&[0.0])).is_err(),
            "step before reset"
        );
        env.reset(Some(1)).unwrap();
        let mut statuses = Vec::new();
        for _ in 0..3 {
            statuses.push(env.step(ActionRef::Continuous(&[0.0])).unwrap().status);
        }
        assert_eq!(
            statuses,
            [Status::Running, Status::Running, Status::Truncated]
        );
        assert!(
            env.step(ActionRef::Continuous(&[0.0])).is_err(),
            "step after truncation"
        );
        let zero = MakeOptions {
            max_episode_steps: Some(0),
            ..MakeOptions::default()
        };
        assert!(make("Pendulum-v1", &zero).is_err());
    }

    #[test]
    fn grid_presets_build_by_id_with_one_hot_observations() {
        // 3x4 cells, one a wall: 11 states.
        for (id, states) in [("LectureGrid-v0", 11), ("RussellNorvig4x3-v0", 11)] {
            let env = make_typed::<MdpEnv>(id, &MakeOptions::default()).unwrap();
            assert_eq!(env.max_episode_steps(), 100, "{id}");
            assert_eq!(env.inner().encoding(), ObsEncoding::OneHot, "{id}");
            assert_eq!(env.observation_space().buffer_len(), states, "{id}");
            let start = env.inner().grid().and_then(|g| g.state_at(2, 0));
            let mut env = make(id, &MakeOptions::default()).unwrap();
            let (obs, _) = env.reset(Some(0)).unwrap();
            // Start S is the bottom-left cell (row 2, col 0).
            let hot: Vec<usize> = (0..obs.len()).filter(|&i| obs[i] == 1.0).collect();
            assert_eq!(Some(hot), start.map(|s| vec![s]), "{id}: {obs:?}");
        }
        let idx = MakeOptions::default().kwarg("encoding", KwargValue::parse("index"));
        let env = make_typed::<MdpEnv>("LectureGrid-v0", &idx).unwrap();
        assert_eq!(env.inner().encoding(), ObsEncoding::Index);
        let bad = MakeOptions::default().kwarg("encoding", KwargValue::parse("pixels"));
        let msg = make("LectureGrid-v0", &bad)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(msg.contains("encoding") && msg.contains("one_hot"), "{msg}");
    }

    #[test]
    fn taxi_options_only_on_v4() {
        let rainy = MakeOptions::default().kwarg("is_rainy", KwargValue::Bool(true));
        let msg = make("Taxi-v3", &rainy)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(msg.contains("no keyword `is_rainy`"), "{msg}");
        let env = make_typed::<MdpEnv>("Taxi-v4", &rainy).unwrap();
        // South from the middle cell: forward, or drift east or west.
        let m = env.inner().mdp();
        let row = m.row(crate::toy_text::taxi_encode(2, 2, 0, 1), 0).unwrap();
        assert_eq!(m.successors(row).len(), 3);
        let bad = MakeOptions::default().kwarg("rainy_probability", KwargValue::Float(1.5));
        let msg = make("Taxi-v4", &bad)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            msg.contains("rainy_probability") && msg.contains("[0, 1]"),
            "{msg}"
        );
    }

    #[test]
    fn every_registered_id_builds_and_resets() {
        for s in list() {
            let mut env = make(s.id, &MakeOptions::default()).unwrap();
            let (obs, _) = env.reset(Some(3)).unwrap();
            assert!(
                env.observation_space().contains_buffer(&obs),
                "{}: {obs:?}",
                s.id
            );
        }
    }
}
