//! Asynchronous Advantage Actor-Critic (Mnih et al. 2016, "Asynchronous Methods for Deep
//! Reinforcement Learning", Algorithm S3): `workers` OS threads, each with its own envs and
//! its own copy of the network, each repeating
//!
//! 1. sync the local parameters `θ' ← θ` from the shared ones,
//! 2. roll out `n_steps` steps of its `envs_per_worker` envs with `π_θ'`,
//! 3. compute the A2C gradient of its rollout locally (the lecture's "asynchronous parallel
//!    actor-critic": `Â_t = Σ_{k<n} γ^k r_{t+k} + γ^n V(s_{t+n}) − V(s_t)`, the n-step
//!    return minus the value, or GAE(λ) if `gae_lambda < 1`), with
//!    `L = −mean(Â log π(a|s)) − c_e mean(H[π(·|s)]) + c_v mean((R − V(s))²)`,
//!    clipped to a global norm,
//! 4. apply it to the shared parameters with the shared optimizer (Mnih et al.'s "shared
//!    RMSProp": one set of square averages for all workers; Adam optionally).
//!
//! Truncations bootstrap from `V(final obs)`, terminations do not (SB3 issue #633; the
//! [`Collector`] provides the final observations), switchable with
//! `handle_timeout_termination` for the negative control.
//!
//! # Shared parameters: a lock, not Hogwild
//! The shared parameters and the optimizer state sit behind one `Mutex`, held for one
//! critical section per gradient: apply the gradient with the optimizer, count the update,
//! copy the new parameters back into the worker's network (step 1 of its next iteration)
//! and claim the next update slot. Why not Hogwild (Recht et al. 2011, lock-free racy
//! writes, which Mnih et al. used):
//! - safe Rust has no racy `f32` writes; Hogwild needs every parameter as an `AtomicU32`
//!   (bit-cast loads and stores, no vectorised optimizer) or `unsafe` data races, which are
//!   undefined behaviour in Rust's memory model, not merely "racy";
//! - the optimizer state (RMSprop square averages, Adam moments and its step count) would be
//!   raced too, and with one worker the run could not be the required bit-identical one;
//! - the lock costs little here: with the 64-64 networks (~9 k parameters) the critical
//!   section is one RMSprop step plus a 36 KB copy. Measured on CartPole-v1 (2 workers of
//!   4 envs, 20 k updates, 2-core machine under a load average of ~15): hold median
//!   8-16 µs, p99 < 33 µs; wait median < 128 ns, p99 < 1 µs; at the median hold the lock
//!   is busy ~3% of the wall time (~9% counting preempted holds). The rare long holds and waits (tens of ms) are the OS preempting a holder on the
//!   oversubscribed machine, the one real cost of a lock over Hogwild. [`A3cRun::workers`]
//!   reports each worker's wait / hold totals, maxima and histograms
//!   (`tests/a3c.rs`, `throughput_and_lock_figures`).
//!
//! # Counting, metrics, callbacks, early stop
//! An *update* is one gradient applied to the shared parameters; the run applies exactly
//! `total_timesteps / (envs_per_worker * n_steps)` of them (workers claim update slots under
//! the lock before each rollout, so none is wasted). `global_step` counts the env steps of
//! applied gradients. Each applied gradient yields one [`UpdateMetrics`] (its worker's
//! rollout: episodes, losses, gradient norm), numbered in application order.
//!
//! Workers send their metrics to the calling thread, which records them in update order,
//! writes nothing and runs the callback (which need not be `Send`). When a callback is set,
//! each worker waits for the callback's verdict on its own update before its next rollout,
//! so a `Stop` after update `u` stops a one-worker run exactly there; with `k` workers up to
//! `k − 1` other gradients already applied (at most one per other worker) complete the
//! history, and gradients still in flight are discarded. Without a callback nobody waits.
//!
//! # Checkpoints and determinism
//! At every `checkpoint_every`-th update the worker that applied it snapshots the shared
//! state (parameters, optimizer, observation statistics) under the lock and writes the
//! checkpoint (outside the lock) with its own generator; every worker then resets its envs
//! with seeds derived from [`boundary_seed`] (env state is not checkpointable, see
//! [`crate::checkpoint`]).
//!
//! # Observation normalisation
//! `normalize_observation` (off by default; Mnih et al. use none) normalises observations
//! with running statistics as A2C's [`Normalizer`] does, shared by the workers like the
//! parameters: each worker updates a local copy with every observation it takes, and in
//! its critical section brings it into the shared statistics and copies the result back.
//! If no other worker merged since its latest sync, the shared statistics simply become
//! its own (bit for bit, so one worker's statistics are A2C's); otherwise its increment
//! since that sync (count, mean and variance recovered by inverting Chan et al.'s merge) is
//! merged into them. At exit each worker merges what it observed after its last update,
//! so the final statistics are those of every observation the workers took. They are
//! saved in checkpoints, restored on resume and shown to the callback (the worker's
//! statistics after the update, including a boundary's env reset, as A2C's view).
//! Reward normalisation is not offered (its running return is per env and order-dependent).
//!
//! - `workers = 1`: the run is a pure function of `(config, seed)`, bit-identical run to
//!   run, at any `env_threads`, and resuming is bit-identical to never stopping. It is in
//!   fact bit-identical to [`crate::a2c`] with `num_envs = envs_per_worker` and the same
//!   optimizer settings, observation normalisation included (tested): A3C's per-worker
//!   computation is A2C's, the loss and its gradient are the same function.
//! - `workers > 1`: each worker's envs (env `i` of worker `w` is seeded `seed + w·E + i`,
//!   `E = envs_per_worker`, as one vector env of all `workers·E` envs would be), its action
//!   generator (`Rng::child(seed, 1 + w)`), the initial parameters, the number of updates
//!   and `global_step` are fixed by the seed. What varies run to run is the interleaving:
//!   which worker's gradient becomes update `u`, how stale it is (how many other updates
//!   were applied between its sync and its apply, reported as staleness), hence the
//!   parameters from the first update on, the metrics and episodes of each update, and
//!   where the callback's early stop lands. Resuming works (with any worker count) but
//!   cannot be bit-identical: worker 0 continues with the generator stored in the
//!   checkpoint (that of the worker which wrote it), the other workers with
//!   `Rng::child(boundary_seed(seed, u), 1 + w)`; all envs restart from the boundary seed.
//!
//! # Defaults
//! SB3's A2C defaults (its RMSprop `lr 7e-4, alpha 0.99, eps 1e-5`, `n_steps 5`, `γ 0.99`,
//! `vf_coef 0.5`, `max_grad_norm 0.5`, `ent_coef 0` as rl-zoo's CartPole entry) with
//! 2 workers of 4 envs: the 8 envs of rl-zoo's A2C CartPole setting, split between the
//! two cores of this machine. Mnih et al. used 16 workers of one env, `t_max = 5`, shared
//! RMSprop (`alpha 0.99`, `eps 0.1`) and entropy 0.01 on Atari.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use rlforge_core::{Rng, RunningMeanStd};
use rlforge_nn::Parameters;
use rlforge_nn::optim::{
    Adam, AdamConfig, AnyOptimizer, Optimizer, RmsProp, RmsPropConfig, RmsPropStyle, clip_checked,
};

use crate::a2c::{A2cLoss, LossCoefs, LossScratch};
use crate::algo::Algorithm;
use crate::checkpoint;
use crate::config::{
    Common, check_common, check_normalizable, check_num_updates, check_resumed_normalizer,
    check_rms_prop, check_unit, set_field,
};
use crate::error::{AgentsError, Result};
use crate::policy::{Policy, PolicyConfig};
use crate::rollout::{Collector, Normalizer, check_finite};
use crate::train::{
    Boundary, Control, EnvFactory, Learner, RunOptions, TrainResult, UpdateMetrics, boundary_seed,
    make_vector_env, notify, progress_remaining, state_bytes, steps_per_second,
};
use rlforge_nn::engine::Loss;

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// The shared optimizer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum A3cOptimizer {
    /// RMSprop with one shared set of square averages (Mnih et al.'s "shared RMSProp").
    RmsProp,
    /// Adam (PyTorch defaults but `adam_eps`) with shared moments.
    Adam,
}

/// A3C hyperparameters. Defaults: SB3's A2C defaults, 2 workers of 4 envs (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct A3cConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// Total env steps of applied gradients (all workers).
    pub total_timesteps: u64,
    /// Worker threads, each with its own envs and network copy.
    pub workers: usize,
    /// Envs of each worker (one vector env per worker).
    pub envs_per_worker: usize,
    /// Steps per env per rollout (Mnih et al.'s `t_max`).
    #[serde(alias = "num_steps")]
    pub n_steps: usize,
    /// Learning rate (at the start, if annealed).
    pub learning_rate: f64,
    /// Anneal the learning rate linearly towards 0 over the updates.
    pub anneal_lr: bool,
    /// Discount factor.
    pub gamma: f64,
    /// GAE λ (1: n-step returns).
    pub gae_lambda: f64,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm limit of each worker's gradient.
    pub max_grad_norm: f64,
    /// `"rms_prop"` (default) or `"adam"`.
    pub optimizer: A3cOptimizer,
    /// RMSprop smoothing constant.
    pub rms_prop_alpha: f64,
    /// RMSprop epsilon.
    pub rms_prop_eps: f64,
    /// `"torch"` (default) or `"tf_like"` (SB3's `RMSpropTFLike`).
    pub rms_prop_style: RmsPropStyle,
    /// Adam epsilon (PyTorch: 1e-8).
    pub adam_eps: f64,
    /// Normalise advantages over each worker's rollout.
    pub normalize_advantage: bool,
    /// Normalise observations with running statistics shared by the workers (module docs;
    /// saved in checkpoints and needed to evaluate the policy).
    pub normalize_observation: bool,
    /// Bootstrap truncated episodes from `V(final obs)`.
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping each worker's envs (results do not depend on it).
    pub env_threads: usize,
    /// Checkpoint boundary every this many updates (0: never); envs are reset there.
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary, if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape.
    pub policy: PolicyConfig,
}

impl Default for A3cConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            total_timesteps: 500_000,
            workers: 2,
            envs_per_worker: 4,
            n_steps: 5,
            learning_rate: 7e-4,
            anneal_lr: false,
            gamma: 0.99,
            gae_lambda: 1.0,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            optimizer: A3cOptimizer::RmsProp,
            rms_prop_alpha: 0.99,
            rms_prop_eps: 1e-5,
            rms_prop_style: RmsPropStyle::Torch,
            adam_eps: 1e-8,
            normalize_advantage: false,
            normalize_observation: false,
            handle_timeout_termination: true,
            env_threads: 1,
            checkpoint_every: 0,
            checkpoint_path: None,
            policy: PolicyConfig::default(),
        }
    }
}

impl A3cConfig {
    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field; returns `(batch, num_updates)`: the rows of one worker's
    /// rollout (`envs_per_worker * n_steps`) and the number of gradients the run applies.
    pub fn validate(&self) -> Result<(usize, u64)> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("workers", self.workers as u64),
                ("envs_per_worker", self.envs_per_worker as u64),
                ("n_steps", self.n_steps as u64),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            max_grad_norm: Some(self.max_grad_norm),
            adam_eps: Some(self.adam_eps),
        })?;
        check_unit("gae_lambda", self.gae_lambda)?;
        check_rms_prop(self.rms_prop_alpha, self.rms_prop_eps)?;
        self.policy.validate()?;
        let batch = self.envs_per_worker * self.n_steps;
        let rows_of = "a rollout (envs_per_worker * n_steps)";
        check_normalizable(
            self.normalize_advantage,
            batch,
            ("n_steps", self.n_steps),
            rows_of,
        )?;
        let num_updates =
            check_num_updates(self.total_timesteps, batch, "envs_per_worker * n_steps")?;
        Ok((batch, num_updates))
    }

    /// The shared optimizer for `num_params` parameters.
    fn make_optimizer(&self, num_params: usize) -> Result<AnyOptimizer> {
        Ok(match self.optimizer {
            A3cOptimizer::RmsProp => {
                let c = RmsPropConfig {
                    lr: self.learning_rate,
                    alpha: self.rms_prop_alpha,
                    eps: self.rms_prop_eps,
                    style: self.rms_prop_style,
                    ..RmsPropConfig::default()
                };
                AnyOptimizer::RmsProp(RmsProp::new(c, num_params)?)
            }
            A3cOptimizer::Adam => {
                let c = AdamConfig {
                    lr: self.learning_rate,
                    eps: self.adam_eps,
                    ..AdamConfig::default()
                };
                AnyOptimizer::Adam(Adam::new(c, num_params)?)
            }
        })
    }
}

// ---------------------------------------------------------------------------------------
// Run statistics
// ---------------------------------------------------------------------------------------

/// What one worker did, and how it fared with the lock (wall-clock figures vary run to run).
#[derive(Clone, Debug, PartialEq)]
pub struct WorkerStats {
    /// Worker index.
    pub worker: usize,
    /// Gradients this worker applied to the shared parameters.
    pub applied: u64,
    /// Rollouts whose gradient was discarded because the run had stopped.
    pub discarded: u64,
    /// Lock acquisitions (one per applied gradient, plus the first sync, plus with
    /// `normalize_observation` a last merge of the observation statistics at exit).
    pub acquisitions: u64,
    /// Total time spent waiting for the lock.
    pub wait: Duration,
    /// Longest single wait.
    pub max_wait: Duration,
    /// Total time the lock was held (optimizer step, copy, bookkeeping).
    pub hold: Duration,
    /// Longest single hold.
    pub max_hold: Duration,
    /// Sum over applied gradients of their staleness: updates applied by other workers
    /// between this worker's sync and its apply (always 0 with one worker).
    pub staleness_sum: u64,
    /// Largest staleness of one gradient.
    pub max_staleness: u64,
    /// Lock waits by duration: entry `k` counts waits in `[2^(k-1), 2^k)` ns (entry 0: 0 ns).
    pub wait_histogram: [u64; 40],
    /// Lock holds by duration, bucketed like `wait_histogram`.
    pub hold_histogram: [u64; 40],
}

impl Default for WorkerStats {
    fn default() -> Self {
        Self {
            worker: 0,
            applied: 0,
            discarded: 0,
            acquisitions: 0,
            wait: Duration::ZERO,
            max_wait: Duration::ZERO,
            hold: Duration::ZERO,
            max_hold: Duration::ZERO,
            staleness_sum: 0,
            max_staleness: 0,
            wait_histogram: [0; 40],
            hold_histogram: [0; 40],
        }
    }
}

/// The histogram bucket of `d`: `k` with `2^(k-1) <= ns < 2^k` (0 for 0 ns).
fn bucket(d: Duration) -> usize {
    let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
    ((u64::BITS - ns.leading_zeros()) as usize).min(39)
}

/// The upper bound `2^k` ns of the bucket holding quantile `q` of `hist`.
fn quantile(hist: &[u64; 40], q: f64) -> Duration {
    let total: u64 = hist.iter().sum();
    let target = (q.clamp(0.0, 1.0) * total as f64).ceil().max(1.0) as u64;
    let mut seen = 0;
    for (k, &n) in hist.iter().enumerate() {
        seen += n;
        if seen >= target {
            return Duration::from_nanos(1u64 << k);
        }
    }
    Duration::ZERO
}

impl WorkerStats {
    /// Mean lock wait per acquisition.
    pub fn mean_wait(&self) -> Duration {
        self.wait / u32::try_from(self.acquisitions.max(1)).unwrap_or(u32::MAX)
    }

    /// Mean lock hold per acquisition.
    pub fn mean_hold(&self) -> Duration {
        self.hold / u32::try_from(self.acquisitions.max(1)).unwrap_or(u32::MAX)
    }

    /// Quantile `q` of the lock waits, to within a factor 2 (the upper bound of its
    /// power-of-two bucket); robust to the rare wait behind a preempted holder.
    pub fn wait_quantile(&self, q: f64) -> Duration {
        quantile(&self.wait_histogram, q)
    }

    /// Quantile `q` of the lock holds, to within a factor 2 (see [`Self::wait_quantile`]).
    pub fn hold_quantile(&self, q: f64) -> Duration {
        quantile(&self.hold_histogram, q)
    }

    /// Mean staleness per applied gradient.
    pub fn mean_staleness(&self) -> f64 {
        self.staleness_sum as f64 / self.applied.max(1) as f64
    }

    fn record_lock(&mut self, asked: Instant, got: Instant, released: Instant) {
        let (wait, hold) = (got - asked, released - got);
        self.acquisitions += 1;
        self.wait += wait;
        self.hold += hold;
        self.max_wait = self.max_wait.max(wait);
        self.max_hold = self.max_hold.max(hold);
        self.wait_histogram[bucket(wait)] += 1;
        self.hold_histogram[bucket(hold)] += 1;
    }
}

/// A training run with its per-worker statistics.
#[derive(Clone, Debug)]
pub struct A3cRun {
    /// The result, as [`A3c::train_with`](crate::algo::Algorithm::train_with) returns it.
    pub result: TrainResult,
    /// One entry per worker, by index.
    pub workers: Vec<WorkerStats>,
    /// Wall time of the run (from the first env construction to the last worker's exit).
    pub wall: Duration,
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// A3C behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct A3c;

impl Algorithm for A3c {
    type Config = A3cConfig;
    const NAME: &'static str = "a3c";
    const DESCRIPTION: &'static str =
        "Asynchronous Advantage Actor-Critic (worker threads, shared RMSprop)";

    fn validate(config: &A3cConfig) -> Result<()> {
        config.validate().map(|_| ())
    }

    fn steps_per_update(config: &A3cConfig) -> u64 {
        (config.envs_per_worker * config.n_steps) as u64
    }

    /// Trains with a callback, a custom env factory (called with the global env index
    /// `w * envs_per_worker + i`) or a checkpoint to resume from; with one worker a pure
    /// function of `(config, seed)`.
    fn train_with(config: &A3cConfig, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
        Ok(train_with_stats(config, seed, opts)?.result)
    }
}

crate::run_config!(A3cConfig);

/// The state behind the lock.
struct Shared {
    params: Vec<f32>,
    optimizer: AnyOptimizer,
    /// Update slots handed out (a worker claims one before each rollout).
    claimed: u64,
    /// Gradients applied.
    applied: u64,
    global_step: u64,
    /// The update of the latest env reset (0 at the start) and its env seed base.
    reset_epoch: u64,
    reset_base: u64,
    /// The shared observation statistics (no statistics without `normalize_observation`).
    normalizer: Normalizer,
    /// How many times workers have merged their statistics into `normalizer`.
    merges: u64,
}

/// A worker's view of the shared observation statistics at its latest sync.
struct StatsSync {
    /// The shared statistics it copied.
    rms: Option<RunningMeanStd>,
    /// [`Shared::merges`] at that time.
    merges: u64,
}

impl StatsSync {
    /// Copies the shared statistics into the worker's normaliser.
    fn pull(s: &Shared, local: &mut Normalizer) -> Self {
        local.obs_rms.clone_from(&s.normalizer.obs_rms);
        Self {
            rms: s.normalizer.obs_rms.clone(),
            merges: s.merges,
        }
    }

    /// Whether the worker has observed anything since its latest sync.
    fn changed(&self, local: &Normalizer) -> bool {
        match (&self.rms, &local.obs_rms) {
            (Some(then), Some(now)) => then.count != now.count,
            _ => false,
        }
    }

    /// Under the lock: brings the worker's statistics into the shared ones, then copies
    /// the result back. If no other worker merged since this worker's sync, the shared
    /// statistics become the worker's, bit for bit (so one worker keeps A2C's sequential
    /// statistics); otherwise the worker's increment since its sync is merged into them
    /// ([`merge_increment`]).
    fn push(&mut self, s: &mut Shared, local: &mut Normalizer) {
        if let (Some(then), Some(now), Some(shared)) =
            (&self.rms, &local.obs_rms, &mut s.normalizer.obs_rms)
        {
            if s.merges == self.merges {
                shared.clone_from(now);
            } else {
                merge_increment(shared, then, now);
            }
            s.merges += 1;
        }
        *self = Self::pull(s, local);
    }
}

/// Merges into `into` the samples that turned the statistics `then` into `now` (`now` =
/// `then` updated with more samples): their count, mean and population variance are
/// recovered by inverting Chan et al.'s merge, then merged with the same formula.
fn merge_increment(into: &mut RunningMeanStd, then: &RunningMeanStd, now: &RunningMeanStd) {
    let n = now.count - then.count;
    if n <= 0.0 {
        return;
    }
    let dim = now.dim();
    let (mut mean, mut var) = (vec![0.0f64; dim], vec![0.0f64; dim]);
    for j in 0..dim {
        mean[j] = (now.count * now.mean[j] - then.count * then.mean[j]) / n;
        let delta = mean[j] - then.mean[j];
        let m2 = now.var[j] * now.count
            - then.var[j] * then.count
            - delta * delta * then.count * n / now.count;
        var[j] = m2.max(0.0) / n;
    }
    into.update_from_moments(&mean, &var, n);
}

/// Worker → coordinator.
enum Msg {
    Update {
        worker: usize,
        metrics: UpdateMetrics,
        /// The shared parameters after this update, for the callback's view.
        params: Option<Vec<f32>>,
        /// The worker's observation statistics after this update (the shared ones, plus
        /// the observations of a checkpoint boundary's env reset), for the callback's view.
        normalizer: Option<Box<Normalizer>>,
    },
    Failed(AgentsError),
    /// The worker panicked (a bug); the panic is re-raised when the scope joins it.
    Panicked,
}

/// What the coordinator shows the callback of one update: the parameters and the
/// normalisation state (sent only when a callback is set, the latter only when normalising).
type View = (Option<Vec<f32>>, Option<Box<Normalizer>>);

/// What every worker reads.
struct Ctx<'a> {
    config: &'a A3cConfig,
    seed: u64,
    batch: usize,
    num_updates: u64,
    shared: &'a Mutex<Shared>,
    stop: &'a AtomicBool,
    env_factory: Option<EnvFactory<'a>>,
    /// A callback is set: wait for its verdict after each update.
    wait_for_verdict: bool,
    started: Instant,
    first_step: u64,
    /// The generators of the workers (worker 0's from the checkpoint when resuming).
    rngs: Vec<Rng>,
    /// With [`RunOptions::keep_final_state`]: what a checkpoint of the latest applied
    /// update would hold beyond the shared section.
    last: Option<Mutex<Option<LastUpdate>>>,
    /// [`RunOptions::fault`], armed on every worker thread.
    fault: Option<(&'static str, u64)>,
}

/// The state of the worker that applied update `update`, taken where a checkpoint boundary
/// at that update snapshots it (after the update, before a boundary's env reset).
struct LastUpdate {
    update: u64,
    global_step: u64,
    rng: Rng,
    normalizer: Normalizer,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A poisoned lock means a worker panicked inside the critical section; the scope
    // re-raises that panic when it joins, so the state is never used afterwards.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// [`A3c::train_with`](crate::algo::Algorithm::train_with), also returning each worker's lock and staleness statistics.
pub fn train_with_stats(config: &A3cConfig, seed: u64, opts: RunOptions<'_>) -> Result<A3cRun> {
    let RunOptions {
        mut callback,
        env_factory,
        resume_from,
        keep_final_state,
        vector_env,
        fault,
    } = opts;
    crate::train::check_fault(fault)?;
    if vector_env.is_some() {
        return Err(crate::error::invalid(
            "vector_env",
            "a vector env",
            "an env factory or a registry id (A3C's workers build their own envs)",
        ));
    }
    let (batch, num_updates) = config.validate()?;
    let started = Instant::now();

    // Network from stream 0 (the spaces from one probe env).
    let probe = make_vector_env(&config.env_id, env_factory, 1, 1)?;
    let mut init_rng = Rng::child(seed, 0);
    let mut policy = Policy::new(
        probe.single_observation_space(),
        probe.single_action_space(),
        &config.policy,
        &mut init_rng,
    )?;
    let obs_dim = probe.obs_dim();
    drop(probe);
    let mut optimizer = config.make_optimizer(policy.net().num_params())?;
    let mut rngs: Vec<Rng> = (0..config.workers)
        .map(|w| Rng::child(seed, 1 + w as u64))
        .collect();
    let (mut update, mut global_step, mut reset_base) = (0u64, 0u64, seed);
    let mut normalizer = Normalizer::new(
        obs_dim,
        config.envs_per_worker,
        config.normalize_observation,
        false,
        config.gamma,
    );
    if let Some(path) = &resume_from {
        let ck = checkpoint::load::<A3cConfig>(path)?;
        ck.check_compatible("a3c", &config.env_id, &policy, config.envs_per_worker, seed)?;
        if std::mem::discriminant(&ck.state.optimizer) != std::mem::discriminant(&optimizer) {
            return Err(AgentsError::CheckpointMismatch {
                path: path.clone(),
                field: "optimizer",
                expected: format!("{:?}", config.optimizer),
                found: format!("{:?}", ck.state.config.optimizer),
            });
        }
        ck.load_weights(&mut policy)?;
        let s = ck.state;
        check_resumed_normalizer(path, config.normalize_observation, &s.normalizer)?;
        normalizer = s.normalizer;
        (optimizer, update, global_step) = (s.optimizer, s.update, s.global_step);
        reset_base = boundary_seed(seed, update);
        for (w, r) in rngs.iter_mut().enumerate().skip(1) {
            *r = Rng::child(reset_base, 1 + w as u64);
        }
        rngs[0] = s.rng;
    }
    let mut view_normalizer = normalizer.clone();
    let shared = Mutex::new(Shared {
        params: policy.net().params().to_vec(),
        optimizer,
        claimed: update,
        applied: update,
        global_step,
        reset_epoch: update,
        reset_base,
        normalizer,
        merges: 0,
    });
    let stop = AtomicBool::new(false);
    let ctx = Ctx {
        config,
        seed,
        batch,
        num_updates,
        shared: &shared,
        stop: &stop,
        env_factory,
        wait_for_verdict: callback.is_some(),
        started,
        first_step: global_step,
        rngs,
        last: keep_final_state.then(|| Mutex::new(None)),
        fault,
    };
    let mut view = policy.clone();
    let mut history = Vec::new();
    let mut stopped = false;
    let mut failure: Option<AgentsError> = None;

    let stats = std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel::<Msg>();
        let mut verdicts: Vec<SyncSender<Control>> = Vec::with_capacity(config.workers);
        let mut handles = Vec::with_capacity(config.workers);
        for w in 0..config.workers {
            let (vtx, vrx) = mpsc::sync_channel(1);
            verdicts.push(vtx);
            let (tx, local, ctx) = (tx.clone(), policy.clone(), &ctx);
            handles.push(s.spawn(move || run_worker(ctx, w, local, tx, vrx)));
        }
        drop(tx);

        // Coordinate: record the metrics in update order, run the callback, relay stops.
        let mut pending: BTreeMap<u64, (usize, UpdateMetrics, View)> = BTreeMap::new();
        let mut next = update + 1;
        let mut halted = false;
        for msg in rx.iter() {
            match msg {
                Msg::Failed(_) | Msg::Panicked => {
                    // Stop everyone and release the workers waiting for a verdict (their
                    // updates may wait behind one that will never be reported).
                    stop.store(true, Ordering::SeqCst);
                    halted = true;
                    if let Msg::Failed(e) = msg {
                        failure.get_or_insert(e);
                    }
                    for (_, (w, _, _)) in std::mem::take(&mut pending) {
                        let _ = verdicts[w].send(Control::Stop);
                    }
                }
                Msg::Update { worker, .. } if halted => {
                    let _ = verdicts[worker].send(Control::Stop);
                }
                Msg::Update {
                    worker,
                    metrics,
                    params,
                    normalizer,
                } => {
                    pending.insert(metrics.update, (worker, metrics, (params, normalizer)));
                    while let Some((w, m, (p, nz))) = pending.remove(&next) {
                        next += 1;
                        let control = if stopped {
                            Control::Stop
                        } else {
                            if let Some(p) = &p {
                                view.net_mut().params_mut().copy_from_slice(p);
                            }
                            if let Some(nz) = nz {
                                view_normalizer = *nz;
                            }
                            // A callback error ends the run like a worker failure.
                            notify(callback.as_deref_mut(), &m, &view, &view_normalizer)
                                .unwrap_or_else(|e| {
                                    failure.get_or_insert(e);
                                    Control::Stop
                                })
                        };
                        if control == Control::Stop && !stopped {
                            stopped = true;
                            stop.store(true, Ordering::SeqCst);
                        }
                        if ctx.wait_for_verdict {
                            let _ = verdicts[w].send(control);
                        }
                        history.push(m);
                    }
                }
            }
        }
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect::<Vec<_>>()
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let wall = started.elapsed();
    let last = ctx
        .last
        .and_then(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()));
    let sh = shared.into_inner().unwrap_or_else(|e| e.into_inner());
    policy.net_mut().params_mut().copy_from_slice(&sh.params);
    // The final state: the shared section after the last applied update, with the
    // generator and statistics of the worker that applied it (what a checkpoint boundary
    // at that update writes); none if this run applied no update.
    let final_checkpoint = match last {
        Some(l) if l.update == sh.applied => {
            let learner = Learner {
                policy: &policy,
                rng: &l.rng,
                optimizer: &sh.optimizer,
                normalizer: &l.normalizer,
            };
            let run = ("a3c", config.env_id.as_str(), config.envs_per_worker, seed);
            Some(state_bytes(
                run,
                config.clone(),
                (l.update, l.global_step),
                learner,
            )?)
        }
        _ => None,
    };
    Ok(A3cRun {
        result: TrainResult {
            policy,
            normalizer: sh.normalizer,
            history,
            global_step: sh.global_step,
            updates: sh.applied,
            stopped_early: stopped && sh.applied < num_updates,
            final_checkpoint,
        },
        workers: stats,
        wall,
    })
}

/// One worker thread: reports a failure (or a panic) to the coordinator, so that no other
/// worker is left waiting for a verdict, and returns its statistics.
fn run_worker(
    ctx: &Ctx<'_>,
    w: usize,
    mut policy: Policy,
    tx: Sender<Msg>,
    verdict: Receiver<Control>,
) -> WorkerStats {
    let mut stats = WorkerStats {
        worker: w,
        ..WorkerStats::default()
    };
    let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| {
        worker_loop(ctx, w, &mut policy, &tx, &verdict, &mut stats)
    }));
    match outcome {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            ctx.stop.store(true, Ordering::SeqCst);
            let _ = tx.send(Msg::Failed(e));
        }
        Err(panic) => {
            ctx.stop.store(true, Ordering::SeqCst);
            let _ = tx.send(Msg::Panicked);
            std::panic::resume_unwind(panic);
        }
    }
    stats
}

fn worker_loop(
    ctx: &Ctx<'_>,
    w: usize,
    policy: &mut Policy,
    tx: &Sender<Msg>,
    verdict: &Receiver<Control>,
    stats: &mut WorkerStats,
) -> Result<()> {
    let c = ctx.config;
    let batch = ctx.batch;
    let epw = c.envs_per_worker;
    // Worker w's envs are envs w*E .. (w+1)*E of one big vector env.
    let offset = w * epw;
    let factory_w;
    let factory: Option<EnvFactory<'_>> = match ctx.env_factory {
        Some(f) => {
            factory_w = move |i: usize| f(offset + i);
            Some(&factory_w)
        }
        None => None,
    };
    let mut venv = make_vector_env(&c.env_id, factory, epw, c.env_threads)?;
    let normalizer = Normalizer::new(venv.obs_dim(), epw, c.normalize_observation, false, c.gamma);
    let mut collector = Collector::new(venv.as_ref(), c.n_steps, policy.action_dim(), normalizer)?;
    collector.handle_timeout_termination = c.handle_timeout_termination;
    let mut rng = ctx.rngs[w].clone();
    let env_seed = |base: u64| base.wrapping_add(offset as u64);
    rlforge_core::fault::arm(ctx.fault);

    // First sync and slot claim.
    let asked = Instant::now();
    let mut s = lock(ctx.shared);
    let got = Instant::now();
    let mut has_slot = !ctx.stop.load(Ordering::SeqCst) && s.claimed < ctx.num_updates;
    if has_slot {
        s.claimed += 1;
    }
    policy.net_mut().params_mut().copy_from_slice(&s.params);
    let mut sync = StatsSync::pull(&s, &mut collector.normalizer);
    let mut synced_at = s.applied;
    let (mut epoch, base) = (s.reset_epoch, s.reset_base);
    drop(s);
    stats.record_lock(asked, got, Instant::now());
    collector.reset(venv.as_mut(), Some(env_seed(base)))?;

    let coefs = LossCoefs::of(c.ent_coef, c.vf_coef, c.normalize_advantage);
    let mut scratch = LossScratch::new(batch);
    let rows: Vec<usize> = (0..batch).collect();
    while has_slot {
        // Rollout with the local parameters (a non-finite input is reported at the update
        // after the one these parameters come from).
        let at = |e: AgentsError| e.at_update(synced_at + 1);
        rlforge_core::fault::set_update(synced_at + 1);
        collector
            .collect(venv.as_mut(), policy, &mut rng)
            .map_err(at)?;

        // Advantages (λ = 1: n-step returns minus values).
        collector
            .buffer
            .compute_gae(c.gamma as f32, c.gae_lambda as f32)
            .map_err(at)?;

        // Local gradient of A2C's loss on the rollout.
        let a2c = A2cLoss {
            buf: &collector.buffer,
            coefs,
        };
        policy.net_mut().zero_grad();
        let sums = a2c.gradient(policy, &rows, &a2c.consts(&rows), &mut scratch)?;
        a2c.check(&sums).map_err(at)?;
        let loss = sums.mean(batch);
        let grads = policy.net_mut().grads_mut();
        rlforge_core::fault::poison("gradient", grads);
        let norm = clip_checked(grads, Some(c.max_grad_norm as f32))
            .map_err(|e| AgentsError::from(e).at_update(synced_at + 1))?;

        // Apply to the shared parameters, sync back, claim the next slot (one lock hold).
        let asked = Instant::now();
        let mut guard = lock(ctx.shared);
        let got = Instant::now();
        if ctx.stop.load(Ordering::SeqCst) {
            drop(guard);
            stats.record_lock(asked, got, Instant::now());
            stats.discarded += 1;
            break;
        }
        let s = &mut *guard;
        let update = s.applied + 1;
        let staleness = s.applied - synced_at;
        let lr = match c.anneal_lr {
            true => progress_remaining(update, ctx.num_updates) * c.learning_rate,
            false => c.learning_rate,
        };
        s.optimizer.set_lr(lr);
        s.optimizer.step(&mut s.params, policy.net().grads())?;
        rlforge_core::fault::set_update(update);
        rlforge_core::fault::poison("parameters", &mut s.params);
        rlforge_core::fault::poison("optimizer state", s.optimizer.state_mut()[0]);
        let shared_params = s.params.iter().map(|&x| x as f64);
        let state = s.optimizer.state().into_iter().flatten().map(|&x| x as f64);
        let finite = check_finite("parameters", shared_params)
            .and_then(|()| check_finite("optimizer state", state));
        if let Err(e) = finite {
            // The run ends here, before this update's boundary checkpoint: the latest file
            // is the last good one.
            ctx.stop.store(true, Ordering::SeqCst);
            return Err(e.at_update(update));
        }
        s.applied = update;
        s.global_step += batch as u64;
        let global_step = s.global_step;
        policy.net_mut().params_mut().copy_from_slice(&s.params);
        if c.normalize_observation {
            sync.push(s, &mut collector.normalizer);
        }
        synced_at = update;
        let boundary = c.checkpoint_every > 0 && update % c.checkpoint_every == 0;
        let snapshot = if boundary {
            s.reset_epoch = update;
            s.reset_base = boundary_seed(ctx.seed, update);
            Some(s.optimizer.clone())
        } else {
            None
        };
        let (new_epoch, new_base) = (s.reset_epoch, s.reset_base);
        has_slot = s.claimed < ctx.num_updates;
        if has_slot {
            s.claimed += 1;
        }
        drop(guard);
        stats.record_lock(asked, got, Instant::now());
        stats.applied += 1;
        stats.staleness_sum += staleness;
        stats.max_staleness = stats.max_staleness.max(staleness);

        // Logging.
        let m = collector.rollout_metrics(UpdateMetrics {
            update,
            global_step,
            policy_loss: loss.policy,
            value_loss: loss.value,
            entropy: loss.entropy,
            learning_rate: lr,
            grad_norm: norm as f64,
            fps: steps_per_second(global_step - ctx.first_step, Some(ctx.started)),
            ..UpdateMetrics::default()
        });
        if let Some(optimizer) = &snapshot {
            let boundary = Boundary {
                algorithm: "a3c",
                config: c,
                env_id: &c.env_id,
                checkpoint_every: c.checkpoint_every,
                checkpoint_path: c.checkpoint_path.as_deref(),
                seed: ctx.seed,
                num_envs: epw,
            };
            let learner = Learner {
                policy,
                rng: &rng,
                optimizer,
                normalizer: &collector.normalizer,
            };
            boundary.checkpoint(&m, learner)?;
        }
        if let Some(last) = &ctx.last {
            let mut l = last.lock().unwrap_or_else(|e| e.into_inner());
            // Workers finish updates out of order: keep the latest.
            if l.as_ref().is_none_or(|l| l.update < update) {
                *l = Some(LastUpdate {
                    update,
                    global_step,
                    rng: rng.clone(),
                    normalizer: collector.normalizer.clone(),
                });
            }
        }

        // Checkpoint boundary (any worker's): fresh episodes from the boundary seed (before
        // the callback, as A2C: its view of the statistics includes the reset's).
        if new_epoch != epoch {
            epoch = new_epoch;
            collector.reset(venv.as_mut(), Some(env_seed(new_base)))?;
        }
        let params = ctx.wait_for_verdict.then(|| policy.net().params().to_vec());
        let normalizer = (ctx.wait_for_verdict && c.normalize_observation)
            .then(|| Box::new(collector.normalizer.clone()));
        if tx
            .send(Msg::Update {
                worker: w,
                metrics: m,
                params,
                normalizer,
            })
            .is_err()
        {
            break;
        }
        if ctx.wait_for_verdict && verdict.recv() != Ok(Control::Continue) {
            break;
        }
    }
    // The observations since the latest merge (a boundary reset, a discarded rollout) join
    // the shared statistics too, so that they are those of every observation seen.
    if sync.changed(&collector.normalizer) {
        let asked = Instant::now();
        let mut guard = lock(ctx.shared);
        let got = Instant::now();
        sync.push(&mut guard, &mut collector.normalizer);
        drop(guard);
        stats.record_lock(asked, got, Instant::now());
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_validation_name_fields() {
        let c = A3cConfig::default();
        assert_eq!(c.validate().unwrap(), (20, 25_000));
        for (k, v, needle) in [
            ("workers", "0", "workers = 0"),
            ("envs_per_worker", "0", "envs_per_worker = 0"),
            ("n_steps", "0", "n_steps = 0"),
            ("learning_rate", "-1", "learning_rate = -1"),
            ("gamma", "1.5", "gamma = 1.5"),
            ("gae_lambda", "2", "gae_lambda = 2"),
            ("ent_coef", "-0.1", "ent_coef = -0.1"),
            ("vf_coef", "-1", "vf_coef = -1"),
            ("max_grad_norm", "0", "max_grad_norm = 0"),
            ("rms_prop_alpha", "1", "rms_prop_alpha = 1"),
            ("rms_prop_eps", "0", "rms_prop_eps = 0"),
            ("adam_eps", "0", "adam_eps = 0"),
            ("total_timesteps", "19", "total_timesteps = 19"),
            ("env_id", "\"\"", "env_id"),
            ("policy.hidden", "[64, 0]", "policy.hidden"),
        ] {
            let mut c = A3cConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{k}={v}: {e}");
        }
        let c = A3cConfig {
            envs_per_worker: 1,
            n_steps: 1,
            normalize_advantage: true,
            ..A3cConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("normalize_advantage"), "{e}");
        let mut c = A3cConfig::default();
        c.set("optimizer", "adam").unwrap();
        assert_eq!(c.optimizer, A3cOptimizer::Adam);
        assert!(c.set("optimizer", "sgd").is_err());
        assert!(c.set("no_such_key", "1").is_err());
    }

    #[test]
    fn optimizers_follow_the_config() {
        let mut c = A3cConfig::default();
        match c.make_optimizer(10).unwrap() {
            AnyOptimizer::RmsProp(o) => {
                let k = o.config();
                assert_eq!((k.lr, k.alpha, k.eps), (7e-4, 0.99, 1e-5));
                assert_eq!(k.style, RmsPropStyle::Torch);
            }
            other => panic!("{other:?}"),
        }
        c.optimizer = A3cOptimizer::Adam;
        match c.make_optimizer(10).unwrap() {
            AnyOptimizer::Adam(o) => {
                let k = o.config();
                assert_eq!((k.lr, k.beta1, k.beta2, k.eps), (7e-4, 0.9, 0.999, 1e-8));
            }
            other => panic!("{other:?}"),
        }
    }

    /// Merging the increment `then → now` into other statistics gives what updating them
    /// with the increment's samples directly gives; a worker's push with nobody else's
    /// merge in between copies its statistics bit for bit.
    #[test]
    fn statistics_increments_merge_like_their_samples() {
        let mut rng = Rng::seed_from_u64(7);
        let mut batch = |n: usize, shift: f64| -> Vec<f32> {
            (0..n * 3)
                .map(|i| (rng.normal() * (1.0 + i as f64 % 3.0) + shift) as f32)
                .collect()
        };
        let (a, b1, b2, c) = (
            batch(500, 2.0),
            batch(40, -1.0),
            batch(7, 5.0),
            batch(90, 0.5),
        );
        let mut then = RunningMeanStd::new(3);
        then.update_batch(&a);
        let mut now = then.clone();
        now.update_batch(&b1);
        now.update_batch(&b2);
        let mut direct = RunningMeanStd::new(3);
        direct.update_batch(&c);
        let mut merged = direct.clone();
        direct.update_batch(&[b1.clone(), b2.clone()].concat());
        merge_increment(&mut merged, &then, &now);
        assert!((merged.count - direct.count).abs() < 1e-9);
        for j in 0..3 {
            assert!((merged.mean[j] - direct.mean[j]).abs() < 1e-10, "mean {j}");
            assert!((merged.var[j] - direct.var[j]).abs() < 1e-9, "var {j}");
        }
        // No new samples: nothing changes.
        let before = merged.clone();
        merge_increment(&mut merged, &now, &now);
        assert_eq!(merged, before);

        // Pushes: exact copy when nobody merged since the sync, increment otherwise.
        let mut shared = Shared {
            params: Vec::new(),
            optimizer: A3cConfig::default().make_optimizer(1).unwrap(),
            claimed: 0,
            applied: 0,
            global_step: 0,
            reset_epoch: 0,
            reset_base: 0,
            normalizer: Normalizer::new(3, 1, true, false, 0.99),
            merges: 0,
        };
        let (mut w0, mut w1) = (
            Normalizer::new(3, 1, true, false, 0.99),
            Normalizer::new(3, 1, true, false, 0.99),
        );
        let mut s0 = StatsSync::pull(&shared, &mut w0);
        let mut s1 = StatsSync::pull(&shared, &mut w1);
        w0.obs_rms.as_mut().unwrap().update_batch(&a);
        w1.obs_rms.as_mut().unwrap().update_batch(&c);
        assert!(s0.changed(&w0) && s1.changed(&w1));
        let w0_stats = w0.obs_rms.clone();
        s0.push(&mut shared, &mut w0);
        assert_eq!(shared.normalizer.obs_rms, w0_stats);
        assert_eq!(w0.obs_rms, w0_stats);
        assert!(!s0.changed(&w0));
        s1.push(&mut shared, &mut w1);
        let mut both = RunningMeanStd::new(3);
        both.update_batch(&[a.clone(), c.clone()].concat());
        let got = shared.normalizer.obs_rms.as_ref().unwrap();
        assert_eq!(shared.merges, 2);
        assert_eq!(w1.obs_rms.as_ref(), Some(got));
        for j in 0..3 {
            assert!((got.mean[j] - both.mean[j]).abs() < 1e-10);
            assert!((got.var[j] - both.var[j]).abs() < 1e-9);
        }
    }

    #[test]
    fn worker_stats_means() {
        let mut s = WorkerStats::default();
        let t = Instant::now();
        s.record_lock(
            t,
            t + Duration::from_micros(3),
            t + Duration::from_micros(10),
        );
        s.record_lock(
            t,
            t + Duration::from_micros(1),
            t + Duration::from_micros(2),
        );
        assert_eq!(s.acquisitions, 2);
        assert_eq!(s.mean_wait(), Duration::from_micros(2));
        assert_eq!(s.mean_hold(), Duration::from_micros(4));
        assert_eq!(s.max_wait, Duration::from_micros(3));
        assert_eq!(s.max_hold, Duration::from_micros(7));
        s.applied = 4;
        s.staleness_sum = 6;
        assert_eq!(s.mean_staleness(), 1.5);
        // 3000 ns and 1000 ns waits: buckets [2048, 4096) and [512, 1024).
        assert_eq!(s.wait_histogram[12], 1);
        assert_eq!(s.wait_histogram[10], 1);
        assert_eq!(s.wait_quantile(0.5), Duration::from_nanos(1024));
        assert_eq!(s.wait_quantile(1.0), Duration::from_nanos(4096));
        assert_eq!(s.hold_quantile(0.5), Duration::from_nanos(1024));
        assert_eq!(bucket(Duration::ZERO), 0);
        assert_eq!(bucket(Duration::from_nanos(1)), 1);
        assert_eq!(quantile(&[0; 40], 0.5), Duration::ZERO);
    }
}
