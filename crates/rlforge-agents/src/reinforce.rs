//! REINFORCE (Williams 1992), the Monte Carlo policy gradient of the lecture:
//!
//! `∇θ J(θ) ≈ (1/N) Σ_i Σ_t ∇θ log πθ(a_{i,t} | s_{i,t}) (Ĝ_{i,t} − b)`
//!
//! estimated from batches of whole episodes, with
//!
//! * **returns** (`return_mode`): `"full"`, the whole trajectory's discounted return
//!   `G(τ) = Σ_t γ^t r_t` weighting every step (the lecture's first estimator), or
//!   `"reward_to_go"`, `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` ("causality: the policy at t'
//!   cannot affect the reward at t < t'"). Like Spinning Up's VPG and Sutton & Barto's
//!   practical REINFORCE, the `γ^t` factor of the exact discounted gradient is dropped.
//! * **baselines** (`baseline`), all unbiased (`E[∇ log p(τ) b] = 0`):
//!   - `"none"`: `b = 0`;
//!   - `"mean"`: the batch's average return (`full`: `b = (1/N) Σ_i G(τ_i)`, the lecture's
//!     choice; `reward_to_go`: the mean of `G_t` over every step of the batch);
//!   - `"optimal"`: the lecture's variance-minimising `b = E[g² r] / E[g²]`, **per
//!     parameter**: `b_j = Σ_i g_{ij}² G(τ_i) / Σ_i g_{ij}²` with `g_i = ∇θ log p(τ_i) =
//!     Σ_t ∇θ log π(a_{i,t} | s_{i,t})` the gradient of episode `i` (one backward pass per
//!     episode), which minimises the variance of every component `j` of the estimator
//!     separately. With `reward_to_go` the per-episode estimator is
//!     `h_i − b ⊙ g_i` (`h_i = Σ_t ∇ log π_{i,t} G_{i,t}`), whose variance is minimal at
//!     `b_j = E[g_j h_j] / E[g_j²]` (the same derivation; it reduces to the lecture's formula
//!     when `G_{i,t} = G(τ_i)`). Components whose `Σ_i g_{ij}² = 0` (e.g. the critic's
//!     weights) get `b_j = 0`;
//!   - `"optimal_scalar"`: one `b` for all parameters, `b = Σ_i g_i · h_i / Σ_i |g_i|²`
//!     (`= E[|g|² r] / E[|g|²]` for `full`), minimising the trace of the covariance;
//!   - `"value"`: a learned `V(s)`, the critic of the [`Policy`]'s `ActorCritic` network,
//!     fitted to the Monte Carlo returns `G_t` with loss `vf_coef · ½ mean((V(s_t) − G_t)²)`
//!     in the same Adam step; advantages `G_t − V(s_t)` (`reward_to_go`) or
//!     `G(τ) − V(s_0)` (`full`: the baseline must not depend on actions, and `V(s_0)` is the
//!     critic's estimate of `E[G(τ) | s_0]`).
//!
//!   The batch baselines (`mean`, `optimal*`) are computed from the same batch they are
//!   applied to (as in the lecture), which adds an `O(1/N)` bias; `N = episodes_per_update`.
//!
//! # Batches of whole episodes
//! An update's batch is exactly `episodes_per_update` complete episodes, collected from a
//! `SameStep` vector env of `num_envs` envs that are all reset (with a seed derived from the
//! run's seed and the update index) at the start of every update. Each env runs episodes
//! back to back while fewer than `episodes_per_update` episodes have been *started*; once
//! that many have started, an env whose episode ends idles (it is stepped with the others,
//! its transitions are discarded, and those steps count in `global_step`) until every
//! started episode has ended. Deciding which episodes enter the batch by their start, never
//! by their end, keeps every episode an unbiased draw of the current policy (taking "the
//! first N episodes to finish" would favour short episodes); resetting at each update keeps
//! every episode on-policy and the run deterministic and exactly resumable. With
//! `num_envs = 1` (the default) no step is discarded.
//!
//! # Truncation
//! With `baseline = "value"` and `handle_timeout_termination`, a truncated episode's return
//! is bootstrapped from the critic: `G_{T−1} = r_{T−1} + γ V(final observation)` (SB3 issue
//! #633); a terminated one is not. Without a learned critic there is nothing to bootstrap
//! from: the truncated episode's Monte Carlo return is its truncated sum (the tail is taken
//! as 0), which is biased low for the steps near the cut. On CartPole-v1 (truncated at 500)
//! this only lowers the returns of already-perfect episodes.
//!
//! # Update
//! One Adam step per batch on `L = −(1/M) Σ A log π − c_e mean(H) + c_v ½ mean((V − G)²)`
//! (`M` the batch's steps; `A` the advantages, optionally normalised to mean 0 and std 1 —
//! for the `optimal*` baselines only scaled by `1 / std(G)`, since centring would replace
//! the baseline by the mean), then optional global-norm clipping.
//!
//! # Defaults
//! `reward_to_go` with the learned baseline, γ = 0.99, one env, 8 episodes per update, Adam
//! with PyTorch's defaults (lr 1e-3, eps 1e-8), normalised advantages, `vf_coef` 0.5, no
//! entropy bonus, no gradient clipping, 64-64 tanh separate networks (CleanRL / SB3 init).
//! These follow Spinning Up's VPG (`vpg.py`: reward-to-go, a learned value baseline,
//! normalised advantages, γ 0.99, Adam), with a pure Monte Carlo critic target (λ = 1)
//! trained in the same Adam step as the policy (A2C-style `vf_coef`) instead of VPG's 80
//! separate value iterations. Measured on CartPole-v1 (`tests/reinforce.rs`,
//! `measure_reinforce_cartpole_5_seeds`): the mean of the last 100 training episodes
//! reaches 475 in 5 of 5 seeds, after 238k–393k steps.
//!
//! A collection that needs more than `max(total_timesteps, 10^6)` env steps for one batch
//! (an env whose episodes never end) is an error, not a hang.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use rlforge_core::{Rng, Status, VectorEnv};
use rlforge_nn::Parameters;
use rlforge_nn::optim::{Adam, AdamConfig, AnyOptimizer, Optimizer};

use crate::algo::Algorithm;
use crate::config::{Common, check_common, set_field};
use crate::error::{AgentsError, Result, invalid};
use crate::gae::explained_variance;
use crate::policy::{Policy, PolicyConfig};
use crate::rollout::{Normalizer, check_finite, check_loss};
use crate::train::{
    Control, Learner, Limit, RunOptions, TrainResult, UpdateMetrics, clip_and_step, setup,
};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// Which return weights each step's `∇ log π`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnMode {
    /// `G(τ) = Σ_t γ^t r_t` for every step of the episode.
    Full,
    /// `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}`.
    RewardToGo,
}

/// The baseline subtracted from the returns (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    /// No baseline.
    None,
    /// The batch-mean return.
    Mean,
    /// The variance-optimal baseline, one value per parameter.
    Optimal,
    /// The variance-optimal baseline, one scalar for all parameters.
    OptimalScalar,
    /// A learned `V(s)` (the policy's critic).
    Value,
}

/// REINFORCE hyperparameters (defaults in the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReinforceConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// Total env steps (all envs, idle steps included); the last update may overrun it.
    pub total_timesteps: u64,
    /// Parallel envs.
    pub num_envs: usize,
    /// Complete episodes per update.
    pub episodes_per_update: usize,
    /// Adam learning rate (at the start, if annealed).
    pub learning_rate: f64,
    /// Anneal the learning rate linearly towards 0 with the fraction of steps taken.
    pub anneal_lr: bool,
    /// Adam epsilon (PyTorch's default 1e-8).
    pub adam_eps: f64,
    /// Discount factor.
    pub gamma: f64,
    /// `"full"` or `"reward_to_go"`.
    pub return_mode: ReturnMode,
    /// `"none"`, `"mean"`, `"optimal"`, `"optimal_scalar"` or `"value"`.
    pub baseline: Baseline,
    /// Value loss coefficient (used with `baseline = "value"`).
    pub vf_coef: f64,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Global gradient-norm limit, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f64>,
    /// Normalise the advantages over the batch (see the module docs).
    pub normalize_advantage: bool,
    /// Normalise observations with running statistics (clipped to ±10).
    pub normalize_observation: bool,
    /// Bootstrap truncated episodes from `V(final obs)` (with `baseline = "value"`).
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Checkpoint boundary every this many updates (0: never).
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary (overwritten), if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape.
    pub policy: PolicyConfig,
}

impl Default for ReinforceConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            total_timesteps: 1_000_000,
            num_envs: 1,
            episodes_per_update: 8,
            learning_rate: 1e-3,
            anneal_lr: false,
            adam_eps: 1e-8,
            gamma: 0.99,
            return_mode: ReturnMode::RewardToGo,
            baseline: Baseline::Value,
            vf_coef: 0.5,
            ent_coef: 0.0,
            max_grad_norm: None,
            normalize_advantage: true,
            normalize_observation: false,
            handle_timeout_termination: true,
            env_threads: 1,
            checkpoint_every: 0,
            checkpoint_path: None,
            policy: PolicyConfig::default(),
        }
    }
}

impl ReinforceConfig {
    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field; run before any work.
    pub fn validate(&self) -> Result<()> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("num_envs", self.num_envs as u64),
                ("episodes_per_update", self.episodes_per_update as u64),
                ("total_timesteps", self.total_timesteps),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            max_grad_norm: self.max_grad_norm,
            adam_eps: Some(self.adam_eps),
        })?;
        if self.normalize_advantage && self.baseline == Baseline::None {
            return Err(invalid(
                "normalize_advantage",
                true,
                "false with baseline = \"none\" (centring the returns is the mean baseline: use baseline = \"mean\")",
            ));
        }
        if self.normalize_advantage
            && self.episodes_per_update == 1
            && self.return_mode == ReturnMode::Full
        {
            return Err(invalid(
                "episodes_per_update",
                1,
                "at least 2 with normalize_advantage and return_mode = \"full\" (one return has no spread)",
            ));
        }
        self.policy.validate()
    }

    /// Whether truncated episodes bootstrap from the critic.
    fn bootstraps(&self) -> bool {
        self.handle_timeout_termination && self.baseline == Baseline::Value
    }
}

// ---------------------------------------------------------------------------------------
// Episodes
// ---------------------------------------------------------------------------------------

/// The whole episodes of one update, concatenated (episode `i` is rows
/// `starts[i]..starts[i + 1]`), in the order they ended (step, then env index).
#[derive(Clone, Debug, Default)]
pub struct EpisodeBatch {
    /// Values per observation.
    pub obs_dim: usize,
    /// Values per stored action.
    pub action_dim: usize,
    /// Observations the actions were taken in (normalised if enabled), `[rows * obs_dim]`.
    pub obs: Vec<f32>,
    /// Actions, `[rows * action_dim]`.
    pub actions: Vec<f32>,
    /// Raw rewards.
    pub rewards: Vec<f64>,
    /// Row offsets of the episodes (`episodes + 1` entries, starting at 0).
    pub starts: Vec<usize>,
    /// How each episode ended (`Terminated` or `Truncated`).
    pub ends: Vec<Status>,
    /// The value bootstrapped after each episode's last step: `V(final obs)` for truncated
    /// episodes when bootstrapping, else 0.
    pub tail_values: Vec<f64>,
}

impl EpisodeBatch {
    /// Number of episodes.
    pub fn episodes(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// Number of steps (rows).
    pub fn rows(&self) -> usize {
        self.rewards.len()
    }

    fn clear(&mut self, obs_dim: usize, action_dim: usize) {
        self.obs_dim = obs_dim;
        self.action_dim = action_dim;
        self.obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.starts.clear();
        self.starts.push(0);
        self.ends.clear();
        self.tail_values.clear();
    }

    /// Writes the discounted rewards-to-go `G_t` of every row into `out` (resized):
    /// `G_t = r_t + γ G_{t+1}` within an episode, `G_{T−1} = r_{T−1} + γ tail`.
    pub fn rewards_to_go(&self, gamma: f64, out: &mut Vec<f64>) {
        out.resize(self.rows(), 0.0);
        for i in 0..self.episodes() {
            let mut g = self.tail_values[i];
            for t in (self.starts[i]..self.starts[i + 1]).rev() {
                g = self.rewards[t] + gamma * g;
                out[t] = g;
            }
        }
    }
}

/// Collects [`EpisodeBatch`]es of whole episodes from a `SameStep` vector env.
#[derive(Clone, Debug)]
pub struct EpisodeCollector {
    /// The latest batch.
    pub batch: EpisodeBatch,
    /// The normalisation state.
    pub normalizer: Normalizer,
    /// Returns of the batch's episodes (raw rewards), in batch order.
    pub episode_returns: Vec<f64>,
    /// Lengths of the batch's episodes.
    pub episode_lengths: Vec<u64>,
    /// Bootstrap truncated episodes from `V(final obs)`.
    pub handle_timeout_termination: bool,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    staged_obs: Vec<Vec<f32>>,
    staged_actions: Vec<Vec<f32>>,
    staged_rewards: Vec<Vec<f64>>,
    final_normed: Vec<f32>,
}

impl EpisodeCollector {
    /// A collector for `venv` (which must be in `SameStep` mode).
    pub fn new(venv: &dyn VectorEnv, action_dim: usize, normalizer: Normalizer) -> Result<Self> {
        if venv.autoreset_mode() != rlforge_core::AutoresetMode::SameStep {
            return Err(invalid(
                "vector env autoreset mode",
                format!("{:?}", venv.autoreset_mode()),
                "SameStep (episodes end and restart in the same step)",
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
            batch: EpisodeBatch {
                obs_dim: od,
                action_dim,
                ..EpisodeBatch::default()
            },
            normalizer,
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
            handle_timeout_termination: false,
            next_obs: vec![0.0; n * od],
            actions: vec![0.0; n * action_dim],
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            staged_obs: vec![Vec::new(); n],
            staged_actions: vec![Vec::new(); n],
            staged_rewards: vec![Vec::new(); n],
            final_normed: vec![0.0; od],
        })
    }

    /// Resets the envs (env `i` with `seed + i`) and takes their first observations.
    pub fn reset(&mut self, venv: &mut dyn VectorEnv, seed: u64) -> Result<()> {
        venv.reset(Some(seed))?;
        self.normalizer
            .observe_obs(venv.observations(), &mut self.next_obs);
        for e in 0..venv.num_envs() {
            self.staged_obs[e].clear();
            self.staged_actions[e].clear();
            self.staged_rewards[e].clear();
        }
        Ok(())
    }

    /// Runs the envs (freshly [`reset`](Self::reset)) until `episodes` episodes have
    /// started and ended (see the module docs), sampling actions with `rng`. Returns the
    /// number of env steps taken (all envs). Fails if more than `max_steps` steps pass.
    pub fn collect(
        &mut self,
        venv: &mut dyn VectorEnv,
        policy: &mut Policy,
        rng: &mut Rng,
        episodes: usize,
        max_steps: u64,
    ) -> Result<u64> {
        let (n, od) = (venv.num_envs(), venv.obs_dim());
        let ad = self.batch.action_dim;
        self.batch.clear(od, ad);
        self.episode_returns.clear();
        self.episode_lengths.clear();
        // Env e runs a counted episode iff active[e].
        let mut active: Vec<bool> = (0..n).map(|e| e < episodes).collect();
        let mut started = n.min(episodes);
        let mut ended = 0usize;
        let mut steps = 0u64;
        while ended < episodes {
            if steps >= max_steps {
                return Err(invalid(
                    "env",
                    format!("{ended} of {episodes} episodes ended after {steps} steps"),
                    "episodes that end (wrap the env in a TimeLimit)",
                ));
            }
            policy.act(
                &self.next_obs,
                n,
                false,
                rng,
                &mut self.actions,
                &mut self.log_probs,
                &mut self.values,
            )?;
            let env_actions = policy.env_actions(&self.actions);
            venv.step(env_actions)?;
            crate::rollout::check_step(venv)?;
            steps += n as u64;
            for e in 0..n {
                if !active[e] {
                    continue;
                }
                self.staged_obs[e].extend_from_slice(&self.next_obs[e * od..(e + 1) * od]);
                self.staged_actions[e].extend_from_slice(&self.actions[e * ad..(e + 1) * ad]);
                self.staged_rewards[e].push(venv.rewards()[e]);
                let status = venv.statuses()[e];
                if !status.is_done() {
                    continue;
                }
                // The episode ends: bootstrap a truncation from V(final obs) if asked.
                let mut tail = 0.0f64;
                let mut end = status;
                if status.is_truncated() {
                    if self.handle_timeout_termination {
                        self.normalizer.normalize_obs(
                            &venv.final_observations()[e * od..(e + 1) * od],
                            &mut self.final_normed,
                        );
                        let mut v = [0.0f32];
                        policy.values(&self.final_normed, 1, &mut v)?;
                        tail = v[0] as f64;
                    } else {
                        // Stored as a termination: the tail is 0 (biased, see the docs).
                        end = Status::Terminated;
                    }
                }
                let b = &mut self.batch;
                b.obs.append(&mut self.staged_obs[e]);
                b.actions.append(&mut self.staged_actions[e]);
                b.rewards.append(&mut self.staged_rewards[e]);
                b.starts.push(b.rewards.len());
                b.ends.push(end);
                b.tail_values.push(tail);
                self.episode_returns.push(venv.episode_returns()[e]);
                self.episode_lengths.push(venv.episode_lengths()[e]);
                ended += 1;
                if started < episodes {
                    started += 1;
                } else {
                    active[e] = false;
                }
            }
            self.normalizer
                .observe_obs(venv.observations(), &mut self.next_obs);
        }
        Ok(steps)
    }
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// REINFORCE behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct Reinforce;

impl Algorithm for Reinforce {
    type Config = ReinforceConfig;
    const NAME: &'static str = "reinforce";
    const DESCRIPTION: &'static str = "REINFORCE: Monte Carlo policy gradient with a baseline";

    fn validate(config: &ReinforceConfig) -> Result<()> {
        config.validate()
    }

    /// Updates are whole episodes: the figure is an estimate (100-step episodes) used only
    /// to space checkpoints and to round the progress bar.
    fn steps_per_update(config: &ReinforceConfig) -> u64 {
        (config.episodes_per_update * 100) as u64
    }

    /// Trains from `config` and `seed` with the run options (callback, env factory,
    /// resume point).
    fn train_with(
        config: &ReinforceConfig,
        seed: u64,
        opts: RunOptions<'_>,
    ) -> Result<TrainResult> {
        config.validate()?;
        let limit = Limit::Steps(config.total_timesteps);
        let (mut venv, mut policy, mut rng, mut run) =
            setup::<Reinforce>(config, limit, seed, opts)?;
        let adam = AdamConfig {
            lr: config.learning_rate,
            eps: config.adam_eps,
            ..AdamConfig::default()
        };
        let mut optimizer = AnyOptimizer::Adam(Adam::new(adam, policy.net().num_params())?);
        let (n, obs_dim) = (venv.num_envs(), venv.obs_dim());
        let normalizer = Normalizer::new(
            obs_dim,
            n,
            config.normalize_observation,
            false,
            config.gamma,
        );
        let mut collector = EpisodeCollector::new(venv.as_ref(), policy.action_dim(), normalizer)?;
        collector.handle_timeout_termination = config.bootstraps();
        if let Some(s) = run.resume::<ReinforceConfig>(&mut policy)? {
            (optimizer, rng, collector.normalizer) = (s.optimizer, s.rng, s.normalizer);
        }
        let mut reset_seed = run.reset_seed();
        let mut scratch = Scratch::default();

        while run.next_update() {
            let lr = run.annealed(config.learning_rate, config.anneal_lr);
            optimizer.set_lr(lr);

            // Rollout: whole episodes from freshly reset envs.
            collector.reset(venv.as_mut(), reset_seed)?;
            run.global_step += collector
                .collect(
                    venv.as_mut(),
                    &mut policy,
                    &mut rng,
                    config.episodes_per_update,
                    config.total_timesteps.max(1_000_000),
                )
                .map_err(|e| e.at_update(run.update))?;

            // Returns, baseline, loss and gradient.
            let at = |e: AgentsError| e.at_update(run.update);
            let out = reinforce_gradient(&mut policy, &collector.batch, config, &mut scratch)
                .map_err(at)?;
            check_loss(&[out.policy_loss, out.value_loss, out.entropy]).map_err(at)?;

            // Update: one clipped step.
            let max_norm = config.max_grad_norm.map(|m| m as f32);
            let norm = clip_and_step(&mut policy, &mut optimizer, max_norm).map_err(at)?;

            // Logging.
            let m = UpdateMetrics {
                episode_returns: collector.episode_returns.clone(),
                episode_lengths: collector.episode_lengths.clone(),
                policy_loss: out.policy_loss,
                value_loss: out.value_loss,
                entropy: out.entropy,
                explained_variance: out.explained_variance,
                learning_rate: lr,
                grad_norm: norm as f64,
                ..run.metrics()
            };
            let learner = Learner {
                policy: &policy,
                rng: &rng,
                optimizer: &optimizer,
                normalizer: &collector.normalizer,
            };
            // Every update starts from fresh episodes (see the module docs), seeded as the
            // boundary would seed them, so a resumed run sees the same envs.
            reset_seed = run
                .checkpoint(&m, config, learner)?
                .unwrap_or_else(|| run.boundary_seed());
            if run.notify(m, &policy, &collector.normalizer)? == Control::Stop {
                break;
            }
        }
        run.finish(policy, collector.normalizer)
    }
}

crate::run_config!(ReinforceConfig, envs);

// ---------------------------------------------------------------------------------------
// The gradient
// ---------------------------------------------------------------------------------------

/// Reused buffers of [`reinforce_gradient`].
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    g: Vec<f64>,
    weights: Vec<f64>,
    adv: Vec<f32>,
    logp: Vec<f32>,
    ent: Vec<f32>,
    v: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_v: Vec<f32>,
    ones: Vec<f32>,
    ep_w: Vec<f32>,
    sum_h: Vec<f64>,
    sum_g: Vec<f64>,
    sum_gg: Vec<f64>,
    sum_gh: Vec<f64>,
    g_i: Vec<f32>,
    rest: Vec<f32>,
    /// The baseline of the latest `optimal*` gradient, one value per parameter (for
    /// `optimal_scalar` all equal); empty for the other baselines.
    pub baseline: Vec<f64>,
}

/// Losses and statistics of one REINFORCE gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReinforceLosses {
    /// `−(1/M) Σ A log π` (for the `optimal*` baselines, with `A` the unbaselined return).
    pub policy_loss: f64,
    /// `½ mean((V − G_t)²)` (reported whatever the baseline).
    pub value_loss: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// Explained variance of `V(s_t)` against `G_t`.
    pub explained_variance: f64,
}

/// Computes the returns, the baseline and the gradient of the REINFORCE loss (see the
/// module docs) for `batch`, collected with the current parameters; the gradient is left in
/// the network (zeroed first), not clipped, with no optimizer step.
pub fn reinforce_gradient(
    policy: &mut Policy,
    batch: &EpisodeBatch,
    config: &ReinforceConfig,
    s: &mut Scratch,
) -> Result<ReinforceLosses> {
    let (m, n_ep) = (batch.rows(), batch.episodes());
    if m == 0 {
        return Err(invalid("episode batch", "0 rows", "at least one step"));
    }
    let gamma = config.gamma;
    batch.rewards_to_go(gamma, &mut s.g);
    let z = |v: &mut Vec<f32>| {
        v.clear();
        v.resize(m, 0.0);
    };
    for v in [
        &mut s.logp,
        &mut s.ent,
        &mut s.v,
        &mut s.d_logp,
        &mut s.d_ent,
        &mut s.d_v,
        &mut s.adv,
    ] {
        z(v);
    }
    // The weight of each step: G_t or G(τ) = G_0 of its episode.
    s.weights.clear();
    s.weights.extend_from_slice(&s.g);
    if config.return_mode == ReturnMode::Full {
        for i in 0..n_ep {
            let g0 = s.g[batch.starts[i]];
            s.weights[batch.starts[i]..batch.starts[i + 1]].fill(g0);
        }
    }
    policy.net_mut().zero_grad();
    policy.evaluate_actions(
        &batch.obs,
        &batch.actions,
        m,
        &mut s.logp,
        &mut s.ent,
        &mut s.v,
    )?;
    let inv_m = 1.0 / m as f64;
    let mut targets: Vec<f32> = s.g.iter().map(|&g| g as f32).collect();
    rlforge_core::fault::poison("value target", &mut targets);
    check_finite("value target", targets.iter().map(|&x| x as f64))?;
    let value_loss =
        s.v.iter()
            .zip(&targets)
            .map(|(&v, &g)| 0.5 * ((v - g) as f64).powi(2))
            .sum::<f64>()
            * inv_m;
    let entropy = s.ent.iter().map(|&h| h as f64).sum::<f64>() * inv_m;
    let ev = explained_variance(&s.v, &targets);
    let (ent_coef, vf_coef) = (config.ent_coef as f32, config.vf_coef as f32);
    let inv_mf = inv_m as f32;
    s.d_ent.fill(-ent_coef * inv_mf);
    if config.baseline == Baseline::Value {
        for i in 0..m {
            s.d_v[i] = vf_coef * (s.v[i] - targets[i]) * inv_mf;
        }
    }

    match config.baseline {
        Baseline::None | Baseline::Mean | Baseline::Value => {
            s.baseline.clear();
            // Advantages.
            match config.baseline {
                Baseline::None => {
                    for i in 0..m {
                        s.adv[i] = s.weights[i] as f32;
                    }
                }
                Baseline::Mean => {
                    let b = match config.return_mode {
                        ReturnMode::Full => {
                            (0..n_ep).map(|i| s.g[batch.starts[i]]).sum::<f64>() / n_ep as f64
                        }
                        ReturnMode::RewardToGo => s.g.iter().sum::<f64>() * inv_m,
                    };
                    for i in 0..m {
                        s.adv[i] = (s.weights[i] - b) as f32;
                    }
                }
                _ => {
                    for i in 0..n_ep {
                        let v0 = s.v[batch.starts[i]] as f64;
                        for t in batch.starts[i]..batch.starts[i + 1] {
                            let b = match config.return_mode {
                                ReturnMode::Full => v0,
                                ReturnMode::RewardToGo => s.v[t] as f64,
                            };
                            s.adv[t] = (s.weights[t] - b) as f32;
                        }
                    }
                }
            }
            if config.normalize_advantage {
                crate::gae::normalize(&mut s.adv);
            }
            rlforge_core::fault::poison("advantage", &mut s.adv);
            check_finite("advantage", s.adv.iter().map(|&x| x as f64))?;
            let mut pl = 0.0f64;
            for i in 0..m {
                pl -= (s.adv[i] * s.logp[i]) as f64;
                s.d_logp[i] = -s.adv[i] * inv_mf;
            }
            policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
            Ok(ReinforceLosses {
                policy_loss: pl * inv_m,
                value_loss,
                entropy,
                explained_variance: ev,
            })
        }
        Baseline::Optimal | Baseline::OptimalScalar => {
            // Scale-only normalisation: centring is the baseline's job.
            if config.normalize_advantage {
                let mean = s.weights.iter().sum::<f64>() * inv_m;
                let var = s.weights.iter().map(|w| (w - mean).powi(2)).sum::<f64>()
                    / (m.max(2) - 1) as f64;
                let scale = 1.0 / (var.sqrt() + 1e-8);
                for w in &mut s.weights {
                    *w *= scale;
                }
            }
            let pl = -(0..m).map(|i| s.weights[i] * s.logp[i] as f64).sum::<f64>() * inv_m;
            // The entropy and value parts of the gradient first (one pass over the batch).
            let need_rest = config.ent_coef > 0.0;
            let np = policy.net().num_params();
            s.rest.clear();
            if need_rest {
                s.d_logp.fill(0.0);
                policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
                s.rest.extend_from_slice(policy.net().grads());
            }
            // Per-episode gradients g_i = Σ_t ∇ log π and h_i = Σ_t ∇ log π G_t.
            for v in [&mut s.sum_h, &mut s.sum_g, &mut s.sum_gg, &mut s.sum_gh] {
                v.clear();
                v.resize(np, 0.0);
            }
            let (mut sc_gg, mut sc_gh) = (0.0f64, 0.0f64);
            let full = config.return_mode == ReturnMode::Full;
            for i in 0..n_ep {
                let (lo, hi) = (batch.starts[i], batch.starts[i + 1]);
                let t = hi - lo;
                let (od, ad) = (batch.obs_dim, batch.action_dim);
                policy.evaluate_actions(
                    &batch.obs[lo * od..hi * od],
                    &batch.actions[lo * ad..hi * ad],
                    t,
                    &mut s.logp[..t],
                    &mut s.ent[..t],
                    &mut s.v[..t],
                )?;
                s.ones.clear();
                s.ones.resize(t, 1.0);
                s.ep_w.clear();
                s.ep_w.resize(t, 0.0);
                policy.net_mut().zero_grad();
                policy.backward(&s.ones, &s.ep_w, &s.ep_w)?;
                s.g_i.clear();
                s.g_i.extend_from_slice(policy.net().grads());
                if full {
                    let r = s.weights[lo];
                    for j in 0..np {
                        let g = s.g_i[j] as f64;
                        let h = g * r;
                        s.sum_g[j] += g;
                        s.sum_h[j] += h;
                        s.sum_gg[j] += g * g;
                        s.sum_gh[j] += g * h;
                        sc_gg += g * g;
                        sc_gh += g * h;
                    }
                } else {
                    for k in 0..t {
                        s.ep_w[k] = s.weights[lo + k] as f32;
                    }
                    let zeros = vec![0.0f32; t];
                    policy.net_mut().zero_grad();
                    policy.backward(&s.ep_w, &zeros, &zeros)?;
                    let hs = policy.net().grads();
                    for j in 0..np {
                        let (g, h) = (s.g_i[j] as f64, hs[j] as f64);
                        s.sum_g[j] += g;
                        s.sum_h[j] += h;
                        s.sum_gg[j] += g * g;
                        s.sum_gh[j] += g * h;
                        sc_gg += g * g;
                        sc_gh += g * h;
                    }
                }
            }
            // The baseline and the gradient of the loss, −(1/M) Σ_i (h_i − b ⊙ g_i).
            s.baseline.clear();
            let scalar = if sc_gg > 0.0 { sc_gh / sc_gg } else { 0.0 };
            for j in 0..np {
                let b = if config.baseline == Baseline::OptimalScalar {
                    scalar
                } else if s.sum_gg[j] > 0.0 {
                    s.sum_gh[j] / s.sum_gg[j]
                } else {
                    0.0
                };
                s.baseline.push(b);
            }
            let grads = policy.net_mut().grads_mut();
            for j in 0..np {
                let pg = (s.sum_h[j] - s.baseline[j] * s.sum_g[j]) * inv_m;
                grads[j] = if need_rest { s.rest[j] } else { 0.0 } - pg as f32;
            }
            Ok(ReinforceLosses {
                policy_loss: pl,
                value_loss,
                entropy,
                explained_variance: ev,
            })
        }
    }
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_core::testing::InfiniteEnv;
    use rlforge_core::wrappers::TimeLimit;
    use rlforge_core::{Env, Space, SyncVectorEnv};

    /// A 3-action policy on 3-dimensional observations with non-uniform outputs, and a
    /// batch of three episodes (lengths 2, 3, 1; the second truncated with tail 0.7).
    fn fixture() -> (Policy, EpisodeBatch) {
        let obs_space = Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        let act = Space::discrete(3).unwrap();
        let cfg = PolicyConfig {
            hidden: vec![6],
            ..PolicyConfig::default()
        };
        let mut p = Policy::new(&obs_space, &act, &cfg, &mut Rng::seed_from_u64(4)).unwrap();
        for x in p.net_mut().params_mut() {
            *x *= 3.0;
        }
        let rows = 6;
        let batch = EpisodeBatch {
            obs_dim: 3,
            action_dim: 1,
            obs: (0..rows * 3).map(|k| (k as f32 * 0.7).sin()).collect(),
            actions: (0..rows).map(|i| (i % 3) as f32).collect(),
            rewards: vec![1.0, -0.5, 2.0, 0.25, 1.5, -1.0],
            starts: vec![0, 2, 5, 6],
            ends: vec![Status::Terminated, Status::Truncated, Status::Terminated],
            tail_values: vec![0.0, 0.7, 0.0],
        };
        (p, batch)
    }

    fn log_probs(p: &mut Policy, b: &EpisodeBatch) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let m = b.rows();
        let (mut lp, mut h, mut v) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        p.evaluate_actions(&b.obs, &b.actions, m, &mut lp, &mut h, &mut v)
            .unwrap();
        let f = |x: Vec<f32>| x.into_iter().map(f64::from).collect::<Vec<_>>();
        (f(lp), f(h), f(v))
    }

    /// Central finite difference of `f` in parameter `k`.
    fn fd(p: &mut Policy, k: usize, f: &dyn Fn(&mut Policy) -> f64) -> f64 {
        let h = 1e-3f32;
        let orig = p.net().params()[k];
        p.net_mut().params_mut()[k] = orig + h;
        let up = f(p);
        p.net_mut().params_mut()[k] = orig - h;
        let down = f(p);
        p.net_mut().params_mut()[k] = orig;
        (up - down) / (2.0 * h as f64)
    }

    #[test]
    fn rewards_to_go_are_discounted_sums_with_the_tail() {
        let (_, b) = fixture();
        let mut g = Vec::new();
        b.rewards_to_go(0.9, &mut g);
        let expect = [
            1.0 - 0.9 * 0.5,
            -0.5,
            2.0 + 0.9 * 0.25 + 0.81 * 1.5 + 0.729 * 0.7,
            0.25 + 0.9 * 1.5 + 0.81 * 0.7,
            1.5 + 0.9 * 0.7,
            -1.0,
        ];
        for (a, e) in g.iter().zip(expect) {
            assert!((a - e).abs() < 1e-12, "{g:?}");
        }
    }

    /// For `none`, `mean` and `value`, the gradient is that of
    /// `−(1/M) Σ A log π − c_e mean(H) + c_v ½ mean((V − G)²)` with the advantages held
    /// fixed, rebuilt here from their definitions.
    #[test]
    fn baseline_gradients_match_finite_differences_of_the_loss() {
        let gamma = 0.9;
        for (baseline, mode, norm) in [
            (Baseline::None, ReturnMode::Full, false),
            (Baseline::Mean, ReturnMode::Full, true),
            (Baseline::Mean, ReturnMode::RewardToGo, false),
            (Baseline::Value, ReturnMode::RewardToGo, true),
            (Baseline::Value, ReturnMode::Full, false),
        ] {
            let (mut p, b) = fixture();
            let config = ReinforceConfig {
                gamma,
                baseline,
                return_mode: mode,
                normalize_advantage: norm,
                ent_coef: 0.05,
                vf_coef: 0.7,
                ..ReinforceConfig::default()
            };
            let mut s = Scratch::default();
            reinforce_gradient(&mut p, &b, &config, &mut s).unwrap();
            let grads = p.net().grads().to_vec();
            // Advantages from the definitions.
            let mut g = Vec::new();
            b.rewards_to_go(gamma, &mut g);
            let (_, _, v0) = log_probs(&mut p, &b);
            let m = b.rows();
            let ep = |t: usize| (0..b.episodes()).find(|&i| b.starts[i + 1] > t).unwrap();
            let w: Vec<f64> = (0..m)
                .map(|t| match mode {
                    ReturnMode::Full => g[b.starts[ep(t)]],
                    ReturnMode::RewardToGo => g[t],
                })
                .collect();
            let mut adv: Vec<f64> = match baseline {
                Baseline::None => w.clone(),
                Baseline::Mean => {
                    let mean = match mode {
                        ReturnMode::Full => (0..3).map(|i| g[b.starts[i]]).sum::<f64>() / 3.0,
                        ReturnMode::RewardToGo => g.iter().sum::<f64>() / m as f64,
                    };
                    w.iter().map(|x| x - mean).collect()
                }
                _ => (0..m)
                    .map(|t| match mode {
                        ReturnMode::Full => w[t] - v0[b.starts[ep(t)]],
                        ReturnMode::RewardToGo => w[t] - v0[t],
                    })
                    .collect(),
            };
            if norm {
                let mean = adv.iter().sum::<f64>() / m as f64;
                let sd =
                    (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1) as f64).sqrt();
                for a in &mut adv {
                    *a = (*a - mean) / (sd + 1e-8);
                }
            }
            let value_on = baseline == Baseline::Value;
            let loss = |p: &mut Policy| {
                let (lp, h, v) = log_probs(p, &b);
                (0..m)
                    .map(|t| {
                        -adv[t] * lp[t] - 0.05 * h[t]
                            + if value_on {
                                0.7 * 0.5 * (v[t] - g[t]).powi(2)
                            } else {
                                0.0
                            }
                    })
                    .sum::<f64>()
                    / m as f64
            };
            for k in (0..grads.len()).step_by(2) {
                let d = fd(&mut p, k, &loss);
                assert!(
                    (d - grads[k] as f64).abs() < 2e-3 + 1e-2 * d.abs(),
                    "{baseline:?} {mode:?} param {k}: fd {d} vs {}",
                    grads[k]
                );
            }
        }
    }

    /// The per-parameter baseline `b_j = Σ_i g_ij h_ij / Σ_i g_ij²` from per-episode
    /// gradients `g_i = ∇ Σ_t log π`, `h_i = ∇ Σ_t G_t log π`, all taken here by finite
    /// differences, and the gradient `−(1/M) Σ_i (h_i − b ⊙ g_i) − c_e ∇ mean(H)`.
    #[test]
    fn optimal_baseline_gradient_matches_finite_differences() {
        let gamma = 0.9;
        for (baseline, mode) in [
            (Baseline::Optimal, ReturnMode::Full),
            (Baseline::Optimal, ReturnMode::RewardToGo),
            (Baseline::OptimalScalar, ReturnMode::RewardToGo),
        ] {
            let (mut p, b) = fixture();
            let config = ReinforceConfig {
                gamma,
                baseline,
                return_mode: mode,
                normalize_advantage: false,
                ent_coef: 0.05,
                ..ReinforceConfig::default()
            };
            let mut s = Scratch::default();
            reinforce_gradient(&mut p, &b, &config, &mut s).unwrap();
            let grads = p.net().grads().to_vec();
            let np = grads.len();
            let mut g = Vec::new();
            b.rewards_to_go(gamma, &mut g);
            let m = b.rows();
            let n_ep = b.episodes();
            let w = |t: usize, i: usize| match mode {
                ReturnMode::Full => g[b.starts[i]],
                ReturnMode::RewardToGo => g[t],
            };
            // Per-episode gradients by finite differences.
            let mut gi = vec![vec![0.0; np]; n_ep];
            let mut hi = vec![vec![0.0; np]; n_ep];
            let mut ent = vec![0.0; np];
            for k in 0..np {
                for i in 0..n_ep {
                    let (lo, up) = (b.starts[i], b.starts[i + 1]);
                    gi[i][k] = fd(&mut p, k, &|p| log_probs(p, &b).0[lo..up].iter().sum());
                    hi[i][k] = fd(&mut p, k, &|p| {
                        let lp = log_probs(p, &b).0;
                        (lo..up).map(|t| w(t, i) * lp[t]).sum()
                    });
                }
                ent[k] = fd(&mut p, k, &|p| {
                    -0.05 * log_probs(p, &b).1.iter().sum::<f64>() / m as f64
                });
            }
            let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
            let scalar = (0..n_ep).map(|i| dot(&gi[i], &hi[i])).sum::<f64>()
                / (0..n_ep).map(|i| dot(&gi[i], &gi[i])).sum::<f64>();
            for k in 0..np {
                let gg: f64 = (0..n_ep).map(|i| gi[i][k] * gi[i][k]).sum();
                let gh: f64 = (0..n_ep).map(|i| gi[i][k] * hi[i][k]).sum();
                let bk = match baseline {
                    Baseline::OptimalScalar => scalar,
                    _ if gg > 1e-12 => gh / gg,
                    _ => 0.0,
                };
                if gg > 1e-2 {
                    assert!(
                        (bk - s.baseline[k]).abs() < 1e-2 * (1.0 + bk.abs()),
                        "{baseline:?} {mode:?} b[{k}] (gg {gg}): fd {bk} vs {}",
                        s.baseline[k]
                    );
                }
                let pg: f64 = (0..n_ep).map(|i| hi[i][k] - bk * gi[i][k]).sum::<f64>() / m as f64;
                let expect = ent[k] - pg;
                assert!(
                    (expect - grads[k] as f64).abs() < 2e-3 + 1e-2 * expect.abs(),
                    "{baseline:?} {mode:?} param {k}: fd {expect} vs {}",
                    grads[k]
                );
            }
        }
    }

    /// Two envs under TimeLimit(3), three episodes per batch: both envs run an episode,
    /// then only env 0 starts the third while env 1 idles; 6 steps of 2 envs, 9 rows, each
    /// episode truncated and bootstrapped from V(final obs) = V(0).
    #[test]
    fn collector_counts_episodes_by_their_start_and_idles_the_rest() {
        let envs: Vec<_> = (0..2)
            .map(|_| TimeLimit::new(InfiniteEnv::new(), 3).unwrap())
            .collect();
        let mut venv = SyncVectorEnv::new(envs, rlforge_core::AutoresetMode::SameStep).unwrap();
        let e = InfiniteEnv::new();
        let mut rng = Rng::seed_from_u64(0);
        let mut policy = Policy::new(
            e.observation_space(),
            e.action_space(),
            &PolicyConfig::default(),
            &mut rng,
        )
        .unwrap();
        let norm = Normalizer::new(1, 2, false, false, 0.99);
        let mut c = EpisodeCollector::new(&venv, 1, norm).unwrap();
        c.handle_timeout_termination = true;
        c.reset(&mut venv, 3).unwrap();
        let steps = c
            .collect(&mut venv, &mut policy, &mut rng, 3, 1000)
            .unwrap();
        assert_eq!(steps, 12);
        let b = &c.batch;
        assert_eq!(b.starts, vec![0, 3, 6, 9]);
        assert_eq!(b.ends, vec![Status::Truncated; 3]);
        let mut v0 = [0.0];
        policy.values(&[0.0], 1, &mut v0).unwrap();
        assert_eq!(b.tail_values, vec![v0[0] as f64; 3]);
        assert_eq!(c.episode_returns, vec![3.0; 3]);
        // Without bootstrapping the truncations are stored as terminations, tail 0.
        c.handle_timeout_termination = false;
        c.reset(&mut venv, 3).unwrap();
        c.collect(&mut venv, &mut policy, &mut rng, 1, 1000)
            .unwrap();
        assert_eq!(c.batch.ends, vec![Status::Terminated]);
        assert_eq!(c.batch.tail_values, vec![0.0]);
        // An episode that never ends is an error, not a hang.
        let envs = vec![InfiniteEnv::new()];
        let mut venv = SyncVectorEnv::new(envs, rlforge_core::AutoresetMode::SameStep).unwrap();
        let norm = Normalizer::new(1, 1, false, false, 0.99);
        let mut c = EpisodeCollector::new(&venv, 1, norm).unwrap();
        c.reset(&mut venv, 0).unwrap();
        let err = c
            .collect(&mut venv, &mut policy, &mut rng, 1, 50)
            .unwrap_err();
        assert!(err.to_string().contains("TimeLimit"), "{err}");
    }
}
