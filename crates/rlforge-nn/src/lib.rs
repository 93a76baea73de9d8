//! rlforge-nn: the hand-written small-network engine of rlforge's policy-gradient agents
//! (REINFORCE, actor-critic, A2C, A3C, PPO).
//!
//! - [`Mlp`]: f32 multilayer perceptron over row-major `[batch, features]` batches, all
//!   weights and biases in one flat buffer with a matching flat gradient buffer; forward
//!   caches activations in a reusable workspace, backward is hand-written and returns
//!   `dL/d(input)` on request. Matmuls by `matrixmultiply::sgemm`; `tanh` by a branch-free
//!   rational that vectorises ([`activation`]).
//! - [`ActorCritic`]: separate actor and critic, or a shared trunk with policy and value
//!   heads, in one flat buffer, optionally with a learnable log-std vector; separate
//!   networks split into two [`NetPart`]s that can be trained on two threads at once.
//! - [`Module`] / [`Parameters`]: the narrow interface algorithms use, so another backend
//!   can be added behind a feature without touching them.
//! - [`optim`]: Adam, RMSprop (PyTorch and SB3 TF-like), SGD on flat slices, matching
//!   PyTorch step for step; global-norm clipping; linear learning-rate anneal.
//! - [`distributions`]: categorical and diagonal Gaussian (state-independent or
//!   state-dependent log-std, optional tanh squashing) with closed-form log-probabilities,
//!   entropies and their gradients with respect to the network outputs.
//! - [`io`]: safetensors checkpoints, written atomically, loaded strictly.
//! - [`init`]: orthogonal (as `torch.nn.init.orthogonal_`) and PyTorch-default init.
//! - [`engine`]: one minibatch-gradient API for the on-policy updates (one pass, row
//!   shards, or the actor and the critic on two threads) with the clipped optimizer step,
//!   on `rlforge_core`'s fork-join pool.
//!
//! The network code is deterministic: the same parameters and inputs give
//! bit-identical results on a given machine (`sgemm` picks its kernel by CPU features; the
//! elementwise code gives the same bits on every vector width).
//!
//! A PPO-style update with this crate:
//! ```
//! use rlforge_core::Rng;
//! use rlforge_nn::optim::{clip_grad_norm, Adam, AdamConfig, Optimizer};
//! use rlforge_nn::{ActorCritic, ActorCriticSpec, Categorical, Parameters};
//!
//! let mut rng = Rng::seed_from_u64(0);
//! let mut ac = ActorCritic::new(ActorCriticSpec::default(), &mut rng)?; // 4-64-64-{2,1}
//! let mut adam = Adam::new(AdamConfig::cleanrl(2.5e-4), ac.num_params())?;
//! let cat = Categorical::new(2)?;
//! let batch = 8;
//! let obs: Vec<f32> = (0..batch * 4).map(|i| (i as f32 * 0.1).sin()).collect();
//! let actions: Vec<usize> = (0..batch).map(|i| i % 2).collect();
//! let returns = vec![1.0f32; batch];
//!
//! ac.zero_grad();
//! let (logits, values) = ac.forward(&obs, batch)?;
//! let (logits, values) = (logits.to_vec(), values.to_vec());
//! // Loss = -mean(log π(a) · A) + 0.5 mean((V - R)²) - 0.01 mean(H), with A = R - V.
//! let d_logp: Vec<f32> = (0..batch).map(|i| -(returns[i] - values[i]) / batch as f32).collect();
//! let d_entropy = vec![-0.01 / batch as f32; batch];
//! let mut d_logits = vec![0.0; logits.len()];
//! cat.backward(&logits, &actions, Some(&d_logp), Some(&d_entropy), &mut d_logits)?;
//! let d_values: Vec<f32> = (0..batch).map(|i| (values[i] - returns[i]) / batch as f32).collect();
//! ac.backward(Some(&d_logits), Some(&d_values))?;
//! let (params, grads) = ac.params_and_grads_mut();
//! clip_grad_norm(grads, 0.5);
//! adam.step(params, grads)?;
//! # Ok::<(), rlforge_nn::NnError>(())
//! ```
#![warn(missing_docs)]

pub mod activation;
pub mod actor_critic;
pub mod distributions;
pub mod engine;
pub mod error;
mod gemm;
pub mod init;
pub mod io;
pub mod mlp;
pub mod module;
pub mod optim;

pub use activation::Activation;
pub use actor_critic::{ActorCritic, ActorCriticSpec, Architecture, NetPart};
pub use distributions::{Categorical, DiagGaussian, LogStdMode};
pub use error::{NnError, Result};
pub use io::{load_safetensors, save_safetensors};
pub use mlp::{LayerLayout, Mlp, MlpSpec};
pub use module::{Module, Parameters, TensorSpec};
pub use optim::{
    Adam, AdamConfig, AdamStep, AdamSteps, AnyOptimizer, LrSchedule, Optimizer, RmsProp,
    RmsPropConfig, RmsPropStep, RmsPropSteps, RmsPropStyle, Sgd, SgdConfig, clip_coefficient,
    clip_grad_norm, linear_anneal, scale_grads, sum_of_squares,
};
