//! Exact solvers and value functions of tabular MDPs: value iteration (Jacobi and
//! Gauss–Seidel), policy iteration, modified policy iteration, finite-horizon backward
//! induction, exact and iterative policy evaluation, Q-values and advantages.
//!
//! # Conventions shared by every solver
//! * **Terminal states** have no rows and value 0; entering one ends the episode.
//! * **Ties** between actions are broken by the lowest action index, so a solve is a pure
//!   function of the model and the options. Policy iteration counts two actions as tied
//!   when their Q-values differ by less than a small tolerance (see [`policy_iteration`]).
//! * **Stopping rules** (Puterman, *Markov Decision Processes*, 1994, Thm 6.3.1): for
//!   γ < 1, value iteration stops at the first k with ‖V_{k+1} − V_k‖∞ < ε(1−γ)/(2γ); then
//!   ‖V_{k+1} − V*‖∞ < ε/2 and the greedy policy of V_{k+1} is ε-optimal. Every method
//!   returns a `v` that is one Bellman backup past a point meeting such a test, and the
//!   policy greedy for `q = R + γ P v`.
//! * **γ = 1** (undiscounted, episodic): values are finite only for policies that reach a
//!   terminal state with probability 1 ("proper" policies, Bertsekas & Tsitsiklis 1991).
//!   The solvers first check that some proper policy exists and that the policies they
//!   evaluate or return are proper, and fail with [`MdpError::NonTerminating`] otherwise —
//!   they never loop forever. If an improper policy has a positive-reward cycle the optimal
//!   values are +∞; value iteration then stops at `max_iterations` with
//!   [`MdpError::NotConverged`].
//! * **Threads**: Jacobi sweeps (value iteration, policy evaluation, the partial
//!   evaluations of modified policy iteration, Q-values) split the states into fixed chunks
//!   of [`CHUNK_STATES`]; each state's backup is computed the same way whatever thread runs
//!   it and the max-norm is order independent, so results are bit-identical for any
//!   `threads`. Gauss–Seidel sweeps are sequential by nature and ignore `threads`.

mod eval;
mod finite;
mod linalg;
mod pi;
mod termination;
mod vi;

pub use eval::{
    EXACT_EVAL_MAX_STATES, Evaluation, advantages, evaluate_exact, evaluate_iterative,
    evaluate_iterative_with, per_row_table, per_row_table_flat, q_values, state_view,
};
pub use finite::{FINITE_HORIZON_MAX_VALUES, FiniteHorizon, finite_horizon};
pub use pi::{EXACT_EVAL_AUTO_MAX_STATES, modified_policy_iteration, policy_iteration};
pub use termination::{check_proper, proper_policy};
pub use vi::{bellman_sweep, gauss_seidel, value_iteration};

pub(crate) use linalg::solve_dense;

use crate::error::{MdpError, Result};
use crate::model::{DenseTransitions, Kernel, Mdp, SparseTransitions};
use crate::policy::Policy;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// States per work chunk of a parallel sweep. Fixed (not derived from the thread count) so
/// the work split, and with it every floating-point operation, is the same for any thread
/// count.
pub const CHUNK_STATES: usize = 1024;

/// How policy iteration evaluates each policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalMethod {
    /// [`EvalMethod::Exact`] up to [`EXACT_EVAL_AUTO_MAX_STATES`] states, iterative above.
    #[default]
    Auto,
    /// A dense LU solve of (I − γ P_π) V = R_π (at most [`EXACT_EVAL_MAX_STATES`] states).
    Exact,
    /// Jacobi sweeps warm-started from the previous policy's values, to an accuracy chosen
    /// so the final policy stays ε-optimal (see [`policy_iteration`]).
    Iterative,
}

/// The stopping rule of [`value_iteration`] (the other solvers use their own sup-norm
/// rules, see each).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stopping {
    /// Stop when ‖V_{k+1} − V_k‖∞ < ε(1−γ)/(2γ) (Puterman Thm 6.3.1).
    #[default]
    SupNorm,
    /// Stop when the span sp(V_{k+1} − V_k) = max − min < ε(1−γ)/γ (Puterman Thm 6.6.6,
    /// the rule pymdptoolbox uses), then return the midpoint of MacQueen's bounds,
    /// V_{k+1} + γ/(1−γ)·(max + min)/2 on non-terminal states, which is within ε/2 of V*; the
    /// greedy policy is ε-optimal. Often far fewer sweeps when all states' values rise
    /// together (fast-mixing chains). Same as [`Stopping::SupNorm`] for γ ∈ {0, 1}.
    Span,
}

/// Options of the iterative solvers. Validate with [`SolveOptions::validate`] (every
/// solver does so before any work).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolveOptions {
    /// Target accuracy ε: the returned policy is ε-optimal and ‖V − V*‖∞ < ε (see the
    /// stopping rule of each solver). Default 1e-6.
    pub epsilon: f64,
    /// Iteration limit (sweeps for value iteration and Gauss–Seidel, improvement steps for
    /// policy iteration and modified policy iteration, and sweeps of each inner iterative
    /// evaluation); reaching it is an error ([`MdpError::NotConverged`]). Default 100 000.
    pub max_iterations: usize,
    /// Worker threads of Jacobi sweeps: 1 (default) runs on the calling thread, 0 uses all
    /// cores. Results do not depend on it.
    pub threads: usize,
    /// m of modified policy iteration: partial evaluation sweeps after each improvement
    /// (0 makes it value iteration). Default 10.
    pub mpi_sweeps: usize,
    /// How policy iteration evaluates policies. Default [`EvalMethod::Auto`].
    pub evaluation: EvalMethod,
    /// Stopping rule of value iteration. Default [`Stopping::SupNorm`].
    pub stopping: Stopping,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            epsilon: 1e-6,
            max_iterations: 100_000,
            threads: 1,
            mpi_sweeps: 10,
            evaluation: EvalMethod::Auto,
            stopping: Stopping::SupNorm,
        }
    }
}

/// Upper bound on [`SolveOptions::threads`].
pub const MAX_THREADS: usize = 1024;

impl SolveOptions {
    /// Checks every field; called by each solver before any work.
    pub fn validate(&self) -> Result<()> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return Err(MdpError::BadParameter {
                name: "epsilon",
                value: self.epsilon.to_string(),
                expected: "a finite number > 0".into(),
            });
        }
        if self.max_iterations == 0 {
            return Err(MdpError::BadParameter {
                name: "max_iterations",
                value: "0".into(),
                expected: "at least 1".into(),
            });
        }
        if self.threads > MAX_THREADS {
            return Err(MdpError::BadParameter {
                name: "threads",
                value: self.threads.to_string(),
                expected: format!("0 (all cores) or 1..={MAX_THREADS}"),
            });
        }
        Ok(())
    }
}

/// The result of a solver.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// State values V (0 at terminal states).
    pub v: Vec<f64>,
    /// Q-values per row, Q = R + γ P V of the returned `v`.
    pub q: Vec<f64>,
    /// Greedy action per state (lowest index on ties), `None` for terminal states.
    pub policy: Vec<Option<usize>>,
    /// Iterations: sweeps for value iteration and Gauss–Seidel, improvement steps for
    /// policy iteration and modified policy iteration.
    pub iterations: usize,
    /// Bellman sweeps over the model in total (including evaluation sweeps and the final
    /// Q computation), for comparing methods by work.
    pub sweeps: usize,
    /// The Bellman residual ‖L V − V‖∞ of the returned `v` (L the optimality operator);
    /// for γ < 1 it certifies ‖V − V*‖∞ ≤ residual / (1 − γ).
    pub residual: f64,
    /// Wall time of the solve.
    pub elapsed: Duration,
    /// The method's name.
    pub method: &'static str,
}

impl Solution {
    /// The solution's policy as a deterministic [`Policy`].
    pub fn greedy_policy(&self, mdp: &Mdp) -> Result<Policy> {
        let actions: Vec<usize> = self.policy.iter().map(|a| a.unwrap_or(0)).collect();
        Policy::deterministic(mdp, &actions)
    }

    /// `(action, Q)` of every action available in state `s` (empty when terminal).
    pub fn q_of(&self, mdp: &Mdp, s: usize) -> Result<Vec<(usize, f64)>> {
        state_view(mdp, &self.q, s)
    }
}

/// Runs Jacobi sweeps on the calling thread or on a private rayon pool (built once, reused
/// for every sweep of a solve). The solvers make their own from [`SolveOptions::threads`];
/// build one directly to run single sweeps with [`bellman_sweep`].
pub struct Sweeper {
    pool: Option<rayon::ThreadPool>,
}

impl std::fmt::Debug for Sweeper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sweeper")
            .field("threads", &self.threads())
            .finish()
    }
}

impl Sweeper {
    /// `threads` workers (0 = all cores, 1 = the calling thread); an error if the system
    /// cannot start them.
    pub fn new(threads: usize) -> Result<Self> {
        let n = match threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        if n <= 1 {
            return Ok(Self { pool: None });
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("rlforge-solve-{i}"))
            .build()
            .map_err(|e| MdpError::BadParameter {
                name: "threads",
                value: n.to_string(),
                expected: format!("a thread count the system can start ({e})"),
            })?;
        Ok(Self { pool: Some(pool) })
    }

    /// The number of worker threads (1 when sweeps run on the calling thread).
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.current_num_threads())
    }

    /// Sets `out[i] = f(i)` for every index and returns max_i |out[i] − old[i]| (+∞ if a
    /// value is not finite). `old` and `out` have the same length.
    pub(crate) fn map_max_diff<F>(&self, old: &[f64], out: &mut [f64], f: F) -> f64
    where
        F: Fn(usize) -> f64 + Sync,
    {
        let (lo, hi) = self.map_diff_range(old, out, f);
        hi.max(-lo).max(0.0)
    }

    /// Sets `out[i] = f(i)` for every index and returns (min, max) of `out[i] − old[i]`
    /// ((+∞, −∞) for no index). NaN differences (∞ − ∞) are skipped: a value can only become
    /// NaN after it became ±∞, which already showed as an infinite difference.
    pub(crate) fn map_diff_range<F>(&self, old: &[f64], out: &mut [f64], f: F) -> (f64, f64)
    where
        F: Fn(usize) -> f64 + Sync,
    {
        let chunk = |(ci, c): (usize, &mut [f64])| -> (f64, f64) {
            let base = ci * CHUNK_STATES;
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (j, o) in c.iter_mut().enumerate() {
                let i = base + j;
                let x = f(i);
                let d = x - old[i];
                // Plain comparisons (not f64::min/max, whose NaN rules cost extra
                // instructions) compile to branch-free minsd/maxsd.
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                *o = x;
            }
            (lo, hi)
        };
        // min and max are exact and order independent, so any reduction tree gives the
        // same result.
        let join = |a: (f64, f64), b: (f64, f64)| (a.0.min(b.0), a.1.max(b.1));
        match &self.pool {
            None => out
                .chunks_mut(CHUNK_STATES)
                .enumerate()
                .map(chunk)
                .fold((f64::INFINITY, f64::NEG_INFINITY), join),
            Some(p) => p.install(|| {
                out.par_chunks_mut(CHUNK_STATES)
                    .enumerate()
                    .map(chunk)
                    .reduce(|| (f64::INFINITY, f64::NEG_INFINITY), join)
            }),
        }
    }

    /// `(0..n).map(f)` collected in order, on the sweeper's threads.
    pub(crate) fn run<T: Send, F: Fn(usize) -> T + Sync>(&self, n: usize, f: F) -> Vec<T> {
        match &self.pool {
            None => (0..n).map(f).collect(),
            Some(p) => p.install(|| (0..n).into_par_iter().map(&f).collect()),
        }
    }

    /// `parts.map(f)` collected in order, on the sweeper's threads.
    pub(crate) fn run_parts<P: Send, T: Send, F: Fn(P) -> T + Sync>(
        &self,
        parts: Vec<P>,
        f: F,
    ) -> Vec<T> {
        match &self.pool {
            None => parts.into_iter().map(f).collect(),
            Some(p) => p.install(|| parts.into_par_iter().map(&f).collect()),
        }
    }

    /// Sets `out[i] = f(i)` for every index.
    pub(crate) fn map<F>(&self, out: &mut [f64], f: F)
    where
        F: Fn(usize) -> f64 + Sync,
    {
        let chunk = |(ci, c): (usize, &mut [f64])| {
            let base = ci * CHUNK_STATES;
            for (j, o) in c.iter_mut().enumerate() {
                *o = f(base + j);
            }
        };
        match &self.pool {
            None => out.chunks_mut(CHUNK_STATES).enumerate().for_each(chunk),
            Some(p) => p.install(|| out.par_chunks_mut(CHUNK_STATES).enumerate().for_each(chunk)),
        }
    }
}

/// The inner product of the solvers' sweeps: Σ_s' P(s'|row) v[s'], summed in the same
/// order as [`Kernel::expect`] (so values agree bit for bit with [`Mdp::q`]); the sparse
/// version walks row slices, which lets the compiler drop per-entry bounds checks on the
/// probability and successor arrays (about 15% faster sweeps).
pub(crate) trait SweepKernel: Kernel {
    /// Σ_s' P(s'|row) v[s'].
    #[inline]
    fn dot(&self, row: usize, v: &[f64]) -> f64 {
        self.expect(row, v)
    }
}

impl SweepKernel for DenseTransitions {}

impl SweepKernel for SparseTransitions {
    #[inline]
    fn dot(&self, row: usize, v: &[f64]) -> f64 {
        let ptr = self.row_ptr();
        let (lo, hi) = (ptr[row], ptr[row + 1]);
        let mut s = 0.0;
        for (p, &j) in self.prob()[lo..hi].iter().zip(&self.next()[lo..hi]) {
            s += p * v[j as usize];
        }
        s
    }
}

/// The Bellman optimality backup of one state: max over its rows of R + γ P v; 0 for a
/// terminal state (no rows).
#[inline]
pub(crate) fn bellman_max<K: SweepKernel>(
    k: &K,
    rows: std::ops::Range<usize>,
    rewards: &[f64],
    gamma: f64,
    v: &[f64],
) -> f64 {
    if rows.is_empty() {
        return 0.0;
    }
    let mut best = f64::NEG_INFINITY;
    for row in rows {
        let q = rewards[row] + gamma * k.dot(row, v);
        // A select, not a branch: which action wins is data dependent and would mispredict.
        best = if q > best { q } else { best };
    }
    best
}

/// The policy backup of one state: Σ_rows π(row) (R + γ P v), rows with π = 0 skipped.
#[inline]
pub(crate) fn policy_backup<K: SweepKernel>(
    k: &K,
    rows: std::ops::Range<usize>,
    rewards: &[f64],
    weights: &[f64],
    gamma: f64,
    v: &[f64],
) -> f64 {
    let mut acc = 0.0;
    for row in rows {
        let w = weights[row];
        if w != 0.0 {
            acc += w * (rewards[row] + gamma * k.dot(row, v));
        }
    }
    acc
}

/// A policy as the sweeps see it: stochastic weights per row, or one row per state (the
/// faster path for deterministic policies; the same bits, since 1.0·x = x).
#[derive(Clone, Copy, Debug)]
pub(crate) enum PolicyRef<'a> {
    /// π(row) for every row.
    Weights(&'a [f64]),
    /// The chosen row of every state (`usize::MAX` for terminal states).
    Rows(&'a [usize]),
}

impl<'a> PolicyRef<'a> {
    /// Σ_rows π(row) (R + γ P v) at state `s`.
    #[inline]
    pub(crate) fn backup<K: SweepKernel>(
        self,
        k: &K,
        mdp: &Mdp,
        rewards: &[f64],
        gamma: f64,
        s: usize,
        v: &[f64],
    ) -> f64 {
        match self {
            PolicyRef::Weights(w) => policy_backup(k, mdp.rows(s), rewards, w, gamma, v),
            PolicyRef::Rows(r) => match r[s] {
                usize::MAX => 0.0,
                row => rewards[row] + gamma * k.dot(row, v),
            },
        }
    }

    /// Row weights (allocated for [`PolicyRef::Rows`]).
    pub(crate) fn weights(self, mdp: &Mdp) -> std::borrow::Cow<'a, [f64]> {
        match self {
            PolicyRef::Weights(w) => std::borrow::Cow::Borrowed(w),
            PolicyRef::Rows(r) => std::borrow::Cow::Owned(one_hot(mdp, r)),
        }
    }
}

/// Q = R + γ P v for every row, on the sweeper's threads.
pub(crate) fn q_rows<K: SweepKernel>(sw: &Sweeper, mdp: &Mdp, k: &K, v: &[f64]) -> Vec<f64> {
    let rewards = mdp.row_rewards();
    let gamma = mdp.gamma();
    let mut q = vec![0.0; mdp.n_rows()];
    sw.map(&mut q, |row| rewards[row] + gamma * k.dot(row, v));
    q
}

/// The threshold of Puterman's ε-optimal stopping rule on ‖V_{k+1} − V_k‖∞:
/// ε(1−γ)/(2γ) for 0 < γ < 1, ∞ for γ = 0 (one backup is exact), ε for γ = 1.
pub(crate) fn vi_threshold(epsilon: f64, gamma: f64) -> f64 {
    if gamma == 0.0 {
        f64::INFINITY
    } else if gamma < 1.0 {
        epsilon * (1.0 - gamma) / (2.0 * gamma)
    } else {
        epsilon
    }
}

/// ‖max_a q(s, a) − v(s)‖∞ over states: the Bellman residual of `v` given its Q-values.
pub(crate) fn bellman_residual(mdp: &Mdp, q: &[f64], v: &[f64]) -> f64 {
    let mut m = 0.0f64;
    for s in 0..mdp.n_states() {
        let rows = mdp.rows(s);
        if rows.is_empty() {
            continue;
        }
        let best = q[rows].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        m = max_change(m, (best - v[s]).abs());
    }
    m
}

/// The running max of |changes|, with NaN (from ∞ − ∞) counted as +∞.
#[inline]
pub(crate) fn max_change(m: f64, d: f64) -> f64 {
    if d.is_nan() {
        f64::INFINITY
    } else if d > m {
        d
    } else {
        m
    }
}

/// Per state the row of the lowest-index action whose value is within `tol` of the best
/// (`usize::MAX` for terminal states). With `tol = 0` this is plain lowest-index argmax.
pub(crate) fn greedy_rows(mdp: &Mdp, per_row: &[f64], tol: f64) -> Vec<usize> {
    (0..mdp.n_states())
        .map(|s| {
            let rows = mdp.rows(s);
            if rows.is_empty() {
                return usize::MAX;
            }
            let best = per_row[rows.clone()]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            rows.clone()
                .find(|&r| per_row[r] >= best - tol)
                .unwrap_or(rows.start)
        })
        .collect()
}

/// One-hot row weights of a deterministic row choice.
pub(crate) fn one_hot(mdp: &Mdp, rows: &[usize]) -> Vec<f64> {
    let mut w = vec![0.0; mdp.n_rows()];
    for &r in rows {
        if r != usize::MAX {
            w[r] = 1.0;
        }
    }
    w
}

/// Actions of a row choice (`None` for terminal states).
pub(crate) fn rows_to_actions(mdp: &Mdp, rows: &[usize]) -> Vec<Option<usize>> {
    rows.iter()
        .map(|&r| (r != usize::MAX).then(|| mdp.row_action(r)))
        .collect()
}

/// Checks that a policy belongs to `mdp` (one probability per row).
pub(crate) fn check_policy_shape(mdp: &Mdp, policy: &Policy) -> Result<()> {
    if policy.row_probs().len() != mdp.n_rows() {
        return Err(MdpError::ShapeMismatch {
            what: "policy".into(),
            expected: format!("{} row probabilities (the model's rows)", mdp.n_rows()),
            found: policy.row_probs().len().to_string(),
        });
    }
    Ok(())
}

/// Checks that a value vector has one entry per state.
pub(crate) fn check_values_shape(mdp: &Mdp, what: &str, v: &[f64]) -> Result<()> {
    if v.len() != mdp.n_states() {
        return Err(MdpError::ShapeMismatch {
            what: what.into(),
            expected: format!("{} values (one per state)", mdp.n_states()),
            found: v.len().to_string(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_validate_names_the_field() {
        assert!(SolveOptions::default().validate().is_ok());
        let bad = SolveOptions {
            epsilon: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(MdpError::BadParameter {
                name: "epsilon",
                ..
            })
        ));
        let bad = SolveOptions {
            max_iterations: 0,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(MdpError::BadParameter {
                name: "max_iterations",
                ..
            })
        ));
        let bad = SolveOptions {
            threads: MAX_THREADS + 1,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn options_parse_from_toml_and_reject_unknown_fields() {
        let o: SolveOptions = toml::from_str("epsilon = 1e-3\nevaluation = \"iterative\"").unwrap();
        assert_eq!(o.epsilon, 1e-3);
        assert_eq!(o.evaluation, EvalMethod::Iterative);
        assert_eq!(o.max_iterations, SolveOptions::default().max_iterations);
        assert!(toml::from_str::<SolveOptions>("epsilon = 1e-3\nbogus = 1").is_err());
    }

    #[test]
    fn thresholds_follow_puterman() {
        assert_eq!(vi_threshold(1e-6, 0.0), f64::INFINITY);
        assert!((vi_threshold(0.1, 0.9) - 0.1 * 0.1 / 1.8).abs() < 1e-15);
        assert_eq!(vi_threshold(1e-6, 1.0), 1e-6);
    }

    #[test]
    fn sweeper_reduction_is_the_same_for_one_and_three_threads() {
        let n = 10 * CHUNK_STATES + 17;
        let old: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let f = |i: usize| (i as f64 * 0.37).cos() * 3.0;
        let mut a = vec![0.0; n];
        let mut b = vec![0.0; n];
        let da = Sweeper::new(1).unwrap().map_max_diff(&old, &mut a, f);
        let db = Sweeper::new(3).unwrap().map_max_diff(&old, &mut b, f);
        assert_eq!(da.to_bits(), db.to_bits());
        assert_eq!(a, b);
        let expected = (0..n).map(|i| (f(i) - old[i]).abs()).fold(0.0, f64::max);
        assert_eq!(da, expected);
    }

    #[test]
    fn non_finite_values_report_infinite_change() {
        let old = vec![f64::INFINITY, 0.0];
        let mut out = vec![0.0; 2];
        let d = Sweeper::new(1)
            .unwrap()
            .map_max_diff(&old, &mut out, |_| f64::INFINITY);
        assert_eq!(d, f64::INFINITY);
    }
}
