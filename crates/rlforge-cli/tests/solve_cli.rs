//! Runs the real `rlforge` binary: `solve`, `mdp check|convert` and `chain` on good input
//! (checked against the library and published values) and on more than twenty bad inputs,
//! each of which must give a clear message and exit code 2, never a panic.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rlforge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("the rlforge binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> common::Scratch {
    common::scratch("rlforge-cli", name)
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// Asserts exit code 2, no panic or backtrace, and that stderr mentions every `needle`.
#[track_caller]
fn assert_bad(args: &[&str], needles: &[&str]) {
    let o = rlforge(args);
    let err = stderr(&o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "args {args:?}\nstdout: {}\nstderr: {err}",
        stdout(&o)
    );
    assert!(!err.contains("panicked"), "panic for {args:?}: {err}");
    assert!(
        !err.contains("stack backtrace"),
        "backtrace for {args:?}: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "stderr for {args:?} lacks {n:?}:\n{err}");
    }
}

const WALK: &str = r#"
format = "rlforge-mdp/1"
gamma = 0.9
states = ["start", "middle", "goal"]
actions = ["left", "right"]
terminal = ["goal"]
start_state = "start"

[[transition]]
s = "start"
a = "left"
to = "start"
reward = -0.04

[[transition]]
s = "start"
a = "right"
next = [["middle", 0.8], ["start", 0.2]]
reward = -0.04

[[transition]]
s = "middle"
a = "left"
to = "start"
reward = -0.04

[[transition]]
s = "middle"
a = "right"
next = [["goal", 1.0, 1.0]]
reward = -0.04
"#;

// ---------------------------------------------------------------------------------------------
// Good input, checked against ground truth
// ---------------------------------------------------------------------------------------------

#[test]
fn solve_russell_norvig_prints_published_utilities_and_policy() {
    for algo in ["vi", "gs", "pi", "mpi"] {
        let o = rlforge(&["solve", "russell-norvig-4x3", "--algo", algo]);
        assert!(o.status.success(), "{}", stderr(&o));
        let out = stdout(&o);
        // Russell & Norvig, AIMA 3rd ed., Fig. 17.3.
        for u in [
            "0.812", "0.868", "0.918", "0.762", "0.660", "0.705", "0.655", "0.611", "0.388",
        ] {
            assert!(out.contains(u), "{algo}: missing utility {u} in\n{out}");
        }
        // Fig. 17.2(a): the bottom row goes up at (1,1) then left along the bottom.
        assert!(
            out.contains("↑  ←  ←  ←"),
            "{algo}: policy row missing in\n{out}"
        );
    }
}

#[test]
fn solve_json_agrees_with_the_library() {
    let o = rlforge(&["solve", "lecture-3x4", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let world = rlforge_mdp::grid::preset("lecture-3x4").unwrap();
    let mdp = world.to_mdp().unwrap();
    let sol = rlforge_mdp::solve::value_iteration(&mdp, &Default::default()).unwrap();
    let v: Vec<f64> = j["v"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(v, sol.v, "CLI and library values differ");
    // The printed advantages of the greedy action are 0 and the others are <= 0.
    let adv = j["advantage"].as_array().unwrap();
    for (s, row) in adv.iter().enumerate() {
        let Some(a) = sol.policy[s] else { continue };
        assert!(row[a].as_f64().unwrap().abs() < 1e-6);
        for x in row.as_array().unwrap().iter().filter_map(|x| x.as_f64()) {
            assert!(x <= 1e-6, "state {s}: positive advantage {x}");
        }
    }
}

#[test]
fn solve_eval_uniform_and_finite_horizon_and_plot() {
    let o = rlforge(&[
        "solve",
        "frozenlake-4x4-slippery",
        "--algo",
        "eval",
        "--policy",
        "uniform",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("policy evaluation of policy uniform"));

    let o = rlforge(&["solve", "russell-norvig-4x3", "--horizon", "3", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["v"].as_array().unwrap().len(), 4, "V_0..V_3");

    let dir = scratch("plot");
    let png = dir.join("v.png");
    let o = rlforge(&["solve", "lecture-3x4", "--plot", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn solve_a_toml_file_and_convert_round_trip() {
    let dir = scratch("convert");
    let walk = write(&dir, "walk.toml", WALK);
    let o = rlforge(&["solve", &walk]);
    assert!(o.status.success(), "{}", stderr(&o));
    // middle: right gives -0.04 + 1 = 0.96 at once; start: V = -0.04 + 0.9 (0.8 V_m + 0.2 V_s)
    // => V_s = (-0.04 + 0.72 * 0.96) / (1 - 0.18).
    let vs = (-0.04 + 0.72 * 0.96) / (1.0 - 0.18);
    assert!(stdout(&o).contains(&format!("{vs:.3}")), "{}", stdout(&o));

    let json = dir.join("walk.json");
    let o = rlforge(&["mdp", "convert", &walk, json.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = rlforge_mdp::io::read_mdp(&walk).unwrap();
    let b = rlforge_mdp::io::read_mdp(&json).unwrap();
    assert_eq!(a, b);
    let o = rlforge(&["mdp", "check", json.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("ok"));
}

#[test]
fn convert_gymnasium_and_pymdptoolbox_layouts() {
    let dir = scratch("import");
    let data = repo().join("tests/data/mdp");
    let out = dir.join("fl.json");
    let o = rlforge(&[
        "mdp",
        "convert",
        data.join("frozenlake4x4.json").to_str().unwrap(),
        out.to_str().unwrap(),
        "--from",
        "gymnasium",
        "--gamma",
        "0.99",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(rlforge_mdp::io::read_mdp(&out).unwrap().n_states() >= 16);

    let out = dir.join("forest.toml");
    let o = rlforge(&[
        "mdp",
        "convert",
        data.join("forest_P.npy").to_str().unwrap(),
        out.to_str().unwrap(),
        "--from",
        "pymdptoolbox",
        "--rewards",
        data.join("forest_R.npy").to_str().unwrap(),
        "--gamma",
        "0.9",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn chain_distribution_sums_to_one_and_matches_the_library() {
    let o = rlforge(&[
        "chain",
        "lecture-3x4",
        "--policy",
        "uniform",
        "--steps",
        "5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mu: Vec<f64> = j["distribution"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!((mu.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let mdp = rlforge_mdp::grid::preset("lecture-3x4")
        .unwrap()
        .to_mdp()
        .unwrap();
    let chain =
        rlforge_mdp::chain::MarkovChain::from_policy(&mdp, &rlforge_mdp::Policy::uniform(&mdp))
            .unwrap();
    assert_eq!(mu, chain.propagate(mdp.start(), 5).unwrap());

    let o = rlforge(&[
        "chain",
        "russell-norvig-4x3",
        "--policy",
        "optimal",
        "--steps",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn closed_pipe_is_not_an_error() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(["solve", "frozenlake-8x8-slippery", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away at once
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success() || out.status.code() == Some(0),
        "{:?}",
        out.status
    );
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}

// ---------------------------------------------------------------------------------------------
// Bad input: a clear message and exit code 2
// ---------------------------------------------------------------------------------------------

#[test]
fn bad_targets_and_flags() {
    assert_bad(
        &["solve", "no-such-preset"],
        &["no-such-preset", "neither a preset", "lecture-3x4"],
    );
    assert_bad(
        &["solve", "/nonexistent/model.json"],
        &["neither a preset nor an existing file"],
    );
    assert_bad(&["solve", "lecture-3x4", "--algo", "bogus"], &["bogus"]);
    assert_bad(
        &["solve", "lecture-3x4", "--gamma", "1.5"],
        &["gamma", "1.5"],
    );
    assert_bad(
        &["solve", "lecture-3x4", "--gamma=-0.1"],
        &["gamma", "-0.1"],
    );
    assert_bad(
        &["solve", "lecture-3x4", "--gamma", "NaN"],
        &["gamma", "NaN"],
    );
    assert_bad(
        &["solve", "lecture-3x4", "--epsilon", "0"],
        &["epsilon", "0"],
    );
    assert_bad(&["solve", "lecture-3x4", "--epsilon=-1e-3"], &["epsilon"]);
    assert_bad(&["solve", "lecture-3x4", "--epsilon", "abc"], &["abc"]);
    assert_bad(
        &["solve", "lecture-3x4", "--state", "999"],
        &["999", "out of range"],
    );
    assert_bad(&["solve", "lecture-3x4", "--state", "(9,9)"], &["(9,9)"]);
    assert_bad(
        &["solve", "lecture-3x4", "--policy", "uniform"],
        &["--policy", "--algo eval"],
    );
    assert_bad(
        &["solve", "lecture-3x4", "--horizon", "3", "--algo", "pi"],
        &["--horizon"],
    );
    assert_bad(
        &["solve", "lecture-3x4", "--threads", "100000"],
        &["threads", "100000"],
    );
    assert_bad(&["chain", "lecture-3x4", "--steps", "many"], &["many"]);
}

#[test]
fn bad_model_files() {
    let dir = scratch("badfiles");
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "syntax.json",
            "{ \"format\": \"rlforge-mdp/1\", ".into(),
            vec!["syntax.json", "line"],
        ),
        (
            "syntax.toml",
            "format = \"rlforge-mdp/1\"\ngamma = = 0.9\n".into(),
            vec!["syntax.toml", "line"],
        ),
        (
            "rowsum.toml",
            WALK.replace("[\"start\", 0.2]", "[\"start\", 0.3]"),
            vec!["sum", "1.1", "state 0", "action 1", "line"],
        ),
        (
            "negative.toml",
            WALK.replace(
                "[[\"middle\", 0.8], [\"start\", 0.2]]",
                "[[\"middle\", 1.2], [\"start\", -0.2]]",
            ),
            vec!["-0.2", "negative"],
        ),
        (
            "nan.toml",
            WALK.replace("reward = -0.04", "reward = nan"),
            vec!["NaN"],
        ),
        (
            "gamma.toml",
            WALK.replace("gamma = 0.9", "gamma = 1.5"),
            vec!["gamma", "1.5"],
        ),
        (
            "unknown_field.toml",
            WALK.replace("gamma = 0.9", "gamma = 0.9\nterminals = [2]"),
            vec!["terminals"],
        ),
        (
            "bad_state.toml",
            WALK.replace("to = \"start\"\nreward", "to = \"nowhere\"\nreward"),
            vec!["nowhere"],
        ),
        (
            "bad_action.toml",
            WALK.replacen("a = \"left\"", "a = \"jump\"", 1),
            vec!["jump"],
        ),
        (
            "index.toml",
            WALK.replacen("to = \"start\"", "to = 7", 1),
            vec!["7"],
        ),
        (
            "format.toml",
            WALK.replace("rlforge-mdp/1", "rlforge-mdp/9"),
            vec!["rlforge-mdp/9"],
        ),
        ("model.yaml", "gamma: 0.9".into(), vec!["yaml"]),
    ];
    for (name, text, needles) in &cases {
        let path = write(&dir, name, text);
        assert_bad(&["solve", &path], needles);
    }
}

#[test]
fn bad_grid_maps() {
    let dir = scratch("badmaps");
    let good = "name = t\ngamma = 0.9\nstep_reward = -0.01\nslip = none\nterminal = G:+1\n---\nS . G\n. # .\n";
    let path = write(&dir, "good.map", good);
    let o = rlforge(&["solve", &path]);
    assert!(
        o.status.success(),
        "the base map must be valid: {}",
        stderr(&o)
    );
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "ragged.map",
            good.replace(". # .\n", ". #\n"),
            vec!["ragged.map"],
        ),
        ("symbol.map", good.replace(". # .", ". ? ."), vec!["?"]),
        ("nostart.map", good.replace("S . G", ". . G"), vec!["start"]),
        (
            "slip.map",
            good.replace("slip = none", "slip = random 1.7"),
            vec!["1.7"],
        ),
        (
            "gamma.map",
            good.replace("gamma = 0.9", "gamma = two"),
            vec!["two"],
        ),
    ];
    for (name, text, needles) in &cases {
        let path = write(&dir, name, text);
        assert_bad(&["solve", &path], needles);
    }
}

#[test]
fn bad_policies_and_non_terminating_evaluation() {
    let dir = scratch("badpolicy");
    let short = write(&dir, "short.json", r#"{"actions": [0, 1]}"#);
    assert_bad(
        &["solve", "lecture-3x4", "--algo", "eval", "--policy", &short],
        &["policy", "2"],
    );
    let bad_name = write(&dir, "name.json", r#"{"actions": ["fly"]}"#);
    assert_bad(
        &[
            "solve",
            "lecture-3x4",
            "--algo",
            "eval",
            "--policy",
            &bad_name,
        ],
        &["fly"],
    );
    assert_bad(
        &[
            "solve",
            "lecture-3x4",
            "--algo",
            "eval",
            "--policy",
            "/nonexistent/p.json",
        ],
        &["/nonexistent/p.json"],
    );
    // gamma = 1 with "always left" in the walk never reaches the goal: an error, not a hang.
    let walk = write(
        &dir,
        "walk.toml",
        &WALK.replace("gamma = 0.9", "gamma = 1.0"),
    );
    let left = write(
        &dir,
        "left.json",
        r#"{"actions": ["left", "left", "left"]}"#,
    );
    assert_bad(
        &["solve", &walk, "--algo", "eval", "--policy", &left],
        &["terminal", "state"],
    );
    // --plot draws grid worlds only.
    let png = dir.join("x.png");
    assert_bad(
        &["solve", &walk, "--plot", png.to_str().unwrap()],
        &["grid"],
    );
}

#[test]
fn mdp_check_lists_every_problem() {
    let dir = scratch("check");
    let text = WALK
        .replace("[\"start\", 0.2]", "[\"start\", 0.3]")
        .replace(
            "to = \"start\"\nreward = -0.04\n\n[[transition]]\ns = \"middle\"",
            "to = \"start\"\nreward = nan\n\n[[transition]]\ns = \"middle\"",
        );
    let path = write(&dir, "two.toml", &text);
    let o = rlforge(&["mdp", "check", &path]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("2 problem"), "{err}");
    assert!(!err.contains("panicked"));
    assert_bad(
        &[
            "mdp",
            "convert",
            &path,
            "/tmp/x.json",
            "--from",
            "gymnasium",
        ],
        &["--gamma"],
    );
}
