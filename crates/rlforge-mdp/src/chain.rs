//! Markov chains: the chain an MDP and a policy induce, distribution propagation, closed
//! classes, stationary distributions and discounted state visitation.
//!
//! Convention (as in the lecture): distributions are column vectors and
//! μ_{t+1} = T μ_t with T_ij = p(s_{t+1} = i | s_t = j), so the *columns* of T sum to 1.
//! Terminal states of an MDP are absorbing in its chain (T_jj = 1).

use crate::error::{MdpError, Result};
use crate::model::{Kernel, Mdp, check_distribution};
use crate::policy::Policy;
use crate::solve::solve_dense;
use crate::with_kernel;

/// Up to this many states, [`MarkovChain::stationary`] and
/// [`MarkovChain::discounted_visitation`] solve their linear systems by dense LU; above,
/// they iterate (see each method).
pub const CHAIN_DENSE_MAX_STATES: usize = 2048;

/// Tolerance of the iterative methods on the ℓ1 change of the distribution per step.
pub const CHAIN_TOLERANCE: f64 = 1e-13;

/// Iteration limit of the iterative methods.
pub const CHAIN_MAX_ITERATIONS: usize = 1_000_000;

/// Tolerance on the column sums of a transition matrix given to [`MarkovChain`].
const COLUMN_TOLERANCE: f64 = 1e-9;

/// A finite Markov chain stored by source state: `succ(j)` lists (i, T_ij > 0).
#[derive(Clone, Debug, PartialEq)]
pub struct MarkovChain {
    ptr: Vec<usize>,
    next: Vec<u32>,
    prob: Vec<f64>,
}

impl MarkovChain {
    /// The chain of `policy` on `mdp`: T_ij = Σ_a π(a|j) P(i|j,a); terminal states are
    /// absorbing.
    pub fn from_policy(mdp: &Mdp, policy: &Policy) -> Result<Self> {
        let w = policy.row_probs();
        if w.len() != mdp.n_rows() {
            return Err(MdpError::ShapeMismatch {
                what: "policy".into(),
                expected: format!("{} row probabilities (the model's rows)", mdp.n_rows()),
                found: w.len().to_string(),
            });
        }
        let n = mdp.n_states();
        let mut acc = vec![0.0f64; n];
        let mut touched: Vec<usize> = Vec::new();
        let mut ptr = Vec::with_capacity(n + 1);
        let mut next = Vec::new();
        let mut prob = Vec::new();
        ptr.push(0);
        for j in 0..n {
            if mdp.is_terminal(j) {
                next.push(j as u32);
                prob.push(1.0);
            } else {
                for row in mdp.rows(j) {
                    let p_a = w[row];
                    if p_a == 0.0 {
                        continue;
                    }
                    with_kernel!(mdp, |k| k.for_each(row, |i, p, _| {
                        if acc[i] == 0.0 {
                            touched.push(i);
                        }
                        acc[i] += p_a * p;
                    }));
                }
                touched.sort_unstable();
                for &i in &touched {
                    next.push(i as u32);
                    prob.push(acc[i]);
                    acc[i] = 0.0;
                }
                touched.clear();
            }
            ptr.push(next.len());
        }
        Ok(Self { ptr, next, prob })
    }

    /// A chain from its matrix, `t[i][j]` = T_ij = p(i | j): square, entries in [0, 1],
    /// every column summing to 1 (within 10⁻⁹).
    pub fn from_matrix(t: &[Vec<f64>]) -> Result<Self> {
        let n = t.len();
        if n == 0 {
            return Err(MdpError::NoStates);
        }
        for (i, row) in t.iter().enumerate() {
            if row.len() != n {
                return Err(MdpError::ShapeMismatch {
                    what: format!("transition matrix row {i}"),
                    expected: format!("{n} entries (a square matrix)"),
                    found: row.len().to_string(),
                });
            }
        }
        let mut ptr = vec![0];
        let mut next = Vec::new();
        let mut prob = Vec::new();
        for j in 0..n {
            let mut sum = 0.0;
            for i in 0..n {
                let p = t[i][j];
                if !p.is_finite() {
                    return Err(MdpError::NonFinite {
                        what: "transition probability",
                        location: format!("T[{i}][{j}]"),
                        value: p,
                    });
                }
                if p < 0.0 {
                    return Err(MdpError::BadDistribution {
                        what: "transition matrix",
                        location: format!("T[{i}][{j}]"),
                        problem: format!("probability {p} is negative"),
                    });
                }
                if p > 0.0 {
                    next.push(i as u32);
                    prob.push(p);
                    sum += p;
                }
            }
            if (sum - 1.0).abs() > COLUMN_TOLERANCE {
                return Err(MdpError::BadDistribution {
                    what: "transition matrix",
                    location: format!("column {j}"),
                    problem: format!(
                        "p(. | {j}) sums to {sum} (expected 1: columns of T are distributions)"
                    ),
                });
            }
            ptr.push(next.len());
        }
        Ok(Self { ptr, next, prob })
    }

    /// A chain from a row-stochastic matrix in row-major order, `p[i * n + j]` = p(j | i)
    /// (the layout of numpy users and of pymdptoolbox's `P[a]`; `T` is its transpose): `n`·`n`
    /// entries in [0, 1], every row summing to 1 (within 10⁻⁹). Errors name the entry
    /// `P[i, j]` or the row.
    pub fn from_row_stochastic(n: usize, p: &[f64]) -> Result<Self> {
        if n == 0 {
            return Err(MdpError::NoStates);
        }
        if n.checked_mul(n) != Some(p.len()) {
            return Err(MdpError::ShapeMismatch {
                what: "transition matrix P".into(),
                expected: format!("({n}, {n}) = {} entries (a square matrix)", n * n),
                found: p.len().to_string(),
            });
        }
        let mut ptr = vec![0];
        let mut next = Vec::new();
        let mut prob = Vec::new();
        for (i, row) in p.chunks_exact(n).enumerate() {
            let mut sum = 0.0;
            for (j, &x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(MdpError::NonFinite {
                        what: "transition probability",
                        location: format!("P[{i}, {j}]"),
                        value: x,
                    });
                }
                if x < 0.0 {
                    return Err(MdpError::BadDistribution {
                        what: "transition matrix",
                        location: format!("P[{i}, {j}]"),
                        problem: format!("probability {x} is negative"),
                    });
                }
                if x > 0.0 {
                    next.push(j as u32);
                    prob.push(x);
                    sum += x;
                }
            }
            if (sum - 1.0).abs() > COLUMN_TOLERANCE {
                return Err(MdpError::BadDistribution {
                    what: "transition matrix",
                    location: format!("row {i}"),
                    problem: format!(
                        "p(. | {i}) sums to {sum} (expected 1: rows of P are distributions)"
                    ),
                });
            }
            ptr.push(next.len());
        }
        Ok(Self { ptr, next, prob })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.ptr.len() - 1
    }

    /// T_ij = p(i | j).
    pub fn transition(&self, i: usize, j: usize) -> f64 {
        if j >= self.n_states() {
            return 0.0;
        }
        self.successors(j)
            .filter(|&(x, _)| x == i)
            .map(|(_, p)| p)
            .sum()
    }

    /// The successors of `j` with their probabilities, increasing in state.
    pub fn successors(&self, j: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.ptr[j]..self.ptr[j + 1];
        self.next[r.clone()]
            .iter()
            .zip(&self.prob[r])
            .map(|(&i, &p)| (i as usize, p))
    }

    /// The dense matrix, `t[i][j]` = T_ij.
    pub fn to_matrix(&self) -> Vec<Vec<f64>> {
        let n = self.n_states();
        let mut t = vec![vec![0.0; n]; n];
        for j in 0..n {
            for (i, p) in self.successors(j) {
                t[i][j] += p;
            }
        }
        t
    }

    fn check_mu(&self, mu: &[f64]) -> Result<()> {
        if mu.len() != self.n_states() {
            return Err(MdpError::ShapeMismatch {
                what: "distribution".into(),
                expected: format!("{} probabilities (one per state)", self.n_states()),
                found: mu.len().to_string(),
            });
        }
        check_distribution("distribution", mu, 1e-9)
    }

    /// One step μ ↦ T μ (no validation).
    fn apply(&self, mu: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (j, &m) in mu.iter().enumerate() {
            if m != 0.0 {
                for k in self.ptr[j]..self.ptr[j + 1] {
                    out[self.next[k] as usize] += self.prob[k] * m;
                }
            }
        }
    }

    /// μ_k = T^k μ_0, the distribution after `k` steps from `mu0`.
    pub fn propagate(&self, mu0: &[f64], k: usize) -> Result<Vec<f64>> {
        self.check_mu(mu0)?;
        let mut mu = mu0.to_vec();
        let mut out = vec![0.0; mu.len()];
        for _ in 0..k {
            self.apply(&mu, &mut out);
            std::mem::swap(&mut mu, &mut out);
        }
        Ok(mu)
    }

    /// The closed communicating classes (strongly connected components with no transition
    /// leaving them), each sorted, ordered by their smallest state. A stationary
    /// distribution is unique exactly when there is one; its support is that class.
    pub fn closed_classes(&self) -> Vec<Vec<usize>> {
        let comp = self.components();
        let n_comp = comp.iter().copied().max().map_or(0, |c| c + 1);
        let mut closed = vec![true; n_comp];
        for j in 0..self.n_states() {
            for (i, _) in self.successors(j) {
                if comp[i] != comp[j] {
                    closed[comp[j]] = false;
                }
            }
        }
        let mut classes: Vec<Vec<usize>> = vec![Vec::new(); n_comp];
        for (s, &c) in comp.iter().enumerate() {
            if closed[c] {
                classes[c].push(s);
            }
        }
        let mut classes: Vec<Vec<usize>> = classes.into_iter().filter(|c| !c.is_empty()).collect();
        classes.sort_by_key(|c| c[0]);
        classes
    }

    /// Strongly connected components by an iterative Tarjan search: the component index
    /// of every state.
    fn components(&self) -> Vec<usize> {
        let n = self.n_states();
        const NONE: usize = usize::MAX;
        let mut index = vec![NONE; n];
        let mut low = vec![0usize; n];
        let mut on_stack = vec![false; n];
        let mut comp = vec![NONE; n];
        let mut stack: Vec<usize> = Vec::new();
        // Call stack of (state, next edge position).
        let mut calls: Vec<(usize, usize)> = Vec::new();
        let mut counter = 0;
        let mut n_comp = 0;
        for root in 0..n {
            if index[root] != NONE {
                continue;
            }
            calls.push((root, self.ptr[root]));
            index[root] = counter;
            low[root] = counter;
            counter += 1;
            stack.push(root);
            on_stack[root] = true;
            while let Some(&mut (v, ref mut e)) = calls.last_mut() {
                if *e < self.ptr[v + 1] {
                    let w = self.next[*e] as usize;
                    *e += 1;
                    if index[w] == NONE {
                        index[w] = counter;
                        low[w] = counter;
                        counter += 1;
                        stack.push(w);
                        on_stack[w] = true;
                        calls.push((w, self.ptr[w]));
                    } else if on_stack[w] {
                        low[v] = low[v].min(index[w]);
                    }
                } else {
                    calls.pop();
                    if let Some(&(parent, _)) = calls.last() {
                        low[parent] = low[parent].min(low[v]);
                    }
                    if low[v] == index[v] {
                        while let Some(w) = stack.pop() {
                            on_stack[w] = false;
                            comp[w] = n_comp;
                            if w == v {
                                break;
                            }
                        }
                        n_comp += 1;
                    }
                }
            }
        }
        comp
    }

    /// The stationary distribution π = T π, Σ π = 1.
    ///
    /// It exists for every finite chain and is unique exactly when the chain has one closed
    /// class (e.g. irreducible chains); with several closed classes this returns
    /// [`MdpError::BadDistribution`] naming them. Periodic chains are fine. Up to
    /// [`CHAIN_DENSE_MAX_STATES`] states in the class it solves (T − I) π = 0 with one
    /// equation replaced by Σ π = 1 (dense LU; non-singular when the class is unique);
    /// above, it runs power iteration on the lazy chain (I + T)/2 (same stationary
    /// distribution, aperiodic) until the ℓ1 change per step is below [`CHAIN_TOLERANCE`]
    /// — for slowly mixing chains that change can be small before the error is.
    pub fn stationary(&self) -> Result<Vec<f64>> {
        let classes = self.closed_classes();
        if classes.len() != 1 {
            let reps: Vec<String> = classes.iter().map(|c| c[0].to_string()).collect();
            return Err(MdpError::BadDistribution {
                what: "stationary distribution",
                location: format!("closed classes containing states {}", reps.join(", ")),
                problem: format!(
                    "not unique: the chain has {} closed classes (expected exactly 1)",
                    classes.len()
                ),
            });
        }
        let class = &classes[0];
        let n = self.n_states();
        let m = class.len();
        let mut pi = vec![0.0; n];
        if m <= CHAIN_DENSE_MAX_STATES {
            let mut pos = vec![usize::MAX; n];
            for (k, &s) in class.iter().enumerate() {
                pos[s] = k;
            }
            // Rows i of (T − I) restricted to the class; the last row becomes Σ π = 1.
            let mut a = vec![0.0; m * m];
            for (kj, &j) in class.iter().enumerate() {
                for (i, p) in self.successors(j) {
                    a[pos[i] * m + kj] += p;
                }
                a[kj * m + kj] -= 1.0;
            }
            let mut b = vec![0.0; m];
            a[(m - 1) * m..].fill(1.0);
            b[m - 1] = 1.0;
            solve_dense(&mut a, m, &mut b)?;
            for (k, &s) in class.iter().enumerate() {
                // Round-off can leave −1e−17 on a positive entry.
                pi[s] = b[k].max(0.0);
            }
        } else {
            for &s in class {
                pi[s] = 1.0 / m as f64;
            }
            let mut out = vec![0.0; n];
            let mut converged = false;
            for _ in 0..CHAIN_MAX_ITERATIONS {
                self.apply(&pi, &mut out);
                let mut change = 0.0;
                for (o, &p) in out.iter_mut().zip(&pi) {
                    *o = 0.5 * (*o + p);
                    change += (*o - p).abs();
                }
                std::mem::swap(&mut pi, &mut out);
                if change < CHAIN_TOLERANCE {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(MdpError::NotConverged {
                    method: "stationary distribution (power iteration)",
                    iterations: CHAIN_MAX_ITERATIONS,
                    residual: f64::NAN,
                    target: CHAIN_TOLERANCE,
                });
            }
        }
        let total: f64 = pi.iter().sum();
        for p in &mut pi {
            *p /= total;
        }
        Ok(pi)
    }

    /// The normalised discounted visitation d = (1−γ) Σ_t γ^t μ_t, i.e. the solution of
    /// (I − γ T) d = (1−γ) μ_0, for 0 ≤ γ < 1. d sums to 1; with absorbing terminal states,
    /// their entries hold the mass of the time after termination.
    ///
    /// Up to [`CHAIN_DENSE_MAX_STATES`] states: dense LU. Above: the series itself, whose
    /// remaining mass after t terms is exactly γ^{t+1}; it stops when that is below
    /// [`CHAIN_TOLERANCE`].
    pub fn discounted_visitation(&self, mu0: &[f64], gamma: f64) -> Result<Vec<f64>> {
        self.check_mu(mu0)?;
        if !(gamma.is_finite() && (0.0..1.0).contains(&gamma)) {
            return Err(MdpError::BadParameter {
                name: "gamma",
                value: gamma.to_string(),
                expected: "0 <= gamma < 1 (the discounted visitation diverges at 1)".into(),
            });
        }
        let n = self.n_states();
        if n <= CHAIN_DENSE_MAX_STATES {
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                a[i * n + i] = 1.0;
            }
            for j in 0..n {
                for (i, p) in self.successors(j) {
                    a[i * n + j] -= gamma * p;
                }
            }
            let mut d: Vec<f64> = mu0.iter().map(|&m| (1.0 - gamma) * m).collect();
            solve_dense(&mut a, n, &mut d)?;
            for x in &mut d {
                *x = x.max(0.0);
            }
            Ok(d)
        } else {
            Ok(self.discounted_series(mu0, gamma))
        }
    }

    /// (1−γ) Σ_t γ^t T^t μ_0 summed until the remaining mass γ^{t+1} < [`CHAIN_TOLERANCE`].
    fn discounted_series(&self, mu0: &[f64], gamma: f64) -> Vec<f64> {
        let mut term: Vec<f64> = mu0.iter().map(|&m| (1.0 - gamma) * m).collect();
        let mut d = term.clone();
        let mut out = vec![0.0; term.len()];
        let mut rest = gamma;
        while rest >= CHAIN_TOLERANCE {
            self.apply(&term, &mut out);
            for (t, &o) in term.iter_mut().zip(&out) {
                *t = gamma * o;
            }
            for (x, &t) in d.iter_mut().zip(&term) {
                *x += t;
            }
            rest *= gamma;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    #[test]
    fn two_state_chain_matches_closed_form() {
        // p = P(0 -> 1), q = P(1 -> 0): π = (q, p) / (p + q).
        let (p, q) = (0.3, 0.1);
        let c = MarkovChain::from_matrix(&[vec![1.0 - p, q], vec![p, 1.0 - q]]).unwrap();
        let pi = c.stationary().unwrap();
        assert!((pi[0] - q / (p + q)).abs() < 1e-14);
        assert!((pi[1] - p / (p + q)).abs() < 1e-14);
        // μ_k from δ_0: μ_k(0) = π_0 + (1 − π_0)(1 − p − q)^k.
        let mu = c.propagate(&[1.0, 0.0], 7).unwrap();
        let expect = q / (p + q) + (p / (p + q)) * (1.0 - p - q).powi(7);
        assert!((mu[0] - expect).abs() < 1e-14);
    }

    #[test]
    fn columns_not_rows_must_sum_to_one() {
        // Row-stochastic but not column-stochastic.
        let err = MarkovChain::from_matrix(&[vec![0.5, 0.5], vec![0.9, 0.1]]).unwrap_err();
        assert!(err.to_string().contains("column 0"), "{err}");
    }

    #[test]
    fn power_iteration_and_series_match_dense_solves() {
        // An irreducible chain with cycles 0→1→0 and 0→1→2→0.
        let t = vec![
            vec![0.0, 0.2, 1.0],
            vec![1.0, 0.0, 0.0],
            vec![0.0, 0.8, 0.0],
        ];
        let c = MarkovChain::from_matrix(&t).unwrap();
        let dense = c.stationary().unwrap();
        let mut pi = vec![1.0 / 3.0; 3];
        let mut out = vec![0.0; 3];
        for _ in 0..10_000 {
            c.apply(&pi, &mut out);
            for (o, &p) in out.iter_mut().zip(&pi) {
                *o = 0.5 * (*o + p);
            }
            std::mem::swap(&mut pi, &mut out);
        }
        for (a, b) in dense.iter().zip(&pi) {
            assert!((a - b).abs() < 1e-12, "{dense:?} {pi:?}");
        }
        let mu0 = [0.2, 0.3, 0.5];
        let d = c.discounted_visitation(&mu0, 0.9).unwrap();
        let s = c.discounted_series(&mu0, 0.9);
        for (a, b) in d.iter().zip(&s) {
            assert!((a - b).abs() < 1e-11);
        }
        assert!((d.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn several_closed_classes_are_reported() {
        let c = MarkovChain::from_matrix(&[
            vec![1.0, 0.5, 0.0],
            vec![0.0, 0.0, 0.0],
            vec![0.0, 0.5, 1.0],
        ])
        .unwrap();
        assert_eq!(c.closed_classes(), vec![vec![0], vec![2]]);
        let err = c.stationary().unwrap_err();
        assert!(err.to_string().contains("2 closed classes"), "{err}");
    }

    #[test]
    fn policy_chain_makes_terminals_absorbing() {
        let mut b = MdpBuilder::new(3, 2);
        b.gamma(0.9).terminal(2);
        b.transition(0, 0, 1, 1.0, 0.0)
            .transition(0, 1, 2, 1.0, 0.0);
        b.transition(1, 0, 0, 0.5, 0.0)
            .transition(1, 0, 2, 0.5, 0.0);
        let m = b.build().unwrap();
        let c = MarkovChain::from_policy(&m, &Policy::uniform(&m)).unwrap();
        assert_eq!(c.transition(1, 0), 0.5);
        assert_eq!(c.transition(2, 0), 0.5);
        assert_eq!(c.transition(2, 2), 1.0);
        assert_eq!(c.stationary().unwrap(), vec![0.0, 0.0, 1.0]);
        let mu = c.propagate(&[1.0, 0.0, 0.0], 2).unwrap();
        assert!((mu[0] - 0.25).abs() < 1e-15 && (mu[2] - 0.75).abs() < 1e-15);
    }

    #[test]
    fn row_stochastic_matrices_are_the_transposed_chain() {
        let p = [0.5, 0.5, 0.0, 0.1, 0.0, 0.9, 0.0, 1.0, 0.0];
        let t: Vec<Vec<f64>> = (0..3)
            .map(|i| (0..3).map(|j| p[j * 3 + i]).collect())
            .collect();
        let a = MarkovChain::from_row_stochastic(3, &p).unwrap();
        assert_eq!(a, MarkovChain::from_matrix(&t).unwrap());
        let mut bad = p;
        bad[5] = 0.8;
        let e = MarkovChain::from_row_stochastic(3, &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 1: p(. | 1) sums to 0.9"), "{e}");
        bad[5] = -0.9;
        let e = MarkovChain::from_row_stochastic(3, &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("P[1, 2]: probability -0.9 is negative"), "{e}");
        assert!(MarkovChain::from_row_stochastic(2, &p).is_err());
        assert_eq!(
            MarkovChain::from_row_stochastic(0, &[]).unwrap_err(),
            MdpError::NoStates
        );
    }
}
