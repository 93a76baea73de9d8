//! The one [`Env`] of the classic-control suite: [`ClassicControl`] drives any [`Dynamics`]
//! (CartPole, MountainCar, MountainCarContinuous, Acrobot, Pendulum) with Gymnasium's
//! seeding, reset, step and `rgb_array` rendering, so each env's file holds only its physics.

use std::fmt::Debug;

use rlforge_core::error::check_len;
use rlforge_core::numpy_random::Generator;
use rlforge_core::{
    ActionRef, CoreError, Env, Info, Render, RenderMode, Space, Status, StepInfo, ValueSource,
};

use crate::error::EnvsError;
use crate::render::RgbFrame;

/// The render modes of every classic-control env.
const RGB_ONLY: &[RenderMode] = &[RenderMode::RgbArray];

/// The physics of one classic-control env, as [`ClassicControl`] runs it.
///
/// An implementor is the env's float64 state and constants (e.g.
/// [`CartPoleDynamics`](crate::cartpole::CartPoleDynamics)); the shell owns the seeded RNG,
/// the spaces, the reset bounds and the episode bookkeeping.
pub trait Dynamics: Clone + Debug + Send {
    /// The env's name in error messages (`"CartPole"`).
    const NAME: &'static str;
    /// The two parameters of the reset distribution until
    /// [`ClassicControl::with_reset_bounds`] changes them: `(low, high)` of a uniform for
    /// most envs, `(x_init, y_init)` for Pendulum.
    const RESET_BOUNDS: (f64, f64);
    /// Physical constants; `Default` gives Gymnasium's.
    type Params: Clone + Debug + Default;
    /// What one step takes: `i64` for a `Discrete` action space, `f32` for a `Box` of one.
    type Action: ClassicAction;
    /// The float32 observation, `[f32; N]`.
    type Observation: ObsArray;

    /// Validates `params`; returns dynamics with those constants and the env's spaces.
    fn build(params: Self::Params) -> Result<(Self, Spaces), EnvsError>;

    /// Validates the reset bounds given to [`ClassicControl::with_reset_bounds`]
    /// (Gymnasium's `utils.maybe_parse_reset_bounds`: finite, `low <= high`).
    fn check_reset_bounds(low: f64, high: f64) -> Result<(), EnvsError> {
        check_reset_bounds(Self::NAME, low, high)
    }

    /// Draws the start state from `rng` (the body of Gymnasium's `reset` after seeding).
    fn reset(&mut self, rng: &mut Generator, bounds: (f64, f64));

    /// Advances one step and returns `(reward, terminated)`. `rng` is the env's stream (for
    /// Acrobot's torque noise); `terminated_before` says whether an earlier step of this
    /// episode already terminated (Gymnasium's `steps_beyond_terminated`, which CartPole's
    /// reward reads).
    fn step(
        &mut self,
        action: Self::Action,
        rng: &mut Generator,
        terminated_before: bool,
    ) -> (f64, bool);

    /// The observation of the current state.
    fn observe(&self) -> Self::Observation;

    /// Gymnasium's `rgb_array` picture of the current state.
    fn render(&self) -> Result<RgbFrame, EnvsError>;
}

/// The observation and action spaces of a classic-control env.
#[derive(Clone, Debug)]
pub struct Spaces {
    /// Observation space.
    pub observation: Space,
    /// Action space.
    pub action: Space,
}

/// A [`Dynamics`] as an [`Env`] with Gymnasium's semantics: `reset(seed)` reseeds the env's
/// own NumPy [`Generator`] exactly as Gymnasium's `np_random(seed)` does
/// ([`Generator::unseeded`] until then) and draws the start state from it,
/// `step` checks the observation buffer and the action before touching the state, and the
/// only render mode is `rgb_array`. No time limit: use [`make`](crate::make) or wrap it in a
/// `TimeLimit`. [`CartPole`](crate::CartPole) and the other classic-control types are
/// aliases of this.
#[derive(Clone, Debug)]
pub struct ClassicControl<D: Dynamics> {
    /// The physics; set `dynamics.state` to start from a chosen state.
    pub dynamics: D,
    reset_bounds: (f64, f64),
    rng: Generator,
    /// Whether a step of the current episode has terminated.
    terminated: bool,
    observation_space: Space,
    action_space: Space,
}

impl<D: Dynamics> Default for ClassicControl<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<D: Dynamics> ClassicControl<D> {
    /// The env with Gymnasium's default constants and reset distribution.
    pub fn new() -> Self {
        Self::with_params(D::Params::default())
            .unwrap_or_else(|e| panic!("Gymnasium's default {} constants are valid: {e}", D::NAME))
    }

    /// The env with other constants; errors on values the dynamics reject (non-finite ones
    /// and, for some envs, negative limits).
    pub fn with_params(params: D::Params) -> Result<Self, EnvsError> {
        let (dynamics, spaces) = D::build(params)?;
        Ok(Self {
            dynamics,
            reset_bounds: D::RESET_BOUNDS,
            rng: Generator::unseeded(),
            terminated: false,
            observation_space: spaces.observation,
            action_space: spaces.action,
        })
    }

    /// Draws reset states with other bounds (Gymnasium's reset `options`): `U(low, high)`
    /// for each drawn state element, or for Pendulum `U(-x_init, x_init) x U(-y_init, y_init)`
    /// (`options={"x_init", "y_init"}`).
    pub fn with_reset_bounds(mut self, low: f64, high: f64) -> Result<Self, EnvsError> {
        D::check_reset_bounds(low, high)?;
        self.reset_bounds = (low, high);
        Ok(self)
    }

    /// The current observation.
    #[inline]
    pub fn observation(&self) -> D::Observation {
        self.dynamics.observe()
    }

    /// Gymnasium's `rgb_array` picture of the current state.
    pub fn render_frame(&self) -> Result<RgbFrame, EnvsError> {
        self.dynamics.render()
    }

    /// Copies the current observation into the caller's buffer (its length already checked).
    #[inline]
    fn write_obs(&self, obs: &mut [f32]) {
        obs.copy_from_slice(self.dynamics.observe().as_ref());
    }
}

impl<D: Dynamics> Env for ClassicControl<D> {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        check_len("observation", obs.len(), D::Observation::LEN)?;
        if let Some(seed) = seed {
            self.rng = Generator::new(u128::from(seed));
        }
        self.dynamics.reset(&mut self.rng, self.reset_bounds);
        self.terminated = false;
        self.write_obs(obs);
        Ok(())
    }

    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        check_len("observation", obs.len(), D::Observation::LEN)?;
        let a = D::Action::from_action(&self.action_space, action)?;
        let (reward, terminated) = self.dynamics.step(a, &mut self.rng, self.terminated);
        self.terminated |= terminated;
        self.write_obs(obs);
        Ok(StepInfo::new(reward, Status::from_flags(terminated, false)))
    }

    fn render_modes(&self) -> &[RenderMode] {
        RGB_ONLY
    }

    fn render(&mut self, mode: RenderMode) -> rlforge_core::error::Result<Render> {
        match mode {
            RenderMode::RgbArray => {
                self.render_frame()
                    .map(Into::into)
                    .map_err(|e| CoreError::Env {
                        env: D::NAME.to_owned(),
                        reason: e.to_string(),
                    })
            }
            other => Err(rlforge_core::env::unsupported_render_mode(other, RGB_ONLY)),
        }
    }
}

/// An observation array; [`LEN`](ObsArray::LEN) is the buffer length the env checks.
pub trait ObsArray: Copy + AsRef<[f32]> {
    /// Number of elements.
    const LEN: usize;
}

impl<const N: usize> ObsArray for [f32; N] {
    const LEN: usize = N;
}

/// An action as a [`Dynamics`] takes it, read from an [`ActionRef`] after the checks the
/// action space asks for.
pub trait ClassicAction: Copy {
    /// Reads and checks `action` against `space`.
    fn from_action(space: &Space, action: ActionRef<'_>) -> Result<Self, CoreError>;
}

/// A discrete action, checked against the space.
impl ClassicAction for i64 {
    #[inline]
    fn from_action(space: &Space, action: ActionRef<'_>) -> Result<Self, CoreError> {
        space.check_action(action)?;
        action.discrete()
    }
}

/// The one element of a continuous action.
///
/// Like Gymnasium's MountainCarContinuous and Pendulum, values outside the action bounds are
/// accepted and clipped by the dynamics (the reference traces contain such actions); the
/// action must still be continuous, of length 1, and not NaN.
impl ClassicAction for f32 {
    #[inline]
    fn from_action(space: &Space, action: ActionRef<'_>) -> Result<Self, CoreError> {
        let a = action.continuous()?;
        if a.len() != 1 {
            return Err(CoreError::ActionOutOfSpace {
                action: format!("{a:?}"),
                space: space.to_string(),
            });
        }
        if a[0].is_nan() {
            return Err(CoreError::NonFinite {
                what: ValueSource::Action,
                index: 0,
                value: f64::NAN,
            });
        }
        Ok(a[0])
    }
}

/// Validates Gymnasium-style reset bounds (`utils.maybe_parse_reset_bounds`).
pub(crate) fn check_reset_bounds(env: &str, low: f64, high: f64) -> Result<(), EnvsError> {
    if !(low.is_finite() && high.is_finite()) || low > high {
        return Err(EnvsError::InvalidParam {
            id: env.to_owned(),
            field: "reset bounds (low, high)".to_owned(),
            value: format!("({low}, {high})"),
            expected: "finite numbers with low <= high".to_owned(),
        });
    }
    Ok(())
}

/// Checks that each named physical parameter is finite.
pub(crate) fn check_finite(env: &str, fields: &[(&str, f64)]) -> Result<(), EnvsError> {
    for &(field, value) in fields {
        if !value.is_finite() {
            return Err(EnvsError::InvalidParam {
                id: env.to_owned(),
                field: field.to_owned(),
                value: value.to_string(),
                expected: "a finite number".to_owned(),
            });
        }
    }
    Ok(())
}

/// Checks that each named limit is `>= 0`.
pub(crate) fn check_non_negative(env: &str, fields: &[(&str, f64)]) -> Result<(), EnvsError> {
    for &(field, value) in fields {
        if value < 0.0 {
            return Err(EnvsError::InvalidParam {
                id: env.to_owned(),
                field: field.to_owned(),
                value: value.to_string(),
                expected: "a number >= 0".to_owned(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Acrobot, CartPole, MountainCar, MountainCarContinuous, Pendulum};

    fn check_obs_len<D: Dynamics>() {
        let env = ClassicControl::<D>::new();
        assert_eq!(D::Observation::LEN, env.obs_len(), "{}", D::NAME);
        assert_eq!(env.observation().as_ref().len(), D::Observation::LEN);
    }

    #[test]
    fn observation_length_is_the_spaces() {
        check_obs_len::<crate::cartpole::CartPoleDynamics>();
        check_obs_len::<crate::mountain_car::MountainCarDynamics>();
        check_obs_len::<crate::mountain_car_continuous::MountainCarContinuousDynamics>();
        check_obs_len::<crate::acrobot::AcrobotDynamics>();
        check_obs_len::<crate::pendulum::PendulumDynamics>();
    }

    #[test]
    fn renders_rgb_array_only() {
        let envs: [Box<dyn Env>; 5] = [
            Box::new(CartPole::new()),
            Box::new(MountainCar::new()),
            Box::new(MountainCarContinuous::new()),
            Box::new(Acrobot::new()),
            Box::new(Pendulum::new()),
        ];
        for mut env in envs {
            env.reset(Some(0)).unwrap();
            assert_eq!(env.render_modes(), RGB_ONLY);
            assert!(matches!(
                env.render(RenderMode::RgbArray),
                Ok(Render::RgbArray { .. })
            ));
            assert!(matches!(
                env.render(RenderMode::Ansi),
                Err(CoreError::UnsupportedRenderMode { .. })
            ));
        }
    }

    #[test]
    fn rejected_calls_leave_state_and_stream_alone() {
        // A wrong buffer or action errors before the state moves or the RNG is drawn.
        let mut env = Acrobot::with_params(crate::acrobot::AcrobotParams {
            torque_noise_max: 0.5,
            ..Default::default()
        })
        .unwrap();
        env.reset(Some(3)).unwrap();
        let before = env.dynamics.clone();
        let mut short = [0.0; 3];
        let mut info = Info::new();
        assert!(
            env.step_into(ActionRef::Discrete(0), &mut short, &mut info)
                .is_err()
        );
        assert!(env.step(ActionRef::Discrete(5)).is_err());
        assert!(env.reset_into(Some(9), &mut short, &mut info).is_err());
        assert_eq!(env.dynamics, before);
        let mut fresh = env.clone();
        fresh.reset(Some(3)).unwrap();
        assert_eq!(
            env.step(ActionRef::Discrete(2)).unwrap().obs,
            fresh.step(ActionRef::Discrete(2)).unwrap().obs
        );
    }
}
