//! Spaces as values (Gymnasium `spaces/`): [`Space`] with `Discrete`, `Box`, `MultiDiscrete`
//! and `MultiBinary`, validating constructors, `contains`, `sample(&mut Generator)` and
//! flattening.
//!
//! # Sampling is Gymnasium's
//! A Gymnasium space owns its generator (`space.seed(s)` is `np_random(s)`); an rlforge
//! space is a value and takes the generator as an argument, so `space.seed(s); space.sample()`
//! is `space.sample(&mut Generator::new(s))` with a [`Generator`] kept between calls. Every
//! kind draws exactly what Gymnasium 1.4's `sample()` draws from it, in the same order:
//! `Discrete` one `integers(n)`, `MultiDiscrete` one `random()` per component (floored
//! `random() * n`), `MultiBinary` `integers(0, 2, size=n, dtype=int8)`, and `Box` its
//! unbounded elements (`normal`), then those bounded below only (`low + exponential`), then
//! those bounded above only (`high - exponential`), then the bounded ones
//! (`uniform(low, high)`), each group in row-major order, the float64 result rounded to the
//! box's dtype.
//!
//! # Two encodings of a value
//! * As an **action**, a value is an [`ActionRef`]/[`Action`]: `Discrete` takes
//!   `Discrete(i64)`, `Box` takes `Continuous(&[f32])`, `MultiDiscrete` and `MultiBinary` take
//!   `MultiDiscrete(&[i64])`.
//! * As an **observation**, a value is a flat `f32` buffer of [`Space::buffer_len`] elements:
//!   a `Discrete` value is its integer value (including `start`) as one `f32`, a
//!   `MultiDiscrete`/`MultiBinary` value is one `f32` per component, a `Box` value is its
//!   elements in row-major order. Integers are exact in `f32` up to 2^24.
//!
//! [`Space::flat_dim`] is the length after flattening (Gymnasium's `flatdim`): discrete
//! components become one-hot vectors, so `Discrete(n)` has `buffer_len() == 1` but
//! `flat_dim() == n`.

use std::fmt;

use crate::env::{Action, ActionRef};
use crate::error::{Bound, CoreError, Result};
use crate::numpy_random::Generator;

/// Element type of a [`BoxSpace`]. Values always travel as `f32` buffers; a `F64` box keeps
/// its bounds and membership test in `f64` precision.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dtype {
    /// 32-bit floats (the default; bounds are rounded to `f32` like Gymnasium's `astype`).
    F32,
    /// 64-bit floats.
    F64,
}

impl fmt::Display for Dtype {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
        })
    }
}

/// The integers `start, start + 1, ..., start + n - 1`.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Discrete {
    n: u64,
    start: i64,
}

impl Discrete {
    /// `Discrete(n, start)`; errors on `n == 0` or if `start + n` overflows.
    pub fn new(n: u64, start: i64) -> Result<Self> {
        if n == 0 {
            return Err(CoreError::EmptyDiscrete {
                space: "Discrete",
                index: 0,
            });
        }
        check_discrete_range("Discrete", n, start)?;
        Ok(Self { n, start })
    }

    /// `Discrete(max(n, 1))` without a `Result`, for spaces known valid at compile time.
    pub(crate) const fn known(n: u64) -> Self {
        Self {
            n: if n == 0 { 1 } else { n },
            start: 0,
        }
    }

    /// Number of values.
    pub fn n(&self) -> u64 {
        self.n
    }

    /// Smallest value.
    pub fn start(&self) -> i64 {
        self.start
    }

    /// Whether `x` is one of the values.
    #[inline]
    pub fn contains(&self, x: i64) -> bool {
        x >= self.start && ((x as i128 - self.start as i128) as u128) < self.n as u128
    }

    /// Zero-based index of value `x` (`x - start`), if `x` is in the space.
    #[inline]
    pub fn index_of(&self, x: i64) -> Option<usize> {
        if self.contains(x) {
            Some((x as i128 - self.start as i128) as usize)
        } else {
            None
        }
    }

    /// A uniform value: Gymnasium's `start + np_random.integers(n)`.
    #[inline]
    pub fn sample(&self, rng: &mut Generator) -> i64 {
        // `n <= i64::MAX` is not guaranteed (n is u64), so draw on the unsigned range.
        self.start.wrapping_add(rng.integers_below(self.n) as i64)
    }
}

fn check_discrete_range(space: &'static str, n: u64, start: i64) -> Result<()> {
    if (start as i128) + (n as i128) - 1 > i64::MAX as i128 {
        return Err(CoreError::DiscreteOverflow { space, start, n });
    }
    Ok(())
}

/// A (possibly unbounded) box: the product of closed intervals `[low[i], high[i]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxSpace {
    low: Vec<f64>,
    high: Vec<f64>,
    shape: Vec<usize>,
    dtype: Dtype,
}

impl BoxSpace {
    /// A box with per-element bounds `low`/`high` (row-major, `prod(shape)` elements each).
    ///
    /// Errors: zero-sized shape, wrong bound lengths, NaN bounds, `low > high`,
    /// `low == +inf` or `high == -inf`. For `Dtype::F32` the bounds are rounded to `f32`.
    pub fn new(low: Vec<f64>, high: Vec<f64>, shape: Vec<usize>, dtype: Dtype) -> Result<Self> {
        let len = shape_len(&shape)?;
        for (field, v) in [("low", &low), ("high", &high)] {
            if v.len() != len {
                return Err(CoreError::LengthMismatch {
                    space: "Box",
                    field,
                    expected: len,
                    found: v.len(),
                });
            }
        }
        let round = |x: f64| match dtype {
            Dtype::F32 => x as f32 as f64,
            Dtype::F64 => x,
        };
        let low: Vec<f64> = low.into_iter().map(round).collect();
        let high: Vec<f64> = high.into_iter().map(round).collect();
        for (index, (&l, &h)) in low.iter().zip(&high).enumerate() {
            if l.is_nan() {
                return Err(CoreError::NanBound {
                    bound: Bound::Low,
                    index,
                });
            }
            if h.is_nan() {
                return Err(CoreError::NanBound {
                    bound: Bound::High,
                    index,
                });
            }
            if l > h || l == f64::INFINITY || h == f64::NEG_INFINITY {
                return Err(CoreError::InvalidBounds {
                    index,
                    low: l,
                    high: h,
                });
            }
        }
        Ok(Self {
            low,
            high,
            shape,
            dtype,
        })
    }

    /// A box of `shape` with the same bounds `low`/`high` in every element.
    pub fn uniform(low: f64, high: f64, shape: &[usize], dtype: Dtype) -> Result<Self> {
        let len = shape_len(shape)?;
        Self::new(vec![low; len], vec![high; len], shape.to_vec(), dtype)
    }

    /// The unbounded box of `shape` (which must have at least one element; callers pass
    /// shapes of existing spaces).
    pub(crate) fn unbounded(shape: Vec<usize>, dtype: Dtype) -> Self {
        let len = shape.iter().product::<usize>().max(1);
        let shape = if shape.iter().product::<usize>() == 0 {
            vec![len]
        } else {
            shape
        };
        Self {
            low: vec![f64::NEG_INFINITY; len],
            high: vec![f64::INFINITY; len],
            shape,
            dtype,
        }
    }

    /// Lower bounds, row-major.
    pub fn low(&self) -> &[f64] {
        &self.low
    }

    /// Upper bounds, row-major.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// Shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Element type.
    pub fn dtype(&self) -> Dtype {
        self.dtype
    }

    /// Number of elements, `prod(shape)` (never 0).
    pub fn len(&self) -> usize {
        self.low.len()
    }

    /// Always `false`: zero-sized boxes are rejected by the constructors.
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// Whether every element has finite lower and upper bounds.
    pub fn is_bounded(&self) -> bool {
        self.low.iter().all(|l| l.is_finite()) && self.high.iter().all(|h| h.is_finite())
    }

    /// Whether `x` has the right length and every element lies in its closed interval
    /// (NaN is never contained).
    #[inline]
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.low.len()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(&v, (&l, &h))| {
                    let v = v as f64;
                    v >= l && v <= h
                })
    }

    /// Index of the first element of `x` outside its interval (or `None`); `x` must have
    /// [`len`](Self::len) elements, extra elements are ignored.
    pub fn first_violation(&self, x: &[f32]) -> Option<usize> {
        x.iter()
            .zip(self.low.iter().zip(&self.high))
            .position(|(&v, (&l, &h))| !(v as f64 >= l && v as f64 <= h))
    }

    /// Writes a sample into `out` (length [`len`](Self::len)) as Gymnasium's `Box.sample()`
    /// draws it: `N(0, 1)` for the unbounded elements, then `low + Exp(1)` for those bounded
    /// below only, then `high - Exp(1)` for those bounded above only, then `U(low, high)` for
    /// the bounded ones, each group in row-major order; the float64 draws are rounded to the
    /// dtype (`astype`). Where `high - low` overflows f64, NumPy raises; rlforge draws
    /// `low (1 - u) + high u` from the same `random()` instead.
    pub fn sample_into(&self, rng: &mut Generator, out: &mut [f32]) {
        let bounds = || out_bounds(&self.low, &self.high);
        let write = |o: &mut f32, x: f64, l: f64, h: f64| {
            *o = match self.dtype {
                Dtype::F32 => x as f32,
                // The buffer is f32: keep an f64 box's sample inside its bounds.
                Dtype::F64 => (x as f32).clamp(l as f32, h as f32),
            };
        };
        for (o, (l, h)) in out.iter_mut().zip(bounds()) {
            if !l.is_finite() && !h.is_finite() {
                write(o, rng.standard_normal(), l, h);
            }
        }
        for (o, (l, h)) in out.iter_mut().zip(bounds()) {
            if l.is_finite() && !h.is_finite() {
                write(o, rng.standard_exponential() + l, l, h);
            }
        }
        for (o, (l, h)) in out.iter_mut().zip(bounds()) {
            if !l.is_finite() && h.is_finite() {
                write(o, -rng.standard_exponential() + h, l, h);
            }
        }
        for (o, (l, h)) in out.iter_mut().zip(bounds()) {
            if l.is_finite() && h.is_finite() {
                let x = if (h - l).is_finite() {
                    rng.uniform(l, h)
                } else {
                    let u = rng.random();
                    (l * (1.0 - u) + h * u).clamp(l, h)
                };
                write(o, x, l, h);
            }
        }
    }

    /// A sample as a new vector.
    pub fn sample(&self, rng: &mut Generator) -> Vec<f32> {
        let mut out = vec![0.0; self.len()];
        self.sample_into(rng, &mut out);
        out
    }

    /// Clips `x` element-wise into the box, writing into `out` (NaN stays NaN).
    #[inline]
    pub fn clip_into(&self, x: &[f32], out: &mut [f32]) {
        for (((o, &v), &l), &h) in out.iter_mut().zip(x).zip(&self.low).zip(&self.high) {
            let v = v as f64;
            *o = if v < l {
                l as f32
            } else if v > h {
                h as f32
            } else {
                v as f32
            };
        }
    }
}

/// The `(low, high)` pairs of a box, row-major.
fn out_bounds<'a>(low: &'a [f64], high: &'a [f64]) -> impl Iterator<Item = (f64, f64)> + 'a {
    low.iter().copied().zip(high.iter().copied())
}

fn shape_len(shape: &[usize]) -> Result<usize> {
    let len = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| CoreError::InvalidShape {
            space: "Box",
            reason: format!("shape {shape:?} overflows usize"),
        })?;
    if len == 0 {
        return Err(CoreError::InvalidShape {
            space: "Box",
            reason: format!("shape {shape:?} has zero elements, expected at least one"),
        });
    }
    Ok(len)
}

/// A vector of independent discrete components, component `i` taking values
/// `start[i] .. start[i] + nvec[i]`.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct MultiDiscrete {
    nvec: Vec<u64>,
    start: Vec<i64>,
}

impl MultiDiscrete {
    /// Components with sizes `nvec` starting at `start` (same length, non-empty, all n >= 1).
    pub fn new(nvec: Vec<u64>, start: Vec<i64>) -> Result<Self> {
        if nvec.is_empty() {
            return Err(CoreError::InvalidShape {
                space: "MultiDiscrete",
                reason: "nvec is empty, expected at least one component".into(),
            });
        }
        if start.len() != nvec.len() {
            return Err(CoreError::LengthMismatch {
                space: "MultiDiscrete",
                field: "start",
                expected: nvec.len(),
                found: start.len(),
            });
        }
        for (index, (&n, &s)) in nvec.iter().zip(&start).enumerate() {
            if n == 0 {
                return Err(CoreError::EmptyDiscrete {
                    space: "MultiDiscrete",
                    index,
                });
            }
            check_discrete_range("MultiDiscrete", n, s)?;
        }
        Ok(Self { nvec, start })
    }

    /// Component sizes.
    pub fn nvec(&self) -> &[u64] {
        &self.nvec
    }

    /// Component start values.
    pub fn start(&self) -> &[i64] {
        &self.start
    }

    /// Number of components.
    pub fn len(&self) -> usize {
        self.nvec.len()
    }

    /// Always `false`: empty `nvec` is rejected.
    pub fn is_empty(&self) -> bool {
        self.nvec.is_empty()
    }

    /// Whether every component of `x` is in range.
    pub fn contains(&self, x: &[i64]) -> bool {
        x.len() == self.nvec.len()
            && x.iter()
                .zip(self.nvec.iter().zip(&self.start))
                .all(|(&v, (&n, &s))| v >= s && ((v as i128 - s as i128) as u128) < n as u128)
    }
}

/// A vector of `n` bits, each 0 or 1.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct MultiBinary {
    n: usize,
}

impl MultiBinary {
    /// `n` bits, `n >= 1`.
    pub fn new(n: usize) -> Result<Self> {
        if n == 0 {
            return Err(CoreError::InvalidShape {
                space: "MultiBinary",
                reason: "n = 0, expected n >= 1".into(),
            });
        }
        Ok(Self { n })
    }

    /// Number of bits.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Whether `x` has `n` elements, each 0 or 1.
    pub fn contains(&self, x: &[i64]) -> bool {
        x.len() == self.n && x.iter().all(|&b| b == 0 || b == 1)
    }
}

/// A space of observations or actions. Build it with the validating constructors; an invalid
/// space cannot exist.
#[derive(Clone, Debug, PartialEq)]
pub enum Space {
    /// A finite set of integers.
    Discrete(Discrete),
    /// A box in R^n.
    Box(BoxSpace),
    /// Several independent discrete components.
    MultiDiscrete(MultiDiscrete),
    /// A vector of bits.
    MultiBinary(MultiBinary),
}

impl Space {
    /// `Discrete(n)`: the integers `0..n`.
    pub fn discrete(n: u64) -> Result<Space> {
        Discrete::new(n, 0).map(Space::Discrete)
    }

    /// `Discrete(n, start)`: the integers `start..start + n`.
    pub fn discrete_from(n: u64, start: i64) -> Result<Space> {
        Discrete::new(n, start).map(Space::Discrete)
    }

    /// A one-dimensional `f32` box with per-element bounds.
    pub fn box_f32(low: &[f32], high: &[f32]) -> Result<Space> {
        BoxSpace::new(
            low.iter().map(|&x| x as f64).collect(),
            high.iter().map(|&x| x as f64).collect(),
            vec![low.len()],
            Dtype::F32,
        )
        .map(Space::Box)
    }

    /// An `f32` box of `shape` with the same bounds in every element.
    pub fn box_uniform(low: f64, high: f64, shape: &[usize]) -> Result<Space> {
        BoxSpace::uniform(low, high, shape, Dtype::F32).map(Space::Box)
    }

    /// A box with per-element bounds, explicit shape and dtype.
    pub fn box_shaped(low: &[f64], high: &[f64], shape: &[usize], dtype: Dtype) -> Result<Space> {
        BoxSpace::new(low.to_vec(), high.to_vec(), shape.to_vec(), dtype).map(Space::Box)
    }

    /// `MultiDiscrete(nvec)` with all starts 0.
    pub fn multi_discrete(nvec: &[u64]) -> Result<Space> {
        MultiDiscrete::new(nvec.to_vec(), vec![0; nvec.len()]).map(Space::MultiDiscrete)
    }

    /// `MultiBinary(n)`.
    pub fn multi_binary(n: usize) -> Result<Space> {
        MultiBinary::new(n).map(Space::MultiBinary)
    }

    /// `"Discrete"`, `"Box"`, `"MultiDiscrete"` or `"MultiBinary"`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Space::Discrete(_) => "Discrete",
            Space::Box(_) => "Box",
            Space::MultiDiscrete(_) => "MultiDiscrete",
            Space::MultiBinary(_) => "MultiBinary",
        }
    }

    /// The `Discrete` inside, if any.
    pub fn as_discrete(&self) -> Option<&Discrete> {
        match self {
            Space::Discrete(d) => Some(d),
            _ => None,
        }
    }

    /// The `Box` inside, if any.
    pub fn as_box(&self) -> Option<&BoxSpace> {
        match self {
            Space::Box(b) => Some(b),
            _ => None,
        }
    }

    /// Length of the flat `f32` buffer that carries one value as an observation:
    /// 1 for `Discrete`, the number of components for `MultiDiscrete`/`MultiBinary`,
    /// `prod(shape)` for `Box`.
    pub fn buffer_len(&self) -> usize {
        match self {
            Space::Discrete(_) => 1,
            Space::Box(b) => b.len(),
            Space::MultiDiscrete(m) => m.len(),
            Space::MultiBinary(m) => m.n(),
        }
    }

    /// Length of a flattened value (Gymnasium's `flatdim`): `n` for `Discrete` (one-hot),
    /// `sum(nvec)` for `MultiDiscrete`, `n` for `MultiBinary`, `prod(shape)` for `Box`.
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Discrete(d) => d.n() as usize,
            Space::Box(b) => b.len(),
            Space::MultiDiscrete(m) => m.nvec().iter().map(|&n| n as usize).sum(),
            Space::MultiBinary(m) => m.n(),
        }
    }

    /// Length of the `ActionRef` payload for this space as an action space: 1 for
    /// `Discrete`, the number of elements or components otherwise. Vector envs lay actions
    /// out as `num_envs * action_len()` values.
    pub fn action_len(&self) -> usize {
        self.buffer_len()
    }

    /// Whether `action` is a member (kind, length and range).
    pub fn contains(&self, action: ActionRef<'_>) -> bool {
        match (self, action) {
            (Space::Discrete(d), ActionRef::Discrete(a)) => d.contains(a),
            (Space::Box(b), ActionRef::Continuous(a)) => b.contains(a),
            (Space::MultiDiscrete(m), ActionRef::MultiDiscrete(a)) => m.contains(a),
            (Space::MultiBinary(m), ActionRef::MultiDiscrete(a)) => m.contains(a),
            _ => false,
        }
    }

    /// The kind of `ActionRef` this space takes (`"discrete"`, `"continuous"`,
    /// `"multi-discrete"`).
    pub fn action_kind(&self) -> &'static str {
        match self {
            Space::Discrete(_) => "discrete",
            Space::Box(_) => "continuous",
            Space::MultiDiscrete(_) | Space::MultiBinary(_) => "multi-discrete",
        }
    }

    /// `Ok(())` if `action` is a member, otherwise [`CoreError::ActionKind`] (wrong kind) or
    /// [`CoreError::ActionOutOfSpace`]. Envs call this at the top of `step_into`.
    #[inline]
    pub fn check_action(&self, action: ActionRef<'_>) -> Result<()> {
        if self.contains(action) {
            return Ok(());
        }
        if action.kind_name() != self.action_kind() {
            return Err(CoreError::ActionKind {
                expected: self.action_kind(),
                found: action.kind_name(),
            });
        }
        Err(CoreError::ActionOutOfSpace {
            action: format!("{action:?}"),
            space: self.to_string(),
        })
    }

    /// A member drawn as Gymnasium's `sample()` draws it (see the module docs), as an action.
    pub fn sample(&self, rng: &mut Generator) -> Action {
        match self {
            Space::Discrete(d) => Action::Discrete(d.sample(rng)),
            Space::Box(b) => Action::Continuous(b.sample(rng)),
            // multi_discrete.py: `(np_random.random(nvec.shape) * nvec).astype(int64) + start`.
            Space::MultiDiscrete(m) => Action::MultiDiscrete(
                m.nvec()
                    .iter()
                    .zip(m.start())
                    .map(|(&n, &s)| {
                        // `min` only matters past 2^53, where the product can round up to n.
                        s.wrapping_add(((rng.random() * n as f64) as u64).min(n - 1) as i64)
                    })
                    .collect(),
            ),
            // multi_binary.py: `np_random.integers(0, 2, size=n, dtype=int8)`.
            Space::MultiBinary(m) => Action::MultiDiscrete(
                rng.integers_i8(0, 2, m.n())
                    .unwrap_or_default()
                    .into_iter()
                    .map(i64::from)
                    .collect(),
            ),
        }
    }

    /// Whether `buf` is the observation encoding of a member (see the module docs):
    /// right length, integral where discrete, in range.
    pub fn contains_buffer(&self, buf: &[f32]) -> bool {
        match self {
            Space::Discrete(d) => {
                buf.len() == 1 && f32_to_int(buf[0]).is_some_and(|v| d.contains(v))
            }
            Space::Box(b) => b.contains(buf),
            Space::MultiDiscrete(m) => {
                buf.len() == m.len()
                    && buf
                        .iter()
                        .zip(m.nvec().iter().zip(m.start()))
                        .all(|(&x, (&n, &s))| {
                            f32_to_int(x).is_some_and(|v| {
                                v >= s && ((v as i128 - s as i128) as u128) < n as u128
                            })
                        })
            }
            Space::MultiBinary(m) => {
                buf.len() == m.n() && buf.iter().all(|&x| x == 0.0 || x == 1.0)
            }
        }
    }

    /// Writes a random member in observation encoding into `out` (length `buffer_len()`).
    pub fn sample_buffer_into(&self, rng: &mut Generator, out: &mut [f32]) {
        match self {
            Space::Box(b) => b.sample_into(rng, out),
            _ => match self.sample(rng) {
                Action::Discrete(v) => {
                    if let Some(o) = out.first_mut() {
                        *o = v as f32;
                    }
                }
                Action::MultiDiscrete(v) => {
                    for (o, x) in out.iter_mut().zip(v) {
                        *o = x as f32;
                    }
                }
                Action::Continuous(v) => out.copy_from_slice(&v),
            },
        }
    }

    /// Flattens an observation buffer (`buffer_len()` elements) into `out` (`flat_dim()`
    /// elements): discrete components become one-hot vectors (all zeros if the value is out
    /// of range), boxes and bits are copied.
    pub fn flatten_buffer_into(&self, buf: &[f32], out: &mut [f32]) {
        match self {
            Space::Discrete(d) => {
                out.fill(0.0);
                if let Some(i) = buf
                    .first()
                    .and_then(|&x| f32_to_int(x))
                    .and_then(|v| d.index_of(v))
                    && let Some(o) = out.get_mut(i)
                {
                    *o = 1.0;
                }
            }
            Space::Box(_) | Space::MultiBinary(_) => {
                let n = out.len().min(buf.len());
                out[..n].copy_from_slice(&buf[..n]);
            }
            Space::MultiDiscrete(m) => {
                out.fill(0.0);
                let mut offset = 0usize;
                for ((&x, &n), &s) in buf.iter().zip(m.nvec()).zip(m.start()) {
                    if let Some(v) = f32_to_int(x)
                        && v >= s
                        && ((v as i128 - s as i128) as u128) < n as u128
                        && let Some(o) = out.get_mut(offset + (v - s) as usize)
                    {
                        *o = 1.0;
                    }
                    offset += n as usize;
                }
            }
        }
    }

    /// The space of flattened values: an `f32` box of `flat_dim()` elements, `[0, 1]` for
    /// discrete and binary spaces, the original bounds for boxes.
    pub fn flattened(&self) -> Space {
        match self {
            Space::Box(b) => Space::Box(BoxSpace {
                low: b.low.clone(),
                high: b.high.clone(),
                shape: vec![b.len()],
                dtype: b.dtype,
            }),
            _ => {
                let n = self.flat_dim();
                Space::Box(BoxSpace {
                    low: vec![0.0; n],
                    high: vec![1.0; n],
                    shape: vec![n],
                    dtype: Dtype::F32,
                })
            }
        }
    }
}

/// `x` as an integer if it is integral and finite.
#[inline]
fn f32_to_int(x: f32) -> Option<i64> {
    if x.is_finite() && x.fract() == 0.0 {
        Some(x as i64)
    } else {
        None
    }
}

/// Gymnasium-style short form of a bound vector: a scalar if all elements are equal.
fn short_repr(v: &[f64]) -> String {
    match v.first() {
        Some(&first) if v.iter().all(|&x| x == first) => format!("{first}"),
        _ => format!("{v:?}"),
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Discrete(d) if d.start() == 0 => write!(f, "Discrete({})", d.n()),
            Space::Discrete(d) => write!(f, "Discrete({}, start={})", d.n(), d.start()),
            Space::Box(b) => write!(
                f,
                "Box({}, {}, {:?}, {})",
                short_repr(b.low()),
                short_repr(b.high()),
                b.shape(),
                b.dtype()
            ),
            Space::MultiDiscrete(m) if m.start().iter().all(|&s| s == 0) => {
                write!(f, "MultiDiscrete({:?})", m.nvec())
            }
            Space::MultiDiscrete(m) => {
                write!(f, "MultiDiscrete({:?}, start={:?})", m.nvec(), m.start())
            }
            Space::MultiBinary(m) => write!(f, "MultiBinary({})", m.n()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numpy_random::Generator;
    use proptest::prelude::{
        Just, ProptestConfig, Strategy, any, prop_assert, prop_assert_eq, prop_oneof, proptest,
    };

    #[test]
    fn constructors_reject_invalid_input() {
        assert_eq!(
            Space::discrete(0),
            Err(CoreError::EmptyDiscrete {
                space: "Discrete",
                index: 0
            })
        );
        assert!(matches!(
            Space::discrete_from(2, i64::MAX),
            Err(CoreError::DiscreteOverflow { .. })
        ));
        assert!(Space::discrete_from(1, i64::MAX).is_ok());
        assert_eq!(
            Space::box_f32(&[0.0, 2.0], &[1.0, 1.0]),
            Err(CoreError::InvalidBounds {
                index: 1,
                low: 2.0,
                high: 1.0
            })
        );
        assert_eq!(
            Space::box_f32(&[0.0, f32::NAN], &[1.0, 1.0]),
            Err(CoreError::NanBound {
                bound: Bound::Low,
                index: 1
            })
        );
        assert_eq!(
            Space::box_f32(&[0.0], &[f32::NAN]),
            Err(CoreError::NanBound {
                bound: Bound::High,
                index: 0
            })
        );
        assert!(matches!(
            Space::box_f32(&[f32::INFINITY], &[f32::INFINITY]),
            Err(CoreError::InvalidBounds { .. })
        ));
        assert!(matches!(
            Space::box_f32(&[f32::NEG_INFINITY], &[f32::NEG_INFINITY]),
            Err(CoreError::InvalidBounds { .. })
        ));
        assert_eq!(
            Space::box_shaped(&[0.0; 3], &[1.0; 4], &[2, 2], Dtype::F32),
            Err(CoreError::LengthMismatch {
                space: "Box",
                field: "low",
                expected: 4,
                found: 3
            })
        );
        assert!(matches!(
            Space::box_uniform(0.0, 1.0, &[3, 0]),
            Err(CoreError::InvalidShape { .. })
        ));
        assert!(matches!(
            Space::box_uniform(0.0, 1.0, &[usize::MAX, 2]),
            Err(CoreError::InvalidShape { .. })
        ));
        assert!(Space::box_f32(&[], &[]).is_err());
        assert_eq!(
            Space::multi_discrete(&[2, 0]),
            Err(CoreError::EmptyDiscrete {
                space: "MultiDiscrete",
                index: 1
            })
        );
        assert!(Space::multi_discrete(&[]).is_err());
        assert!(MultiDiscrete::new(vec![2], vec![0, 0]).is_err());
        assert!(Space::multi_binary(0).is_err());
        // A scalar box (shape []) has one element, as in Gymnasium.
        assert_eq!(Space::box_uniform(0.0, 1.0, &[]).unwrap().buffer_len(), 1);
    }

    #[test]
    fn f32_boxes_round_bounds_to_f32() {
        let b = BoxSpace::uniform(0.1, 0.7, &[1], Dtype::F32).unwrap();
        assert_eq!(b.low()[0], 0.1f32 as f64);
        let b64 = BoxSpace::uniform(0.1, 0.7, &[1], Dtype::F64).unwrap();
        assert_eq!(b64.low()[0], 0.1);
        // An f32 box of a huge f64 bound becomes unbounded like numpy's astype.
        let big = BoxSpace::uniform(-1e300, 1e300, &[1], Dtype::F32).unwrap();
        assert!(!big.is_bounded());
    }

    #[test]
    fn display_matches_gymnasium_style() {
        assert_eq!(Space::discrete(3).unwrap().to_string(), "Discrete(3)");
        assert_eq!(
            Space::discrete_from(3, -1).unwrap().to_string(),
            "Discrete(3, start=-1)"
        );
        assert_eq!(
            Space::box_uniform(-1.0, 2.0, &[3, 4]).unwrap().to_string(),
            "Box(-1, 2, [3, 4], float32)"
        );
        assert_eq!(
            Space::box_f32(&[-1.0, -2.0], &[2.0, 4.0])
                .unwrap()
                .to_string(),
            "Box([-1.0, -2.0], [2.0, 4.0], [2], float32)"
        );
        assert_eq!(
            Space::multi_discrete(&[2, 3]).unwrap().to_string(),
            "MultiDiscrete([2, 3])"
        );
        assert_eq!(
            Space::multi_binary(4).unwrap().to_string(),
            "MultiBinary(4)"
        );
    }

    #[test]
    fn contains_and_check_action() {
        let d = Space::discrete_from(3, 5).unwrap();
        assert!(d.contains(ActionRef::Discrete(5)) && d.contains(ActionRef::Discrete(7)));
        assert!(!d.contains(ActionRef::Discrete(4)) && !d.contains(ActionRef::Discrete(8)));
        assert_eq!(
            d.check_action(ActionRef::Continuous(&[5.0])),
            Err(CoreError::ActionKind {
                expected: "discrete",
                found: "continuous"
            })
        );
        assert_eq!(
            d.check_action(ActionRef::Discrete(8)),
            Err(CoreError::ActionOutOfSpace {
                action: "Discrete(8)".into(),
                space: "Discrete(3, start=5)".into()
            })
        );
        let b = Space::box_f32(&[-1.0, 0.0], &[1.0, 0.0]).unwrap();
        assert!(b.contains(ActionRef::Continuous(&[-1.0, 0.0])));
        assert!(!b.contains(ActionRef::Continuous(&[-1.0])));
        assert!(!b.contains(ActionRef::Continuous(&[f32::NAN, 0.0])));
        assert!(!b.contains(ActionRef::Continuous(&[0.0, 1e-7])));
        let m = Space::multi_binary(2).unwrap();
        assert!(m.contains(ActionRef::MultiDiscrete(&[0, 1])));
        assert!(!m.contains(ActionRef::MultiDiscrete(&[0, 2])));
        // Observation encoding: a Discrete value is its integer value as one f32.
        assert!(d.contains_buffer(&[6.0]));
        assert!(!d.contains_buffer(&[6.5]));
        assert!(!d.contains_buffer(&[6.0, 6.0]));
        assert!(!d.contains_buffer(&[f32::NAN]));
    }

    #[test]
    fn flattening_is_one_hot() {
        let d = Space::discrete_from(4, 1).unwrap();
        assert_eq!((d.buffer_len(), d.flat_dim()), (1, 4));
        let mut out = [9.0; 4];
        d.flatten_buffer_into(&[3.0], &mut out);
        assert_eq!(out, [0.0, 0.0, 1.0, 0.0]);
        d.flatten_buffer_into(&[9.0], &mut out);
        assert_eq!(out, [0.0; 4]);
        let m = Space::multi_discrete(&[2, 3]).unwrap();
        assert_eq!(m.flat_dim(), 5);
        let mut out = [0.0; 5];
        m.flatten_buffer_into(&[1.0, 2.0], &mut out);
        assert_eq!(out, [0.0, 1.0, 0.0, 0.0, 1.0]);
        let flat = m.flattened();
        assert!(flat.contains_buffer(&out));
        let b = Space::box_uniform(-2.0, 3.0, &[2, 3]).unwrap();
        assert_eq!(b.flattened(), Space::box_uniform(-2.0, 3.0, &[6]).unwrap());
    }

    /// Moments of Box sampling on each kind of interval (Gymnasium's distributions).
    #[test]
    fn box_sampling_distributions() {
        let inf = f64::INFINITY;
        let b = BoxSpace::new(
            vec![2.0, 5.0, -inf, -inf],
            vec![4.0, inf, -3.0, inf],
            vec![4],
            Dtype::F64,
        )
        .unwrap();
        let mut rng = Generator::new(17);
        let n = 100_000;
        let mut s1 = [0.0f64; 4];
        let mut s2 = [0.0f64; 4];
        let mut x = [0.0f32; 4];
        for _ in 0..n {
            b.sample_into(&mut rng, &mut x);
            assert!(b.contains(&x));
            for i in 0..4 {
                s1[i] += x[i] as f64;
                s2[i] += (x[i] as f64).powi(2);
            }
        }
        let mean: Vec<f64> = s1.iter().map(|s| s / n as f64).collect();
        let var: Vec<f64> = (0..4)
            .map(|i| s2[i] / n as f64 - mean[i] * mean[i])
            .collect();
        // uniform[2,4]: mean 3, var 1/3; 5 + Exp(1): mean 6, var 1; -3 - Exp(1): mean -4,
        // var 1; N(0,1): mean 0, var 1. Tolerances ~5 standard errors.
        let truth = [(3.0, 1.0 / 3.0), (6.0, 1.0), (-4.0, 1.0), (0.0, 1.0)];
        for i in 0..4 {
            let se = (truth[i].1 / n as f64).sqrt();
            assert!((mean[i] - truth[i].0).abs() < 5.0 * se, "{i}: {}", mean[i]);
            assert!((var[i] - truth[i].1).abs() < 0.03, "{i}: {}", var[i]);
        }
    }

    fn arb_space() -> impl Strategy<Value = Space> {
        let bound = prop_oneof![
            3 => -1e6f64..1e6,
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(f64::MAX),
        ];
        prop_oneof![
            (1u64..1000, -1000i64..1000).prop_map(|(n, s)| Space::discrete_from(n, s).unwrap()),
            proptest::collection::vec((bound.clone(), bound), 1..6).prop_filter_map(
                "valid box",
                |pairs| {
                    let (lo, hi): (Vec<f64>, Vec<f64>) = pairs
                        .into_iter()
                        .map(|(a, b)| if a <= b { (a, b) } else { (b, a) })
                        .unzip();
                    let n = lo.len();
                    Space::box_shaped(&lo, &hi, &[n], Dtype::F32).ok()
                }
            ),
            proptest::collection::vec(1u64..10, 1..5)
                .prop_map(|nv| Space::multi_discrete(&nv).unwrap()),
            (1usize..10).prop_map(|n| Space::multi_binary(n).unwrap()),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn samples_are_contained(space in arb_space(), seed in any::<u64>()) {
            let mut rng = Generator::new(u128::from(seed));
            let mut buf = vec![0.0f32; space.buffer_len()];
            for _ in 0..16 {
                let a = space.sample(&mut rng);
                prop_assert!(space.contains(a.as_ref()), "{space} {a:?}");
                prop_assert!(space.check_action(a.as_ref()).is_ok());
                space.sample_buffer_into(&mut rng, &mut buf);
                prop_assert!(buf.iter().all(|x| x.is_finite()));
                prop_assert!(space.contains_buffer(&buf), "{space} {buf:?}");
                let mut flat = vec![0.0f32; space.flat_dim()];
                space.flatten_buffer_into(&buf, &mut flat);
                prop_assert!(space.flattened().contains_buffer(&flat));
            }
        }

        #[test]
        fn box_rejects_any_inverted_or_nan_bound(
            lo in -1e3f64..1e3, gap in 1e-3f64..1e3, nan_low in any::<bool>()
        ) {
            let inverted = BoxSpace::new(vec![lo + gap], vec![lo], vec![1], Dtype::F64);
            prop_assert!(
                matches!(inverted, Err(CoreError::InvalidBounds { .. })),
                "inverted bounds were accepted"
            );
            let (l, h) = if nan_low { (f64::NAN, lo) } else { (lo, f64::NAN) };
            let nan = BoxSpace::new(vec![l], vec![h], vec![1], Dtype::F64);
            prop_assert!(matches!(nan, Err(CoreError::NanBound { .. })), "NaN bound accepted");
        }

        #[test]
        fn discrete_contains_exactly_its_range(n in 1u64..100, start in -100i64..100, x in -300i64..300) {
            let d = Discrete::new(n, start).unwrap();
            prop_assert_eq!(d.contains(x), x >= start && x < start + n as i64);
        }
    }
}
