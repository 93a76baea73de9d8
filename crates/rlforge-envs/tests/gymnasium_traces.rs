//! Replays Gymnasium 1.x reference traces (tests/data/gymnasium, made by
//! scripts/gen_gymnasium_traces.py) through the dynamics structs.
//!
//! * Every single step, started from Gymnasium's recorded state, must give the same bits
//!   (state, float32 observation, reward, terminated). Bit-exactness relies on the same C
//!   library `sin`/`cos`/`pow` (glibc on x86-64) as the NumPy that wrote the trace; the
//!   1e-12 tolerance of the task is checked as well and reported separately.
//! * Whole trajectories, started from the first state and driven by the recorded actions,
//!   must stay within 1e-6 of Gymnasium's states with identical rewards and flags.

mod common;

use common::*;
use rlforge_envs::acrobot::AcrobotDynamics;
use rlforge_envs::cartpole::CartPoleDynamics;
use rlforge_envs::mountain_car::MountainCarDynamics;
use rlforge_envs::mountain_car_continuous::MountainCarContinuousDynamics;
use rlforge_envs::pendulum::PendulumDynamics;
use serde_json::Value;

/// What one Gymnasium step produced.
#[derive(Debug)]
struct Outcome {
    state: Vec<f64>,
    obs: Vec<f32>,
    reward: f64,
    terminated: bool,
}

/// An action as written in a trace.
#[derive(Clone, Copy, Debug)]
enum Act {
    Discrete(i64),
    Continuous(f32),
}

/// One env's single-step function: (state before, whether it is float32, action).
type StepFn = fn(&[f64], bool, Act) -> Outcome;

fn discrete(a: Act) -> i64 {
    match a {
        Act::Discrete(a) => a,
        Act::Continuous(_) => panic!("discrete env given a continuous action"),
    }
}

fn continuous(a: Act) -> f32 {
    match a {
        Act::Continuous(a) => a,
        Act::Discrete(_) => panic!("continuous env given a discrete action"),
    }
}

fn cartpole_step(s: &[f64], _: bool, a: Act) -> Outcome {
    let mut d = CartPoleDynamics::default();
    d.state.copy_from_slice(s);
    let terminated = d.step_dynamics(discrete(a) == 1);
    Outcome {
        state: d.state.to_vec(),
        obs: d.observation().to_vec(),
        // The traces stop at the first termination, where Gymnasium still pays +1.
        reward: 1.0,
        terminated,
    }
}

fn mountain_car_step(s: &[f64], _: bool, a: Act) -> Outcome {
    let mut d = MountainCarDynamics::default();
    d.state.copy_from_slice(s);
    let terminated = d.step_dynamics(discrete(a));
    Outcome {
        state: d.state.to_vec(),
        obs: d.observation().to_vec(),
        reward: -1.0,
        terminated,
    }
}

fn mcc_step(s: &[f64], is_f32: bool, a: Act) -> Outcome {
    let mut d = MountainCarContinuousDynamics::default();
    d.state.copy_from_slice(s);
    d.state_is_f32 = is_f32;
    let (reward, terminated) = d.step_dynamics(continuous(a));
    Outcome {
        state: d.state.to_vec(),
        obs: d.observation().to_vec(),
        reward,
        terminated,
    }
}

fn acrobot_step(s: &[f64], _: bool, a: Act) -> Outcome {
    let mut d = AcrobotDynamics::default();
    d.state.copy_from_slice(s);
    let torque = d.params.avail_torque[discrete(a) as usize];
    let terminated = d.step_dynamics(torque);
    Outcome {
        state: d.state.to_vec(),
        obs: d.observation().to_vec(),
        reward: if terminated { 0.0 } else { -1.0 },
        terminated,
    }
}

fn pendulum_step(s: &[f64], _: bool, a: Act) -> Outcome {
    let mut d = PendulumDynamics::default();
    d.state.copy_from_slice(s);
    let reward = d.step_dynamics(continuous(a));
    Outcome {
        state: d.state.to_vec(),
        obs: d.observation().to_vec(),
        reward,
        terminated: false,
    }
}

fn actions(v: &Value) -> Vec<Act> {
    let arr = v.as_array().expect("actions");
    if arr.first().is_some_and(Value::is_string) {
        f32_actions(v).into_iter().map(Act::Continuous).collect()
    } else {
        int_actions(v).into_iter().map(Act::Discrete).collect()
    }
}

/// One recorded step: state before, float32-ness, action, and Gymnasium's outcome.
struct Recorded {
    before: Vec<f64>,
    before_f32: bool,
    action: Act,
    after: Vec<f64>,
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    where_: String,
}

/// Every step of every episode plus the `single_steps` cases of a trace.
fn recorded_steps(trace: &Value) -> Vec<Recorded> {
    let mut out = Vec::new();
    for ep in trace["episodes"].as_array().expect("episodes") {
        let name = ep["name"].as_str().expect("name");
        let states = hex_rows(&ep["states"]);
        let obs = hex_rows(&ep["obs"]);
        let rewards = hex_vec(&ep["rewards"]);
        let term = flags(&ep["terminated"]);
        let acts = actions(&ep["actions"]);
        let initial_f32 = ep["initial_state_dtype"] == "float32";
        for t in 0..acts.len() {
            out.push(Recorded {
                before: states[t].clone(),
                // Only MountainCarContinuous cares: it stores float32 after every step.
                before_f32: if t == 0 { initial_f32 } else { true },
                action: acts[t],
                after: states[t + 1].clone(),
                obs: obs[t].clone(),
                reward: rewards[t],
                terminated: term[t],
                where_: format!("episode {name} step {t}"),
            });
        }
    }
    let ss = &trace["single_steps"];
    let states = hex_rows(&ss["states"]);
    let next = hex_rows(&ss["next_states"]);
    let obs = hex_rows(&ss["obs"]);
    let rewards = hex_vec(&ss["rewards"]);
    let term = flags(&ss["terminated"]);
    let acts = actions(&ss["actions"]);
    let dtypes = ss["dtypes"].as_array().expect("dtypes");
    for i in 0..acts.len() {
        out.push(Recorded {
            before: states[i].clone(),
            before_f32: dtypes[i] == "float32",
            action: acts[i],
            after: next[i].clone(),
            obs: obs[i].clone(),
            reward: rewards[i],
            terminated: term[i],
            where_: format!("single step {i}"),
        });
    }
    out
}

/// Checks every recorded step; returns (steps, bit-exact steps).
fn check_single_steps(stem: &str, step: StepFn) -> (usize, usize) {
    let trace = load(stem);
    let steps = recorded_steps(&trace);
    assert!(steps.len() > 100, "{stem}: too few steps in trace");
    let mut exact = 0;
    for r in &steps {
        let got = step(&r.before, r.before_f32, r.action);
        for (i, (&g, &w)) in got.state.iter().zip(&r.after).enumerate() {
            assert!(
                close(g, w, 1e-12),
                "{stem} {}: state[{i}] = {g:e}, Gymnasium {w:e} (from {:?}, action {:?})",
                r.where_,
                r.before,
                r.action
            );
        }
        let got_obs: Vec<f64> = got.obs.iter().map(|&v| v as f64).collect();
        for (i, (&g, &w)) in got_obs.iter().zip(&r.obs).enumerate() {
            assert!(
                close(g, w, 1e-6),
                "{stem} {}: obs[{i}] = {g:e}, Gymnasium {w:e}",
                r.where_
            );
        }
        assert!(
            close(got.reward, r.reward, 1e-12),
            "{stem} {}: reward {} vs Gymnasium {}",
            r.where_,
            got.reward,
            r.reward
        );
        assert_eq!(
            got.terminated, r.terminated,
            "{stem} {}: terminated",
            r.where_
        );
        if same_bits(&got.state, &r.after)
            && same_bits(&got_obs, &r.obs)
            && got.reward.to_bits() == r.reward.to_bits()
        {
            exact += 1;
        }
    }
    eprintln!("{stem}: {exact}/{} single steps bit-exact", steps.len());
    (steps.len(), exact)
}

/// Rolls each episode out from its first state; returns, per episode, the number of steps
/// whose state stayed within 1e-6 of Gymnasium's and the episode length.
fn check_trajectories(stem: &str, step: StepFn, require_full: bool) -> Vec<(String, usize, usize)> {
    let trace = load(stem);
    let mut report = Vec::new();
    for ep in trace["episodes"].as_array().expect("episodes") {
        let name = ep["name"].as_str().expect("name").to_owned();
        let states = hex_rows(&ep["states"]);
        let rewards = hex_vec(&ep["rewards"]);
        let term = flags(&ep["terminated"]);
        let acts = actions(&ep["actions"]);
        let mut s = states[0].clone();
        let mut is_f32 = ep["initial_state_dtype"] == "float32";
        let mut agree = acts.len();
        for t in 0..acts.len() {
            let got = step(&s, is_f32, acts[t]);
            let within = got
                .state
                .iter()
                .zip(&states[t + 1])
                .all(|(&g, &w)| close(g, w, 1e-6));
            if !within {
                agree = t;
                break;
            }
            assert_eq!(got.reward, rewards[t], "{stem} {name} step {t}: reward");
            assert_eq!(
                got.terminated, term[t],
                "{stem} {name} step {t}: terminated"
            );
            s = got.state;
            is_f32 = true;
        }
        if require_full {
            assert_eq!(
                agree,
                acts.len(),
                "{stem} {name}: diverged beyond 1e-6 at step {agree}"
            );
        }
        eprintln!(
            "{stem} {name}: trajectory within 1e-6 for {agree}/{} steps",
            acts.len()
        );
        report.push((name, agree, acts.len()));
    }
    report
}

fn check_env(stem: &str, step: StepFn) {
    let (n, exact) = check_single_steps(stem, step);
    assert_eq!(
        exact,
        n,
        "{stem}: {} of {n} steps are not bit-exact",
        n - exact
    );
    check_trajectories(stem, step, true);
}

#[test]
fn cartpole_matches_gymnasium() {
    check_env("cartpole", cartpole_step);
}

#[test]
fn mountain_car_matches_gymnasium() {
    check_env("mountain_car", mountain_car_step);
}

#[test]
fn mountain_car_continuous_matches_gymnasium() {
    check_env("mountain_car_continuous", mcc_step);
}

#[test]
fn acrobot_matches_gymnasium() {
    check_env("acrobot", acrobot_step);
}

#[test]
fn pendulum_matches_gymnasium() {
    check_env("pendulum", pendulum_step);
}

/// Informative, not a requirement: how long would Acrobot's trajectories stay within 1e-6
/// of Gymnasium's if one step were off by one ulp (e.g. another libm)? Perturbs the start
/// state by 1 ulp and counts the agreeing steps of each 500-step episode.
#[test]
fn acrobot_one_ulp_sensitivity() {
    let trace = load("acrobot");
    for ep in trace["episodes"].as_array().expect("episodes") {
        let states = hex_rows(&ep["states"]);
        let acts = actions(&ep["actions"]);
        let mut s = states[0].clone();
        s[0] = s[0].next_up();
        let mut agree = acts.len();
        for t in 0..acts.len() {
            s = acrobot_step(&s, false, acts[t]).state;
            if !s
                .iter()
                .zip(&states[t + 1])
                .all(|(&g, &w)| close(g, w, 1e-6))
            {
                agree = t;
                break;
            }
        }
        eprintln!(
            "acrobot {}: with a 1-ulp start perturbation, within 1e-6 for {agree}/{} steps",
            ep["name"].as_str().unwrap_or("?"),
            acts.len()
        );
        assert!(agree > 0);
    }
}
