//! The FrozenLake and CliffWalking presets reproduce Gymnasium's transition tables `P`
//! exactly: same states (s = row * ncol + col), actions, probabilities, rewards, start
//! distribution and terminations.
//!
//! Reference tables: tests/data/maps/gymnasium/*.json, dumped from `env.unwrapped.P` of
//! Gymnasium 1.4.0 by tests/data/maps/gymnasium/gen_gymnasium_p.py.
//!
//! Gymnasium lists outcomes as `(p, s', r, terminated)`, possibly several for the same
//! (s', r) (e.g. two slips that both bump into the border); we merge those, so both sides
//! are compared as multisets after summing p over equal (s', r, terminated). Gymnasium's
//! `terminated` flag on an outcome must equal our terminal flag of s'. Our terminal states
//! have no rows: there, FrozenLake lists the self-loop `(1.0, s, 0, True)` on every action,
//! which we check; CliffWalking lists ordinary moves out of the goal, which can never be
//! taken (the episode has ended) and are not compared.

use rlforge_mdp::grid;
use serde_json::Value;

/// (s', r, terminated) -> total probability, sorted.
type Outcomes = Vec<((usize, u64, bool), f64)>;

fn merge(items: impl IntoIterator<Item = (usize, f64, f64, bool)>) -> Outcomes {
    let mut m = std::collections::BTreeMap::<(usize, u64, bool), f64>::new();
    for (s2, p, r, t) in items {
        // Key rewards by their bits; Gymnasium's rewards are small integers, exact in f64.
        *m.entry((s2, r.to_bits(), t)).or_default() += p;
    }
    m.into_iter().collect()
}

fn check(preset: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../tests/data/maps/gymnasium/{preset}.json"));
    let text = std::fs::read_to_string(&path).unwrap();
    let gym: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(gym["preset"], preset);
    let g = grid::preset(preset).unwrap();
    let mdp = g.to_mdp().unwrap();
    let n = gym["n_states"].as_u64().unwrap() as usize;
    let na = gym["n_actions"].as_u64().unwrap() as usize;
    assert_eq!(
        (g.n_rows(), g.n_cols()),
        (
            gym["nrow"].as_u64().unwrap() as usize,
            gym["ncol"].as_u64().unwrap() as usize
        )
    );
    assert_eq!((mdp.n_states(), mdp.n_actions()), (n, na), "{preset}");

    let isd: Vec<f64> = gym["initial_state_distrib"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(mdp.start(), &isd[..], "{preset}: start distribution");

    let table = gym["P"].as_array().unwrap();
    let mut compared = 0;
    for s in 0..n {
        let rows = table[s].as_array().unwrap();
        assert_eq!(rows.len(), na);
        for a in 0..na {
            let theirs: Vec<(usize, f64, f64, bool)> = rows[a]
                .as_array()
                .unwrap()
                .iter()
                .map(|o| {
                    let o = o.as_array().unwrap();
                    (
                        o[1].as_u64().unwrap() as usize,
                        o[0].as_f64().unwrap(),
                        o[2].as_f64().unwrap(),
                        o[3].as_bool().unwrap(),
                    )
                })
                .collect();
            if mdp.is_terminal(s) {
                if preset.starts_with("frozenlake") {
                    assert_eq!(theirs, vec![(s, 1.0, 0.0, true)], "{preset}: s={s} a={a}");
                }
                assert!(mdp.rows(s).is_empty());
                continue;
            }
            let row = mdp
                .row(s, a)
                .unwrap_or_else(|| panic!("{preset}: s={s} has no action {a}"));
            let ours = merge(
                mdp.successors(row)
                    .into_iter()
                    .map(|(s2, p, r)| (s2, p, r, mdp.is_terminal(s2))),
            );
            let theirs = merge(theirs);
            assert_eq!(
                ours.len(),
                theirs.len(),
                "{preset}: s={s} a={a}: {ours:?} vs {theirs:?}"
            );
            for (o, t) in ours.iter().zip(&theirs) {
                assert_eq!(o.0, t.0, "{preset}: s={s} a={a}: {ours:?} vs {theirs:?}");
                // Probabilities agree to round-off (1/3 + 1/3 summed in another order).
                assert!(
                    (o.1 - t.1).abs() < 1e-15,
                    "{preset}: s={s} a={a}: {ours:?} vs {theirs:?}"
                );
            }
            compared += 1;
        }
    }
    let terminals = (0..n).filter(|&s| mdp.is_terminal(s)).count();
    assert_eq!(compared, (n - terminals) * na);
}

#[test]
fn frozenlake_4x4_matches_gymnasium() {
    check("frozenlake-4x4");
}

#[test]
fn frozenlake_4x4_slippery_matches_gymnasium() {
    check("frozenlake-4x4-slippery");
}

#[test]
fn frozenlake_8x8_matches_gymnasium() {
    check("frozenlake-8x8");
}

#[test]
fn frozenlake_8x8_slippery_matches_gymnasium() {
    check("frozenlake-8x8-slippery");
}

#[test]
fn cliffwalking_matches_gymnasium() {
    check("cliffwalking");
}

#[test]
fn cliffwalking_slippery_matches_gymnasium() {
    check("cliffwalking-slippery");
}

#[test]
fn slippery_frozenlake_probabilities_are_bit_identical() {
    // Gymnasium computes fail_rate = (1 - 1/3) / 2 = 0.33333333333333337; so do we.
    let g = grid::preset("frozenlake-4x4-slippery").unwrap();
    let mdp = g.to_mdp().unwrap();
    let row = mdp.row(g.state_at(2, 1).unwrap(), 1).unwrap();
    let mut ps: Vec<f64> = mdp.successors(row).iter().map(|t| t.1).collect();
    ps.sort_by(f64::total_cmp);
    assert_eq!(
        ps,
        vec![1.0 / 3.0, (1.0 - 1.0 / 3.0) / 2.0, (1.0 - 1.0 / 3.0) / 2.0]
    );
}
