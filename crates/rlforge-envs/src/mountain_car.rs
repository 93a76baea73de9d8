//! MountainCar-v0 (Moore 1990), numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/mountain_car.py`.

use rlforge_core::{ActionRef, Env, Info, Render, RenderMode, Rng, Space, Status, StepInfo};

use crate::classic::{self, DEFAULT_SEED};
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

/// MountainCar as an [`Env`]: `Discrete(3)` actions (push left, none, push right),
/// observation `Box([-1.2, -0.07], [0.6, 0.07], f32)`, reward -1 per step, terminated at
/// the flag (`position >= 0.5`). No time limit: use [`make`](crate::make)
/// (`MountainCar-v0`, 200 steps) or wrap it in a `TimeLimit`.
#[derive(Clone, Debug)]
pub struct MountainCar {
    /// The physics; set `dynamics.state` to start from a chosen state.
    pub dynamics: MountainCarDynamics,
    reset_low: f64,
    reset_high: f64,
    rng: Rng,
    observation_space: Space,
    action_space: Space,
}

impl Default for MountainCar {
    fn default() -> Self {
        Self::new()
    }
}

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

impl MountainCar {
    /// Gymnasium's MountainCar (reset position `U(-0.6, -0.4)`, velocity 0).
    pub fn new() -> Self {
        Self::with_params(MountainCarParams::default())
            .expect("Gymnasium's default MountainCar constants are valid")
    }

    /// MountainCar with other constants (e.g. `goal_velocity`); errors on non-finite values.
    pub fn with_params(params: MountainCarParams) -> Result<Self, EnvsError> {
        for (field, v) in [
            ("min_position", params.min_position),
            ("max_position", params.max_position),
            ("max_speed", params.max_speed),
            ("goal_position", params.goal_position),
            ("goal_velocity", params.goal_velocity),
            ("force", params.force),
            ("gravity", params.gravity),
        ] {
            classic::check_finite("MountainCar", field, v)?;
        }
        Ok(Self {
            observation_space: mountain_car_obs_space(
                params.min_position,
                params.max_position,
                params.max_speed,
            )?,
            dynamics: MountainCarDynamics::new(params),
            reset_low: -0.6,
            reset_high: -0.4,
            rng: Rng::seed_from_u64(DEFAULT_SEED),
            action_space: Space::discrete(3)?,
        })
    }

    /// Draws the reset position from `U(low, high)` instead (Gymnasium's reset options).
    pub fn with_reset_bounds(mut self, low: f64, high: f64) -> Result<Self, EnvsError> {
        classic::check_reset_bounds("MountainCar", low, high)?;
        self.reset_low = low;
        self.reset_high = high;
        Ok(self)
    }

    /// Gymnasium's `rgb_array` picture of the current state (600x400).
    pub fn render_frame(&self) -> Result<RgbFrame, EnvsError> {
        let p = &self.dynamics.params;
        render_mountain_car(
            self.dynamics.state[0],
            p.min_position,
            p.max_position,
            p.goal_position,
        )
    }
}

impl Env for MountainCar {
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
        rlforge_core::error::check_len("observation", obs.len(), 2)?;
        if let Some(seed) = seed {
            self.rng = Rng::seed_from_u64(seed);
        }
        self.dynamics.state = [self.rng.uniform_range(self.reset_low, self.reset_high), 0.0];
        classic::write_obs(obs, self.dynamics.observation())
    }

    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        rlforge_core::error::check_len("observation", obs.len(), 2)?;
        let a = classic::discrete_action(&self.action_space, action)?;
        let terminated = self.dynamics.step_dynamics(a);
        classic::write_obs(obs, self.dynamics.observation())?;
        Ok(StepInfo::new(-1.0, Status::from_flags(terminated, false)))
    }

    fn render_modes(&self) -> &[RenderMode] {
        classic::RGB_ONLY
    }

    fn render(&mut self, mode: RenderMode) -> rlforge_core::error::Result<Render> {
        classic::render_rgb("MountainCar", mode, || self.render_frame())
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
