//! Running mean and variance ([`RunningMeanStd`]), merged batch by batch with Chan et al.'s
//! parallel algorithm exactly as Gymnasium's `gymnasium.wrappers.utils.RunningMeanStd`.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// Per-element running mean, (population) variance and count.
///
/// Starts like Gymnasium's: mean 0, variance 1, count `1e-4` (a pseudo-count that keeps the
/// first normalisations finite). Unlike Gymnasium's observation statistics (which are
/// `float32`), all arithmetic here is `f64`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunningMeanStd {
    /// Running mean per element.
    pub mean: Vec<f64>,
    /// Running population variance per element.
    pub var: Vec<f64>,
    /// Number of samples merged so far (plus the initial pseudo-count).
    pub count: f64,
}

/// Gymnasium's initial pseudo-count of [`RunningMeanStd`].
pub const RMS_INITIAL_COUNT: f64 = 1e-4;

impl RunningMeanStd {
    /// Fresh statistics for vectors of `dim` elements.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: RMS_INITIAL_COUNT,
        }
    }

    /// Number of elements per sample.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Checks that the state is usable for `dim` elements: matching lengths, finite values,
    /// non-negative variances and a positive count.
    pub fn validate(&self, dim: usize) -> Result<()> {
        if self.mean.len() != dim || self.var.len() != dim {
            return Err(CoreError::InvalidConfig {
                field: "running_mean_std",
                value: format!("mean len {}, var len {}", self.mean.len(), self.var.len()),
                expected: "mean and var with one element per observation element",
            });
        }
        let bad = self.mean.iter().any(|m| !m.is_finite())
            || self.var.iter().any(|v| !v.is_finite() || *v < 0.0)
            || !(self.count.is_finite() && self.count > 0.0);
        if bad {
            return Err(CoreError::InvalidConfig {
                field: "running_mean_std",
                value: format!("count {}", self.count),
                expected: "finite means, finite non-negative variances and a positive count",
            });
        }
        Ok(())
    }

    /// Merges one sample (a batch of one, batch variance 0): Welford's update.
    #[inline]
    pub fn update_single(&mut self, x: &[f32]) {
        let tot = self.count + 1.0;
        for ((m, v), &xi) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = xi as f64 - *m;
            let new_mean = *m + delta / tot;
            let m2 = *v * self.count + delta * delta * self.count / tot;
            *m = new_mean;
            *v = m2 / tot;
        }
        self.count = tot;
    }

    /// Merges one scalar sample (for `dim() == 1`).
    #[inline]
    pub fn update_scalar(&mut self, x: f64) {
        let tot = self.count + 1.0;
        let delta = x - self.mean[0];
        let m2 = self.var[0] * self.count + delta * delta * self.count / tot;
        self.mean[0] += delta / tot;
        self.var[0] = m2 / tot;
        self.count = tot;
    }

    /// Merges a batch of samples laid out row-major, `rows.len() / dim()` rows (a trailing
    /// partial row is ignored). Uses the batch mean and population variance like numpy's
    /// `np.mean`/`np.var` over axis 0.
    pub fn update_batch(&mut self, rows: &[f32]) {
        let dim = self.dim();
        if dim == 0 {
            return;
        }
        let n = rows.len() / dim;
        if n == 0 {
            return;
        }
        let mut batch_mean = vec![0.0f64; dim];
        for row in rows.chunks_exact(dim) {
            for (b, &x) in batch_mean.iter_mut().zip(row) {
                *b += x as f64;
            }
        }
        for b in &mut batch_mean {
            *b /= n as f64;
        }
        let mut batch_var = vec![0.0f64; dim];
        for row in rows.chunks_exact(dim) {
            for ((b, &m), &x) in batch_var.iter_mut().zip(&batch_mean).zip(row) {
                let d = x as f64 - m;
                *b += d * d;
            }
        }
        for b in &mut batch_var {
            *b /= n as f64;
        }
        self.update_from_moments(&batch_mean, &batch_var, n as f64);
    }

    /// Merges a batch given by its mean, population variance and count (Chan et al.).
    pub fn update_from_moments(&mut self, batch_mean: &[f64], batch_var: &[f64], batch_count: f64) {
        let tot = self.count + batch_count;
        for (((m, v), &bm), &bv) in self
            .mean
            .iter_mut()
            .zip(self.var.iter_mut())
            .zip(batch_mean)
            .zip(batch_var)
        {
            let delta = bm - *m;
            let new_mean = *m + delta * batch_count / tot;
            let m2 =
                *v * self.count + bv * batch_count + delta * delta * self.count * batch_count / tot;
            *m = new_mean;
            *v = m2 / tot;
        }
        self.count = tot;
    }

    /// Writes `(x - mean) / sqrt(var + epsilon)` into `out`.
    #[inline]
    pub fn normalize_into(&self, x: &[f32], out: &mut [f32], epsilon: f64) {
        for (((o, &xi), &m), &v) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.var) {
            *o = ((xi as f64 - m) / (v + epsilon).sqrt()) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rng;

    /// Two-pass mean and population variance, the ground truth.
    fn two_pass(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        (m, xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n)
    }

    #[test]
    fn single_updates_match_two_pass_with_pseudo_count() {
        let mut rng = Rng::seed_from_u64(3);
        let xs: Vec<f32> = (0..1000)
            .map(|_| (rng.normal() * 3.0 + 5.0) as f32)
            .collect();
        let mut rms = RunningMeanStd::new(1);
        for &x in &xs {
            rms.update_single(&[x]);
        }
        // Ground truth including the prior "sample" (mean 0, var 1, weight 1e-4): merging
        // the prior with the data's moments by the same formula, computed independently.
        let data: Vec<f64> = xs.iter().map(|&x| x as f64).collect();
        let (m, v) = two_pass(&data);
        let n = data.len() as f64;
        let c = RMS_INITIAL_COUNT;
        let tot = c + n;
        let mean = m * n / tot;
        let var = (c + v * n + m * m * c * n / tot) / tot;
        assert!(
            (rms.mean[0] - mean).abs() < 1e-9,
            "{} {}",
            rms.mean[0],
            mean
        );
        assert!((rms.var[0] - var).abs() < 1e-9, "{} {}", rms.var[0], var);
        assert_eq!(rms.count, tot);
    }

    #[test]
    fn batch_update_equals_single_updates() {
        let mut rng = Rng::seed_from_u64(4);
        let rows: Vec<f32> = (0..300).map(|_| rng.normal() as f32).collect();
        let mut a = RunningMeanStd::new(3);
        a.update_batch(&rows);
        let mut b = RunningMeanStd::new(3);
        for r in rows.chunks(3) {
            b.update_single(r);
        }
        for i in 0..3 {
            assert!((a.mean[i] - b.mean[i]).abs() < 1e-12);
            assert!((a.var[i] - b.var[i]).abs() < 1e-12);
        }
        assert!((a.count - b.count).abs() < 1e-9);
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let mut a = RunningMeanStd::new(2);
        a.update_single(&[1.0, 2.0]);
        let s = serde_json::to_string(&a).unwrap();
        let b: RunningMeanStd = serde_json::from_str(&s).unwrap();
        assert_eq!(a, b);
        assert!(b.validate(2).is_ok());
        assert!(b.validate(3).is_err());
        let mut c = b.clone();
        c.var[0] = -1.0;
        assert!(c.validate(2).is_err());
    }
}
