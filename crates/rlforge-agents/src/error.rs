//! The one error type of rlforge-agents, [`AgentsError`]: configuration, environment,
//! network and checkpoint failures, each naming what was expected and what was found.

use std::path::PathBuf;

/// Errors of agent configuration, training, evaluation and checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum AgentsError {
    /// A configuration value is out of its valid range.
    #[error("invalid config {field} = {value}: expected {expected}")]
    InvalidConfig {
        /// The field (dotted path, e.g. `"policy.hidden"`).
        field: String,
        /// The value found, formatted.
        value: String,
        /// What a valid value looks like.
        expected: String,
    },
    /// A `key=value` override could not be applied.
    #[error("cannot set {key} = {value:?}: {message}")]
    Override {
        /// The dotted key.
        key: String,
        /// The value given.
        value: String,
        /// Why it failed (unknown key, wrong type, ...).
        message: String,
    },
    /// The algorithm cannot handle this observation or action space.
    #[error("{algo} does not support the {which} space {space}: expected {expected}")]
    UnsupportedSpace {
        /// The algorithm or component.
        algo: &'static str,
        /// `"observation"` or `"action"`.
        which: &'static str,
        /// The space found.
        space: String,
        /// The kinds supported.
        expected: &'static str,
    },
    /// A checkpoint was written for another env, algorithm, architecture or version.
    #[error("checkpoint {path}: {field} differs: checkpoint has {found}, this run has {expected}")]
    CheckpointMismatch {
        /// The checkpoint file.
        path: PathBuf,
        /// What differs (`"env_id"`, `"algorithm"`, `"network"`, ...).
        field: &'static str,
        /// The value of the current run.
        expected: String,
        /// The value stored in the checkpoint.
        found: String,
    },
    /// A checkpoint file is malformed.
    #[error("checkpoint {path} is malformed: {message}")]
    CheckpointFormat {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading a file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A loss or gradient became non-finite.
    #[error("training diverged at update {update}: {what} is {value}")]
    Diverged {
        /// The 1-based update.
        update: u64,
        /// What became non-finite (e.g. `"gradient norm"`).
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// An environment error.
    #[error(transparent)]
    Core(#[from] rlforge_core::CoreError),
    /// A registry error.
    #[error(transparent)]
    Envs(#[from] rlforge_envs::EnvsError),
    /// A network, optimizer or distribution error.
    #[error(transparent)]
    Nn(#[from] rlforge_nn::NnError),
    /// An error of the tabular toolkit (exact comparisons).
    #[error(transparent)]
    Mdp(#[from] rlforge_mdp::MdpError),
}

/// Result with [`AgentsError`].
pub type Result<T, E = AgentsError> = std::result::Result<T, E>;

/// Builds an [`AgentsError::InvalidConfig`].
pub fn invalid(field: &str, value: impl ToString, expected: &str) -> AgentsError {
    AgentsError::InvalidConfig {
        field: field.to_owned(),
        value: value.to_string(),
        expected: expected.to_owned(),
    }
}

impl AgentsError {
    /// Names `update` in a non-finite value the network engine reported
    /// ([`rlforge_nn::NnError::NonFinite`] becomes [`AgentsError::Diverged`]); other errors
    /// pass through.
    pub fn at_update(self, update: u64) -> Self {
        match self {
            AgentsError::Nn(rlforge_nn::NnError::NonFinite { what, value }) => {
                AgentsError::Diverged {
                    update,
                    what,
                    value,
                }
            }
            e => e,
        }
    }
}
