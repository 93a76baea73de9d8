//! Optimizers on flat parameter/gradient slices (Adam, RMSprop in PyTorch and TF/SB3 style,
//! SGD with momentum), global-norm gradient clipping and learning-rate schedules.
//!
//! Each optimizer follows its PyTorch reference line by line, in f32 with the same operation
//! order, so a trajectory matches PyTorch's to rounding (the tests check four steps against
//! numbers printed by PyTorch, see `scripts/torch_reference.py`):
//! - [`Adam`]: `torch/optim/adam.py` `_single_tensor_adam` (`m.lerp_(g, 1-β1)`,
//!   `v = β2 v + (1-β2) g²`, `p -= lr/(1-β1^t) · m / (sqrt(v)/sqrt(1-β2^t) + eps)`).
//! - [`RmsProp`] with [`RmsPropStyle::Torch`]: `torch/optim/rmsprop.py` (square average from
//!   zeros, `eps` added after the square root).
//! - [`RmsProp`] with [`RmsPropStyle::TfLike`]: stable-baselines3's
//!   `common/sb2_compat/rmsprop_tf_like.py` `RMSpropTFLike`, which SB3's A2C uses to match
//!   stable-baselines (square average from ones, `eps` inside the square root).
//! - [`Sgd`]: `torch/optim/sgd.py` (the first momentum buffer is the gradient itself).
//!
//! Optimizer state (moments, step count, config) is `serde`-serialisable for checkpoints.

use serde::{Deserialize, Serialize};

use crate::activation::multiversion;
use crate::error::{NnError, Result, check_len};

/// A first-order optimizer updating a flat parameter slice from a flat gradient slice.
pub trait Optimizer {
    /// One update. `params` and `grads` must both have the length the optimizer was built
    /// for, else [`NnError::Length`] (nothing is changed then).
    fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()>;
    /// The current learning rate.
    fn lr(&self) -> f64;
    /// Sets the learning rate used by the following steps (for schedules).
    fn set_lr(&mut self, lr: f64);
    /// The number of steps taken so far.
    fn steps(&self) -> u64;
}

fn check_unit_interval(field: &'static str, v: f64) -> Result<()> {
    if (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(NnError::InvalidConfig {
            field,
            value: v.to_string(),
            expected: "a value in [0, 1)",
        })
    }
}

fn check_non_negative(field: &'static str, v: f64) -> Result<()> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(NnError::InvalidConfig {
            field,
            value: v.to_string(),
            expected: "a finite value >= 0",
        })
    }
}

fn check_step_lengths(n: usize, params: &[f32], grads: &[f32]) -> Result<()> {
    check_len("optimizer step params", n, params.len())?;
    check_len("optimizer step grads", n, grads.len())
}

/// PyTorch's `lerp_` for a float tensor: `a + w (b - a)` when `w < 0.5`, else
/// `b - (b - a)(1 - w)`.
#[inline(always)]
fn lerp(a: f32, b: f32, w: f32) -> f32 {
    if w < 0.5 {
        a + w * (b - a)
    } else {
        b - (b - a) * (1.0 - w)
    }
}

/// Hyperparameters of [`Adam`]; defaults are PyTorch's (`lr 1e-3, betas (0.9, 0.999),
/// eps 1e-8`). CleanRL's PPO uses `eps = 1e-5` ([`AdamConfig::cleanrl`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first-moment average.
    pub beta1: f64,
    /// Decay of the second-moment average.
    pub beta2: f64,
    /// Added to `sqrt(v_hat)` in the denominator.
    pub eps: f64,
    /// L2 penalty added to the gradient (`g += wd · p`, PyTorch's Adam, not AdamW).
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

impl AdamConfig {
    /// CleanRL's PPO optimizer: `Adam(lr, eps=1e-5)`.
    pub fn cleanrl(lr: f64) -> Self {
        Self {
            lr,
            eps: 1e-5,
            ..Self::default()
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("adam.lr", self.lr)?;
        check_unit_interval("adam.beta1", self.beta1)?;
        check_unit_interval("adam.beta2", self.beta2)?;
        check_non_negative("adam.eps", self.eps)?;
        check_non_negative("adam.weight_decay", self.weight_decay)
    }
}

/// Adam (Kingma & Ba 2015) exactly as PyTorch's default single-tensor implementation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Adam {
    config: AdamConfig,
    step: u64,
    exp_avg: Vec<f32>,
    exp_avg_sq: Vec<f32>,
}

impl Adam {
    /// An Adam optimizer for `num_params` parameters, moments at zero.
    pub fn new(config: AdamConfig, num_params: usize) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            step: 0,
            exp_avg: vec![0.0; num_params],
            exp_avg_sq: vec![0.0; num_params],
        })
    }

    /// The hyperparameters (with the current learning rate).
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// The first-moment average `m`.
    pub fn exp_avg(&self) -> &[f32] {
        &self.exp_avg
    }

    /// The second-moment average `v`.
    pub fn exp_avg_sq(&self) -> &[f32] {
        &self.exp_avg_sq
    }
}

/// The step counter and hyperparameters of an [`Adam`], borrowed apart from its moments
/// by [`Adam::split_mut`] (so the moments can be split between threads while the caller
/// starts the steps).
#[derive(Debug)]
pub struct AdamSteps<'a> {
    config: &'a AdamConfig,
    step: &'a mut u64,
}

impl AdamSteps<'_> {
    /// Starts step `t + 1` (increments the step count) and returns its scalars, to be
    /// applied with [`AdamStep::apply`] to the whole buffer or to disjoint parts of it
    /// (e.g. the actor's and the critic's parameters on two threads): the update is
    /// elementwise, so any split gives the same bits as [`Optimizer::step`].
    pub fn begin_step(&mut self) -> AdamStep {
        let c = self.config;
        *self.step += 1;
        let t = *self.step as f64;
        // Scalars computed in f64 as in Python, then used as f32 scalars like torch's kernels.
        let bias_correction1 = 1.0 - c.beta1.powf(t);
        let bias_correction2_sqrt = (1.0 - c.beta2.powf(t)).sqrt();
        AdamStep {
            neg_step_size: (-(c.lr / bias_correction1)) as f32,
            bc2_sqrt: bias_correction2_sqrt as f32,
            w1: (1.0 - c.beta1) as f32,
            beta2: c.beta2 as f32,
            w2: (1.0 - c.beta2) as f32,
            eps: c.eps as f32,
            wd: c.weight_decay as f32,
        }
    }
}

impl Adam {
    /// The step counter (see [`AdamSteps::begin_step`]) and the moment buffers `(m, v)`,
    /// mutable, to split alongside the parameters for [`AdamStep::apply`].
    pub fn split_mut(&mut self) -> (AdamSteps<'_>, &mut [f32], &mut [f32]) {
        (
            AdamSteps {
                config: &self.config,
                step: &mut self.step,
            },
            &mut self.exp_avg,
            &mut self.exp_avg_sq,
        )
    }
}

impl Optimizer for Adam {
    fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()> {
        check_step_lengths(self.exp_avg.len(), params, grads)?;
        let (mut steps, m, v) = self.split_mut();
        steps.begin_step().apply(params, grads, m, v)
    }

    fn lr(&self) -> f64 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    fn steps(&self) -> u64 {
        self.step
    }
}

/// The scalars of one Adam step ([`AdamSteps::begin_step`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    neg_step_size: f32,
    bc2_sqrt: f32,
    w1: f32,
    beta2: f32,
    w2: f32,
    eps: f32,
    wd: f32,
}

impl AdamStep {
    /// Applies the step to `params` with `grads` and the matching slices of the moments
    /// (all four the same length, else [`NnError::Length`] and nothing changes).
    pub fn apply(
        &self,
        params: &mut [f32],
        grads: &[f32],
        exp_avg: &mut [f32],
        exp_avg_sq: &mut [f32],
    ) -> Result<()> {
        let n = params.len();
        check_len("Adam step grads", n, grads.len())?;
        check_len("Adam step exp_avg", n, exp_avg.len())?;
        check_len("Adam step exp_avg_sq", n, exp_avg_sq.len())?;
        adam_update(params, grads, exp_avg, exp_avg_sq, self);
        Ok(())
    }
}

multiversion!(fn adam_update(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], sc: &AdamStep) => adam_update_impl);

#[inline(always)]
fn adam_update_impl(
    params: &mut [f32],
    grads: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    sc: &AdamStep,
) {
    let n = params.len();
    let (grads, m, v) = (&grads[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        let p = params[i];
        let g = if sc.wd != 0.0 {
            grads[i] + sc.wd * p
        } else {
            grads[i]
        };
        let mi = lerp(m[i], g, sc.w1);
        let vi = v[i] * sc.beta2 + sc.w2 * g * g;
        m[i] = mi;
        v[i] = vi;
        let denom = vi.sqrt() / sc.bc2_sqrt + sc.eps;
        params[i] = p + sc.neg_step_size * mi / denom;
    }
}

/// Which RMSprop variant: where `eps` goes and how the square average starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RmsPropStyle {
    /// PyTorch's `torch.optim.RMSprop`: square average starts at 0,
    /// `avg = sqrt(sq) + eps`.
    Torch,
    /// stable-baselines3's `RMSpropTFLike` (used by SB3's A2C): square average starts at 1,
    /// `avg = sqrt(sq + eps)`.
    TfLike,
}

/// Hyperparameters of [`RmsProp`]. Defaults are PyTorch's (`lr 1e-2, alpha 0.99,
/// eps 1e-8`, no momentum, not centered, torch style); [`RmsPropConfig::sb3_a2c`] gives SB3
/// A2C's default (`torch.optim.RMSprop`, `lr 7e-4, alpha 0.99, eps 1e-5`) and
/// [`RmsPropConfig::sb3_a2c_tf_like`] the TF-like variant SB3 offers as an option.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RmsPropConfig {
    /// Learning rate.
    pub lr: f64,
    /// Smoothing constant of the square average.
    pub alpha: f64,
    /// Numerical-stability term (see [`RmsPropStyle`] for where it is added).
    pub eps: f64,
    /// Momentum factor (0 = none).
    pub momentum: f64,
    /// Normalise by an estimate of the gradient variance instead of the second moment.
    pub centered: bool,
    /// L2 penalty added to the gradient.
    pub weight_decay: f64,
    /// PyTorch or TF/SB3 variant.
    pub style: RmsPropStyle,
}

impl Default for RmsPropConfig {
    fn default() -> Self {
        Self {
            lr: 1e-2,
            alpha: 0.99,
            eps: 1e-8,
            momentum: 0.0,
            centered: false,
            weight_decay: 0.0,
            style: RmsPropStyle::Torch,
        }
    }
}

impl RmsPropConfig {
    /// SB3's A2C optimizer with its defaults (`use_rms_prop=True`): `a2c.py` sets
    /// `optimizer_class = th.optim.RMSprop` with `alpha=0.99, eps=rms_prop_eps (1e-5),
    /// weight_decay=0` — PyTorch's RMSprop, `eps` added after the square root, square
    /// average from zeros (SB3's default `learning_rate` is 7e-4).
    pub fn sb3_a2c(lr: f64) -> Self {
        Self {
            lr,
            alpha: 0.99,
            eps: 1e-5,
            style: RmsPropStyle::Torch,
            ..Self::default()
        }
    }

    /// SB3's optional `RMSpropTFLike(alpha=0.99, eps=1e-5)` (passed to A2C as
    /// `policy_kwargs=dict(optimizer_class=RMSpropTFLike, ...)` to match stable-baselines):
    /// `eps` inside the square root, square average from ones.
    pub fn sb3_a2c_tf_like(lr: f64) -> Self {
        Self {
            style: RmsPropStyle::TfLike,
            ..Self::sb3_a2c(lr)
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("rmsprop.lr", self.lr)?;
        check_non_negative("rmsprop.alpha", self.alpha)?;
        check_non_negative("rmsprop.eps", self.eps)?;
        check_non_negative("rmsprop.momentum", self.momentum)?;
        check_non_negative("rmsprop.weight_decay", self.weight_decay)
    }
}

/// RMSprop (Tieleman & Hinton 2012) in PyTorch's or in SB3's TF-like form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RmsProp {
    config: RmsPropConfig,
    step: u64,
    square_avg: Vec<f32>,
    /// Empty unless `momentum > 0`.
    momentum_buffer: Vec<f32>,
    /// Empty unless `centered`.
    grad_avg: Vec<f32>,
}

impl RmsProp {
    /// An RMSprop optimizer for `num_params` parameters.
    pub fn new(config: RmsPropConfig, num_params: usize) -> Result<Self> {
        config.validate()?;
        let init = match config.style {
            RmsPropStyle::Torch => 0.0,
            RmsPropStyle::TfLike => 1.0,
        };
        Ok(Self {
            step: 0,
            square_avg: vec![init; num_params],
            momentum_buffer: if config.momentum > 0.0 {
                vec![0.0; num_params]
            } else {
                Vec::new()
            },
            grad_avg: if config.centered {
                vec![0.0; num_params]
            } else {
                Vec::new()
            },
            config,
        })
    }

    /// The hyperparameters (with the current learning rate).
    pub fn config(&self) -> &RmsPropConfig {
        &self.config
    }

    /// The running average of squared gradients.
    pub fn square_avg(&self) -> &[f32] {
        &self.square_avg
    }
}

impl RmsProp {
    /// The step counter and hyperparameters (see [`RmsPropSteps::begin_step`]) and the
    /// state buffers `(square_avg, momentum_buffer, grad_avg)`, mutable, to split alongside
    /// the parameters for [`RmsPropStep::apply`] (the last two are empty when momentum or
    /// centering is off).
    pub fn split_mut(&mut self) -> (RmsPropSteps<'_>, &mut [f32], &mut [f32], &mut [f32]) {
        (
            RmsPropSteps {
                config: &self.config,
                step: &mut self.step,
            },
            &mut self.square_avg,
            &mut self.momentum_buffer,
            &mut self.grad_avg,
        )
    }
}

/// The step counter and hyperparameters of an [`RmsProp`], borrowed apart from its state
/// by [`RmsProp::split_mut`].
#[derive(Debug)]
pub struct RmsPropSteps<'a> {
    config: &'a RmsPropConfig,
    step: &'a mut u64,
}

impl RmsPropSteps<'_> {
    /// Starts the next step (increments the step count) and returns its scalars, to be
    /// applied to the whole buffer or to disjoint parts of it: the update is elementwise,
    /// so any split gives the same bits as [`Optimizer::step`].
    pub fn begin_step(&mut self) -> RmsPropStep {
        *self.step += 1;
        RmsPropStep {
            config: self.config.clone(),
        }
    }
}

/// The scalars of one RMSprop step ([`RmsPropSteps::begin_step`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RmsPropStep {
    config: RmsPropConfig,
}

impl RmsPropStep {
    /// Applies the step to `params` with `grads` and the matching slices of the state
    /// (`momentum_buffer` and `grad_avg` empty when momentum or centering is off, else the
    /// length of `params`, as is `square_avg`; else [`NnError::Length`] and nothing changes).
    pub fn apply(
        &self,
        params: &mut [f32],
        grads: &[f32],
        square_avg: &mut [f32],
        momentum_buffer: &mut [f32],
        grad_avg: &mut [f32],
    ) -> Result<()> {
        let c = &self.config;
        let n = params.len();
        check_len("RMSprop step grads", n, grads.len())?;
        check_len("RMSprop step square_avg", n, square_avg.len())?;
        let use_momentum = c.momentum > 0.0;
        check_len(
            "RMSprop step momentum_buffer",
            if use_momentum { n } else { 0 },
            momentum_buffer.len(),
        )?;
        check_len(
            "RMSprop step grad_avg",
            if c.centered { n } else { 0 },
            grad_avg.len(),
        )?;
        let alpha = c.alpha as f32;
        let w = (1.0 - c.alpha) as f32;
        let eps = c.eps as f32;
        let neg_lr = (-c.lr) as f32;
        let momentum = c.momentum as f32;
        let wd = c.weight_decay as f32;
        for i in 0..n {
            let g = if wd != 0.0 {
                grads[i] + wd * params[i]
            } else {
                grads[i]
            };
            let sq = square_avg[i] * alpha + w * g * g;
            square_avg[i] = sq;
            let var = if c.centered {
                // torch: grad_avg.lerp_(g, 1-alpha); SB3: mul_(alpha).add_(g, alpha=1-alpha).
                let ga = match c.style {
                    RmsPropStyle::Torch => lerp(grad_avg[i], g, w),
                    RmsPropStyle::TfLike => grad_avg[i] * alpha + w * g,
                };
                grad_avg[i] = ga;
                sq - ga * ga // torch: square_avg.addcmul(grad_avg, grad_avg, value=-1)
            } else {
                sq
            };
            let avg = match c.style {
                RmsPropStyle::Torch => var.sqrt() + eps,
                RmsPropStyle::TfLike => (var + eps).sqrt(),
            };
            if use_momentum {
                let buf = momentum_buffer[i] * momentum + 1.0 * g / avg;
                momentum_buffer[i] = buf;
                params[i] += neg_lr * buf;
            } else {
                params[i] += neg_lr * g / avg;
            }
        }
        Ok(())
    }
}

impl Optimizer for RmsProp {
    fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()> {
        check_step_lengths(self.square_avg.len(), params, grads)?;
        let (mut steps, sq, mom, ga) = self.split_mut();
        steps.begin_step().apply(params, grads, sq, mom, ga)
    }

    fn lr(&self) -> f64 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    fn steps(&self) -> u64 {
        self.step
    }
}

/// Hyperparameters of [`Sgd`] (PyTorch's `torch.optim.SGD`, `dampening = 0`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SgdConfig {
    /// Learning rate.
    pub lr: f64,
    /// Momentum factor (0 = plain SGD).
    pub momentum: f64,
    /// Nesterov momentum (needs `momentum > 0`).
    pub nesterov: bool,
    /// L2 penalty added to the gradient.
    pub weight_decay: f64,
}

impl Default for SgdConfig {
    fn default() -> Self {
        Self {
            lr: 1e-2,
            momentum: 0.0,
            nesterov: false,
            weight_decay: 0.0,
        }
    }
}

impl SgdConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("sgd.lr", self.lr)?;
        check_non_negative("sgd.momentum", self.momentum)?;
        check_non_negative("sgd.weight_decay", self.weight_decay)?;
        if self.nesterov && self.momentum <= 0.0 {
            return Err(NnError::InvalidConfig {
                field: "sgd.nesterov",
                value: "true".into(),
                expected: "false unless momentum > 0",
            });
        }
        Ok(())
    }
}

/// Stochastic gradient descent with optional (Nesterov) momentum, as PyTorch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sgd {
    config: SgdConfig,
    step: u64,
    num_params: usize,
    /// Empty until the first momentum step (torch initialises it to the first gradient).
    momentum_buffer: Vec<f32>,
}

impl Sgd {
    /// An SGD optimizer for `num_params` parameters.
    pub fn new(config: SgdConfig, num_params: usize) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            step: 0,
            num_params,
            momentum_buffer: Vec::new(),
        })
    }

    /// The hyperparameters (with the current learning rate).
    pub fn config(&self) -> &SgdConfig {
        &self.config
    }
}

impl Optimizer for Sgd {
    fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()> {
        check_step_lengths(self.num_params, params, grads)?;
        let c = &self.config;
        let neg_lr = (-c.lr) as f32;
        let momentum = c.momentum as f32;
        let wd = c.weight_decay as f32;
        let first = self.momentum_buffer.is_empty();
        if c.momentum > 0.0 && first {
            self.momentum_buffer = vec![0.0; self.num_params];
        }
        for i in 0..params.len() {
            let mut g = if wd != 0.0 {
                grads[i] + wd * params[i]
            } else {
                grads[i]
            };
            if c.momentum > 0.0 {
                let buf = if first {
                    g
                } else {
                    self.momentum_buffer[i] * momentum + 1.0 * g
                };
                self.momentum_buffer[i] = buf;
                g = if c.nesterov { g + momentum * buf } else { buf };
            }
            params[i] += neg_lr * g;
        }
        self.step += 1;
        Ok(())
    }

    fn lr(&self) -> f64 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    fn steps(&self) -> u64 {
        self.step
    }
}

/// Any of the optimizers, chosen by configuration; serialisable with its state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnyOptimizer {
    /// [`Adam`].
    Adam(Adam),
    /// [`RmsProp`].
    RmsProp(RmsProp),
    /// [`Sgd`].
    Sgd(Sgd),
}

impl AnyOptimizer {
    /// The optimizer's state buffers (Adam: the two moments; RMSprop: the square average,
    /// the momentum and the gradient average; SGD: the momentum), empty ones included.
    pub fn state(&self) -> [&[f32]; 3] {
        match self {
            AnyOptimizer::Adam(o) => [&o.exp_avg, &o.exp_avg_sq, &[]],
            AnyOptimizer::RmsProp(o) => [&o.square_avg, &o.momentum_buffer, &o.grad_avg],
            AnyOptimizer::Sgd(o) => [&o.momentum_buffer, &[], &[]],
        }
    }

    /// [`AnyOptimizer::state`], mutable.
    pub fn state_mut(&mut self) -> [&mut [f32]; 3] {
        match self {
            AnyOptimizer::Adam(o) => [&mut o.exp_avg, &mut o.exp_avg_sq, &mut []],
            AnyOptimizer::RmsProp(o) => {
                [&mut o.square_avg, &mut o.momentum_buffer, &mut o.grad_avg]
            }
            AnyOptimizer::Sgd(o) => [&mut o.momentum_buffer, &mut [], &mut []],
        }
    }
}

impl Optimizer for AnyOptimizer {
    fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()> {
        match self {
            AnyOptimizer::Adam(o) => o.step(params, grads),
            AnyOptimizer::RmsProp(o) => o.step(params, grads),
            AnyOptimizer::Sgd(o) => o.step(params, grads),
        }
    }

    fn lr(&self) -> f64 {
        match self {
            AnyOptimizer::Adam(o) => o.lr(),
            AnyOptimizer::RmsProp(o) => o.lr(),
            AnyOptimizer::Sgd(o) => o.lr(),
        }
    }

    fn set_lr(&mut self, lr: f64) {
        match self {
            AnyOptimizer::Adam(o) => o.set_lr(lr),
            AnyOptimizer::RmsProp(o) => o.set_lr(lr),
            AnyOptimizer::Sgd(o) => o.set_lr(lr),
        }
    }

    fn steps(&self) -> u64 {
        match self {
            AnyOptimizer::Adam(o) => o.steps(),
            AnyOptimizer::RmsProp(o) => o.steps(),
            AnyOptimizer::Sgd(o) => o.steps(),
        }
    }
}

/// Clips `grads` to the global norm `max_norm` (only measures them for `None`) and returns
/// the norm before clipping; a non-finite norm is [`NnError::NonFinite`] (the caller then
/// takes no step).
pub fn clip_checked(grads: &mut [f32], max_norm: Option<f32>) -> Result<f32> {
    let norm = match max_norm {
        Some(m) => clip_grad_norm(grads, m),
        None => global_norm(grads),
    };
    if norm.is_finite() {
        Ok(norm)
    } else {
        Err(NnError::NonFinite {
            what: "gradient norm",
            value: norm as f64,
        })
    }
}

/// Some parameters of a flat buffer (possibly several ranges) with an optimizer of their
/// own: gathered, clipped by their own norm, stepped and scattered back (e.g. an actor's
/// and a critic's parameters with two learning rates, as
/// [`ActorCritic::param_groups`](crate::ActorCritic::param_groups) splits them). The
/// update is elementwise, so the bits are those of the optimizer on the gathered slice.
#[derive(Clone, Debug)]
pub struct GroupOptimizer {
    ranges: Vec<std::ops::Range<usize>>,
    /// The group's optimizer (its state covers the gathered parameters).
    pub optimizer: AnyOptimizer,
    params: Vec<f32>,
    grads: Vec<f32>,
}

impl GroupOptimizer {
    /// A group over `ranges` of the flat buffer; `make` builds its optimizer for the
    /// group's number of parameters.
    pub fn new(
        ranges: Vec<std::ops::Range<usize>>,
        make: impl FnOnce(usize) -> Result<AnyOptimizer>,
    ) -> Result<Self> {
        let len = ranges.iter().map(|r| r.len()).sum();
        Ok(Self {
            ranges,
            optimizer: make(len)?,
            params: vec![0.0; len],
            grads: vec![0.0; len],
        })
    }

    /// The group's ranges of the flat buffer.
    pub fn ranges(&self) -> &[std::ops::Range<usize>] {
        &self.ranges
    }

    /// Clips the group's gradient to `max_norm` (if any), takes one optimizer step on the
    /// group's parameters in `params` and returns the norm before clipping; a non-finite
    /// norm is [`NnError::NonFinite`] and nothing changes.
    pub fn step(
        &mut self,
        params: &mut [f32],
        grads: &[f32],
        max_norm: Option<f32>,
    ) -> Result<f32> {
        let mut k = 0;
        for r in &self.ranges {
            let m = r.len();
            self.params[k..k + m].copy_from_slice(&params[r.clone()]);
            self.grads[k..k + m].copy_from_slice(&grads[r.clone()]);
            k += m;
        }
        let norm = clip_checked(&mut self.grads, max_norm)?;
        self.optimizer.step(&mut self.params, &self.grads)?;
        let mut k = 0;
        for r in &self.ranges {
            let m = r.len();
            params[r.clone()].copy_from_slice(&self.params[k..k + m]);
            k += m;
        }
        Ok(norm)
    }
}

/// The Euclidean norm of the whole flat gradient (squares accumulated in f64 in 8 lanes, in
/// a fixed order, so the result does not depend on the CPU's vector width).
pub fn global_norm(grads: &[f32]) -> f32 {
    sum_of_squares(grads).sqrt() as f32
}

/// The sum of squares behind [`global_norm`] (f64, 8 lanes, fixed order), for a norm
/// over several buffers: add the parts' sums in a fixed order, then take `sqrt() as f32`.
pub fn sum_of_squares(xs: &[f32]) -> f64 {
    let mut out = 0.0f64;
    sum_squares(xs, &mut out);
    out
}

/// The factor [`clip_grad_norm`] multiplies the gradients by for a global norm `total`:
/// `Some(max_norm / (total + 1e-6))` when that is below 1, `None` when nothing is to be
/// scaled (also for a non-finite `total`, which the caller should treat as divergence).
pub fn clip_coefficient(total: f32, max_norm: f32) -> Option<f32> {
    if !total.is_finite() {
        return None;
    }
    let coef = max_norm / (total + 1e-6);
    (coef < 1.0).then_some(coef)
}

/// Multiplies every value by `coef` (the scaling step of [`clip_grad_norm`]).
pub fn scale_grads(xs: &mut [f32], coef: f32) {
    scale_in_place(xs, coef);
}

multiversion!(fn sum_squares(xs: &[f32], out: &mut f64) => sum_squares_impl);

#[inline(always)]
fn sum_squares_impl(xs: &[f32], out: &mut f64) {
    let mut acc = [0.0f64; 8];
    let chunks = xs.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] += c[l] as f64 * c[l] as f64;
        }
    }
    let mut w = 4;
    while w > 0 {
        for l in 0..w {
            acc[l] += acc[l + w];
        }
        w /= 2;
    }
    let mut s = acc[0];
    for &x in tail {
        s += x as f64 * x as f64;
    }
    *out = s;
}

multiversion!(fn scale_in_place(xs: &mut [f32], coef: f32) => scale_in_place_impl);

#[inline(always)]
fn scale_in_place_impl(xs: &mut [f32], coef: f32) {
    for x in xs {
        *x *= coef;
    }
}

/// Global-norm clipping as `torch.nn.utils.clip_grad_norm_`: with `total` the norm of all
/// gradients, multiplies every gradient by `max_norm / (total + 1e-6)` when that factor is
/// below 1. Returns `total` (before clipping). A non-finite `total` is returned and the
/// gradients are left as they are, so the caller can detect the divergence (torch would
/// multiply everything by NaN).
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let total = global_norm(grads);
    if let Some(coef) = clip_coefficient(total, max_norm) {
        scale_in_place(grads, coef);
    }
    total
}

/// CleanRL's learning-rate anneal: `(1 - (update - 1) / num_updates) · lr` for the 1-based
/// `update` of `num_updates` (so the first update uses `lr` and the last `lr / num_updates`).
pub fn linear_anneal(lr: f64, update: u64, num_updates: u64) -> f64 {
    if num_updates == 0 {
        return lr;
    }
    let frac = 1.0 - (update.saturating_sub(1)) as f64 / num_updates as f64;
    frac * lr
}

/// A learning-rate schedule over updates, for configs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum LrSchedule {
    /// The base rate throughout.
    Constant,
    /// [`linear_anneal`] from the base rate towards 0 over `num_updates` updates.
    Linear {
        /// Total number of updates of the run.
        num_updates: u64,
    },
}

impl LrSchedule {
    /// The rate for the 1-based `update` given the base rate `lr`.
    pub fn lr_at(&self, lr: f64, update: u64) -> f64 {
        match *self {
            LrSchedule::Constant => lr,
            LrSchedule::Linear { num_updates } => linear_anneal(lr, update, num_updates),
        }
    }
}

// The PyTorch reference values are printed with 9 significant digits, f32's round-trip
// precision.
#[cfg(test)]
#[allow(clippy::excessive_precision)]
mod tests {
    use super::*;

    const P0: [f32; 5] = [0.5, -1.0, 2.0, 0.0, 3.0];
    const GRADS: [[f32; 5]; 4] = [
        [0.1, -0.2, 0.3, 0.0, 5.0],
        [0.4, 0.1, -0.5, 0.0, -5.0],
        [-0.3, 0.25, 0.05, 1e-4, 2.0],
        [0.2, -0.6, 0.7, -1e-4, 0.0],
    ];

    // The constants below were printed by `scripts/torch_reference.py` (PyTorch 2.x CPU
    // float32, stable-baselines3 2.x `RMSpropTFLike`): parameters after each of the four
    // steps from P0 with gradients GRADS.
    const ADAM_DEFAULT: [[f32; 5]; 4] = [
        [
            4.990000129e-01,
            -9.990000129e-01,
            1.998999953e+00,
            0.000000000e+00,
            2.999000072e+00,
        ],
        [
            4.981156290e-01,
            -9.987336993e-01,
            1.999293566e+00,
            0.000000000e+00,
            2.999052763e+00,
        ],
        [
            4.979389310e-01,
            -9.990728498e-01,
            1.999464989e+00,
            -6.387030007e-04,
            2.998917818e+00,
        ],
        [
            4.975918531e-01,
            -9.987009764e-01,
            1.999109030e+00,
            -5.976065295e-04,
            2.998807430e+00,
        ],
    ];
    const ADAM_CLEANRL: [[f32; 5]; 4] = [
        [
            4.997500181e-01,
            -9.997500181e-01,
            1.999750018e+00,
            0.000000000e+00,
            2.999749899e+00,
        ],
        [
            4.995289445e-01,
            -9.996834397e-01,
            1.999823451e+00,
            0.000000000e+00,
            2.999763012e+00,
        ],
        [
            4.994847775e-01,
            -9.997681975e-01,
            1.999866366e+00,
            -1.361357718e-04,
            2.999729395e+00,
        ],
        [
            4.993979931e-01,
            -9.996752143e-01,
            1.999777317e+00,
            -1.271327928e-04,
            2.999701738e+00,
        ],
    ];
    const RMSPROP_TORCH: [[f32; 5]; 4] = [
        [
            4.000000954e-01,
            -9.000000358e-01,
            1.900000095e+00,
            0.000000000e+00,
            2.900000095e+00,
        ],
        [
            3.029573262e-01,
            -9.449013472e-01,
            1.985863090e+00,
            0.000000000e+00,
            2.970888138e+00,
        ],
        [
            3.619967699e-01,
            -1.019735575e+00,
            1.977265477e+00,
            -9.990010411e-02,
            2.943481207e+00,
        ],
        [
            3.252123594e-01,
            -9.322620034e-01,
            1.900189877e+00,
            -2.906219661e-02,
            2.943481207e+00,
        ],
    ];
    const RMSPROP_TORCH_MOMENTUM: [[f32; 5]; 4] = [
        [
            4.000000954e-01,
            -9.000000358e-01,
            1.899999976e+00,
            0.000000000e+00,
            2.900000095e+00,
        ],
        [
            2.129574120e-01,
            -8.549013734e-01,
            1.895863056e+00,
            0.000000000e+00,
            2.880888224e+00,
        ],
        [
            1.036584377e-01,
            -8.891467452e-01,
            1.883542180e+00,
            -9.990010411e-02,
            2.836280584e+00,
        ],
        [
            -3.149503469e-02,
            -8.324940205e-01,
            1.795377851e+00,
            -1.189722866e-01,
            2.796133757e+00,
        ],
    ];
    const RMSPROP_TORCH_CENTERED: [[f32; 5]; 4] = [
        [
            3.994963169e-01,
            -8.994962573e-01,
            1.899496198e+00,
            0.000000000e+00,
            2.899496317e+00,
        ],
        [
            3.017345071e-01,
            -9.444410801e-01,
            1.985411406e+00,
            0.000000000e+00,
            2.970384359e+00,
        ],
        [
            3.608170152e-01,
            -1.019353867e+00,
            1.976810932e+00,
            -1.004028767e-01,
            2.942967653e+00,
        ],
        [
            3.239365816e-01,
            -9.316926599e-01,
            1.899593353e+00,
            -2.956495434e-02,
            2.942967653e+00,
        ],
    ];
    const RMSPROP_TF_LIKE: [[f32; 5]; 4] = [
        [
            4.999296367e-01,
            -9.998593330e-01,
            1.999789000e+00,
            0.000000000e+00,
            2.996856928e+00,
        ],
        [
            4.996470511e-01,
            -9.999300241e-01,
            2.000141859e+00,
            0.000000000e+00,
            2.999736309e+00,
        ],
        [
            4.998599589e-01,
            -1.000107527e+00,
            2.000106335e+00,
            -7.106290667e-08,
            2.998594284e+00,
        ],
        [
            4.997173250e-01,
            -9.996800423e-01,
            1.999608517e+00,
            3.579998520e-10,
            2.998594284e+00,
        ],
    ];
    const RMSPROP_TF_LIKE_MOMENTUM: [[f32; 5]; 4] = [
        [
            4.999296367e-01,
            -9.998593330e-01,
            1.999789000e+00,
            0.000000000e+00,
            2.996856928e+00,
        ],
        [
            4.996118844e-01,
            -9.998596907e-01,
            2.000036478e+00,
            0.000000000e+00,
            2.998164654e+00,
        ],
        [
            4.996659160e-01,
            -1.000037432e+00,
            2.000124693e+00,
            -7.106290667e-08,
            2.997676611e+00,
        ],
        [
            4.995503128e-01,
            -9.996988177e-01,
            1.999670982e+00,
            -3.517345704e-08,
            2.997432470e+00,
        ],
    ];
    const SGD_PLAIN: [[f32; 5]; 4] = [
        [
            4.900000095e-01,
            -9.800000191e-01,
            1.970000029e+00,
            0.000000000e+00,
            2.500000000e+00,
        ],
        [
            4.500000179e-01,
            -9.900000095e-01,
            2.019999981e+00,
            0.000000000e+00,
            3.000000000e+00,
        ],
        [
            4.800000191e-01,
            -1.014999986e+00,
            2.014999866e+00,
            -9.999999747e-06,
            2.799999952e+00,
        ],
        [
            4.600000083e-01,
            -9.549999833e-01,
            1.944999814e+00,
            1.490116082e-13,
            2.799999952e+00,
        ],
    ];
    const SGD_MOMENTUM: [[f32; 5]; 4] = [
        [
            4.900000095e-01,
            -9.800000191e-01,
            1.970000029e+00,
            0.000000000e+00,
            2.500000000e+00,
        ],
        [
            4.410000145e-01,
            -9.720000029e-01,
            1.993000031e+00,
            0.000000000e+00,
            2.549999952e+00,
        ],
        [
            4.269000292e-01,
            -9.897999763e-01,
            2.008700132e+00,
            -9.999999747e-06,
            2.394999981e+00,
        ],
        [
            3.942100406e-01,
            -9.458199739e-01,
            1.952830076e+00,
            -8.999999409e-06,
            2.255500078e+00,
        ],
    ];
    const SGD_NESTEROV: [[f32; 5]; 4] = [
        [
            4.810000062e-01,
            -9.620000124e-01,
            1.942999959e+00,
            0.000000000e+00,
            2.049999952e+00,
        ],
        [
            3.968999982e-01,
            -9.648000002e-01,
            2.013700008e+00,
            0.000000000e+00,
            2.595000029e+00,
        ],
        [
            4.142099917e-01,
            -1.005820036e+00,
            2.022830009e+00,
            -1.899999916e-05,
            2.255500078e+00,
        ],
        [
            3.647889793e-01,
            -9.062380195e-01,
            1.902547002e+00,
            -8.099998922e-06,
            2.129950047e+00,
        ],
    ];

    /// Runs four steps and compares with the PyTorch trajectory to `ulps` f32 ulps (or an
    /// absolute 1e-12 near zero).
    fn check(mut opt: impl Optimizer, want: &[[f32; 5]; 4], ulps: u32, name: &str) {
        let mut p = P0;
        for (t, g) in GRADS.iter().enumerate() {
            opt.step(&mut p, g).unwrap();
            for i in 0..5 {
                let (a, b) = (p[i], want[t][i]);
                let ulp = f32::from_bits(b.abs().to_bits() + 1) - b.abs();
                assert!(
                    (a - b).abs() <= ulps as f32 * ulp || (a - b).abs() < 1e-12,
                    "{name} step {} param {i}: {a:e} vs torch {b:e}",
                    t + 1
                );
            }
        }
        assert_eq!(opt.steps(), 4);
    }

    #[test]
    fn adam_matches_pytorch() {
        check(
            Adam::new(AdamConfig::default(), 5).unwrap(),
            &ADAM_DEFAULT,
            2,
            "adam",
        );
        check(
            Adam::new(AdamConfig::cleanrl(2.5e-4), 5).unwrap(),
            &ADAM_CLEANRL,
            2,
            "adam eps 1e-5",
        );
    }

    #[test]
    fn rmsprop_matches_pytorch_and_sb3() {
        let torch = RmsPropConfig::default();
        check(
            RmsProp::new(torch.clone(), 5).unwrap(),
            &RMSPROP_TORCH,
            2,
            "rmsprop",
        );
        let m = RmsPropConfig {
            momentum: 0.9,
            ..torch.clone()
        };
        check(
            RmsProp::new(m, 5).unwrap(),
            &RMSPROP_TORCH_MOMENTUM,
            2,
            "rmsprop momentum",
        );
        let c = RmsPropConfig {
            centered: true,
            ..torch
        };
        check(
            RmsProp::new(c, 5).unwrap(),
            &RMSPROP_TORCH_CENTERED,
            2,
            "rmsprop centered",
        );
        let tf = RmsPropConfig::sb3_a2c_tf_like(7e-4);
        check(
            RmsProp::new(tf.clone(), 5).unwrap(),
            &RMSPROP_TF_LIKE,
            2,
            "tf-like",
        );
        let tfm = RmsPropConfig {
            momentum: 0.5,
            ..tf
        };
        check(
            RmsProp::new(tfm, 5).unwrap(),
            &RMSPROP_TF_LIKE_MOMENTUM,
            2,
            "tf-like momentum",
        );
    }

    /// SB3's A2C default is `torch.optim.RMSprop(alpha=0.99, eps=1e-5)`: the first step
    /// from a zero square average is `p -= lr g / (sqrt(0.01 g²) + eps)`, in f32 as torch.
    #[test]
    fn sb3_a2c_is_torch_rmsprop_with_eps_1e_5() {
        let c = RmsPropConfig::sb3_a2c(7e-4);
        assert_eq!(
            (
                c.style,
                c.alpha,
                c.eps,
                c.momentum,
                c.centered,
                c.weight_decay
            ),
            (RmsPropStyle::Torch, 0.99, 1e-5, 0.0, false, 0.0)
        );
        assert_eq!(
            RmsPropConfig::sb3_a2c_tf_like(7e-4).style,
            RmsPropStyle::TfLike
        );
        let mut opt = RmsProp::new(c, 5).unwrap();
        let mut p = P0;
        opt.step(&mut p, &GRADS[0]).unwrap();
        for i in 0..5 {
            let g = GRADS[0][i];
            let sq = 0.0f32 * 0.99 + (1.0 - 0.99f64) as f32 * g * g;
            let want = P0[i] + (-7e-4f64) as f32 * g / (sq.sqrt() + 1e-5);
            assert_eq!(p[i], want, "param {i}");
            // sqrt(0.01 g²) = 0.1 |g|: the step is lr / 0.1 = 7e-3 for |g| >> eps.
            if g.abs() > 0.01 {
                assert!((P0[i] - p[i] - 7e-3 * g.signum()).abs() < 1e-5);
            }
        }
        // The TF-like variant starts its square average at 1: a much smaller first step.
        let mut tf = RmsProp::new(RmsPropConfig::sb3_a2c_tf_like(7e-4), 5).unwrap();
        let mut q = P0;
        tf.step(&mut q, &GRADS[0]).unwrap();
        assert!((P0[4] - q[4]).abs() < (P0[4] - p[4]).abs());
    }

    #[test]
    fn sgd_matches_pytorch() {
        let plain = SgdConfig {
            lr: 0.1,
            ..SgdConfig::default()
        };
        check(Sgd::new(plain.clone(), 5).unwrap(), &SGD_PLAIN, 2, "sgd");
        let m = SgdConfig {
            momentum: 0.9,
            ..plain.clone()
        };
        check(
            Sgd::new(m.clone(), 5).unwrap(),
            &SGD_MOMENTUM,
            2,
            "sgd momentum",
        );
        let n = SgdConfig {
            nesterov: true,
            ..m
        };
        check(Sgd::new(n, 5).unwrap(), &SGD_NESTEROV, 2, "sgd nesterov");
    }

    /// Adam's first step moves every parameter with a non-zero gradient by `lr` exactly
    /// (m_hat / sqrt(v_hat) = sign(g)), the hand-derivable check behind the table.
    #[test]
    fn adam_first_step_is_lr_times_sign() {
        let mut opt = Adam::new(
            AdamConfig {
                lr: 0.01,
                eps: 0.0,
                ..AdamConfig::default()
            },
            3,
        )
        .unwrap();
        let mut p = [1.0f32, 1.0, 1.0];
        opt.step(&mut p, &[3.0, -0.001, 0.0]).unwrap();
        assert!((p[0] - 0.99).abs() < 1e-6 && (p[1] - 1.01).abs() < 1e-6);
        assert!(p[2].is_nan() || p[2] == 1.0); // 0/0 with eps = 0 (torch gives NaN too)
    }

    #[test]
    fn state_round_trips_through_serde_and_continues_identically() {
        let mut a = AnyOptimizer::Adam(Adam::new(AdamConfig::default(), 5).unwrap());
        let mut p = P0;
        a.step(&mut p, &GRADS[0]).unwrap();
        let json = serde_json::to_string(&a).unwrap();
        let mut b: AnyOptimizer = serde_json::from_str(&json).unwrap();
        let mut q = p;
        a.step(&mut p, &GRADS[1]).unwrap();
        b.step(&mut q, &GRADS[1]).unwrap();
        assert_eq!(p, q);
        assert_eq!(a, b);
        for opt in [
            AnyOptimizer::RmsProp(RmsProp::new(RmsPropConfig::sb3_a2c(7e-4), 2).unwrap()),
            AnyOptimizer::Sgd(
                Sgd::new(
                    SgdConfig {
                        momentum: 0.9,
                        ..SgdConfig::default()
                    },
                    2,
                )
                .unwrap(),
            ),
        ] {
            let json = serde_json::to_string(&opt).unwrap();
            let back: AnyOptimizer = serde_json::from_str(&json).unwrap();
            assert_eq!(opt, back);
        }
    }

    #[test]
    fn bad_lengths_and_configs_are_errors() {
        let mut opt = Adam::new(AdamConfig::default(), 3).unwrap();
        let mut p = [0.0f32; 2];
        let err = opt.step(&mut p, &[0.0; 2]).unwrap_err();
        assert!(
            matches!(
                err,
                NnError::Length {
                    expected: 3,
                    found: 2,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(opt.steps(), 0);
        let bad = AdamConfig {
            beta1: 1.0,
            ..AdamConfig::default()
        };
        let err = Adam::new(bad, 3).unwrap_err();
        assert!(err.to_string().contains("adam.beta1"), "{err}");
        assert!(
            Sgd::new(
                SgdConfig {
                    nesterov: true,
                    ..SgdConfig::default()
                },
                1
            )
            .is_err()
        );
        assert!(
            RmsProp::new(
                RmsPropConfig {
                    lr: f64::NAN,
                    ..RmsPropConfig::default()
                },
                1
            )
            .is_err()
        );
    }

    #[test]
    fn set_lr_changes_following_steps() {
        let mut opt = Sgd::new(
            SgdConfig {
                lr: 0.1,
                ..SgdConfig::default()
            },
            1,
        )
        .unwrap();
        opt.set_lr(0.5);
        assert_eq!(opt.lr(), 0.5);
        let mut p = [1.0f32];
        opt.step(&mut p, &[1.0]).unwrap();
        assert_eq!(p[0], 0.5);
    }

    /// torch.nn.utils.clip_grad_norm_([a, b], 0.5) with a.grad = [3, -4, 12],
    /// b.grad = [0.5, -0.25] returns 13.012013 and leaves these gradients (torch_reference.py).
    #[test]
    fn clip_grad_norm_matches_torch() {
        let mut g = [3.0f32, -4.0, 12.0, 0.5, -0.25];
        let total = clip_grad_norm(&mut g, 0.5);
        assert!((total - 1.301201344e+01).abs() < 1e-5);
        let want = [
            0.11527808010578156f32,
            -0.15370410680770874,
            0.4611123204231262,
            0.019213013350963593,
            -0.009606506675481796,
        ];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
        assert!((global_norm(&g) - 0.5).abs() < 1e-6);
        // Below the threshold nothing changes.
        let mut h = [0.1f32, 0.2];
        let before = h;
        clip_grad_norm(&mut h, 1.0);
        assert_eq!(h, before);
        // Non-finite norms leave the gradient for the caller to inspect.
        let mut n = [f32::NAN, 1.0];
        assert!(clip_grad_norm(&mut n, 1.0).is_nan());
        assert_eq!(n[1], 1.0);
    }

    #[test]
    fn linear_anneal_matches_cleanrl() {
        // CleanRL: frac = 1.0 - (update - 1.0) / num_updates; lr_now = frac * lr.
        assert_eq!(linear_anneal(2.5e-4, 1, 4), 2.5e-4);
        assert!((linear_anneal(2.5e-4, 2, 4) - 1.875e-4).abs() < 1e-18);
        assert!((linear_anneal(2.5e-4, 4, 4) - 0.625e-4).abs() < 1e-18);
        let s = LrSchedule::Linear { num_updates: 10 };
        assert!((s.lr_at(1.0, 6) - 0.5).abs() < 1e-15);
        assert_eq!(LrSchedule::Constant.lr_at(3e-4, 99), 3e-4);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<LrSchedule>(&json).unwrap(), s);
    }
}
