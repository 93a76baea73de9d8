//! rlforge-core: the environment API (Env trait, Step and Status, spaces), the seeded RNG,
//! wrappers, vector environments and the environment checker. It knows nothing of networks
//! or files.
#![warn(missing_docs)]

pub mod rng;

pub use rng::Rng;
