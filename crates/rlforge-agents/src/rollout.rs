//! The rollout buffer of the on-policy agents and the collector that fills it from a
//! [`VectorEnv`], plus SB3-`VecNormalize`-style observation and reward normalisation.
//!
//! # Autoreset: `SameStep`
//! The collector requires a vector env in [`AutoresetMode::SameStep`]: an env whose episode
//! ends is reset within the same step, so every stored row is a real transition (no masked
//! reset steps, unlike `NextStep`), and the final observation of a truncated episode is in
//! [`VectorEnv::final_observations`] at that very step. Its value `V(final obs)` is computed
//! there and stored in [`RolloutBuffer::next_values`], which is what [`crate::gae`] needs to
//! bootstrap truncations correctly (SB3 issue #633).
//!
//! # Layout
//! Every buffer is time-major and contiguous: row `t * num_envs + e` is env `e` at step
//! `t`. Nothing is allocated per step once the collector is built.

use serde::{Deserialize, Serialize};

use rlforge_core::{AutoresetMode, Rng, RunningMeanStd, Status, VectorEnv};

use rlforge_nn::optim::AnyOptimizer;

use crate::error::{AgentsError, Result, invalid};
use crate::gae::explained_variance;
use crate::policy::Policy;
use crate::train::{Control, Learner, Run, UpdateMetrics};

/// Observation and reward normalisation shared by all envs of a vector env (one set of
/// statistics, updated with every batch of observations, as SB3's `VecNormalize`), with
/// Gymnasium's reward rule (`G <- γ G (1 - terminated) + r`, reward `r / sqrt(Var G + ε)`)
/// and CleanRL's clipping of both to ±10.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalizer {
    /// Observation statistics, if observations are normalised.
    pub obs_rms: Option<RunningMeanStd>,
    /// Statistics of the discounted return, if rewards are normalised.
    pub ret_rms: Option<RunningMeanStd>,
    /// Running discounted return of each env.
    pub returns: Vec<f64>,
    /// Discount of the running return.
    pub gamma: f64,
    /// Normalised observations are clipped to `±clip_obs`.
    pub clip_obs: f32,
    /// Normalised rewards are clipped to `±clip_reward`.
    pub clip_reward: f32,
    /// Added to the variance before the square root.
    pub epsilon: f64,
}

impl Normalizer {
    /// Normalisation for `num_envs` envs of `obs_dim` observations (each part optional).
    pub fn new(obs_dim: usize, num_envs: usize, obs: bool, reward: bool, gamma: f64) -> Self {
        Self {
            obs_rms: obs.then(|| RunningMeanStd::new(obs_dim)),
            ret_rms: reward.then(|| RunningMeanStd::new(1)),
            returns: vec![0.0; num_envs],
            gamma,
            clip_obs: 10.0,
            clip_reward: 10.0,
            epsilon: 1e-8,
        }
    }

    /// Normalises observations (a batch of rows) without updating the statistics.
    pub fn normalize_obs(&self, raw: &[f32], out: &mut [f32]) {
        match &self.obs_rms {
            Some(rms) => {
                let d = rms.dim().max(1);
                for (r, o) in raw.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
                    rms.normalize_into(r, o, self.epsilon);
                }
                for o in out.iter_mut() {
                    *o = o.clamp(-self.clip_obs, self.clip_obs);
                }
            }
            None => out.copy_from_slice(raw),
        }
    }

    /// Updates the observation statistics with a batch of rows, then normalises it.
    pub fn observe_obs(&mut self, raw: &[f32], out: &mut [f32]) {
        if let Some(rms) = &mut self.obs_rms {
            rms.update_batch(raw);
        }
        self.normalize_obs(raw, out);
    }

    /// Updates the return statistics with one step of rewards and writes the normalised
    /// rewards (unchanged as `f32` when rewards are not normalised).
    pub fn observe_rewards(&mut self, rewards: &[f64], statuses: &[Status], out: &mut [f32]) {
        match &mut self.ret_rms {
            Some(rms) => {
                for (i, &r) in rewards.iter().enumerate() {
                    let keep = if statuses[i].is_terminated() {
                        0.0
                    } else {
                        1.0
                    };
                    self.returns[i] = self.returns[i] * self.gamma * keep + r;
                    rms.update_scalar(self.returns[i]);
                }
                let scale = (rms.var[0] + self.epsilon).sqrt();
                for (o, &r) in out.iter_mut().zip(rewards) {
                    *o = ((r / scale) as f32).clamp(-self.clip_reward, self.clip_reward);
                }
            }
            None => {
                for (o, &r) in out.iter_mut().zip(rewards) {
                    *o = r as f32;
                }
            }
        }
    }
}

/// One rollout of `n_steps` steps of `num_envs` envs, time-major.
#[derive(Clone, Debug)]
pub struct RolloutBuffer {
    /// Steps per env.
    pub n_steps: usize,
    /// Envs.
    pub num_envs: usize,
    /// Values per observation.
    pub obs_dim: usize,
    /// Values per stored action.
    pub action_dim: usize,
    /// Observations the actions were taken in (normalised if enabled).
    pub obs: Vec<f32>,
    /// Actions (`action_dim` per row; discrete indices as `f32`).
    pub actions: Vec<f32>,
    /// `log π(a | s)` at collection time.
    pub log_probs: Vec<f32>,
    /// `V(s)` at collection time.
    pub values: Vec<f32>,
    /// Rewards (normalised if enabled).
    pub rewards: Vec<f32>,
    /// Status of each step.
    pub statuses: Vec<Status>,
    /// Value of the observation after each step: the next row's value, `V(final obs)` on
    /// truncation, `V(last obs)` at the last step, 0 on termination.
    pub next_values: Vec<f32>,
    /// Advantages (filled by the algorithm, e.g. with [`crate::gae::gae`]).
    pub advantages: Vec<f32>,
    /// Value targets (filled by the algorithm).
    pub returns: Vec<f32>,
}

impl RolloutBuffer {
    /// A zeroed buffer.
    pub fn new(n_steps: usize, num_envs: usize, obs_dim: usize, action_dim: usize) -> Self {
        let n = n_steps * num_envs;
        Self {
            n_steps,
            num_envs,
            obs_dim,
            action_dim,
            obs: vec![0.0; n * obs_dim],
            actions: vec![0.0; n * action_dim],
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            statuses: vec![Status::Running; n],
            next_values: vec![0.0; n],
            advantages: vec![0.0; n],
            returns: vec![0.0; n],
        }
    }

    /// Rows (`n_steps * num_envs`).
    pub fn len(&self) -> usize {
        self.n_steps * self.num_envs
    }

    /// Whether the buffer has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Computes GAE(λ) advantages and returns into the buffer.
    pub fn compute_gae(&mut self, gamma: f32, lambda: f32) -> Result<()> {
        crate::gae::gae(
            &self.rewards,
            &self.values,
            &self.next_values,
            &self.statuses,
            self.num_envs,
            gamma,
            lambda,
            &mut self.advantages,
            &mut self.returns,
        )?;
        rlforge_core::fault::poison("value target", &mut self.returns);
        rlforge_core::fault::poison("advantage", &mut self.advantages);
        check_finite("value target", self.returns.iter().map(|&x| x as f64))?;
        check_finite("advantage", self.advantages.iter().map(|&x| x as f64))
    }
}

/// A gathered minibatch (reused scratch buffers).
#[derive(Clone, Debug, Default)]
pub struct Minibatch {
    /// Rows.
    pub len: usize,
    /// Observations.
    pub obs: Vec<f32>,
    /// Actions.
    pub actions: Vec<f32>,
    /// Old log-probabilities.
    pub log_probs: Vec<f32>,
    /// Old values.
    pub values: Vec<f32>,
    /// Advantages.
    pub advantages: Vec<f32>,
    /// Value targets.
    pub returns: Vec<f32>,
}

impl Minibatch {
    /// Copies rows `rows` of another minibatch into this one (a row shard).
    pub fn copy_rows(&mut self, src: &Minibatch, rows: std::ops::Range<usize>) {
        let (od, ad) = (
            src.obs.len() / src.len.max(1),
            src.actions.len() / src.len.max(1),
        );
        self.len = rows.len();
        let copy = |dst: &mut Vec<f32>, from: &[f32], w: usize| {
            dst.clear();
            dst.extend_from_slice(&from[rows.start * w..rows.end * w]);
        };
        copy(&mut self.obs, &src.obs, od);
        copy(&mut self.actions, &src.actions, ad);
        copy(&mut self.log_probs, &src.log_probs, 1);
        copy(&mut self.values, &src.values, 1);
        copy(&mut self.advantages, &src.advantages, 1);
        copy(&mut self.returns, &src.returns, 1);
    }

    /// Copies rows `idx` of `buf` into the minibatch.
    pub fn gather(&mut self, buf: &RolloutBuffer, idx: &[usize]) {
        let (od, ad) = (buf.obs_dim, buf.action_dim);
        self.len = idx.len();
        self.obs.clear();
        self.actions.clear();
        self.log_probs.clear();
        self.values.clear();
        self.advantages.clear();
        self.returns.clear();
        for &i in idx {
            self.obs.extend_from_slice(&buf.obs[i * od..(i + 1) * od]);
            self.actions
                .extend_from_slice(&buf.actions[i * ad..(i + 1) * ad]);
            self.log_probs.push(buf.log_probs[i]);
            self.values.push(buf.values[i]);
            self.advantages.push(buf.advantages[i]);
            self.returns.push(buf.returns[i]);
        }
    }
}

/// What a [`Collector`] takes from an on-policy config (PPO's, A2C's).
#[derive(Clone, Copy, Debug)]
pub struct CollectorSettings {
    /// Steps per env per rollout.
    pub n_steps: usize,
    /// The discount of the reward normaliser's returns.
    pub gamma: f64,
    /// Normalise observations with running statistics.
    pub normalize_observation: bool,
    /// Normalise rewards by the running std of the discounted return.
    pub normalize_reward: bool,
    /// Bootstrap truncated episodes from `V(final obs)`.
    pub handle_timeout_termination: bool,
}

/// Fills a [`RolloutBuffer`] from a `SameStep` vector env with a [`Policy`].
#[derive(Clone, Debug)]
pub struct Collector {
    /// The latest rollout.
    pub buffer: RolloutBuffer,
    /// The normalisation state.
    pub normalizer: Normalizer,
    /// Current (normalised) observations, `[num_envs * obs_dim]`.
    next_obs: Vec<f32>,
    final_obs: Vec<f32>,
    final_rows: Vec<usize>,
    final_values: Vec<f32>,
    last_values: Vec<f32>,
    /// Returns of the episodes finished during the latest rollout.
    pub episode_returns: Vec<f64>,
    /// Lengths of the episodes finished during the latest rollout.
    pub episode_lengths: Vec<u64>,
    /// Bootstrap truncated steps from `V(final obs)` (true, SB3's
    /// `handle_timeout_termination`); false stores truncations as terminations, the
    /// pre-#633 bug, kept as a negative control for tests.
    pub handle_timeout_termination: bool,
    final_normed: Vec<f32>,
}

impl Collector {
    /// A collector of `n_steps` steps for `venv` (which must be in `SameStep` mode).
    pub fn new(
        venv: &dyn VectorEnv,
        n_steps: usize,
        action_dim: usize,
        normalizer: Normalizer,
    ) -> Result<Self> {
        if venv.autoreset_mode() != AutoresetMode::SameStep {
            return Err(invalid(
                "vector env autoreset mode",
                format!("{:?}", venv.autoreset_mode()),
                "SameStep (the collector reads final observations in the step they occur)",
            ));
        }
        let (n, od) = (venv.num_envs(), venv.obs_dim());
        if normalizer.returns.len() != n {
            return Err(invalid(
                "normalizer.returns",
                format!("{} envs", normalizer.returns.len()),
                &format!("{n} envs"),
            ));
        }
        Ok(Self {
            buffer: RolloutBuffer::new(n_steps, n, od, action_dim),
            normalizer,
            next_obs: vec![0.0; n * od],
            final_obs: Vec::with_capacity(n * od),
            final_rows: Vec::with_capacity(n),
            final_values: vec![0.0; n],
            last_values: vec![0.0; n],
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
            handle_timeout_termination: true,
            final_normed: Vec::with_capacity(n * od),
        })
    }

    /// A collector of `settings.n_steps` steps for `venv` with a fresh normaliser as
    /// `settings` asks (observations and rewards; rewards with the discount `gamma`).
    pub fn with_settings(
        venv: &dyn VectorEnv,
        action_dim: usize,
        settings: &CollectorSettings,
    ) -> Result<Self> {
        let s = settings;
        let (od, n) = (venv.obs_dim(), venv.num_envs());
        let normalizer =
            Normalizer::new(od, n, s.normalize_observation, s.normalize_reward, s.gamma);
        let mut collector = Self::new(venv, s.n_steps, action_dim, normalizer)?;
        collector.handle_timeout_termination = s.handle_timeout_termination;
        Ok(collector)
    }

    /// The metrics of the latest rollout over `base`: the episodes it finished and the
    /// explained variance of its values against its value targets.
    pub fn rollout_metrics(&self, base: UpdateMetrics) -> UpdateMetrics {
        let b = &self.buffer;
        UpdateMetrics {
            episode_returns: self.episode_returns.clone(),
            episode_lengths: self.episode_lengths.clone(),
            explained_variance: explained_variance(&b.values, &b.returns),
            ..base
        }
    }

    /// The end of an update: `run`'s checkpoint boundary (recording `config`; the envs
    /// start fresh episodes from the boundary seed there), then the callback and the
    /// history, whose verdict it returns.
    pub(crate) fn end_update<C: Serialize + Clone + 'static>(
        &mut self,
        run: &mut Run<'_>,
        metrics: UpdateMetrics,
        config: &C,
        venv: &mut dyn VectorEnv,
        (policy, rng, optimizer): (&Policy, &Rng, &AnyOptimizer),
    ) -> Result<Control> {
        let learner = Learner {
            policy,
            rng,
            optimizer,
            normalizer: &self.normalizer,
        };
        if let Some(seed) = run.checkpoint(&metrics, config, learner)? {
            self.reset(venv, Some(seed))?;
        }
        run.notify(metrics, policy, &self.normalizer)
    }

    /// Resets the envs (env `i` with `seed + i`) and takes their first observations.
    pub fn reset(&mut self, venv: &mut dyn VectorEnv, seed: Option<u64>) -> Result<()> {
        venv.reset(seed)?;
        self.normalizer
            .observe_obs(venv.observations(), &mut self.next_obs);
        Ok(())
    }

    /// Collects one rollout of `n_steps` steps, sampling actions with `rng`.
    pub fn collect(
        &mut self,
        venv: &mut dyn VectorEnv,
        policy: &mut Policy,
        rng: &mut Rng,
    ) -> Result<()> {
        let b = &mut self.buffer;
        let (n, od, ad) = (b.num_envs, b.obs_dim, b.action_dim);
        self.episode_returns.clear();
        self.episode_lengths.clear();
        // With separate networks the values do not influence the actions: the critic runs
        // once over the whole rollout after it (same bits per row as step by step).
        let batched_values = policy.has_separate_networks();
        for t in 0..b.n_steps {
            let r0 = t * n;
            // Rollout step: act in the current observations.
            b.obs[r0 * od..(r0 + n) * od].copy_from_slice(&self.next_obs);
            if batched_values {
                policy.act_without_values(
                    &self.next_obs,
                    n,
                    false,
                    rng,
                    &mut b.actions[r0 * ad..(r0 + n) * ad],
                    &mut b.log_probs[r0..r0 + n],
                )?;
            } else {
                policy.act(
                    &self.next_obs,
                    n,
                    false,
                    rng,
                    &mut b.actions[r0 * ad..(r0 + n) * ad],
                    &mut b.log_probs[r0..r0 + n],
                    &mut b.values[r0..r0 + n],
                )?;
            }
            let actions = policy.env_actions(&b.actions[r0 * ad..(r0 + n) * ad]);
            venv.step(actions)?;
            // A non-finite input is named here, not later as a non-finite gradient.
            check_step(venv)?;
            let statuses = venv.statuses();
            b.statuses[r0..r0 + n].copy_from_slice(statuses);
            self.normalizer
                .observe_rewards(venv.rewards(), statuses, &mut b.rewards[r0..r0 + n]);
            // Truncated envs bootstrap from the value of their final observation.
            self.final_obs.clear();
            self.final_rows.clear();
            for (i, s) in statuses.iter().enumerate() {
                if s.is_done() {
                    self.episode_returns.push(venv.episode_returns()[i]);
                    self.episode_lengths.push(venv.episode_lengths()[i]);
                }
                b.next_values[r0 + i] = 0.0;
                if s.is_truncated() {
                    self.final_rows.push(i);
                    self.final_obs
                        .extend_from_slice(&venv.final_observations()[i * od..(i + 1) * od]);
                }
            }
            if !self.final_rows.is_empty() {
                let k = self.final_rows.len();
                self.final_normed.resize(k * od, 0.0);
                self.normalizer
                    .normalize_obs(&self.final_obs, &mut self.final_normed);
                policy.values(&self.final_normed, k, &mut self.final_values[..k])?;
                for (j, &i) in self.final_rows.iter().enumerate() {
                    b.next_values[r0 + i] = self.final_values[j];
                }
            }
            if !self.handle_timeout_termination {
                for s in &mut b.statuses[r0..r0 + n] {
                    if s.is_truncated() {
                        *s = Status::Terminated;
                    }
                }
            }
            self.normalizer
                .observe_obs(venv.observations(), &mut self.next_obs);
        }
        if batched_values {
            policy.values(&b.obs, b.n_steps * n, &mut b.values)?;
        }
        // Bootstrap values of running steps: the next row's value, or V(last obs).
        policy.values(&self.next_obs, n, &mut self.last_values)?;
        for t in 0..b.n_steps {
            for e in 0..n {
                let i = t * n + e;
                if b.statuses[i] == Status::Running {
                    b.next_values[i] = if t + 1 < b.n_steps {
                        b.values[i + n]
                    } else {
                        self.last_values[e]
                    };
                }
            }
        }
        Ok(())
    }
}

/// Checks what the last step of `venv` returned: the observations, the rewards and the
/// final observations of the envs it finished (see [`check_finite`]).
pub(crate) fn check_step(venv: &dyn VectorEnv) -> Result<()> {
    let od = venv.obs_dim();
    check_finite("observation", venv.observations().iter().map(|&x| x as f64))?;
    check_finite("reward", venv.rewards().iter().copied())?;
    for (i, s) in venv.statuses().iter().enumerate() {
        if s.is_done() {
            let last = &venv.final_observations()[i * od..(i + 1) * od];
            check_finite("observation", last.iter().map(|&x| x as f64))?;
        }
    }
    Ok(())
}

/// The loss of a minibatch, the sum of its terms' row sums, is finite (where the fault
/// hook's `"loss"` site is).
pub(crate) fn check_loss(terms: &[f64]) -> Result<()> {
    let mut total: f64 = terms.iter().sum();
    rlforge_core::fault::poison_f64("loss", &mut total);
    check_finite("loss", std::iter::once(total))
}

/// `Err(NonFinite)` naming `what` at the first non-finite value (the training loops name the
/// update: [`AgentsError::at_update`] makes it [`AgentsError::Diverged`]).
pub(crate) fn check_finite(what: &'static str, values: impl Iterator<Item = f64>) -> Result<()> {
    for v in values {
        if !v.is_finite() {
            return Err(AgentsError::Nn(rlforge_nn::NnError::NonFinite {
                what,
                value: v,
            }));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::PolicyConfig;
    use rlforge_core::testing::InfiniteEnv;
    use rlforge_core::wrappers::TimeLimit;
    use rlforge_core::{Env, SyncVectorEnv};

    #[test]
    fn truncated_rows_bootstrap_from_final_observation_value() {
        let envs: Vec<_> = (0..2)
            .map(|_| TimeLimit::new(InfiniteEnv::new(), 3).unwrap())
            .collect();
        let mut venv = SyncVectorEnv::new(envs, AutoresetMode::SameStep).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let e = InfiniteEnv::new();
        let mut policy = Policy::new(
            e.observation_space(),
            e.action_space(),
            &PolicyConfig::default(),
            &mut rng,
        )
        .unwrap();
        let norm = Normalizer::new(1, 2, false, false, 0.99);
        let mut c = Collector::new(&venv, 7, 1, norm).unwrap();
        c.reset(&mut venv, Some(1)).unwrap();
        c.collect(&mut venv, &mut policy, &mut rng).unwrap();
        let b = &c.buffer;
        let mut v0 = [0.0];
        policy.values(&[0.0], 1, &mut v0).unwrap();
        for t in 0..7 {
            for e in 0..2 {
                let i = t * 2 + e;
                let expect = if t % 3 == 2 {
                    Status::Truncated
                } else {
                    Status::Running
                };
                assert_eq!(b.statuses[i], expect, "row {i}");
                // Every observation is 0, so every bootstrap value is V(0).
                assert_eq!(b.next_values[i], v0[0]);
                assert_eq!(b.rewards[i], 1.0);
            }
        }
        assert_eq!(c.episode_returns, vec![3.0; 4]);
    }

    #[test]
    fn next_step_mode_is_rejected() {
        let envs = vec![TimeLimit::new(InfiniteEnv::new(), 3).unwrap()];
        let venv = SyncVectorEnv::new(envs, AutoresetMode::NextStep).unwrap();
        let err =
            Collector::new(&venv, 4, 1, Normalizer::new(1, 1, false, false, 0.9)).unwrap_err();
        assert!(err.to_string().contains("SameStep"), "{err}");
    }

    #[test]
    fn reward_normalisation_follows_the_discounted_return() {
        let mut n = Normalizer::new(1, 1, false, true, 0.5);
        let mut out = [0.0f32];
        let mut g = 0.0f64;
        let mut rms = RunningMeanStd::new(1);
        for (k, r) in [1.0, 2.0, -1.0].into_iter().enumerate() {
            let st = if k == 1 {
                Status::Terminated
            } else {
                Status::Running
            };
            n.observe_rewards(&[r], &[st], &mut out);
            g = g * 0.5 * if k == 1 { 0.0 } else { 1.0 } + r;
            rms.update_scalar(g);
            let expect = (r / (rms.var[0] + 1e-8).sqrt()) as f32;
            assert_eq!(out[0], expect.clamp(-10.0, 10.0));
        }
    }

    /// The values computed over the whole rollout at once are, bit for bit, those of the
    /// step-by-step `act` (both for separate networks and, computed step by step, for a
    /// shared trunk), and the actions and log-probabilities are unchanged.
    #[test]
    fn batched_rollout_values_equal_step_by_step_values() {
        use rlforge_nn::Architecture;
        for arch in [Architecture::Separate, Architecture::Shared] {
            let mut venv = crate::train::make_vector_env("CartPole-v1", None, 3, 1).unwrap();
            let mut rng = Rng::seed_from_u64(2);
            let cfg = PolicyConfig {
                architecture: arch,
                ..PolicyConfig::default()
            };
            let mut policy = Policy::new(
                venv.single_observation_space(),
                venv.single_action_space(),
                &cfg,
                &mut rng,
            )
            .unwrap();
            let norm = Normalizer::new(4, 3, false, false, 0.99);
            let mut c = Collector::new(venv.as_ref(), 50, 1, norm).unwrap();
            c.reset(venv.as_mut(), Some(3)).unwrap();
            let mut r = Rng::seed_from_u64(7);
            let r_before = r.clone();
            c.collect(venv.as_mut(), &mut policy, &mut r).unwrap();
            let b = &c.buffer;
            let mut r2 = r_before;
            let (mut a, mut lp, mut v) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 3]);
            for t in 0..50 {
                let rows = t * 3..t * 3 + 3;
                policy
                    .act(
                        &b.obs[t * 12..t * 12 + 12],
                        3,
                        false,
                        &mut r2,
                        &mut a,
                        &mut lp,
                        &mut v,
                    )
                    .unwrap();
                let bits = |x: &[f32]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&v), bits(&b.values[rows.clone()]), "{arch:?} step {t}");
                assert_eq!(
                    bits(&lp),
                    bits(&b.log_probs[rows.clone()]),
                    "{arch:?} step {t}"
                );
                assert_eq!(&a[..], &b.actions[rows], "{arch:?} step {t}");
            }
        }
    }
}
