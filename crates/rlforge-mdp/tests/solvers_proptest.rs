//! Property tests: value iteration, Gauss–Seidel, policy iteration (exact and iterative
//! evaluation) and modified policy iteration agree on hundreds of random MDPs.

use proptest::prelude::*;
use rlforge_mdp::random::{random_episodic, random_sparse};
use rlforge_mdp::solve::{
    EvalMethod, Solution, SolveOptions, Stopping, evaluate_exact, gauss_seidel,
    modified_policy_iteration, policy_iteration, q_values, value_iteration,
};
use rlforge_mdp::{Mdp, MdpBuilder, Storage};

/// A small random model: discounted (no terminal states) or episodic (γ may be 1).
fn model() -> impl Strategy<Value = Mdp> {
    (
        1usize..14,
        1usize..5,
        1usize..6,
        prop_oneof![Just(0.0), Just(0.5), Just(0.9), Just(0.97), Just(1.0)],
        any::<u64>(),
        any::<bool>(),
    )
        .prop_map(|(n, a, k, gamma, seed, dense)| {
            let storage = if dense {
                Storage::Dense
            } else {
                Storage::Sparse
            };
            if gamma == 1.0 || seed % 3 == 0 {
                let n = n + 1;
                random_episodic(n, a, k.min(n), 1, gamma, seed, storage).unwrap()
            } else {
                random_sparse(n, a, k.min(n), gamma, seed, storage).unwrap()
            }
        })
}

/// max_s E[steps to termination] under a solution's policy: V of the same chain with
/// reward 1 per step and γ = 1.
fn max_expected_steps(m: &Mdp, sol: &Solution) -> f64 {
    let mut b = MdpBuilder::new(m.n_states(), m.n_actions());
    b.gamma(1.0);
    for s in 0..m.n_states() {
        if m.is_terminal(s) {
            b.terminal(s);
        }
        for row in m.rows(s) {
            for (s2, p, _) in m.successors(row) {
                b.transition(s, m.row_action(row), s2, p, 1.0);
            }
        }
    }
    let steps = b.build().unwrap();
    let pi = sol.greedy_policy(&steps).unwrap();
    evaluate_exact(&steps, &pi)
        .unwrap()
        .into_iter()
        .fold(0.0, f64::max)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Checks a solution against V* (from exact policy iteration): values within `tol`, and
/// the policy ε-optimal — compared through Q* of the chosen actions and V^π, so near-ties
/// between actions do not matter.
fn check(m: &Mdp, name: &str, sol: &Solution, v_star: &[f64], tol: f64) {
    let err = max_diff(&sol.v, v_star);
    assert!(err <= tol, "{name}: |V - V*| = {err} > {tol}");
    let q_star = q_values(m, v_star).unwrap();
    for s in 0..m.n_states() {
        match sol.policy[s] {
            None => assert!(m.is_terminal(s)),
            Some(a) => {
                let r = m.row(s, a).unwrap();
                assert!(
                    q_star[r] >= v_star[s] - tol,
                    "{name}: Q*(s{s}, a{a}) = {} < V* = {}",
                    q_star[r],
                    v_star[s]
                );
            }
        }
    }
    let pi = sol.greedy_policy(m).unwrap();
    let v_pi = evaluate_exact(m, &pi).unwrap();
    for s in 0..m.n_states() {
        assert!(
            v_pi[s] >= v_star[s] - tol,
            "{name}: V^pi({s}) < V*({s}) - {tol}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn solvers_agree(m in model()) {
        let eps = 1e-7;
        let exact = SolveOptions {
            epsilon: eps,
            evaluation: EvalMethod::Exact,
            ..Default::default()
        };
        let reference = policy_iteration(&m, &exact).unwrap();
        let v_star = &reference.v;
        // Exact PI's V is V^π of a policy greedy for its own values: V* up to round-off.
        prop_assert!(reference.residual < 1e-9, "residual {}", reference.residual);
        // γ < 1: every method is within ε of V* with an ε-optimal policy. γ = 1 stops on
        // ‖ΔV‖∞ < ε, whose error grows with the time to termination N (‖V − V^π‖ ≤ ‖ΔV‖·N
        // for a fixed policy), so the tolerance scales with N of the optimal policy.
        let tol = if m.gamma() < 1.0 {
            eps
        } else {
            4.0 * eps * (1.0 + max_expected_steps(&m, &reference))
        };
        let opts = SolveOptions { epsilon: eps, ..Default::default() };
        let iterative = SolveOptions { evaluation: EvalMethod::Iterative, ..opts.clone() };
        check(&m, "vi", &value_iteration(&m, &opts).unwrap(), v_star, tol);
        let span = SolveOptions { stopping: Stopping::Span, ..opts.clone() };
        check(&m, "vi-span", &value_iteration(&m, &span).unwrap(), v_star, tol);
        check(&m, "gs", &gauss_seidel(&m, &opts).unwrap(), v_star, tol);
        check(&m, "mpi", &modified_policy_iteration(&m, &opts).unwrap(), v_star, tol);
        check(&m, "pi-iterative", &policy_iteration(&m, &iterative).unwrap(), v_star, tol);
    }
}
