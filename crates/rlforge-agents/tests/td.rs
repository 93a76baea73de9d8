//! Tabular TD methods against the exact solvers of `rlforge_mdp`: evaluation against the
//! exact `V^π` (a linear solve), control against value iteration's `Q*` and greedy policy,
//! and Sutton & Barto's cliff-walking example (Example 6.6, Figure 6.4).
//!
//! Every run has a fixed seed and a step budget; the tolerances are stated in each test
//! and the figures measured when they were set are in its comment.

mod common;

use rlforge_agents::td::{
    self, Control, Schedule, TdConfig, Trace, expected_sarsa, n_step_sarsa, q_learning, sarsa,
};
use rlforge_envs::toy_text::MdpEnv;
use rlforge_mdp::solve::{Solution, SolveOptions, evaluate_exact, value_iteration};
use rlforge_mdp::{Mdp, Policy};

/// Value iteration to 1e-10.
fn solve(mdp: &Mdp) -> Solution {
    let opts = SolveOptions {
        epsilon: 1e-10,
        ..SolveOptions::default()
    };
    value_iteration(mdp, &opts).unwrap()
}

/// The states reachable from the start distribution under some policy (any action).
fn reachable(mdp: &Mdp) -> Vec<bool> {
    let mut seen = vec![false; mdp.n_states()];
    let mut stack: Vec<usize> = (0..mdp.n_states())
        .filter(|&s| mdp.start()[s] > 0.0)
        .collect();
    for &s in &stack {
        seen[s] = true;
    }
    while let Some(s) = stack.pop() {
        for row in mdp.rows(s) {
            for (next, p, _) in mdp.successors(row) {
                if p > 0.0 && !seen[next] {
                    seen[next] = true;
                    stack.push(next);
                }
            }
        }
    }
    seen
}

/// `max |Q − Q*|` over the rows of reachable states, and the row where it is reached.
fn q_error(mdp: &Mdp, q: &[f64], star: &Solution) -> (f64, usize) {
    let reach = reachable(mdp);
    let mut worst = (0.0, 0);
    for s in (0..mdp.n_states()).filter(|&s| reach[s]) {
        for row in mdp.rows(s) {
            let e = (q[row] - star.q[row]).abs();
            if e > worst.0 {
                worst = (e, row);
            }
        }
    }
    worst
}

/// Reachable non-terminal states whose optimal action is unique (the best Q* beats the
/// runner-up by more than `gap`), and those among them where `greedy` differs.
fn greedy_mismatches(
    mdp: &Mdp,
    greedy: &[Option<usize>],
    star: &Solution,
    gap: f64,
) -> (usize, Vec<usize>) {
    let reach = reachable(mdp);
    let mut compared = 0;
    let mut bad = Vec::new();
    for s in (0..mdp.n_states()).filter(|&s| reach[s] && !mdp.is_terminal(s)) {
        let mut qs: Vec<f64> = mdp.rows(s).map(|r| star.q[r]).collect();
        qs.sort_by(|a, b| b.total_cmp(a));
        if qs.len() > 1 && qs[0] - qs[1] <= gap {
            continue;
        }
        compared += 1;
        if greedy[s] != star.policy[s] {
            bad.push(s);
        }
    }
    (compared, bad)
}

/// `max |V − V*|` over reachable non-terminal states (V = max_a Q).
fn v_error_reachable(mdp: &Mdp, v: &[f64], exact: &[f64]) -> f64 {
    let reach = reachable(mdp);
    (0..mdp.n_states())
        .filter(|&s| reach[s] && !mdp.is_terminal(s))
        .map(|s| (v[s] - exact[s]).abs())
        .fold(0.0, f64::max)
}

/// `max |V − V^π|` over non-terminal states.
fn v_error(mdp: &Mdp, v: &[f64], exact: &[f64]) -> f64 {
    (0..mdp.n_states())
        .filter(|&s| !mdp.is_terminal(s))
        .map(|s| (v[s] - exact[s]).abs())
        .fold(0.0, f64::max)
}

/// Checks a control result: the greedy policy equals value iteration's on every reachable
/// state with a unique optimal action, and Q is within `tol` of Q* on reachable states.
fn assert_control(name: &str, mdp: &Mdp, r: &Control, star: &Solution, tol: f64) {
    let (err, row) = q_error(mdp, &r.q, star);
    let verr = v_error_reachable(mdp, &r.v, &star.v);
    eprintln!("{name}: max |V - V*| = {verr:.4}");
    let (compared, bad) = greedy_mismatches(mdp, &r.greedy, star, 1e-6);
    eprintln!(
        "{name}: {} steps, {} episodes, max |Q - Q*| = {err:.4} (row {row}), {compared} states compared, mismatches {bad:?}",
        r.timesteps,
        r.episodes.returns.len()
    );
    for &s in &bad {
        let learned: Vec<f64> = mdp.rows(s).map(|row| r.q[row]).collect();
        let exact: Vec<f64> = mdp.rows(s).map(|row| star.q[row]).collect();
        eprintln!("  state {s}: learned {learned:.4?}, exact {exact:.4?}");
    }
    assert!(bad.is_empty(), "{name}: greedy differs at {bad:?}");
    assert!(err <= tol, "{name}: max |Q - Q*| = {err} > {tol}");
}

// ---------------------------------------------------------------------------------------
// Policy evaluation on the lecture's 3x4 world
// ---------------------------------------------------------------------------------------

/// TD(0), TD(λ = 0.8) accumulating and replacing, of the uniform random policy on the
/// lecture's 3x4 world (γ = 0.9, exploring starts), 800 000 steps with α = 0.5 / n(s)^0.8:
/// within 0.025 of the exact `V^π` in every state, for 4 seeds (measured on Gymnasium's
/// env streams, seeds 0-5: TD(0) 0.009-0.014, accumulating 0.003-0.014, replacing
/// 0.001-0.013).
#[test]
fn td_evaluation_converges_to_exact_v_pi() {
    let env = common::lecture_grid();
    let mdp = env.mdp();
    let policy = Policy::uniform(mdp);
    let exact = evaluate_exact(mdp, &policy).unwrap();
    let base = TdConfig {
        learning_rate: 0.5,
        learning_rate_schedule: Schedule::Visits { power: 0.8 },
        total_timesteps: 800_000,
        ..TdConfig::default()
    };
    for seed in 0..4 {
        let r0 = td::td_zero(&env, &policy, &base, seed).unwrap();
        let e0 = v_error(mdp, &r0.v, &exact);
        let mut errs = vec![("td(0)", e0)];
        for trace in [Trace::Accumulating, Trace::Replacing] {
            let c = TdConfig {
                lambda: 0.8,
                trace,
                ..base.clone()
            };
            let r = td::td_lambda(&env, &policy, &c, seed).unwrap();
            errs.push((
                if trace == Trace::Accumulating {
                    "td(0.8) accumulating"
                } else {
                    "td(0.8) replacing"
                },
                v_error(mdp, &r.v, &exact),
            ));
        }
        eprintln!("seed {seed}: {errs:?}");
        for (name, e) in errs {
            assert!(e <= 0.025, "{name} seed {seed}: max |V - V^pi| = {e}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// Q-learning against value iteration
// ---------------------------------------------------------------------------------------

/// Q-learning on the lecture's 3x4 world (exploring starts), uniform behaviour (ε = 1, it
/// is off-policy), α = 1 / n(s,a)^0.8, 2 000 000 steps, 4 seeds: greedy = value
/// iteration's on the 9 states with a unique optimal action, max |Q − Q*| ≤ 0.035
/// (measured on seeds 0-5: 0.006-0.020).
#[test]
fn q_learning_lecture_grid() {
    let env = common::lecture_grid();
    let star = solve(env.mdp());
    let c = TdConfig {
        learning_rate: 1.0,
        learning_rate_schedule: Schedule::Visits { power: 0.8 },
        epsilon: 1.0,
        total_timesteps: 2_000_000,
        ..TdConfig::default()
    };
    for seed in 0..4 {
        let r = q_learning(&env, &c, seed).unwrap();
        assert_control("q-learning lecture", env.mdp(), &r, &star, 0.035);
    }
}

/// Q-learning on FrozenLake-v1 4x4 slippery at γ = 0.95 (Gymnasium's 100-step limit),
/// ε = 0.5, α = 1 / n(s,a)^0.8, 1 000 000 steps, 2 seeds: greedy = value iteration's on
/// the 10 states with a unique optimal action, max |Q − Q*| ≤ 0.04 over reachable states
/// (measured 0.027, 0.010).
#[test]
fn q_learning_frozen_lake() {
    let env = MdpEnv::frozen_lake("4x4", true).unwrap();
    let mdp = env.mdp().clone().with_gamma(0.95).unwrap();
    let star = solve(&mdp);
    let c = TdConfig {
        gamma: Some(0.95),
        learning_rate: 1.0,
        learning_rate_schedule: Schedule::Visits { power: 0.8 },
        epsilon: 0.5,
        total_timesteps: 1_000_000,
        max_episode_steps: Some(100),
        ..TdConfig::default()
    };
    for seed in 0..2 {
        let r = q_learning(&env, &c, seed).unwrap();
        assert_control("q-learning frozenlake", &mdp, &r, &star, 0.04);
    }
}

/// Q-learning on Taxi-v3 at γ = 0.95 (Gymnasium's 200-step limit), ε = 0.5, α linear
/// 0.5 → 0 over 2 000 000 steps: greedy = value iteration's on the 240 reachable states
/// with a unique optimal action, max |Q − Q*| ≤ 0.05 over reachable states (measured
/// 0.005 for this seed, at most 0.029 over 5 seeds: `q_learning_taxi_seeds`).
#[test]
fn q_learning_taxi() {
    let env = MdpEnv::taxi().unwrap();
    let mdp = env.mdp().clone().with_gamma(0.95).unwrap();
    let star = solve(&mdp);
    let c = TdConfig {
        gamma: Some(0.95),
        learning_rate: 0.5,
        learning_rate_schedule: Schedule::Linear {
            end: 0.0,
            steps: 2_000_000,
        },
        epsilon: 0.5,
        total_timesteps: 2_000_000,
        max_episode_steps: Some(200),
        ..TdConfig::default()
    };
    let r = q_learning(&env, &c, 0).unwrap();
    assert_control("q-learning taxi", &mdp, &r, &star, 0.05);
}

// ---------------------------------------------------------------------------------------
// SARSA family on the lecture's 3x4 world
// ---------------------------------------------------------------------------------------

/// SARSA, Expected SARSA and n-step SARSA (n = 1, 4) with ε annealed linearly from 0.3 to
/// 0 (GLIE) and α = 1 / n(s,a)^0.8 over 2 000 000 steps, 6 seeds. On-policy control with ε
/// going to 0 can lock into the second-best action of state 8 (next to the pit): measured
/// on seeds 0-5, SARSA and Expected SARSA did so in 2 of 6 (|V − V*| = 0.11 there,
/// 0.038-0.042 otherwise), 4-step SARSA in 1 (0.089; 0.017-0.025 otherwise). So each
/// method must give value iteration's greedy policy on the 9 states with a unique optimal
/// action and max_a Q within 0.06 of V* in at least 4 of the 6 seeds, and be within 0.15
/// of V* in all. (The Q of actions the converged policy stops taking is not learned to Q*.)
#[test]
fn sarsa_family_lecture_grid() {
    let env = common::lecture_grid();
    let mdp = env.mdp();
    let star = solve(mdp);
    let steps = 2_000_000;
    let c = TdConfig {
        learning_rate: 1.0,
        learning_rate_schedule: Schedule::Visits { power: 0.8 },
        epsilon: 0.3,
        epsilon_schedule: Schedule::Linear { end: 0.0, steps },
        total_timesteps: steps,
        ..TdConfig::default()
    };
    let methods: [(&str, &dyn Fn(u64) -> Control); 4] = [
        ("sarsa", &|seed| sarsa(&env, &c, seed).unwrap()),
        ("expected sarsa", &|seed| {
            expected_sarsa(&env, &c, seed).unwrap()
        }),
        ("1-step sarsa", &|seed| {
            n_step_sarsa(&env, &TdConfig { n: 1, ..c.clone() }, seed).unwrap()
        }),
        ("4-step sarsa", &|seed| {
            n_step_sarsa(&env, &TdConfig { n: 4, ..c.clone() }, seed).unwrap()
        }),
    ];
    for (name, run) in methods {
        let mut converged = 0;
        for seed in 0..6 {
            let r = run(seed);
            let verr = v_error_reachable(mdp, &r.v, &star.v);
            let (_, bad) = greedy_mismatches(mdp, &r.greedy, &star, 1e-6);
            eprintln!("{name} seed {seed}: max |V - V*| = {verr:.4}, greedy mismatches {bad:?}");
            assert!(verr <= 0.15, "{name} seed {seed}: max |V - V*| = {verr}");
            converged += usize::from(bad.is_empty() && verr <= 0.06);
        }
        assert!(converged >= 4, "{name}: {converged} of 6 seeds converged");
    }
}

/// n-step SARSA with n = 1 is SARSA, draw for draw.
#[test]
fn one_step_sarsa_is_sarsa() {
    let env = MdpEnv::frozen_lake("4x4", true).unwrap();
    let c = TdConfig {
        n: 1,
        total_timesteps: 20_000,
        max_episode_steps: Some(100),
        ..TdConfig::default()
    };
    assert_eq!(
        sarsa(&env, &c, 5).unwrap(),
        n_step_sarsa(&env, &c, 5).unwrap()
    );
}

// ---------------------------------------------------------------------------------------
// Cliff walking (Sutton & Barto Example 6.6)
// ---------------------------------------------------------------------------------------

/// The cells `(row, col)` visited by the greedy policy from the start, up to 100 steps, on
/// the deterministic CliffWalking model.
fn greedy_path(env: &MdpEnv, r: &Control) -> Vec<(usize, usize)> {
    let mdp = env.mdp();
    let grid = env.grid().unwrap();
    let mut s = (0..mdp.n_states()).find(|&s| mdp.start()[s] > 0.0).unwrap();
    let mut path = vec![grid.coords(s).unwrap()];
    for _ in 0..100 {
        let Some(a) = r.greedy[s] else { break };
        let row = mdp.row(s, a).unwrap();
        s = mdp.successors(row)[0].0;
        path.push(grid.coords(s).unwrap());
        if mdp.is_terminal(s) {
            break;
        }
    }
    path
}

/// S&B's settings: ε = 0.1, α = 0.5, γ = 1, 500 episodes, 10 seeds. In every seed
/// Q-learning's greedy path is the optimal one along the cliff (13 steps, through row 2)
/// and SARSA's never enters row 2 between the start and goal columns; in most seeds it
/// reaches the goal by the safe route. Averaged over the seeds and the last 100 episodes,
/// SARSA's online return is higher than Q-learning's (S&B Figure 6.4: about −25 vs −50).
#[test]
fn cliff_walking_sarsa_safe_q_learning_optimal() {
    let env = MdpEnv::cliff_walking(false).unwrap();
    let c = TdConfig {
        gamma: Some(1.0),
        learning_rate: 0.5,
        epsilon: 0.1,
        total_timesteps: u64::MAX,
        total_episodes: Some(500),
        ..TdConfig::default()
    };
    let seeds = 10;
    let (mut sarsa_mean, mut q_mean) = (0.0, 0.0);
    let mut safe_runs = 0;
    for seed in 0..seeds {
        let rs = sarsa(&env, &c, seed).unwrap();
        let rq = q_learning(&env, &c, seed).unwrap();
        let last = |r: &Control| r.episodes.returns[400..].iter().sum::<f64>() / 100.0;
        let ps = greedy_path(&env, &rs);
        eprintln!(
            "seed {seed}: sarsa greedy path {} steps, q-learning {} steps; last-100 returns sarsa {:.1}, q-learning {:.1}",
            ps.len() - 1,
            greedy_path(&env, &rq).len() - 1,
            last(&rs),
            last(&rq)
        );
        // Never along the cliff (even the runs whose noisy greedy policy loops).
        assert!(
            ps.iter().all(|&(r, c)| r != 2 || !(1..11).contains(&c)),
            "seed {seed}: sarsa path {ps:?}"
        );
        safe_runs += usize::from(is_safe(&ps));
        // Q-learning: the optimal path, 13 steps along row 2 next to the cliff.
        let pq = greedy_path(&env, &rq);
        assert_eq!(pq.len() - 1, 13, "seed {seed}: q-learning path {pq:?}");
        assert!(pq.iter().filter(|&&(r, _)| r == 2).count() >= 10, "{pq:?}");
        sarsa_mean += last(&rs) / seeds as f64;
        q_mean += last(&rq) / seeds as f64;
    }
    eprintln!(
        "{safe_runs} of {seeds} sarsa greedy paths reach the goal safely; mean return of the last 100 episodes: sarsa {sarsa_mean:.1}, q-learning {q_mean:.1}"
    );
    // With α = 0.5 held constant SARSA's Q stays noisy; measured: 8 of 10 greedy paths
    // reach the goal by the safe route, the other 2 loop near the goal (never by the cliff).
    assert!(safe_runs >= 7, "{safe_runs} of {seeds}");
    // Measured: -26.6 vs -52.9 (S&B Figure 6.4: about -25 vs -50).
    assert!(sarsa_mean > q_mean + 10.0);
    assert!((-35.0..-18.0).contains(&sarsa_mean), "{sarsa_mean}");
    assert!((-65.0..-40.0).contains(&q_mean), "{q_mean}");
}

/// A path that reaches the goal (3, 11) without entering row 2 between the start and goal
/// columns (the row next to the cliff).
fn is_safe(path: &[(usize, usize)]) -> bool {
    path.last() == Some(&(3, 11)) && path.iter().all(|&(r, c)| r != 2 || !(1..11).contains(&c))
}

// ---------------------------------------------------------------------------------------
// Longer checks (`cargo test --release -- --ignored`)
// ---------------------------------------------------------------------------------------

/// Q-learning on FrozenLake8x8-v1 (slippery, γ = 0.95, 200-step limit), ε = 0.5,
/// α = 1 / n(s,a)^0.6, 10 000 000 steps: value iteration's greedy policy on all 46 states
/// with a unique optimal action, max |Q − Q*| ≤ 0.08 over reachable states (measured
/// 0.066; with ω = 0.8 the far states stay under-estimated and 3 greedy actions differ,
/// with ω = 0.7 and 20 M steps one does).
#[test]
#[ignore = "long: 10 M steps"]
fn q_learning_frozen_lake_8x8() {
    let env = MdpEnv::frozen_lake("8x8", true).unwrap();
    let mdp = env.mdp().clone().with_gamma(0.95).unwrap();
    let star = solve(&mdp);
    let c = TdConfig {
        gamma: Some(0.95),
        learning_rate: 1.0,
        learning_rate_schedule: Schedule::Visits { power: 0.6 },
        epsilon: 0.5,
        total_timesteps: 10_000_000,
        max_episode_steps: Some(200),
        ..TdConfig::default()
    };
    let r = q_learning(&env, &c, 0).unwrap();
    assert_control("q-learning frozenlake 8x8", &mdp, &r, &star, 0.08);
}

/// Q-learning on Taxi-v3 over 5 seeds (as [`q_learning_taxi`]): measured max |Q − Q*|
/// 0.005, 0.029, 0.006, 0.016, 0.004.
#[test]
#[ignore = "long: 5 x 2 M steps"]
fn q_learning_taxi_seeds() {
    let env = MdpEnv::taxi().unwrap();
    let mdp = env.mdp().clone().with_gamma(0.95).unwrap();
    let star = solve(&mdp);
    let c = TdConfig {
        gamma: Some(0.95),
        learning_rate: 0.5,
        learning_rate_schedule: Schedule::Linear {
            end: 0.0,
            steps: 2_000_000,
        },
        epsilon: 0.5,
        total_timesteps: 2_000_000,
        max_episode_steps: Some(200),
        ..TdConfig::default()
    };
    for seed in 0..5 {
        let r = q_learning(&env, &c, seed).unwrap();
        assert_control("q-learning taxi", &mdp, &r, &star, 0.05);
    }
}
