//! Ground truth: Russell & Norvig's 4x3 world (AIMA 3rd ed., Fig. 17.1, R(s) = −0.04,
//! γ = 1, 0.8/0.1/0.1). Value iteration and policy iteration must reproduce the published
//! utilities of Fig. 17.3 to 3 decimals and the optimal policy of Fig. 17.2(a).

use rlforge_mdp::grid::{self, Direction, GridWorld};
use rlforge_mdp::solve::{SolveOptions, policy_iteration, value_iteration};
use rlforge_mdp::{Mdp, Storage};

/// Fig. 17.3: U(x, y) in the book's coordinates (x the column from 1 at the left, y the row
/// from 1 at the bottom).
const PUBLISHED: [((usize, usize), f64); 9] = [
    ((1, 1), 0.705),
    ((1, 2), 0.762),
    ((1, 3), 0.812),
    ((2, 1), 0.655),
    ((2, 3), 0.868),
    ((3, 1), 0.611),
    ((3, 2), 0.660),
    ((3, 3), 0.918),
    ((4, 1), 0.388),
];

/// Fig. 17.2(a): the optimal policy for R(s) = −0.04, book coordinates.
fn published_policy() -> Vec<((usize, usize), Direction)> {
    use Direction::*;
    vec![
        ((1, 3), Right),
        ((2, 3), Right),
        ((3, 3), Right),
        ((1, 2), Up),
        ((3, 2), Up),
        ((1, 1), Up),
        ((2, 1), Left),
        ((3, 1), Left),
        ((4, 1), Left),
    ]
}

/// The state of book cell (x, y).
fn state(g: &GridWorld, (x, y): (usize, usize)) -> usize {
    g.state_at(g.n_rows() - y, x - 1).expect("a non-wall cell")
}

fn check_values(g: &GridWorld, v: &[f64], what: &str) {
    for ((x, y), u) in PUBLISHED {
        let got = v[state(g, (x, y))];
        // "To 3 decimals": the published figures are rounded, so |V - U| <= 0.0005.
        assert!(
            (got - u).abs() <= 5e-4,
            "{what}: U({x},{y}) = {got}, published {u}"
        );
    }
    // Terminal states: value 0 (their reward is paid on entry).
    assert_eq!(v[state(g, (4, 3))], 0.0);
    assert_eq!(v[state(g, (4, 2))], 0.0);
}

fn check_policy(g: &GridWorld, policy: &[Option<usize>], what: &str) {
    for ((x, y), d) in published_policy() {
        let a = policy[state(g, (x, y))];
        assert_eq!(
            a.and_then(|a| g.action_direction(a)),
            Some(d),
            "{what}: action at ({x},{y})"
        );
    }
    assert_eq!(policy[state(g, (4, 3))], None);
    assert_eq!(policy[state(g, (4, 2))], None);
}

/// A minimal value iteration written here from the Bellman equation, independent of the
/// solver module: V(s) = max_a Σ_s' P(s'|s,a) (r + γ V(s')), V = 0 at terminals.
fn reference_vi(mdp: &Mdp) -> (Vec<f64>, Vec<Option<usize>>) {
    let n = mdp.n_states();
    let mut v = vec![0.0; n];
    let q = |v: &[f64], row: usize| -> f64 {
        mdp.successors(row)
            .iter()
            .map(|&(s2, p, r)| p * (r + mdp.gamma() * v[s2]))
            .sum()
    };
    for _ in 0..10_000 {
        let mut delta = 0.0f64;
        for s in 0..n {
            if mdp.is_terminal(s) {
                continue;
            }
            let best = mdp
                .rows(s)
                .map(|row| q(&v, row))
                .fold(f64::NEG_INFINITY, f64::max);
            delta = delta.max((best - v[s]).abs());
            v[s] = best;
        }
        if delta < 1e-13 {
            break;
        }
    }
    let policy = (0..n)
        .map(|s| {
            let mut best: Option<(usize, f64)> = None;
            for row in mdp.rows(s) {
                let x = q(&v, row);
                if best.is_none_or(|(_, b)| x > b + 1e-12) {
                    best = Some((mdp.row_action(row), x));
                }
            }
            best.map(|(a, _)| a)
        })
        .collect();
    (v, policy)
}

#[test]
fn the_grid_model_gives_the_published_utilities() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    for storage in [Storage::Dense, Storage::Sparse] {
        let mdp = g.to_mdp_with(storage).unwrap();
        let (v, policy) = reference_vi(&mdp);
        check_values(&g, &v, "reference VI");
        check_policy(&g, &policy, "reference VI");
    }
}

#[test]
fn value_iteration_reproduces_figures_17_2_and_17_3() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    for storage in [Storage::Dense, Storage::Sparse] {
        let mdp = g.to_mdp_with(storage).unwrap();
        let sol = value_iteration(&mdp, &SolveOptions::default()).unwrap();
        check_values(&g, &sol.v, "value iteration");
        check_policy(&g, &sol.policy, "value iteration");
    }
}

#[test]
fn policy_iteration_reproduces_figures_17_2_and_17_3() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    for storage in [Storage::Dense, Storage::Sparse] {
        let mdp = g.to_mdp_with(storage).unwrap();
        let sol = policy_iteration(&mdp, &SolveOptions::default()).unwrap();
        check_values(&g, &sol.v, "policy iteration");
        check_policy(&g, &sol.policy, "policy iteration");
    }
}

#[test]
fn rendered_solution_is_the_textbook_figure() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    let sol = value_iteration(&g.to_mdp().unwrap(), &SolveOptions::default()).unwrap();
    assert_eq!(
        grid::render_values(&g, &sol.v, 3).unwrap(),
        "0.812  0.868  0.918   [+1]\n\
         0.762  #####  0.660   [-1]\n\
         0.705  0.655  0.611  0.388\n"
    );
    assert_eq!(
        grid::render_policy(&g, &sol.policy).unwrap(),
        "→  →  →  +\n↑  #  ↑  -\n↑  ←  ←  ←\n"
    );
}
