//! Vector environments: `N` copies of one env stepped as a batch into contiguous buffers.
//!
//! * [`SyncVectorEnv<E>`](SyncVectorEnv) steps all envs on the calling thread.
//! * [`ThreadedVectorEnv<E>`](ThreadedVectorEnv) splits the envs into contiguous chunks and
//!   steps them on a small persistent pool (the calling thread does chunk 0), giving
//!   bit-identical results to the sync version for any thread count.
//!
//! Both are generic over a concrete `E: Env` so the inner loop is monomorphised (no dynamic
//! dispatch, no allocation per step) and write into `[num_envs * obs_dim]` observation,
//! `[num_envs]` reward and status buffers that the [`VectorEnv`] trait exposes as slices.
//!
//! # Autoreset ([`AutoresetMode`])
//! * `NextStep` (Gymnasium 1.x default): the step that ends an episode returns its final
//!   observation, reward and status; on the *next* step that env ignores its action, is
//!   reset, and returns the reset observation with reward 0 and `Running`.
//! * `SameStep`: an env whose episode ends is reset in the same step; the returned
//!   observation is the reset observation, the final observation is copied to
//!   [`VectorEnv::final_observations`] (row `i` valid where `final_mask()[i]`), and the
//!   step's info moves to [`VectorEnv::final_infos`].
//!
//! # Seeding
//! `reset(Some(seed))` resets env `i` with `Some(seed + i)` (wrapping), as Gymnasium does;
//! `reset(None)` and every autoreset reset with `None`, continuing each env's stream.
//!
//! # Episode statistics
//! Each vector env accumulates per-env returns and lengths: where `statuses()[i]` is done,
//! [`VectorEnv::episode_returns`]/[`VectorEnv::episode_lengths`] hold the finished
//! episode's return and length (the `NextStep` reset step is not counted).

pub mod pool;
mod sync;
mod threaded;

pub use sync::SyncVectorEnv;
pub use threaded::{ThreadedOptions, ThreadedVectorEnv};

use crate::env::{ActionRef, Env, Info, Status};
use crate::error::{CoreError, Result};
use crate::space::Space;

/// When a vector env resets an env whose episode ended. See the [module docs](self).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum AutoresetMode {
    /// Reset on the step after the episode ended (Gymnasium 1.x default).
    #[default]
    NextStep,
    /// Reset in the step the episode ended; the final observation goes to
    /// `final_observations`.
    SameStep,
}

/// The actions of all envs of a vector env, laid out env-major.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionsRef<'a> {
    /// One discrete action per env (`num_envs` values).
    Discrete(&'a [i64]),
    /// `action_dim` floats per env (`num_envs * action_dim` values).
    Continuous(&'a [f32]),
    /// `action_dim` integers per env for `MultiDiscrete`/`MultiBinary` spaces.
    MultiDiscrete(&'a [i64]),
}

impl<'a> ActionsRef<'a> {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            ActionsRef::Discrete(a) | ActionsRef::MultiDiscrete(a) => a.len(),
            ActionsRef::Continuous(a) => a.len(),
        }
    }

    /// Whether there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn kind_name(&self) -> &'static str {
        match self {
            ActionsRef::Discrete(_) => "discrete",
            ActionsRef::Continuous(_) => "continuous",
            ActionsRef::MultiDiscrete(_) => "multi-discrete",
        }
    }

    /// The action of env `i` when each env takes `dim` values.
    #[inline]
    pub fn get(&self, i: usize, dim: usize) -> ActionRef<'a> {
        match *self {
            ActionsRef::Discrete(a) => ActionRef::Discrete(a[i]),
            ActionsRef::Continuous(a) => ActionRef::Continuous(&a[i * dim..(i + 1) * dim]),
            ActionsRef::MultiDiscrete(a) => ActionRef::MultiDiscrete(&a[i * dim..(i + 1) * dim]),
        }
    }

    /// The actions of envs `lo..hi`.
    #[inline]
    fn slice(&self, lo: usize, hi: usize, dim: usize) -> ActionsRef<'a> {
        match *self {
            ActionsRef::Discrete(a) => ActionsRef::Discrete(&a[lo..hi]),
            ActionsRef::Continuous(a) => ActionsRef::Continuous(&a[lo * dim..hi * dim]),
            ActionsRef::MultiDiscrete(a) => ActionsRef::MultiDiscrete(&a[lo * dim..hi * dim]),
        }
    }
}

/// A batch of environments with contiguous output buffers. Call [`reset`](Self::reset)
/// first; after each [`step`](Self::step) read the buffers through the slice accessors.
pub trait VectorEnv: Send {
    /// Number of envs.
    fn num_envs(&self) -> usize;
    /// Observation space of one env.
    fn single_observation_space(&self) -> &Space;
    /// Action space of one env.
    fn single_action_space(&self) -> &Space;
    /// Observation buffer length of one env.
    fn obs_dim(&self) -> usize;
    /// Action values per env in [`ActionsRef`] (1 for discrete).
    fn action_dim(&self) -> usize;
    /// The autoreset mode.
    fn autoreset_mode(&self) -> AutoresetMode;
    /// Resets every env (env `i` with `seed + i`).
    fn reset(&mut self, seed: Option<u64>) -> Result<()>;
    /// Resets every env, env `i` with `seeds[i]` (`None` continues its stream): Gymnasium's
    /// `reset(seed=[...])`. Errors unless `seeds.len() == num_envs()`.
    fn reset_each(&mut self, seeds: &[Option<u64>]) -> Result<()>;
    /// Steps every env with its action. On error (the lowest failing env index is reported
    /// in [`CoreError::InEnv`]) the batch is left mid-step and must be `reset`.
    fn step(&mut self, actions: ActionsRef<'_>) -> Result<()>;
    /// Observations, `[num_envs * obs_dim]`, env-major.
    fn observations(&self) -> &[f32];
    /// Rewards of the last step.
    fn rewards(&self) -> &[f64];
    /// Statuses of the last step.
    fn statuses(&self) -> &[Status];
    /// `SameStep` mode: final observations, row `i` valid where `final_mask()[i]`.
    fn final_observations(&self) -> &[f32];
    /// `SameStep` mode: which envs were reset this step (always false in `NextStep`).
    fn final_mask(&self) -> &[bool];
    /// Which envs were reset during the last step. In `NextStep` mode their action was
    /// ignored and their reward 0 and `Running` status belong to no transition (mask them
    /// out of training data); in `SameStep` mode this equals `final_mask`.
    fn reset_mask(&self) -> &[bool];
    /// Infos of the last step (or of the reset, for envs reset in it).
    fn infos(&self) -> &[Info];
    /// `SameStep` mode: infos of the steps that ended episodes.
    fn final_infos(&self) -> &[Info];
    /// Where `statuses()[i]` is done: the return of the episode that just ended.
    fn episode_returns(&self) -> &[f64];
    /// Where `statuses()[i]` is done: the length of the episode that just ended.
    fn episode_lengths(&self) -> &[u64];
}

/// The output buffers of a vector env.
#[derive(Debug, Clone)]
pub(crate) struct Buffers {
    pub obs: Vec<f32>,
    pub rewards: Vec<f64>,
    pub statuses: Vec<Status>,
    pub final_obs: Vec<f32>,
    pub final_mask: Vec<bool>,
    pub infos: Vec<Info>,
    pub final_infos: Vec<Info>,
    pub autoreset: Vec<bool>,
    pub was_reset: Vec<bool>,
    pub ep_return: Vec<f64>,
    pub ep_length: Vec<u64>,
    pub done_return: Vec<f64>,
    pub done_length: Vec<u64>,
}

impl Buffers {
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            statuses: vec![Status::Running; n],
            final_obs: vec![0.0; n * obs_dim],
            final_mask: vec![false; n],
            infos: vec![Info::new(); n],
            final_infos: vec![Info::new(); n],
            autoreset: vec![false; n],
            was_reset: vec![false; n],
            ep_return: vec![0.0; n],
            ep_length: vec![0; n],
            done_return: vec![0.0; n],
            done_length: vec![0; n],
        }
    }

    pub fn rows(&mut self) -> Rows<'_> {
        Rows {
            obs: &mut self.obs,
            rewards: &mut self.rewards,
            statuses: &mut self.statuses,
            final_obs: &mut self.final_obs,
            final_mask: &mut self.final_mask,
            infos: &mut self.infos,
            final_infos: &mut self.final_infos,
            autoreset: &mut self.autoreset,
            was_reset: &mut self.was_reset,
            ep_return: &mut self.ep_return,
            ep_length: &mut self.ep_length,
            done_return: &mut self.done_return,
            done_length: &mut self.done_length,
        }
    }
}

/// Mutable views of the rows of a range of envs.
pub(crate) struct Rows<'a> {
    pub obs: &'a mut [f32],
    pub rewards: &'a mut [f64],
    pub statuses: &'a mut [Status],
    pub final_obs: &'a mut [f32],
    pub final_mask: &'a mut [bool],
    pub infos: &'a mut [Info],
    pub final_infos: &'a mut [Info],
    pub autoreset: &'a mut [bool],
    pub was_reset: &'a mut [bool],
    pub ep_return: &'a mut [f64],
    pub ep_length: &'a mut [u64],
    pub done_return: &'a mut [f64],
    pub done_length: &'a mut [u64],
}

/// Shared construction checks: at least one env, all with the spaces of env 0.
pub(crate) fn check_envs<E: Env>(envs: &[E]) -> Result<(Space, Space)> {
    let first = envs.first().ok_or(CoreError::InvalidConfig {
        field: "num_envs",
        value: "0".into(),
        expected: "at least one env",
    })?;
    let obs = first.observation_space().clone();
    let act = first.action_space().clone();
    for (index, e) in envs.iter().enumerate().skip(1) {
        if *e.observation_space() != obs {
            return Err(CoreError::MismatchedSpaces {
                index,
                which: "observation",
                expected: obs.to_string(),
                found: e.observation_space().to_string(),
            });
        }
        if *e.action_space() != act {
            return Err(CoreError::MismatchedSpaces {
                index,
                which: "action",
                expected: act.to_string(),
                found: e.action_space().to_string(),
            });
        }
    }
    Ok((obs, act))
}

/// Checks the kind and length of a batch of actions.
pub(crate) fn check_actions(
    actions: &ActionsRef<'_>,
    space: &Space,
    num_envs: usize,
    dim: usize,
) -> Result<()> {
    let expected_kind = space.action_kind();
    if actions.kind_name() != expected_kind {
        return Err(CoreError::ActionKind {
            expected: expected_kind,
            found: actions.kind_name(),
        });
    }
    let expected = match actions {
        ActionsRef::Discrete(_) => num_envs,
        _ => num_envs * dim,
    };
    crate::error::check_len("actions", actions.len(), expected)
}

/// The seeds of a reset: one base seed (env `i` gets `seed + i`) or one per env.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Seeds<'a> {
    /// `reset(seed)`: env `i` with `seed + i` (wrapping), or `None` for all.
    Base(Option<u64>),
    /// `reset_each(seeds)`: env `i` with `seeds[i]` (length checked by the caller).
    Each(&'a [Option<u64>]),
}

impl Seeds<'_> {
    /// The seed of env `i` (a global index).
    #[inline]
    pub(crate) fn get(&self, i: usize) -> Option<u64> {
        match self {
            Seeds::Base(seed) => seed.map(|s| s.wrapping_add(i as u64)),
            Seeds::Each(seeds) => seeds[i],
        }
    }
}

/// Resets envs `envs` (global indices from `first`), writing into `rows`.
/// Returns the local index of the first failing env.
pub(crate) fn reset_range<E: Env>(
    envs: &mut [E],
    first: usize,
    seeds: Seeds<'_>,
    obs_dim: usize,
    rows: Rows<'_>,
) -> std::result::Result<(), (usize, CoreError)> {
    for (i, env) in envs.iter_mut().enumerate() {
        let s = seeds.get(first + i);
        rows.infos[i].clear();
        rows.final_infos[i].clear();
        env.reset_into(
            s,
            &mut rows.obs[i * obs_dim..(i + 1) * obs_dim],
            &mut rows.infos[i],
        )
        .map_err(|e| (i, e))?;
        rows.rewards[i] = 0.0;
        rows.statuses[i] = Status::Running;
        rows.final_mask[i] = false;
        rows.autoreset[i] = false;
        rows.was_reset[i] = false;
        rows.ep_return[i] = 0.0;
        rows.ep_length[i] = 0;
        rows.done_return[i] = 0.0;
        rows.done_length[i] = 0;
    }
    Ok(())
}

/// Steps envs `envs` with their slice of `actions`, writing into `rows`: the hot loop.
/// Returns the local index of the first failing env.
#[inline]
pub(crate) fn step_range<E: Env>(
    envs: &mut [E],
    mode: AutoresetMode,
    actions: ActionsRef<'_>,
    obs_dim: usize,
    act_dim: usize,
    rows: Rows<'_>,
) -> std::result::Result<(), (usize, CoreError)> {
    let n = envs.len();
    // One monomorphised loop per action kind; the slices are cut to `n` rows up front so
    // the indexing in the loop needs no bounds checks.
    match actions {
        ActionsRef::Discrete(a) => {
            let a = &a[..n];
            step_loop(envs, mode, |i| ActionRef::Discrete(a[i]), obs_dim, rows)
        }
        ActionsRef::Continuous(a) => {
            let a = &a[..n * act_dim];
            step_loop(
                envs,
                mode,
                |i| ActionRef::Continuous(&a[i * act_dim..(i + 1) * act_dim]),
                obs_dim,
                rows,
            )
        }
        ActionsRef::MultiDiscrete(a) => {
            let a = &a[..n * act_dim];
            step_loop(
                envs,
                mode,
                |i| ActionRef::MultiDiscrete(&a[i * act_dim..(i + 1) * act_dim]),
                obs_dim,
                rows,
            )
        }
    }
}

#[inline(always)]
fn step_loop<'a, E: Env, F: Fn(usize) -> ActionRef<'a>>(
    envs: &mut [E],
    mode: AutoresetMode,
    action: F,
    obs_dim: usize,
    rows: Rows<'_>,
) -> std::result::Result<(), (usize, CoreError)> {
    let n = envs.len();
    let Rows {
        obs,
        rewards,
        statuses,
        final_obs,
        final_mask,
        infos,
        final_infos,
        autoreset,
        was_reset,
        ep_return,
        ep_length,
        done_return,
        done_length,
    } = rows;
    let (rewards, statuses, infos, autoreset, was_reset) = (
        &mut rewards[..n],
        &mut statuses[..n],
        &mut infos[..n],
        &mut autoreset[..n],
        &mut was_reset[..n],
    );
    let (ep_return, ep_length, done_return, done_length) = (
        &mut ep_return[..n],
        &mut ep_length[..n],
        &mut done_return[..n],
        &mut done_length[..n],
    );
    let rows_obs = obs[..n * obs_dim].chunks_exact_mut(obs_dim);
    match mode {
        AutoresetMode::NextStep => {
            for ((i, env), obs) in envs.iter_mut().enumerate().zip(rows_obs) {
                let info = &mut infos[i];
                info.clear();
                was_reset[i] = autoreset[i];
                if autoreset[i] {
                    env.reset_into(None, obs, info).map_err(|e| (i, e))?;
                    rewards[i] = 0.0;
                    statuses[i] = Status::Running;
                    autoreset[i] = false;
                } else {
                    let s = env.step_into(action(i), obs, info).map_err(|e| (i, e))?;
                    rewards[i] = s.reward;
                    statuses[i] = s.status;
                    ep_return[i] += s.reward;
                    ep_length[i] += 1;
                    if s.status.is_done() {
                        autoreset[i] = true;
                        done_return[i] = ep_return[i];
                        done_length[i] = ep_length[i];
                        ep_return[i] = 0.0;
                        ep_length[i] = 0;
                    }
                }
            }
        }
        AutoresetMode::SameStep => {
            let (final_mask, final_infos) = (&mut final_mask[..n], &mut final_infos[..n]);
            let final_rows = final_obs[..n * obs_dim].chunks_exact_mut(obs_dim);
            for (((i, env), obs), fobs) in envs.iter_mut().enumerate().zip(rows_obs).zip(final_rows)
            {
                infos[i].clear();
                final_infos[i].clear();
                final_mask[i] = false;
                was_reset[i] = false;
                let s = env
                    .step_into(action(i), obs, &mut infos[i])
                    .map_err(|e| (i, e))?;
                rewards[i] = s.reward;
                statuses[i] = s.status;
                ep_return[i] += s.reward;
                ep_length[i] += 1;
                if s.status.is_done() {
                    done_return[i] = ep_return[i];
                    done_length[i] = ep_length[i];
                    ep_return[i] = 0.0;
                    ep_length[i] = 0;
                    fobs.copy_from_slice(obs);
                    final_mask[i] = true;
                    was_reset[i] = true;
                    std::mem::swap(&mut infos[i], &mut final_infos[i]);
                    infos[i].clear();
                    env.reset_into(None, obs, &mut infos[i])
                        .map_err(|e| (i, e))?;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
