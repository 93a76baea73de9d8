//! What every training loop shares: the run harness (`Run`: setup, start or resume,
//! update counter and annealing, checkpoint boundary, callback, history), the vector env,
//! the per-update metrics, the logging hook ([`Callback`]) with early stop, run options
//! and the result.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde::de::DeserializeOwned;

use rlforge_core::{AutoresetMode, Env, Rng, SyncVectorEnv, ThreadedVectorEnv, VectorEnv};
use rlforge_envs::registry::{MakeOptions, make};
use rlforge_nn::Parameters;
use rlforge_nn::optim::{AnyOptimizer, Optimizer};

use crate::algo::Algorithm;
use crate::checkpoint::{self, FORMAT_VERSION, TrainState};
pub use crate::config::{EnvConfig, RunConfig};
use crate::error::{AgentsError, Result};
use crate::policy::Policy;
use crate::rollout::Normalizer;

/// Builds env `index` of a vector env (used instead of the registry, e.g. for test envs).
pub type EnvFactory<'a> = &'a (dyn Fn(usize) -> Result<Box<dyn Env>> + Sync);

/// What the single-learner loops (PPO, A2C, actor-critic, REINFORCE) build first, the same
/// way for all (after the caller validated its config): the vector env, the policy
/// initialised from generator stream 0 of the seed, stream 1 for actions (and shuffles),
/// and the [`Run`] harness holding the run options.
pub(crate) fn setup<'a, A: Algorithm>(
    config: &A::Config,
    limit: Limit,
    seed: u64,
    opts: RunOptions<'a>,
) -> Result<(Box<dyn VectorEnv + 'a>, Policy, Rng, Run<'a>)>
where
    A::Config: EnvConfig,
{
    let RunOptions {
        callback,
        env_factory,
        resume_from,
        keep_final_state,
        vector_env,
        fault,
    } = opts;
    check_fault(fault)?;
    rlforge_core::fault::arm(fault);
    let venv = match vector_env {
        Some(v) if v.num_envs() != config.num_envs() => {
            return Err(crate::error::invalid(
                "num_envs",
                config.num_envs(),
                &format!("the {} envs of the vector env given", v.num_envs()),
            ));
        }
        Some(v) => v,
        None => make_vector_env(
            config.env_id(),
            env_factory,
            config.num_envs(),
            config.env_threads(),
        )?,
    };
    let policy = Policy::new(
        venv.single_observation_space(),
        venv.single_action_space(),
        config.policy(),
        &mut Rng::child(seed, 0),
    )?;
    let run = Run {
        algorithm: A::NAME,
        env_id: config.env_id().to_owned(),
        checkpoint_every: config.checkpoint_every(),
        checkpoint_path: config.checkpoint_path().map(Path::to_path_buf),
        seed,
        num_envs: venv.num_envs(),
        limit,
        update: 0,
        global_step: 0,
        first_step: 0,
        started: None,
        resumed: false,
        callback,
        resume_from,
        history: Vec::new(),
        stopped_early: false,
        keep_final_state,
        kept: None,
    };
    Ok((venv, policy, Rng::child(seed, 1), run))
}

/// A fault site the hook knows ([`RunOptions::fault`]), at an update from 1.
pub(crate) fn check_fault(fault: Option<(&'static str, u64)>) -> Result<()> {
    match fault {
        Some((site, update)) if !rlforge_core::fault::SITES.contains(&site) || update == 0 => {
            Err(crate::error::invalid(
                "fault",
                format!("{site}@{update}"),
                &format!(
                    "one of {} at an update >= 1",
                    rlforge_core::fault::SITES.join(", ")
                ),
            ))
        }
        _ => Ok(()),
    }
}

/// Clips the policy's gradient to the global norm `max_norm` and takes one `optimizer` step
/// (the engine's one pass, for a gradient computed outside it); returns the norm before
/// clipping. A non-finite norm takes no step. (With the fault hook's `"gradient"`,
/// `"parameters"` and `"optimizer state"` sites.)
pub(crate) fn clip_and_step(
    policy: &mut Policy,
    optimizer: &mut AnyOptimizer,
    max_norm: Option<f32>,
) -> Result<f32> {
    let (params, grads) = policy.net_mut().params_and_grads_mut();
    rlforge_core::fault::poison("gradient", grads);
    let norm = rlforge_nn::optim::clip_checked(grads, max_norm)?;
    optimizer.step(params, grads)?;
    rlforge_core::fault::poison("parameters", params);
    rlforge_core::fault::poison("optimizer state", optimizer.state_mut()[0]);
    Ok(norm)
}

/// The learner's parameters and optimizer state are finite (checked at the end of every
/// update, before its checkpoint boundary: a non-finite one is never saved).
pub(crate) fn check_learner(learner: &Learner<'_>) -> Result<()> {
    let params = learner.policy.net().params().iter();
    crate::rollout::check_finite("parameters", params.map(|&x| x as f64))?;
    let state = learner.optimizer.state().into_iter().flatten();
    crate::rollout::check_finite("optimizer state", state.map(|&x| x as f64))
}

/// When a run ends: after a number of updates, or once the env steps reach a total.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Limit {
    /// Exactly this many updates.
    Updates(u64),
    /// Updates until `global_step` reaches this (REINFORCE: updates are whole episodes).
    Steps(u64),
}

/// The run harness shared by the single-learner loops: the update and step counters, the
/// start or resume point, the checkpoint boundary, the callback and the history. A loop
/// calls it at each phase and keeps every phase of its own visible:
///
/// ```text
/// if let Some(state) = run.resume(&mut policy)? { ... }    // or a fresh start
/// while run.next_update() {
///     // anneal (run.progress()), rollout (run.global_step += ...), advantages, update
///     let m = UpdateMetrics { ..run.metrics() };            // logging
///     if let Some(seed) = run.checkpoint(&m, config, learner)? { reset envs with seed }
///     if run.notify(m, &policy, &normalizer)? == Control::Stop { break; }
/// }
/// run.finish(policy, normalizer)
/// ```
pub(crate) struct Run<'a> {
    algorithm: &'static str,
    env_id: String,
    checkpoint_every: u64,
    checkpoint_path: Option<PathBuf>,
    seed: u64,
    num_envs: usize,
    limit: Limit,
    /// The current update (1-based inside the loop; 0 before the first).
    pub update: u64,
    /// Env steps so far (all envs).
    pub global_step: u64,
    first_step: u64,
    /// When the first update started (the fps clock).
    started: Option<Instant>,
    /// Whether [`Run::resume`] loaded a checkpoint.
    resumed: bool,
    callback: Option<&'a mut dyn Callback>,
    resume_from: Option<PathBuf>,
    history: Vec<UpdateMetrics>,
    stopped_early: bool,
    /// [`RunOptions::keep_final_state`].
    keep_final_state: bool,
    /// With it: the learner state of the latest update.
    kept: Option<KeptState>,
}

/// What [`Run::checkpoint`] keeps of each update when the run returns its final state
/// (the policy itself is the one `finish` receives): the counters, copies of the
/// optimizer, generator and normaliser (reusing the previous copies' memory), and a copy
/// of the config, serialised only when the run ends.
struct KeptState {
    update: u64,
    global_step: u64,
    rng: Rng,
    optimizer: AnyOptimizer,
    normalizer: Normalizer,
    /// A copy of the config.
    config: KeptConfig,
}

/// A config copy that writes itself as raw JSON (its fields in the order its type writes
/// them, as `save` does).
type KeptConfig = Box<dyn Fn() -> serde_json::Result<Box<serde_json::value::RawValue>>>;

/// The fraction of a run of `num_updates` updates still ahead at the start of update
/// `update` (from 1): `1 - (update - 1) / num_updates`, CleanRL's `frac` for linear
/// annealing (the harness's and A3C's coordinator-ordered updates).
pub fn progress_remaining(update: u64, num_updates: u64) -> f64 {
    1.0 - update.saturating_sub(1) as f64 / num_updates as f64
}

/// Env steps per second of `steps` taken since `started` (0 before any start).
pub fn steps_per_second(steps: u64, started: Option<Instant>) -> f64 {
    steps as f64 / started.map_or(0.0, |t| t.elapsed().as_secs_f64()).max(1e-9)
}

impl Drop for Run<'_> {
    fn drop(&mut self) {
        rlforge_core::fault::arm(None);
    }
}

impl Run<'_> {
    /// Resuming: loads the checkpoint named in the run options (checked against this run:
    /// algorithm, env, network, number of envs, seed), its weights into `policy`, and the
    /// counters; returns its state for the loop to restore its optimizer, generator and
    /// normalizer from. `None` for a fresh start.
    pub fn resume<C: DeserializeOwned>(
        &mut self,
        policy: &mut Policy,
    ) -> Result<Option<TrainState<C>>> {
        let Some(path) = self.resume_from.clone() else {
            return Ok(None);
        };
        let ck = checkpoint::load::<C>(&path)?;
        ck.check_compatible(
            self.algorithm,
            &self.env_id,
            policy,
            self.num_envs,
            self.seed,
        )?;
        ck.load_weights(policy)?;
        (self.update, self.global_step) = (ck.state.update, ck.state.global_step);
        self.first_step = self.global_step;
        self.resumed = true;
        Ok(Some(ck.state))
    }

    /// The checkpoint file this run resumes from, if any.
    pub fn resume_path(&self) -> Option<&Path> {
        self.resume_from.as_deref()
    }

    /// The seed of the first env reset: the run's seed, or the boundary seed of the update
    /// a resumed run starts after (call after [`Run::resume`]).
    pub fn reset_seed(&self) -> u64 {
        if self.resumed {
            boundary_seed(self.seed, self.update)
        } else {
            self.seed
        }
    }

    /// Starts the next update (`update += 1`); false once the run's limit is reached.
    pub fn next_update(&mut self) -> bool {
        let more = match self.limit {
            Limit::Updates(n) => self.update < n,
            Limit::Steps(n) => self.global_step < n,
        };
        if more {
            self.update += 1;
            self.started.get_or_insert_with(Instant::now);
            rlforge_core::fault::set_update(self.update);
        }
        more
    }

    /// The fraction of the run still ahead at the start of this update, for linear
    /// annealing: `1 - (update - 1) / num_updates` (CleanRL's `frac`), or
    /// `1 - global_step / total` for a step limit.
    pub fn progress_remaining(&self) -> f64 {
        match self.limit {
            Limit::Updates(n) => progress_remaining(self.update, n),
            Limit::Steps(n) => 1.0 - self.global_step as f64 / n as f64,
        }
    }

    /// `value` annealed linearly by [`Run::progress_remaining`] if `anneal`, else `value`.
    pub fn annealed(&self, value: f64, anneal: bool) -> f64 {
        if anneal {
            self.progress_remaining() * value
        } else {
            value
        }
    }

    /// The metrics every update reports: its index, the env steps so far and the env
    /// steps per second of this run (the rest is filled by the algorithm).
    pub fn metrics(&self) -> UpdateMetrics {
        UpdateMetrics {
            update: self.update,
            global_step: self.global_step,
            fps: steps_per_second(self.global_step - self.first_step, self.started),
            ..UpdateMetrics::default()
        }
    }

    /// The checkpoint boundary of this update: at a boundary writes the checkpoint (if a
    /// path is set) with `config` recorded, and returns the seed the loop resets its envs
    /// with (see [`Boundary`]); `None` between boundaries.
    pub fn checkpoint<C: Serialize + Clone + 'static>(
        &mut self,
        metrics: &UpdateMetrics,
        config: &C,
        learner: Learner<'_>,
    ) -> Result<Option<u64>> {
        check_learner(&learner).map_err(|e| e.at_update(metrics.update))?;
        if self.keep_final_state {
            let copy = config.clone();
            let config: KeptConfig = Box::new(move || serde_json::value::to_raw_value(&copy));
            let (update, global_step) = (metrics.update, metrics.global_step);
            match &mut self.kept {
                Some(k) => {
                    (k.update, k.global_step, k.config) = (update, global_step, config);
                    k.rng.clone_from(learner.rng);
                    k.optimizer.clone_from(learner.optimizer);
                    k.normalizer.clone_from(learner.normalizer);
                }
                None => {
                    self.kept = Some(KeptState {
                        update,
                        global_step,
                        rng: learner.rng.clone(),
                        optimizer: learner.optimizer.clone(),
                        normalizer: learner.normalizer.clone(),
                        config,
                    })
                }
            }
        }
        Boundary {
            algorithm: self.algorithm,
            config,
            env_id: &self.env_id,
            checkpoint_every: self.checkpoint_every,
            checkpoint_path: self.checkpoint_path.as_deref(),
            seed: self.seed,
            num_envs: self.num_envs,
        }
        .checkpoint(metrics, learner)
    }

    /// The boundary seed of this update (the seed a boundary would reset the envs with).
    pub fn boundary_seed(&self) -> u64 {
        boundary_seed(self.seed, self.update)
    }

    /// Ends the update: the callback sees `metrics` and the agent, the metrics join the
    /// history. `Control::Stop` (the callback's) ends the run.
    pub fn notify(
        &mut self,
        metrics: UpdateMetrics,
        policy: &Policy,
        normalizer: &Normalizer,
    ) -> Result<Control> {
        let control = notify(self.callback.as_deref_mut(), &metrics, policy, normalizer)?;
        self.history.push(metrics);
        if control == Control::Stop {
            self.stopped_early = match self.limit {
                Limit::Updates(n) => self.update < n,
                Limit::Steps(n) => self.global_step < n,
            };
        }
        Ok(control)
    }

    /// The result of the run (with [`RunOptions::keep_final_state`], its final state as
    /// checkpoint bytes).
    pub fn finish(mut self, policy: Policy, normalizer: Normalizer) -> Result<TrainResult> {
        let final_checkpoint = match &self.kept {
            Some(k) => {
                let config = (k.config)().map_err(|e| AgentsError::CheckpointFormat {
                    path: PathBuf::new(),
                    message: e.to_string(),
                })?;
                let learner = Learner {
                    policy: &policy,
                    rng: &k.rng,
                    optimizer: &k.optimizer,
                    normalizer: &k.normalizer,
                };
                let run = (
                    self.algorithm,
                    self.env_id.as_str(),
                    self.num_envs,
                    self.seed,
                );
                Some(state_bytes(
                    run,
                    config,
                    (k.update, k.global_step),
                    learner,
                )?)
            }
            None => None,
        };
        Ok(TrainResult {
            policy,
            normalizer,
            history: std::mem::take(&mut self.history),
            global_step: self.global_step,
            updates: self.update,
            stopped_early: self.stopped_early,
            final_checkpoint,
        })
    }
}

/// A `SameStep` vector env of `num_envs` envs from `factory` or, if `None`, from the
/// registry id `env_id` (`TimeLimit` included, no `OrderEnforcing`). `threads <= 1` steps
/// on the calling thread; more uses a [`ThreadedVectorEnv`], bit-identical to the sync one.
pub fn make_vector_env(
    env_id: &str,
    factory: Option<EnvFactory<'_>>,
    num_envs: usize,
    threads: usize,
) -> Result<Box<dyn VectorEnv>> {
    let opts = MakeOptions {
        disable_order_enforcing: true,
        ..MakeOptions::default()
    };
    let envs = (0..num_envs)
        .map(|i| match factory {
            Some(f) => f(i),
            None => Ok(make(env_id, &opts)?),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(if threads <= 1 {
        Box::new(SyncVectorEnv::new(envs, AutoresetMode::SameStep)?)
    } else {
        Box::new(ThreadedVectorEnv::new(
            envs,
            AutoresetMode::SameStep,
            threads,
        )?)
    })
}

/// What one update did, passed to the [`Callback`] and kept in [`TrainResult::history`].
#[derive(Clone, Debug, PartialEq, Default)]
pub struct UpdateMetrics {
    /// 1-based update index.
    pub update: u64,
    /// Env steps so far (all envs).
    pub global_step: u64,
    /// Returns of the episodes that ended during this update's rollout (raw rewards).
    pub episode_returns: Vec<f64>,
    /// Lengths of those episodes.
    pub episode_lengths: Vec<u64>,
    /// Policy loss (last minibatch).
    pub policy_loss: f64,
    /// Value loss (last minibatch).
    pub value_loss: f64,
    /// Mean entropy (last minibatch).
    pub entropy: f64,
    /// Approximate KL `mean((r - 1) - log r)` (last minibatch; 0 for A2C).
    pub approx_kl: f64,
    /// Fraction of ratios outside the clip range (mean over minibatches; 0 for A2C).
    pub clip_fraction: f64,
    /// Explained variance of the values against the returns.
    pub explained_variance: f64,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Gradient norm before clipping (last minibatch).
    pub grad_norm: f64,
    /// Env steps per second of wall time so far (not deterministic; ignore in comparisons).
    pub fps: f64,
}

impl UpdateMetrics {
    /// The metrics without the wall-clock field, for bit-identical comparisons.
    pub fn deterministic_part(&self) -> UpdateMetrics {
        UpdateMetrics {
            fps: 0.0,
            ..self.clone()
        }
    }
}

/// Whether training continues after an update.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop now (early stop); the result is returned normally.
    Stop,
}

/// What a [`Callback`] sees of the agent after an update (e.g. to evaluate or save it).
#[derive(Clone, Copy, Debug)]
pub struct AgentView<'a> {
    /// The current policy (clone it to evaluate: evaluation needs `&mut`).
    pub policy: &'a Policy,
    /// The current normalisation state.
    pub normalizer: &'a Normalizer,
}

/// A logging / early-stopping hook called after every update. Closures taking only the
/// metrics and returning a [`Control`] implement it; implement it on a type to also see
/// the agent or to fail the run with an error.
pub trait Callback {
    /// Called with the metrics of each update and a view of the agent. `Ok(Control::Stop)`
    /// ends the run normally; an error ends it with that error (no later checkpoint).
    fn on_update(&mut self, metrics: &UpdateMetrics, agent: AgentView<'_>) -> Result<Control>;
}

impl<F: FnMut(&UpdateMetrics) -> Control> Callback for F {
    fn on_update(&mut self, metrics: &UpdateMetrics, _agent: AgentView<'_>) -> Result<Control> {
        Ok(self(metrics))
    }
}

/// The learner's state at the end of an update, as [`Boundary::checkpoint`] needs it.
#[derive(Clone, Copy, Debug)]
pub struct Learner<'a> {
    /// The policy.
    pub policy: &'a Policy,
    /// The training generator (actions, shuffles).
    pub rng: &'a Rng,
    /// The optimizer with its moments.
    pub optimizer: &'a AnyOptimizer,
    /// Normalisation statistics.
    pub normalizer: &'a Normalizer,
}

/// The checkpoint boundary at the end of every update, shared by all training loops: at a
/// boundary (`update % checkpoint_every == 0`) [`Boundary::checkpoint`] writes the
/// checkpoint (if a path is set) and the loop resets its envs with the returned
/// [`boundary_seed`] (env state is not checkpointable, so every boundary starts fresh
/// episodes whether or not the run stops there); then the loop calls [`notify`].
#[derive(Clone, Copy, Debug)]
pub struct Boundary<'a, C> {
    /// `"ppo"`, `"a2c"`, ... (recorded and checked on resume).
    pub algorithm: &'static str,
    /// The run's config (recorded in the checkpoint).
    pub config: &'a C,
    /// Registry id of the env.
    pub env_id: &'a str,
    /// Boundary every this many updates (0: never).
    pub checkpoint_every: u64,
    /// Where to write the checkpoint at each boundary (overwritten), if anywhere.
    pub checkpoint_path: Option<&'a Path>,
    /// The run's seed.
    pub seed: u64,
    /// Number of envs (checked on resume).
    pub num_envs: usize,
}

impl<C: Serialize + Clone> Boundary<'_, C> {
    /// At a boundary, writes the checkpoint (if a path is set) and returns the seed the
    /// caller must reset its envs with; `None` between boundaries.
    pub fn checkpoint(&self, metrics: &UpdateMetrics, learner: Learner<'_>) -> Result<Option<u64>> {
        let update = metrics.update;
        if self.checkpoint_every == 0 || update % self.checkpoint_every != 0 {
            return Ok(None);
        }
        if let Some(path) = self.checkpoint_path {
            let state = train_state(
                self.algorithm,
                self.env_id,
                self.num_envs,
                self.seed,
                self.config.clone(),
                metrics,
                learner,
            );
            checkpoint::save(path, learner.policy, &state)?;
        }
        Ok(Some(boundary_seed(self.seed, update)))
    }
}

/// The checkpoint bytes of a run `(algorithm, env id, number of envs, seed)` after the
/// update `(update, global step)`, with `config` and the learner's state (what
/// [`RunOptions::keep_final_state`] returns).
pub(crate) fn state_bytes<C: Serialize>(
    (algorithm, env_id, num_envs, seed): (&str, &str, usize, u64),
    config: C,
    (update, global_step): (u64, u64),
    learner: Learner<'_>,
) -> Result<Vec<u8>> {
    let at = UpdateMetrics {
        update,
        global_step,
        ..UpdateMetrics::default()
    };
    let state = train_state(algorithm, env_id, num_envs, seed, config, &at, learner);
    checkpoint::to_bytes(learner.policy, &state)
}

/// The checkpoint state of a run after the update of `metrics`.
fn train_state<C>(
    algorithm: &str,
    env_id: &str,
    num_envs: usize,
    seed: u64,
    config: C,
    metrics: &UpdateMetrics,
    learner: Learner<'_>,
) -> TrainState<C> {
    let policy = learner.policy;
    TrainState {
        format_version: FORMAT_VERSION,
        library_version: env!("CARGO_PKG_VERSION").to_owned(),
        algorithm: algorithm.to_owned(),
        env_id: env_id.to_owned(),
        observation_space: policy.observation_space().to_string(),
        action_space: policy.action_space().to_string(),
        network: policy.describe(),
        num_envs,
        config,
        seed,
        update: metrics.update,
        global_step: metrics.global_step,
        rng: learner.rng.clone(),
        optimizer: learner.optimizer.clone(),
        normalizer: learner.normalizer.clone(),
    }
}

/// Runs the callback, if any, on `metrics` and the agent.
pub fn notify<'c>(
    callback: Option<&mut (dyn Callback + 'c)>,
    metrics: &UpdateMetrics,
    policy: &Policy,
    normalizer: &Normalizer,
) -> Result<Control> {
    match callback {
        Some(cb) => cb.on_update(metrics, AgentView { policy, normalizer }),
        None => Ok(Control::Continue),
    }
}

/// Optional inputs of a training run.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Called after each update.
    pub callback: Option<&'a mut dyn Callback>,
    /// Builds the envs instead of the registry (the config's `env_id` is still recorded).
    pub env_factory: Option<EnvFactory<'a>>,
    /// Resume from this checkpoint instead of starting fresh.
    pub resume_from: Option<PathBuf>,
    /// Return the final state as checkpoint bytes ([`TrainResult::final_checkpoint`]), so
    /// that the run can be saved or continued whether or not it ended on a checkpoint
    /// boundary (the Python package's `learn`, `save`). Costs a copy of the optimizer
    /// state per update; changes nothing in the run itself.
    pub keep_final_state: bool,
    /// Steps this vector env (a `SameStep` one, of `num_envs` envs) instead of building
    /// one from `env_factory` or the registry (a Python package's vector env). A3C, whose
    /// workers build their own envs, rejects it.
    pub vector_env: Option<Box<dyn VectorEnv + 'a>>,
    /// A test hook: writes a NaN into the quantity `site` (one of
    /// [`rlforge_core::fault::SITES`]) at update `update`, to check that the run stops
    /// there with [`AgentsError::Diverged`] naming both, before any checkpoint of that update
    /// (the CLI's hidden `--inject-fault SITE@UPDATE`).
    pub fault: Option<(&'static str, u64)>,
}

impl std::fmt::Debug for RunOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("callback", &self.callback.is_some())
            .field("env_factory", &self.env_factory.is_some())
            .field("resume_from", &self.resume_from)
            .field("keep_final_state", &self.keep_final_state)
            .field("vector_env", &self.vector_env.is_some())
            .finish()
    }
}

/// The outcome of a training run.
#[derive(Clone, Debug)]
pub struct TrainResult {
    /// The trained policy.
    pub policy: Policy,
    /// The final normalisation state (needed to evaluate with normalised observations).
    pub normalizer: Normalizer,
    /// Metrics of every update run (from the resume point when resumed).
    pub history: Vec<UpdateMetrics>,
    /// Env steps taken in total.
    pub global_step: u64,
    /// Updates done in total.
    pub updates: u64,
    /// Whether the callback stopped the run early.
    pub stopped_early: bool,
    /// With [`RunOptions::keep_final_state`]: the bytes of a checkpoint of the run's last
    /// update (what `checkpoint::save` would write then), `None` otherwise or before any
    /// update.
    pub final_checkpoint: Option<Vec<u8>>,
}

impl TrainResult {
    /// FNV-1a hash of the bits of every parameter (determinism checks).
    pub fn params_hash(&self) -> u64 {
        params_hash(self.policy.net().params())
    }
}

/// FNV-1a hash of the bits of `params`.
pub fn params_hash(params: &[f32]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for p in params {
        for b in p.to_bits().to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// The seed of the env resets at checkpoint boundary `update` (SplitMix64 of both).
pub fn boundary_seed(seed: u64, update: u64) -> u64 {
    rlforge_core::rng::splitmix64(seed ^ rlforge_core::rng::splitmix64(update))
}

/// The mean of `xs` (NaN if empty).
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        f64::NAN
    } else {
        xs.iter().sum::<f64>() / xs.len() as f64
    }
}
