//! Deep Q-Network (Mnih et al. 2015) as stable-baselines3's `DQN`, read top to bottom like
//! CleanRL's `dqn.py`: ε-greedy steps into a [`ReplayBuffer`], minibatch gradient steps on
//! the Huber (smooth L1) loss of `Q(s, a)` against `r + γ (1 − terminated) max_a' Q̄(s', a')`
//! with a target network `Q̄`, Adam (PyTorch's defaults, as SB3's `DQNPolicy`), global-norm
//! clipping at `max_grad_norm`. Options: Double DQN (van Hasselt et al. 2016: the online
//! network picks `a'`, the target network values it) and the dueling head (Wang et al.
//! 2016: `Q = V + A − mean_a A`).
//!
//! # SB3's counters, and the choices made here
//! - One *update* is one rollout of `train_freq` vector steps (`train_freq · num_envs` env
//!   steps, SB3's `train_freq` in `"step"` units with `n_envs` envs), then, once
//!   `global_step > learning_starts`, `gradient_steps` gradient steps (`-1`: as many as env
//!   steps in the rollout). The run ends at the first update boundary at or past
//!   `total_timesteps`, as SB3's `learn` does.
//! - Actions are uniform random while `global_step < learning_starts`, then ε-greedy with
//!   `ε = get_linear_fn(initial, final, fraction)(1 − global_step / total_timesteps)`
//!   evaluated before each vector step (SB3 evaluates it after each step and starts at
//!   ε = 0: the two differ only in the very first step). Each env draws its own ε coin
//!   (SB3 draws one for the whole vector env; with one env they are the same rule).
//! - The target network is updated every `max(target_update_interval / num_envs, 1)`
//!   vector steps, counted over the whole run (SB3's `_n_calls`), as a copy (`tau = 1`) or
//!   Polyak averaging `Q̄ ← (1 − τ) Q̄ + τ Q` (SB3's `polyak_update`).
//!
//! # The network
//! The Q-network is a [`Policy`] with a shared trunk (`policy.architecture = "shared"`): the
//! trunk is the MLP's hidden layers, the policy head gives `Q(s, ·)` (or, dueling, the
//! advantages `A(s, ·)`, with the value head giving `V(s)`). The policy's deterministic
//! action (its categorical mode) is then the greedy action `argmax_a Q(s, a)` with or without
//! dueling (`V` and `mean A` do not depend on `a`), so evaluation, the run folder, `rlforge
//! eval` and saved models work unchanged. Without dueling the value head (one unit) is
//! unused: it gets no gradient and Adam leaves it as initialised. Layers are initialised as
//! PyTorch's `nn.Linear` (SB3's `QNetwork` has no orthogonal init).
//!
//! # Checkpoints
//! The harness's checkpoint holds the online network, Adam and the generator; the target
//! network and the replay buffer go beside it, in `<checkpoint>.replay.safetensors`
//! ([`replay_state_path`]), written at the same boundary and checked against it (update and
//! step) on resume, so a resumed run is bit-identical to one that never stopped.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use rlforge_core::{ActionsRef, Rng, Space};
use rlforge_nn::optim::{Adam, AdamConfig, AnyOptimizer, Optimizer, clip_checked};
use rlforge_nn::{Activation, ActorCritic, Architecture, Parameters};

use crate::algo::Algorithm;
use crate::config::{Common, check_common, check_non_negative, check_unit, set_field};
use crate::error::{AgentsError, Result, invalid};
use crate::policy::{Policy, PolicyConfig};
use crate::replay::{Batch, ReplayBuffer};
use crate::rollout::{Normalizer, check_step};
use crate::train::{Control, Learner, Limit, RunOptions, TrainResult, UpdateMetrics, setup};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// DQN hyperparameters, named as SB3's `DQN`. Defaults are SB3's (`net_arch [64, 64]`,
/// ReLU); rl-baselines3-zoo's tuned values are the presets (`presets/dqn/<EnvId>.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Registry id of the env.
    pub env_id: String,
    /// Total env steps (all envs); the run ends at the first update boundary at or past it.
    pub total_timesteps: u64,
    /// Parallel envs.
    pub num_envs: usize,
    /// Adam learning rate (constant).
    pub learning_rate: f64,
    /// Adam epsilon (PyTorch's default 1e-8, as SB3's `DQNPolicy` keeps it).
    pub adam_eps: f64,
    /// Replay capacity in transitions (all envs).
    pub buffer_size: usize,
    /// Env steps of uniform random actions before learning; gradient steps start once
    /// `global_step > learning_starts`.
    pub learning_starts: u64,
    /// Transitions per gradient step.
    pub batch_size: usize,
    /// Target-network update coefficient: 1 copies, `< 1` is Polyak averaging.
    pub tau: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Vector steps per rollout (each env steps this many times per update).
    pub train_freq: u64,
    /// Gradient steps after each rollout; `-1`: as many as env steps in the rollout.
    pub gradient_steps: i64,
    /// Env steps (all envs) between target-network updates (every
    /// `max(target_update_interval / num_envs, 1)` vector steps, as SB3).
    pub target_update_interval: u64,
    /// Fraction of `total_timesteps` over which ε falls linearly to its final value.
    pub exploration_fraction: f64,
    /// ε at the start.
    pub exploration_initial_eps: f64,
    /// ε after `exploration_fraction` of the run.
    pub exploration_final_eps: f64,
    /// Global gradient-norm limit.
    pub max_grad_norm: f64,
    /// Double DQN targets: `Q̄(s', argmax_a' Q(s', a'))`.
    pub double_q: bool,
    /// Dueling head: `Q = V + A − mean_a A` (value and policy heads on the shared trunk).
    pub dueling: bool,
    /// Bootstrap truncated episodes from `Q(final obs)` (SB3's replay-buffer flag).
    #[serde(alias = "bootstrap_truncation")]
    pub handle_timeout_termination: bool,
    /// Threads stepping the envs (results do not depend on it).
    pub env_threads: usize,
    /// Checkpoint boundary every this many updates (0: never); envs are reset there.
    pub checkpoint_every: u64,
    /// Where checkpoints are written at each boundary, if anywhere.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_path: Option<PathBuf>,
    /// Network shape (`architecture` must be `"shared"`: the trunk with a Q head).
    pub policy: PolicyConfig,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            env_id: "CartPole-v1".into(),
            total_timesteps: 100_000,
            num_envs: 1,
            learning_rate: 1e-4,
            adam_eps: 1e-8,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 32,
            tau: 1.0,
            gamma: 0.99,
            train_freq: 4,
            gradient_steps: 1,
            target_update_interval: 10_000,
            exploration_fraction: 0.1,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            max_grad_norm: 10.0,
            double_q: false,
            dueling: false,
            handle_timeout_termination: true,
            env_threads: 1,
            checkpoint_every: 0,
            checkpoint_path: None,
            policy: PolicyConfig {
                hidden: vec![64, 64],
                activation: Activation::Relu,
                architecture: Architecture::Shared,
                ..PolicyConfig::default()
            },
        }
    }
}

impl DqnConfig {
    /// rl-baselines3-zoo's `hyperparams/dqn.yml` entry for CartPole-v1 (the preset
    /// `presets/dqn/CartPole-v1.toml`).
    pub fn zoo_cartpole() -> Self {
        Self {
            total_timesteps: 50_000,
            learning_rate: 2.3e-3,
            batch_size: 64,
            buffer_size: 100_000,
            learning_starts: 1000,
            gamma: 0.99,
            target_update_interval: 10,
            train_freq: 256,
            gradient_steps: 128,
            exploration_fraction: 0.16,
            exploration_final_eps: 0.04,
            policy: PolicyConfig {
                hidden: vec![256, 256],
                ..Self::default().policy
            },
            ..Self::default()
        }
    }

    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field; returns the gradient steps per update.
    pub fn validate(&self) -> Result<u64> {
        check_common(&Common {
            env_id: &self.env_id,
            counts: &[
                ("total_timesteps", self.total_timesteps),
                ("num_envs", self.num_envs as u64),
                ("buffer_size", self.buffer_size as u64),
                ("batch_size", self.batch_size as u64),
                ("train_freq", self.train_freq),
                ("target_update_interval", self.target_update_interval),
                ("env_threads", self.env_threads as u64),
            ],
            learning_rate: self.learning_rate,
            gamma: self.gamma,
            ent_coef: 0.0,
            vf_coef: 0.0,
            max_grad_norm: Some(self.max_grad_norm),
            adam_eps: Some(self.adam_eps),
        })?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(invalid("tau", self.tau, "a value in (0, 1] (1: hard copy)"));
        }
        check_unit("exploration_fraction", self.exploration_fraction)?;
        check_unit("exploration_initial_eps", self.exploration_initial_eps)?;
        check_unit("exploration_final_eps", self.exploration_final_eps)?;
        check_non_negative("adam_eps", self.adam_eps)?;
        self.policy.validate()?;
        if self.policy.architecture != Architecture::Shared || self.policy.hidden.is_empty() {
            return Err(invalid(
                "policy.architecture",
                format!(
                    "{:?} with hidden {:?}",
                    self.policy.architecture, self.policy.hidden
                ),
                "\"shared\" with at least one hidden layer (the Q-network is the trunk with a Q head)",
            ));
        }
        let per_rollout = self.train_freq * self.num_envs as u64;
        match self.gradient_steps {
            -1 => Ok(per_rollout),
            g if g >= 0 => Ok(g as u64),
            g => Err(invalid(
                "gradient_steps",
                g,
                "a count >= 0, or -1 for as many as env steps per rollout",
            )),
        }
    }
}

/// SB3's `get_linear_fn(start, end, end_fraction)` at `progress_remaining`: `start` moving
/// linearly to `end` over the first `end_fraction` of the run, then `end`.
pub fn linear_schedule(start: f64, end: f64, end_fraction: f64, progress_remaining: f64) -> f64 {
    let done = 1.0 - progress_remaining;
    if done > end_fraction || end_fraction == 0.0 {
        end
    } else {
        start + done * (end - start) / end_fraction
    }
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// DQN behind the [`Algorithm`] contract.
#[derive(Clone, Copy, Debug, Default)]
pub struct Dqn;

impl Algorithm for Dqn {
    type Config = DqnConfig;
    const NAME: &'static str = "dqn";
    const DESCRIPTION: &'static str =
        "Deep Q-Network (SB3's DQN; Double DQN and dueling head as options)";

    fn validate(config: &DqnConfig) -> Result<()> {
        config.validate().map(|_| ())
    }

    fn steps_per_update(config: &DqnConfig) -> u64 {
        config.train_freq * config.num_envs as u64
    }

    /// Trains from `config` and `seed` with the run options (callback, env factory,
    /// resume point): a pure function of `(config, seed)`.
    fn train_with(config: &DqnConfig, seed: u64, opts: RunOptions<'_>) -> Result<TrainResult> {
        let gradient_steps = config.validate()?;
        let (mut venv, mut policy, mut rng, mut run) =
            setup::<Dqn>(config, Limit::Steps(config.total_timesteps), seed, opts)?;
        let n_actions = match venv.single_action_space() {
            Space::Discrete(d) => d.n() as usize,
            other => {
                return Err(AgentsError::UnsupportedSpace {
                    algo: "DQN",
                    which: "action",
                    space: other.to_string(),
                    expected: "Discrete",
                });
            }
        };
        init_torch_default(policy.net_mut(), &mut Rng::child(seed, 2));
        let adam = AdamConfig {
            lr: config.learning_rate,
            eps: config.adam_eps,
            ..AdamConfig::default()
        };
        let mut optimizer = AnyOptimizer::Adam(Adam::new(adam, policy.net().num_params())?);
        let mut target = policy.net().clone();
        let (n, od) = (venv.num_envs(), venv.obs_dim());
        let mut buffer = ReplayBuffer::new(config.buffer_size, od, 1)?;
        buffer.handle_timeout_termination = config.handle_timeout_termination;
        let normalizer = Normalizer::new(od, n, false, false, config.gamma);
        if let Some(s) = run.resume::<DqnConfig>(&mut policy)? {
            (optimizer, rng) = (s.optimizer, s.rng);
            let path = run.resume_path().map(replay_state_path).unwrap_or_default();
            (target, buffer) = load_replay_state(&path, &policy, (s.update, s.global_step))?;
        }
        venv.reset(Some(run.reset_seed()))?;
        let mut obs = venv.observations().to_vec();
        let mut actions = vec![0.0f32; n];
        let mut env_actions = vec![0i64; n];
        let start = match venv.single_action_space() {
            Space::Discrete(d) => d.start(),
            _ => 0,
        };
        let target_every = (config.target_update_interval / n as u64).max(1);
        let heads = Heads {
            n_actions,
            gamma: config.gamma as f32,
            double_q: config.double_q,
            dueling: config.dueling,
        };
        let mut scratch = Scratch::default();
        let mut batch = Batch::default();

        let (mut episode_returns, mut episode_lengths) = (Vec::new(), Vec::new());
        while run.next_update() {
            episode_returns.clear();
            episode_lengths.clear();
            // Rollout: train_freq steps of every env, ε-greedy, into the replay buffer.
            for _ in 0..config.train_freq {
                let eps = linear_schedule(
                    config.exploration_initial_eps,
                    config.exploration_final_eps,
                    config.exploration_fraction,
                    run.progress_remaining(),
                );
                let warmup = run.global_step < config.learning_starts;
                select_actions(
                    policy.net_mut(),
                    &obs,
                    if warmup { 1.0 } else { eps },
                    n_actions,
                    &mut rng,
                    &mut scratch,
                    &mut actions,
                )?;
                for (e, &a) in env_actions.iter_mut().zip(&actions) {
                    *e = a as i64 + start;
                }
                venv.step(ActionsRef::Discrete(&env_actions))?;
                check_step(venv.as_ref()).map_err(|e| e.at_update(run.update))?;
                run.global_step += n as u64;
                buffer.add_step(
                    &obs,
                    &actions,
                    venv.rewards(),
                    venv.statuses(),
                    venv.observations(),
                    venv.final_observations(),
                )?;
                for (i, s) in venv.statuses().iter().enumerate() {
                    if s.is_done() {
                        episode_returns.push(venv.episode_returns()[i]);
                        episode_lengths.push(venv.episode_lengths()[i]);
                    }
                }
                obs.copy_from_slice(venv.observations());
                // Target network: every target_update_interval env steps (SB3's `_n_calls`).
                if (run.global_step / n as u64) % target_every == 0 {
                    update_target(&mut target, policy.net(), config.tau as f32);
                }
            }

            // Update: gradient steps on minibatches sampled from the buffer.
            let (mut loss_sum, mut steps, mut norm) = (0.0, 0u64, 0.0f32);
            if run.global_step > config.learning_starts {
                for _ in 0..gradient_steps {
                    buffer.sample(config.batch_size, &mut rng, &mut batch)?;
                    let net = policy.net_mut();
                    net.zero_grad();
                    let loss = dqn_gradient(net, &mut target, &batch, &heads, &mut scratch)
                        .map_err(|e| e.at_update(run.update))?;
                    let (params, grads) = net.params_and_grads_mut();
                    norm = clip_checked(grads, Some(config.max_grad_norm as f32))
                        .map_err(|e| AgentsError::from(e).at_update(run.update))?;
                    optimizer.step(params, grads)?;
                    loss_sum += loss;
                    steps += 1;
                }
            }

            // Logging (the Q loss is reported as the value loss: mean over the gradient steps).
            let m = UpdateMetrics {
                episode_returns: episode_returns.clone(),
                episode_lengths: episode_lengths.clone(),
                value_loss: if steps > 0 {
                    loss_sum / steps as f64
                } else {
                    0.0
                },
                learning_rate: config.learning_rate,
                grad_norm: norm as f64,
                ..run.metrics()
            };
            let learner = Learner {
                policy: &policy,
                rng: &rng,
                optimizer: &optimizer,
                normalizer: &normalizer,
            };
            if let Some(s) = run.checkpoint(&m, config, learner)? {
                if let Some(path) = &config.checkpoint_path {
                    let at = (m.update, m.global_step);
                    save_replay_state(&replay_state_path(path), &target, &buffer, at)?;
                }
                venv.reset(Some(s))?;
                obs.copy_from_slice(venv.observations());
            }
            if run.notify(m, &policy, &normalizer)? == Control::Stop {
                break;
            }
        }
        run.finish(policy, normalizer)
    }
}

crate::run_config!(DqnConfig, envs);

/// Where the target network and replay buffer of the checkpoint at `checkpoint` are
/// written: `latest.safetensors` → `latest.replay.safetensors`.
pub fn replay_state_path(checkpoint: &Path) -> PathBuf {
    checkpoint.with_extension("replay.safetensors")
}

// ---------------------------------------------------------------------------------------
// Pieces: initialisation, action selection, target update, the loss and its gradient
// ---------------------------------------------------------------------------------------

/// Re-initialises every linear layer as PyTorch's `nn.Linear` does (weights and biases
/// uniform in `±1/sqrt(fan_in)`), tensor by tensor.
fn init_torch_default(net: &mut ActorCritic, rng: &mut Rng) {
    let tensors = net.tensors();
    let params = net.params_mut();
    let mut bound = 1.0;
    for t in tensors {
        if t.shape.len() == 2 {
            bound = 1.0 / (t.shape[1] as f64).sqrt();
        }
        for p in &mut params[t.range()] {
            *p = rng.uniform_range(-bound, bound) as f32;
        }
    }
}

/// The output heads and what the loss needs of them.
#[derive(Clone, Copy, Debug)]
struct Heads {
    n_actions: usize,
    gamma: f32,
    double_q: bool,
    dueling: bool,
}

/// Reused vectors of the loss and of action selection.
#[derive(Clone, Debug, Default)]
struct Scratch {
    q: Vec<f32>,
    q_next: Vec<f32>,
    best_next: Vec<usize>,
    y: Vec<f32>,
    d_out: Vec<f32>,
    d_v: Vec<f32>,
}

/// `Q(s, ·)` of `batch` rows from the heads' outputs: the policy head itself, or, dueling,
/// `V + A − mean_a A`.
fn q_values(out: &[f32], v: &[f32], n: usize, dueling: bool, q: &mut Vec<f32>) {
    q.clear();
    q.extend_from_slice(out);
    if dueling {
        for (row, &vi) in q.chunks_exact_mut(n).zip(v) {
            let mean = row.iter().sum::<f32>() / n as f32;
            for x in row {
                *x = vi + *x - mean;
            }
        }
    }
}

/// The greedy action of each row (lowest index among ties, as `torch.argmax`).
fn argmax_rows(q: &[f32], n: usize, out: &mut Vec<usize>) {
    out.clear();
    out.extend(q.chunks_exact(n).map(|z| {
        let mut best = 0;
        for j in 1..n {
            if z[j] > z[best] {
                best = j;
            }
        }
        best
    }));
}

/// ε-greedy actions for the envs' observations: each env draws its coin; the greedy
/// actions come from one forward pass over every env (only when some env exploits).
fn select_actions(
    net: &mut ActorCritic,
    obs: &[f32],
    eps: f64,
    n_actions: usize,
    rng: &mut Rng,
    s: &mut Scratch,
    actions: &mut [f32],
) -> Result<()> {
    let n = actions.len();
    let mut greedy = false;
    for a in actions.iter_mut() {
        if rng.uniform() < eps {
            *a = rng.index(n_actions) as f32;
        } else {
            *a = f32::NAN;
            greedy = true;
        }
    }
    if greedy {
        // argmax A = argmax Q with or without the dueling head (V and mean A are constant
        // in a): the policy head alone decides.
        let (out, _) = net.forward(obs, n)?;
        argmax_rows(out, n_actions, &mut s.best_next);
        for (a, &b) in actions.iter_mut().zip(&s.best_next) {
            if a.is_nan() {
                *a = b as f32;
            }
        }
    }
    Ok(())
}

/// SB3's `polyak_update`: `Q̄ ← (1 − τ) Q̄ + τ Q` (as torch: `Q̄ · (1 − τ)`, then
/// `+ τ · Q`); `τ = 1` copies.
fn update_target(target: &mut ActorCritic, online: &ActorCritic, tau: f32) {
    let t = target.params_mut();
    if tau == 1.0 {
        t.copy_from_slice(online.params());
    } else {
        for (x, &p) in t.iter_mut().zip(online.params()) {
            *x = *x * (1.0 - tau) + tau * p;
        }
    }
}

/// The Huber (smooth L1, `β = 1`) loss of one error and its derivative.
fn huber(d: f32) -> (f32, f32) {
    if d.abs() < 1.0 {
        (0.5 * d * d, d)
    } else {
        (d.abs() - 0.5, d.signum())
    }
}

/// The TD targets `y = r + γ (1 − terminated) Q̄(s', a')` of `batch`, with
/// `a' = argmax Q̄(s', ·)` or, Double DQN, `argmax Q(s', ·)` of the online network.
fn td_targets(
    online: &mut ActorCritic,
    target: &mut ActorCritic,
    batch: &Batch,
    h: &Heads,
    s: &mut Scratch,
) -> Result<()> {
    let (m, n) = (batch.len(), h.n_actions);
    if h.double_q {
        let (out, v) = online.forward(&batch.next_obs, m)?;
        q_values(out, v, n, h.dueling, &mut s.q);
        argmax_rows(&s.q, n, &mut s.best_next);
    }
    let (out, v) = target.forward(&batch.next_obs, m)?;
    q_values(out, v, n, h.dueling, &mut s.q_next);
    if !h.double_q {
        argmax_rows(&s.q_next, n, &mut s.best_next);
    }
    s.y.clear();
    for i in 0..m {
        let next = s.q_next[i * n + s.best_next[i]];
        s.y.push(batch.rewards[i] + (1.0 - batch.terminated[i]) * h.gamma * next);
    }
    Ok(())
}

/// One DQN gradient: the TD targets (no gradient through them), then
/// `L = mean_i huber(Q(s_i, a_i) − y_i)` (SB3's `F.smooth_l1_loss`), its gradient added to
/// `online`'s gradient buffer. Returns `L`.
fn dqn_gradient(
    online: &mut ActorCritic,
    target: &mut ActorCritic,
    batch: &Batch,
    h: &Heads,
    s: &mut Scratch,
) -> Result<f64> {
    td_targets(online, target, batch, h, s)?;
    let (m, n) = (batch.len(), h.n_actions);
    let (out, v) = online.forward(&batch.obs, m)?;
    q_values(out, v, n, h.dueling, &mut s.q);
    let inv = 1.0 / m as f32;
    s.d_out.clear();
    s.d_out.resize(m * n, 0.0);
    s.d_v.clear();
    s.d_v.resize(m, 0.0);
    let mut loss = 0.0f64;
    for i in 0..m {
        let a = batch.actions[i] as usize;
        let (l, g) = huber(s.q[i * n + a] - s.y[i]);
        loss += l as f64;
        let g = g * inv;
        if h.dueling {
            // Q_ia = V_i + A_ia − mean_j A_ij.
            s.d_v[i] = g;
            for j in 0..n {
                s.d_out[i * n + j] = g * (if j == a { 1.0 } else { 0.0 } - 1.0 / n as f32);
            }
        } else {
            s.d_out[i * n + a] = g;
        }
    }
    let d_v = h.dueling.then_some(s.d_v.as_slice());
    online.backward(Some(&s.d_out), d_v)?;
    Ok(loss / m as f64)
}

// ---------------------------------------------------------------------------------------
// The replay state beside the checkpoint
// ---------------------------------------------------------------------------------------

/// Writes the target network and the replay buffer of the run after update `at = (update,
/// global_step)` to `path` (atomically, sealed).
fn save_replay_state(
    path: &Path,
    target: &ActorCritic,
    buffer: &ReplayBuffer,
    (update, global_step): (u64, u64),
) -> Result<()> {
    let meta = serde_json::json!({ "update": update, "global_step": global_step });
    let bytes = buffer.to_bytes(&[("target", target.params())], meta)?;
    rlforge_nn::io::write_atomic(path, &bytes)?;
    Ok(())
}

/// Reads [`save_replay_state`]'s file for the checkpoint at `at = (update, global_step)`:
/// the target network (shaped as `policy`'s) and the buffer.
fn load_replay_state(
    path: &Path,
    policy: &Policy,
    at: (u64, u64),
) -> Result<(ActorCritic, ReplayBuffer)> {
    let bytes = std::fs::read(path).map_err(|source| AgentsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let (buffer, extra, meta) = ReplayBuffer::from_bytes(&bytes, path)?;
    let found = (
        meta.get("update").and_then(|v| v.as_u64()),
        meta.get("global_step").and_then(|v| v.as_u64()),
    );
    if found != (Some(at.0), Some(at.1)) {
        return Err(AgentsError::CheckpointMismatch {
            path: path.to_path_buf(),
            field: "update",
            expected: format!("update {} at step {} (the checkpoint's)", at.0, at.1),
            found: format!("{found:?}"),
        });
    }
    let mut target = policy.net().clone();
    match extra.get("target") {
        Some(t) if t.len() == target.num_params() => target.params_mut().copy_from_slice(t),
        t => {
            return Err(AgentsError::CheckpointMismatch {
                path: path.to_path_buf(),
                field: "target",
                expected: format!("{} target-network parameters", target.num_params()),
                found: format!("{:?}", t.map(Vec::len)),
            });
        }
    }
    Ok((target, buffer))
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_nn::ActorCriticSpec;

    #[test]
    fn defaults_are_sb3s_and_validation_names_fields() {
        assert_eq!(DqnConfig::default().validate().unwrap(), 1);
        let mut c = DqnConfig::zoo_cartpole();
        assert_eq!(c.validate().unwrap(), 128);
        c.gradient_steps = -1;
        c.num_envs = 2;
        assert_eq!(c.validate().unwrap(), 512);
        for (k, v, needle) in [
            ("learning_rate", "0", "learning_rate = 0"),
            ("gamma", "1.5", "gamma = 1.5"),
            ("tau", "0", "tau = 0"),
            ("tau", "1.5", "tau = 1.5"),
            ("train_freq", "0", "train_freq = 0"),
            ("batch_size", "0", "batch_size = 0"),
            ("buffer_size", "0", "buffer_size = 0"),
            ("gradient_steps", "-2", "gradient_steps = -2"),
            (
                "exploration_final_eps",
                "1.1",
                "exploration_final_eps = 1.1",
            ),
            (
                "exploration_fraction",
                "-0.1",
                "exploration_fraction = -0.1",
            ),
            ("max_grad_norm", "0", "max_grad_norm = 0"),
            ("target_update_interval", "0", "target_update_interval = 0"),
            ("policy.architecture", "separate", "policy.architecture"),
        ] {
            let mut c = DqnConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{k}={v}: {e}");
        }
        let e = DqnConfig::default().set("gama", "0.9").unwrap_err();
        assert!(e.to_string().contains("gama"), "{e}");
    }

    /// SB3's `get_linear_fn`: start, the midpoint of the fraction, and the end value after.
    #[test]
    fn linear_schedule_is_sb3s() {
        let f = |p| linear_schedule(1.0, 0.05, 0.1, p);
        assert_eq!(f(1.0), 1.0);
        assert!((f(0.95) - (1.0 + 0.05 * (0.05 - 1.0) / 0.1)).abs() < 1e-12);
        assert_eq!(f(0.5), 0.05);
        assert_eq!(linear_schedule(1.0, 0.2, 0.0, 1.0), 0.2);
    }

    fn net(dueling_obs: usize, n: usize, seed: u64) -> ActorCritic {
        let spec = ActorCriticSpec {
            obs_dim: dueling_obs,
            policy_dim: n,
            hidden: vec![8, 6],
            activation: Activation::Relu,
            architecture: Architecture::Shared,
            ..ActorCriticSpec::default()
        };
        let mut net = ActorCritic::new(spec, &mut Rng::seed_from_u64(seed)).unwrap();
        init_torch_default(&mut net, &mut Rng::seed_from_u64(seed + 100));
        net
    }

    fn hand_batch(m: usize, od: usize, n: usize) -> Batch {
        let mut b = Batch::default();
        for i in 0..m {
            b.indices.push(i);
            for j in 0..od {
                b.obs.push(((i * od + j) as f32 * 0.77).sin());
                b.next_obs.push(((i * od + j) as f32 * 0.53 + 1.0).cos());
            }
            b.actions.push((i % n) as f32);
            // Rewards spread so some errors fall on each side of Huber's kink.
            b.rewards.push((i as f32 - 2.0) * 0.9);
            b.terminated.push(if i % 3 == 2 { 1.0 } else { 0.0 });
        }
        b
    }

    /// An f64 reference of the network: the shared trunk (ReLU), the policy head and the
    /// value head, from the flat parameters and the tensor layout.
    fn forward_f64(net: &ActorCritic, params: &[f64], x: &[f64]) -> (Vec<f64>, f64) {
        let tensors = net.tensors();
        let layer = |wi: usize, input: &[f64], relu: bool| -> Vec<f64> {
            let (w, b) = (&tensors[wi], &tensors[wi + 1]);
            let (out, inp) = (w.shape[0], w.shape[1]);
            (0..out)
                .map(|o| {
                    let mut z = params[b.offset + o];
                    for k in 0..inp {
                        z += params[w.offset + o * inp + k] * input[k];
                    }
                    if relu { z.max(0.0) } else { z }
                })
                .collect()
        };
        // Tensors: trunk layers (weight, bias) × 2, policy head, value head.
        let h1 = layer(0, x, true);
        let h2 = layer(2, &h1, true);
        (layer(4, &h2, false), layer(6, &h2, false)[0])
    }

    /// The loss of `batch` in f64 from first principles (targets from `target_params`).
    fn loss_f64(
        net: &ActorCritic,
        params: &[f64],
        target_params: &[f64],
        b: &Batch,
        h: &Heads,
        od: usize,
    ) -> f64 {
        let n = h.n_actions;
        let q = |p: &[f64], x: &[f32]| -> Vec<f64> {
            let x: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            let (a, v) = forward_f64(net, p, &x);
            if h.dueling {
                let mean = a.iter().sum::<f64>() / n as f64;
                a.iter().map(|ai| v + ai - mean).collect()
            } else {
                a
            }
        };
        let argmax = |z: &[f64]| (0..n).fold(0, |best, j| if z[j] > z[best] { j } else { best });
        let mut total = 0.0;
        for i in 0..b.len() {
            let next = &b.next_obs[i * od..(i + 1) * od];
            let qt = q(target_params, next);
            let a_next = if h.double_q {
                argmax(&q(params, next))
            } else {
                argmax(&qt)
            };
            let y =
                b.rewards[i] as f64 + (1.0 - b.terminated[i] as f64) * h.gamma as f64 * qt[a_next];
            let d = q(params, &b.obs[i * od..(i + 1) * od])[b.actions[i] as usize] - y;
            total += if d.abs() < 1.0 {
                0.5 * d * d
            } else {
                d.abs() - 0.5
            };
        }
        total / b.len() as f64
    }

    /// The analytic gradient (f32) matches central finite differences of an independent
    /// f64 implementation of the loss, in every parameter, for plain, Double and dueling
    /// DQN; the reported loss matches the f64 loss.
    #[test]
    fn gradient_matches_finite_differences_of_an_f64_loss() {
        let (od, n, m) = (3, 3, 8);
        let b = hand_batch(m, od, n);
        for (double_q, dueling) in [(false, false), (true, false), (false, true), (true, true)] {
            let h = Heads {
                n_actions: n,
                gamma: 0.9,
                double_q,
                dueling,
            };
            let mut online = net(od, n, 1);
            let mut target = net(od, n, 2);
            online.zero_grad();
            let mut s = Scratch::default();
            let loss = dqn_gradient(&mut online, &mut target, &b, &h, &mut s).unwrap();
            let p64: Vec<f64> = online.params().iter().map(|&x| x as f64).collect();
            let t64: Vec<f64> = target.params().iter().map(|&x| x as f64).collect();
            let reference = loss_f64(&online, &p64, &t64, &b, &h, od);
            assert!((loss - reference).abs() < 1e-5, "{loss} vs {reference}");
            let grads = online.grads().to_vec();
            let mut checked = 0;
            for k in 0..p64.len() {
                let eps = 1e-6;
                let mut p = p64.clone();
                p[k] += eps;
                let lp = loss_f64(&online, &p, &t64, &b, &h, od);
                p[k] -= 2.0 * eps;
                let lm = loss_f64(&online, &p, &t64, &b, &h, od);
                let fd = (lp - lm) / (2.0 * eps);
                assert!(
                    (fd - grads[k] as f64).abs() < 1e-4 + 1e-3 * fd.abs(),
                    "double {double_q} dueling {dueling} param {k}: fd {fd} vs {}",
                    grads[k]
                );
                checked += (fd != 0.0) as usize;
            }
            // Not a vacuous check: a good part of the parameters carry gradient (not the
            // value head without dueling, nor the weights of ReLUs dead on this batch).
            assert!(checked > p64.len() / 3, "{checked} of {}", p64.len());
        }
    }

    /// Double DQN's targets on a hand-built batch: the online network picks `a'`, the target
    /// network values it; plain DQN takes the target's max. Computed from the two networks'
    /// own outputs, and the two rules differ on this batch.
    #[test]
    fn double_dqn_targets_use_the_online_argmax() {
        let (od, n, m) = (3, 3, 8);
        let b = hand_batch(m, od, n);
        let mut online = net(od, n, 5);
        let mut target = net(od, n, 6);
        let q_of = |net: &mut ActorCritic| {
            let (out, _) = net.forward(&b.next_obs, m).unwrap();
            out.to_vec()
        };
        let (qo, qt) = (q_of(&mut online), q_of(&mut target));
        let mut differ = 0;
        for double_q in [false, true] {
            let h = Heads {
                n_actions: n,
                gamma: 0.97,
                double_q,
                dueling: false,
            };
            let mut s = Scratch::default();
            td_targets(&mut online, &mut target, &b, &h, &mut s).unwrap();
            for i in 0..m {
                let row = |q: &[f32]| q[i * n..(i + 1) * n].to_vec();
                let pick = |z: &[f32]| (0..n).fold(0, |bst, j| if z[j] > z[bst] { j } else { bst });
                let a = if double_q {
                    pick(&row(&qo))
                } else {
                    pick(&row(&qt))
                };
                if pick(&row(&qo)) != pick(&row(&qt)) {
                    differ += 1;
                }
                let want = b.rewards[i] + (1.0 - b.terminated[i]) * 0.97 * qt[i * n + a];
                assert_eq!(
                    s.y[i].to_bits(),
                    want.to_bits(),
                    "double {double_q} row {i}"
                );
                if b.terminated[i] == 1.0 {
                    assert_eq!(s.y[i], b.rewards[i]);
                }
            }
        }
        assert!(differ > 0, "the batch must tell the two rules apart");
    }

    /// Polyak averaging as torch computes it; τ = 1 copies.
    #[test]
    fn target_update_is_polyak_or_a_copy() {
        let online = net(3, 2, 1);
        let mut target = net(3, 2, 2);
        let before = target.params().to_vec();
        update_target(&mut target, &online, 0.25);
        for ((t, b), p) in target.params().iter().zip(&before).zip(online.params()) {
            assert_eq!(t.to_bits(), (b * 0.75 + 0.25 * p).to_bits());
        }
        update_target(&mut target, &online, 1.0);
        assert_eq!(target.params(), online.params());
    }

    /// A continuous action space is refused, naming DQN and the space.
    #[test]
    fn continuous_actions_are_refused() {
        let c = DqnConfig {
            env_id: "Pendulum-v1".into(),
            total_timesteps: 8,
            ..DqnConfig::default()
        };
        let e = Dqn::train(&c, 0).unwrap_err().to_string();
        assert!(e.contains("DQN") && e.contains("Discrete"), "{e}");
    }
}
