//! CartPole-v1 (Barto, Sutton & Anderson 1983), numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/cartpole.py`.
//!
//! The arithmetic in [`CartPoleDynamics::step_dynamics`] is written in the same order as the
//! Python (`np.square(x)` is `x * x`; NumPy float64 scalar math is IEEE), so one step from the
//! same state gives the same bits as Gymnasium.

use rlforge_core::Space;
use rlforge_core::numpy_random::Generator;

use crate::classic::{self, ClassicControl, Dynamics, Spaces};
use crate::error::EnvsError;
use crate::render::{RgbFrame, render_cartpole};

/// How the state is advanced from the accelerations (Gymnasium's `kinematics_integrator`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum KinematicsIntegrator {
    /// Explicit Euler: positions advance with the *old* velocities (Gymnasium's default).
    #[default]
    Euler,
    /// Semi-implicit Euler: velocities first, positions with the *new* velocities.
    SemiImplicitEuler,
}

/// Physical constants of the cart-pole, defaulting to Gymnasium's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartPoleParams {
    /// Gravity, m/s^2 (9.8).
    pub gravity: f64,
    /// Cart mass, kg (1.0).
    pub masscart: f64,
    /// Pole mass, kg (0.1).
    pub masspole: f64,
    /// Half the pole's length, m (0.5).
    pub length: f64,
    /// Magnitude of the push, N (10.0).
    pub force_mag: f64,
    /// Seconds between state updates (0.02).
    pub tau: f64,
    /// Integrator (explicit Euler).
    pub kinematics_integrator: KinematicsIntegrator,
    /// Episode fails when `|theta|` exceeds this, rad (`12 * 2 * pi / 360`).
    pub theta_threshold_radians: f64,
    /// Episode fails when `|x|` exceeds this, m (2.4).
    pub x_threshold: f64,
    /// Sutton & Barto's reward: 0 per step and -1 on failure, instead of +1 per step.
    pub sutton_barto_reward: bool,
}

impl Default for CartPoleParams {
    fn default() -> Self {
        Self {
            gravity: 9.8,
            masscart: 1.0,
            masspole: 0.1,
            length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
            kinematics_integrator: KinematicsIntegrator::Euler,
            // Python: `12 * 2 * math.pi / 360` evaluates (24 * pi) / 360.
            theta_threshold_radians: 24.0 * std::f64::consts::PI / 360.0,
            x_threshold: 2.4,
            sutton_barto_reward: false,
        }
    }
}

impl CartPoleParams {
    /// `masspole + masscart`, summed in Gymnasium's order.
    #[inline]
    pub fn total_mass(&self) -> f64 {
        self.masspole + self.masscart
    }

    /// `masspole * length`.
    #[inline]
    pub fn polemass_length(&self) -> f64 {
        self.masspole * self.length
    }
}

/// The cart-pole's physics: state `[x, x_dot, theta, theta_dot]` in float64.
#[derive(Clone, Debug, PartialEq)]
pub struct CartPoleDynamics {
    /// `[x, x_dot, theta, theta_dot]`, exactly Gymnasium's `env.unwrapped.state`.
    pub state: [f64; 4],
    /// Physical constants.
    pub params: CartPoleParams,
}

impl Default for CartPoleDynamics {
    fn default() -> Self {
        Self::new(CartPoleParams::default())
    }
}

impl CartPoleDynamics {
    /// Default-constant dynamics at `state` (a state as Gymnasium's `env.unwrapped.state`).
    pub fn at(state: [f64; 4]) -> Self {
        Self {
            state,
            ..Self::default()
        }
    }

    /// Dynamics at the all-zero state.
    pub fn new(params: CartPoleParams) -> Self {
        Self {
            state: [0.0; 4],
            params,
        }
    }

    /// Advances one step of `tau` seconds, pushing right if `push_right` (action 1) and left
    /// otherwise (action 0). Returns whether the new state is terminal.
    #[inline]
    pub fn step_dynamics(&mut self, push_right: bool) -> bool {
        let p = &self.params;
        let [mut x, mut x_dot, mut theta, mut theta_dot] = self.state;
        let total_mass = p.total_mass();
        let polemass_length = p.polemass_length();
        let force = if push_right {
            p.force_mag
        } else {
            -p.force_mag
        };
        let costheta = theta.cos();
        let sintheta = theta.sin();

        // temp = (force + polemass_length * np.square(theta_dot) * sintheta) / total_mass
        let temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
        let thetaacc = (p.gravity * sintheta - costheta * temp)
            / (p.length * (4.0 / 3.0 - p.masspole * (costheta * costheta) / total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta / total_mass;

        match p.kinematics_integrator {
            KinematicsIntegrator::Euler => {
                x += p.tau * x_dot;
                x_dot += p.tau * xacc;
                theta += p.tau * theta_dot;
                theta_dot += p.tau * thetaacc;
            }
            KinematicsIntegrator::SemiImplicitEuler => {
                x_dot += p.tau * xacc;
                x += p.tau * x_dot;
                theta_dot += p.tau * thetaacc;
                theta += p.tau * theta_dot;
            }
        }
        self.state = [x, x_dot, theta, theta_dot];
        self.is_terminal()
    }

    /// Whether the cart left `±x_threshold` or the pole passed `±theta_threshold_radians`.
    #[inline]
    pub fn is_terminal(&self) -> bool {
        let [x, _, theta, _] = self.state;
        let p = &self.params;
        x < -p.x_threshold
            || x > p.x_threshold
            || theta < -p.theta_threshold_radians
            || theta > p.theta_threshold_radians
    }

    /// `np.array(self.state, dtype=np.float32)`.
    #[inline]
    pub fn observation(&self) -> [f32; 4] {
        self.state.map(|v| v as f32)
    }
}

/// CartPole as an [`Env`](rlforge_core::Env): `Discrete(2)` actions (0 push left, 1 push
/// right), observation `Box([-4.8, -inf, -0.419, -inf], [4.8, inf, 0.419, inf], f32)`, reward
/// +1 per step, terminated when the pole passes ±12° or the cart ±2.4. `CartPole::new()` has
/// Gymnasium's constants and reset range `U(-0.05, 0.05)^4`; `with_params` takes others
/// (erroring on non-finite values) and `with_reset_bounds(low, high)` draws from
/// `U(low, high)^4` (Gymnasium's `options={"low", "high"}`). No time limit: use
/// [`make`](crate::make) (`CartPole-v1`, 500 steps) or wrap it in a `TimeLimit`.
pub type CartPole = ClassicControl<CartPoleDynamics>;

impl Dynamics for CartPoleDynamics {
    const NAME: &'static str = "CartPole";
    const RESET_BOUNDS: (f64, f64) = (-0.05, 0.05);
    type Params = CartPoleParams;
    type Action = i64;
    type Observation = [f32; 4];

    fn build(params: CartPoleParams) -> Result<(Self, Spaces), EnvsError> {
        classic::check_finite(
            Self::NAME,
            &[
                ("gravity", params.gravity),
                ("masscart", params.masscart),
                ("masspole", params.masspole),
                ("length", params.length),
                ("force_mag", params.force_mag),
                ("tau", params.tau),
                ("x_threshold", params.x_threshold),
                ("theta_threshold_radians", params.theta_threshold_radians),
            ],
        )?;
        let high = [
            (params.x_threshold * 2.0) as f32,
            f32::INFINITY,
            (params.theta_threshold_radians * 2.0) as f32,
            f32::INFINITY,
        ];
        let low = high.map(|h| -h);
        let spaces = Spaces {
            observation: Space::box_f32(&low, &high)?,
            action: Space::discrete(2)?,
        };
        Ok((Self::new(params), spaces))
    }

    fn reset(&mut self, rng: &mut Generator, (low, high): (f64, f64)) {
        // self.np_random.uniform(low=low, high=high, size=(4,))
        for v in self.state.iter_mut() {
            *v = rng.uniform(low, high);
        }
    }

    #[inline]
    fn step(&mut self, action: i64, _rng: &mut Generator, terminated_before: bool) -> (f64, bool) {
        let terminated = self.step_dynamics(action == 1);
        let sutton_barto = self.params.sutton_barto_reward;
        let reward = if !terminated {
            if sutton_barto { 0.0 } else { 1.0 }
        } else if !terminated_before {
            // The pole just fell.
            if sutton_barto { -1.0 } else { 1.0 }
        } else {
            // Stepping a terminated episode: undefined in Gymnasium, which pays 0 (or -1).
            if sutton_barto { -1.0 } else { 0.0 }
        };
        (reward, terminated)
    }

    #[inline]
    fn observe(&self) -> [f32; 4] {
        self.observation()
    }

    fn render(&self) -> Result<RgbFrame, EnvsError> {
        render_cartpole(&self.state, &self.params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_is_twelve_degrees() {
        let p = CartPoleParams::default();
        assert!((p.theta_threshold_radians - 12f64.to_radians()).abs() < 1e-15);
        assert_eq!(p.total_mass(), 0.1 + 1.0);
        assert_eq!(p.polemass_length(), 0.05);
    }

    #[test]
    fn upright_at_rest_accelerates_with_force() {
        // At theta = 0: temp = F / M, thetaacc = -temp / (l (4/3 - m/M)), xacc = temp - ml thetaacc / M.
        let mut d = CartPoleDynamics::default();
        d.step_dynamics(true);
        let (m, big_m, l, f) = (0.1, 1.1, 0.5, 10.0);
        let temp = f / big_m;
        let thetaacc = -temp / (l * (4.0 / 3.0 - m / big_m));
        let xacc = temp - m * l * thetaacc / big_m;
        // Explicit Euler: positions keep the old (zero) velocities.
        assert_eq!(d.state[0], 0.0);
        assert_eq!(d.state[2], 0.0);
        assert!((d.state[1] - 0.02 * xacc).abs() < 1e-15);
        assert!((d.state[3] - 0.02 * thetaacc).abs() < 1e-15);
    }

    #[test]
    fn semi_implicit_moves_positions_with_new_velocity() {
        let mut d = CartPoleDynamics::new(CartPoleParams {
            kinematics_integrator: KinematicsIntegrator::SemiImplicitEuler,
            ..CartPoleParams::default()
        });
        d.step_dynamics(false);
        assert_eq!(d.state[0], 0.02 * d.state[1]);
        assert_eq!(d.state[2], 0.02 * d.state[3]);
    }

    #[test]
    fn terminal_thresholds_are_strict() {
        let mut d = CartPoleDynamics::at([2.4, 0.0, 0.0, 0.0]);
        assert!(!d.is_terminal());
        d.state = [2.4f64.next_up(), 0.0, 0.0, 0.0];
        assert!(d.is_terminal());
        d.state = [0.0, 0.0, -0.21, 0.0];
        assert!(d.is_terminal());
    }
}
