//! Weight initialisation: orthogonal (as `torch.nn.init.orthogonal_`, which SB3 and CleanRL
//! use for policy-gradient agents) and PyTorch's default `nn.Linear` uniform.
//!
//! Orthogonal init of a `[rows, cols]` weight: draw a Gaussian `[rows, cols]` matrix
//! (row-major, from [`Rng::normal`]), transpose it if `rows < cols` so it is tall, take its
//! thin QR by Householder reflections (in f64), multiply each column of `Q` by the sign of
//! `diag(R)` (as torch does, which makes the factorisation unique: `R` gets a positive
//! diagonal), transpose back, and scale by `gain`. The result has orthonormal rows
//! (`W Wᵀ = gain² I`) when `rows <= cols`, orthonormal columns (`Wᵀ W = gain² I`) otherwise.

use rlforge_core::Rng;

/// The gain SB3/CleanRL use for hidden layers, `sqrt(2)`.
pub const HIDDEN_GAIN: f64 = std::f64::consts::SQRT_2;
/// The gain SB3/CleanRL use for the policy (actor) output layer.
pub const POLICY_GAIN: f64 = 0.01;
/// The gain SB3/CleanRL use for the value (critic) output layer.
pub const VALUE_GAIN: f64 = 1.0;

/// Fills `w` (row-major `[rows, cols]`) with a scaled random orthogonal matrix; see the
/// module docs. `w.len()` must be `rows * cols`; an empty matrix is left as is.
pub fn orthogonal(w: &mut [f32], rows: usize, cols: usize, gain: f64, rng: &mut Rng) {
    debug_assert_eq!(w.len(), rows * cols);
    if rows == 0 || cols == 0 {
        return;
    }
    let g: Vec<f64> = (0..rows * cols).map(|_| rng.normal()).collect();
    let q = orthogonal_from_gaussian(&g, rows, cols);
    for (dst, &v) in w.iter_mut().zip(&q) {
        *dst = (v * gain) as f32;
    }
}

/// The orthogonal factor torch's `orthogonal_` derives from the Gaussian matrix `g`
/// (row-major `[rows, cols]`), unscaled, row-major `[rows, cols]`.
pub(crate) fn orthogonal_from_gaussian(g: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    // Tall matrix M [m, n], m >= n: M = G if rows >= cols, else Gᵀ.
    let transpose = rows < cols;
    let (m, n) = if transpose {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let mut a = vec![0.0f64; m * n];
    for r in 0..rows {
        for c in 0..cols {
            let v = g[r * cols + c];
            if transpose {
                a[c * n + r] = v;
            } else {
                a[r * n + c] = v;
            }
        }
    }
    let q = thin_q_positive_r(&mut a, m, n);
    if !transpose {
        return q;
    }
    let mut out = vec![0.0f64; rows * cols];
    for i in 0..m {
        for j in 0..n {
            out[j * cols + i] = q[i * n + j];
        }
    }
    out
}

/// Thin QR of the tall row-major `a` `[m, n]` (m >= n) by Householder reflections; returns the
/// `[m, n]` factor `Q` normalised so that `R` has a non-negative diagonal (`a` is overwritten).
fn thin_q_positive_r(a: &mut [f64], m: usize, n: usize) -> Vec<f64> {
    let mut vs: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut diag_r = vec![0.0f64; n];
    for j in 0..n {
        let norm = (j..m)
            .map(|i| a[i * n + j] * a[i * n + j])
            .sum::<f64>()
            .sqrt();
        let x0 = a[j * n + j];
        // Reflect x onto alpha e1 with alpha of the opposite sign to x0 (no cancellation).
        let alpha = if x0 >= 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (j..m).map(|i| a[i * n + j]).collect();
        v[0] -= alpha;
        let vnorm2: f64 = v.iter().map(|x| x * x).sum();
        diag_r[j] = alpha;
        if vnorm2 > 0.0 {
            // A[j.., j..] -= 2 v (vᵀ A[j.., j..]) / (vᵀ v)
            for c in j..n {
                let dot: f64 = (j..m).map(|i| v[i - j] * a[i * n + c]).sum();
                let f = 2.0 * dot / vnorm2;
                for i in j..m {
                    a[i * n + c] -= f * v[i - j];
                }
            }
            let s = vnorm2.sqrt();
            v.iter_mut().for_each(|x| *x /= s);
        } else {
            // Column already zero below and on the diagonal: identity reflection.
            v.iter_mut().for_each(|x| *x = 0.0);
        }
        vs.push(v);
    }
    // Q = H_0 H_1 ... H_{n-1} [I_n; 0], applied right to left.
    let mut q = vec![0.0f64; m * n];
    for j in 0..n {
        q[j * n + j] = 1.0;
    }
    for j in (0..n).rev() {
        let v = &vs[j];
        for c in 0..n {
            let dot: f64 = (j..m).map(|i| v[i - j] * q[i * n + c]).sum();
            for i in j..m {
                q[i * n + c] -= 2.0 * dot * v[i - j];
            }
        }
    }
    // torch: q *= sign(diag(r)) column-wise (sign(0) taken as +1 here; a zero pivot has
    // probability zero for a Gaussian matrix).
    for c in 0..n {
        if diag_r[c] < 0.0 {
            for i in 0..m {
                q[i * n + c] = -q[i * n + c];
            }
        }
    }
    q
}

/// PyTorch's default `nn.Linear` init: weight and bias uniform on `±1/sqrt(fan_in)`
/// (kaiming-uniform with `a = sqrt(5)`), drawn weight first (row-major) then bias.
pub fn torch_default_linear(w: &mut [f32], b: &mut [f32], fan_in: usize, rng: &mut Rng) {
    let bound = if fan_in > 0 {
        1.0 / (fan_in as f64).sqrt()
    } else {
        0.0
    };
    for x in w.iter_mut().chain(b.iter_mut()) {
        *x = rng.uniform_range(-bound, bound) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gram(w: &[f32], rows: usize, cols: usize, by_rows: bool) -> Vec<f64> {
        let k = if by_rows { rows } else { cols };
        let mut g = vec![0.0; k * k];
        for a in 0..k {
            for b in 0..k {
                g[a * k + b] = if by_rows {
                    (0..cols)
                        .map(|c| w[a * cols + c] as f64 * w[b * cols + c] as f64)
                        .sum()
                } else {
                    (0..rows)
                        .map(|r| w[r * cols + a] as f64 * w[r * cols + b] as f64)
                        .sum()
                };
            }
        }
        g
    }

    #[test]
    fn orthogonal_rows_or_columns_with_gain() {
        let mut rng = Rng::seed_from_u64(42);
        for &(rows, cols, gain) in &[
            (64usize, 4usize, HIDDEN_GAIN),
            (64, 64, HIDDEN_GAIN),
            (2, 64, POLICY_GAIN),
            (1, 64, VALUE_GAIN),
            (7, 7, 1.0),
        ] {
            let mut w = vec![0.0f32; rows * cols];
            orthogonal(&mut w, rows, cols, gain, &mut rng);
            let by_rows = rows <= cols;
            let k = rows.min(cols);
            let g = gram(&w, rows, cols, by_rows);
            for a in 0..k {
                for b in 0..k {
                    let want = if a == b { gain * gain } else { 0.0 };
                    assert!(
                        (g[a * k + b] - want).abs() < 1e-6 * gain * gain.max(1.0) + 1e-9,
                        "{rows}x{cols} gram[{a},{b}] = {} want {want}",
                        g[a * k + b]
                    );
                }
            }
        }
    }

    /// Modified Gram–Schmidt on the columns of a tall matrix yields the unique Q with a
    /// positive-diagonal R, which is what torch's sign correction produces from Householder.
    #[test]
    fn householder_with_sign_fix_equals_modified_gram_schmidt() {
        let mut rng = Rng::seed_from_u64(7);
        for &(rows, cols) in &[(6usize, 3usize), (3, 6), (5, 5)] {
            let g: Vec<f64> = (0..rows * cols).map(|_| rng.normal()).collect();
            let q = orthogonal_from_gaussian(&g, rows, cols);
            let transpose = rows < cols;
            let (m, n) = if transpose {
                (cols, rows)
            } else {
                (rows, cols)
            };
            let at = |i: usize, j: usize| {
                if transpose {
                    g[j * cols + i]
                } else {
                    g[i * cols + j]
                }
            };
            let mut cols_v: Vec<Vec<f64>> =
                (0..n).map(|j| (0..m).map(|i| at(i, j)).collect()).collect();
            for j in 0..n {
                for p in 0..j {
                    let d: f64 = (0..m).map(|i| cols_v[p][i] * cols_v[j][i]).sum();
                    for i in 0..m {
                        cols_v[j][i] -= d * cols_v[p][i];
                    }
                }
                let nn: f64 = cols_v[j].iter().map(|x| x * x).sum::<f64>().sqrt();
                cols_v[j].iter_mut().for_each(|x| *x /= nn);
            }
            for i in 0..m {
                for j in 0..n {
                    let ours = if transpose {
                        q[j * cols + i]
                    } else {
                        q[i * n + j]
                    };
                    assert!(
                        (ours - cols_v[j][i]).abs() < 1e-12,
                        "{rows}x{cols} ({i},{j})"
                    );
                }
            }
        }
    }

    /// Reference from PyTorch 2.x: for the fixed 3x4 Gaussian matrix G below,
    /// `q, r = torch.linalg.qr(G.T.double()); q *= torch.diag(r).sign(); q.T` (the body of
    /// `orthogonal_` for rows < cols) gives these rows (scripts/torch_reference.py).
    #[test]
    fn matches_torch_orthogonal_on_fixed_matrix() {
        let g = [
            0.5, -1.2, 0.3, 2.0, //
            -0.7, 0.1, 1.5, -0.4, //
            1.1, 0.9, -0.6, 0.2,
        ];
        let want = TORCH_Q_3X4;
        let q = orthogonal_from_gaussian(&g, 3, 4);
        for (a, b) in q.iter().zip(want.iter()) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
    }

    /// Printed by scripts/torch_reference.py.
    #[allow(clippy::excessive_precision)]
    const TORCH_Q_3X4: [f64; 12] = [
        2.07972582701925646e-01,
        -4.99134198484621705e-01,
        1.24783549621155426e-01,
        8.31890330807702916e-01,
        -3.76364500847866879e-01,
        -4.20252990495694201e-02,
        9.22900409669852206e-01,
        -6.95591156682526662e-02,
        6.36276938618883126e-01,
        6.78809087504843478e-01,
        3.05640663732056173e-01,
        2.02370118288376727e-01,
    ];

    #[test]
    fn torch_default_bounds() {
        let mut rng = Rng::seed_from_u64(1);
        let mut w = vec![0.0f32; 64 * 16];
        let mut b = vec![0.0f32; 64];
        torch_default_linear(&mut w, &mut b, 16, &mut rng);
        assert!(w.iter().chain(&b).all(|x| x.abs() <= 0.25));
        let mean_sq: f64 = w.iter().map(|&x| x as f64 * x as f64).sum::<f64>() / w.len() as f64;
        // Var of U(-1/4, 1/4) = 1/48.
        assert!((mean_sq - 1.0 / 48.0).abs() < 0.003, "{mean_sq}");
    }
}
