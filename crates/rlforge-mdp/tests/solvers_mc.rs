//! Monte Carlo evaluation against exact evaluation on random models (fixed seeds): every
//! estimate within 4 standard errors of V^π.

use rlforge_mdp::mc::{McOptions, McStart, VisitRule, mc_evaluate};
use rlforge_mdp::random::{random_episodic, random_sparse};
use rlforge_mdp::solve::evaluate_exact;
use rlforge_mdp::{Mdp, Policy, Storage};

/// Asserts |V̂ − V^π| ≤ 4 SE at every state with at least `min_visits` returns and returns
/// how many states were checked.
fn agree(m: &Mdp, pi: &Policy, opts: &McOptions, min_visits: u64) -> usize {
    let exact = evaluate_exact(m, pi).unwrap();
    let est = mc_evaluate(m, pi, opts).unwrap();
    let mut checked = 0;
    for s in 0..m.n_states() {
        if m.is_terminal(s) {
            assert_eq!(est.v[s], 0.0);
            continue;
        }
        if est.visits[s] < min_visits {
            continue;
        }
        let z = (est.v[s] - exact[s]).abs() / est.std_err[s];
        assert!(
            z <= 4.0,
            "state {s}: MC {} ± {} vs exact {} (z = {z:.2}, {:?})",
            est.v[s],
            est.std_err[s],
            exact[s],
            opts.visits
        );
        checked += 1;
    }
    checked
}

fn random_policy(m: &Mdp, seed: u64) -> Policy {
    let mut rng = rlforge_core::Rng::seed_from_u64(seed);
    let table: Vec<Vec<f64>> = (0..m.n_states())
        .map(|s| {
            if m.is_terminal(s) {
                return vec![0.0; m.n_actions()];
            }
            let w: Vec<f64> = (0..m.n_actions()).map(|_| rng.uniform() + 0.05).collect();
            let t: f64 = w.iter().sum();
            w.iter().map(|x| x / t).collect()
        })
        .collect();
    Policy::from_table(m, &table).unwrap()
}

#[test]
fn mc_matches_exact_evaluation_on_episodic_models() {
    for (seed, gamma) in [(1u64, 1.0), (2, 1.0), (3, 0.9), (4, 0.95)] {
        let m = random_episodic(12, 3, 3, 2, gamma, seed, Storage::Sparse).unwrap();
        let pi = random_policy(&m, seed + 100);
        for visits in [VisitRule::First, VisitRule::Every] {
            let opts = McOptions {
                episodes: 20_000,
                visits,
                seed,
                ..Default::default()
            };
            let checked = agree(&m, &pi, &opts, 100);
            assert!(checked >= 8, "seed {seed}: only {checked} states checked");
        }
    }
}

#[test]
fn mc_matches_exact_evaluation_on_discounted_models_with_truncation() {
    for seed in [7u64, 8] {
        let m = random_sparse(10, 2, 3, 0.8, seed, Storage::Sparse).unwrap();
        let pi = Policy::uniform(&m);
        let opts = McOptions {
            episodes: 5_000,
            visits: VisitRule::Every,
            seed,
            ..Default::default()
        };
        assert_eq!(agree(&m, &pi, &opts, 100), 10);
    }
}

#[test]
fn mc_from_a_fixed_start_state() {
    let m = random_episodic(15, 2, 3, 1, 1.0, 9, Storage::Sparse).unwrap();
    let pi = Policy::uniform(&m);
    let opts = McOptions {
        episodes: 10_000,
        start: McStart::State(3),
        seed: 1,
        ..Default::default()
    };
    let est = mc_evaluate(&m, &pi, &opts).unwrap();
    assert_eq!(est.visits[3], 10_000, "first visit: one return per episode");
    assert!(agree(&m, &pi, &opts, 100) >= 1);
}
