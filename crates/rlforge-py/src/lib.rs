//! rlforge-py: the extension module `rlforge._native` behind the Python package `rlforge`.
//!
//! A thin binding (the habit of polars and pydantic-core): it converts Python values to
//! rlforge's types and back, and delegates everything else to the Rust crates. The env logic
//! is `rlforge_envs` (built by `rlforge_envs::registry`); the Gymnasium classes around it are
//! in `python/rlforge/`.
//!
//! * [`env::NativeEnv`]: one registered env, `reset`/`step`/`render` with numpy observations.
//! * [`agent::NativeAgent`]: an agent (`rlforge_run::agent::Agent`): `learn` with the GIL
//!   released, `predict`, `save`, `load`; [`agent::PyEnv`] steps Python envs from Rust.
//! * [`errors`]: every Rust error becomes a `ValueError`, a `TypeError` or `ResetNeeded`
//!   carrying the Rust message; nothing reachable from Python panics.
//! * [`registry`]: the registered specs as Python dicts.
#![warn(missing_docs)]
// No unsafe of our own (the numpy arrays are built by safe copies; PyO3's generated code
// allows itself what it needs), but for one exception with its safety argument:
// `vector::Outputs`, the fresh uninitialised arrays that `make_vec`'s CartPole step has its
// threads fill, each with its own envs' rows (a copy on the calling thread was a fifth of a
// 2-thread step).
#![deny(unsafe_code)]

use pyo3::prelude::*;

pub mod agent;
pub mod convert;
pub mod env;
pub mod errors;
pub mod mdp;
pub mod vector;

/// The registered environments (`rlforge_envs::registry::list`), one dict per spec with keys
/// `id`, `max_episode_steps`, `reward_threshold`, `nondeterministic`, `kwargs`,
/// `description` and `render_fps`.
#[pyfunction]
pub fn registry(py: Python<'_>) -> PyResult<Vec<Bound<'_, pyo3::types::PyDict>>> {
    rlforge_envs::registry::list()
        .iter()
        .map(|spec| {
            let d = pyo3::types::PyDict::new(py);
            d.set_item("id", spec.id)?;
            d.set_item("max_episode_steps", spec.max_episode_steps)?;
            d.set_item("reward_threshold", spec.reward_threshold)?;
            d.set_item("nondeterministic", spec.nondeterministic)?;
            d.set_item("kwargs", spec.kwargs.to_vec())?;
            d.set_item("description", spec.description)?;
            d.set_item("render_fps", spec.render_fps())?;
            Ok(d)
        })
        .collect()
}

/// The module `rlforge._native`.
#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ResetNeeded", m.py().get_type::<errors::ResetNeeded>())?;
    m.add_class::<env::NativeEnv>()?;
    m.add_class::<agent::NativeAgent>()?;
    m.add_class::<vector::NativeVectorEnv>()?;
    m.add_function(wrap_pyfunction!(registry, m)?)?;
    m.add_class::<mdp::NativeMdp>()?;
    m.add_class::<mdp::NativeChain>()?;
    m.add_class::<mdp::NativeGrid>()?;
    m.add_class::<mdp::NativePomdp>()?;
    Ok(())
}
