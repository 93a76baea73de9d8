//! Pendulum-v1 (inverted-pendulum swing-up), numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/pendulum.py` under NumPy 2.
//!
//! The action is a float32 array, so `u = np.clip(u, -2, 2)[0]` is an `np.float32`, and
//! NumPy 2 (NEP 50) evaluates `0.001 * (u ** 2)` and `3.0 / (m * l ** 2) * u` in float32
//! before they meet the float64 terms; `x ** 2` is C `pow`/`powf` ([`pow2`], [`pow2_f32`]).

use std::f64::consts::PI;

use rlforge_core::Space;
use rlforge_core::numpy_random::Generator;

use crate::classic::{self, ClassicControl, Dynamics, Spaces};
use crate::error::EnvsError;
use crate::numerics::{np_clip, np_remainder, pow2, pow2_f32};
use crate::render::{RgbFrame, render_pendulum};

/// Constants of the pendulum, defaulting to Gymnasium's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PendulumParams {
    /// Speed limit, rad/s (8).
    pub max_speed: f64,
    /// Torque limit, N m (2.0).
    pub max_torque: f64,
    /// Time step, s (0.05).
    pub dt: f64,
    /// Gravity, m/s^2 (10.0; a `gymnasium.make` keyword `g`).
    pub g: f64,
    /// Mass, kg (1.0).
    pub m: f64,
    /// Length, m (1.0).
    pub l: f64,
}

impl Default for PendulumParams {
    fn default() -> Self {
        Self {
            max_speed: 8.0,
            max_torque: 2.0,
            dt: 0.05,
            g: 10.0,
            m: 1.0,
            l: 1.0,
        }
    }
}

/// The pendulum's physics: state `[theta, theta_dot]` in float64 (theta = 0 is upright).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PendulumDynamics {
    /// `[theta, theta_dot]`, exactly Gymnasium's `env.unwrapped.state`.
    pub state: [f64; 2],
    /// Constants.
    pub params: PendulumParams,
    /// The clipped torque of the last step, for rendering (`None` after a reset).
    pub last_u: Option<f32>,
}

/// `((x + pi) % (2 * pi)) - pi` with NumPy's floored remainder.
#[inline]
pub fn angle_normalize(x: f64) -> f64 {
    np_remainder(x + PI, 2.0 * PI) - PI
}

impl PendulumDynamics {
    /// Default-constant dynamics at `state` (a state as Gymnasium's `env.unwrapped.state`).
    pub fn at(state: [f64; 2]) -> Self {
        Self {
            state,
            ..Self::default()
        }
    }

    /// Dynamics upright at rest.
    pub fn new(params: PendulumParams) -> Self {
        Self {
            state: [0.0; 2],
            params,
            last_u: None,
        }
    }

    /// One step with the float32 torque `u` (clipped to `±max_torque`). Returns the reward
    /// `-(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)` of the state *before* the
    /// step. The pendulum never terminates.
    #[inline]
    pub fn step_dynamics(&mut self, u: f32) -> f64 {
        let p = &self.params;
        let [th, thdot] = self.state;
        // np.clip(u, -max_torque, max_torque) on a float32 array: bounds become float32.
        let max_torque = p.max_torque as f32;
        let u = if u.is_nan() {
            u
        } else {
            u.max(-max_torque).min(max_torque)
        };
        self.last_u = Some(u);

        // costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        let control_cost = (0.001f64 as f32) * pow2_f32(u); // float32 (weak Python scalar)
        let costs = pow2(angle_normalize(th)) + 0.1 * pow2(thdot) + control_cost as f64;

        // newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
        let torque_term = ((3.0 / (p.m * pow2(p.l))) as f32) * u; // float32
        let newthdot = thdot + (3.0 * p.g / (2.0 * p.l) * th.sin() + torque_term as f64) * p.dt;
        let newthdot = np_clip(newthdot, -p.max_speed, p.max_speed);
        let newth = th + newthdot * p.dt;
        self.state = [newth, newthdot];
        -costs
    }

    /// `[cos(theta), sin(theta), theta_dot]` as float32.
    #[inline]
    pub fn observation(&self) -> [f32; 3] {
        let [th, thdot] = self.state;
        [th.cos() as f32, th.sin() as f32, thdot as f32]
    }
}

/// Pendulum as an [`Env`](rlforge_core::Env): action `Box(-2, 2, (1,), f32)` (values outside
/// are clipped, as in Gymnasium), observation `[cos th, sin th, th_dot]` in
/// `Box(-[1, 1, 8], [1, 1, 8], f32)`, reward `-(th^2 + 0.1 th_dot^2 + 0.001 u^2)`, never
/// terminates. `Pendulum::new()` has Gymnasium's constants (`g = 10`) and reset
/// `th ~ U(-pi, pi)`, `th_dot ~ U(-1, 1)`; `with_params` takes others (e.g. `g = 9.81`;
/// erroring on non-finite values or negative limits) and `with_reset_bounds(x_init, y_init)`
/// draws from `U(-x_init, x_init) x U(-y_init, y_init)` (Gymnasium's
/// `options={"x_init", "y_init"}`). No time limit: use [`make`](crate::make)
/// (`Pendulum-v1`, 200 steps) or wrap it in a `TimeLimit`.
pub type Pendulum = ClassicControl<PendulumDynamics>;

impl Dynamics for PendulumDynamics {
    const NAME: &'static str = "Pendulum";
    /// `(x_init, y_init)`.
    const RESET_BOUNDS: (f64, f64) = (PI, 1.0);
    type Params = PendulumParams;
    type Action = f32;
    type Observation = [f32; 3];

    fn build(params: PendulumParams) -> Result<(Self, Spaces), EnvsError> {
        classic::check_finite(
            Self::NAME,
            &[
                ("max_speed", params.max_speed),
                ("max_torque", params.max_torque),
                ("dt", params.dt),
                ("g", params.g),
                ("m", params.m),
                ("l", params.l),
            ],
        )?;
        classic::check_non_negative(
            Self::NAME,
            &[
                ("max_speed", params.max_speed),
                ("max_torque", params.max_torque),
            ],
        )?;
        let high = [1.0, 1.0, params.max_speed as f32];
        let low = high.map(|h| -h);
        let t = params.max_torque as f32;
        let spaces = Spaces {
            observation: Space::box_f32(&low, &high)?,
            action: Space::box_f32(&[-t], &[t])?,
        };
        Ok((Self::new(params), spaces))
    }

    /// Checks `x_init` and `y_init`: each `[-|v|, |v|]` must be a valid range.
    fn check_reset_bounds(x_init: f64, y_init: f64) -> Result<(), EnvsError> {
        classic::check_reset_bounds(Self::NAME, -x_init.abs(), x_init.abs())?;
        classic::check_reset_bounds(Self::NAME, -y_init.abs(), y_init.abs())
    }

    fn reset(&mut self, rng: &mut Generator, (x_init, y_init): (f64, f64)) {
        // high = [x_init, y_init]; low = -high; self.np_random.uniform(low=low, high=high)
        let th = rng.uniform(-x_init, x_init);
        let thdot = rng.uniform(-y_init, y_init);
        self.state = [th, thdot];
        self.last_u = None;
    }

    #[inline]
    fn step(&mut self, u: f32, _rng: &mut Generator, _terminated_before: bool) -> (f64, bool) {
        (self.step_dynamics(u), false)
    }

    #[inline]
    fn observe(&self) -> [f32; 3] {
        self.observation()
    }

    fn render(&self) -> Result<RgbFrame, EnvsError> {
        render_pendulum(self.state[0], self.last_u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_wraps_to_minus_pi_pi() {
        assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(angle_normalize(0.0), 0.0);
        assert!((angle_normalize(PI) + PI).abs() < 1e-12);
    }

    #[test]
    fn upright_at_rest_costs_only_torque() {
        let mut d = PendulumDynamics::default();
        let r = d.step_dynamics(1.0);
        assert!((r + 0.001).abs() < 1e-9);
        // theta_dot' = 3/(m l^2) u dt = 0.15
        assert!((d.state[1] - 0.15).abs() < 1e-9);
    }

    #[test]
    fn torque_and_speed_are_clipped() {
        let mut d = PendulumDynamics::default();
        d.step_dynamics(100.0);
        assert_eq!(d.last_u, Some(2.0));
        d.state = [PI / 2.0, 7.99];
        d.step_dynamics(2.0);
        assert_eq!(d.state[1], 8.0);
    }
}
