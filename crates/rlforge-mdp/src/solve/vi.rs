//! Value iteration: Jacobi sweeps (parallel, bit-identical for any thread count) and
//! in-place Gauss–Seidel sweeps, with Puterman's ε-optimal stopping rule.

use super::termination::{check_proper_weights, proper_rows};
use super::{
    Solution, SolveOptions, Stopping, Sweeper, bellman_max, bellman_residual, greedy_rows,
    max_change, one_hot, q_rows, rows_to_actions, vi_threshold,
};
use crate::error::{MdpError, Result};
use crate::model::Mdp;
use crate::with_kernel;
use std::time::Instant;

/// Value iteration V_{k+1} = L V_k from V_0 = 0 with Jacobi sweeps (all states updated from
/// V_k), on `opts.threads` threads with bit-identical results.
///
/// `opts.stopping` = [`Stopping::Span`] replaces the rule below by Puterman's span rule
/// (see [`Stopping`]).
///
/// Stopping rule (Puterman 1994, Thm 6.3.1): for 0 < γ < 1, stop at the first k with
/// ‖V_{k+1} − V_k‖∞ < ε(1−γ)/(2γ). Then ‖V_{k+1} − V*‖∞ < ε/2 and the greedy policy of
/// V_{k+1} is ε-optimal. γ = 0 stops after one sweep (V = max_a R, exact). For γ = 1 the
/// rule has no such guarantee; it stops when ‖V_{k+1} − V_k‖∞ < ε, after checking that a
/// proper policy exists ([`MdpError::NonTerminating`] otherwise).
///
/// Returns `v = V_{k+1}`, `q = R + γ P v`, the greedy policy of `q` (lowest index on ties;
/// for γ = 1, if that policy is not proper, the proper policy among the actions within ε
/// of the best — or [`MdpError::NonTerminating`] if there is none), `iterations` = sweeps
/// and `residual` = ‖L v − v‖∞.
pub fn value_iteration(mdp: &Mdp, opts: &SolveOptions) -> Result<Solution> {
    opts.validate()?;
    let t0 = Instant::now();
    let gamma = mdp.gamma();
    if gamma == 1.0 {
        proper_rows(mdp, |_| true).map_err(|state| MdpError::NonTerminating { state })?;
    }
    let sw = Sweeper::new(opts.threads)?;
    let threshold = vi_threshold(opts.epsilon, gamma);
    let n = mdp.n_states();
    let rewards = mdp.row_rewards();
    let mut v = vec![0.0; n];
    let mut next = vec![0.0; n];
    let span = opts.stopping == Stopping::Span && gamma > 0.0 && gamma < 1.0;
    // The span rule's threshold is twice the sup-norm one: ε(1−γ)/γ.
    let threshold = if span { 2.0 * threshold } else { threshold };
    let mut iterations = 0;
    let mut correction = 0.0;
    with_kernel!(mdp, |k| {
        loop {
            let cur: &[f64] = &v;
            let (lo, hi) = sw.map_diff_range(cur, &mut next, |s| {
                bellman_max(k, mdp.rows(s), rewards, gamma, cur)
            });
            iterations += 1;
            std::mem::swap(&mut v, &mut next);
            let delta = if span { hi - lo } else { hi.max(-lo) };
            if delta < threshold {
                if span {
                    correction = gamma / (1.0 - gamma) * 0.5 * (hi + lo);
                }
                break;
            }
            if !delta.is_finite() || iterations == opts.max_iterations {
                return Err(MdpError::NotConverged {
                    method: "value iteration",
                    iterations,
                    residual: delta,
                    target: threshold,
                });
            }
        }
    });
    if correction != 0.0 {
        // MacQueen's bounds V_{k+1} + γ/(1−γ)·[min, max] contain V*; take their midpoint.
        for (x, &t) in v.iter_mut().zip(mdp.terminal()) {
            if !t {
                *x += correction;
            }
        }
    }
    finish(
        mdp,
        &sw,
        v,
        opts.epsilon,
        iterations,
        iterations,
        t0,
        "value iteration",
    )
}

/// Gauss–Seidel value iteration: in-place sweeps in state order, each backup using the
/// values already updated in the same sweep (Puterman 1994, §6.3.3). Sequential; ignores
/// `opts.threads` except for the final certification and Q sweeps.
///
/// Stopping rule: sweep until the in-place change ‖V_{k+1} − V_k‖∞ falls below the value
/// iteration threshold (ε(1−γ)/(2γ), or ε for γ = 1); then certify with one Jacobi backup
/// V' = L V_{k+1}: if ‖V' − V_{k+1}‖∞ is below the same threshold, return V' — the premise
/// of Thm 6.3.1, so V' is within ε/2 of V* and its greedy policy is ε-optimal exactly as for
/// [`value_iteration`] — else continue sweeping from V'. `iterations` counts all sweeps
/// (Gauss–Seidel and certification). γ = 1 needs a proper policy, as in value iteration.
pub fn gauss_seidel(mdp: &Mdp, opts: &SolveOptions) -> Result<Solution> {
    opts.validate()?;
    let t0 = Instant::now();
    let gamma = mdp.gamma();
    if gamma == 1.0 {
        proper_rows(mdp, |_| true).map_err(|state| MdpError::NonTerminating { state })?;
    }
    let sw = Sweeper::new(opts.threads)?;
    let threshold = vi_threshold(opts.epsilon, gamma);
    let n = mdp.n_states();
    let rewards = mdp.row_rewards();
    let mut v = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut iterations = 0;
    with_kernel!(mdp, |k| {
        loop {
            let mut delta = 0.0f64;
            for s in 0..n {
                let x = bellman_max(k, mdp.rows(s), rewards, gamma, &v);
                delta = max_change(delta, (x - v[s]).abs());
                v[s] = x;
            }
            iterations += 1;
            if delta < threshold && iterations < opts.max_iterations {
                let cur: &[f64] = &v;
                let jacobi = sw.map_max_diff(cur, &mut next, |s| {
                    bellman_max(k, mdp.rows(s), rewards, gamma, cur)
                });
                iterations += 1;
                std::mem::swap(&mut v, &mut next);
                if jacobi < threshold {
                    break;
                }
                delta = jacobi;
            }
            if !delta.is_finite() || iterations >= opts.max_iterations {
                return Err(MdpError::NotConverged {
                    method: "Gauss-Seidel value iteration",
                    iterations,
                    residual: delta,
                    target: threshold,
                });
            }
        }
    });
    finish(
        mdp,
        &sw,
        v,
        opts.epsilon,
        iterations,
        iterations,
        t0,
        "Gauss-Seidel value iteration",
    )
}

/// One Jacobi Bellman sweep `out = L v` (`out[s] = max_a R(s,a) + γ Σ_s' P(s'|s,a) v[s']`,
/// 0 at terminal states) on the sweeper's threads; returns ‖out − v‖∞. This is one
/// iteration of [`value_iteration`], bit-identical for any thread count.
pub fn bellman_sweep(mdp: &Mdp, sweeper: &Sweeper, v: &[f64], out: &mut [f64]) -> Result<f64> {
    super::check_values_shape(mdp, "values", v)?;
    super::check_values_shape(mdp, "output values", out)?;
    let (rewards, gamma) = (mdp.row_rewards(), mdp.gamma());
    Ok(with_kernel!(mdp, |k| sweeper.map_max_diff(v, out, |s| {
        bellman_max(k, mdp.rows(s), rewards, gamma, v)
    })))
}

/// Q-values, greedy policy and residual of a final `v`; for γ = 1 also the properness of
/// the returned policy (with the repair described in [`value_iteration`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish(
    mdp: &Mdp,
    sw: &Sweeper,
    v: Vec<f64>,
    epsilon: f64,
    iterations: usize,
    sweeps: usize,
    t0: Instant,
    method: &'static str,
) -> Result<Solution> {
    let q = with_kernel!(mdp, |k| q_rows(sw, mdp, k, &v));
    let mut rows = greedy_rows(mdp, &q, 0.0);
    if mdp.gamma() == 1.0 && check_proper_weights(mdp, &one_hot(mdp, &rows)).is_err() {
        // Ties (within ε) between a looping action and a terminating one: keep the values,
        // pick a proper policy among the near-greedy actions.
        let best: Vec<f64> = (0..mdp.n_states())
            .map(|s| {
                q[mdp.rows(s)]
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        let row_state: Vec<usize> = (0..mdp.n_states())
            .flat_map(|s| mdp.rows(s).map(move |_| s))
            .collect();
        rows = proper_rows(mdp, |r| q[r] >= best[row_state[r]] - epsilon)
            .map_err(|state| MdpError::NonTerminating { state })?;
    }
    let residual = bellman_residual(mdp, &q, &v);
    Ok(Solution {
        v,
        q,
        policy: rows_to_actions(mdp, &rows),
        iterations,
        sweeps: sweeps + 1,
        residual,
        elapsed: t0.elapsed(),
        method,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    /// A bandit-like chain: γ = 0 makes V = max R in one sweep.
    #[test]
    fn gamma_zero_is_one_exact_sweep() {
        let mut b = MdpBuilder::new(2, 2);
        b.gamma(0.0);
        b.transition(0, 0, 1, 1.0, 3.0)
            .transition(0, 1, 0, 1.0, 5.0);
        b.transition(1, 0, 0, 1.0, -1.0)
            .transition(1, 1, 1, 1.0, -2.0);
        let m = b.build().unwrap();
        for sol in [
            value_iteration(&m, &SolveOptions::default()).unwrap(),
            gauss_seidel(&m, &SolveOptions::default()).unwrap(),
        ] {
            assert_eq!(sol.v, vec![5.0, -1.0]);
            assert_eq!(sol.policy, vec![Some(1), Some(0)]);
        }
    }

    #[test]
    fn span_rule_stops_early_with_values_within_half_epsilon() {
        // Dense random rows overlap a lot, so V_{k+1} − V_k becomes nearly constant across
        // states quickly: its span contracts much faster than γ while its sup norm does not,
        // so the span rule stops after far fewer sweeps than the sup-norm rule.
        let m = crate::random::random_dense(30, 3, 0.95, 5, crate::model::Storage::Dense).unwrap();
        let eps = 1e-6;
        let sup = value_iteration(
            &m,
            &SolveOptions {
                epsilon: 1e-12,
                ..Default::default()
            },
        )
        .unwrap();
        let span = value_iteration(
            &m,
            &SolveOptions {
                epsilon: eps,
                stopping: Stopping::Span,
                ..Default::default()
            },
        )
        .unwrap();
        let err = sup
            .v
            .iter()
            .zip(&span.v)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < eps / 2.0, "{err}");
        assert!(
            span.iterations * 3 < sup.iterations,
            "{} vs {}",
            span.iterations,
            sup.iterations
        );
    }

    #[test]
    fn iteration_limit_is_an_error() {
        let mut b = MdpBuilder::new(1, 1);
        b.gamma(0.99).transition(0, 0, 0, 1.0, 1.0);
        let m = b.build().unwrap();
        let opts = SolveOptions {
            max_iterations: 5,
            ..Default::default()
        };
        assert!(matches!(
            value_iteration(&m, &opts),
            Err(MdpError::NotConverged { iterations: 5, .. })
        ));
        assert!(matches!(
            gauss_seidel(&m, &opts),
            Err(MdpError::NotConverged { iterations: 5, .. })
        ));
    }

    #[test]
    fn gamma_one_tie_between_loop_and_exit_returns_a_proper_policy() {
        // State 0: action 0 loops with reward 0, action 1 exits with reward 0. V* = 0 and
        // both actions are greedy; the lowest index loops forever, so the exit is chosen.
        let mut b = MdpBuilder::new(2, 2);
        b.gamma(1.0).terminal(1);
        b.transition(0, 0, 0, 1.0, 0.0)
            .transition(0, 1, 1, 1.0, 0.0);
        let m = b.build().unwrap();
        let sol = value_iteration(&m, &SolveOptions::default()).unwrap();
        assert_eq!(sol.v, vec![0.0, 0.0]);
        assert_eq!(sol.policy, vec![Some(1), None]);
    }
}
