//! The one error type of rlforge-core, [`CoreError`].
//!
//! Every variant carries structured fields so callers can match on them, and every message
//! says what was expected, what was found and where.

use std::fmt;

use crate::env::Status;

/// Which value a finite-value check or a buffer check was looking at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ValueSource {
    /// An observation returned by `reset` or `step`.
    Observation,
    /// A reward returned by `step`.
    Reward,
    /// An action passed to `step`.
    Action,
}

impl fmt::Display for ValueSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ValueSource::Observation => "observation",
            ValueSource::Reward => "reward",
            ValueSource::Action => "action",
        })
    }
}

/// Which bound of a `Box` space a validation error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bound {
    /// The lower bound `low`.
    Low,
    /// The upper bound `high`.
    High,
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Bound::Low => "low",
            Bound::High => "high",
        })
    }
}

/// Errors of the environment API: invalid spaces, misuse of an episode, bad actions,
/// non-finite values and invalid wrapper or vector-env configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoreError {
    /// `Discrete(n)` (or a `MultiDiscrete` component) with `n == 0`.
    #[error("invalid {space} space: component {index} has n = 0, expected n >= 1")]
    EmptyDiscrete {
        /// `"Discrete"` or `"MultiDiscrete"`.
        space: &'static str,
        /// Component index (0 for `Discrete`).
        index: usize,
    },
    /// `start + n` of a discrete space overflows `i64`.
    #[error("invalid {space} space: start {start} + n {n} overflows i64")]
    DiscreteOverflow {
        /// `"Discrete"` or `"MultiDiscrete"`.
        space: &'static str,
        /// The start value.
        start: i64,
        /// The number of values.
        n: u64,
    },
    /// A space would have a zero-sized or overflowing shape where one is not allowed.
    #[error("invalid {space} space: {reason}")]
    InvalidShape {
        /// Which kind of space.
        space: &'static str,
        /// What is wrong with the shape.
        reason: String,
    },
    /// `low`/`high` (or `start`/`nvec`) do not have the number of elements the shape implies.
    #[error("invalid {space} space: {field} has {found} elements, expected {expected}")]
    LengthMismatch {
        /// Which kind of space.
        space: &'static str,
        /// Which field (`"low"`, `"high"`, `"start"`).
        field: &'static str,
        /// Number of elements implied by the shape.
        expected: usize,
        /// Number of elements given.
        found: usize,
    },
    /// A NaN bound of a `Box` space.
    #[error("invalid Box space: {bound}[{index}] is NaN, expected a number or ±inf")]
    NanBound {
        /// Which bound.
        bound: Bound,
        /// Flat index of the element.
        index: usize,
    },
    /// `low[i] > high[i]`, `low[i] == +inf` or `high[i] == -inf` in a `Box` space.
    #[error(
        "invalid Box space: at index {index} low = {low} and high = {high}, expected low <= high, low < +inf, high > -inf"
    )]
    InvalidBounds {
        /// Flat index of the element.
        index: usize,
        /// The lower bound there.
        low: f64,
        /// The upper bound there.
        high: f64,
    },
    /// A wrapper or vector env needs a kind of space it was not given.
    #[error("{component} needs {expected}, found {found}")]
    UnsupportedSpace {
        /// The wrapper or function that refused the space.
        component: &'static str,
        /// What it needs, e.g. `"a Box action space with finite bounds"`.
        expected: &'static str,
        /// The space it was given (its `Display` form).
        found: String,
    },
    /// `step` was called before the first `reset`.
    #[error("step called before reset: call reset before the first step")]
    StepBeforeReset,
    /// `render` was called before the first `reset`.
    #[error("render called before reset: call reset before render")]
    RenderBeforeReset,
    /// `step` was called after the episode ended without a `reset` in between.
    #[error("step called after the episode ended with status {status:?}: call reset first")]
    StepAfterEpisodeEnd {
        /// The status that ended the episode.
        status: Status,
    },
    /// A NaN or infinite value in an observation, reward or action.
    #[error("non-finite {what} value {value} at index {index}")]
    NonFinite {
        /// Where the value was found.
        what: ValueSource,
        /// Flat index in the buffer (0 for a reward).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// An action outside the action space.
    #[error("action {action} is outside the action space {space}")]
    ActionOutOfSpace {
        /// The action (its `Debug` form).
        action: String,
        /// The action space (its `Display` form).
        space: String,
    },
    /// An action of the wrong kind (e.g. continuous for a discrete space).
    #[error("expected a {expected} action, found a {found} action")]
    ActionKind {
        /// The kind the space needs.
        expected: &'static str,
        /// The kind given.
        found: &'static str,
    },
    /// A buffer of the wrong length was passed to an `_into` method or a vector env.
    #[error("{what} buffer has length {found}, expected {expected}")]
    BufferLength {
        /// Which buffer (`"observation"`, `"actions"`, ...).
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// `render` was asked for a mode the env does not declare.
    #[error("render mode {mode} is not supported, supported modes: {supported:?}")]
    UnsupportedRenderMode {
        /// The mode asked for.
        mode: String,
        /// The modes the env declares.
        supported: Vec<String>,
    },
    /// An invalid configuration value for a wrapper, vector env or test env.
    #[error("invalid {field} = {value}: expected {expected}")]
    InvalidConfig {
        /// The parameter name.
        field: &'static str,
        /// The given value.
        value: String,
        /// What would be valid.
        expected: &'static str,
    },
    /// The environments of a vector env do not share the same spaces.
    #[error("vector env: env {index} has {which} space {found}, expected {expected} like env 0")]
    MismatchedSpaces {
        /// Index of the first env that differs.
        index: usize,
        /// `"observation"` or `"action"`.
        which: &'static str,
        /// The space of env 0.
        expected: String,
        /// The space of env `index`.
        found: String,
    },
    /// An error raised by env `index` of a vector env (the lowest index when several fail).
    #[error("vector env: env {index} failed: {source}")]
    InEnv {
        /// Index of the env.
        index: usize,
        /// The env's error.
        source: Box<CoreError>,
    },
    /// A chunk of a threaded vector env panicked, or its threads could not be started.
    #[error("threaded vector env chunk {chunk} failed: {reason}")]
    Worker {
        /// Index of the chunk of envs (0 when the pool could not be started).
        chunk: usize,
        /// What happened.
        reason: String,
    },
    /// An env-specific failure that fits no other variant.
    #[error("{env}: {reason}")]
    Env {
        /// Env name.
        env: String,
        /// What went wrong.
        reason: String,
    },
}

/// Result alias for rlforge-core.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;

/// Checks that `buf` has length `expected`, naming the buffer in the error.
#[inline]
pub fn check_len(what: &'static str, found: usize, expected: usize) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(CoreError::BufferLength {
            what,
            expected,
            found,
        })
    }
}
