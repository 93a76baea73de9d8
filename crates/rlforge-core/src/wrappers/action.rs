//! Action wrappers for `Box` action spaces: [`ClipAction`] and [`RescaleAction`].

use crate::env::{ActionRef, Env, Info, StepInfo};
use crate::error::{CoreError, Result};
use crate::space::{BoxSpace, Space};

use super::{forward_render, wrapper_access};

fn inner_box(component: &'static str, space: &Space, finite: bool) -> Result<BoxSpace> {
    match space {
        Space::Box(b) if !finite || b.is_bounded() => Ok(b.clone()),
        other => Err(CoreError::UnsupportedSpace {
            component,
            expected: if finite {
                "a Box action space with finite bounds"
            } else {
                "a Box action space"
            },
            found: other.to_string(),
        }),
    }
}

/// Clips continuous actions into the env's `Box` action space (Gymnasium 1.x `ClipAction`).
///
/// As in Gymnasium 1.x, the wrapper's action space is the unbounded box of the same shape,
/// so any finite action of the right length is accepted (NaN still is not).
#[derive(Debug, Clone)]
pub struct ClipAction<E> {
    env: E,
    inner_space: BoxSpace,
    action_space: Space,
    scratch: Vec<f32>,
}

impl<E: Env> ClipAction<E> {
    /// Wraps `env`, whose action space must be a `Box`.
    pub fn new(env: E) -> Result<Self> {
        let inner_space = inner_box("ClipAction", env.action_space(), false)?;
        let n = inner_space.len();
        let action_space = Space::Box(BoxSpace::unbounded(
            inner_space.shape().to_vec(),
            inner_space.dtype(),
        ));
        Ok(Self {
            env,
            inner_space,
            action_space,
            scratch: vec![0.0; n],
        })
    }
}
wrapper_access!(ClipAction);

impl<E: Env> Env for ClipAction<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        self.action_space.check_action(action)?;
        let a = action.continuous()?;
        self.inner_space.clip_into(a, &mut self.scratch);
        self.env
            .step_into(ActionRef::Continuous(&self.scratch), obs, info)
    }
    forward_render!();
}

/// Affinely rescales a finite `Box` action space to `[min_action, max_action]`
/// (Gymnasium `RescaleAction`): the env receives `gradient * a + intercept` with
/// `gradient = (high - low) / (max - min)` and `intercept = low - gradient * min`,
/// computed in `f64` and clamped to `[low, high]` so `f32` rounding never leaves the space.
///
/// Actions outside `[min_action, max_action]` are rejected with
/// [`CoreError::ActionOutOfSpace`] naming the rescaled space.
#[derive(Debug, Clone)]
pub struct RescaleAction<E> {
    env: E,
    inner_space: BoxSpace,
    action_space: Space,
    gradient: Vec<f64>,
    intercept: Vec<f64>,
    scratch: Vec<f32>,
}

impl<E: Env> RescaleAction<E> {
    /// Rescales every element to `[min_action, max_action]`.
    pub fn new(env: E, min_action: f64, max_action: f64) -> Result<Self> {
        let n = env.action_space().buffer_len();
        Self::with_bounds(env, vec![min_action; n], vec![max_action; n])
    }

    /// Rescales element `i` to `[min_action[i], max_action[i]]`; needs
    /// `min_action[i] < max_action[i]`, both finite.
    pub fn with_bounds(env: E, min_action: Vec<f64>, max_action: Vec<f64>) -> Result<Self> {
        let inner_space = inner_box("RescaleAction", env.action_space(), true)?;
        let new_box = BoxSpace::new(
            min_action,
            max_action,
            inner_space.shape().to_vec(),
            inner_space.dtype(),
        )?;
        for (i, (&lo, &hi)) in new_box.low().iter().zip(new_box.high()).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(CoreError::InvalidBounds {
                    index: i,
                    low: lo,
                    high: hi,
                });
            }
        }
        let mut gradient = Vec::with_capacity(new_box.len());
        let mut intercept = Vec::with_capacity(new_box.len());
        for i in 0..new_box.len() {
            let (lo, hi) = (inner_space.low()[i], inner_space.high()[i]);
            let (min, max) = (new_box.low()[i], new_box.high()[i]);
            let g = (hi - lo) / (max - min);
            gradient.push(g);
            intercept.push(lo - g * min);
        }
        let n = new_box.len();
        Ok(Self {
            env,
            inner_space,
            action_space: Space::Box(new_box),
            gradient,
            intercept,
            scratch: vec![0.0; n],
        })
    }
}
wrapper_access!(RescaleAction);

impl<E: Env> Env for RescaleAction<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        self.action_space.check_action(action)?;
        let a = action.continuous()?;
        for i in 0..a.len() {
            let x = self.gradient[i] * a[i] as f64 + self.intercept[i];
            let x = x.clamp(self.inner_space.low()[i], self.inner_space.high()[i]);
            self.scratch[i] = x as f32;
        }
        self.env
            .step_into(ActionRef::Continuous(&self.scratch), obs, info)
    }
    forward_render!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::IdentityEnv;
    use crate::wrappers::test_util::EchoEnv;

    #[test]
    fn clip_action_clips_into_the_inner_box() {
        let mut env = ClipAction::new(EchoEnv::new(-2.0, 3.0, None)).unwrap();
        assert_eq!(
            env.action_space().to_string(),
            "Box(-inf, inf, [2], float32)"
        );
        env.reset(None).unwrap();
        assert_eq!(
            env.step(ActionRef::Continuous(&[5.0, -7.0])).unwrap().obs,
            [3.0, -2.0]
        );
        assert_eq!(
            env.step(ActionRef::Continuous(&[0.5, -1.5])).unwrap().obs,
            [0.5, -1.5]
        );
        assert!(matches!(
            env.step(ActionRef::Continuous(&[f32::NAN, 0.0])),
            Err(CoreError::ActionOutOfSpace { .. })
        ));
        assert!(matches!(
            env.step(ActionRef::Continuous(&[0.0])),
            Err(CoreError::ActionOutOfSpace { .. })
        ));
        assert!(matches!(
            env.step(ActionRef::Discrete(0)),
            Err(CoreError::ActionKind { .. })
        ));
        assert!(matches!(
            ClipAction::new(IdentityEnv::new(2, 5).unwrap()),
            Err(CoreError::UnsupportedSpace { .. })
        ));
    }

    #[test]
    fn rescale_action_maps_affinely() {
        let mut env = RescaleAction::new(EchoEnv::new(-2.0, 3.0, None), -1.0, 1.0).unwrap();
        assert_eq!(
            env.action_space(),
            &Space::box_uniform(-1.0, 1.0, &[2]).unwrap()
        );
        env.reset(None).unwrap();
        // low + (high - low) * (a - min) / (max - min)
        assert_eq!(
            env.step(ActionRef::Continuous(&[-1.0, 1.0])).unwrap().obs,
            [-2.0, 3.0]
        );
        assert_eq!(
            env.step(ActionRef::Continuous(&[0.0, 0.5])).unwrap().obs,
            [0.5, 1.75]
        );
        assert!(matches!(
            env.step(ActionRef::Continuous(&[1.5, 0.0])),
            Err(CoreError::ActionOutOfSpace { .. })
        ));
        let mut env = RescaleAction::with_bounds(
            EchoEnv::new(0.0, 1.0, None),
            vec![0.0, -4.0],
            vec![2.0, 4.0],
        )
        .unwrap();
        env.reset(None).unwrap();
        assert_eq!(
            env.step(ActionRef::Continuous(&[1.0, 2.0])).unwrap().obs,
            [0.5, 0.75]
        );
        // Degenerate or inverted target ranges and unbounded inner spaces are refused.
        assert!(RescaleAction::new(EchoEnv::new(0.0, 1.0, None), 1.0, 1.0).is_err());
        assert!(RescaleAction::new(EchoEnv::new(0.0, 1.0, None), 2.0, 1.0).is_err());
        let unbounded = ClipAction::new(EchoEnv::new(0.0, 1.0, None)).unwrap();
        assert!(matches!(
            RescaleAction::new(unbounded, -1.0, 1.0),
            Err(CoreError::UnsupportedSpace { .. })
        ));
    }

    #[test]
    fn rescaled_extremes_stay_inside_the_inner_space() {
        // 0.1 and 0.7 are not exact in f32; rounding must not leave [low, high].
        let inner = EchoEnv::new(0.1, 0.7, None);
        let mut env = RescaleAction::new(inner, -1.0, 1.0).unwrap();
        env.reset(None).unwrap();
        for a in [-1.0f32, 1.0, -0.999_999, 0.999_999] {
            assert!(env.step(ActionRef::Continuous(&[a, a])).is_ok(), "{a}");
        }
    }
}
