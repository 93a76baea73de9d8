//! rlforge-core: the environment API ([`Env`], [`Status`], [`Space`]), the seeded [`Rng`],
//! wrappers, vector environments and the environment checker, with Gymnasium 1.x
//! semantics. It knows nothing of networks or files.
//!
//! # Design
//! * **Values.** Observations are flat `f32` buffers ([`Space::buffer_len`] elements; a
//!   `Discrete` observation is its value as one `f32`, and
//!   [`FlattenObservation`](wrappers::FlattenObservation) one-hot encodes it). Actions are
//!   [`ActionRef`]s: `Discrete(i64)`, `Continuous(&[f32])` or `MultiDiscrete(&[i64])`.
//!   Rewards are `f64`. Spaces are values with validating constructors
//!   ([`Space::discrete`], [`Space::box_f32`], ...), so an invalid space cannot exist.
//! * **Status.** `step` returns one [`Status`]: `Running`, `Terminated` (a terminal state:
//!   do not bootstrap) or `Truncated` (cut off, e.g. by [`TimeLimit`](wrappers::TimeLimit):
//!   bootstrap from the final observation). When both apply, termination wins.
//! * **Seeding.** Every env owns a NumPy-compatible
//!   [`Generator`](numpy_random::Generator). `reset(Some(seed))` reseeds it as Gymnasium's
//!   `np_random(seed)` does, so an episode stream is a function of the seed and equals
//!   Gymnasium's; `reset(None)` continues the stream (before any seeded reset it is
//!   [`Generator::unseeded`](numpy_random::Generator::unseeded), `np_random(0)`, where
//!   Gymnasium uses OS entropy). [`Space::sample`] takes the generator that Gymnasium's
//!   `space.seed(s)` would own. A vector env's `reset(Some(seed))` seeds env `i` with
//!   `seed + i`; its autoresets pass `None`. Agents draw from rlforge's own [`Rng`].
//! * **Hot path.** [`Env::step_into`]/[`Env::reset_into`] write into caller buffers and
//!   return [`StepInfo`] `{ reward, status }`; `step`/`reset` are allocating conveniences.
//!   [`SyncVectorEnv<E>`](SyncVectorEnv) and [`ThreadedVectorEnv<E>`](ThreadedVectorEnv) are
//!   generic over a concrete `E` (monomorphised, no dynamic dispatch) and step into one
//!   contiguous `[num_envs * obs_dim]` buffer with no allocation per step; the threaded one
//!   is bit-identical to the sync one at any thread count.
//! * **Autoreset** ([`AutoresetMode`]): `NextStep` (Gymnasium 1.x default: the step after an
//!   episode ends resets that env and returns the reset observation with reward 0 and
//!   `Running`, ignoring its action) or `SameStep` (reset at once; the final observation is
//!   kept in [`VectorEnv::final_observations`] with a mask).
//! * **Object safety.** `Box<dyn Env>` is an `Env` (registries), and every wrapper is a
//!   generic struct over `E: Env`, so it can wrap either a concrete env or a boxed one.
//! * **Errors.** One [`CoreError`] enum; misuse and bad input are `Err`, never panics.
//!   [`check_env`] reports contract violations as typed [`Finding`]s.
//!
//! # Example
//! ```
//! use rlforge_core::testing::TwoStateMdp;
//! use rlforge_core::wrappers::{RecordEpisodeStatistics, TimeLimit, EPISODE_RETURN};
//! use rlforge_core::{ActionRef, ActionsRef, AutoresetMode, Env, SyncVectorEnv, VectorEnv};
//!
//! # fn main() -> Result<(), rlforge_core::CoreError> {
//! let mut env = RecordEpisodeStatistics::new(TimeLimit::new(TwoStateMdp::new(0.9)?, 3)?);
//! let (obs, _info) = env.reset(Some(42))?;
//! assert_eq!(obs.len(), 1);
//! let mut last = env.step(ActionRef::Discrete(1))?;
//! while !last.status.is_done() {
//!     last = env.step(ActionRef::Discrete(1))?;
//! }
//! assert!(last.status.is_truncated() && last.info.contains_key(EPISODE_RETURN));
//!
//! let envs = (0..4).map(|_| TimeLimit::new(TwoStateMdp::new(0.9).unwrap(), 3).unwrap()).collect();
//! let mut vec_env = SyncVectorEnv::new(envs, AutoresetMode::NextStep)?;
//! vec_env.reset(Some(0))?;
//! vec_env.step(ActionsRef::Discrete(&[1, 1, 0, 0]))?;
//! assert_eq!(vec_env.observations().len(), 4);
//! # Ok(())
//! # }
//! ```
#![warn(missing_docs)]

pub mod checker;
pub mod env;
pub mod error;
pub mod fault;
pub mod fs;
pub mod mem;
pub mod numpy_random;
pub mod rng;
pub mod running_stats;
pub mod space;
pub mod testing;
pub mod vector;
pub mod wrappers;

pub use checker::{CheckOptions, Finding, check_env};
pub use env::{
    Action, ActionRef, Env, Info, InfoValue, Render, RenderMode, Status, Step, StepInfo,
};
pub use error::{Bound, CoreError, ValueSource};
pub use rng::Rng;
pub use running_stats::RunningMeanStd;
pub use space::{BoxSpace, Discrete, Dtype, MultiBinary, MultiDiscrete, Space};
pub use vector::{ActionsRef, AutoresetMode, SyncVectorEnv, ThreadedVectorEnv, VectorEnv};
