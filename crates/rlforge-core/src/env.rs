//! The [`Env`] trait and the values it exchanges: [`Status`], [`StepInfo`], [`Step`],
//! [`Action`]/[`ActionRef`], [`Info`], [`RenderMode`]/[`Render`].
//!
//! The trait is object safe (`Box<dyn Env>` is itself an `Env`) and has a zero-allocation
//! hot path, [`Env::reset_into`]/[`Env::step_into`], which write the observation into a
//! caller-owned `f32` buffer. The allocating [`Env::reset`]/[`Env::step`] are provided.

use std::borrow::Cow;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::space::Space;

/// How a step left the episode. Exactly one of three, never two loose booleans.
///
/// * `Terminated`: the MDP reached a terminal state; the value of the next state is 0.
/// * `Truncated`: the episode was cut short (time limit, out of bounds of the simulation)
///   while the state is not terminal; agents should bootstrap from the final observation.
/// * When both apply in the same step, **termination wins** ([`Status::from_flags`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Status {
    /// The episode goes on.
    #[default]
    Running,
    /// A terminal state was reached.
    Terminated,
    /// The episode was cut off in a non-terminal state.
    Truncated,
}

impl Status {
    /// Gymnasium's `(terminated, truncated)` pair as one status; termination wins.
    #[inline]
    pub fn from_flags(terminated: bool, truncated: bool) -> Status {
        if terminated {
            Status::Terminated
        } else if truncated {
            Status::Truncated
        } else {
            Status::Running
        }
    }

    /// `self`, or `Truncated` if `self` is `Running` and `truncate` holds (a `Terminated`
    /// status is never turned into `Truncated`).
    #[inline]
    pub fn truncated_if(self, truncate: bool) -> Status {
        if self == Status::Running && truncate {
            Status::Truncated
        } else {
            self
        }
    }

    /// Whether the episode is over (terminated or truncated).
    #[inline]
    pub fn is_done(self) -> bool {
        self != Status::Running
    }

    /// Whether a terminal state was reached.
    #[inline]
    pub fn is_terminated(self) -> bool {
        self == Status::Terminated
    }

    /// Whether the episode was truncated.
    #[inline]
    pub fn is_truncated(self) -> bool {
        self == Status::Truncated
    }
}

/// Reward and status of one step (the hot-path result; the observation went into the
/// caller's buffer).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// The reward of the transition.
    pub reward: f64,
    /// How the step left the episode.
    pub status: Status,
}

impl StepInfo {
    /// A step with `reward` and `status`.
    #[inline]
    pub fn new(reward: f64, status: Status) -> Self {
        Self { reward, status }
    }
}

/// The full result of one [`Env::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step (the final observation when the episode ended).
    pub obs: Vec<f32>,
    /// The reward of the transition.
    pub reward: f64,
    /// How the step left the episode.
    pub status: Status,
    /// Extra information.
    pub info: Info,
}

/// An owned action. See [`ActionRef`] for the borrowed form that `step` takes.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// A `Discrete` action: its value (including the space's `start`).
    Discrete(i64),
    /// A `Box` action: its elements, row-major.
    Continuous(Vec<f32>),
    /// A `MultiDiscrete` or `MultiBinary` action: one integer per component.
    MultiDiscrete(Vec<i64>),
}

impl Action {
    /// The borrowed form.
    #[inline]
    pub fn as_ref(&self) -> ActionRef<'_> {
        match self {
            Action::Discrete(a) => ActionRef::Discrete(*a),
            Action::Continuous(a) => ActionRef::Continuous(a),
            Action::MultiDiscrete(a) => ActionRef::MultiDiscrete(a),
        }
    }
}

/// A borrowed action, the argument of [`Env::step_into`]; `Copy`, so it costs nothing to
/// pass down a wrapper stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionRef<'a> {
    /// A `Discrete` action.
    Discrete(i64),
    /// A `Box` action.
    Continuous(&'a [f32]),
    /// A `MultiDiscrete` or `MultiBinary` action.
    MultiDiscrete(&'a [i64]),
}

impl<'a> ActionRef<'a> {
    /// An owned copy.
    pub fn to_owned(self) -> Action {
        match self {
            ActionRef::Discrete(a) => Action::Discrete(a),
            ActionRef::Continuous(a) => Action::Continuous(a.to_vec()),
            ActionRef::MultiDiscrete(a) => Action::MultiDiscrete(a.to_vec()),
        }
    }

    /// `"discrete"`, `"continuous"` or `"multi-discrete"` (matches [`Space::action_kind`]).
    pub fn kind_name(self) -> &'static str {
        match self {
            ActionRef::Discrete(_) => "discrete",
            ActionRef::Continuous(_) => "continuous",
            ActionRef::MultiDiscrete(_) => "multi-discrete",
        }
    }

    /// The discrete value, or [`CoreError::ActionKind`].
    #[inline]
    pub fn discrete(self) -> Result<i64> {
        match self {
            ActionRef::Discrete(a) => Ok(a),
            other => Err(CoreError::ActionKind {
                expected: "discrete",
                found: other.kind_name(),
            }),
        }
    }

    /// The continuous elements, or [`CoreError::ActionKind`].
    #[inline]
    pub fn continuous(self) -> Result<&'a [f32]> {
        match self {
            ActionRef::Continuous(a) => Ok(a),
            other => Err(CoreError::ActionKind {
                expected: "continuous",
                found: other.kind_name(),
            }),
        }
    }

    /// The components, or [`CoreError::ActionKind`].
    #[inline]
    pub fn multi_discrete(self) -> Result<&'a [i64]> {
        match self {
            ActionRef::MultiDiscrete(a) => Ok(a),
            other => Err(CoreError::ActionKind {
                expected: "multi-discrete",
                found: other.kind_name(),
            }),
        }
    }
}

impl<'a> From<&'a Action> for ActionRef<'a> {
    fn from(a: &'a Action) -> Self {
        a.as_ref()
    }
}

impl From<i64> for ActionRef<'_> {
    fn from(a: i64) -> Self {
        ActionRef::Discrete(a)
    }
}

impl<'a> From<&'a [f32]> for ActionRef<'a> {
    fn from(a: &'a [f32]) -> Self {
        ActionRef::Continuous(a)
    }
}

/// One value in an [`Info`] map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum InfoValue {
    /// A flag.
    Bool(bool),
    /// An integer (e.g. an episode length).
    Int(i64),
    /// A number (e.g. an episode return).
    Float(f64),
    /// Text.
    Text(String),
    /// A vector of numbers.
    Floats(Vec<f64>),
}

impl InfoValue {
    /// The value as `f64` if it is numeric (`Int` or `Float`).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            InfoValue::Int(i) => Some(*i as f64),
            InfoValue::Float(x) => Some(*x),
            _ => None,
        }
    }
}

impl From<bool> for InfoValue {
    fn from(v: bool) -> Self {
        InfoValue::Bool(v)
    }
}
impl From<i64> for InfoValue {
    fn from(v: i64) -> Self {
        InfoValue::Int(v)
    }
}
impl From<f64> for InfoValue {
    fn from(v: f64) -> Self {
        InfoValue::Float(v)
    }
}
impl From<String> for InfoValue {
    fn from(v: String) -> Self {
        InfoValue::Text(v)
    }
}
impl From<&str> for InfoValue {
    fn from(v: &str) -> Self {
        InfoValue::Text(v.to_owned())
    }
}
impl From<Vec<f64>> for InfoValue {
    fn from(v: Vec<f64>) -> Self {
        InfoValue::Floats(v)
    }
}

/// A small insertion-ordered map from string keys to [`InfoValue`]s (Gymnasium's `info`).
///
/// Kept cheap for the hot path: an empty `Info` does not allocate, `clear` keeps capacity,
/// and keys are `Cow<'static, str>` so static keys never allocate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Info {
    entries: Vec<(Cow<'static, str>, InfoValue)>,
}

impl Info {
    /// An empty map (no allocation).
    pub const fn new() -> Self {
        Self {
            entries: Vec::new(),
        }
    }

    /// Inserts or replaces `key`.
    pub fn insert(&mut self, key: impl Into<Cow<'static, str>>, value: impl Into<InfoValue>) {
        let key = key.into();
        let value = value.into();
        if let Some(slot) = self.entries.iter_mut().find(|(k, _)| *k == key) {
            slot.1 = value;
        } else {
            self.entries.push((key, value));
        }
    }

    /// The value of `key`.
    pub fn get(&self, key: &str) -> Option<&InfoValue> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    /// The numeric value of `key` as `f64`.
    pub fn get_f64(&self, key: &str) -> Option<f64> {
        self.get(key).and_then(InfoValue::as_f64)
    }

    /// Whether `key` is present.
    pub fn contains_key(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    /// Removes and returns the value of `key`.
    pub fn remove(&mut self, key: &str) -> Option<InfoValue> {
        let i = self.entries.iter().position(|(k, _)| k == key)?;
        Some(self.entries.remove(i).1)
    }

    /// Removes every entry, keeping the allocation.
    #[inline]
    pub fn clear(&mut self) {
        // The check keeps the (out-of-line) element drop loop off the hot path.
        if !self.entries.is_empty() {
            self.entries.clear();
        }
    }

    /// Whether the map is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Entries in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &InfoValue)> {
        self.entries.iter().map(|(k, v)| (k.as_ref(), v))
    }

    /// Copies every entry of `other` into `self` (replacing equal keys).
    pub fn extend_from(&mut self, other: &Info) {
        for (k, v) in &other.entries {
            self.insert(k.clone(), v.clone());
        }
    }
}

/// A render mode an env may declare in [`Env::render_modes`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RenderMode {
    /// A text frame (Gymnasium's `"ansi"`).
    Ansi,
    /// An RGB image (Gymnasium's `"rgb_array"`).
    RgbArray,
}

impl fmt::Display for RenderMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RenderMode::Ansi => "ansi",
            RenderMode::RgbArray => "rgb_array",
        })
    }
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Render {
    /// Text.
    Ansi(String),
    /// An RGB image: `data` is row-major, 3 bytes per pixel, `width * height * 3` bytes.
    RgbArray {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Pixels, row-major RGB.
        data: Vec<u8>,
    },
}

impl Render {
    /// The mode this frame belongs to.
    pub fn mode(&self) -> RenderMode {
        match self {
            Render::Ansi(_) => RenderMode::Ansi,
            Render::RgbArray { .. } => RenderMode::RgbArray,
        }
    }
}

/// The error [`Env::render`] returns for a mode the env does not support.
pub fn unsupported_render_mode(mode: RenderMode, supported: &[RenderMode]) -> CoreError {
    CoreError::UnsupportedRenderMode {
        mode: mode.to_string(),
        supported: supported.iter().map(|m| m.to_string()).collect(),
    }
}

/// A reinforcement-learning environment with Gymnasium 1.x semantics.
///
/// # Contract for implementors
/// * Observations are flat `f32` buffers in the observation space's buffer encoding
///   ([`Space::buffer_len`] elements; a `Discrete` observation is its value as one `f32`).
/// * [`reset_into`](Env::reset_into) with `Some(seed)` reseeds the env's own
///   [`Generator`](crate::numpy_random::Generator) (`Generator::new(seed)`, Gymnasium's
///   `np_random(seed)`) so the whole episode stream is a function of the seed; `None`
///   continues the current stream. An env that has never been seeded uses
///   [`Generator::unseeded`](crate::numpy_random::Generator::unseeded) (no entropy source).
/// * [`step_into`](Env::step_into) must reject actions outside the action space with
///   [`CoreError::ActionOutOfSpace`]/[`CoreError::ActionKind`] (see
///   [`Space::check_action`]) and a wrongly sized `obs` with [`CoreError::BufferLength`],
///   never panic.
/// * `info` is passed in cleared; envs and wrappers insert into it. Keep it empty on the
///   hot path.
/// * Episode order (step before reset, step after the end) is enforced by the
///   [`OrderEnforcing`](crate::wrappers::OrderEnforcing) wrapper, time limits by
///   [`TimeLimit`](crate::wrappers::TimeLimit); envs need not do either.
pub trait Env: Send {
    /// The space of observations.
    fn observation_space(&self) -> &Space;

    /// The space of actions.
    fn action_space(&self) -> &Space;

    /// Starts an episode, writing the first observation into `obs`
    /// (`obs.len() == self.obs_len()`).
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()>;

    /// Applies `action`, writing the next observation into `obs`; returns reward and status.
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo>;

    /// The render modes `render` supports (none by default).
    fn render_modes(&self) -> &[RenderMode] {
        &[]
    }

    /// Renders the current state in `mode`, one of [`render_modes`](Env::render_modes).
    fn render(&mut self, mode: RenderMode) -> Result<Render> {
        Err(unsupported_render_mode(mode, self.render_modes()))
    }

    /// Length of the observation buffer, `observation_space().buffer_len()`.
    #[inline]
    fn obs_len(&self) -> usize {
        self.observation_space().buffer_len()
    }

    /// Allocating [`reset_into`](Env::reset_into): returns the first observation and info.
    fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Info)> {
        let mut obs = vec![0.0; self.obs_len()];
        let mut info = Info::new();
        self.reset_into(seed, &mut obs, &mut info)?;
        Ok((obs, info))
    }

    /// Allocating [`step_into`](Env::step_into).
    fn step(&mut self, action: ActionRef<'_>) -> Result<Step> {
        let mut obs = vec![0.0; self.obs_len()];
        let mut info = Info::new();
        let StepInfo { reward, status } = self.step_into(action, &mut obs, &mut info)?;
        Ok(Step {
            obs,
            reward,
            status,
            info,
        })
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    #[inline]
    fn observation_space(&self) -> &Space {
        (**self).observation_space()
    }
    #[inline]
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    #[inline]
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        (**self).reset_into(seed, obs, info)
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        (**self).step_into(action, obs, info)
    }
    fn render_modes(&self) -> &[RenderMode] {
        (**self).render_modes()
    }
    fn render(&mut self, mode: RenderMode) -> Result<Render> {
        (**self).render(mode)
    }
    #[inline]
    fn obs_len(&self) -> usize {
        (**self).obs_len()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Info)> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: ActionRef<'_>) -> Result<Step> {
        (**self).step(action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn termination_wins_over_truncation() {
        assert_eq!(Status::from_flags(false, false), Status::Running);
        assert_eq!(Status::from_flags(true, false), Status::Terminated);
        assert_eq!(Status::from_flags(false, true), Status::Truncated);
        assert_eq!(Status::from_flags(true, true), Status::Terminated);
        assert_eq!(Status::Terminated.truncated_if(true), Status::Terminated);
        assert_eq!(Status::Running.truncated_if(true), Status::Truncated);
        assert_eq!(Status::Running.truncated_if(false), Status::Running);
        assert!(Status::Truncated.is_done() && !Status::Running.is_done());
    }

    #[test]
    fn info_is_a_small_ordered_map() {
        let mut info = Info::new();
        assert!(info.is_empty());
        info.insert("a", 1i64);
        info.insert(String::from("b"), 2.5);
        info.insert("a", true);
        assert_eq!(info.len(), 2);
        assert_eq!(info.get("a"), Some(&InfoValue::Bool(true)));
        assert_eq!(info.get_f64("b"), Some(2.5));
        assert_eq!(info.iter().map(|(k, _)| k).collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(info.remove("a"), Some(InfoValue::Bool(true)));
        let cap = info.entries.capacity();
        info.clear();
        assert!(info.is_empty() && info.entries.capacity() == cap);
        let json = serde_json::to_string(&info).unwrap();
        assert_eq!(serde_json::from_str::<Info>(&json).unwrap(), info);
    }

    #[test]
    fn action_accessors_name_the_kind() {
        assert_eq!(ActionRef::Discrete(3).discrete(), Ok(3));
        assert_eq!(
            ActionRef::Discrete(3).continuous(),
            Err(CoreError::ActionKind {
                expected: "continuous",
                found: "discrete"
            })
        );
        let a = Action::Continuous(vec![1.0, 2.0]);
        assert_eq!(a.as_ref().to_owned(), a);
        assert_eq!(
            ActionRef::MultiDiscrete(&[1, 2]).multi_discrete(),
            Ok(&[1i64, 2][..])
        );
    }
}
