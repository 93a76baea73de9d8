//! Actor-critic as the lecture writes it, in its two forms (deck "An actor-critic
//! algorithm", "Online actor-critic in practice"):
//!
//! **Batch** (`mode = "batch"`): 1. sample `{s_i, a_i}` from `π_θ` (here `n_steps` steps of
//! `num_envs` envs); 2. fit `V̂_φ` to targets `y_i` by minimising
//! `L(φ) = ½ Σ_i ‖V̂_φ(s_i) − y_i‖²` (`critic_steps` Adam steps; the targets are either the
//! sampled reward sums `y_t = Σ_{t'≥t} γ^{t'−t} r_{t'}` (`critic_target = "monte_carlo"`) or
//! the bootstrapped `y_t = r_t + γ V̂_φ(s_{t+1})` (`"bootstrap"`)); 3. evaluate
//! `Â(s_i, a_i) = r_i + γ V̂_φ(s'_i) − V̂_φ(s_i)`; 4. `∇_θ J ≈ Σ_i ∇_θ log π_θ(a_i|s_i) Â_i`;
//! 5. `θ ← θ + α ∇_θ J` (one Adam step).
//!
//! **Online** (`mode = "online"`): 1. take `a ~ π_θ(a|s)`, get `(s, a, s', r)`; 2. update
//! `V̂_φ` towards `r + γ V̂_φ(s')`; 3. `Â = r + γ V̂_φ(s') − V̂_φ(s)`; 4.–5. one policy-gradient
//! step on `log π_θ(a|s) Â` — after every env step. With `num_envs > 1` each step updates on
//! the batch of the envs' current transitions: the lecture's "works best with a batch (e.g.,
//! parallel workers)", its synchronized parallel actor-critic.
//!
//! # Choices
//! * **Updated critic.** Step 3 comes after step 2 in both of the lecture's algorithms, so
//!   with separate networks `Â` is computed with the critic *after* its fitting steps.
//!   With the shared trunk (lecture's "shared network design") actor and critic are one
//!   network and one loss `−mean(Â log π) − c_e mean(H) + vf_coef · ½ mean((V − y)²)`, one
//!   Adam step: `Â` and `y` then come from the network before that step.
//! * **Two optimizers** with separate networks: Adam over the actor's parameters (and the
//!   Gaussian log-std) with `learning_rate`, Adam over the critic's with
//!   `critic_learning_rate`, each with its own global-norm clip (`max_grad_norm`). The
//!   parameter groups are the `actor.*`/`log_std` and `critic.*` tensors of the policy's one
//!   flat buffer (gathered, stepped, scattered back). With the shared trunk: one Adam with
//!   `learning_rate` and the value coefficient `vf_coef`.
//! * **Losses are means**, not the lecture's sums (the same direction; Adam is nearly
//!   invariant to the scale anyway), and the critic's fitting targets are held fixed within
//!   each gradient step (semi-gradient TD for `"bootstrap"`), recomputed before the next.
//! * **Monte Carlo within a rollout.** Episodes span rollouts, so the "sampled reward sum"
//!   stops at the end of the rollout and there bootstraps from `V̂(s')` (the targets of
//!   [`crate::gae::n_step_returns`]); within the rollout it is the discounted sum to the
//!   episode's end. The advantage is the lecture's one-step `Â` for both targets.
//! * **Truncation**: `V̂(s') = 0` after a termination; after a truncation `s'` is the
//!   episode's final observation and is bootstrapped (SB3 issue #633), unless
//!   `handle_timeout_termination = false` (the negative control).
//! * **Iterations.** One [`UpdateMetrics`], checkpoint boundary and callback per
//!   `n_steps` steps of every env: one batch update in batch mode, `n_steps` per-step
//!   updates in online mode (losses are then means over those updates).
//! * **Observation normalisation** (`normalize_observation`, off by default) as PPO's and
//!   A2C's: one set of running statistics over all envs, updated with every observation
//!   taken (reset and next observations), `s` and `s'` stored normalised (a final
//!   observation with the statistics before that step's update, as the rollout
//!   [`crate::rollout::Collector`] does), saved in checkpoints, restored on resume and
//!   passed to the callback's view and the result for evaluation.
//!
//! # Defaults
//! No published reference fixes these (SB3 and CleanRL have no plain actor-critic): they are
//! settings measured on CartPole-v1 (`tests/actor_critic.rs`, ignored 5-seed test), starting
//! from A2C's (SB3: γ 0.99, 64-64 tanh, separate networks, gradient clip 0.5, 8 envs) and
//! CleanRL's Adam (eps 1e-5).
//! * [`ActorCriticConfig::default`], batch: 8 envs × 32 steps, bootstrapped targets, 5
//!   critic steps per batch, Adam 1e-3 for both, clip 0.5, no advantage normalisation,
//!   1 M steps. It reached the CartPole-v1 threshold (mean 475 over the last 100 training
//!   episodes) in 5 of 5 seeds, after 114 k – 167 k steps (Monte Carlo targets: 101 k –
//!   182 k). Normalising the one-step advantages is off because it stopped CartPole from
//!   learning at all (seed 0: the 100-episode mean fell from 39 to 10 over 300 k steps):
//!   with reward 1 at every step the TD errors are mostly noise around a few large negative
//!   ones at terminations, and rescaling them to unit variance amplifies the noise.
//! * [`ActorCriticConfig::online`]: 1 env, an update after every step, actor Adam 1e-4,
//!   critic 1e-3, no gradient clipping (see `max_grad_norm`). It reached the threshold in
//!   5 of 5 seeds, after 66 k – 82 k steps.
//!
//! The CartPole-v1 preset (`presets/actor_critic/CartPole-v1.toml`) is the batch default.
//! Switching the form with [`ActorCriticConfig::set`] (`rlforge train actor_critic
//! CartPole-v1 --set mode=online`) goes to the online form's settings
//! ([`ActorCriticConfig::switch_mode`]): the measured online run, not the batch form's
//! 8 envs and learning rates stepping online. Online mode does take several envs (one
//! update per step on their batch of transitions); set them after the switch
//! (`--set mode=online --set num_envs=4`, or `--envs 4`, which the CLI applies last).

use std::ops::AddAssign;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use rlforge_core::{Rng, Status, VectorEnv};
use rlforge_nn::engine::{Engine, EngineConfig, Loss};
use rlforge_nn::optim::{Adam, AdamConfig, AnyOptimizer, GroupOptimizer, Optimizer};
use rlforge_nn::{Architecture, Parameters};

use crate::algo::Algorithm;
use crate::config::{
    Common, check_common, check_engine, check_normalizable, check_num_updates, check_positive,
    check_resumed_normalizer, set_field,
};
use crate::error::{AgentsError, Result, invalid};
use crate::gae::{bootstrap, explained_variance, n_step_returns};
use crate::policy::{ActorPart, CriticPart, Policy, PolicyConfig};
use crate::rollout::{Normalizer, check_finite, check_loss};
use crate::train::{Control, Learner, Limit, RunOptions, TrainResult, UpdateMetrics, setup};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// When the agent updates: after a batch of transitions or after every transition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The lecture's batch actor-critic: a rollout of `n_steps` steps of every env, then
    /// `critic_steps` critic steps and one actor step.
    Batch,
    /// The lecture's online actor-critic: one critic and one actor step after every env step.
    Online,
}

/// What the critic is fitted to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticTarget {
    /// The sampled discounted reward sum (to the episode's end, or bootstrapped where the
    /// rollout cuts the episode). Batch mode only.
    MonteCarlo,
    /// The one-step bootstrapped target `r + γ V̂(s')`.
    Bootstrap,
}

/// Actor-critic hyperparameters. Defaults: the batch form as measured on CartPole-v1 (see
/// the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorCriticConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// `"batch"` or `"online"`. Changing it with [`ActorCriticConfig::set`] (the CLI's
    /// `--set mode=...`) also moves the form's own settings along: see
    /// [`ActorCriticConfig::switch_mode`].
    pub mode: Mode,
    /// `"monte_carlo"` (batch mode only) or `"bootstrap"`.
    pub critic_target: CriticTarget,
    /// Total env steps (all envs).
    pub total_timesteps: u64,
    /// Parallel envs (online mode: the "parallel workers" of one per-step batch).
    pub num_envs: usize,
    /// Steps per env per iteration: the rollout length in batch mode; the number of
    /// per-step updates between two metrics records / checkpoint boundaries in online mode.
    #[serde(alias = "num_steps")]
    pub n_steps: usize,
    /// Actor Adam learning rate (the whole network's with a shared trunk).
    pub learning_rate: f64,
    /// Critic Adam learning rate (separate networks only).
    pub critic_learning_rate: f64,
    /// Critic gradient steps per update (separate networks only; 1 with a shared trunk).
    pub critic_steps: usize,
    /// Value-loss coefficient of the shared trunk's summed loss (unused with separate nets).
    pub vf_coef: f64,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Global gradient-norm limit, per optimizer (none: no clipping, written `"none"` in
    /// TOML, which has no null, so that a config without clipping survives a round trip
    /// instead of falling back to the default limit). Clipping the gradient of a single
    /// transition biases online TD: the clipped per-step gradients no longer average to the
    /// expected loss's gradient (the infinite-horizon test's negative control then drifts
    /// to the bootstrapped value), so online mode leaves it off.
    #[serde(with = "limit_or_none")]
    pub max_grad_norm: Option<f64>,
    /// Normalise the advantages of each update to mean 0, std 1.
    pub normalize_advantage: bool,
    /// Normalise observations with running statistics (SB3 `VecNormalize`-style, clipped to
    /// ±10; saved in checkpoints and needed to evaluate the policy).
    pub normalize_observation: bool,
    /// Anneal both learning rates linearly towards 0 over the run.
    pub anneal_lr: bool,
    /// Adam epsilon.
    pub adam_eps: f64,
    /// Bootstrap truncated episodes from `V(final obs)`.
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Row shards of each gradient, each on its own thread (see
    /// [`PpoConfig::update_shards`](crate::ppo::PpoConfig::update_shards)); 1 computes it in
    /// one pass. The results depend on this number, not on the threads.
    pub update_shards: usize,
    /// Checkpoint boundary every this many iterations (0: never); envs are reset there.
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary, if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape.
    pub policy: PolicyConfig,
}

/// `Option<f64>` as a number or the word `"none"` (and `null`, read as none).
mod limit_or_none {
    use serde::{Deserialize, Deserializer, Serializer, de::Error as _};

    pub(super) fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => s.serialize_f64(*x),
            None => s.serialize_str("none"),
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Number(f64),
        Word(String),
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        match Option::<Repr>::deserialize(d)? {
            Some(Repr::Number(x)) => Ok(Some(x)),
            Some(Repr::Word(w)) if w == "none" => Ok(None),
            None => Ok(None),
            Some(Repr::Word(w)) => Err(D::Error::custom(format!(
                "max_grad_norm = {w:?}: expected a number or \"none\""
            ))),
        }
    }
}

impl Default for ActorCriticConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            mode: Mode::Batch,
            critic_target: CriticTarget::Bootstrap,
            total_timesteps: 1_000_000,
            num_envs: 8,
            n_steps: 32,
            learning_rate: 1e-3,
            critic_learning_rate: 1e-3,
            critic_steps: 5,
            vf_coef: 0.5,
            ent_coef: 0.0,
            gamma: 0.99,
            max_grad_norm: Some(0.5),
            normalize_advantage: false,
            normalize_observation: false,
            anneal_lr: false,
            adam_eps: 1e-5,
            handle_timeout_termination: true,
            env_threads: 1,
            update_shards: 1,
            checkpoint_every: 0,
            checkpoint_path: None,
            policy: PolicyConfig::default(),
        }
    }
}

/// Sizes derived from a valid [`ActorCriticConfig`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActorCriticSizes {
    /// Rows of one gradient update: `num_envs * n_steps` (batch) or `num_envs` (online).
    pub update_rows: usize,
    /// Env steps (all envs) per iteration: `num_envs * n_steps`.
    pub iteration_steps: usize,
    /// Iterations: `total_timesteps / iteration_steps`.
    pub num_iterations: u64,
}

impl ActorCriticConfig {
    /// The online form: one env, an update after every step, bootstrapped targets,
    /// metrics every 500 steps.
    pub fn online() -> Self {
        Self {
            mode: Mode::Online,
            critic_target: CriticTarget::Bootstrap,
            num_envs: 1,
            n_steps: 500,
            learning_rate: 1e-4,
            critic_learning_rate: 1e-3,
            critic_steps: 1,
            max_grad_norm: None,
            ..Self::default()
        }
    }

    /// The stock settings of a form: [`Self::default`] (batch) or [`Self::online`].
    pub fn stock(mode: Mode) -> Self {
        match mode {
            Mode::Batch => Self::default(),
            Mode::Online => Self::online(),
        }
    }

    /// Switches to `mode`, moving the form-specific settings along: each of `critic_target`,
    /// `num_envs`, `n_steps`, `learning_rate`, `critic_learning_rate`, `critic_steps` and
    /// `max_grad_norm` that still has the current form's stock value ([`Self::stock`]) takes
    /// the new form's; settings changed from stock are kept. So the batch preset with
    /// `mode` switched to online is [`Self::online`] (1 env, an update per step, actor
    /// learning rate 1e-4, no clipping), not an online run with the batch form's 8 envs,
    /// 5 critic steps and learning rates; give a setting after the switch to change it
    /// (e.g. `--set mode=online --envs 4`: several envs per online step). Nothing changes if
    /// `mode` is the current one.
    pub fn switch_mode(&mut self, mode: Mode) {
        if mode == self.mode {
            return;
        }
        let (from, to) = (Self::stock(self.mode), Self::stock(mode));
        macro_rules! follow {
            ($($field:ident),*) => {
                $(if self.$field == from.$field {
                    self.$field = to.$field;
                })*
            };
        }
        follow!(
            critic_target,
            num_envs,
            n_steps,
            learning_rate,
            critic_learning_rate,
            critic_steps,
            max_grad_norm
        );
        self.mode = mode;
    }

    /// Sets the dotted `key` to `value` (a `--set key=value` override). Setting `mode` to
    /// the other form switches with [`Self::switch_mode`].
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        let before = self.mode;
        set_field(self, key, value)?;
        if self.mode != before {
            let mode = self.mode;
            self.mode = before;
            self.switch_mode(mode);
        }
        Ok(())
    }

    /// Checks every field and derives the sizes; run before any work.
    pub fn validate(&self) -> Result<ActorCriticSizes> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("num_envs", self.num_envs as u64),
                ("n_steps", self.n_steps as u64),
                ("critic_steps", self.critic_steps as u64),
                ("update_shards", self.update_shards as u64),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            max_grad_norm: self.max_grad_norm,
            adam_eps: Some(self.adam_eps),
        })?;
        check_positive("critic_learning_rate", self.critic_learning_rate)?;
        self.policy.validate()?;
        if self.mode == Mode::Online && self.critic_target == CriticTarget::MonteCarlo {
            return Err(invalid(
                "critic_target",
                "monte_carlo",
                "bootstrap when mode = online (a reward sum needs the rest of the episode)",
            ));
        }
        if self.policy.architecture == Architecture::Shared && self.critic_steps > 1 {
            return Err(invalid(
                "critic_steps",
                self.critic_steps,
                "1 with policy.architecture = shared (one summed loss, one step per update)",
            ));
        }
        let iteration_steps = self.num_envs * self.n_steps;
        let update_rows = match self.mode {
            Mode::Batch => iteration_steps,
            Mode::Online => self.num_envs,
        };
        let (rows_of, field) = match self.mode {
            Mode::Batch => ("num_envs * n_steps", ("n_steps", self.n_steps)),
            Mode::Online => ("num_envs", ("num_envs", self.num_envs)),
        };
        check_normalizable(self.normalize_advantage, update_rows, field, "an update")?;
        check_engine(self.update_shards, None, update_rows, rows_of)?;
        let num_iterations =
            check_num_updates(self.total_timesteps, iteration_steps, "num_envs * n_steps")?;
        Ok(ActorCriticSizes {
            update_rows,
            iteration_steps,
            num_iterations,
        })
    }
}

/// What an actor-critic checkpoint records as its "config": the run's config and, with
/// separate networks, the critic's optimizer (the actor's is the checkpoint's optimizer).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// The run's config.
    pub config: ActorCriticConfig,
    /// The critic's Adam state (separate networks), `None` with a shared trunk.
    pub critic_optimizer: Option<AnyOptimizer>,
}

// ---------------------------------------------------------------------------------------
// Transitions and parameter groups
// ---------------------------------------------------------------------------------------

/// `steps × num_envs` transitions, time-major, laid out for one forward pass over both the
/// observations and the next observations.
#[derive(Clone, Debug)]
struct Transitions {
    num_envs: usize,
    obs_dim: usize,
    action_dim: usize,
    rows: usize,
    /// `[2 * rows * obs_dim]`: the observations `s_i`, then the next observations `s'_i`
    /// (the final observation when the step ended the episode).
    obs: Vec<f32>,
    /// `[2 * rows * action_dim]`: the actions, twice (the second copy only pads the rows of
    /// `s'` in `evaluate_actions`; it gets no gradient).
    actions: Vec<f32>,
    rewards: Vec<f32>,
    /// Statuses (truncations stored as terminations when not bootstrapping them).
    statuses: Vec<Status>,
}

impl Transitions {
    fn new(steps: usize, num_envs: usize, obs_dim: usize, action_dim: usize) -> Self {
        let rows = steps * num_envs;
        Self {
            num_envs,
            obs_dim,
            action_dim,
            rows,
            obs: vec![0.0; 2 * rows * obs_dim],
            actions: vec![0.0; 2 * rows * action_dim],
            rewards: vec![0.0; rows],
            statuses: vec![Status::Running; rows],
        }
    }
}

/// The env side of training: current observations, their normalisation and the episode
/// statistics.
struct Sampler {
    /// Current observations (normalised if enabled), `[num_envs * obs_dim]`.
    obs: Vec<f32>,
    normalizer: Normalizer,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    handle_timeout_termination: bool,
    episode_returns: Vec<f64>,
    episode_lengths: Vec<u64>,
}

impl Sampler {
    fn reset(&mut self, venv: &mut dyn VectorEnv, seed: u64) -> Result<()> {
        venv.reset(Some(seed))?;
        self.normalizer
            .observe_obs(venv.observations(), &mut self.obs);
        Ok(())
    }

    /// Fills `buf` with `steps = buf.rows / num_envs` steps of every env.
    fn collect(
        &mut self,
        venv: &mut dyn VectorEnv,
        policy: &mut Policy,
        rng: &mut Rng,
        buf: &mut Transitions,
    ) -> Result<()> {
        let (n, od, ad, rows) = (buf.num_envs, buf.obs_dim, buf.action_dim, buf.rows);
        for r0 in (0..rows).step_by(n) {
            buf.obs[r0 * od..(r0 + n) * od].copy_from_slice(&self.obs);
            let acts = &mut buf.actions[r0 * ad..(r0 + n) * ad];
            policy.act(
                &self.obs,
                n,
                false,
                rng,
                acts,
                &mut self.log_probs,
                &mut self.values,
            )?;
            venv.step(policy.env_actions(acts))?;
            crate::rollout::check_step(venv)?;
            // `s'`: the final observation where the step ended the episode, normalised with
            // the statistics before this step's observations update them (as the rollout
            // `Collector` does); otherwise the next observation, which updates them.
            let finals = venv.final_observations();
            for (i, &s) in venv.statuses().iter().enumerate() {
                let (row, env) = ((rows + r0 + i) * od, i * od);
                if s.is_done() {
                    self.normalizer
                        .normalize_obs(&finals[env..env + od], &mut buf.obs[row..row + od]);
                }
                buf.rewards[r0 + i] = venv.rewards()[i] as f32;
                buf.statuses[r0 + i] = if s.is_truncated() && !self.handle_timeout_termination {
                    Status::Terminated
                } else {
                    s
                };
                if s.is_done() {
                    self.episode_returns.push(venv.episode_returns()[i]);
                    self.episode_lengths.push(venv.episode_lengths()[i]);
                }
            }
            self.normalizer
                .observe_obs(venv.observations(), &mut self.obs);
            for (i, &s) in venv.statuses().iter().enumerate() {
                if !s.is_done() {
                    let (row, env) = ((rows + r0 + i) * od, i * od);
                    buf.obs[row..row + od].copy_from_slice(&self.obs[env..env + od]);
                }
            }
        }
        let (first, second) = buf.actions.split_at_mut(rows * ad);
        second.copy_from_slice(first);
        Ok(())
    }
}

/// The optimizers: actor and critic groups (separate networks) or one group (shared), each
/// an Adam over its slices of the flat buffer ([`ActorCritic::param_groups`]).
#[derive(Clone, Debug)]
struct Optimizers {
    actor: GroupOptimizer,
    critic: Option<GroupOptimizer>,
}

impl Optimizers {
    fn new(policy: &Policy, config: &ActorCriticConfig) -> Result<Self> {
        let adam = |lr: f64| {
            move |n: usize| {
                let c = AdamConfig {
                    eps: config.adam_eps,
                    ..AdamConfig::cleanrl(lr)
                };
                Ok(AnyOptimizer::Adam(Adam::new(c, n)?))
            }
        };
        let (actor, critic) = policy.net().param_groups();
        Ok(Self {
            actor: GroupOptimizer::new(actor, adam(config.learning_rate))?,
            critic: match critic.is_empty() {
                true => None,
                false => Some(GroupOptimizer::new(
                    critic,
                    adam(config.critic_learning_rate),
                )?),
            },
        })
    }
}

// ---------------------------------------------------------------------------------------
// Losses
// ---------------------------------------------------------------------------------------

/// The critic's fitting targets from `next_values = V̂(s')` (`[rows]`): `r + γ V̂(s')`
/// (`V̂(s') = 0` after a termination), or the discounted reward sums of the rollout,
/// bootstrapped where it cuts an episode or at a truncation.
fn critic_targets(
    buf: &Transitions,
    next_values: &[f32],
    target: CriticTarget,
    gamma: f32,
    out: &mut [f32],
) -> Result<()> {
    match target {
        CriticTarget::Bootstrap => {
            for i in 0..buf.rows {
                out[i] = buf.rewards[i] + gamma * bootstrap(buf.statuses[i], next_values[i]);
            }
            Ok(())
        }
        CriticTarget::MonteCarlo => n_step_returns(
            &buf.rewards,
            next_values,
            &buf.statuses,
            buf.num_envs,
            gamma,
            out,
        ),
    }
}

/// The lecture's `Â_i = r_i + γ V̂(s'_i) − V̂(s_i)` from `values = [V̂(s); V̂(s')]`, then
/// optionally normalised.
fn td_advantages(buf: &Transitions, values: &[f32], gamma: f32, normalize: bool, out: &mut [f32]) {
    let rows = buf.rows;
    for i in 0..rows {
        out[i] = buf.rewards[i] + gamma * bootstrap(buf.statuses[i], values[rows + i]) - values[i];
    }
    if normalize && rows > 1 {
        crate::gae::normalize(&mut out[..rows]);
    }
}

/// Row sums of one gradient's statistics (divided by the rows at the end of the update).
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    policy: f64,
    value: f64,
    entropy: f64,
}

impl AddAssign for Sums {
    fn add_assign(&mut self, o: Self) {
        self.policy += o.policy;
        self.value += o.value;
        self.entropy += o.entropy;
    }
}

/// What one update's losses are computed from: the rollout, and the targets `y`, the
/// advantages `Â` and the values `[V̂(s); V̂(s')]` of the latest evaluation, held fixed in
/// the gradient that follows.
#[derive(Clone, Debug, Default)]
struct Fixed {
    values: Vec<f32>,
    targets: Vec<f32>,
    advantages: Vec<f32>,
}

impl Fixed {
    /// Evaluates `[V̂(s); V̂(s')]` with the current critic, then the targets and (for the
    /// actor's step) the advantages.
    fn evaluate(
        &mut self,
        policy: &mut Policy,
        buf: &Transitions,
        config: &ActorCriticConfig,
        advantages: bool,
    ) -> Result<()> {
        let (rows, gamma) = (buf.rows, config.gamma as f32);
        self.values.resize(2 * rows, 0.0);
        self.targets.resize(rows, 0.0);
        self.advantages.resize(rows, 0.0);
        policy.values(&buf.obs, 2 * rows, &mut self.values)?;
        let (values, targets) = (&self.values, &mut self.targets);
        critic_targets(buf, &values[rows..], config.critic_target, gamma, targets)?;
        rlforge_core::fault::poison("value target", targets);
        check_finite("value target", targets.iter().map(|&x| x as f64))?;
        if advantages {
            let normalize = config.normalize_advantage;
            td_advantages(buf, values, gamma, normalize, &mut self.advantages);
            rlforge_core::fault::poison("advantage", &mut self.advantages);
            check_finite("advantage", self.advantages.iter().map(|&x| x as f64))?;
        }
        Ok(())
    }
}

/// Per-shard scratch of the two losses.
#[derive(Clone, Debug, Default)]
struct Scratch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_prob: Vec<f32>,
    entropy: Vec<f32>,
    values: Vec<f32>,
    d_logp: Vec<f32>,
    d_ent: Vec<f32>,
    d_v: Vec<f32>,
}

impl Scratch {
    /// Gathers the observations (and the actions) of `rows` and sizes the vectors.
    fn gather(&mut self, buf: &Transitions, rows: &[usize], actions: bool) {
        let (od, ad) = (buf.obs_dim, buf.action_dim);
        self.obs.clear();
        self.actions.clear();
        for &i in rows {
            self.obs.extend_from_slice(&buf.obs[i * od..(i + 1) * od]);
            if actions {
                self.actions
                    .extend_from_slice(&buf.actions[i * ad..(i + 1) * ad]);
            }
        }
        let m = rows.len();
        for v in [
            &mut self.log_prob,
            &mut self.entropy,
            &mut self.values,
            &mut self.d_logp,
            &mut self.d_ent,
            &mut self.d_v,
        ] {
            v.resize(m, 0.0);
        }
    }

    /// `d_v = coef (V̂ − y) / n` over `rows`; returns `Σ ½ (V̂ − y)²`.
    fn value_terms(&mut self, fixed: &Fixed, rows: &[usize], coef: f32, inv: f32) -> f64 {
        let mut loss = 0.0f64;
        for (j, &i) in rows.iter().enumerate() {
            let err = self.values[j] - fixed.targets[i];
            loss += 0.5 * (err * err) as f64;
            self.d_v[j] = coef * err * inv;
        }
        loss
    }

    /// `d_logp = −Â / n`, `d_ent = −c_e / n` over `rows`; returns `(Σ −Â log π, Σ H)`.
    fn policy_terms(
        &mut self,
        fixed: &Fixed,
        rows: &[usize],
        ent_coef: f32,
        inv: f32,
    ) -> (f64, f64) {
        let (mut pl, mut el) = (0.0f64, 0.0f64);
        for (j, &i) in rows.iter().enumerate() {
            let adv = fixed.advantages[i];
            pl -= (adv * self.log_prob[j]) as f64;
            el += self.entropy[j] as f64;
            self.d_logp[j] = -adv * inv;
            self.d_ent[j] = -ent_coef * inv;
        }
        (pl, el)
    }
}

/// One of actor-critic's two losses, `Â` and `y` held fixed ([`Fixed`]).
#[derive(Clone, Copy, Debug)]
enum Terms {
    /// The critic's fitting loss `½ mean_i (V̂(s_i) − y_i)²` (separate networks):
    /// semi-gradient TD for bootstrapped targets.
    Critic,
    /// The actor's loss `−mean_i(Â_i log π(a_i|s_i)) − c_e mean_i H_i`, plus
    /// `vf_coef · ½ mean_i (V̂(s_i) − y_i)²` with a shared trunk (`vf_coef = 0` with
    /// separate networks: no critic terms).
    Actor { ent_coef: f32, vf_coef: f32 },
}

/// A loss of one update on the rollout `buf`, through the engine.
struct AcLoss<'b> {
    buf: &'b Transitions,
    fixed: &'b Fixed,
    terms: Terms,
}

impl Loss<Policy> for AcLoss<'_> {
    type Consts = f32;
    type Sums = Sums;
    type Scratch = Scratch;
    type Error = AgentsError;

    fn consts(&self, rows: &[usize]) -> f32 {
        1.0 / rows.len() as f32
    }

    fn check(&self, s: &Sums) -> Result<()> {
        check_loss(&[s.policy, s.value, s.entropy])
    }

    fn gradient(
        &self,
        policy: &mut Policy,
        rows: &[usize],
        inv: &f32,
        s: &mut Scratch,
    ) -> Result<Sums> {
        if let Some((mut actor, mut critic)) = policy.split_mut() {
            return match self.terms {
                Terms::Critic => self.critic_gradient(&mut critic, rows, inv, s),
                Terms::Actor { .. } => self.actor_gradient(&mut actor, rows, inv, s),
            };
        }
        let m = rows.len();
        match self.terms {
            Terms::Critic => {
                s.gather(self.buf, rows, false);
                policy.values(&s.obs, m, &mut s.values)?;
                let value = s.value_terms(self.fixed, rows, 1.0, *inv);
                policy.net_mut().backward(None, Some(&s.d_v))?;
                Ok(Sums {
                    value,
                    ..Sums::default()
                })
            }
            Terms::Actor { ent_coef, vf_coef } => {
                s.gather(self.buf, rows, true);
                let Scratch {
                    obs,
                    actions,
                    log_prob,
                    entropy,
                    values,
                    ..
                } = s;
                policy.evaluate_actions(obs, actions, m, log_prob, entropy, values)?;
                let (policy_loss, entropy) = s.policy_terms(self.fixed, rows, ent_coef, *inv);
                let value = s.value_terms(self.fixed, rows, vf_coef, *inv);
                policy.backward(&s.d_logp, &s.d_ent, &s.d_v)?;
                Ok(Sums {
                    policy: policy_loss,
                    value,
                    entropy,
                })
            }
        }
    }

    fn actor_gradient(
        &self,
        actor: &mut ActorPart<'_>,
        rows: &[usize],
        inv: &f32,
        s: &mut Scratch,
    ) -> Result<Sums> {
        let Terms::Actor { ent_coef, .. } = self.terms else {
            return Ok(Sums::default());
        };
        s.gather(self.buf, rows, true);
        let m = rows.len();
        let Scratch {
            obs,
            actions,
            log_prob,
            entropy,
            ..
        } = s;
        actor.evaluate_actions(obs, actions, m, log_prob, entropy)?;
        let (policy_loss, entropy) = s.policy_terms(self.fixed, rows, ent_coef, *inv);
        actor.backward(&s.d_logp, &s.d_ent)?;
        Ok(Sums {
            policy: policy_loss,
            entropy,
            ..Sums::default()
        })
    }

    fn critic_gradient(
        &self,
        critic: &mut CriticPart<'_>,
        rows: &[usize],
        inv: &f32,
        s: &mut Scratch,
    ) -> Result<Sums> {
        let Terms::Critic = self.terms else {
            return Ok(Sums::default());
        };
        s.gather(self.buf, rows, false);
        critic.values(&s.obs, rows.len(), &mut s.values)?;
        let value = s.value_terms(self.fixed, rows, 1.0, *inv);
        critic.backward(&s.d_v)?;
        Ok(Sums {
            value,
            ..Sums::default()
        })
    }
}

/// Losses of one update.
#[derive(Clone, Copy, Debug, Default)]
struct Losses {
    policy: f64,
    value: f64,
    entropy: f64,
    grad_norm: f64,
}

/// One update on `buf` through the engine: the critic's fitting steps, each with targets
/// from the critic before it, then one actor step with advantages from the updated critic
/// (separate networks); or one step on the summed loss (shared trunk). Appends the first
/// evaluation's `V̂(s)` and targets to `ev`.
#[allow(clippy::too_many_arguments)]
fn update_on(
    engine: &mut Engine<Policy, Scratch>,
    policy: &mut Policy,
    opt: &mut Optimizers,
    buf: &Transitions,
    config: &ActorCriticConfig,
    fixed: &mut Fixed,
    update: u64,
    ev: &mut (Vec<f32>, Vec<f32>),
) -> Result<Losses> {
    let max_norm = config.max_grad_norm.map(|g| g as f32);
    let rows: Vec<usize> = (0..buf.rows).collect();
    let at = |e: AgentsError| e.at_update(update);
    let mut out = Losses::default();
    let r = buf.rows as f64;
    if let Some(critic) = &mut opt.critic {
        for k in 0..config.critic_steps {
            fixed.evaluate(policy, buf, config, false).map_err(at)?;
            if k == 0 {
                ev.0.extend_from_slice(&fixed.values[..buf.rows]);
                ev.1.extend_from_slice(&fixed.targets);
            }
            let (terms, fixed) = (Terms::Critic, &*fixed);
            let loss = AcLoss { buf, fixed, terms };
            let mut session = engine.session(policy, critic, max_norm)?;
            let step = session.step(&loss, &rows).map_err(at)?;
            session.finish(&loss)?;
            out.value = step.sums.value / r;
        }
    }
    fixed.evaluate(policy, buf, config, true).map_err(at)?;
    let shared = opt.critic.is_none();
    if shared {
        ev.0.extend_from_slice(&fixed.values[..buf.rows]);
        ev.1.extend_from_slice(&fixed.targets);
    }
    let terms = Terms::Actor {
        ent_coef: config.ent_coef as f32,
        vf_coef: if shared { config.vf_coef as f32 } else { 0.0 },
    };
    let loss = AcLoss { buf, fixed, terms };
    let mut session = engine.session(policy, &mut opt.actor, max_norm)?;
    let step = session.step(&loss, &rows).map_err(at)?;
    session.finish(&loss)?;
    (out.policy, out.entropy) = (step.sums.policy / r, step.sums.entropy / r);
    if shared {
        out.value = step.sums.value / r;
    }
    out.grad_norm = step.grad_norm as f64;
    // The fault hook's end-of-update sites (the engine leaves parameter groups alone).
    rlforge_core::fault::poison("parameters", policy.net_mut().params_mut());
    rlforge_core::fault::poison("optimizer state", opt.actor.optimizer.state_mut()[0]);
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// Actor-critic behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct ActorCritic;

impl Algorithm for ActorCritic {
    type Config = ActorCriticConfig;
    const NAME: &'static str = "actor_critic";
    const DESCRIPTION: &'static str = "The lecture's actor-critic, batch or online (TD advantage)";

    fn validate(config: &ActorCriticConfig) -> Result<()> {
        config.validate().map(|_| ())
    }

    fn steps_per_update(config: &ActorCriticConfig) -> u64 {
        (config.num_envs * config.n_steps) as u64
    }

    /// Trains from `config` and `seed` with the run options (callback, env factory,
    /// resume point).
    fn train_with(
        config: &ActorCriticConfig,
        seed: u64,
        opts: RunOptions<'_>,
    ) -> Result<TrainResult> {
        let sizes = config.validate()?;
        let num_updates = sizes.num_iterations;
        let (mut venv, mut policy, mut rng, mut run) =
            setup::<ActorCritic>(config, Limit::Updates(num_updates), seed, opts)?;
        let mut opt = Optimizers::new(&policy, config)?;
        let engine_config = EngineConfig {
            shards: config.update_shards,
            ..EngineConfig::default()
        };
        let mut engine = Engine::new(engine_config, &policy, &opt.actor.optimizer)?;
        let (n, obs_dim) = (venv.num_envs(), venv.obs_dim());
        let mut sampler = Sampler {
            obs: vec![0.0; n * obs_dim],
            normalizer: Normalizer::new(
                obs_dim,
                n,
                config.normalize_observation,
                false,
                config.gamma,
            ),
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            handle_timeout_termination: config.handle_timeout_termination,
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
        };
        if let Some(s) = run.resume::<CheckpointConfig>(&mut policy)? {
            opt.actor.optimizer = s.optimizer;
            if let (Some(group), Some(saved)) = (&mut opt.critic, s.config.critic_optimizer) {
                group.optimizer = saved;
            }
            let path = run.resume_path().unwrap_or(Path::new(""));
            check_resumed_normalizer(path, config.normalize_observation, &s.normalizer)?;
            (rng, sampler.normalizer) = (s.rng, s.normalizer);
        }
        sampler.reset(venv.as_mut(), run.reset_seed())?;
        let steps_per_update = sizes.update_rows / n;
        let mut buf = Transitions::new(steps_per_update, n, obs_dim, policy.action_dim());
        let mut fixed = Fixed::default();
        let mut ev = (Vec::new(), Vec::new());

        while run.next_update() {
            let frac = run.annealed(1.0, config.anneal_lr);
            let lr = frac * config.learning_rate;
            opt.actor.optimizer.set_lr(lr);
            if let Some(c) = &mut opt.critic {
                c.optimizer.set_lr(frac * config.critic_learning_rate);
            }
            sampler.episode_returns.clear();
            sampler.episode_lengths.clear();
            ev.0.clear();
            ev.1.clear();

            // Rollout and update: one batch, or one update after every step (online).
            let updates_per_iteration = config.n_steps / steps_per_update;
            let mut sum = Losses::default();
            for _ in 0..updates_per_iteration {
                sampler
                    .collect(venv.as_mut(), &mut policy, &mut rng, &mut buf)
                    .map_err(|e| e.at_update(run.update))?;
                run.global_step += buf.rows as u64;
                let l = update_on(
                    &mut engine,
                    &mut policy,
                    &mut opt,
                    &buf,
                    config,
                    &mut fixed,
                    run.update,
                    &mut ev,
                )?;
                sum.policy += l.policy;
                sum.value += l.value;
                sum.entropy += l.entropy;
                sum.grad_norm += l.grad_norm;
            }

            // Logging.
            let k = updates_per_iteration as f64;
            let m = UpdateMetrics {
                episode_returns: sampler.episode_returns.clone(),
                episode_lengths: sampler.episode_lengths.clone(),
                policy_loss: sum.policy / k,
                value_loss: sum.value / k,
                entropy: sum.entropy / k,
                explained_variance: explained_variance(&ev.0, &ev.1),
                learning_rate: lr,
                grad_norm: sum.grad_norm / k,
                ..run.metrics()
            };
            let saved = CheckpointConfig {
                config: config.clone(),
                critic_optimizer: opt.critic.as_ref().map(|c| c.optimizer.clone()),
            };
            let learner = Learner {
                policy: &policy,
                rng: &rng,
                optimizer: &opt.actor.optimizer,
                normalizer: &sampler.normalizer,
            };
            if let Some(s) = run.checkpoint(&m, &saved, learner)? {
                sampler.reset(venv.as_mut(), s)?;
            }
            if run.notify(m, &policy, &sampler.normalizer)? == Control::Stop {
                break;
            }
        }
        run.finish(policy, sampler.normalizer)
    }
}

crate::run_config!(ActorCriticConfig, envs);

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_core::Space;
    use rlforge_nn::Parameters;

    #[test]
    fn validation_names_field_value_and_expectation() {
        let c = ActorCriticConfig::default();
        let s = c.validate().unwrap();
        assert_eq!((s.update_rows, s.iteration_steps), (256, 256));
        assert_eq!(s.num_iterations, 1_000_000 / 256);
        let o = ActorCriticConfig::online().validate().unwrap();
        assert_eq!((o.update_rows, o.iteration_steps), (1, 500));
        for (k, v, needle) in [
            ("learning_rate", "0", "learning_rate = 0"),
            ("critic_learning_rate", "-1", "critic_learning_rate = -1"),
            ("gamma", "1.5", "gamma = 1.5"),
            ("num_envs", "0", "num_envs = 0"),
            ("n_steps", "0", "n_steps = 0"),
            ("critic_steps", "0", "critic_steps = 0"),
            ("max_grad_norm", "0", "max_grad_norm = 0"),
            ("adam_eps", "0", "adam_eps = 0"),
            ("ent_coef", "-0.1", "ent_coef = -0.1"),
            ("vf_coef", "-1", "vf_coef = -1"),
            ("total_timesteps", "100", "total_timesteps = 100"),
            ("env_id", "\"\"", "env_id"),
            ("policy.hidden", "[0]", "policy.hidden"),
        ] {
            let mut c = ActorCriticConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{k}={v}: {e}");
            assert!(e.contains("expected"), "{k}={v}: {e}");
        }
        let mut c = ActorCriticConfig::online();
        c.set("critic_target", "monte_carlo").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("critic_target = monte_carlo"), "{e}");
        let mut c = ActorCriticConfig::online();
        c.set("normalize_advantage", "true").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("normalize_advantage = true"), "{e}");
        let mut c = ActorCriticConfig::default();
        c.set("policy.architecture", "shared").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("critic_steps = 5"), "{e}");
        c.set("critic_steps", "1").unwrap();
        c.validate().unwrap();
        assert!(c.set("mode", "offline").is_err());
        assert!(c.set("no_such_key", "1").is_err());
    }

    #[test]
    fn mode_switch_moves_stock_settings_and_keeps_customised_ones() {
        let mut c = ActorCriticConfig::default();
        c.set("num_envs", "4").unwrap();
        c.set("ent_coef", "0.01").unwrap();
        c.set("mode", "online").unwrap();
        let want = ActorCriticConfig {
            num_envs: 4,
            ent_coef: 0.01,
            ..ActorCriticConfig::online()
        };
        assert_eq!(c, want);
        c.validate().unwrap();
        // A customised form-specific setting survives the way back too.
        c.set("mode", "batch").unwrap();
        let want = ActorCriticConfig {
            num_envs: 4,
            ent_coef: 0.01,
            ..ActorCriticConfig::default()
        };
        assert_eq!(c, want);
        // Monte Carlo targets are not stock online: kept, and validation names them.
        c.set("critic_target", "monte_carlo").unwrap();
        c.set("mode", "online").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("critic_target = monte_carlo"), "{e}");
        // Setting the current mode changes nothing.
        let mut d = ActorCriticConfig::default();
        d.set("mode", "batch").unwrap();
        assert_eq!(d, ActorCriticConfig::default());
        assert!(d.set("mode", "offline").is_err());
        assert_eq!(d, ActorCriticConfig::default());
    }

    /// No clipping is written `"none"`: the online form survives TOML round trips (every
    /// `set` is one) instead of falling back to the default limit of 0.5.
    #[test]
    fn no_gradient_clipping_survives_toml_round_trips() {
        let online = ActorCriticConfig::online();
        let text = toml::to_string(&online).unwrap();
        assert!(text.contains("max_grad_norm = \"none\""), "{text}");
        assert_eq!(toml::from_str::<ActorCriticConfig>(&text).unwrap(), online);
        let mut c = online.clone();
        c.set("ent_coef", "0.01").unwrap();
        assert_eq!(c.max_grad_norm, None);
        c.set("max_grad_norm", "1").unwrap();
        assert_eq!(c.max_grad_norm, Some(1.0));
        c.set("max_grad_norm", "0.25").unwrap();
        assert_eq!(c.max_grad_norm, Some(0.25));
        c.set("max_grad_norm", "none").unwrap();
        assert_eq!(c.max_grad_norm, None);
        let e = c.set("max_grad_norm", "fast").unwrap_err().to_string();
        assert!(e.contains("max_grad_norm"), "{e}");
        // A file without the key takes the default limit; JSON null (checkpoints) is none.
        let d: ActorCriticConfig = toml::from_str("gamma = 0.9").unwrap();
        assert_eq!(d.max_grad_norm, Some(0.5));
        let j = serde_json::to_string(&online).unwrap();
        assert_eq!(
            serde_json::from_str::<ActorCriticConfig>(&j).unwrap(),
            online
        );
        let n: ActorCriticConfig = serde_json::from_str("{\"max_grad_norm\": null}").unwrap();
        assert_eq!(n.max_grad_norm, None);
    }

    fn tiny_policy(arch: Architecture, action: &Space) -> Policy {
        let obs = Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        let cfg = PolicyConfig {
            hidden: vec![8, 8],
            architecture: arch,
            ..PolicyConfig::default()
        };
        let mut p = Policy::new(&obs, action, &cfg, &mut Rng::seed_from_u64(5)).unwrap();
        // Larger weights than the 0.01/1-gain init so both heads are far from trivial.
        for x in p.net_mut().params_mut() {
            *x *= 1.5;
        }
        p
    }

    /// Two envs, three steps: a termination, a truncation, running rows.
    fn tiny_transitions(action_dim: usize) -> Transitions {
        let mut b = Transitions::new(3, 2, 3, action_dim);
        for (i, x) in b.obs.iter_mut().enumerate() {
            *x = (i as f32 * 0.37).sin();
        }
        for (i, a) in b.actions.iter_mut().enumerate() {
            *a = if action_dim == 1 {
                (i % 3) as f32
            } else {
                (i as f32 * 0.7).cos()
            };
        }
        let half = b.rows * action_dim;
        let (x, y) = b.actions.split_at_mut(half);
        y.copy_from_slice(x);
        b.rewards = vec![1.0, -0.5, 0.25, 2.0, 0.0, 1.5];
        b.statuses = vec![
            Status::Running,
            Status::Terminated,
            Status::Truncated,
            Status::Running,
            Status::Running,
            Status::Terminated,
        ];
        b
    }

    #[test]
    fn targets_and_advantages_follow_the_lecture_formulas() {
        let b = tiny_transitions(1);
        let g = 0.9f32;
        let next = [2.0f32, 3.0, 4.0, 5.0, 6.0, 7.0];
        let mut y = [0.0f32; 6];
        critic_targets(&b, &next, CriticTarget::Bootstrap, g, &mut y).unwrap();
        let boot = [
            1.0 + g * 2.0,
            -0.5,
            0.25 + g * 4.0,
            2.0 + g * 5.0,
            g * 6.0,
            1.5,
        ];
        for i in 0..6 {
            assert!(
                (y[i] - boot[i]).abs() < 1e-6,
                "row {i}: {} vs {}",
                y[i],
                boot[i]
            );
        }
        // Monte Carlo: env 0 rows 0, 2, 4; env 1 rows 1, 3, 5 (time-major).
        critic_targets(&b, &next, CriticTarget::MonteCarlo, g, &mut y).unwrap();
        let e0_t2 = 0.0 + g * 6.0; // last step, running: bootstrap V(s')
        let e0_t1 = 0.25 + g * 4.0; // truncated: bootstrap V(final obs)
        let e0_t0 = 1.0 + g * e0_t1;
        let e1_t2 = 1.5; // terminated
        let e1_t1 = 2.0 + g * e1_t2;
        let e1_t0 = -0.5; // terminated
        let mc = [e0_t0, e1_t0, e0_t1, e1_t1, e0_t2, e1_t2];
        for i in 0..6 {
            assert!(
                (y[i] - mc[i]).abs() < 1e-5,
                "row {i}: {} vs {}",
                y[i],
                mc[i]
            );
        }
        let values: Vec<f32> = (0..12).map(|i| 0.1 * i as f32).collect();
        let mut adv = [0.0f32; 6];
        td_advantages(&b, &values, g, false, &mut adv);
        for i in 0..6 {
            let v_next = if b.statuses[i].is_terminated() {
                0.0
            } else {
                values[6 + i]
            };
            let want = b.rewards[i] + g * v_next - values[i];
            assert!((adv[i] - want).abs() < 1e-6);
        }
        td_advantages(&b, &values, g, true, &mut adv);
        let mean: f32 = adv.iter().sum::<f32>() / 6.0;
        let var: f32 = adv.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / 5.0;
        assert!(mean.abs() < 1e-5 && (var - 1.0).abs() < 1e-4);
    }

    /// The critic loss's gradient on all rows of `b` (zeroed first); returns what it held
    /// fixed.
    fn critic_gradient(p: &mut Policy, b: &Transitions, config: &ActorCriticConfig) -> Fixed {
        let mut f = Fixed::default();
        f.evaluate(p, b, config, false).unwrap();
        let rows: Vec<usize> = (0..b.rows).collect();
        p.net_mut().zero_grad();
        let loss = AcLoss {
            buf: b,
            fixed: &f,
            terms: Terms::Critic,
        };
        let inv = loss.consts(&rows);
        loss.gradient(p, &rows, &inv, &mut Scratch::default())
            .unwrap();
        f
    }

    /// The actor loss's gradient (value coefficient `vf`) on all rows of `b`.
    fn actor_gradient(
        p: &mut Policy,
        b: &Transitions,
        config: &ActorCriticConfig,
        vf: f32,
    ) -> Fixed {
        let mut f = Fixed::default();
        f.evaluate(p, b, config, true).unwrap();
        let rows: Vec<usize> = (0..b.rows).collect();
        p.net_mut().zero_grad();
        let terms = Terms::Actor {
            ent_coef: config.ent_coef as f32,
            vf_coef: vf,
        };
        let loss = AcLoss {
            buf: b,
            fixed: &f,
            terms,
        };
        let inv = loss.consts(&rows);
        loss.gradient(p, &rows, &inv, &mut Scratch::default())
            .unwrap();
        f
    }

    /// Row shards split the update's gradient: their sum equals the one-pass gradient (up
    /// to the summation order), for both losses and both architectures.
    #[test]
    fn row_shards_sum_to_the_one_pass_gradient() {
        let cont = Space::box_f32(&[-2.0, -1.0], &[2.0, 1.0]).unwrap();
        let b = tiny_transitions(2);
        let config = ActorCriticConfig {
            gamma: 0.9,
            ent_coef: 0.05,
            ..ActorCriticConfig::default()
        };
        for arch in [Architecture::Separate, Architecture::Shared] {
            for actor in [false, true] {
                let mut p = tiny_policy(arch, &cont);
                let f = match actor {
                    false => critic_gradient(&mut p, &b, &config),
                    true => actor_gradient(&mut p, &b, &config, 0.5),
                };
                let whole = p.net().grads().to_vec();
                let inv = 1.0 / 6.0;
                let mut sum = vec![0.0f32; whole.len()];
                for rows in [&[0usize, 1, 2][..], &[3, 4, 5]] {
                    p.net_mut().zero_grad();
                    let mut sc = Scratch::default();
                    let terms = match actor {
                        true => Terms::Actor {
                            ent_coef: 0.05,
                            vf_coef: 0.5,
                        },
                        false => Terms::Critic,
                    };
                    let loss = AcLoss {
                        buf: &b,
                        fixed: &f,
                        terms,
                    };
                    loss.gradient(&mut p, rows, &inv, &mut sc).unwrap();
                    for (s, g) in sum.iter_mut().zip(p.net().grads()) {
                        *s += g;
                    }
                }
                let norm = whole.iter().map(|g| g.abs()).fold(0.0f32, f32::max);
                assert!(norm > 1e-3, "{arch:?} actor={actor}: a gradient to compare");
                for (k, (s, w)) in sum.iter().zip(&whole).enumerate() {
                    assert!(
                        (s - w).abs() <= 1e-6 * (1.0 + w.abs()),
                        "{arch:?} {actor} {k}: {s} vs {w}"
                    );
                }
            }
        }
    }

    /// With row shards a run is still a pure function of `(config, seed)`, and learns as
    /// the one-pass run does (the parameters differ only through the summation order).
    #[test]
    fn a_sharded_run_is_deterministic_and_close_to_one_pass() {
        let c = |shards| ActorCriticConfig {
            total_timesteps: 4_096,
            update_shards: shards,
            ..ActorCriticConfig::default()
        };
        let (a, b, one) = (
            ActorCritic::train(&c(2), 5).unwrap(),
            ActorCritic::train(&c(2), 5).unwrap(),
            ActorCritic::train(&c(1), 5).unwrap(),
        );
        assert_eq!(a.policy.net().params(), b.policy.net().params());
        let diff = a
            .policy
            .net()
            .params()
            .iter()
            .zip(one.policy.net().params())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(diff > 0.0 && diff < 1e-3, "max |Δθ| {diff}");
        let mut bad = c(1);
        bad.update_shards = 300;
        let e = bad.validate().unwrap_err().to_string();
        assert!(
            e.contains("update_shards = 300") && e.contains("n_steps = 256"),
            "{e}"
        );
    }

    /// Central finite differences of `loss(θ)` against the accumulated gradient.
    fn fd_compare(policy: &mut Policy, loss: &dyn Fn(&mut Policy) -> f64, what: &str) {
        let grads = policy.net().grads().to_vec();
        let n = grads.len();
        let mut checked = 0;
        for k in (0..n).step_by((n / 40).max(1)).chain([n - 1]) {
            let orig = policy.net().params()[k];
            let h = 1e-2f32;
            policy.net_mut().params_mut()[k] = orig + h;
            let lp = loss(policy);
            policy.net_mut().params_mut()[k] = orig - h;
            let lm = loss(policy);
            policy.net_mut().params_mut()[k] = orig;
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!(
                (fd - grads[k] as f64).abs() < 2e-2 * (1.0 + fd.abs()),
                "{what} param {k}: fd {fd} vs analytic {}",
                grads[k]
            );
            checked += 1;
        }
        assert!(checked > 10);
    }

    #[test]
    fn critic_and_actor_gradients_match_finite_differences() {
        let disc = Space::discrete(3).unwrap();
        let cont = Space::box_f32(&[-2.0, -1.0], &[2.0, 1.0]).unwrap();
        for arch in [Architecture::Separate, Architecture::Shared] {
            for (space, ad) in [(&disc, 1usize), (&cont, 2)] {
                let b = tiny_transitions(ad);
                for target in [CriticTarget::Bootstrap, CriticTarget::MonteCarlo] {
                    let config = ActorCriticConfig {
                        critic_target: target,
                        gamma: 0.9,
                        ent_coef: 0.05,
                        normalize_advantage: true,
                        ..ActorCriticConfig::default()
                    };
                    let mut p = tiny_policy(arch, space);

                    // Critic: ½ mean (V(s) - y)², y frozen at θ0.
                    let y = critic_gradient(&mut p, &b, &config).targets;
                    let critic_loss = |p: &mut Policy| {
                        let mut v = vec![0.0f32; 6];
                        p.values(&b.obs[..6 * 3], 6, &mut v).unwrap();
                        (0..6)
                            .map(|i| 0.5 * ((v[i] - y[i]) as f64).powi(2))
                            .sum::<f64>()
                            / 6.0
                    };
                    fd_compare(&mut p, &critic_loss, "critic");

                    // Actor (+ value term for the shared trunk), Â and y frozen at θ0.
                    let vf = if arch == Architecture::Shared {
                        0.5
                    } else {
                        0.0
                    };
                    let f = actor_gradient(&mut p, &b, &config, vf);
                    let (adv, y) = (f.advantages, f.targets);
                    let ent_coef = config.ent_coef;
                    let actor_loss = |p: &mut Policy| {
                        let (mut lp, mut h, mut v) = (vec![0.0; 6], vec![0.0; 6], vec![0.0; 6]);
                        p.evaluate_actions(
                            &b.obs[..18],
                            &b.actions[..6 * ad],
                            6,
                            &mut lp,
                            &mut h,
                            &mut v,
                        )
                        .unwrap();
                        (0..6)
                            .map(|i| {
                                -(adv[i] * lp[i]) as f64 - ent_coef * h[i] as f64
                                    + vf as f64 * 0.5 * ((v[i] - y[i]) as f64).powi(2)
                            })
                            .sum::<f64>()
                            / 6.0
                    };
                    fd_compare(&mut p, &actor_loss, "actor");
                }
            }
        }
    }

    #[test]
    fn parameter_groups_partition_the_buffer() {
        let cont = Space::box_f32(&[-2.0, -1.0], &[2.0, 1.0]).unwrap();
        let p = tiny_policy(Architecture::Separate, &cont);
        let opt = Optimizers::new(&p, &ActorCriticConfig::default()).unwrap();
        let critic = opt.critic.as_ref().unwrap();
        let n = p.net().num_params();
        let mut covered = vec![0u8; n];
        for r in opt.actor.ranges().iter().chain(critic.ranges()) {
            for c in &mut covered[r.clone()] {
                *c += 1;
            }
        }
        assert!(covered.iter().all(|&c| c == 1));
        // The actor group is the actor net plus the log-std at the end of the buffer.
        assert_eq!(opt.actor.ranges().len(), 2);
        assert_eq!(opt.actor.ranges()[1].end, n);
        // A shared trunk has one group covering the whole buffer.
        let shared = tiny_policy(Architecture::Shared, &cont);
        let one = Optimizers::new(&shared, &ActorCriticConfig::default()).unwrap();
        assert!(one.critic.is_none());
        assert_eq!(one.actor.ranges().len(), 1);
        assert_eq!(one.actor.ranges()[0], 0..shared.net().num_params());
        let lr = |g: &GroupOptimizer| g.optimizer.lr();
        assert_eq!((lr(&opt.actor), lr(critic)), (1e-3, 1e-3));

        // A critic-only step leaves the actor's parameters exactly as they were.
        let mut p = tiny_policy(Architecture::Separate, &cont);
        let mut opt = Optimizers::new(&p, &ActorCriticConfig::default()).unwrap();
        let before = p.net().params().to_vec();
        let b = tiny_transitions(2);
        let config = ActorCriticConfig {
            gamma: 0.9,
            ..ActorCriticConfig::default()
        };
        let fixed = critic_gradient(&mut p, &b, &config);
        let mut engine = Engine::new(EngineConfig::default(), &p, &opt.actor.optimizer).unwrap();
        let loss = AcLoss {
            buf: &b,
            fixed: &fixed,
            terms: Terms::Critic,
        };
        let c = opt.critic.as_mut().unwrap();
        let mut session = engine.session(&mut p, c, Some(0.5)).unwrap();
        session.step(&loss, &[0, 1, 2, 3, 4, 5]).unwrap();
        session.finish(&loss).unwrap();
        let after = p.net().params();
        for r in opt.actor.ranges() {
            assert_eq!(&before[r.clone()], &after[r.clone()]);
        }
        let cr = opt.critic.as_ref().unwrap().ranges()[0].clone();
        assert_ne!(&before[cr.clone()], &after[cr]);
    }
}
