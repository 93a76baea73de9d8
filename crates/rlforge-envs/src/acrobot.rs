//! Acrobot-v1 (Sutton 1996; Sutton & Barto), numerically identical to Gymnasium 1.x
//! `gymnasium/envs/classic_control/acrobot.py`: the same `_dsdt` (book dynamics by
//! default, NIPS-paper dynamics on request), the same `rk4` with `t = [0, dt]`, and the same
//! `wrap`/`bound` helpers. `x ** 2` is C `pow` as in NumPy ([`pow2`]).

use std::f64::consts::PI;

use rlforge_core::Space;
use rlforge_core::numpy_random::Generator;

use crate::classic::{self, ClassicControl, Dynamics, Spaces};
use crate::error::EnvsError;
use crate::numerics::pow2;
use crate::render::{RgbFrame, render_acrobot};

/// Which equations of motion to use (Gymnasium's `book_or_nips`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AcrobotDynamicsVariant {
    /// Sutton & Barto's book (and the Java implementation): Gymnasium's default.
    #[default]
    Book,
    /// The NIPS 1995 paper, which omits the `m2 l1 lc2 dtheta1^2 sin(theta2)` term.
    Nips,
}

/// Constants of the acrobot, defaulting to Gymnasium's class attributes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcrobotParams {
    /// Integration time step, s (0.2).
    pub dt: f64,
    /// Length of link 1, m (1.0).
    pub link_length_1: f64,
    /// Length of link 2, m (1.0).
    pub link_length_2: f64,
    /// Mass of link 1, kg (1.0).
    pub link_mass_1: f64,
    /// Mass of link 2, kg (1.0).
    pub link_mass_2: f64,
    /// Centre of mass of link 1, m (0.5).
    pub link_com_pos_1: f64,
    /// Centre of mass of link 2, m (0.5).
    pub link_com_pos_2: f64,
    /// Moment of inertia of both links (1.0).
    pub link_moi: f64,
    /// Bound on `|dtheta1|` (4 pi).
    pub max_vel_1: f64,
    /// Bound on `|dtheta2|` (9 pi).
    pub max_vel_2: f64,
    /// Torques of actions 0, 1, 2 (-1, 0, +1).
    pub avail_torque: [f64; 3],
    /// Uniform torque noise amplitude (0: none).
    pub torque_noise_max: f64,
    /// Equations of motion.
    pub variant: AcrobotDynamicsVariant,
}

impl Default for AcrobotParams {
    fn default() -> Self {
        Self {
            dt: 0.2,
            link_length_1: 1.0,
            link_length_2: 1.0,
            link_mass_1: 1.0,
            link_mass_2: 1.0,
            link_com_pos_1: 0.5,
            link_com_pos_2: 0.5,
            link_moi: 1.0,
            max_vel_1: 4.0 * PI,
            max_vel_2: 9.0 * PI,
            avail_torque: [-1.0, 0.0, 1.0],
            torque_noise_max: 0.0,
            variant: AcrobotDynamicsVariant::Book,
        }
    }
}

/// The acrobot's physics: state `[theta1, theta2, dtheta1, dtheta2]` in float64.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct AcrobotDynamics {
    /// `[theta1, theta2, dtheta1, dtheta2]`, exactly Gymnasium's `env.unwrapped.state`.
    pub state: [f64; 4],
    /// Constants.
    pub params: AcrobotParams,
}

/// Gymnasium's `wrap(x, m, M)`: shifts `x` by `M - m` until `m <= x <= M`.
///
/// Non-finite `x` is returned unchanged (Gymnasium's loop would never end on an infinity).
#[inline]
pub fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    if !x.is_finite() {
        return x;
    }
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// Gymnasium's `bound(x, m, M)`: Python's `min(max(x, m), M)` (NaN passes through).
#[inline]
pub fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    let y = if m > x { m } else { x };
    if big_m < y { big_m } else { y }
}

/// Gymnasium's `rk4(derivs, y0, [0, dt])`: one classical Runge–Kutta step of `dt`.
///
/// `y0` is the augmented state (the last element is the torque, whose derivative is 0).
#[inline]
pub fn rk4<const N: usize>(
    derivs: impl Fn(&[f64; N]) -> [f64; N],
    y0: &[f64; N],
    dt: f64,
) -> [f64; N] {
    // t = [0, dt]: `dt = t[i + 1] - this` is dt - 0 = dt.
    let dt2 = dt / 2.0;
    let axpy = |y: &[f64; N], h: f64, k: &[f64; N]| -> [f64; N] {
        std::array::from_fn(|i| y[i] + h * k[i])
    };
    let k1 = derivs(y0);
    let k2 = derivs(&axpy(y0, dt2, &k1));
    let k3 = derivs(&axpy(y0, dt2, &k2));
    let k4 = derivs(&axpy(y0, dt, &k3));
    let h = dt / 6.0;
    // y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), elementwise, left to right.
    std::array::from_fn(|i| y0[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

impl AcrobotDynamics {
    /// Default-constant dynamics at `state` (a state as Gymnasium's `env.unwrapped.state`).
    pub fn at(state: [f64; 4]) -> Self {
        Self {
            state,
            ..Self::default()
        }
    }

    /// Dynamics hanging straight down at rest.
    pub fn new(params: AcrobotParams) -> Self {
        Self {
            state: [0.0; 4],
            params,
        }
    }

    /// Gymnasium's `_dsdt(s_augmented)`: `[theta1, theta2, dtheta1, dtheta2, torque]` to its
    /// time derivative.
    #[inline]
    pub fn dsdt(&self, s: &[f64; 5]) -> [f64; 5] {
        let p = &self.params;
        let m1 = p.link_mass_1;
        let m2 = p.link_mass_2;
        let l1 = p.link_length_1;
        let lc1 = p.link_com_pos_1;
        let lc2 = p.link_com_pos_2;
        let i1 = p.link_moi;
        let i2 = p.link_moi;
        let g = 9.8;
        let a = s[4];
        let [theta1, theta2, dtheta1, dtheta2] = [s[0], s[1], s[2], s[3]];
        let cos_t2 = theta2.cos();
        let sin_t2 = theta2.sin();
        let d1 = m1 * pow2(lc1) + m2 * (pow2(l1) + pow2(lc2) + 2.0 * l1 * lc2 * cos_t2) + i1 + i2;
        let d2 = m2 * (pow2(lc2) + l1 * lc2 * cos_t2) + i2;
        let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
        let phi1 = -m2 * l1 * lc2 * pow2(dtheta2) * sin_t2
            - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin_t2
            + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
            + phi2;
        let ddtheta2 = match p.variant {
            AcrobotDynamicsVariant::Nips => {
                (a + d2 / d1 * phi1 - phi2) / (m2 * pow2(lc2) + i2 - pow2(d2) / d1)
            }
            AcrobotDynamicsVariant::Book => {
                (a + d2 / d1 * phi1 - m2 * l1 * lc2 * pow2(dtheta1) * sin_t2 - phi2)
                    / (m2 * pow2(lc2) + i2 - pow2(d2) / d1)
            }
        };
        let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
        [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
    }

    /// One RK4 step of `dt` under `torque` (already including any noise), followed by
    /// Gymnasium's wrapping of the angles to `[-pi, pi]` and bounding of the velocities.
    /// Returns whether the tip is above the target height.
    #[inline]
    pub fn step_dynamics(&mut self, torque: f64) -> bool {
        let s = self.state;
        let s_augmented = [s[0], s[1], s[2], s[3], torque];
        let ns = rk4(|y| self.dsdt(y), &s_augmented, self.params.dt);
        let p = &self.params;
        self.state = [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            bound(ns[2], -p.max_vel_1, p.max_vel_1),
            bound(ns[3], -p.max_vel_2, p.max_vel_2),
        ];
        self.is_terminal()
    }

    /// `-cos(theta1) - cos(theta2 + theta1) > 1.0`.
    #[inline]
    pub fn is_terminal(&self) -> bool {
        let s = self.state;
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }

    /// `[cos(theta1), sin(theta1), cos(theta2), sin(theta2), dtheta1, dtheta2]` as float32.
    #[inline]
    pub fn observation(&self) -> [f32; 6] {
        let s = self.state;
        [
            s[0].cos() as f32,
            s[0].sin() as f32,
            s[1].cos() as f32,
            s[1].sin() as f32,
            s[2] as f32,
            s[3] as f32,
        ]
    }
}

/// Acrobot as an [`Env`](rlforge_core::Env): `Discrete(3)` actions (torque -1, 0, +1 on the
/// middle joint), observation `[cos t1, sin t1, cos t2, sin t2, dt1, dt2]` in
/// `Box(-[1, 1, 1, 1, 4pi, 9pi], [1, 1, 1, 1, 4pi, 9pi], f32)`, reward -1 per step (0 on
/// the terminal step), terminated when the tip is above the target height.
/// `Acrobot::new()` has Gymnasium's book dynamics and reset `U(-0.1, 0.1)^4` cast to
/// float32; `with_params` takes other constants (e.g. NIPS dynamics, another `dt`;
/// erroring on non-finite values or negative torque noise) and `with_reset_bounds(low,
/// high)` another reset range. No time limit: use [`make`](crate::make) (`Acrobot-v1`, 500
/// steps) or wrap it in a `TimeLimit`.
pub type Acrobot = ClassicControl<AcrobotDynamics>;

impl Dynamics for AcrobotDynamics {
    const NAME: &'static str = "Acrobot";
    const RESET_BOUNDS: (f64, f64) = (-0.1, 0.1);
    type Params = AcrobotParams;
    type Action = i64;
    type Observation = [f32; 6];

    fn build(params: AcrobotParams) -> Result<(Self, Spaces), EnvsError> {
        classic::check_finite(
            Self::NAME,
            &[
                ("dt", params.dt),
                ("link_length_1", params.link_length_1),
                ("link_length_2", params.link_length_2),
                ("link_mass_1", params.link_mass_1),
                ("link_mass_2", params.link_mass_2),
                ("link_com_pos_1", params.link_com_pos_1),
                ("link_com_pos_2", params.link_com_pos_2),
                ("link_moi", params.link_moi),
                ("max_vel_1", params.max_vel_1),
                ("max_vel_2", params.max_vel_2),
                ("torque_noise_max", params.torque_noise_max),
            ],
        )?;
        classic::check_non_negative(Self::NAME, &[("torque_noise_max", params.torque_noise_max)])?;
        let high = [
            1.0,
            1.0,
            1.0,
            1.0,
            params.max_vel_1 as f32,
            params.max_vel_2 as f32,
        ];
        let low = high.map(|h| -h);
        let spaces = Spaces {
            observation: Space::box_f32(&low, &high)?,
            action: Space::discrete(3)?,
        };
        Ok((Self::new(params), spaces))
    }

    fn reset(&mut self, rng: &mut Generator, (low, high): (f64, f64)) {
        // self.np_random.uniform(low, high, size=(4,)).astype(np.float32)
        for v in self.state.iter_mut() {
            *v = rng.uniform(low, high) as f32 as f64;
        }
    }

    #[inline]
    fn step(&mut self, action: i64, rng: &mut Generator, _terminated_before: bool) -> (f64, bool) {
        let p = &self.params;
        let mut torque = p.avail_torque[action as usize];
        if p.torque_noise_max > 0.0 {
            torque += rng.uniform(-p.torque_noise_max, p.torque_noise_max);
        }
        let terminated = self.step_dynamics(torque);
        (if terminated { 0.0 } else { -1.0 }, terminated)
    }

    #[inline]
    fn observe(&self) -> [f32; 6] {
        self.observation()
    }

    fn render(&self) -> Result<RgbFrame, EnvsError> {
        render_acrobot(&self.state, &self.params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_bound_match_python_helpers() {
        assert_eq!(wrap(360.0, -180.0, 180.0), 0.0);
        assert_eq!(wrap(-190.0, -180.0, 180.0), 170.0);
        assert_eq!(wrap(180.0, -180.0, 180.0), 180.0);
        assert_eq!(wrap(f64::INFINITY, -1.0, 1.0), f64::INFINITY);
        assert_eq!(bound(5.0, -1.0, 1.0), 1.0);
        assert_eq!(bound(-5.0, -1.0, 1.0), -1.0);
        assert!(bound(f64::NAN, -1.0, 1.0).is_nan());
    }

    #[test]
    fn rk4_is_exact_for_cubic_and_accurate_for_exponential() {
        // y' = 3 t^2 written autonomously with t as a state: y(1) = 1 exactly for RK4.
        let out = rk4(|y: &[f64; 2]| [3.0 * y[1] * y[1], 1.0], &[0.0, 0.0], 1.0);
        assert!((out[0] - 1.0).abs() < 1e-15);
        // y' = y: RK4's one-step factor is 1 + h + h^2/2 + h^3/6 + h^4/24.
        let h: f64 = 0.2;
        let out = rk4(|y: &[f64; 1]| [y[0]], &[1.0], h);
        let factor = 1.0 + h + h * h / 2.0 + h.powi(3) / 6.0 + h.powi(4) / 24.0;
        assert!((out[0] - factor).abs() < 1e-15);
    }

    #[test]
    fn hanging_at_rest_is_an_equilibrium() {
        let mut d = AcrobotDynamics::default();
        assert!(!d.step_dynamics(0.0));
        for v in d.state {
            assert!(v.abs() < 1e-12, "{:?}", d.state);
        }
    }

    #[test]
    fn upright_is_terminal_and_down_is_not() {
        let mut d = AcrobotDynamics::default();
        assert!(!d.is_terminal());
        d.state = [PI, 0.0, 0.0, 0.0];
        assert!(d.is_terminal());
    }

    #[test]
    fn nips_drops_the_centripetal_term() {
        let book = AcrobotDynamics::default();
        let nips = AcrobotDynamics::new(AcrobotParams {
            variant: AcrobotDynamicsVariant::Nips,
            ..AcrobotParams::default()
        });
        let s = [0.3, 0.7, 1.5, -0.5, 0.0];
        // With dtheta1 = 0 the two variants coincide; otherwise they differ.
        let s0 = [0.3, 0.7, 0.0, -0.5, 0.0];
        assert_eq!(book.dsdt(&s0), nips.dsdt(&s0));
        assert_ne!(book.dsdt(&s)[3], nips.dsdt(&s)[3]);
    }
}
