//! MountainCar-v0 (Moore 1990), numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/mountain_car.py`.

use rlforge_core::Space;
use rlforge_core::numpy_random::Generator;

use crate::classic::{self, ClassicControl, Dynamics, Spaces};
use crate::error::EnvsError;
use crate::numerics::np_clip;
use crate::render::{RgbFrame, render_mountain_car};

/// Constants of the discrete mountain car, defaulting to Gymnasium's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountainCarParams {
    /// Left wall (-1.2).
    pub min_position: f64,
    /// Right wall (0.6).
    pub max_position: f64,
    /// Speed limit (0.07).
    pub max_speed: f64,
    /// Flag position (0.5).
    pub goal_position: f64,
    /// Minimum velocity at the flag for success (0; a `gymnasium.make` keyword).
    pub goal_velocity: f64,
    /// Engine force per unit action (0.001).
    pub force: f64,
    /// Gravity term (0.0025).
    pub gravity: f64,
}

impl Default for MountainCarParams {
    fn default() -> Self {
        Self {
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.5,
            goal_velocity: 0.0,
            force: 0.001,
            gravity: 0.0025,
        }
    }
}

/// The car's physics: state `[position, velocity]` in float64.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MountainCarDynamics {
    /// `[position, velocity]`, exactly Gymnasium's `env.unwrapped.state`.
    pub state: [f64; 2],
    /// Constants.
    pub params: MountainCarParams,
}

impl MountainCarDynamics {
    /// Default-constant dynamics at `state` (a state as Gymnasium's `env.unwrapped.state`).
    pub fn at(state: [f64; 2]) -> Self {
        Self {
            state,
            ..Self::default()
        }
    }

    /// Dynamics at position 0, velocity 0.
    pub fn new(params: MountainCarParams) -> Self {
        Self {
            state: [0.0; 2],
            params,
        }
    }

    /// One step with action 0 (push left), 1 (no push) or 2 (push right); other values are
    /// used as `action - 1` like the Python. Returns whether the car reached the flag.
    #[inline]
    pub fn step_dynamics(&mut self, action: i64) -> bool {
        let p = &self.params;
        let [mut position, mut velocity] = self.state;
        // velocity += (action - 1) * force + math.cos(3 * position) * (-gravity)
        velocity += (action - 1) as f64 * p.force + (3.0 * position).cos() * (-p.gravity);
        velocity = np_clip(velocity, -p.max_speed, p.max_speed);
        position += velocity;
        position = np_clip(position, p.min_position, p.max_position);
        if position == p.min_position && velocity < 0.0 {
            velocity = 0.0;
        }
        self.state = [position, velocity];
        self.is_terminal()
    }

    /// `position >= goal_position and velocity >= goal_velocity`.
    #[inline]
    pub fn is_terminal(&self) -> bool {
        self.state[0] >= self.params.goal_position && self.state[1] >= self.params.goal_velocity
    }

    /// `np.array(self.state, dtype=np.float32)`.
    #[inline]
    pub fn observation(&self) -> [f32; 2] {
        self.state.map(|v| v as f32)
    }
}

/// Height of the track at `x` (`np.sin(3 * xs) * 0.45 + 0.55`), used by the renderers.
#[inline]
pub fn track_height(x: f64) -> f64 {
    (3.0 * x).sin() * 0.45 + 0.55
}

/// MountainCar as an [`Env`](rlforge_core::Env): `Discrete(3)` actions (push left, none,
/// push right), observation `Box([-1.2, -0.07], [0.6, 0.07], f32)`, reward -1 per step,
/// terminated at the flag (`position >= 0.5`). `MountainCar::new()` has Gymnasium's
/// constants and reset position `U(-0.6, -0.4)` (velocity 0); `with_params` takes others
/// (e.g. `goal_velocity`; erroring on non-finite values) and `with_reset_bounds(low, high)`
/// another reset range. No time limit: use [`make`](crate::make) (`MountainCar-v0`, 200
/// steps) or wrap it in a `TimeLimit`.
pub type MountainCar = ClassicControl<MountainCarDynamics>;

/// Observation box shared by both mountain cars.
pub(crate) fn mountain_car_obs_space(
    min_position: f64,
    max_position: f64,
    max_speed: f64,
) -> Result<Space, EnvsError> {
    Ok(Space::box_f32(
        &[min_position as f32, -max_speed as f32],
        &[max_position as f32, max_speed as f32],
    )?)
}

impl Dynamics for MountainCarDynamics {
    const NAME: &'static str = "MountainCar";
    const RESET_BOUNDS: (f64, f64) = (-0.6, -0.4);
    type Params = MountainCarParams;
    type Action = i64;
    type Observation = [f32; 2];

    fn build(params: MountainCarParams) -> Result<(Self, Spaces), EnvsError> {
        classic::check_finite(
            Self::NAME,
            &[
                ("min_position", params.min_position),
                ("max_position", params.max_position),
                ("max_speed", params.max_speed),
                ("goal_position", params.goal_position),
                ("goal_velocity", params.goal_velocity),
                ("force", params.force),
                ("gravity", params.gravity),
            ],
        )?;
        let spaces = Spaces {
            observation: mountain_car_obs_space(
                params.min_position,
                params.max_position,
                params.max_speed,
            )?,
            action: Space::discrete(3)?,
        };
        Ok((Self::new(params), spaces))
    }

    fn reset(&mut self, rng: &mut Generator, (low, high): (f64, f64)) {
        self.state = [rng.uniform(low, high), 0.0];
    }

    #[inline]
    fn step(&mut self, action: i64, _rng: &mut Generator, _terminated_before: bool) -> (f64, bool) {
        (-1.0, self.step_dynamics(action))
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
    fn coasting_from_valley_floor_is_symmetric_gravity() {
        // At position -pi/6, cos(3x) = 0: no gravity, only the push.
        let mut d = MountainCarDynamics::default();
        let x0 = -std::f64::consts::PI / 6.0;
        d.state = [x0, 0.0];
        d.step_dynamics(2);
        assert!((d.state[1] - 0.001).abs() < 1e-15);
        assert!((d.state[0] - (x0 + d.state[1])).abs() < 1e-15);
    }

    #[test]
    fn left_wall_is_inelastic() {
        let mut d = MountainCarDynamics::at([-1.19, -0.05]);
        d.step_dynamics(0);
        assert_eq!(d.state, [-1.2, 0.0]);
    }

    #[test]
    fn speed_is_clipped_and_goal_terminates() {
        let mut d = MountainCarDynamics::at([0.45, 0.07]);
        let done = d.step_dynamics(2);
        assert!(d.state[1] <= 0.07);
        assert!(done);
    }
}
