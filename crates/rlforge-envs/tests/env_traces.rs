//! Replays the Gymnasium traces through the `Env` API of the registered envs
//! (`make_typed`, i.e. with the registry's `TimeLimit`): observations, rewards and the
//! terminated/truncated status of every step must equal Gymnasium's, bit for bit, and the
//! spaces must equal Gymnasium's exactly.

mod common;

use common::*;
use rlforge_core::{ActionRef, Env, Space, Status};
use rlforge_envs::registry::RegisteredEnv;
use rlforge_envs::{
    Acrobot, CartPole, MakeOptions, MountainCar, MountainCarContinuous, Pendulum, make_typed,
};
use serde_json::Value;

/// Access to the start state, to put the env where Gymnasium's trace starts.
trait StartState {
    fn set_state(&mut self, s: &[f64], is_f32: bool);
    fn state(&self) -> Vec<f64>;
}

impl StartState for CartPole {
    fn set_state(&mut self, s: &[f64], _: bool) {
        self.dynamics.state.copy_from_slice(s);
    }
    fn state(&self) -> Vec<f64> {
        self.dynamics.state.to_vec()
    }
}

impl StartState for MountainCar {
    fn set_state(&mut self, s: &[f64], _: bool) {
        self.dynamics.state.copy_from_slice(s);
    }
    fn state(&self) -> Vec<f64> {
        self.dynamics.state.to_vec()
    }
}

impl StartState for MountainCarContinuous {
    fn set_state(&mut self, s: &[f64], is_f32: bool) {
        self.dynamics.state.copy_from_slice(s);
        self.dynamics.state_is_f32 = is_f32;
    }
    fn state(&self) -> Vec<f64> {
        self.dynamics.state.to_vec()
    }
}

impl StartState for Acrobot {
    fn set_state(&mut self, s: &[f64], _: bool) {
        self.dynamics.state.copy_from_slice(s);
    }
    fn state(&self) -> Vec<f64> {
        self.dynamics.state.to_vec()
    }
}

impl StartState for Pendulum {
    fn set_state(&mut self, s: &[f64], _: bool) {
        self.dynamics.state.copy_from_slice(s);
    }
    fn state(&self) -> Vec<f64> {
        self.dynamics.state.to_vec()
    }
}

fn check_space(stem: &str, which: &str, ours: &Space, theirs: &Value) {
    match theirs["type"].as_str() {
        Some("Discrete") => {
            let d = ours
                .as_discrete()
                .unwrap_or_else(|| panic!("{stem}: {which} not Discrete"));
            assert_eq!(d.n(), theirs["n"].as_u64().unwrap(), "{stem} {which} n");
            assert_eq!(
                d.start(),
                theirs["start"].as_i64().unwrap(),
                "{stem} {which} start"
            );
        }
        Some("Box") => {
            assert_eq!(theirs["dtype"], "float32");
            let b = ours
                .as_box()
                .unwrap_or_else(|| panic!("{stem}: {which} not Box"));
            let shape: Vec<usize> = theirs["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect();
            assert_eq!(b.shape(), &shape[..], "{stem} {which} shape");
            assert!(
                same_bits(b.low(), &hex_vec(&theirs["low"])),
                "{stem} {which} low {:?}",
                b.low()
            );
            assert!(
                same_bits(b.high(), &hex_vec(&theirs["high"])),
                "{stem} {which} high {:?}",
                b.high()
            );
        }
        other => panic!("{stem}: unknown space type {other:?}"),
    }
}

fn replay<E: RegisteredEnv + StartState>(stem: &str, id: &str) {
    let trace = load(stem);
    assert_eq!(trace["env_id"], id);
    let mut env = make_typed::<E>(id, &MakeOptions::default()).expect("registered");
    assert_eq!(
        Some(env.max_episode_steps()),
        trace["max_episode_steps"].as_u64(),
        "{id}"
    );
    check_space(
        stem,
        "observation",
        env.observation_space(),
        &trace["observation_space"],
    );
    check_space(stem, "action", env.action_space(), &trace["action_space"]);
    let continuous = env.action_space().as_box().is_some();
    let mut steps = 0;
    for ep in trace["episodes"].as_array().unwrap() {
        let name = ep["name"].as_str().unwrap();
        let states = hex_rows(&ep["states"]);
        let obs = hex_rows(&ep["obs"]);
        let rewards = hex_vec(&ep["rewards"]);
        let term = flags(&ep["terminated"]);
        let trunc = flags(&ep["truncated"]);
        env.reset(Some(0)).unwrap();
        env.inner_mut()
            .set_state(&states[0], ep["initial_state_dtype"] == "float32");
        let n = obs.len();
        for t in 0..n {
            let step = if continuous {
                let a = f32_actions(&ep["actions"])[t];
                env.step(ActionRef::Continuous(&[a])).unwrap()
            } else {
                let a = int_actions(&ep["actions"])[t];
                env.step(ActionRef::Discrete(a)).unwrap()
            };
            let got: Vec<f64> = step.obs.iter().map(|&v| v as f64).collect();
            assert!(
                same_bits(&got, &obs[t]),
                "{id} {name} step {t}: obs {got:?} vs {:?}",
                obs[t]
            );
            assert_eq!(
                step.reward.to_bits(),
                rewards[t].to_bits(),
                "{id} {name} step {t}: reward"
            );
            assert_eq!(
                step.status,
                Status::from_flags(term[t], trunc[t]),
                "{id} {name} step {t}: status (terminated {}, truncated {})",
                term[t],
                trunc[t]
            );
            assert!(
                same_bits(&env.inner().state(), &states[t + 1]),
                "{id} {name} step {t}: state"
            );
            steps += 1;
        }
        assert!(
            step_is_final(&trunc, &term),
            "{id} {name}: trace does not end an episode"
        );
    }
    eprintln!("{id}: {steps} steps through the Env API bit-exact");
}

fn step_is_final(trunc: &[bool], term: &[bool]) -> bool {
    trunc.last().copied().unwrap_or(false) || term.last().copied().unwrap_or(false)
}

#[test]
fn cartpole_v1_env_matches_gymnasium() {
    replay::<CartPole>("cartpole", "CartPole-v1");
}

#[test]
fn mountain_car_v0_env_matches_gymnasium() {
    replay::<MountainCar>("mountain_car", "MountainCar-v0");
}

#[test]
fn mountain_car_continuous_v0_env_matches_gymnasium() {
    replay::<MountainCarContinuous>("mountain_car_continuous", "MountainCarContinuous-v0");
}

#[test]
fn acrobot_v1_env_matches_gymnasium() {
    replay::<Acrobot>("acrobot", "Acrobot-v1");
}

#[test]
fn pendulum_v1_env_matches_gymnasium() {
    replay::<Pendulum>("pendulum", "Pendulum-v1");
}
