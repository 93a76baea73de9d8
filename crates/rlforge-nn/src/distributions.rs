//! Action distributions over batches of network outputs, with closed-form log-probabilities,
//! entropies, sampling, modes, and the gradients of `L = Σ_r d_logp[r]·log π(a_r) +
//! d_entropy[r]·H_r` with respect to the network outputs (for backprop into the policy).
//!
//! - [`Categorical`] over logits (stable log-softmax), as `torch.distributions.Categorical`.
//! - [`DiagGaussian`] with a state-independent log-std vector (a learnable parameter, CleanRL's
//!   `actor_logstd`) or a state-dependent one (the second half of each output row), optionally
//!   tanh-squashed with the change-of-variables correction
//!   `log π(a) = log N(u) - Σ log(1 - tanh(u)²)`, `a = tanh(u)`, computed in the stable form
//!   `log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u))` (SAC appendix C; the formula of
//!   `SquashedDiagGaussianDistribution`'s intent in SB3, without its `1e-6` fudge term).
//!
//! The batch size is the output length divided by the distribution's output width; every
//! other slice must match it. Gradient outputs are *overwritten* (not accumulated); the
//! state-independent `d_log_std` is the sum over the batch, to be added into the log-std
//! parameter's gradient (e.g. [`crate::ActorCritic::log_std_grad_mut`]).

use rlforge_core::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{NnError, Result, check_len};

/// `0.5 · ln(2π)`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

fn batch_of(what: &'static str, len: usize, width: usize) -> Result<usize> {
    if width == 0 || len % width != 0 {
        return Err(NnError::Length {
            what,
            expected: len.div_ceil(width.max(1)) * width,
            found: len,
        });
    }
    Ok(len / width)
}

/// A categorical distribution over `n` actions per batch row, parameterised by logits
/// (`[batch, n]`, row-major).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Categorical {
    n: usize,
}

/// Log-softmax of one row into `logp` and the probabilities into `p` (one `exp` per entry
/// and one `ln` per row).
#[inline]
fn log_softmax_row(z: &[f32], logp: &mut [f32], p: &mut [f32]) {
    let m = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut s = 0.0f32;
    for (e, &v) in p.iter_mut().zip(z) {
        *e = (v - m).exp();
        s += *e;
    }
    let lse = m + s.ln();
    let inv = 1.0 / s;
    for ((l, e), &v) in logp.iter_mut().zip(p.iter_mut()).zip(z) {
        *l = v - lse;
        *e *= inv;
    }
}

/// `-Σ p log p` of a row, treating `p = 0` terms as 0.
#[inline]
fn entropy_row(logp: &[f32], p: &[f32]) -> f32 {
    -logp
        .iter()
        .zip(p)
        .map(|(&l, &p)| if p > 0.0 { p * l } else { 0.0 })
        .sum::<f32>()
}

impl Categorical {
    /// Largest number of categories handled with a stack row buffer (more use the heap).
    const STACK: usize = 64;

    /// A categorical over `n >= 1` actions.
    pub fn new(n: usize) -> Result<Self> {
        if n == 0 {
            return Err(NnError::InvalidConfig {
                field: "categorical.n",
                value: "0".into(),
                expected: ">= 1",
            });
        }
        Ok(Self { n })
    }

    /// The number of categories (the logits per row).
    pub fn n(&self) -> usize {
        self.n
    }

    fn batch(&self, logits: &[f32]) -> Result<usize> {
        batch_of("Categorical logits (batch * n)", logits.len(), self.n)
    }

    fn check_actions(&self, actions: &[usize]) -> Result<()> {
        for (row, &a) in actions.iter().enumerate() {
            if a >= self.n {
                return Err(NnError::ActionOutOfRange {
                    row,
                    action: a,
                    n: self.n,
                });
            }
        }
        Ok(())
    }

    /// Runs `f(row, log_softmax(row), softmax(row))` for every row.
    fn for_rows(&self, logits: &[f32], mut f: impl FnMut(usize, &[f32], &[f32])) {
        let mut stack = [0.0f32; 2 * Self::STACK];
        let mut heap = Vec::new();
        let buf: &mut [f32] = if self.n <= Self::STACK {
            &mut stack[..2 * self.n]
        } else {
            heap.resize(2 * self.n, 0.0);
            &mut heap
        };
        let (lp, p) = buf.split_at_mut(self.n);
        for (r, z) in logits.chunks_exact(self.n).enumerate() {
            log_softmax_row(z, lp, p);
            f(r, lp, p);
        }
    }

    /// `out = log_softmax(logits)` row by row (`[batch, n]`).
    pub fn log_softmax(&self, logits: &[f32], out: &mut [f32]) -> Result<()> {
        self.batch(logits)?;
        check_len("Categorical::log_softmax out", logits.len(), out.len())?;
        let n = self.n;
        self.for_rows(logits, |r, lp, _| {
            out[r * n..(r + 1) * n].copy_from_slice(lp)
        });
        Ok(())
    }

    /// `log_prob[r] = log π(actions[r] | logits[r])`.
    pub fn log_prob(&self, logits: &[f32], actions: &[usize], log_prob: &mut [f32]) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical actions", batch, actions.len())?;
        check_len("Categorical log_prob out", batch, log_prob.len())?;
        self.check_actions(actions)?;
        self.for_rows(logits, |r, lp, _| log_prob[r] = lp[actions[r]]);
        Ok(())
    }

    /// `entropy[r] = -Σ_j p_j log p_j` of each row.
    pub fn entropy(&self, logits: &[f32], entropy: &mut [f32]) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical entropy out", batch, entropy.len())?;
        self.for_rows(logits, |r, lp, p| entropy[r] = entropy_row(lp, p));
        Ok(())
    }

    /// Log-probabilities of `actions` and entropies in one pass.
    pub fn log_prob_entropy(
        &self,
        logits: &[f32],
        actions: &[usize],
        log_prob: &mut [f32],
        entropy: &mut [f32],
    ) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical actions", batch, actions.len())?;
        check_len("Categorical log_prob out", batch, log_prob.len())?;
        check_len("Categorical entropy out", batch, entropy.len())?;
        self.check_actions(actions)?;
        self.for_rows(logits, |r, lp, p| {
            log_prob[r] = lp[actions[r]];
            entropy[r] = entropy_row(lp, p);
        });
        Ok(())
    }

    /// One action per row by inversion of the CDF with one `rng.uniform()` per row.
    pub fn sample(&self, logits: &[f32], rng: &mut Rng, actions: &mut [usize]) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical::sample actions", batch, actions.len())?;
        self.for_rows(logits, |r, _, ps| {
            let u = rng.uniform();
            let mut acc = 0.0f64;
            let mut pick = None;
            let mut last = 0;
            for (j, &p) in ps.iter().enumerate() {
                let p = p as f64;
                if p > 0.0 {
                    acc += p;
                    last = j;
                    if pick.is_none() && u < acc {
                        pick = Some(j);
                    }
                }
            }
            // Round-off (Σp slightly below 1) is absorbed by the last action with mass.
            actions[r] = pick.unwrap_or(last);
        });
        Ok(())
    }

    /// The most likely action of each row (the first on ties).
    pub fn mode(&self, logits: &[f32], actions: &mut [usize]) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical::mode actions", batch, actions.len())?;
        for (z, a) in logits.chunks_exact(self.n).zip(actions.iter_mut()) {
            let mut best = 0;
            for j in 1..self.n {
                if z[j] > z[best] {
                    best = j;
                }
            }
            *a = best;
        }
        Ok(())
    }

    /// `d_logits = ∂L/∂logits` for `L = Σ_r d_logp[r] log π(a_r) + d_entropy[r] H_r`
    /// (`None` = zero weights): `∂ log π(a)/∂z_j = [j = a] - p_j` and
    /// `∂H/∂z_j = -p_j (log p_j + H)`. Overwrites `d_logits` (`[batch, n]`).
    pub fn backward(
        &self,
        logits: &[f32],
        actions: &[usize],
        d_logp: Option<&[f32]>,
        d_entropy: Option<&[f32]>,
        d_logits: &mut [f32],
    ) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical actions", batch, actions.len())?;
        if let Some(d) = d_logp {
            check_len("Categorical::backward d_logp", batch, d.len())?;
        }
        if let Some(d) = d_entropy {
            check_len("Categorical::backward d_entropy", batch, d.len())?;
        }
        check_len(
            "Categorical::backward d_logits",
            logits.len(),
            d_logits.len(),
        )?;
        self.check_actions(actions)?;
        self.for_rows(logits, |r, lp, ps| {
            backward_row(r, lp, ps, actions, d_logp, d_entropy, d_logits)
        });
        Ok(())
    }

    /// [`Categorical::log_prob_entropy`] that also keeps every row's log-softmax and
    /// softmax in `cache` (resized to `2 * logits.len()`), for [`Categorical::backward_cached`].
    pub fn log_prob_entropy_cached(
        &self,
        logits: &[f32],
        actions: &[usize],
        log_prob: &mut [f32],
        entropy: &mut [f32],
        cache: &mut Vec<f32>,
    ) -> Result<()> {
        let batch = self.batch(logits)?;
        check_len("Categorical actions", batch, actions.len())?;
        check_len("Categorical log_prob out", batch, log_prob.len())?;
        check_len("Categorical entropy out", batch, entropy.len())?;
        self.check_actions(actions)?;
        let (n, len) = (self.n, logits.len());
        cache.resize(2 * len, 0.0);
        let (lps, ps) = cache.split_at_mut(len);
        for (r, ((z, lp), p)) in logits
            .chunks_exact(n)
            .zip(lps.chunks_exact_mut(n))
            .zip(ps.chunks_exact_mut(n))
            .enumerate()
        {
            log_softmax_row(z, lp, p);
            log_prob[r] = lp[actions[r]];
            entropy[r] = entropy_row(lp, p);
        }
        Ok(())
    }

    /// [`Categorical::backward`] from the `cache` of [`Categorical::log_prob_entropy_cached`]
    /// on the same logits (the same values, without recomputing the softmax).
    pub fn backward_cached(
        &self,
        cache: &[f32],
        actions: &[usize],
        d_logp: Option<&[f32]>,
        d_entropy: Option<&[f32]>,
        d_logits: &mut [f32],
    ) -> Result<()> {
        let len = cache.len() / 2;
        let batch = batch_of("Categorical cache (2 * batch * n)", len, self.n)?;
        check_len("Categorical cache", 2 * len, cache.len())?;
        check_len("Categorical actions", batch, actions.len())?;
        if let Some(d) = d_logp {
            check_len("Categorical::backward d_logp", batch, d.len())?;
        }
        if let Some(d) = d_entropy {
            check_len("Categorical::backward d_entropy", batch, d.len())?;
        }
        check_len("Categorical::backward d_logits", len, d_logits.len())?;
        self.check_actions(actions)?;
        let (lps, ps) = cache.split_at(len);
        let n = self.n;
        for (r, (lp, p)) in lps.chunks_exact(n).zip(ps.chunks_exact(n)).enumerate() {
            backward_row(r, lp, p, actions, d_logp, d_entropy, d_logits);
        }
        Ok(())
    }
}

/// Row `r` of [`Categorical::backward`] from its log-softmax `lp` and softmax `ps`.
#[inline]
fn backward_row(
    r: usize,
    lp: &[f32],
    ps: &[f32],
    actions: &[usize],
    d_logp: Option<&[f32]>,
    d_entropy: Option<&[f32]>,
    d_logits: &mut [f32],
) {
    let n = lp.len();
    let wl = d_logp.map_or(0.0, |d| d[r]);
    let we = d_entropy.map_or(0.0, |d| d[r]);
    let h = if we != 0.0 { entropy_row(lp, ps) } else { 0.0 };
    let out = &mut d_logits[r * n..(r + 1) * n];
    for (j, ((o, &l), &p)) in out.iter_mut().zip(lp).zip(ps).enumerate() {
        let onehot = if j == actions[r] { 1.0 } else { 0.0 };
        let de = if p > 0.0 { -p * (l + h) } else { 0.0 };
        *o = wl * (onehot - p) + we * de;
    }
}

/// Where a [`DiagGaussian`]'s log-standard-deviations come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogStdMode {
    /// One learnable vector `[dim]` shared by every state (CleanRL's continuous PPO, SB3).
    /// The network outputs `[batch, dim]` means.
    StateIndependent,
    /// The network outputs `[batch, 2 dim]`: each row's means, then its log-stds.
    StateDependent,
}

/// A diagonal Gaussian over `dim`-dimensional actions, optionally tanh-squashed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagGaussian {
    dim: usize,
    mode: LogStdMode,
    squash: bool,
}

/// Actions are clamped to `±(1 - f32::EPSILON)` before `atanh` (as SB3's `TanhBijector`).
const SQUASH_CLAMP: f64 = 1.0 - f32::EPSILON as f64;

/// `softplus(x) = ln(1 + e^x)` without overflow.
#[inline]
fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `log(1 - tanh(u)²)` in the stable form `2 (ln 2 - u - softplus(-2u))`.
#[inline]
fn log1m_tanh_sq(u: f64) -> f64 {
    2.0 * (std::f64::consts::LN_2 - u - softplus(-2.0 * u))
}

/// One batch row's views: means, log-stds.
struct Rows<'a> {
    out: &'a [f32],
    log_std: &'a [f32],
    dim: usize,
    mode: LogStdMode,
}

impl Rows<'_> {
    #[inline]
    fn mean(&self, r: usize, i: usize) -> f64 {
        match self.mode {
            LogStdMode::StateIndependent => self.out[r * self.dim + i] as f64,
            LogStdMode::StateDependent => self.out[r * 2 * self.dim + i] as f64,
        }
    }

    #[inline]
    fn log_std(&self, r: usize, i: usize) -> f64 {
        match self.mode {
            LogStdMode::StateIndependent => self.log_std[i] as f64,
            LogStdMode::StateDependent => self.out[r * 2 * self.dim + self.dim + i] as f64,
        }
    }
}

impl DiagGaussian {
    /// A Gaussian over `dim >= 1` action dimensions with log-stds from `mode`.
    pub fn new(dim: usize, mode: LogStdMode) -> Result<Self> {
        if dim == 0 {
            return Err(NnError::InvalidConfig {
                field: "diag_gaussian.dim",
                value: "0".into(),
                expected: ">= 1",
            });
        }
        Ok(Self {
            dim,
            mode,
            squash: false,
        })
    }

    /// The same distribution pushed through `tanh` (actions in `(-1, 1)`).
    pub fn with_tanh_squash(mut self) -> Self {
        self.squash = true;
        self
    }

    /// Action dimensions.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The log-std mode.
    pub fn log_std_mode(&self) -> LogStdMode {
        self.mode
    }

    /// Whether actions are tanh-squashed.
    pub fn is_squashed(&self) -> bool {
        self.squash
    }

    /// Network outputs per row: `dim` (state-independent) or `2 dim` (state-dependent).
    pub fn output_dim(&self) -> usize {
        match self.mode {
            LogStdMode::StateIndependent => self.dim,
            LogStdMode::StateDependent => 2 * self.dim,
        }
    }

    /// The length `log_std` arguments must have: `dim` or 0.
    pub fn log_std_len(&self) -> usize {
        match self.mode {
            LogStdMode::StateIndependent => self.dim,
            LogStdMode::StateDependent => 0,
        }
    }

    fn rows<'a>(&self, out: &'a [f32], log_std: &'a [f32]) -> Result<(usize, Rows<'a>)> {
        let batch = batch_of(
            "DiagGaussian network output (batch * output_dim)",
            out.len(),
            self.output_dim(),
        )?;
        check_len("DiagGaussian log_std", self.log_std_len(), log_std.len())?;
        Ok((
            batch,
            Rows {
                out,
                log_std,
                dim: self.dim,
                mode: self.mode,
            },
        ))
    }

    /// `log_prob[r] = log π(actions[r])` (actions `[batch, dim]`; for a squashed
    /// distribution, actions in `[-1, 1]`, clamped to `±(1 - 2^-23)` before `atanh`).
    pub fn log_prob(
        &self,
        out: &[f32],
        log_std: &[f32],
        actions: &[f32],
        log_prob: &mut [f32],
    ) -> Result<()> {
        let (batch, rows) = self.rows(out, log_std)?;
        check_len("DiagGaussian actions", batch * self.dim, actions.len())?;
        check_len("DiagGaussian log_prob out", batch, log_prob.len())?;
        for (r, lp) in log_prob.iter_mut().enumerate() {
            let mut acc = 0.0f64;
            for i in 0..self.dim {
                let (mu, ls) = (rows.mean(r, i), rows.log_std(r, i));
                let a = actions[r * self.dim + i] as f64;
                let u = if self.squash {
                    a.clamp(-SQUASH_CLAMP, SQUASH_CLAMP).atanh()
                } else {
                    a
                };
                let z = (u - mu) * (-ls).exp();
                acc += -0.5 * z * z - ls - HALF_LN_2PI;
                if self.squash {
                    acc -= log1m_tanh_sq(u);
                }
            }
            *lp = acc as f32;
        }
        Ok(())
    }

    /// `entropy[r] = Σ_i (0.5 + 0.5 ln 2π + log σ_i)`. A squashed Gaussian's entropy has no
    /// closed form: [`NnError::Unsupported`] (use `-log π` of a sample as an estimate, as SB3).
    pub fn entropy(&self, out: &[f32], log_std: &[f32], entropy: &mut [f32]) -> Result<()> {
        if self.squash {
            return Err(NnError::Unsupported {
                what: "entropy",
                distribution: "tanh-squashed Gaussian",
            });
        }
        let (batch, rows) = self.rows(out, log_std)?;
        check_len("DiagGaussian entropy out", batch, entropy.len())?;
        for (r, e) in entropy.iter_mut().enumerate() {
            *e = (0..self.dim)
                .map(|i| 0.5 + HALF_LN_2PI + rows.log_std(r, i))
                .sum::<f64>() as f32;
        }
        Ok(())
    }

    /// Samples `a = μ + σ ε` (then `tanh` if squashed) with `ε` from `rng.normal()`, row by
    /// row, dimension by dimension.
    pub fn sample(
        &self,
        out: &[f32],
        log_std: &[f32],
        rng: &mut Rng,
        actions: &mut [f32],
    ) -> Result<()> {
        let (batch, rows) = self.rows(out, log_std)?;
        check_len(
            "DiagGaussian::sample actions",
            batch * self.dim,
            actions.len(),
        )?;
        for r in 0..batch {
            for i in 0..self.dim {
                let u = rows.mean(r, i) + rows.log_std(r, i).exp() * rng.normal();
                actions[r * self.dim + i] = if self.squash { u.tanh() } else { u } as f32;
            }
        }
        Ok(())
    }

    /// The deterministic action: `μ` (or `tanh(μ)` if squashed).
    pub fn mode(&self, out: &[f32], actions: &mut [f32]) -> Result<()> {
        let batch = batch_of(
            "DiagGaussian network output (batch * output_dim)",
            out.len(),
            self.output_dim(),
        )?;
        check_len(
            "DiagGaussian::mode actions",
            batch * self.dim,
            actions.len(),
        )?;
        let rows = Rows {
            out,
            log_std: &[],
            dim: self.dim,
            mode: self.mode,
        };
        for r in 0..batch {
            for i in 0..self.dim {
                let mu = rows.mean(r, i);
                actions[r * self.dim + i] = if self.squash { mu.tanh() } else { mu } as f32;
            }
        }
        Ok(())
    }

    fn check_grad_outputs(&self, out_len: usize, d_out: &[f32], d_log_std: &[f32]) -> Result<()> {
        check_len("DiagGaussian d_out", out_len, d_out.len())?;
        check_len(
            "DiagGaussian d_log_std",
            self.log_std_len(),
            d_log_std.len(),
        )
    }

    /// Writes one element's gradient pair into `d_out` / `d_log_std`.
    #[inline]
    fn put(
        &self,
        r: usize,
        i: usize,
        g_mu: f64,
        g_ls: f64,
        d_out: &mut [f32],
        d_log_std: &mut [f32],
    ) {
        match self.mode {
            LogStdMode::StateIndependent => {
                d_out[r * self.dim + i] = g_mu as f32;
                d_log_std[i] += g_ls as f32;
            }
            LogStdMode::StateDependent => {
                d_out[r * 2 * self.dim + i] = g_mu as f32;
                d_out[r * 2 * self.dim + self.dim + i] = g_ls as f32;
            }
        }
    }

    /// Gradients of `L = Σ_r d_logp[r] log π(actions[r]) + d_entropy[r] H_r` with respect to
    /// the network output (`d_out`, same shape as `out`) and, state-independent, the log-std
    /// vector (`d_log_std`, `[dim]`, summed over the batch; empty when state-dependent). Both
    /// are overwritten. With `z = (u - μ)/σ`: `∂ log π/∂μ = z/σ`, `∂ log π/∂ log σ = z² - 1`,
    /// `∂H/∂ log σ = 1`. For a squashed distribution the actions fix `u = atanh(a)`, so the
    /// Jacobian term does not depend on `(μ, σ)`; its `d_entropy` must be `None`.
    pub fn backward(
        &self,
        out: &[f32],
        log_std: &[f32],
        actions: &[f32],
        d_logp: Option<&[f32]>,
        d_entropy: Option<&[f32]>,
        d_out: &mut [f32],
        d_log_std: &mut [f32],
    ) -> Result<()> {
        if self.squash && d_entropy.is_some() {
            return Err(NnError::Unsupported {
                what: "entropy gradient",
                distribution: "tanh-squashed Gaussian",
            });
        }
        let (batch, rows) = self.rows(out, log_std)?;
        check_len("DiagGaussian actions", batch * self.dim, actions.len())?;
        if let Some(d) = d_logp {
            check_len("DiagGaussian::backward d_logp", batch, d.len())?;
        }
        if let Some(d) = d_entropy {
            check_len("DiagGaussian::backward d_entropy", batch, d.len())?;
        }
        self.check_grad_outputs(out.len(), d_out, d_log_std)?;
        d_log_std.fill(0.0);
        for r in 0..batch {
            let wl = d_logp.map_or(0.0, |d| d[r] as f64);
            let we = d_entropy.map_or(0.0, |d| d[r] as f64);
            for i in 0..self.dim {
                let (mu, ls) = (rows.mean(r, i), rows.log_std(r, i));
                let a = actions[r * self.dim + i] as f64;
                let u = if self.squash {
                    a.clamp(-SQUASH_CLAMP, SQUASH_CLAMP).atanh()
                } else {
                    a
                };
                let inv_sigma = (-ls).exp();
                let z = (u - mu) * inv_sigma;
                self.put(
                    r,
                    i,
                    wl * z * inv_sigma,
                    wl * (z * z - 1.0) + we,
                    d_out,
                    d_log_std,
                );
            }
        }
        Ok(())
    }

    /// Reparameterised sample from given standard-normal `noise` `ε` (`[batch, dim]`):
    /// `u = μ + σ ε`, `a = u` (or `tanh(u)` if squashed), and `log π(a)` computed from `ε`
    /// (`Σ -ε²/2 - log σ - ½ ln 2π`, minus `Σ log(1 - tanh(u)²)` if squashed), as SAC needs.
    pub fn rsample(
        &self,
        out: &[f32],
        log_std: &[f32],
        noise: &[f32],
        actions: &mut [f32],
        log_prob: &mut [f32],
    ) -> Result<()> {
        let (batch, rows) = self.rows(out, log_std)?;
        check_len("DiagGaussian noise", batch * self.dim, noise.len())?;
        check_len(
            "DiagGaussian::rsample actions",
            batch * self.dim,
            actions.len(),
        )?;
        check_len("DiagGaussian::rsample log_prob", batch, log_prob.len())?;
        for r in 0..batch {
            let mut acc = 0.0f64;
            for i in 0..self.dim {
                let (mu, ls) = (rows.mean(r, i), rows.log_std(r, i));
                let e = noise[r * self.dim + i] as f64;
                let u = mu + ls.exp() * e;
                acc += -0.5 * e * e - ls - HALF_LN_2PI;
                actions[r * self.dim + i] = if self.squash {
                    acc -= log1m_tanh_sq(u);
                    u.tanh()
                } else {
                    u
                } as f32;
            }
            log_prob[r] = acc as f32;
        }
        Ok(())
    }

    /// Gradients through [`DiagGaussian::rsample`] with `ε` held fixed, of
    /// `L = Σ d_action ⊙ a + Σ_r d_logp[r] log π(a_r)`: with `u = μ + σε`,
    /// `∂a/∂u = 1 - tanh²(u)` (1 unsquashed), `∂ log π/∂μ = 2 tanh(u)` (0 unsquashed) and
    /// `∂ log π/∂ log σ = -1 + 2 tanh(u) σ ε` (−1 unsquashed). Outputs as in
    /// [`DiagGaussian::backward`] (overwritten).
    pub fn rsample_backward(
        &self,
        out: &[f32],
        log_std: &[f32],
        noise: &[f32],
        d_action: Option<&[f32]>,
        d_logp: Option<&[f32]>,
        d_out: &mut [f32],
        d_log_std: &mut [f32],
    ) -> Result<()> {
        let (batch, rows) = self.rows(out, log_std)?;
        check_len("DiagGaussian noise", batch * self.dim, noise.len())?;
        if let Some(d) = d_action {
            check_len(
                "DiagGaussian::rsample_backward d_action",
                batch * self.dim,
                d.len(),
            )?;
        }
        if let Some(d) = d_logp {
            check_len("DiagGaussian::rsample_backward d_logp", batch, d.len())?;
        }
        self.check_grad_outputs(out.len(), d_out, d_log_std)?;
        d_log_std.fill(0.0);
        for r in 0..batch {
            let wl = d_logp.map_or(0.0, |d| d[r] as f64);
            for i in 0..self.dim {
                let (mu, ls) = (rows.mean(r, i), rows.log_std(r, i));
                let e = noise[r * self.dim + i] as f64;
                let sigma = ls.exp();
                let u = mu + sigma * e;
                let wa = d_action.map_or(0.0, |d| d[r * self.dim + i] as f64);
                let (da_du, dlp_du) = if self.squash {
                    let t = u.tanh();
                    (1.0 - t * t, 2.0 * t)
                } else {
                    (1.0, 0.0)
                };
                let g_u = wa * da_du + wl * dlp_du;
                self.put(r, i, g_u, g_u * sigma * e - wl, d_out, d_log_std);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::reference::{assert_close, fd_grad, random_vec, to_f64};

    fn ref_log_softmax(z: &[f64]) -> Vec<f64> {
        let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lse = m + z.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
        z.iter().map(|v| v - lse).collect()
    }

    fn ref_cat_loss(z: &[f64], n: usize, actions: &[usize], wl: &[f32], we: &[f32]) -> f64 {
        z.chunks(n)
            .enumerate()
            .map(|(r, row)| {
                let lp = ref_log_softmax(row);
                let h: f64 = -lp.iter().map(|l| l.exp() * l).sum::<f64>();
                wl[r] as f64 * lp[actions[r]] + we[r] as f64 * h
            })
            .sum()
    }

    #[test]
    fn categorical_values_and_gradients_match_reference() {
        let mut rng = Rng::seed_from_u64(2);
        for n in [2usize, 3, 7] {
            let cat = Categorical::new(n).unwrap();
            let batch = 6;
            let logits = random_vec(batch * n, 2.0, &mut rng);
            let actions: Vec<usize> = (0..batch).map(|r| (r * 5 + 1) % n).collect();
            let wl = random_vec(batch, 1.0, &mut rng);
            let we = random_vec(batch, 1.0, &mut rng);
            let (mut lp, mut h) = (vec![0.0; batch], vec![0.0; batch]);
            cat.log_prob_entropy(&logits, &actions, &mut lp, &mut h)
                .unwrap();
            let z64 = to_f64(&logits);
            for r in 0..batch {
                let l = ref_log_softmax(&z64[r * n..(r + 1) * n]);
                assert!((lp[r] as f64 - l[actions[r]]).abs() < 1e-6);
                let hr: f64 = -l.iter().map(|v| v.exp() * v).sum::<f64>();
                assert!((h[r] as f64 - hr).abs() < 1e-6);
            }
            let mut lp2 = vec![0.0; batch];
            cat.log_prob(&logits, &actions, &mut lp2).unwrap();
            assert_eq!(lp, lp2);
            let mut h2 = vec![0.0; batch];
            cat.entropy(&logits, &mut h2).unwrap();
            assert_eq!(h, h2);
            for (dl, de) in [
                (Some(&wl[..]), Some(&we[..])),
                (Some(&wl[..]), None),
                (None, Some(&we[..])),
            ] {
                let mut g = vec![0.0; batch * n];
                cat.backward(&logits, &actions, dl, de, &mut g).unwrap();
                // The cached pair gives the same bits as the uncached one.
                let (mut lp3, mut h3, mut cache) = (vec![0.0; batch], vec![0.0; batch], vec![]);
                cat.log_prob_entropy_cached(&logits, &actions, &mut lp3, &mut h3, &mut cache)
                    .unwrap();
                assert_eq!((&lp3, &h3), (&lp, &h));
                let mut g3 = vec![0.0; batch * n];
                cat.backward_cached(&cache, &actions, dl, de, &mut g3)
                    .unwrap();
                assert_eq!(g3, g);
                assert!(
                    cat.backward_cached(&cache[1..], &actions, dl, de, &mut g3)
                        .is_err()
                );
                let zero = vec![0.0f32; batch];
                let fd = fd_grad(&z64, 1e-6, |z| {
                    ref_cat_loss(z, n, &actions, dl.unwrap_or(&zero), de.unwrap_or(&zero))
                });
                assert_close(&format!("categorical n={n} grad"), &g, &fd, 1e-6, 1e-5);
            }
        }
    }

    #[test]
    fn categorical_sampling_frequencies_mode_and_extremes() {
        let cat = Categorical::new(3).unwrap();
        let logits: Vec<f32> = [0.0f32, (2.0f32).ln(), (5.0f32).ln()].to_vec();
        let mut rng = Rng::seed_from_u64(4);
        let mut counts = [0usize; 3];
        let mut a = [0usize; 1];
        for _ in 0..80_000 {
            cat.sample(&logits, &mut rng, &mut a).unwrap();
            counts[a[0]] += 1;
        }
        for (c, p) in counts.iter().zip([0.125, 0.25, 0.625]) {
            // binomial sd <= sqrt(0.25 / 80000) = 1.8e-3
            assert!((*c as f64 / 80_000.0 - p).abs() < 0.008, "{counts:?}");
        }
        cat.mode(&logits, &mut a).unwrap();
        assert_eq!(a[0], 2);
        // Huge logit gaps: finite log-probs, zero entropy gradient for the dead action.
        let z = [1000.0f32, -1000.0, 0.0];
        let mut lp = [0.0f32];
        cat.log_prob(&z, &[0], &mut lp).unwrap();
        assert_eq!(lp[0], 0.0);
        let mut g = [0.0f32; 3];
        cat.backward(&z, &[1], Some(&[1.0]), Some(&[1.0]), &mut g)
            .unwrap();
        assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
        assert!(matches!(
            cat.log_prob(&z, &[3], &mut lp),
            Err(NnError::ActionOutOfRange {
                action: 3,
                n: 3,
                ..
            })
        ));
        assert!(cat.log_prob(&z[..2], &[0], &mut lp).is_err());
        assert!(Categorical::new(0).is_err());
    }

    /// Reference log-density (f64, independent formula) of a diagonal Gaussian row.
    fn ref_gauss_logp(mu: &[f64], ls: &[f64], a: &[f64], squash: bool) -> f64 {
        (0..mu.len())
            .map(|i| {
                let u = if squash { a[i].atanh() } else { a[i] };
                let var = (2.0 * ls[i]).exp();
                let mut v = -(u - mu[i]).powi(2) / (2.0 * var)
                    - ls[i]
                    - (2.0 * std::f64::consts::PI).sqrt().ln();
                if squash {
                    v -= (1.0 - u.tanh().powi(2)).ln();
                }
                v
            })
            .sum()
    }

    fn ref_gauss_entropy(ls: &[f64]) -> f64 {
        ls.iter()
            .map(|l| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln() + l)
            .sum()
    }

    /// Splits parameters x = [out..., log_std...] for the finite-difference closures.
    fn split(
        x: &[f64],
        mode: LogStdMode,
        batch: usize,
        dim: usize,
        r: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        match mode {
            LogStdMode::StateIndependent => (
                x[r * dim..(r + 1) * dim].to_vec(),
                x[batch * dim..batch * dim + dim].to_vec(),
            ),
            LogStdMode::StateDependent => (
                x[r * 2 * dim..r * 2 * dim + dim].to_vec(),
                x[r * 2 * dim + dim..(r + 1) * 2 * dim].to_vec(),
            ),
        }
    }

    #[test]
    fn gaussian_values_and_gradients_for_both_log_std_modes_and_squashing() {
        let mut rng = Rng::seed_from_u64(8);
        let (batch, dim) = (4usize, 3usize);
        for mode in [LogStdMode::StateIndependent, LogStdMode::StateDependent] {
            for squash in [false, true] {
                let mut g = DiagGaussian::new(dim, mode).unwrap();
                if squash {
                    g = g.with_tanh_squash();
                }
                let out = random_vec(batch * g.output_dim(), 0.5, &mut rng);
                let log_std = random_vec(g.log_std_len(), 0.3, &mut rng);
                let mut actions = vec![0.0; batch * dim];
                g.sample(&out, &log_std, &mut rng, &mut actions).unwrap();
                let wl = random_vec(batch, 1.0, &mut rng);
                let we = random_vec(batch, 1.0, &mut rng);
                let x: Vec<f64> = to_f64(&out).into_iter().chain(to_f64(&log_std)).collect();
                let a64 = to_f64(&actions);
                let mut lp = vec![0.0; batch];
                g.log_prob(&out, &log_std, &actions, &mut lp).unwrap();
                for r in 0..batch {
                    let (mu, ls) = split(&x, mode, batch, dim, r);
                    let want = ref_gauss_logp(&mu, &ls, &a64[r * dim..(r + 1) * dim], squash);
                    assert!(
                        (lp[r] as f64 - want).abs() < 2e-5 * want.abs().max(1.0),
                        "{mode:?} {squash} logp {} vs {want}",
                        lp[r]
                    );
                }
                let with_entropy = !squash;
                if with_entropy {
                    let mut h = vec![0.0; batch];
                    g.entropy(&out, &log_std, &mut h).unwrap();
                    for r in 0..batch {
                        let (_, ls) = split(&x, mode, batch, dim, r);
                        assert!((h[r] as f64 - ref_gauss_entropy(&ls)).abs() < 1e-6);
                    }
                } else {
                    assert!(matches!(
                        g.entropy(&out, &log_std, &mut [0.0; 4]),
                        Err(NnError::Unsupported { .. })
                    ));
                }
                let mut d_out = vec![0.0; out.len()];
                let mut d_ls = vec![0.0; log_std.len()];
                let de = with_entropy.then_some(&we[..]);
                g.backward(
                    &out,
                    &log_std,
                    &actions,
                    Some(&wl),
                    de,
                    &mut d_out,
                    &mut d_ls,
                )
                .unwrap();
                let fd = fd_grad(&x, 1e-6, |x| {
                    (0..batch)
                        .map(|r| {
                            let (mu, ls) = split(x, mode, batch, dim, r);
                            let mut v = wl[r] as f64
                                * ref_gauss_logp(&mu, &ls, &a64[r * dim..(r + 1) * dim], squash);
                            if with_entropy {
                                v += we[r] as f64 * ref_gauss_entropy(&ls);
                            }
                            v
                        })
                        .sum()
                });
                let got: Vec<f32> = d_out.iter().chain(&d_ls).copied().collect();
                assert_close(
                    &format!("{mode:?} squash={squash} grad"),
                    &got,
                    &fd,
                    1e-4,
                    1e-4,
                );
            }
        }
    }

    /// Reparameterised path: L = Σ c ⊙ a(μ, σ; ε) + Σ w log π(a) against finite differences,
    /// with and without squashing, both log-std modes; values against the density formula.
    #[test]
    fn rsample_values_and_gradients() {
        let mut rng = Rng::seed_from_u64(21);
        let (batch, dim) = (3usize, 2usize);
        for mode in [LogStdMode::StateIndependent, LogStdMode::StateDependent] {
            for squash in [false, true] {
                let mut g = DiagGaussian::new(dim, mode).unwrap();
                if squash {
                    g = g.with_tanh_squash();
                }
                let out = random_vec(batch * g.output_dim(), 0.7, &mut rng);
                let log_std = random_vec(g.log_std_len(), 0.3, &mut rng);
                let noise = random_vec(batch * dim, 1.0, &mut rng);
                let c = random_vec(batch * dim, 1.0, &mut rng);
                let w = random_vec(batch, 1.0, &mut rng);
                let mut a = vec![0.0; batch * dim];
                let mut lp = vec![0.0; batch];
                g.rsample(&out, &log_std, &noise, &mut a, &mut lp).unwrap();
                let x: Vec<f64> = to_f64(&out).into_iter().chain(to_f64(&log_std)).collect();
                let e64 = to_f64(&noise);
                let act = |x: &[f64], r: usize| -> Vec<f64> {
                    let (mu, ls) = split(x, mode, batch, dim, r);
                    (0..dim)
                        .map(|i| {
                            let u = mu[i] + ls[i].exp() * e64[r * dim + i];
                            if squash { u.tanh() } else { u }
                        })
                        .collect()
                };
                for r in 0..batch {
                    let (mu, ls) = split(&x, mode, batch, dim, r);
                    let ar = act(&x, r);
                    let want = ref_gauss_logp(&mu, &ls, &ar, squash);
                    assert!(
                        (lp[r] as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
                        "{} vs {want}",
                        lp[r]
                    );
                    for i in 0..dim {
                        assert!((a[r * dim + i] as f64 - ar[i]).abs() < 1e-6);
                    }
                }
                let mut d_out = vec![0.0; out.len()];
                let mut d_ls = vec![0.0; log_std.len()];
                g.rsample_backward(
                    &out,
                    &log_std,
                    &noise,
                    Some(&c),
                    Some(&w),
                    &mut d_out,
                    &mut d_ls,
                )
                .unwrap();
                let fd = fd_grad(&x, 1e-6, |x| {
                    (0..batch)
                        .map(|r| {
                            let (mu, ls) = split(x, mode, batch, dim, r);
                            let ar = act(x, r);
                            let lin: f64 = (0..dim).map(|i| c[r * dim + i] as f64 * ar[i]).sum();
                            lin + w[r] as f64 * ref_gauss_logp(&mu, &ls, &ar, squash)
                        })
                        .sum()
                });
                let got: Vec<f32> = d_out.iter().chain(&d_ls).copied().collect();
                assert_close(
                    &format!("rsample {mode:?} squash={squash}"),
                    &got,
                    &fd,
                    1e-4,
                    1e-4,
                );
            }
        }
    }

    #[test]
    fn gaussian_sampling_moments_mode_and_errors() {
        let g = DiagGaussian::new(1, LogStdMode::StateIndependent).unwrap();
        let mut rng = Rng::seed_from_u64(6);
        let n = 50_000;
        let out = vec![1.5f32; n];
        let mut a = vec![0.0f32; n];
        g.sample(&out, &[(0.5f32).ln()], &mut rng, &mut a).unwrap();
        let mean = a.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let var = a.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            (mean - 1.5).abs() < 0.01 && (var - 0.25).abs() < 0.01,
            "{mean} {var}"
        );
        let mut m = [0.0f32; 2];
        g.with_tanh_squash().mode(&[0.3, -2.0], &mut m).unwrap();
        assert!((m[0] - 0.3f32.tanh()).abs() < 1e-7 && (m[1] - (-2.0f32).tanh()).abs() < 1e-7);
        // Saturated squashed actions give finite log-probs (clamped before atanh).
        let s = g.with_tanh_squash();
        let mut lp = [0.0f32; 2];
        s.log_prob(&[0.0, 0.0], &[0.0], &[1.0, -1.0], &mut lp)
            .unwrap();
        assert!(lp.iter().all(|v| v.is_finite()));
        assert!(
            g.log_prob(&[0.0; 2], &[0.0; 2], &[0.0; 2], &mut lp)
                .is_err()
        );
        assert!(g.log_prob(&[0.0; 2], &[0.0], &[0.0; 3], &mut lp).is_err());
        let d = DiagGaussian::new(2, LogStdMode::StateDependent).unwrap();
        assert!(d.log_prob(&[0.0; 3], &[], &[0.0; 2], &mut lp[..1]).is_err());
        assert!(
            s.backward(
                &[0.0; 2],
                &[0.0],
                &[0.0; 2],
                None,
                Some(&[1.0, 1.0]),
                &mut [0.0; 2],
                &mut [0.0]
            )
            .is_err()
        );
        assert!(DiagGaussian::new(0, LogStdMode::StateDependent).is_err());
    }
}
