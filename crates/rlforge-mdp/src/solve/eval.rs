//! Policy evaluation (exact by a dense LU solve, iterative by Jacobi sweeps with a
//! guaranteed error bound), Q-values and advantages, and per-state views of row tables.

use super::termination::check_proper_weights;
use super::{
    PolicyRef, SolveOptions, Sweeper, check_policy_shape, check_values_shape, linalg, q_rows,
};
use crate::error::{MdpError, Result};
use crate::model::{Kernel, Mdp};
use crate::policy::Policy;
use crate::with_kernel;

/// Largest model [`evaluate_exact`] accepts: the dense matrix needs 8·S² bytes (128 MiB at
/// this limit) and the LU solve about (2/3)·S³ flops (≈ 5·10¹⁰, several seconds). Above it
/// use [`evaluate_iterative`], whose sweeps cost O(entries) each.
pub const EXACT_EVAL_MAX_STATES: usize = 4096;

/// The result of an iterative evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The value estimate, with ‖v − V^π‖∞ ≤ `error_bound` ≤ ε.
    pub v: Vec<f64>,
    /// Sweeps run (not counting the sweeps that bound the time to termination for γ = 1).
    pub iterations: usize,
    /// ‖V_k − V_{k−1}‖∞ of the last sweep.
    pub residual: f64,
    /// The certified bound on ‖v − V^π‖∞ (see [`evaluate_iterative`]).
    pub error_bound: f64,
}

/// V^π exactly, by solving (I − γ P_π) V = R_π with dense LU and partial pivoting.
///
/// Terminal states get value 0. With γ = 1 the policy must be proper (it is checked first,
/// [`MdpError::NonTerminating`] otherwise), which makes the system non-singular. Models
/// with more than [`EXACT_EVAL_MAX_STATES`] states give [`MdpError::TooLarge`]: use
/// [`evaluate_iterative`] instead.
pub fn evaluate_exact(mdp: &Mdp, policy: &Policy) -> Result<Vec<f64>> {
    check_policy_shape(mdp, policy)?;
    exact_from_weights(mdp, policy.row_probs(), "evaluate_exact")
}

/// [`evaluate_exact`] on row weights.
pub(crate) fn exact_from_weights(
    mdp: &Mdp,
    weights: &[f64],
    method: &'static str,
) -> Result<Vec<f64>> {
    let n = mdp.n_states();
    if n > EXACT_EVAL_MAX_STATES {
        return Err(MdpError::TooLarge {
            method,
            n,
            bytes: n.saturating_mul(n).saturating_mul(8),
            limit: EXACT_EVAL_MAX_STATES * EXACT_EVAL_MAX_STATES * 8,
        });
    }
    let gamma = mdp.gamma();
    if gamma == 1.0 {
        check_proper_weights(mdp, weights)?;
    }
    let mut a = vec![0.0f64; n * n];
    let mut b = vec![0.0f64; n];
    let rewards = mdp.row_rewards();
    for s in 0..n {
        a[s * n + s] = 1.0;
        for row in mdp.rows(s) {
            let w = weights[row];
            if w == 0.0 {
                continue;
            }
            b[s] += w * rewards[row];
            with_kernel!(mdp, |k| k.for_each(row, |s2, p, _| {
                a[s * n + s2] -= gamma * w * p;
            }));
        }
    }
    linalg::solve_dense(&mut a, n, &mut b)?;
    Ok(b)
}

/// V^π by Jacobi sweeps V_{k+1} = R_π + γ P_π V_k from V_0 = 0, single-threaded; see
/// [`evaluate_iterative_with`] for the stopping rule and threads.
pub fn evaluate_iterative(
    mdp: &Mdp,
    policy: &Policy,
    epsilon: f64,
    max_iterations: usize,
) -> Result<Evaluation> {
    let opts = SolveOptions {
        epsilon,
        max_iterations,
        ..SolveOptions::default()
    };
    evaluate_iterative_with(mdp, policy, &opts)
}

/// V^π by Jacobi sweeps V_{k+1} = R_π + γ P_π V_k from V_0 = 0, to a GUARANTEED accuracy
/// ‖V − V^π‖∞ ≤ ε (`opts.epsilon`), on `opts.threads` threads (bit-identical results).
///
/// Stopping rule, with e_k = V_{k+1} − V_k = (γP_π)^k e_0 and
/// V^π − V_{k+1} = Σ_{j≥1} (γP_π)^j e_k:
/// * γ < 1: ‖V_{k+1} − V^π‖∞ ≤ γ/(1−γ)·‖e_k‖∞, so stop when ‖e_k‖∞ ≤ ε(1−γ)/γ
///   (γ = 0: after one sweep, which is exact).
/// * γ = 1: the policy must be proper (checked, else [`MdpError::NonTerminating`]). The
///   bound is Σ_{j≥1} P^j 1 ≤ N̄ − 1, where N̄ bounds the expected number of steps to
///   termination: with u_j = P^j 1 (the probability of not having terminated after j
///   steps), m the first step with ρ = ‖u_m‖∞ ≤ 1/2, N̄ = Σ_{j<m} ‖u_j‖∞ / (1 − ρ). Stop
///   when ‖e_k‖∞·(N̄ − 1) ≤ ε. Computing N̄ costs m extra sweeps.
///
/// Reaching `opts.max_iterations` sweeps is [`MdpError::NotConverged`].
pub fn evaluate_iterative_with(
    mdp: &Mdp,
    policy: &Policy,
    opts: &SolveOptions,
) -> Result<Evaluation> {
    opts.validate()?;
    check_policy_shape(mdp, policy)?;
    let sw = Sweeper::new(opts.threads)?;
    let mut v = vec![0.0; mdp.n_states()];
    let (iterations, residual, error_bound) = iterate_policy(
        mdp,
        &sw,
        PolicyRef::Weights(policy.row_probs()),
        &mut v,
        opts.epsilon,
        opts.max_iterations,
    )?;
    Ok(Evaluation {
        v,
        iterations,
        residual,
        error_bound,
    })
}

/// Jacobi policy evaluation from the given `v` (warm start) to accuracy
/// `target`; returns (sweeps, last ‖ΔV‖∞, certified error bound). See
/// [`evaluate_iterative_with`].
pub(crate) fn iterate_policy(
    mdp: &Mdp,
    sw: &Sweeper,
    pol: PolicyRef<'_>,
    v: &mut Vec<f64>,
    target: f64,
    max_iterations: usize,
) -> Result<(usize, f64, f64)> {
    let gamma = mdp.gamma();
    with_kernel!(mdp, |k| {
        // factor · ‖e_k‖∞ bounds ‖V_{k+1} − V^π‖∞.
        let factor = if gamma < 1.0 {
            gamma / (1.0 - gamma)
        } else {
            check_proper_weights(mdp, &pol.weights(mdp))?;
            termination_steps_bound(mdp, k, sw, pol, max_iterations)? - 1.0
        };
        let rewards = mdp.row_rewards();
        let mut next = vec![0.0; v.len()];
        let mut sweeps = 0;
        loop {
            let cur: &[f64] = v;
            let delta = sw.map_max_diff(cur, &mut next, |s| {
                pol.backup(k, mdp, rewards, gamma, s, cur)
            });
            sweeps += 1;
            std::mem::swap(v, &mut next);
            let bound = factor * delta;
            if bound <= target {
                return Ok((sweeps, delta, bound));
            }
            if !delta.is_finite() || sweeps == max_iterations {
                return Err(MdpError::NotConverged {
                    method: "iterative policy evaluation",
                    iterations: sweeps,
                    residual: delta,
                    target: if factor > 0.0 {
                        target / factor
                    } else {
                        target
                    },
                });
            }
        }
    })
}

/// N̄ ≥ max_s E[steps to termination from s] for a proper policy (γ = 1); see
/// [`evaluate_iterative_with`].
fn termination_steps_bound<K: super::SweepKernel>(
    mdp: &Mdp,
    k: &K,
    sw: &Sweeper,
    pol: PolicyRef<'_>,
    max_iterations: usize,
) -> Result<f64> {
    let mut u: Vec<f64> = mdp
        .terminal()
        .iter()
        .map(|&t| if t { 0.0 } else { 1.0 })
        .collect();
    let mut next = vec![0.0; u.len()];
    let zero = vec![0.0; mdp.n_rows()];
    let mut sum = 0.0;
    for _ in 0..max_iterations {
        let norm = u.iter().copied().fold(0.0, f64::max);
        if norm <= 0.5 {
            return Ok(sum / (1.0 - norm));
        }
        sum += norm;
        let cur: &[f64] = &u;
        // u ← P_π u: the policy backup with zero rewards and γ = 1.
        sw.map_max_diff(cur, &mut next, |s| pol.backup(k, mdp, &zero, 1.0, s, cur));
        std::mem::swap(&mut u, &mut next);
    }
    Err(MdpError::NotConverged {
        method: "termination-time bound (gamma = 1)",
        iterations: max_iterations,
        residual: u.iter().copied().fold(0.0, f64::max),
        target: 0.5,
    })
}

/// Q(s, a) = R(s, a) + γ Σ_s' P(s'|s,a) v(s') for every row (see [`state_view`] to read one
/// state's values).
pub fn q_values(mdp: &Mdp, v: &[f64]) -> Result<Vec<f64>> {
    check_values_shape(mdp, "values", v)?;
    let sw = Sweeper { pool: None };
    Ok(with_kernel!(mdp, |k| q_rows(&sw, mdp, k, v)))
}

/// Advantages A(s, a) = Q(s, a) − v(s) per row, Q from [`q_values`].
///
/// With v = V^π of `policy` (e.g. from [`evaluate_exact`]) these are the advantages A^π,
/// and Σ_a π(a|s) A^π(s, a) = 0 in every state. `policy` must belong to `mdp`.
pub fn advantages(mdp: &Mdp, policy: &Policy, v: &[f64]) -> Result<Vec<f64>> {
    check_policy_shape(mdp, policy)?;
    let mut a = q_values(mdp, v)?;
    for s in 0..mdp.n_states() {
        for row in mdp.rows(s) {
            a[row] -= v[s];
        }
    }
    Ok(a)
}

/// `(action, value)` for every action available in state `s`, from a per-row table such as
/// Q-values or advantages (empty for a terminal state).
pub fn state_view(mdp: &Mdp, per_row: &[f64], s: usize) -> Result<Vec<(usize, f64)>> {
    if per_row.len() != mdp.n_rows() {
        return Err(MdpError::ShapeMismatch {
            what: "per-row values".into(),
            expected: format!("{} values (one per row)", mdp.n_rows()),
            found: per_row.len().to_string(),
        });
    }
    if s >= mdp.n_states() {
        return Err(MdpError::StateOutOfRange {
            what: "state",
            state: s,
            n_states: mdp.n_states(),
        });
    }
    Ok(mdp
        .rows(s)
        .map(|row| (mdp.row_action(row), per_row[row]))
        .collect())
}

/// A per-row table as `S x A` rows, `missing` where an action is unavailable (and for the
/// whole row of a terminal state).
pub fn per_row_table(mdp: &Mdp, per_row: &[f64], missing: f64) -> Result<Vec<Vec<f64>>> {
    if per_row.len() != mdp.n_rows() {
        return Err(MdpError::ShapeMismatch {
            what: "per-row values".into(),
            expected: format!("{} values (one per row)", mdp.n_rows()),
            found: per_row.len().to_string(),
        });
    }
    Ok((0..mdp.n_states())
        .map(|s| {
            let mut t = vec![missing; mdp.n_actions()];
            for row in mdp.rows(s) {
                t[mdp.row_action(row)] = per_row[row];
            }
            t
        })
        .collect())
}

/// [`per_row_table`] flat and row-major, `out[s * A + a]`: `per_row` itself, without a copy,
/// when every state offers every action (its rows are then `s * A + a`), e.g. for a Python
/// (S, A) array made from it without building S vectors first.
pub fn per_row_table_flat(mdp: &Mdp, per_row: Vec<f64>, missing: f64) -> Result<Vec<f64>> {
    if per_row.len() != mdp.n_rows() {
        return Err(MdpError::ShapeMismatch {
            what: "per-row values".into(),
            expected: format!("{} values (one per row)", mdp.n_rows()),
            found: per_row.len().to_string(),
        });
    }
    let na = mdp.n_actions();
    if mdp.n_rows() == mdp.n_states() * na {
        return Ok(per_row);
    }
    let mut out = vec![missing; mdp.n_states() * na];
    for s in 0..mdp.n_states() {
        for row in mdp.rows(s) {
            out[s * na + mdp.row_action(row)] = per_row[row];
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    #[test]
    fn flat_table_is_the_table_row_by_row() {
        // State 1 offers only action 1, state 2 is terminal; then a full model.
        let mut b = MdpBuilder::new(3, 2);
        b.gamma(0.9).terminal(2);
        b.transition(0, 0, 1, 1.0, 1.0)
            .transition(0, 1, 2, 1.0, 2.0)
            .transition(1, 1, 0, 1.0, 3.0);
        let partial = b.build().unwrap();
        let full = crate::random::random_sparse(5, 3, 2, 0.9, 1, crate::Storage::Sparse).unwrap();
        for m in [partial, full] {
            let per_row: Vec<f64> = (0..m.n_rows()).map(|r| r as f64 + 0.5).collect();
            let table = per_row_table(&m, &per_row, -7.0).unwrap();
            let flat = per_row_table_flat(&m, per_row.clone(), -7.0).unwrap();
            assert_eq!(flat, table.concat());
        }
        assert!(
            per_row_table_flat(
                &crate::random::random_sparse(5, 3, 2, 0.9, 1, crate::Storage::Sparse).unwrap(),
                vec![0.0; 2],
                0.0
            )
            .is_err()
        );
    }

    /// One state looping on itself with reward 1 w.p. p, terminating w.p. 1 − p (reward 1):
    /// V = 1 + γ p V, so V = 1 / (1 − γ p).
    fn leaky(p: f64, gamma: f64) -> Mdp {
        let mut b = MdpBuilder::new(2, 1);
        b.gamma(gamma).terminal(1);
        b.transition(0, 0, 0, p, 1.0)
            .transition(0, 0, 1, 1.0 - p, 1.0);
        b.build().unwrap()
    }

    #[test]
    fn exact_and_iterative_match_the_geometric_series() {
        for (p, gamma) in [(0.5, 1.0), (0.9, 0.95), (0.0, 1.0), (0.99, 1.0), (0.3, 0.0)] {
            let m = leaky(p, gamma);
            let pi = Policy::uniform(&m);
            let truth = 1.0 / (1.0 - gamma * p);
            let v = evaluate_exact(&m, &pi).unwrap();
            assert!((v[0] - truth).abs() < 1e-12 * truth, "{p} {gamma}: {v:?}");
            assert_eq!(v[1], 0.0);
            let e = evaluate_iterative(&m, &pi, 1e-8, 1_000_000).unwrap();
            assert!(e.error_bound <= 1e-8);
            assert!((e.v[0] - truth).abs() <= 1e-8, "{p} {gamma}: {e:?}");
        }
    }

    #[test]
    fn termination_bound_is_an_upper_bound_on_expected_steps() {
        // Expected steps of the leaky loop: 1 / (1 − p).
        for p in [0.0, 0.5, 0.9, 0.999] {
            let m = leaky(p, 1.0);
            let w = vec![1.0];
            let sw = Sweeper { pool: None };
            let pol = PolicyRef::Weights(&w);
            let nbar =
                with_kernel!(&m, |k| termination_steps_bound(&m, k, &sw, pol, 100_000)).unwrap();
            let steps = 1.0 / (1.0 - p);
            assert!(
                nbar >= steps - 1e-9 && nbar <= 4.0 * steps + 1.0,
                "{p}: {nbar}"
            );
        }
    }

    #[test]
    fn too_large_and_shape_errors() {
        let m = leaky(0.5, 0.9);
        let other = {
            let mut b = MdpBuilder::new(1, 2);
            b.transition(0, 0, 0, 1.0, 0.0)
                .transition(0, 1, 0, 1.0, 0.0);
            b.gamma(0.5).build().unwrap()
        };
        let pi = Policy::uniform(&other);
        assert!(matches!(
            evaluate_exact(&m, &pi),
            Err(MdpError::ShapeMismatch { .. })
        ));
        assert!(matches!(
            q_values(&m, &[0.0]),
            Err(MdpError::ShapeMismatch { .. })
        ));
        let n = EXACT_EVAL_MAX_STATES + 1;
        let mut b = MdpBuilder::new(n, 1);
        for s in 0..n {
            b.transition(s, 0, s, 1.0, 0.0);
        }
        let big = b.gamma(0.5).build().unwrap();
        assert!(matches!(
            evaluate_exact(&big, &Policy::uniform(&big)),
            Err(MdpError::TooLarge { n: 4097, .. })
        ));
    }

    #[test]
    fn views_list_available_actions() {
        let mut b = MdpBuilder::new(2, 3);
        b.transition(0, 0, 0, 1.0, 1.0)
            .transition(0, 2, 1, 1.0, 2.0);
        b.transition(1, 1, 1, 1.0, 3.0);
        let m = b.gamma(0.5).build().unwrap();
        let q = q_values(&m, &[0.0, 0.0]).unwrap();
        assert_eq!(state_view(&m, &q, 0).unwrap(), vec![(0, 1.0), (2, 2.0)]);
        assert_eq!(state_view(&m, &q, 1).unwrap(), vec![(1, 3.0)]);
        let t = per_row_table(&m, &q, f64::NEG_INFINITY).unwrap();
        assert_eq!(t[0], vec![1.0, f64::NEG_INFINITY, 2.0]);
        assert!(state_view(&m, &q, 2).is_err());
    }
}
