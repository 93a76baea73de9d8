//! rlforge-agents: the policy-gradient family ([`reinforce`], [`actor_critic`], [`a2c`],
//! [`a3c`], [`ppo`]), DQN ([`dqn`] over the [`replay`] buffer) and the pieces they share.
//!
//! | module | owns |
//! |---|---|
//! | [`actor_critic`] | the lecture's batch and online actor-critic (`mode`), Monte Carlo or bootstrapped critic targets, separate actor/critic optimizers or a shared trunk |
//! | [`reinforce`] | REINFORCE over batches of whole episodes: full return or reward-to-go; baselines none, mean, variance-optimal (per parameter or scalar), learned `V(s)` |
//! | [`a3c`] | asynchronous A2C: worker threads with their own envs and network copies applying gradients to lock-guarded shared parameters + optimizer; deterministic with one worker |
//! | [`dqn`] | DQN as SB3's: ε-greedy rollouts into a replay buffer, Huber TD loss against a hard-copied or Polyak target network; Double DQN and dueling head as options |
//! | [`replay`] | [`ReplayBuffer`](replay::ReplayBuffer): uniform ring of transitions, SB3's timeout handling, byte-exact state |
//! | [`gae`] | `gae`, `n_step_returns`, `explained_variance`; truncation bootstraps from `V(final obs)` (SB3 #633) |
//! | [`policy`] | [`Policy`](policy::Policy): `ActorCritic` + Categorical / DiagGaussian from the spaces; `act`, `predict`, `values`, `evaluate_actions` + `backward` |
//! | [`rollout`] | [`RolloutBuffer`](rollout::RolloutBuffer), [`Collector`](rollout::Collector) over a `SameStep` vector env, [`Normalizer`](rollout::Normalizer) |
//! | [`eval`] | `evaluate(policy, env_id, n_episodes, deterministic, seed, normalizer) -> EvalResult` |
//! | [`checkpoint`] | whole training state in one atomically written safetensors file |
//! | [`train`] | vector-env construction, [`UpdateMetrics`](train::UpdateMetrics), the [`Callback`](train::Callback) hook with early stop, [`TrainResult`](train::TrainResult) |
//! | [`tabular`] | a trained agent on a tabular MDP against value iteration and exact `V^π` |
//! | [`td`] | tabular TD: TD(0) and TD(λ) evaluation (accumulating / replacing traces), Q-learning, SARSA, Expected SARSA, n-step SARSA; ε-greedy with schedules |
//! | [`algo`] | [`Algo`](algo::Algo) names and [`AlgoConfig`](algo::AlgoConfig): one front over every algorithm's config and `train_with` |
//! | [`config`] | `--set key=value` overrides (`set_field`), key aliases, range checks, [`RunConfig`](config::RunConfig) |
//!
//! Run folders, presets, TensorBoard events and curves live in `rlforge-run`, apart from the
//! algorithms.
//!
//! Every `Algorithm::train(config, seed)` is a pure function of its arguments: bit-identical results
//! run to run and at any env thread count (A3C: with one worker; with several, the order in
//! which their gradients are applied varies, see [`a3c`]).
//!
//! ```no_run
//! use rlforge_agents::Algorithm;
//! use rlforge_agents::eval::evaluate;
//! use rlforge_agents::ppo::{Ppo, PpoConfig};
//! # fn main() -> rlforge_agents::Result<()> {
//! let mut config = PpoConfig::zoo_cartpole();
//! config.set("total_timesteps", "50000")?;
//! let mut result = Ppo::train(&config, 0)?;
//! let eval = evaluate(&mut result.policy, "CartPole-v1", 10, true, 0, Some(&result.normalizer))?;
//! println!("mean return {}", eval.mean);
//! # Ok(())
//! # }
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod a2c;
pub mod a3c;
pub mod actor_critic;
pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod dqn;
pub mod error;
pub mod eval;
pub mod gae;
pub mod policy;
pub mod ppo;
pub mod reinforce;
pub mod replay;
pub mod rollout;
#[cfg(test)]
mod sb3_reference;
pub mod tabular;
pub mod td;
pub mod train;

pub use algo::Algorithm;
pub use error::{AgentsError, Result};
