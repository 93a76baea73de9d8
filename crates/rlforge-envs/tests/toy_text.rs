//! The toy-text envs against Gymnasium 1.4: every transition-table row against the
//! committed `env.unwrapped.P` dumps (tests/data/maps/gymnasium, tests/data/mdp/taxi.json),
//! the start distributions, the ansi frames (tests/data/gymnasium/toy_text_ansi.json, made by
//! scripts/gen_toy_text_ansi.py), and the registry's wrapping and seeding.

use std::collections::BTreeMap;
use std::path::PathBuf;

use rlforge_core::{ActionRef, CheckOptions, Env, Render, RenderMode, Status, check_env};
use rlforge_envs::MdpEnv;
use rlforge_envs::registry::{KwargValue, MakeOptions, make, make_typed};
use rlforge_mdp::import::{GymnasiumTable, parse_gymnasium_json};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn table(rel: &str) -> GymnasiumTable {
    let path = data(rel);
    let text = std::fs::read_to_string(&path).unwrap();
    // The grid dumps carry layout fields beside the importer's; keep only what it reads.
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    if let Some(obj) = doc.as_object_mut() {
        obj.retain(|k, _| k == "P" || k == "initial_state_distrib");
    }
    parse_gymnasium_json(&doc.to_string(), &path.display().to_string()).unwrap()
}

/// `(next, reward bits) -> total probability` of a list of `(next, prob, reward)`.
fn outcome_map(entries: impl Iterator<Item = (usize, f64, f64)>) -> BTreeMap<(usize, u64), f64> {
    let mut m = BTreeMap::new();
    for (s, p, r) in entries {
        if p > 0.0 {
            *m.entry((s, r.to_bits())).or_insert(0.0) += p;
        }
    }
    m
}

/// Checks every live row of `env`'s model against Gymnasium's table.
fn assert_same_dynamics(env: &MdpEnv, rel: &str) {
    let t = table(rel);
    let mdp = env.mdp();
    assert_eq!(mdp.n_states(), t.p.len(), "{rel}: states");
    let mut live_rows = 0;
    for (s, acts) in t.p.iter().enumerate() {
        assert_eq!(acts.len(), mdp.n_actions(), "{rel}: actions of {s}");
        if mdp.is_terminal(s) {
            continue;
        }
        for (a, entries) in acts.iter().enumerate() {
            let row = mdp
                .row(s, a)
                .unwrap_or_else(|| panic!("{rel}: no row ({s}, {a})"));
            live_rows += 1;
            for e in entries {
                assert_eq!(
                    mdp.is_terminal(e.next),
                    e.terminated,
                    "{rel}: ({s}, {a}) -> {} terminated flag",
                    e.next
                );
            }
            let want = outcome_map(entries.iter().map(|e| (e.next, e.prob, e.reward)));
            let got = outcome_map(mdp.successors(row).into_iter());
            assert_eq!(
                want.keys().collect::<Vec<_>>(),
                got.keys().collect::<Vec<_>>(),
                "{rel}: successors of ({s}, {a})"
            );
            for (k, p) in &want {
                assert!((got[k] - p).abs() < 1e-12, "{rel}: P{k:?} of ({s}, {a})");
            }
        }
    }
    assert!(live_rows > 0);
    if let Some(start) = &t.initial_state_distrib {
        for (s, (&g, &w)) in mdp.start().iter().zip(start).enumerate() {
            assert!((g - w).abs() < 1e-12, "{rel}: start[{s}] {g} vs {w}");
        }
    }
}

#[test]
fn frozen_lake_equals_gymnasium() {
    for (map, slippery, file) in [
        ("4x4", false, "frozenlake-4x4"),
        ("4x4", true, "frozenlake-4x4-slippery"),
        ("8x8", false, "frozenlake-8x8"),
        ("8x8", true, "frozenlake-8x8-slippery"),
    ] {
        let env = MdpEnv::frozen_lake(map, slippery).unwrap();
        assert_same_dynamics(&env, &format!("tests/data/maps/gymnasium/{file}.json"));
    }
}

#[test]
fn cliff_walking_equals_gymnasium() {
    assert_same_dynamics(
        &MdpEnv::cliff_walking(false).unwrap(),
        "tests/data/maps/gymnasium/cliffwalking.json",
    );
    assert_same_dynamics(
        &MdpEnv::cliff_walking(true).unwrap(),
        "tests/data/maps/gymnasium/cliffwalking-slippery.json",
    );
}

#[test]
fn taxi_equals_gymnasium() {
    let env = MdpEnv::taxi().unwrap();
    assert_eq!((env.mdp().n_states(), env.mdp().n_actions()), (500, 6));
    assert_same_dynamics(&env, "tests/data/mdp/taxi.json");
}

#[test]
fn ansi_frames_equal_gymnasium() {
    let path = data("tests/data/gymnasium/toy_text_ansi.json");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let envs = doc["envs"].as_array().unwrap();
    assert_eq!(envs.len(), 4);
    for case in envs {
        let id = case["env_id"].as_str().unwrap();
        let mut env = match id {
            "FrozenLake-v1" => MdpEnv::frozen_lake("4x4", true),
            "FrozenLake8x8-v1" => MdpEnv::frozen_lake("8x8", true),
            "CliffWalking-v1" => MdpEnv::cliff_walking(false),
            "Taxi-v4" => MdpEnv::taxi(),
            other => panic!("unexpected {other}"),
        }
        .unwrap();
        env.reset(Some(0)).unwrap();
        for f in case["frames"].as_array().unwrap() {
            env.set_state(f["state"].as_u64().unwrap() as usize)
                .unwrap();
            env.set_last_action(f["last_action"].as_u64().map(|a| a as usize));
            let Render::Ansi(text) = env.render(RenderMode::Ansi).unwrap() else {
                panic!("not text")
            };
            assert_eq!(
                text,
                f["text"].as_str().unwrap(),
                "{id} state {}",
                f["state"]
            );
        }
    }
}

#[test]
fn registry_wraps_with_gymnasium_limits() {
    // FrozenLake-v1: 100 steps. Deterministic map, always "left" from the start: never ends.
    let opts = MakeOptions::default().kwarg("is_slippery", KwargValue::Bool(false));
    let mut env = make("FrozenLake-v1", &opts).unwrap();
    env.reset(Some(1)).unwrap();
    let mut n = 0;
    loop {
        n += 1;
        let s = env.step(ActionRef::Discrete(0)).unwrap();
        if s.status.is_done() {
            assert_eq!((s.status, n), (Status::Truncated, 100));
            break;
        }
    }
    let env = make_typed::<MdpEnv>("FrozenLake8x8-v1", &MakeOptions::default()).unwrap();
    assert_eq!(env.max_episode_steps(), 200);
    assert_eq!(env.inner().mdp().n_states(), 64);
    let taxi = make_typed::<MdpEnv>("Taxi-v3", &MakeOptions::default()).unwrap();
    assert_eq!(taxi.max_episode_steps(), 200);
    let bad = MakeOptions::default().kwarg("map_name", KwargValue::Text("5x5".into()));
    assert!(make("FrozenLake-v1", &bad).is_err());
    let rainy = MakeOptions::default().kwarg("is_rainy", KwargValue::Bool(true));
    assert!(make("Taxi-v3", &rainy).is_err());
}

#[test]
fn cliff_sends_back_to_start_without_ending() {
    let mut env = make("CliffWalking-v1", &MakeOptions::default()).unwrap();
    let (obs, _) = env.reset(Some(0)).unwrap();
    assert_eq!(obs, [36.0]);
    // Action 1 (right) from the start steps into the cliff.
    let s = env.step(ActionRef::Discrete(1)).unwrap();
    assert_eq!(
        (s.obs[0], s.reward, s.status),
        (36.0, -100.0, Status::Running)
    );
    // Up, 11 x right, down: the goal.
    let mut last = env.step(ActionRef::Discrete(0)).unwrap();
    for _ in 0..11 {
        last = env.step(ActionRef::Discrete(1)).unwrap();
    }
    assert_eq!(last.status, Status::Running);
    let end = env.step(ActionRef::Discrete(2)).unwrap();
    assert_eq!(
        (end.obs[0], end.reward, end.status),
        (47.0, -1.0, Status::Terminated)
    );
}

#[test]
fn seeded_episodes_repeat_and_slip_frequencies_match() {
    let mut env = MdpEnv::frozen_lake("4x4", true).unwrap();
    let run = |env: &mut MdpEnv, seed| {
        let mut v = vec![env.reset(Some(seed)).unwrap().0[0]];
        for _ in 0..50 {
            let s = env.step(ActionRef::Discrete(2)).unwrap();
            v.push(s.obs[0]);
            if s.status.is_done() {
                v.push(env.reset(None).unwrap().0[0]);
            }
        }
        v
    };
    assert_eq!(run(&mut env, 5), run(&mut env, 5));
    // From state 0, "right" (2) reaches 1 w.p. 1/3 (right) and stays w.p. 2/3 (up bumps,
    // down reaches 4): P(4) = 1/3.
    let n = 30_000;
    let mut counts = [0usize; 16];
    env.reset(Some(9)).unwrap();
    for _ in 0..n {
        env.set_state(0).unwrap();
        let s = env.step(ActionRef::Discrete(2)).unwrap();
        counts[s.obs[0] as usize] += 1;
    }
    for s in [0, 1, 4] {
        let f = counts[s] as f64 / n as f64;
        // binomial sd sqrt(p(1-p)/n) ~ 0.0027
        assert!((f - 1.0 / 3.0).abs() < 0.012, "state {s}: {f}");
    }
}

#[test]
fn checker_finds_nothing_wrong() {
    for (id, stochastic) in [
        ("FrozenLake-v1", true),
        ("FrozenLake8x8-v1", true),
        ("CliffWalking-v1", false),
        ("CliffWalkingSlippery-v1", true),
        ("Taxi-v3", true),
    ] {
        let typed = make_typed::<MdpEnv>(
            id,
            &MakeOptions {
                max_episode_steps: Some(100),
                ..MakeOptions::default()
            },
        )
        .unwrap();
        assert_eq!(typed.inner().is_stochastic(), stochastic, "{id}");
        let mut env = make(id, &MakeOptions::default()).unwrap();
        let options = CheckOptions {
            seed_sensitive: stochastic,
            ..CheckOptions::default()
        };
        let findings = check_env(&mut *env, &options);
        assert!(findings.is_empty(), "{id}: {findings:?}");
    }
}
