//! The multilayer perceptron: [`MlpSpec`] (widths and activations), the flat-buffer
//! [`Mlp`], and the forward/backward kernel shared with [`crate::ActorCritic`].
//!
//! Layout: layer `l` maps `sizes[l]` to `sizes[l + 1]` features with weight `W_l`
//! (`[out, in]`, row-major, PyTorch's `nn.Linear` layout) followed by bias `b_l` (`[out]`),
//! all layers back to back in one flat buffer. Batches are row-major `[batch, features]`.
//!
//! Forward, per layer: `Y = X W_lᵀ`, then one fused pass `Y = act(Y + b_l)` (see
//! [`crate::activation`]). The workspace keeps the input and every layer's post-activation
//! output; the activation derivatives are taken from the outputs.
//!
//! Backward, per layer from the last: `dZ = G ⊙ act'(Y)` fused with `db += Σ_rows dZ`,
//! `dW += dZᵀ X` (gradients accumulate), and `G_prev = dZ W` unless this is the first layer
//! and no input gradient is wanted.
//!
//! Each product goes to `matrixmultiply::sgemm` or to one of the unpacked register-blocked
//! kernels of `gemm.rs`, chosen by layer shape alone (so results are deterministic per
//! shape), from measurements at the CartPole sizes, where packing and sgemm's 16×16 tiles
//! cost more than the products (1- and 2-wide heads, 4-wide inputs, 64×64 weights):
//! - forward: fewer than 16 outputs (policy/value heads) by row dot products; at most
//!   128×128 weights by the unpacked kernel on a cached transpose of `W` (refreshed lazily
//!   after the parameters change); otherwise sgemm;
//! - `dW`: fewer than 16 inputs (the observation layer) as `(dWᵀ) += Xᵀ dZ`, fewer than 16
//!   outputs or at most 128×128 weights directly, by the unpacked kernel; otherwise sgemm;
//! - `dX`: at least 16 inputs and (fewer than 16 outputs or at most 128×128 weights) by the
//!   unpacked kernel; otherwise sgemm.

use std::fmt;

use serde::{Deserialize, Serialize};

use rlforge_core::Rng;

use crate::activation::{Activation, act_backward_rows, bias_act_rows};
use crate::error::{NnError, Result, check_len};
use crate::gemm::{gemm_nn, gemm_nt, gemm_tn, sgemm};
use crate::init;
use crate::module::{Module, Parameters, TensorSpec};

/// The architecture of an MLP: `sizes = [in, h1, ..., out]` and one activation per layer.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpSpec {
    /// Feature counts, input first; at least two entries, all positive.
    pub sizes: Vec<usize>,
    /// The activation after each layer (`sizes.len() - 1` entries).
    pub activations: Vec<Activation>,
}

impl MlpSpec {
    /// `sizes` with `hidden` after every layer but the last and `output` after the last.
    pub fn new(sizes: &[usize], hidden: Activation, output: Activation) -> Self {
        let n = sizes.len().saturating_sub(1);
        let activations = (0..n)
            .map(|l| if l + 1 == n { output } else { hidden })
            .collect();
        Self {
            sizes: sizes.to_vec(),
            activations,
        }
    }

    /// Checks that there is at least one layer, every width is positive, and there is one
    /// activation per layer.
    pub fn validate(&self) -> Result<()> {
        if self.sizes.len() < 2 {
            return Err(NnError::InvalidConfig {
                field: "mlp.sizes",
                value: format!("{:?}", self.sizes),
                expected: "at least two sizes (input and output)",
            });
        }
        if self.sizes.contains(&0) {
            return Err(NnError::InvalidConfig {
                field: "mlp.sizes",
                value: format!("{:?}", self.sizes),
                expected: "every size >= 1",
            });
        }
        check_len(
            "mlp.activations (one per layer)",
            self.sizes.len() - 1,
            self.activations.len(),
        )
    }

    /// The number of layers.
    pub fn num_layers(&self) -> usize {
        self.sizes.len().saturating_sub(1)
    }

    /// Input features.
    pub fn input_dim(&self) -> usize {
        self.sizes.first().copied().unwrap_or(0)
    }

    /// Output features.
    pub fn output_dim(&self) -> usize {
        self.sizes.last().copied().unwrap_or(0)
    }

    /// Weights plus biases.
    pub fn num_params(&self) -> usize {
        self.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
}

/// Where one layer lives in the flat buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerLayout {
    /// Input features.
    pub in_dim: usize,
    /// Output features.
    pub out_dim: usize,
    /// Activation after the layer.
    pub activation: Activation,
    /// Offset of `W` (`[out_dim, in_dim]`) in the network's flat buffer.
    pub weight_offset: usize,
    /// Offset of `b` (`[out_dim]`) in the network's flat buffer.
    pub bias_offset: usize,
}

impl LayerLayout {
    fn weight_range(&self) -> std::ops::Range<usize> {
        self.weight_offset..self.weight_offset + self.in_dim * self.out_dim
    }

    fn bias_range(&self) -> std::ops::Range<usize> {
        self.bias_offset..self.bias_offset + self.out_dim
    }
}

/// The forward/backward machinery of one MLP over an external parameter slice, with its
/// workspace. [`Mlp`] owns one with its buffers; [`crate::ActorCritic`] runs several over
/// sub-slices of one buffer.
#[derive(Clone)]
pub(crate) struct MlpKernel {
    spec: MlpSpec,
    layers: Vec<LayerLayout>,
    num_params: usize,
    /// Rows of the latest forward (0 before any).
    batch: usize,
    /// `acts[0]` = input copy, `acts[l + 1]` = output of layer `l`.
    acts: Vec<Vec<f32>>,
    /// `dZ` of the current layer, `[batch, out]`.
    dz: Vec<f32>,
    /// Gradient w.r.t. the current layer's input, `[batch, in]`.
    gin: Vec<f32>,
    /// `Wᵀ` of each layer (`[in, out]`, at the weight offsets), for small-batch forwards.
    wt: Vec<f32>,
    /// Whether `wt` of each layer matches the parameters.
    wt_valid: Vec<bool>,
    /// `dWᵀ` scratch for layers with few inputs.
    dwt: Vec<f32>,
}

/// Widths below this go to the row-dot / transposed kernels (one 16-lane register block).
const NARROW: usize = 16;
/// Layers with at most this many weights (64 KiB, L1/L2-resident) use the unpacked kernels;
/// larger ones go to sgemm, whose cache blocking pays off there.
const SMALL_LAYER: usize = 128 * 128;

impl MlpKernel {
    pub(crate) fn new(spec: MlpSpec) -> Result<Self> {
        spec.validate()?;
        let mut layers = Vec::with_capacity(spec.num_layers());
        let mut off = 0;
        for (l, w) in spec.sizes.windows(2).enumerate() {
            let (i, o) = (w[0], w[1]);
            layers.push(LayerLayout {
                in_dim: i,
                out_dim: o,
                activation: spec.activations[l],
                weight_offset: off,
                bias_offset: off + i * o,
            });
            off += i * o + o;
        }
        Ok(Self {
            acts: vec![Vec::new(); spec.sizes.len()],
            spec,
            layers,
            num_params: off,
            batch: 0,
            dz: Vec::new(),
            gin: Vec::new(),
            wt: Vec::new(),
            wt_valid: Vec::new(),
            dwt: Vec::new(),
        })
    }

    /// Marks the cached weight transposes stale: call whenever the parameters may change.
    pub(crate) fn invalidate_weights(&mut self) {
        self.wt_valid.clear();
    }

    pub(crate) fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    pub(crate) fn layers(&self) -> &[LayerLayout] {
        &self.layers
    }

    pub(crate) fn num_params(&self) -> usize {
        self.num_params
    }

    pub(crate) fn batch(&self) -> usize {
        self.batch
    }

    pub(crate) fn output(&self) -> &[f32] {
        let n = self.batch * self.spec.output_dim();
        &self.acts[self.layers.len()][..n]
    }

    /// Grows the workspace to `batch` rows (never shrinks, so steady state allocates nothing).
    fn reserve(&mut self, batch: usize) {
        for (buf, &width) in self.acts.iter_mut().zip(&self.spec.sizes) {
            if buf.len() < batch * width {
                buf.resize(batch * width, 0.0);
            }
        }
        let max_out = self.spec.sizes[1..].iter().copied().max().unwrap_or(0);
        let max_in = self.spec.sizes[..self.spec.sizes.len() - 1]
            .iter()
            .copied()
            .max()
            .unwrap_or(0);
        if self.dz.len() < batch * max_out {
            self.dz.resize(batch * max_out, 0.0);
        }
        if self.gin.len() < batch * max_in {
            self.gin.resize(batch * max_in, 0.0);
        }
    }

    pub(crate) fn forward(
        &mut self,
        params: &[f32],
        input: &[f32],
        batch: usize,
    ) -> Result<&[f32]> {
        check_len("mlp params", self.num_params, params.len())?;
        check_len(
            "Mlp::forward input",
            batch * self.spec.input_dim(),
            input.len(),
        )?;
        self.reserve(batch);
        self.batch = batch;
        self.acts[0][..input.len()].copy_from_slice(input);
        if self.wt_valid.len() != self.layers.len() {
            self.wt_valid = vec![false; self.layers.len()];
            self.wt.resize(self.num_params, 0.0);
        }
        for (l, layer) in self.layers.iter().enumerate() {
            let (i, o) = (layer.in_dim, layer.out_dim);
            let (before, after) = self.acts.split_at_mut(l + 1);
            let x = &before[l][..batch * i];
            let y = &mut after[0][..batch * o];
            let w = &params[layer.weight_range()];
            if o < NARROW {
                // Y[b, j] = dot(X[b, :], W[j, :]).
                gemm_nt(batch, i, o, x, w, y);
            } else if i * o <= SMALL_LAYER {
                let wt = &mut self.wt[layer.weight_range()];
                if !self.wt_valid[l] {
                    transpose(w, o, i, wt);
                    self.wt_valid[l] = true;
                }
                gemm_nn(batch, i, o, x, wt, y, false);
            } else {
                // Y[b, j] = Σ_k X[b, k] W[j, k]: B = Wᵀ, element (k, j) at j*in + k.
                sgemm(batch, i, o, x, i, 1, w, 1, i, 0.0, y, o, 1);
            }
            bias_act_rows(y, &params[layer.bias_range()], layer.activation);
        }
        Ok(self.output())
    }

    pub(crate) fn backward(
        &mut self,
        params: &[f32],
        grads: &mut [f32],
        grad_out: &[f32],
        grad_input: Option<&mut [f32]>,
    ) -> Result<()> {
        check_len("mlp params", self.num_params, params.len())?;
        check_len("mlp grads", self.num_params, grads.len())?;
        if self.batch == 0 {
            return Err(NnError::BackwardBeforeForward { what: "Mlp" });
        }
        let batch = self.batch;
        check_len(
            "Mlp::backward grad_out",
            batch * self.spec.output_dim(),
            grad_out.len(),
        )?;
        if let Some(gi) = &grad_input {
            check_len(
                "Mlp::backward grad_input",
                batch * self.spec.input_dim(),
                gi.len(),
            )?;
        }
        let mut grad_input = grad_input;
        for l in (0..self.layers.len()).rev() {
            let layer = self.layers[l];
            let (i, o) = (layer.in_dim, layer.out_dim);
            let y = &self.acts[l + 1][..batch * o];
            let x = &self.acts[l][..batch * i];
            let dz = &mut self.dz[..batch * o];
            {
                let g: &[f32] = if l + 1 == self.layers.len() {
                    grad_out
                } else {
                    &self.gin[..batch * o]
                };
                let (wg, bg) =
                    grads[layer.weight_offset..layer.bias_offset + o].split_at_mut(i * o);
                act_backward_rows(g, y, dz, bg, layer.activation);
                // dW[j, k] += Σ_b dZ[b, j] X[b, k].
                if i < NARROW {
                    // As dWᵀ [in, out] += Xᵀ dZ, then added transposed.
                    self.dwt.clear();
                    self.dwt.resize(i * o, 0.0);
                    gemm_tn(i, batch, o, x, dz, &mut self.dwt);
                    for j in 0..o {
                        for k in 0..i {
                            wg[j * i + k] += self.dwt[k * o + j];
                        }
                    }
                } else if o < NARROW || i * o <= SMALL_LAYER {
                    gemm_tn(o, batch, i, dz, x, wg);
                } else {
                    // A = dZᵀ (element (j, b) at b*o + j).
                    sgemm(o, batch, i, dz, 1, o, x, i, 1, 1.0, wg, i, 1);
                }
            }
            let w = &params[layer.weight_range()];
            // G_prev[b, k] = Σ_j dZ[b, j] W[j, k].
            let dst: Option<&mut [f32]> = if l > 0 {
                Some(&mut self.gin[..batch * i])
            } else {
                grad_input.as_deref_mut()
            };
            if let Some(dst) = dst {
                if i >= NARROW && (o < NARROW || i * o <= SMALL_LAYER) {
                    gemm_nn(batch, o, i, dz, w, dst, false);
                } else {
                    sgemm(batch, o, i, dz, o, 1, w, i, 1, 0.0, dst, i, 1);
                }
            }
        }
        Ok(())
    }

    /// Tensor names `"{prefix}layers.{l}.weight"` / `".bias"`, offsets shifted by `base`.
    pub(crate) fn tensors(&self, prefix: &str, base: usize) -> Vec<TensorSpec> {
        let mut out = Vec::with_capacity(2 * self.layers.len());
        for (l, layer) in self.layers.iter().enumerate() {
            out.push(TensorSpec {
                name: format!("{prefix}layers.{l}.weight"),
                shape: vec![layer.out_dim, layer.in_dim],
                offset: base + layer.weight_offset,
            });
            out.push(TensorSpec {
                name: format!("{prefix}layers.{l}.bias"),
                shape: vec![layer.out_dim],
                offset: base + layer.bias_offset,
            });
        }
        out
    }

    /// Orthogonal weights with per-layer `gains`, zero biases.
    pub(crate) fn init_orthogonal(
        &self,
        params: &mut [f32],
        gains: &[f64],
        rng: &mut Rng,
    ) -> Result<()> {
        check_len(
            "orthogonal init gains (one per layer)",
            self.layers.len(),
            gains.len(),
        )?;
        for (layer, &gain) in self.layers.iter().zip(gains) {
            init::orthogonal(
                &mut params[layer.weight_range()],
                layer.out_dim,
                layer.in_dim,
                gain,
                rng,
            );
            params[layer.bias_range()].fill(0.0);
        }
        Ok(())
    }

    pub(crate) fn init_torch_default(&self, params: &mut [f32], rng: &mut Rng) {
        for layer in &self.layers {
            let (w, b) = params[layer.weight_offset..layer.bias_offset + layer.out_dim]
                .split_at_mut(layer.in_dim * layer.out_dim);
            init::torch_default_linear(w, b, layer.in_dim, rng);
        }
    }
}

/// `dst` (`[cols, rows]`) = transpose of `src` (`[rows, cols]`), in 16×16 tiles so both sides
/// stay within a few cache lines; full tiles by AVX register transposes when the CPU has
/// AVX (a pure permutation: every path gives the same values).
fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    const T: usize = 16;
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    #[cfg(target_arch = "x86_64")]
    let avx = std::arch::is_x86_feature_detected!("avx");
    for r0 in (0..rows).step_by(T) {
        let r1 = (r0 + T).min(rows);
        for c0 in (0..cols).step_by(T) {
            let c1 = (c0 + T).min(cols);
            if r1 - r0 == T && c1 - c0 == T {
                #[cfg(target_arch = "x86_64")]
                if avx {
                    // SAFETY: the CPU has AVX (checked above); rows r0..r0+16 and
                    // columns c0..c0+16 of `src` (`rows * cols` values) and rows c0..c0+16,
                    // columns r0..r0+16 of `dst` (`cols * rows` values) are in bounds.
                    unsafe {
                        transpose16_avx(
                            src.as_ptr().add(r0 * cols + c0),
                            cols,
                            dst.as_mut_ptr().add(c0 * rows + r0),
                            rows,
                        );
                    }
                    continue;
                }
                // Full tile through a fixed-size buffer: no bounds checks in the shuffle.
                let mut tile = [[0.0f32; T]; T];
                for (r, row) in tile.iter_mut().enumerate() {
                    row.copy_from_slice(&src[(r0 + r) * cols + c0..(r0 + r) * cols + c0 + T]);
                }
                for c in 0..T {
                    let d = &mut dst[(c0 + c) * rows + r0..(c0 + c) * rows + r0 + T];
                    for (r, x) in d.iter_mut().enumerate() {
                        *x = tile[r][c];
                    }
                }
                continue;
            }
            for c in c0..c1 {
                let drow = &mut dst[c * rows + r0..c * rows + r1];
                for (d, r) in drow.iter_mut().zip(r0..r1) {
                    *d = src[r * cols + c];
                }
            }
        }
    }
}

/// Transposes the 16×16 tile at `src` (row stride `ss`) into `dst` (row stride `ds`) as
/// four 8×8 register transposes.
///
/// # Safety
/// The CPU must support AVX; the 16 rows of 16 values at `src` and at `dst` must be
/// readable / writable.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn transpose16_avx(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
    for (bi, bj) in [(0, 0), (0, 8), (8, 0), (8, 8)] {
        // SAFETY: block (bi, bj) of the tile is within the caller's 16×16 bounds, and the
        // caller guarantees AVX.
        unsafe { transpose8_avx(src.add(bi * ss + bj), ss, dst.add(bj * ds + bi), ds) };
    }
}

/// The 8×8 register transpose (32-bit unpacks, 64-bit shuffles, 128-bit lane swaps).
///
/// # Safety
/// As [`transpose16_avx`], for 8 rows of 8 values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(unused_unsafe)] // the intrinsics are safe in `target_feature` code on newer Rust
unsafe fn transpose8_avx(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
    use std::arch::x86_64::*;
    // SAFETY: the caller guarantees AVX and the bounds of the 8 rows at `src` and `dst`.
    unsafe {
        let r: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(src.add(i * ss)));
        let t: [__m256; 8] = std::array::from_fn(|i| {
            let (a, b) = (r[i / 2 * 2], r[i / 2 * 2 + 1]);
            if i % 2 == 0 {
                _mm256_unpacklo_ps(a, b)
            } else {
                _mm256_unpackhi_ps(a, b)
            }
        });
        // u[k] (k < 4) and u[4 + k]: columns k and 4 + k ... of rows 0-3 / 4-7, per lane.
        let u = [
            _mm256_shuffle_ps::<0x44>(t[0], t[2]),
            _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
            _mm256_shuffle_ps::<0x44>(t[1], t[3]),
            _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
            _mm256_shuffle_ps::<0x44>(t[4], t[6]),
            _mm256_shuffle_ps::<0xEE>(t[4], t[6]),
            _mm256_shuffle_ps::<0x44>(t[5], t[7]),
            _mm256_shuffle_ps::<0xEE>(t[5], t[7]),
        ];
        for k in 0..4 {
            _mm256_storeu_ps(
                dst.add(k * ds),
                _mm256_permute2f128_ps::<0x20>(u[k], u[4 + k]),
            );
            _mm256_storeu_ps(
                dst.add((k + 4) * ds),
                _mm256_permute2f128_ps::<0x31>(u[k], u[4 + k]),
            );
        }
    }
}

/// Gains `[sqrt(2), ..., sqrt(2), output_gain]`, SB3/CleanRL's orthogonal init.
pub(crate) fn rl_gains(num_layers: usize, output_gain: f64) -> Vec<f64> {
    (0..num_layers)
        .map(|l| {
            if l + 1 == num_layers {
                output_gain
            } else {
                init::HIDDEN_GAIN
            }
        })
        .collect()
}

/// A multilayer perceptron with its own flat parameter and gradient buffers.
#[derive(Clone)]
pub struct Mlp {
    kernel: MlpKernel,
    params: Vec<f32>,
    grads: Vec<f32>,
}

impl fmt::Debug for Mlp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mlp")
            .field("spec", &self.kernel.spec)
            .field("num_params", &self.params.len())
            .finish_non_exhaustive()
    }
}

impl Mlp {
    /// An MLP of this architecture with all parameters zero (initialise it next).
    pub fn new(spec: MlpSpec) -> Result<Self> {
        let kernel = MlpKernel::new(spec)?;
        let n = kernel.num_params();
        Ok(Self {
            kernel,
            params: vec![0.0; n],
            grads: vec![0.0; n],
        })
    }

    /// SB3/CleanRL's policy-gradient init: orthogonal weights with gain `sqrt(2)` on hidden
    /// layers and `output_gain` on the last (0.01 for a policy head, 1 for a value head),
    /// zero biases.
    pub fn new_orthogonal(spec: MlpSpec, output_gain: f64, rng: &mut Rng) -> Result<Self> {
        let mut m = Self::new(spec)?;
        let gains = rl_gains(m.kernel.layers().len(), output_gain);
        m.kernel.init_orthogonal(&mut m.params, &gains, rng)?;
        Ok(m)
    }

    /// Re-initialises with orthogonal weights of per-layer `gains` and zero biases.
    pub fn init_orthogonal(&mut self, gains: &[f64], rng: &mut Rng) -> Result<()> {
        self.kernel.invalidate_weights();
        self.kernel.init_orthogonal(&mut self.params, gains, rng)
    }

    /// Re-initialises as PyTorch's default `nn.Linear` (uniform `±1/sqrt(fan_in)` weights
    /// and biases), layer by layer.
    pub fn init_torch_default(&mut self, rng: &mut Rng) {
        self.kernel.invalidate_weights();
        self.kernel.init_torch_default(&mut self.params, rng);
    }

    /// The architecture.
    pub fn spec(&self) -> &MlpSpec {
        self.kernel.spec()
    }

    /// Where each layer's weight and bias sit in the flat buffer.
    pub fn layers(&self) -> &[LayerLayout] {
        self.kernel.layers()
    }

    /// Rows of the latest forward pass (0 before any).
    pub fn batch(&self) -> usize {
        self.kernel.batch()
    }

    /// The output of the latest forward pass.
    pub fn output(&self) -> &[f32] {
        self.kernel.output()
    }
}

impl Parameters for Mlp {
    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        self.kernel.invalidate_weights();
        &mut self.params
    }
    fn grads(&self) -> &[f32] {
        &self.grads
    }
    fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }
    fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        self.kernel.invalidate_weights();
        (&mut self.params, &mut self.grads)
    }
    fn tensors(&self) -> Vec<TensorSpec> {
        self.kernel.tensors("", 0)
    }
}

impl Module for Mlp {
    fn input_dim(&self) -> usize {
        self.kernel.spec().input_dim()
    }
    fn output_dim(&self) -> usize {
        self.kernel.spec().output_dim()
    }
    fn forward(&mut self, input: &[f32], batch: usize) -> Result<&[f32]> {
        self.kernel.forward(&self.params, input, batch)
    }
    fn backward(&mut self, grad_out: &[f32], grad_input: Option<&mut [f32]>) -> Result<()> {
        self.kernel
            .backward(&self.params, &mut self.grads, grad_out, grad_input)
    }
}

/// Test helpers shared by this crate's unit tests: an independent f64 MLP and finite
/// differences on it.
#[cfg(test)]
pub(crate) mod reference {
    use super::*;

    /// Plain-loop f64 forward of the MLP with `params` (exact `tanh`), `[batch, out]`.
    pub(crate) fn forward_f64(
        spec: &MlpSpec,
        params: &[f64],
        input: &[f64],
        batch: usize,
    ) -> Vec<f64> {
        let mut x = input.to_vec();
        let mut off = 0;
        for (l, w) in spec.sizes.windows(2).enumerate() {
            let (i, o) = (w[0], w[1]);
            let (wt, b) = (
                &params[off..off + i * o],
                &params[off + i * o..off + i * o + o],
            );
            off += i * o + o;
            let mut y = vec![0.0; batch * o];
            for r in 0..batch {
                for j in 0..o {
                    let z = b[j] + (0..i).map(|k| x[r * i + k] * wt[j * i + k]).sum::<f64>();
                    y[r * o + j] = match spec.activations[l] {
                        Activation::Tanh => z.tanh(),
                        Activation::Relu => z.max(0.0),
                        Activation::Identity => z,
                    };
                }
            }
            x = y;
        }
        x
    }

    /// Central finite differences (step `h`, in f64) of `f` at `x`.
    pub(crate) fn fd_grad(x: &[f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
        let mut xp = x.to_vec();
        (0..x.len())
            .map(|i| {
                xp[i] = x[i] + h;
                let fp = f(&xp);
                xp[i] = x[i] - h;
                let fm = f(&xp);
                xp[i] = x[i];
                (fp - fm) / (2.0 * h)
            })
            .collect()
    }

    /// Asserts `|a - b| <= atol + rtol |b|` elementwise.
    pub(crate) fn assert_close(what: &str, a: &[f32], b: &[f64], atol: f64, rtol: f64) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x as f64 - y).abs() <= atol + rtol * y.abs(),
                "{what}[{i}]: {x:e} vs reference {y:e}"
            );
        }
    }

    pub(crate) fn random_vec(n: usize, scale: f64, rng: &mut Rng) -> Vec<f32> {
        (0..n).map(|_| (rng.normal() * scale) as f32).collect()
    }

    pub(crate) fn to_f64(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&x| x as f64).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::reference::*;
    use super::*;

    fn spec(act: Activation) -> MlpSpec {
        MlpSpec::new(&[3, 7, 5, 2], act, Activation::Identity)
    }

    /// Backward of L = Σ c ⊙ out against central differences of the f64 reference, for the
    /// parameters and for the input, for every activation (and a non-identity output layer),
    /// on narrow and wide layers at small and large batches (every kernel path).
    #[test]
    fn backward_matches_finite_differences_for_each_activation() {
        let mut rng = Rng::seed_from_u64(3);
        let acts = [
            (Activation::Tanh, Activation::Identity),
            (Activation::Relu, Activation::Identity),
            (Activation::Identity, Activation::Identity),
            (Activation::Tanh, Activation::Tanh),
            (Activation::Relu, Activation::Relu),
        ];
        let shapes: [(&[usize], usize); 4] = [
            (&[3, 7, 5, 2], 4),
            (&[3, 20, 17, 2], 5),
            (&[3, 20, 17, 2], 21),
            (&[18, 16, 19], 19),
        ];
        for (sizes, batch) in shapes {
            for (hidden, out) in acts {
                let spec = MlpSpec::new(sizes, hidden, out);
                let (n_in, n_out) = (spec.input_dim(), spec.output_dim());
                let mut net = Mlp::new(spec.clone()).unwrap();
                net.init_torch_default(&mut rng);
                let x = random_vec(batch * n_in, 1.0, &mut rng);
                let c = random_vec(batch * n_out, 1.0, &mut rng);
                let y = net.forward(&x, batch).unwrap().to_vec();
                let y_ref = forward_f64(&spec, &to_f64(net.params()), &to_f64(&x), batch);
                assert_close("forward", &y, &y_ref, 2e-6, 2e-6);
                let mut gx = vec![0.0f32; batch * n_in];
                net.zero_grad();
                net.backward(&c, Some(&mut gx)).unwrap();
                let c64 = to_f64(&c);
                let loss = |out: Vec<f64>| out.iter().zip(&c64).map(|(a, b)| a * b).sum::<f64>();
                let p64 = to_f64(net.params());
                let x64 = to_f64(&x);
                let fd_p = fd_grad(&p64, 1e-6, |p| loss(forward_f64(&spec, p, &x64, batch)));
                let fd_x = fd_grad(&x64, 1e-6, |xi| loss(forward_f64(&spec, &p64, xi, batch)));
                let tag = format!("{sizes:?} batch {batch} {hidden:?}/{out:?}");
                assert_close(&format!("{tag} dparams"), net.grads(), &fd_p, 5e-5, 1e-4);
                assert_close(&format!("{tag} dinput"), &gx, &fd_x, 5e-5, 1e-4);
                // Gradients accumulate: a second backward doubles them.
                let g1 = net.grads().to_vec();
                net.backward(&c, None).unwrap();
                for (a, b) in net.grads().iter().zip(&g1) {
                    assert!((a - 2.0 * b).abs() <= 1e-6 * b.abs().max(1.0));
                }
            }
        }
    }

    /// The small-batch path caches Wᵀ; changing the parameters must refresh it.
    #[test]
    fn weight_cache_follows_parameter_changes() {
        let mut rng = Rng::seed_from_u64(12);
        let spec = MlpSpec::new(&[4, 32, 32, 3], Activation::Tanh, Activation::Identity);
        let mut net = Mlp::new_orthogonal(spec.clone(), 1.0, &mut rng).unwrap();
        let x = random_vec(3 * 4, 1.0, &mut rng);
        net.forward(&x, 3).unwrap();
        for p in net.params_mut() {
            *p *= -0.5;
        }
        let y = net.forward(&x, 3).unwrap().to_vec();
        assert_close(
            "after params_mut",
            &y,
            &forward_f64(&spec, &to_f64(net.params()), &to_f64(&x), 3),
            1e-6,
            1e-5,
        );
        let (p, _) = net.params_and_grads_mut();
        p[0] += 1.0;
        let y = net.forward(&x, 3).unwrap().to_vec();
        assert_close(
            "after params_and_grads_mut",
            &y,
            &forward_f64(&spec, &to_f64(net.params()), &to_f64(&x), 3),
            1e-6,
            1e-5,
        );
        net.init_torch_default(&mut rng);
        let y = net.forward(&x, 3).unwrap().to_vec();
        assert_close(
            "after re-init",
            &y,
            &forward_f64(&spec, &to_f64(net.params()), &to_f64(&x), 3),
            1e-6,
            1e-5,
        );
    }

    #[test]
    fn forward_matches_reference_at_many_batch_sizes_and_reuses_workspace() {
        let mut rng = Rng::seed_from_u64(5);
        let spec = MlpSpec::new(&[4, 64, 64, 2], Activation::Tanh, Activation::Identity);
        let mut net = Mlp::new_orthogonal(spec.clone(), 0.01, &mut rng).unwrap();
        // Non-zero biases so the bias path is exercised.
        for l in net.layers().to_vec() {
            for b in &mut net.params_mut()[l.bias_offset..l.bias_offset + l.out_dim] {
                *b = (rng.normal() * 0.1) as f32;
            }
        }
        for batch in [1usize, 8, 33, 64, 257, 8] {
            let x = random_vec(batch * 4, 1.0, &mut rng);
            let y = net.forward(&x, batch).unwrap().to_vec();
            let y_ref = forward_f64(&spec, &to_f64(net.params()), &to_f64(&x), batch);
            assert_close(&format!("batch {batch}"), &y, &y_ref, 1e-6, 1e-5);
        }
        // Deterministic: same input, bit-identical output.
        let x = random_vec(64 * 4, 1.0, &mut rng);
        let a = net.forward(&x, 64).unwrap().to_vec();
        let b = net.forward(&x, 64).unwrap().to_vec();
        assert_eq!(a, b);
    }

    #[test]
    fn orthogonal_rl_init_gains_and_zero_biases() {
        let mut rng = Rng::seed_from_u64(9);
        let net = Mlp::new_orthogonal(spec(Activation::Tanh), 0.01, &mut rng).unwrap();
        let layers = net.layers().to_vec();
        for (l, layer) in layers.iter().enumerate() {
            let w = &net.params()[layer.weight_offset..layer.bias_offset];
            let b = &net.params()[layer.bias_offset..layer.bias_offset + layer.out_dim];
            assert!(b.iter().all(|&v| v == 0.0));
            let gain = if l + 1 == layers.len() {
                0.01
            } else {
                std::f64::consts::SQRT_2
            };
            // Frobenius norm² of a scaled partial isometry = gain² · min(rows, cols).
            let fro: f64 = w.iter().map(|&v| v as f64 * v as f64).sum();
            let k = layer.in_dim.min(layer.out_dim) as f64;
            assert!(
                (fro - gain * gain * k).abs() < 1e-5 * gain * gain * k,
                "layer {l}"
            );
        }
    }

    #[test]
    fn bad_shapes_are_errors_not_panics() {
        let mut net = Mlp::new(spec(Activation::Relu)).unwrap();
        let err = net.backward(&[0.0; 2], None).unwrap_err();
        assert!(matches!(err, NnError::BackwardBeforeForward { .. }));
        let err = net.forward(&[0.0; 5], 2).unwrap_err();
        assert!(
            matches!(
                err,
                NnError::Length {
                    expected: 6,
                    found: 5,
                    ..
                }
            ),
            "{err}"
        );
        net.forward(&[0.0; 6], 2).unwrap();
        assert!(net.backward(&[0.0; 3], None).is_err());
        assert!(net.backward(&[0.0; 4], Some(&mut [0.0; 5])).is_err());
        assert!(Mlp::new(MlpSpec::new(&[3], Activation::Tanh, Activation::Tanh)).is_err());
        assert!(Mlp::new(MlpSpec::new(&[3, 0, 2], Activation::Tanh, Activation::Tanh)).is_err());
        let bad = MlpSpec {
            sizes: vec![2, 2],
            activations: vec![],
        };
        assert!(Mlp::new(bad).is_err());
        let mut m = Mlp::new(spec(Activation::Tanh)).unwrap();
        assert!(
            m.init_orthogonal(&[1.0], &mut Rng::seed_from_u64(0))
                .is_err()
        );
    }

    #[test]
    fn tensors_tile_the_flat_buffer() {
        let net = Mlp::new(spec(Activation::Tanh)).unwrap();
        let t = net.tensors();
        assert_eq!(t[0].name, "layers.0.weight");
        assert_eq!(t[0].shape, vec![7, 3]);
        assert_eq!(t[5].name, "layers.2.bias");
        let mut next = 0;
        for s in &t {
            assert_eq!(s.offset, next);
            next += s.len();
        }
        assert_eq!(next, net.num_params());
        assert_eq!(net.num_params(), spec(Activation::Tanh).num_params());
    }

    /// The register transpose equals the plain definition on full and partial tiles.
    #[test]
    fn transpose_matches_definition() {
        for (rows, cols) in [
            (16usize, 16usize),
            (64, 64),
            (64, 4),
            (33, 48),
            (2, 64),
            (48, 17),
        ] {
            let src: Vec<f32> = (0..rows * cols).map(|i| i as f32 * 0.5 - 3.0).collect();
            let mut dst = vec![0.0f32; rows * cols];
            transpose(&src, rows, cols, &mut dst);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(
                        dst[c * rows + r],
                        src[r * cols + c],
                        "{rows}x{cols} at ({r}, {c})"
                    );
                }
            }
        }
    }
}
