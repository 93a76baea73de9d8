//! Dense linear solves by Gaussian elimination with partial pivoting (LU), for exact policy
//! evaluation and Markov-chain distributions of small models.

use crate::error::{MdpError, Result};

/// Solves `A x = b` in place: `a` is the row-major `n x n` matrix (destroyed), `b` becomes
/// `x`. Partial (row) pivoting; a pivot below `n · ε_mach · ‖A‖∞` in magnitude means the
/// matrix is singular to working precision and gives [`MdpError::Singular`].
pub(crate) fn solve_dense(a: &mut [f64], n: usize, b: &mut [f64]) -> Result<()> {
    debug_assert_eq!(a.len(), n * n);
    debug_assert_eq!(b.len(), n);
    let anorm = (0..n)
        .map(|i| a[i * n..(i + 1) * n].iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let tiny = (n as f64 * f64::EPSILON * anorm).max(f64::MIN_POSITIVE);
    for k in 0..n {
        // Pivot: the largest |a[i][k]| for i >= k (first one on ties, deterministic).
        let mut p = k;
        let mut best = a[k * n + k].abs();
        for i in k + 1..n {
            let x = a[i * n + k].abs();
            if x > best {
                best = x;
                p = i;
            }
        }
        if best.is_nan() || best <= tiny {
            return Err(MdpError::Singular { pivot: k });
        }
        if p != k {
            for j in 0..n {
                a.swap(k * n + j, p * n + j);
            }
            b.swap(k, p);
        }
        let pivot = a[k * n + k];
        let (top, bottom) = a.split_at_mut((k + 1) * n);
        let row_k = &top[k * n + k + 1..(k + 1) * n];
        let bk = b[k];
        for (i, row_i) in bottom.chunks_exact_mut(n).enumerate() {
            let f = row_i[k] / pivot;
            if f != 0.0 {
                row_i[k] = 0.0;
                // The row update is a contiguous axpy, which the compiler vectorises.
                for (x, &y) in row_i[k + 1..].iter_mut().zip(row_k) {
                    *x -= f * y;
                }
                b[k + 1 + i] -= f * bk;
            }
        }
    }
    for k in (0..n).rev() {
        let row = &a[k * n..(k + 1) * n];
        let mut s = b[k];
        for j in k + 1..n {
            s -= row[j] * b[j];
        }
        b[k] = s / row[k];
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_system_that_needs_pivoting() {
        // [0 2 1; 1 1 1; 2 1 0] x = b with x = (1, 2, 3): b = (7, 6, 4).
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 0.0];
        let mut b = vec![7.0, 6.0, 4.0];
        solve_dense(&mut a, 3, &mut b).unwrap();
        for (x, e) in b.iter().zip([1.0, 2.0, 3.0]) {
            assert!((x - e).abs() < 1e-14, "{b:?}");
        }
    }

    #[test]
    fn random_systems_have_small_residuals() {
        let mut rng = rlforge_core::Rng::seed_from_u64(4);
        for n in [1usize, 2, 5, 33, 80] {
            let a0: Vec<f64> = (0..n * n).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
            let x0: Vec<f64> = (0..n).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
            let b0: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| a0[i * n + j] * x0[j]).sum())
                .collect();
            let (mut a, mut b) = (a0.clone(), b0.clone());
            solve_dense(&mut a, n, &mut b).unwrap();
            let res = (0..n)
                .map(|i| ((0..n).map(|j| a0[i * n + j] * b[j]).sum::<f64>() - b0[i]).abs())
                .fold(0.0, f64::max);
            assert!(res < 1e-10, "n={n}: residual {res}");
        }
    }

    #[test]
    fn singular_matrix_is_reported() {
        let mut a = vec![1.0, 2.0, 2.0, 4.0];
        let mut b = vec![1.0, 2.0];
        assert_eq!(
            solve_dense(&mut a, 2, &mut b),
            Err(MdpError::Singular { pivot: 1 })
        );
    }
}
