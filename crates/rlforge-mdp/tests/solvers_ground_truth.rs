//! Solvers against values derived by hand, Markov chains against closed forms, and the
//! contracts of γ = 1 and of threading.

use rlforge_mdp::chain::MarkovChain;
use rlforge_mdp::random::{random_episodic, random_sparse};
use rlforge_mdp::solve::{
    EvalMethod, Solution, SolveOptions, advantages, evaluate_exact, evaluate_iterative,
    finite_horizon, gauss_seidel, modified_policy_iteration, policy_iteration, q_values,
    value_iteration,
};
use rlforge_mdp::{Mdp, MdpBuilder, MdpError, Policy, Storage};
use std::time::{Duration, Instant};

type Solver = fn(&Mdp, &SolveOptions) -> rlforge_mdp::Result<Solution>;

const SOLVERS: [(&str, Solver); 4] = [
    ("vi", value_iteration),
    ("gs", gauss_seidel),
    ("pi", policy_iteration),
    ("mpi", modified_policy_iteration),
];

/// Two states, actions 0 = "stay" and 1 = "go", γ = 0.9:
/// * state 0: stay → 0 (reward 0); go → 1 w.p. 0.8, stays in 0 w.p. 0.2 (reward 1);
/// * state 1: stay → 1 (reward 2); go → 0 (reward 0).
///
/// Guess the policy (go in 0, stay in 1) and solve its Bellman equations:
/// V(1) = 2 + 0.9 V(1) ⇒ V(1) = 20;
/// V(0) = 1 + 0.9 (0.8 V(1) + 0.2 V(0)) ⇒ V(0) = (1 + 0.72·20)/(1 − 0.18) = 15.4/0.82.
/// Check optimality: Q(0, stay) = 0.9 V(0) < V(0) and Q(1, go) = 0.9 V(0) ≈ 16.9 < 20, so
/// the policy is greedy for its own values and V* = (15.4/0.82, 20).
fn two_state() -> Mdp {
    let mut b = MdpBuilder::new(2, 2);
    b.gamma(0.9);
    b.transition(0, 0, 0, 1.0, 0.0);
    b.transition(0, 1, 1, 0.8, 1.0)
        .transition(0, 1, 0, 0.2, 1.0);
    b.transition(1, 0, 1, 1.0, 2.0);
    b.transition(1, 1, 0, 1.0, 0.0);
    b.build().unwrap()
}

#[test]
fn two_state_mdp_matches_the_hand_derived_optimum() {
    let m = two_state();
    let v_star = [15.4 / 0.82, 20.0];
    let opts = SolveOptions {
        epsilon: 1e-9,
        ..Default::default()
    };
    for (name, solve) in SOLVERS {
        for storage in [Storage::Dense, Storage::Sparse] {
            let m = m.to_storage(storage).unwrap();
            let sol = solve(&m, &opts).unwrap();
            for s in 0..2 {
                assert!(
                    (sol.v[s] - v_star[s]).abs() < 1e-8,
                    "{name} {storage:?}: {:?}",
                    sol.v
                );
            }
            assert_eq!(sol.policy, vec![Some(1), Some(0)], "{name}");
            // Q(0, stay) = 0.9 V(0), Q(1, go) = 0.9 V(0).
            let q = sol.q_of(&m, 0).unwrap();
            assert!((q[0].1 - 0.9 * v_star[0]).abs() < 1e-8, "{name}: {q:?}");
            assert!(sol.residual < 1e-8 && sol.iterations > 0);
            assert!(!sol.method.is_empty());
        }
    }
}

/// γ = 1 with a terminal state 2. State 0: "walk" (reward −1, to 1) or "gamble" (reward
/// −2, terminal w.p. 1/2, else back to 0); state 1: one action, reward −1, terminal.
/// V(1) = −1. Walking gives V(0) = −2; always gambling gives V = −2 + V/2 ⇒ −4, and the
/// one-step deviation Q(0, gamble) = −2 + (1/2)(−2) = −3 < −2. So V* = (−2, −1, 0).
#[test]
fn undiscounted_shortest_path_matches_hand_derivation() {
    let mut b = MdpBuilder::new(3, 2);
    b.gamma(1.0).terminal(2);
    b.transition(0, 0, 1, 1.0, -1.0);
    b.transition(0, 1, 2, 0.5, -2.0)
        .transition(0, 1, 0, 0.5, -2.0);
    b.transition(1, 0, 2, 1.0, -1.0);
    let m = b.build().unwrap();
    for (name, solve) in SOLVERS {
        let sol = solve(&m, &SolveOptions::default()).unwrap();
        assert!((sol.v[0] + 2.0).abs() < 1e-6, "{name}: {:?}", sol.v);
        assert!((sol.v[1] + 1.0).abs() < 1e-6, "{name}: {:?}", sol.v);
        assert_eq!(sol.v[2], 0.0);
        assert_eq!(sol.policy, vec![Some(0), Some(0), None], "{name}");
    }
    // The gambling policy: V = (−4, −1, 0) exactly.
    let gamble = Policy::deterministic(&m, &[1, 0, 0]).unwrap();
    let v = evaluate_exact(&m, &gamble).unwrap();
    assert!((v[0] + 4.0).abs() < 1e-12 && (v[1] + 1.0).abs() < 1e-12);
    let e = evaluate_iterative(&m, &gamble, 1e-9, 100_000).unwrap();
    assert!((e.v[0] + 4.0).abs() <= 1e-9, "{e:?}");
}

/// A γ = 1 model whose only action in state 0 loops: no policy terminates from it.
fn trap() -> Mdp {
    let mut b = MdpBuilder::new(3, 2);
    b.gamma(1.0).terminal(2);
    b.transition(0, 0, 0, 1.0, 1.0);
    b.transition(1, 0, 2, 1.0, -1.0)
        .transition(1, 1, 0, 1.0, 0.0);
    b.build().unwrap()
}

#[test]
fn non_terminating_policies_are_detected_quickly() {
    let t0 = Instant::now();
    let m = trap();
    for (name, solve) in SOLVERS {
        assert_eq!(
            solve(&m, &SolveOptions::default()),
            Err(MdpError::NonTerminating { state: 0 }),
            "{name}"
        );
    }
    let pi = Policy::uniform(&m);
    assert_eq!(
        evaluate_exact(&m, &pi),
        Err(MdpError::NonTerminating { state: 0 })
    );
    assert_eq!(
        evaluate_iterative(&m, &pi, 1e-6, usize::MAX),
        Err(MdpError::NonTerminating { state: 0 })
    );
    // A proper policy in a model where another one loops: state 1 going to 1 forever.
    let mut b = MdpBuilder::new(2, 2);
    b.gamma(1.0).terminal(1);
    b.transition(0, 0, 0, 1.0, -1.0)
        .transition(0, 1, 1, 1.0, -5.0);
    let m = b.build().unwrap();
    let looping = Policy::deterministic(&m, &[0, 0]).unwrap();
    assert_eq!(
        evaluate_iterative(&m, &looping, 1e-6, usize::MAX),
        Err(MdpError::NonTerminating { state: 0 })
    );
    // The loop costs −1 per step, so solvers find the exit (V = −5).
    for (name, solve) in SOLVERS {
        let sol = solve(&m, &SolveOptions::default()).unwrap();
        assert!((sol.v[0] + 5.0).abs() < 1e-6, "{name}: {:?}", sol.v);
    }
    assert!(t0.elapsed() < Duration::from_secs(5));
}

#[test]
fn positive_reward_cycle_with_gamma_one_stops_at_the_iteration_limit() {
    // State 0 may loop with reward +1 forever (V* = +∞) or exit.
    let mut b = MdpBuilder::new(2, 2);
    b.gamma(1.0).terminal(1);
    b.transition(0, 0, 0, 1.0, 1.0)
        .transition(0, 1, 1, 1.0, 0.0);
    let m = b.build().unwrap();
    let opts = SolveOptions {
        max_iterations: 1000,
        ..Default::default()
    };
    for (name, solve) in [("vi", value_iteration as Solver), ("gs", gauss_seidel)] {
        assert!(
            matches!(solve(&m, &opts), Err(MdpError::NotConverged { .. })),
            "{name}"
        );
    }
}

#[test]
fn exact_and_iterative_evaluation_agree_within_epsilon() {
    for (seed, gamma) in [(1u64, 0.0), (2, 0.5), (3, 0.9), (4, 0.99)] {
        let m = random_sparse(60, 3, 5, gamma, seed, Storage::Sparse).unwrap();
        let pi = Policy::uniform(&m);
        let exact = evaluate_exact(&m, &pi).unwrap();
        for eps in [1e-3, 1e-8] {
            let it = evaluate_iterative(&m, &pi, eps, 1_000_000).unwrap();
            let err = exact
                .iter()
                .zip(&it.v)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err <= eps, "gamma {gamma} eps {eps}: error {err}");
            assert!(it.error_bound <= eps);
        }
    }
    for seed in 0..4 {
        let m = random_episodic(40, 3, 4, 3, 1.0, seed, Storage::Sparse).unwrap();
        let pi = Policy::uniform(&m);
        let exact = evaluate_exact(&m, &pi).unwrap();
        let it = evaluate_iterative(&m, &pi, 1e-7, 1_000_000).unwrap();
        let err = exact
            .iter()
            .zip(&it.v)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err <= 1e-7, "episodic seed {seed}: error {err}");
    }
}

#[test]
fn finite_horizon_approaches_the_infinite_horizon_optimum() {
    let m = random_sparse(50, 3, 4, 0.9, 11, Storage::Sparse).unwrap();
    let star = policy_iteration(&m, &SolveOptions::default()).unwrap();
    // |V_0 − V*| ≤ γ^H R_max / (1 − γ) with R_max ≤ 1.
    let h = 300;
    let fh = finite_horizon(&m, h).unwrap();
    let bound = 0.9f64.powi(h as i32) / 0.1;
    for s in 0..50 {
        assert!((fh.v[0][s] - star.v[s]).abs() <= bound + 1e-9);
    }
    assert_eq!(fh.policy[0], star.policy);
    // One step of backward induction is the one-step Bellman backup of V_{t+1}.
    let q = q_values(&m, &fh.v[1]).unwrap();
    for s in 0..50 {
        let best = m.rows(s).map(|r| q[r]).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(best, fh.v[0][s]);
    }
}

#[test]
fn parallel_sweeps_are_bit_identical() {
    let m = random_sparse(5000, 4, 8, 0.95, 21, Storage::Sparse).unwrap();
    let pi = Policy::uniform(&m);
    for (name, solve) in SOLVERS {
        let one = SolveOptions {
            epsilon: 1e-4,
            evaluation: EvalMethod::Iterative,
            ..Default::default()
        };
        let two = SolveOptions {
            threads: 2,
            ..one.clone()
        };
        let a = solve(&m, &one).unwrap();
        let b = solve(&m, &two).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.v), bits(&b.v), "{name}");
        assert_eq!(bits(&a.q), bits(&b.q), "{name}");
        assert_eq!(a.policy, b.policy, "{name}");
        assert_eq!(a.iterations, b.iterations, "{name}");
        assert_eq!(a.residual.to_bits(), b.residual.to_bits(), "{name}");
    }
    let e1 = rlforge_mdp::solve::evaluate_iterative_with(
        &m,
        &pi,
        &SolveOptions {
            epsilon: 1e-6,
            ..Default::default()
        },
    )
    .unwrap();
    let e2 = rlforge_mdp::solve::evaluate_iterative_with(
        &m,
        &pi,
        &SolveOptions {
            epsilon: 1e-6,
            threads: 2,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(e1, e2);
}

#[test]
fn lecture_identities_hold_on_random_models() {
    // V^π(s) = Σ_a π(a|s) Q^π(s,a) and Σ_a π(a|s) A^π(s,a) = 0, for a stochastic policy.
    for seed in 0..10u64 {
        let gamma = [0.0, 0.5, 0.9, 0.99][seed as usize % 4];
        let m = random_sparse(30, 4, 6, gamma, seed, Storage::Sparse).unwrap();
        let mut rng = rlforge_core::Rng::seed_from_u64(seed);
        let table: Vec<Vec<f64>> = (0..30)
            .map(|_| {
                let w: Vec<f64> = (0..4).map(|_| rng.uniform() + 0.01).collect();
                let t: f64 = w.iter().sum();
                w.iter().map(|x| x / t).collect()
            })
            .collect();
        let pi = Policy::from_table(&m, &table).unwrap();
        let v = evaluate_exact(&m, &pi).unwrap();
        let q = q_values(&m, &v).unwrap();
        let a = advantages(&m, &pi, &v).unwrap();
        let scale = 1.0 + v.iter().fold(0.0f64, |x, y| x.max(y.abs()));
        for s in 0..30 {
            let vq: f64 = m.rows(s).map(|r| pi.row_probs()[r] * q[r]).sum();
            let pa: f64 = m.rows(s).map(|r| pi.row_probs()[r] * a[r]).sum();
            assert!((vq - v[s]).abs() < 1e-11 * scale, "seed {seed} s {s}");
            assert!(pa.abs() < 1e-11 * scale, "seed {seed} s {s}");
        }
    }
}

#[test]
fn two_state_chain_stationary_distribution() {
    // T = [[1−p, q], [p, 1−q]]: π = (q, p)/(p + q).
    for (p, q) in [(0.3, 0.1), (0.5, 0.5), (0.01, 0.99), (1.0, 1.0)] {
        let c = MarkovChain::from_matrix(&[vec![1.0 - p, q], vec![p, 1.0 - q]]).unwrap();
        let pi = c.stationary().unwrap();
        assert!((pi[0] - q / (p + q)).abs() < 1e-14, "{p} {q}: {pi:?}");
        assert!((pi[1] - p / (p + q)).abs() < 1e-14, "{p} {q}: {pi:?}");
    }
}

#[test]
fn doubly_stochastic_chain_has_uniform_stationary_distribution() {
    // A circulant matrix (each row a shift of the first) is doubly stochastic.
    let n = 7;
    let first = [0.1, 0.3, 0.0, 0.2, 0.0, 0.25, 0.15];
    let t: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| first[(j + n - i) % n]).collect())
        .collect();
    let c = MarkovChain::from_matrix(&t).unwrap();
    for p in c.stationary().unwrap() {
        assert!((p - 1.0 / n as f64).abs() < 1e-14);
    }
    // Propagation preserves the uniform distribution and mixes toward it.
    let mu = c
        .propagate(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 200)
        .unwrap();
    for p in mu {
        assert!((p - 1.0 / n as f64).abs() < 1e-10);
    }
}

#[test]
fn discounted_visitation_solves_its_linear_system_and_matches_the_series() {
    let m = random_sparse(25, 3, 4, 0.9, 5, Storage::Sparse).unwrap();
    let pi = Policy::uniform(&m);
    let c = MarkovChain::from_policy(&m, &pi).unwrap();
    let mu0 = m.start().to_vec();
    let gamma = 0.8;
    let d = c.discounted_visitation(&mu0, gamma).unwrap();
    // (I − γT) d = (1 − γ) μ0.
    let td = c.propagate(
        &d.iter()
            .map(|x| x / d.iter().sum::<f64>())
            .collect::<Vec<_>>(),
        1,
    );
    let td = td.unwrap();
    let total: f64 = d.iter().sum();
    for i in 0..25 {
        let lhs = d[i] - gamma * td[i] * total;
        assert!((lhs - (1.0 - gamma) * mu0[i]).abs() < 1e-12);
    }
    // The truncated series (1−γ) Σ_{t<200} γ^t μ_t.
    let mut series = vec![0.0; 25];
    let mut mu = mu0.clone();
    let mut w = 1.0 - gamma;
    for _ in 0..200 {
        for (s, x) in series.iter_mut().zip(&mu) {
            *s += w * x;
        }
        mu = c.propagate(&mu, 1).unwrap();
        w *= gamma;
    }
    for (a, b) in d.iter().zip(&series) {
        assert!((a - b).abs() < 1e-12);
    }
    // The identity of the lecture: V^π(μ0) = Σ_s d(s) R_π(s) / (1 − γ).
    let mg = m.clone().with_gamma(gamma).unwrap();
    let v = evaluate_exact(&mg, &pi).unwrap();
    let r_pi: Vec<f64> = (0..25)
        .map(|s| {
            mg.rows(s)
                .map(|r| pi.row_probs()[r] * mg.expected_reward(r))
                .sum()
        })
        .collect();
    let lhs: f64 = mu0.iter().zip(&v).map(|(m, v)| m * v).sum();
    let rhs: f64 = d.iter().zip(&r_pi).map(|(d, r)| d * r).sum::<f64>() / (1.0 - gamma);
    assert!((lhs - rhs).abs() < 1e-10, "{lhs} vs {rhs}");
}
