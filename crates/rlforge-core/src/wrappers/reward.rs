//! Reward wrappers: [`NormalizeReward`] and [`TransformReward`].

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::env::{ActionRef, Env, Info, StepInfo};
use crate::error::{CoreError, Result};
use crate::running_stats::RunningMeanStd;
use crate::space::Space;

use super::{forward_render, wrapper_access};

/// The saved state of a [`NormalizeReward`]: the return statistics and the running
/// discounted return.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalizeRewardState {
    /// Statistics of the discounted return (one element).
    pub return_rms: RunningMeanStd,
    /// The running discounted return `G <- gamma * G * (1 - terminated) + r`.
    pub discounted_return: f64,
}

/// Scales rewards so that the discounted return has roughly unit variance (Gymnasium 1.x
/// `NormalizeReward`, after OpenAI baselines' `VecNormalize`).
///
/// Each step: `G <- gamma * G * (1 - terminated) + r`; `G` updates the running variance
/// (unless frozen); the reward returned is `r / sqrt(var(G) + epsilon)`. As in Gymnasium,
/// the mean is not subtracted (baselines issue #538), `G` is zeroed only by termination
/// (not by truncation or `reset`).
#[derive(Debug, Clone)]
pub struct NormalizeReward<E> {
    env: E,
    state: NormalizeRewardState,
    gamma: f64,
    epsilon: f64,
    update: bool,
}

impl<E: Env> NormalizeReward<E> {
    /// Wraps `env` with discount `gamma` in `[0, 1]` and Gymnasium's `epsilon = 1e-8`.
    pub fn new(env: E, gamma: f64) -> Result<Self> {
        Self::with_epsilon(env, gamma, 1e-8)
    }

    /// Wraps `env` with discount `gamma` in `[0, 1]` and `epsilon > 0`.
    pub fn with_epsilon(env: E, gamma: f64, epsilon: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&gamma) {
            return Err(CoreError::InvalidConfig {
                field: "gamma",
                value: gamma.to_string(),
                expected: "a discount factor in [0, 1]",
            });
        }
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(CoreError::InvalidConfig {
                field: "epsilon",
                value: epsilon.to_string(),
                expected: "a finite positive number",
            });
        }
        Ok(Self {
            env,
            state: NormalizeRewardState {
                return_rms: RunningMeanStd::new(1),
                discounted_return: 0.0,
            },
            gamma,
            epsilon,
            update: true,
        })
    }

    /// The current state (for checkpoints).
    pub fn state(&self) -> &NormalizeRewardState {
        &self.state
    }

    /// Restores a saved state after validating it.
    pub fn set_state(&mut self, state: NormalizeRewardState) -> Result<()> {
        state.return_rms.validate(1)?;
        if !state.discounted_return.is_finite() {
            return Err(CoreError::InvalidConfig {
                field: "discounted_return",
                value: state.discounted_return.to_string(),
                expected: "a finite number",
            });
        }
        self.state = state;
        Ok(())
    }

    /// Whether steps update the statistics.
    pub fn update_running_mean(&self) -> bool {
        self.update
    }

    /// Freezes (`false`) or resumes (`true`) the statistics; freeze for evaluation.
    pub fn set_update_running_mean(&mut self, update: bool) {
        self.update = update;
    }
}
wrapper_access!(NormalizeReward);

impl<E: Env> Env for NormalizeReward<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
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
        let mut s = self.env.step_into(action, obs, info)?;
        let not_terminal = if s.status.is_terminated() { 0.0 } else { 1.0 };
        self.state.discounted_return =
            self.state.discounted_return * self.gamma * not_terminal + s.reward;
        if self.update {
            self.state
                .return_rms
                .update_scalar(self.state.discounted_return);
        }
        s.reward /= (self.state.return_rms.var[0] + self.epsilon).sqrt();
        Ok(s)
    }
    forward_render!();
}

/// Applies `f` to every reward (Gymnasium `TransformReward`).
pub struct TransformReward<E, F> {
    env: E,
    f: F,
}

impl<E, F> fmt::Debug for TransformReward<E, F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TransformReward").finish_non_exhaustive()
    }
}

impl<E: Env, F: FnMut(f64) -> f64 + Send> TransformReward<E, F> {
    /// Wraps `env` with the reward map `f`.
    pub fn new(env: E, f: F) -> Self {
        Self { env, f }
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
}

impl<E: Env, F: FnMut(f64) -> f64 + Send> Env for TransformReward<E, F> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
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
        let mut s = self.env.step_into(action, obs, info)?;
        s.reward = (self.f)(s.reward);
        Ok(s)
    }
    forward_render!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Status;
    use crate::running_stats::RMS_INITIAL_COUNT;
    use crate::testing::broken::{BrokenEnv, Bug};
    use crate::wrappers::test_util::EchoEnv;

    /// Gymnasium's NormalizeReward computed independently: discounted returns
    /// `G_t = gamma * G_{t-1} * (1 - terminated_t) + r_t`, their variance with the RMS prior
    /// by the two-pass formula, and `r_t / sqrt(var_t + eps)`.
    fn reference(rewards: &[(f64, Status)], gamma: f64) -> Vec<f64> {
        let mut g = 0.0;
        let mut gs = Vec::new();
        let mut out = Vec::new();
        for &(r, status) in rewards {
            g = g * gamma * if status.is_terminated() { 0.0 } else { 1.0 } + r;
            gs.push(g);
            let n = gs.len() as f64;
            let m = gs.iter().sum::<f64>() / n;
            let v = gs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
            let c = RMS_INITIAL_COUNT;
            let tot = c + n;
            let var = (c + v * n + m * m * c * n / tot) / tot;
            out.push(r / (var + 1e-8).sqrt());
        }
        out
    }

    #[test]
    fn normalize_reward_matches_gymnasium_reference() {
        let gamma = 0.9;
        let mut raw = BrokenEnv::new(Bug::None);
        let mut env = NormalizeReward::new(BrokenEnv::new(Bug::None), gamma).unwrap();
        raw.reset(Some(2)).unwrap();
        env.reset(Some(2)).unwrap();
        let mut raw_steps = Vec::new();
        let mut got = Vec::new();
        for t in 0..45 {
            let a = ActionRef::Discrete(t % 3);
            let r = raw.step(a).unwrap();
            let s = env.step(a).unwrap();
            assert_eq!(r.status, s.status);
            raw_steps.push((r.reward, r.status));
            got.push(s.reward);
            if r.status.is_done() {
                raw.reset(None).unwrap();
                env.reset(None).unwrap();
            }
        }
        assert!(raw_steps.iter().any(|(_, s)| s.is_terminated()));
        for (g, w) in got.iter().zip(reference(&raw_steps, gamma)) {
            assert!((g - w).abs() < 1e-9 * w.abs().max(1.0), "{g} {w}");
        }
    }

    #[test]
    fn normalize_reward_state_round_trips_and_freezes() {
        let mut env = NormalizeReward::new(EchoEnv::new(-1.0, 1.0, Some(4)), 0.99).unwrap();
        env.reset(None).unwrap();
        for _ in 0..3 {
            env.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap();
        }
        let json = serde_json::to_string(env.state()).unwrap();
        let restored: NormalizeRewardState = serde_json::from_str(&json).unwrap();
        assert_eq!(&restored, env.state());
        let mut twin = NormalizeReward::new(EchoEnv::new(-1.0, 1.0, Some(4)), 0.99).unwrap();
        twin.set_state(restored).unwrap();
        twin.inner_mut().t = env.inner().t;
        let a = env.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap();
        let b = twin.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap();
        assert_eq!(a.reward, b.reward);
        env.set_update_running_mean(false);
        let frozen = env.state().return_rms.clone();
        env.reset(None).unwrap();
        env.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap();
        assert_eq!(env.state().return_rms, frozen);
        assert!(NormalizeReward::new(EchoEnv::new(-1.0, 1.0, None), 1.5).is_err());
        assert!(NormalizeReward::with_epsilon(EchoEnv::new(-1.0, 1.0, None), 0.9, -1.0).is_err());
    }

    #[test]
    fn transform_reward_applies_the_closure() {
        let mut env = TransformReward::new(EchoEnv::new(-1.0, 1.0, None), |r| 10.0 * r + 1.0);
        env.reset(None).unwrap();
        assert_eq!(
            env.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap().reward,
            11.0
        );
        assert_eq!(
            env.step(ActionRef::Continuous(&[0.0, 0.0])).unwrap().reward,
            21.0
        );
    }
}
