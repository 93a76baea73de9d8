//! [`NativeVectorEnv`]: `num_envs` copies of one registered env stepped as a batch, with
//! numpy in and out.
//!
//! The batch is one of rlforge's vector envs: [`CartPoleVec`] (the struct-of-arrays fast
//! path) for CartPole, otherwise `SyncVectorEnv` (one thread) or `ThreadedVectorEnv` of
//! the envs `registry` builds. The binding only converts: actions are read from the caller's
//! numpy array without a copy when it already has the batch's dtype and layout, the GIL is
//! released while the envs step, and each step returns fresh arrays (Gymnasium's vector envs
//! return fresh arrays too, so a caller may keep them). For CartPole's batch the threads that
//! step the envs write those arrays directly, each the rows of its own envs. Infos come back in Gymnasium's vector
//! format (`info[key]` an array over envs, `info["_key"]` the mask of envs that set it), and
//! `SameStep` mode reports `final_obs`/`final_info` as Gymnasium 1.x's `SyncVectorEnv` does.
//! `rlforge.vector.RlforgeVectorEnv` (Python) wraps this as a `gymnasium.vector.VectorEnv`.

use std::sync::{Mutex, MutexGuard, PoisonError};

use numpy::ndarray::ArrayViewD;
use numpy::{
    IxDyn, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyAttributeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use rlforge_core::vector::ThreadedOptions;
use rlforge_core::wrappers::TimeLimit;
use rlforge_core::{
    ActionsRef, AutoresetMode, CoreError, Dtype, Env, Info, InfoValue, RenderMode, Space, Status,
    SyncVectorEnv, ThreadedVectorEnv, VectorEnv,
};
use rlforge_envs::cartpole_vec::{CartPoleVecOptions, StepOutputs};
use rlforge_envs::registry::{self, EnvKind, MakeOptions};
use rlforge_envs::{CartPole, CartPoleVec};

use crate::convert;
use crate::errors::{ResetNeeded, core_err, envs_err};

/// The Rust vector env behind a [`NativeVectorEnv`].
enum Backend {
    /// CartPole's struct-of-arrays batch.
    Batched(Box<CartPoleVec>),
    /// CartPole envs one by one on the calling thread (concrete, so their state is reachable).
    CartPoleSync(Box<SyncVectorEnv<TimeLimit<CartPole>>>),
    /// CartPole envs one by one on a thread pool.
    CartPoleThreaded(Box<ThreadedVectorEnv<TimeLimit<CartPole>>>),
    /// Any registered env on the calling thread.
    Sync(Box<SyncVectorEnv<Box<dyn Env>>>),
    /// Any registered env on a thread pool.
    Threaded(Box<ThreadedVectorEnv<Box<dyn Env>>>),
}

impl Backend {
    fn venv(&mut self) -> &mut dyn VectorEnv {
        match self {
            Backend::Batched(v) => v.as_mut(),
            Backend::CartPoleSync(v) => v.as_mut(),
            Backend::CartPoleThreaded(v) => v.as_mut(),
            Backend::Sync(v) => v.as_mut(),
            Backend::Threaded(v) => v.as_mut(),
        }
    }

    fn venv_ref(&self) -> &dyn VectorEnv {
        match self {
            Backend::Batched(v) => v.as_ref(),
            Backend::CartPoleSync(v) => v.as_ref(),
            Backend::CartPoleThreaded(v) => v.as_ref(),
            Backend::Sync(v) => v.as_ref(),
            Backend::Threaded(v) => v.as_ref(),
        }
    }

    fn name(&self) -> &'static str {
        match self {
            Backend::Batched(_) => "CartPoleVec",
            Backend::CartPoleSync(_) | Backend::Sync(_) => "SyncVectorEnv",
            Backend::CartPoleThreaded(_) | Backend::Threaded(_) => "ThreadedVectorEnv",
        }
    }

    /// Whether the vector env checks every action before stepping any env (`CartPoleVec`
    /// does; the per-env vector envs check each action as they reach its env).
    fn checks_actions_first(&self) -> bool {
        matches!(self, Backend::Batched(_))
    }

    /// CartPole env `i`'s physics state, if this is a CartPole batch.
    fn state(&self, i: usize) -> Option<[f64; 4]> {
        match self {
            Backend::Batched(v) => v.state(i),
            Backend::CartPoleSync(v) => v.envs().get(i).map(|e| e.inner().dynamics.state),
            Backend::CartPoleThreaded(v) => v.envs().get(i).map(|e| e.inner().dynamics.state),
            Backend::Sync(_) | Backend::Threaded(_) => None,
        }
    }

    /// Sets CartPole env `i`'s physics state; `false` if this is not a CartPole batch.
    fn set_state(&mut self, i: usize, state: [f64; 4]) -> Result<bool, CoreError> {
        let env = match self {
            Backend::Batched(v) => return v.set_state(i, state).map(|()| true),
            Backend::CartPoleSync(v) => v.envs_mut().get_mut(i),
            Backend::CartPoleThreaded(v) => v.envs_mut().get_mut(i),
            Backend::Sync(_) | Backend::Threaded(_) => return Ok(false),
        };
        let env = env.ok_or_else(|| CoreError::InvalidConfig {
            field: "index",
            value: i.to_string(),
            expected: "an env index below num_envs",
        })?;
        env.inner_mut().dynamics.state = state;
        Ok(true)
    }

    /// Renders env `i` in `mode`.
    fn render(
        &mut self,
        i: usize,
        mode: RenderMode,
        params: Option<rlforge_envs::cartpole::CartPoleParams>,
    ) -> Result<rlforge_core::Render, CoreError> {
        let n = self.venv_ref().num_envs();
        if i >= n {
            return Err(CoreError::InvalidConfig {
                field: "index",
                value: i.to_string(),
                expected: "an env index below num_envs",
            });
        }
        match self {
            Backend::Batched(v) => {
                // The struct-of-arrays batch has no per-env `Env`: a scalar CartPole in env
                // `i`'s state draws the same frame.
                let mut env = CartPole::with_params(params.unwrap_or_default()).map_err(|e| {
                    CoreError::Env {
                        env: "CartPole".into(),
                        reason: e.to_string(),
                    }
                })?;
                env.dynamics.state = v.state(i).unwrap_or_default();
                env.render(mode)
            }
            Backend::CartPoleSync(v) => v.envs_mut()[i].render(mode),
            Backend::CartPoleThreaded(v) => v.envs_mut()[i].render(mode),
            Backend::Sync(v) => v.envs_mut()[i].render(mode),
            Backend::Threaded(v) => v.envs_mut()[i].render(mode),
        }
    }
}

/// `num_envs` copies of one registered rlforge env stepped as a batch, with numpy arrays in
/// and out. Use `rlforge.make_vec`, which wraps it in a `gymnasium.vector.VectorEnv`.
///
/// `NativeVectorEnv(id, num_envs, *, autoreset_mode="next_step", mode="auto", threads=1,
/// max_episode_steps=None, **kwargs)`: `autoreset_mode` is `"next_step"` or `"same_step"`;
/// `mode` is `"auto"` (CartPole's struct-of-arrays batch for CartPole ids, the per-env vector
/// env otherwise), `"batched"` (CartPole only) or `"sync"` (the per-env vector env, on a
/// thread pool when `threads > 1`); `kwargs` are the env's keywords.
// `frozen`: every method takes `&self` (the batch is behind its own mutex), so a call skips
// PyO3's borrow flag.
#[pyclass(module = "rlforge._native", name = "NativeVectorEnv", frozen)]
pub struct NativeVectorEnv {
    // A mutex (never contended in practice) makes the batch shareable with the threads that
    // step it while the GIL is released.
    backend: Mutex<Backend>,
    id: String,
    num_envs: usize,
    observation_space: Space,
    action_space: Space,
    obs_dim: usize,
    act_dim: usize,
    mode: AutoresetMode,
    threads: usize,
    render_modes: Vec<RenderMode>,
    render_fps: u32,
    max_episode_steps: Option<u64>,
    /// CartPole's constants, for drawing frames of the batched backend.
    cartpole_params: Option<rlforge_envs::cartpole::CartPoleParams>,
}

impl std::fmt::Debug for NativeVectorEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NativeVectorEnv")
            .field("id", &self.id)
            .field("num_envs", &self.num_envs)
            .finish_non_exhaustive()
    }
}

impl NativeVectorEnv {
    fn lock(&self) -> MutexGuard<'_, Backend> {
        // Nothing in a step panics; if something ever did, the batch is still a valid value
        // (the next step reports that it needs a reset), so a poisoned lock is taken as is.
        self.backend.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// An autoreset mode from its Python name (`"next_step"`/`"same_step"`, any case, or the
/// value of Gymnasium's `AutoresetMode` enum, which Python passes as its `.value`).
fn autoreset_from_str(mode: &str) -> PyResult<AutoresetMode> {
    match mode.to_ascii_lowercase().as_str() {
        "next_step" => Ok(AutoresetMode::NextStep),
        "same_step" => Ok(AutoresetMode::SameStep),
        _ => Err(PyValueError::new_err(format!(
            "invalid autoreset_mode = {mode:?}: expected \"next_step\" or \"same_step\" \
             (rlforge's vector envs always autoreset; \"disabled\" is not supported)"
        ))),
    }
}

/// A vector-env error as a Python exception: an env's error keeps its class (a wrong action
/// kind is a `TypeError`, a finished episode `ResetNeeded`) and its message names the env.
fn vec_err(e: CoreError) -> PyErr {
    match e {
        CoreError::InEnv { index, source } => {
            let msg = format!("env {index}: {source}");
            match *source {
                CoreError::ActionKind { .. } => PyTypeError::new_err(msg),
                CoreError::StepBeforeReset
                | CoreError::RenderBeforeReset
                | CoreError::StepAfterEpisodeEnd { .. } => ResetNeeded::new_err(msg),
                _ => PyValueError::new_err(msg),
            }
        }
        other => core_err(other),
    }
}

/// A shape the way Python prints it.
fn py_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// The batch of actions, borrowed from numpy where possible.
enum Actions<'py> {
    Discrete(numpy::PyReadonlyArrayDyn<'py, i64>),
    Continuous(numpy::PyReadonlyArrayDyn<'py, f32>),
    MultiDiscrete(numpy::PyReadonlyArrayDyn<'py, i64>),
}

impl Actions<'_> {
    fn as_ref(&self) -> PyResult<ActionsRef<'_>> {
        let not_contiguous = || PyValueError::new_err("actions are not contiguous");
        Ok(match self {
            Actions::Discrete(a) => {
                ActionsRef::Discrete(a.as_slice().map_err(|_| not_contiguous())?)
            }
            Actions::Continuous(a) => {
                ActionsRef::Continuous(a.as_slice().map_err(|_| not_contiguous())?)
            }
            Actions::MultiDiscrete(a) => {
                ActionsRef::MultiDiscrete(a.as_slice().map_err(|_| not_contiguous())?)
            }
        })
    }
}

/// `a` as a C-contiguous array of `T` (`a` itself if it is one, else a converted copy).
fn contiguous<'py, T: numpy::Element>(
    a: &Bound<'py, PyUntypedArray>,
    dtype: &str,
) -> PyResult<numpy::PyReadonlyArrayDyn<'py, T>> {
    if let Ok(t) = a.cast::<PyArrayDyn<T>>()
        && t.is_c_contiguous()
    {
        return Ok(t.readonly());
    }
    let np = a.py().import("numpy")?;
    let kwargs = PyDict::new(a.py());
    kwargs.set_item("dtype", dtype)?;
    np.call_method("ascontiguousarray", (a,), Some(&kwargs))?
        .cast_into::<PyArrayDyn<T>>()
        .map(|t| t.readonly())
        .map_err(|e| PyTypeError::new_err(e.to_string()))
}

/// Reads the batch of actions for `num_envs` envs of `space`: an array of shape
/// `(num_envs, *action_shape)` (`(num_envs,)` for `Discrete`) of integers (`Discrete`,
/// `MultiDiscrete`), integers or bools (`MultiBinary`) or real numbers (`Box`). Values are
/// checked by the envs.
fn actions_from_py<'py>(
    space: &Space,
    num_envs: usize,
    obj: &Bound<'py, PyAny>,
) -> PyResult<Actions<'py>> {
    // The common case first, with one type check: a C-contiguous `int64` array of shape
    // `(num_envs,)` for a `Discrete` space.
    if let Space::Discrete(_) = space
        && let Ok(t) = obj.cast::<PyArrayDyn<i64>>()
        && t.is_c_contiguous()
        && t.shape() == [num_envs]
    {
        return Ok(Actions::Discrete(t.readonly()));
    }
    let a = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => obj
            .py()
            .import("numpy")?
            .call_method1("asarray", (obj,))?
            .cast_into::<PyUntypedArray>()
            .map_err(|e| PyTypeError::new_err(format!("actions: {e}")))?,
    };
    // The shape of one env's action (no allocation: this runs on every step).
    let len;
    let (one, kinds, what): (&[usize], &[u8], &str) = match space {
        Space::Discrete(_) => (&[], b"iu", "integers"),
        Space::Box(b) => (b.shape(), b"fiu", "real numbers"),
        Space::MultiDiscrete(m) => {
            len = [m.len()];
            (&len, b"iu", "integers")
        }
        Space::MultiBinary(m) => {
            len = [m.n()];
            (&len, b"iub", "integers or bools")
        }
    };
    if !kinds.contains(&a.dtype().kind()) {
        return Err(PyTypeError::new_err(format!(
            "actions must be an array of {what} for the action space {space}, found dtype {}",
            a.dtype()
        )));
    }
    let found = a.shape();
    if found.first() != Some(&num_envs) || &found[1..] != one {
        let shape: Vec<usize> = std::iter::once(num_envs)
            .chain(one.iter().copied())
            .collect();
        return Err(PyValueError::new_err(format!(
            "actions have shape {}, expected {} ({num_envs} envs, action space {space})",
            py_shape(a.shape()),
            py_shape(&shape)
        )));
    }
    Ok(match space {
        Space::Discrete(_) => Actions::Discrete(contiguous::<i64>(&a, "int64")?),
        Space::Box(_) => Actions::Continuous(contiguous::<f32>(&a, "float32")?),
        Space::MultiDiscrete(_) | Space::MultiBinary(_) => {
            Actions::MultiDiscrete(contiguous::<i64>(&a, "int64")?)
        }
    })
}

/// Checks each env's action against `space` (the first bad one is reported as the vector
/// env would, with its index), so that a bad action never leaves a batch half stepped.
fn check_each(
    space: &Space,
    dim: usize,
    actions: ActionsRef<'_>,
    n: usize,
) -> Result<(), CoreError> {
    for i in 0..n {
        let a = actions.get(i, dim);
        space.check_action(a).map_err(|e| CoreError::InEnv {
            index: i,
            source: Box::new(e),
        })?;
    }
    Ok(())
}

/// A fresh batch of observations of `space` from the env-major `obs` buffer: shape
/// `(num_envs, *shape)` of the space's dtype (`int64` for `Discrete` and `MultiDiscrete`,
/// `int8` for `MultiBinary`), as Gymnasium's `batch_space` gives.
fn batch_obs_to_py<'py>(
    py: Python<'py>,
    space: &Space,
    num_envs: usize,
    obs: &[f32],
) -> PyResult<Bound<'py, PyAny>> {
    match space {
        Space::Box(b) => {
            let shape: Vec<usize> = std::iter::once(num_envs)
                .chain(b.shape().iter().copied())
                .collect();
            match b.dtype() {
                Dtype::F32 => {
                    let view = ArrayViewD::from_shape(IxDyn(&shape), obs)
                        .map_err(|e| PyValueError::new_err(e.to_string()))?;
                    Ok(PyArrayDyn::from_array(py, &view).into_any())
                }
                Dtype::F64 => {
                    let view = ArrayViewD::from_shape(IxDyn(&shape), obs)
                        .map_err(|e| PyValueError::new_err(e.to_string()))?;
                    Ok(PyArrayDyn::from_array(py, &view.mapv(f64::from)).into_any())
                }
            }
        }
        Space::Discrete(_) => Ok(PyArray1::from_iter(py, obs.iter().map(|&x| x as i64)).into_any()),
        Space::MultiDiscrete(m) => {
            let flat = PyArray1::from_iter(py, obs.iter().map(|&x| x as i64));
            Ok(flat.reshape(IxDyn(&[num_envs, m.len()]))?.into_any())
        }
        Space::MultiBinary(m) => {
            let flat = PyArray1::from_iter(py, obs.iter().map(|&x| x as i8));
            Ok(flat.reshape(IxDyn(&[num_envs, m.n()]))?.into_any())
        }
    }
}

/// Fresh, uninitialised arrays for one step of a CartPole batch (`CartPoleVec::step_into`
/// writes every element): observations `(n, 4)` float32, rewards float64, `terminated` and
/// `truncated` bool.
struct Outputs<'py> {
    obs: Bound<'py, PyArray2<f32>>,
    rewards: Bound<'py, PyArray1<f64>>,
    terminated: Bound<'py, PyArray1<bool>>,
    truncated: Bound<'py, PyArray1<bool>>,
}

// The binding's one use of `unsafe` (see the crate docs): numpy's uninitialised arrays, and
// their memory as `MaybeUninit` slices for the stepping threads.
#[allow(unsafe_code)]
impl<'py> Outputs<'py> {
    fn new(py: Python<'py>, n: usize) -> Self {
        // SAFETY: the arrays are uninitialised, and are returned to Python only after
        // `step_into` has written every element (on an error they are dropped unread).
        unsafe {
            Self {
                obs: PyArray2::new(py, [n, 4], false),
                rewards: PyArray1::new(py, n, false),
                terminated: PyArray1::new(py, n, false),
                truncated: PyArray1::new(py, n, false),
            }
        }
    }

    /// The arrays' memory as `step_into`'s outputs.
    fn step_outputs(&self, n: usize) -> StepOutputs<'static> {
        use std::mem::MaybeUninit;
        use std::slice::from_raw_parts_mut as mk;
        // SAFETY: each array is C-contiguous, owns its data (so `data()` is its start) and
        // has the length given; nothing else can reach these fresh arrays, and they outlive
        // the step, which is the only user of the slices (the `'static` lifetime never
        // escapes `step`).
        unsafe {
            StepOutputs {
                obs: mk(self.obs.data().cast::<MaybeUninit<f32>>(), 4 * n),
                rewards: mk(self.rewards.data().cast::<MaybeUninit<f64>>(), n),
                terminated: mk(self.terminated.data().cast::<MaybeUninit<bool>>(), n),
                truncated: mk(self.truncated.data().cast::<MaybeUninit<bool>>(), n),
            }
        }
    }
}

/// One env's observation as the single env returns it (see `convert::obs_to_py`).
fn single_obs_to_py<'py>(
    py: Python<'py>,
    space: &Space,
    obs: &[f32],
) -> PyResult<Bound<'py, PyAny>> {
    convert::obs_to_py(py, space, obs.to_vec())
}

/// The values of one info key over the envs, typed by the first value seen (Gymnasium's
/// `VectorEnv._add_info`: `int`/`float`/`bool` arrays, `(num_envs, k)` arrays for arrays,
/// `object` arrays otherwise).
enum Column {
    Bool(Vec<bool>),
    Int(Vec<i64>),
    Float(Vec<f64>),
    Floats(Vec<f64>, usize),
    Text(Vec<Option<String>>),
}

impl Column {
    fn new(first: &InfoValue, n: usize) -> Self {
        match first {
            InfoValue::Bool(_) => Column::Bool(vec![false; n]),
            InfoValue::Int(_) => Column::Int(vec![0; n]),
            InfoValue::Float(_) => Column::Float(vec![0.0; n]),
            InfoValue::Floats(v) => Column::Floats(vec![0.0; n * v.len()], v.len()),
            InfoValue::Text(_) => Column::Text(vec![None; n]),
        }
    }

    /// Stores env `i`'s value, converted to the column's type as numpy's assignment would.
    fn set(&mut self, i: usize, v: &InfoValue) {
        let num = || match v {
            InfoValue::Bool(b) => f64::from(u8::from(*b)),
            InfoValue::Int(x) => *x as f64,
            InfoValue::Float(x) => *x,
            InfoValue::Floats(x) => x.first().copied().unwrap_or(0.0),
            InfoValue::Text(_) => f64::NAN,
        };
        match self {
            Column::Bool(c) => c[i] = num() != 0.0,
            Column::Int(c) => {
                c[i] = match v {
                    InfoValue::Int(x) => *x,
                    _ => num() as i64,
                }
            }
            Column::Float(c) => c[i] = num(),
            Column::Floats(c, k) => {
                let row = &mut c[i * *k..(i + 1) * *k];
                match v {
                    InfoValue::Floats(x) => {
                        for (o, x) in row.iter_mut().zip(x) {
                            *o = *x;
                        }
                    }
                    _ => row.fill(num()),
                }
            }
            Column::Text(c) => {
                c[i] = Some(match v {
                    InfoValue::Text(t) => t.clone(),
                    other => format!("{other:?}"),
                })
            }
        }
    }

    fn to_py<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self {
            Column::Bool(c) => PyArray1::from_slice(py, c).into_any(),
            Column::Int(c) => PyArray1::from_slice(py, c).into_any(),
            Column::Float(c) => PyArray1::from_slice(py, c).into_any(),
            Column::Floats(c, k) => PyArray1::from_slice(py, c)
                .reshape(IxDyn(&[n, *k]))?
                .into_any(),
            Column::Text(c) => {
                let list = PyList::new(py, c.iter().map(|t| t.as_deref()))?;
                object_array(py, list.as_any())?
            }
        })
    }
}

/// A 1-d numpy `object` array holding the items of `items` (a list).
fn object_array<'py>(py: Python<'py>, items: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy")?;
    let n = items.len()?;
    let arr = np.call_method1("empty", (n, "object"))?;
    // Slice assignment keeps nested arrays as elements (`np.array(list)` would stack them).
    arr.set_item(pyo3::types::PySlice::full(py), items)?;
    Ok(arr)
}

/// Adds the infos of the envs where `include[i]` to `d` in Gymnasium's vector format.
fn add_infos(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    infos: &[Info],
    include: impl Fn(usize) -> bool,
) -> PyResult<()> {
    let n = infos.len();
    let mut columns: Vec<(&str, Column, Vec<bool>)> = Vec::new();
    for (i, info) in infos.iter().enumerate() {
        if info.is_empty() || !include(i) {
            continue;
        }
        for (k, v) in info.iter() {
            let slot = match columns.iter().position(|(key, _, _)| *key == k) {
                Some(p) => p,
                None => {
                    columns.push((k, Column::new(v, n), vec![false; n]));
                    columns.len() - 1
                }
            };
            let (_, col, mask) = &mut columns[slot];
            col.set(i, v);
            mask[i] = true;
        }
    }
    for (k, col, mask) in &columns {
        d.set_item(*k, col.to_py(py, n)?)?;
        d.set_item(format!("_{k}"), PyArray1::from_slice(py, mask))?;
    }
    Ok(())
}

/// `seed` as per-env seeds: `None`, an int (env `i` gets `seed + i`) or a sequence of
/// `num_envs` ints or `None`s.
enum Seeds {
    Base(Option<u64>),
    Each(Vec<Option<u64>>),
}

fn seeds_from_py(seed: Option<&Bound<'_, PyAny>>, num_envs: usize) -> PyResult<Seeds> {
    let Some(seed) = seed.filter(|s| !s.is_none()) else {
        return Ok(Seeds::Base(None));
    };
    let sequence = seed.hasattr("__len__")? && !seed.is_instance_of::<pyo3::types::PyString>();
    // An int (numpy's scalars included) or a bool, which `seed_from_py` rejects with its
    // message; an array of seeds also has `__index__`, so sequences are told apart first.
    if seed.is_instance_of::<pyo3::types::PyInt>() || !sequence && seed.hasattr("__index__")? {
        return convert::seed_from_py(Some(seed)).map(Seeds::Base);
    }
    if !sequence {
        return Err(PyTypeError::new_err(format!(
            "seed must be an int, a list of {num_envs} ints or Nones, or None, found {} {}",
            seed.get_type().name()?,
            seed.repr()?
        )));
    }
    let items: Vec<Bound<'_, PyAny>> = seed.try_iter()?.collect::<PyResult<_>>()?;
    if items.len() != num_envs {
        return Err(PyValueError::new_err(format!(
            "seed has {} entries, expected num_envs = {num_envs} (one int or None per env)",
            items.len()
        )));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, s)| {
            convert::seed_from_py(Some(s)).map_err(|e| {
                let msg = format!("seed[{i}]: {}", e.value(s.py()));
                PyErr::from_type(e.get_type(s.py()), msg)
            })
        })
        .collect::<PyResult<Vec<_>>>()
        .map(Seeds::Each)
}

#[pymethods]
impl NativeVectorEnv {
    #[new]
    #[pyo3(signature = (id, num_envs, *, autoreset_mode="next_step", mode="auto", threads=None, max_episode_steps=None, **kwargs))]
    fn new(
        id: &str,
        num_envs: &Bound<'_, PyAny>,
        autoreset_mode: &str,
        mode: &str,
        threads: Option<&Bound<'_, PyAny>>,
        max_episode_steps: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let count = |field: &str, v: &Bound<'_, PyAny>| -> PyResult<usize> {
            match convert::steps_from_py(field, Some(v))? {
                Some(0) | None => Err(PyValueError::new_err(format!(
                    "invalid {field} = 0: expected at least 1"
                ))),
                Some(n) => usize::try_from(n).map_err(|_| {
                    PyValueError::new_err(format!("invalid {field} = {n}: too large"))
                }),
            }
        };
        let n = count("num_envs", num_envs)?;
        let threads = match threads.filter(|t| !t.is_none()) {
            Some(t) => count("threads", t)?,
            None => 1,
        };
        let autoreset = autoreset_from_str(autoreset_mode)?;
        let mut options = MakeOptions {
            max_episode_steps: convert::steps_from_py("max_episode_steps", max_episode_steps)?,
            // A vector env resets every env whose episode ended, so the order check can
            // never fire: the hot path goes without it (as `rlforge bench-env` does).
            disable_order_enforcing: true,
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
        let cartpole = spec.kind == EnvKind::CartPole;
        let batched = match mode {
            "auto" => cartpole,
            "batched" if cartpole => true,
            "batched" => {
                return Err(PyValueError::new_err(format!(
                    "invalid mode = \"batched\" for `{id}`: the struct-of-arrays batch is \
                     CartPole's only; expected \"auto\" or \"sync\""
                )));
            }
            "sync" => false,
            other => {
                return Err(PyValueError::new_err(format!(
                    "invalid mode = {other:?}: expected \"auto\", \"batched\" or \"sync\""
                )));
            }
        };
        let threaded = ThreadedOptions {
            threads,
            ..ThreadedOptions::default()
        };
        let mut cartpole_params = None;
        let backend = if cartpole {
            // `make_typed` checks the keywords and the time limit exactly as `make` does.
            let make = || registry::make_typed::<CartPole>(id, &options).map_err(envs_err);
            let proto = make()?;
            cartpole_params = Some(proto.inner().dynamics.params);
            if batched {
                let v = CartPoleVec::with_options(
                    n,
                    CartPoleVecOptions {
                        params: proto.inner().dynamics.params,
                        max_episode_steps: proto.max_episode_steps(),
                        autoreset,
                        threads,
                        ..CartPoleVecOptions::default()
                    },
                )
                .map_err(core_err)?;
                Backend::Batched(Box::new(v))
            } else {
                let envs = (0..n).map(|_| make()).collect::<PyResult<Vec<_>>>()?;
                if threads > 1 {
                    Backend::CartPoleThreaded(Box::new(
                        ThreadedVectorEnv::with_options(envs, autoreset, threaded)
                            .map_err(core_err)?,
                    ))
                } else {
                    Backend::CartPoleSync(Box::new(
                        SyncVectorEnv::new(envs, autoreset).map_err(core_err)?,
                    ))
                }
            }
        } else {
            let envs = (0..n)
                .map(|_| registry::make(id, &options).map_err(envs_err))
                .collect::<PyResult<Vec<_>>>()?;
            if threads > 1 {
                Backend::Threaded(Box::new(
                    ThreadedVectorEnv::with_options(envs, autoreset, threaded).map_err(core_err)?,
                ))
            } else {
                Backend::Sync(Box::new(
                    SyncVectorEnv::new(envs, autoreset).map_err(core_err)?,
                ))
            }
        };
        let probe = registry::make(id, &options).map_err(envs_err)?;
        let venv = backend.venv_ref();
        let threads = match &backend {
            Backend::Batched(v) => v.threads(),
            Backend::CartPoleThreaded(v) => v.threads(),
            Backend::Threaded(v) => v.threads(),
            Backend::CartPoleSync(_) | Backend::Sync(_) => 1,
        };
        Ok(Self {
            id: spec.id.to_owned(),
            num_envs: n,
            observation_space: venv.single_observation_space().clone(),
            action_space: venv.single_action_space().clone(),
            obs_dim: venv.obs_dim(),
            act_dim: venv.action_dim(),
            mode: autoreset,
            threads,
            render_modes: probe.render_modes().to_vec(),
            render_fps: spec.render_fps(),
            max_episode_steps: options.max_episode_steps.or(spec.max_episode_steps),
            cartpole_params,
            backend: Mutex::new(backend),
        })
    }

    /// The registered id, e.g. `"CartPole-v1"`.
    #[getter]
    fn id(&self) -> &str {
        &self.id
    }

    /// Number of envs in the batch.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// The observation space of one env, as a tuple (see `rlforge._spaces`).
    #[getter]
    fn single_observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        convert::space_to_py(py, &self.observation_space)
    }

    /// The action space of one env, as a tuple (see `rlforge._spaces`).
    #[getter]
    fn single_action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        convert::space_to_py(py, &self.action_space)
    }

    /// `"next_step"` or `"same_step"`.
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        match self.mode {
            AutoresetMode::NextStep => "next_step",
            AutoresetMode::SameStep => "same_step",
        }
    }

    /// The Rust vector env stepping the batch: `"CartPoleVec"`, `"SyncVectorEnv"` or
    /// `"ThreadedVectorEnv"`.
    #[getter]
    fn backend(&self) -> &'static str {
        self.lock().name()
    }

    /// Threads stepping the batch, the caller's included (fewer than asked for when the
    /// batch is too small to split).
    #[getter]
    fn threads(&self) -> usize {
        self.threads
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

    /// Resets every env: `reset(seed=None) -> (obs, infos)`. `seed` is `None` (every env
    /// continues its stream), an int (env `i` gets `seed + i`, as Gymnasium does) or a list
    /// of `num_envs` ints or `None`s.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let seeds = seeds_from_py(seed, self.num_envs)?;
        let mut guard = self.lock();
        let backend = &mut *guard;
        py.detach(|| match &seeds {
            Seeds::Base(s) => backend.venv().reset(*s),
            Seeds::Each(s) => backend.venv().reset_each(s),
        })
        .map_err(vec_err)?;
        let venv = backend.venv_ref();
        let obs = batch_obs_to_py(
            py,
            &self.observation_space,
            self.num_envs,
            venv.observations(),
        )?;
        let infos = PyDict::new(py);
        add_infos(py, &infos, venv.infos(), |_| true)?;
        Ok((obs, infos))
    }

    /// Steps every env with its action: `step(actions) -> (obs, rewards, terminated,
    /// truncated, infos)`, fresh arrays of shapes `(num_envs, *obs_shape)`, `(num_envs,)`
    /// float64, `(num_envs,)` bool and `(num_envs,)` bool. `actions` is an array of shape
    /// `(num_envs, *action_shape)` (`(num_envs,)` for a `Discrete` space), read in place
    /// when it is C-contiguous with the batch's dtype (`int64`, or `float32` for `Box`).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let actions = actions_from_py(&self.action_space, self.num_envs, actions)?;
        let acts = actions.as_ref()?;
        let mut guard = self.lock();
        let backend = &mut *guard;
        let (n, dim, space) = (self.num_envs, self.act_dim, &self.action_space);
        let (obs, rewards, term, trunc) = if let Backend::Batched(v) = backend {
            // Fresh arrays that the threads stepping the envs fill, each with the rows of
            // its own envs: copying every output here, after the step, pulled the worker's
            // half across cores (with 2 threads, 1.4 µs of a 6.4 µs step of 1,024 envs in
            // pure Rust; 0.6 µs of 8.1 µs on one thread).
            let out = Outputs::new(py, n);
            let step = out.step_outputs(n);
            py.detach(|| v.step_into(acts, step)).map_err(vec_err)?;
            (
                out.obs.into_any(),
                out.rewards,
                out.terminated,
                out.truncated,
            )
        } else {
            py.detach(|| {
                if !backend.checks_actions_first() {
                    check_each(space, dim, acts, n)?;
                }
                backend.venv().step(acts)
            })
            .map_err(vec_err)?;
            let venv = backend.venv_ref();
            let obs = batch_obs_to_py(py, &self.observation_space, n, venv.observations())?;
            let rewards = PyArray1::from_slice(py, venv.rewards());
            let statuses = venv.statuses();
            let term = PyArray1::from_iter(py, statuses.iter().map(|s| *s == Status::Terminated));
            let trunc = PyArray1::from_iter(py, statuses.iter().map(|s| *s == Status::Truncated));
            (obs, rewards, term, trunc)
        };
        let batched = matches!(backend, Backend::Batched(_));
        let venv = backend.venv_ref();
        let infos = PyDict::new(py);
        if self.mode == AutoresetMode::SameStep {
            let mask = venv.final_mask();
            if mask.iter().any(|&m| m) {
                // Gymnasium 1.x's SyncVectorEnv: `final_obs` is an object array holding
                // each finished env's last observation (None elsewhere), `final_info` the
                // vector infos of those envs' last steps, both with their masks.
                let d = self.obs_dim;
                let fo = venv.final_observations();
                let items = PyList::empty(py);
                for (i, &m) in mask.iter().enumerate() {
                    if m {
                        items.append(single_obs_to_py(
                            py,
                            &self.observation_space,
                            &fo[i * d..(i + 1) * d],
                        )?)?;
                    } else {
                        items.append(py.None())?;
                    }
                }
                infos.set_item("final_obs", object_array(py, items.as_any())?)?;
                infos.set_item("_final_obs", PyArray1::from_slice(py, mask))?;
                let final_info = PyDict::new(py);
                add_infos(py, &final_info, venv.final_infos(), |i| mask[i])?;
                infos.set_item("final_info", final_info)?;
                infos.set_item("_final_info", PyArray1::from_slice(py, mask))?;
            }
        }
        // CartPoleVec never writes an info (its `infos()` are empty by construction): its
        // hot path skips the scan over them.
        if !batched {
            add_infos(py, &infos, venv.infos(), |_| true)?;
        }
        Ok((obs, rewards, term, trunc, infos))
    }

    /// Which envs were reset during the last step (`NextStep`: their action was ignored;
    /// `SameStep`: they ended an episode and were reset), as a fresh bool array.
    fn reset_mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.lock().venv_ref().reset_mask())
    }

    /// The statistics of the episodes that ended on the last step: `(returns, lengths)`,
    /// float64 and int64 arrays over envs, valid where the step's `terminated | truncated`
    /// holds (rlforge counts them in Rust, like Gymnasium's `RecordEpisodeStatistics`).
    fn episode_statistics<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<i64>>) {
        let backend = self.lock();
        let venv = backend.venv_ref();
        (
            PyArray1::from_slice(py, venv.episode_returns()),
            PyArray1::from_iter(py, venv.episode_lengths().iter().map(|&l| l as i64)),
        )
    }

    /// CartPole's physics states `[x, x_dot, theta, theta_dot]` of every env, a
    /// `(num_envs, 4)` float64 array (each env's Gymnasium `env.unwrapped.state`);
    /// `AttributeError` for other envs.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let backend = self.lock();
        let mut flat = Vec::with_capacity(self.num_envs * 4);
        for i in 0..self.num_envs {
            let Some(s) = backend.state(i) else {
                return Err(no_state(&self.id));
            };
            flat.extend_from_slice(&s);
        }
        Ok(PyArray1::from_vec(py, flat)
            .reshape(IxDyn(&[self.num_envs, 4]))?
            .into_any())
    }

    /// Puts CartPole env `index` in `state` `[x, x_dot, theta, theta_dot]` (after `reset`:
    /// its next step starts from it).
    fn set_state(&self, index: usize, state: Vec<f64>) -> PyResult<()> {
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
        if index >= self.num_envs {
            return Err(PyValueError::new_err(format!(
                "invalid index = {index}: expected an env index below num_envs = {}",
                self.num_envs
            )));
        }
        match self.lock().set_state(index, state) {
            Ok(true) => Ok(()),
            Ok(false) => Err(no_state(&self.id)),
            Err(e) => Err(core_err(e)),
        }
    }

    /// Renders env `index` in `mode` (`"rgb_array"`: an `(H, W, 3)` `uint8` array;
    /// `"ansi"`: a `str`), one of `render_modes`.
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        mode: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mode = convert::render_mode_from_str(mode, &self.render_modes)?;
        if index >= self.num_envs {
            return Err(PyValueError::new_err(format!(
                "invalid index = {index}: expected an env index below num_envs = {}",
                self.num_envs
            )));
        }
        let params = self.cartpole_params;
        let mut guard = self.lock();
        let backend = &mut *guard;
        let frame = py
            .detach(|| backend.render(index, mode, params))
            .map_err(core_err)?;
        convert::render_to_py(py, frame)
    }

    fn __repr__(&self) -> String {
        format!("NativeVectorEnv({:?}, num_envs={})", self.id, self.num_envs)
    }
}

fn no_state(id: &str) -> PyErr {
    PyAttributeError::new_err(format!(
        "`{id}` does not expose its state: only CartPole does"
    ))
}
