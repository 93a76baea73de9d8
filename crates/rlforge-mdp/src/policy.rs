//! Stochastic policies π(a|s) over a model's rows, and greedy policies from Q.

use crate::error::{MdpError, Result};
use crate::model::{Mdp, PROB_TOLERANCE};

/// A stochastic policy: one probability per row of its MDP (π(a|s) for each available pair).
/// Terminal states have no rows and so no probabilities.
#[derive(Clone, Debug, PartialEq)]
pub struct Policy {
    probs: Vec<f64>,
}

impl Policy {
    /// The uniform random policy over each state's available actions.
    pub fn uniform(mdp: &Mdp) -> Self {
        let mut probs = vec![0.0; mdp.n_rows()];
        for s in 0..mdp.n_states() {
            let r = mdp.rows(s);
            let n = r.len() as f64;
            for row in r {
                probs[row] = 1.0 / n;
            }
        }
        Self { probs }
    }

    /// The deterministic policy taking `actions[s]` in each state (ignored for terminal states).
    pub fn deterministic(mdp: &Mdp, actions: &[usize]) -> Result<Self> {
        if actions.len() != mdp.n_states() {
            return Err(MdpError::ShapeMismatch {
                what: "deterministic policy".into(),
                expected: format!("{} actions (one per state)", mdp.n_states()),
                found: actions.len().to_string(),
            });
        }
        let mut probs = vec![0.0; mdp.n_rows()];
        for (s, &a) in actions.iter().enumerate() {
            if mdp.is_terminal(s) {
                continue;
            }
            probs[mdp.row_checked(s, a)?] = 1.0;
        }
        Ok(Self { probs })
    }

    /// A policy from a table `table[s][a]` = π(a|s) over all A actions; unavailable actions
    /// and terminal states must have probability 0, and each non-terminal row must sum to 1.
    pub fn from_table(mdp: &Mdp, table: &[Vec<f64>]) -> Result<Self> {
        if table.len() != mdp.n_states() {
            return Err(MdpError::ShapeMismatch {
                what: "policy table".into(),
                expected: format!("{} rows (one per state)", mdp.n_states()),
                found: table.len().to_string(),
            });
        }
        let mut probs = vec![0.0; mdp.n_rows()];
        for (s, row) in table.iter().enumerate() {
            if row.len() != mdp.n_actions() {
                return Err(MdpError::ShapeMismatch {
                    what: format!("policy table row {s}"),
                    expected: format!("{} probabilities (one per action)", mdp.n_actions()),
                    found: row.len().to_string(),
                });
            }
            for (a, &p) in row.iter().enumerate() {
                if !p.is_finite() {
                    return Err(MdpError::NonFinite {
                        what: "policy probability",
                        location: format!("s={s}, a={a}"),
                        value: p,
                    });
                }
                if p < 0.0 {
                    return Err(MdpError::BadDistribution {
                        what: "policy",
                        location: format!("s={s}, a={a}"),
                        problem: format!("probability {p} is negative"),
                    });
                }
                match mdp.row(s, a) {
                    Some(r) => probs[r] = p,
                    None if p != 0.0 => {
                        return Err(MdpError::BadDistribution {
                            what: "policy",
                            location: format!("s={s}, a={a}"),
                            problem: format!(
                                "probability {p} on an action the state does not offer"
                            ),
                        });
                    }
                    None => {}
                }
            }
        }
        Self::from_rows(mdp, probs)
    }

    /// A policy from per-row probabilities, validated.
    pub fn from_rows(mdp: &Mdp, probs: Vec<f64>) -> Result<Self> {
        if probs.len() != mdp.n_rows() {
            return Err(MdpError::ShapeMismatch {
                what: "policy".into(),
                expected: format!("{} row probabilities", mdp.n_rows()),
                found: probs.len().to_string(),
            });
        }
        for s in 0..mdp.n_states() {
            if mdp.is_terminal(s) {
                continue;
            }
            let mut sum = 0.0;
            for row in mdp.rows(s) {
                let p = probs[row];
                let a = mdp.row_action(row);
                if !p.is_finite() {
                    return Err(MdpError::NonFinite {
                        what: "policy probability",
                        location: format!("s={s}, a={a}"),
                        value: p,
                    });
                }
                if p < 0.0 {
                    return Err(MdpError::BadDistribution {
                        what: "policy",
                        location: format!("s={s}, a={a}"),
                        problem: format!("probability {p} is negative"),
                    });
                }
                sum += p;
            }
            if (sum - 1.0).abs() > PROB_TOLERANCE * 1e3 {
                return Err(MdpError::BadDistribution {
                    what: "policy",
                    location: format!("state {s}"),
                    problem: format!("action probabilities sum to {sum} (expected 1)"),
                });
            }
        }
        Ok(Self { probs })
    }

    /// The greedy policy of a Q table given per row: in each state the available action with
    /// the largest Q; ties go to the lowest action index.
    pub fn greedy(mdp: &Mdp, q_rows: &[f64]) -> Self {
        let actions = greedy_actions(mdp, q_rows);
        let mut probs = vec![0.0; mdp.n_rows()];
        for (s, a) in actions.iter().enumerate() {
            if let Some(r) = a.and_then(|a| mdp.row(s, a)) {
                probs[r] = 1.0;
            }
        }
        Self { probs }
    }

    /// π for every row.
    pub fn row_probs(&self) -> &[f64] {
        &self.probs
    }

    /// π(a|s) (0 for unavailable actions and terminal states).
    pub fn prob(&self, mdp: &Mdp, s: usize, a: usize) -> f64 {
        mdp.row(s, a).map_or(0.0, |r| self.probs[r])
    }

    /// The most probable action in each state (lowest index on ties), `None` when terminal.
    pub fn mode(&self, mdp: &Mdp) -> Vec<Option<usize>> {
        greedy_actions(mdp, &self.probs)
    }

    /// Whether every non-terminal state puts all its mass on one action.
    pub fn is_deterministic(&self) -> bool {
        self.probs.iter().all(|&p| p == 0.0 || p == 1.0)
    }
}

/// In each state the available action with the largest value in `per_row` (ties: lowest
/// action index, deterministic); `None` for terminal states.
pub fn greedy_actions(mdp: &Mdp, per_row: &[f64]) -> Vec<Option<usize>> {
    (0..mdp.n_states())
        .map(|s| {
            let mut best: Option<(usize, f64)> = None;
            for row in mdp.rows(s) {
                let v = per_row[row];
                // Strictly greater: the first (lowest-index) maximiser wins ties.
                if best.is_none_or(|(_, b)| v > b) {
                    best = Some((mdp.row_action(row), v));
                }
            }
            best.map(|(a, _)| a)
        })
        .collect()
}
