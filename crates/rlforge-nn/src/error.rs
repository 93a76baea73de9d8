//! The one error type of rlforge-nn, [`NnError`].
//!
//! Every variant carries structured fields, and every message says what was expected, what
//! was found and where, so a wrong buffer length or a checkpoint from another architecture is
//! diagnosed from the message alone.

use std::path::PathBuf;

/// Errors of network construction, forward/backward calls, optimizers, distributions and
/// checkpoint files.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A slice passed to a network, optimizer or distribution has the wrong length.
    #[error("{what}: expected {expected} elements, found {found}")]
    Length {
        /// Which argument (e.g. `"Mlp::forward input"`).
        what: &'static str,
        /// The length implied by the architecture and batch size.
        expected: usize,
        /// The length passed.
        found: usize,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid {field} = {value}: expected {expected}")]
    InvalidConfig {
        /// The configuration field.
        field: &'static str,
        /// The value found, formatted.
        value: String,
        /// What a valid value looks like.
        expected: &'static str,
    },
    /// A job on a worker thread panicked (a bug in the job, reported instead of hanging).
    #[error("{what}: a job on a worker thread panicked (expected every job to finish)")]
    WorkerPanicked {
        /// Which fork-join.
        what: &'static str,
    },
    /// A worker thread could not be started.
    #[error("{what}: could not start a worker thread: {message}")]
    Thread {
        /// Which pool.
        what: &'static str,
        /// The operating system's message.
        message: String,
    },
    /// A value the update needs finite (e.g. the gradient norm) is NaN or infinite.
    #[error("{what} is {value}: expected a finite value (the update diverged)")]
    NonFinite {
        /// What became non-finite.
        what: &'static str,
        /// The value found.
        value: f64,
    },
    /// `backward` was called without a preceding `forward` (no cached activations).
    #[error("{what}: backward called before any forward pass")]
    BackwardBeforeForward {
        /// Which network.
        what: &'static str,
    },
    /// A discrete action is outside `0..n`.
    #[error("action {action} at batch row {row} is out of range: expected 0..{n}")]
    ActionOutOfRange {
        /// Batch row of the bad action.
        row: usize,
        /// The action found.
        action: usize,
        /// The number of categories.
        n: usize,
    },
    /// An operation has no closed form for this distribution (e.g. the entropy of a
    /// tanh-squashed Gaussian).
    #[error("{what} has no closed form for {distribution}")]
    Unsupported {
        /// The operation.
        what: &'static str,
        /// The distribution.
        distribution: &'static str,
    },
    /// Reading or writing a checkpoint file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A checkpoint file is not valid safetensors.
    #[error("{path} is not a valid safetensors file: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What the safetensors parser reported.
        message: String,
    },
    /// A tensor the architecture needs is absent from the checkpoint.
    #[error("{path}: missing tensor {name:?} (expected shape {expected:?})")]
    MissingTensor {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the architecture expects.
        expected: Vec<usize>,
    },
    /// A checkpoint tensor has another shape than the architecture's.
    #[error("{path}: tensor {name:?} has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the architecture expects.
        expected: Vec<usize>,
        /// The shape stored in the file.
        found: Vec<usize>,
    },
    /// A checkpoint tensor is not stored as `F32`.
    #[error("{path}: tensor {name:?} has dtype {found}, expected F32")]
    DtypeMismatch {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The dtype stored in the file.
        found: String,
    },
    /// The checkpoint holds a tensor the architecture does not have.
    #[error("{path}: unexpected tensor {name:?} not in this architecture")]
    UnexpectedTensor {
        /// The file.
        path: PathBuf,
        /// The tensor name.
        name: String,
    },
}

/// `Result` with [`NnError`].
pub type Result<T, E = NnError> = std::result::Result<T, E>;

/// `Ok(())` when `found == expected`, else [`NnError::Length`].
#[inline]
pub(crate) fn check_len(what: &'static str, expected: usize, found: usize) -> Result<()> {
    if expected == found {
        Ok(())
    } else {
        Err(NnError::Length {
            what,
            expected,
            found,
        })
    }
}
