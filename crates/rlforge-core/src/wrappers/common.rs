//! Episode bookkeeping wrappers: [`TimeLimit`], [`OrderEnforcing`],
//! [`RecordEpisodeStatistics`] and the finite-value checker [`CheckFinite`].

use std::collections::VecDeque;

use crate::env::{ActionRef, Env, Info, Status, StepInfo};
use crate::error::{CoreError, Result, ValueSource};
use crate::space::Space;

use super::{forward_render, wrapper_access};

/// Truncates episodes after `max_episode_steps` steps (Gymnasium `TimeLimit`).
///
/// The step that reaches the limit returns `Truncated` unless the env itself returned
/// `Terminated` in that step: termination wins, so agents do not bootstrap from a true
/// terminal state.
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    env: E,
    max_episode_steps: u64,
    elapsed: u64,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `env`; `max_episode_steps` must be at least 1.
    pub fn new(env: E, max_episode_steps: u64) -> Result<Self> {
        if max_episode_steps == 0 {
            return Err(CoreError::InvalidConfig {
                field: "max_episode_steps",
                value: "0".into(),
                expected: "a positive number of steps",
            });
        }
        Ok(Self {
            env,
            max_episode_steps,
            elapsed: 0,
        })
    }

    /// The step limit.
    pub fn max_episode_steps(&self) -> u64 {
        self.max_episode_steps
    }

    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> u64 {
        self.elapsed
    }
}
wrapper_access!(TimeLimit);

impl<E: Env> Env for TimeLimit<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    #[inline]
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.elapsed = 0;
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
        self.elapsed += 1;
        s.status = s
            .status
            .truncated_if(self.elapsed >= self.max_episode_steps);
        Ok(s)
    }
    forward_render!();
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    NeverReset,
    Running,
    Ended(Status),
}

/// Enforces episode order: `step` before the first `reset`, or `step` after a step returned
/// `Terminated`/`Truncated` without a `reset` in between, is an error; so is `render`
/// before the first `reset`. Gymnasium's `OrderEnforcing` checks only the calls before the
/// first `reset`; stepping a finished episode is undefined there and an error here.
#[derive(Debug, Clone)]
pub struct OrderEnforcing<E> {
    env: E,
    phase: Phase,
}

impl<E: Env> OrderEnforcing<E> {
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        Self {
            env,
            phase: Phase::NeverReset,
        }
    }

    /// Whether `reset` has been called at least once.
    pub fn has_reset(&self) -> bool {
        self.phase != Phase::NeverReset
    }
}
wrapper_access!(OrderEnforcing);

impl<E: Env> Env for OrderEnforcing<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    #[inline]
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)?;
        self.phase = Phase::Running;
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        match self.phase {
            Phase::NeverReset => return Err(CoreError::StepBeforeReset),
            Phase::Ended(status) => return Err(CoreError::StepAfterEpisodeEnd { status }),
            Phase::Running => {}
        }
        let s = self.env.step_into(action, obs, info)?;
        if s.status.is_done() {
            self.phase = Phase::Ended(s.status);
        }
        Ok(s)
    }
    fn render_modes(&self) -> &[crate::RenderMode] {
        self.env.render_modes()
    }
    fn render(&mut self, mode: crate::RenderMode) -> Result<crate::Render> {
        if self.phase == Phase::NeverReset {
            return Err(CoreError::RenderBeforeReset);
        }
        self.env.render(mode)
    }
}

/// Info key of the episode return, set on the step that ends an episode.
pub const EPISODE_RETURN: &str = "episode_return";
/// Info key of the episode length (in steps), set on the step that ends an episode.
pub const EPISODE_LENGTH: &str = "episode_length";

/// Records episode returns and lengths (Gymnasium `RecordEpisodeStatistics`).
///
/// On the step that ends an episode, `info` gets [`EPISODE_RETURN`] (`Float`) and
/// [`EPISODE_LENGTH`] (`Int`), and both are pushed to bounded queues of the most recent
/// `buffer_length` episodes. Gymnasium's wall-clock `"t"` is left out so runs stay
/// deterministic.
#[derive(Debug, Clone)]
pub struct RecordEpisodeStatistics<E> {
    env: E,
    episode_return: f64,
    episode_length: u64,
    episode_count: u64,
    buffer_length: usize,
    return_queue: VecDeque<f64>,
    length_queue: VecDeque<u64>,
}

impl<E: Env> RecordEpisodeStatistics<E> {
    /// Wraps `env` keeping the last 100 episodes (Gymnasium's default).
    pub fn new(env: E) -> Self {
        Self {
            env,
            episode_return: 0.0,
            episode_length: 0,
            episode_count: 0,
            buffer_length: 100,
            return_queue: VecDeque::with_capacity(100),
            length_queue: VecDeque::with_capacity(100),
        }
    }

    /// Wraps `env` keeping the last `buffer_length >= 1` episodes.
    pub fn with_buffer_length(env: E, buffer_length: usize) -> Result<Self> {
        if buffer_length == 0 {
            return Err(CoreError::InvalidConfig {
                field: "buffer_length",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        let mut w = Self::new(env);
        w.buffer_length = buffer_length;
        Ok(w)
    }

    /// Returns of the most recent episodes, oldest first.
    pub fn return_queue(&self) -> &VecDeque<f64> {
        &self.return_queue
    }

    /// Lengths of the most recent episodes, oldest first.
    pub fn length_queue(&self) -> &VecDeque<u64> {
        &self.length_queue
    }

    /// Number of episodes finished so far.
    pub fn episode_count(&self) -> u64 {
        self.episode_count
    }

    /// Return accumulated so far in the current episode.
    pub fn current_return(&self) -> f64 {
        self.episode_return
    }

    /// Steps so far in the current episode.
    pub fn current_length(&self) -> u64 {
        self.episode_length
    }
}
wrapper_access!(RecordEpisodeStatistics);

impl<E: Env> Env for RecordEpisodeStatistics<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)?;
        self.episode_return = 0.0;
        self.episode_length = 0;
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        let s = self.env.step_into(action, obs, info)?;
        self.episode_return += s.reward;
        self.episode_length += 1;
        if s.status.is_done() {
            info.insert(EPISODE_RETURN, self.episode_return);
            info.insert(EPISODE_LENGTH, self.episode_length as i64);
            if self.return_queue.len() == self.buffer_length {
                self.return_queue.pop_front();
                self.length_queue.pop_front();
            }
            self.return_queue.push_back(self.episode_return);
            self.length_queue.push_back(self.episode_length);
            self.episode_count += 1;
            self.episode_return = 0.0;
            self.episode_length = 0;
        }
        Ok(s)
    }
    forward_render!();
}

/// Returns [`CoreError::NonFinite`] naming the source (action, observation or reward) and
/// the element index whenever a NaN or infinite value passes through: continuous actions
/// before they reach the env, observations after `reset`/`step`, rewards after `step`.
#[derive(Debug, Clone)]
pub struct CheckFinite<E> {
    env: E,
}

impl<E: Env> CheckFinite<E> {
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        Self { env }
    }
}
wrapper_access!(CheckFinite);

/// `Err(NonFinite)` for the first non-finite element of `xs`.
#[inline]
pub(crate) fn check_finite_f32(what: ValueSource, xs: &[f32]) -> Result<()> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(CoreError::NonFinite {
            what,
            index,
            value: xs[index] as f64,
        }),
    }
}

impl<E: Env> Env for CheckFinite<E> {
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)?;
        check_finite_f32(ValueSource::Observation, obs)
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        if let ActionRef::Continuous(a) = action {
            check_finite_f32(ValueSource::Action, a)?;
        }
        let s = self.env.step_into(action, obs, info)?;
        if !s.reward.is_finite() {
            return Err(CoreError::NonFinite {
                what: ValueSource::Reward,
                index: 0,
                value: s.reward,
            });
        }
        check_finite_f32(ValueSource::Observation, obs)?;
        Ok(s)
    }
    forward_render!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{InfiniteEnv, NanEnv, NanTarget, TwoStateMdp};
    use crate::wrappers::test_util::EchoEnv;

    fn statuses<E: Env>(env: &mut E, n: usize) -> Vec<Status> {
        let a = [0.0f32, 0.0];
        (0..n)
            .map(|_| {
                let act = if env.action_space().as_discrete().is_some() {
                    ActionRef::Discrete(0)
                } else {
                    ActionRef::Continuous(&a)
                };
                env.step(act).unwrap().status
            })
            .collect()
    }

    #[test]
    fn time_limit_truncates_and_resets_its_counter() {
        let mut env = TimeLimit::new(InfiniteEnv::new(), 3).unwrap();
        env.reset(Some(0)).unwrap();
        use Status::*;
        assert_eq!(statuses(&mut env, 3), [Running, Running, Truncated]);
        assert_eq!(env.elapsed_steps(), 3);
        env.reset(None).unwrap();
        assert_eq!(env.elapsed_steps(), 0);
        assert_eq!(statuses(&mut env, 3), [Running, Running, Truncated]);
        assert!(TimeLimit::new(InfiniteEnv::new(), 0).is_err());
    }

    #[test]
    fn time_limit_termination_wins() {
        let mut env = TimeLimit::new(EchoEnv::new(-1.0, 1.0, Some(3)), 3).unwrap();
        env.reset(None).unwrap();
        use Status::*;
        assert_eq!(statuses(&mut env, 3), [Running, Running, Terminated]);
        // Truncation one step before the terminal state.
        let mut env = TimeLimit::new(EchoEnv::new(-1.0, 1.0, Some(3)), 2).unwrap();
        env.reset(None).unwrap();
        assert_eq!(statuses(&mut env, 2), [Running, Truncated]);
    }

    #[test]
    fn order_enforcing_rejects_out_of_order_calls() {
        let mut env =
            OrderEnforcing::new(TimeLimit::new(TwoStateMdp::new(0.9).unwrap(), 2).unwrap());
        assert_eq!(
            env.step(ActionRef::Discrete(0)).unwrap_err(),
            CoreError::StepBeforeReset
        );
        assert_eq!(
            env.render(crate::RenderMode::Ansi).unwrap_err(),
            CoreError::RenderBeforeReset
        );
        assert!(!env.has_reset());
        env.reset(Some(1)).unwrap();
        assert!(env.render(crate::RenderMode::Ansi).is_ok());
        env.step(ActionRef::Discrete(0)).unwrap();
        assert_eq!(
            env.step(ActionRef::Discrete(0)).unwrap().status,
            Status::Truncated
        );
        assert_eq!(
            env.step(ActionRef::Discrete(0)).unwrap_err(),
            CoreError::StepAfterEpisodeEnd {
                status: Status::Truncated
            }
        );
        env.reset(None).unwrap();
        assert!(env.step(ActionRef::Discrete(1)).is_ok());
        // A failed inner step leaves the episode running.
        assert!(env.step(ActionRef::Discrete(7)).is_err());
        assert!(env.step(ActionRef::Discrete(1)).is_ok());
    }

    #[test]
    fn record_episode_statistics_matches_summed_rewards() {
        let env = TimeLimit::new(TwoStateMdp::new(0.7).unwrap(), 6).unwrap();
        let mut env = RecordEpisodeStatistics::with_buffer_length(env, 2).unwrap();
        env.reset(Some(5)).unwrap();
        let mut sums = Vec::new();
        for _ in 0..3 {
            let mut sum = 0.0;
            let mut len = 0;
            loop {
                let s = env.step(ActionRef::Discrete(1)).unwrap();
                sum += s.reward;
                len += 1;
                if s.status.is_done() {
                    assert_eq!(s.info.get_f64(EPISODE_RETURN), Some(sum));
                    assert_eq!(
                        s.info.get(EPISODE_LENGTH),
                        Some(&crate::InfoValue::Int(len))
                    );
                    break;
                }
                assert!(s.info.is_empty());
            }
            sums.push(sum);
            env.reset(None).unwrap();
        }
        assert_eq!(env.episode_count(), 3);
        assert_eq!(
            env.return_queue().iter().copied().collect::<Vec<_>>(),
            sums[1..]
        );
        assert_eq!(
            env.length_queue().iter().copied().collect::<Vec<_>>(),
            [6, 6]
        );
        assert!(RecordEpisodeStatistics::with_buffer_length(InfiniteEnv::new(), 0).is_err());
    }

    #[test]
    fn check_finite_names_the_source() {
        let mut env = CheckFinite::new(NanEnv::new(3, NanTarget::Observation).unwrap());
        env.reset(Some(0)).unwrap();
        assert!(env.step(ActionRef::Discrete(0)).is_ok());
        assert!(env.step(ActionRef::Discrete(0)).is_ok());
        match env.step(ActionRef::Discrete(0)).unwrap_err() {
            CoreError::NonFinite { what, index, value } => {
                assert_eq!((what, index), (ValueSource::Observation, 0));
                assert!(value.is_nan());
            }
            e => panic!("{e}"),
        }
        let mut env = CheckFinite::new(NanEnv::new(1, NanTarget::Reward).unwrap());
        env.reset(Some(0)).unwrap();
        let e = env.step(ActionRef::Discrete(0)).unwrap_err();
        assert!(matches!(
            e,
            CoreError::NonFinite {
                what: ValueSource::Reward,
                ..
            }
        ));
        assert!(e.to_string().starts_with("non-finite reward value NaN"));
        let mut env = CheckFinite::new(EchoEnv::new(-1.0, 1.0, None));
        env.reset(None).unwrap();
        let e = env
            .step(ActionRef::Continuous(&[0.0, f32::INFINITY]))
            .unwrap_err();
        assert_eq!(
            e,
            CoreError::NonFinite {
                what: ValueSource::Action,
                index: 1,
                value: f64::INFINITY
            }
        );
        assert_eq!(e.to_string(), "non-finite action value inf at index 1");
    }

    #[test]
    fn wrappers_stack_over_boxed_envs() {
        let inner: Box<dyn Env> = Box::new(InfiniteEnv::new());
        let mut env: Box<dyn Env> = Box::new(RecordEpisodeStatistics::new(OrderEnforcing::new(
            TimeLimit::new(inner, 4).unwrap(),
        )));
        env.reset(Some(0)).unwrap();
        let mut last = None;
        for _ in 0..4 {
            last = Some(env.step(ActionRef::Discrete(1)).unwrap());
        }
        let last = last.unwrap();
        assert_eq!(last.status, Status::Truncated);
        assert_eq!(last.info.get_f64(EPISODE_RETURN), Some(4.0));
    }
}
