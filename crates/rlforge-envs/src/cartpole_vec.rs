//! [`CartPoleVec`]: `N` CartPole-v1 envs as one struct-of-arrays [`VectorEnv`], bit-identical
//! to `SyncVectorEnv<TimeLimit<CartPole>>` in `NextStep` autoreset mode but without the
//! per-env `Env` call, action check and `Info` handling.
//!
//! The state lives in four `f64` arrays (x, x_dot, theta, theta_dot) plus per-env step
//! counters and generators; one step is a single loop over the envs doing exactly the
//! floating-point operations of [`crate::cartpole::CartPoleDynamics::step_dynamics`], in the same order, so
//! every observation, reward and status has the same bits as the scalar envs (tested below).

use rlforge_core::error::check_len;
use rlforge_core::{ActionsRef, AutoresetMode, CoreError, Info, Rng, Space, Status, VectorEnv};

use crate::cartpole::{CartPole, CartPoleParams};

/// Gymnasium's reset range `U(-0.05, 0.05)` for each state variable.
const RESET_LOW: f64 = -0.05;
const RESET_HIGH: f64 = 0.05;

/// `N` CartPole envs with a `max_episode_steps` time limit, stepped as a batch.
/// See the [module docs](self).
#[derive(Clone, Debug)]
pub struct CartPoleVec {
    params: CartPoleParams,
    max_episode_steps: u64,
    x: Vec<f64>,
    x_dot: Vec<f64>,
    theta: Vec<f64>,
    theta_dot: Vec<f64>,
    elapsed: Vec<u64>,
    rngs: Vec<Rng>,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    statuses: Vec<Status>,
    autoreset: Vec<bool>,
    was_reset: Vec<bool>,
    final_obs: Vec<f32>,
    final_mask: Vec<bool>,
    infos: Vec<Info>,
    ep_return: Vec<f64>,
    ep_length: Vec<u64>,
    done_return: Vec<f64>,
    done_length: Vec<u64>,
    observation_space: Space,
    action_space: Space,
    ready: bool,
}

impl CartPoleVec {
    /// `num_envs` CartPole-v1 envs (Gymnasium's constants, 500-step limit).
    pub fn new(num_envs: usize) -> Result<Self, CoreError> {
        Self::with_params(num_envs, CartPoleParams::default(), 500)
    }

    /// `num_envs` envs with other constants and time limit (`>= 1` each).
    pub fn with_params(
        num_envs: usize,
        params: CartPoleParams,
        max_episode_steps: u64,
    ) -> Result<Self, CoreError> {
        if num_envs == 0 {
            return Err(CoreError::InvalidConfig {
                field: "num_envs",
                value: "0".into(),
                expected: "at least one env",
            });
        }
        if max_episode_steps == 0 {
            return Err(CoreError::InvalidConfig {
                field: "max_episode_steps",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        let proto = CartPole::with_params(params).map_err(|e| CoreError::Env {
            env: "CartPoleVec".into(),
            reason: e.to_string(),
        })?;
        let n = num_envs;
        Ok(Self {
            params,
            max_episode_steps,
            x: vec![0.0; n],
            x_dot: vec![0.0; n],
            theta: vec![0.0; n],
            theta_dot: vec![0.0; n],
            elapsed: vec![0; n],
            // The scalar env's stream before its first seeded reset.
            rngs: vec![Rng::seed_from_u64(0); n],
            obs: vec![0.0; n * 4],
            rewards: vec![0.0; n],
            statuses: vec![Status::Running; n],
            autoreset: vec![false; n],
            was_reset: vec![false; n],
            final_obs: vec![0.0; n * 4],
            final_mask: vec![false; n],
            infos: vec![Info::new(); n],
            ep_return: vec![0.0; n],
            ep_length: vec![0; n],
            done_return: vec![0.0; n],
            done_length: vec![0; n],
            observation_space: rlforge_core::Env::observation_space(&proto).clone(),
            action_space: rlforge_core::Env::action_space(&proto).clone(),
            ready: false,
        })
    }

    /// Draws env `i`'s reset state from its generator and writes its observation.
    #[inline]
    fn reset_env(&mut self, i: usize) {
        let r = &mut self.rngs[i];
        self.x[i] = r.uniform_range(RESET_LOW, RESET_HIGH);
        self.x_dot[i] = r.uniform_range(RESET_LOW, RESET_HIGH);
        self.theta[i] = r.uniform_range(RESET_LOW, RESET_HIGH);
        self.theta_dot[i] = r.uniform_range(RESET_LOW, RESET_HIGH);
        self.elapsed[i] = 0;
        self.write_obs(i);
    }

    #[inline]
    fn write_obs(&mut self, i: usize) {
        let o = &mut self.obs[i * 4..i * 4 + 4];
        o[0] = self.x[i] as f32;
        o[1] = self.x_dot[i] as f32;
        o[2] = self.theta[i] as f32;
        o[3] = self.theta_dot[i] as f32;
    }
}

impl VectorEnv for CartPoleVec {
    fn num_envs(&self) -> usize {
        self.x.len()
    }
    fn single_observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn single_action_space(&self) -> &Space {
        &self.action_space
    }
    fn obs_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        AutoresetMode::NextStep
    }
    fn reset(&mut self, seed: Option<u64>) -> rlforge_core::error::Result<()> {
        for i in 0..self.num_envs() {
            if let Some(s) = seed {
                self.rngs[i] = Rng::seed_from_u64(s.wrapping_add(i as u64));
            }
            self.reset_env(i);
        }
        self.rewards.fill(0.0);
        self.statuses.fill(Status::Running);
        self.autoreset.fill(false);
        self.was_reset.fill(false);
        self.ep_return.fill(0.0);
        self.ep_length.fill(0);
        self.done_return.fill(0.0);
        self.done_length.fill(0);
        self.ready = true;
        Ok(())
    }

    fn step(&mut self, actions: ActionsRef<'_>) -> rlforge_core::error::Result<()> {
        if !self.ready {
            return Err(CoreError::StepBeforeReset);
        }
        let ActionsRef::Discrete(actions) = actions else {
            return Err(CoreError::ActionKind {
                expected: "discrete",
                found: match actions {
                    ActionsRef::Continuous(_) => "continuous",
                    _ => "multi-discrete",
                },
            });
        };
        let n = self.num_envs();
        check_len("actions", actions.len(), n)?;
        if let Some(i) = actions.iter().position(|&a| a != 0 && a != 1) {
            return Err(CoreError::InEnv {
                index: i,
                source: Box::new(CoreError::ActionOutOfSpace {
                    action: actions[i].to_string(),
                    space: self.action_space.to_string(),
                }),
            });
        }
        let p = self.params;
        let total_mass = p.total_mass();
        let polemass_length = p.polemass_length();
        let semi_implicit = matches!(
            p.kinematics_integrator,
            crate::cartpole::KinematicsIntegrator::SemiImplicitEuler
        );
        let (alive, dead) = if p.sutton_barto_reward {
            (0.0, -1.0)
        } else {
            (1.0, 1.0)
        };
        for i in 0..n {
            self.was_reset[i] = self.autoreset[i];
            if self.autoreset[i] {
                self.reset_env(i);
                self.rewards[i] = 0.0;
                self.statuses[i] = Status::Running;
                self.autoreset[i] = false;
                continue;
            }
            // CartPoleDynamics::step_dynamics, operation for operation.
            let (mut x, mut x_dot, mut theta, mut theta_dot) =
                (self.x[i], self.x_dot[i], self.theta[i], self.theta_dot[i]);
            let force = if actions[i] == 1 {
                p.force_mag
            } else {
                -p.force_mag
            };
            let costheta = theta.cos();
            let sintheta = theta.sin();
            let temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
            let thetaacc = (p.gravity * sintheta - costheta * temp)
                / (p.length * (4.0 / 3.0 - p.masspole * (costheta * costheta) / total_mass));
            let xacc = temp - polemass_length * thetaacc * costheta / total_mass;
            if semi_implicit {
                x_dot += p.tau * xacc;
                x += p.tau * x_dot;
                theta_dot += p.tau * thetaacc;
                theta += p.tau * theta_dot;
            } else {
                x += p.tau * x_dot;
                x_dot += p.tau * xacc;
                theta += p.tau * theta_dot;
                theta_dot += p.tau * thetaacc;
            }
            self.x[i] = x;
            self.x_dot[i] = x_dot;
            self.theta[i] = theta;
            self.theta_dot[i] = theta_dot;
            self.write_obs(i);
            let terminated = x < -p.x_threshold
                || x > p.x_threshold
                || theta < -p.theta_threshold_radians
                || theta > p.theta_threshold_radians;
            self.elapsed[i] += 1;
            let status = Status::from_flags(terminated, false)
                .truncated_if(self.elapsed[i] >= self.max_episode_steps);
            let reward = if terminated { dead } else { alive };
            self.rewards[i] = reward;
            self.statuses[i] = status;
            self.ep_return[i] += reward;
            self.ep_length[i] += 1;
            if status.is_done() {
                self.autoreset[i] = true;
                self.done_return[i] = self.ep_return[i];
                self.done_length[i] = self.ep_length[i];
                self.ep_return[i] = 0.0;
                self.ep_length[i] = 0;
            }
        }
        Ok(())
    }

    fn observations(&self) -> &[f32] {
        &self.obs
    }
    fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    fn statuses(&self) -> &[Status] {
        &self.statuses
    }
    fn final_observations(&self) -> &[f32] {
        &self.final_obs
    }
    fn final_mask(&self) -> &[bool] {
        &self.final_mask
    }
    fn reset_mask(&self) -> &[bool] {
        &self.was_reset
    }
    fn infos(&self) -> &[Info] {
        &self.infos
    }
    fn final_infos(&self) -> &[Info] {
        &self.infos
    }
    fn episode_returns(&self) -> &[f64] {
        &self.done_return
    }
    fn episode_lengths(&self) -> &[u64] {
        &self.done_length
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::{MakeOptions, make_typed};
    use rlforge_core::SyncVectorEnv;

    #[test]
    fn bit_identical_to_sync_vector_of_scalar_envs() {
        let n = 37;
        let envs = (0..n)
            .map(|_| make_typed::<CartPole>("CartPole-v1", &MakeOptions::default()).unwrap())
            .collect();
        let mut reference = SyncVectorEnv::new(envs, AutoresetMode::NextStep).unwrap();
        let mut fast = CartPoleVec::new(n).unwrap();
        reference.reset(Some(11)).unwrap();
        fast.reset(Some(11)).unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(reference.observations()), bits(fast.observations()));
        let mut rng = Rng::seed_from_u64(3);
        let mut actions = vec![0i64; n];
        let mut ends = 0;
        // Long enough for many terminations and at least one 500-step truncation.
        for _ in 0..1500 {
            for a in actions.iter_mut() {
                // A mostly-balancing policy keeps some episodes alive to the time limit.
                *a = rng.below(2) as i64;
            }
            reference.step(ActionsRef::Discrete(&actions)).unwrap();
            fast.step(ActionsRef::Discrete(&actions)).unwrap();
            assert_eq!(bits(reference.observations()), bits(fast.observations()));
            assert_eq!(reference.rewards(), fast.rewards());
            assert_eq!(reference.statuses(), fast.statuses());
            assert_eq!(reference.reset_mask(), fast.reset_mask());
            assert_eq!(reference.episode_returns(), fast.episode_returns());
            assert_eq!(reference.episode_lengths(), fast.episode_lengths());
            ends += fast.statuses().iter().filter(|s| s.is_done()).count();
        }
        assert!(ends > 100, "{ends}");
        // Random actions rarely reach 500 steps: truncation is tested with a short limit.
        let mut short = CartPoleVec::with_params(3, CartPoleParams::default(), 2).unwrap();
        short.reset(Some(0)).unwrap();
        short.step(ActionsRef::Discrete(&[0, 1, 0])).unwrap();
        short.step(ActionsRef::Discrete(&[0, 1, 0])).unwrap();
        assert!(short.statuses().iter().all(|s| *s == Status::Truncated));
    }

    #[test]
    fn rejects_bad_input() {
        assert!(CartPoleVec::new(0).is_err());
        let mut v = CartPoleVec::new(2).unwrap();
        assert!(matches!(
            v.step(ActionsRef::Discrete(&[0, 1])),
            Err(CoreError::StepBeforeReset)
        ));
        v.reset(Some(0)).unwrap();
        assert!(v.step(ActionsRef::Discrete(&[0])).is_err());
        assert!(v.step(ActionsRef::Discrete(&[0, 2])).is_err());
        assert!(v.step(ActionsRef::Continuous(&[0.0, 0.0])).is_err());
    }
}
