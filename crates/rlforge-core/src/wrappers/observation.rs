//! Observation wrappers: [`NormalizeObservation`], [`FlattenObservation`], [`FrameStack`]
//! and [`TransformObservation`].

use std::fmt;

use crate::env::{ActionRef, Env, Info, StepInfo};
use crate::error::{CoreError, Result, check_len};
use crate::running_stats::RunningMeanStd;
use crate::space::{BoxSpace, Dtype, MultiBinary, MultiDiscrete, Space};

use super::{forward_render, wrapper_access};

/// Normalises observations to zero mean and unit variance with running statistics
/// (Gymnasium 1.x `NormalizeObservation`): every observation from `reset` and `step` first
/// updates the statistics (unless frozen), then is replaced by
/// `(obs - mean) / sqrt(var + epsilon)`. The observation space becomes the unbounded `f32`
/// box of the same shape.
///
/// The statistics can be read, saved (serde via [`RunningMeanStd`]) and restored, and
/// frozen for evaluation with [`set_update_running_mean(false)`](Self::set_update_running_mean).
#[derive(Debug, Clone)]
pub struct NormalizeObservation<E> {
    env: E,
    observation_space: Space,
    rms: RunningMeanStd,
    epsilon: f64,
    update: bool,
}

fn shape_of(space: &Space) -> Vec<usize> {
    match space {
        Space::Box(b) => b.shape().to_vec(),
        other => vec![other.buffer_len()],
    }
}

impl<E: Env> NormalizeObservation<E> {
    /// Wraps `env` with Gymnasium's `epsilon = 1e-8`.
    pub fn new(env: E) -> Self {
        let shape = shape_of(env.observation_space());
        let dim = env.obs_len();
        let observation_space = Space::Box(BoxSpace::unbounded(shape, Dtype::F32));
        Self {
            env,
            observation_space,
            rms: RunningMeanStd::new(dim),
            epsilon: 1e-8,
            update: true,
        }
    }

    /// Wraps `env` with a custom `epsilon > 0`.
    pub fn with_epsilon(env: E, epsilon: f64) -> Result<Self> {
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(CoreError::InvalidConfig {
                field: "epsilon",
                value: epsilon.to_string(),
                expected: "a finite positive number",
            });
        }
        let mut w = Self::new(env);
        w.epsilon = epsilon;
        Ok(w)
    }

    /// The running statistics.
    pub fn stats(&self) -> &RunningMeanStd {
        &self.rms
    }

    /// Replaces the running statistics (e.g. restored from a checkpoint), after validating
    /// them against the observation length.
    pub fn set_stats(&mut self, rms: RunningMeanStd) -> Result<()> {
        rms.validate(self.env.obs_len())?;
        self.rms = rms;
        Ok(())
    }

    /// Whether observations update the statistics.
    pub fn update_running_mean(&self) -> bool {
        self.update
    }

    /// Freezes (`false`) or resumes (`true`) the statistics; freeze for evaluation.
    pub fn set_update_running_mean(&mut self, update: bool) {
        self.update = update;
    }

    #[inline]
    fn normalize(&mut self, obs: &mut [f32]) {
        if self.update {
            self.rms.update_single(obs);
        }
        for ((o, &m), &v) in obs.iter_mut().zip(&self.rms.mean).zip(&self.rms.var) {
            *o = ((*o as f64 - m) / (v + self.epsilon).sqrt()) as f32;
        }
    }
}
wrapper_access!(NormalizeObservation);

impl<E: Env> Env for NormalizeObservation<E> {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        self.env.reset_into(seed, obs, info)?;
        self.normalize(obs);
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
        self.normalize(obs);
        Ok(s)
    }
    forward_render!();
}

/// Flattens observations to a 1-D `f32` box of `flat_dim()` elements (Gymnasium
/// `FlattenObservation`): `Discrete` values become one-hot vectors, `MultiDiscrete` values
/// concatenated one-hot vectors, boxes are flattened row-major, bits are kept.
#[derive(Debug, Clone)]
pub struct FlattenObservation<E> {
    env: E,
    observation_space: Space,
    scratch: Vec<f32>,
}

impl<E: Env> FlattenObservation<E> {
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        let observation_space = env.observation_space().flattened();
        let n = env.obs_len();
        Self {
            env,
            observation_space,
            scratch: vec![0.0; n],
        }
    }
}
wrapper_access!(FlattenObservation);

impl<E: Env> Env for FlattenObservation<E> {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        self.env.reset_into(seed, &mut self.scratch, info)?;
        self.env
            .observation_space()
            .flatten_buffer_into(&self.scratch, obs);
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        let s = self.env.step_into(action, &mut self.scratch, info)?;
        self.env
            .observation_space()
            .flatten_buffer_into(&self.scratch, obs);
        Ok(s)
    }
    forward_render!();
}

/// What fills a [`FrameStack`] on `reset` before there are `stack_size` real frames
/// (Gymnasium 1.x `padding_type`).
#[derive(Debug, Clone, PartialEq)]
pub enum FramePadding {
    /// Repeat the reset observation (Gymnasium's default `"reset"`).
    Reset,
    /// The member of the observation space closest to zero (Gymnasium's `"zero"`):
    /// 0 clipped into a box's bounds, `start` for discrete spaces.
    Zero,
    /// A custom observation (must be a member of the observation space).
    Custom(Vec<f32>),
}

/// Stacks the last `stack_size` observations, oldest first (Gymnasium 1.x
/// `FrameStackObservation`). The new space stacks the old one: `Box` of shape `s` becomes a
/// `Box` of shape `[stack_size, s...]`, `Discrete(n)` becomes `MultiDiscrete([n; k])`,
/// `MultiDiscrete`/`MultiBinary` are tiled.
#[derive(Clone)]
pub struct FrameStack<E> {
    env: E,
    observation_space: Space,
    stack_size: usize,
    frame_len: usize,
    padding: FramePadding,
    zero: Vec<f32>,
    /// Ring buffer of `stack_size` frames; `head` is the slot of the oldest frame.
    frames: Vec<f32>,
    head: usize,
}

impl<E> fmt::Debug for FrameStack<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FrameStack")
            .field("stack_size", &self.stack_size)
            .field("padding", &self.padding)
            .field("observation_space", &self.observation_space)
            .finish_non_exhaustive()
    }
}

fn stacked_space(space: &Space, k: usize) -> Result<Space> {
    Ok(match space {
        Space::Box(b) => {
            let mut shape = vec![k];
            shape.extend_from_slice(b.shape());
            Space::Box(BoxSpace::new(
                b.low().repeat(k),
                b.high().repeat(k),
                shape,
                b.dtype(),
            )?)
        }
        Space::Discrete(d) => {
            Space::MultiDiscrete(MultiDiscrete::new(vec![d.n(); k], vec![d.start(); k])?)
        }
        Space::MultiDiscrete(m) => {
            Space::MultiDiscrete(MultiDiscrete::new(m.nvec().repeat(k), m.start().repeat(k))?)
        }
        Space::MultiBinary(m) => Space::MultiBinary(MultiBinary::new(m.n() * k)?),
    })
}

fn zero_value(space: &Space) -> Vec<f32> {
    match space {
        Space::Box(b) => b
            .low()
            .iter()
            .zip(b.high())
            .map(|(&l, &h)| 0.0f64.clamp(l, h) as f32)
            .collect(),
        Space::Discrete(d) => vec![d.start() as f32],
        Space::MultiDiscrete(m) => m.start().iter().map(|&s| s as f32).collect(),
        Space::MultiBinary(m) => vec![0.0; m.n()],
    }
}

impl<E: Env> FrameStack<E> {
    /// Stacks `stack_size >= 1` frames with `padding`.
    pub fn new(env: E, stack_size: usize, padding: FramePadding) -> Result<Self> {
        if stack_size == 0 {
            return Err(CoreError::InvalidConfig {
                field: "stack_size",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        let space = env.observation_space();
        if let FramePadding::Custom(v) = &padding
            && !space.contains_buffer(v)
        {
            return Err(CoreError::InvalidConfig {
                field: "padding",
                value: format!("{v:?}"),
                expected: "an observation inside the observation space",
            });
        }
        let observation_space = stacked_space(space, stack_size)?;
        let frame_len = space.buffer_len();
        let zero = zero_value(space);
        Ok(Self {
            env,
            observation_space,
            stack_size,
            frame_len,
            padding,
            zero,
            frames: vec![0.0; stack_size * frame_len],
            head: 0,
        })
    }

    /// Number of stacked frames.
    pub fn stack_size(&self) -> usize {
        self.stack_size
    }

    /// Copies the ring buffer to `out`, oldest frame first.
    fn write_out(&self, out: &mut [f32]) {
        let d = self.frame_len;
        for j in 0..self.stack_size {
            let slot = (self.head + j) % self.stack_size;
            out[j * d..(j + 1) * d].copy_from_slice(&self.frames[slot * d..(slot + 1) * d]);
        }
    }

    /// The slot the next frame goes into (replacing the oldest); advances `head`.
    fn push_slot(&mut self) -> usize {
        let slot = self.head;
        self.head = (self.head + 1) % self.stack_size;
        slot
    }
}
wrapper_access!(FrameStack);

impl<E: Env> Env for FrameStack<E> {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        let d = self.frame_len;
        let k = self.stack_size;
        // The newest frame lives in slot k - 1, with head 0 the oldest.
        self.head = 0;
        self.env
            .reset_into(seed, &mut self.frames[(k - 1) * d..k * d], info)?;
        let (pad_frames, newest) = self.frames.split_at_mut((k - 1) * d);
        let pad: &[f32] = match &self.padding {
            FramePadding::Reset => newest,
            FramePadding::Zero => &self.zero,
            FramePadding::Custom(v) => v,
        };
        for f in pad_frames.chunks_exact_mut(d) {
            f.copy_from_slice(pad);
        }
        self.write_out(obs);
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        let d = self.frame_len;
        let slot = self.head;
        let k = self.stack_size;
        // The last frame of `obs` is scratch space for the new frame; the ring buffer is
        // only changed once the env step succeeded.
        let s = self
            .env
            .step_into(action, &mut obs[(k - 1) * d..k * d], info)?;
        self.frames[slot * d..(slot + 1) * d].copy_from_slice(&obs[(k - 1) * d..k * d]);
        self.push_slot();
        self.write_out(obs);
        Ok(s)
    }
    forward_render!();
}

/// Applies `f(inner_obs, out)` to every observation (Gymnasium `TransformObservation`).
/// With `observation_space = None` the space (and length) stay the same; otherwise `out`
/// has the new space's buffer length.
pub struct TransformObservation<E, F> {
    env: E,
    f: F,
    observation_space: Option<Space>,
    scratch: Vec<f32>,
}

impl<E, F> fmt::Debug for TransformObservation<E, F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TransformObservation")
            .field("observation_space", &self.observation_space)
            .finish_non_exhaustive()
    }
}

impl<E: Env, F: FnMut(&[f32], &mut [f32]) + Send> TransformObservation<E, F> {
    /// Wraps `env` with the transform `f` and optionally a new observation space.
    pub fn new(env: E, f: F, observation_space: Option<Space>) -> Self {
        let n = env.obs_len();
        Self {
            env,
            f,
            observation_space,
            scratch: vec![0.0; n],
        }
    }
}

impl<E: Env, F: FnMut(&[f32], &mut [f32]) + Send> TransformObservation<E, F> {
    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }
    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
}

impl<E: Env, F: FnMut(&[f32], &mut [f32]) + Send> Env for TransformObservation<E, F> {
    fn observation_space(&self) -> &Space {
        self.observation_space
            .as_ref()
            .unwrap_or_else(|| self.env.observation_space())
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), self.obs_len())?;
        self.env.reset_into(seed, &mut self.scratch, info)?;
        (self.f)(&self.scratch, obs);
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), self.obs_len())?;
        let s = self.env.step_into(action, &mut self.scratch, info)?;
        (self.f)(&self.scratch, obs);
        Ok(s)
    }
    forward_render!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::running_stats::RMS_INITIAL_COUNT;
    use crate::testing::{IdentityEnv, IdentityEnvBox};
    use crate::wrappers::test_util::EchoEnv;

    /// Mean and variance of `xs` merged with the RMS prior (mean 0, var 1, count 1e-4),
    /// computed by the two-pass formula: the ground truth for the running statistics.
    fn prior_merged(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
        let c = RMS_INITIAL_COUNT;
        let tot = c + n;
        (m * n / tot, (c + v * n + m * m * c * n / tot) / tot)
    }

    #[test]
    fn normalize_observation_matches_two_pass_statistics() {
        let make = || IdentityEnvBox::new(-3.0, 5.0, 2, 0.1, 1000).unwrap();
        let mut raw = make();
        let mut env = NormalizeObservation::new(make());
        assert_eq!(
            env.observation_space(),
            &Space::box_uniform(f64::NEG_INFINITY, f64::INFINITY, &[2]).unwrap()
        );
        let mut history: Vec<Vec<f64>> = vec![Vec::new(), Vec::new()];
        let mut check = |raw_obs: &[f32], got: &[f32]| {
            for i in 0..2 {
                history[i].push(raw_obs[i] as f64);
                let (m, v) = prior_merged(&history[i]);
                let want = (raw_obs[i] as f64 - m) / (v + 1e-8).sqrt();
                assert!(
                    (got[i] as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
                    "{got:?} {want}"
                );
            }
        };
        let (r, _) = raw.reset(Some(9)).unwrap();
        let (o, _) = env.reset(Some(9)).unwrap();
        check(&r, &o);
        for _ in 0..200 {
            let a = [0.0f32, 0.0];
            let r = raw.step(ActionRef::Continuous(&a)).unwrap().obs;
            let o = env.step(ActionRef::Continuous(&a)).unwrap().obs;
            check(&r, &o);
        }
        assert_eq!(env.stats().count, 201.0 + RMS_INITIAL_COUNT);
    }

    #[test]
    fn normalize_observation_freezes_and_restores() {
        let make =
            || NormalizeObservation::new(IdentityEnvBox::new(-1.0, 1.0, 3, 0.1, 50).unwrap());
        let mut env = make();
        env.reset(Some(1)).unwrap();
        let a = [0.0f32; 3];
        for _ in 0..20 {
            env.step(ActionRef::Continuous(&a)).unwrap();
        }
        let saved = serde_json::to_string(env.stats()).unwrap();
        env.set_update_running_mean(false);
        assert!(!env.update_running_mean());
        let before = env.stats().clone();
        for _ in 0..5 {
            env.step(ActionRef::Continuous(&a)).unwrap();
        }
        assert_eq!(env.stats(), &before);
        // A fresh wrapper with the restored, frozen statistics gives identical outputs.
        let mut twin = make();
        twin.set_stats(serde_json::from_str(&saved).unwrap())
            .unwrap();
        twin.set_update_running_mean(false);
        let (x, _) = env.reset(Some(4)).unwrap();
        let (y, _) = twin.reset(Some(4)).unwrap();
        assert_eq!(x, y);
        assert!(twin.set_stats(RunningMeanStd::new(2)).is_err());
        assert!(NormalizeObservation::with_epsilon(IdentityEnv::new(2, 2).unwrap(), 0.0).is_err());
    }

    #[test]
    fn flatten_observation_one_hot_encodes_discrete() {
        let mut raw = IdentityEnv::new(4, 10).unwrap();
        let mut env = FlattenObservation::new(IdentityEnv::new(4, 10).unwrap());
        assert_eq!(
            env.observation_space(),
            &Space::box_uniform(0.0, 1.0, &[4]).unwrap()
        );
        let (r, _) = raw.reset(Some(3)).unwrap();
        let (o, _) = env.reset(Some(3)).unwrap();
        let mut want = [0.0f32; 4];
        want[r[0] as usize] = 1.0;
        assert_eq!(o, want);
        for _ in 0..10 {
            let r = raw.step(ActionRef::Discrete(0)).unwrap().obs;
            let o = env.step(ActionRef::Discrete(0)).unwrap().obs;
            assert_eq!(o.iter().sum::<f32>(), 1.0);
            assert_eq!(o[r[0] as usize], 1.0);
        }
    }

    fn step_echo<E: Env>(env: &mut E, v: f32) -> Vec<f32> {
        env.step(ActionRef::Continuous(&[v, -v])).unwrap().obs
    }

    #[test]
    fn frame_stack_rolls_oldest_first() {
        let mut env =
            FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 3, FramePadding::Reset).unwrap();
        let space = env.observation_space().as_box().unwrap().clone();
        assert_eq!(space.shape(), &[3, 2]);
        assert_eq!(space.low(), &[-10.0; 6]);
        let (o, _) = env.reset(None).unwrap();
        assert_eq!(o, [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0]);
        assert_eq!(
            step_echo(&mut env, 1.0),
            [-1.0, -1.0, -1.0, -1.0, 1.0, -1.0]
        );
        assert_eq!(step_echo(&mut env, 2.0), [-1.0, -1.0, 1.0, -1.0, 2.0, -2.0]);
        assert_eq!(step_echo(&mut env, 3.0), [1.0, -1.0, 2.0, -2.0, 3.0, -3.0]);
        assert_eq!(step_echo(&mut env, 4.0), [2.0, -2.0, 3.0, -3.0, 4.0, -4.0]);
        // Reset clears the history.
        let (o, _) = env.reset(None).unwrap();
        assert_eq!(o, [-1.0; 6]);

        let mut zero =
            FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 2, FramePadding::Zero).unwrap();
        assert_eq!(zero.reset(None).unwrap().0, [0.0, 0.0, -1.0, -1.0]);
        let custom = FramePadding::Custom(vec![7.0, 8.0]);
        let mut c = FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 2, custom).unwrap();
        assert_eq!(c.reset(None).unwrap().0, [7.0, 8.0, -1.0, -1.0]);
        let bad = FramePadding::Custom(vec![70.0, 8.0]);
        assert!(FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 2, bad).is_err());
        assert!(FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 0, FramePadding::Zero).is_err());
        // Stack of 1 is the identity.
        let mut one =
            FrameStack::new(EchoEnv::new(-5.0, 5.0, None), 1, FramePadding::Zero).unwrap();
        one.reset(None).unwrap();
        assert_eq!(step_echo(&mut one, 2.0), [2.0, -2.0]);
    }

    #[test]
    fn frame_stack_of_discrete_is_multi_discrete() {
        let env = FrameStack::new(IdentityEnv::new(3, 5).unwrap(), 4, FramePadding::Zero).unwrap();
        assert_eq!(
            env.observation_space(),
            &Space::multi_discrete(&[3, 3, 3, 3]).unwrap()
        );
        let mut env = env;
        let (o, _) = env.reset(Some(2)).unwrap();
        assert!(env.observation_space().contains_buffer(&o));
        assert_eq!(&o[..3], &[0.0, 0.0, 0.0]);
    }

    #[test]
    fn transform_observation_applies_the_closure() {
        let space = Space::box_uniform(-20.0, 20.0, &[1]).unwrap();
        let mut env = TransformObservation::new(
            EchoEnv::new(-5.0, 5.0, None),
            |x: &[f32], out: &mut [f32]| out[0] = 2.0 * (x[0] + x[1]),
            Some(space.clone()),
        );
        assert_eq!(env.observation_space(), &space);
        assert_eq!(env.reset(None).unwrap().0, [-4.0]);
        assert_eq!(
            env.step(ActionRef::Continuous(&[1.0, 2.0])).unwrap().obs,
            [6.0]
        );
        let mut same = TransformObservation::new(
            EchoEnv::new(-5.0, 5.0, None),
            |x: &[f32], out: &mut [f32]| {
                for (o, v) in out.iter_mut().zip(x) {
                    *o = -v;
                }
            },
            None,
        );
        assert_eq!(same.reset(None).unwrap().0, [1.0, 1.0]);
        assert_eq!(same.inner().t, 0);
    }
}
