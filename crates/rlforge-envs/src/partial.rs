//! Partially observed variants: [`MaskVelocity`] zeroes chosen observation elements (e.g.
//! CartPole's velocities, rl-zoo's `CartPoleNoVel`), [`ObservationNoise`] adds seeded
//! Gaussian noise to every observation.

use rlforge_core::error::check_len;
use rlforge_core::{ActionRef, CoreError, Env, Info, Render, RenderMode, Rng, Space, StepInfo};

use crate::cartpole::CartPole;
use crate::error::EnvsError;

/// Zeroes the observation elements `dims` (the observation keeps its shape and space).
///
/// Keeping the shape, instead of removing the elements, matches rl-zoo's
/// `MaskVelocityWrapper` (`CartPoleNoVel-v1`) and keeps agents' input sizes unchanged.
#[derive(Clone, Debug)]
pub struct MaskVelocity<E> {
    env: E,
    dims: Vec<usize>,
}

impl MaskVelocity<CartPole> {
    /// CartPole without its velocities: observation elements 1 (`x_dot`) and 3
    /// (`theta_dot`) are always 0.
    pub fn cartpole(env: CartPole) -> Result<Self, EnvsError> {
        MaskVelocity::new(env, vec![1, 3])
    }
}

impl<E: Env> MaskVelocity<E> {
    /// Masks `dims`; each must index the observation buffer and the observation space must
    /// contain 0 there (so masked observations stay in the space).
    pub fn new(env: E, dims: Vec<usize>) -> Result<Self, EnvsError> {
        let n = env.obs_len();
        let space = env.observation_space();
        let b = space.as_box().ok_or_else(|| CoreError::UnsupportedSpace {
            component: "MaskVelocity",
            expected: "a Box observation space",
            found: space.to_string(),
        })?;
        for &d in &dims {
            if d >= n || !(b.low()[d] <= 0.0 && b.high()[d] >= 0.0) {
                return Err(EnvsError::InvalidParam {
                    id: "MaskVelocity".to_owned(),
                    field: "dims".to_owned(),
                    value: format!("{dims:?}"),
                    expected: format!("indices below {n} whose bounds contain 0"),
                });
            }
        }
        Ok(Self { env, dims })
    }

    /// The masked indices.
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    #[inline]
    fn mask(&self, obs: &mut [f32]) {
        for &d in &self.dims {
            obs[d] = 0.0;
        }
    }
}

impl<E: Env> Env for MaskVelocity<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }

    fn action_space(&self) -> &Space {
        self.env.action_space()
    }

    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        self.env.reset_into(seed, obs, info)?;
        self.mask(obs);
        Ok(())
    }

    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        let s = self.env.step_into(action, obs, info)?;
        self.mask(obs);
        Ok(s)
    }

    fn render_modes(&self) -> &[RenderMode] {
        self.env.render_modes()
    }

    fn render(&mut self, mode: RenderMode) -> rlforge_core::error::Result<Render> {
        self.env.render(mode)
    }
}

/// Stream index of the noise generator derived from a reset seed (`Rng::child(seed, 1)`),
/// so the noise is independent of the env's own stream (`Rng::seed_from_u64(seed)`).
const NOISE_STREAM: u64 = 1;

/// Adds independent `N(0, std[i]^2)` noise to observation element `i` after every reset and
/// step. The noise generator is seeded at construction and re-derived from the seed of
/// every seeded reset, so an episode is a function of its seed.
///
/// The observation space becomes the unbounded box of the same shape, since noise can push
/// an observation past the original bounds.
#[derive(Clone, Debug)]
pub struct ObservationNoise<E> {
    env: E,
    std: Vec<f64>,
    rng: Rng,
    space: Space,
}

impl<E: Env> ObservationNoise<E> {
    /// The same standard deviation `std >= 0` for every element.
    pub fn new(env: E, std: f64, seed: u64) -> Result<Self, EnvsError> {
        let n = env.obs_len();
        Self::per_element(env, vec![std; n], seed)
    }

    /// One standard deviation per observation element.
    pub fn per_element(env: E, std: Vec<f64>, seed: u64) -> Result<Self, EnvsError> {
        let n = env.obs_len();
        if std.len() != n || std.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(EnvsError::InvalidParam {
                id: "ObservationNoise".to_owned(),
                field: "std".to_owned(),
                value: format!("{std:?}"),
                expected: format!("{n} finite numbers >= 0"),
            });
        }
        let inner = env.observation_space();
        if inner.as_box().is_none() {
            return Err(CoreError::UnsupportedSpace {
                component: "ObservationNoise",
                expected: "a Box observation space",
                found: inner.to_string(),
            }
            .into());
        }
        let space = Space::box_f32(&vec![f32::NEG_INFINITY; n], &vec![f32::INFINITY; n])?;
        Ok(Self {
            env,
            std,
            rng: Rng::child(seed, NOISE_STREAM),
            space,
        })
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    #[inline]
    fn add_noise(&mut self, obs: &mut [f32]) {
        for (o, &s) in obs.iter_mut().zip(&self.std) {
            if s > 0.0 {
                *o = (*o as f64 + s * self.rng.normal()) as f32;
            }
        }
    }
}

impl<E: Env> Env for ObservationNoise<E> {
    fn observation_space(&self) -> &Space {
        &self.space
    }

    fn action_space(&self) -> &Space {
        self.env.action_space()
    }

    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        check_len("observation", obs.len(), self.std.len())?;
        if let Some(seed) = seed {
            self.rng = Rng::child(seed, NOISE_STREAM);
        }
        self.env.reset_into(seed, obs, info)?;
        self.add_noise(obs);
        Ok(())
    }

    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        let s = self.env.step_into(action, obs, info)?;
        self.add_noise(obs);
        Ok(s)
    }

    fn render_modes(&self) -> &[RenderMode] {
        self.env.render_modes()
    }

    fn render(&mut self, mode: RenderMode) -> rlforge_core::error::Result<Render> {
        self.env.render(mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pendulum::Pendulum;

    #[test]
    fn cartpole_velocities_are_zero_and_positions_untouched() {
        let mut plain = CartPole::new();
        let mut masked = MaskVelocity::cartpole(CartPole::new()).unwrap();
        let (a, _) = plain.reset(Some(5)).unwrap();
        let (b, _) = masked.reset(Some(5)).unwrap();
        assert_eq!((b[0], b[1], b[2], b[3]), (a[0], 0.0, a[2], 0.0));
        for _ in 0..5 {
            let a = plain.step(ActionRef::Discrete(1)).unwrap();
            let b = masked.step(ActionRef::Discrete(1)).unwrap();
            assert_eq!(b.obs, vec![a.obs[0], 0.0, a.obs[2], 0.0]);
            assert_eq!(a.reward, b.reward);
            assert!(masked.observation_space().contains_buffer(&b.obs));
        }
    }

    #[test]
    fn mask_rejects_bad_dims() {
        assert!(MaskVelocity::new(CartPole::new(), vec![4]).is_err());
        // Pendulum's cos(theta) bound [-1, 1] contains 0; index 9 does not exist.
        assert!(MaskVelocity::new(Pendulum::new(), vec![0]).is_ok());
        assert!(MaskVelocity::new(Pendulum::new(), vec![9]).is_err());
    }

    #[test]
    fn noise_is_seeded_and_has_the_right_spread() {
        let run = |seed| {
            let mut env = ObservationNoise::new(CartPole::new(), 0.5, 99).unwrap();
            env.reset(Some(seed)).unwrap().0
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        // Noise minus the clean observation has standard deviation ~0.5.
        let mut env = ObservationNoise::new(CartPole::new(), 0.5, 7).unwrap();
        let mut clean = CartPole::new();
        let (mut s1, mut s2, mut n) = (0.0, 0.0, 0.0);
        for seed in 0..500 {
            let noisy = env.reset(Some(seed)).unwrap().0;
            let exact = clean.reset(Some(seed)).unwrap().0;
            for (x, y) in noisy.iter().zip(&exact) {
                let d = (*x - *y) as f64;
                s1 += d;
                s2 += d * d;
                n += 1.0;
            }
        }
        let mean = s1 / n;
        let sd = (s2 / n - mean * mean).sqrt();
        assert!(mean.abs() < 0.05, "{mean}");
        assert!((sd - 0.5).abs() < 0.03, "{sd}");
        assert!(ObservationNoise::new(CartPole::new(), -1.0, 0).is_err());
    }
}
