//! Policy iteration (Howard 1960) and modified policy iteration (Puterman & Shin 1978).

use super::eval::{exact_from_weights, iterate_policy};
use super::termination::{check_proper_weights, proper_rows};
use super::vi::finish;
use super::{
    EvalMethod, PolicyRef, Solution, SolveOptions, Sweeper, bellman_residual, greedy_rows,
    max_change, one_hot, q_rows, rows_to_actions, vi_threshold,
};
use crate::error::{MdpError, Result};
use crate::model::Mdp;
use crate::with_kernel;
use std::time::Instant;

/// [`EvalMethod::Auto`] evaluates exactly up to this many states, iteratively above: a
/// dense LU costs (2/3)·S³ flops against O(entries) per Jacobi sweep.
pub const EXACT_EVAL_AUTO_MAX_STATES: usize = 512;

/// Relative tolerance under which two Q-values count as tied after an exact evaluation
/// (round-off of the LU solve), times (1 + ‖V‖∞).
const EXACT_TIE_RTOL: f64 = 1e-10;

/// The initial policy: greedy for the immediate reward R(s, a) (lowest index on ties), as
/// in pymdptoolbox; for γ = 1, if it is not proper, the proper "attractor" policy of
/// [`super::proper_policy`] (and [`MdpError::NonTerminating`] if no proper policy exists).
fn initial_rows(mdp: &Mdp) -> Result<Vec<usize>> {
    let rows = greedy_rows(mdp, mdp.row_rewards(), 0.0);
    if mdp.gamma() == 1.0 && check_proper_weights(mdp, &one_hot(mdp, &rows)).is_err() {
        return proper_rows(mdp, |_| true).map_err(|state| MdpError::NonTerminating { state });
    }
    Ok(rows)
}

/// Policy iteration: evaluate the policy, improve it greedily, stop when it is stable.
///
/// * Start: the policy greedy for the immediate reward R(s, a) (for γ = 1 a proper policy
///   instead if that one is not proper).
/// * Evaluation (`opts.evaluation`): exact by dense LU up to
///   [`EXACT_EVAL_AUTO_MAX_STATES`] states with [`EvalMethod::Auto`], else Jacobi sweeps
///   warm-started from the previous values to accuracy δ = ε(1−γ)/(8γ).
/// * Improvement: in each state the lowest-index action whose Q is within τ of the best,
///   τ = 10⁻¹⁰(1 + ‖V‖∞) after an exact evaluation (round-off), τ = ε(1−γ)/4 after an
///   iterative one. A stable policy is then ε/2-optimal: ‖V^π − V*‖∞ ≤ (2γδ + τ)/(1−γ).
///   For γ = 1 the iterative accuracies are δ = ε/8 and τ = ε/4 (no such bound).
/// * γ = 1: every evaluated policy must be proper ([`MdpError::NonTerminating`]
///   otherwise; under the usual stochastic-shortest-path assumptions improvement keeps
///   policies proper).
///
/// `iterations` counts evaluations; more than `opts.max_iterations` is
/// [`MdpError::NotConverged`]. The returned `v` is V^π of the final policy (exact or
/// within δ) and `policy` that policy.
pub fn policy_iteration(mdp: &Mdp, opts: &SolveOptions) -> Result<Solution> {
    opts.validate()?;
    let t0 = Instant::now();
    let n = mdp.n_states();
    let gamma = mdp.gamma();
    let exact = match opts.evaluation {
        EvalMethod::Exact => true,
        EvalMethod::Iterative => false,
        EvalMethod::Auto => n <= EXACT_EVAL_AUTO_MAX_STATES,
    };
    let (delta, tau_iter) = if gamma < 1.0 {
        (
            opts.epsilon * (1.0 - gamma) / (8.0 * gamma.max(f64::MIN_POSITIVE)),
            opts.epsilon * (1.0 - gamma) / 4.0,
        )
    } else {
        (opts.epsilon / 8.0, opts.epsilon / 4.0)
    };
    let sw = Sweeper::new(opts.threads)?;
    let mut rows = initial_rows(mdp)?;
    let mut v = vec![0.0; n];
    let mut iterations = 0;
    let mut sweeps = 0;
    loop {
        iterations += 1;
        if exact {
            let w = one_hot(mdp, &rows);
            v = exact_from_weights(mdp, &w, "policy iteration (exact evaluation)")?;
        } else {
            let pol = PolicyRef::Rows(&rows);
            let (k, _, _) = iterate_policy(mdp, &sw, pol, &mut v, delta, opts.max_iterations)?;
            sweeps += k;
        }
        let q = with_kernel!(mdp, |k| q_rows(&sw, mdp, k, &v));
        sweeps += 1;
        let vmax = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let tau = if exact {
            EXACT_TIE_RTOL * (1.0 + vmax)
        } else {
            tau_iter + EXACT_TIE_RTOL * (1.0 + vmax)
        };
        let improved = greedy_rows(mdp, &q, tau);
        if improved == rows {
            let residual = bellman_residual(mdp, &q, &v);
            return Ok(Solution {
                v,
                q,
                policy: rows_to_actions(mdp, &rows),
                iterations,
                sweeps,
                residual,
                elapsed: t0.elapsed(),
                method: "policy iteration",
            });
        }
        if iterations == opts.max_iterations {
            return Err(MdpError::NotConverged {
                method: "policy iteration",
                iterations,
                residual: bellman_residual(mdp, &q, &v),
                target: 0.0,
            });
        }
        rows = improved;
    }
}

/// Modified policy iteration (Puterman 1994, §6.5): improvement, then m = `opts.mpi_sweeps`
/// partial evaluation sweeps of the improved policy.
///
/// From v⁰, iteration n computes u⁰ = L vⁿ (Jacobi Bellman backup) and the policy π_{n+1}
/// greedy for vⁿ (lowest index on ties). If ‖u⁰ − vⁿ‖∞ < ε(1−γ)/(2γ) (ε for γ = 1) it
/// stops and returns v = u⁰, which is Thm 6.3.1's premise: ‖v − V*‖∞ < ε/2 and the greedy
/// policy of v is ε-optimal. Otherwise v^{n+1} = L_π^m u⁰.
///
/// v⁰ = min(0, min R)/(1−γ) on non-terminal states, so L v⁰ ≥ v⁰ and the iterates increase
/// monotonically to V* (Puterman Thm 6.5.5). For γ = 1, v⁰ = V^{π₀} of the initial proper
/// policy of [`policy_iteration`] (iterative, to ε/8). Sweeps run on `opts.threads` threads,
/// bit-identically. `iterations` counts improvements.
pub fn modified_policy_iteration(mdp: &Mdp, opts: &SolveOptions) -> Result<Solution> {
    opts.validate()?;
    let t0 = Instant::now();
    let n = mdp.n_states();
    let gamma = mdp.gamma();
    let sw = Sweeper::new(opts.threads)?;
    let threshold = vi_threshold(opts.epsilon, gamma);
    let mut sweeps = 0;
    let mut v = if gamma < 1.0 {
        let rmin = mdp.row_rewards().iter().copied().fold(0.0f64, f64::min);
        let c = rmin / (1.0 - gamma);
        mdp.terminal()
            .iter()
            .map(|&t| if t { 0.0 } else { c })
            .collect()
    } else {
        let rows = initial_rows(mdp)?;
        let pol = PolicyRef::Rows(&rows);
        let mut v = vec![0.0; n];
        let (k, _, _) = iterate_policy(
            mdp,
            &sw,
            pol,
            &mut v,
            opts.epsilon / 8.0,
            opts.max_iterations,
        )?;
        sweeps += k;
        v
    };
    let mut next = vec![0.0; n];
    let rewards = mdp.row_rewards();
    let mut iterations = 0;
    with_kernel!(mdp, |k| {
        loop {
            iterations += 1;
            let q = q_rows(&sw, mdp, k, &v);
            sweeps += 1;
            let rows = greedy_rows(mdp, &q, 0.0);
            // u⁰ = L vⁿ = Q at the greedy rows.
            let mut change = 0.0f64;
            for s in 0..n {
                let u = if rows[s] == usize::MAX {
                    0.0
                } else {
                    q[rows[s]]
                };
                change = max_change(change, (u - v[s]).abs());
                next[s] = u;
            }
            std::mem::swap(&mut v, &mut next);
            if change < threshold {
                break;
            }
            if !change.is_finite() || iterations == opts.max_iterations {
                return Err(MdpError::NotConverged {
                    method: "modified policy iteration",
                    iterations,
                    residual: change,
                    target: threshold,
                });
            }
            let pol = PolicyRef::Rows(&rows);
            for _ in 0..opts.mpi_sweeps {
                let cur: &[f64] = &v;
                sw.map_max_diff(cur, &mut next, |s| {
                    pol.backup(k, mdp, rewards, gamma, s, cur)
                });
                std::mem::swap(&mut v, &mut next);
                sweeps += 1;
            }
        }
    });
    finish(
        mdp,
        &sw,
        v,
        opts.epsilon,
        iterations,
        sweeps,
        t0,
        "modified policy iteration",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    /// Three states in a line, move right (reward 0) or stay (reward r_s); the far right
    /// pays 1 per step. With γ = 0.9 staying at 2 is worth 10, so moving right is optimal
    /// from 0 and 1 (0.9·10 = 9 > stay values).
    fn line() -> Mdp {
        let mut b = MdpBuilder::new(3, 2);
        b.gamma(0.9);
        for s in 0..3 {
            b.transition(s, 0, s, 1.0, if s == 2 { 1.0 } else { 0.1 });
            b.transition(s, 1, (s + 1).min(2), 1.0, 0.0);
        }
        b.build().unwrap()
    }

    #[test]
    fn exact_and_iterative_policy_iteration_agree() {
        let m = line();
        let truth = [8.1, 9.0, 10.0];
        for evaluation in [EvalMethod::Exact, EvalMethod::Iterative] {
            let opts = SolveOptions {
                evaluation,
                ..Default::default()
            };
            let sol = policy_iteration(&m, &opts).unwrap();
            for (v, t) in sol.v.iter().zip(truth) {
                assert!((v - t).abs() < 1e-6, "{evaluation:?}: {:?}", sol.v);
            }
            assert_eq!(sol.policy, vec![Some(1), Some(1), Some(0)]);
        }
        let sol = modified_policy_iteration(&m, &SolveOptions::default()).unwrap();
        for (v, t) in sol.v.iter().zip(truth) {
            assert!((v - t).abs() < 1e-6, "{:?}", sol.v);
        }
    }

    #[test]
    fn mpi_with_zero_sweeps_is_value_iteration() {
        let m = line();
        let opts = SolveOptions {
            mpi_sweeps: 0,
            ..Default::default()
        };
        let sol = modified_policy_iteration(&m, &opts).unwrap();
        assert!((sol.v[2] - 10.0).abs() < 1e-6);
    }
}
