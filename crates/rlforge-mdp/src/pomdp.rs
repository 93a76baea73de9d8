//! POMDPs: an [`Mdp`] plus an observation model O(o | s', a), exact Bayesian belief updates,
//! belief-state simulation, and the Tiger problem of Kaelbling, Littman & Cassandra (1998).
//!
//! After taking action a in belief b and observing o, the belief is
//! b'(s') = O(o | s', a) Σ_s P(s' | s, a) b(s) / P(o | b, a), with
//! P(o | b, a) = Σ_s' O(o | s', a) Σ_s P(s' | s, a) b(s)  (KLC 1998, eq. for SE(b, a, o)).

use crate::error::{MdpError, Result};
use crate::model::{Mdp, MdpBuilder, PROB_TOLERANCE, check_distribution};
use rlforge_core::Rng;

/// Tolerance on Σ b(s) = 1 for a belief given by the caller: beliefs are products of many
/// normalisations, so they carry more round-off than a model row.
pub const BELIEF_TOLERANCE: f64 = 1e-6;

/// A finite POMDP: the states, actions, transitions and rewards of an [`Mdp`], and the
/// probability O(o | s', a) of observing o after an action a that led to s'.
#[derive(Clone, Debug, PartialEq)]
pub struct Pomdp {
    mdp: Mdp,
    n_obs: usize,
    /// O(o | s', a) at `(a * S + s') * n_obs + o`.
    obs: Vec<f64>,
    obs_labels: Vec<String>,
}

impl Pomdp {
    /// A POMDP from a model and an observation table `observation[(a * S + s') * O + o]` =
    /// O(o | s', a), validated: every (a, s') row is finite, non-negative and sums to 1.
    pub fn new(mdp: Mdp, n_observations: usize, observation: Vec<f64>) -> Result<Self> {
        let (na, ns, no) = (mdp.n_actions(), mdp.n_states(), n_observations);
        if no == 0 {
            return Err(MdpError::BadParameter {
                name: "n_observations",
                value: "0".into(),
                expected: "at least 1 observation".into(),
            });
        }
        let len = na.checked_mul(ns).and_then(|x| x.checked_mul(no));
        if len != Some(observation.len()) {
            return Err(MdpError::ShapeMismatch {
                what: "observation model O(o|s',a)".into(),
                expected: format!(
                    "A x S x O = {na} x {ns} x {no} values, indexed [(a * S + s') * O + o]"
                ),
                found: format!("{} values", observation.len()),
            });
        }
        for a in 0..na {
            for s2 in 0..ns {
                let row = &observation[(a * ns + s2) * no..(a * ns + s2 + 1) * no];
                for (o, &p) in row.iter().enumerate() {
                    if !p.is_finite() {
                        return Err(MdpError::NonFinite {
                            what: "observation probability",
                            location: format!("O(o={o} | s'={s2}, a={a})"),
                            value: p,
                        });
                    }
                    if p < 0.0 {
                        return Err(MdpError::BadDistribution {
                            what: "observation model",
                            location: format!("O(o={o} | s'={s2}, a={a})"),
                            problem: format!("probability {p} is negative"),
                        });
                    }
                }
                let sum: f64 = row.iter().fold(0.0, |acc, p| acc + p);
                if (sum - 1.0).abs() > PROB_TOLERANCE {
                    return Err(MdpError::BadDistribution {
                        what: "observation model",
                        location: format!("O(. | s'={s2}, a={a})"),
                        problem: format!("sums to {sum} (expected 1 within {PROB_TOLERANCE:e})"),
                    });
                }
            }
        }
        Ok(Self {
            mdp,
            n_obs: no,
            obs: observation,
            obs_labels: (0..no).map(|o| o.to_string()).collect(),
        })
    }

    /// A POMDP whose observation model is `f(a, s', o)` = O(o | s', a), validated as in
    /// [`Pomdp::new`].
    pub fn from_fn(
        mdp: Mdp,
        n_observations: usize,
        f: impl Fn(usize, usize, usize) -> f64,
    ) -> Result<Self> {
        let (na, ns) = (mdp.n_actions(), mdp.n_states());
        let mut obs = Vec::with_capacity(na.saturating_mul(ns).saturating_mul(n_observations));
        for a in 0..na {
            for s2 in 0..ns {
                for o in 0..n_observations {
                    obs.push(f(a, s2, o));
                }
            }
        }
        Self::new(mdp, n_observations, obs)
    }

    /// The same POMDP with observation names.
    pub fn with_observation_labels(mut self, labels: Vec<String>) -> Result<Self> {
        if labels.len() != self.n_obs {
            return Err(MdpError::ShapeMismatch {
                what: "observation_labels".into(),
                expected: self.n_obs.to_string(),
                found: labels.len().to_string(),
            });
        }
        self.obs_labels = labels;
        Ok(self)
    }

    /// The underlying model (states, actions, transitions, rewards, discount, start).
    pub fn mdp(&self) -> &Mdp {
        &self.mdp
    }

    /// The number of observations O.
    pub fn n_observations(&self) -> usize {
        self.n_obs
    }

    /// Observation names (default "0", "1", ...).
    pub fn observation_labels(&self) -> &[String] {
        &self.obs_labels
    }

    /// The index of the observation with this name.
    pub fn observation_index(&self, name: &str) -> Option<usize> {
        self.obs_labels.iter().position(|l| l == name)
    }

    /// O(o | s', a). Indices must be in range.
    #[inline]
    pub fn observation_prob(&self, action: usize, next: usize, obs: usize) -> f64 {
        self.obs[(action * self.mdp.n_states() + next) * self.n_obs + obs]
    }

    /// The distribution O(. | s', a).
    pub fn observation_row(&self, action: usize, next: usize) -> &[f64] {
        let i = (action * self.mdp.n_states() + next) * self.n_obs;
        &self.obs[i..i + self.n_obs]
    }

    /// The initial belief: the model's start distribution.
    pub fn initial_belief(&self) -> Vec<f64> {
        self.mdp.start().to_vec()
    }

    /// Checks a caller's belief and action: a distribution over the states, and every state
    /// with positive belief offers the action.
    fn check_belief(&self, belief: &[f64], action: usize) -> Result<()> {
        let (ns, na) = (self.mdp.n_states(), self.mdp.n_actions());
        if belief.len() != ns {
            return Err(MdpError::ShapeMismatch {
                what: "belief".into(),
                expected: format!("{ns} probabilities (one per state)"),
                found: belief.len().to_string(),
            });
        }
        if action >= na {
            return Err(MdpError::ActionOutOfRange {
                what: "belief action",
                action,
                n_actions: na,
            });
        }
        check_distribution("belief", belief, BELIEF_TOLERANCE)?;
        for (s, &p) in belief.iter().enumerate() {
            if p > 0.0 && self.mdp.row(s, action).is_none() {
                return Err(MdpError::ActionNotAvailable {
                    state: s,
                    action,
                    available: self.mdp.actions(s).collect(),
                });
            }
        }
        Ok(())
    }

    /// The predicted state distribution after `action`: Σ_s P(s' | s, a) b(s).
    pub fn predict(&self, belief: &[f64], action: usize) -> Result<Vec<f64>> {
        self.check_belief(belief, action)?;
        Ok(self.predict_unchecked(belief, action))
    }

    fn predict_unchecked(&self, belief: &[f64], action: usize) -> Vec<f64> {
        let mut pred = vec![0.0; self.mdp.n_states()];
        for (s, &b) in belief.iter().enumerate() {
            if b > 0.0 {
                if let Some(row) = self.mdp.row(s, action) {
                    for (s2, p, _) in self.mdp.successors(row) {
                        pred[s2] += b * p;
                    }
                }
            }
        }
        pred
    }

    /// P(o | b, a) for every observation o.
    pub fn observation_distribution(&self, belief: &[f64], action: usize) -> Result<Vec<f64>> {
        let pred = self.predict(belief, action)?;
        let mut out = vec![0.0; self.n_obs];
        for (s2, &q) in pred.iter().enumerate() {
            if q > 0.0 {
                for (o, &p) in self.observation_row(action, s2).iter().enumerate() {
                    out[o] += q * p;
                }
            }
        }
        Ok(out)
    }

    /// The exact belief after taking `action` in `belief` and observing `obs`.
    ///
    /// Errors when the belief is not a distribution, a state it gives weight to does not offer
    /// the action (a terminal state offers none), or the observation has probability 0 under
    /// the belief and action (it cannot be what was observed).
    pub fn belief_update(&self, belief: &[f64], action: usize, obs: usize) -> Result<Vec<f64>> {
        self.check_belief(belief, action)?;
        if obs >= self.n_obs {
            return Err(MdpError::BadParameter {
                name: "observation",
                value: obs.to_string(),
                expected: format!("an observation index in 0..{}", self.n_obs),
            });
        }
        let mut b = self.predict_unchecked(belief, action);
        for (s2, q) in b.iter_mut().enumerate() {
            *q *= self.observation_prob(action, s2, obs);
        }
        let total: f64 = b.iter().fold(0.0, |acc, q| acc + q);
        if total <= 0.0 {
            return Err(MdpError::BadDistribution {
                what: "belief update",
                location: format!(
                    "action {action} ({}), observation {obs} ({})",
                    self.mdp.action_labels()[action],
                    self.obs_labels[obs]
                ),
                problem: "the observation has probability 0 under this belief and action \
                          (P(o | b, a) = 0), so it cannot have been observed"
                    .into(),
            });
        }
        for q in &mut b {
            *q /= total;
        }
        Ok(b)
    }

    /// The belief after `action` and `obs` when the agent also sees whether the episode ended
    /// (as a Gymnasium agent sees `terminated`): [`Pomdp::belief_update`], then conditioned on
    /// s' being terminal or not. Errors when that has probability 0 as well.
    pub fn belief_update_observing_termination(
        &self,
        belief: &[f64],
        action: usize,
        obs: usize,
        terminated: bool,
    ) -> Result<Vec<f64>> {
        let mut b = self.belief_update(belief, action, obs)?;
        for (s2, q) in b.iter_mut().enumerate() {
            if self.mdp.is_terminal(s2) != terminated {
                *q = 0.0;
            }
        }
        let total: f64 = b.iter().fold(0.0, |acc, q| acc + q);
        if total <= 0.0 {
            return Err(MdpError::BadDistribution {
                what: "belief update",
                location: format!(
                    "action {action} ({}), observation {obs} ({}), terminated = {terminated}",
                    self.mdp.action_labels()[action],
                    self.obs_labels[obs]
                ),
                problem: format!(
                    "no {} state has positive probability under this belief, action and observation",
                    if terminated {
                        "terminal"
                    } else {
                        "non-terminal"
                    }
                ),
            });
        }
        for q in &mut b {
            *q /= total;
        }
        Ok(b)
    }

    /// The expected immediate reward of an action in a belief: Σ_s b(s) R(s, a).
    pub fn expected_reward(&self, belief: &[f64], action: usize) -> Result<f64> {
        self.check_belief(belief, action)?;
        let mut r = 0.0;
        for (s, &b) in belief.iter().enumerate() {
            if b > 0.0 {
                if let Some(row) = self.mdp.row(s, action) {
                    r += b * self.mdp.expected_reward(row);
                }
            }
        }
        Ok(r)
    }
}

/// One step of a belief-state simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct BeliefStep {
    /// The true state before the step.
    pub state: usize,
    /// The action taken.
    pub action: usize,
    /// The reward r(s, a, s').
    pub reward: f64,
    /// The true next state s'.
    pub next_state: usize,
    /// The observation drawn from O(. | s', a).
    pub observation: usize,
    /// The belief after the update.
    pub belief: Vec<f64>,
    /// Whether s' is terminal (the episode is over).
    pub terminated: bool,
}

/// Simulates a POMDP: a hidden true state, and the belief an agent computes from its actions
/// and observations. Two draws per step from the caller's [`Rng`] (successor, observation).
#[derive(Clone, Debug)]
pub struct BeliefSimulator<'a> {
    pomdp: &'a Pomdp,
    state: usize,
    belief: Vec<f64>,
}

impl<'a> BeliefSimulator<'a> {
    /// Starts an episode: the true state drawn from the start distribution (one draw), the
    /// belief equal to it.
    pub fn new(pomdp: &'a Pomdp, rng: &mut Rng) -> Self {
        let state = pomdp.mdp.sample_start(rng);
        Self {
            pomdp,
            state,
            belief: pomdp.initial_belief(),
        }
    }

    /// Starts from a given true state and belief.
    pub fn with_state(pomdp: &'a Pomdp, state: usize, belief: Vec<f64>) -> Result<Self> {
        let ns = pomdp.mdp.n_states();
        if state >= ns {
            return Err(MdpError::StateOutOfRange {
                what: "simulator state",
                state,
                n_states: ns,
            });
        }
        if belief.len() != ns {
            return Err(MdpError::ShapeMismatch {
                what: "belief".into(),
                expected: format!("{ns} probabilities (one per state)"),
                found: belief.len().to_string(),
            });
        }
        check_distribution("belief", &belief, BELIEF_TOLERANCE)?;
        Ok(Self {
            pomdp,
            state,
            belief,
        })
    }

    /// The hidden true state.
    pub fn state(&self) -> usize {
        self.state
    }

    /// The current belief.
    pub fn belief(&self) -> &[f64] {
        &self.belief
    }

    /// Whether the true state is terminal.
    pub fn is_terminal(&self) -> bool {
        self.pomdp.mdp.is_terminal(self.state)
    }

    /// Takes `action`: samples s' and r from the model, o from O(. | s', a), and updates the
    /// belief on the observation and on whether s' is terminal (the agent sees the episode end,
    /// [`Pomdp::belief_update_observing_termination`]).
    pub fn step(&mut self, action: usize, rng: &mut Rng) -> Result<BeliefStep> {
        let mdp = &self.pomdp.mdp;
        let row = mdp.row_checked(self.state, action)?;
        let (next, reward) = mdp.sample(row, rng);
        let observation = rng.categorical(self.pomdp.observation_row(action, next));
        let terminated = mdp.is_terminal(next);
        let belief = self.pomdp.belief_update_observing_termination(
            &self.belief,
            action,
            observation,
            terminated,
        )?;
        let step = BeliefStep {
            state: self.state,
            action,
            reward,
            next_state: next,
            observation,
            belief: belief.clone(),
            terminated,
        };
        self.state = next;
        self.belief = belief;
        Ok(step)
    }
}

/// Runs one episode of at most `max_steps` steps with a policy on beliefs, from the start
/// distribution; the whole trajectory is a function of `seed`.
pub fn simulate(
    pomdp: &Pomdp,
    mut policy: impl FnMut(&[f64]) -> usize,
    max_steps: usize,
    seed: u64,
) -> Result<Vec<BeliefStep>> {
    let mut rng = Rng::seed_from_u64(seed);
    let mut sim = BeliefSimulator::new(pomdp, &mut rng);
    let mut out = Vec::new();
    while out.len() < max_steps && !sim.is_terminal() {
        let a = policy(sim.belief());
        let step = sim.step(a, &mut rng)?;
        out.push(step);
    }
    Ok(out)
}

/// Tiger state: the tiger is behind the left door.
pub const TIGER_LEFT: usize = 0;
/// Tiger state: the tiger is behind the right door.
pub const TIGER_RIGHT: usize = 1;
/// Tiger action: listen (cost 1).
pub const LISTEN: usize = 0;
/// Tiger action: open the left door.
pub const OPEN_LEFT: usize = 1;
/// Tiger action: open the right door.
pub const OPEN_RIGHT: usize = 2;
/// Tiger observation: the tiger is heard on the left.
pub const HEAR_LEFT: usize = 0;
/// Tiger observation: the tiger is heard on the right.
pub const HEAR_RIGHT: usize = 1;

/// The Tiger problem (Kaelbling, Littman & Cassandra 1998, "Planning and acting in partially
/// observable stochastic domains", section 5.1), as in Cassandra's `tiger.95.POMDP`:
///
/// - states `tiger-left`, `tiger-right`; actions `listen`, `open-left`, `open-right`;
///   observations `hear-left`, `hear-right`;
/// - listening costs 1 (reward −1), leaves the state unchanged and reports the tiger's side
///   correctly with probability 0.85;
/// - opening the door without the tiger gives +10, the door with the tiger −100; either way
///   the problem resets (the tiger is placed uniformly at random) and the observation is
///   uninformative (0.5 each);
/// - γ = 0.95, start uniform. There are no terminal states: the problem goes on forever.
pub fn tiger() -> Pomdp {
    let mut b = MdpBuilder::new(2, 3);
    b.gamma(0.95);
    for s in [TIGER_LEFT, TIGER_RIGHT] {
        b.transition(s, LISTEN, s, 1.0, -1.0);
        for (a, tiger_side) in [(OPEN_LEFT, TIGER_LEFT), (OPEN_RIGHT, TIGER_RIGHT)] {
            let r = if s == tiger_side { -100.0 } else { 10.0 };
            b.transition(s, a, TIGER_LEFT, 0.5, r);
            b.transition(s, a, TIGER_RIGHT, 0.5, r);
        }
    }
    let label = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mdp = b
        .build()
        .and_then(|m| m.with_state_labels(label(&["tiger-left", "tiger-right"])))
        .and_then(|m| m.with_action_labels(label(&["listen", "open-left", "open-right"])))
        .expect("the Tiger model is a fixed valid model");
    let obs = |a: usize, s2: usize, o: usize| match a {
        LISTEN => {
            if (s2 == TIGER_LEFT) == (o == HEAR_LEFT) {
                0.85
            } else {
                0.15
            }
        }
        _ => 0.5,
    };
    Pomdp::from_fn(mdp, 2, obs)
        .and_then(|p| p.with_observation_labels(label(&["hear-left", "hear-right"])))
        .expect("the Tiger observation model is fixed and valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiger_builds_and_has_the_published_numbers() {
        let t = tiger();
        let m = t.mdp();
        assert_eq!((m.n_states(), m.n_actions(), t.n_observations()), (2, 3, 2));
        assert_eq!(m.gamma(), 0.95);
        assert_eq!(m.expected_reward(m.row(TIGER_LEFT, LISTEN).unwrap()), -1.0);
        assert_eq!(
            m.expected_reward(m.row(TIGER_LEFT, OPEN_LEFT).unwrap()),
            -100.0
        );
        assert_eq!(
            m.expected_reward(m.row(TIGER_LEFT, OPEN_RIGHT).unwrap()),
            10.0
        );
        assert_eq!(
            m.expected_reward(m.row(TIGER_RIGHT, OPEN_LEFT).unwrap()),
            10.0
        );
        assert_eq!(t.observation_prob(LISTEN, TIGER_RIGHT, HEAR_RIGHT), 0.85);
        assert_eq!(t.observation_index("hear-right"), Some(HEAR_RIGHT));
        assert_eq!(t.initial_belief(), vec![0.5, 0.5]);
    }
}
