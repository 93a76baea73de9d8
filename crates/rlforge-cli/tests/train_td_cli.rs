//! `rlforge train <tabular method> <env>` run as the real binary: the printed greedy policy
//! of Q-learning equals the one `rlforge solve` prints for the same model, and bad input
//! exits with code 2.

use std::process::{Command, Output};

fn rlforge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(args)
        .output()
        .expect("running rlforge")
}

fn stdout(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

/// The block of lines after the line `title` up to the next blank line.
fn block(text: &str, title: &str) -> String {
    text.lines()
        .skip_while(|l| *l != title)
        .skip(1)
        .take_while(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("\n")
}

/// On the lecture's 3x4 world every non-terminal state has a unique optimal action, so
/// Q-learning's greedy policy (uniform behaviour, α = 1/n^0.8, 500 000 steps) must print
/// exactly value iteration's.
#[test]
fn q_learning_prints_value_iterations_policy() {
    let trained = stdout(&rlforge(&[
        "train",
        "q_learning",
        "lecture-3x4",
        "--steps",
        "500000",
        "--set",
        "epsilon=1",
        "--set",
        "learning_rate=1",
        "--set",
        "learning_rate_schedule={kind=\"visits\",power=0.8}",
        "--quiet",
    ]));
    let solved = stdout(&rlforge(&["solve", "lecture-3x4"]));
    let policy = block(&trained, "greedy policy");
    assert_eq!(policy.lines().count(), 3, "{trained}");
    assert_eq!(policy, block(&solved, "policy"), "{trained}\n{solved}");
    // The Q table: a header and one line per state.
    assert_eq!(block(&trained, "Q").lines().count(), 1 + 11);
}

#[test]
fn tabular_train_on_toy_text_envs() {
    for (method, env) in [
        ("sarsa", "FrozenLake-v1"),
        ("expected_sarsa", "CliffWalking-v1"),
        ("n_step_sarsa", "Taxi-v3"),
    ] {
        let out = stdout(&rlforge(&[
            "train", method, env, "--steps", "20000", "--quiet",
        ]));
        assert!(out.contains(&format!("{method}: 20000 steps")), "{out}");
        assert!(
            out.lines().any(|l| l.trim_start().starts_with("state")),
            "{out}"
        );
    }
}

#[test]
fn bad_tabular_input_exits_2() {
    for args in [
        &["train", "q_lerning", "FrozenLake-v1"][..],
        &["train", "sarsa", "CartPole-v1"],
        &["train", "sarsa", "Taxi-v3", "--set", "no_such_key=1"],
        &["train", "sarsa", "Taxi-v3", "--set", "epsilon=2"],
    ] {
        let o = rlforge(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!o.stderr.is_empty());
    }
}
