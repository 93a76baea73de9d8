//! The tabular part of `rlforge.mdp`: models, exact solvers, Markov chains, grid worlds and
//! the Tiger POMDP, converted from numpy and delegated to `rlforge_mdp`.
//!
//! Every class here is wrapped by a Python class of `python/rlforge/mdp.py`, which turns
//! scipy matrices into their CSR arrays and tuples into result objects; everything else
//! (validation, solving) is `rlforge_mdp`'s. Long calls (building from arrays, solving,
//! evaluating, propagating) release the GIL.
//!
//! Errors ([`mdp_err`]): an array of the wrong kind is a `TypeError`; a problem in the model,
//! a policy or a parameter is a `ValueError` carrying `rlforge_mdp`'s message (which names the
//! field, the value and what was expected); a solver that reaches its iteration limit raises
//! `RuntimeError`.

use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use rlforge_mdp::grid::{self, GridWorld, Slip};
use rlforge_mdp::import::{
    CsrArrays, CsrIndex, GymTransition, GymnasiumTable, PArrays, RArrays, from_gymnasium,
    from_pymdptoolbox_arrays_direct_threads, to_pymdptoolbox,
};
use rlforge_mdp::solve::{
    EvalMethod, Solution, SolveOptions, Stopping, evaluate_iterative_with, per_row_table_flat,
};
use rlforge_mdp::{
    MarkovChain, Mdp, MdpError, Policy, Pomdp, Storage, evaluate_exact, policy_iteration, q_values,
    value_iteration,
};

use crate::convert::py_shape;

/// An [`MdpError`] as a Python exception: `RuntimeError` for a solver out of iterations,
/// `ValueError` otherwise, with the Rust message.
pub fn mdp_err(e: MdpError) -> PyErr {
    match e {
        MdpError::NotConverged { .. } => PyRuntimeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// `mdp_err` with `field: ` in front of the message.
fn field_err(field: &str, e: MdpError) -> PyErr {
    match e {
        MdpError::NotConverged { .. } => PyRuntimeError::new_err(format!("{field}: {e}")),
        other => PyValueError::new_err(format!("{field}: {other}")),
    }
}

// ---------------------------------------------------------------------------------------------
// Arrays
// ---------------------------------------------------------------------------------------------

/// `obj` as a numpy array (`numpy.asarray` for lists and scalars), with its field name in
/// errors.
fn ndarray<'py>(obj: &Bound<'py, PyAny>, field: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj,)).map_err(|e| {
        PyTypeError::new_err(format!(
            "{field} must be a numpy array (or convertible to one): {e}"
        ))
    })?;
    a.cast_into::<PyUntypedArray>().map_err(|e| {
        PyTypeError::new_err(format!("{field}: numpy.asarray did not give an array: {e}"))
    })
}

/// `obj` as a C-contiguous float64 array (bool, integer and float dtypes are converted;
/// anything else is a `TypeError` naming `field`).
fn f64_array<'py>(obj: &Bound<'py, PyAny>, field: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = ndarray(obj, field)?;
    let kind = a.dtype().kind();
    if !b"biuf".contains(&kind) {
        return Err(PyTypeError::new_err(format!(
            "{field} must be an array of real numbers, found dtype {} with shape {}",
            a.dtype(),
            py_shape(a.shape())
        )));
    }
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (a, "float64"))?;
    a.cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| PyTypeError::new_err(format!("{field}: {e}")))
}

/// A Python float parameter that must be a real number (not a bool or a str).
fn real(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<f64> {
    if obj.is_instance_of::<pyo3::types::PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "{field} must be a real number, found bool {}",
            obj.repr()?
        )));
    }
    obj.extract::<f64>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{field} must be a real number, found {} {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default(),
            obj.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    })
}

/// One CSR matrix handed over by `rlforge.mdp`: `(shape, indptr, indices, data)`.
struct CsrOwned<'py, I: Element> {
    shape: (usize, usize),
    indptr: PyReadonlyArrayDyn<'py, I>,
    indices: PyReadonlyArrayDyn<'py, I>,
    data: PyReadonlyArrayDyn<'py, f64>,
}

/// The index dtype of a list of CSR tuples: `true` for int64, `false` for int32.
fn csr_is_wide(mats: &Bound<'_, PyList>, field: &str) -> PyResult<bool> {
    let first = mats.get_item(0)?;
    let t = first.cast::<PyTuple>()?;
    let indptr = ndarray(&t.get_item(1)?, &format!("{field}[0].indptr"))?;
    match (indptr.dtype().kind(), indptr.dtype().itemsize()) {
        (b'i', 8) => Ok(true),
        (b'i', 4) => Ok(false),
        _ => Err(PyTypeError::new_err(format!(
            "{field}[0].indptr must be int32 or int64, found dtype {}",
            indptr.dtype()
        ))),
    }
}

/// Reads the CSR tuples of `field` (`P` or `R`), all with index type `I`.
fn csr_list<'py, I: Element>(
    mats: &Bound<'py, PyList>,
    field: &str,
) -> PyResult<Vec<CsrOwned<'py, I>>> {
    let mut out = Vec::with_capacity(mats.len());
    for (a, item) in mats.iter().enumerate() {
        let name = format!("{field}[{a}]");
        let t = item.cast::<PyTuple>().map_err(|_| {
            PyTypeError::new_err(format!(
                "{name} must be a (shape, indptr, indices, data) tuple"
            ))
        })?;
        let (shape, indptr, indices, data): (
            (usize, usize),
            Bound<'py, PyAny>,
            Bound<'py, PyAny>,
            Bound<'py, PyAny>,
        ) = t.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "{name} must be a (shape, indptr, indices, data) tuple"
            ))
        })?;
        let idx = |x: &Bound<'py, PyAny>, what: &str| -> PyResult<PyReadonlyArrayDyn<'py, I>> {
            let arr = x.cast::<PyArrayDyn<I>>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "{name}.{what} must be a contiguous integer array of the same dtype as {field}[0].indptr"
                ))
            })?;
            Ok(arr.readonly())
        };
        let indptr = idx(&indptr, "indptr")?;
        let indices = idx(&indices, "indices")?;
        let data = f64_array(&data, &format!("{name}.data"))?.readonly();
        out.push(CsrOwned {
            shape,
            indptr,
            indices,
            data,
        });
    }
    Ok(out)
}

fn slice<'a, T: Element>(a: &'a PyReadonlyArrayDyn<'_, T>, field: &str) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{field} must be a contiguous array")))
}

fn csr_views<'a, I: Element + CsrIndex>(
    mats: &'a [CsrOwned<'_, I>],
    field: &str,
) -> PyResult<Vec<CsrArrays<'a, I>>> {
    mats.iter()
        .enumerate()
        .map(|(a, m)| {
            Ok(CsrArrays {
                shape: m.shape,
                indptr: slice(&m.indptr, &format!("{field}[{a}].indptr"))?,
                indices: slice(&m.indices, &format!("{field}[{a}].indices"))?,
                data: slice(&m.data, &format!("{field}[{a}].data"))?,
            })
        })
        .collect()
}

/// The reward argument once read: a dense array with its shape, or CSR matrices.
enum RIn<'py, I: Element> {
    Dense(PyReadonlyArrayDyn<'py, f64>, Vec<usize>),
    Csr(Vec<CsrOwned<'py, I>>),
}

/// Builds from pymdptoolbox arrays with index type `I` (`P` and `R` lists).
fn build_arrays<I: Element + CsrIndex>(
    py: Python<'_>,
    p: &Bound<'_, PyAny>,
    r: &Bound<'_, PyAny>,
    gamma: f64,
    storage: Storage,
    threads: usize,
) -> PyResult<Mdp> {
    // P: an (A, S, S) array or a list of CSR tuples.
    let p_csr: Option<Vec<CsrOwned<'_, I>>> = match p.cast::<PyList>() {
        Ok(l) => Some(csr_list::<I>(l, "P")?),
        Err(_) => None,
    };
    let p_dense = match &p_csr {
        Some(_) => None,
        None => {
            let a = f64_array(p, "P")?;
            let shape = a.shape().to_vec();
            match shape.as_slice() {
                [_, s1, s2] if s1 == s2 => {}
                [_, _, _] => {
                    return Err(PyValueError::new_err(format!(
                        "P has shape {}: each P[a] must be square (S, S); expected (A, S, S)",
                        py_shape(&shape)
                    )));
                }
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "P has shape {}, expected (A, S, S) (or a list of A (S, S) matrices)",
                        py_shape(&shape)
                    )));
                }
            }
            Some((a.readonly(), shape))
        }
    };
    let (na, ns) = match (&p_csr, &p_dense) {
        (Some(m), _) => (m.len(), m.first().map_or(0, |m| m.shape.0)),
        (None, Some((_, shape))) => (shape[0], shape[1]),
        (None, None) => (0, 0),
    };
    let r_in: RIn<'_, I> = match r.cast::<PyList>() {
        Ok(l) => RIn::Csr(csr_list::<I>(l, "R")?),
        Err(_) => {
            let a = f64_array(r, "R")?;
            let shape = a.shape().to_vec();
            RIn::Dense(a.readonly(), shape)
        }
    };
    let p_views = match &p_csr {
        Some(m) => Some(csr_views(m, "P")?),
        None => None,
    };
    let p_arr = match (&p_views, &p_dense) {
        (Some(v), _) => PArrays::Csr(v.as_slice()),
        (None, Some((a, _))) => PArrays::Dense {
            data: slice(a, "P")?,
            n_actions: na,
            n_states: ns,
        },
        (None, None) => unreachable_p()?,
    };
    let r_views = match &r_in {
        RIn::Csr(m) => Some(csr_views(m, "R")?),
        RIn::Dense(..) => None,
    };
    let r_arr = match (&r_in, &r_views) {
        (RIn::Csr(_), Some(v)) => RArrays::PerTransitionCsr(v.as_slice()),
        (RIn::Dense(a, shape), _) => {
            let data = slice(a, "R")?;
            match shape.as_slice() {
                [n] if *n == ns => RArrays::PerState(data),
                [n, m] if (*n, *m) == (ns, na) => RArrays::PerStateAction(data),
                [x, y, z] if (*x, *y, *z) == (na, ns, ns) => RArrays::PerTransition(data),
                [n, m] if (*n, *m) == (na, ns) => {
                    return Err(PyValueError::new_err(format!(
                        "R has shape {} = (A, S); pymdptoolbox reads a 2-D R as (S, A) = ({ns}, {na}): pass R.T",
                        py_shape(shape)
                    )));
                }
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "R has shape {}, expected (S,) = ({ns},), (S, A) = ({ns}, {na}) or (A, S, S) = ({na}, {ns}, {ns})",
                        py_shape(shape)
                    )));
                }
            }
        }
        (RIn::Csr(_), None) => unreachable_p()?,
    };
    py.detach(|| from_pymdptoolbox_arrays_direct_threads(p_arr, r_arr, gamma, storage, threads))
        .map_err(mdp_err)
}

/// (A branch the matches above never take; an error rather than a panic all the same.)
fn unreachable_p<T>() -> PyResult<T> {
    Err(PyRuntimeError::new_err(
        "internal error: P was neither dense nor CSR",
    ))
}

fn storage_from_str(s: &str) -> PyResult<Storage> {
    match s {
        "auto" => Ok(Storage::Auto),
        "dense" => Ok(Storage::Dense),
        "sparse" => Ok(Storage::Sparse),
        other => Err(PyValueError::new_err(format!(
            "storage = {other:?} is invalid (expected \"auto\", \"dense\" or \"sparse\")"
        ))),
    }
}

/// `gamma`, checked as a number (its range is `rlforge_mdp`'s check).
fn gamma_of(gamma: &Bound<'_, PyAny>) -> PyResult<f64> {
    real(gamma, "gamma")
}

// ---------------------------------------------------------------------------------------------
// NativeMdp
// ---------------------------------------------------------------------------------------------

/// A validated tabular MDP (`rlforge_mdp::Mdp`); `rlforge.mdp.MDP` wraps it.
#[pyclass(module = "rlforge._native", name = "NativeMdp", frozen)]
pub struct NativeMdp {
    mdp: Mdp,
    /// For a Gymnasium import: the table's state count and the terminal copies.
    gym: Option<(usize, Vec<usize>)>,
}

impl std::fmt::Debug for NativeMdp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NativeMdp")
            .field("n_states", &self.mdp.n_states())
            .field("n_actions", &self.mdp.n_actions())
            .finish_non_exhaustive()
    }
}

impl NativeMdp {
    fn new(mdp: Mdp) -> Self {
        Self { mdp, gym: None }
    }

    /// The policy argument: `(S,)` integer actions (a negative entry is allowed only on a
    /// terminal state, where it is ignored) or an `(S, A)` table of probabilities.
    fn policy(&self, policy: &Bound<'_, PyAny>) -> PyResult<Policy> {
        let m = &self.mdp;
        let a = ndarray(policy, "policy")?;
        let shape = a.shape().to_vec();
        match (shape.as_slice(), a.dtype().kind()) {
            ([_], b'i' | b'u') => {
                let ints = a
                    .call_method1("astype", ("int64",))?
                    .cast_into::<PyArrayDyn<i64>>()
                    .map_err(|e| PyTypeError::new_err(e.to_string()))?;
                let ints: Vec<i64> = ints.readonly().as_array().iter().copied().collect();
                if ints.len() != m.n_states() {
                    return Err(PyValueError::new_err(format!(
                        "policy has shape {}, expected ({},) (one action per state) or ({}, {}) (probabilities)",
                        py_shape(&shape),
                        m.n_states(),
                        m.n_states(),
                        m.n_actions()
                    )));
                }
                let mut actions = Vec::with_capacity(ints.len());
                for (s, &x) in ints.iter().enumerate() {
                    match usize::try_from(x) {
                        Ok(x) if x < m.n_actions() || m.is_terminal(s) => actions.push(x),
                        Err(_) if m.is_terminal(s) => actions.push(0),
                        _ => {
                            return Err(PyValueError::new_err(format!(
                                "policy[{s}] = {x} is out of range (expected an action in 0..{})",
                                m.n_actions()
                            )));
                        }
                    }
                }
                Policy::deterministic(m, &actions).map_err(|e| field_err("policy", e))
            }
            ([_], _) => Err(PyTypeError::new_err(format!(
                "policy of shape {} must hold integer actions, found dtype {}",
                py_shape(&shape),
                a.dtype()
            ))),
            ([s, n], _) if (*s, *n) == (m.n_states(), m.n_actions()) => {
                let t = f64_array(policy, "policy")?;
                let t = t.readonly();
                let table: Vec<Vec<f64>> = t
                    .as_array()
                    .outer_iter()
                    .map(|row| row.iter().copied().collect())
                    .collect();
                Policy::from_table(m, &table).map_err(|e| field_err("policy", e))
            }
            _ => Err(PyValueError::new_err(format!(
                "policy has shape {}, expected ({},) (one action per state) or ({}, {}) (probabilities)",
                py_shape(&shape),
                m.n_states(),
                m.n_states(),
                m.n_actions()
            ))),
        }
    }
}

/// A 1-D float vector of length `n`.
fn vector(v: &Bound<'_, PyAny>, field: &str, n: usize) -> PyResult<Vec<f64>> {
    let a = f64_array(v, field)?;
    if a.shape() != [n] {
        return Err(PyValueError::new_err(format!(
            "{field} has shape {}, expected ({n},)",
            py_shape(a.shape())
        )));
    }
    Ok(a.readonly().as_array().iter().copied().collect())
}

/// Solver options from the Python keywords.
fn options(
    epsilon: &Bound<'_, PyAny>,
    max_iter: &Bound<'_, PyAny>,
    threads: usize,
) -> PyResult<SolveOptions> {
    let epsilon = real(epsilon, "epsilon")?;
    if max_iter.is_instance_of::<pyo3::types::PyBool>() {
        return Err(PyTypeError::new_err(
            "max_iter must be an int, found a bool",
        ));
    }
    let max_iter: i64 = max_iter.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "max_iter must be an int, found {}",
            max_iter.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    })?;
    let max_iterations = usize::try_from(max_iter).map_err(|_| {
        PyValueError::new_err(format!(
            "max_iter = {max_iter} is invalid (expected at least 1)"
        ))
    })?;
    let opts = SolveOptions {
        epsilon,
        max_iterations,
        threads,
        ..SolveOptions::default()
    };
    opts.validate().map_err(mdp_err)?;
    Ok(opts)
}

/// A per-row vector as an (S, A) array, NaN where an action is unavailable; moved into numpy
/// without a copy when every state offers every action (from S row vectors, this took ~10 ms
/// of a 10^5 x 4 solve's return).
fn table<'py>(py: Python<'py>, m: &Mdp, per_row: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat = per_row_table_flat(m, per_row, f64::NAN).map_err(mdp_err)?;
    PyArray1::from_vec(py, flat).reshape([m.n_states(), m.n_actions()])
}

/// A solution as the tuple `rlforge.mdp.Solution` is made from:
/// `(V, Q, policy, iterations, sweeps, residual, elapsed, method)`, Q as (S, A) with NaN
/// where an action is unavailable, the policy as (S,) int64 with -1 on terminal states.
fn solution_to_py<'py>(py: Python<'py>, m: &Mdp, sol: Solution) -> PyResult<Bound<'py, PyTuple>> {
    let q = table(py, m, sol.q)?;
    let policy: Vec<i64> = sol
        .policy
        .iter()
        .map(|a| a.map_or(-1, |a| a as i64))
        .collect();
    (
        PyArray1::from_vec(py, sol.v),
        q,
        PyArray1::from_vec(py, policy),
        sol.iterations,
        sol.sweeps,
        sol.residual,
        sol.elapsed.as_secs_f64(),
        sol.method,
    )
        .into_pyobject(py)
}

#[pymethods]
impl NativeMdp {
    /// Builds from pymdptoolbox arrays: `p` an (A, S, S) array or a list of A
    /// `(shape, indptr, indices, data)` CSR tuples; `r` an (S,), (S, A) or (A, S, S) array
    /// or a list of A CSR tuples. The index arrays of all tuples share one dtype. `threads`
    /// builds on that many threads (0 = all cores); the model does not depend on it.
    #[staticmethod]
    #[pyo3(signature = (p, r, gamma, storage = "auto", threads = 0))]
    fn from_arrays(
        py: Python<'_>,
        p: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        gamma: &Bound<'_, PyAny>,
        storage: &str,
        threads: usize,
    ) -> PyResult<Self> {
        let gamma = gamma_of(gamma)?;
        let storage = storage_from_str(storage)?;
        let wide = [p, r]
            .iter()
            .filter_map(|x| x.cast::<PyList>().ok())
            .filter(|l| !l.is_empty())
            .map(|l| csr_is_wide(l, "P or R"))
            .next()
            .transpose()?
            .unwrap_or(true);
        if let Ok(l) = p.cast::<PyList>() {
            if l.is_empty() {
                return Err(PyValueError::new_err(
                    "P is an empty list, expected A >= 1 matrices of shape (S, S)",
                ));
            }
        }
        let mdp = if wide {
            build_arrays::<i64>(py, p, r, gamma, storage, threads)?
        } else {
            build_arrays::<i32>(py, p, r, gamma, storage, threads)?
        };
        Ok(Self::new(mdp))
    }

    /// Builds from a Gymnasium toy-text table `P[s][a]` = list of
    /// `(prob, next_state, reward, terminated)`: a dict keyed 0..S-1 (or a list), each value a
    /// dict keyed 0..A-1 (or a list).
    #[staticmethod]
    #[pyo3(signature = (table, gamma, initial_state_distrib = None))]
    fn from_gymnasium(
        table: &Bound<'_, PyAny>,
        gamma: &Bound<'_, PyAny>,
        initial_state_distrib: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let gamma = gamma_of(gamma)?;
        let states = indexed_items(table, "P")?;
        let mut p = Vec::with_capacity(states.len());
        for (s, acts) in states.iter().enumerate() {
            let acts = indexed_items(acts, &format!("P[{s}]"))?;
            let mut row = Vec::with_capacity(acts.len());
            for (a, list) in acts.iter().enumerate() {
                let path = format!("P[{s}][{a}]");
                let entries = list.try_iter().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "{path} must be a list of (prob, next_state, reward, terminated)"
                    ))
                })?;
                let mut out = Vec::new();
                for (i, e) in entries.enumerate() {
                    let e = e?;
                    let bad = || {
                        PyTypeError::new_err(format!(
                            "{path}[{i}] = {} is not (prob, next_state, reward, terminated) (float, int >= 0, float, bool)",
                            e.repr().map(|r| r.to_string()).unwrap_or_default()
                        ))
                    };
                    let (prob, next, reward, terminated): (f64, i64, f64, bool) =
                        e.extract().map_err(|_| bad())?;
                    let next = usize::try_from(next).map_err(|_| {
                        PyValueError::new_err(format!(
                            "{path}[{i}]: next_state = {next} is out of range (expected 0..{})",
                            states.len()
                        ))
                    })?;
                    out.push(GymTransition {
                        prob,
                        next,
                        reward,
                        terminated,
                    });
                }
                row.push(out);
            }
            p.push(row);
        }
        let initial_state_distrib = match initial_state_distrib.filter(|x| !x.is_none()) {
            Some(d) => Some(vector(d, "initial_state_distrib", p.len())?),
            None => None,
        };
        let imported = from_gymnasium(
            &GymnasiumTable {
                p,
                initial_state_distrib,
                action_names: None,
                env_id: None,
            },
            gamma,
        )
        .map_err(mdp_err)?;
        Ok(Self {
            mdp: imported.mdp,
            gym: Some((imported.n_source_states, imported.terminal_copies)),
        })
    }

    /// The number of states S.
    #[getter]
    fn n_states(&self) -> usize {
        self.mdp.n_states()
    }

    /// The number of actions A.
    #[getter]
    fn n_actions(&self) -> usize {
        self.mdp.n_actions()
    }

    /// The discount γ.
    #[getter]
    fn gamma(&self) -> f64 {
        self.mdp.gamma()
    }

    /// Stored transition entries (non-zeros when sparse, rows × S when dense).
    #[getter]
    fn n_entries(&self) -> usize {
        self.mdp.n_entries()
    }

    /// `"dense"` or `"sparse"`.
    #[getter]
    fn storage(&self) -> &'static str {
        if self.mdp.is_dense() {
            "dense"
        } else {
            "sparse"
        }
    }

    /// Terminal flags, (S,) bool.
    #[getter]
    fn terminal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.mdp.terminal())
    }

    /// The start distribution, (S,).
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.mdp.start())
    }

    /// State names, or `None`.
    #[getter]
    fn state_labels(&self) -> Option<Vec<String>> {
        self.mdp.state_labels().map(<[String]>::to_vec)
    }

    /// Action names.
    #[getter]
    fn action_labels(&self) -> Vec<String> {
        self.mdp.action_labels().to_vec()
    }

    /// For a Gymnasium import: `(n_source_states, terminal_copies)`, else `None`.
    #[getter]
    fn gymnasium_states(&self) -> Option<(usize, Vec<usize>)> {
        self.gym.clone()
    }

    /// The same model with another discount.
    fn with_gamma(&self, gamma: &Bound<'_, PyAny>) -> PyResult<Self> {
        let gamma = gamma_of(gamma)?;
        Ok(Self {
            mdp: self.mdp.clone().with_gamma(gamma).map_err(mdp_err)?,
            gym: self.gym.clone(),
        })
    }

    /// Expected rewards R(s, a) as (S, A), NaN where an action is unavailable.
    fn reward_table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        table(py, &self.mdp, self.mdp.row_rewards().to_vec())
    }

    /// pymdptoolbox arrays `(P (A, S, S), R (S, A))` of the model (terminal states become
    /// absorbing zero-reward self-loops).
    fn to_arrays<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let arr = to_pymdptoolbox(&self.mdp).map_err(mdp_err)?;
        let (na, ns) = (arr.n_actions, arr.n_states);
        let p = PyArray1::from_vec(py, arr.p)
            .reshape([na, ns, ns])?
            .into_any();
        let r = PyArray1::from_vec(py, arr.r_expected)
            .reshape([ns, na])?
            .into_any();
        Ok((p, r))
    }

    /// Value iteration; returns `(V, Q, policy, iterations, sweeps, residual, elapsed, method)`.
    #[pyo3(signature = (epsilon, max_iter, stopping, threads))]
    fn value_iteration<'py>(
        &self,
        py: Python<'py>,
        epsilon: &Bound<'py, PyAny>,
        max_iter: &Bound<'py, PyAny>,
        stopping: &str,
        threads: usize,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let mut opts = options(epsilon, max_iter, threads)?;
        opts.stopping = match stopping {
            "sup" => Stopping::SupNorm,
            "span" => Stopping::Span,
            other => {
                return Err(PyValueError::new_err(format!(
                    "stopping = {other:?} is invalid (expected \"sup\" or \"span\")"
                )));
            }
        };
        let sol = py
            .detach(|| value_iteration(&self.mdp, &opts))
            .map_err(mdp_err)?;
        solution_to_py(py, &self.mdp, sol)
    }

    /// Policy iteration; returns `(V, Q, policy, iterations, sweeps, residual, elapsed, method)`.
    #[pyo3(signature = (epsilon, max_iter, evaluation, threads))]
    fn policy_iteration<'py>(
        &self,
        py: Python<'py>,
        epsilon: &Bound<'py, PyAny>,
        max_iter: &Bound<'py, PyAny>,
        evaluation: &str,
        threads: usize,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let mut opts = options(epsilon, max_iter, threads)?;
        opts.evaluation = eval_method(evaluation)?;
        let sol = py
            .detach(|| policy_iteration(&self.mdp, &opts))
            .map_err(mdp_err)?;
        solution_to_py(py, &self.mdp, sol)
    }

    /// V^π of a policy ((S,) actions or (S, A) probabilities): `"exact"` (dense LU),
    /// `"iterative"` (to ‖V − V^π‖∞ ≤ epsilon) or `"auto"` (exact up to 4096 states).
    #[pyo3(signature = (policy, method, epsilon, max_iter))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        policy: &Bound<'py, PyAny>,
        method: &str,
        epsilon: &Bound<'py, PyAny>,
        max_iter: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let pol = self.policy(policy)?;
        let opts = options(epsilon, max_iter, 1)?;
        let exact = match eval_method(method)? {
            EvalMethod::Exact => true,
            EvalMethod::Iterative => false,
            EvalMethod::Auto => self.mdp.n_states() <= rlforge_mdp::solve::EXACT_EVAL_MAX_STATES,
        };
        let v = py
            .detach(|| {
                if exact {
                    evaluate_exact(&self.mdp, &pol)
                } else {
                    evaluate_iterative_with(&self.mdp, &pol, &opts).map(|e| e.v)
                }
            })
            .map_err(mdp_err)?;
        Ok(PyArray1::from_vec(py, v))
    }

    /// Q = R + γ P V as (S, A) (NaN where an action is unavailable).
    fn q_values<'py>(
        &self,
        py: Python<'py>,
        v: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v = vector(v, "V", self.mdp.n_states())?;
        let q = py.detach(|| q_values(&self.mdp, &v)).map_err(mdp_err)?;
        table(py, &self.mdp, q)
    }

    /// The Markov chain of a policy (terminal states absorbing).
    fn chain(&self, policy: &Bound<'_, PyAny>) -> PyResult<NativeChain> {
        let pol = self.policy(policy)?;
        Ok(NativeChain {
            chain: MarkovChain::from_policy(&self.mdp, &pol).map_err(mdp_err)?,
        })
    }
}

fn eval_method(s: &str) -> PyResult<EvalMethod> {
    match s {
        "auto" => Ok(EvalMethod::Auto),
        "exact" => Ok(EvalMethod::Exact),
        "iterative" => Ok(EvalMethod::Iterative),
        other => Err(PyValueError::new_err(format!(
            "evaluation = {other:?} is invalid (expected \"auto\", \"exact\" or \"iterative\")"
        ))),
    }
}

/// The items of a dict keyed 0..n-1 (as Gymnasium's `P`) or of a list, in index order.
fn indexed_items<'py>(obj: &Bound<'py, PyAny>, path: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
    if let Ok(d) = obj.cast::<PyDict>() {
        let n = d.len();
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            match d.get_item(i)? {
                Some(v) => out.push(v),
                None => {
                    return Err(PyValueError::new_err(format!(
                        "{path} is a dict of {n} items without the key {i} (expected the keys 0..{n})"
                    )));
                }
            }
        }
        return Ok(out);
    }
    if let Ok(l) = obj.cast::<PyList>() {
        return Ok(l.iter().collect());
    }
    Err(PyTypeError::new_err(format!(
        "{path} must be a dict keyed 0..n-1 or a list, found {}",
        obj.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )))
}

// ---------------------------------------------------------------------------------------------
// Markov chains
// ---------------------------------------------------------------------------------------------

/// A finite Markov chain (`rlforge_mdp::MarkovChain`); `rlforge.mdp.MarkovChain` wraps it.
#[pyclass(module = "rlforge._native", name = "NativeChain", frozen)]
#[derive(Debug)]
pub struct NativeChain {
    chain: MarkovChain,
}

#[pymethods]
impl NativeChain {
    /// A chain from a row-stochastic (S, S) matrix, `P[i, j]` = Pr(next = j | now = i).
    #[staticmethod]
    fn from_matrix(p: &Bound<'_, PyAny>) -> PyResult<Self> {
        let a = f64_array(p, "P")?;
        let shape = a.shape().to_vec();
        let n = match shape.as_slice() {
            [n, m] if n == m => *n,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "P has shape {}, expected a square (S, S) matrix",
                    py_shape(&shape)
                )));
            }
        };
        let a = a.readonly();
        let data = slice(&a, "P")?;
        Ok(Self {
            chain: MarkovChain::from_row_stochastic(n, data).map_err(mdp_err)?,
        })
    }

    /// The number of states.
    #[getter]
    fn n_states(&self) -> usize {
        self.chain.n_states()
    }

    /// The row-stochastic matrix, `P[i, j]` = Pr(next = j | now = i).
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.chain.n_states();
        let t = self.chain.to_matrix();
        let rows: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| t[j][i]).collect()).collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// The distribution after `n` steps from `mu0`.
    fn propagate<'py>(
        &self,
        py: Python<'py>,
        mu0: &Bound<'py, PyAny>,
        n: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mu0 = vector(mu0, "mu0", self.chain.n_states())?;
        let mu = py
            .detach(|| self.chain.propagate(&mu0, n))
            .map_err(|e| field_err("mu0", e))?;
        Ok(PyArray1::from_vec(py, mu))
    }

    /// The stationary distribution (an error unless the chain has exactly one closed class).
    fn stationary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let pi = py.detach(|| self.chain.stationary()).map_err(mdp_err)?;
        Ok(PyArray1::from_vec(py, pi))
    }

    /// The closed communicating classes, each a sorted list of states.
    fn closed_classes(&self) -> Vec<Vec<usize>> {
        self.chain.closed_classes()
    }

    /// The normalised discounted visitation (1 − γ) Σ_t γ^t μ_t from `mu0`.
    fn discounted_visitation<'py>(
        &self,
        py: Python<'py>,
        mu0: &Bound<'py, PyAny>,
        gamma: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mu0 = vector(mu0, "mu0", self.chain.n_states())?;
        let gamma = real(gamma, "gamma")?;
        let d = py
            .detach(|| self.chain.discounted_visitation(&mu0, gamma))
            .map_err(mdp_err)?;
        Ok(PyArray1::from_vec(py, d))
    }
}

// ---------------------------------------------------------------------------------------------
// Grid worlds
// ---------------------------------------------------------------------------------------------

/// A grid world (`rlforge_mdp::GridWorld`, see docs/grid-format.md); `rlforge.mdp.GridWorld`
/// wraps it.
#[pyclass(module = "rlforge._native", name = "NativeGrid", frozen)]
#[derive(Debug)]
pub struct NativeGrid {
    grid: GridWorld,
}

#[pymethods]
impl NativeGrid {
    /// A built-in preset by name (case-insensitive; aliases accepted).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        Ok(Self {
            grid: grid::preset(name).map_err(mdp_err)?,
        })
    }

    /// The names of the built-in presets.
    #[staticmethod]
    fn presets() -> Vec<&'static str> {
        grid::presets().to_vec()
    }

    /// A map parsed from text (docs/grid-format.md).
    #[staticmethod]
    fn parse(text: &str) -> PyResult<Self> {
        Ok(Self {
            grid: GridWorld::parse(text).map_err(mdp_err)?,
        })
    }

    /// A map read from a file.
    #[staticmethod]
    fn from_file(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            grid: GridWorld::from_file(path).map_err(mdp_err)?,
        })
    }

    /// The map's name.
    #[getter]
    fn name(&self) -> String {
        self.grid.name().to_string()
    }

    /// `(rows, cols)` of the map.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.grid.n_rows(), self.grid.n_cols())
    }

    /// The number of states (non-wall cells).
    #[getter]
    fn n_states(&self) -> usize {
        self.grid.n_states()
    }

    /// The discount γ of the map.
    #[getter]
    fn gamma(&self) -> f64 {
        self.grid.gamma()
    }

    /// The reward of every step.
    #[getter]
    fn step_reward(&self) -> f64 {
        self.grid.step_reward()
    }

    /// The slip model's keyword (docs/grid-format.md).
    #[getter]
    fn slip(&self) -> String {
        self.grid.slip().keyword().to_string()
    }

    /// Action names, in action order.
    #[getter]
    fn action_labels(&self) -> Vec<String> {
        self.grid.action_labels()
    }

    /// The start states.
    #[getter]
    fn start_states(&self) -> Vec<usize> {
        self.grid.start_states().to_vec()
    }

    /// The same map with another discount.
    fn with_gamma(&self, gamma: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self {
            grid: self
                .grid
                .clone()
                .with_gamma(real(gamma, "gamma")?)
                .map_err(mdp_err)?,
        })
    }

    /// The same map with another step reward.
    fn with_step_reward(&self, step_reward: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self {
            grid: self
                .grid
                .clone()
                .with_step_reward(real(step_reward, "step_reward")?)
                .map_err(mdp_err)?,
        })
    }

    /// The same map with another slip model: `kind` one of `"none"`, `"perpendicular"`,
    /// `"random"`, `"other"` (docs/grid-format.md), `intended` the probability of moving as
    /// intended (not for `"none"`).
    #[pyo3(signature = (kind, intended = None))]
    fn with_slip(&self, kind: &str, intended: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let p = intended.map(|p| real(p, "intended")).transpose()?;
        let slip = match (kind, p) {
            ("none", None) => Slip::None,
            ("perpendicular", Some(intended)) => Slip::Perpendicular { intended },
            ("random", Some(intended)) => Slip::Random { intended },
            ("other", Some(intended)) => Slip::Other { intended },
            ("none", Some(p)) => {
                return Err(PyValueError::new_err(format!(
                    "intended = {p} is invalid with slip \"none\" (expected no probability)"
                )));
            }
            ("perpendicular" | "random" | "other", None) => {
                return Err(PyValueError::new_err(format!(
                    "slip {kind:?} needs intended, the probability of moving as intended"
                )));
            }
            (other, _) => {
                return Err(PyValueError::new_err(format!(
                    "slip = {other:?} is invalid (expected \"none\", \"perpendicular\", \"random\" or \"other\")"
                )));
            }
        };
        Ok(Self {
            grid: self.grid.clone().with_slip(slip).map_err(mdp_err)?,
        })
    }

    /// The state of cell `(row, col)`, or `None` for a wall or outside the map.
    fn state_at(&self, row: usize, col: usize) -> Option<usize> {
        self.grid.state_at(row, col)
    }

    /// The cell `(row, col)` of a state, or `None` out of range.
    fn coords(&self, s: usize) -> Option<(usize, usize)> {
        self.grid.coords(s)
    }

    /// The map as text (docs/grid-format.md).
    fn to_text(&self) -> String {
        self.grid.to_text()
    }

    /// The exact model.
    fn to_mdp(&self) -> PyResult<NativeMdp> {
        Ok(NativeMdp::new(self.grid.to_mdp().map_err(mdp_err)?))
    }

    /// Values drawn on the map.
    fn render_values(&self, v: &Bound<'_, PyAny>, decimals: usize) -> PyResult<String> {
        let v = vector(v, "V", self.grid.n_states())?;
        grid::render_values(&self.grid, &v, decimals).map_err(mdp_err)
    }

    /// A policy ((S,) actions, -1 for none) drawn as arrows on the map.
    fn render_policy(&self, policy: Vec<i64>) -> PyResult<String> {
        let p: Vec<Option<usize>> = policy.iter().map(|&a| usize::try_from(a).ok()).collect();
        grid::render_policy(&self.grid, &p).map_err(mdp_err)
    }
}

// ---------------------------------------------------------------------------------------------
// POMDP
// ---------------------------------------------------------------------------------------------

/// A POMDP (`rlforge_mdp::Pomdp`); `rlforge.mdp.POMDP` wraps it.
#[pyclass(module = "rlforge._native", name = "NativePomdp", frozen)]
#[derive(Debug)]
pub struct NativePomdp {
    pomdp: Pomdp,
}

impl NativePomdp {
    fn belief(&self, b: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        vector(b, "belief", self.pomdp.mdp().n_states())
    }

    fn index(&self, x: &Bound<'_, PyAny>, field: &str, labels: &[String]) -> PyResult<usize> {
        if let Ok(name) = x.extract::<String>() {
            return labels.iter().position(|l| *l == name).ok_or_else(|| {
                PyValueError::new_err(format!("{field} = {name:?} is not one of {labels:?}"))
            });
        }
        if x.is_instance_of::<pyo3::types::PyBool>() {
            return Err(PyTypeError::new_err(format!(
                "{field} must be an int or a name, found a bool"
            )));
        }
        let i: i64 = x.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "{field} must be an int or a name, found {}",
                x.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        })?;
        usize::try_from(i)
            .ok()
            .filter(|&i| i < labels.len())
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "{field} = {i} is out of range (expected 0..{})",
                    labels.len()
                ))
            })
    }
}

#[pymethods]
impl NativePomdp {
    /// The Tiger problem (Kaelbling, Littman & Cassandra 1998).
    #[staticmethod]
    fn tiger() -> Self {
        Self {
            pomdp: rlforge_mdp::tiger(),
        }
    }

    /// The underlying MDP.
    fn mdp(&self) -> NativeMdp {
        NativeMdp::new(self.pomdp.mdp().clone())
    }

    /// Observation names.
    #[getter]
    fn observation_labels(&self) -> Vec<String> {
        self.pomdp.observation_labels().to_vec()
    }

    /// The initial belief.
    fn initial_belief<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.pomdp.initial_belief())
    }

    /// O(o | s', a) as (A, S, O).
    fn observation_table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.pomdp.mdp();
        let (na, ns, no) = (m.n_actions(), m.n_states(), self.pomdp.n_observations());
        let mut out = Vec::with_capacity(na * ns * no);
        for a in 0..na {
            for s2 in 0..ns {
                out.extend_from_slice(self.pomdp.observation_row(a, s2));
            }
        }
        Ok(PyArray1::from_vec(py, out)
            .reshape([na, ns, no])?
            .into_any())
    }

    /// The belief after `action` and observation `obs` (ints or names).
    fn belief_update<'py>(
        &self,
        py: Python<'py>,
        belief: &Bound<'py, PyAny>,
        action: &Bound<'py, PyAny>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let b = self.belief(belief)?;
        let a = self.index(action, "action", self.pomdp.mdp().action_labels())?;
        let o = self.index(obs, "observation", self.pomdp.observation_labels())?;
        let out = self.pomdp.belief_update(&b, a, o).map_err(mdp_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// P(o | b, a) for every observation.
    fn observation_distribution<'py>(
        &self,
        py: Python<'py>,
        belief: &Bound<'py, PyAny>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let b = self.belief(belief)?;
        let a = self.index(action, "action", self.pomdp.mdp().action_labels())?;
        let out = self
            .pomdp
            .observation_distribution(&b, a)
            .map_err(mdp_err)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// Σ_s b(s) R(s, a).
    fn expected_reward(
        &self,
        belief: &Bound<'_, PyAny>,
        action: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        let b = self.belief(belief)?;
        let a = self.index(action, "action", self.pomdp.mdp().action_labels())?;
        self.pomdp.expected_reward(&b, a).map_err(mdp_err)
    }
}
