//! Rust errors as Python exceptions: the message is the Rust error's `Display` (field, value,
//! expected), the class says what kind of mistake it was.
//!
//! | Rust error | Python exception |
//! |---|---|
//! | an action of the wrong kind, an unknown keyword | `TypeError` |
//! | step or render before reset, step after the episode ended | `ResetNeeded` (a `RuntimeError`, like Gymnasium's `ResetNeeded`) |
//! | everything else (unknown id, bad value, action outside the space, NaN) | `ValueError` |

use pyo3::PyErr;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use rlforge_core::CoreError;
use rlforge_envs::EnvsError;

pyo3::create_exception!(
    _native,
    ResetNeeded,
    PyRuntimeError,
    "Raised when an env is stepped or rendered before `reset`, or stepped after its episode \
     ended (Gymnasium's `ResetNeeded`)."
);

/// A [`CoreError`] as a Python exception.
pub fn core_err(e: CoreError) -> PyErr {
    let msg = e.to_string();
    match e {
        CoreError::ActionKind { .. } => PyTypeError::new_err(msg),
        CoreError::StepBeforeReset
        | CoreError::RenderBeforeReset
        | CoreError::StepAfterEpisodeEnd { .. } => ResetNeeded::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// An [`EnvsError`] as a Python exception.
pub fn envs_err(e: EnvsError) -> PyErr {
    match e {
        EnvsError::Core(c) => core_err(c),
        EnvsError::UnknownKwarg { .. } => PyTypeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}
