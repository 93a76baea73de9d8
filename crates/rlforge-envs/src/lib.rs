//! rlforge-envs: the classic-control suite, numerically identical to Gymnasium 1.x, with
//! its registry, renderers and partially observed variants.
//!
//! | id | type | actions | time limit | reward threshold |
//! |---|---|---|---|---|
//! | `CartPole-v1` (`-v0`: 200 steps, 195) | [`CartPole`] | `Discrete(2)` | 500 | 475 |
//! | `MountainCar-v0` | [`MountainCar`] | `Discrete(3)` | 200 | -110 |
//! | `MountainCarContinuous-v0` | [`MountainCarContinuous`] | `Box(-1, 1, (1,))` | 999 | 90 |
//! | `Acrobot-v1` | [`Acrobot`] | `Discrete(3)` | 500 | -100 |
//! | `Pendulum-v1` | [`Pendulum`] | `Box(-2, 2, (1,))` | 200 | none |
//! | `CartPoleNoVel-v1` | [`MaskVelocity`]`<CartPole>` | `Discrete(2)` | 500 | 475 |
//! | `FrozenLake-v1` (`map_name`, `is_slippery`) | [`MdpEnv`] | `Discrete(4)` | 100 | 0.70 |
//! | `FrozenLake8x8-v1` | [`MdpEnv`] | `Discrete(4)` | 200 | 0.85 |
//! | `CliffWalking-v1` (`is_slippery`), `CliffWalkingSlippery-v1` | [`MdpEnv`] | `Discrete(4)` | none | none |
//! | `Taxi-v3`, `Taxi-v4` | [`MdpEnv`] | `Discrete(6)` | 200 | 8 |
//!
//! # Numerical identity
//! Each env is a plain dynamics struct with a public float64 `state` (e.g.
//! [`cartpole::CartPoleDynamics`]) whose `step_dynamics` performs Gymnasium's floating-point
//! operations in Gymnasium's order, including NumPy's quirks ([`numerics`]): `x ** 2` is C
//! `pow`, NumPy 2's float32 promotion in MountainCarContinuous and Pendulum, the floored
//! `%`, Acrobot's `rk4`/`wrap`/`bound`. Observations are cast to float32 exactly as
//! Gymnasium casts them. Against the committed Gymnasium 1.4 / NumPy 2.4 traces
//! (tests/data/gymnasium, scripts/gen_gymnasium_traces.py) every step of all five envs is
//! bit-exact, so whole trajectories (500 chaotic Acrobot steps included) are bit-exact too.
//! Reset states (and Acrobot's torque noise, the toy-text transitions) are drawn from the
//! env's [`rlforge_core::numpy_random::Generator`] exactly as Gymnasium draws them from
//! `np_random(seed)`, so seeded episodes through [`make`] equal Gymnasium's bit for bit
//! (tests/gymnasium_episodes.rs, recorded by scripts/record_gymnasium_episodes.py).
//!
//! # Using an env
//! * [`make`] builds a boxed env by id, wrapped in `OrderEnforcing(TimeLimit(env))`;
//!   [`list`] and [`spec`] describe the registry.
//! * [`make_typed`] returns the concrete `TimeLimit<E>` for monomorphised hot paths (vector
//!   envs); `CartPole::new()` etc. give the bare env.
//! * The five classic-control types are aliases of one generic env, [`ClassicControl`]`<D>`,
//!   which owns the seeding, reset, step and render plumbing around a [`Dynamics`] (the
//!   physics, spaces and reset distribution that each env's module defines).
//! * [`CartPoleVec`] is a struct-of-arrays batch of CartPole-v1 envs implementing
//!   `VectorEnv` directly, bit-identical to `SyncVectorEnv<TimeLimit<CartPole>>`.
//! * [`render`] draws Gymnasium-like `rgb_array` frames with tiny-skia and writes PNG and
//!   animated GIF files atomically.
//! * [`toy_text`] turns any tabular `rlforge_mdp::Mdp` into an env ([`MdpEnv`]) and builds
//!   Gymnasium's toy-text suite on it, with Gymnasium's transition tables and ansi frames.
//! * [`partial`] has [`MaskVelocity`] and the seeded Gaussian [`ObservationNoise`].
#![warn(missing_docs)]

pub mod acrobot;
pub mod cartpole;
pub mod cartpole_vec;
pub mod classic;
pub mod error;
pub mod mountain_car;
pub mod mountain_car_continuous;
pub mod numerics;
pub mod partial;
pub mod pendulum;
pub mod registry;
pub mod render;
pub mod toy_text;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use cartpole_vec::CartPoleVec;
pub use classic::{ClassicControl, Dynamics};
pub use error::EnvsError;
pub use mountain_car::MountainCar;
pub use mountain_car_continuous::MountainCarContinuous;
pub use partial::{MaskVelocity, ObservationNoise};
pub use pendulum::Pendulum;
pub use registry::{EnvSpec, MakeOptions, list, make, make_typed, spec};
pub use render::RgbFrame;
pub use toy_text::{MdpEnv, ObsEncoding};
