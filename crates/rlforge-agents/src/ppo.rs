//! Proximal Policy Optimization (Schulman et al. 2017) exactly as CleanRL's `ppo.py` /
//! `ppo_continuous_action.py`: clipped surrogate, GAE(λ), optional value clipping, entropy
//! bonus, several epochs of shuffled minibatches, per-minibatch advantage normalisation,
//! target-KL early stop, linear LR annealing, global gradient-norm clipping, Adam eps 1e-5;
//! observation / reward normalisation for continuous control. Truncations bootstrap from
//! `V(final obs)` (SB3 issue #633), which CleanRL's script does not do.
//!
//! Reads top to bottom: config, presets, `train()` with its signposted phases, the loss
//! helper, tests. `train` is a pure function of `(config, seed)`: every draw comes from
//! `Rng` streams derived from the seed, and the vector env is bit-identical at any thread
//! count, so results are bit-identical run to run.
//!
//! With separate actor and critic networks the update runs as two jobs, one per network
//! ([`PpoConfig::update_threads`]: in turn on the calling thread, or at the same time on
//! two): the PPO loss splits into the actor's terms (surrogate, entropy) and the critic's
//! (value loss), so each network's forward, backward and Adam step need only its own
//! minibatch columns; only the global gradient norm joins them, as the two networks' sums
//! of squares added in a fixed order.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use rlforge_core::Rng;
use rlforge_core::vector::pool::Pool;
use rlforge_nn::optim::{
    Adam, AdamConfig, AdamStep, AnyOptimizer, Optimizer, clip_coefficient, clip_grad_norm,
    scale_grads, sum_of_squares,
};
use rlforge_nn::{Architecture, NnError, Parameters};

use crate::checkpoint;
use crate::config::{Common, check_common, check_positive, check_unit, set_field};
use crate::error::{AgentsError, Result, invalid};
use crate::gae::explained_variance;
use crate::policy::{ActorPart, CriticPart, Policy, PolicyConfig};
use crate::rollout::{Collector, Minibatch, Normalizer, RolloutBuffer};
use crate::train::{
    Boundary, Control, EnvShape, Learner, RunOptions, Setup, TrainResult, UpdateMetrics,
    boundary_seed, notify, setup,
};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// PPO hyperparameters. Defaults are CleanRL `ppo.py`'s (CartPole-v1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// Total env steps (all envs) of the run.
    pub total_timesteps: u64,
    /// Parallel envs.
    pub num_envs: usize,
    /// Steps per env per rollout.
    pub num_steps: usize,
    /// Adam learning rate (at the start, if annealed).
    pub learning_rate: f64,
    /// Anneal the learning rate linearly towards 0 over the run.
    pub anneal_lr: bool,
    /// Discount factor.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Minibatches per epoch (`minibatch_size = batch_size / num_minibatches`).
    pub num_minibatches: usize,
    /// Epochs over each rollout.
    pub update_epochs: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping coefficient ε.
    pub clip_coef: f64,
    /// Anneal `clip_coef` like the learning rate (rl-zoo's `clip_range: lin_0.2`).
    pub anneal_clip: bool,
    /// Clip the value loss around the old values with `clip_coef`.
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm limit.
    pub max_grad_norm: f64,
    /// Stop the epochs of an update once the approximate KL exceeds this.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f64>,
    /// Adam epsilon (CleanRL: 1e-5).
    pub adam_eps: f64,
    /// Normalise observations with running statistics (clipped to ±10).
    pub normalize_observation: bool,
    /// Normalise rewards by the running std of the discounted return (clipped to ±10).
    pub normalize_reward: bool,
    /// Bootstrap truncated episodes from `V(final obs)` (SB3 `handle_timeout_termination`).
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Row shards of each minibatch gradient: the gradient is the sum, in shard order, of
    /// the gradients of this many contiguous row ranges, each computed on its own thread
    /// (the first on the training thread, which also takes over any shard whose helper has
    /// not started). 1 (the default) computes the minibatch in one pass on one thread. The
    /// results depend on this number (the summation order does) but not on how the
    /// threads are scheduled; 2 uses the second core of a 2-core machine for the update.
    pub update_shards: usize,
    /// Threads computing the update with separate actor and critic networks (1 or 2; with
    /// `update_shards = 1`): with 2 the actor's and the critic's forward, loss terms,
    /// backward and Adam step of every minibatch run at the same time on two threads (the
    /// calling thread runs the actor and takes over the critic if the helper has not
    /// started it). Each network's computation is the same whichever thread runs it and
    /// the global gradient norm adds the two networks' sums in a fixed order, so results
    /// do not depend on this number or on the threads' scheduling.
    pub update_threads: usize,
    /// Checkpoint boundary every this many updates (0: never); envs are reset there.
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary (overwritten), if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape.
    pub policy: PolicyConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            total_timesteps: 500_000,
            num_envs: 4,
            num_steps: 128,
            learning_rate: 2.5e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            update_epochs: 4,
            norm_adv: true,
            clip_coef: 0.2,
            anneal_clip: false,
            clip_vloss: true,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_eps: 1e-5,
            normalize_observation: false,
            normalize_reward: false,
            handle_timeout_termination: true,
            env_threads: 1,
            update_shards: 1,
            update_threads: 1,
            checkpoint_every: 0,
            checkpoint_path: None,
            policy: PolicyConfig::default(),
        }
    }
}

/// Sizes derived from a valid [`PpoConfig`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PpoSizes {
    /// `num_envs * num_steps`.
    pub batch_size: usize,
    /// `batch_size / num_minibatches`.
    pub minibatch_size: usize,
    /// `total_timesteps / batch_size`.
    pub num_updates: u64,
}

impl PpoConfig {
    /// rl-baselines3-zoo's `hyperparams/ppo.yml` entry for CartPole-v1: `n_envs 8,
    /// n_timesteps 1e5, n_steps 32, batch_size 256, gae_lambda 0.8, gamma 0.98, n_epochs
    /// 20, ent_coef 0.0, learning_rate lin_0.001, clip_range lin_0.2` (SB3 defaults
    /// otherwise: no value clipping, SB3's value-loss scale; Adam eps 1e-5, which SB3's
    /// `ActorCriticPolicy` sets when no optimizer arguments are given).
    pub fn zoo_cartpole() -> Self {
        Self {
            total_timesteps: 100_000,
            num_envs: 8,
            num_steps: 32,
            num_minibatches: 1,
            gae_lambda: 0.8,
            gamma: 0.98,
            update_epochs: 20,
            ent_coef: 0.0,
            learning_rate: 1e-3,
            anneal_lr: true,
            clip_coef: 0.2,
            anneal_clip: true,
            clip_vloss: false,
            // SB3: value loss `F.mse_loss` (no 1/2) x vf_coef 0.5 = our `0.5 mse` x 1.0.
            // Adam eps stays 1e-5: SB3's `ActorCriticPolicy` passes eps 1e-5 to Adam.
            vf_coef: 1.0,
            ..Self::default()
        }
    }

    /// CleanRL `ppo_continuous_action.py`'s defaults (MuJoCo settings) on `Pendulum-v1`:
    /// 1 env, 2048 steps, lr 3e-4, 32 minibatches, 10 epochs, no entropy bonus,
    /// observation and reward normalisation.
    pub fn cleanrl_continuous() -> Self {
        Self {
            env_id: "Pendulum-v1".into(),
            total_timesteps: 1_000_000,
            num_envs: 1,
            num_steps: 2048,
            learning_rate: 3e-4,
            num_minibatches: 32,
            update_epochs: 10,
            ent_coef: 0.0,
            normalize_observation: true,
            normalize_reward: true,
            ..Self::default()
        }
    }

    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field and derives the batch sizes; run before any work.
    pub fn validate(&self) -> Result<PpoSizes> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("num_envs", self.num_envs as u64),
                ("num_steps", self.num_steps as u64),
                ("num_minibatches", self.num_minibatches as u64),
                ("update_epochs", self.update_epochs as u64),
                ("update_shards", self.update_shards as u64),
                ("update_threads", self.update_threads as u64),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            max_grad_norm: Some(self.max_grad_norm),
            adam_eps: Some(self.adam_eps),
        })?;
        if self.update_threads > 2 {
            return Err(invalid(
                "update_threads",
                self.update_threads,
                "1 or 2 (one thread per network: the actor and the critic)",
            ));
        }
        check_unit("gae_lambda", self.gae_lambda)?;
        check_positive("clip_coef", self.clip_coef)?;
        if let Some(kl) = self.target_kl {
            check_positive("target_kl", kl)?;
        }
        self.policy.validate()?;
        let batch_size = self.num_envs * self.num_steps;
        if self.num_minibatches > batch_size {
            return Err(invalid(
                "num_minibatches",
                self.num_minibatches,
                &format!(
                    "at most batch_size = num_envs * num_steps = {batch_size} (a minibatch cannot be larger than the batch)"
                ),
            ));
        }
        let minibatch_size = batch_size / self.num_minibatches;
        if self.update_shards > minibatch_size {
            return Err(invalid(
                "update_shards",
                self.update_shards,
                &format!("at most minibatch_size = {minibatch_size} (one row per shard)"),
            ));
        }
        if minibatch_size == 1 && self.norm_adv {
            return Err(invalid(
                "num_minibatches",
                self.num_minibatches,
                "a minibatch of at least 2 rows when norm_adv = true (the std of one advantage is undefined)",
            ));
        }
        let num_updates = self.total_timesteps / batch_size as u64;
        if num_updates == 0 {
            return Err(invalid(
                "total_timesteps",
                self.total_timesteps,
                &format!("at least batch_size = {batch_size}"),
            ));
        }
        Ok(PpoSizes {
            batch_size,
            minibatch_size,
            num_updates,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// Trains PPO from scratch: a pure function of `(config, seed)`.
pub fn train(config: &PpoConfig, seed: u64) -> Result<TrainResult> {
    train_with(config, seed, RunOptions::default())
}

/// [`train`] with a callback, a custom env factory or a checkpoint to resume from.
pub fn train_with(config: &PpoConfig, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
    let sizes = config.validate()?;
    // Networks and optimizer: init from stream 0, actions and shuffles from stream 1.
    let Setup {
        mut venv,
        mut policy,
        mut rng,
        mut callback,
        resume_from,
    } = setup(
        opts,
        EnvShape {
            env_id: &config.env_id,
            num_envs: config.num_envs,
            env_threads: config.env_threads,
        },
        &config.policy,
        seed,
    )?;
    let (n, obs_dim) = (venv.num_envs(), venv.obs_dim());
    let adam = AdamConfig {
        eps: config.adam_eps,
        ..AdamConfig::cleanrl(config.learning_rate)
    };
    let mut optimizer = AnyOptimizer::Adam(Adam::new(adam, policy.net().num_params())?);
    let normalizer = Normalizer::new(
        obs_dim,
        n,
        config.normalize_observation,
        config.normalize_reward,
        config.gamma,
    );
    let mut collector = Collector::new(
        venv.as_ref(),
        config.num_steps,
        policy.action_dim(),
        normalizer,
    )?;
    collector.bootstrap_truncation = config.handle_timeout_termination;
    let (mut update, mut global_step) = (0u64, 0u64);
    match &resume_from {
        Some(path) => {
            let ck = checkpoint::load::<PpoConfig>(path)?;
            ck.check_compatible("ppo", &config.env_id, &policy, n, seed)?;
            ck.load_weights(&mut policy)?;
            let s = ck.state;
            (optimizer, rng, collector.normalizer) = (s.optimizer, s.rng, s.normalizer);
            (update, global_step) = (s.update, s.global_step);
            collector.reset(venv.as_mut(), Some(boundary_seed(seed, update)))?;
        }
        None => collector.reset(venv.as_mut(), Some(seed))?,
    }

    let PpoSizes {
        batch_size,
        minibatch_size,
        num_updates,
    } = sizes;
    let mut inds: Vec<usize> = (0..batch_size).collect();
    let mut mb = Minibatch::default();
    let mut scratch = Scratch::new(minibatch_size);
    // Row shards of the minibatch gradient (only with update_shards > 1), each with its own
    // copy of the policy (parameters refreshed before every minibatch).
    let shards: Vec<Mutex<Shard>> = if config.update_shards > 1 {
        (0..config.update_shards)
            .map(|k| {
                let rows = shard_rows(minibatch_size, config.update_shards, k);
                Mutex::new(Shard {
                    policy: policy.clone(),
                    mb: Minibatch::default(),
                    scratch: Scratch::new(rows.len()),
                    consts: LossConsts::new(config, minibatch_size, clip_of(config, 1.0)),
                    sums: Ok(LossSums::default()),
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    // The network-parallel update (separate networks, one-pass minibatch gradient): a pool
    // with one helper thread for `update_threads = 2`, none for 1 (both networks then run
    // in turn on this thread, the same computation). A helper that cannot be started
    // leaves the work on this thread, with the same results.
    let split = config.update_shards == 1
        && config.policy.architecture == Architecture::Separate
        && matches!(optimizer, AnyOptimizer::Adam(_));
    let mut pool = if split {
        let spin = std::time::Duration::from_micros(100);
        Some(
            Pool::new(config.update_threads - 1, 2, spin)
                .or_else(|_| Pool::new(0, 2, spin))
                .map_err(|e| AgentsError::Io {
                    path: PathBuf::from("<update thread>"),
                    source: e,
                })?,
        )
    } else {
        None
    };
    let mut split_scratch = SplitScratch::default();
    let mut history = Vec::new();
    let mut stopped_early = false;
    let started = Instant::now();
    let first_step = global_step;

    let boundary = Boundary {
        algorithm: "ppo",
        config,
        env_id: &config.env_id,
        checkpoint_every: config.checkpoint_every,
        checkpoint_path: config.checkpoint_path.as_deref(),
        seed,
        num_envs: n,
    };
    while update < num_updates {
        update += 1;
        // Annealing (CleanRL: frac = 1 - (update - 1) / num_updates).
        let frac = 1.0 - (update - 1) as f64 / num_updates as f64;
        let lr = if config.anneal_lr {
            frac * config.learning_rate
        } else {
            config.learning_rate
        };
        optimizer.set_lr(lr);
        let clip = clip_of(config, frac);

        // Rollout.
        collector.collect(venv.as_mut(), &mut policy, &mut rng)?;
        global_step += batch_size as u64;

        // Advantages.
        collector
            .buffer
            .compute_gae(config.gamma as f32, config.gae_lambda as f32)?;

        // Update: epochs of shuffled minibatches.
        let mut m = UpdateMetrics::default();
        let (mut clipfracs, mut n_mb) = (0.0f64, 0usize);
        // CleanRL: `b_inds = np.arange(batch_size)` each update, shuffled in place per epoch.
        for (k, i) in inds.iter_mut().enumerate() {
            *i = k;
        }
        if let Some(pool) = pool.as_mut() {
            let stats = split_update(
                &mut policy,
                &mut optimizer,
                &collector.buffer,
                &mut inds,
                &mut rng,
                config,
                minibatch_size,
                clip,
                update,
                pool,
                &mut split_scratch,
            )?;
            (m.policy_loss, m.value_loss, m.entropy, m.approx_kl) = (
                stats.last.policy_loss,
                stats.last.value_loss,
                stats.last.entropy,
                stats.last.approx_kl,
            );
            m.grad_norm = stats.grad_norm as f64;
            (clipfracs, n_mb) = (stats.clipfracs, stats.minibatches);
        } else {
            let work = |s: &mut Shard| {
                s.sums = shard_gradient(&mut s.policy, &s.mb, &mut s.scratch, &s.consts);
            };
            rlforge_nn::par::scope(&shards, &work, |fork| -> Result<()> {
                for _epoch in 0..config.update_epochs {
                    rng.shuffle(&mut inds);
                    for chunk in inds.chunks_exact(minibatch_size) {
                        mb.gather(&collector.buffer, chunk);
                        let out = if fork.is_empty() {
                            ppo_minibatch(&mut policy, &mb, &mut scratch, config, clip)?
                        } else {
                            sharded_minibatch(&mut policy, &mb, fork, config, clip)?
                        };
                        let (params, grads) = policy.net_mut().params_and_grads_mut();
                        let norm = clip_grad_norm(grads, config.max_grad_norm as f32);
                        if !norm.is_finite() {
                            return Err(AgentsError::Diverged {
                                update,
                                what: "gradient norm",
                                value: norm as f64,
                            });
                        }
                        optimizer.step(params, grads)?;
                        clipfracs += out.clip_fraction;
                        n_mb += 1;
                        (m.policy_loss, m.value_loss, m.entropy, m.approx_kl) =
                            (out.policy_loss, out.value_loss, out.entropy, out.approx_kl);
                        m.grad_norm = norm as f64;
                    }
                    if config.target_kl.is_some_and(|kl| m.approx_kl > kl) {
                        break;
                    }
                }
                Ok(())
            })?;
        }

        // Logging.
        let b = &collector.buffer;
        m.update = update;
        m.global_step = global_step;
        m.episode_returns = collector.episode_returns.clone();
        m.episode_lengths = collector.episode_lengths.clone();
        m.clip_fraction = clipfracs / n_mb.max(1) as f64;
        m.explained_variance = explained_variance(&b.values, &b.returns);
        m.learning_rate = lr;
        m.fps = (global_step - first_step) as f64 / started.elapsed().as_secs_f64().max(1e-9);
        let learner = Learner {
            policy: &policy,
            rng: &rng,
            optimizer: &optimizer,
            normalizer: &collector.normalizer,
        };
        if let Some(s) = boundary.checkpoint(&m, learner)? {
            collector.reset(venv.as_mut(), Some(s))?;
        }
        let control = notify(callback.as_deref_mut(), &m, &policy, &collector.normalizer);
        history.push(m);
        if control == Control::Stop {
            stopped_early = update < num_updates;
            break;
        }
    }
    Ok(TrainResult {
        policy,
        normalizer: collector.normalizer,
        history,
        global_step,
        updates: update,
        stopped_early,
    })
}

/// Reused per-minibatch buffers.
struct Scratch {
    logp: Vec<f32>,
    ent: Vec<f32>,
    v: Vec<f32>,
    adv: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_v: Vec<f32>,
}

impl Scratch {
    /// Sets every buffer to `m` rows (no allocation once it has seen the largest `m`).
    fn resize(&mut self, m: usize) {
        for v in [
            &mut self.logp,
            &mut self.ent,
            &mut self.v,
            &mut self.adv,
            &mut self.d_logp,
            &mut self.d_ent,
            &mut self.d_v,
        ] {
            v.resize(m, 0.0);
        }
    }

    fn new(m: usize) -> Self {
        let z = || vec![0.0f32; m];
        Self {
            logp: z(),
            ent: z(),
            v: z(),
            adv: z(),
            d_logp: z(),
            d_ent: z(),
            d_v: z(),
        }
    }
}

/// Losses and statistics of one minibatch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinibatchLosses {
    /// Clipped surrogate loss.
    pub policy_loss: f64,
    /// (Clipped) value loss, `0.5 mean(...)` as CleanRL.
    pub value_loss: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// `mean((r - 1) - log r)`.
    pub approx_kl: f64,
    /// Fraction of `|r - 1| > clip`.
    pub clip_fraction: f64,
}

/// The clip coefficient at annealing fraction `frac` (rl-zoo's `clip_range: lin_0.2`).
fn clip_of(config: &PpoConfig, frac: f64) -> f32 {
    if config.anneal_clip {
        (frac * config.clip_coef) as f32
    } else {
        config.clip_coef as f32
    }
}

/// Per-minibatch constants of the loss gradient, shared by all row shards.
#[derive(Clone, Copy, Debug)]
struct LossConsts {
    /// Advantage normalisation `(A - mean) / denom` (mean 0, denom 1 when off).
    adv_mean: f32,
    adv_denom: f32,
    norm_adv: bool,
    /// `1 / minibatch_size`.
    inv_m: f32,
    clip: f32,
    ent_coef: f32,
    vf_coef: f32,
    clip_vloss: bool,
}

/// One row's clipped-surrogate terms, shared by `shard_gradient` and the actor job.
struct PolicyRow {
    approx_kl: f64,
    clipped: f64,
    loss: f64,
    d_logp: f32,
}

impl LossConsts {
    /// The policy terms of one row with new and old log-probabilities and advantage `a`.
    #[inline(always)]
    fn policy_row(&self, logp: f32, old_logp: f32, a: f32) -> PolicyRow {
        let clip = self.clip;
        let logratio = logp - old_logp;
        let ratio = logratio.exp();
        let pg1 = -a * ratio;
        let pg2 = -a * ratio.clamp(1.0 - clip, 1.0 + clip);
        PolicyRow {
            approx_kl: ((ratio - 1.0) - logratio) as f64,
            clipped: f64::from(u8::from((ratio - 1.0).abs() > clip)),
            loss: pg1.max(pg2) as f64,
            // d max(pg1, pg2)/d log π: pg2 > pg1 only where the clamp is active (gradient 0).
            d_logp: if pg2 > pg1 {
                0.0
            } else {
                -a * ratio * self.inv_m
            },
        }
    }

    /// `(value loss, d_v)` of one row (value `v`, return `ret`, rollout value `old`),
    /// shared by `shard_gradient` and the critic job.
    #[inline(always)]
    fn value_row(&self, v: f32, ret: f32, old: f32) -> (f64, f32) {
        let (inv_m, clip, vf_coef) = (self.inv_m, self.clip, self.vf_coef);
        let vu = (v - ret) * (v - ret);
        if !self.clip_vloss {
            return (0.5 * vu as f64, vf_coef * (v - ret) * inv_m);
        }
        let dv = v - old;
        let vc = old + dv.clamp(-clip, clip);
        let vcl = (vc - ret) * (vc - ret);
        let d_v = if vcl > vu {
            if dv.abs() < clip {
                vf_coef * (vc - ret) * inv_m
            } else {
                0.0
            }
        } else {
            vf_coef * (v - ret) * inv_m
        };
        (0.5 * vu.max(vcl) as f64, d_v)
    }

    fn new(config: &PpoConfig, m: usize, clip: f32) -> Self {
        Self {
            adv_mean: 0.0,
            adv_denom: 1.0,
            norm_adv: config.norm_adv,
            inv_m: 1.0 / m as f32,
            clip,
            ent_coef: config.ent_coef as f32,
            vf_coef: config.vf_coef as f32,
            clip_vloss: config.clip_vloss,
        }
    }

    /// With the advantage statistics of a minibatch (torch's unbiased std, + 1e-8).
    fn with_advantages(mut self, adv: &[f32]) -> Self {
        if self.norm_adv {
            let m = adv.len();
            let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / m as f64;
            let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
            (self.adv_mean, self.adv_denom) = (mean as f32, (var.sqrt() + 1e-8) as f32);
        }
        self
    }
}

/// Row sums of the minibatch statistics (divided by the minibatch size at the end).
#[derive(Clone, Copy, Debug, Default)]
struct LossSums {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
}

impl LossSums {
    fn add(&mut self, o: &LossSums) {
        self.policy_loss += o.policy_loss;
        self.value_loss += o.value_loss;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clip_fraction += o.clip_fraction;
    }

    fn mean(&self, m: usize) -> MinibatchLosses {
        let mf = m as f64;
        MinibatchLosses {
            policy_loss: self.policy_loss / mf,
            value_loss: self.value_loss / mf,
            entropy: self.entropy / mf,
            approx_kl: self.approx_kl / mf,
            clip_fraction: self.clip_fraction / mf,
        }
    }
}

/// One row shard of a minibatch gradient (see [`PpoConfig::update_shards`]).
struct Shard {
    policy: Policy,
    mb: Minibatch,
    scratch: Scratch,
    consts: LossConsts,
    sums: Result<LossSums>,
}

/// Rows of shard `k` of `shards` over a minibatch of `m` rows (contiguous, sizes differ by
/// at most one).
fn shard_rows(m: usize, shards: usize, k: usize) -> std::ops::Range<usize> {
    k * m / shards..(k + 1) * m / shards
}

/// Forward, loss and backward of CleanRL's PPO loss on one minibatch (gradients are zeroed
/// first and left in the network):
/// `L = mean(max(-A r, -A clip(r, 1±ε))) - c_e mean(H) + c_v · 0.5 mean(max((V - R)², (V_clip - R)²))`.
fn ppo_minibatch(
    policy: &mut Policy,
    mb: &Minibatch,
    s: &mut Scratch,
    config: &PpoConfig,
    clip: f32,
) -> Result<MinibatchLosses> {
    let k = LossConsts::new(config, mb.len, clip).with_advantages(&mb.advantages);
    Ok(shard_gradient(policy, mb, s, &k)?.mean(mb.len))
}

/// [`ppo_minibatch`] with the rows split into the shards of `fork`: each shard computes the
/// gradient of its rows' terms of the minibatch loss (same constants: the advantage
/// statistics and `1/m` of the whole minibatch) on its own copy of the policy; the
/// gradients and statistics are then summed in shard order into `policy`.
fn sharded_minibatch(
    policy: &mut Policy,
    mb: &Minibatch,
    fork: &mut rlforge_nn::par::Fork<'_, Shard>,
    config: &PpoConfig,
    clip: f32,
) -> Result<MinibatchLosses> {
    let m = mb.len;
    let k = LossConsts::new(config, m, clip).with_advantages(&mb.advantages);
    let n = fork.len();
    for i in 0..n {
        let mut sh = fork.state(i);
        sh.mb.copy_rows(mb, shard_rows(m, n, i));
        sh.consts = k;
        sh.policy
            .net_mut()
            .params_mut()
            .copy_from_slice(policy.net().params());
    }
    fork.run()?;
    let mut sums = LossSums::default();
    for i in 0..n {
        let mut sh = fork.state(i);
        let part = std::mem::replace(&mut sh.sums, Ok(LossSums::default()))?;
        sums.add(&part);
        let g = sh.policy.net().grads();
        let dst = policy.net_mut().grads_mut();
        if i == 0 {
            dst.copy_from_slice(g);
        } else {
            for (d, &x) in dst.iter_mut().zip(g) {
                *d += x;
            }
        }
    }
    Ok(sums.mean(m))
}

/// Zeroes the gradients, then forward, loss terms and backward of `mb`'s rows with the
/// minibatch constants `k`; returns the row sums of the statistics.
fn shard_gradient(
    policy: &mut Policy,
    mb: &Minibatch,
    s: &mut Scratch,
    k: &LossConsts,
) -> Result<LossSums> {
    let m = mb.len;
    s.resize(m);
    policy.net_mut().zero_grad();
    policy.evaluate_actions(&mb.obs, &mb.actions, m, &mut s.logp, &mut s.ent, &mut s.v)?;
    s.adv.copy_from_slice(&mb.advantages);
    if k.norm_adv {
        for a in &mut s.adv {
            *a = (*a - k.adv_mean) / k.adv_denom;
        }
    }
    let inv_m = k.inv_m;
    let mut out = LossSums::default();
    for i in 0..m {
        let p = k.policy_row(s.logp[i], mb.log_probs[i], s.adv[i]);
        out.approx_kl += p.approx_kl;
        out.clip_fraction += p.clipped;
        out.policy_loss += p.loss;
        s.d_logp[i] = p.d_logp;
        out.entropy += s.ent[i] as f64;
        s.d_ent[i] = -k.ent_coef * inv_m;
        let (loss, d_v) = k.value_row(s.v[i], mb.returns[i], mb.values[i]);
        out.value_loss += loss;
        s.d_v[i] = d_v;
    }
    policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Network-parallel update
// ---------------------------------------------------------------------------------------

/// Reused buffers of the network-parallel update.
#[derive(Debug, Default)]
struct SplitScratch {
    actor: ActorScratch,
    critic: CriticScratch,
}

/// The actor's minibatch rows and loss terms.
#[derive(Debug, Default)]
struct ActorScratch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_logp: Vec<f32>,
    adv: Vec<f32>,
    logp: Vec<f32>,
    ent: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
}

/// The critic's minibatch rows and loss terms.
#[derive(Debug, Default)]
struct CriticScratch {
    obs: Vec<f32>,
    old_v: Vec<f32>,
    ret: Vec<f32>,
    v: Vec<f32>,
    d_v: Vec<f32>,
}

/// Row sums of the actor's minibatch statistics and its squared gradient norm.
#[derive(Clone, Copy, Debug, Default)]
struct ActorSums {
    policy_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
    /// Sum of squares of the network's and of the log-std's gradients.
    sq: f64,
    sq_log_std: f64,
}

/// Row sum of the critic's value loss and its squared gradient norm.
#[derive(Clone, Copy, Debug, Default)]
struct CriticSums {
    value_loss: f64,
    sq: f64,
}

/// What one run of the two jobs does: first the pending optimizer step of the previous
/// minibatch (clip factor, Adam scalars), then the gradient of minibatch `rows`.
#[derive(Clone, Copy, Debug)]
struct RunInput<'b> {
    step: Option<(Option<f32>, AdamStep)>,
    rows: Option<&'b [usize]>,
    buf: &'b RolloutBuffer,
    consts: LossConsts,
}

/// The actor's side of the update: its network, its slices of the Adam moments (network,
/// log-std) and its scratch.
#[derive(Debug)]
struct ActorJob<'p> {
    part: ActorPart<'p>,
    m: &'p mut [f32],
    v: &'p mut [f32],
    m_ls: &'p mut [f32],
    v_ls: &'p mut [f32],
    s: &'p mut ActorScratch,
    out: Result<ActorSums>,
}

/// The critic's side of the update.
#[derive(Debug)]
struct CriticJob<'p> {
    part: CriticPart<'p>,
    m: &'p mut [f32],
    v: &'p mut [f32],
    s: &'p mut CriticScratch,
    out: Result<CriticSums>,
}

impl ActorJob<'_> {
    fn run(&mut self, inp: &RunInput<'_>) {
        self.out = self.try_run(inp);
    }

    fn try_run(&mut self, inp: &RunInput<'_>) -> Result<ActorSums> {
        if let Some((coef, step)) = inp.step {
            let (p, g, lp, lg) = self.part.net().params_and_grads_mut();
            if let Some(c) = coef {
                scale_grads(g, c);
                scale_grads(lg, c);
            }
            step.apply(p, g, self.m, self.v)?;
            step.apply(lp, lg, self.m_ls, self.v_ls)?;
        }
        let Some(rows) = inp.rows else {
            return Ok(ActorSums::default());
        };
        let (b, s) = (inp.buf, &mut *self.s);
        let (od, ad, m) = (b.obs_dim, b.action_dim, rows.len());
        s.obs.clear();
        s.actions.clear();
        s.old_logp.clear();
        s.adv.clear();
        for &i in rows {
            s.obs.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            s.actions
                .extend_from_slice(&b.actions[i * ad..(i + 1) * ad]);
            s.old_logp.push(b.log_probs[i]);
            s.adv.push(b.advantages[i]);
        }
        for v in [&mut s.logp, &mut s.ent, &mut s.d_logp, &mut s.d_ent] {
            v.resize(m, 0.0);
        }
        let k = inp.consts.with_advantages(&s.adv);
        self.part.net().zero_grad();
        self.part
            .evaluate_actions(&s.obs, &s.actions, m, &mut s.logp, &mut s.ent)?;
        if k.norm_adv {
            for a in &mut s.adv {
                *a = (*a - k.adv_mean) / k.adv_denom;
            }
        }
        // The actor's terms of `shard_gradient`, operation for operation.
        let mut out = ActorSums::default();
        for i in 0..m {
            let p = k.policy_row(s.logp[i], s.old_logp[i], s.adv[i]);
            out.approx_kl += p.approx_kl;
            out.clip_fraction += p.clipped;
            out.policy_loss += p.loss;
            s.d_logp[i] = p.d_logp;
            out.entropy += s.ent[i] as f64;
            s.d_ent[i] = -k.ent_coef * k.inv_m;
        }
        self.part.backward(&s.d_logp, &s.d_ent)?;
        let net = self.part.net();
        out.sq = sum_of_squares(net.grads());
        out.sq_log_std = sum_of_squares(net.log_std_grad());
        Ok(out)
    }
}

impl CriticJob<'_> {
    fn run(&mut self, inp: &RunInput<'_>) {
        self.out = self.try_run(inp);
    }

    fn try_run(&mut self, inp: &RunInput<'_>) -> Result<CriticSums> {
        if let Some((coef, step)) = inp.step {
            let (p, g, _, _) = self.part.net().params_and_grads_mut();
            if let Some(c) = coef {
                scale_grads(g, c);
            }
            step.apply(p, g, self.m, self.v)?;
        }
        let Some(rows) = inp.rows else {
            return Ok(CriticSums::default());
        };
        let (b, s) = (inp.buf, &mut *self.s);
        let (od, m) = (b.obs_dim, rows.len());
        s.obs.clear();
        s.old_v.clear();
        s.ret.clear();
        for &i in rows {
            s.obs.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            s.old_v.push(b.values[i]);
            s.ret.push(b.returns[i]);
        }
        s.v.resize(m, 0.0);
        s.d_v.resize(m, 0.0);
        self.part.net().zero_grad();
        self.part.values(&s.obs, m, &mut s.v)?;
        // The critic's terms of `shard_gradient`, operation for operation.
        let k = &inp.consts;
        let mut out = CriticSums::default();
        for i in 0..m {
            let (loss, d_v) = k.value_row(s.v[i], s.ret[i], s.old_v[i]);
            out.value_loss += loss;
            s.d_v[i] = d_v;
        }
        self.part.backward(&s.d_v)?;
        out.sq = sum_of_squares(self.part.net().grads());
        Ok(out)
    }
}

/// Locks a job (never contended: one run works on each job once, on one thread; a poisoned
/// lock only means a job panicked, which the pool reports).
fn guard<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What [`split_update`] reports for the metrics.
#[derive(Clone, Copy, Debug)]
struct SplitStats {
    /// Losses of the last minibatch.
    last: MinibatchLosses,
    /// Gradient norm (before clipping) of the last minibatch.
    grad_norm: f32,
    /// Sum of the minibatches' clip fractions.
    clipfracs: f64,
    minibatches: usize,
}

/// The epochs of one update with the actor and the critic as two jobs of `pool` (see
/// [`PpoConfig::update_threads`]). Run `k` applies minibatch `k - 1`'s clipped Adam step to
/// each network, then computes each network's gradient of minibatch `k` and its squared
/// norm; between runs this thread forms the global norm `sqrt((actor + critic) + log_std)`,
/// the clip factor and the next Adam scalars. Per network this is exactly the one-thread
/// sequence zero-grad, forward, loss, backward, clip, Adam.
fn split_update(
    policy: &mut Policy,
    optimizer: &mut AnyOptimizer,
    buf: &RolloutBuffer,
    inds: &mut [usize],
    rng: &mut Rng,
    config: &PpoConfig,
    minibatch_size: usize,
    clip: f32,
    update: u64,
    pool: &mut Pool,
    scratch: &mut SplitScratch,
) -> Result<SplitStats> {
    let not_split = || {
        invalid(
            "policy.architecture",
            "shared",
            "separate networks and Adam for the network-parallel update",
        )
    };
    let AnyOptimizer::Adam(adam) = optimizer else {
        return Err(not_split());
    };
    let (mut actor, critic) = policy.split_mut().ok_or_else(not_split)?;
    let (mut steps, m, v) = adam.split_mut();
    let (ra, rl) = (actor.net().range(), actor.net().log_std_range());
    // Flat layout: [actor | critic | log_std].
    let (m_a, rest) = m.split_at_mut(ra.end);
    let (m_c, m_ls) = rest.split_at_mut(rl.start - ra.end);
    let (v_a, rest) = v.split_at_mut(ra.end);
    let (v_c, v_ls) = rest.split_at_mut(rl.start - ra.end);
    let (actor_job, critic_job) = (
        Mutex::new(ActorJob {
            part: actor,
            m: m_a,
            v: v_a,
            m_ls,
            v_ls,
            s: &mut scratch.actor,
            out: Ok(ActorSums::default()),
        }),
        Mutex::new(CriticJob {
            part: critic,
            m: m_c,
            v: v_c,
            s: &mut scratch.critic,
            out: Ok(CriticSums::default()),
        }),
    );
    let consts = LossConsts::new(config, minibatch_size, clip);
    let mut run = |inp: RunInput<'_>| -> Result<(ActorSums, CriticSums)> {
        pool.run(&|t| {
            if t == 0 {
                guard(&actor_job).run(&inp);
            } else {
                guard(&critic_job).run(&inp);
            }
        })
        .map_err(|_| NnError::WorkerPanicked {
            what: "PPO network-parallel update",
        })?;
        let a = std::mem::replace(&mut guard(&actor_job).out, Ok(ActorSums::default()));
        let c = std::mem::replace(&mut guard(&critic_job).out, Ok(CriticSums::default()));
        Ok((a?, c?))
    };
    let mut stats = SplitStats {
        last: LossSums::default().mean(1),
        grad_norm: 0.0,
        clipfracs: 0.0,
        minibatches: 0,
    };
    let mut pending = None;
    for _epoch in 0..config.update_epochs {
        rng.shuffle(inds);
        for rows in inds.chunks_exact(minibatch_size) {
            let (a, c) = run(RunInput {
                step: pending.take(),
                rows: Some(rows),
                buf,
                consts,
            })?;
            // The global norm over [actor | critic | log_std], in that order.
            let norm = ((a.sq + c.sq) + a.sq_log_std).sqrt() as f32;
            if !norm.is_finite() {
                return Err(AgentsError::Diverged {
                    update,
                    what: "gradient norm",
                    value: norm as f64,
                });
            }
            pending = Some((
                clip_coefficient(norm, config.max_grad_norm as f32),
                steps.begin_step(),
            ));
            let sums = LossSums {
                policy_loss: a.policy_loss,
                value_loss: c.value_loss,
                entropy: a.entropy,
                approx_kl: a.approx_kl,
                clip_fraction: a.clip_fraction,
            };
            stats.last = sums.mean(minibatch_size);
            stats.grad_norm = norm;
            stats.clipfracs += stats.last.clip_fraction;
            stats.minibatches += 1;
        }
        if config.target_kl.is_some_and(|kl| stats.last.approx_kl > kl) {
            break;
        }
    }
    run(RunInput {
        step: pending.take(),
        rows: None,
        buf,
        consts,
    })?;
    Ok(stats)
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_cleanrl_and_validate() {
        let c = PpoConfig::default();
        let s = c.validate().unwrap();
        assert_eq!(
            (s.batch_size, s.minibatch_size, s.num_updates),
            (512, 128, 976)
        );
        let z = PpoConfig::zoo_cartpole().validate().unwrap();
        assert_eq!((z.batch_size, z.minibatch_size), (256, 256));
        PpoConfig::cleanrl_continuous().validate().unwrap();
    }

    #[test]
    fn validation_names_field_and_value() {
        let cases: Vec<(&str, &str, &str)> = vec![
            ("learning_rate", "0.0", "learning_rate = 0"),
            ("learning_rate", "-1e-3", "learning_rate = -0.001"),
            ("gamma", "1.5", "gamma = 1.5"),
            ("gae_lambda", "-0.1", "gae_lambda = -0.1"),
            ("num_minibatches", "1000", "num_minibatches = 1000"),
            ("num_minibatches", "512", "norm_adv"),
            ("total_timesteps", "10", "total_timesteps = 10"),
            ("num_envs", "0", "num_envs = 0"),
        ];
        for (k, v, needle) in cases {
            let mut c = PpoConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{k}={v}: {e}");
        }
        let mut c = PpoConfig::default();
        assert!(c.set("learning_rat", "1").is_err());
        c.set("target_kl", "0.015").unwrap();
        assert_eq!(c.target_kl, Some(0.015));
        assert!(toml::from_str::<PpoConfig>("bogus = 1").is_err());
    }

    #[test]
    fn sharded_minibatch_gradient_equals_the_one_pass_gradient() {
        use crate::rollout::RolloutBuffer;
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        let act = rlforge_core::Space::discrete(2).unwrap();
        let mut rng = Rng::seed_from_u64(9);
        let mut p = Policy::new(&obs_space, &act, &PolicyConfig::default(), &mut rng).unwrap();
        let m = 37;
        let mut buf = RolloutBuffer::new(m, 1, 4, 1);
        for i in 0..m {
            for j in 0..4 {
                buf.obs[i * 4 + j] = ((i * 4 + j) as f32 * 0.31).sin();
            }
            buf.actions[i] = (i % 2) as f32;
            buf.advantages[i] = (i as f32 * 0.7).cos();
            buf.returns[i] = (i as f32 * 0.2).sin();
            buf.log_probs[i] = -0.69 + 0.1 * (i as f32).sin();
            buf.values[i] = 0.05 * (i as f32).cos();
        }
        let mut mb = Minibatch::default();
        mb.gather(&buf, &(0..m).collect::<Vec<_>>());
        let config = PpoConfig {
            ent_coef: 0.01,
            ..PpoConfig::default()
        };
        let mut s = Scratch::new(m);
        let want = ppo_minibatch(&mut p, &mb, &mut s, &config, 0.2).unwrap();
        let want_g = p.net().grads().to_vec();
        for n in [1usize, 2, 3] {
            let shards: Vec<Mutex<Shard>> = (0..n)
                .map(|k| {
                    Mutex::new(Shard {
                        policy: p.clone(),
                        mb: Minibatch::default(),
                        scratch: Scratch::new(shard_rows(m, n, k).len()),
                        consts: LossConsts::new(&config, m, 0.2),
                        sums: Ok(LossSums::default()),
                    })
                })
                .collect();
            let work = |s: &mut Shard| {
                s.sums = shard_gradient(&mut s.policy, &s.mb, &mut s.scratch, &s.consts);
            };
            let mut q = p.clone();
            q.net_mut().zero_grad();
            let got = rlforge_nn::par::scope(&shards, &work, |f| {
                sharded_minibatch(&mut q, &mb, f, &config, 0.2)
            })
            .unwrap();
            for (a, b) in q.net().grads().iter().zip(&want_g) {
                assert!(
                    (a - b).abs() <= 1e-6 + 1e-5 * b.abs(),
                    "{n} shards: {a} vs {b}"
                );
            }
            for (a, b) in [
                (got.policy_loss, want.policy_loss),
                (got.value_loss, want.value_loss),
                (got.entropy, want.entropy),
                (got.approx_kl, want.approx_kl),
                (got.clip_fraction, want.clip_fraction),
            ] {
                assert!((a - b).abs() < 1e-9, "{n} shards: {a} vs {b}");
            }
        }
        let e = PpoConfig {
            update_shards: 0,
            ..PpoConfig::default()
        };
        assert!(
            e.validate()
                .unwrap_err()
                .to_string()
                .contains("update_shards")
        );
    }

    #[test]
    fn minibatch_gradient_matches_finite_differences_of_the_loss() {
        use crate::rollout::RolloutBuffer;
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        let act = rlforge_core::Space::discrete(3).unwrap();
        let mut rng = Rng::seed_from_u64(4);
        let cfg = PolicyConfig {
            hidden: vec![6],
            ..PolicyConfig::default()
        };
        let mut p = Policy::new(&obs_space, &act, &cfg, &mut rng).unwrap();
        for x in p.net_mut().params_mut() {
            *x *= 3.0;
        }
        let m = 6;
        let mut buf = RolloutBuffer::new(m, 1, 3, 1);
        for i in 0..m {
            for j in 0..3 {
                buf.obs[i * 3 + j] = ((i * 3 + j) as f32 * 0.7).sin();
            }
            buf.actions[i] = (i % 3) as f32;
            buf.advantages[i] = (i as f32 - 2.5) * 0.4;
            buf.returns[i] = (i as f32 * 0.3).cos();
        }
        // Old log-probs/values slightly off the current ones so both clips are exercised.
        let (mut lp, mut h, mut v) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        p.evaluate_actions(&buf.obs, &buf.actions, m, &mut lp, &mut h, &mut v)
            .unwrap();
        for i in 0..m {
            buf.log_probs[i] = lp[i] + [0.5, -0.5, 0.05, -0.05, 0.3, 0.0][i];
            buf.values[i] = v[i] + [0.5, -0.5, 0.05, -0.05, 0.3, 0.0][i];
        }
        let mut mb = Minibatch::default();
        mb.gather(&buf, &(0..m).collect::<Vec<_>>());
        let config = PpoConfig {
            ent_coef: 0.05,
            ..PpoConfig::default()
        };
        let mut s = Scratch::new(m);
        let total = |o: &MinibatchLosses| {
            o.policy_loss - config.ent_coef * o.entropy + config.vf_coef * o.value_loss
        };
        ppo_minibatch(&mut p, &mb, &mut s, &config, 0.2).unwrap();
        let grads = p.net().grads().to_vec();
        for k in (0..grads.len()).step_by(3) {
            let orig = p.net().params()[k];
            let hstep = 1e-3f32;
            p.net_mut().params_mut()[k] = orig + hstep;
            let lp = total(&ppo_minibatch(&mut p, &mb, &mut s, &config, 0.2).unwrap());
            p.net_mut().params_mut()[k] = orig - hstep;
            let lm = total(&ppo_minibatch(&mut p, &mb, &mut s, &config, 0.2).unwrap());
            p.net_mut().params_mut()[k] = orig;
            let fd = (lp - lm) / (2.0 * hstep as f64);
            assert!(
                (fd - grads[k] as f64).abs() < 3e-3 + 2e-2 * fd.abs(),
                "param {k}: fd {fd} vs {}",
                grads[k]
            );
        }
    }

    /// The network-parallel update computes, per network, exactly the one-pass gradient
    /// (bit for bit), and a run gives the same bits with one or two update threads.
    #[test]
    fn network_parallel_update_is_the_one_pass_update_at_any_thread_count() {
        use crate::rollout::RolloutBuffer;
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        let mut rng = Rng::seed_from_u64(5);
        for act in [
            rlforge_core::Space::discrete(2).unwrap(),
            rlforge_core::Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap(),
        ] {
            let p = Policy::new(&obs_space, &act, &PolicyConfig::default(), &mut rng).unwrap();
            let ad = p.action_dim();
            let n = 64;
            let mut buf = RolloutBuffer::new(n, 1, 4, ad);
            for i in 0..n {
                for j in 0..4 {
                    buf.obs[i * 4 + j] = ((i * 4 + j) as f32 * 0.31).sin();
                }
                for j in 0..ad {
                    buf.actions[i * ad + j] = if ad == 1 {
                        (i % 2) as f32
                    } else {
                        ((i + j) as f32 * 0.7).cos()
                    };
                }
                buf.advantages[i] = (i as f32 * 0.7).cos();
                buf.returns[i] = (i as f32 * 0.2).sin();
                buf.log_probs[i] = -0.69 + 0.3 * (i as f32).sin();
                buf.values[i] = 0.05 * (i as f32).cos();
            }
            let config = PpoConfig::default();
            let (m, clip) = (16usize, 0.2f32);
            // Reference: one pass, clip, Adam on the whole buffer, 2 epochs x 4 minibatches.
            let mut q = p.clone();
            let mut adam = Adam::new(AdamConfig::cleanrl(1e-3), q.net().num_params()).unwrap();
            let mut inds: Vec<usize> = (0..n).collect();
            let mut r1 = Rng::seed_from_u64(1);
            let (mut mb, mut s) = (Minibatch::default(), Scratch::new(m));
            let mut want = Vec::new();
            for _ in 0..2 {
                r1.shuffle(&mut inds);
                for chunk in inds.chunks_exact(m) {
                    mb.gather(&buf, chunk);
                    let out = ppo_minibatch(&mut q, &mb, &mut s, &config, clip).unwrap();
                    let grads = q.net().grads().to_vec();
                    let (params, g) = q.net_mut().params_and_grads_mut();
                    let norm = clip_grad_norm(g, config.max_grad_norm as f32);
                    adam.step(params, g).unwrap();
                    want.push((out, norm, grads));
                }
            }
            for threads in [1usize, 2] {
                let mut pq = p.clone();
                let mut opt = AnyOptimizer::Adam(
                    Adam::new(AdamConfig::cleanrl(1e-3), pq.net().num_params()).unwrap(),
                );
                let mut pool =
                    Pool::new(threads - 1, 2, std::time::Duration::from_micros(50)).unwrap();
                let mut inds: Vec<usize> = (0..n).collect();
                let c = PpoConfig {
                    update_epochs: 2,
                    ..config.clone()
                };
                let stats = split_update(
                    &mut pq,
                    &mut opt,
                    &buf,
                    &mut inds,
                    &mut Rng::seed_from_u64(1),
                    &c,
                    m,
                    clip,
                    1,
                    &mut pool,
                    &mut SplitScratch::default(),
                )
                .unwrap();
                assert_eq!(stats.minibatches, 8);
                let (last, norm, _) = &want[7];
                assert_eq!(stats.last, *last, "{threads} threads, {act}");
                // The norm sums the networks' squares separately: equal to rounding.
                assert!(
                    (stats.grad_norm - norm).abs() <= 1e-6 * norm,
                    "{threads} threads"
                );
                let (a, b) = (pq.net().params(), q.net().params());
                let same = a
                    .iter()
                    .zip(b)
                    .filter(|(x, y)| x.to_bits() == y.to_bits())
                    .count();
                assert_eq!(same, a.len(), "{threads} threads, {act}: parameters differ");
                let AnyOptimizer::Adam(o) = &opt else {
                    unreachable!()
                };
                assert_eq!(o.steps(), adam.steps());
                assert_eq!(o.exp_avg_sq(), adam.exp_avg_sq());
            }
        }
        // Run to run and across thread counts, whole training runs agree bit for bit.
        let c = PpoConfig {
            total_timesteps: 2048,
            ..PpoConfig::default()
        };
        let one = train(&c, 4).unwrap();
        let two = train(
            &PpoConfig {
                update_threads: 2,
                ..c.clone()
            },
            4,
        )
        .unwrap();
        assert_eq!(one.params_hash(), two.params_hash());
        let strip =
            |h: &[UpdateMetrics]| h.iter().map(|m| m.deterministic_part()).collect::<Vec<_>>();
        assert_eq!(strip(&one.history), strip(&two.history));
        let bad = PpoConfig {
            update_threads: 3,
            ..PpoConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("update_threads")
        );
    }
}
