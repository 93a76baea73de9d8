//! Proximal Policy Optimization (Schulman et al. 2017) exactly as CleanRL's `ppo.py` /
//! `ppo_continuous_action.py`: clipped surrogate, GAE(λ), optional value clipping, entropy
//! bonus, several epochs of shuffled minibatches, per-minibatch advantage normalisation,
//! target-KL early stop, linear LR annealing, global gradient-norm clipping, Adam eps 1e-5;
//! observation / reward normalisation for continuous control. Truncations bootstrap from
//! `V(final obs)` (SB3 issue #633), which CleanRL's script does not do.
//!
//! Reads top to bottom: config, presets, `train_with` with its signposted phases (anneal,
//! rollout, advantages, epochs × minibatches of one clipped gradient step each, logging),
//! then the loss as small pure helpers ([`clipped_surrogate`], [`clipped_value_loss`],
//! advantage normalisation from [`crate::gae`]) and the [`Loss`] the gradient engine
//! differentiates, then tests. `train` is a pure function of `(config, seed)`: every draw
//! comes from `Rng` streams derived from the seed, and the vector env is bit-identical at
//! any thread count, so results are bit-identical run to run.
//!
//! How each minibatch gradient is computed is the engine's business
//! ([`rlforge_nn::engine`], chosen by [`PpoConfig::update_shards`] and
//! [`PpoConfig::update_threads`]): with separate actor and critic networks the loss splits
//! into the actor's terms (surrogate, entropy) and the critic's (value loss), run as two
//! jobs in turn or on two threads with the same bits; only the global gradient norm joins
//! them, as the two networks' sums of squares added in a fixed order.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use rlforge_nn::Parameters;
use rlforge_nn::engine::{Engine, EngineConfig, Loss};
use rlforge_nn::optim::{Adam, AdamConfig, AnyOptimizer, Optimizer};

use crate::algo::Algorithm;
use crate::config::{
    Common, check_common, check_engine, check_normalizable, check_num_updates, check_positive,
    check_unit, set_field,
};
use crate::error::{AgentsError, Result, invalid};
use crate::gae::{MinibatchConsts, normalize_advantages};
use crate::policy::{ActorPart, CriticPart, Policy, PolicyConfig};
use crate::rollout::{Collector, RolloutBuffer, check_loss};
use crate::train::{Control, Limit, RunOptions, TrainResult, UpdateMetrics, setup};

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
    #[serde(alias = "num_steps")]
    pub n_steps: usize,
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
    #[serde(alias = "update_epochs")]
    pub n_epochs: usize,
    /// Normalise advantages per minibatch.
    #[serde(alias = "norm_adv")]
    pub normalize_advantage: bool,
    /// Surrogate clipping coefficient ε.
    #[serde(alias = "clip_coef")]
    pub clip_range: f64,
    /// Anneal `clip_range` like the learning rate (rl-zoo's `clip_range: lin_0.2`).
    pub anneal_clip: bool,
    /// Clip the value loss around the old values with `clip_range`.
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
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Row shards of each minibatch gradient: the gradient is the sum, in shard order, of
    /// the gradients of this many contiguous row ranges, each computed on its own thread
    /// (whichever thread of the engine's pool claims it first). 1 (the default) computes the minibatch in one pass on one thread. The
    /// results depend on this number (the summation order does) but not on how the
    /// threads are scheduled; 2 uses the second core of a 2-core machine for the update.
    pub update_shards: usize,
    /// Threads computing the update with separate actor and critic networks (1 or 2; with
    /// `update_shards = 1`): with 2 the actor's and the critic's forward, loss terms,
    /// backward and Adam step of every minibatch run at the same time on two threads (a
    /// thread that finds the other's job unstarted runs it too). Each network's computation is the same whichever thread runs it and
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
            n_steps: 128,
            learning_rate: 2.5e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            n_epochs: 4,
            normalize_advantage: true,
            clip_range: 0.2,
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
    /// `num_envs * n_steps`.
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
            n_steps: 32,
            num_minibatches: 1,
            gae_lambda: 0.8,
            gamma: 0.98,
            n_epochs: 20,
            ent_coef: 0.0,
            learning_rate: 1e-3,
            anneal_lr: true,
            clip_range: 0.2,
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
            n_steps: 2048,
            learning_rate: 3e-4,
            num_minibatches: 32,
            n_epochs: 10,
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
                ("n_steps", self.n_steps as u64),
                ("num_minibatches", self.num_minibatches as u64),
                ("n_epochs", self.n_epochs as u64),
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
        check_unit("gae_lambda", self.gae_lambda)?;
        check_positive("clip_range", self.clip_range)?;
        if let Some(kl) = self.target_kl {
            check_positive("target_kl", kl)?;
        }
        self.policy.validate()?;
        let batch_size = self.num_envs * self.n_steps;
        if self.num_minibatches > batch_size {
            return Err(invalid(
                "num_minibatches",
                self.num_minibatches,
                &format!(
                    "at most batch_size = num_envs * n_steps = {batch_size} (a minibatch cannot be larger than the batch)"
                ),
            ));
        }
        let minibatch_size = batch_size / self.num_minibatches;
        let field = ("num_minibatches", self.num_minibatches);
        check_normalizable(
            self.normalize_advantage,
            minibatch_size,
            field,
            "a minibatch",
        )?;
        let (threads, what) = (Some(self.update_threads), "minibatch_size");
        check_engine(self.update_shards, threads, minibatch_size, what)?;
        let num_updates = check_num_updates(self.total_timesteps, batch_size, "batch_size")?;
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

/// PPO behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct Ppo;

impl Algorithm for Ppo {
    type Config = PpoConfig;
    const NAME: &'static str = "ppo";
    const DESCRIPTION: &'static str = "Proximal Policy Optimization (clipped surrogate, GAE)";

    fn validate(config: &PpoConfig) -> Result<()> {
        config.validate().map(|_| ())
    }

    fn steps_per_update(config: &PpoConfig) -> u64 {
        (config.num_envs * config.n_steps) as u64
    }

    /// Trains from `config` and `seed` with the run options (callback, env factory,
    /// resume point).
    fn train_with(config: &PpoConfig, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
        let PpoSizes {
            batch_size,
            minibatch_size,
            num_updates,
        } = config.validate()?;
        let (mut venv, mut policy, mut rng, mut run) =
            setup::<Ppo>(config, Limit::Updates(num_updates), seed, opts)?;
        let adam = AdamConfig {
            eps: config.adam_eps,
            ..AdamConfig::cleanrl(config.learning_rate)
        };
        let mut optimizer = AnyOptimizer::Adam(Adam::new(adam, policy.net().num_params())?);
        let settings = config.collector_settings();
        let mut collector =
            Collector::with_settings(venv.as_ref(), policy.action_dim(), &settings)?;
        if let Some(s) = run.resume::<PpoConfig>(&mut policy)? {
            (optimizer, rng, collector.normalizer) = (s.optimizer, s.rng, s.normalizer);
        }
        collector.reset(venv.as_mut(), Some(run.reset_seed()))?;
        let mut engine = Engine::new(config.engine(), &policy, &optimizer)?;
        let mut inds: Vec<usize> = (0..batch_size).collect();

        while run.next_update() {
            // Annealing (CleanRL: frac = 1 - (update - 1) / num_updates).
            let frac = run.progress_remaining();
            let lr = run.annealed(config.learning_rate, config.anneal_lr);
            optimizer.set_lr(lr);
            let clip = clip_of(config, frac);

            // Rollout.
            collector
                .collect(venv.as_mut(), &mut policy, &mut rng)
                .map_err(|e| e.at_update(run.update))?;
            run.global_step += batch_size as u64;

            // Advantages.
            let b = &mut collector.buffer;
            b.compute_gae(config.gamma as f32, config.gae_lambda as f32)
                .map_err(|e| e.at_update(run.update))?;

            // Update: epochs of shuffled minibatches, one clipped gradient step each.
            let loss = PpoLoss::new(config, &collector.buffer, clip);
            let max_norm = Some(config.max_grad_norm as f32);
            let mut session = engine.session(&mut policy, &mut optimizer, max_norm)?;
            let (mut last, mut grad_norm) = (LossSums::default().mean(1), 0.0f32);
            let (mut clipfracs, mut minibatches) = (0.0f64, 0usize);
            // CleanRL: `b_inds = np.arange(batch_size)` each update, shuffled in place per epoch.
            for (k, i) in inds.iter_mut().enumerate() {
                *i = k;
            }
            for _epoch in 0..config.n_epochs {
                rng.shuffle(&mut inds);
                for rows in inds.chunks_exact(minibatch_size) {
                    let step = session
                        .step(&loss, rows)
                        .map_err(|e| e.at_update(run.update))?;
                    (last, grad_norm) = (step.sums.mean(minibatch_size), step.grad_norm);
                    clipfracs += last.clip_fraction;
                    minibatches += 1;
                }
                if config.target_kl.is_some_and(|kl| last.approx_kl > kl) {
                    break;
                }
            }
            session.finish(&loss)?;

            // Logging.
            let m = UpdateMetrics {
                policy_loss: last.policy_loss,
                value_loss: last.value_loss,
                entropy: last.entropy,
                approx_kl: last.approx_kl,
                clip_fraction: clipfracs / minibatches.max(1) as f64,
                learning_rate: lr,
                grad_norm: grad_norm as f64,
                ..collector.rollout_metrics(run.metrics())
            };
            let learner = (&policy, &rng, &optimizer);
            let control = collector.end_update(&mut run, m, config, venv.as_mut(), learner)?;
            if control == Control::Stop {
                break;
            }
        }
        run.finish(policy, collector.normalizer)
    }
}

crate::run_config!(PpoConfig, envs, rollout);

impl PpoConfig {
    /// The gradient engine of the update ([`PpoConfig::update_shards`],
    /// [`PpoConfig::update_threads`]).
    fn engine(&self) -> EngineConfig {
        EngineConfig {
            shards: self.update_shards,
            threads: self.update_threads,
            // Separate networks always update as the actor's and the critic's jobs.
            split: true,
        }
    }
}

/// The clip coefficient at annealing fraction `frac` (rl-zoo's `clip_range: lin_0.2`).
fn clip_of(config: &PpoConfig, frac: f64) -> f32 {
    if config.anneal_clip {
        (frac * config.clip_range) as f32
    } else {
        config.clip_range as f32
    }
}

// ---------------------------------------------------------------------------------------
// Loss
// ---------------------------------------------------------------------------------------

/// One row's clipped surrogate `max(-A r, -A clip(r, 1 ± ε))` with `r = exp(log π - log
/// π_old)`, its gradient with respect to `log π` (scaled by `inv_m`, the `1/m` of the
/// minibatch mean), the approximate KL `(r - 1) - log r` and whether `|r - 1| > ε`.
#[inline(always)]
pub fn clipped_surrogate(logp: f32, old_logp: f32, adv: f32, clip: f32, inv_m: f32) -> Surrogate {
    let logratio = logp - old_logp;
    let ratio = logratio.exp();
    let pg1 = -adv * ratio;
    let pg2 = -adv * ratio.clamp(1.0 - clip, 1.0 + clip);
    Surrogate {
        loss: pg1.max(pg2) as f64,
        // d max(pg1, pg2)/d log π: pg2 > pg1 only where the clamp is active (gradient 0).
        d_logp: if pg2 > pg1 { 0.0 } else { -adv * ratio * inv_m },
        approx_kl: ((ratio - 1.0) - logratio) as f64,
        clipped: (ratio - 1.0).abs() > clip,
    }
}

/// What [`clipped_surrogate`] computes for one row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surrogate {
    /// The row's surrogate loss.
    pub loss: f64,
    /// Its gradient with respect to `log π`, times `inv_m`.
    pub d_logp: f32,
    /// `(r - 1) - log r`.
    pub approx_kl: f64,
    /// `|r - 1| > ε`.
    pub clipped: bool,
}

/// One row's value loss `½ max((V - R)², (V_clip - R)²)` with `V_clip = V_old + clip(V -
/// V_old, ±ε)` (or `½ (V - R)²` when `clip_vloss` is off), and its gradient with respect to
/// `V` times `vf_coef * inv_m`.
#[inline(always)]
pub fn clipped_value_loss(
    v: f32,
    ret: f32,
    old: f32,
    clip: Option<f32>,
    vf_coef: f32,
    inv_m: f32,
) -> (f64, f32) {
    let vu = (v - ret) * (v - ret);
    let Some(clip) = clip else {
        return (0.5 * vu as f64, vf_coef * (v - ret) * inv_m);
    };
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

/// Losses and statistics of one minibatch (means over its rows).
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

/// Row sums of the minibatch statistics (divided by the minibatch size at the end).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct LossSums {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
}

impl std::ops::AddAssign for LossSums {
    fn add_assign(&mut self, o: LossSums) {
        self.policy_loss += o.policy_loss;
        self.value_loss += o.value_loss;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clip_fraction += o.clip_fraction;
    }
}

impl LossSums {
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

/// CleanRL's PPO loss on minibatches of one rollout:
/// `L = mean(max(-A r, -A clip(r, 1±ε))) - c_e mean(H) + c_v · ½ mean(max((V - R)², (V_clip - R)²))`,
/// advantages normalised per minibatch.
#[derive(Clone, Copy, Debug)]
struct PpoLoss<'b> {
    buf: &'b RolloutBuffer,
    clip: f32,
    ent_coef: f32,
    vf_coef: f32,
    clip_vloss: bool,
    normalize_advantage: bool,
}

/// The rows of one minibatch gathered from the rollout, and the loss terms.
#[derive(Debug, Default)]
struct PpoScratch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_logp: Vec<f32>,
    adv: Vec<f32>,
    old_v: Vec<f32>,
    ret: Vec<f32>,
    logp: Vec<f32>,
    ent: Vec<f32>,
    v: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_v: Vec<f32>,
}

impl<'b> PpoLoss<'b> {
    fn new(config: &PpoConfig, buf: &'b RolloutBuffer, clip: f32) -> Self {
        Self {
            buf,
            clip,
            ent_coef: config.ent_coef as f32,
            vf_coef: config.vf_coef as f32,
            clip_vloss: config.clip_vloss,
            normalize_advantage: config.normalize_advantage,
        }
    }

    /// Gathers the actor's columns of `rows` (observations, actions, old log-probs,
    /// advantages, normalised) into `s`.
    fn gather_actor(&self, rows: &[usize], k: &MinibatchConsts, s: &mut PpoScratch) {
        let (b, m) = (self.buf, rows.len());
        let (od, ad) = (b.obs_dim, b.action_dim);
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
        if let Some(stats) = k.adv {
            normalize_advantages(&mut s.adv, stats);
        }
        for v in [&mut s.logp, &mut s.ent, &mut s.d_logp, &mut s.d_ent] {
            v.resize(m, 0.0);
        }
    }

    /// Gathers the critic's columns of `rows` (observations, old values, returns) into `s`;
    /// `with_obs` false when the actor's gather already holds the observations.
    fn gather_critic(&self, rows: &[usize], s: &mut PpoScratch, with_obs: bool) {
        let (b, od) = (self.buf, self.buf.obs_dim);
        if with_obs {
            s.obs.clear();
        }
        s.old_v.clear();
        s.ret.clear();
        for &i in rows {
            if with_obs {
                s.obs.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            }
            s.old_v.push(b.values[i]);
            s.ret.push(b.returns[i]);
        }
        s.v.resize(rows.len(), 0.0);
        s.d_v.resize(rows.len(), 0.0);
    }

    /// The actor's terms (surrogate and entropy) of every row in `s`, with their gradients.
    fn policy_terms(&self, k: &MinibatchConsts, s: &mut PpoScratch) -> LossSums {
        let mut out = LossSums::default();
        for i in 0..s.logp.len() {
            let p = clipped_surrogate(s.logp[i], s.old_logp[i], s.adv[i], self.clip, k.inv_m);
            out.approx_kl += p.approx_kl;
            out.clip_fraction += f64::from(u8::from(p.clipped));
            out.policy_loss += p.loss;
            s.d_logp[i] = p.d_logp;
            out.entropy += s.ent[i] as f64;
            s.d_ent[i] = -self.ent_coef * k.inv_m;
        }
        out
    }

    /// The critic's terms (value loss) of every row in `s`, with their gradients.
    fn value_terms(&self, k: &MinibatchConsts, s: &mut PpoScratch) -> LossSums {
        let clip = self.clip_vloss.then_some(self.clip);
        let mut out = LossSums::default();
        for i in 0..s.v.len() {
            let (loss, d_v) =
                clipped_value_loss(s.v[i], s.ret[i], s.old_v[i], clip, self.vf_coef, k.inv_m);
            out.value_loss += loss;
            s.d_v[i] = d_v;
        }
        out
    }
}

impl Loss<Policy> for PpoLoss<'_> {
    type Consts = MinibatchConsts;
    type Sums = LossSums;
    type Scratch = PpoScratch;
    type Error = AgentsError;

    fn consts(&self, rows: &[usize]) -> MinibatchConsts {
        MinibatchConsts::of(&self.buf.advantages, rows, self.normalize_advantage)
    }

    fn check(&self, s: &LossSums) -> Result<()> {
        check_loss(&[s.policy_loss, s.value_loss, s.entropy])
    }

    fn gradient(
        &self,
        policy: &mut Policy,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut PpoScratch,
    ) -> Result<LossSums> {
        self.gather_actor(rows, k, s);
        self.gather_critic(rows, s, false);
        let m = rows.len();
        policy.evaluate_actions(&s.obs, &s.actions, m, &mut s.logp, &mut s.ent, &mut s.v)?;
        let mut out = self.policy_terms(k, s);
        out += self.value_terms(k, s);
        policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
        Ok(out)
    }

    fn actor_gradient(
        &self,
        actor: &mut ActorPart<'_>,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut PpoScratch,
    ) -> Result<LossSums> {
        self.gather_actor(rows, k, s);
        actor.evaluate_actions(&s.obs, &s.actions, rows.len(), &mut s.logp, &mut s.ent)?;
        let out = self.policy_terms(k, s);
        actor.backward(&s.d_logp, &s.d_ent)?;
        Ok(out)
    }

    fn critic_gradient(
        &self,
        critic: &mut CriticPart<'_>,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut PpoScratch,
    ) -> Result<LossSums> {
        self.gather_critic(rows, s, true);
        critic.values(&s.obs, rows.len(), &mut s.v)?;
        let out = self.value_terms(k, s);
        critic.backward(&s.d_v)?;
        Ok(out)
    }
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
            ("num_minibatches", "512", "normalize_advantage"),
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

    /// A rollout buffer of `n` rows with varied contents, for the loss tests.
    fn test_buffer(n: usize, obs_dim: usize, action_dim: usize) -> RolloutBuffer {
        let mut buf = RolloutBuffer::new(n, 1, obs_dim, action_dim);
        for i in 0..n {
            for j in 0..obs_dim {
                buf.obs[i * obs_dim + j] = ((i * obs_dim + j) as f32 * 0.31).sin();
            }
            for j in 0..action_dim {
                buf.actions[i * action_dim + j] = if action_dim == 1 {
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
        buf
    }

    /// The one-pass gradient of `loss` on `rows`, left in `p`'s gradients.
    fn one_pass(p: &mut Policy, loss: &PpoLoss<'_>, rows: &[usize]) -> MinibatchLosses {
        p.net_mut().zero_grad();
        let k = loss.consts(rows);
        let sums = loss
            .gradient(p, rows, &k, &mut PpoScratch::default())
            .unwrap();
        sums.mean(rows.len())
    }

    #[test]
    fn sharded_minibatch_gradient_equals_the_one_pass_gradient() {
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        let act = rlforge_core::Space::discrete(2).unwrap();
        let mut rng = rlforge_core::Rng::seed_from_u64(9);
        let mut p = Policy::new(&obs_space, &act, &PolicyConfig::default(), &mut rng).unwrap();
        let m = 37;
        let buf = test_buffer(m, 4, 1);
        let config = PpoConfig {
            ent_coef: 0.01,
            ..PpoConfig::default()
        };
        let loss = PpoLoss::new(&config, &buf, 0.2);
        let rows: Vec<usize> = (0..m).rev().collect();
        let want = one_pass(&mut p, &loss, &rows);
        let want_g = p.net().grads().to_vec();
        for n in [2usize, 3] {
            // SGD with lr 0 keeps the parameters; no clipping keeps the summed gradient.
            let mut opt = AnyOptimizer::Sgd(
                rlforge_nn::optim::Sgd::new(
                    rlforge_nn::optim::SgdConfig {
                        lr: 0.0,
                        ..Default::default()
                    },
                    p.net().num_params(),
                )
                .unwrap(),
            );
            let mut q = p.clone();
            let cfg = EngineConfig {
                shards: n,
                threads: 1,
                split: false,
            };
            let mut engine: Engine<Policy, PpoScratch> = Engine::new(cfg, &q, &opt).unwrap();
            let mut session = engine.session(&mut q, &mut opt, None).unwrap();
            let got = session.step(&loss, &rows).unwrap();
            session.finish(&loss).unwrap();
            for (a, b) in q.net().grads().iter().zip(&want_g) {
                assert!(
                    (a - b).abs() <= 1e-6 + 1e-5 * b.abs(),
                    "{n} shards: {a} vs {b}"
                );
            }
            let got = got.sums.mean(m);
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
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        let act = rlforge_core::Space::discrete(3).unwrap();
        let mut rng = rlforge_core::Rng::seed_from_u64(4);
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
        let config = PpoConfig {
            ent_coef: 0.05,
            ..PpoConfig::default()
        };
        let loss = PpoLoss::new(&config, &buf, 0.2);
        let rows: Vec<usize> = (0..m).collect();
        let total = |o: &MinibatchLosses| {
            o.policy_loss - config.ent_coef * o.entropy + config.vf_coef * o.value_loss
        };
        crate::sb3_reference::assert_finite_differences(&mut p, "ppo", |p| {
            total(&one_pass(p, &loss, &rows))
        });
    }

    /// The actor/critic split computes, per network, exactly the one-pass gradient (bit
    /// for bit), and a run gives the same bits with one or two update threads.
    #[test]
    fn network_parallel_update_is_the_one_pass_update_at_any_thread_count() {
        use rlforge_nn::optim::clip_grad_norm;
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        let mut rng = rlforge_core::Rng::seed_from_u64(5);
        for act in [
            rlforge_core::Space::discrete(2).unwrap(),
            rlforge_core::Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap(),
        ] {
            let p = Policy::new(&obs_space, &act, &PolicyConfig::default(), &mut rng).unwrap();
            let n = 64;
            let buf = test_buffer(n, 4, p.action_dim());
            let config = PpoConfig::default();
            let m = 16usize;
            let loss = PpoLoss::new(&config, &buf, 0.2);
            // 2 epochs x 4 minibatches of one shuffled order.
            let mut inds: Vec<usize> = (0..n).collect();
            let mut r1 = rlforge_core::Rng::seed_from_u64(1);
            let mut batches = Vec::new();
            for _ in 0..2 {
                r1.shuffle(&mut inds);
                batches.extend(inds.chunks_exact(m).map(<[usize]>::to_vec));
            }
            // Reference: one pass, clip, Adam on the whole buffer.
            let mut q = p.clone();
            let mut adam = Adam::new(AdamConfig::cleanrl(1e-3), q.net().num_params()).unwrap();
            let mut want = Vec::new();
            for rows in &batches {
                let out = one_pass(&mut q, &loss, rows);
                let (params, g) = q.net_mut().params_and_grads_mut();
                let norm = clip_grad_norm(g, config.max_grad_norm as f32);
                adam.step(params, g).unwrap();
                want.push((out, norm));
            }
            for threads in [1usize, 2] {
                let mut pq = p.clone();
                let mut opt = AnyOptimizer::Adam(
                    Adam::new(AdamConfig::cleanrl(1e-3), pq.net().num_params()).unwrap(),
                );
                let cfg = EngineConfig {
                    shards: 1,
                    threads,
                    split: true,
                };
                let mut engine: Engine<Policy, PpoScratch> = Engine::new(cfg, &pq, &opt).unwrap();
                assert!(format!("{engine:?}").contains("split"), "{engine:?}");
                let max_norm = Some(config.max_grad_norm as f32);
                let mut session = engine.session(&mut pq, &mut opt, max_norm).unwrap();
                let mut got = Vec::new();
                for rows in &batches {
                    let s = session.step(&loss, rows).unwrap();
                    got.push((s.sums.mean(m), s.grad_norm));
                }
                session.finish(&loss).unwrap();
                for ((g, gn), (w, wn)) in got.iter().zip(&want) {
                    assert_eq!(g, w, "{threads} threads, {act}");
                    // The norm sums the networks' squares separately: equal to rounding.
                    assert!((gn - wn).abs() <= 1e-6 * wn, "{threads} threads");
                }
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
        let one = Ppo::train(&c, 4).unwrap();
        let two = Ppo::train(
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

    /// `target_kl` stops an update's epochs once the last minibatch's approximate KL exceeds
    /// it: fewer minibatches than `n_epochs * num_minibatches`, and the same bits at 1 and 2
    /// update threads.
    #[test]
    fn target_kl_stops_the_epochs_early_at_any_thread_count() {
        let c = PpoConfig {
            total_timesteps: 1024,
            target_kl: Some(1e-6),
            ..PpoConfig::default()
        };
        let mut hashes = Vec::new();
        for threads in [1, 2] {
            let r = Ppo::train(
                &PpoConfig {
                    update_threads: threads,
                    ..c.clone()
                },
                0,
            )
            .unwrap();
            hashes.push(r.params_hash());
            assert!(
                r.history.iter().all(|m| m.approx_kl > 1e-6),
                "{:?}",
                r.history
            );
        }
        assert_eq!(hashes[0], hashes[1]);
        // Without the target the same run ends elsewhere (more minibatches ran).
        let full = Ppo::train(
            &PpoConfig {
                target_kl: None,
                ..c.clone()
            },
            0,
        )
        .unwrap();
        assert_ne!(full.params_hash(), hashes[0]);
    }

    /// One PPO update equals Stable-Baselines3's own (`PPO.train()` with one epoch of one
    /// minibatch, recorded by `scripts/record_sb3_updates.py`): the logged losses, the
    /// gradient norm, the clipped gradient and the Adam step, discrete and Gaussian.
    /// SB3's value loss is `mse` with `vf_coef = 0.5`; rlforge's is CleanRL's `½ mse`, so
    /// the same loss is `vf_coef = 1.0` here and the logged value loss is half SB3's.
    #[test]
    fn one_update_equals_stable_baselines3s() {
        let cases = crate::sb3_reference::cases("ppo");
        assert_eq!(cases.len(), 2);
        for case in cases {
            let mut p = case.policy();
            let buf = case.buffer(&p);
            let config = PpoConfig {
                ent_coef: case.hyper("ent_coef"),
                vf_coef: 2.0 * case.hyper("vf_coef"),
                clip_vloss: false,
                normalize_advantage: true,
                ..PpoConfig::default()
            };
            let loss = PpoLoss::new(&config, &buf, case.hyper("clip_range") as f32);
            let rows: Vec<usize> = (0..case.rows()).collect();
            let out = one_pass(&mut p, &loss, &rows);
            case.assert_losses(&[
                (
                    "policy loss",
                    out.policy_loss,
                    case.logged("policy_gradient_loss"),
                ),
                (
                    "value loss",
                    2.0 * out.value_loss,
                    case.logged("value_loss"),
                ),
                ("entropy", out.entropy, -case.logged("entropy_loss")),
                ("approx kl", out.approx_kl, case.logged("approx_kl")),
                (
                    "clip fraction",
                    out.clip_fraction,
                    case.logged("clip_fraction"),
                ),
            ]);
            let lr = case.hyper("learning_rate");
            case.assert_clip_and_step(&mut p, |params, g| {
                let mut adam = Adam::new(AdamConfig::cleanrl(lr), params.len()).unwrap();
                adam.step(params, g).unwrap();
            });
        }
    }

    /// The minibatch losses equal an independent f64 implementation of CleanRL's formulas
    /// (from the network's log-probs, entropies and values), discrete and Gaussian, with
    /// the value clip on and off: the finite-difference test checks the gradient of the
    /// loss this code reports, this checks that loss itself.
    #[test]
    fn minibatch_losses_equal_an_independent_f64_implementation() {
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 4], &[1.0; 4]).unwrap();
        for act in [
            rlforge_core::Space::discrete(3).unwrap(),
            rlforge_core::Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap(),
        ] {
            let mut rng = rlforge_core::Rng::seed_from_u64(8);
            let mut p = Policy::new(&obs_space, &act, &PolicyConfig::default(), &mut rng).unwrap();
            let m = 40;
            let mut buf = test_buffer(m, 4, p.action_dim());
            let (mut lp, mut h, mut v) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
            p.evaluate_actions(&buf.obs, &buf.actions, m, &mut lp, &mut h, &mut v)
                .unwrap();
            // Old log-probs and values around the current ones, so that both clips bind
            // on some rows and not on others.
            for i in 0..m {
                buf.log_probs[i] = lp[i] + 0.4 * (i as f32 * 1.3).sin();
                buf.values[i] = v[i] + 0.5 * (i as f32 * 0.9).cos();
            }
            for clip_vloss in [false, true] {
                let config = PpoConfig {
                    clip_vloss,
                    ..PpoConfig::default()
                };
                let eps = 0.2f64;
                let loss = PpoLoss::new(&config, &buf, eps as f32);
                let rows: Vec<usize> = (0..m).collect();
                let got = one_pass(&mut p, &loss, &rows);
                // The reference, in f64 from the same network outputs.
                let adv: Vec<f64> = buf.advantages.iter().map(|&a| a as f64).collect();
                let mean = adv.iter().sum::<f64>() / m as f64;
                let sd =
                    (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1) as f64).sqrt();
                let (mut pg, mut vl, mut ent, mut kl, mut cf) = (0.0, 0.0, 0.0, 0.0, 0.0);
                let mut value_clip_binds = 0;
                for i in 0..m {
                    let a = (adv[i] - mean) / (sd + 1e-8);
                    let logr = lp[i] as f64 - buf.log_probs[i] as f64;
                    let r = logr.exp();
                    pg += (-a * r).max(-a * r.clamp(1.0 - eps, 1.0 + eps));
                    kl += (r - 1.0) - logr;
                    cf += f64::from(u8::from((r - 1.0).abs() > eps));
                    ent += h[i] as f64;
                    let (vi, old, ret) = (v[i] as f64, buf.values[i] as f64, buf.returns[i] as f64);
                    let unclipped = (vi - ret).powi(2);
                    vl += if clip_vloss {
                        let vc = old + (vi - old).clamp(-eps, eps);
                        value_clip_binds += usize::from((vc - ret).powi(2) > unclipped);
                        0.5 * unclipped.max((vc - ret).powi(2))
                    } else {
                        0.5 * unclipped
                    };
                }
                let n = m as f64;
                for (name, g, w) in [
                    ("policy loss", got.policy_loss, pg / n),
                    ("value loss", got.value_loss, vl / n),
                    ("entropy", got.entropy, ent / n),
                    ("approx kl", got.approx_kl, kl / n),
                    ("clip fraction", got.clip_fraction, cf / n),
                ] {
                    assert!(
                        (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                        "{act:?} clip_vloss {clip_vloss} {name}: {g} vs f64 {w}"
                    );
                }
                assert!(
                    cf > 0.0 && cf < n,
                    "{act:?}: the ratio clip binds on some rows"
                );
                if clip_vloss {
                    assert!(
                        value_clip_binds > 0 && value_clip_binds < m,
                        "{act:?}: the value clip binds on some rows ({value_clip_binds})"
                    );
                }
            }
        }
    }
}
