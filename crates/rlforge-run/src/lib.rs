//! rlforge-run: the plumbing of a training run, apart from the algorithms in
//! `rlforge-agents`: the run folder ([`runlog`]: `config.toml`, `run.json`, checkpoints,
//! `metrics.csv`, `eval.csv`, TensorBoard events, `curve.png`, and [`RunLogger`], the
//! [`Callback`](rlforge_agents::train::Callback) that writes them), the embedded
//! hyperparameter [`presets`] (`presets/<algo>/<EnvId>.toml`, rl-zoo style), the TFRecord
//! [`tensorboard`] writer and the [`plot`] line charts drawn with `rlforge-draw`.
//!
//! Errors are `rlforge_agents`' [`AgentsError`](rlforge_agents::AgentsError): every failure
//! here is one of its I/O, config or checkpoint cases.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod agent;
pub mod plot;
pub mod presets;
pub mod runlog;
pub mod tensorboard;

pub use runlog::RunLogger;
