//! The narrow interface algorithms program against: [`Parameters`] (one flat parameter buffer
//! with a matching flat gradient buffer, and the names/shapes of the tensors inside it) and
//! [`Module`] (batched forward, backward from the output gradient).
//!
//! Algorithms touch networks only through these traits and flat slices, so another backend
//! (burn, say, behind a feature) can be added by implementing them, without touching the
//! agents. Optimizers ([`crate::optim`]) and gradient clipping work on the flat slices.

use crate::error::Result;

/// One named tensor inside a flat parameter buffer: `shape.iter().product()` values from
/// `offset`, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// Name in checkpoints, e.g. `"layers.0.weight"` (PyTorch's `state_dict` convention).
    pub name: String,
    /// Shape, e.g. `[out, in]` for a linear weight.
    pub shape: Vec<usize>,
    /// Offset of the first value in the flat buffer.
    pub offset: usize,
}

impl TensorSpec {
    /// The number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the tensor has no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The value range in the flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// Something with a flat `f32` parameter buffer and a gradient buffer of the same length.
///
/// Gradients *accumulate* (`+=`) across backward calls, as in PyTorch: call
/// [`Parameters::zero_grad`] before each minibatch.
pub trait Parameters {
    /// All parameters, in the order of [`Parameters::tensors`].
    fn params(&self) -> &[f32];
    /// All parameters, mutable (for optimizers, loading, target-network copies).
    fn params_mut(&mut self) -> &mut [f32];
    /// The accumulated gradients, same layout as [`Parameters::params`].
    fn grads(&self) -> &[f32];
    /// The accumulated gradients, mutable (for clipping, or adding a gradient computed
    /// elsewhere, e.g. an A3C worker's).
    fn grads_mut(&mut self) -> &mut [f32];
    /// Both buffers at once, for `clip_grad_norm(g, ..)` then `optimizer.step(p, g)`.
    fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]);
    /// The named tensors making up the flat buffer (for checkpoints); they tile it exactly.
    fn tensors(&self) -> Vec<TensorSpec>;
    /// Sets every gradient to zero.
    fn zero_grad(&mut self) {
        self.grads_mut().fill(0.0);
    }
    /// The number of parameters.
    fn num_params(&self) -> usize {
        self.params().len()
    }
}

/// A network mapping row-major `[batch, input_dim]` to `[batch, output_dim]`.
///
/// `forward` caches what `backward` needs in a workspace owned by the module (reused across
/// calls: no allocation once it has seen the largest batch); `backward` uses the cache of
/// the latest `forward`.
pub trait Module: Parameters {
    /// Features per input row.
    fn input_dim(&self) -> usize;
    /// Features per output row.
    fn output_dim(&self) -> usize;
    /// Forward pass over `batch` rows of `input` (`batch * input_dim` values); returns the
    /// `[batch, output_dim]` output, valid until the next call.
    fn forward(&mut self, input: &[f32], batch: usize) -> Result<&[f32]>;
    /// Backward pass from `grad_out = dL/d(output)` (`batch * output_dim` values, for the
    /// batch of the latest `forward`): adds `dL/dθ` into the gradient buffer and, when
    /// `grad_input` is given (`batch * input_dim` values), overwrites it with `dL/d(input)`.
    fn backward(&mut self, grad_out: &[f32], grad_input: Option<&mut [f32]>) -> Result<()>;
}
