//! Conversions between Python values and rlforge's: spaces (as plain tuples, which
//! `rlforge._spaces` turns into Gymnasium spaces), actions, observations, info dicts, frames,
//! seeds and `make` keywords. Each conversion checks what it reads and says what it expected.

use numpy::{
    IxDyn, PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOverflowError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString, PyTuple};
use rlforge_core::{Action, Dtype, Info, InfoValue, Render, RenderMode, Space};
use rlforge_envs::registry::KwargValue;

/// A space as a tuple: `("Discrete", n, start)`, `("Box", low, high, shape, dtype)` (bounds as
/// flat lists of floats, dtype `"float32"` or `"float64"`), `("MultiDiscrete", nvec, start)`
/// or `("MultiBinary", n)`.
pub fn space_to_py<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyTuple>> {
    match space {
        Space::Discrete(d) => ("Discrete", d.n(), d.start()).into_pyobject(py),
        Space::Box(b) => {
            let shape = PyTuple::new(py, b.shape())?;
            let dtype = match b.dtype() {
                Dtype::F32 => "float32",
                Dtype::F64 => "float64",
            };
            ("Box", b.low().to_vec(), b.high().to_vec(), shape, dtype).into_pyobject(py)
        }
        Space::MultiDiscrete(m) => {
            ("MultiDiscrete", m.nvec().to_vec(), m.start().to_vec()).into_pyobject(py)
        }
        Space::MultiBinary(m) => ("MultiBinary", m.n()).into_pyobject(py),
    }
}

/// A shape the way Python prints it: `(4,)`, `(2, 3)`, `()`.
pub fn py_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// `obj`'s type name and `repr`, for error messages.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    let ty = obj
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".to_owned());
    let repr = obj
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".to_owned());
    format!("{ty} {repr}")
}

/// `obj` as a numpy array (`numpy.asarray` for anything else, e.g. a list or a float).
fn as_ndarray<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let a = obj.py().import("numpy")?.call_method1("asarray", (obj,))?;
    a.cast_into::<PyUntypedArray>()
        .map_err(|e| PyTypeError::new_err(format!("numpy.asarray did not return an array: {e}")))
}

/// Checks that `a` has `shape`, naming the space.
fn check_shape(a: &Bound<'_, PyUntypedArray>, shape: &[usize], space: &Space) -> PyResult<()> {
    if a.shape() == shape {
        return Ok(());
    }
    Err(PyValueError::new_err(format!(
        "action has shape {}, expected {} for the action space {space}",
        py_shape(a.shape()),
        py_shape(shape)
    )))
}

/// Checks that `a`'s dtype is one of `kinds` (numpy's kind codes), naming the space.
fn check_kind(
    a: &Bound<'_, PyUntypedArray>,
    kinds: &[u8],
    what: &str,
    space: &Space,
) -> PyResult<()> {
    if kinds.contains(&a.dtype().kind()) {
        return Ok(());
    }
    Err(PyTypeError::new_err(format!(
        "a {space} action must be an array of {what}, found dtype {}",
        a.dtype()
    )))
}

/// The elements of a real-valued array (dtype checked) as `f32`, row-major.
fn real_elements(a: &Bound<'_, PyUntypedArray>) -> PyResult<Vec<f32>> {
    if let Ok(t) = a.cast::<PyArrayDyn<f32>>() {
        return Ok(t.readonly().as_array().iter().copied().collect());
    }
    let wide = match a.cast::<PyArrayDyn<f64>>() {
        Ok(t) => t.clone(),
        Err(_) => a
            .call_method1("astype", ("float64",))?
            .cast_into::<PyArrayDyn<f64>>()
            .map_err(|e| PyTypeError::new_err(e.to_string()))?,
    };
    // Rounded to f32 as Gymnasium's `Box.contains` would after `astype(float32)`.
    Ok(wide
        .readonly()
        .as_array()
        .iter()
        .map(|&x| x as f32)
        .collect())
}

/// The elements of an integer (or bool) array (dtype checked) as `i64`, row-major.
fn int_elements(a: &Bound<'_, PyUntypedArray>) -> PyResult<Vec<i64>> {
    let ints = match a.cast::<PyArrayDyn<i64>>() {
        Ok(t) => t.clone(),
        Err(_) => a
            .call_method1("astype", ("int64",))?
            .cast_into::<PyArrayDyn<i64>>()
            .map_err(|e| PyTypeError::new_err(e.to_string()))?,
    };
    Ok(ints.readonly().as_array().iter().copied().collect())
}

/// Reads a Python action for `space`: an integer for `Discrete` (a Python or numpy integer,
/// or a 0-d integer array), an array of `space`'s shape otherwise (real numbers for `Box`,
/// integers for `MultiDiscrete`, integers or bools for `MultiBinary`). Range, NaN and bound
/// checks are the env's (its errors carry rlforge's messages).
pub fn action_from_py(space: &Space, obj: &Bound<'_, PyAny>) -> PyResult<Action> {
    match space {
        Space::Discrete(_) => match obj.extract::<i64>() {
            Ok(v) => Ok(Action::Discrete(v)),
            Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => {
                Err(PyValueError::new_err(format!(
                    "action {} is outside the action space {space}",
                    describe(obj)
                )))
            }
            Err(_) => Err(PyTypeError::new_err(format!(
                "a {space} action must be an integer, found {}",
                describe(obj)
            ))),
        },
        Space::Box(b) => {
            let a = as_ndarray(obj)?;
            check_kind(&a, b"fiu", "real numbers", space)?;
            check_shape(&a, b.shape(), space)?;
            real_elements(&a).map(Action::Continuous)
        }
        Space::MultiDiscrete(m) => {
            let a = as_ndarray(obj)?;
            check_kind(&a, b"iu", "integers", space)?;
            check_shape(&a, &[m.len()], space)?;
            int_elements(&a).map(Action::MultiDiscrete)
        }
        Space::MultiBinary(m) => {
            let a = as_ndarray(obj)?;
            check_kind(&a, b"iub", "integers or bools", space)?;
            check_shape(&a, &[m.n()], space)?;
            int_elements(&a).map(Action::MultiDiscrete)
        }
    }
}

/// An observation buffer as Gymnasium returns it for `space`: a Python `int` for `Discrete`,
/// otherwise a new numpy array of the space's shape and dtype (`float32`/`float64` for `Box`,
/// `int64` for `MultiDiscrete`, `int8` for `MultiBinary`).
pub fn obs_to_py<'py>(
    py: Python<'py>,
    space: &Space,
    obs: Vec<f32>,
) -> PyResult<Bound<'py, PyAny>> {
    match space {
        Space::Discrete(_) => {
            let v = obs.first().copied().unwrap_or(0.0) as i64;
            Ok(v.into_pyobject(py)?.into_any())
        }
        Space::Box(b) => {
            let flat = match b.dtype() {
                Dtype::F32 => PyArray1::from_vec(py, obs).into_any(),
                Dtype::F64 => {
                    PyArray1::from_vec(py, obs.into_iter().map(f64::from).collect()).into_any()
                }
            };
            if b.shape().len() == 1 {
                Ok(flat)
            } else {
                flat.call_method1("reshape", (PyTuple::new(py, b.shape())?,))
            }
        }
        Space::MultiDiscrete(_) => {
            Ok(PyArray1::from_vec(py, obs.into_iter().map(|x| x as i64).collect()).into_any())
        }
        Space::MultiBinary(_) => {
            Ok(PyArray1::from_vec(py, obs.into_iter().map(|x| x as i8).collect()).into_any())
        }
    }
}

/// An [`Info`] as a dict (number vectors become float64 arrays).
pub fn info_to_py<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in info.iter() {
        match v {
            InfoValue::Bool(b) => d.set_item(k, *b)?,
            InfoValue::Int(i) => d.set_item(k, *i)?,
            InfoValue::Float(x) => d.set_item(k, *x)?,
            InfoValue::Text(t) => d.set_item(k, t)?,
            InfoValue::Floats(v) => d.set_item(k, PyArray1::from_slice(py, v))?,
        }
    }
    Ok(d)
}

/// A frame as Gymnasium returns it: an `(H, W, 3)` `uint8` array or a `str`.
pub fn render_to_py(py: Python<'_>, frame: Render) -> PyResult<Bound<'_, PyAny>> {
    match frame {
        Render::Ansi(text) => Ok(PyString::new(py, &text).into_any()),
        Render::RgbArray {
            width,
            height,
            data,
        } => Ok(PyArray1::from_vec(py, data)
            .reshape(IxDyn(&[height as usize, width as usize, 3]))?
            .into_any()),
    }
}

/// A Gymnasium render-mode name as a [`RenderMode`] (`"rgb_array"` or `"ansi"`).
pub fn render_mode_from_str(mode: &str, supported: &[RenderMode]) -> PyResult<RenderMode> {
    match mode {
        "rgb_array" => Ok(RenderMode::RgbArray),
        "ansi" => Ok(RenderMode::Ansi),
        other => {
            let names: Vec<String> = supported.iter().map(|m| format!("\"{m}\"")).collect();
            Err(PyValueError::new_err(format!(
                "render mode {other:?} is not a mode rlforge renders: expected one of [{}]",
                names.join(", ")
            )))
        }
    }
}

/// A `reset` seed: `None` or an integer in `[0, 2**64)`.
pub fn seed_from_py(seed: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    let Some(seed) = seed.filter(|s| !s.is_none()) else {
        return Ok(None);
    };
    if seed.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "seed must be an int or None, found {}",
            describe(seed)
        )));
    }
    match seed.extract::<u64>() {
        Ok(s) => Ok(Some(s)),
        Err(e) if e.is_instance_of::<PyOverflowError>(seed.py()) => {
            Err(PyValueError::new_err(format!(
                "invalid seed = {}: expected an integer in [0, 2**64)",
                seed.repr().map(|r| r.to_string()).unwrap_or_default()
            )))
        }
        Err(_) => Err(PyTypeError::new_err(format!(
            "seed must be an int or None, found {}",
            describe(seed)
        ))),
    }
}

/// A positive step count (`max_episode_steps`), or `None`.
pub fn steps_from_py(field: &str, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    if v.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "{field} must be an int or None, found {}",
            describe(v)
        )));
    }
    match v.extract::<u64>() {
        Ok(n) => Ok(Some(n)),
        Err(e) if e.is_instance_of::<PyOverflowError>(v.py()) => {
            Err(PyValueError::new_err(format!(
                "invalid {field} = {}: expected at least 1",
                v.repr().map(|r| r.to_string()).unwrap_or_default()
            )))
        }
        Err(_) => Err(PyTypeError::new_err(format!(
            "{field} must be an int or None, found {}",
            describe(v)
        ))),
    }
}

/// A `make` keyword value: a bool, a number or a str.
pub fn kwarg_from_py(key: &str, v: &Bound<'_, PyAny>) -> PyResult<KwargValue> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(KwargValue::Bool(b.is_true()));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(KwargValue::Text(s.to_cow()?.into_owned()));
    }
    match v.extract::<f64>() {
        Ok(x) => Ok(KwargValue::Float(x)),
        Err(_) => Err(PyTypeError::new_err(format!(
            "keyword {key} = {}: expected a bool, a number or a str",
            describe(v)
        ))),
    }
}
