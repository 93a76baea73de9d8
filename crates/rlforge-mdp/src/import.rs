//! Importers and exporters for the layouts users already have: pymdptoolbox arrays (in memory,
//! as `.npy` files or as nested JSON arrays) and Gymnasium toy-text tables `P[s][a]`.
//!
//! # pymdptoolbox
//! Transitions are an (A, S, S) array, `P[a][s][s']`. Rewards follow `mdptoolbox.mdp.MDP`'s
//! `_computeReward`: shape (A, S, S) is r(s, a, s') as `R[a][s][s']` (pymdptoolbox only uses
//! its expectation Σ_s' P r), (S, A) is r(s, a) as `R[s][a]`, and (S,) is r(s) for every
//! action. pymdptoolbox has no terminal states: an absorbing state is a self-loop, and stays
//! one on import.
//!
//! # Gymnasium
//! `env.unwrapped.P[s][a]` is a list of `(prob, next_state, reward, terminated)`. Our model
//! marks *states* terminal, so `terminated` is mapped onto states:
//! - a state entered only by `terminated = true` entries (and with no start probability) is
//!   made terminal; its own outgoing entries can never run and are dropped (FrozenLake's holes
//!   and goal, CliffWalking's goal);
//! - a state entered both ways, or with start probability, is *split*: it stays a live state
//!   with its transitions, and a terminal copy (index S, S+1, ...; label `"{s}:terminal"`)
//!   receives the `terminated = true` entries (Taxi's four delivered-passenger states);
//! - entries out of states made terminal do not count as ways in, so the rule is applied
//!   until nothing changes.
//!
//! Every probability and reward is kept as is, and duplicate successors in a list (Gymnasium
//! lists the outcomes of slipping separately) add up as they do in Gymnasium's sampling.

use crate::error::{MdpError, Result};
use crate::io::{read_text, write_atomic};
use crate::model::{EntryRewards, Mdp, MdpBuilder, PROB_TOLERANCE, RowReward, Storage, csr_row};
use serde_json::Value;
use std::path::Path;

// ---------------------------------------------------------------------------------------------
// .npy
// ---------------------------------------------------------------------------------------------

/// The element type of a `.npy` file this reader accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NpyDtype {
    /// Little-endian float64 (`'<f8'`).
    F64,
    /// Little-endian float32 (`'<f4'`), widened to f64 on reading.
    F32,
}

/// A C-order array read from a `.npy` file.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// The shape; `[]` for a scalar.
    pub shape: Vec<usize>,
    /// The elements in C (row-major) order.
    pub data: Vec<f64>,
    /// The element type of the file.
    pub dtype: NpyDtype,
}

const NPY_MAGIC: &[u8; 6] = b"\x93NUMPY";

fn npy_err(origin: &str, message: String) -> MdpError {
    MdpError::Parse {
        path: origin.to_string(),
        message,
    }
}

/// Reads a `.npy` file of little-endian float64 or float32 in C order.
pub fn read_npy(path: impl AsRef<Path>) -> Result<NpyArray> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| MdpError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    parse_npy(&bytes, &path.display().to_string())
}

/// Parses the bytes of a `.npy` file (format versions 1.0, 2.0 and 3.0); `origin` names it
/// in errors. Anything but `'<f8'`/`'<f4'` in C order is refused with the fix in the message.
pub fn parse_npy(bytes: &[u8], origin: &str) -> Result<NpyArray> {
    if bytes.len() < 10 || &bytes[..6] != NPY_MAGIC {
        return Err(npy_err(
            origin,
            "not a .npy file (the magic string \\x93NUMPY is missing)".into(),
        ));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (hlen, hstart): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => {
            return Err(npy_err(
                origin,
                format!(
                    "unsupported .npy format version {major}.{minor} (expected 1.0, 2.0 or 3.0)"
                ),
            ));
        }
    };
    let hend = hstart
        .checked_add(hlen)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            npy_err(
                origin,
                format!(
                    "the header claims {hlen} bytes but the file has {}",
                    bytes.len()
                ),
            )
        })?;
    let header = std::str::from_utf8(&bytes[hstart..hend])
        .map_err(|_| npy_err(origin, "the header is not text".into()))?;
    let h = parse_npy_header(header)
        .map_err(|m| npy_err(origin, format!("bad header {:?}: {m}", header.trim_end())))?;
    let dtype = match h.descr.as_str() {
        "<f8" => NpyDtype::F64,
        "<f4" => NpyDtype::F32,
        ">f8" | ">f4" => {
            return Err(npy_err(
                origin,
                format!(
                    "dtype '{}' is big-endian (expected '<f8' or '<f4'; save arr.astype('<f8'))",
                    h.descr
                ),
            ));
        }
        d => {
            return Err(npy_err(
                origin,
                format!(
                    "dtype '{d}' is not supported (expected float64 '<f8' or float32 '<f4'; save arr.astype('<f8'))"
                ),
            ));
        }
    };
    if h.fortran_order {
        return Err(npy_err(
            origin,
            "the array is in Fortran order (expected C order; save np.ascontiguousarray(arr))"
                .into(),
        ));
    }
    let count = h
        .shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| npy_err(origin, format!("shape {:?} is too large", h.shape)))?;
    let item = if dtype == NpyDtype::F64 { 8 } else { 4 };
    let body = &bytes[hend..];
    if Some(body.len()) != count.checked_mul(item) {
        return Err(npy_err(
            origin,
            format!(
                "shape {:?} needs {count} x {item} bytes of data but the file has {} after the header",
                h.shape,
                body.len()
            ),
        ));
    }
    let data = match dtype {
        NpyDtype::F64 => body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
        NpyDtype::F32 => body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
            .collect(),
    };
    Ok(NpyArray {
        shape: h.shape,
        data,
        dtype,
    })
}

struct NpyHeader {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// Parses the Python dict literal of a `.npy` header, e.g.
/// `{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }`.
fn parse_npy_header(h: &str) -> std::result::Result<NpyHeader, String> {
    let c: Vec<char> = h.chars().collect();
    let mut i = 0;
    let ws = |i: &mut usize| {
        while *i < c.len() && c[*i].is_whitespace() {
            *i += 1;
        }
    };
    let string = |i: &mut usize| -> std::result::Result<String, String> {
        let q = c
            .get(*i)
            .copied()
            .filter(|&q| q == '\'' || q == '"')
            .ok_or("expected a quoted string")?;
        let start = *i + 1;
        let end = (start..c.len())
            .find(|&j| c[j] == q)
            .ok_or("unterminated string")?;
        *i = end + 1;
        Ok(c[start..end].iter().collect())
    };
    ws(&mut i);
    if c.get(i) != Some(&'{') {
        return Err("expected '{'".into());
    }
    i += 1;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        ws(&mut i);
        if c.get(i) == Some(&'}') {
            i += 1;
            break;
        }
        let key = string(&mut i)?;
        ws(&mut i);
        if c.get(i) != Some(&':') {
            return Err(format!("expected ':' after key {key:?}"));
        }
        i += 1;
        ws(&mut i);
        match key.as_str() {
            "descr" => descr = Some(string(&mut i)?),
            "fortran_order" => {
                let rest: String = c[i..].iter().take(5).collect();
                if rest.starts_with("True") {
                    fortran = Some(true);
                    i += 4;
                } else if rest.starts_with("False") {
                    fortran = Some(false);
                    i += 5;
                } else {
                    return Err("fortran_order must be True or False".into());
                }
            }
            "shape" => {
                if c.get(i) != Some(&'(') {
                    return Err("shape must be a tuple".into());
                }
                i += 1;
                let mut dims = Vec::new();
                loop {
                    ws(&mut i);
                    match c.get(i) {
                        Some(')') => {
                            i += 1;
                            break;
                        }
                        Some(ch) if ch.is_ascii_digit() => {
                            let start = i;
                            while i < c.len() && c[i].is_ascii_digit() {
                                i += 1;
                            }
                            let s: String = c[start..i].iter().collect();
                            dims.push(
                                s.parse::<usize>()
                                    .map_err(|_| format!("dimension {s} is too large"))?,
                            );
                            ws(&mut i);
                            match c.get(i) {
                                Some(',') => i += 1,
                                Some(')') => {}
                                _ => return Err("expected ',' or ')' in shape".into()),
                            }
                        }
                        _ => return Err("shape must be a tuple of non-negative integers".into()),
                    }
                }
                shape = Some(dims);
            }
            other => {
                return Err(format!(
                    "unknown key {other:?} (expected descr, fortran_order, shape)"
                ));
            }
        }
        ws(&mut i);
        match c.get(i) {
            Some(',') => i += 1,
            Some('}') => {}
            _ => return Err("expected ',' or '}'".into()),
        }
    }
    if c[i..].iter().any(|ch| !ch.is_whitespace()) {
        return Err("text after the closing '}'".into());
    }
    Ok(NpyHeader {
        descr: descr.ok_or("missing 'descr'")?,
        fortran_order: fortran.ok_or("missing 'fortran_order'")?,
        shape: shape.ok_or("missing 'shape'")?,
    })
}

/// The bytes of a `.npy` file (version 1.0, or 2.0 for a huge header) holding `data` as a
/// little-endian float64 C-order array of the given shape.
pub fn npy_bytes(shape: &[usize], data: &[f64]) -> Result<Vec<u8>> {
    let count = shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
    if count != Some(data.len()) {
        return Err(MdpError::ShapeMismatch {
            what: "npy array".into(),
            expected: format!(
                "{} values for shape {shape:?}",
                count.map_or("too many".into(), |c| c.to_string())
            ),
            found: data.len().to_string(),
        });
    }
    let dims = match shape {
        [] => "()".to_string(),
        [d] => format!("({d},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {dims}, }}");
    // numpy pads the header with spaces and a newline so the data starts 64-byte aligned.
    let v1 = header.len() + 11 <= u16::MAX as usize;
    let prefix = if v1 { 10 } else { 12 };
    let total = (prefix + header.len() + 1).div_ceil(64) * 64;
    header.push_str(&" ".repeat(total - prefix - header.len() - 1));
    header.push('\n');
    let mut out = Vec::with_capacity(total + data.len() * 8);
    out.extend_from_slice(NPY_MAGIC);
    if v1 {
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&[2, 0]);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    }
    out.extend_from_slice(header.as_bytes());
    for x in data {
        out.extend_from_slice(&x.to_le_bytes());
    }
    Ok(out)
}

/// Writes a float64 C-order `.npy` file atomically.
pub fn write_npy(path: impl AsRef<Path>, shape: &[usize], data: &[f64]) -> Result<()> {
    write_atomic(path.as_ref(), &npy_bytes(shape, data)?)
}

// ---------------------------------------------------------------------------------------------
// pymdptoolbox
// ---------------------------------------------------------------------------------------------

/// A pymdptoolbox reward array, by its shape (all C order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RewardArray<'a> {
    /// Shape (A, S, S): r(s, a, s') = `R[a][s][s']`.
    PerTransition(&'a [f64]),
    /// Shape (S, A): r(s, a) = `R[s][a]`.
    PerStateAction(&'a [f64]),
    /// Shape (S,): r(s), the same for every action.
    PerState(&'a [f64]),
}

impl<'a> RewardArray<'a> {
    /// The reward array of a given shape, as pymdptoolbox reads it for A actions and S states:
    /// 1-D is (S,), 2-D is (S, A), 3-D is (A, S, S).
    pub fn from_shape(
        shape: &[usize],
        data: &'a [f64],
        n_actions: usize,
        n_states: usize,
    ) -> Result<Self> {
        let (a, s) = (n_actions, n_states);
        let mismatch = |expected: String| MdpError::ShapeMismatch {
            what: "pymdptoolbox reward R".into(),
            expected,
            found: format!("{shape:?}"),
        };
        match shape {
            [n] if *n == s => Ok(RewardArray::PerState(data)),
            [_] => Err(mismatch(format!("[{s}] (S,)"))),
            [n, m] if (*n, *m) == (s, a) => Ok(RewardArray::PerStateAction(data)),
            [n, m] if (*n, *m) == (a, s) => Err(mismatch(format!(
                "[{s}, {a}] (S, A); this array is (A, S): pass its transpose, as pymdptoolbox reads R[s][a]"
            ))),
            [_, _] => Err(mismatch(format!("[{s}, {a}] (S, A)"))),
            [x, y, z] if (*x, *y, *z) == (a, s, s) => Ok(RewardArray::PerTransition(data)),
            _ => Err(mismatch(format!(
                "[{s}] (S,), [{s}, {a}] (S, A) or [{a}, {s}, {s}] (A, S, S)"
            ))),
        }
    }
}

/// The model of pymdptoolbox arrays: `p` is (A, S, S) in C order, rewards as [`RewardArray`].
///
/// Every (state, action) pair is available and no state is terminal, as in pymdptoolbox.
/// Zero probabilities are not stored; every row must sum to 1 within the builder tolerance.
pub fn from_pymdptoolbox(
    p: &[f64],
    n_actions: usize,
    n_states: usize,
    r: RewardArray<'_>,
    gamma: f64,
) -> Result<Mdp> {
    let (na, ns) = (n_actions, n_states);
    let len = na.checked_mul(ns).and_then(|x| x.checked_mul(ns));
    if len != Some(p.len()) {
        return Err(MdpError::ShapeMismatch {
            what: "pymdptoolbox transitions P".into(),
            expected: format!("(A, S, S) = ({na}, {ns}, {ns}) values"),
            found: format!("{} values", p.len()),
        });
    }
    let check_len = |what: &str, expected: usize, found: usize, shape: String| {
        if expected == found {
            Ok(())
        } else {
            Err(MdpError::ShapeMismatch {
                what: format!("pymdptoolbox reward R {what}"),
                expected: format!("{shape} = {expected} values"),
                found: format!("{found} values"),
            })
        }
    };
    match r {
        RewardArray::PerTransition(r) => {
            check_len("(A, S, S)", p.len(), r.len(), format!("({na}, {ns}, {ns})"))?
        }
        RewardArray::PerStateAction(r) => {
            check_len("(S, A)", ns * na, r.len(), format!("({ns}, {na})"))?
        }
        RewardArray::PerState(r) => check_len("(S,)", ns, r.len(), format!("({ns},)"))?,
    }
    let mut b = MdpBuilder::new(ns, na);
    b.gamma(gamma);
    for s in 0..ns {
        for a in 0..na {
            // Declared even without a non-zero entry, so an all-zero row is a row-sum error
            // (pymdptoolbox's `check` refuses it too) instead of a silently missing action.
            b.action(s, a);
            let base = (a * ns + s) * ns;
            for s2 in 0..ns {
                let prob = p[base + s2];
                if prob != 0.0 {
                    let rew = match r {
                        RewardArray::PerTransition(r) => r[base + s2],
                        _ => 0.0,
                    };
                    b.transition(s, a, s2, prob, rew);
                }
            }
            match r {
                RewardArray::PerStateAction(r) => {
                    b.reward_sa(s, a, r[s * na + a]);
                }
                RewardArray::PerState(r) => {
                    b.reward_sa(s, a, r[s]);
                }
                RewardArray::PerTransition(_) => {}
            }
        }
    }
    b.build()
}

// ---------------------------------------------------------------------------------------------
// pymdptoolbox, direct: borrowed arrays straight into `Mdp::from_csr`
// ---------------------------------------------------------------------------------------------

/// An index of a scipy CSR array (`indptr`, `indices`): scipy stores them as int32 or int64.
pub trait CsrIndex: Copy + Sync + std::fmt::Display {
    /// The index as a `usize`, or `None` when negative (or too large).
    fn to_index(self) -> Option<usize>;
}

macro_rules! csr_index {
    ($($t:ty),*) => {$(
        impl CsrIndex for $t {
            #[inline]
            fn to_index(self) -> Option<usize> {
                usize::try_from(self).ok()
            }
        }
    )*};
}
csr_index!(i32, i64, u32, u64, usize);

/// One (S, S) matrix of pymdptoolbox's lists `P` and `R` as scipy's CSR arrays (borrowed):
/// the entries of row `i` are `indptr[i]..indptr[i + 1]` of `indices` (columns) and `data`.
/// Columns need not be sorted and may repeat (scipy adds repeated entries up).
#[derive(Clone, Copy, Debug)]
pub struct CsrArrays<'a, I> {
    /// The matrix's shape (rows, columns).
    pub shape: (usize, usize),
    /// Row pointers, length rows + 1.
    pub indptr: &'a [I],
    /// Column of each entry.
    pub indices: &'a [I],
    /// Value of each entry.
    pub data: &'a [f64],
}

/// pymdptoolbox's transitions `P`, borrowed.
#[derive(Clone, Copy, Debug)]
pub enum PArrays<'a, I> {
    /// An (A, S, S) C-order array, `P[a][s][s']`.
    Dense {
        /// The elements.
        data: &'a [f64],
        /// A.
        n_actions: usize,
        /// S.
        n_states: usize,
    },
    /// A list of A sparse (S, S) matrices.
    Csr(&'a [CsrArrays<'a, I>]),
}

/// pymdptoolbox's rewards `R`, borrowed, with `MDP._computeReward`'s meaning of each layout.
#[derive(Clone, Copy, Debug)]
pub enum RArrays<'a, I> {
    /// Shape (S,): r(s), the same for every action.
    PerState(&'a [f64]),
    /// Shape (S, A), C order: r(s, a) = `R[s][a]`.
    PerStateAction(&'a [f64]),
    /// Shape (A, S, S), C order: r(s, a, s') = `R[a][s][s']`.
    PerTransition(&'a [f64]),
    /// A list of A sparse (S, S) matrices: r(s, a, s') = `R[a][s, s']` (0 where not stored).
    PerTransitionCsr(&'a [CsrArrays<'a, I>]),
}

fn in_array(array: String, error: MdpError) -> MdpError {
    MdpError::InArray {
        array,
        error: Box::new(error),
    }
}

/// Checks one CSR matrix's structure (shape S x S, row pointers, column range) in one pass;
/// `name` is e.g. `"P[2]"`.
fn check_csr<I: CsrIndex>(m: &CsrArrays<'_, I>, n: usize, name: &str) -> Result<()> {
    if m.shape != (n, n) {
        return Err(in_array(
            name.to_string(),
            MdpError::ShapeMismatch {
                what: "matrix".into(),
                expected: format!("({n}, {n}) (S x S, S from P)"),
                found: format!("({}, {})", m.shape.0, m.shape.1),
            },
        ));
    }
    if m.indptr.len() != n + 1 {
        return Err(in_array(
            format!("{name}.indptr"),
            MdpError::ShapeMismatch {
                what: "row pointers".into(),
                expected: format!("S + 1 = {} entries", n + 1),
                found: m.indptr.len().to_string(),
            },
        ));
    }
    if m.indices.len() != m.data.len() {
        return Err(in_array(
            format!("{name}.indices"),
            MdpError::ShapeMismatch {
                what: "column indices".into(),
                expected: format!("one per entry of {name}.data ({})", m.data.len()),
                found: m.indices.len().to_string(),
            },
        ));
    }
    let nnz = m.data.len();
    let mut prev = 0usize;
    for (i, &p) in m.indptr.iter().enumerate() {
        let p = p
            .to_index()
            .filter(|&p| p >= prev && p <= nnz && (i > 0 || p == 0));
        let Some(p) = p else {
            return Err(in_array(
                format!("{name}.indptr[{i}]"),
                MdpError::BadParameter {
                    name: "row pointer",
                    value: m.indptr[i].to_string(),
                    expected: format!(
                        "non-decreasing row pointers from 0 to the number of entries, {nnz}"
                    ),
                },
            ));
        };
        prev = p;
    }
    if prev != nnz {
        return Err(in_array(
            format!("{name}.indptr[{n}]"),
            MdpError::BadParameter {
                name: "row pointer",
                value: prev.to_string(),
                expected: format!("the number of entries, {nnz}"),
            },
        ));
    }
    for (k, &j) in m.indices.iter().enumerate() {
        if j.to_index().is_none_or(|j| j >= n) {
            return Err(in_array(
                format!("{name}.indices[{k}]"),
                MdpError::BadParameter {
                    name: "column index",
                    value: j.to_string(),
                    expected: format!("a state in 0..{n}"),
                },
            ));
        }
    }
    Ok(())
}

/// R[a][s, j] of a checked CSR reward matrix: the sum of the row's entries in column `j`
/// (binary search when the row's columns are sorted, else a scan).
fn csr_lookup<I: CsrIndex>(
    m: &CsrArrays<'_, I>,
    lo: usize,
    hi: usize,
    sorted: bool,
    j: usize,
) -> f64 {
    let col = |k: usize| m.indices[k].to_index().unwrap_or(usize::MAX);
    if sorted {
        let (mut first, mut end) = (lo, hi);
        while first < end {
            let mid = first + (end - first) / 2;
            if col(mid) < j {
                first = mid + 1;
            } else {
                end = mid;
            }
        }
        (first..hi)
            .take_while(|&k| col(k) == j)
            .map(|k| m.data[k])
            .sum()
    } else {
        (lo..hi).filter(|&k| col(k) == j).map(|k| m.data[k]).sum()
    }
}

/// The model of pymdptoolbox arrays, without [`MdpBuilder`]: the arrays are checked and
/// interleaved into [`Mdp::from_csr`]'s state-major rows, each row sorted, validated and
/// summed as `from_csr` does while it is in cache, in one linear pass; the direct path for
/// large models (the Python package's `MDP.from_arrays`). The model is the one
/// [`from_pymdptoolbox`] builds from the same arrays (zero probabilities are not stored,
/// every (state, action) pair is a row, no state is terminal). Problems name the array:
/// `P[2].indptr[5]: ...`, `P: probabilities of state 3, action 1 sum to 0.9 (...)`, `R: ...`.
/// One thread; [`from_pymdptoolbox_arrays_direct_threads`] splits the pass over threads.
pub fn from_pymdptoolbox_arrays_direct<I: CsrIndex>(
    p: PArrays<'_, I>,
    r: RArrays<'_, I>,
    gamma: f64,
    storage: Storage,
) -> Result<Mdp> {
    from_pymdptoolbox_arrays_direct_threads(p, r, gamma, storage, 1)
}

/// States per work chunk of [`from_pymdptoolbox_arrays_direct_threads`]: fixed, so the split
/// (and the first problem reported) is the same for any thread count.
const IMPORT_CHUNK_STATES: usize = 2048;

/// [`from_pymdptoolbox_arrays_direct`] on `threads` threads (0 = all cores, 1 = the calling
/// thread): the states are cut in fixed chunks, a first pass counts each chunk's stored
/// non-zero entries, and the rows of the chunks are then gathered, sorted, checked and summed
/// in parallel, each into its own part of the arrays. The model, and the problem reported
/// (the first in row order), are the same for any `threads`.
pub fn from_pymdptoolbox_arrays_direct_threads<I: CsrIndex>(
    p: PArrays<'_, I>,
    r: RArrays<'_, I>,
    gamma: f64,
    storage: Storage,
    threads: usize,
) -> Result<Mdp> {
    if threads > crate::solve::MAX_THREADS {
        return Err(MdpError::BadParameter {
            name: "threads",
            value: threads.to_string(),
            expected: format!("0 (all cores) or 1..={}", crate::solve::MAX_THREADS),
        });
    }
    let (na, ns) = match p {
        PArrays::Dense {
            data,
            n_actions,
            n_states,
        } => {
            let len = n_actions
                .checked_mul(n_states)
                .and_then(|x| x.checked_mul(n_states));
            if len != Some(data.len()) {
                return Err(in_array(
                    "P".into(),
                    MdpError::ShapeMismatch {
                        what: "transitions".into(),
                        expected: format!(
                            "(A, S, S) = ({n_actions}, {n_states}, {n_states}) values"
                        ),
                        found: format!("{} values", data.len()),
                    },
                ));
            }
            (n_actions, n_states)
        }
        PArrays::Csr(mats) => {
            let n = mats.first().map_or(0, |m| m.shape.0);
            for (a, m) in mats.iter().enumerate() {
                check_csr(m, n, &format!("P[{a}]"))?;
            }
            (mats.len(), n)
        }
    };
    if ns == 0 {
        return Err(in_array("P".into(), MdpError::NoStates));
    }
    if na == 0 {
        return Err(in_array("P".into(), MdpError::NoActions));
    }
    let r_len = |what: &str, expected: usize, found: usize| {
        if expected == found {
            Ok(())
        } else {
            Err(in_array(
                "R".into(),
                MdpError::ShapeMismatch {
                    what: format!("rewards {what}"),
                    expected: format!("{expected} values"),
                    found: format!("{found} values"),
                },
            ))
        }
    };
    match r {
        RArrays::PerState(r) => r_len(&format!("(S,) = ({ns},)"), ns, r.len())?,
        RArrays::PerStateAction(r) => r_len(
            &format!("(S, A) = ({ns}, {na})"),
            ns.saturating_mul(na),
            r.len(),
        )?,
        RArrays::PerTransition(r) => r_len(
            &format!("(A, S, S) = ({na}, {ns}, {ns})"),
            na.saturating_mul(ns).saturating_mul(ns),
            r.len(),
        )?,
        RArrays::PerTransitionCsr(mats) => {
            if mats.len() != na {
                return Err(in_array(
                    "R".into(),
                    MdpError::ShapeMismatch {
                        what: "list of reward matrices".into(),
                        expected: format!("A = {na} matrices (one per action of P)"),
                        found: mats.len().to_string(),
                    },
                ));
            }
            for (a, m) in mats.iter().enumerate() {
                check_csr(m, ns, &format!("R[{a}]"))?;
            }
        }
    }
    // γ is not an array; the rest is P's or R's.
    let in_p_or_r = |e: MdpError| match e {
        MdpError::Gamma { .. } => e,
        MdpError::NonFinite {
            what: "discount gamma",
            ..
        } => e,
        MdpError::NonFinite { what, .. } if what.starts_with("reward") => in_array("R".into(), e),
        e => in_array("P".into(), e),
    };
    // Sizes the arrays cannot justify are refused before anything is allocated.
    let nrows =
        crate::model::check_csr_parameters(ns, na, gamma, PROB_TOLERANCE).map_err(in_p_or_r)?;
    let sw = crate::solve::Sweeper::new(threads)?;
    let n_chunks = ns.div_ceil(IMPORT_CHUNK_STATES);
    let states = |c: usize| c * IMPORT_CHUNK_STATES..((c + 1) * IMPORT_CHUNK_STATES).min(ns);
    // Pass 1: the stored non-zero entries of each chunk (zeros are not stored).
    let nonzero = |x: &[f64]| x.iter().map(|&x| (x != 0.0) as usize).sum::<usize>();
    let count = |c: usize| -> usize {
        let st = states(c);
        match p {
            PArrays::Dense { data, .. } => (0..na)
                .map(|a| nonzero(&data[(a * ns + st.start) * ns..(a * ns + st.end) * ns]))
                .sum(),
            PArrays::Csr(mats) => mats
                .iter()
                .map(|m| {
                    // Checked by `check_csr`: pointers are in range and non-decreasing.
                    let lo = m.indptr[st.start].to_index().unwrap_or(0);
                    let hi = m.indptr[st.end].to_index().unwrap_or(0);
                    nonzero(&m.data[lo..hi])
                })
                .sum(),
        }
    };
    let counts: Vec<usize> = sw.run(n_chunks, count);
    let nnz: usize = counts.iter().sum();
    let per_entry = matches!(r, RArrays::PerTransition(_) | RArrays::PerTransitionCsr(_));
    // Huge pages where the kernel offers them: first writes to fresh 4 KiB pages were ~40 %
    // of this function's time on the 10^5 x 4 x 8 benchmark model (perf). With them, one
    // thread took 0.070–0.090 s wall (0.044–0.050 s CPU) against 0.089–0.128 s (0.057–0.082)
    // without, runs interleaved at load ~5 (examples/from_arrays_phases, best of 10 each).
    use rlforge_core::mem::zeroed_vec;
    let mut next: Vec<u32> = zeroed_vec(nnz);
    let mut prob: Vec<f64> = zeroed_vec(nnz);
    let mut reward: Vec<f64> = zeroed_vec(if per_entry { nnz } else { 0 });
    let mut row_ptr: Vec<usize> = zeroed_vec(nrows + 1);
    let mut row_reward: Vec<f64> = zeroed_vec(nrows);
    let mut entry_row_reward: Vec<f64> = zeroed_vec(if per_entry { 0 } else { nrows });
    // Each chunk's part of every array.
    let mut parts = Vec::with_capacity(n_chunks);
    {
        let (mut nx, mut pr, mut rw) = (&mut next[..], &mut prob[..], &mut reward[..]);
        let (mut ends, mut rr) = (&mut row_ptr[1..], &mut row_reward[..]);
        let mut er = &mut entry_row_reward[..];
        let mut base = 0;
        for (c, &n) in counts.iter().enumerate() {
            let rows = states(c).len() * na;
            parts.push(Part {
                chunk: c,
                base,
                next: take(&mut nx, n),
                prob: take(&mut pr, n),
                reward: take(&mut rw, if per_entry { n } else { 0 }),
                row_end: take(&mut ends, rows),
                row_reward: take(&mut rr, rows),
                entry_row_reward: take(&mut er, if per_entry { 0 } else { rows }),
            });
            base += n;
        }
    }
    // Pass 2: every row gathered from P[a], then sorted, checked and summed by `csr_row`
    // while its entries are still in cache (as `Mdp::from_csr` would, without a second pass
    // over the arrays).
    let fill = |part: Part<'_>| -> Result<()> {
        let Part {
            chunk,
            base,
            next,
            prob,
            reward,
            row_end,
            row_reward,
            entry_row_reward,
        } = part;
        let st = states(chunk);
        let mut scratch = Vec::new();
        let mut pos = 0;
        for s in st.clone() {
            for a in 0..na {
                let row = (s - st.start) * na + a;
                let start = pos;
                // The row's stored non-zero successors (NaN is kept, to be reported).
                match p {
                    PArrays::Dense { data, .. } => {
                        let first = (a * ns + s) * ns;
                        for (j, &x) in data[first..first + ns].iter().enumerate() {
                            if x != 0.0 {
                                next[pos] = j as u32;
                                prob[pos] = x;
                                pos += 1;
                            }
                        }
                    }
                    PArrays::Csr(mats) => {
                        let m = &mats[a];
                        let lo = m.indptr[s].to_index().unwrap_or(0);
                        let hi = m.indptr[s + 1].to_index().unwrap_or(0);
                        let (data, cols) = (&m.data[lo..hi], &m.indices[lo..hi]);
                        if data.iter().fold(true, |all, &x| all & (x != 0.0)) {
                            // No zero to skip (the usual row): two slice copies, without a
                            // branch per entry.
                            let end = pos + data.len();
                            for (d, j) in next[pos..end].iter_mut().zip(cols) {
                                *d = j.to_index().unwrap_or(0) as u32;
                            }
                            prob[pos..end].copy_from_slice(data);
                            pos = end;
                        } else {
                            for (&x, &j) in data.iter().zip(cols) {
                                if x != 0.0 {
                                    next[pos] = j.to_index().unwrap_or(0) as u32;
                                    prob[pos] = x;
                                    pos += 1;
                                }
                            }
                        }
                    }
                }
                let end = pos;
                let row_r = match r {
                    RArrays::PerTransition(r) => {
                        let first = (a * ns + s) * ns;
                        for (d, &j) in reward[start..end].iter_mut().zip(&next[start..end]) {
                            *d = r[first + j as usize];
                        }
                        RowReward::PerEntry(&mut reward[start..end])
                    }
                    RArrays::PerTransitionCsr(mats) => {
                        let m = &mats[a];
                        let lo = m.indptr[s].to_index().unwrap_or(0);
                        let hi = m.indptr[s + 1].to_index().unwrap_or(0);
                        let sorted = m.indices[lo..hi].is_sorted_by_key(|j| j.to_index());
                        for (d, &j) in reward[start..end].iter_mut().zip(&next[start..end]) {
                            *d = csr_lookup(m, lo, hi, sorted, j as usize);
                        }
                        RowReward::PerEntry(&mut reward[start..end])
                    }
                    RArrays::PerState(r) => RowReward::PerRow(r[s]),
                    RArrays::PerStateAction(r) => RowReward::PerRow(r[s * na + a]),
                };
                if let RowReward::PerRow(x) = row_r {
                    // r(s, a, s') = r(s, a), as `Mdp::from_csr` stores `CsrRewards::PerRow`.
                    entry_row_reward[row] = 0.0 + x;
                }
                row_reward[row] = csr_row(
                    ns,
                    (s, a),
                    &mut next[start..end],
                    &mut prob[start..end],
                    row_r,
                    PROB_TOLERANCE,
                    &mut scratch,
                )?;
                row_end[row] = base + end;
            }
        }
        Ok(())
    };
    // The first problem in row order: that of the first chunk with one.
    sw.run_parts(parts, fill)
        .into_iter()
        .find_map(|r| r.err())
        .map_or(Ok(()), Err)
        .map_err(in_p_or_r)?;
    let entry_reward = if per_entry {
        EntryRewards::PerEntry(reward)
    } else {
        EntryRewards::PerRow(entry_row_reward)
    };
    Ok(Mdp::from_checked_csr(
        ns,
        na,
        row_ptr,
        next,
        prob,
        row_reward,
        entry_reward,
        gamma,
        storage,
    ))
}

/// The first `n` elements of `*x`, which keeps the rest.
fn take<'a, T>(x: &mut &'a mut [T], n: usize) -> &'a mut [T] {
    let (head, tail) = std::mem::take(x).split_at_mut(n);
    *x = tail;
    head
}

/// One chunk's share of the arrays [`from_pymdptoolbox_arrays_direct_threads`] fills.
struct Part<'a> {
    /// The chunk's index.
    chunk: usize,
    /// Entries before the chunk's first.
    base: usize,
    next: &'a mut [u32],
    prob: &'a mut [f64],
    /// Empty for per-row rewards.
    reward: &'a mut [f64],
    /// `row_ptr[row + 1]` of the chunk's rows.
    row_end: &'a mut [usize],
    row_reward: &'a mut [f64],
    /// Empty for per-entry rewards.
    entry_row_reward: &'a mut [f64],
}

/// A model as pymdptoolbox arrays, all C order.
#[derive(Clone, Debug, PartialEq)]
pub struct PymdptoolboxArrays {
    /// A.
    pub n_actions: usize,
    /// S.
    pub n_states: usize,
    /// Transitions (A, S, S): `p[(a * S + s) * S + s']`.
    pub p: Vec<f64>,
    /// Rewards r(s, a, s') (A, S, S), the probability-weighted mean where a successor is
    /// listed twice; 0 where P is 0.
    pub r: Vec<f64>,
    /// Expected rewards R(s, a) (S, A): exactly the model's [`Mdp::expected_reward`].
    pub r_expected: Vec<f64>,
}

/// The pymdptoolbox arrays of a model. A terminal state becomes an absorbing zero-reward
/// self-loop under every action (its value stays 0). pymdptoolbox has no per-state action
/// sets, so a non-terminal state lacking an action is an error.
pub fn to_pymdptoolbox(mdp: &Mdp) -> Result<PymdptoolboxArrays> {
    let (na, ns) = (mdp.n_actions(), mdp.n_states());
    let len = na
        .checked_mul(ns)
        .and_then(|x| x.checked_mul(ns))
        .ok_or(MdpError::BadParameter {
            name: "pymdptoolbox export",
            value: format!("A = {na}, S = {ns}"),
            expected: "A * S * S that fits in memory".into(),
        })?;
    let mut p = vec![0.0; len];
    let mut r = vec![0.0; len];
    let mut r_expected = vec![0.0; ns * na];
    for s in 0..ns {
        if mdp.is_terminal(s) {
            for a in 0..na {
                p[(a * ns + s) * ns + s] = 1.0;
            }
            continue;
        }
        for a in 0..na {
            let row = mdp.row(s, a).ok_or_else(|| MdpError::BadParameter {
                name: "pymdptoolbox export",
                value: format!("state {s} does not offer action {a}"),
                expected: "every action available in every non-terminal state (pymdptoolbox has no per-state \
                           action sets)"
                    .into(),
            })?;
            let base = (a * ns + s) * ns;
            for (s2, prob, rew) in mdp.successors(row) {
                let (p0, i) = (p[base + s2], base + s2);
                let p1 = p0 + prob;
                // As the dense storage merges: p0 == 0 keeps the reward exactly.
                r[i] = if p1 > 0.0 && p0 != 0.0 {
                    (r[i] * p0 + rew * prob) / p1
                } else {
                    rew
                };
                p[i] = p1;
            }
            r_expected[s * na + a] = mdp.expected_reward(row);
        }
    }
    Ok(PymdptoolboxArrays {
        n_actions: na,
        n_states: ns,
        p,
        r,
        r_expected,
    })
}

/// Writes a model as two `.npy` files for pymdptoolbox: P (A, S, S) and R (S, A) (the
/// expected rewards, which is all pymdptoolbox uses), e.g. for
/// `mdptoolbox.mdp.ValueIteration(np.load(p), np.load(r), gamma)`.
pub fn write_pymdptoolbox_npy(
    mdp: &Mdp,
    p_path: impl AsRef<Path>,
    r_path: impl AsRef<Path>,
) -> Result<()> {
    let arr = to_pymdptoolbox(mdp)?;
    write_npy(p_path, &[arr.n_actions, arr.n_states, arr.n_states], &arr.p)?;
    write_npy(r_path, &[arr.n_states, arr.n_actions], &arr.r_expected)
}

/// The model of a pymdptoolbox P `.npy` file (A, S, S) and R `.npy` file ((S,), (S, A) or
/// (A, S, S)).
pub fn read_pymdptoolbox_npy(
    p_path: impl AsRef<Path>,
    r_path: impl AsRef<Path>,
    gamma: f64,
) -> Result<Mdp> {
    let (p_path, r_path) = (p_path.as_ref(), r_path.as_ref());
    let p = read_npy(p_path)?;
    let r = read_npy(r_path)?;
    from_pymdptoolbox_arrays(
        &p.shape,
        &p.data,
        &r.shape,
        &r.data,
        gamma,
        &p_path.display().to_string(),
    )
}

fn from_pymdptoolbox_arrays(
    p_shape: &[usize],
    p: &[f64],
    r_shape: &[usize],
    r: &[f64],
    gamma: f64,
    origin: &str,
) -> Result<Mdp> {
    let [na, ns, ns2] = p_shape else {
        return Err(MdpError::ShapeMismatch {
            what: format!("{origin}: pymdptoolbox transitions P"),
            expected: "3 dimensions (A, S, S)".into(),
            found: format!("{p_shape:?}"),
        });
    };
    if ns != ns2 {
        return Err(MdpError::ShapeMismatch {
            what: format!("{origin}: pymdptoolbox transitions P"),
            expected: format!("(A, S, S) with equal last two dimensions, e.g. [{na}, {ns}, {ns}]"),
            found: format!("{p_shape:?}"),
        });
    }
    let reward = RewardArray::from_shape(r_shape, r, *na, *ns)?;
    from_pymdptoolbox(p, *na, *ns, reward, gamma)
}

/// The model of a JSON object `{"transitions": P, "reward": R, "discount": γ}` with P and R
/// as nested arrays in pymdptoolbox's shapes (`"P"`, `"R"` and `"gamma"` are accepted too).
pub fn pymdptoolbox_from_json_str(text: &str, origin: &str) -> Result<Mdp> {
    let v: Value = serde_json::from_str(text).map_err(|e| npy_err(origin, e.to_string()))?;
    let obj = v.as_object().ok_or_else(|| {
        npy_err(
            origin,
            "expected a JSON object {\"transitions\": .., \"reward\": .., \"discount\": ..}".into(),
        )
    })?;
    let (mut p, mut r, mut g) = (None, None, None);
    for (k, val) in obj {
        match k.as_str() {
            "transitions" | "P" if p.is_none() => p = Some((k.as_str(), val)),
            "reward" | "R" if r.is_none() => r = Some((k.as_str(), val)),
            "discount" | "gamma" if g.is_none() => g = Some(val),
            "transitions" | "P" | "reward" | "R" | "discount" | "gamma" => {
                return Err(npy_err(
                    origin,
                    format!("`{k}` is given twice (under two of its names)"),
                ));
            }
            other => {
                return Err(npy_err(
                    origin,
                    format!(
                        "unknown field `{other}` (expected transitions/P, reward/R, discount/gamma)"
                    ),
                ));
            }
        }
    }
    let (pk, p) =
        p.ok_or_else(|| npy_err(origin, "missing field `transitions` (or `P`)".into()))?;
    let (rk, r) = r.ok_or_else(|| npy_err(origin, "missing field `reward` (or `R`)".into()))?;
    let g = g.ok_or_else(|| npy_err(origin, "missing field `discount` (or `gamma`)".into()))?;
    let gamma = g
        .as_f64()
        .ok_or_else(|| npy_err(origin, format!("`discount` must be a number, found {g}")))?;
    let (p_shape, p_data) = nested_array(p, pk).map_err(|m| npy_err(origin, m))?;
    let (r_shape, r_data) = nested_array(r, rk).map_err(|m| npy_err(origin, m))?;
    from_pymdptoolbox_arrays(&p_shape, &p_data, &r_shape, &r_data, gamma, origin)
}

/// Reads [`pymdptoolbox_from_json_str`]'s layout from a file.
pub fn read_pymdptoolbox_json(path: impl AsRef<Path>) -> Result<Mdp> {
    let path = path.as_ref();
    pymdptoolbox_from_json_str(&read_text(path)?, &path.display().to_string())
}

/// The shape and C-order elements of a rectangular nested JSON array of numbers.
fn nested_array(v: &Value, name: &str) -> std::result::Result<(Vec<usize>, Vec<f64>), String> {
    let mut shape = Vec::new();
    let mut cur = v;
    while let Value::Array(items) = cur {
        shape.push(items.len());
        match items.first() {
            Some(first) => cur = first,
            None => break,
        }
    }
    let mut data = Vec::new();
    fn walk(
        v: &Value,
        shape: &[usize],
        path: &mut String,
        data: &mut Vec<f64>,
    ) -> std::result::Result<(), String> {
        match (shape.first(), v) {
            (None, Value::Number(n)) => {
                data.push(
                    n.as_f64()
                        .ok_or_else(|| format!("{path}: {n} is not a float"))?,
                );
                Ok(())
            }
            (None, other) => Err(format!("{path}: expected a number, found {other}")),
            (Some(&len), Value::Array(items)) if items.len() == len => {
                for (i, item) in items.iter().enumerate() {
                    let keep = path.len();
                    path.push_str(&format!("[{i}]"));
                    walk(item, &shape[1..], path, data)?;
                    path.truncate(keep);
                }
                Ok(())
            }
            (Some(&len), Value::Array(items)) => Err(format!(
                "{path}: expected {len} elements (the array is not rectangular), found {}",
                items.len()
            )),
            (Some(&len), other) => Err(format!(
                "{path}: expected an array of {len} elements, found {other}"
            )),
        }
    }
    let mut path = name.to_string();
    walk(v, &shape, &mut path, &mut data)?;
    Ok((shape, data))
}

// ---------------------------------------------------------------------------------------------
// Gymnasium toy-text
// ---------------------------------------------------------------------------------------------

/// One entry of a Gymnasium `P[s][a]` list: `(prob, next_state, reward, terminated)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GymTransition {
    /// The probability of this entry.
    pub prob: f64,
    /// The next state.
    pub next: usize,
    /// The reward.
    pub reward: f64,
    /// Whether the episode ends with this transition.
    pub terminated: bool,
}

/// A Gymnasium toy-text transition table, with what an export may carry beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct GymnasiumTable {
    /// `p[s][a]`: the entries of each state and action.
    pub p: Vec<Vec<Vec<GymTransition>>>,
    /// The environment's `initial_state_distrib`, when known.
    pub initial_state_distrib: Option<Vec<f64>>,
    /// Action names, in action order.
    pub action_names: Option<Vec<String>>,
    /// The Gymnasium id, e.g. `"FrozenLake-v1"`.
    pub env_id: Option<String>,
}

/// A model imported from a Gymnasium table, with the map from the table's states.
#[derive(Clone, Debug, PartialEq)]
pub struct GymnasiumImport {
    /// The model: the table's S states first, then one terminal copy per split state.
    pub mdp: Mdp,
    /// The number of states of the table.
    pub n_source_states: usize,
    /// `terminal_copies[k]` is the table state whose terminal copy is state
    /// `n_source_states + k`.
    pub terminal_copies: Vec<usize>,
}

impl GymnasiumImport {
    /// The model state a table entry `(_, next, _, terminated)` leads to.
    pub fn target(&self, next: usize, terminated: bool) -> usize {
        if terminated {
            if let Some(k) = self.terminal_copies.iter().position(|&c| c == next) {
                return self.n_source_states + k;
            }
        }
        next
    }
}

fn gym_err(origin: &str, message: String) -> MdpError {
    MdpError::Parse {
        path: origin.to_string(),
        message,
    }
}

/// The items of a JSON object keyed "0".."n-1" (as `json.dump` writes a dict with int keys)
/// or of an array, in index order.
fn indexed<'v>(v: &'v Value, path: &str) -> std::result::Result<Vec<&'v Value>, String> {
    match v {
        Value::Array(items) => Ok(items.iter().collect()),
        Value::Object(map) => {
            let mut out: Vec<Option<&Value>> = vec![None; map.len()];
            for (k, item) in map {
                let i: usize = k
                    .parse()
                    .map_err(|_| format!("{path}: key {k:?} is not an index 0..{}", map.len()))?;
                if i >= map.len() {
                    return Err(format!(
                        "{path}: key {k:?} is out of range (expected keys \"0\"..\"{}\")",
                        map.len() - 1
                    ));
                }
                if out[i].is_some() {
                    return Err(format!(
                        "{path}: index {i} is given twice (keys {k:?} and another spelling)"
                    ));
                }
                out[i] = Some(item);
            }
            Ok(out.into_iter().flatten().collect())
        }
        other => Err(format!(
            "{path}: expected an object keyed by index or an array, found {}",
            kind(other)
        )),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Parses `json.dump(env.unwrapped.P)` (a bare `P` object), or the export of
/// `scripts/export_gymnasium_toytext.py`: `{"P": .., "initial_state_distrib": [..],
/// "action_names": [..], "env_id": .., "kwargs": {..}, "gymnasium_version": ..}`.
pub fn parse_gymnasium_json(text: &str, origin: &str) -> Result<GymnasiumTable> {
    let v: Value = serde_json::from_str(text).map_err(|e| gym_err(origin, e.to_string()))?;
    let mut table = GymnasiumTable {
        p: Vec::new(),
        initial_state_distrib: None,
        action_names: None,
        env_id: None,
    };
    let p = match &v {
        Value::Object(map) if map.contains_key("P") => {
            for (k, val) in map {
                match k.as_str() {
                    "P" | "kwargs" | "gymnasium_version" => {}
                    "env_id" => {
                        table.env_id = Some(
                            val.as_str()
                                .ok_or_else(|| gym_err(origin, "`env_id` must be a string".into()))?
                                .to_string(),
                        );
                    }
                    "initial_state_distrib" => {
                        let (shape, d) = nested_array(val, k).map_err(|m| gym_err(origin, m))?;
                        if shape.len() != 1 {
                            return Err(gym_err(
                                origin,
                                format!(
                                    "`initial_state_distrib` must be a list, found shape {shape:?}"
                                ),
                            ));
                        }
                        table.initial_state_distrib = Some(d);
                    }
                    "action_names" => {
                        let names = val
                            .as_array()
                            .and_then(|a| {
                                a.iter()
                                    .map(|n| n.as_str().map(str::to_string))
                                    .collect::<Option<Vec<_>>>()
                            })
                            .ok_or_else(|| {
                                gym_err(origin, "`action_names` must be a list of strings".into())
                            })?;
                        table.action_names = Some(names);
                    }
                    other => {
                        return Err(gym_err(
                            origin,
                            format!(
                                "unknown field `{other}` (expected P, initial_state_distrib, action_names, env_id, \
                                 kwargs, gymnasium_version)"
                            ),
                        ));
                    }
                }
            }
            &map["P"]
        }
        other => other,
    };
    let states = indexed(p, "P").map_err(|m| gym_err(origin, m))?;
    for (s, acts) in states.iter().enumerate() {
        let path = format!("P[{s}]");
        let acts = indexed(acts, &path).map_err(|m| gym_err(origin, m))?;
        let mut row = Vec::with_capacity(acts.len());
        for (a, list) in acts.iter().enumerate() {
            let path = format!("P[{s}][{a}]");
            let list = list.as_array().ok_or_else(|| {
                gym_err(
                    origin,
                    format!("{path}: expected a list of entries, found {}", kind(list)),
                )
            })?;
            let mut entries = Vec::with_capacity(list.len());
            for (i, e) in list.iter().enumerate() {
                let bad = || {
                    gym_err(
                        origin,
                        format!(
                            "{path}[{i}]: expected [prob, next_state, reward, terminated] (number, integer >= 0, number, boolean), found {e}"
                        ),
                    )
                };
                let t = e.as_array().filter(|t| t.len() == 4).ok_or_else(bad)?;
                entries.push(GymTransition {
                    prob: t[0].as_f64().ok_or_else(bad)?,
                    next: t[1]
                        .as_u64()
                        .and_then(|n| usize::try_from(n).ok())
                        .ok_or_else(bad)?,
                    reward: t[2].as_f64().ok_or_else(bad)?,
                    terminated: t[3].as_bool().ok_or_else(bad)?,
                });
            }
            row.push(entries);
        }
        table.p.push(row);
    }
    Ok(table)
}

/// Reads a Gymnasium table file (see [`parse_gymnasium_json`]) and imports it.
pub fn read_gymnasium(path: impl AsRef<Path>, gamma: f64) -> Result<GymnasiumImport> {
    let path = path.as_ref();
    let text = read_text(path)?;
    from_gymnasium(
        &parse_gymnasium_json(&text, &path.display().to_string())?,
        gamma,
    )
}

/// The model of a Gymnasium table, with `terminated` mapped onto terminal states as the
/// module docs describe. Without `initial_state_distrib` episodes start uniformly over the
/// non-terminal states.
pub fn from_gymnasium(table: &GymnasiumTable, gamma: f64) -> Result<GymnasiumImport> {
    // An empty table (no states, or no actions) is the builder's NoStates or NoActions.
    let ns = table.p.len();
    let na = table.p.iter().map(Vec::len).max().unwrap_or(0);
    for (s, acts) in table.p.iter().enumerate() {
        for (a, list) in acts.iter().enumerate() {
            for (i, e) in list.iter().enumerate() {
                if e.next >= ns {
                    return Err(MdpError::InFile {
                        path: table
                            .env_id
                            .clone()
                            .unwrap_or_else(|| "<gymnasium table>".into()),
                        location: format!("P[{s}][{a}][{i}]"),
                        error: Box::new(MdpError::StateOutOfRange {
                            what: "next_state",
                            state: e.next,
                            n_states: ns,
                        }),
                    });
                }
            }
        }
    }
    let start = match &table.initial_state_distrib {
        Some(d) if d.len() != ns => {
            return Err(MdpError::ShapeMismatch {
                what: "Gymnasium initial_state_distrib".into(),
                expected: format!("{ns} probabilities (one per state of P)"),
                found: d.len().to_string(),
            });
        }
        Some(d) => Some(d.clone()),
        None => None,
    };
    let has_start = |s: usize| start.as_ref().is_some_and(|d| d[s] > 0.0);

    // Classify: `dead[s]` = made terminal (entered only by terminated entries, no start mass);
    // repeated because entries out of dead states do not count as ways in.
    let mut dead = vec![false; ns];
    loop {
        let mut in_term = vec![false; ns];
        let mut in_cont = vec![false; ns];
        for (s, acts) in table.p.iter().enumerate() {
            if dead[s] {
                continue;
            }
            for e in acts.iter().flatten() {
                if e.terminated {
                    in_term[e.next] = true;
                } else {
                    in_cont[e.next] = true;
                }
            }
        }
        let mut changed = false;
        for s in 0..ns {
            if !dead[s] && in_term[s] && !in_cont[s] && !has_start(s) {
                dead[s] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    // Split the live states that terminated entries (from live states) enter.
    let mut copy_of = vec![None; ns];
    let mut terminal_copies = Vec::new();
    for (s, acts) in table.p.iter().enumerate() {
        if dead[s] {
            continue;
        }
        for e in acts.iter().flatten() {
            if e.terminated && !dead[e.next] && copy_of[e.next].is_none() {
                copy_of[e.next] = Some(ns + terminal_copies.len());
                terminal_copies.push(e.next);
            }
        }
    }
    // Copies in increasing order of their source state, so the numbering is canonical.
    terminal_copies.sort_unstable();
    for (k, &c) in terminal_copies.iter().enumerate() {
        copy_of[c] = Some(ns + k);
    }
    let total = ns + terminal_copies.len();
    let mut b = MdpBuilder::new(total, na);
    b.gamma(gamma);
    b.reserve(table.p.iter().flatten().map(Vec::len).sum());
    for s in 0..ns {
        if dead[s] {
            b.terminal(s);
        }
    }
    for s in ns..total {
        b.terminal(s);
    }
    for (s, acts) in table.p.iter().enumerate() {
        if dead[s] {
            continue;
        }
        for (a, list) in acts.iter().enumerate() {
            b.action(s, a);
            for e in list {
                let to = match (e.terminated, copy_of[e.next]) {
                    (true, Some(c)) => c,
                    _ => e.next,
                };
                b.transition(s, a, to, e.prob, e.reward);
            }
        }
    }
    if let Some(mut d) = start {
        d.resize(total, 0.0);
        b.start(d);
    }
    let mut mdp = b.build()?;
    let labels = (0..ns)
        .map(|s| s.to_string())
        .chain(terminal_copies.iter().map(|s| format!("{s}:terminal")))
        .collect();
    mdp = mdp.with_state_labels(labels)?;
    if let Some(names) = &table.action_names {
        mdp = mdp.with_action_labels(names.clone())?;
    }
    Ok(GymnasiumImport {
        mdp,
        n_source_states: ns,
        terminal_copies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_parses_numpy_spellings() {
        let h = parse_npy_header(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }          \n",
        )
        .unwrap();
        assert_eq!(
            (h.descr.as_str(), h.fortran_order, h.shape),
            ("<f8", false, vec![3, 4])
        );
        let h = parse_npy_header("{'shape': (5,), 'fortran_order': True, 'descr': '<f4'}").unwrap();
        assert_eq!(
            (h.descr.as_str(), h.fortran_order, h.shape),
            ("<f4", true, vec![5])
        );
        assert_eq!(
            parse_npy_header("{'descr': '<f8', 'fortran_order': False, 'shape': ()}")
                .unwrap()
                .shape,
            Vec::<usize>::new()
        );
        assert!(parse_npy_header("{'descr': '<f8', 'shape': (3,)}").is_err());
        assert!(
            parse_npy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (-1,)}").is_err()
        );
        assert!(
            parse_npy_header("{'descr': '<f8', 'fortran_order': False, 'shape': (1,), 'x': 1}")
                .is_err()
        );
    }

    #[test]
    fn npy_bytes_are_aligned_and_read_back() {
        let data: Vec<f64> = (0..6).map(|i| i as f64 * 0.1).collect();
        let bytes = npy_bytes(&[2, 3], &data).unwrap();
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(bytes[10 + hlen - 1], b'\n');
        let a = parse_npy(&bytes, "x").unwrap();
        assert_eq!(
            (a.shape, a.data, a.dtype),
            (vec![2, 3], data, NpyDtype::F64)
        );
        assert!(matches!(
            npy_bytes(&[2, 2], &[1.0]),
            Err(MdpError::ShapeMismatch { .. })
        ));
    }

    #[test]
    fn nested_arrays_must_be_rectangular() {
        let v: Value = serde_json::from_str("[[1, 2], [3, 4], [5, 6]]").unwrap();
        assert_eq!(
            nested_array(&v, "R").unwrap(),
            (vec![3, 2], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
        );
        let v: Value = serde_json::from_str("[[1, 2], [3]]").unwrap();
        let e = nested_array(&v, "R").unwrap_err();
        assert!(e.contains("R[1]") && e.contains("expected 2"), "{e}");
        let v: Value = serde_json::from_str("[[1, \"x\"]]").unwrap();
        assert!(nested_array(&v, "R").unwrap_err().contains("R[0][1]"));
    }

    /// A small pymdptoolbox model: P (2, 3, 3) dense with zeros, and the three reward layouts.
    fn toolbox_arrays() -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let p = vec![
            0.5, 0.5, 0.0, /**/ 0.0, 0.25, 0.75, /**/ 1.0, 0.0, 0.0, //
            0.0, 0.0, 1.0, /**/ 0.1, 0.2, 0.7, /**/ 0.0, 0.5, 0.5,
        ];
        let r3: Vec<f64> = (0..18).map(|i| (i as f64) * 0.5 - 3.0).collect();
        let r2 = vec![1.0, -2.0, 0.5, 0.25, 3.0, -1.0];
        let r1 = vec![1.0, 2.0, -3.0];
        (p, r1, r2, r3)
    }

    /// `dense` (A, S, S) as A CSR matrices, each row's entries reversed and, in row 0 of
    /// every matrix, the first non-zero split in two halves and an explicit zero added.
    fn to_csr(dense: &[f64], na: usize, ns: usize) -> Vec<(Vec<i64>, Vec<i64>, Vec<f64>)> {
        (0..na)
            .map(|a| {
                let (mut indptr, mut indices, mut data) = (vec![0i64], Vec::new(), Vec::new());
                for s in 0..ns {
                    let mut row: Vec<(i64, f64)> = (0..ns)
                        .filter(|&j| dense[(a * ns + s) * ns + j] != 0.0)
                        .map(|j| (j as i64, dense[(a * ns + s) * ns + j]))
                        .collect();
                    row.reverse();
                    if s == 0 {
                        let (j, x) = row.remove(0);
                        row.extend([(j, x / 2.0), ((j + 1) % ns as i64, 0.0), (j, x / 2.0)]);
                    }
                    for (j, x) in row {
                        indices.push(j);
                        data.push(x);
                    }
                    indptr.push(indices.len() as i64);
                }
                (indptr, indices, data)
            })
            .collect()
    }

    fn views(m: &[(Vec<i64>, Vec<i64>, Vec<f64>)], ns: usize) -> Vec<CsrArrays<'_, i64>> {
        m.iter()
            .map(|(indptr, indices, data)| CsrArrays {
                shape: (ns, ns),
                indptr,
                indices,
                data,
            })
            .collect()
    }

    /// A random (A, S, S) model as A CSR matrices over several import chunks: `k` entries a
    /// row, columns unsorted and sometimes repeated, an explicit zero in every 7th row.
    fn random_csr_mats(ns: usize, na: usize, k: usize) -> Vec<(Vec<i64>, Vec<i64>, Vec<f64>)> {
        let mut rng = rlforge_core::Rng::seed_from_u64(3);
        (0..na)
            .map(|_| {
                let (mut indptr, mut indices, mut data) = (vec![0i64], Vec::new(), Vec::new());
                for s in 0..ns {
                    let w: Vec<f64> = (0..k).map(|_| rng.uniform() + 0.01).collect();
                    let total: f64 = w.iter().sum();
                    for x in w {
                        indices.push(rng.index(ns) as i64);
                        data.push(x / total);
                    }
                    if s % 7 == 0 {
                        indices.push(rng.index(ns) as i64);
                        data.push(0.0);
                    }
                    indptr.push(indices.len() as i64);
                }
                (indptr, indices, data)
            })
            .collect()
    }

    #[test]
    fn direct_path_on_threads_is_from_csr_of_the_interleaved_rows() {
        let (ns, na, k) = (2 * IMPORT_CHUNK_STATES + 300, 2, 3);
        let mats = random_csr_mats(ns, na, k);
        let pv = views(&mats, ns);
        let r2: Vec<f64> = (0..ns * na).map(|i| (i % 13) as f64 * 0.25 - 1.0).collect();
        // Rewards r(s, a, s') as CSR matrices with P's structure.
        let rmats: Vec<_> = mats
            .iter()
            .map(|(ip, ix, d)| {
                (
                    ip.clone(),
                    ix.clone(),
                    d.iter().map(|x| x * 3.0 - 0.5).collect(),
                )
            })
            .collect();
        let rv = views(&rmats, ns);
        // Ground truth: the state-major CSR model written out here, through `Mdp::from_csr`.
        let mut csr = crate::model::CsrModel {
            n_states: ns,
            n_actions: na,
            row_ptr: vec![0],
            next: Vec::new(),
            prob: Vec::new(),
            reward: crate::model::CsrRewards::PerRow(r2.clone()),
            gamma: 0.9,
            tolerance: PROB_TOLERANCE,
            storage: Storage::Sparse,
        };
        for s in 0..ns {
            for (ip, ix, d) in &mats {
                for e in ip[s] as usize..ip[s + 1] as usize {
                    if d[e] != 0.0 {
                        csr.next.push(ix[e] as u32);
                        csr.prob.push(d[e]);
                    }
                }
                csr.row_ptr.push(csr.next.len());
            }
        }
        let expected = Mdp::from_csr(csr).unwrap();
        for threads in [1, 2, 3] {
            let got = from_pymdptoolbox_arrays_direct_threads(
                PArrays::Csr(&pv),
                RArrays::PerStateAction(&r2),
                0.9,
                Storage::Sparse,
                threads,
            )
            .unwrap();
            assert_eq!(got, expected, "threads = {threads}");
            let per_entry = |t| {
                from_pymdptoolbox_arrays_direct_threads(
                    PArrays::Csr(&pv),
                    RArrays::PerTransitionCsr(&rv),
                    0.9,
                    Storage::Sparse,
                    t,
                )
                .unwrap()
            };
            assert_eq!(per_entry(threads), per_entry(1), "threads = {threads}");
        }
        // Two bad rows in different chunks: every thread count reports the first.
        let mut bad = mats.clone();
        let second = bad[1].0[ns - 5] as usize; // state ns - 5, action 1: a negative entry
        bad[1].2[second] = -0.5;
        let first = bad[0].0[IMPORT_CHUNK_STATES + 17] as usize; // a row summing to < 1
        bad[0].2[first] *= 0.5;
        let bv = views(&bad, ns);
        for threads in [1, 2, 3] {
            let e = from_pymdptoolbox_arrays_direct_threads(
                PArrays::Csr(&bv),
                RArrays::PerStateAction(&r2),
                0.9,
                Storage::Sparse,
                threads,
            )
            .unwrap_err()
            .to_string();
            let state = IMPORT_CHUNK_STATES + 17;
            assert!(
                e.contains(&format!("state {state}, action 0")),
                "{threads}: {e}"
            );
        }
        assert!(
            from_pymdptoolbox_arrays_direct_threads(
                PArrays::Csr(&pv),
                RArrays::PerStateAction(&r2),
                0.9,
                Storage::Sparse,
                crate::solve::MAX_THREADS + 1,
            )
            .is_err()
        );
    }

    #[test]
    fn direct_dense_path_builds_the_builders_model_for_every_reward_layout() {
        let (p, r1, r2, r3) = toolbox_arrays();
        let dense: PArrays<'_, i64> = PArrays::Dense {
            data: &p,
            n_actions: 2,
            n_states: 3,
        };
        for (direct, via_builder) in [
            (RArrays::PerState(&r1), RewardArray::PerState(&r1)),
            (
                RArrays::PerStateAction(&r2),
                RewardArray::PerStateAction(&r2),
            ),
            (RArrays::PerTransition(&r3), RewardArray::PerTransition(&r3)),
        ] {
            let got = from_pymdptoolbox_arrays_direct(dense, direct, 0.9, Storage::Auto).unwrap();
            let expected = from_pymdptoolbox(&p, 2, 3, via_builder, 0.9).unwrap();
            assert_eq!(got, expected, "{direct:?}");
        }
    }

    #[test]
    fn direct_csr_path_reads_scipy_layouts_as_the_dense_arrays() {
        let (p, _, r2, r3) = toolbox_arrays();
        let pm = to_csr(&p, 2, 3);
        let pv = views(&pm, 3);
        let got = from_pymdptoolbox_arrays_direct(
            PArrays::Csr(&pv),
            RArrays::<i64>::PerStateAction(&r2),
            0.9,
            Storage::Sparse,
        )
        .unwrap();
        let expected = from_pymdptoolbox(&p, 2, 3, RewardArray::PerStateAction(&r2), 0.9)
            .unwrap()
            .to_storage(Storage::Sparse)
            .unwrap();
        // The split first entry of row 0 is two entries; everything else is the same.
        for row in 0..6 {
            let mut a = got.successors(row);
            let mut merged: Vec<(usize, f64, f64)> = Vec::new();
            a.sort_by_key(|t| t.0);
            for (j, x, r) in a {
                match merged.last_mut() {
                    Some(last) if last.0 == j => last.1 += x,
                    _ => merged.push((j, x, r)),
                }
            }
            assert_eq!(merged, expected.successors(row), "row {row}");
            assert_eq!(got.expected_reward(row), expected.expected_reward(row));
        }
        // Sparse rewards are looked up at P's entries (R's rows unsorted, as P's).
        let rm = to_csr(&r3, 2, 3);
        let rv = views(&rm, 3);
        let dense_r = from_pymdptoolbox_arrays_direct(
            PArrays::Csr(&pv),
            RArrays::PerTransition(&r3),
            0.9,
            Storage::Sparse,
        )
        .unwrap();
        let sparse_r = from_pymdptoolbox_arrays_direct(
            PArrays::Csr(&pv),
            RArrays::PerTransitionCsr(&rv),
            0.9,
            Storage::Sparse,
        )
        .unwrap();
        // R's split entry sums back to the dense value (x/2 + x/2 = x exactly).
        assert_eq!(sparse_r, dense_r);
        for row in 0..6 {
            let (s, a) = (row / 2, row % 2);
            let er: f64 = (0..3)
                .map(|j| p[(a * 3 + s) * 3 + j] * r3[(a * 3 + s) * 3 + j])
                .sum();
            assert!((dense_r.expected_reward(row) - er).abs() < 1e-15);
        }
    }

    #[test]
    fn direct_path_names_the_array_of_each_problem() {
        let (p, _, r2, _) = toolbox_arrays();
        let err = |pm: &[(Vec<i64>, Vec<i64>, Vec<f64>)], r: &[f64]| {
            let pv = views(pm, 3);
            from_pymdptoolbox_arrays_direct(
                PArrays::Csr(&pv),
                RArrays::PerStateAction(r),
                0.9,
                Storage::Sparse,
            )
            .unwrap_err()
            .to_string()
        };
        let good = to_csr(&p, 2, 3);
        let mut m = good.clone();
        m[1].0[2] = 1;
        assert!(
            err(&m, &r2).starts_with("P[1].indptr[2]: row pointer = 1 is invalid"),
            "{}",
            err(&m, &r2)
        );
        let mut m = good.clone();
        m[0].1[3] = 3;
        assert!(err(&m, &r2).starts_with(
            "P[0].indices[3]: column index = 3 is invalid (expected a state in 0..3)"
        ));
        let mut m = good.clone();
        m[0].1[3] = -1;
        assert!(err(&m, &r2).starts_with("P[0].indices[3]: column index = -1"));
        let mut m = good.clone();
        m[1].2[0] = 0.25;
        let e = err(&m, &r2);
        assert!(
            e.starts_with("P: probabilities of state 0, action 1 sum to 0.75"),
            "{e}"
        );
        let mut m = good.clone();
        m[1].2[0] = -1.0;
        assert!(err(&m, &r2).starts_with("P: P(s'=2 | s=0, a=1) = -1 is negative"));
        let mut r = r2.clone();
        r[3] = f64::NAN;
        assert!(
            err(&good, &r).starts_with("R: reward r(s,a) is NaN at s=1, a=1"),
            "{}",
            err(&good, &r)
        );
        assert!(err(&good, &r2[..5]).starts_with("R: rewards (S, A) = (3, 2): shape mismatch"));
        let pv = views(&good, 3);
        let bad_shape = [
            pv[0],
            CsrArrays {
                shape: (3, 4),
                ..pv[1]
            },
        ];
        let e = from_pymdptoolbox_arrays_direct(
            PArrays::Csr(&bad_shape),
            RArrays::PerStateAction(&r2),
            0.9,
            Storage::Sparse,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("P[1]: matrix: shape mismatch (expected (3, 3)"),
            "{e}"
        );
        let e = from_pymdptoolbox_arrays_direct(
            PArrays::Csr(&pv),
            RArrays::PerStateAction(&r2),
            1.5,
            Storage::Sparse,
        )
        .unwrap_err();
        assert_eq!(e, MdpError::Gamma { value: 1.5 });
        let short: PArrays<'_, i64> = PArrays::Dense {
            data: &p[..17],
            n_actions: 2,
            n_states: 3,
        };
        let e = from_pymdptoolbox_arrays_direct(
            short,
            RArrays::PerStateAction(&r2),
            0.9,
            Storage::Sparse,
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("P: transitions: shape mismatch"),
            "{e}"
        );
    }
}
