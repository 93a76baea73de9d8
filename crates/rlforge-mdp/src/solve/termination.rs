//! Termination analysis for γ = 1: whether a policy reaches a terminal state with
//! probability 1 ("proper"), and whether some policy does from every state.
//!
//! Both are graph searches on the support of the transitions (probabilities > 0), so they
//! are exact — no iteration, no tolerance — and cost O(entries) per pass.

use super::check_policy_shape;
use crate::error::{MdpError, Result};
use crate::model::{Kernel, Mdp};
use crate::policy::Policy;
use crate::with_kernel;

/// Checks that `policy` reaches a terminal state with probability 1 from every state.
///
/// In a finite Markov chain, termination from `s` is certain exactly when every state
/// reachable from `s` can still reach a terminal state; otherwise the chain can enter a
/// closed class without terminal states. Fails with [`MdpError::NonTerminating`] naming the
/// lowest-index state from which termination is not certain. Independent of γ.
pub fn check_proper(mdp: &Mdp, policy: &Policy) -> Result<()> {
    check_policy_shape(mdp, policy)?;
    check_proper_weights(mdp, policy.row_probs())
}

/// [`check_proper`] on row weights (rows with weight 0 are not taken).
pub(crate) fn check_proper_weights(mdp: &Mdp, weights: &[f64]) -> Result<()> {
    let n = mdp.n_states();
    // Reverse edges s' <- s of the chain: for every taken row of s and successor s'.
    let mut count = vec![0usize; n + 1];
    let each_edge = |f: &mut dyn FnMut(usize, usize)| {
        for s in 0..n {
            for row in mdp.rows(s) {
                if weights[row] > 0.0 {
                    with_kernel!(mdp, |k| k.for_each(row, |s2, _, _| f(s, s2)));
                }
            }
        }
    };
    each_edge(&mut |_, s2| count[s2 + 1] += 1);
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let ptr = count.clone();
    let mut src = vec![0u32; ptr[n]];
    each_edge(&mut |s, s2| {
        src[count[s2]] = s as u32;
        count[s2] += 1;
    });
    let preds = |x: usize| src[ptr[x]..ptr[x + 1]].iter().map(|&s| s as usize);

    // 1. States that can reach a terminal state at all.
    let mut reach = mdp.terminal().to_vec();
    let mut stack: Vec<usize> = (0..n).filter(|&s| reach[s]).collect();
    while let Some(x) = stack.pop() {
        for s in preds(x) {
            if !reach[s] {
                reach[s] = true;
                stack.push(s);
            }
        }
    }
    if reach.iter().all(|&r| r) {
        return Ok(());
    }
    // 2. Everything that can reach such a dead state terminates with probability < 1.
    let mut doomed: Vec<bool> = reach.iter().map(|&r| !r).collect();
    let mut stack: Vec<usize> = (0..n).filter(|&s| doomed[s]).collect();
    while let Some(x) = stack.pop() {
        for s in preds(x) {
            if !doomed[s] {
                doomed[s] = true;
                stack.push(s);
            }
        }
    }
    let state = doomed.iter().position(|&d| d).unwrap_or(0);
    Err(MdpError::NonTerminating { state })
}

/// A deterministic policy that reaches a terminal state with probability 1 from every
/// state, if one exists; else [`MdpError::NonTerminating`] naming the lowest-index state
/// from which no policy terminates with certainty. `None` for terminal states.
///
/// The policy is the "attractor" of the almost-sure reachability algorithm (de Alfaro,
/// 1997): it makes progress towards the terminal states with positive probability at every
/// step while never leaving the set of states that can terminate surely. It is generally
/// not optimal; the solvers use it to start from a proper policy when γ = 1.
pub fn proper_policy(mdp: &Mdp) -> Result<Vec<Option<usize>>> {
    match proper_rows(mdp, |_| true) {
        Ok(rows) => Ok(super::rows_to_actions(mdp, &rows)),
        Err(state) => Err(MdpError::NonTerminating { state }),
    }
}

/// Almost-sure reachability of the terminal states using only rows with `eligible(row)`.
///
/// Returns per state a row (`usize::MAX` for terminal states) forming a proper policy, or
/// the lowest-index state from which no such policy exists. Iterates to a fixpoint:
/// `W` = candidate states; a row is *allowed* when all its successors are in `W` or
/// terminal; the states that reach a terminal state with positive probability through
/// allowed rows stay in `W`, the others are removed. Each state keeps the row through
/// which the backward search first reached it, so following the choice moves one step
/// closer (in search order) to termination with positive probability.
pub(crate) fn proper_rows(
    mdp: &Mdp,
    eligible: impl Fn(usize) -> bool,
) -> std::result::Result<Vec<usize>, usize> {
    let n = mdp.n_states();
    let n_rows = mdp.n_rows();
    let terminal = mdp.terminal();
    let mut row_state = vec![0u32; n_rows];
    for s in 0..n {
        for row in mdp.rows(s) {
            row_state[row] = s as u32;
        }
    }
    // Reverse adjacency: for each state x, the eligible rows with x as a successor.
    let mut count = vec![0usize; n + 1];
    with_kernel!(mdp, |k| {
        for row in 0..n_rows {
            if eligible(row) {
                k.for_each(row, |x, _, _| count[x + 1] += 1);
            }
        }
    });
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let ptr = count.clone();
    let mut rev = vec![0u32; ptr[n]];
    with_kernel!(mdp, |k| {
        for row in 0..n_rows {
            if eligible(row) {
                k.for_each(row, |x, _, _| {
                    rev[count[x]] = row as u32;
                    count[x] += 1;
                });
            }
        }
    });
    drop(count);

    let mut in_w: Vec<bool> = terminal.iter().map(|&t| !t).collect();
    let mut allowed = vec![false; n_rows];
    let mut choice = vec![usize::MAX; n];
    let mut reached = vec![false; n];
    let mut queue: Vec<usize> = Vec::new();
    loop {
        with_kernel!(mdp, |k| {
            for row in 0..n_rows {
                let mut ok = eligible(row);
                if ok {
                    k.for_each(row, |x, _, _| ok &= terminal[x] || in_w[x]);
                }
                allowed[row] = ok;
            }
        });
        reached.copy_from_slice(terminal);
        choice.fill(usize::MAX);
        queue.clear();
        queue.extend((0..n).filter(|&s| terminal[s]));
        let mut head = 0;
        while head < queue.len() {
            let x = queue[head];
            head += 1;
            for &row in &rev[ptr[x]..ptr[x + 1]] {
                let row = row as usize;
                let s = row_state[row] as usize;
                if allowed[row] && !reached[s] && in_w[s] {
                    reached[s] = true;
                    choice[s] = row;
                    queue.push(s);
                }
            }
        }
        let mut removed = false;
        for s in 0..n {
            if in_w[s] && !reached[s] {
                in_w[s] = false;
                removed = true;
            }
        }
        if !removed {
            break;
        }
    }
    match (0..n).find(|&s| !terminal[s] && !in_w[s]) {
        Some(s) => Err(s),
        None => Ok(choice),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    /// 0 --a0--> 1 --a0--> 2 (terminal); state 1's action 1 loops on 1; state 3 only loops.
    fn model(with_trap: bool) -> Mdp {
        let mut b = MdpBuilder::new(4, 2);
        b.gamma(1.0).terminal(2);
        b.transition(0, 0, 1, 1.0, -1.0);
        b.transition(0, 1, 0, 0.5, -1.0)
            .transition(0, 1, 2, 0.5, -1.0);
        b.transition(1, 0, 2, 1.0, -1.0);
        b.transition(1, 1, 1, 1.0, 0.0);
        if with_trap {
            b.transition(3, 0, 3, 1.0, 0.0);
        } else {
            b.transition(3, 0, 0, 1.0, 0.0);
        }
        b.build().unwrap()
    }

    #[test]
    fn proper_and_improper_policies_are_told_apart() {
        let m = model(false);
        let good = Policy::deterministic(&m, &[0, 0, 0, 0]).unwrap();
        assert_eq!(check_proper(&m, &good), Ok(()));
        // State 1 loops forever; 0 and 3 lead to it.
        let bad = Policy::deterministic(&m, &[0, 1, 0, 0]).unwrap();
        assert_eq!(
            check_proper(&m, &bad),
            Err(MdpError::NonTerminating { state: 0 })
        );
        // Mixing in the loop with probability 1/2 still terminates surely.
        let mixed = Policy::from_table(
            &m,
            &[
                vec![1.0, 0.0],
                vec![0.5, 0.5],
                vec![0.0, 0.0],
                vec![1.0, 0.0],
            ],
        )
        .unwrap();
        assert_eq!(check_proper(&m, &mixed), Ok(()));
    }

    #[test]
    fn proper_policy_found_or_trap_reported() {
        let m = model(false);
        let p = proper_policy(&m).unwrap();
        assert_eq!(p[2], None);
        assert_eq!(p[1], Some(0), "the loop is never chosen");
        let pol = Policy::deterministic(&m, &p.iter().map(|a| a.unwrap_or(0)).collect::<Vec<_>>())
            .unwrap();
        assert_eq!(check_proper(&m, &pol), Ok(()));
        assert_eq!(
            proper_policy(&model(true)),
            Err(MdpError::NonTerminating { state: 3 })
        );
    }

    #[test]
    fn a_row_that_may_fall_into_a_trap_is_not_proper() {
        // State 0: action 0 reaches the terminal w.p. 1/2 and the trap 1 w.p. 1/2; action 1
        // loops. Terminating with positive probability is not enough: no proper policy.
        let mut b = MdpBuilder::new(3, 2);
        b.gamma(1.0).terminal(2);
        b.transition(0, 0, 2, 0.5, 0.0)
            .transition(0, 0, 1, 0.5, 0.0);
        b.transition(0, 1, 0, 1.0, 0.0);
        b.transition(1, 0, 1, 1.0, 0.0);
        let m = b.build().unwrap();
        assert_eq!(
            proper_policy(&m),
            Err(MdpError::NonTerminating { state: 0 })
        );
    }
}
