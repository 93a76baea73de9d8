//! Seeded Gymnasium 1.4 episodes replayed bit for bit through `rlforge_envs::make`.
//!
//! `scripts/record_gymnasium_episodes.py` recorded, with `gymnasium.make(id)` (time limit
//! included), episodes from `reset(seed=s)` and from `reset()` continuing the stream, with
//! actions from `env.action_space` seeded by `action_space.seed(a)` or from a scripted
//! controller (tests/data/gymnasium_episodes.json). Here every reset observation, every
//! action drawn from the rlforge action space with `Generator::new(a)`, and every
//! observation, reward and flag must equal Gymnasium's bits. The same file holds
//! `space.seed(s); space.sample()` streams for every space kind.

use std::collections::BTreeMap;

use rlforge_core::numpy_random::Generator;
use rlforge_core::{Action, ActionRef, Dtype, Env, Space, Status};
use rlforge_envs::registry::KwargValue;
use rlforge_envs::{MakeOptions, make};
use serde_json::Value;

fn data() -> Value {
    serde_json::from_str(include_str!("data/gymnasium_episodes.json")).unwrap()
}

fn u32s(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

fn f32_bits(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn options(kwargs: &Value) -> MakeOptions {
    let mut kw = BTreeMap::new();
    for (k, v) in kwargs.as_object().unwrap() {
        let value = match v {
            Value::Bool(b) => KwargValue::Bool(*b),
            Value::Number(n) => KwargValue::Float(n.as_f64().unwrap()),
            Value::String(s) => KwargValue::Text(s.clone()),
            other => panic!("kwarg {k} = {other}"),
        };
        kw.insert(k.clone(), value);
    }
    MakeOptions {
        kwargs: kw,
        ..MakeOptions::default()
    }
}

/// Replays one recorded case through `make(id)`; returns the number of steps checked.
fn replay(id: &str, case: &Value) -> usize {
    let what = format!("{id} {} {}", case["kwargs"], case["actions"]);
    let mut env = make(id, &options(&case["kwargs"])).unwrap_or_else(|e| panic!("{what}: {e}"));
    let space = env.action_space().clone();
    let mut actions = case["action_seed"]
        .as_str()
        .map(|s| Generator::new(s.parse().unwrap()));
    let mut checked = 0;
    for (e, episode) in case["episodes"].as_array().unwrap().iter().enumerate() {
        let seed = episode["seed"].as_str().map(|s| s.parse::<u64>().unwrap());
        let (obs, _) = env.reset(seed).unwrap();
        assert_eq!(
            f32_bits(&obs),
            u32s(&episode["reset_obs"]),
            "{what}: episode {e} reset({seed:?})"
        );
        for (t, step) in episode["steps"].as_array().unwrap().iter().enumerate() {
            let at = format!("{what}: episode {e} (reset {seed:?}) step {t}");
            let recorded = match &step["action"] {
                Value::Array(_) => Action::Continuous(
                    u32s(&step["action"])
                        .into_iter()
                        .map(f32::from_bits)
                        .collect(),
                ),
                a => Action::Discrete(a.as_i64().unwrap()),
            };
            let action = match &mut actions {
                Some(g) => {
                    let a = space.sample(g);
                    match (&a, &recorded) {
                        (Action::Continuous(x), Action::Continuous(y)) => {
                            assert_eq!(f32_bits(x), f32_bits(y), "{at}: sampled action")
                        }
                        _ => assert_eq!(a, recorded, "{at}: sampled action"),
                    }
                    a
                }
                None => recorded,
            };
            let s = env.step(action.as_ref()).unwrap();
            assert_eq!(f32_bits(&s.obs), u32s(&step["obs"]), "{at}: observation");
            assert_eq!(
                s.reward.to_bits(),
                step["reward"].as_u64().unwrap(),
                "{at}: reward {} vs {}",
                s.reward,
                f64::from_bits(step["reward"].as_u64().unwrap())
            );
            let want = Status::from_flags(
                step["terminated"].as_u64() == Some(1),
                step["truncated"].as_u64() == Some(1),
            );
            assert_eq!(s.status, want, "{at}: status");
            checked += 1;
        }
    }
    checked
}

#[test]
fn seeded_gymnasium_episodes_replay_exactly_through_make() {
    let d = data();
    let cases = d["cases"].as_array().unwrap();
    let mut ids = BTreeMap::<String, usize>::new();
    let mut truncated = 0;
    for case in cases {
        let id = case["id"].as_str().unwrap();
        *ids.entry(id.to_owned()).or_default() += replay(id, case);
        for e in case["episodes"].as_array().unwrap() {
            let last = e["steps"].as_array().unwrap().last().unwrap();
            truncated += last["truncated"].as_u64().unwrap() as usize;
        }
        // Gymnasium 1.4 has only Taxi-v4; rlforge's Taxi-v3 is Taxi-v4 without options.
        if id == "Taxi-v4" && case["kwargs"].as_object().unwrap().is_empty() {
            *ids.entry("Taxi-v3".to_owned()).or_default() += replay("Taxi-v3", case);
        }
    }
    assert!(truncated >= 1, "no truncated episode recorded");
    // Every registered id that Gymnasium 1.4 also registers was replayed.
    for spec in rlforge_envs::list() {
        let gymnasium_has = !matches!(
            spec.id,
            "CartPoleNoVel-v1" | "LectureGrid-v0" | "RussellNorvig4x3-v0"
        );
        if gymnasium_has {
            assert!(
                ids.get(spec.id).is_some_and(|&n| n > 0),
                "{} has no recorded episode",
                spec.id
            );
        }
    }
}

/// The rlforge space that the recording script names `name`.
fn space(name: &str) -> Space {
    let inf = f64::INFINITY;
    match name {
        "Discrete(5)" => Space::discrete(5),
        "Discrete(3, start=-2)" => Space::discrete_from(3, -2),
        "Discrete(2**40)" => Space::discrete(1 << 40),
        "Box(-1, 2, (3,), float32)" => Space::box_uniform(-1.0, 2.0, &[3]),
        "Box(-1, 2, (2, 2), float64)" => {
            Space::box_shaped(&[-1.0; 4], &[2.0; 4], &[2, 2], Dtype::F64)
        }
        "Box(mixed, float32)" => Space::box_shaped(
            &[-inf, 0.5, -inf, -3.0, 2.0, -inf],
            &[inf, inf, 4.0, 3.0, inf, inf],
            &[6],
            Dtype::F32,
        ),
        "Box(unbounded, (4,), float32)" => Space::box_uniform(-inf, inf, &[4]),
        "Box(mixed, float64)" => {
            Space::box_shaped(&[1.0, -inf, -inf], &[inf, 0.0, inf], &[3], Dtype::F64)
        }
        "MultiDiscrete([3, 5, 2])" => Space::multi_discrete(&[3, 5, 2]),
        "MultiDiscrete([4, 7], start=[-1, 3])" => {
            rlforge_core::MultiDiscrete::new(vec![4, 7], vec![-1, 3]).map(Space::MultiDiscrete)
        }
        "MultiBinary(5)" => Space::multi_binary(5),
        "MultiBinary(9)" => Space::multi_binary(9),
        other => panic!("unknown space {other}"),
    }
    .unwrap()
}

#[test]
fn seeded_space_samples_equal_gymnasiums() {
    let d = data();
    let cases = d["spaces"].as_array().unwrap();
    assert!(cases.len() >= 40);
    for c in cases {
        let name = c["space"].as_str().unwrap();
        let seed: u128 = c["seed"].as_str().unwrap().parse().unwrap();
        let sp = space(name);
        let f64_box = matches!(&sp, Space::Box(b) if b.dtype() == Dtype::F64);
        let mut g = Generator::new(seed);
        for (k, want) in c["samples"].as_array().unwrap().iter().enumerate() {
            let at = format!("{name} seed {seed} sample {k}");
            match sp.sample(&mut g) {
                Action::Discrete(v) => assert_eq!(vec![v], as_i64s(want), "{at}"),
                Action::MultiDiscrete(v) => assert_eq!(v, as_i64s(want), "{at}"),
                Action::Continuous(x) if f64_box => {
                    // rlforge carries values as f32: Gymnasium's float64 sample, rounded.
                    let want: Vec<u32> = want
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|b| {
                            (f64::from_bits(b.as_str().unwrap().parse().unwrap()) as f32).to_bits()
                        })
                        .collect();
                    assert_eq!(f32_bits(&x), want, "{at}");
                }
                Action::Continuous(x) => assert_eq!(f32_bits(&x), u32s(want), "{at}"),
            }
        }
        assert!(sp.contains(sp.sample(&mut g).as_ref()), "{name}");
    }
    // The unseeded stream is `space.seed(0)`'s.
    let sp = space("Box(mixed, float32)");
    assert_eq!(
        sp.sample(&mut Generator::unseeded()),
        sp.sample(&mut Generator::new(0))
    );
    let _ = ActionRef::Discrete(0);
}

fn as_i64s(v: &Value) -> Vec<i64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect()
}

/// The recorded `reset(seed=s)` observation of CartPole-v1 for each seed in the file.
fn cartpole_resets() -> BTreeMap<u64, Vec<u32>> {
    let d = data();
    let mut out = BTreeMap::new();
    for case in d["cases"].as_array().unwrap() {
        if case["id"] != "CartPole-v1" {
            continue;
        }
        for e in case["episodes"].as_array().unwrap() {
            if let Some(s) = e["seed"].as_str() {
                out.insert(s.parse().unwrap(), u32s(&e["reset_obs"]));
            }
        }
    }
    out
}

#[test]
fn vector_envs_seed_env_i_with_seed_plus_i_as_gymnasium() {
    use rlforge_core::{AutoresetMode, SyncVectorEnv, VectorEnv};
    use rlforge_envs::{CartPole, CartPoleVec, make_typed};
    let resets = cartpole_resets();
    // Seeds 0, 1 and 2 are recorded: `reset(seed=0)` of three envs must give all three.
    let want: Vec<u32> = (0..3).flat_map(|s| resets[&s].clone()).collect();
    let mut fast = CartPoleVec::new(3).unwrap();
    fast.reset(Some(0)).unwrap();
    assert_eq!(f32_bits(fast.observations()), want, "CartPoleVec");
    let envs = (0..3)
        .map(|_| make_typed::<CartPole>("CartPole-v1", &MakeOptions::default()).unwrap())
        .collect();
    let mut sync = SyncVectorEnv::new(envs, AutoresetMode::NextStep).unwrap();
    sync.reset(Some(0)).unwrap();
    assert_eq!(f32_bits(sync.observations()), want, "SyncVectorEnv");
}
