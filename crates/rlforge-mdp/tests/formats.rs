//! Contract tests of the file formats: the `rlforge-mdp/1` JSON/TOML schema, pymdptoolbox
//! arrays (.npy and nested JSON), and Gymnasium toy-text tables.
//!
//! Reference data in tests/data/mdp/: the Gymnasium exports come from
//! scripts/export_gymnasium_toytext.py (Gymnasium 1.4.0); the pymdptoolbox arrays, values
//! and .npy samples from tests/data/mdp/make_pymdptoolbox_reference.py (pymdptoolbox 4.0b3,
//! numpy 2.4).

use proptest::prelude::*;
use rlforge_core::Rng;
use rlforge_mdp::import::{
    self, GymTransition, GymnasiumTable, NpyDtype, RewardArray, from_gymnasium,
    parse_gymnasium_json, read_npy,
};
use rlforge_mdp::io::{self, Format};
use rlforge_mdp::{Mdp, MdpBuilder, MdpError, Storage};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/mdp")
        .join(name)
}

fn json(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(data(name)).unwrap()).unwrap()
}

/// A storage-independent form: successor lists rebuilt from the kernel, rewards recomputed.
fn canonical(m: &Mdp) -> Mdp {
    m.to_storage(Storage::Sparse).unwrap()
}

fn storage_of(m: &Mdp) -> Storage {
    if m.is_dense() {
        Storage::Dense
    } else {
        Storage::Sparse
    }
}

/// Optimal values by value iteration to a 1e-13 sup-norm change (test-local: the solvers
/// live in another module and are tested there).
fn value_iteration(m: &Mdp) -> Vec<f64> {
    let mut v = vec![0.0; m.n_states()];
    for _ in 0..1_000_000 {
        let mut delta: f64 = 0.0;
        let mut next = v.clone();
        for s in 0..m.n_states() {
            if m.is_terminal(s) {
                continue;
            }
            let best = m
                .rows(s)
                .map(|row| m.q(row, &v))
                .fold(f64::NEG_INFINITY, f64::max);
            delta = delta.max((best - v[s]).abs());
            next[s] = best;
        }
        v = next;
        if delta < 1e-13 {
            return v;
        }
    }
    panic!("value iteration did not converge");
}

/// Values of a deterministic policy by iterating its Bellman equation to 1e-13.
fn evaluate(m: &Mdp, actions: &[usize]) -> Vec<f64> {
    let mut v = vec![0.0; m.n_states()];
    for _ in 0..1_000_000 {
        let mut delta: f64 = 0.0;
        let mut next = v.clone();
        for s in 0..m.n_states() {
            if !m.is_terminal(s) {
                next[s] = m.q(m.row(s, actions[s]).unwrap(), &v);
                delta = delta.max((next[s] - v[s]).abs());
            }
        }
        v = next;
        if delta < 1e-13 {
            return v;
        }
    }
    panic!("policy evaluation did not converge");
}

/// A fresh, empty directory for one test.
fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rlforge-mdp-formats-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Successors of every row merged by (s', reward bits): the multiset a model samples from.
fn merged_rows(m: &Mdp) -> BTreeMap<(usize, usize), BTreeMap<(usize, u64), f64>> {
    let mut out = BTreeMap::new();
    for s in 0..m.n_states() {
        for row in m.rows(s) {
            let e: &mut BTreeMap<(usize, u64), f64> =
                out.entry((s, m.row_action(row))).or_default();
            for (s2, p, r) in m.successors(row) {
                *e.entry((s2, r.to_bits())).or_default() += p;
            }
        }
    }
    out
}

fn assert_same_rows(a: &Mdp, b: &Mdp, tol: f64, what: &str) {
    let (ra, rb) = (merged_rows(a), merged_rows(b));
    assert_eq!(
        ra.keys().collect::<Vec<_>>(),
        rb.keys().collect::<Vec<_>>(),
        "{what}: available pairs"
    );
    for (k, sa) in &ra {
        let sb = &rb[k];
        assert_eq!(
            sa.keys().collect::<Vec<_>>(),
            sb.keys().collect::<Vec<_>>(),
            "{what}: successors of {k:?}"
        );
        for (kk, p) in sa {
            assert!(
                (p - sb[kk]).abs() <= tol,
                "{what}: P{kk:?} of {k:?}: {p} vs {}",
                sb[kk]
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The rlforge-mdp/1 schema
// ---------------------------------------------------------------------------------------------

#[test]
fn walk_toml_and_json_are_the_same_model() {
    let t = io::read_mdp(data("walk.toml")).unwrap();
    let j = io::read_mdp(data("walk.json")).unwrap();
    for m in [&t, &j] {
        assert_eq!((m.n_states(), m.n_actions(), m.n_rows()), (3, 2, 4));
        assert_eq!(m.terminal(), &[false, false, true]);
        assert_eq!(m.start(), &[1.0, 0.0, 0.0]);
        assert_eq!(m.gamma(), 0.9);
        assert_eq!(m.state_labels().unwrap(), &["start", "middle", "goal"]);
        assert_eq!(m.action_labels(), &["left", "right"]);
        // (start, right): 0.8 to middle, 0.2 back, each step costs 0.04.
        let mut succ = m.successors(m.row(0, 1).unwrap());
        succ.sort_by_key(|t| t.0);
        assert_eq!(succ, vec![(0, 0.2, -0.04), (1, 0.8, -0.04)]);
        let goal = m.successors(m.row(1, 1).unwrap());
        assert_eq!(goal.len(), 1);
        assert_eq!((goal[0].0, goal[0].1), (2, 1.0));
        assert!((goal[0].2 - 0.96).abs() < 1e-15, "{}", goal[0].2);
    }
    assert_same_rows(&canonical(&t), &canonical(&j), 0.0, "walk");
}

/// The fenced blocks of one language in docs/mdp-format.md.
fn doc_blocks(lang: &str) -> Vec<String> {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/mdp-format.md"),
    )
    .unwrap();
    let mut out = Vec::new();
    let mut cur: Option<String> = None;
    for line in doc.lines() {
        match &mut cur {
            None if line.trim() == format!("```{lang}") => cur = Some(String::new()),
            Some(_) if line.trim() == "```" => out.push(cur.take().unwrap()),
            Some(b) => {
                b.push_str(line);
                b.push('\n');
            }
            None => {}
        }
    }
    out
}

#[test]
fn the_documented_examples_are_the_walk_model() {
    let toml = doc_blocks("toml");
    let json = doc_blocks("json");
    assert!(!toml.is_empty() && !json.is_empty());
    let t = io::from_str(&toml[0], Format::Toml).unwrap();
    let j = io::from_str(&json[0], Format::Json).unwrap();
    let walk = io::read_mdp(data("walk.toml")).unwrap();
    for m in [&t, &j] {
        assert_eq!(m.terminal(), walk.terminal());
        assert_eq!(m.start(), walk.start());
        assert_eq!(m.state_labels(), walk.state_labels());
        // Rewards agree to rounding: -0.04 + 1 is written 0.96 in the JSON form.
        let (a, b) = (merged_rows(m), merged_rows(&walk));
        assert_eq!(a.len(), b.len());
        for (k, row) in &a {
            let q: f64 = row.iter().map(|((_, r), p)| p * f64::from_bits(*r)).sum();
            let w: f64 = b[k].iter().map(|((_, r), p)| p * f64::from_bits(*r)).sum();
            assert!((q - w).abs() < 1e-15, "{k:?}");
        }
    }
}

#[test]
fn russell_norvig_4x3_has_the_published_utilities() {
    let m = io::read_mdp(data("russell_norvig_4x3.toml")).unwrap();
    assert_eq!((m.n_states(), m.n_actions(), m.n_rows()), (11, 4, 36));
    let v = value_iteration(&m);
    // AIMA 3rd ed., Fig. 17.3 (gamma = 1, R(s) = -0.04), to the three decimals printed.
    let published = [
        ("(1,1)", 0.705),
        ("(2,1)", 0.655),
        ("(3,1)", 0.611),
        ("(4,1)", 0.388),
        ("(1,2)", 0.762),
        ("(3,2)", 0.660),
        ("(1,3)", 0.812),
        ("(2,3)", 0.868),
        ("(3,3)", 0.918),
    ];
    let labels = m.state_labels().unwrap();
    for (name, u) in published {
        let s = labels.iter().position(|l| l == name).unwrap();
        assert!(
            (v[s] - u).abs() < 5e-4,
            "U{name} = {} (published {u})",
            v[s]
        );
    }
}

#[test]
fn examples_round_trip_through_both_formats() {
    for name in ["walk.toml", "walk.json", "russell_norvig_4x3.toml"] {
        let m = io::read_mdp(data(name)).unwrap();
        for f in [Format::Json, Format::Toml] {
            let text = io::to_string(&m, f).unwrap();
            let back = io::from_str_with(&text, f, storage_of(&m)).unwrap();
            assert_eq!(canonical(&back), canonical(&m), "{name} via {f:?}:\n{text}");
        }
    }
}

#[test]
fn the_writer_uses_names_and_the_shortest_start_form() {
    let m = io::read_mdp(data("walk.toml")).unwrap();
    let text = io::to_string(&m, Format::Toml).unwrap();
    assert!(
        text.contains("states = [\"start\", \"middle\", \"goal\"]"),
        "{text}"
    );
    assert!(text.contains("start_state = \"start\""), "{text}");
    assert!(text.contains("terminal = [\"goal\"]"), "{text}");
    assert!(
        text.contains("\n\n[[transition]]\ns = \"start\"\na = \"left\"\n"),
        "{text}"
    );
    // The default start (uniform over non-terminal states) is left out.
    let mut b = MdpBuilder::new(2, 1);
    b.transition(0, 0, 1, 1.0, 0.0).terminal(1);
    let text = io::to_string(&b.build().unwrap(), Format::Json).unwrap();
    assert!(!text.contains("start"), "{text}");
    assert!(text.contains("\"states\": 2,\n  \"actions\": 1,"), "{text}");
}

#[test]
fn write_mdp_is_atomic_and_round_trips() {
    let dir = scratch_dir("write");
    let m = io::read_mdp(data("russell_norvig_4x3.toml")).unwrap();
    for name in ["m.json", "m.toml"] {
        let path = dir.join(name);
        io::write_mdp(&m, &path).unwrap();
        // Overwriting replaces the file.
        io::write_mdp(&m, &path).unwrap();
        let back = io::read_mdp_with(&path, storage_of(&m)).unwrap();
        assert_eq!(canonical(&back), canonical(&m), "{name}");
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        vec!["m.json", "m.toml"],
        "no temporary file is left behind"
    );

    let missing = dir.join("no/such/dir/m.json");
    let e = io::write_mdp(&m, &missing).unwrap_err();
    let MdpError::Io { path, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(path, &missing.display().to_string());
    let e = io::write_mdp(&m, dir.join("m.yaml")).unwrap_err();
    assert!(
        matches!(&e, MdpError::Parse { message, .. } if message.contains(".json or .toml")),
        "{e}"
    );
    let e = io::read_mdp(dir.join("absent.toml")).unwrap_err();
    assert!(
        matches!(&e, MdpError::Io { path, .. } if path.ends_with("absent.toml")),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The inner error of an `InFile`, with its location.
fn in_file(e: &MdpError) -> (&str, &str, &MdpError) {
    match e {
        MdpError::InFile {
            path,
            location,
            error,
        } => (path, location, error),
        other => panic!("expected InFile, got {other:?}"),
    }
}

#[test]
fn check_file_lists_every_problem_with_its_line() {
    let path = data("broken.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let header_lines: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.starts_with("[[transition]]"))
        .map(|(i, _)| i + 1)
        .collect();
    let gamma_line = text.lines().position(|l| l.starts_with("gamma")).unwrap() + 1;
    let errors = io::check_file(&path);
    assert_eq!(errors.len(), 6, "{errors:#?}");
    let parts: Vec<_> = errors.iter().map(in_file).collect();
    for (p, _, _) in &parts {
        assert_eq!(*p, path.display().to_string());
    }
    assert_eq!(parts[0].2, &MdpError::Gamma { value: 1.5 });
    assert_eq!(parts[0].1, format!("`gamma` (line {gamma_line})"));
    let MdpError::RowSum {
        state: 0,
        action: 1,
        sum,
        ..
    } = parts[1].2
    else {
        panic!("{:?}", parts[1])
    };
    assert!((sum - 0.9).abs() < 1e-15);
    assert_eq!(
        parts[1].1,
        format!("`transition[0].next` (line {})", header_lines[0])
    );
    assert!(
        matches!(parts[2].2, MdpError::BadParameter { name: "transition action", value, .. } if value == "\"jump\"")
    );
    assert_eq!(
        parts[2].1,
        format!("`transition[1]` (line {})", header_lines[1])
    );
    assert_eq!(
        parts[3].2,
        &MdpError::NegativeProbability {
            state: 1,
            action: 1,
            next: 0,
            value: -0.2
        }
    );
    assert_eq!(
        parts[3].1,
        format!("`transition[2].next[1]` (line {})", header_lines[2])
    );
    assert!(
        matches!(parts[4].2, MdpError::BadParameter { name: "transition", value, .. }
        if value == "from terminal state 2 (action 1)")
    );
    assert_eq!(
        parts[5].2,
        &MdpError::DuplicateAction {
            state: 1,
            action: 1
        }
    );
    assert!(
        parts[5].1.contains(&format!("line {}", header_lines[4]))
            && parts[5].1.contains("transition[2]")
    );
    // The message is the file, the place, and the builder's message.
    let msg = errors[3].to_string();
    assert!(
        msg.starts_with(&format!(
            "{}: `transition[2].next[1]` (line ",
            path.display()
        )),
        "{msg}"
    );
    assert!(
        msg.ends_with("P(s'=0 | s=1, a=1) = -0.2 is negative (expected a probability in [0, 1])"),
        "{msg}"
    );
    // read_mdp stops at the first.
    assert_eq!(io::read_mdp(&path).unwrap_err(), errors[0]);
    // A valid file has no problems.
    assert!(io::check_file(data("russell_norvig_4x3.toml")).is_empty());
}

/// One problem of each kind only the builder checks, plus two of the file's own: `check`
/// lists every one at its field and line, in file order, through the one validator (the
/// builder), without the cascades a missing piece would cause.
#[test]
fn check_places_every_builder_problem_at_its_field() {
    let text = r#"format = "rlforge-mdp/1"
gamma = -0.5
states = ["a", "b", "c", "d"]
actions = ["stay", "go"]
terminal = ["d"]
start_state = "d"

[[transition]]
s = "a"
a = "stay"
next = [["a", 0.5], ["b", 0.25]]

[[transition]]
s = "a"
a = "go"
next = [["b", 0.5], ["c", nan]]
reward = inf

[[transition]]
s = "b"
a = "go"
to = "nowhere"

[[transition]]
s = "d"
a = "go"
to = "a"
"#;
    let line = |prefix: &str| text.lines().position(|l| l.starts_with(prefix)).unwrap() + 1;
    let headers: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| *l == "[[transition]]")
        .map(|(i, _)| i + 1)
        .collect();
    let errors = io::check_str(text, Format::Toml, "m.toml");
    let got: Vec<(&str, &MdpError)> = errors
        .iter()
        .map(|e| {
            let (path, location, inner) = in_file(e);
            assert_eq!(path, "m.toml");
            (location, inner)
        })
        .collect();
    let want_locations = [
        format!("`gamma` (line {})", line("gamma")),
        format!("`start_state` (line {})", line("start_state")),
        format!("`transition[0].next` (line {})", headers[0]),
        format!("`transition[1].reward` (line {})", headers[1]),
        format!("`transition[1].next[1]` (line {})", headers[1]),
        format!("`transition[2].to` (line {})", headers[2]),
        format!("`transition[3].s` (line {})", headers[3]),
        format!("`states` (line {})", line("states")),
    ];
    assert_eq!(
        got.iter().map(|g| g.0).collect::<Vec<_>>(),
        want_locations,
        "{errors:#?}"
    );
    assert_eq!(got[0].1, &MdpError::Gamma { value: -0.5 });
    assert!(
        matches!(got[1].1, MdpError::BadDistribution { what: "start state", problem, .. }
            if problem.contains("terminal")),
        "{:?}",
        got[1].1
    );
    assert_eq!(
        got[2].1,
        &MdpError::RowSum {
            state: 0,
            action: 0,
            sum: 0.75,
            tolerance: 1e-9
        }
    );
    assert!(
        matches!(got[3].1, MdpError::NonFinite { what: "reward r(s,a)", value, .. } if value.is_infinite())
    );
    assert!(
        matches!(got[4].1, MdpError::NonFinite { what: "probability", location, value }
            if location == "s=0, a=1, s'=2" && value.is_nan())
    );
    assert!(
        matches!(got[5].1, MdpError::BadParameter { name: "transition next state", value, .. } if value == "\"nowhere\"")
    );
    assert!(
        matches!(got[6].1, MdpError::BadParameter { name: "transition", value, .. }
            if value == "from terminal state 3 (action 1)")
    );
    assert_eq!(got[7].1, &MdpError::EmptyActionSet { state: 2 });
    // Reading stops at the first; each message is the file, the place and the builder's own.
    let first = io::from_str(text, Format::Toml).unwrap_err();
    assert_eq!(
        Some(&first),
        io::check_str(text, Format::Toml, "<input>").first()
    );
    assert_eq!(
        errors[0].to_string(),
        format!(
            "m.toml: `gamma` (line {}): {}",
            line("gamma"),
            MdpError::Gamma { value: -0.5 }
        )
    );
}

#[test]
fn model_errors_in_json_have_lines_too() {
    let text = "{\n\"format\": \"rlforge-mdp/1\",\n\"gamma\": 0.9,\n\"states\": 2,\n\"actions\": 1,\n\
                \"transition\": [\n  {\"s\": 0, \"a\": 0, \"next\": [[1, 1.0]]},\n  {\"s\": 1, \"a\": 0, \"next\": [[1, 0.5]]}\n]}";
    let errors = io::check_str(text, Format::Json, "m.json");
    assert_eq!(errors.len(), 1, "{errors:?}");
    let (_, location, e) = in_file(&errors[0]);
    assert_eq!(
        e,
        &MdpError::RowSum {
            state: 1,
            action: 0,
            sum: 0.5,
            tolerance: 1e-9
        }
    );
    assert_eq!(location, "`transition[1].next` (line 8)");
}

#[test]
fn syntax_and_type_errors_name_the_field_and_position() {
    let ok = "format = \"rlforge-mdp/1\"\ngamma = 0.9\nstates = 2\nactions = 1\nterminal = [1]\n\n\
              [[transition]]\ns = 0\na = 0\nto = 1\n";
    assert!(io::from_str(ok, Format::Toml).is_ok());
    let cases: [(&str, &str, &[&str]); 7] = [
        (
            "gamma = 0.9",
            "gamma = \"x\"",
            &["`gamma`", "line 2", "expected f64"],
        ),
        (
            "terminal = [1]",
            "terminal = [1]\nterminals = [0]",
            &["unknown field `terminals`", "line 6"],
        ),
        ("gamma = 0.9\n", "", &["missing field `gamma`"]),
        (
            "to = 1",
            "to = -1",
            &[
                "`transition[0].to`",
                "-1",
                "an index (an integer >= 0) or a name",
            ],
        ),
        (
            "to = 1",
            "next = [[1, 1.0, 0.0, 7]]",
            &["`transition[0].next[0]`", "invalid length 4"],
        ),
        (
            "to = 1",
            "next = [{ to = 1, q = 1.0 }]",
            &["`transition[0].next[0]`", "unknown field `q`"],
        ),
        (
            "states = 2",
            "states = [2]",
            &["`states", "expected a string"],
        ),
    ];
    for (from, to, want) in cases {
        let text = ok.replace(from, to);
        let e = io::from_str(&text, Format::Toml).unwrap_err();
        let MdpError::Parse { path, message } = &e else {
            panic!("{e:?}")
        };
        assert_eq!(path, "<input>");
        for w in want {
            assert!(
                message.contains(w),
                "{to:?}: {message:?} should contain {w:?}"
            );
        }
    }
    let e = io::from_str("format = \"rlforge-mdp/1\"\ngamma = = 1", Format::Toml).unwrap_err();
    assert!(
        matches!(&e, MdpError::Parse { message, .. } if message.contains("line 2")),
        "{e}"
    );

    let j = "{\"format\": \"rlforge-mdp/1\", \"gamma\": 0.9, \"states\": 2, \"actions\": 1,\n\
             \"terminal\": [1],\n\"transition\": [{\"s\": 0, \"a\": 0, \"next\": [[1, \"p\"]]}]}";
    let e = io::from_str(j, Format::Json).unwrap_err();
    let MdpError::Parse { message, .. } = &e else {
        panic!("{e:?}")
    };
    assert!(
        message.contains("`transition[0].next[0][1]`") && message.contains("line 3 column"),
        "{message}"
    );
    let e = io::from_str(
        &j.replace("\"p\"", "1.0").replace("]}]}", "]}]} x"),
        Format::Json,
    )
    .unwrap_err();
    assert!(
        matches!(&e, MdpError::Parse { message, .. } if message.contains("trailing characters")),
        "{e}"
    );
    let e = io::from_str(
        &j.replace("\"p\"", "1.0")
            .replace("rlforge-mdp/1", "rlforge-mdp/2"),
        Format::Json,
    )
    .unwrap_err();
    let (_, location, inner) = in_file(&e);
    assert_eq!(location, "`format` (line 1)");
    assert!(
        matches!(inner, MdpError::BadParameter { name: "format", value, .. } if value == "\"rlforge-mdp/2\"")
    );
}

#[test]
fn file_level_rules() {
    let base = "format = \"rlforge-mdp/1\"\ngamma = 0.9\nstates = [\"a\", \"b\"]\nactions = 1\nterminal = [\"b\"]\n\n\
                [[transition]]\ns = \"a\"\na = 0\nto = \"b\"\n";
    assert!(io::from_str(base, Format::Toml).is_ok());
    let first = |text: &str| -> MdpError {
        let errors = io::check_str(text, Format::Toml, "f.toml");
        assert!(!errors.is_empty(), "{text}");
        in_file(&errors[0]).2.clone()
    };
    // Unknown names list the known ones.
    let e = first(&base.replace("to = \"b\"", "to = \"c\""));
    let MdpError::BadParameter {
        name: "transition next state",
        value,
        expected,
    } = &e
    else {
        panic!("{e:?}")
    };
    assert_eq!(value, "\"c\"");
    assert!(expected.contains("[\"a\", \"b\"]"), "{expected}");
    // Names must be unique.
    let e = first(&base.replace("[\"a\", \"b\"]", "[\"a\", \"a\"]"));
    assert!(
        matches!(&e, MdpError::BadParameter { name: "states", value, .. } if value == "\"a\" at index 0 and 1")
    );
    // At most one of start and start_state.
    let e = first(&base.replace("terminal", "start = [1.0, 0.0]\nstart_state = 0\nterminal"));
    assert!(
        matches!(
            &e,
            MdpError::BadParameter {
                name: "start_state",
                ..
            }
        ),
        "{e:?}"
    );
    // A start distribution of the wrong length.
    let e = first(&base.replace("terminal", "start = [1.0]\nterminal"));
    assert!(
        matches!(&e, MdpError::ShapeMismatch { what, .. } if what == "start distribution"),
        "{e:?}"
    );
    // A terminal state is never left: a state reward there is never received.
    let e = first(&base.replace("terminal", "state_reward = [0.0, 1.0]\nterminal"));
    assert!(
        matches!(&e, MdpError::BadParameter { name: "state_reward", value, .. } if value == "1 for terminal state 1")
    );
    // Exactly one of next and to.
    let e = first(&base.replace("to = \"b\"", "to = \"b\"\nnext = [[\"b\", 1.0]]"));
    assert!(
        matches!(&e, MdpError::BadParameter { name: "transition", value, .. } if value.contains("both")),
        "{e:?}"
    );
    let e = first(&base.replace("to = \"b\"", ""));
    assert!(
        matches!(&e, MdpError::BadParameter { name: "transition", value, .. } if value.contains("neither"))
    );
    // No states, no actions.
    assert_eq!(
        first(&base.replace("[\"a\", \"b\"]", "0")),
        MdpError::NoStates
    );
    assert_eq!(
        first(&base.replace("actions = 1", "actions = []")),
        MdpError::NoActions
    );
    // A state without actions.
    let e = first(&base.replace("terminal = [\"b\"]", ""));
    assert_eq!(e, MdpError::EmptyActionSet { state: 1 });
}

#[test]
fn huge_declared_sizes_are_refused_before_allocating() {
    let text = "format = \"rlforge-mdp/1\"\ngamma = 0.9\nstates = 100000000\nactions = 100000\n";
    let errors = io::check_str(text, Format::Toml, "big.toml");
    assert_eq!(errors.len(), 1);
    assert!(matches!(
        in_file(&errors[0]).2,
        MdpError::BadParameter {
            name: "states * actions",
            ..
        }
    ));
}

#[test]
fn the_problem_list_is_capped() {
    let text = "format = \"rlforge-mdp/1\"\ngamma = 0.9\nstates = 1000\nactions = 1\n";
    let errors = io::check_str(text, Format::Toml, "empty.toml");
    assert_eq!(errors.len(), io::MAX_REPORTED_PROBLEMS + 1);
    assert_eq!(
        in_file(&errors[0]).2,
        &MdpError::EmptyActionSet { state: 0 }
    );
    let last = errors.last().unwrap().to_string();
    assert!(
        last.contains(&format!(
            "{} more problems",
            1000 - io::MAX_REPORTED_PROBLEMS
        )),
        "{last}"
    );
}

// ---------------------------------------------------------------------------------------------
// pymdptoolbox
// ---------------------------------------------------------------------------------------------

fn npy(name: &str) -> import::NpyArray {
    read_npy(data(name)).unwrap()
}

#[test]
fn pymdptoolbox_cases_match_pymdptoolbox() {
    let reference = json("pymdptoolbox_reference.json");
    let cases = [
        ("forest", "forest_P.npy", "forest_R.npy", 0.0),
        ("rand_R3", "rand_P.npy", "rand_R3.npy", 1e-15),
        ("rand_R2", "rand_P.npy", "rand_R2.npy", 0.0),
        ("rand_R1", "rand_P.npy", "rand_R1.npy", 0.0),
        ("rand_R2_f32", "rand_P.npy", "rand_R2_f32.npy", 0.0),
    ];
    for (case, p, r, reward_tol) in cases {
        let rf = &reference[case];
        let gamma = rf["gamma"].as_f64().unwrap();
        let m = import::read_pymdptoolbox_npy(data(p), data(r), gamma).unwrap();
        let p_arr = npy(p);
        let (na, ns) = (p_arr.shape[0], p_arr.shape[1]);
        assert_eq!(
            (m.n_actions(), m.n_states(), m.n_rows()),
            (na, ns, na * ns),
            "{case}"
        );
        assert!(
            m.terminal().iter().all(|t| !t),
            "{case}: pymdptoolbox has no terminal states"
        );
        // pymdptoolbox's own R[a][s] (its _computeReward) is our expected reward.
        for a in 0..na {
            for s in 0..ns {
                let want = rf["R_expected"][a][s].as_f64().unwrap();
                let got = m.expected_reward(m.row(s, a).unwrap());
                assert!(
                    (got - want).abs() <= reward_tol * want.abs().max(1.0),
                    "{case}: R({s},{a}) {got} vs {want}"
                );
            }
        }
        // The same transition probabilities, exactly.
        for a in 0..na {
            for s in 0..ns {
                let mut row = vec![0.0; ns];
                for (s2, prob, _) in m.successors(m.row(s, a).unwrap()) {
                    row[s2] += prob;
                }
                assert_eq!(
                    row,
                    p_arr.data[(a * ns + s) * ns..(a * ns + s + 1) * ns],
                    "{case}: P(.|{s},{a})"
                );
            }
        }
        // pymdptoolbox's optimal policy has pymdptoolbox's values here, and they are optimal.
        let policy: Vec<usize> = rf["policy"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as usize)
            .collect();
        let v_ref: Vec<f64> = rf["V"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let v_pi = evaluate(&m, &policy);
        let v_star = value_iteration(&m);
        for s in 0..ns {
            assert!(
                (v_pi[s] - v_ref[s]).abs() < 1e-9,
                "{case}: V^pi({s}) {} vs {}",
                v_pi[s],
                v_ref[s]
            );
            assert!(
                (v_star[s] - v_ref[s]).abs() < 1e-9,
                "{case}: V*({s}) {} vs {}",
                v_star[s],
                v_ref[s]
            );
        }
    }
}

#[test]
fn pymdptoolbox_json_layout_equals_the_npy_files() {
    let from_json = import::read_pymdptoolbox_json(data("rand_pymdptoolbox.json")).unwrap();
    let from_npy =
        import::read_pymdptoolbox_npy(data("rand_P.npy"), data("rand_R3.npy"), 0.9).unwrap();
    assert_eq!(canonical(&from_json), canonical(&from_npy));
    let text = r#"{"P": [[[1.0, 0.0], [0.5, 0.5]]], "R": [1.0, 2.0], "gamma": 0.5}"#;
    let m = import::pymdptoolbox_from_json_str(text, "x.json").unwrap();
    assert_eq!((m.n_actions(), m.n_states(), m.gamma()), (1, 2, 0.5));
    assert_eq!(m.row_rewards(), &[1.0, 2.0]);
    for (bad, want) in [
        (
            r#"{"P": [[[1.0, 0.0], [0.5]]], "R": [1.0, 2.0], "gamma": 0.5}"#,
            "P[0][1]: expected 2 elements",
        ),
        (
            r#"{"P": [[[1.0, 0.0], [0.5, 0.5]]], "R": [1.0, 2.0]}"#,
            "missing field `discount`",
        ),
        (
            r#"{"P": [[[1.0, 0.0], [0.5, 0.5]]], "R": [1.0], "gamma": 0.5, "x": 1}"#,
            "unknown field `x`",
        ),
        (
            r#"{"P": [[[1.0, 0.0], [0.5, 0.5]]], "transitions": [], "R": [1.0], "gamma": 0.5}"#,
            "given twice",
        ),
    ] {
        let e = import::pymdptoolbox_from_json_str(bad, "x.json").unwrap_err();
        assert!(e.to_string().contains(want), "{bad}: {e}");
    }
}

#[test]
fn pymdptoolbox_arrays_round_trip() {
    let p = npy("rand_P.npy");
    let (na, ns) = (p.shape[0], p.shape[1]);
    for r in ["rand_R1.npy", "rand_R2.npy", "rand_R3.npy"] {
        let r = npy(r);
        let reward = RewardArray::from_shape(&r.shape, &r.data, na, ns).unwrap();
        let m = import::from_pymdptoolbox(&p.data, na, ns, reward, 0.9).unwrap();
        let back = import::to_pymdptoolbox(&m).unwrap();
        assert_eq!((back.n_actions, back.n_states), (na, ns));
        assert_eq!(back.p, p.data, "P comes back bit for bit");
        for a in 0..na {
            for s in 0..ns {
                let want = match reward {
                    RewardArray::PerState(r) => r[s],
                    RewardArray::PerStateAction(r) => r[s * na + a],
                    RewardArray::PerTransition(r) => (0..ns)
                        .map(|s2| p.data[(a * ns + s) * ns + s2] * r[(a * ns + s) * ns + s2])
                        .sum(),
                };
                let got = back.r_expected[s * na + a];
                if matches!(reward, RewardArray::PerTransition(_)) {
                    assert!((got - want).abs() < 1e-15, "{got} vs {want}");
                } else {
                    assert_eq!(got, want, "R({s},{a})");
                }
                for s2 in 0..ns {
                    let i = (a * ns + s) * ns + s2;
                    if let RewardArray::PerTransition(r) = reward {
                        if p.data[i] > 0.0 {
                            assert_eq!(back.r[i], r[i], "r({s},{a},{s2})");
                        }
                    }
                }
            }
        }
    }
    // Model -> .npy files -> model keeps P and R(s, a).
    let dir = scratch_dir("npy");
    let m = import::read_pymdptoolbox_npy(data("rand_P.npy"), data("rand_R3.npy"), 0.9).unwrap();
    let (pp, rp) = (dir.join("P.npy"), dir.join("R.npy"));
    import::write_pymdptoolbox_npy(&m, &pp, &rp).unwrap();
    assert_eq!(npy_shape(&rp), vec![ns, na]);
    let back = import::read_pymdptoolbox_npy(&pp, &rp, 0.9).unwrap();
    assert_eq!(back.row_rewards(), m.row_rewards());
    assert_eq!(
        import::to_pymdptoolbox(&back).unwrap().p,
        import::to_pymdptoolbox(&m).unwrap().p
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn npy_shape(p: &Path) -> Vec<usize> {
    read_npy(p).unwrap().shape
}

#[test]
fn pymdptoolbox_export_of_terminals_and_action_sets() {
    let mut b = MdpBuilder::new(2, 2);
    b.transition(0, 0, 1, 1.0, 5.0)
        .transition(0, 1, 0, 1.0, -1.0)
        .terminal(1);
    let arr = import::to_pymdptoolbox(&b.build().unwrap()).unwrap();
    // State 1 is terminal: an absorbing zero-reward self-loop under both actions.
    assert_eq!(arr.p, vec![0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0]);
    assert_eq!(arr.r_expected, vec![5.0, -1.0, 0.0, 0.0]);
    let mut b = MdpBuilder::new(2, 2);
    b.transition(0, 0, 1, 1.0, 5.0).terminal(1);
    let e = import::to_pymdptoolbox(&b.build().unwrap()).unwrap_err();
    assert!(
        matches!(&e, MdpError::BadParameter { value, .. } if value == "state 0 does not offer action 1"),
        "{e}"
    );
}

#[test]
fn pymdptoolbox_shapes_and_rows_are_checked() {
    let p = [1.0, 0.0, 0.5, 0.5];
    // (A, S) instead of (S, A): the message says to transpose.
    let e = RewardArray::from_shape(&[3, 2], &[0.0; 6], 3, 2).unwrap_err();
    assert!(e.to_string().contains("transpose"), "{e}");
    assert!(RewardArray::from_shape(&[4], &[0.0; 4], 1, 2).is_err());
    let e = import::from_pymdptoolbox(&p[..3], 1, 2, RewardArray::PerState(&[0.0, 0.0]), 0.9)
        .unwrap_err();
    assert!(matches!(e, MdpError::ShapeMismatch { .. }), "{e}");
    let e =
        import::from_pymdptoolbox(&p, 1, 2, RewardArray::PerStateAction(&[0.0]), 0.9).unwrap_err();
    assert!(matches!(e, MdpError::ShapeMismatch { .. }), "{e}");
    // An all-zero row is a row-sum error, as in pymdptoolbox's `check`.
    let e = import::from_pymdptoolbox(
        &[1.0, 0.0, 0.0, 0.0],
        1,
        2,
        RewardArray::PerState(&[0.0, 0.0]),
        0.9,
    )
    .unwrap_err();
    assert_eq!(
        e,
        MdpError::RowSum {
            state: 1,
            action: 0,
            sum: 0.0,
            tolerance: 1e-9
        }
    );
    let e = import::from_pymdptoolbox(
        &[1.0, 0.0, 0.5, -0.5],
        1,
        2,
        RewardArray::PerState(&[0.0, 0.0]),
        0.9,
    )
    .unwrap_err();
    assert_eq!(
        e,
        MdpError::NegativeProbability {
            state: 1,
            action: 0,
            next: 1,
            value: -0.5
        }
    );
}

#[test]
fn npy_reader_is_strict_and_matches_numpy() {
    let want: Vec<f64> = (0..6).map(|i| i as f64 / 7.0).collect();
    let a = npy("npy/f8_2x3.npy");
    assert_eq!((a.shape.clone(), a.dtype), (vec![2, 3], NpyDtype::F64));
    assert_eq!(a.data, want);
    let a = npy("npy/v2_f8_2x3.npy");
    assert_eq!(
        (a.shape.clone(), a.data.clone()),
        (vec![2, 3], want.clone())
    );
    let a = npy("npy/f4_2x3.npy");
    assert_eq!(a.dtype, NpyDtype::F32);
    assert_eq!(
        a.data,
        want.iter().map(|&x| x as f32 as f64).collect::<Vec<_>>()
    );
    let a = npy("npy/scalar.npy");
    assert_eq!((a.shape.clone(), a.data.clone()), (vec![], vec![2.5]));
    for (file, want) in [
        ("npy/i8_2x3.npy", "'<i8'"),
        ("npy/be_f8_2x3.npy", "big-endian"),
        ("npy/fortran_2x3.npy", "Fortran order"),
    ] {
        let e = read_npy(data(file)).unwrap_err();
        let MdpError::Parse { path, message } = &e else {
            panic!("{e:?}")
        };
        assert!(
            path.ends_with(file) && message.contains(want),
            "{file}: {message}"
        );
    }
    // Our writer produces numpy's bytes exactly.
    let ours = import::npy_bytes(&[2, 3], &want).unwrap();
    assert_eq!(ours, std::fs::read(data("npy/f8_2x3.npy")).unwrap());
    let scalar = import::npy_bytes(&[], &[2.5]).unwrap();
    assert_eq!(scalar, std::fs::read(data("npy/scalar.npy")).unwrap());
    // Truncated data and a bad magic string.
    let mut bytes = ours.clone();
    bytes.truncate(bytes.len() - 1);
    let e = import::parse_npy(&bytes, "t.npy").unwrap_err();
    assert!(e.to_string().contains("needs 6 x 8 bytes"), "{e}");
    let e = import::parse_npy(b"PK\x03\x04 not npy", "t.npy").unwrap_err();
    assert!(e.to_string().contains("not a .npy file"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Gymnasium toy-text
// ---------------------------------------------------------------------------------------------

/// Gymnasium's FrozenLake 8x8 map (gymnasium/envs/toy_text/frozen_lake.py, MAPS["8x8"]).
const FROZENLAKE_8X8: [&str; 8] = [
    "SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG",
];
const FROZENLAKE_4X4: [&str; 4] = ["SFFF", "FHFH", "FFFH", "HFFG"];

fn ends(map: &[&str]) -> Vec<usize> {
    map.concat()
        .char_indices()
        .filter(|(_, c)| *c == 'H' || *c == 'G')
        .map(|(i, _)| i)
        .collect()
}

/// Taxi's delivered states: taxi at the destination with the passenger there (locations R,
/// G, Y, B).
fn taxi_delivered() -> Vec<usize> {
    let locs = [(0, 0), (0, 4), (4, 0), (4, 3)];
    (0..4)
        .map(|d| taxi_state(locs[d].0, locs[d].1, d, d))
        .collect()
}

/// Taxi's state encoding (taxi.py `encode`).
fn taxi_state(row: usize, col: usize, passenger: usize, destination: usize) -> usize {
    ((row * 5 + col) * 5 + passenger) * 4 + destination
}

#[test]
fn gymnasium_exports_import_with_the_right_sizes() {
    // (file, states, actions, states made terminal, split states)
    type Case = (&'static str, usize, usize, Vec<usize>, Vec<usize>);
    let cases: Vec<Case> = vec![
        ("frozenlake4x4.json", 16, 4, ends(&FROZENLAKE_4X4), vec![]),
        (
            "frozenlake4x4_deterministic.json",
            16,
            4,
            ends(&FROZENLAKE_4X4),
            vec![],
        ),
        ("frozenlake8x8.json", 64, 4, ends(&FROZENLAKE_8X8), vec![]),
        ("cliffwalking.json", 48, 4, vec![47], vec![]),
        ("cliffwalking_slippery.json", 48, 4, vec![47], vec![]),
        ("taxi.json", 500, 6, vec![], taxi_delivered()),
    ];
    for (file, ns, na, dead, copies) in cases {
        let g = import::read_gymnasium(data(file), 0.95).unwrap();
        let m = &g.mdp;
        assert_eq!(g.n_source_states, ns, "{file}");
        assert_eq!(g.terminal_copies, copies, "{file}");
        assert_eq!(
            (m.n_states(), m.n_actions()),
            (ns + copies.len(), na),
            "{file}"
        );
        let terminal: Vec<usize> = (0..m.n_states()).filter(|&s| m.is_terminal(s)).collect();
        let want: Vec<usize> = dead.iter().copied().chain(ns..ns + copies.len()).collect();
        assert_eq!(terminal, want, "{file}");
        // Every live state offers every action.
        assert_eq!(m.n_rows(), (ns - dead.len()) * na, "{file}");
        let doc = json(file);
        assert_eq!(
            m.action_labels(),
            doc["action_names"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect::<Vec<_>>()
        );
        let isd: Vec<f64> = doc["initial_state_distrib"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(&m.start()[..ns], &isd[..], "{file}");
        assert!(m.start()[ns..].iter().all(|&p| p == 0.0));
    }
}

#[test]
fn gymnasium_probabilities_and_rewards_match_the_source() {
    for file in [
        "frozenlake4x4.json",
        "frozenlake4x4_deterministic.json",
        "frozenlake8x8.json",
        "cliffwalking.json",
        "cliffwalking_slippery.json",
        "taxi.json",
    ] {
        let g = import::read_gymnasium(data(file), 0.95).unwrap();
        let m = &g.mdp;
        let doc = json(file);
        let p = doc["P"].as_object().unwrap();
        let mut compared = 0;
        for s in 0..g.n_source_states {
            if m.is_terminal(s) {
                // Every entry into a state made terminal is a terminated one.
                continue;
            }
            let acts = p[&s.to_string()].as_object().unwrap();
            for a in 0..m.n_actions() {
                let mut want: BTreeMap<(usize, u64), f64> = BTreeMap::new();
                for e in acts[&a.to_string()].as_array().unwrap() {
                    let (prob, next) = (e[0].as_f64().unwrap(), e[1].as_u64().unwrap() as usize);
                    let (reward, terminated) = (e[2].as_f64().unwrap(), e[3].as_bool().unwrap());
                    let to = g.target(next, terminated);
                    // terminated <=> the model's successor is terminal.
                    assert_eq!(
                        m.is_terminal(to),
                        terminated,
                        "{file}: P[{s}][{a}] -> {next}"
                    );
                    *want.entry((to, reward.to_bits())).or_default() += prob;
                }
                let mut got: BTreeMap<(usize, u64), f64> = BTreeMap::new();
                for (s2, prob, r) in m.successors(m.row(s, a).unwrap()) {
                    *got.entry((s2, r.to_bits())).or_default() += prob;
                }
                assert_eq!(
                    want.keys().collect::<Vec<_>>(),
                    got.keys().collect::<Vec<_>>(),
                    "{file}: ({s}, {a})"
                );
                for (k, pw) in &want {
                    assert!(
                        (pw - got[k]).abs() < 1e-15,
                        "{file}: ({s}, {a}) -> {k:?}: {pw} vs {}",
                        got[k]
                    );
                }
                compared += 1;
            }
        }
        assert_eq!(compared, m.n_rows(), "{file}");
    }
}

#[test]
fn frozenlake_rows_follow_gymnasiums_slip_rule() {
    // Slippery: the intended move and the two at right angles, 1/3 each (frozen_lake.py;
    // Gymnasium 1.x computes the side moves as (1 - 1/3) / 2 = 0.33333333333333337).
    let g = import::read_gymnasium(data("frozenlake4x4.json"), 0.99).unwrap();
    let m = &g.mdp;
    let (left, right) = (0, 2);
    // From 14, "right": down bumps (stays 14), right reaches the goal 15 (+1), up to 10.
    let mut succ = m.successors(m.row(14, right).unwrap());
    succ.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let want = [(10, 0.0), (14, 0.0), (15, 1.0)];
    assert_eq!(succ.len(), 3);
    for ((s2, p, r), (ws, wr)) in succ.iter().zip(want) {
        assert_eq!((*s2, *r), (ws, wr));
        assert!((p - 1.0 / 3.0).abs() < 1e-15, "{p}");
    }
    // From 0, "left": up and left bump (two entries for 0), down to 4.
    let mut total = [0.0; 16];
    for (s2, p, _) in m.successors(m.row(0, left).unwrap()) {
        total[s2] += p;
    }
    assert!((total[0] - 2.0 / 3.0).abs() < 1e-15 && (total[4] - 1.0 / 3.0).abs() < 1e-15);
}

#[test]
fn gymnasium_values_match_pymdptoolbox() {
    let reference = json("gymnasium_values.json");
    for stem in ["frozenlake4x4", "cliffwalking"] {
        let rf = &reference[stem];
        let g =
            import::read_gymnasium(data(&format!("{stem}.json")), rf["gamma"].as_f64().unwrap())
                .unwrap();
        let v = value_iteration(&g.mdp);
        let want: Vec<f64> = rf["V"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(v.len(), want.len());
        for s in 0..v.len() {
            assert!(
                (v[s] - want[s]).abs() < 1e-9,
                "{stem}: V*({s}) = {} vs pymdptoolbox {}",
                v[s],
                want[s]
            );
        }
    }
}

#[test]
fn taxi_delivery_goes_to_a_terminal_copy() {
    let g = import::read_gymnasium(data("taxi.json"), 0.99).unwrap();
    let m = &g.mdp;
    // Taxi at R (0, 0) carrying the passenger (4) to R (0): dropoff (5) delivers, +20.
    let s = taxi_state(0, 0, 4, 0);
    assert_eq!(m.successors(m.row(s, 5).unwrap()), vec![(500, 1.0, 20.0)]);
    assert_eq!(m.state_labels().unwrap()[500], "0:terminal");
    // The delivered state itself stays live: driving into it is not terminated.
    assert!(!m.is_terminal(0) && m.rows(0).len() == 6);
    let s_east = taxi_state(0, 1, 0, 0); // taxi at (0, 1), passenger at R, destination R
    assert_eq!(
        m.successors(m.row(s_east, 3).unwrap()),
        vec![(0, 1.0, -1.0)]
    ); // west
}

/// `p[s][a]` = entries `(prob, next, reward, terminated)`.
type RawTable = Vec<Vec<Vec<(f64, usize, f64, bool)>>>;

fn table(p: RawTable, start: Option<Vec<f64>>) -> GymnasiumTable {
    GymnasiumTable {
        p: p.into_iter()
            .map(|acts| {
                acts.into_iter()
                    .map(|l| {
                        l.into_iter()
                            .map(|(prob, next, reward, terminated)| GymTransition {
                                prob,
                                next,
                                reward,
                                terminated,
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect(),
        initial_state_distrib: start,
        action_names: None,
        env_id: None,
    }
}

#[test]
fn gymnasium_state_splitting_rules() {
    // 2 is entered only by terminated entries: terminal, its self-loop dropped.
    let t = table(
        vec![
            vec![vec![(1.0, 1, 0.0, false)]],
            vec![vec![(0.5, 2, 1.0, true), (0.5, 1, 0.0, false)]],
            vec![vec![(1.0, 2, 0.0, true)]],
        ],
        None,
    );
    let g = from_gymnasium(&t, 0.9).unwrap();
    assert_eq!((g.mdp.n_states(), g.terminal_copies.clone()), (3, vec![]));
    assert_eq!(g.mdp.terminal(), &[false, false, true]);
    assert_eq!(g.mdp.start(), &[0.5, 0.5, 0.0]); // default: uniform over live states

    // 1 is entered both ways: split into live 1 and terminal copy 3.
    let t = table(
        vec![
            vec![vec![(0.5, 1, 1.0, true), (0.5, 1, 0.0, false)]],
            vec![vec![(1.0, 0, 0.0, false)]],
        ],
        Some(vec![1.0, 0.0]),
    );
    let g = from_gymnasium(&t, 0.9).unwrap();
    assert_eq!((g.mdp.n_states(), g.terminal_copies.clone()), (3, vec![1]));
    assert_eq!(g.mdp.terminal(), &[false, false, true]);
    let mut succ = g.mdp.successors(g.mdp.row(0, 0).unwrap());
    succ.sort_by_key(|t| t.0);
    assert_eq!(succ, vec![(1, 0.5, 0.0), (2, 0.5, 1.0)]);
    assert_eq!((g.target(1, true), g.target(1, false)), (2, 1));
    assert_eq!(g.mdp.start(), &[1.0, 0.0, 0.0]);
    assert_eq!(g.mdp.state_labels().unwrap(), &["0", "1", "1:terminal"]);

    // Entries out of a state made terminal do not count: 3 -> 2 (not terminated) is never
    // taken because 3 is terminal, so 2 (also entered terminated from 1) is terminal too.
    let t = table(
        vec![
            vec![vec![(1.0, 1, 0.0, false)]],
            vec![vec![(0.5, 2, 0.0, true), (0.5, 3, 0.0, true)]],
            vec![vec![(1.0, 2, 0.0, true)]],
            vec![vec![(1.0, 2, 0.0, false)]],
        ],
        Some(vec![1.0, 0.0, 0.0, 0.0]),
    );
    let g = from_gymnasium(&t, 0.9).unwrap();
    assert_eq!((g.mdp.n_states(), g.terminal_copies.clone()), (4, vec![]));
    assert_eq!(g.mdp.terminal(), &[false, false, true, true]);

    // A start state entered only by terminated entries still needs its transitions: split.
    let t = table(vec![vec![vec![(1.0, 0, 0.0, true)]]], Some(vec![1.0]));
    let g = from_gymnasium(&t, 0.9).unwrap();
    assert_eq!(g.terminal_copies, vec![0]);
    assert_eq!(
        g.mdp.successors(g.mdp.row(0, 0).unwrap()),
        vec![(1, 1.0, 0.0)]
    );
}

#[test]
fn gymnasium_json_errors_name_the_entry() {
    let bare = r#"{"0": {"0": [[1.0, 1, 0.0, false]]}, "1": {"0": [[1.0, 1, 0.0, true]]}}"#;
    let t = parse_gymnasium_json(bare, "p.json").unwrap();
    assert_eq!(t.p.len(), 2);
    assert!(from_gymnasium(&t, 0.9).is_ok());
    for (bad, want) in [
        (
            r#"{"0": {"0": [[1.0, 1, 0.0]]}}"#,
            "P[0][0][0]: expected [prob, next_state, reward, terminated]",
        ),
        (r#"{"0": {"0": [[1.0, -1, 0.0, false]]}}"#, "P[0][0][0]"),
        (r#"{"0": {"0": [[1.0, 0, 0.0, 1]]}}"#, "P[0][0][0]"),
        (
            r#"{"1": {"0": [[1.0, 0, 0.0, false]]}}"#,
            "key \"1\" is out of range",
        ),
        (r#"{"P": {}, "seed": 3}"#, "unknown field `seed`"),
        (r#"[1, 2"#, "EOF"),
    ] {
        let e = parse_gymnasium_json(bad, "p.json").unwrap_err();
        let MdpError::Parse { path, message } = &e else {
            panic!("{e:?}")
        };
        assert!(
            path == "p.json" && message.contains(want),
            "{bad}: {message}"
        );
    }
    let t = parse_gymnasium_json(r#"{"0": {"0": [[1.0, 5, 0.0, false]]}}"#, "p.json").unwrap();
    let e = from_gymnasium(&t, 0.9).unwrap_err();
    let (_, location, inner) = in_file(&e);
    assert_eq!(location, "P[0][0][0]");
    assert_eq!(
        inner,
        &MdpError::StateOutOfRange {
            what: "next_state",
            state: 5,
            n_states: 1
        }
    );
    let t = parse_gymnasium_json(
        r#"{"P": {"0": {"0": [[1.0, 0, 0.0, false]]}}, "initial_state_distrib": [0.5, 0.5]}"#,
        "p.json",
    )
    .unwrap();
    assert!(matches!(
        from_gymnasium(&t, 0.9).unwrap_err(),
        MdpError::ShapeMismatch { .. }
    ));
}

#[test]
fn an_empty_gymnasium_table_is_the_builders_error() {
    assert_eq!(
        from_gymnasium(&table(vec![], None), 0.9).unwrap_err(),
        MdpError::NoStates
    );
    assert_eq!(
        from_gymnasium(&table(vec![vec![], vec![]], None), 0.9).unwrap_err(),
        MdpError::NoActions
    );
}

#[test]
fn grid_presets_equal_the_imported_gymnasium_tables() {
    use rlforge_mdp::grid;
    for (file, preset) in [
        ("frozenlake4x4.json", "frozenlake-4x4-slippery"),
        ("frozenlake4x4_deterministic.json", "frozenlake-4x4"),
        ("frozenlake8x8.json", "frozenlake-8x8-slippery"),
        ("cliffwalking.json", "cliffwalking"),
        ("cliffwalking_slippery.json", "cliffwalking-slippery"),
    ] {
        let g = import::read_gymnasium(data(file), 0.95).unwrap();
        let ours = grid::preset(preset).unwrap().to_mdp().unwrap();
        assert!(
            g.terminal_copies.is_empty(),
            "{file}: no state splitting in these tables"
        );
        assert_eq!(ours.n_states(), g.mdp.n_states(), "{file}");
        assert_eq!(ours.n_actions(), g.mdp.n_actions(), "{file}");
        assert_eq!(ours.terminal(), g.mdp.terminal(), "{file}");
        assert_eq!(ours.start(), g.mdp.start(), "{file}");
        assert_same_rows(&ours, &g.mdp, 1e-15, file);
    }
}

// ---------------------------------------------------------------------------------------------
// Property tests
// ---------------------------------------------------------------------------------------------

/// A random valid model: some terminal states, per-state action subsets, duplicate and
/// zero-probability successors, awkward rewards, any start form, optional labels.
fn random_mdp(ns: usize, na: usize, seed: u64) -> Mdp {
    let mut rng = Rng::seed_from_u64(seed);
    let awkward = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.1,
        1e-300,
        -1e300,
        5e-324,
        123456.789,
        f64::MIN_POSITIVE,
    ];
    let reward = |rng: &mut Rng| {
        if rng.bernoulli(0.5) {
            awkward[rng.index(awkward.len())]
        } else {
            rng.uniform_range(-10.0, 10.0)
        }
    };
    let storage = if rng.bernoulli(0.5) {
        Storage::Dense
    } else {
        Storage::Sparse
    };
    let mut b = MdpBuilder::new(ns, na);
    b.gamma(if rng.bernoulli(0.2) {
        1.0
    } else {
        rng.uniform()
    })
    .storage(storage);
    let terminal: Vec<bool> = (0..ns).map(|_| rng.bernoulli(0.25)).collect();
    for s in 0..ns {
        if terminal[s] {
            b.terminal(s);
            continue;
        }
        let first = rng.index(na);
        for a in 0..na {
            if a != first && rng.bernoulli(0.4) {
                continue;
            }
            let k = 1 + rng.index(2 * ns);
            let mut w: Vec<f64> = (0..k)
                .map(|_| {
                    if rng.bernoulli(0.1) {
                        0.0
                    } else {
                        rng.uniform() + 0.01
                    }
                })
                .collect();
            if w.iter().all(|&x| x == 0.0) {
                w[0] = 1.0;
            }
            let total: f64 = w.iter().sum();
            for wi in &w {
                let next = rng.index(ns);
                b.transition(s, a, next, wi / total, reward(&mut rng));
            }
            if rng.bernoulli(0.3) {
                b.reward_sa(s, a, reward(&mut rng));
            }
        }
    }
    // Episodes cannot start in a terminal state (the builder rejects that), so the start
    // state or distribution is drawn over the live states only.
    let live: Vec<usize> = (0..ns).filter(|&s| !terminal[s]).collect();
    match if live.is_empty() { 0 } else { rng.index(3) } {
        0 => {}
        1 => {
            b.start_state(live[rng.index(live.len())]);
        }
        _ => {
            let w: Vec<f64> = (0..ns)
                .map(|s| {
                    if terminal[s] {
                        0.0
                    } else {
                        rng.uniform() + 1e-3
                    }
                })
                .collect();
            let t: f64 = w.iter().sum();
            b.start(w.iter().map(|x| x / t).collect());
        }
    }
    let mut m = b.build().unwrap();
    if rng.bernoulli(0.5) {
        let names = [
            "a",
            "b \"quoted\"",
            "line\nbreak",
            "ünï",
            "[[transition]]",
            "",
            "7",
            "x y",
        ];
        m = m
            .with_state_labels(
                (0..ns)
                    .map(|s| format!("{}{s}", names[s % names.len()]))
                    .collect(),
            )
            .unwrap();
    }
    if rng.bernoulli(0.5) {
        m = m
            .with_action_labels((0..na).map(|a| format!("act-{}", na - a)).collect())
            .unwrap();
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn prop_models_round_trip_through_json_and_toml(ns in 1usize..6, na in 1usize..4, seed in any::<u64>()) {
        let m = random_mdp(ns, na, seed);
        for f in [Format::Json, Format::Toml] {
            let text = io::to_string(&m, f).unwrap();
            let back = io::from_str_with(&text, f, storage_of(&m)).unwrap();
            prop_assert_eq!(canonical(&back), canonical(&m), "{:?}:\n{}", f, text);
            prop_assert_eq!(back.gamma().to_bits(), m.gamma().to_bits());
            prop_assert_eq!(back.state_labels(), m.state_labels());
            prop_assert_eq!(back.action_labels(), m.action_labels());
        }
    }

    #[test]
    fn prop_pymdptoolbox_arrays_round_trip(ns in 1usize..6, na in 1usize..4, seed in any::<u64>()) {
        let mut rng = Rng::seed_from_u64(seed);
        let mut p = vec![0.0; na * ns * ns];
        for row in p.chunks_mut(ns) {
            let w: Vec<f64> = (0..ns).map(|_| if rng.bernoulli(0.3) { 0.0 } else { rng.uniform() }).collect();
            let t: f64 = w.iter().sum();
            if t == 0.0 {
                row[rng.index(ns)] = 1.0;
            } else {
                for (x, wi) in row.iter_mut().zip(&w) {
                    *x = wi / t;
                }
            }
        }
        let r: Vec<f64> = (0..ns * na).map(|_| rng.uniform_range(-5.0, 5.0)).collect();
        let m = import::from_pymdptoolbox(&p, na, ns, RewardArray::PerStateAction(&r), 0.9).unwrap();
        let back = import::to_pymdptoolbox(&m).unwrap();
        prop_assert_eq!(back.p, p);
        prop_assert_eq!(back.r_expected, r);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Mangled files never panic a reader, and `read` reports `check`'s first problem.
    #[test]
    fn prop_mangled_files_are_errors_not_panics(
        edits in proptest::collection::vec((any::<u16>(), 0u8..4, any::<u8>()), 1..6),
    ) {
        let mut toml = std::fs::read_to_string(data("walk.toml")).unwrap().into_bytes();
        let mut json = std::fs::read_to_string(data("walk.json")).unwrap().into_bytes();
        let mut npy = std::fs::read(data("npy/f8_2x3.npy")).unwrap();
        for text in [&mut toml, &mut json, &mut npy] {
            for &(pos, op, byte) in &edits {
                if text.is_empty() {
                    text.push(b'{');
                }
                let i = pos as usize % text.len();
                // Printable ASCII, digits and the format's punctuation are the likely typos.
                let c = b" 0123456789.-e\"[]{},=#abcxyz\n"[byte as usize % 29];
                match op {
                    0 => text[i] = c,
                    1 => {
                        text.remove(i);
                    }
                    2 => text.insert(i, c),
                    _ => text.truncate(i.max(1)),
                }
            }
        }
        for (bytes, f) in [(&toml, Format::Toml), (&json, Format::Json)] {
            let Ok(text) = std::str::from_utf8(bytes) else { continue };
            let problems = io::check_str(text, f, "<input>");
            match io::from_str(text, f) {
                Ok(_) => prop_assert!(problems.is_empty(), "{:?}", problems),
                Err(e) => prop_assert_eq!(Some(&e), problems.first()),
            }
        }
        let _ = import::parse_npy(&npy, "x.npy");
        if let Ok(text) = std::str::from_utf8(&json) {
            let _ = parse_gymnasium_json(text, "x.json").map(|t| from_gymnasium(&t, 0.9));
            let _ = import::pymdptoolbox_from_json_str(text, "x.json");
        }
    }
}

/// Read/write throughput on a 20,000-state model (240,000 successors):
/// `cargo test --release -p rlforge-mdp --test formats -- --ignored --nocapture io_throughput`.
#[test]
#[ignore]
fn io_throughput() {
    let (ns, na) = (20_000, 4);
    let mut rng = Rng::seed_from_u64(1);
    let mut b = MdpBuilder::new(ns, na);
    b.gamma(0.99);
    for s in 0..ns {
        for a in 0..na {
            for _ in 0..3 {
                b.transition(s, a, rng.index(ns), 1.0 / 3.0, rng.uniform_range(-1.0, 1.0));
            }
        }
    }
    let m = b.build().unwrap();
    for f in [Format::Json, Format::Toml] {
        let t0 = std::time::Instant::now();
        let text = io::to_string(&m, f).unwrap();
        let t1 = std::time::Instant::now();
        let back = io::from_str_with(&text, f, storage_of(&m)).unwrap();
        let t2 = std::time::Instant::now();
        assert_eq!(canonical(&back), canonical(&m));
        println!(
            "{f:?}: {:.1} MB, write {:.0} ms, read {:.0} ms",
            text.len() as f64 / 1e6,
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3
        );
    }
}
