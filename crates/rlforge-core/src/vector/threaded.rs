//! [`ThreadedVectorEnv`]: contiguous chunks of envs stepped on a persistent thread pool.

use std::time::Duration;

use crate::env::{Env, Info, Status};
use crate::error::{CoreError, Result};
use crate::space::Space;

use super::pool::Pool;
use super::{
    ActionsRef, AutoresetMode, Buffers, Rows, Seeds, VectorEnv, check_actions, check_envs,
    reset_range, step_range,
};

/// Options of a [`ThreadedVectorEnv`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ThreadedOptions {
    /// Threads in total, the caller's included (at least 1).
    pub threads: usize,
    /// Smallest number of envs in a chunk: batches smaller than two chunks run on the
    /// calling thread alone, since waking a worker costs more than a few tiny steps.
    pub min_chunk: usize,
    /// Chunks per thread (more chunks balance the load when threads start late).
    pub chunks_per_thread: usize,
    /// How long an idle worker spins for the next batch before it parks.
    pub spin: Duration,
}

impl Default for ThreadedOptions {
    /// 2 threads, chunks of at least 16 envs, 4 chunks per thread, 50 µs spin.
    fn default() -> Self {
        Self {
            threads: 2,
            min_chunk: 16,
            chunks_per_thread: 4,
            spin: Duration::from_micros(50),
        }
    }
}

/// `N` envs split into contiguous chunks that the calling thread and a persistent pool of
/// workers claim dynamically (so a late worker never stalls a step). Each env only ever
/// touches its own rows of the buffers, so results are bit-identical to
/// [`SyncVectorEnv`](super::SyncVectorEnv) for the same seeds and actions at any thread
/// count and chunking.
///
/// A panicking env in a batch of several chunks is caught and reported as
/// [`CoreError::Worker`] (the batch must then be reset); with a single chunk the panic
/// propagates, as in `SyncVectorEnv`.
#[derive(Debug)]
pub struct ThreadedVectorEnv<E> {
    envs: Vec<E>,
    observation_space: Space,
    action_space: Space,
    obs_dim: usize,
    act_dim: usize,
    mode: AutoresetMode,
    buf: Buffers,
    ready: bool,
    /// Chunk `t` is envs `bounds[t]..bounds[t + 1]`.
    bounds: Vec<usize>,
    errors: Vec<Option<(usize, CoreError)>>,
    pool: Pool,
}

/// A raw pointer that may cross threads; each task derives disjoint slices from it.
struct SendPtr<T>(*mut T);
impl<T> Clone for SendPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SendPtr<T> {}
// SAFETY: tasks only create non-overlapping slices from these pointers (one contiguous
// env range per task) and the owner does not touch the data while a batch runs.
unsafe impl<T: Send> Send for SendPtr<T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SendPtr<T> {}

impl<T> SendPtr<T> {
    /// # Safety
    /// `lo..hi` must be in bounds and not aliased by any other live slice.
    #[inline]
    unsafe fn slice<'a>(self, lo: usize, hi: usize) -> &'a mut [T] {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(lo), hi - lo) }
    }
}

/// Raw pointers to every buffer of a [`Buffers`].
#[derive(Clone, Copy)]
struct RawRows {
    obs: SendPtr<f32>,
    rewards: SendPtr<f64>,
    statuses: SendPtr<Status>,
    final_obs: SendPtr<f32>,
    final_mask: SendPtr<bool>,
    infos: SendPtr<Info>,
    final_infos: SendPtr<Info>,
    autoreset: SendPtr<bool>,
    was_reset: SendPtr<bool>,
    ep_return: SendPtr<f64>,
    ep_length: SendPtr<u64>,
    done_return: SendPtr<f64>,
    done_length: SendPtr<u64>,
}

impl RawRows {
    fn new(b: &mut Buffers) -> Self {
        RawRows {
            obs: SendPtr(b.obs.as_mut_ptr()),
            rewards: SendPtr(b.rewards.as_mut_ptr()),
            statuses: SendPtr(b.statuses.as_mut_ptr()),
            final_obs: SendPtr(b.final_obs.as_mut_ptr()),
            final_mask: SendPtr(b.final_mask.as_mut_ptr()),
            infos: SendPtr(b.infos.as_mut_ptr()),
            final_infos: SendPtr(b.final_infos.as_mut_ptr()),
            autoreset: SendPtr(b.autoreset.as_mut_ptr()),
            was_reset: SendPtr(b.was_reset.as_mut_ptr()),
            ep_return: SendPtr(b.ep_return.as_mut_ptr()),
            ep_length: SendPtr(b.ep_length.as_mut_ptr()),
            done_return: SendPtr(b.done_return.as_mut_ptr()),
            done_length: SendPtr(b.done_length.as_mut_ptr()),
        }
    }

    /// # Safety
    /// Envs `lo..hi` must be in bounds and no other live `Rows` may cover them.
    #[inline]
    unsafe fn rows<'a>(self, lo: usize, hi: usize, obs_dim: usize) -> Rows<'a> {
        // SAFETY: guaranteed by the caller; every buffer has `n` or `n * obs_dim` elements.
        unsafe {
            Rows {
                obs: self.obs.slice(lo * obs_dim, hi * obs_dim),
                rewards: self.rewards.slice(lo, hi),
                statuses: self.statuses.slice(lo, hi),
                final_obs: self.final_obs.slice(lo * obs_dim, hi * obs_dim),
                final_mask: self.final_mask.slice(lo, hi),
                infos: self.infos.slice(lo, hi),
                final_infos: self.final_infos.slice(lo, hi),
                autoreset: self.autoreset.slice(lo, hi),
                was_reset: self.was_reset.slice(lo, hi),
                ep_return: self.ep_return.slice(lo, hi),
                ep_length: self.ep_length.slice(lo, hi),
                done_return: self.done_return.slice(lo, hi),
                done_length: self.done_length.slice(lo, hi),
            }
        }
    }
}

impl<E: Env> ThreadedVectorEnv<E> {
    /// Batches `envs` on `threads >= 1` threads in total (the caller's thread included),
    /// with the other [`ThreadedOptions`] at their defaults.
    pub fn new(envs: Vec<E>, mode: AutoresetMode, threads: usize) -> Result<Self> {
        Self::with_options(
            envs,
            mode,
            ThreadedOptions {
                threads,
                ..ThreadedOptions::default()
            },
        )
    }

    /// Batches `envs` with explicit options.
    pub fn with_options(envs: Vec<E>, mode: AutoresetMode, opts: ThreadedOptions) -> Result<Self> {
        for (field, v) in [
            ("threads", opts.threads),
            ("min_chunk", opts.min_chunk),
            ("chunks_per_thread", opts.chunks_per_thread),
        ] {
            if v == 0 {
                return Err(CoreError::InvalidConfig {
                    field,
                    value: "0".into(),
                    expected: "at least 1",
                });
            }
        }
        let (observation_space, action_space) = check_envs(&envs)?;
        let n = envs.len();
        let chunks = n
            .div_ceil(opts.min_chunk)
            .min(opts.threads.saturating_mul(opts.chunks_per_thread))
            .max(1);
        let bounds: Vec<usize> = (0..=chunks).map(|t| t * n / chunks).collect();
        let workers = (opts.threads - 1).min(chunks - 1);
        let pool = Pool::new(workers, chunks, opts.spin).map_err(|e| CoreError::Worker {
            chunk: 0,
            reason: format!("could not spawn worker threads: {e}"),
        })?;
        let obs_dim = observation_space.buffer_len();
        let act_dim = action_space.action_len();
        Ok(Self {
            buf: Buffers::new(n, obs_dim),
            envs,
            observation_space,
            action_space,
            obs_dim,
            act_dim,
            mode,
            ready: false,
            errors: (0..chunks).map(|_| None).collect(),
            bounds,
            pool,
        })
    }

    /// Total number of threads used (the caller's included; fewer than asked for when
    /// there are fewer chunks than threads).
    pub fn threads(&self) -> usize {
        self.pool.workers() + 1
    }

    /// Number of chunks the envs are split into.
    pub fn chunks(&self) -> usize {
        self.bounds.len() - 1
    }

    /// The envs.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// The envs, mutably.
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    fn reset_seeds(&mut self, seeds: Seeds<'_>) -> Result<()> {
        self.ready = false;
        let obs_dim = self.obs_dim;
        self.run_chunks(|envs, first, rows| reset_range(envs, first, seeds, obs_dim, rows))?;
        self.ready = true;
        Ok(())
    }

    /// Runs `task(envs, first_index, rows)` on every chunk in parallel and reports the
    /// lowest failing env.
    fn run_chunks<F>(&mut self, task: F) -> Result<()>
    where
        F: Fn(&mut [E], usize, Rows<'_>) -> std::result::Result<(), (usize, CoreError)> + Sync,
    {
        if self.bounds.len() == 2 {
            // One chunk: no pool round trip.
            return task(&mut self.envs, 0, self.buf.rows()).map_err(|(index, e)| {
                CoreError::InEnv {
                    index,
                    source: Box::new(e),
                }
            });
        }
        let envs = SendPtr(self.envs.as_mut_ptr());
        let rows = RawRows::new(&mut self.buf);
        let errors = SendPtr(self.errors.as_mut_ptr());
        let bounds = &self.bounds;
        let obs_dim = self.obs_dim;
        let job = |t: usize| {
            let (lo, hi) = (bounds[t], bounds[t + 1]);
            // SAFETY: chunks `bounds[t]..bounds[t + 1]` are disjoint and in bounds, task
            // `t` runs exactly once per batch, and `self` is not touched until `run`
            // returns.
            let (envs, rows, slot) = unsafe {
                (
                    envs.slice(lo, hi),
                    rows.rows(lo, hi, obs_dim),
                    errors.slice(t, t + 1),
                )
            };
            slot[0] = task(envs, lo, rows).err().map(|(i, e)| (lo + i, e));
        };
        let run = self.pool.run(&job);
        if let Err(chunk) = run {
            for slot in &mut self.errors {
                *slot = None;
            }
            return Err(CoreError::Worker {
                chunk,
                reason: "an env panicked".into(),
            });
        }
        match self.errors.iter_mut().find_map(Option::take) {
            Some((index, e)) => {
                for slot in &mut self.errors {
                    *slot = None;
                }
                Err(CoreError::InEnv {
                    index,
                    source: Box::new(e),
                })
            }
            None => Ok(()),
        }
    }
}

impl<E: Env> VectorEnv for ThreadedVectorEnv<E> {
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
    fn step(&mut self, actions: ActionsRef<'_>) -> Result<()> {
        if !self.ready {
            return Err(CoreError::StepBeforeReset);
        }
        check_actions(&actions, &self.action_space, self.envs.len(), self.act_dim)?;
        let (mode, obs_dim, act_dim) = (self.mode, self.obs_dim, self.act_dim);
        let r = self.run_chunks(|envs, first, rows| {
            let acts = actions.slice(first, first + envs.len(), act_dim);
            step_range(envs, mode, acts, obs_dim, act_dim, rows)
        });
        if r.is_err() {
            self.ready = false;
        }
        r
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
