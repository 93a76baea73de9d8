//! Finite-horizon backward induction: optimal time-dependent values and policies.

use super::SweepKernel;
use crate::error::{MdpError, Result};
use crate::model::Mdp;
use crate::with_kernel;
use std::time::{Duration, Instant};

/// Most values (S · (H + 1)) [`finite_horizon`] stores: 2²⁸ f64s = 2 GiB.
pub const FINITE_HORIZON_MAX_VALUES: usize = 1 << 28;

/// Optimal values and policies of a finite horizon H.
#[derive(Clone, Debug, PartialEq)]
pub struct FiniteHorizon {
    /// `v[t][s]` = V_t(s), the optimal expected (discounted) reward of the remaining H − t
    /// steps from state s at time t, for t = 0..=H; `v[H]` is all zeros.
    pub v: Vec<Vec<f64>>,
    /// `policy[t][s]` = π_t(s), the optimal action at time t (lowest index on ties), for
    /// t = 0..H; `None` for terminal states.
    pub policy: Vec<Vec<Option<usize>>>,
    /// Wall time.
    pub elapsed: Duration,
}

/// Backward induction over `horizon` steps: V_H = 0 and
/// V_t(s) = max_a [R(s, a) + γ Σ_s' P(s'|s,a) V_{t+1}(s')] for t = H−1, …, 0.
///
/// Exact for any γ in [0, 1], including γ = 1 (no termination condition is needed: the
/// sum is finite). Costs H sweeps and S·(H+1) stored values, at most
/// [`FINITE_HORIZON_MAX_VALUES`] ([`MdpError::BadParameter`] above).
pub fn finite_horizon(mdp: &Mdp, horizon: usize) -> Result<FiniteHorizon> {
    let t0 = Instant::now();
    let n = mdp.n_states();
    let values = horizon
        .checked_add(1)
        .and_then(|h| h.checked_mul(n))
        .unwrap_or(usize::MAX);
    if values > FINITE_HORIZON_MAX_VALUES {
        return Err(MdpError::BadParameter {
            name: "horizon",
            value: horizon.to_string(),
            expected: format!(
                "(horizon + 1) * {n} states <= {FINITE_HORIZON_MAX_VALUES} stored values"
            ),
        });
    }
    let gamma = mdp.gamma();
    let rewards = mdp.row_rewards();
    let mut v = vec![vec![0.0; n]; horizon + 1];
    let mut policy = vec![vec![None; n]; horizon];
    with_kernel!(mdp, |k| {
        for t in (0..horizon).rev() {
            let (now, later) = v.split_at_mut(t + 1);
            let (vt, vnext) = (&mut now[t], &later[0]);
            for s in 0..n {
                let mut best: Option<(usize, f64)> = None;
                for row in mdp.rows(s) {
                    let q = rewards[row] + gamma * k.dot(row, vnext);
                    // Strictly greater: the lowest action index wins ties.
                    if best.is_none_or(|(_, b)| q > b) {
                        best = Some((mdp.row_action(row), q));
                    }
                }
                if let Some((a, q)) = best {
                    vt[s] = q;
                    policy[t][s] = Some(a);
                }
            }
        }
    });
    Ok(FiniteHorizon {
        v,
        policy,
        elapsed: t0.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MdpBuilder;

    #[test]
    fn horizon_values_are_partial_geometric_sums_and_policy_changes_with_time() {
        // State 0: "cash" (reward 1, then terminal) or "wait" (reward 0, go to 1);
        // state 1 pays 0.6 per step forever. With γ = 1 and t steps left, waiting is worth
        // 0.6·(t − 1), so cash out when fewer than 3 steps (0.6·1 < 1, 0.6·2 > 1) remain.
        let mut b = MdpBuilder::new(3, 2);
        b.gamma(1.0).terminal(2);
        b.transition(0, 0, 2, 1.0, 1.0)
            .transition(0, 1, 1, 1.0, 0.0);
        b.transition(1, 0, 1, 1.0, 0.6);
        let m = b.build().unwrap();
        let h = 5;
        let fh = finite_horizon(&m, h).unwrap();
        assert_eq!(fh.v.len(), h + 1);
        assert_eq!(fh.policy.len(), h);
        assert_eq!(fh.v[h], vec![0.0; 3]);
        for t in 0..h {
            let left = (h - t) as f64;
            assert!((fh.v[t][1] - 0.6 * left).abs() < 1e-12);
            let wait = 0.6 * (left - 1.0);
            assert!((fh.v[t][0] - wait.max(1.0)).abs() < 1e-12);
            assert_eq!(fh.policy[t][0], Some(if wait > 1.0 { 1 } else { 0 }));
            assert_eq!(fh.policy[t][2], None);
        }
        assert_eq!(finite_horizon(&m, 0).unwrap().v, vec![vec![0.0; 3]]);
        assert!(finite_horizon(&m, usize::MAX).is_err());
    }
}
