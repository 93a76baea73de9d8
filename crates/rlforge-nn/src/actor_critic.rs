//! Actor-critic networks in the two shapes the lecture draws: (a) two separate MLPs, an actor
//! and a critic, and (b) one shared trunk with a policy head and a value head. Both live in
//! one flat parameter buffer (so one optimizer and one gradient clip cover the agent, as in
//! CleanRL's `Agent`), optionally followed by a state-independent log-std vector for Gaussian
//! policies.
//!
//! `forward` gives the policy output (logits, Gaussian means, or means and log-stds) and the
//! value; `backward` takes the gradient of the loss with respect to each and, for the shared
//! trunk, sums the two heads' input gradients into the trunk's backward pass.

use std::fmt;

use serde::{Deserialize, Serialize};

use rlforge_core::Rng;

use crate::activation::Activation;
use crate::error::{NnError, Result, check_len};
use crate::init::{HIDDEN_GAIN, POLICY_GAIN, VALUE_GAIN};
use crate::mlp::{MlpKernel, MlpSpec, rl_gains};
use crate::module::{Parameters, TensorSpec};

/// Separate actor and critic networks, or one trunk with two heads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Architecture {
    /// `actor: obs → hidden… → policy_dim`, `critic: obs → hidden… → 1` (CleanRL's PPO).
    Separate,
    /// `trunk: obs → hidden…` (activation after every layer), then linear heads
    /// `policy: → policy_dim` and `value: → 1` (CleanRL's Atari PPO, the A3C paper).
    Shared,
}

/// The architecture and initialisation of an [`ActorCritic`]. Defaults follow CleanRL's
/// `ppo.py`: 64-64 tanh, separate networks, orthogonal init with gains `sqrt(2)`, 0.01
/// (policy output) and 1 (value output).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorCriticSpec {
    /// Observation features.
    pub obs_dim: usize,
    /// Policy outputs: `n` logits (categorical), `A` means (Gaussian with state-independent
    /// log-std), or `2A` (means then log-stds, state-dependent).
    pub policy_dim: usize,
    /// Hidden widths of each network (separate) or of the trunk (shared).
    pub hidden: Vec<usize>,
    /// Activation after every hidden layer.
    pub activation: Activation,
    /// Separate networks or shared trunk.
    pub architecture: Architecture,
    /// Length of the state-independent log-std parameter vector (0 for none).
    pub log_std_dim: usize,
    /// Initial value of every log-std entry (CleanRL and SB3: 0).
    pub log_std_init: f32,
    /// Orthogonal gain of hidden (and trunk) layers.
    pub hidden_gain: f64,
    /// Orthogonal gain of the policy output layer.
    pub policy_gain: f64,
    /// Orthogonal gain of the value output layer.
    pub value_gain: f64,
}

impl Default for ActorCriticSpec {
    fn default() -> Self {
        Self {
            obs_dim: 4,
            policy_dim: 2,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            architecture: Architecture::Separate,
            log_std_dim: 0,
            log_std_init: 0.0,
            hidden_gain: HIDDEN_GAIN,
            policy_gain: POLICY_GAIN,
            value_gain: VALUE_GAIN,
        }
    }
}

impl ActorCriticSpec {
    /// Checks the sizes (a shared trunk needs at least one hidden layer).
    pub fn validate(&self) -> Result<()> {
        if self.architecture == Architecture::Shared && self.hidden.is_empty() {
            return Err(NnError::InvalidConfig {
                field: "actor_critic.hidden",
                value: "[]".into(),
                expected: "at least one hidden layer for a shared trunk",
            });
        }
        for (field, v) in [
            ("actor_critic.obs_dim", self.obs_dim),
            ("actor_critic.policy_dim", self.policy_dim),
        ] {
            if v == 0 {
                return Err(NnError::InvalidConfig {
                    field,
                    value: "0".into(),
                    expected: ">= 1",
                });
            }
        }
        Ok(())
    }
}

// One value per ActorCritic, never moved in a hot path: boxing would only add indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Clone)]
enum Nets {
    Separate {
        actor: MlpKernel,
        critic: MlpKernel,
    },
    Shared {
        trunk: MlpKernel,
        policy: MlpKernel,
        value: MlpKernel,
        /// Trunk-output gradient from the policy head, then the sum of both heads'.
        g_trunk: Vec<f32>,
        /// Trunk-output gradient from the value head.
        g_value: Vec<f32>,
    },
}

impl Nets {
    /// The kernels in flat-buffer order.
    fn kernels(&self) -> Vec<&MlpKernel> {
        match self {
            Nets::Separate { actor, critic } => vec![actor, critic],
            Nets::Shared {
                trunk,
                policy,
                value,
                ..
            } => vec![trunk, policy, value],
        }
    }
}

/// An actor-critic network pair (or trunk with two heads) over one flat buffer.
#[derive(Clone)]
pub struct ActorCritic {
    spec: ActorCriticSpec,
    nets: Nets,
    /// Start of each part in the flat buffer: [first net, second, third (shared only), log_std].
    offsets: Vec<usize>,
    params: Vec<f32>,
    grads: Vec<f32>,
    /// Whether the latest forward ran every network (a backward needs that).
    backward_ready: bool,
}

impl fmt::Debug for ActorCritic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ActorCritic")
            .field("spec", &self.spec)
            .field("num_params", &self.params.len())
            .finish_non_exhaustive()
    }
}

impl ActorCritic {
    /// Builds and initialises the networks (orthogonal weights with the spec's gains, zero
    /// biases, log-std at `log_std_init`), drawing from `rng` in tensor order.
    pub fn new(spec: ActorCriticSpec, rng: &mut Rng) -> Result<Self> {
        spec.validate()?;
        let act = spec.activation;
        let widths = |out: usize| {
            let mut s = vec![spec.obs_dim];
            s.extend(&spec.hidden);
            s.push(out);
            MlpSpec::new(&s, act, Activation::Identity)
        };
        // Build the nets with their per-layer gains (in flat-buffer order).
        let (nets, gains): (Nets, Vec<Vec<f64>>) = match spec.architecture {
            Architecture::Separate => {
                let actor = MlpKernel::new(widths(spec.policy_dim))?;
                let critic = MlpKernel::new(widths(1))?;
                let ga = rl_gains_with(actor.layers().len(), spec.hidden_gain, spec.policy_gain);
                let gc = rl_gains_with(critic.layers().len(), spec.hidden_gain, spec.value_gain);
                (Nets::Separate { actor, critic }, vec![ga, gc])
            }
            Architecture::Shared => {
                let mut t = vec![spec.obs_dim];
                t.extend(&spec.hidden);
                let trunk = MlpKernel::new(MlpSpec::new(&t, act, act))?;
                let feat = *t.last().unwrap_or(&spec.obs_dim);
                let policy = MlpKernel::new(MlpSpec::new(
                    &[feat, spec.policy_dim],
                    act,
                    Activation::Identity,
                ))?;
                let value = MlpKernel::new(MlpSpec::new(&[feat, 1], act, Activation::Identity))?;
                let gt = vec![spec.hidden_gain; trunk.layers().len()];
                let nets = Nets::Shared {
                    trunk,
                    policy,
                    value,
                    g_trunk: Vec::new(),
                    g_value: Vec::new(),
                };
                (
                    nets,
                    vec![gt, vec![spec.policy_gain], vec![spec.value_gain]],
                )
            }
        };
        let kernels = nets.kernels();
        let mut offsets = Vec::with_capacity(kernels.len() + 1);
        let mut off = 0;
        for k in &kernels {
            offsets.push(off);
            off += k.num_params();
        }
        offsets.push(off);
        let total = off + spec.log_std_dim;
        let mut params = vec![0.0f32; total];
        for (i, (k, g)) in kernels.iter().zip(&gains).enumerate() {
            k.init_orthogonal(&mut params[offsets[i]..offsets[i] + k.num_params()], g, rng)?;
        }
        params[off..].fill(spec.log_std_init);
        Ok(Self {
            spec,
            nets,
            offsets,
            params,
            grads: vec![0.0; total],
            backward_ready: false,
        })
    }

    /// The architecture.
    pub fn spec(&self) -> &ActorCriticSpec {
        &self.spec
    }

    /// Rows of the latest forward pass (0 before any).
    pub fn batch(&self) -> usize {
        match &self.nets {
            Nets::Separate { actor, .. } => actor.batch(),
            Nets::Shared { trunk, .. } => trunk.batch(),
        }
    }

    fn log_std_range(&self) -> std::ops::Range<usize> {
        let start = *self.offsets.last().unwrap_or(&0);
        start..self.params.len()
    }

    /// The flat-buffer ranges of the actor's parameters (its network, then the log-std
    /// vector) and of the critic's, for per-network optimizers; for a shared trunk every
    /// parameter is the actor's and the critic has none.
    pub fn param_groups(&self) -> (Vec<std::ops::Range<usize>>, Vec<std::ops::Range<usize>>) {
        let o = &self.offsets;
        let ls = self.log_std_range();
        let all = 0..self.params.len();
        let (actor, critic) = match self.nets {
            Nets::Separate { .. } => (vec![o[0]..o[1], ls], Some(o[1]..o[2])),
            Nets::Shared { .. } => (vec![all], None),
        };
        let actor = actor.into_iter().filter(|r| !r.is_empty()).collect();
        (
            actor,
            critic.into_iter().filter(|r| !r.is_empty()).collect(),
        )
    }

    /// The state-independent log-std vector (empty if `log_std_dim == 0`).
    pub fn log_std(&self) -> &[f32] {
        &self.params[self.log_std_range()]
    }

    fn invalidate_weights(&mut self) {
        match &mut self.nets {
            Nets::Separate { actor, critic } => {
                actor.invalidate_weights();
                critic.invalidate_weights();
            }
            Nets::Shared {
                trunk,
                policy,
                value,
                ..
            } => {
                trunk.invalidate_weights();
                policy.invalidate_weights();
                value.invalidate_weights();
            }
        }
    }

    /// The log-std vector, mutable.
    pub fn log_std_mut(&mut self) -> &mut [f32] {
        let r = self.log_std_range();
        &mut self.params[r]
    }

    /// The gradient of the log-std vector (add a distribution's `d_log_std` here).
    pub fn log_std_grad_mut(&mut self) -> &mut [f32] {
        let r = self.log_std_range();
        &mut self.grads[r]
    }

    /// Forward pass over `batch` observations (`batch * obs_dim` values): returns the policy
    /// output `[batch, policy_dim]` and the values `[batch]`, valid until the next call.
    pub fn forward(&mut self, obs: &[f32], batch: usize) -> Result<(&[f32], &[f32])> {
        check_len(
            "ActorCritic::forward obs",
            batch * self.spec.obs_dim,
            obs.len(),
        )?;
        self.backward_ready = true;
        run_forward(&mut self.nets, &self.params, &self.offsets, obs, batch)
    }

    /// The actor (with the log-std vector) and the critic as two independent parts, for
    /// separate networks; `None` for a shared trunk.
    pub fn split_mut(&mut self) -> Option<(NetPart<'_>, NetPart<'_>)> {
        let o = self.offsets.clone();
        let Nets::Separate { actor, critic } = &mut self.nets else {
            return None;
        };
        let (pa, rest) = self.params.split_at_mut(o[1]);
        let (pc, pl) = rest.split_at_mut(o[2] - o[1]);
        let (ga, rest) = self.grads.split_at_mut(o[1]);
        let (gc, gl) = rest.split_at_mut(o[2] - o[1]);
        let (ls_start, end) = (o[2], o[2] + pl.len());
        let (empty_p, empty_g): (&mut [f32], &mut [f32]) = (&mut [], &mut []);
        Some((
            NetPart {
                kernel: actor,
                params: pa,
                grads: ga,
                log_std: pl,
                log_std_grad: gl,
                range: o[0]..o[1],
                log_std_range: ls_start..end,
            },
            NetPart {
                kernel: critic,
                params: pc,
                grads: gc,
                log_std: empty_p,
                log_std_grad: empty_g,
                range: o[1]..o[2],
                log_std_range: end..end,
            },
        ))
    }

    /// The policy output alone (`[batch, policy_dim]`): with separate networks only the
    /// actor runs (the critic's workspace is left as it was, so call [`ActorCritic::forward`]
    /// before a backward); with a shared trunk this is [`ActorCritic::forward`]'s first
    /// output. Bit-identical to it either way.
    pub fn forward_policy(&mut self, obs: &[f32], batch: usize) -> Result<&[f32]> {
        check_len(
            "ActorCritic::forward_policy obs",
            batch * self.spec.obs_dim,
            obs.len(),
        )?;
        let (p, o) = (&self.params, &self.offsets);
        match &mut self.nets {
            Nets::Separate { actor, .. } => {
                self.backward_ready = false;
                actor.forward(&p[o[0]..o[1]], obs, batch)
            }
            nets => {
                self.backward_ready = true;
                Ok(run_forward(nets, p, o, obs, batch)?.0)
            }
        }
    }

    /// The values alone (`[batch]`): with separate networks only the critic runs (see
    /// [`ActorCritic::forward_policy`]). Bit-identical to [`ActorCritic::forward`]'s values;
    /// every row's value depends on that row alone, whatever the batch.
    pub fn forward_value(&mut self, obs: &[f32], batch: usize) -> Result<&[f32]> {
        check_len(
            "ActorCritic::forward_value obs",
            batch * self.spec.obs_dim,
            obs.len(),
        )?;
        let (p, o) = (&self.params, &self.offsets);
        match &mut self.nets {
            Nets::Separate { critic, .. } => {
                self.backward_ready = false;
                critic.forward(&p[o[1]..o[2]], obs, batch)
            }
            nets => {
                self.backward_ready = true;
                Ok(run_forward(nets, p, o, obs, batch)?.1)
            }
        }
    }

    /// Backward pass for the latest forward: `d_policy = dL/d(policy output)`
    /// (`[batch, policy_dim]`) and `d_value = dL/d(value)` (`[batch]`); `None` means zero
    /// (with separate networks that net is skipped). Adds into the gradient buffer; the
    /// shared trunk receives the sum of both heads' input gradients.
    pub fn backward(&mut self, d_policy: Option<&[f32]>, d_value: Option<&[f32]>) -> Result<()> {
        let batch = self.batch();
        if batch == 0 || !self.backward_ready {
            return Err(NnError::BackwardBeforeForward {
                what: "ActorCritic",
            });
        }
        if let Some(d) = d_policy {
            check_len(
                "ActorCritic::backward d_policy",
                batch * self.spec.policy_dim,
                d.len(),
            )?;
        }
        if let Some(d) = d_value {
            check_len("ActorCritic::backward d_value", batch, d.len())?;
        }
        let p = &self.params;
        let o = &self.offsets;
        let (g01, g_rest) = self.grads.split_at_mut(o[1]);
        match &mut self.nets {
            Nets::Separate { actor, critic } => {
                if let Some(d) = d_policy {
                    actor.backward(&p[o[0]..o[1]], g01, d, None)?;
                }
                if let Some(d) = d_value {
                    critic.backward(&p[o[1]..o[2]], &mut g_rest[..o[2] - o[1]], d, None)?;
                }
            }
            Nets::Shared {
                trunk,
                policy,
                value,
                g_trunk,
                g_value,
            } => {
                let feat = trunk.spec().output_dim();
                let n = batch * feat;
                if g_trunk.len() < n {
                    g_trunk.resize(n, 0.0);
                    g_value.resize(n, 0.0);
                }
                let (gp, gv) = g_rest.split_at_mut(o[2] - o[1]);
                match d_policy {
                    Some(d) => policy.backward(&p[o[1]..o[2]], gp, d, Some(&mut g_trunk[..n]))?,
                    None => g_trunk[..n].fill(0.0),
                }
                if let Some(d) = d_value {
                    value.backward(
                        &p[o[2]..o[3]],
                        &mut gv[..o[3] - o[2]],
                        d,
                        Some(&mut g_value[..n]),
                    )?;
                    for (a, b) in g_trunk[..n].iter_mut().zip(&g_value[..n]) {
                        *a += b;
                    }
                }
                if d_policy.is_some() || d_value.is_some() {
                    trunk.backward(&p[o[0]..o[1]], g01, &g_trunk[..n], None)?;
                }
            }
        }
        Ok(())
    }
}

/// One network of a separate actor-critic, borrowed apart from the other by
/// [`ActorCritic::split_mut`] so that the actor and the critic can be worked on at the same
/// time (e.g. on two threads): its MLP with its workspace, its parameters and gradients
/// and, for the actor, the log-std vector. Forward and backward run the same code as
/// [`ActorCritic::forward`] / [`ActorCritic::backward`], so the bits are the same.
pub struct NetPart<'a> {
    kernel: &'a mut MlpKernel,
    params: &'a mut [f32],
    grads: &'a mut [f32],
    log_std: &'a mut [f32],
    log_std_grad: &'a mut [f32],
    range: std::ops::Range<usize>,
    log_std_range: std::ops::Range<usize>,
}

impl fmt::Debug for NetPart<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("NetPart")
            .field("range", &self.range)
            .field("log_std_range", &self.log_std_range)
            .finish_non_exhaustive()
    }
}

impl NetPart<'_> {
    /// Forward pass over `batch` rows of `input`; the output (`[batch, out]`) is valid until
    /// the next call.
    pub fn forward(&mut self, input: &[f32], batch: usize) -> Result<&[f32]> {
        self.kernel.forward(self.params, input, batch)
    }

    /// Adds the gradient for `grad_out = dL/d(output)` of the latest forward.
    pub fn backward(&mut self, grad_out: &[f32]) -> Result<()> {
        self.kernel
            .backward(self.params, self.grads, grad_out, None)
    }

    /// Zeroes this part's gradients (network and log-std).
    pub fn zero_grad(&mut self) {
        self.grads.fill(0.0);
        self.log_std_grad.fill(0.0);
    }

    /// The network's parameters.
    pub fn params(&self) -> &[f32] {
        self.params
    }

    /// The network's gradients.
    pub fn grads(&self) -> &[f32] {
        self.grads
    }

    /// The log-std vector (empty for the critic and for categorical actors).
    pub fn log_std(&self) -> &[f32] {
        self.log_std
    }

    /// The log-std gradient.
    pub fn log_std_grad(&self) -> &[f32] {
        self.log_std_grad
    }

    /// The log-std gradient, mutable (add a distribution's `d_log_std` here).
    pub fn log_std_grad_mut(&mut self) -> &mut [f32] {
        self.log_std_grad
    }

    /// Where the network's parameters sit in the whole flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.range.clone()
    }

    /// Where the log-std vector sits in the whole flat buffer (empty range if none).
    pub fn log_std_range(&self) -> std::ops::Range<usize> {
        self.log_std_range.clone()
    }

    /// `(params, grads, log_std, log_std_grad)`, mutable, for an optimizer step; marks the
    /// cached weight transposes stale.
    pub fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32], &mut [f32], &mut [f32]) {
        self.kernel.invalidate_weights();
        (self.params, self.grads, self.log_std, self.log_std_grad)
    }
}

/// The forward pass of every network of `nets` over the flat parameters `p` (part
/// offsets `o`): `(policy output, values)`.
fn run_forward<'n>(
    nets: &'n mut Nets,
    p: &[f32],
    o: &[usize],
    obs: &[f32],
    batch: usize,
) -> Result<(&'n [f32], &'n [f32])> {
    match nets {
        Nets::Separate { actor, critic } => {
            actor.forward(&p[o[0]..o[1]], obs, batch)?;
            critic.forward(&p[o[1]..o[2]], obs, batch)?;
            Ok((actor.output(), critic.output()))
        }
        Nets::Shared {
            trunk,
            policy,
            value,
            ..
        } => {
            let feat = trunk.forward(&p[o[0]..o[1]], obs, batch)?;
            policy.forward(&p[o[1]..o[2]], feat, batch)?;
            value.forward(&p[o[2]..o[3]], feat, batch)?;
            Ok((policy.output(), value.output()))
        }
    }
}

fn rl_gains_with(num_layers: usize, hidden_gain: f64, output_gain: f64) -> Vec<f64> {
    let mut g = rl_gains(num_layers, output_gain);
    let n = g.len();
    g[..n - 1].fill(hidden_gain);
    g
}

impl Parameters for ActorCritic {
    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        self.invalidate_weights();
        &mut self.params
    }
    fn grads(&self) -> &[f32] {
        &self.grads
    }
    fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }
    fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        self.invalidate_weights();
        (&mut self.params, &mut self.grads)
    }
    fn tensors(&self) -> Vec<TensorSpec> {
        let o = &self.offsets;
        let mut t = match &self.nets {
            Nets::Separate { actor, critic } => {
                let mut t = actor.tensors("actor.", o[0]);
                t.extend(critic.tensors("critic.", o[1]));
                t
            }
            Nets::Shared {
                trunk,
                policy,
                value,
                ..
            } => {
                let mut t = trunk.tensors("trunk.", o[0]);
                t.extend(policy.tensors("policy_head.", o[1]));
                t.extend(value.tensors("value_head.", o[2]));
                t
            }
        };
        if self.spec.log_std_dim > 0 {
            t.push(TensorSpec {
                name: "log_std".into(),
                shape: vec![self.spec.log_std_dim],
                offset: self.log_std_range().start,
            });
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::reference::*;

    fn spec(arch: Architecture) -> ActorCriticSpec {
        ActorCriticSpec {
            obs_dim: 3,
            policy_dim: 2,
            hidden: vec![20, 17],
            architecture: arch,
            log_std_dim: 2,
            // Larger policy/value gains so the test gradients are not tiny.
            policy_gain: 1.0,
            ..ActorCriticSpec::default()
        }
    }

    /// f64 forward of the whole actor-critic from the flat buffer: (policy, value).
    fn forward_ref(ac: &ActorCritic, p: &[f64], obs: &[f64], batch: usize) -> (Vec<f64>, Vec<f64>) {
        let t = ac.tensors();
        let s = &ac.spec;
        let mut sizes = vec![s.obs_dim];
        sizes.extend(&s.hidden);
        match s.architecture {
            Architecture::Separate => {
                let n_actor = t
                    .iter()
                    .filter(|x| x.name.starts_with("actor."))
                    .map(|x| x.len())
                    .sum::<usize>();
                let mut sa = sizes.clone();
                sa.push(s.policy_dim);
                let mut sc = sizes;
                sc.push(1);
                let ma = MlpSpec::new(&sa, s.activation, Activation::Identity);
                let mc = MlpSpec::new(&sc, s.activation, Activation::Identity);
                let n_critic = mc.num_params();
                (
                    forward_f64(&ma, &p[..n_actor], obs, batch),
                    forward_f64(&mc, &p[n_actor..n_actor + n_critic], obs, batch),
                )
            }
            Architecture::Shared => {
                let mt = MlpSpec::new(&sizes, s.activation, s.activation);
                let nt = mt.num_params();
                let feat = *sizes.last().unwrap();
                let mp = MlpSpec::new(&[feat, s.policy_dim], s.activation, Activation::Identity);
                let mv = MlpSpec::new(&[feat, 1], s.activation, Activation::Identity);
                let np = mp.num_params();
                let f = forward_f64(&mt, &p[..nt], obs, batch);
                (
                    forward_f64(&mp, &p[nt..nt + np], &f, batch),
                    forward_f64(&mv, &p[nt + np..nt + np + mv.num_params()], &f, batch),
                )
            }
        }
    }

    /// Backward from both heads (the trunk gets the sum) against finite differences of
    /// L = Σ c_p ⊙ policy + Σ c_v ⊙ value, for both architectures; also each head alone.
    #[test]
    fn two_head_backward_matches_finite_differences() {
        let mut rng = Rng::seed_from_u64(11);
        for arch in [Architecture::Separate, Architecture::Shared] {
            let mut ac = ActorCritic::new(spec(arch), &mut rng).unwrap();
            for batch in [5usize, 20] {
                let obs = random_vec(batch * 3, 1.0, &mut rng);
                let cp = random_vec(batch * 2, 1.0, &mut rng);
                let cv = random_vec(batch, 1.0, &mut rng);
                let p64 = to_f64(ac.params());
                let o64 = to_f64(&obs);
                let (pol, val) = ac.forward(&obs, batch).unwrap();
                let (pol, val) = (pol.to_vec(), val.to_vec());
                let (pr, vr) = forward_ref(&ac, &p64, &o64, batch);
                assert_close("policy", &pol, &pr, 2e-6, 2e-6);
                assert_close("value", &val, &vr, 2e-6, 2e-6);
                for (wp, wv) in [(1.0, 1.0), (1.0, 0.0), (0.0, 1.0)] {
                    ac.zero_grad();
                    let dp = (wp > 0.0).then_some(&cp[..]);
                    let dv = (wv > 0.0).then_some(&cv[..]);
                    ac.backward(dp, dv).unwrap();
                    let loss = |p: &[f64]| {
                        let (a, b) = forward_ref(&ac, p, &o64, batch);
                        wp * a.iter().zip(&cp).map(|(x, &c)| x * c as f64).sum::<f64>()
                            + wv * b.iter().zip(&cv).map(|(x, &c)| x * c as f64).sum::<f64>()
                    };
                    let fd = fd_grad(&p64, 1e-6, loss);
                    assert_close(
                        &format!("{arch:?} batch {batch} ({wp}, {wv}) grads"),
                        ac.grads(),
                        &fd,
                        5e-5,
                        1e-4,
                    );
                }
            }
        }
    }

    #[test]
    fn layout_names_init_and_errors() {
        let mut rng = Rng::seed_from_u64(1);
        let ac = ActorCritic::new(
            ActorCriticSpec {
                log_std_dim: 3,
                log_std_init: -0.5,
                ..Default::default()
            },
            &mut rng,
        )
        .unwrap();
        let names: Vec<String> = ac.tensors().into_iter().map(|t| t.name).collect();
        assert_eq!(names[0], "actor.layers.0.weight");
        assert_eq!(names[6], "critic.layers.0.weight");
        assert_eq!(names.last().unwrap(), "log_std");
        assert_eq!(ac.log_std(), &[-0.5; 3]);
        // CleanRL 4-64-64-2 + 4-64-64-1 + 3 log-std.
        assert_eq!(
            ac.num_params(),
            (4 * 64 + 64 + 64 * 64 + 64 + 64 * 2 + 2) + (4 * 64 + 64 + 64 * 64 + 64 + 64 + 1) + 3
        );
        let mut next = 0;
        for t in ac.tensors() {
            assert_eq!(t.offset, next);
            next += t.len();
        }
        assert_eq!(next, ac.num_params());
        let shared = ActorCritic::new(
            ActorCriticSpec {
                architecture: Architecture::Shared,
                ..Default::default()
            },
            &mut rng,
        )
        .unwrap();
        let names: Vec<String> = shared.tensors().into_iter().map(|t| t.name).collect();
        assert_eq!(
            names,
            [
                "trunk.layers.0.weight",
                "trunk.layers.0.bias",
                "trunk.layers.1.weight",
                "trunk.layers.1.bias",
                "policy_head.layers.0.weight",
                "policy_head.layers.0.bias",
                "value_head.layers.0.weight",
                "value_head.layers.0.bias"
            ]
        );
        let bad = ActorCriticSpec {
            architecture: Architecture::Shared,
            hidden: vec![],
            ..Default::default()
        };
        assert!(ActorCritic::new(bad, &mut rng).is_err());
        let mut ac = ac;
        assert!(matches!(
            ac.backward(None, None),
            Err(NnError::BackwardBeforeForward { .. })
        ));
        assert!(ac.forward(&[0.0; 7], 2).is_err());
        ac.forward(&[0.0; 8], 2).unwrap();
        assert!(ac.backward(Some(&[0.0; 3]), None).is_err());
        assert!(ac.backward(None, Some(&[0.0; 3])).is_err());
    }
}
