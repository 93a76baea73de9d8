//! Contract tests of POMDP beliefs: exact Bayes updates on the Tiger problem checked by hand,
//! beliefs that stay distributions, the law of total probability, simulation calibration.

use proptest::prelude::*;
use rlforge_core::Rng;
use rlforge_mdp::pomdp::{
    self, BeliefSimulator, HEAR_LEFT, HEAR_RIGHT, LISTEN, OPEN_LEFT, OPEN_RIGHT, Pomdp, TIGER_LEFT,
    TIGER_RIGHT,
};
use rlforge_mdp::{MdpBuilder, MdpError};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn listening_once_and_hearing_left_gives_085() {
    let t = pomdp::tiger();
    // b'(L) ∝ O(hear-left | L, listen) Σ_s P(L | s, listen) b(s) = 0.85 · (1 · 0.5) = 0.425,
    // b'(R) ∝ 0.15 · 0.5 = 0.075; normalising by 0.425 + 0.075 = 0.5 gives (0.85, 0.15).
    let b = t.belief_update(&[0.5, 0.5], LISTEN, HEAR_LEFT).unwrap();
    assert!(
        close(b[TIGER_LEFT], 0.85) && close(b[TIGER_RIGHT], 0.15),
        "{b:?}"
    );
    // And P(hear-left | uniform, listen) = 0.5.
    let po = t.observation_distribution(&[0.5, 0.5], LISTEN).unwrap();
    assert!(close(po[HEAR_LEFT], 0.5) && close(po[HEAR_RIGHT], 0.5));
}

#[test]
fn two_hear_lefts_give_the_squared_odds() {
    let t = pomdp::tiger();
    let b1 = t
        .belief_update(&t.initial_belief(), LISTEN, HEAR_LEFT)
        .unwrap();
    let b2 = t.belief_update(&b1, LISTEN, HEAR_LEFT).unwrap();
    // From (0.85, 0.15): 0.85 · 0.85 / (0.85 · 0.85 + 0.15 · 0.15) = 0.7225 / 0.745 ≈ 0.9698.
    let want = 0.85f64.powi(2) / (0.85f64.powi(2) + 0.15f64.powi(2));
    assert!(close(b2[TIGER_LEFT], want), "{b2:?}");
    assert!((b2[TIGER_LEFT] - 0.9698).abs() < 5e-5);
    assert!(close(b2[TIGER_LEFT] + b2[TIGER_RIGHT], 1.0));
}

#[test]
fn hearing_left_then_right_returns_to_uniform() {
    let t = pomdp::tiger();
    let b1 = t.belief_update(&[0.5, 0.5], LISTEN, HEAR_LEFT).unwrap();
    let b2 = t.belief_update(&b1, LISTEN, HEAR_RIGHT).unwrap();
    // 0.85 · 0.15 / (0.85 · 0.15 + 0.15 · 0.85) = 1/2.
    assert!(close(b2[0], 0.5) && close(b2[1], 0.5), "{b2:?}");
}

#[test]
fn opening_a_door_resets_to_uniform() {
    let t = pomdp::tiger();
    for b in [[0.97, 0.03], [0.2, 0.8], [1.0, 0.0]] {
        for a in [OPEN_LEFT, OPEN_RIGHT] {
            for o in [HEAR_LEFT, HEAR_RIGHT] {
                let b2 = t.belief_update(&b, a, o).unwrap();
                assert!(
                    close(b2[0], 0.5) && close(b2[1], 0.5),
                    "{b:?} {a} {o}: {b2:?}"
                );
            }
        }
    }
}

#[test]
fn expected_rewards_of_beliefs() {
    let t = pomdp::tiger();
    // Opening left at uniform: 0.5 · (-100) + 0.5 · 10 = -45.
    assert!(close(
        t.expected_reward(&[0.5, 0.5], OPEN_LEFT).unwrap(),
        -45.0
    ));
    assert!(close(
        t.expected_reward(&[0.9, 0.1], OPEN_RIGHT).unwrap(),
        0.9 * 10.0 - 0.1 * 100.0
    ));
    assert!(close(t.expected_reward(&[0.3, 0.7], LISTEN).unwrap(), -1.0));
}

/// A 3-state POMDP with a perfect sensor on state 0 and terminal state 2.
fn sensor() -> Pomdp {
    let mut b = MdpBuilder::new(3, 2);
    b.gamma(0.9).terminal(2);
    for s in 0..2 {
        b.transition(s, 0, s, 1.0, 0.0); // stay
        b.transition(s, 1, 1 - s, 0.5, 0.0)
            .transition(s, 1, 2, 0.5, 1.0); // flip or finish
    }
    let m = b.build().unwrap();
    // O(o | s', a): observation 0 exactly when s' = 0; state 2 gives observation 1.
    Pomdp::from_fn(
        m,
        2,
        |_, s2, o| if (s2 == 0) == (o == 0) { 1.0 } else { 0.0 },
    )
    .unwrap()
    .with_observation_labels(vec!["zero".into(), "other".into()])
    .unwrap()
}

#[test]
fn an_impossible_observation_is_a_clear_error() {
    let p = sensor();
    let e = p.belief_update(&[1.0, 0.0, 0.0], 0, 1).unwrap_err();
    let MdpError::BadDistribution {
        what,
        location,
        problem,
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!(*what, "belief update");
    assert_eq!(location, "action 0 (0), observation 1 (other)");
    assert!(problem.contains("probability 0"), "{problem}");
    assert!(e.to_string().contains("observation 1 (other)"));
}

#[test]
fn beliefs_and_actions_are_checked() {
    let p = sensor();
    assert!(matches!(
        p.belief_update(&[1.0, 0.0], 0, 0),
        Err(MdpError::ShapeMismatch { .. })
    ));
    assert!(matches!(
        p.belief_update(&[0.7, 0.2, 0.0], 0, 0),
        Err(MdpError::BadDistribution { .. })
    ));
    assert!(matches!(
        p.belief_update(&[0.5, 0.5, 0.0], 5, 0),
        Err(MdpError::ActionOutOfRange { action: 5, .. })
    ));
    assert!(matches!(
        p.belief_update(&[0.5, 0.5, 0.0], 0, 2),
        Err(MdpError::BadParameter {
            name: "observation",
            ..
        })
    ));
    // The terminal state offers no action: a belief on it cannot act.
    let e = p.belief_update(&[0.5, 0.0, 0.5], 0, 0).unwrap_err();
    assert_eq!(
        e,
        MdpError::ActionNotAvailable {
            state: 2,
            action: 0,
            available: vec![]
        }
    );
}

#[test]
fn observation_models_are_validated() {
    let m = pomdp::tiger().mdp().clone();
    let e = Pomdp::new(m.clone(), 2, vec![0.5; 11]).unwrap_err();
    assert!(
        matches!(&e, MdpError::ShapeMismatch { what, .. } if what.contains("O(o|s',a)")),
        "{e}"
    );
    let e = Pomdp::from_fn(m.clone(), 2, |a, s2, o| {
        if (a, s2, o) == (1, 1, 0) { 0.6 } else { 0.5 }
    })
    .unwrap_err();
    let MdpError::BadDistribution {
        location, problem, ..
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!(location, "O(. | s'=1, a=1)");
    assert!(problem.contains("1.1"), "{problem}");
    let e = Pomdp::from_fn(m.clone(), 2, |a, s2, o| match (a, s2, o) {
        (2, 0, 0) => 1.5,
        (2, 0, 1) => -0.5,
        _ => 0.5,
    })
    .unwrap_err();
    assert!(
        matches!(&e, MdpError::BadDistribution { location, .. } if location == "O(o=1 | s'=0, a=2)"),
        "{e}"
    );
    let e =
        Pomdp::from_fn(m.clone(), 2, |_, _, o| if o == 0 { f64::NAN } else { 0.5 }).unwrap_err();
    assert!(
        matches!(&e, MdpError::NonFinite { location, .. } if location == "O(o=0 | s'=0, a=0)"),
        "{e}"
    );
    assert!(matches!(
        Pomdp::new(m.clone(), 0, vec![]),
        Err(MdpError::BadParameter {
            name: "n_observations",
            ..
        })
    ));
    let t = Pomdp::from_fn(m, 2, |_, _, _| 0.5).unwrap();
    assert!(matches!(
        t.with_observation_labels(vec!["x".into()]),
        Err(MdpError::ShapeMismatch { .. })
    ));
}

#[test]
fn simulation_is_deterministic_and_calibrated() {
    let t = pomdp::tiger();
    let listen = |_: &[f64]| LISTEN;
    let a = pomdp::simulate(&t, listen, 50, 7).unwrap();
    let b = pomdp::simulate(&t, listen, 50, 7).unwrap();
    assert_eq!(a, b, "same seed, same trajectory");
    assert_ne!(a, pomdp::simulate(&t, listen, 50, 8).unwrap());
    assert_eq!(a.len(), 50);
    // Calibration: after one "hear-left" from uniform the belief says 0.85 for tiger-left;
    // over many episodes the tiger is on the left in that fraction of them.
    let mut rng = Rng::seed_from_u64(2024);
    let (mut heard_left, mut tiger_left) = (0u32, 0u32);
    let n = 20_000;
    for _ in 0..n {
        let mut sim = BeliefSimulator::new(&t, &mut rng);
        let step = sim.step(LISTEN, &mut rng).unwrap();
        assert_eq!(
            step.state, step.next_state,
            "listening does not move the tiger"
        );
        assert_eq!(step.reward, -1.0);
        if step.observation == HEAR_LEFT {
            assert!(close(step.belief[TIGER_LEFT], 0.85));
            heard_left += 1;
            tiger_left += u32::from(step.next_state == TIGER_LEFT);
        }
    }
    let frac = f64::from(tiger_left) / f64::from(heard_left);
    let sd = (0.85f64 * 0.15 / f64::from(heard_left)).sqrt();
    assert!((frac - 0.85).abs() < 4.0 * sd, "{frac} over {heard_left}");
    let p_left = f64::from(heard_left) / f64::from(n);
    assert!(
        (p_left - 0.5).abs() < 4.0 * (0.25f64 / f64::from(n)).sqrt(),
        "{p_left}"
    );
}

#[test]
fn simulation_stops_at_terminal_states() {
    let p = sensor();
    let steps = pomdp::simulate(&p, |_| 1, 1000, 3).unwrap();
    let last = steps.last().unwrap();
    assert!(last.terminated && last.next_state == 2 && last.reward == 1.0);
    assert!(steps[..steps.len() - 1].iter().all(|s| !s.terminated));
    // The belief tracks the truth exactly here: observation 0 iff the state is 0.
    for s in &steps[..steps.len() - 1] {
        assert!(close(s.belief[s.next_state], 1.0), "{s:?}");
    }
    assert!(close(last.belief[2], 1.0), "the agent sees the episode end");
    // Without seeing termination, the belief keeps mass on the terminal state.
    let plain = p.belief_update(&[0.0, 1.0, 0.0], 1, 1).unwrap();
    assert!(close(plain[1], 0.0) && close(plain[2], 1.0), "{plain:?}");
    let plain = p.belief_update(&[0.5, 0.5, 0.0], 1, 1).unwrap();
    assert!(
        close(plain[1], 1.0 / 3.0) && close(plain[2], 2.0 / 3.0),
        "{plain:?}"
    );
    let seen = p
        .belief_update_observing_termination(&[0.5, 0.5, 0.0], 1, 1, false)
        .unwrap();
    assert!(close(seen[1], 1.0), "{seen:?}");
    let e = p
        .belief_update_observing_termination(&[1.0, 0.0, 0.0], 0, 0, true)
        .unwrap_err();
    assert!(
        matches!(&e, MdpError::BadDistribution { location, .. } if location.ends_with("terminated = true")),
        "{e}"
    );
    let mut rng = Rng::seed_from_u64(1);
    let mut sim = BeliefSimulator::with_state(&p, 2, vec![0.0, 0.0, 1.0]).unwrap();
    assert!(sim.is_terminal());
    assert!(matches!(
        sim.step(0, &mut rng),
        Err(MdpError::ActionNotAvailable { state: 2, .. })
    ));
    assert!(BeliefSimulator::with_state(&p, 3, vec![1.0, 0.0, 0.0]).is_err());
}

/// A random POMDP: 2-4 states, 1-3 actions, 1-3 observations, dense random tables.
fn random_pomdp(seed: u64) -> Pomdp {
    let mut rng = Rng::seed_from_u64(seed);
    let (ns, na, no) = (2 + rng.index(3), 1 + rng.index(3), 1 + rng.index(3));
    let mut b = MdpBuilder::new(ns, na);
    b.gamma(0.9);
    for s in 0..ns {
        for a in 0..na {
            let w: Vec<f64> = (0..ns).map(|_| rng.uniform() + 1e-3).collect();
            let t: f64 = w.iter().sum();
            for (s2, wi) in w.iter().enumerate() {
                b.transition(s, a, s2, wi / t, rng.uniform_range(-1.0, 1.0));
            }
        }
    }
    let mut obs = Vec::new();
    for _ in 0..na * ns {
        let w: Vec<f64> = (0..no)
            .map(|_| {
                if rng.bernoulli(0.2) {
                    0.0
                } else {
                    rng.uniform() + 1e-3
                }
            })
            .collect();
        let t: f64 = w.iter().sum();
        if t == 0.0 {
            obs.extend((0..no).map(|o| if o == 0 { 1.0 } else { 0.0 }));
        } else {
            obs.extend(w.iter().map(|x| x / t));
        }
    }
    Pomdp::new(b.build().unwrap(), no, obs).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Σ_o P(o | b, a) b'_o = predicted distribution (the law of total probability), and
    /// every posterior is a distribution.
    #[test]
    fn prop_posteriors_average_to_the_prediction(seed in any::<u64>(), steps in 1usize..6) {
        let p = random_pomdp(seed);
        let mut rng = Rng::seed_from_u64(seed ^ 0x5eed);
        let mut b = p.initial_belief();
        for _ in 0..steps {
            let a = rng.index(p.mdp().n_actions());
            let pred = p.predict(&b, a).unwrap();
            let po = p.observation_distribution(&b, a).unwrap();
            prop_assert!((po.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let mut mix = vec![0.0; pred.len()];
            for (o, &q) in po.iter().enumerate() {
                match p.belief_update(&b, a, o) {
                    Ok(post) => {
                        prop_assert!(q > 0.0);
                        prop_assert!(post.iter().all(|&x| (0.0..=1.0 + 1e-12).contains(&x)));
                        prop_assert!((post.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                        for (m, x) in mix.iter_mut().zip(&post) {
                            *m += q * x;
                        }
                    }
                    Err(MdpError::BadDistribution { what: "belief update", .. }) => prop_assert_eq!(q, 0.0),
                    Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
                }
            }
            for (m, x) in mix.iter().zip(&pred) {
                prop_assert!((m - x).abs() < 1e-12, "{} vs {}", m, x);
            }
            // Move on with an observation drawn from P(o | b, a).
            let o = rng.categorical(&po);
            b = p.belief_update(&b, a, o).unwrap();
        }
    }

    /// Tiger beliefs stay distributions along any listen/open sequence.
    #[test]
    fn prop_tiger_beliefs_stay_distributions(seq in proptest::collection::vec((0usize..3, 0usize..2), 1..40)) {
        let t = pomdp::tiger();
        let mut b = t.initial_belief();
        for (a, o) in seq {
            b = t.belief_update(&b, a, o).unwrap();
            prop_assert!(b.iter().all(|&x| (0.0..=1.0).contains(&x)));
            prop_assert!((b[0] + b[1] - 1.0).abs() < 1e-12);
        }
    }
}
