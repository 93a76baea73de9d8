//! Seeded random MDP generators for tests and benchmarks (all randomness from
//! [`rlforge_core::Rng`], so a model is a function of its arguments).
//!
//! Each (state, action) row draws its successors without replacement (rejection sampling
//! when they are few, a partial Fisher–Yates shuffle otherwise), its probabilities from a flat Dirichlet(1, …, 1) distribution
//! (normalised exponential draws, i.e. uniform on the simplex) and a reward
//! r(s, a, s') ~ U[−1, 1) per transition. Models are built through [`MdpBuilder`], so they
//! are validated like any other.

use crate::error::{MdpError, Result};
use crate::model::{Mdp, MdpBuilder, Storage};
use rlforge_core::Rng;

/// Most transition entries a generator will build (2³² ≈ 4.3·10⁹; about 20 bytes each).
pub const MAX_RANDOM_ENTRIES: usize = 1 << 32;

/// A random MDP where every state offers every action and each row has `n_succ` distinct
/// successors; no terminal states.
///
/// ```
/// use rlforge_mdp::{Storage, random::random_sparse};
/// let m = random_sparse(100, 4, 8, 0.95, 7, Storage::Sparse).unwrap();
/// assert_eq!((m.n_states(), m.n_rows(), m.n_entries()), (100, 400, 3200));
/// ```
pub fn random_sparse(
    n_states: usize,
    n_actions: usize,
    n_succ: usize,
    gamma: f64,
    seed: u64,
    storage: Storage,
) -> Result<Mdp> {
    generate(n_states, n_actions, n_succ, 0, gamma, seed, storage)
}

/// A random MDP where every row has all `n_states` states as successors (a dense `P`).
pub fn random_dense(
    n_states: usize,
    n_actions: usize,
    gamma: f64,
    seed: u64,
    storage: Storage,
) -> Result<Mdp> {
    generate(n_states, n_actions, n_states, 0, gamma, seed, storage)
}

/// A random episodic MDP: the last `n_terminal` states are terminal and every row has at
/// least one terminal successor (with positive probability), so every policy terminates
/// with probability 1 and values are finite even for γ = 1. The start distribution is
/// uniform over the non-terminal states.
pub fn random_episodic(
    n_states: usize,
    n_actions: usize,
    n_succ: usize,
    n_terminal: usize,
    gamma: f64,
    seed: u64,
    storage: Storage,
) -> Result<Mdp> {
    if n_terminal == 0 {
        return Err(MdpError::BadParameter {
            name: "n_terminal",
            value: "0".into(),
            expected: "at least 1 terminal state".into(),
        });
    }
    generate(
        n_states, n_actions, n_succ, n_terminal, gamma, seed, storage,
    )
}

fn generate(
    n_states: usize,
    n_actions: usize,
    n_succ: usize,
    n_terminal: usize,
    gamma: f64,
    seed: u64,
    storage: Storage,
) -> Result<Mdp> {
    if n_states == 0 {
        return Err(MdpError::NoStates);
    }
    if n_actions == 0 {
        return Err(MdpError::NoActions);
    }
    if n_terminal >= n_states {
        return Err(MdpError::BadParameter {
            name: "n_terminal",
            value: n_terminal.to_string(),
            expected: format!("fewer than n_states = {n_states}"),
        });
    }
    if n_succ == 0 || n_succ > n_states {
        return Err(MdpError::BadParameter {
            name: "n_succ",
            value: n_succ.to_string(),
            expected: format!("1..={n_states} (n_states)"),
        });
    }
    let n_live = n_states - n_terminal;
    let entries = n_live
        .checked_mul(n_actions)
        .and_then(|r| r.checked_mul(n_succ))
        .filter(|&e| e <= MAX_RANDOM_ENTRIES)
        .ok_or_else(|| MdpError::BadParameter {
            name: "n_states * n_actions * n_succ",
            value: format!("{n_live} * {n_actions} * {n_succ}"),
            expected: format!("at most {MAX_RANDOM_ENTRIES} transition entries"),
        })?;
    let mut rng = Rng::seed_from_u64(seed);
    let mut b = MdpBuilder::new(n_states, n_actions);
    b.gamma(gamma).storage(storage).reserve(entries);
    for t in n_live..n_states {
        b.terminal(t);
    }
    // Few successors out of many states: rejection sampling against the (short) list drawn
    // so far touches no big array. Otherwise a partial Fisher–Yates shuffle of `perm`, the
    // identity between rows (each row's swaps are undone), so a row costs O(n_succ).
    let rejection = n_succ <= 64 && n_succ * 4 <= n_states;
    let mut perm: Vec<u32> = if rejection {
        Vec::new()
    } else {
        (0..n_states as u32).collect()
    };
    let mut swaps: Vec<usize> = Vec::with_capacity(n_succ);
    let mut succ: Vec<u32> = Vec::with_capacity(n_succ);
    let mut weight: Vec<f64> = Vec::with_capacity(n_succ);
    for s in 0..n_live {
        for a in 0..n_actions {
            succ.clear();
            if rejection {
                while succ.len() < n_succ {
                    let x = rng.index(n_states) as u32;
                    if !succ.contains(&x) {
                        succ.push(x);
                    }
                }
            } else {
                swaps.clear();
                for i in 0..n_succ {
                    let j = i + rng.index(n_states - i);
                    perm.swap(i, j);
                    swaps.push(j);
                    succ.push(perm[i]);
                }
                for (i, &j) in swaps.iter().enumerate().rev() {
                    perm.swap(i, j);
                }
            }
            if n_terminal > 0 && succ.iter().all(|&x| (x as usize) < n_live) {
                // No terminal successor drawn: the last one becomes a random terminal state
                // (not already present, since none is).
                let last = succ.len() - 1;
                succ[last] = (n_live + rng.index(n_terminal)) as u32;
            }
            succ.sort_unstable();
            weight.clear();
            let mut total = 0.0;
            for _ in 0..n_succ {
                // Exp(1) draw; 1 − u is in (0, 1] so the log is finite.
                let e = -(1.0 - rng.uniform()).ln();
                weight.push(e);
                total += e;
            }
            if total.is_nan() || total <= 0.0 {
                // Every draw was exactly 0 (probability ~2^-53 per draw): fall back to uniform.
                weight.fill(1.0);
                total = n_succ as f64;
            }
            for (&x, &w) in succ.iter().zip(&weight) {
                b.transition(s, a, x as usize, w / total, rng.uniform_range(-1.0, 1.0));
            }
        }
    }
    b.build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_model_other_seed_other_model() {
        let a = random_sparse(50, 3, 5, 0.9, 1, Storage::Sparse).unwrap();
        let b = random_sparse(50, 3, 5, 0.9, 1, Storage::Sparse).unwrap();
        let c = random_sparse(50, 3, 5, 0.9, 2, Storage::Sparse).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.n_entries(), 50 * 3 * 5);
    }

    #[test]
    fn successors_are_distinct_and_rows_sum_to_one() {
        let m = random_sparse(20, 2, 20, 0.5, 3, Storage::Sparse).unwrap();
        for row in 0..m.n_rows() {
            let succ = m.successors(row);
            assert_eq!(succ.len(), 20, "every state once");
            let sum: f64 = succ.iter().map(|t| t.1).sum();
            assert!((sum - 1.0).abs() < 1e-12);
            assert!(succ.iter().all(|t| (-1.0..1.0).contains(&t.2)));
        }
        let d = random_dense(10, 2, 0.5, 3, Storage::Auto).unwrap();
        assert!(d.is_dense());
    }

    #[test]
    fn episodic_rows_always_can_terminate() {
        let m = random_episodic(30, 3, 4, 2, 1.0, 5, Storage::Sparse).unwrap();
        assert!(m.is_terminal(28) && m.is_terminal(29) && !m.is_terminal(27));
        for row in 0..m.n_rows() {
            assert!(m.successors(row).iter().any(|t| t.0 >= 28));
        }
        assert!(random_episodic(30, 3, 4, 0, 1.0, 5, Storage::Sparse).is_err());
    }

    #[test]
    fn bad_sizes_are_errors_not_panics() {
        assert!(random_sparse(0, 1, 1, 0.9, 0, Storage::Auto).is_err());
        assert!(random_sparse(5, 0, 1, 0.9, 0, Storage::Auto).is_err());
        assert!(random_sparse(5, 1, 6, 0.9, 0, Storage::Auto).is_err());
        assert!(random_sparse(5, 1, 0, 0.9, 0, Storage::Auto).is_err());
        assert!(random_sparse(5, 1, 1, 1.5, 0, Storage::Auto).is_err());
        assert!(random_sparse(usize::MAX / 2, 4, 8, 0.9, 0, Storage::Auto).is_err());
    }
}
