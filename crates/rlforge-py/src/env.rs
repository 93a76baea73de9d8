//! [`NativeEnv`]: one env of `rlforge_envs::registry`, driven from Python.
//!
//! It is what `registry::make` builds (`OrderEnforcing(TimeLimit(env))`), so time limits,
//! episode order and action checks are rlforge's. `rlforge.envs.RlforgeEnv` (Python) wraps
//! it as a `gymnasium.Env`.

use std::sync::{Mutex, MutexGuard, PoisonError};

use pyo3::exceptions::{PyAttributeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use rlforge_core::wrappers::{OrderEnforcing, TimeLimit};
use rlforge_core::{Env, RenderMode, Space};
use rlforge_envs::registry::{self, EnvKind, MakeOptions};
use rlforge_envs::{CartPole, EnvsError};

use crate::convert;
use crate::errors::{core_err, envs_err};

/// The Rust env behind a [`NativeEnv`].
enum Backend {
    /// What `registry::make` returns.
    Boxed(Box<dyn Env>),
    /// CartPole, with the same wrappers as `registry::make` gives it but kept concrete so
    /// that `state` can reach its physics (Gymnasium's `env.unwrapped.state`).
    CartPole(Box<OrderEnforcing<TimeLimit<CartPole>>>),
}

impl Backend {
    /// Builds `id` as `registry::make` does.
    fn build(id: &str, options: &MakeOptions) -> Result<Self, EnvsError> {
        let spec = registry::spec(id)?;
        if spec.kind != EnvKind::CartPole {
            return registry::make(id, options).map(Backend::Boxed);
        }
        // `make_typed` checks the keywords and the time limit exactly as `make` does.
        let limited = registry::make_typed::<CartPole>(id, options)?;
        let limited = if options.disable_time_limit {
            // No limit: the longest one a u64 counter can reach is never reached.
            TimeLimit::new(limited.into_inner(), u64::MAX)?
        } else {
            limited
        };
        Ok(Backend::CartPole(Box::new(OrderEnforcing::new(limited))))
    }

    fn env(&mut self) -> &mut dyn Env {
        match self {
            Backend::Boxed(e) => e.as_mut(),
            Backend::CartPole(e) => e.as_mut(),
        }
    }

    fn env_ref(&self) -> &dyn Env {
        match self {
            Backend::Boxed(e) => e.as_ref(),
            Backend::CartPole(e) => e.as_ref(),
        }
    }

    fn cartpole(&mut self) -> Option<&mut CartPole> {
        match self {
            Backend::Boxed(_) => None,
            Backend::CartPole(e) => Some(e.inner_mut().inner_mut()),
        }
    }
}

/// One registered rlforge environment (`rlforge_envs::registry::make`), with numpy
/// observations. Use `rlforge.make`, which wraps it in a `gymnasium.Env`.
///
/// `NativeEnv(id, *, max_episode_steps=None, disable_time_limit=False, **kwargs)`: `kwargs`
/// are the env's keywords (see `rlforge._native.registry()`); `max_episode_steps` overrides
/// the registered time limit and `disable_time_limit` removes it.
#[pyclass(module = "rlforge._native", name = "NativeEnv")]
pub struct NativeEnv {
    // A mutex (never contended in practice) makes the env shareable with the threads that
    // step it while the GIL is released.
    backend: Mutex<Backend>,
    id: String,
    observation_space: Space,
    action_space: Space,
    render_modes: Vec<RenderMode>,
    render_fps: u32,
    max_episode_steps: Option<u64>,
}

impl std::fmt::Debug for NativeEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NativeEnv")
            .field("id", &self.id)
            .finish_non_exhaustive()
    }
}

impl NativeEnv {
    fn lock(&self) -> MutexGuard<'_, Backend> {
        // Nothing in a step panics; if something ever did, the env's state is still a
        // valid value, so a poisoned lock is taken as it is.
        self.backend.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

#[pymethods]
impl NativeEnv {
    #[new]
    #[pyo3(signature = (id, *, max_episode_steps=None, disable_time_limit=false, **kwargs))]
    fn new(
        id: &str,
        max_episode_steps: Option<&Bound<'_, PyAny>>,
        disable_time_limit: bool,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut options = MakeOptions {
            max_episode_steps: convert::steps_from_py("max_episode_steps", max_episode_steps)?,
            disable_time_limit,
            ..MakeOptions::default()
        };
        if let Some(kwargs) = kwargs {
            for (k, v) in kwargs.iter() {
                let key: String = k.extract()?;
                let value = convert::kwarg_from_py(&key, &v)?;
                options.kwargs.insert(key, value);
            }
        }
        let spec = registry::spec(id).map_err(envs_err)?;
        let backend = Backend::build(id, &options).map_err(envs_err)?;
        let env = backend.env_ref();
        let max_episode_steps = if disable_time_limit {
            None
        } else {
            options.max_episode_steps.or(spec.max_episode_steps)
        };
        Ok(Self {
            id: spec.id.to_owned(),
            observation_space: env.observation_space().clone(),
            action_space: env.action_space().clone(),
            render_modes: env.render_modes().to_vec(),
            render_fps: spec.render_fps(),
            max_episode_steps,
            backend: Mutex::new(backend),
        })
    }

    /// The registered id, e.g. `"CartPole-v1"`.
    #[getter]
    fn id(&self) -> &str {
        &self.id
    }

    /// The observation space as a tuple (see `rlforge._spaces`).
    #[getter]
    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        convert::space_to_py(py, &self.observation_space)
    }

    /// The action space as a tuple (see `rlforge._spaces`).
    #[getter]
    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        convert::space_to_py(py, &self.action_space)
    }

    /// The modes `render` supports: a list of `"rgb_array"` and `"ansi"`.
    #[getter]
    fn render_modes(&self) -> Vec<String> {
        self.render_modes.iter().map(|m| m.to_string()).collect()
    }

    /// Gymnasium's `metadata["render_fps"]` for this env.
    #[getter]
    fn render_fps(&self) -> u32 {
        self.render_fps
    }

    /// The step at which episodes are truncated, or `None` without a time limit.
    #[getter]
    fn max_episode_steps(&self) -> Option<u64> {
        self.max_episode_steps
    }

    /// Starts an episode: `reset(seed=None) -> (obs, info)`. A seed reseeds the env's own
    /// generator; `None` continues its stream.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let seed = convert::seed_from_py(seed)?;
        let (obs, info) = py
            .detach(|| self.lock().env().reset(seed))
            .map_err(core_err)?;
        Ok((
            convert::obs_to_py(py, &self.observation_space, obs)?,
            convert::info_to_py(py, &info)?,
        ))
    }

    /// Applies an action: `step(action) -> (obs, reward, terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, f64, bool, bool, Bound<'py, PyDict>)> {
        let action = convert::action_from_py(&self.action_space, action)?;
        let step = py
            .detach(|| self.lock().env().step(action.as_ref()))
            .map_err(core_err)?;
        Ok((
            convert::obs_to_py(py, &self.observation_space, step.obs)?,
            step.reward,
            step.status.is_terminated(),
            step.status.is_truncated(),
            convert::info_to_py(py, &step.info)?,
        ))
    }

    /// Renders the current state: `render(mode)` with `mode` `"rgb_array"` (an `(H, W, 3)`
    /// `uint8` array) or `"ansi"` (a `str`), one of `render_modes`.
    fn render<'py>(&self, py: Python<'py>, mode: &str) -> PyResult<Bound<'py, PyAny>> {
        let mode = convert::render_mode_from_str(mode, &self.render_modes)?;
        let frame = py
            .detach(|| self.lock().env().render(mode))
            .map_err(core_err)?;
        convert::render_to_py(py, frame)
    }

    /// CartPole's physical state `[x, x_dot, theta, theta_dot]` in float64 (Gymnasium's
    /// `env.unwrapped.state`); `AttributeError` for other envs.
    #[getter]
    fn get_state(&self) -> PyResult<Vec<f64>> {
        let mut backend = self.lock();
        match backend.cartpole() {
            Some(c) => Ok(c.dynamics.state.to_vec()),
            None => Err(no_state(&self.id)),
        }
    }

    /// Puts CartPole in a state `[x, x_dot, theta, theta_dot]` (after `reset`: the next
    /// `step` starts from it).
    #[setter]
    fn set_state(&self, state: Vec<f64>) -> PyResult<()> {
        let mut backend = self.lock();
        let Some(c) = backend.cartpole() else {
            return Err(no_state(&self.id));
        };
        let state: [f64; 4] = state.as_slice().try_into().map_err(|_| {
            PyValueError::new_err(format!(
                "state has {} elements, expected 4: [x, x_dot, theta, theta_dot]",
                state.len()
            ))
        })?;
        if let Some(i) = state.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "state[{i}] = {} is not finite: expected a finite number",
                state[i]
            )));
        }
        c.dynamics.state = state;
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!("NativeEnv({:?})", self.id)
    }
}

fn no_state(id: &str) -> PyErr {
    PyAttributeError::new_err(format!(
        "`{id}` does not expose its state: only CartPole does"
    ))
}
