//! MountainCarContinuous-v0, numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/continuous_mountain_car.py` under NumPy 2.
//!
//! # Why this file tracks dtypes
//! Gymnasium's `reset` stores a float64 state, but every `step` stores
//! `np.array([position, velocity], dtype=np.float32)`, so from the second step on the Python
//! arithmetic runs on `np.float32` scalars. Under NumPy 2's promotion rules (NEP 50) a Python
//! float combined with an `np.float32` is first rounded to float32 ("weak" scalar), an
//! `np.float32` combined with an `np.float64` is widened, and the clipped action is a float32
//! unless a bound wins (`min(max(action[0], -1.0), 1.0)` then returns the Python float).
//! [`MountainCarContinuousDynamics::step_dynamics`] reproduces each of those roundings; the
//! trace's 800 single-step cases (float32 and float64 states, some next to the float32
//! roundings of the walls, speed limit and goal) pin them down, and a float64-only
//! implementation already drifts by 1e-10 on the third step of a trace episode. The reward
//! uses the *unclipped* action, like Gymnasium.

use rlforge_core::Space;
use rlforge_core::numpy_random::Generator;

use crate::classic::{self, ClassicControl, Dynamics, Spaces};
use crate::error::EnvsError;
use crate::mountain_car::mountain_car_obs_space;
use crate::numerics::pow2;
use crate::render::{RgbFrame, render_mountain_car};

/// Constants of the continuous mountain car, defaulting to Gymnasium's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountainCarContinuousParams {
    /// Lower action bound (-1.0).
    pub min_action: f64,
    /// Upper action bound (1.0).
    pub max_action: f64,
    /// Left wall (-1.2).
    pub min_position: f64,
    /// Right wall (0.6).
    pub max_position: f64,
    /// Speed limit (0.07).
    pub max_speed: f64,
    /// Flag position (0.45).
    pub goal_position: f64,
    /// Minimum velocity at the flag for success (0; a `gymnasium.make` keyword).
    pub goal_velocity: f64,
    /// Engine power (0.0015).
    pub power: f64,
}

impl Default for MountainCarContinuousParams {
    fn default() -> Self {
        Self {
            min_action: -1.0,
            max_action: 1.0,
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.45,
            goal_velocity: 0.0,
            power: 0.0015,
        }
    }
}

/// The car's physics: state `[position, velocity]`, plus the dtype Gymnasium holds it in.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MountainCarContinuousDynamics {
    /// `[position, velocity]`, exactly Gymnasium's `env.unwrapped.state` (widened to f64).
    pub state: [f64; 2],
    /// Whether Gymnasium would hold `state` as float32: `false` after `reset` (float64
    /// array), `true` after any step. It changes how the next step rounds.
    pub state_is_f32: bool,
    /// Constants.
    pub params: MountainCarContinuousParams,
}

/// A scalar with the NumPy type it has in the Python code.
#[derive(Clone, Copy, Debug)]
enum Num {
    /// `np.float32`.
    F32(f32),
    /// `np.float64` or a Python float.
    F64(f64),
}

impl Num {
    #[inline]
    fn value(self) -> f64 {
        match self {
            Num::F32(v) => v as f64,
            Num::F64(v) => v,
        }
    }

    /// `self > c` for a Python float `c` (rounded to float32 against an `np.float32`).
    #[inline]
    fn gt(self, c: f64) -> bool {
        match self {
            Num::F32(v) => v > c as f32,
            Num::F64(v) => v > c,
        }
    }

    /// `self < c` for a Python float `c`.
    #[inline]
    fn lt(self, c: f64) -> bool {
        match self {
            Num::F32(v) => v < c as f32,
            Num::F64(v) => v < c,
        }
    }

    /// `self >= c` for a Python float `c`.
    #[inline]
    fn ge(self, c: f64) -> bool {
        match self {
            Num::F32(v) => v >= c as f32,
            Num::F64(v) => v >= c,
        }
    }

    /// `self == c` for a Python float `c`.
    #[inline]
    fn eq(self, c: f64) -> bool {
        match self {
            Num::F32(v) => v == c as f32,
            Num::F64(v) => v == c,
        }
    }
}

impl MountainCarContinuousDynamics {
    /// Default-constant dynamics at `state` (a float64 state as Gymnasium's `env.unwrapped.state`).
    pub fn at(state: [f64; 2]) -> Self {
        Self {
            state,
            ..Self::default()
        }
    }

    /// Dynamics at position 0, velocity 0 (float64, as after a reset).
    pub fn new(params: MountainCarContinuousParams) -> Self {
        Self {
            state: [0.0; 2],
            state_is_f32: false,
            params,
        }
    }

    /// One step with the float32 action `action` (`action[0]` in Gymnasium). Returns
    /// `(reward, terminated)`.
    #[inline]
    pub fn step_dynamics(&mut self, action: f32) -> (f64, bool) {
        let p = &self.params;
        let is32 = self.state_is_f32;
        let [position, velocity] = self.state;

        // force = min(max(action[0], min_action), max_action): the float32 action survives
        // unless a bound is strictly better, then force is the Python float bound.
        let mut force = Num::F32(action);
        if force.lt(p.min_action) {
            force = Num::F64(p.min_action);
        }
        if force.gt(p.max_action) {
            force = Num::F64(p.max_action);
        }

        // 0.0025 * math.cos(3 * position): `3 * position` keeps the state's dtype.
        let three_pos = if is32 {
            (3.0f32 * position as f32) as f64
        } else {
            3.0 * position
        };
        let gravity_term = 0.0025 * three_pos.cos();

        // force * power - gravity_term
        let accel = match force {
            Num::F32(f) => Num::F32(f * (p.power as f32) - gravity_term as f32),
            Num::F64(f) => Num::F64(f * p.power - gravity_term),
        };

        // velocity += accel
        let mut velocity = if is32 {
            Num::F32(velocity as f32 + accel.value() as f32)
        } else {
            Num::F64(velocity + accel.value())
        };
        if velocity.gt(p.max_speed) {
            velocity = Num::F64(p.max_speed);
        }
        if velocity.lt(-p.max_speed) {
            velocity = Num::F64(-p.max_speed);
        }

        // position += velocity
        let mut position = if is32 {
            Num::F32(position as f32 + velocity.value() as f32)
        } else {
            Num::F64(position + velocity.value())
        };
        if position.gt(p.max_position) {
            position = Num::F64(p.max_position);
        }
        if position.lt(p.min_position) {
            position = Num::F64(p.min_position);
        }
        if position.eq(p.min_position) && velocity.lt(0.0) {
            velocity = Num::F64(0.0);
        }

        let terminated = position.ge(p.goal_position) && velocity.ge(p.goal_velocity);
        // reward = 0 (+ 100 on success); reward -= math.pow(action[0], 2) * 0.1
        let base = if terminated { 100.0 } else { 0.0 };
        let reward = base - pow2(action as f64) * 0.1;

        // self.state = np.array([position, velocity], dtype=np.float32)
        self.state = [
            position.value() as f32 as f64,
            velocity.value() as f32 as f64,
        ];
        self.state_is_f32 = true;
        (reward, terminated)
    }

    /// The observation: the state as float32 (after a step Gymnasium returns `self.state`).
    #[inline]
    pub fn observation(&self) -> [f32; 2] {
        self.state.map(|v| v as f32)
    }
}

/// MountainCarContinuous as an [`Env`](rlforge_core::Env): action `Box(-1, 1, (1,), f32)`
/// (values outside are clipped, as in Gymnasium), observation
/// `Box([-1.2, -0.07], [0.6, 0.07], f32)`, reward `-0.1 a^2` per step plus 100 at the flag
/// (`position >= 0.45`). `MountainCarContinuous::new()` has Gymnasium's constants and reset
/// position `U(-0.6, -0.4)` (velocity 0); `with_params` takes others (erroring on non-finite
/// values) and `with_reset_bounds(low, high)` another reset range. No time limit: use
/// [`make`](crate::make) (`MountainCarContinuous-v0`, 999 steps) or wrap it in a
/// `TimeLimit`. Set `dynamics.state` (and `state_is_f32`) to start from a chosen state.
pub type MountainCarContinuous = ClassicControl<MountainCarContinuousDynamics>;

impl Dynamics for MountainCarContinuousDynamics {
    const NAME: &'static str = "MountainCarContinuous";
    const RESET_BOUNDS: (f64, f64) = (-0.6, -0.4);
    type Params = MountainCarContinuousParams;
    type Action = f32;
    type Observation = [f32; 2];

    fn build(params: MountainCarContinuousParams) -> Result<(Self, Spaces), EnvsError> {
        classic::check_finite(
            Self::NAME,
            &[
                ("min_action", params.min_action),
                ("max_action", params.max_action),
                ("min_position", params.min_position),
                ("max_position", params.max_position),
                ("max_speed", params.max_speed),
                ("goal_position", params.goal_position),
                ("goal_velocity", params.goal_velocity),
                ("power", params.power),
            ],
        )?;
        let spaces = Spaces {
            observation: mountain_car_obs_space(
                params.min_position,
                params.max_position,
                params.max_speed,
            )?,
            action: Space::box_f32(&[params.min_action as f32], &[params.max_action as f32])?,
        };
        Ok((Self::new(params), spaces))
    }

    fn reset(&mut self, rng: &mut Generator, (low, high): (f64, f64)) {
        // np.array([self.np_random.uniform(low=low, high=high), 0]): a float64 state.
        self.state = [rng.uniform(low, high), 0.0];
        self.state_is_f32 = false;
    }

    #[inline]
    fn step(&mut self, action: f32, _rng: &mut Generator, _terminated_before: bool) -> (f64, bool) {
        self.step_dynamics(action)
    }

    #[inline]
    fn observe(&self) -> [f32; 2] {
        self.observation()
    }

    fn render(&self) -> Result<RgbFrame, EnvsError> {
        let p = &self.params;
        render_mountain_car(
            self.state[0],
            p.min_position,
            p.max_position,
            p.goal_position,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_uses_unclipped_action_and_goal_bonus() {
        let mut d = MountainCarContinuousDynamics::at([-0.5, 0.0]);
        let (r, done) = d.step_dynamics(2.0);
        assert!(!done);
        assert_eq!(r, -(4.0 * 0.1));
        d.state = [0.44, 0.05];
        let (r, done) = d.step_dynamics(0.5);
        assert!(done);
        assert!((r - (100.0 - 0.025)).abs() < 1e-12);
    }

    #[test]
    fn clipped_action_gives_same_velocity_as_bound() {
        let mut a = MountainCarContinuousDynamics::at([-0.5, 0.01]);
        let mut b = a.clone();
        a.step_dynamics(3.0);
        b.step_dynamics(1.0);
        // 3.0 is clipped to the Python float 1.0, 1.0 stays a float32: same value here.
        assert!((a.state[1] - b.state[1]).abs() < 1e-9);
        assert!(a.state_is_f32 && b.state_is_f32);
    }

    #[test]
    fn state_is_float32_after_a_step() {
        let mut d = MountainCarContinuousDynamics::at([-0.523_456_789, 0.001_234_567_89]);
        d.step_dynamics(0.3);
        for v in d.state {
            assert_eq!(v, v as f32 as f64);
        }
    }
}
