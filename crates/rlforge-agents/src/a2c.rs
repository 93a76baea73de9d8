//! Advantage Actor-Critic (Mnih et al. 2016, synchronous) as stable-baselines3's `A2C`:
//! `n_steps` steps of every env, advantages by GAE (`gae_lambda = 1`: n-step returns minus
//! values), one gradient step on the whole rollout with
//! `L = -mean(A log π) - c_e mean(H) + c_v mean((R - V)²)` (SB3's `F.mse_loss`, no ½),
//! global-norm clipping, and `torch.optim.RMSprop(alpha = 0.99, eps = 1e-5)` (SB3's
//! `use_rms_prop = True` default; its TF-like RMSprop is only an option). Truncations
//! bootstrap from `V(final obs)` (SB3 issue #633).
//!
//! Reads top to bottom: config, presets, `train()` with its phases, tests.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use rlforge_nn::Parameters;
use rlforge_nn::engine::{Engine, EngineConfig, Loss};
use rlforge_nn::optim::{AnyOptimizer, Optimizer, RmsProp, RmsPropConfig, RmsPropStyle};

use crate::algo::Algorithm;
use crate::config::{
    Common, check_common, check_engine, check_normalizable, check_num_updates, check_rms_prop,
    check_unit, set_field,
};
use crate::error::{AgentsError, Result};
use crate::gae::{MinibatchConsts, normalize_advantages};
use crate::policy::{ActorPart, CriticPart, Policy, PolicyConfig};
use crate::rollout::{Collector, RolloutBuffer, check_loss};
use crate::train::{Control, Limit, RunOptions, TrainResult, UpdateMetrics, setup};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// A2C hyperparameters. Defaults are SB3's `A2C` defaults, with rl-zoo's 8 envs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct A2cConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// Total env steps (all envs).
    pub total_timesteps: u64,
    /// Parallel envs.
    pub num_envs: usize,
    /// Steps per env per update.
    #[serde(alias = "num_steps")]
    pub n_steps: usize,
    /// RMSprop learning rate.
    pub learning_rate: f64,
    /// Anneal the learning rate linearly towards 0.
    pub anneal_lr: bool,
    /// Discount factor.
    pub gamma: f64,
    /// GAE λ (1: n-step returns).
    pub gae_lambda: f64,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm limit.
    pub max_grad_norm: f64,
    /// RMSprop smoothing constant.
    pub rms_prop_alpha: f64,
    /// RMSprop epsilon.
    pub rms_prop_eps: f64,
    /// `"torch"` (SB3 default) or `"tf_like"` (SB3's `RMSpropTFLike`).
    pub rms_prop_style: RmsPropStyle,
    /// Normalise advantages over the rollout (SB3 default: false).
    pub normalize_advantage: bool,
    /// Normalise observations with running statistics.
    pub normalize_observation: bool,
    /// Normalise rewards by the running std of the discounted return.
    pub normalize_reward: bool,
    /// Bootstrap truncated episodes from `V(final obs)`.
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Row shards of the update's gradient, each on its own thread (see
    /// [`PpoConfig::update_shards`](crate::ppo::PpoConfig::update_shards)); 1 computes it in
    /// one pass. The results depend on this number, not on the threads.
    pub update_shards: usize,
    /// Threads of the update with separate actor and critic networks (1 or 2, with
    /// `update_shards = 1`): with 2 the actor's and the critic's gradient and RMSprop step
    /// run at the same time on two threads, each network's computation unchanged.
    pub update_threads: usize,
    /// Checkpoint boundary every this many updates (0: never); envs are reset there.
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary, if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape.
    pub policy: PolicyConfig,
}

impl Default for A2cConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            total_timesteps: 500_000,
            num_envs: 8,
            n_steps: 5,
            learning_rate: 7e-4,
            anneal_lr: false,
            gamma: 0.99,
            gae_lambda: 1.0,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            rms_prop_alpha: 0.99,
            rms_prop_eps: 1e-5,
            rms_prop_style: RmsPropStyle::Torch,
            normalize_advantage: false,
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

impl A2cConfig {
    /// rl-baselines3-zoo's `hyperparams/a2c.yml` entry for CartPole-v1: `n_envs 8,
    /// n_timesteps 5e5, ent_coef 0.0` (SB3 defaults otherwise).
    pub fn zoo_cartpole() -> Self {
        Self::default()
    }

    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field; returns `(batch_size, num_updates)`.
    pub fn validate(&self) -> Result<(usize, u64)> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("num_envs", self.num_envs as u64),
                ("n_steps", self.n_steps as u64),
                ("update_shards", self.update_shards as u64),
                ("update_threads", self.update_threads as u64),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            max_grad_norm: Some(self.max_grad_norm),
            adam_eps: None,
        })?;
        check_unit("gae_lambda", self.gae_lambda)?;
        check_rms_prop(self.rms_prop_alpha, self.rms_prop_eps)?;
        self.policy.validate()?;
        let batch = self.num_envs * self.n_steps;
        check_normalizable(
            self.normalize_advantage,
            batch,
            ("n_steps", self.n_steps),
            "a rollout",
        )?;
        check_engine(
            self.update_shards,
            Some(self.update_threads),
            batch,
            "num_envs * n_steps",
        )?;
        let num_updates = check_num_updates(self.total_timesteps, batch, "num_envs * n_steps")?;
        Ok((batch, num_updates))
    }
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// A2C behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct A2c;

impl Algorithm for A2c {
    type Config = A2cConfig;
    const NAME: &'static str = "a2c";
    const DESCRIPTION: &'static str = "Advantage Actor-Critic (synchronous, SB3 defaults)";

    fn validate(config: &A2cConfig) -> Result<()> {
        config.validate().map(|_| ())
    }

    fn steps_per_update(config: &A2cConfig) -> u64 {
        (config.num_envs * config.n_steps) as u64
    }

    /// Trains from `config` and `seed` with the run options (callback, env factory,
    /// resume point).
    fn train_with(config: &A2cConfig, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
        let (batch, num_updates) = config.validate()?;
        let (mut venv, mut policy, mut rng, mut run) =
            setup::<A2c>(config, Limit::Updates(num_updates), seed, opts)?;
        let rms = RmsPropConfig {
            lr: config.learning_rate,
            alpha: config.rms_prop_alpha,
            eps: config.rms_prop_eps,
            style: config.rms_prop_style,
            ..RmsPropConfig::default()
        };
        let mut optimizer = AnyOptimizer::RmsProp(RmsProp::new(rms, policy.net().num_params())?);
        let settings = config.collector_settings();
        let mut collector =
            Collector::with_settings(venv.as_ref(), policy.action_dim(), &settings)?;
        if let Some(s) = run.resume::<A2cConfig>(&mut policy)? {
            (optimizer, rng, collector.normalizer) = (s.optimizer, s.rng, s.normalizer);
        }
        collector.reset(venv.as_mut(), Some(run.reset_seed()))?;
        let coefs = LossCoefs::of(config.ent_coef, config.vf_coef, config.normalize_advantage);
        let engine_config = EngineConfig {
            shards: config.update_shards,
            threads: config.update_threads,
            split: config.update_threads == 2,
        };
        let mut engine = Engine::new(engine_config, &policy, &optimizer)?;
        let rows: Vec<usize> = (0..batch).collect();

        while run.next_update() {
            let lr = run.annealed(config.learning_rate, config.anneal_lr);
            optimizer.set_lr(lr);

            // Rollout.
            collector
                .collect(venv.as_mut(), &mut policy, &mut rng)
                .map_err(|e| e.at_update(run.update))?;
            run.global_step += batch as u64;

            // Advantages (λ = 1: n-step returns minus values).
            let b = &mut collector.buffer;
            b.compute_gae(config.gamma as f32, config.gae_lambda as f32)
                .map_err(|e| e.at_update(run.update))?;

            // Update: one clipped gradient step on the whole rollout.
            let a2c_loss = A2cLoss {
                buf: &collector.buffer,
                coefs,
            };
            let max_norm = Some(config.max_grad_norm as f32);
            let mut session = engine.session(&mut policy, &mut optimizer, max_norm)?;
            let step = session
                .step(&a2c_loss, &rows)
                .map_err(|e| e.at_update(run.update))?;
            session.finish(&a2c_loss)?;
            let (loss, norm) = (step.sums.mean(batch), step.grad_norm);

            // Logging.
            let m = UpdateMetrics {
                policy_loss: loss.policy,
                value_loss: loss.value,
                entropy: loss.entropy,
                learning_rate: lr,
                grad_norm: norm as f64,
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

crate::run_config!(A2cConfig, envs, rollout);

// ---------------------------------------------------------------------------------------
// Loss (shared with A3C, whose per-worker gradient is this one)
// ---------------------------------------------------------------------------------------

/// The coefficients of A2C's loss.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LossCoefs {
    ent_coef: f32,
    vf_coef: f32,
    normalize_advantage: bool,
}

impl LossCoefs {
    /// From the config's `ent_coef`, `vf_coef` and `normalize_advantage`.
    pub(crate) fn of(ent_coef: f64, vf_coef: f64, normalize_advantage: bool) -> Self {
        Self {
            ent_coef: ent_coef as f32,
            vf_coef: vf_coef as f32,
            normalize_advantage,
        }
    }
}

/// Reused vectors of A2C's loss, one entry per row.
#[derive(Clone, Debug, Default)]
pub(crate) struct LossScratch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    ret: Vec<f32>,
    logp: Vec<f32>,
    ent: Vec<f32>,
    v: Vec<f32>,
    adv: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_v: Vec<f32>,
}

impl LossScratch {
    /// Scratch for rollouts of `rows` rows.
    pub(crate) fn new(rows: usize) -> Self {
        let mut s = Self::default();
        s.resize(rows);
        s
    }

    fn resize(&mut self, rows: usize) {
        for v in [
            &mut self.logp,
            &mut self.ent,
            &mut self.v,
            &mut self.d_logp,
            &mut self.d_ent,
            &mut self.d_v,
        ] {
            v.resize(rows, 0.0);
        }
    }
}

/// Row sums of A2C's losses (means once divided by the rows).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Losses {
    /// `−Σ A log π`.
    pub(crate) policy: f64,
    /// `Σ (V − R)²`.
    pub(crate) value: f64,
    /// `Σ H`.
    pub(crate) entropy: f64,
}

impl std::ops::AddAssign for Losses {
    fn add_assign(&mut self, o: Losses) {
        self.policy += o.policy;
        self.value += o.value;
        self.entropy += o.entropy;
    }
}

impl Losses {
    /// The means over `rows` rows.
    pub(crate) fn mean(self, rows: usize) -> Losses {
        let r = rows as f64;
        Losses {
            policy: self.policy / r,
            value: self.value / r,
            entropy: self.entropy / r,
        }
    }
}

/// The actor's terms of A2C's loss, `−A log π − c_e H` per row (times `inv`, the `1/m` of
/// the mean), with their gradients.
fn policy_terms(coefs: &LossCoefs, inv: f32, s: &mut LossScratch) -> Losses {
    let mut out = Losses::default();
    for i in 0..s.logp.len() {
        out.policy -= (s.adv[i] * s.logp[i]) as f64;
        out.entropy += s.ent[i] as f64;
        s.d_logp[i] = -s.adv[i] * inv;
        s.d_ent[i] = -coefs.ent_coef * inv;
    }
    out
}

/// The critic's terms, `c_v (V − R)²` per row (SB3's `F.mse_loss`, no ½), with their
/// gradients.
fn value_terms(coefs: &LossCoefs, inv: f32, returns: &[f32], s: &mut LossScratch) -> Losses {
    let mut out = Losses::default();
    for i in 0..s.v.len() {
        let err = s.v[i] - returns[i];
        out.value += (err * err) as f64;
        s.d_v[i] = coefs.vf_coef * 2.0 * err * inv;
    }
    out
}

/// A2C's loss on rows of one rollout `buf` (advantages and returns already computed):
/// `L = −mean(A log π) − c_e mean(H) + c_v mean((V − R)²)` (SB3's `F.mse_loss`, no ½), the
/// advantages optionally normalised over the rows (sample std, `+ 1e-8`). A2C runs it
/// through the network engine; A3C's workers call [`Loss::gradient`] on their rollouts.
#[derive(Clone, Copy, Debug)]
pub(crate) struct A2cLoss<'b> {
    /// The rollout.
    pub(crate) buf: &'b RolloutBuffer,
    /// The loss's coefficients.
    pub(crate) coefs: LossCoefs,
}

impl A2cLoss<'_> {
    /// Gathers the actor's columns of `rows` into `s` (advantages normalised).
    fn gather_actor(&self, rows: &[usize], k: &MinibatchConsts, s: &mut LossScratch) {
        let (b, od, ad) = (self.buf, self.buf.obs_dim, self.buf.action_dim);
        s.obs.clear();
        s.actions.clear();
        s.adv.clear();
        for &i in rows {
            s.obs.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            s.actions
                .extend_from_slice(&b.actions[i * ad..(i + 1) * ad]);
            s.adv.push(b.advantages[i]);
        }
        if let Some(stats) = k.adv {
            normalize_advantages(&mut s.adv, stats);
        }
        s.resize(rows.len());
    }

    /// Gathers the critic's columns of `rows` into `s`.
    fn gather_critic(&self, rows: &[usize], s: &mut LossScratch, with_obs: bool) {
        let (b, od) = (self.buf, self.buf.obs_dim);
        if with_obs {
            s.obs.clear();
            for &i in rows {
                s.obs.extend_from_slice(&b.obs[i * od..(i + 1) * od]);
            }
        }
        s.ret.clear();
        s.ret.extend(rows.iter().map(|&i| b.returns[i]));
        s.resize(rows.len());
    }
}

impl Loss<Policy> for A2cLoss<'_> {
    type Consts = MinibatchConsts;
    type Sums = Losses;
    type Scratch = LossScratch;
    type Error = AgentsError;

    fn consts(&self, rows: &[usize]) -> MinibatchConsts {
        MinibatchConsts::of(&self.buf.advantages, rows, self.coefs.normalize_advantage)
    }

    fn check(&self, s: &Losses) -> Result<()> {
        check_loss(&[s.policy, s.value, s.entropy])
    }

    fn gradient(
        &self,
        policy: &mut Policy,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut LossScratch,
    ) -> Result<Losses> {
        self.gather_actor(rows, k, s);
        self.gather_critic(rows, s, false);
        let m = rows.len();
        policy.evaluate_actions(&s.obs, &s.actions, m, &mut s.logp, &mut s.ent, &mut s.v)?;
        let ret = std::mem::take(&mut s.ret);
        let mut out = policy_terms(&self.coefs, k.inv_m, s);
        out += value_terms(&self.coefs, k.inv_m, &ret, s);
        s.ret = ret;
        policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
        Ok(out)
    }

    fn actor_gradient(
        &self,
        actor: &mut ActorPart<'_>,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut LossScratch,
    ) -> Result<Losses> {
        self.gather_actor(rows, k, s);
        actor.evaluate_actions(&s.obs, &s.actions, rows.len(), &mut s.logp, &mut s.ent)?;
        let out = policy_terms(&self.coefs, k.inv_m, s);
        actor.backward(&s.d_logp, &s.d_ent)?;
        Ok(out)
    }

    fn critic_gradient(
        &self,
        critic: &mut CriticPart<'_>,
        rows: &[usize],
        k: &MinibatchConsts,
        s: &mut LossScratch,
    ) -> Result<Losses> {
        self.gather_critic(rows, s, true);
        critic.values(&s.obs, rows.len(), &mut s.v)?;
        let ret = std::mem::take(&mut s.ret);
        let out = value_terms(&self.coefs, k.inv_m, &ret, s);
        s.ret = ret;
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
    use crate::error::invalid;

    #[test]
    fn defaults_are_sb3_and_validation_names_fields() {
        let c = A2cConfig::default();
        assert_eq!(c.validate().unwrap(), (40, 12_500));
        for (k, v, needle) in [
            ("learning_rate", "0", "learning_rate = 0"),
            ("gamma", "-0.5", "gamma = -0.5"),
            ("n_steps", "0", "n_steps = 0"),
            ("total_timesteps", "3", "total_timesteps = 3"),
        ] {
            let mut c = A2cConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{k}={v}: {e}");
        }
        let mut c = A2cConfig {
            num_envs: 1,
            n_steps: 1,
            normalize_advantage: true,
            ..A2cConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("normalize_advantage")
        );
        c.set("rms_prop_style", "tf_like").unwrap();
        assert_eq!(c.rms_prop_style, RmsPropStyle::TfLike);
    }

    /// A callback's error ends the run with that error, after the update that raised it
    /// and before any later one (A2C and A3C, whose coordinator relays it).
    #[test]
    fn a_callback_error_ends_the_run_with_that_error() {
        use crate::train::{AgentView, Callback, Control, UpdateMetrics};
        struct FailAt(u64, u64);
        impl Callback for FailAt {
            fn on_update(&mut self, m: &UpdateMetrics, _: AgentView<'_>) -> Result<Control> {
                self.1 = m.update;
                if m.update == self.0 {
                    return Err(invalid(
                        "callback",
                        m.update,
                        "a callback that does not fail",
                    ));
                }
                Ok(Control::Continue)
            }
        }
        let c = A2cConfig {
            total_timesteps: 4_000,
            ..A2cConfig::default()
        };
        let mut cb = FailAt(3, 0);
        let opts = RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        };
        let e = A2c::train_with(&c, 0, opts).unwrap_err().to_string();
        assert!(e.contains("callback = 3"), "{e}");
        assert_eq!(cb.1, 3, "no update after the failing one");
        let a = crate::a3c::A3cConfig {
            total_timesteps: 4_000,
            workers: 2,
            ..crate::a3c::A3cConfig::default()
        };
        let mut cb = FailAt(2, 0);
        let opts = RunOptions {
            callback: Some(&mut cb),
            ..RunOptions::default()
        };
        let e = crate::a3c::A3c::train_with(&a, 0, opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("callback = 2"), "{e}");
    }

    /// The one-pass gradient of `loss` on `rows` (left in `p`'s gradients) and the mean
    /// losses.
    fn one_pass(p: &mut Policy, loss: &A2cLoss<'_>, rows: &[usize]) -> Losses {
        p.net_mut().zero_grad();
        let k = loss.consts(rows);
        let sums = loss
            .gradient(p, rows, &k, &mut LossScratch::default())
            .unwrap();
        sums.mean(rows.len())
    }

    /// A2C's gradient (which A3C's workers also use) is the derivative of the loss it
    /// reports: central finite differences in every third parameter, discrete and Gaussian,
    /// advantages raw and normalised.
    #[test]
    fn gradient_matches_finite_differences_of_the_loss() {
        let obs_space = rlforge_core::Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        for (act, normalize) in [
            (rlforge_core::Space::discrete(3).unwrap(), false),
            (
                rlforge_core::Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap(),
                true,
            ),
        ] {
            let mut rng = rlforge_core::Rng::seed_from_u64(6);
            let cfg = PolicyConfig {
                hidden: vec![6],
                ..PolicyConfig::default()
            };
            let mut p = Policy::new(&obs_space, &act, &cfg, &mut rng).unwrap();
            for x in p.net_mut().params_mut() {
                *x *= 2.0;
            }
            let (m, ad) = (7, p.action_dim());
            let mut buf = RolloutBuffer::new(m, 1, 3, ad);
            for i in 0..m {
                for j in 0..3 {
                    buf.obs[i * 3 + j] = ((i * 3 + j) as f32 * 0.7).sin();
                }
                for j in 0..ad {
                    buf.actions[i * ad + j] = if ad == 1 {
                        (i % 3) as f32
                    } else {
                        ((i + 2 * j) as f32 * 0.9).cos()
                    };
                }
                buf.advantages[i] = (i as f32 - 3.0) * 0.4;
                buf.returns[i] = (i as f32 * 0.3).cos();
            }
            let coefs = LossCoefs::of(0.05, 0.5, normalize);
            let loss = A2cLoss { buf: &buf, coefs };
            let rows: Vec<usize> = (0..m).collect();
            let total = |o: &Losses| o.policy - 0.05 * o.entropy + 0.5 * o.value;
            crate::sb3_reference::assert_finite_differences(&mut p, &format!("{act:?}"), |p| {
                total(&one_pass(p, &loss, &rows))
            });
        }
    }

    /// One A2C update equals Stable-Baselines3's own (`A2C.train()` on one rollout,
    /// recorded by `scripts/record_sb3_updates.py`): the logged losses, the gradient norm,
    /// the clipped gradient and torch's RMSprop step, discrete and Gaussian.
    #[test]
    fn one_update_equals_stable_baselines3s() {
        let cases = crate::sb3_reference::cases("a2c");
        assert_eq!(cases.len(), 2);
        for case in cases {
            let mut p = case.policy();
            let buf = case.buffer(&p);
            let coefs = LossCoefs::of(case.hyper("ent_coef"), case.hyper("vf_coef"), false);
            let loss = A2cLoss { buf: &buf, coefs };
            let rows: Vec<usize> = (0..case.rows()).collect();
            let out = one_pass(&mut p, &loss, &rows);
            case.assert_losses(&[
                ("policy loss", out.policy, case.logged("policy_loss")),
                ("value loss", out.value, case.logged("value_loss")),
                ("entropy", out.entropy, -case.logged("entropy_loss")),
            ]);
            let rms = RmsPropConfig {
                lr: case.hyper("learning_rate"),
                alpha: 0.99,
                eps: case.hyper("rms_prop_eps"),
                style: RmsPropStyle::Torch,
                ..RmsPropConfig::default()
            };
            case.assert_clip_and_step(&mut p, |params, g| {
                RmsProp::new(rms, params.len())
                    .unwrap()
                    .step(params, g)
                    .unwrap();
            });
        }
    }
}
