//! Wrappers (Gymnasium `gymnasium/wrappers`): each is a generic struct over `E: Env` that is
//! itself an `Env`, so they stack, monomorphise in vector envs and also wrap
//! `Box<dyn Env>`.
//!
//! | wrapper | Gymnasium 1.x counterpart |
//! |---|---|
//! | [`TimeLimit`] | `TimeLimit` |
//! | [`OrderEnforcing`] | `OrderEnforcing` (plus: no step after the episode ended) |
//! | [`RecordEpisodeStatistics`] | `RecordEpisodeStatistics` (without wall-clock time) |
//! | [`CheckFinite`] | the NaN/inf part of `PassiveEnvChecker`, as errors |
//! | [`ClipAction`], [`RescaleAction`] | `ClipAction`, `RescaleAction` |
//! | [`NormalizeObservation`], [`NormalizeReward`] | same names |
//! | [`FlattenObservation`], [`FrameStack`] | `FlattenObservation`, `FrameStackObservation` |
//! | [`TransformObservation`], [`TransformReward`] | same names |

mod action;
mod common;
mod observation;
mod reward;

pub use action::{ClipAction, RescaleAction};
pub use common::{
    CheckFinite, EPISODE_LENGTH, EPISODE_RETURN, OrderEnforcing, RecordEpisodeStatistics, TimeLimit,
};
pub use observation::{
    FlattenObservation, FramePadding, FrameStack, NormalizeObservation, TransformObservation,
};
pub use reward::{NormalizeReward, NormalizeRewardState, TransformReward};

/// Implements `inner`, `inner_mut` and `into_inner` for a wrapper whose wrapped env is the
/// field `env`.
macro_rules! wrapper_access {
    ($name:ident $(, $extra:ident)*) => {
        impl<E: $crate::Env $(, $extra)*> $name<E $(, $extra)*> {
            /// The wrapped env.
            pub fn inner(&self) -> &E {
                &self.env
            }
            /// The wrapped env, mutably.
            pub fn inner_mut(&mut self) -> &mut E {
                &mut self.env
            }
            /// Unwraps.
            pub fn into_inner(self) -> E {
                self.env
            }
        }
    };
}
pub(crate) use wrapper_access;

/// Forwards `render_modes` and `render` to `self.env`.
macro_rules! forward_render {
    () => {
        fn render_modes(&self) -> &[$crate::RenderMode] {
            self.env.render_modes()
        }
        fn render(&mut self, mode: $crate::RenderMode) -> $crate::error::Result<$crate::Render> {
            self.env.render(mode)
        }
    };
}
pub(crate) use forward_render;

/// Helpers shared by the wrapper tests.
#[cfg(test)]
pub(crate) mod test_util {
    use crate::env::{ActionRef, Env, Info, Status, StepInfo};
    use crate::error::Result;
    use crate::space::Space;

    /// Echoes the (checked) continuous action as the observation; reset observation
    /// `[-1, -1]`; reward = step number; terminates at step `term_at` if given.
    #[derive(Debug, Clone)]
    pub struct EchoEnv {
        pub obs_space: Space,
        pub act_space: Space,
        pub term_at: Option<u64>,
        pub t: u64,
    }

    impl EchoEnv {
        pub fn new(low: f32, high: f32, term_at: Option<u64>) -> Self {
            Self {
                obs_space: Space::box_uniform(-10.0, 10.0, &[2]).unwrap(),
                act_space: Space::box_f32(&[low; 2], &[high; 2]).unwrap(),
                term_at,
                t: 0,
            }
        }
    }

    impl Env for EchoEnv {
        fn observation_space(&self) -> &Space {
            &self.obs_space
        }
        fn action_space(&self) -> &Space {
            &self.act_space
        }
        fn reset_into(&mut self, _: Option<u64>, obs: &mut [f32], _: &mut Info) -> Result<()> {
            self.t = 0;
            obs.copy_from_slice(&[-1.0, -1.0]);
            Ok(())
        }
        fn step_into(
            &mut self,
            action: ActionRef<'_>,
            obs: &mut [f32],
            _: &mut Info,
        ) -> Result<StepInfo> {
            self.act_space.check_action(action)?;
            obs.copy_from_slice(action.continuous()?);
            self.t += 1;
            let status = if Some(self.t) == self.term_at {
                Status::Terminated
            } else {
                Status::Running
            };
            Ok(StepInfo::new(self.t as f64, status))
        }
    }
}
