//! Solvers, the lecture's identities and Monte Carlo evaluation on every grid-world preset.

use rlforge_mdp::grid::{preset, presets};
use rlforge_mdp::mc::{McOptions, VisitRule, max_abs_reward, mc_evaluate};
use rlforge_mdp::solve::{
    SolveOptions, advantages, evaluate_exact, gauss_seidel, modified_policy_iteration,
    policy_iteration, q_values, value_iteration,
};
use rlforge_mdp::{Mdp, Policy};

fn models() -> Vec<(&'static str, Mdp)> {
    presets()
        .iter()
        .map(|&name| (name, preset(name).unwrap().to_mdp().unwrap()))
        .collect()
}

#[test]
fn preset_list_is_not_empty() {
    assert!(presets().len() >= 4);
}

#[test]
fn identities_hold_on_every_preset() {
    for (name, m) in models() {
        // The uniform policy and the optimal one.
        let star = policy_iteration(&m, &SolveOptions::default()).unwrap();
        for (which, pi) in [
            ("uniform", Policy::uniform(&m)),
            ("optimal", star.greedy_policy(&m).unwrap()),
        ] {
            let v = evaluate_exact(&m, &pi).unwrap();
            let q = q_values(&m, &v).unwrap();
            let a = advantages(&m, &pi, &v).unwrap();
            let scale = 1.0 + v.iter().fold(0.0f64, |x, y| x.max(y.abs()));
            for s in 0..m.n_states() {
                let w = |r: usize| pi.row_probs()[r];
                let vq: f64 = m.rows(s).map(|r| w(r) * q[r]).sum();
                let pa: f64 = m.rows(s).map(|r| w(r) * a[r]).sum();
                if m.is_terminal(s) {
                    assert_eq!(v[s], 0.0);
                    continue;
                }
                assert!((vq - v[s]).abs() < 1e-9 * scale, "{name} {which} s{s}");
                assert!(pa.abs() < 1e-9 * scale, "{name} {which} s{s}");
            }
        }
    }
}

#[test]
fn solvers_agree_on_every_preset() {
    let opts = SolveOptions {
        epsilon: 1e-8,
        ..Default::default()
    };
    for (name, m) in models() {
        let pi = policy_iteration(&m, &opts).unwrap();
        for sol in [
            value_iteration(&m, &opts).unwrap(),
            gauss_seidel(&m, &opts).unwrap(),
            modified_policy_iteration(&m, &opts).unwrap(),
        ] {
            let err = sol
                .v
                .iter()
                .zip(&pi.v)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            // γ = 1 presets have no ε/2 guarantee; their episodes are short, 1e-5 is ample.
            assert!(err < 1e-5, "{name} {}: {err}", sol.method);
            let greedy = evaluate_exact(&m, &sol.greedy_policy(&m).unwrap()).unwrap();
            for s in 0..m.n_states() {
                assert!(greedy[s] >= pi.v[s] - 1e-5, "{name} {}: s{s}", sol.method);
            }
        }
    }
}

#[test]
fn monte_carlo_matches_exact_evaluation_on_every_preset() {
    for (k, (name, m)) in models().into_iter().enumerate() {
        // The optimal policy (short episodes) and the uniform one.
        let star = policy_iteration(&m, &SolveOptions::default()).unwrap();
        for (which, pi) in [
            ("optimal", star.greedy_policy(&m).unwrap()),
            ("uniform", Policy::uniform(&m)),
        ] {
            let exact = evaluate_exact(&m, &pi).unwrap();
            let opts = McOptions {
                episodes: 2_000,
                visits: VisitRule::Every,
                seed: 17 + k as u64,
                ..Default::default()
            };
            let est = mc_evaluate(&m, &pi, &opts).unwrap();
            // Sparse rewards (FrozenLake's +1 at the goal under the uniform policy) can leave
            // every sampled return equal, and a zero standard error; floor it with the rule
            // of three (an event unseen in n trials has probability ≲ 3/n) times the scale.
            let scale = max_abs_reward(&m) + exact.iter().fold(0.0f64, |x, y| x.max(y.abs()));
            let mut checked = 0;
            for s in 0..m.n_states() {
                if m.is_terminal(s) || est.visits[s] < 50 {
                    continue;
                }
                let floor = 3.0 * scale / est.visits[s] as f64;
                let z = (est.v[s] - exact[s]).abs() / est.std_err[s].max(floor);
                assert!(
                    z <= 4.0,
                    "{name} {which} s{s}: MC {} ± {} vs exact {}",
                    est.v[s],
                    est.std_err[s],
                    exact[s]
                );
                checked += 1;
            }
            assert!(checked >= 1, "{name} {which}: no state visited enough");
        }
    }
}
