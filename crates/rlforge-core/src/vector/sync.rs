//! [`SyncVectorEnv`]: every env stepped in order on the calling thread.

use crate::env::{Env, Info, Status};
use crate::error::{CoreError, Result};
use crate::space::Space;

use super::{
    ActionsRef, AutoresetMode, Buffers, Seeds, VectorEnv, check_actions, check_envs, reset_range,
    step_range,
};

/// `N` envs stepped one after another on the calling thread into contiguous buffers; no
/// allocation per step (as long as the envs and wrappers leave `info` empty).
#[derive(Debug, Clone)]
pub struct SyncVectorEnv<E> {
    envs: Vec<E>,
    observation_space: Space,
    action_space: Space,
    obs_dim: usize,
    act_dim: usize,
    mode: AutoresetMode,
    buf: Buffers,
    ready: bool,
}

impl<E: Env> SyncVectorEnv<E> {
    /// Batches `envs` (at least one, all with equal spaces).
    pub fn new(envs: Vec<E>, mode: AutoresetMode) -> Result<Self> {
        let (observation_space, action_space) = check_envs(&envs)?;
        let obs_dim = observation_space.buffer_len();
        let act_dim = action_space.action_len();
        let buf = Buffers::new(envs.len(), obs_dim);
        Ok(Self {
            envs,
            observation_space,
            action_space,
            obs_dim,
            act_dim,
            mode,
            buf,
            ready: false,
        })
    }

    /// The envs.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// The envs, mutably (changing their state between steps is the caller's business).
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    fn reset_seeds(&mut self, seeds: Seeds<'_>) -> Result<()> {
        self.ready = false;
        reset_range(&mut self.envs, 0, seeds, self.obs_dim, self.buf.rows()).map_err(
            |(index, e)| CoreError::InEnv {
                index,
                source: Box::new(e),
            },
        )?;
        self.ready = true;
        Ok(())
    }

    /// Unwraps into the envs.
    pub fn into_envs(self) -> Vec<E> {
        self.envs
    }
}

impl<E: Env> VectorEnv for SyncVectorEnv<E> {
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    fn single_observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn single_action_space(&self) -> &Space {
        &self.action_space
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.act_dim
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        self.mode
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        self.reset_seeds(Seeds::Base(seed))
    }
    fn reset_each(&mut self, seeds: &[Option<u64>]) -> Result<()> {
        crate::error::check_len("seeds", seeds.len(), self.envs.len())?;
        self.reset_seeds(Seeds::Each(seeds))
    }
    #[inline]
    fn step(&mut self, actions: ActionsRef<'_>) -> Result<()> {
        if !self.ready {
            return Err(CoreError::StepBeforeReset);
        }
        check_actions(&actions, &self.action_space, self.envs.len(), self.act_dim)?;
        let r = step_range(
            &mut self.envs,
            self.mode,
            actions,
            self.obs_dim,
            self.act_dim,
            self.buf.rows(),
        );
        r.map_err(|(index, e)| {
            self.ready = false;
            CoreError::InEnv {
                index,
                source: Box::new(e),
            }
        })
    }
    fn observations(&self) -> &[f32] {
        &self.buf.obs
    }
    fn rewards(&self) -> &[f64] {
        &self.buf.rewards
    }
    fn statuses(&self) -> &[Status] {
        &self.buf.statuses
    }
    fn final_observations(&self) -> &[f32] {
        &self.buf.final_obs
    }
    fn final_mask(&self) -> &[bool] {
        &self.buf.final_mask
    }
    fn reset_mask(&self) -> &[bool] {
        &self.buf.was_reset
    }
    fn infos(&self) -> &[Info] {
        &self.buf.infos
    }
    fn final_infos(&self) -> &[Info] {
        &self.buf.final_infos
    }
    fn episode_returns(&self) -> &[f64] {
        &self.buf.done_return
    }
    fn episode_lengths(&self) -> &[u64] {
        &self.buf.done_length
    }
}
