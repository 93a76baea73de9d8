//! Contract tests of `MdpBuilder::build`: every way a model can be invalid gives its own
//! `MdpError` variant, with the state, action and value in the message.

use rlforge_mdp::model::{Problem, Site};
use rlforge_mdp::{MdpBuilder, MdpError, Storage};

/// A valid 3-state, 2-action chain: 0 -> 1 -> 2 (terminal); action 0 stays, action 1 moves.
fn chain() -> MdpBuilder {
    let mut b = MdpBuilder::new(3, 2);
    b.gamma(0.9).terminal(2);
    for s in 0..2 {
        b.transition(s, 0, s, 1.0, 0.0);
        b.transition(s, 1, s + 1, 1.0, 1.0);
    }
    b
}

/// (the `what` of the error, a change that makes the model invalid)
type Case = (&'static str, fn(&mut MdpBuilder));

fn err(b: &MdpBuilder) -> (MdpError, String) {
    let e = b.build().expect_err("the model should be rejected");
    // `build` reports the first of the problems the one validator lists (compared as text:
    // NaN != NaN).
    let problems = format!("{:?}", b.problems());
    assert_eq!(
        format!("{:?}", b.problems().first().map(|p| &p.error)),
        format!("{:?}", Some(&e))
    );
    assert_eq!(
        format!("{:?}", b.build_or_problems().unwrap_err()),
        problems
    );
    let msg = e.to_string();
    (e, msg)
}

fn has_all(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message {msg:?} should contain {p:?}");
    }
}

#[test]
fn the_base_model_is_valid() {
    let m = chain().build().unwrap();
    assert_eq!((m.n_states(), m.n_actions(), m.n_rows()), (3, 2, 4));
}

#[test]
fn row_sum_tolerance_is_1e_9() {
    // 1 + 2e-9 is outside the 1e-9 tolerance.
    let mut b = chain();
    b.transition(0, 1, 0, 0.0, 0.0); // keep the row (0, 1) and add a second entry to it
    let mut bad = MdpBuilder::new(3, 2);
    bad.gamma(0.9).terminal(2);
    bad.transition(0, 0, 0, 1.0, 0.0);
    bad.transition(1, 0, 1, 1.0, 0.0);
    bad.transition(1, 1, 2, 1.0, 0.0);
    bad.transition(0, 1, 1, 0.5, 0.0);
    bad.transition(0, 1, 0, 0.5 + 2e-9, 0.0);
    let want_sum = 0.5 + (0.5 + 2e-9);
    let (e, msg) = err(&bad);
    assert_eq!(
        e,
        MdpError::RowSum {
            state: 0,
            action: 1,
            sum: want_sum,
            tolerance: 1e-9
        }
    );
    has_all(
        &msg,
        &["state 0", "action 1", &want_sum.to_string(), "1e-9"],
    );

    // 1 + 5e-10 is inside it.
    let mut ok = MdpBuilder::new(3, 2);
    ok.gamma(0.9).terminal(2);
    ok.transition(0, 0, 0, 1.0, 0.0);
    ok.transition(1, 0, 1, 1.0, 0.0);
    ok.transition(1, 1, 2, 1.0, 0.0);
    ok.transition(0, 1, 1, 0.5, 0.0);
    ok.transition(0, 1, 0, 0.5 + 5e-10, 0.0);
    assert!(ok.build().is_ok());
    // And the base model with a zero-probability extra entry is still valid.
    assert!(b.build().is_ok());
}

#[test]
fn row_sum_below_one() {
    let mut b = MdpBuilder::new(2, 1);
    b.transition(0, 0, 1, 0.7, 0.0)
        .transition(0, 0, 0, 0.2, 0.0)
        .terminal(1);
    let (e, msg) = err(&b);
    let MdpError::RowSum {
        state, action, sum, ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert_eq!((state, action), (0, 0));
    // The builder sums a row in successor order: 0.2 + 0.7.
    assert_eq!(sum, 0.2 + 0.7);
    has_all(&msg, &["state 0", "action 0", &(0.2f64 + 0.7).to_string()]);
}

#[test]
fn declared_action_without_transitions_is_a_row_summing_to_zero() {
    let mut b = chain();
    b.action(1, 0); // already has transitions: fine
    assert!(b.build().is_ok());
    let mut b = MdpBuilder::new(2, 2);
    b.transition(0, 0, 1, 1.0, 0.0).action(0, 1).terminal(1);
    let (e, msg) = err(&b);
    assert_eq!(
        e,
        MdpError::RowSum {
            state: 0,
            action: 1,
            sum: 0.0,
            tolerance: 1e-9
        }
    );
    has_all(&msg, &["state 0", "action 1", "sum to 0 "]);
}

#[test]
fn negative_probability() {
    let mut b = MdpBuilder::new(3, 2);
    b.terminal(2);
    b.transition(0, 0, 1, 1.1, 0.0)
        .transition(0, 0, 2, -0.1, 0.0);
    b.transition(1, 0, 2, 1.0, 0.0);
    let (e, msg) = err(&b);
    assert_eq!(
        e,
        MdpError::NegativeProbability {
            state: 0,
            action: 0,
            next: 2,
            value: -0.1
        }
    );
    has_all(&msg, &["s'=2", "s=0", "a=0", "-0.1", "negative"]);
}

#[test]
fn non_finite_probability() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut b = chain();
        b.transition(1, 1, 0, bad, 0.0);
        let (e, msg) = err(&b);
        let MdpError::NonFinite {
            what,
            location,
            value,
        } = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!(
            (*what, location.as_str()),
            ("probability", "s=1, a=1, s'=0")
        );
        assert!(value.to_bits() == bad.to_bits(), "{value}");
        has_all(
            &msg,
            &["probability", "s=1, a=1, s'=0", &bad.to_string(), "finite"],
        );
    }
}

#[test]
fn non_finite_reward() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut b = chain();
        b.transition(0, 0, 1, 0.0, bad);
        let (e, msg) = err(&b);
        let MdpError::NonFinite {
            what,
            location,
            value,
        } = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!((*what, location.as_str()), ("reward", "s=0, a=0, s'=1"));
        assert!(value.to_bits() == bad.to_bits());
        has_all(&msg, &["reward", "s=0, a=0, s'=1", &bad.to_string()]);
    }
}

#[test]
fn non_finite_state_action_reward() {
    let mut b = chain();
    b.reward_sa(1, 0, f64::NAN);
    let (e, msg) = err(&b);
    let MdpError::NonFinite {
        what,
        location,
        value,
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!((*what, location.as_str()), ("reward r(s,a)", "s=1, a=0"));
    assert!(value.is_nan());
    has_all(&msg, &["reward r(s,a)", "s=1, a=0", "NaN"]);
}

#[test]
fn state_action_reward_for_unavailable_pair() {
    let mut b = chain();
    b.reward_sa(2, 0, 1.0); // state 2 is terminal: no rows
    let (e, msg) = err(&b);
    let MdpError::BadParameter { name, value, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!((*name, value.as_str()), ("reward r(s,a)", "for s=2, a=0"));
    has_all(&msg, &["s=2", "a=0", "available"]);
}

#[test]
fn gamma_out_of_range() {
    for g in [-0.1, 1.5] {
        let mut b = chain();
        b.gamma(g);
        let (e, msg) = err(&b);
        assert_eq!(e, MdpError::Gamma { value: g });
        has_all(&msg, &[&g.to_string(), "0 <= gamma <= 1"]);
    }
    for g in [0.0, 1.0] {
        let mut b = chain();
        b.gamma(g);
        assert!(b.build().is_ok(), "gamma = {g} is allowed");
    }
    // with_gamma applies the same rule.
    let m = chain().build().unwrap();
    assert_eq!(
        m.clone().with_gamma(1.5).unwrap_err(),
        MdpError::Gamma { value: 1.5 }
    );
}

#[test]
fn non_finite_gamma() {
    for g in [f64::NAN, f64::INFINITY] {
        let mut b = chain();
        b.gamma(g);
        let (e, msg) = err(&b);
        let MdpError::NonFinite { what, value, .. } = &e else {
            panic!("{e:?}")
        };
        assert_eq!(*what, "discount gamma");
        assert_eq!(value.to_bits(), g.to_bits());
        has_all(&msg, &["gamma", &g.to_string()]);
    }
}

#[test]
fn no_states_and_no_actions() {
    let (e, msg) = err(&MdpBuilder::new(0, 2));
    assert_eq!(e, MdpError::NoStates);
    has_all(&msg, &["no states", "at least 1"]);
    let (e, msg) = err(&MdpBuilder::new(2, 0));
    assert_eq!(e, MdpError::NoActions);
    has_all(&msg, &["no actions", "at least 1"]);
}

#[test]
fn too_many_states() {
    // Refused before anything of that size is allocated.
    let n = u32::MAX as usize + 1;
    let (e, msg) = err(&MdpBuilder::new(n, 1));
    let MdpError::BadParameter { name, value, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(*name, "n_states/n_actions");
    assert_eq!(value, &format!("{n}/1"));
    has_all(&msg, &[&n.to_string(), &u32::MAX.to_string()]);
}

#[test]
fn empty_action_set_of_a_non_terminal_state() {
    let mut b = MdpBuilder::new(3, 1);
    b.transition(0, 0, 2, 1.0, 0.0).terminal(2);
    let (e, msg) = err(&b);
    assert_eq!(e, MdpError::EmptyActionSet { state: 1 });
    has_all(&msg, &["state 1", "not terminal", "no actions"]);
}

#[test]
fn state_indices_out_of_range() {
    let cases: [Case; 6] = [
        ("transition state", |b| {
            b.transition(7, 0, 0, 1.0, 0.0);
        }),
        ("transition next state", |b| {
            b.transition(0, 0, 7, 1.0, 0.0);
        }),
        ("terminal", |b| {
            b.terminal(7);
        }),
        ("action declaration", |b| {
            b.action(7, 0);
        }),
        ("reward r(s,a)", |b| {
            b.reward_sa(7, 0, 1.0);
        }),
        ("start state", |b| {
            b.start_state(7);
        }),
    ];
    for (what, add) in cases {
        let mut b = chain();
        add(&mut b);
        let (e, msg) = err(&b);
        assert_eq!(
            e,
            MdpError::StateOutOfRange {
                what,
                state: 7,
                n_states: 3
            },
            "{what}"
        );
        has_all(&msg, &[what, "state 7", "0..3"]);
    }
}

#[test]
fn action_indices_out_of_range() {
    let cases: [Case; 3] = [
        ("transition action", |b| {
            b.transition(0, 5, 0, 1.0, 0.0);
        }),
        ("action declaration", |b| {
            b.action(0, 5);
        }),
        ("reward r(s,a)", |b| {
            b.reward_sa(0, 5, 1.0);
        }),
    ];
    for (what, add) in cases {
        let mut b = chain();
        add(&mut b);
        let (e, msg) = err(&b);
        assert_eq!(
            e,
            MdpError::ActionOutOfRange {
                what,
                action: 5,
                n_actions: 2
            },
            "{what}"
        );
        has_all(&msg, &[what, "action 5", "0..2"]);
    }
}

#[test]
fn transitions_from_a_terminal_state() {
    let mut b = chain();
    b.transition(2, 0, 0, 1.0, 0.0);
    let (e, msg) = err(&b);
    let MdpError::BadParameter {
        name,
        value,
        expected,
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!(*name, "transition");
    assert_eq!(value, "from terminal state 2 (action 0)");
    assert_eq!(expected, "no transitions out of a terminal state");
    has_all(&msg, &["terminal state 2", "action 0"]);
}

#[test]
fn start_distribution_of_the_wrong_length() {
    let mut b = chain();
    b.start(vec![0.5, 0.5]);
    let (e, msg) = err(&b);
    assert_eq!(
        e,
        MdpError::ShapeMismatch {
            what: "start distribution".into(),
            expected: "3".into(),
            found: "2".into()
        }
    );
    has_all(
        &msg,
        &[
            "start distribution",
            "shape mismatch",
            "expected 3",
            "found 2",
        ],
    );
}

#[test]
fn start_distribution_with_a_non_finite_entry() {
    for bad in [f64::NAN, f64::INFINITY] {
        let mut b = chain();
        b.start(vec![0.5, bad, 0.0]);
        let (e, msg) = err(&b);
        let MdpError::NonFinite {
            what,
            location,
            value,
        } = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!(
            (*what, location.as_str()),
            ("start distribution", "index 1")
        );
        assert_eq!(value.to_bits(), bad.to_bits());
        has_all(&msg, &["start distribution", "index 1", &bad.to_string()]);
    }
}

#[test]
fn start_distribution_with_a_negative_entry() {
    let mut b = chain();
    b.start(vec![1.25, -0.25, 0.0]);
    let (e, msg) = err(&b);
    assert_eq!(
        e,
        MdpError::BadDistribution {
            what: "start distribution",
            location: "index 1".into(),
            problem: "probability -0.25 is negative".into(),
        }
    );
    has_all(&msg, &["start distribution", "index 1", "-0.25"]);
}

#[test]
fn start_distribution_not_summing_to_one() {
    let mut b = chain();
    b.start(vec![0.5, 0.25, 0.0]);
    let (e, msg) = err(&b);
    let MdpError::BadDistribution {
        what,
        location,
        problem,
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!(
        (*what, location.as_str()),
        ("start distribution", "all entries")
    );
    assert!(problem.contains("0.75"), "{problem}");
    has_all(&msg, &["start distribution", "sums to 0.75"]);
    // Within tolerance is fine.
    let mut b = chain();
    b.start(vec![0.5, 0.5 + 5e-10, 0.0]);
    assert!(b.build().is_ok());
}

#[test]
fn bad_tolerance() {
    for t in [f64::NAN, -1.0, f64::INFINITY] {
        let mut b = chain();
        b.tolerance(t);
        let (e, msg) = err(&b);
        let MdpError::BadParameter { name, value, .. } = &e else {
            panic!("{e:?}")
        };
        assert_eq!(
            (*name, value.as_str()),
            ("tolerance", t.to_string().as_str())
        );
        has_all(&msg, &["tolerance", &t.to_string()]);
    }
}

#[test]
fn labels_of_the_wrong_length() {
    let m = chain().build().unwrap();
    let e = m.clone().with_state_labels(vec!["a".into()]).unwrap_err();
    assert_eq!(
        e,
        MdpError::ShapeMismatch {
            what: "state_labels".into(),
            expected: "3".into(),
            found: "1".into()
        }
    );
    assert!(e.to_string().contains("state_labels"));
    let e = m.with_action_labels(vec!["x".into(); 3]).unwrap_err();
    assert_eq!(
        e,
        MdpError::ShapeMismatch {
            what: "action_labels".into(),
            expected: "2".into(),
            found: "3".into()
        }
    );
}

#[test]
fn row_checked_names_what_the_state_offers() {
    let mut b = MdpBuilder::new(2, 3);
    b.transition(0, 0, 1, 1.0, 0.0)
        .transition(0, 2, 1, 1.0, 0.0)
        .terminal(1);
    let m = b.build().unwrap();
    let e = m.row_checked(0, 1).unwrap_err();
    assert_eq!(
        e,
        MdpError::ActionNotAvailable {
            state: 0,
            action: 1,
            available: vec![0, 2]
        }
    );
    assert!(
        e.to_string()
            .contains("action 1 is not available in state 0 (available: [0, 2])")
    );
    let e = m.row_checked(5, 0).unwrap_err();
    assert_eq!(
        e,
        MdpError::StateOutOfRange {
            what: "state",
            state: 5,
            n_states: 2
        }
    );
}

#[test]
fn the_same_rules_hold_in_both_storages() {
    for storage in [Storage::Dense, Storage::Sparse] {
        let mut b = chain();
        b.storage(storage);
        b.transition(0, 1, 0, 0.25, 0.0);
        let (e, _) = err(&b);
        assert!(
            matches!(
                e,
                MdpError::RowSum {
                    state: 0,
                    action: 1,
                    ..
                }
            ),
            "{storage:?}: {e:?}"
        );
    }
}

#[test]
fn problems_lists_every_problem_with_its_site() {
    let mut b = MdpBuilder::new(4, 2);
    b.gamma(2.0).terminal(3).terminal(9);
    b.transition(0, 0, 1, 0.5, 0.0); // 0: the row (0, 0) sums to 0.5
    b.transition(1, 0, 2, f64::NAN, 0.0); // 1: NaN, and its row is not summed
    b.transition(1, 1, 2, -0.5, 0.0); // 2: negative, and its row is not summed
    b.transition(1, 1, 0, 1.5, 0.0);
    b.transition(3, 0, 0, 1.0, 0.0); // 4, 5: a row out of a terminal state, reported once
    b.transition(3, 0, 1, 0.0, 0.0);
    b.transition(0, 5, 0, 1.0, 0.0); // 6: no action 5
    b.reward_sa(3, 0, 1.0); // on the terminal row: not reported again
    b.start_state(3); // state 2 has no actions; the start is terminal
    let want = vec![
        (Site::Gamma, MdpError::Gamma { value: 2.0 }),
        (
            Site::Terminal(1),
            MdpError::StateOutOfRange {
                what: "terminal",
                state: 9,
                n_states: 4,
            },
        ),
        (
            Site::Transition(1),
            MdpError::NonFinite {
                what: "probability",
                location: "s=1, a=0, s'=2".into(),
                value: f64::NAN,
            },
        ),
        (
            Site::Transition(2),
            MdpError::NegativeProbability {
                state: 1,
                action: 1,
                next: 2,
                value: -0.5,
            },
        ),
        (
            Site::RowState {
                state: 3,
                action: 0,
            },
            MdpError::BadParameter {
                name: "transition",
                value: "from terminal state 3 (action 0)".into(),
                expected: "no transitions out of a terminal state".into(),
            },
        ),
        (
            Site::Transition(6),
            MdpError::ActionOutOfRange {
                what: "transition action",
                action: 5,
                n_actions: 2,
            },
        ),
        (Site::State(2), MdpError::EmptyActionSet { state: 2 }),
        (
            Site::RowSuccessors {
                state: 0,
                action: 0,
            },
            MdpError::RowSum {
                state: 0,
                action: 0,
                sum: 0.5,
                tolerance: 1e-9,
            },
        ),
        (
            Site::Start,
            MdpError::BadDistribution {
                what: "start state",
                location: "state 3".into(),
                problem: "the start state is terminal".into(),
            },
        ),
    ];
    let got = b.problems();
    let sites: Vec<Site> = got.iter().map(|p| p.site).collect();
    assert_eq!(sites, want.iter().map(|w| w.0).collect::<Vec<_>>());
    for (p, (_, e)) in got.iter().zip(&want) {
        // NaN != NaN: compare the messages, which carry every field.
        assert_eq!(p.error.to_string(), e.to_string(), "{:?}", p.site);
    }
    assert_eq!(b.build().unwrap_err(), MdpError::Gamma { value: 2.0 });
    assert!(chain().problems().is_empty());
}

#[test]
fn every_bad_start_entry_is_listed() {
    let mut b = chain();
    b.start(vec![f64::NAN, -0.5, 0.0]);
    let got: Vec<Problem> = b.problems();
    let msgs: Vec<String> = got.iter().map(|p| p.error.to_string()).collect();
    assert_eq!(
        got.iter().filter(|p| p.site == Site::Start).count(),
        2,
        "{msgs:?}"
    );
    assert!(
        msgs[0].contains("index 0") && msgs[1].contains("index 1"),
        "{msgs:?}"
    );
    // With finite non-negative entries: the sum, and each terminal state given mass.
    let mut b = chain();
    b.start(vec![0.5, 0.0, 0.25]);
    let msgs: Vec<String> = b.problems().iter().map(|p| p.error.to_string()).collect();
    assert_eq!(msgs.len(), 2, "{msgs:?}");
    assert!(msgs[0].contains("sums to 0.75"), "{msgs:?}");
    assert!(
        msgs[1].contains("state 2") && msgs[1].contains("terminal"),
        "{msgs:?}"
    );
}
