//! [`NativeAgent`]: `rlforge_run::agent::Agent` driven from Python (`rlforge.PPO` & co. in
//! `python/rlforge/agents.py` wrap it), and [`PyEnv`], a Python env stepped by the Rust
//! training loops.
//!
//! Training runs with the GIL released. The GIL is taken back only to call Python: the
//! user's callback and the signal check at each update boundary (so Ctrl-C stops the run
//! there, keeping what it learned, and raises `KeyboardInterrupt`), and each `reset`/`step`
//! of a Python env. A Python exception inside either ends the run and is re-raised as it
//! was.

use std::sync::{Arc, Mutex, PoisonError};

use indicatif::{ProgressBar, ProgressStyle};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rlforge_agents::algo::Algo;
use rlforge_agents::error::AgentsError;
use rlforge_agents::train::{AgentView, Callback, Control, UpdateMetrics};
use rlforge_core::{Action, ActionRef, CoreError, Env, Info, Space, Status, StepInfo};
use rlforge_run::agent::{Agent, Start};

use crate::convert;
use crate::errors::{core_err, envs_err};

/// An [`AgentsError`] as a Python exception: unknown hyperparameters are `TypeError`s (as
/// an unexpected keyword argument is), a missing file `FileNotFoundError`, other I/O
/// `OSError`, the rest `ValueError`; the message is the Rust error's.
pub fn agents_err(e: AgentsError) -> PyErr {
    let msg = e.to_string();
    match e {
        AgentsError::Core(c) => core_err(c),
        AgentsError::Envs(e) => envs_err(e),
        AgentsError::Override { .. } if msg.contains("unknown field") => PyTypeError::new_err(msg),
        AgentsError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        AgentsError::Io { .. } => PyOSError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// The first Python exception raised inside a run (by the callback or a Python env),
/// re-raised when the run returns.
#[derive(Clone, Default)]
struct Raised(Arc<Mutex<Option<PyErr>>>);

impl Raised {
    fn set(&self, e: PyErr) {
        let mut slot = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        if slot.is_none() {
            *slot = Some(e);
        }
    }

    fn take(&self) -> Option<PyErr> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner).take()
    }
}

// ---------------------------------------------------------------------------------------
// Spaces and hyperparameters from Python
// ---------------------------------------------------------------------------------------

/// A space from its tuple form (`rlforge._spaces.space_to_native`; the inverse of
/// [`convert::space_to_py`]).
pub fn space_from_py(field: &str, t: &Bound<'_, PyAny>) -> PyResult<Space> {
    let bad = |why: String| PyValueError::new_err(format!("{field}: {why}"));
    let t = t
        .cast::<PyTuple>()
        .map_err(|_| PyTypeError::new_err(format!("{field}: expected a space tuple")))?;
    let kind: String = t.get_item(0)?.extract()?;
    let space = match kind.as_str() {
        "Discrete" => Space::discrete_from(t.get_item(1)?.extract()?, t.get_item(2)?.extract()?),
        "Box" => {
            let dtype = match t.get_item(4)?.extract::<String>()?.as_str() {
                "float32" => rlforge_core::Dtype::F32,
                "float64" => rlforge_core::Dtype::F64,
                other => {
                    return Err(bad(format!(
                        "Box dtype {other}: expected float32 or float64"
                    )));
                }
            };
            rlforge_core::space::BoxSpace::new(
                t.get_item(1)?.extract()?,
                t.get_item(2)?.extract()?,
                t.get_item(3)?.extract()?,
                dtype,
            )
            .map(Space::Box)
        }
        "MultiDiscrete" => rlforge_core::space::MultiDiscrete::new(
            t.get_item(1)?.extract()?,
            t.get_item(2)?.extract()?,
        )
        .map(Space::MultiDiscrete),
        "MultiBinary" => {
            rlforge_core::space::MultiBinary::new(t.get_item(1)?.extract()?).map(Space::MultiBinary)
        }
        other => {
            return Err(bad(format!(
                "space kind {other}: expected Discrete, Box, MultiDiscrete or MultiBinary"
            )));
        }
    };
    space.map_err(|e| bad(e.to_string()))
}

/// A Python value as TOML (`key` names it in errors): bool, int, float, str, list, dict.
fn toml_from_py(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if v.is_instance_of::<PyInt>() || v.hasattr("__index__")? && !v.is_instance_of::<PyFloat>() {
        if let Ok(i) = v.extract::<i64>() {
            return Ok(toml::Value::Integer(i));
        }
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_cow()?.into_owned()));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("{key}: keys must be str, found {k}")))?;
            let sub = format!("{key}.{k}");
            t.insert(k, toml_from_py(&sub, &x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        return items
            .iter()
            .map(|x| toml_from_py(key, x))
            .collect::<PyResult<Vec<_>>>()
            .map(toml::Value::Array);
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(PyTypeError::new_err(format!(
        "hyperparameter {key} = {}: expected a bool, a number, a str, a list or a dict",
        v.repr().map(|r| r.to_string()).unwrap_or_default()
    )))
}

// ---------------------------------------------------------------------------------------
// A Python env as a Rust env
// ---------------------------------------------------------------------------------------

/// A Python env seen through `rlforge.agents._EnvAdapter` (which converts observations to
/// flat float32 arrays and actions to the env's types), stepped by the Rust loops with the
/// GIL taken for each call.
pub struct PyEnv {
    adapter: Py<PyAny>,
    name: String,
    observation_space: Space,
    action_space: Space,
    raised: Raised,
}

impl std::fmt::Debug for PyEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyEnv")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl PyEnv {
    fn fail(&self, e: PyErr) -> CoreError {
        let reason = Python::attach(|py| e.value(py).to_string());
        self.raised.set(e);
        CoreError::Env {
            env: self.name.clone(),
            reason,
        }
    }

    fn copy_obs(&self, got: &Bound<'_, PyAny>, obs: &mut [f32]) -> PyResult<()> {
        let arr = got.cast::<PyArray1<f32>>()?.readonly();
        let src = arr.as_slice()?;
        if src.len() != obs.len() {
            return Err(PyValueError::new_err(format!(
                "{}: observation has {} values, expected {} ({})",
                self.name,
                src.len(),
                obs.len(),
                self.observation_space
            )));
        }
        obs.copy_from_slice(src);
        Ok(())
    }
}

impl Env for PyEnv {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        Python::attach(|py| {
            let got = self.adapter.bind(py).call_method1("reset", (seed,))?;
            self.copy_obs(&got, obs)
        })
        .map_err(|e| self.fail(e))
    }

    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        self.action_space.check_action(action)?;
        Python::attach(|py| {
            let a = match action {
                ActionRef::Discrete(x) => x.into_pyobject(py)?.into_any(),
                ActionRef::Continuous(x) => PyList::new(py, x)?.into_any(),
                ActionRef::MultiDiscrete(x) => PyList::new(py, x)?.into_any(),
            };
            let got = self.adapter.bind(py).call_method1("step", (a,))?;
            let (o, reward, terminated, truncated): (Bound<'_, PyAny>, f64, bool, bool) =
                got.extract()?;
            self.copy_obs(&o, obs)?;
            Ok(StepInfo::new(
                reward,
                Status::from_flags(terminated, truncated),
            ))
        })
        .map_err(|e| self.fail(e))
    }
}

/// A Python `gymnasium.vector.VectorEnv` in `SAME_STEP` autoreset mode, seen through
/// `rlforge.agents._VectorAdapter` (flat float32 observations, the final observations of
/// the envs that ended), stepped by the Rust loops with the GIL taken for each call.
pub struct PyVectorEnv {
    adapter: Py<PyAny>,
    name: String,
    observation_space: Space,
    action_space: Space,
    n: usize,
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    statuses: Vec<Status>,
    final_obs: Vec<f32>,
    final_mask: Vec<bool>,
    infos: Vec<Info>,
    returns: Vec<f64>,
    lengths: Vec<u64>,
    running_return: Vec<f64>,
    running_length: Vec<u64>,
    raised: Raised,
}

impl std::fmt::Debug for PyVectorEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyVectorEnv")
            .field("name", &self.name)
            .field("num_envs", &self.n)
            .finish_non_exhaustive()
    }
}

impl PyVectorEnv {
    fn new(
        adapter: Py<PyAny>,
        name: String,
        observation_space: Space,
        action_space: Space,
        n: usize,
        raised: Raised,
    ) -> Self {
        let obs_dim = observation_space.buffer_len();
        let action_dim = match &action_space {
            Space::Discrete(_) => 1,
            other => other.buffer_len(),
        };
        PyVectorEnv {
            adapter,
            name,
            observation_space,
            action_space,
            n,
            obs_dim,
            action_dim,
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            statuses: vec![Status::Running; n],
            final_obs: vec![0.0; n * obs_dim],
            final_mask: vec![false; n],
            infos: vec![Info::new(); n],
            returns: vec![0.0; n],
            lengths: vec![0; n],
            running_return: vec![0.0; n],
            running_length: vec![0; n],
            raised,
        }
    }

    fn fail(&self, e: PyErr) -> CoreError {
        let reason = Python::attach(|py| e.value(py).to_string());
        self.raised.set(e);
        CoreError::Env {
            env: self.name.clone(),
            reason,
        }
    }

    /// `reset(seed)` on the Python side (an int, None or a list of them), fresh episodes.
    fn reset_with<S>(&mut self, seed: S) -> rlforge_core::error::Result<()>
    where
        S: for<'py> IntoPyObject<'py>,
    {
        let (name, obs) = (self.name.clone(), &mut self.obs);
        Python::attach(|py| {
            let got = self.adapter.bind(py).call_method1("reset", (seed,))?;
            copy_f32(&name, "observations", &got, obs)
        })
        .map_err(|e| self.fail(e))?;
        self.running_return.fill(0.0);
        self.running_length.fill(0);
        self.final_mask.fill(false);
        self.statuses.fill(Status::Running);
        Ok(())
    }
}

/// What `_VectorAdapter.step` returns besides the observation buffers.
struct VectorStep {
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_mask: Vec<bool>,
}

/// Copies the float32 array `src` (flat length `dst.len()`) into `dst`.
fn copy_f32(name: &str, what: &str, src: &Bound<'_, PyAny>, dst: &mut [f32]) -> PyResult<()> {
    let arr = src.cast::<PyArray1<f32>>()?.readonly();
    let s = arr.as_slice()?;
    if s.len() != dst.len() {
        return Err(PyValueError::new_err(format!(
            "{name}: {what} has {} values, expected {}",
            s.len(),
            dst.len()
        )));
    }
    dst.copy_from_slice(s);
    Ok(())
}

impl rlforge_core::VectorEnv for PyVectorEnv {
    fn num_envs(&self) -> usize {
        self.n
    }
    fn single_observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn single_action_space(&self) -> &Space {
        &self.action_space
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn autoreset_mode(&self) -> rlforge_core::AutoresetMode {
        rlforge_core::AutoresetMode::SameStep
    }

    fn reset(&mut self, seed: Option<u64>) -> rlforge_core::error::Result<()> {
        self.reset_with(seed)
    }

    fn reset_each(&mut self, seeds: &[Option<u64>]) -> rlforge_core::error::Result<()> {
        if seeds.len() != self.n {
            return Err(CoreError::BufferLength {
                what: "seeds",
                found: seeds.len(),
                expected: self.n,
            });
        }
        self.reset_with(seeds.to_vec())
    }

    fn step(&mut self, actions: rlforge_core::ActionsRef<'_>) -> rlforge_core::error::Result<()> {
        let name = self.name.clone();
        let (obs, final_obs) = (&mut self.obs, &mut self.final_obs);
        let got = Python::attach(|py| -> PyResult<VectorStep> {
            let a = match actions {
                rlforge_core::ActionsRef::Discrete(x) => PyArray1::from_slice(py, x).into_any(),
                rlforge_core::ActionsRef::Continuous(x) => PyArray1::from_slice(py, x).into_any(),
                rlforge_core::ActionsRef::MultiDiscrete(x) => {
                    PyArray1::from_slice(py, x).into_any()
                }
            };
            let out = self.adapter.bind(py).call_method1("step", (a,))?;
            let o = out.get_item(0)?;
            let fo = out.get_item(4)?;
            copy_f32(&name, "observations", &o, obs)?;
            copy_f32(&name, "final observations", &fo, final_obs)?;
            Ok(VectorStep {
                rewards: out.get_item(1)?.extract()?,
                terminated: out.get_item(2)?.extract()?,
                truncated: out.get_item(3)?.extract()?,
                final_mask: out.get_item(5)?.extract()?,
            })
        })
        .map_err(|e| self.fail(e))?;
        let VectorStep {
            rewards: r,
            terminated: term,
            truncated: trunc,
            final_mask: mask,
        } = got;
        if [r.len(), term.len(), trunc.len(), mask.len()] != [self.n; 4] {
            return Err(self.fail(PyValueError::new_err(format!(
                "{name}: a step returned arrays of other lengths than num_envs = {}",
                self.n
            ))));
        }
        for i in 0..self.n {
            let status = Status::from_flags(term[i], trunc[i]);
            self.rewards[i] = r[i];
            self.statuses[i] = status;
            self.final_mask[i] = mask[i];
            self.running_return[i] += r[i];
            self.running_length[i] += 1;
            if status != Status::Running {
                self.returns[i] = self.running_return[i];
                self.lengths[i] = self.running_length[i];
                self.running_return[i] = 0.0;
                self.running_length[i] = 0;
            }
        }
        Ok(())
    }

    fn observations(&self) -> &[f32] {
        &self.obs
    }
    fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    fn statuses(&self) -> &[Status] {
        &self.statuses
    }
    fn final_observations(&self) -> &[f32] {
        &self.final_obs
    }
    fn final_mask(&self) -> &[bool] {
        &self.final_mask
    }
    fn reset_mask(&self) -> &[bool] {
        &self.final_mask
    }
    fn infos(&self) -> &[Info] {
        &self.infos
    }
    fn final_infos(&self) -> &[Info] {
        &self.infos
    }
    fn episode_returns(&self) -> &[f64] {
        &self.returns
    }
    fn episode_lengths(&self) -> &[u64] {
        &self.lengths
    }
}

// ---------------------------------------------------------------------------------------
// The callback at update boundaries
// ---------------------------------------------------------------------------------------

/// An update's metrics as a dict.
fn metrics_to_py<'py>(py: Python<'py>, m: &UpdateMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("update", m.update)?;
    d.set_item("global_step", m.global_step)?;
    d.set_item("episode_returns", m.episode_returns.clone())?;
    d.set_item("episode_lengths", m.episode_lengths.clone())?;
    d.set_item("policy_loss", m.policy_loss)?;
    d.set_item("value_loss", m.value_loss)?;
    d.set_item("entropy", m.entropy)?;
    d.set_item("approx_kl", m.approx_kl)?;
    d.set_item("clip_fraction", m.clip_fraction)?;
    d.set_item("explained_variance", m.explained_variance)?;
    d.set_item("learning_rate", m.learning_rate)?;
    d.set_item("grad_norm", m.grad_norm)?;
    d.set_item("fps", m.fps)?;
    Ok(d)
}

/// What runs at each update boundary: Python's signal handlers (Ctrl-C), the user's
/// callback (`False` stops the run), the progress bar.
struct Boundary {
    callback: Option<Py<PyAny>>,
    raised: Raised,
    bar: Option<ProgressBar>,
    first_step: u64,
}

impl Callback for Boundary {
    fn on_update(
        &mut self,
        m: &UpdateMetrics,
        _agent: AgentView<'_>,
    ) -> rlforge_agents::Result<Control> {
        if let Some(bar) = &self.bar {
            bar.set_position(m.global_step - self.first_step);
        }
        let verdict = Python::attach(|py| -> PyResult<Control> {
            py.check_signals()?;
            let Some(cb) = &self.callback else {
                return Ok(Control::Continue);
            };
            let out = cb.bind(py).call1((metrics_to_py(py, m)?,))?;
            // SB3's `_on_step`: False stops; None (no return) goes on.
            Ok(if !out.is_none() && !out.is_truthy()? {
                Control::Stop
            } else {
                Control::Continue
            })
        });
        Ok(verdict.unwrap_or_else(|e| {
            self.raised.set(e);
            Control::Stop
        }))
    }
}

// ---------------------------------------------------------------------------------------
// The agent
// ---------------------------------------------------------------------------------------

/// An rlforge agent (`rlforge_run::agent::Agent`): use `rlforge.PPO`, `rlforge.A2C`, ...,
/// which wrap it the way Stable-Baselines3 shapes its models.
///
/// `NativeAgent(algo, env_id, *, hyperparameters={}, preset=True, seed=0, spaces=None)`:
/// `spaces` = (observation, action) space tuples for envs outside the registry.
#[pyclass(module = "rlforge._native", name = "NativeAgent")]
#[derive(Debug)]
pub struct NativeAgent {
    agent: Agent,
}

fn algo_from_py(name: &str) -> PyResult<Algo> {
    name.parse::<Algo>().map_err(agents_err)
}

fn spaces_from_py(spaces: Option<&Bound<'_, PyAny>>) -> PyResult<Option<(Space, Space)>> {
    let Some(s) = spaces.filter(|s| !s.is_none()) else {
        return Ok(None);
    };
    let (o, a): (Bound<'_, PyAny>, Bound<'_, PyAny>) = s.extract()?;
    Ok(Some((
        space_from_py("observation_space", &o)?,
        space_from_py("action_space", &a)?,
    )))
}

fn action_to_py<'py>(
    py: Python<'py>,
    actions: &[Action],
    space: &Space,
) -> PyResult<Bound<'py, PyAny>> {
    match space {
        Space::Discrete(_) => {
            let v: Vec<i64> = actions
                .iter()
                .map(|a| match a {
                    Action::Discrete(x) => *x,
                    _ => 0,
                })
                .collect();
            Ok(PyArray1::from_vec(py, v).into_any())
        }
        Space::Box(b) => {
            let dim = b.low().len();
            let rows: Vec<Vec<f32>> = actions
                .iter()
                .map(|a| match a {
                    Action::Continuous(x) => x.clone(),
                    _ => vec![0.0; dim],
                })
                .collect();
            Ok(PyArray2::from_vec2(py, &rows)?.into_any())
        }
        _ => {
            let rows: Vec<Vec<i64>> = actions
                .iter()
                .map(|a| match a {
                    Action::MultiDiscrete(x) => x.clone(),
                    Action::Discrete(x) => vec![*x],
                    Action::Continuous(_) => Vec::new(),
                })
                .collect();
            Ok(PyArray2::from_vec2(py, &rows)?.into_any())
        }
    }
}

/// The TOML overrides of a hyperparameter dict (the config's vocabulary).
fn overrides_from_py(hyperparameters: Option<&Bound<'_, PyDict>>) -> PyResult<String> {
    let mut table = toml::Table::new();
    if let Some(h) = hyperparameters {
        for (k, v) in h.iter() {
            let k: String = k.extract()?;
            let value = toml_from_py(&k, &v)?;
            table.insert(k, value);
        }
    }
    toml::to_string(&table).map_err(|e| PyValueError::new_err(e.to_string()))
}

#[pymethods]
impl NativeAgent {
    #[new]
    #[pyo3(signature = (algo, env_id, *, hyperparameters=None, preset=true, seed=0, spaces=None))]
    fn new(
        py: Python<'_>,
        algo: &str,
        env_id: &str,
        hyperparameters: Option<&Bound<'_, PyDict>>,
        preset: bool,
        seed: u64,
        spaces: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let algo = algo_from_py(algo)?;
        let spaces = spaces_from_py(spaces)?;
        let overrides = overrides_from_py(hyperparameters)?;
        let start = if preset {
            Start::Preset
        } else {
            Start::Defaults
        };
        let agent = py
            .detach(|| {
                Agent::new(
                    algo,
                    env_id,
                    spaces.as_ref().map(|(o, a)| (o, a)),
                    start,
                    &overrides,
                    seed,
                )
            })
            .map_err(agents_err)?;
        Ok(Self { agent })
    }

    /// Changes hyperparameters for the next `learn` calls (see
    /// `rlforge_run::agent::Agent::set_hyperparameters`).
    fn set_hyperparameters(&mut self, hyperparameters: &Bound<'_, PyDict>) -> PyResult<()> {
        let overrides = overrides_from_py(Some(hyperparameters))?;
        self.agent
            .set_hyperparameters(&overrides)
            .map_err(agents_err)
    }

    /// Trains `total_timesteps` more env steps. `env_factory(i)`, if given, returns the
    /// `_EnvAdapter` of env `i` (a Python env) instead of the registry's; `callback(metrics)`
    /// is called after each update (`False` stops); returns the number of updates run.
    #[pyo3(signature = (total_timesteps, *, callback=None, env_factory=None, vector_env=None, progress_bar=false, env_name=None))]
    #[allow(clippy::too_many_arguments)]
    fn learn(
        &mut self,
        py: Python<'_>,
        total_timesteps: u64,
        callback: Option<Py<PyAny>>,
        env_factory: Option<Py<PyAny>>,
        vector_env: Option<Py<PyAny>>,
        progress_bar: bool,
        env_name: Option<String>,
    ) -> PyResult<usize> {
        let raised = Raised::default();
        let bar = progress_bar.then(|| {
            let bar = ProgressBar::new(total_timesteps);
            if let Ok(style) = ProgressStyle::with_template(
                "{bar:40} {pos}/{len} steps [{elapsed_precise} < {eta_precise}, {per_sec}]",
            ) {
                bar.set_style(style);
            }
            bar
        });
        let mut boundary = Boundary {
            callback: callback.filter(|c| !c.is_none(py)),
            raised: raised.clone(),
            bar,
            first_step: self.agent.num_timesteps(),
        };
        let spaces = (
            self.agent.policy().observation_space().clone(),
            self.agent.policy().action_space().clone(),
        );
        let name = env_name.unwrap_or_else(|| self.agent.config().env_id().to_owned());
        let make_env = |i: usize| -> rlforge_agents::Result<Box<dyn Env>> {
            let f = env_factory.as_ref().ok_or_else(|| {
                rlforge_agents::error::invalid("env_factory", "None", "a callable")
            })?;
            let adapter = Python::attach(|py| f.call1(py, (i,))).map_err(|e| {
                let reason = Python::attach(|py| e.value(py).to_string());
                raised.set(e);
                AgentsError::Core(CoreError::Env {
                    env: name.clone(),
                    reason,
                })
            })?;
            Ok(Box::new(PyEnv {
                adapter,
                name: name.clone(),
                observation_space: spaces.0.clone(),
                action_space: spaces.1.clone(),
                raised: raised.clone(),
            }))
        };
        let has_factory = env_factory.is_some();
        let venv: Option<Box<dyn rlforge_core::VectorEnv>> = match vector_env {
            Some(adapter) => {
                let n: usize = adapter.bind(py).getattr("num_envs")?.extract()?;
                Some(Box::new(PyVectorEnv::new(
                    adapter,
                    name.clone(),
                    spaces.0.clone(),
                    spaces.1.clone(),
                    n,
                    raised.clone(),
                )))
            }
            None => None,
        };
        let agent = &mut self.agent;
        let result = py.detach(|| {
            let factory: Option<rlforge_agents::train::EnvFactory<'_>> =
                if has_factory { Some(&make_env) } else { None };
            agent
                .learn(total_timesteps, Some(&mut boundary), factory, venv)
                .map(<[_]>::len)
        });
        if let Some(bar) = &boundary.bar {
            bar.finish_and_clear();
        }
        // A Python exception (Ctrl-C included) wins over the Rust error it caused.
        if let Some(e) = raised.take() {
            return Err(e);
        }
        result.map_err(agents_err)
    }

    /// The actions for a batch of raw observations `obs` (n × obs_dim float32): int64 (n,)
    /// for `Discrete`, float32 (n, dim) for `Box` (clipped to its bounds), int64 (n, k)
    /// otherwise.
    #[pyo3(signature = (obs, deterministic=false))]
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = obs.shape()[0];
        let flat = obs.as_slice()?;
        let agent = &mut self.agent;
        let actions = py
            .detach(|| agent.predict(flat, n, deterministic))
            .map_err(agents_err)?;
        action_to_py(py, &actions, self.agent.policy().action_space())
    }

    /// Writes the agent to `path` atomically (a training checkpoint, or a policy file for
    /// agents without training state).
    fn save(&self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        py.detach(|| self.agent.save(&path)).map_err(agents_err)
    }

    /// Loads a checkpoint, policy file or run folder; `spaces` for envs outside the
    /// registry; `algo` (if given) must be the file's algorithm.
    #[staticmethod]
    #[pyo3(signature = (path, *, spaces=None, algo=None))]
    fn load(
        py: Python<'_>,
        path: std::path::PathBuf,
        spaces: Option<&Bound<'_, PyAny>>,
        algo: Option<&str>,
    ) -> PyResult<Self> {
        let spaces = spaces_from_py(spaces)?;
        let expect = algo.map(algo_from_py).transpose()?;
        let agent = py
            .detach(|| Agent::load(&path, spaces.as_ref().map(|(o, a)| (o, a)), expect))
            .map_err(agents_err)?;
        Ok(Self { agent })
    }

    /// The algorithm's name (`"ppo"`, ...).
    #[getter]
    fn algorithm(&self) -> &'static str {
        self.agent.config().algo().name()
    }

    /// The env id the agent records.
    #[getter]
    fn env_id(&self) -> String {
        self.agent.config().env_id().to_owned()
    }

    /// The seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.agent.seed()
    }

    /// Env steps trained so far.
    #[getter]
    fn num_timesteps(&self) -> u64 {
        self.agent.num_timesteps()
    }

    /// Updates trained so far.
    #[getter]
    fn updates(&self) -> u64 {
        self.agent.updates()
    }

    /// Number of envs the config trains on (1 for algorithms without `num_envs`).
    #[getter]
    fn num_envs(&self) -> u64 {
        self.agent.config().num_envs().unwrap_or(1)
    }

    /// Whether `learn` can continue and `save` writes a training checkpoint.
    #[getter]
    fn has_training_state(&self) -> bool {
        self.agent.has_training_state()
    }

    /// The observation and action spaces as tuples.
    #[getter]
    fn spaces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let p = self.agent.policy();
        (
            convert::space_to_py(py, p.observation_space())?,
            convert::space_to_py(py, p.action_space())?,
        )
            .into_pyobject(py)
    }

    /// The config as TOML text (the form of a run folder's `config.toml`).
    fn config_toml(&self) -> PyResult<String> {
        self.agent.config().to_toml().map_err(agents_err)
    }

    /// The metrics of the last `learn` call's updates, one dict each.
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.agent
            .history()
            .iter()
            .map(|m| metrics_to_py(py, m))
            .collect()
    }

    /// The flat parameters of the policy (float32), for comparisons.
    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(
            py,
            rlforge_nn::Parameters::params(self.agent.policy().net()),
        )
    }
}
