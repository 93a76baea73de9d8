//! A corpus of deliberately broken envs for testing [`check_env`](crate::check_env): one
//! [`BrokenEnv`] per [`Bug`], each breaking exactly one rule of the Env contract, plus the
//! correct base env (`Bug::None`).
//!
//! The base env: observation `Box(-1, 1, (2,))` = `[x, y]`, action `Discrete(3)` pushing `x`
//! by `0.1 * (a - 1)` plus N(0, 0.05²) noise, `y` redrawn uniformly each step, reward `x`,
//! termination after 10 steps, `ansi` and `rgb_array` rendering.

use crate::env::{ActionRef, Env, Info, Render, RenderMode, Status, Step, StepInfo};
use crate::error::{CoreError, Result, check_len};
use crate::rng::Rng;
use crate::space::Space;

/// The rule a [`BrokenEnv`] breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bug {
    /// None: the correct base env.
    None,
    /// `reset` always fails.
    ResetErrors,
    /// `reset` returns 3 elements instead of 2.
    ResetWrongLength,
    /// `step` returns 1 element instead of 2.
    StepWrongLength,
    /// `reset` returns `[2, 0]`, outside `[-1, 1]^2`.
    ResetObsOutside,
    /// Step 3 of each episode returns `[5, 0]`.
    StepObsOutside,
    /// `reset` returns NaN in element 0.
    ResetNan,
    /// Step 2 of each episode returns +inf in element 1.
    StepInf,
    /// Step 4 of each episode returns a NaN reward.
    RewardNan,
    /// Step 5 of each episode fails.
    StepErrors,
    /// `reset(None)` fails once an episode has ended.
    NoResetAfterDone,
    /// The reset observation depends on how many resets happened before.
    ResetNondeterministic,
    /// Rewards depend on how many steps the env has taken in its life.
    StepNondeterministic,
    /// `reset(Some(seed))` always reseeds with 0.
    IgnoresSeed,
    /// `reset(None)` reseeds with the last seed instead of continuing the stream.
    NoneReseeds,
    /// `reset` (allocating) halves element 0 relative to `reset_into`.
    ResetIntoMismatch,
    /// `step` (allocating) adds 1 to the reward relative to `step_into`.
    StepIntoMismatch,
    /// Out-of-range actions are clamped instead of rejected.
    AcceptsInvalidAction,
    /// The observation space widens after the first step.
    SpaceChanges,
    /// `render(rgb_array)` fails although declared.
    RenderFails,
    /// `render(ansi)` returns an RGB frame.
    RenderWrongKind,
    /// `render(rgb_array)` returns one byte too few.
    RenderBadImage,
    /// `render(ansi)` returns an empty string.
    RenderEmptyText,
}

impl Bug {
    /// Every bug (without `None`).
    pub const ALL: [Bug; 22] = [
        Bug::ResetErrors,
        Bug::ResetWrongLength,
        Bug::StepWrongLength,
        Bug::ResetObsOutside,
        Bug::StepObsOutside,
        Bug::ResetNan,
        Bug::StepInf,
        Bug::RewardNan,
        Bug::StepErrors,
        Bug::NoResetAfterDone,
        Bug::ResetNondeterministic,
        Bug::StepNondeterministic,
        Bug::IgnoresSeed,
        Bug::NoneReseeds,
        Bug::ResetIntoMismatch,
        Bug::StepIntoMismatch,
        Bug::AcceptsInvalidAction,
        Bug::SpaceChanges,
        Bug::RenderFails,
        Bug::RenderWrongKind,
        Bug::RenderBadImage,
        Bug::RenderEmptyText,
    ];
}

/// Episode length of the base env.
pub const EPISODE_STEPS: u64 = 10;

/// The base env with one [`Bug`].
#[derive(Debug, Clone)]
pub struct BrokenEnv {
    bug: Bug,
    obs_space: Space,
    wide_space: Space,
    act_space: Space,
    rng: Rng,
    x: f32,
    y: f32,
    t: u64,
    resets: u64,
    life_steps: u64,
    last_seed: u64,
    ever_done: bool,
    stepped: bool,
}

fn broken(reason: &str) -> CoreError {
    CoreError::Env {
        env: "BrokenEnv".into(),
        reason: reason.into(),
    }
}

impl BrokenEnv {
    /// The base env with `bug`.
    pub fn new(bug: Bug) -> Self {
        let bounded =
            |b: f64| Space::box_uniform(-b, b, &[2]).unwrap_or_else(|_| unreachable!("valid box"));
        Self {
            bug,
            obs_space: bounded(1.0),
            wide_space: bounded(2.0),
            act_space: Space::Discrete(crate::space::Discrete::known(3)),
            rng: Rng::seed_from_u64(0),
            x: 0.0,
            y: 0.0,
            t: 0,
            resets: 0,
            life_steps: 0,
            last_seed: 0,
            ever_done: false,
            stepped: false,
        }
    }

    /// The bug.
    pub fn bug(&self) -> Bug {
        self.bug
    }
}

impl Env for BrokenEnv {
    fn observation_space(&self) -> &Space {
        if self.bug == Bug::SpaceChanges && self.stepped {
            &self.wide_space
        } else {
            &self.obs_space
        }
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], _info: &mut Info) -> Result<()> {
        check_len("observation", obs.len(), 2)?;
        match self.bug {
            Bug::ResetErrors => return Err(broken("reset is broken")),
            Bug::NoResetAfterDone if seed.is_none() && self.ever_done => {
                return Err(broken("the episode is over"));
            }
            _ => {}
        }
        match (self.bug, seed) {
            (Bug::IgnoresSeed, Some(_)) => self.rng = Rng::seed_from_u64(0),
            (Bug::NoneReseeds, Some(s)) => {
                self.last_seed = s;
                self.rng = Rng::seed_from_u64(s);
            }
            (Bug::NoneReseeds, None) => self.rng = Rng::seed_from_u64(self.last_seed),
            (_, Some(s)) => self.rng = Rng::seed_from_u64(s),
            (_, None) => {}
        }
        self.resets += 1;
        self.t = 0;
        self.x = self.rng.uniform_range(-0.5, 0.5) as f32;
        self.y = self.rng.uniform_range(-0.5, 0.5) as f32;
        obs[0] = self.x;
        obs[1] = self.y;
        match self.bug {
            Bug::ResetObsOutside => obs.copy_from_slice(&[2.0, 0.0]),
            Bug::ResetNan => obs[0] = f32::NAN,
            Bug::ResetNondeterministic => obs[1] = (self.resets % 1000) as f32 / 1000.0,
            _ => {}
        }
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> Result<StepInfo> {
        check_len("observation", obs.len(), 2)?;
        let a = if self.bug == Bug::AcceptsInvalidAction {
            match action {
                ActionRef::Discrete(a) => a.clamp(0, 2),
                _ => 1,
            }
        } else {
            self.act_space.check_action(action)?;
            action.discrete()?
        };
        if self.bug == Bug::StepErrors && self.t + 1 == 5 {
            return Err(broken("step 5 crashes"));
        }
        self.t += 1;
        self.life_steps += 1;
        self.stepped = true;
        let noise = 0.05 * self.rng.normal();
        self.x = (self.x as f64 + 0.1 * (a - 1) as f64 + noise).clamp(-1.0, 1.0) as f32;
        self.y = self.rng.uniform_range(-1.0, 1.0) as f32;
        let mut reward = self.x as f64;
        let status = if self.t >= EPISODE_STEPS {
            self.ever_done = true;
            Status::Terminated
        } else {
            Status::Running
        };
        obs[0] = self.x;
        obs[1] = self.y;
        match self.bug {
            Bug::StepObsOutside if self.t == 3 => obs.copy_from_slice(&[5.0, 0.0]),
            Bug::StepInf if self.t == 2 => obs[1] = f32::INFINITY,
            Bug::RewardNan if self.t == 4 => reward = f64::NAN,
            Bug::StepNondeterministic => reward += (self.life_steps % 3) as f64,
            _ => {}
        }
        Ok(StepInfo::new(reward, status))
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Info)> {
        let mut obs = vec![0.0; 2];
        let mut info = Info::new();
        self.reset_into(seed, &mut obs, &mut info)?;
        match self.bug {
            Bug::ResetWrongLength => obs.push(0.0),
            Bug::ResetIntoMismatch => obs[0] *= 0.5,
            _ => {}
        }
        Ok((obs, info))
    }
    fn step(&mut self, action: ActionRef<'_>) -> Result<Step> {
        let mut obs = vec![0.0; 2];
        let mut info = Info::new();
        let s = self.step_into(action, &mut obs, &mut info)?;
        let mut reward = s.reward;
        match self.bug {
            Bug::StepWrongLength => obs.truncate(1),
            Bug::StepIntoMismatch => reward += 1.0,
            _ => {}
        }
        Ok(Step {
            obs,
            reward,
            status: s.status,
            info,
        })
    }
    fn render_modes(&self) -> &[RenderMode] {
        &[RenderMode::Ansi, RenderMode::RgbArray]
    }
    fn render(&mut self, mode: RenderMode) -> Result<Render> {
        let image = |missing: usize| {
            // A 4x2 image whose brightness encodes x.
            let v = ((self.x + 1.0) * 127.5) as u8;
            let mut data = vec![v; 4 * 2 * 3];
            data.truncate(data.len() - missing);
            Render::RgbArray {
                width: 4,
                height: 2,
                data,
            }
        };
        Ok(match (mode, self.bug) {
            (RenderMode::RgbArray, Bug::RenderFails) => return Err(broken("no display")),
            (RenderMode::Ansi, Bug::RenderWrongKind) => image(0),
            (RenderMode::Ansi, Bug::RenderEmptyText) => Render::Ansi(String::new()),
            (RenderMode::Ansi, _) => Render::Ansi(format!("x={:.3} y={:.3}\n", self.x, self.y)),
            (RenderMode::RgbArray, Bug::RenderBadImage) => image(1),
            (RenderMode::RgbArray, _) => image(0),
        })
    }
}
