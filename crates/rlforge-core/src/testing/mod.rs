//! Test environments shipped in the library (after Stable-Baselines3's `common/envs`), for
//! testing agents, wrappers and vector envs against known answers:
//!
//! * [`IdentityEnv`]: discrete, the observation is a target and reward 1 means the action
//!   matched it (a policy that copies its input is optimal).
//! * [`IdentityEnvBox`]: the continuous version, reward 1 within `eps` of the target.
//! * [`InfiniteEnv`]: reward 1 forever, never terminates (under `TimeLimit` it tests
//!   bootstrapping on truncation: the value of every state is `1 / (1 - gamma)`).
//! * [`NanEnv`]: emits a NaN observation or reward after `k` steps.
//! * [`TwoStateMdp`]: a stochastic two-state MDP whose optimal values are known in closed
//!   form.
//! * [`broken`]: a corpus of deliberately broken envs for [`check_env`](crate::check_env).

pub mod broken;

use crate::env::{ActionRef, Env, Info, Render, RenderMode, Status, StepInfo};
use crate::error::{CoreError, Result, check_len};
use crate::numpy_random::Generator;
use crate::space::{BoxSpace, Dtype, Space};

/// Seed of the stream an env uses before its first `reset(Some(seed))`.
pub const DEFAULT_SEED: u64 = 0;

fn config_error(field: &'static str, value: impl ToString, expected: &'static str) -> CoreError {
    CoreError::InvalidConfig {
        field,
        value: value.to_string(),
        expected,
    }
}

/// Reseeds `rng` if `seed` is given (the Gymnasium `reset(seed=...)` contract).
#[inline]
pub fn reseed(rng: &mut Generator, seed: Option<u64>) {
    if let Some(s) = seed {
        *rng = Generator::new(u128::from(s));
    }
}

/// Discrete identity env (SB3 `IdentityEnv`): observation space and action space are
/// `Discrete(n)`; the observation is a uniformly drawn target, the reward is 1 if the action
/// equals it and 0 otherwise, a new target is drawn every step, and the episode is
/// truncated after `ep_length` steps. The optimal return is `ep_length`.
#[derive(Debug, Clone)]
pub struct IdentityEnv {
    space: Space,
    n: u64,
    ep_length: u64,
    state: i64,
    t: u64,
    rng: Generator,
}

impl IdentityEnv {
    /// `n >= 1` targets, episodes of `ep_length >= 1` steps (SB3 uses 100).
    pub fn new(n: u64, ep_length: u64) -> Result<Self> {
        if ep_length == 0 {
            return Err(config_error("ep_length", 0, "at least 1 step"));
        }
        Ok(Self {
            space: Space::discrete(n)?,
            n,
            ep_length,
            state: 0,
            t: 0,
            rng: Generator::new(u128::from(DEFAULT_SEED)),
        })
    }

    /// The current target.
    pub fn target(&self) -> i64 {
        self.state
    }
}

impl Env for IdentityEnv {
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), 1)?;
        reseed(&mut self.rng, seed);
        self.t = 0;
        self.state = self.rng.integers_below(self.n) as i64;
        obs[0] = self.state as f32;
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), 1)?;
        self.space.check_action(action)?;
        let reward = if action.discrete()? == self.state {
            1.0
        } else {
            0.0
        };
        self.t += 1;
        self.state = self.rng.integers_below(self.n) as i64;
        obs[0] = self.state as f32;
        Ok(StepInfo::new(
            reward,
            Status::Running.truncated_if(self.t >= self.ep_length),
        ))
    }
    fn render_modes(&self) -> &[RenderMode] {
        &[RenderMode::Ansi]
    }
    fn render(&mut self, mode: RenderMode) -> Result<Render> {
        match mode {
            RenderMode::Ansi => Ok(Render::Ansi(format!("target {}\n", self.state))),
            other => Err(crate::env::unsupported_render_mode(
                other,
                self.render_modes(),
            )),
        }
    }
}

/// Continuous identity env (SB3 `IdentityEnvBox`): observation and action space are
/// `Box(low, high, (dim,))`; the observation is a uniformly drawn target, the reward is 1
/// if every element of the action is within `eps` of the target and 0 otherwise; episodes
/// are truncated after `ep_length` steps.
#[derive(Debug, Clone)]
pub struct IdentityEnvBox {
    space: Space,
    eps: f32,
    ep_length: u64,
    state: Vec<f32>,
    t: u64,
    rng: Generator,
}

impl IdentityEnvBox {
    /// Targets in `[low, high]^dim` (SB3: `[-1, 1]`, `eps = 0.05`, 100 steps).
    pub fn new(low: f32, high: f32, dim: usize, eps: f32, ep_length: u64) -> Result<Self> {
        if ep_length == 0 {
            return Err(config_error("ep_length", 0, "at least 1 step"));
        }
        if !(eps.is_finite() && eps >= 0.0) {
            return Err(config_error("eps", eps, "a finite non-negative tolerance"));
        }
        let b = BoxSpace::uniform(low as f64, high as f64, &[dim], Dtype::F32)?;
        if !b.is_bounded() {
            return Err(config_error(
                "low/high",
                format!("[{low}, {high}]"),
                "finite bounds",
            ));
        }
        Ok(Self {
            space: Space::Box(b),
            eps,
            ep_length,
            state: vec![0.0; dim],
            t: 0,
            rng: Generator::new(u128::from(DEFAULT_SEED)),
        })
    }

    /// SB3's defaults: `[-1, 1]`, one dimension, `eps = 0.05`, 100 steps.
    pub fn sb3_default() -> Result<Self> {
        Self::new(-1.0, 1.0, 1, 0.05, 100)
    }

    fn draw(&mut self) {
        if let Space::Box(b) = &self.space {
            b.sample_into(&mut self.rng, &mut self.state);
        }
    }
}

impl Env for IdentityEnvBox {
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), self.state.len())?;
        reseed(&mut self.rng, seed);
        self.t = 0;
        self.draw();
        obs.copy_from_slice(&self.state);
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), self.state.len())?;
        self.space.check_action(action)?;
        let a = action.continuous()?;
        let hit = a
            .iter()
            .zip(&self.state)
            .all(|(&x, &s)| s - self.eps <= x && x <= s + self.eps);
        self.t += 1;
        self.draw();
        obs.copy_from_slice(&self.state);
        Ok(StepInfo::new(
            if hit { 1.0 } else { 0.0 },
            Status::Running.truncated_if(self.t >= self.ep_length),
        ))
    }
}

/// Reward 1 forever; never terminates or truncates by itself. The observation is the
/// constant `[0.0]` and the action space `Discrete(2)` (actions are ignored).
///
/// Under `TimeLimit(T)` every episode is truncated, never terminated, so a correct
/// critic learns `V(s) = 1 / (1 - gamma)` (bootstrapping on truncation); one that treats
/// truncation as termination learns `(1 - gamma^(T - t)) / (1 - gamma)` instead.
/// The env uses no randomness, so check it with `CheckOptions { seed_sensitive: false, .. }`.
#[derive(Debug, Clone)]
pub struct InfiniteEnv {
    obs_space: Space,
    act_space: Space,
}

impl InfiniteEnv {
    /// The env.
    pub fn new() -> Self {
        Self {
            obs_space: Space::Box(BoxSpace::unbounded(vec![1], Dtype::F32)),
            act_space: Space::Discrete(crate::space::Discrete::known(2)),
        }
    }

    /// The value of every state under discount `gamma < 1`: `1 / (1 - gamma)`.
    pub fn value(gamma: f64) -> f64 {
        1.0 / (1.0 - gamma)
    }
}

impl Default for InfiniteEnv {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for InfiniteEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    #[inline]
    fn reset_into(&mut self, _seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), 1)?;
        obs[0] = 0.0;
        Ok(())
    }
    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), 1)?;
        self.act_space.check_action(action)?;
        obs[0] = 0.0;
        Ok(StepInfo::new(1.0, Status::Running))
    }
}

/// Where [`NanEnv`] puts its NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NanTarget {
    /// Element 0 of the observation.
    Observation,
    /// The reward.
    Reward,
}

/// Emits NaN (in the observation or the reward) from step `k` of each episode on
/// (1-based), to test finite-value checks. Before that the observation is uniform in
/// `[0, 1)` and the reward is 1. Never terminates; action space `Discrete(2)`.
#[derive(Debug, Clone)]
pub struct NanEnv {
    obs_space: Space,
    act_space: Space,
    k: u64,
    target: NanTarget,
    t: u64,
    rng: Generator,
}

impl NanEnv {
    /// NaN from step `k >= 1` on, in `target`.
    pub fn new(k: u64, target: NanTarget) -> Result<Self> {
        if k == 0 {
            return Err(config_error("k", 0, "at least 1 step"));
        }
        Ok(Self {
            obs_space: Space::Box(BoxSpace::uniform(0.0, 1.0, &[1], Dtype::F32)?),
            act_space: Space::discrete(2)?,
            k,
            target,
            t: 0,
            rng: Generator::new(u128::from(DEFAULT_SEED)),
        })
    }
}

impl Env for NanEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), 1)?;
        reseed(&mut self.rng, seed);
        self.t = 0;
        obs[0] = self.rng.random_f32();
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), 1)?;
        self.act_space.check_action(action)?;
        self.t += 1;
        obs[0] = self.rng.random_f32();
        let mut reward = 1.0;
        if self.t >= self.k {
            match self.target {
                NanTarget::Observation => obs[0] = f32::NAN,
                NanTarget::Reward => reward = f64::NAN,
            }
        }
        Ok(StepInfo::new(reward, Status::Running))
    }
}

/// A two-state, two-action MDP with known optimal values.
///
/// States `{0, 1}`, actions `{0, 1}`: action `a` moves to state `a` with probability `p`
/// and to the other state with probability `1 - p`. Leaving state `s` pays `R(s) = s`
/// (1 from state 1, 0 from state 0). The initial state is uniform; the episode never ends
/// (use `TimeLimit`). The observation is the state (`Discrete(2)`).
///
/// With `q = max(p, 1 - p)` (the best probability of landing in state 1, reached by action
/// 1 if `p >= 1/2`, else by action 0) and discount `gamma < 1`, the Bellman optimality
/// equations `V(s) = R(s) + gamma * (q V(1) + (1 - q) V(0))` give `V(1) = 1 + V(0)` and
///
/// ```text
/// V*(0) = gamma * q / (1 - gamma)
/// V*(1) = 1 + gamma * q / (1 - gamma)
/// Q*(s, a) = R(s) + gamma * (P(1 | a) + V*(0)),  P(1 | 1) = p, P(1 | 0) = 1 - p
/// ```
#[derive(Debug, Clone)]
pub struct TwoStateMdp {
    space: Space,
    p: f64,
    state: usize,
    rng: Generator,
}

impl TwoStateMdp {
    /// Success probability `p` in `[0, 1]`.
    pub fn new(p: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&p) {
            return Err(config_error("p", p, "a probability in [0, 1]"));
        }
        Ok(Self {
            space: Space::discrete(2)?,
            p,
            state: 0,
            rng: Generator::new(u128::from(DEFAULT_SEED)),
        })
    }

    /// The current state.
    pub fn state(&self) -> usize {
        self.state
    }

    /// `R(s)`, paid on leaving `s`.
    pub fn reward(s: usize) -> f64 {
        if s == 1 { 1.0 } else { 0.0 }
    }

    /// `P(s' | s, a)` for `s' = 0, 1` (independent of `s`).
    pub fn transition(&self, a: usize) -> [f64; 2] {
        if a == 1 {
            [1.0 - self.p, self.p]
        } else {
            [self.p, 1.0 - self.p]
        }
    }

    /// `V*(0), V*(1)` in closed form (see the type docs), for `gamma` in `[0, 1)`.
    pub fn optimal_values(&self, gamma: f64) -> [f64; 2] {
        let q = self.p.max(1.0 - self.p);
        let v0 = gamma * q / (1.0 - gamma);
        [v0, 1.0 + v0]
    }

    /// `Q*(s, a)` in closed form, indexed `[s][a]`.
    pub fn optimal_q(&self, gamma: f64) -> [[f64; 2]; 2] {
        let v0 = self.optimal_values(gamma)[0];
        let mut q = [[0.0; 2]; 2];
        for (s, row) in q.iter_mut().enumerate() {
            for (a, x) in row.iter_mut().enumerate() {
                *x = Self::reward(s) + gamma * (self.transition(a)[1] + v0);
            }
        }
        q
    }

    /// The optimal action (in every state): 1 if `p >= 1/2`, else 0.
    pub fn optimal_action(&self) -> i64 {
        if self.p >= 0.5 { 1 } else { 0 }
    }
}

impl Env for TwoStateMdp {
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), 1)?;
        reseed(&mut self.rng, seed);
        self.state = self.rng.integers_below(2) as usize;
        obs[0] = self.state as f32;
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), 1)?;
        self.space.check_action(action)?;
        let a = action.discrete()? as usize;
        let reward = Self::reward(self.state);
        let to_intended = self.rng.random() < self.p;
        self.state = if to_intended { a } else { 1 - a };
        obs[0] = self.state as f32;
        Ok(StepInfo::new(reward, Status::Running))
    }
    fn render_modes(&self) -> &[RenderMode] {
        &[RenderMode::Ansi, RenderMode::RgbArray]
    }
    fn render(&mut self, mode: RenderMode) -> Result<Render> {
        Ok(match mode {
            RenderMode::Ansi => Render::Ansi(
                if self.state == 0 {
                    "[*] [ ]\n"
                } else {
                    "[ ] [*]\n"
                }
                .into(),
            ),
            RenderMode::RgbArray => {
                // Two 1x1 cells side by side; the current state is white.
                let mut data = vec![0u8; 2 * 3];
                data[self.state * 3..self.state * 3 + 3].fill(255);
                Render::RgbArray {
                    width: 2,
                    height: 1,
                    data,
                }
            }
        })
    }
}

#[cfg(test)]
mod tests;
