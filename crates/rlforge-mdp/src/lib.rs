//! rlforge-mdp: tabular MDPs and Markov chains, grid worlds, POMDP beliefs, exact solvers and
//! Monte Carlo evaluation.
//!
//! The central type is [`Mdp`], a validated finite MDP built with [`MdpBuilder`]; see
//! [`model`] for its layout. Policies are [`Policy`] values aligned with a model's rows.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod chain;
pub mod error;
pub mod grid;
pub mod import;
pub mod io;
pub mod mc;
pub mod model;
pub mod plot;
pub mod policy;
pub mod pomdp;
pub mod random;
pub mod solve;

pub use chain::MarkovChain;
pub use error::{GridMapProblem, MdpError, Result};
pub use grid::GridWorld;
pub use io::{Format, check_file, read_mdp, write_mdp};
pub use mc::{McOptions, mc_evaluate};
pub use model::{Kernel, Mdp, MdpBuilder, Storage, Transitions};
pub use policy::{Policy, greedy_actions};
pub use pomdp::{Pomdp, tiger};
pub use solve::{
    EvalMethod, Solution, SolveOptions, Stopping, advantages, evaluate_exact, evaluate_iterative,
    finite_horizon, gauss_seidel, modified_policy_iteration, policy_iteration, q_values,
    value_iteration,
};
