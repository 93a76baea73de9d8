//! Tabular temporal-difference learning on an [`MdpEnv`] (Sutton & Barto, *Reinforcement
//! Learning*, 2nd ed., ch. 6, 7 and 12): TD(0) and TD(λ) evaluation of a given policy
//! (accumulating or replacing traces), and the control methods Q-learning, SARSA, Expected
//! SARSA and n-step SARSA with ε-greedy behaviour.
//!
//! # Conventions
//! * Tables are laid out **per row of the env's model** (one entry per available
//!   `(state, action)` pair, the layout of [`rlforge_mdp::solve`]): `q[mdp.row(s, a)]`, so a
//!   learned `q` compares directly with [`Solution::q`](rlforge_mdp::solve::Solution) and
//!   [`per_row_table`](rlforge_mdp::solve::per_row_table) turns it into an `S x A` table.
//!   `v` has one entry per state. Terminal states keep value 0.
//! * The state is read from the env itself ([`MdpEnv::state`]), so any observation encoding
//!   works; the agent never reads the model's transition table, only which actions each
//!   state offers.
//! * **Terminal vs truncated** (SB3 issue #633): a `Terminated` step's target is `r`; a
//!   step cut by the time limit ([`TdConfig::max_episode_steps`], a
//!   [`TimeLimit`] wrapper) is `Truncated` and bootstraps from the final state, as a
//!   `Running` step does. SARSA and n-step SARSA bootstrap a truncation from `Q(s', a')`
//!   with `a'` drawn from the behaviour policy but not executed.
//! * Schedules ([`Schedule`]) of `learning_rate` and `epsilon` advance once per env step.
//! * Behaviour ties (equal Q) are broken uniformly at random, so a zero-initialised table
//!   does not always try the lowest action; the returned greedy policy breaks ties by the
//!   lowest index, as the solvers do.
//! * Determinism: the agent's draws use `Rng::child(seed, 0)`, the env is reset once with
//!   the seed `Rng::child(seed, 1).next_u64()` and continues its own stream after that.
//!
//! Reads top to bottom: config and schedules, results, the ε-greedy helpers, then one
//! function per method, then tests.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use rlforge_core::wrappers::TimeLimit;
use rlforge_core::{ActionRef, Env, Info, Rng, Status};
use rlforge_envs::toy_text::MdpEnv;
use rlforge_mdp::{Mdp, Policy, greedy_actions};

use crate::config::{check_at_least_one, check_unit, set_field};
use crate::error::{Result, invalid};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// How a step size or exploration rate changes over env steps `t = 0, 1, ...` from its base
/// value `x0` (the config field it belongs to).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Schedule {
    /// `x0` throughout.
    #[default]
    Constant,
    /// From `x0` linearly to `end` over `steps` env steps, then `end` (SB3's
    /// `exploration_fraction` schedule of DQN).
    Linear {
        /// The final value.
        end: f64,
        /// Steps over which the value moves from `x0` to `end`.
        steps: u64,
    },
    /// `max(end, x0 * decay^t)`.
    Exponential {
        /// Factor per env step, in `(0, 1]`.
        decay: f64,
        /// The floor.
        end: f64,
    },
    /// Learning rates only: `x0 / n^power`, `n` the number of updates of the table entry
    /// being updated, this one included (the polynomial step sizes of Even-Dar & Mansour,
    /// *Learning rates for Q-learning*, JMLR 2003; `power` in `(0.5, 1]` meets the
    /// Robbins–Monro conditions, 1 makes each entry the running mean of its targets).
    Visits {
        /// The exponent ω.
        power: f64,
    },
}

impl Schedule {
    /// The value at env step `t` (0-based) for base value `x0`, for an entry updated for
    /// the `visits`-th time (1-based; used by [`Schedule::Visits`] only).
    pub fn at(&self, x0: f64, t: u64, visits: u64) -> f64 {
        match *self {
            Schedule::Visits { power } => x0 / (visits.max(1) as f64).powf(power),
            Schedule::Constant => x0,
            Schedule::Linear { end, steps } if t >= steps => end,
            Schedule::Linear { end, steps } => x0 + (end - x0) * (t as f64 / steps as f64),
            Schedule::Exponential { decay, end } => (x0 * decay.powf(t as f64)).max(end),
        }
    }

    fn validate(&self, field: &str, unit: bool, per_visit: bool) -> Result<()> {
        let check_end = |end: f64| {
            let ok = end.is_finite() && end >= 0.0 && (!unit || end <= 1.0);
            if ok {
                Ok(())
            } else {
                Err(invalid(
                    &format!("{field}.end"),
                    end,
                    if unit {
                        "a value in [0, 1]"
                    } else {
                        "a finite value >= 0"
                    },
                ))
            }
        };
        match *self {
            Schedule::Constant => Ok(()),
            Schedule::Visits { power } if per_visit => {
                if power > 0.5 && power <= 1.0 {
                    Ok(())
                } else {
                    Err(invalid(
                        &format!("{field}.power"),
                        power,
                        "a value in (0.5, 1]",
                    ))
                }
            }
            Schedule::Visits { .. } => Err(invalid(
                field,
                "visits",
                "constant, linear or exponential (visits is for learning rates)",
            )),
            Schedule::Linear { end, steps } => {
                check_end(end)?;
                check_at_least_one(&format!("{field}.steps"), steps)
            }
            Schedule::Exponential { decay, end } => {
                check_end(end)?;
                if decay > 0.0 && decay <= 1.0 {
                    Ok(())
                } else {
                    Err(invalid(
                        &format!("{field}.decay"),
                        decay,
                        "a value in (0, 1]",
                    ))
                }
            }
        }
    }
}

/// Eligibility traces of TD(λ) (Sutton & Barto §12.2; Singh & Sutton 1996).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trace {
    /// `e(s) <- γλ e(s) + 1` for the visited state.
    #[default]
    Accumulating,
    /// `e(s) <- 1` for the visited state.
    Replacing,
}

/// Hyperparameters of every method of this module; each method reads the fields it needs
/// (`lambda` and `trace`: TD(λ); `n`: n-step SARSA; `epsilon`: the control methods).
/// Defaults are Sutton & Barto's Example 6.6 settings (α = 0.5, ε = 0.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TdConfig {
    /// Discount factor; `None` uses the env model's (`mdp.gamma()`).
    pub gamma: Option<f64>,
    /// Step size α (base value of `learning_rate_schedule`), in `(0, 1]`.
    pub learning_rate: f64,
    /// How α changes over env steps.
    pub learning_rate_schedule: Schedule,
    /// Exploration rate ε of the ε-greedy behaviour (base value of `epsilon_schedule`).
    pub epsilon: f64,
    /// How ε changes over env steps.
    pub epsilon_schedule: Schedule,
    /// Trace decay λ of TD(λ), in `[0, 1]`.
    pub lambda: f64,
    /// Accumulating or replacing traces of TD(λ).
    pub trace: Trace,
    /// Steps of n-step SARSA's return, at least 1 (1 is SARSA).
    pub n: usize,
    /// Initial value of every non-terminal table entry (optimistic values explore).
    pub initial_value: f64,
    /// Env steps of the run.
    pub total_timesteps: u64,
    /// Stop earlier, after this many finished episodes.
    pub total_episodes: Option<u64>,
    /// Time limit: episodes are truncated (and bootstrapped) after this many steps.
    pub max_episode_steps: Option<u64>,
}

impl Default for TdConfig {
    fn default() -> Self {
        Self {
            gamma: None,
            learning_rate: 0.5,
            learning_rate_schedule: Schedule::Constant,
            epsilon: 0.1,
            epsilon_schedule: Schedule::Constant,
            lambda: 0.9,
            trace: Trace::Accumulating,
            n: 4,
            initial_value: 0.0,
            total_timesteps: 100_000,
            total_episodes: None,
            max_episode_steps: None,
        }
    }
}

impl TdConfig {
    /// Sets the dotted `key` to `value` (a `--set key=value` override).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        set_field(self, key, value)
    }

    /// Checks every field; returns the discount to use with `mdp`.
    pub fn validate(&self, mdp: &Mdp) -> Result<f64> {
        let gamma = self.gamma.unwrap_or(mdp.gamma());
        check_unit("gamma", gamma)?;
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return Err(invalid(
                "learning_rate",
                self.learning_rate,
                "a value in (0, 1]",
            ));
        }
        self.learning_rate_schedule
            .validate("learning_rate_schedule", true, true)?;
        check_unit("epsilon", self.epsilon)?;
        self.epsilon_schedule
            .validate("epsilon_schedule", true, false)?;
        check_unit("lambda", self.lambda)?;
        check_at_least_one("n", self.n as u64)?;
        if !self.initial_value.is_finite() {
            return Err(invalid(
                "initial_value",
                self.initial_value,
                "a finite value",
            ));
        }
        check_at_least_one("total_timesteps", self.total_timesteps)?;
        if let Some(e) = self.total_episodes {
            check_at_least_one("total_episodes", e)?;
        }
        if let Some(m) = self.max_episode_steps {
            check_at_least_one("max_episode_steps", m)?;
        }
        Ok(gamma)
    }

    /// α at env step `t` for an entry updated for the `visits`-th time.
    fn alpha(&self, t: u64, visits: u64) -> f64 {
        self.learning_rate_schedule
            .at(self.learning_rate, t, visits)
    }

    fn eps(&self, t: u64) -> f64 {
        self.epsilon_schedule.at(self.epsilon, t, 1)
    }
}

// ---------------------------------------------------------------------------------------
// Results
// ---------------------------------------------------------------------------------------

/// Per-episode statistics of a run (finished episodes only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episodes {
    /// Undiscounted sum of rewards of each episode (the "online return" of Sutton & Barto
    /// Figure 6.4).
    pub returns: Vec<f64>,
    /// Steps of each episode.
    pub lengths: Vec<u64>,
    /// Whether each episode ended by the time limit.
    pub truncated: Vec<bool>,
}

impl Episodes {
    fn push(&mut self, ret: f64, len: u64, status: Status) {
        self.returns.push(ret);
        self.lengths.push(len);
        self.truncated.push(status.is_truncated());
    }
}

/// The outcome of a policy evaluation ([`td_zero`], [`td_lambda`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The estimate of `V^π`, one entry per state (0 at terminal states).
    pub v: Vec<f64>,
    /// The discount used.
    pub gamma: f64,
    /// Env steps taken.
    pub timesteps: u64,
    /// Finished episodes.
    pub episodes: Episodes,
}

/// The outcome of a control method ([`q_learning`], [`sarsa`], [`expected_sarsa`],
/// [`n_step_sarsa`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Control {
    /// The learned Q, one entry per row of the model (see the [module docs](self)).
    pub q: Vec<f64>,
    /// `max_a Q(s, a)` per state (0 at terminal states).
    pub v: Vec<f64>,
    /// The greedy action per state (lowest index on ties), `None` at terminal states.
    pub greedy: Vec<Option<usize>>,
    /// The discount used.
    pub gamma: f64,
    /// Env steps taken.
    pub timesteps: u64,
    /// Finished episodes.
    pub episodes: Episodes,
}

impl Control {
    fn new(mdp: &Mdp, q: Vec<f64>, gamma: f64, timesteps: u64, episodes: Episodes) -> Self {
        let greedy = greedy_actions(mdp, &q);
        let v = (0..mdp.n_states())
            .map(|s| greedy[s].and_then(|a| mdp.row(s, a)).map_or(0.0, |r| q[r]))
            .collect();
        Self {
            q,
            v,
            greedy,
            gamma,
            timesteps,
            episodes,
        }
    }

    /// The greedy policy as a deterministic [`Policy`] of `mdp` (for exact evaluation).
    pub fn greedy_policy(&self, mdp: &Mdp) -> Result<Policy> {
        let actions: Vec<usize> = self.greedy.iter().map(|a| a.unwrap_or(0)).collect();
        Ok(Policy::deterministic(mdp, &actions)?)
    }
}

// ---------------------------------------------------------------------------------------
// Shared helpers: the episode loop's env, ε-greedy
// ---------------------------------------------------------------------------------------

/// The env of a run: `env` under the config's time limit, its observation buffer, and the
/// step and episode counters that end the run.
struct Run {
    env: TimeLimit<MdpEnv>,
    obs: Vec<f32>,
    info: Info,
    t: u64,
    total_timesteps: u64,
    total_episodes: u64,
    episodes: Episodes,
    ep_return: f64,
    ep_len: u64,
}

impl Run {
    fn new(env: &MdpEnv, config: &TdConfig) -> Result<Self> {
        let env = TimeLimit::new(env.clone(), config.max_episode_steps.unwrap_or(u64::MAX))?;
        let obs = vec![0.0; env.obs_len()];
        Ok(Self {
            env,
            obs,
            info: Info::new(),
            t: 0,
            total_timesteps: config.total_timesteps,
            total_episodes: config.total_episodes.unwrap_or(u64::MAX),
            episodes: Episodes::default(),
            ep_return: 0.0,
            ep_len: 0,
        })
    }

    /// Starts an episode; returns the state. Only the run's first reset is seeded.
    fn reset(&mut self, seed: Option<u64>) -> Result<usize> {
        self.info.clear();
        self.env.reset_into(seed, &mut self.obs, &mut self.info)?;
        self.ep_return = 0.0;
        self.ep_len = 0;
        let s = self.env.inner().state();
        // Only a model whose states are all terminal can start in one (MdpBuilder's rule).
        if self.env.inner().mdp().is_terminal(s) {
            return Err(invalid(
                "env",
                format!("start state {s} is terminal"),
                "a model with a non-terminal state to start from",
            ));
        }
        Ok(s)
    }

    /// One step with action `a`: `(reward, next state, status)`; records finished episodes.
    fn step(&mut self, a: usize) -> Result<(f64, usize, Status)> {
        self.info.clear();
        let s = self
            .env
            .step_into(ActionRef::Discrete(a as i64), &mut self.obs, &mut self.info)?;
        self.t += 1;
        self.ep_return += s.reward;
        self.ep_len += 1;
        if s.status.is_done() {
            self.episodes.push(self.ep_return, self.ep_len, s.status);
        }
        Ok((s.reward, self.env.inner().state(), s.status))
    }

    /// Whether the budget is spent (checked between steps).
    fn over(&self) -> bool {
        self.t >= self.total_timesteps || self.episodes.returns.len() as u64 >= self.total_episodes
    }
}

/// The env's seed for the run's first reset and the agent's generator.
fn seeds(seed: u64) -> (u64, Rng) {
    (Rng::child(seed, 1).next_u64(), Rng::child(seed, 0))
}

/// The initial Q table per row: `initial_value` everywhere (terminal states have no rows).
fn initial_q(mdp: &Mdp, config: &TdConfig) -> Vec<f64> {
    vec![config.initial_value; mdp.n_rows()]
}

/// Counts the update of `row` and returns its step size at env step `t`.
fn step_size(config: &TdConfig, visits: &mut [u64], row: usize, t: u64) -> f64 {
    visits[row] += 1;
    config.alpha(t, visits[row])
}

/// The ε-greedy row of state `s` (not terminal): with probability ε a uniformly random
/// available action, else a maximiser of Q with ties broken uniformly at random.
fn epsilon_greedy(mdp: &Mdp, q: &[f64], s: usize, eps: f64, rng: &mut Rng) -> usize {
    let rows = mdp.rows(s);
    if rng.uniform() < eps {
        return rows.start + rng.index(rows.len());
    }
    let best = rows.clone().map(|r| q[r]).fold(f64::NEG_INFINITY, f64::max);
    let n_best = rows.clone().filter(|&r| q[r] == best).count();
    let k = if n_best == 1 { 0 } else { rng.index(n_best) };
    rows.filter(|&r| q[r] == best)
        .nth(k)
        .unwrap_or(mdp.rows(s).start)
}

/// `Σ_a π_ε(a|s) Q(s, a)` under the ε-greedy policy of Q (the greedy mass shared among
/// tied maximisers, as [`epsilon_greedy`] draws them); 0 at terminal states.
fn epsilon_greedy_expectation(mdp: &Mdp, q: &[f64], s: usize, eps: f64) -> f64 {
    let rows = mdp.rows(s);
    if rows.is_empty() {
        return 0.0;
    }
    let n = rows.len() as f64;
    let best = rows.clone().map(|r| q[r]).fold(f64::NEG_INFINITY, f64::max);
    // The greedy mass 1 − ε goes to maximisers only, all of value `best`.
    let mean: f64 = rows.map(|r| q[r]).sum::<f64>() / n;
    eps * mean + (1.0 - eps) * best
}

/// `max_a Q(s, a)`; 0 at terminal states.
fn max_q(mdp: &Mdp, q: &[f64], s: usize) -> f64 {
    let rows = mdp.rows(s);
    if rows.is_empty() {
        return 0.0;
    }
    rows.map(|r| q[r]).fold(f64::NEG_INFINITY, f64::max)
}

/// An action of `policy` in state `s` (not terminal), as a row of the model.
fn sample_policy(mdp: &Mdp, policy: &Policy, s: usize, rng: &mut Rng) -> usize {
    let rows = mdp.rows(s);
    rows.start + rng.categorical(&policy.row_probs()[rows])
}

fn check_policy(mdp: &Mdp, policy: &Policy) -> Result<()> {
    if policy.row_probs().len() == mdp.n_rows() {
        Ok(())
    } else {
        Err(invalid(
            "policy",
            format!("{} row probabilities", policy.row_probs().len()),
            &format!("one per row of the env's model ({})", mdp.n_rows()),
        ))
    }
}

// ---------------------------------------------------------------------------------------
// Policy evaluation
// ---------------------------------------------------------------------------------------

/// TD(0) evaluation of `policy` (Sutton & Barto §6.1):
/// `V(s) <- V(s) + α [r + γ V(s') − V(s)]`, with `V(s') = 0` on termination.
pub fn td_zero(env: &MdpEnv, policy: &Policy, config: &TdConfig, seed: u64) -> Result<Evaluation> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    check_policy(mdp, policy)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let mut v: Vec<f64> = (0..mdp.n_states())
        .map(|s| {
            if mdp.is_terminal(s) {
                0.0
            } else {
                config.initial_value
            }
        })
        .collect();

    let mut visits = vec![0u64; mdp.n_states()];

    let mut s = run.reset(Some(env_seed))?;
    while !run.over() {
        visits[s] += 1;
        let alpha = config.alpha(run.t, visits[s]);
        let row = sample_policy(mdp, policy, s, &mut rng);
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        // Bootstrap unless the episode terminated (a truncated state is not terminal).
        let target = if status.is_terminated() {
            r
        } else {
            r + gamma * v[s_next]
        };
        v[s] += alpha * (target - v[s]);
        s = if status.is_done() {
            run.reset(None)?
        } else {
            s_next
        };
    }
    Ok(Evaluation {
        v,
        gamma,
        timesteps: run.t,
        episodes: run.episodes,
    })
}

/// TD(λ) evaluation of `policy` with eligibility traces, the backward view (Sutton & Barto
/// §12.2, semi-gradient TD(λ) with one-hot features): `δ = r + γ V(s') − V(s)`, the trace
/// of `s` bumped (accumulating: `+1`; replacing: `= 1`), then `V += α δ e` and
/// `e <- γλ e`. Traces are cleared at the start of every episode. λ = 0 is TD(0).
pub fn td_lambda(
    env: &MdpEnv,
    policy: &Policy,
    config: &TdConfig,
    seed: u64,
) -> Result<Evaluation> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    check_policy(mdp, policy)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let n = mdp.n_states();
    let mut v: Vec<f64> = (0..n)
        .map(|s| {
            if mdp.is_terminal(s) {
                0.0
            } else {
                config.initial_value
            }
        })
        .collect();
    let mut e = vec![0.0; n];
    // States with a non-zero trace, so a step costs O(visited) and not O(S).
    let mut active: Vec<usize> = Vec::new();
    let mut visits = vec![0u64; n];

    let mut s = run.reset(Some(env_seed))?;
    while !run.over() {
        visits[s] += 1;
        let row = sample_policy(mdp, policy, s, &mut rng);
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        // --- TD error: bootstrap unless terminated
        let target = if status.is_terminated() {
            r
        } else {
            r + gamma * v[s_next]
        };
        let delta = target - v[s];
        // --- trace of the visited state
        if e[s] == 0.0 {
            active.push(s);
        }
        e[s] = match config.trace {
            Trace::Accumulating => e[s] + 1.0,
            Trace::Replacing => 1.0,
        };
        // --- update every state with a trace, then decay the traces
        let decay = gamma * config.lambda;
        for &x in &active {
            v[x] += config.alpha(run.t - 1, visits[x]) * delta * e[x];
            e[x] *= decay;
        }
        active.retain(|&x| e[x] != 0.0);
        // --- next step, or a new episode with cleared traces
        s = if status.is_done() {
            for &x in &active {
                e[x] = 0.0;
            }
            active.clear();
            run.reset(None)?
        } else {
            s_next
        };
    }
    Ok(Evaluation {
        v,
        gamma,
        timesteps: run.t,
        episodes: run.episodes,
    })
}

// ---------------------------------------------------------------------------------------
// Control
// ---------------------------------------------------------------------------------------

/// Q-learning (Watkins 1989; Sutton & Barto §6.5), ε-greedy behaviour:
/// `Q(s, a) <- Q(s, a) + α [r + γ max_a' Q(s', a') − Q(s, a)]`.
pub fn q_learning(env: &MdpEnv, config: &TdConfig, seed: u64) -> Result<Control> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let mut q = initial_q(mdp, config);
    let mut visits = vec![0u64; mdp.n_rows()];

    let mut s = run.reset(Some(env_seed))?;
    while !run.over() {
        let row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
        let alpha = step_size(config, &mut visits, row, run.t);
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        let target = if status.is_terminated() {
            r
        } else {
            r + gamma * max_q(mdp, &q, s_next)
        };
        q[row] += alpha * (target - q[row]);
        s = if status.is_done() {
            run.reset(None)?
        } else {
            s_next
        };
    }
    Ok(Control::new(mdp, q, gamma, run.t, run.episodes))
}

/// SARSA (Rummery & Niranjan 1994; Sutton & Barto §6.4), on-policy with ε-greedy
/// behaviour: `Q(s, a) <- Q(s, a) + α [r + γ Q(s', a') − Q(s, a)]`, `a'` the next action
/// taken.
pub fn sarsa(env: &MdpEnv, config: &TdConfig, seed: u64) -> Result<Control> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let mut q = initial_q(mdp, config);
    let mut visits = vec![0u64; mdp.n_rows()];

    let s0 = run.reset(Some(env_seed))?;
    let mut row = epsilon_greedy(mdp, &q, s0, config.eps(run.t), &mut rng);
    while !run.over() {
        let alpha = step_size(config, &mut visits, row, run.t);
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        if status.is_terminated() {
            q[row] += alpha * (r - q[row]);
            let s = run.reset(None)?;
            row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
            continue;
        }
        // Running or truncated: the next action from the behaviour policy (on truncation
        // it is only used for the bootstrap, not executed).
        let next_row = epsilon_greedy(mdp, &q, s_next, config.eps(run.t), &mut rng);
        q[row] += alpha * (r + gamma * q[next_row] - q[row]);
        if status.is_truncated() {
            let s = run.reset(None)?;
            row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
        } else {
            row = next_row;
        }
    }
    Ok(Control::new(mdp, q, gamma, run.t, run.episodes))
}

/// Expected SARSA (van Seijen et al. 2009; Sutton & Barto §6.6): the SARSA target with
/// the expectation of `Q(s', ·)` under the current ε-greedy policy,
/// `r + γ Σ_a' π(a'|s') Q(s', a')`.
pub fn expected_sarsa(env: &MdpEnv, config: &TdConfig, seed: u64) -> Result<Control> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let mut q = initial_q(mdp, config);
    let mut visits = vec![0u64; mdp.n_rows()];

    let mut s = run.reset(Some(env_seed))?;
    while !run.over() {
        let row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
        let alpha = step_size(config, &mut visits, row, run.t);
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        let target = if status.is_terminated() {
            r
        } else {
            // The policy of the next step, with the next step's ε.
            r + gamma * epsilon_greedy_expectation(mdp, &q, s_next, config.eps(run.t))
        };
        q[row] += alpha * (target - q[row]);
        s = if status.is_done() {
            run.reset(None)?
        } else {
            s_next
        };
    }
    Ok(Control::new(mdp, q, gamma, run.t, run.episodes))
}

/// `Σ_i γ^i r_i + γ^len · bootstrap` of the rewards `r_0 .. r_{len-1}` of `buf`.
fn n_step_return(buf: &VecDeque<(usize, f64)>, gamma: f64, bootstrap: f64) -> f64 {
    let mut g = bootstrap;
    for &(_, r) in buf.iter().rev() {
        g = r + gamma * g;
    }
    g
}

/// n-step SARSA (Sutton & Barto §7.2): once `n` steps of `(row, reward)` are buffered, the
/// oldest row moves towards `G = r_{τ+1} + γ r_{τ+2} + ... + γ^{n−1} r_{τ+n} + γ^n Q(s_{τ+n},
/// a_{τ+n})`; at the end of an episode the remaining rows are updated with the shorter
/// returns, bootstrapped from `Q(s_T, a')` if the episode was truncated (`a'` drawn but
/// not executed) and from 0 if it terminated. `n = 1` is SARSA.
pub fn n_step_sarsa(env: &MdpEnv, config: &TdConfig, seed: u64) -> Result<Control> {
    let mdp = env.mdp();
    let gamma = config.validate(mdp)?;
    let (env_seed, mut rng) = seeds(seed);
    let mut run = Run::new(env, config)?;
    let mut q = initial_q(mdp, config);
    let mut visits = vec![0u64; mdp.n_rows()];
    let n = config.n;
    let mut buf: VecDeque<(usize, f64)> = VecDeque::with_capacity(n + 1);

    let s = run.reset(Some(env_seed))?;
    let mut row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
    while !run.over() {
        let (r, s_next, status) = run.step(mdp.row_action(row))?;
        buf.push_back((row, r));
        if status == Status::Running {
            // --- the oldest row gets its full n-step return
            let next_row = epsilon_greedy(mdp, &q, s_next, config.eps(run.t), &mut rng);
            if buf.len() == n {
                let g = n_step_return(&buf, gamma, q[next_row]);
                let (tau_row, _) = buf[0];
                let alpha = step_size(config, &mut visits, tau_row, run.t - 1);
                q[tau_row] += alpha * (g - q[tau_row]);
                buf.pop_front();
            }
            row = next_row;
            continue;
        }
        // --- episode over: flush the buffer with truncated returns
        let bootstrap = if status.is_terminated() {
            0.0
        } else {
            q[epsilon_greedy(mdp, &q, s_next, config.eps(run.t), &mut rng)]
        };
        while !buf.is_empty() {
            let g = n_step_return(&buf, gamma, bootstrap);
            let (tau_row, _) = buf[0];
            let alpha = step_size(config, &mut visits, tau_row, run.t - 1);
            q[tau_row] += alpha * (g - q[tau_row]);
            buf.pop_front();
        }
        let s = run.reset(None)?;
        row = epsilon_greedy(mdp, &q, s, config.eps(run.t), &mut rng);
    }
    Ok(Control::new(mdp, q, gamma, run.t, run.episodes))
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use rlforge_mdp::MdpBuilder;
    use rlforge_mdp::solve::{SolveOptions, evaluate_exact, value_iteration};

    /// A 2-state chain: state 0 --(+1)--> state 1 --(+2)--> terminal 2; one action.
    fn chain() -> MdpEnv {
        let mut b = MdpBuilder::new(3, 1);
        b.gamma(0.5)
            .transition(0, 0, 1, 1.0, 1.0)
            .transition(1, 0, 2, 1.0, 2.0)
            .terminal(2)
            .start_state(0);
        MdpEnv::new(b.build().unwrap()).unwrap()
    }

    #[test]
    fn schedules() {
        assert_eq!(Schedule::Constant.at(0.3, 1000, 1), 0.3);
        let lin = Schedule::Linear {
            end: 0.1,
            steps: 10,
        };
        assert_eq!(lin.at(1.0, 0, 1), 1.0);
        assert!((lin.at(1.0, 5, 1) - 0.55).abs() < 1e-12);
        assert_eq!(lin.at(1.0, 20, 1), 0.1);
        let exp = Schedule::Exponential {
            decay: 0.5,
            end: 0.1,
        };
        assert_eq!(exp.at(1.0, 2, 1), 0.25);
        assert_eq!(exp.at(1.0, 10, 1), 0.1);
        let visits = Schedule::Visits { power: 1.0 };
        assert_eq!(visits.at(0.5, 99, 4), 0.125);
        let json = serde_json::to_string(&lin).unwrap();
        assert_eq!(serde_json::from_str::<Schedule>(&json).unwrap(), lin);
    }

    #[test]
    fn config_validation_names_the_field() {
        let env = chain();
        let mdp = env.mdp();
        let mut c = TdConfig::default();
        assert_eq!(c.validate(mdp).unwrap(), 0.5);
        c.set("gamma", "0.9").unwrap();
        assert_eq!(c.validate(mdp).unwrap(), 0.9);
        c.set("trace", "replacing").unwrap();
        assert_eq!(c.trace, Trace::Replacing);
        assert!(c.set("no_such_key", "1").is_err());
        for (k, v, field) in [
            ("learning_rate", "0", "learning_rate"),
            ("epsilon", "1.5", "epsilon"),
            ("lambda", "-0.1", "lambda"),
            ("n", "0", "n"),
            ("gamma", "1.2", "gamma"),
        ] {
            let mut c = TdConfig::default();
            c.set(k, v).unwrap();
            let e = c.validate(mdp).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        let mut c = TdConfig {
            epsilon_schedule: Schedule::Exponential {
                decay: 0.0,
                end: 0.0,
            },
            ..TdConfig::default()
        };
        assert!(c.validate(mdp).unwrap_err().to_string().contains("decay"));
        c.epsilon_schedule = Schedule::Linear { end: 0.0, steps: 0 };
        assert!(c.validate(mdp).unwrap_err().to_string().contains("steps"));
        c.epsilon_schedule = Schedule::Visits { power: 1.0 };
        assert!(c.validate(mdp).is_err());
        c.epsilon_schedule = Schedule::Constant;
        c.learning_rate_schedule = Schedule::Visits { power: 0.5 };
        assert!(c.validate(mdp).unwrap_err().to_string().contains("power"));
    }

    /// On a deterministic chain with α = 1, one episode of TD(0) gives V(1) = 2 (terminal
    /// target) and V(0) = 1 + γ·V(1) from the old V(1) = 0; a second gives the exact V.
    #[test]
    fn td_zero_by_hand() {
        let env = chain();
        let policy = Policy::uniform(env.mdp());
        let c = TdConfig {
            learning_rate: 1.0,
            total_timesteps: 2,
            ..TdConfig::default()
        };
        let r = td_zero(&env, &policy, &c, 0).unwrap();
        assert_eq!(r.v, vec![1.0, 2.0, 0.0]);
        let c = TdConfig {
            total_timesteps: 4,
            ..c
        };
        let r = td_zero(&env, &policy, &c, 0).unwrap();
        let exact = evaluate_exact(env.mdp(), &policy).unwrap();
        assert_eq!(r.v, exact);
        assert_eq!(r.v, vec![2.0, 2.0, 0.0]);
        assert_eq!(r.episodes.returns, vec![3.0, 3.0]);
        assert_eq!(r.episodes.lengths, vec![2, 2]);
    }

    /// TD(1) with α = 1 and accumulating traces after one episode is the Monte Carlo
    /// return of each state: V(0) = 1 + 0.5·2 = 2, V(1) = 2.
    #[test]
    fn td_one_is_monte_carlo_on_an_episode() {
        let env = chain();
        let policy = Policy::uniform(env.mdp());
        let c = TdConfig {
            learning_rate: 1.0,
            lambda: 1.0,
            total_timesteps: 2,
            ..TdConfig::default()
        };
        let r = td_lambda(&env, &policy, &c, 0).unwrap();
        assert_eq!(r.v, vec![2.0, 2.0, 0.0]);
    }

    /// λ = 0 makes TD(λ) TD(0) step for step.
    #[test]
    fn td_lambda_zero_is_td_zero() {
        let env =
            MdpEnv::grid_preset("lecture-3x4", rlforge_envs::toy_text::ObsEncoding::Index).unwrap();
        let policy = Policy::uniform(env.mdp());
        let c = TdConfig {
            learning_rate: 0.1,
            lambda: 0.0,
            total_timesteps: 5_000,
            ..TdConfig::default()
        };
        let a = td_zero(&env, &policy, &c, 3).unwrap();
        let b = td_lambda(&env, &policy, &c, 3).unwrap();
        assert_eq!(a.v, b.v);
        assert_eq!(a.episodes, b.episodes);
    }

    /// A time limit of 1 step on the chain: every episode is truncated in state 1, so TD(0)
    /// must bootstrap V(0) from V(1), which is never learned (state 1 is never left):
    /// V(0) -> 1 + γ·V(1) = 1 + 0.5·initial_value. Treating truncation as termination
    /// would give 1.
    #[test]
    fn truncation_bootstraps() {
        let env = chain();
        let policy = Policy::uniform(env.mdp());
        let c = TdConfig {
            learning_rate: 1.0,
            initial_value: 4.0,
            max_episode_steps: Some(1),
            total_timesteps: 3,
            ..TdConfig::default()
        };
        let r = td_zero(&env, &policy, &c, 0).unwrap();
        assert_eq!(r.v[0], 3.0);
        assert_eq!(r.episodes.truncated, vec![true; 3]);
        for f in [q_learning, sarsa, expected_sarsa, n_step_sarsa] {
            let r = f(&env, &c, 0).unwrap();
            assert_eq!(r.q[0], 3.0);
        }
    }

    /// Every control method reaches Q* on the deterministic chain (one action: Q = V^π).
    #[test]
    fn control_on_the_chain() {
        let env = chain();
        let star = value_iteration(env.mdp(), &SolveOptions::default()).unwrap();
        let c = TdConfig {
            total_timesteps: 200,
            ..TdConfig::default()
        };
        for f in [q_learning, sarsa, expected_sarsa, n_step_sarsa] {
            let r = f(&env, &c, 0).unwrap();
            for (a, b) in r.q.iter().zip(&star.q) {
                assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", r.q, star.q);
            }
            assert_eq!(r.greedy, star.policy);
            assert_eq!(r.timesteps, 200);
        }
    }

    #[test]
    fn expected_sarsa_expectation() {
        let mut b = MdpBuilder::new(2, 3);
        for a in 0..3 {
            b.transition(0, a, 1, 1.0, 0.0);
        }
        b.terminal(1).start_state(0);
        let mdp = b.build().unwrap();
        let q = [1.0, 4.0, 4.0];
        // ε/3·(1+4+4) + (1−ε)·4
        let e = epsilon_greedy_expectation(&mdp, &q, 0, 0.3);
        assert!((e - (0.1 * 9.0 + 0.7 * 4.0)).abs() < 1e-12);
        assert_eq!(epsilon_greedy_expectation(&mdp, &q, 1, 0.3), 0.0);
    }

    /// With ε = 0 the expectation of Expected SARSA is the max of Q-learning, and both
    /// draw the same random numbers: the runs are identical.
    #[test]
    fn greedy_expected_sarsa_is_q_learning() {
        let env = MdpEnv::frozen_lake("4x4", true).unwrap();
        let c = TdConfig {
            epsilon: 0.0,
            initial_value: 1.0,
            total_timesteps: 5_000,
            max_episode_steps: Some(100),
            ..TdConfig::default()
        };
        assert_eq!(
            q_learning(&env, &c, 2).unwrap(),
            expected_sarsa(&env, &c, 2).unwrap()
        );
    }

    #[test]
    fn runs_are_deterministic_for_a_seed() {
        let env = MdpEnv::frozen_lake("4x4", true).unwrap();
        let c = TdConfig {
            total_timesteps: 3_000,
            ..TdConfig::default()
        };
        for f in [q_learning, sarsa, expected_sarsa, n_step_sarsa] {
            assert_eq!(f(&env, &c, 7).unwrap(), f(&env, &c, 7).unwrap());
            assert_ne!(f(&env, &c, 7).unwrap().q, f(&env, &c, 8).unwrap().q);
        }
    }
}
