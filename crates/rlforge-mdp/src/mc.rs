//! Monte Carlo policy evaluation by simulation (first-visit and every-visit; Sutton & Barto
//! 2018, §5.1), seeded, with per-state standard errors.
//!
//! # Truncation (γ < 1)
//! Episodes that do not terminate are cut. With R_max = max |r(s,a,s')| and tolerance τ
//! (`bias_tolerance`, relative), let T = ⌈ln τ / ln γ⌉ (at least 1): episodes run at most 2T
//! steps and only visits at times t < T are counted, so every counted return has at least
//! T + 1 simulated rewards and its truncation bias is at most γ^{T+1} R_max/(1−γ)
//! ≤ τ · R_max/(1−γ). Counting only early visits does not bias the estimate: whether a
//! visit counts is decided at the visit, and by the strong Markov property the return
//! that follows is distributed as from a fresh start in that state.
//!
//! # γ = 1
//! The policy must be proper (checked first; [`MdpError::NonTerminating`] otherwise). An
//! episode longer than `max_steps` is an error rather than a silently biased return.
//!
//! # Standard errors
//! Returns from the same episode are correlated (every-visit), so episodes are the
//! independent units: with Y_e the sum of the counted returns of a state in episode e and
//! N_e their number, V̂ = ΣY/ΣN (a ratio estimator) and
//! SE² = E/(E−1) · Σ_e (Y_e − V̂ N_e)² / (ΣN)² over all E episodes (delta method). For
//! first-visit (N_e ∈ {0, 1}) this is the usual s²/n up to the factor E/(E−1) vs n/(n−1).

use crate::error::{MdpError, Result};
use crate::model::{Kernel, Mdp};
use crate::policy::Policy;
use crate::solve::check_proper;
use crate::with_kernel;
use rlforge_core::Rng;
use serde::{Deserialize, Serialize};

/// Which visits of a state contribute a return.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisitRule {
    /// Only the first visit in each episode (unbiased, independent returns).
    #[default]
    First,
    /// Every visit (more returns per episode, correlated within an episode).
    Every,
}

/// Where episodes start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum McStart {
    /// The model's start distribution.
    #[default]
    Distribution,
    /// Always this state.
    State(usize),
}

/// Options of [`mc_evaluate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McOptions {
    /// Number of episodes. Default 10 000.
    pub episodes: usize,
    /// First-visit or every-visit. Default first-visit.
    pub visits: VisitRule,
    /// Start state or distribution. Default the model's start distribution.
    pub start: McStart,
    /// τ: truncation bias allowed per return, relative to R_max/(1−γ) (γ < 1 only; see the
    /// module docs). Default 1e-6.
    pub bias_tolerance: f64,
    /// Longest episode allowed for γ = 1 (longer is an error). Default 10 000 000.
    pub max_steps: usize,
    /// Seed of the simulation.
    pub seed: u64,
}

impl Default for McOptions {
    fn default() -> Self {
        Self {
            episodes: 10_000,
            visits: VisitRule::First,
            start: McStart::Distribution,
            bias_tolerance: 1e-6,
            max_steps: 10_000_000,
            seed: 0,
        }
    }
}

impl McOptions {
    /// Checks every field against the model.
    pub fn validate(&self, mdp: &Mdp) -> Result<()> {
        if self.episodes == 0 {
            return Err(MdpError::BadParameter {
                name: "episodes",
                value: "0".into(),
                expected: "at least 1".into(),
            });
        }
        if !(self.bias_tolerance.is_finite()
            && self.bias_tolerance > 0.0
            && self.bias_tolerance < 1.0)
        {
            return Err(MdpError::BadParameter {
                name: "bias_tolerance",
                value: self.bias_tolerance.to_string(),
                expected: "a number in (0, 1)".into(),
            });
        }
        if self.max_steps == 0 {
            return Err(MdpError::BadParameter {
                name: "max_steps",
                value: "0".into(),
                expected: "at least 1".into(),
            });
        }
        if let McStart::State(s) = self.start {
            if s >= mdp.n_states() {
                return Err(MdpError::StateOutOfRange {
                    what: "start state",
                    state: s,
                    n_states: mdp.n_states(),
                });
            }
        }
        Ok(())
    }
}

/// Monte Carlo estimates per state.
#[derive(Clone, Debug, PartialEq)]
pub struct McEstimate {
    /// Estimated V^π(s); NaN for a non-terminal state no counted visit reached, 0 for
    /// terminal states.
    pub v: Vec<f64>,
    /// Standard error of each estimate (NaN without visits, +∞ with a single episode, 0 for
    /// terminal states).
    pub std_err: Vec<f64>,
    /// Number of returns averaged per state.
    pub visits: Vec<u64>,
    /// Episodes simulated.
    pub episodes: usize,
    /// For γ < 1, T: visits at t < T count and episodes are cut after 2T steps; `None`
    /// for γ = 1.
    pub horizon: Option<usize>,
    /// Episodes cut before termination (γ < 1).
    pub truncated: usize,
    /// Environment steps simulated in total.
    pub steps: u64,
}

/// Per-state sums over episodes of the shifted Y' = Y − c N, N, Y'², Y'N and N².
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    shift: f64,
    y: f64,
    n: f64,
    yy: f64,
    yn: f64,
    nn: f64,
}

/// Estimates V^π by simulating `opts.episodes` episodes of `policy` (see the module docs
/// for truncation, γ = 1 and the standard errors). Deterministic in `opts.seed`.
pub fn mc_evaluate(mdp: &Mdp, policy: &Policy, opts: &McOptions) -> Result<McEstimate> {
    opts.validate(mdp)?;
    crate::solve::check_policy_shape(mdp, policy)?;
    let n = mdp.n_states();
    let gamma = mdp.gamma();
    let (count_before, max_len) = if gamma < 1.0 {
        let t = if gamma == 0.0 {
            1
        } else {
            let t = (opts.bias_tolerance.ln() / gamma.ln()).ceil();
            if t.is_finite() {
                (t as usize).max(1)
            } else {
                1
            }
        };
        (t, 2 * t)
    } else {
        check_proper(mdp, policy)?;
        (usize::MAX, opts.max_steps)
    };
    let probs = policy.row_probs();
    let mut rng = Rng::seed_from_u64(opts.seed);
    let mut sums = vec![Sums::default(); n];
    let mut seen = vec![false; n];
    let mut ep_y = vec![0.0f64; n];
    let mut ep_n = vec![0u32; n];
    let mut stamp = vec![usize::MAX; n];
    let mut first_t = vec![0usize; n];
    let mut touched: Vec<usize> = Vec::new();
    let mut states: Vec<usize> = Vec::new();
    let mut rewards: Vec<f64> = Vec::new();
    let mut truncated = 0;
    let mut steps = 0u64;
    for e in 0..opts.episodes {
        // Rollout.
        states.clear();
        rewards.clear();
        let mut s = match opts.start {
            McStart::Distribution => mdp.sample_start(&mut rng),
            McStart::State(s) => s,
        };
        while !mdp.is_terminal(s) {
            if states.len() == max_len {
                if gamma < 1.0 {
                    truncated += 1;
                    break;
                }
                return Err(MdpError::BadParameter {
                    name: "max_steps",
                    value: opts.max_steps.to_string(),
                    expected: format!(
                        "enough steps for every episode to terminate (episode {e} did not)"
                    ),
                });
            }
            let rows = mdp.rows(s);
            let row = rows.start + rng.categorical(&probs[rows]);
            let (s2, r) = mdp.sample(row, &mut rng);
            let t = states.len();
            if stamp[s] != e {
                stamp[s] = e;
                first_t[s] = t;
            }
            states.push(s);
            rewards.push(r);
            s = s2;
        }
        steps += states.len() as u64;
        // Returns, backwards; only visits before `count_before` count.
        let mut g = 0.0;
        for t in (0..states.len()).rev() {
            g = rewards[t] + gamma * g;
            let s = states[t];
            if t < count_before && (opts.visits == VisitRule::Every || first_t[s] == t) {
                if !seen[s] {
                    seen[s] = true;
                    sums[s].shift = g;
                }
                if ep_n[s] == 0 {
                    touched.push(s);
                }
                ep_y[s] += g - sums[s].shift;
                ep_n[s] += 1;
            }
        }
        for &s in &touched {
            let (y, c) = (ep_y[s], ep_n[s] as f64);
            let a = &mut sums[s];
            a.y += y;
            a.n += c;
            a.yy += y * y;
            a.yn += y * c;
            a.nn += c * c;
            ep_y[s] = 0.0;
            ep_n[s] = 0;
        }
        touched.clear();
    }
    let big_e = opts.episodes as f64;
    let mut v = vec![f64::NAN; n];
    let mut std_err = vec![f64::NAN; n];
    let mut visits = vec![0u64; n];
    for s in 0..n {
        if mdp.is_terminal(s) {
            v[s] = 0.0;
            std_err[s] = 0.0;
            continue;
        }
        let a = sums[s];
        if a.n == 0.0 {
            continue;
        }
        visits[s] = a.n as u64;
        let mean = a.y / a.n;
        v[s] = a.shift + mean;
        let ss = (a.yy - 2.0 * mean * a.yn + mean * mean * a.nn).max(0.0);
        std_err[s] = if opts.episodes > 1 {
            (ss * big_e / (big_e - 1.0)).sqrt() / a.n
        } else {
            f64::INFINITY
        };
    }
    Ok(McEstimate {
        v,
        std_err,
        visits,
        episodes: opts.episodes,
        horizon: (gamma < 1.0).then_some(count_before),
        truncated,
        steps,
    })
}

/// R_max = max |r(s, a, s')| over all transitions with positive probability.
pub fn max_abs_reward(mdp: &Mdp) -> f64 {
    let mut m = 0.0f64;
    with_kernel!(mdp, |k| {
        for row in 0..mdp.n_rows() {
            k.for_each(row, |_, _, r| m = m.max(r.abs()));
        }
    });
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    /// Coin flips until tails: reward 1 per flip, P(continue) = p, γ = 1: V = 1/(1−p),
    /// and the number of flips is geometric with variance p/(1−p)².
    fn flips(p: f64, gamma: f64) -> Mdp {
        let mut b = MdpBuilder::new(2, 1);
        b.gamma(gamma).terminal(1);
        b.transition(0, 0, 0, p, 1.0)
            .transition(0, 0, 1, 1.0 - p, 1.0);
        b.build().unwrap()
    }

    #[test]
    fn geometric_episode_lengths() {
        let p = 0.75;
        let m = flips(p, 1.0);
        let pi = Policy::uniform(&m);
        let opts = McOptions {
            episodes: 40_000,
            seed: 3,
            ..Default::default()
        };
        let est = mc_evaluate(&m, &pi, &opts).unwrap();
        let truth = 1.0 / (1.0 - p);
        let sd = p.sqrt() / (1.0 - p);
        assert!((est.v[0] - truth).abs() < 4.0 * est.std_err[0], "{est:?}");
        // The standard error estimates sd/√E.
        let se = sd / (opts.episodes as f64).sqrt();
        assert!(
            (est.std_err[0] / se - 1.0).abs() < 0.1,
            "{} vs {se}",
            est.std_err[0]
        );
        assert_eq!(est.visits[0], 40_000);
        assert_eq!((est.v[1], est.std_err[1]), (0.0, 0.0));
        // Every-visit averages more (correlated) returns; the estimate is still close.
        let every = mc_evaluate(
            &m,
            &pi,
            &McOptions {
                visits: VisitRule::Every,
                ..opts.clone()
            },
        )
        .unwrap();
        assert!(every.visits[0] > 3 * 40_000);
        assert!(
            (every.v[0] - truth).abs() < 4.0 * every.std_err[0],
            "{every:?}"
        );
    }

    #[test]
    fn discounted_loop_is_truncated_with_bounded_bias() {
        // No termination: V = 1/(1−γ); every episode is cut.
        let mut b = MdpBuilder::new(1, 1);
        b.gamma(0.9).transition(0, 0, 0, 1.0, 1.0);
        let m = b.build().unwrap();
        let est = mc_evaluate(
            &m,
            &Policy::uniform(&m),
            &McOptions {
                episodes: 3,
                ..Default::default()
            },
        )
        .unwrap();
        let t = est.horizon.unwrap();
        assert!(0.9f64.powi(t as i32) <= 1e-6 && 0.9f64.powi(t as i32 - 1) > 1e-6);
        assert_eq!(est.truncated, 3);
        assert!((est.v[0] - 10.0).abs() <= 1e-6 * 10.0, "{}", est.v[0]);
    }

    #[test]
    fn improper_policy_and_bad_options_are_errors() {
        let mut b = MdpBuilder::new(2, 1);
        b.gamma(1.0).terminal(1).transition(0, 0, 0, 1.0, 1.0);
        let m = b.build().unwrap();
        assert_eq!(
            mc_evaluate(&m, &Policy::uniform(&m), &McOptions::default()),
            Err(MdpError::NonTerminating { state: 0 })
        );
        let bad = McOptions {
            start: McStart::State(5),
            ..Default::default()
        };
        assert!(bad.validate(&m).is_err());
    }

    #[test]
    fn same_seed_same_estimate() {
        let m = flips(0.5, 0.95);
        let pi = Policy::uniform(&m);
        let o = McOptions {
            episodes: 100,
            seed: 9,
            ..Default::default()
        };
        assert_eq!(mc_evaluate(&m, &pi, &o), mc_evaluate(&m, &pi, &o));
        assert_eq!(max_abs_reward(&m), 1.0);
    }
}
