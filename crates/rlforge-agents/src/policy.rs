//! The policy object of the on-policy agents: an [`ActorCritic`] network (separate actor and
//! critic, or a shared trunk) plus the action distribution its space calls for —
//! [`Categorical`] for `Discrete`, state-independent [`DiagGaussian`] for `Box` (CleanRL's
//! `ppo_continuous_action.py`, SB3's `MlpPolicy`).
//!
//! Actions are stored as `f32` rows (`action_dim` values: 1 for discrete, the index
//! `0..n`). Gaussian samples are stored unclipped (their log-probability is what the update
//! needs) and clipped to the space bounds only when passed to the env, as SB3 does.
//! With `squash_output` they are stored as `tanh` of the sample, in `(-1, 1)`, and rescaled to
//! the bounds when passed to the env (SB3's `squash_output`).

use serde::{Deserialize, Serialize};

use rlforge_core::{Action, ActionsRef, Rng, Space};
use rlforge_nn::engine::{Model, Part};
use rlforge_nn::{
    Activation, ActorCritic, ActorCriticSpec, Architecture, Categorical, DiagGaussian, LogStdMode,
    NetPart, Parameters,
};

use crate::error::{AgentsError, Result, invalid};

/// Network shape of a [`Policy`]. Defaults are CleanRL's / SB3's: 64-64 tanh, separate
/// networks, orthogonal init (gains √2, 0.01 policy, 1 value), log-std 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Hidden widths of each network (separate) or of the trunk (shared).
    pub hidden: Vec<usize>,
    /// Activation after every hidden layer (`"tanh"` or `"relu"`).
    pub activation: Activation,
    /// `"separate"` actor and critic, or a `"shared"` trunk with two heads.
    pub architecture: Architecture,
    /// Initial log-std of Gaussian policies (state-independent only).
    pub log_std_init: f32,
    /// Where a Gaussian policy's log-std comes from: `"state_independent"` (one learned
    /// vector, CleanRL's and SB3's default) or `"state_dependent"` (a second output of the
    /// policy head, so the spread can differ between states; it starts near 0, as the head's
    /// bias is 0 and its weights have gain 0.01). Ignored for discrete actions.
    pub log_std: LogStdMode,
    /// Gaussian actions pass through `tanh` and are rescaled to the `Box` bounds (SB3's
    /// `squash_output`), with the change-of-variables term in `log π`; the bounds must be
    /// finite. A squashed Gaussian has no closed-form entropy, so the entropy (bonus and
    /// metric) is `-log π` of the evaluated action, as SB3 does when `entropy()` is `None`.
    /// Ignored for discrete actions.
    pub squash_output: bool,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            architecture: Architecture::Separate,
            log_std_init: 0.0,
            log_std: LogStdMode::StateIndependent,
            squash_output: false,
        }
    }
}

impl PolicyConfig {
    /// Checks the widths (no zero width; a shared trunk needs a hidden layer).
    pub fn validate(&self) -> Result<()> {
        if self.hidden.contains(&0) {
            return Err(invalid(
                "policy.hidden",
                format!("{:?}", self.hidden),
                "widths >= 1",
            ));
        }
        if self.architecture == Architecture::Shared && self.hidden.is_empty() {
            return Err(invalid(
                "policy.hidden",
                "[]",
                "at least one hidden layer for a shared trunk",
            ));
        }
        if self.log_std == LogStdMode::StateDependent && self.log_std_init != 0.0 {
            return Err(invalid(
                "policy.log_std_init",
                self.log_std_init,
                "0 with policy.log_std = \"state_dependent\" (the log-std is a head output)",
            ));
        }
        if !self.log_std_init.is_finite() {
            return Err(invalid(
                "policy.log_std_init",
                self.log_std_init,
                "a finite value",
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Debug)]
enum Dist {
    Categorical {
        cat: Categorical,
        start: i64,
    },
    Gaussian {
        g: DiagGaussian,
        low: Vec<f32>,
        high: Vec<f32>,
    },
}

/// An actor-critic policy for one observation space and one action space.
#[derive(Clone, Debug)]
pub struct Policy {
    net: ActorCritic,
    dist: Dist,
    obs_space: Space,
    action_space: Space,
    obs_dim: usize,
    action_dim: usize,
    /// Distribution scratch of the latest `act` / `evaluate_actions`.
    head: Head,
    env_i64: Vec<i64>,
    env_f32: Vec<f32>,
    /// Action scratch of `predict`.
    pred: Vec<f32>,
}

impl Policy {
    /// Builds the network for `obs_space` (flat observations of `buffer_len` values) and
    /// `action_space` (`Discrete` or `Box`), initialised from `rng`.
    pub fn new(
        obs_space: &Space,
        action_space: &Space,
        config: &PolicyConfig,
        rng: &mut Rng,
    ) -> Result<Self> {
        config.validate()?;
        let obs_dim = obs_space.buffer_len();
        let (dist, policy_dim, log_std_dim, action_dim) = match action_space {
            Space::Discrete(d) => {
                let n = d.n() as usize;
                (
                    Dist::Categorical {
                        cat: Categorical::new(n)?,
                        start: d.start(),
                    },
                    n,
                    0,
                    1,
                )
            }
            Space::Box(b) => {
                let dim = b.len();
                let mut g = DiagGaussian::new(dim, config.log_std)?;
                if config.squash_output {
                    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
                    if !(finite(b.low()) && finite(b.high())) {
                        return Err(invalid(
                            "policy.squash_output",
                            "true",
                            &format!(
                                "an action space with finite bounds to rescale tanh's (-1, 1) to, found {action_space}"
                            ),
                        ));
                    }
                    g = g.with_tanh_squash();
                }
                let (policy_dim, log_std_dim) = (g.output_dim(), g.log_std_len());
                (
                    Dist::Gaussian {
                        g,
                        low: b.low().iter().map(|&x| x as f32).collect(),
                        high: b.high().iter().map(|&x| x as f32).collect(),
                    },
                    policy_dim,
                    log_std_dim,
                    dim,
                )
            }
            other => {
                return Err(AgentsError::UnsupportedSpace {
                    algo: "Policy",
                    which: "action",
                    space: other.to_string(),
                    expected: "Discrete or Box",
                });
            }
        };
        let spec = ActorCriticSpec {
            obs_dim,
            policy_dim,
            hidden: config.hidden.clone(),
            activation: config.activation,
            architecture: config.architecture,
            log_std_dim,
            log_std_init: config.log_std_init,
            ..ActorCriticSpec::default()
        };
        let net = ActorCritic::new(spec, rng)?;
        Ok(Self {
            net,
            dist,
            obs_space: obs_space.clone(),
            action_space: action_space.clone(),
            obs_dim,
            action_dim,
            head: Head::default(),
            env_i64: Vec::new(),
            env_f32: Vec::new(),
            pred: Vec::new(),
        })
    }

    /// The network.
    pub fn net(&self) -> &ActorCritic {
        &self.net
    }

    /// The network, mutable (parameters, gradients, optimizer steps).
    pub fn net_mut(&mut self) -> &mut ActorCritic {
        &mut self.net
    }

    /// Whether the actor and the critic are separate networks (not a shared trunk).
    pub fn has_separate_networks(&self) -> bool {
        self.net.spec().architecture == Architecture::Separate
    }

    /// The observation space the policy was built for.
    pub fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    /// The action space the policy was built for.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }

    /// Observation values per row.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Stored action values per row (1 for discrete).
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The network's forward pass over `batch` observations: the values into `values`,
    /// the policy outputs into the head.
    fn forward(&mut self, obs: &[f32], batch: usize, values: &mut [f32]) -> Result<()> {
        let (out, v) = self.net.forward(obs, batch)?;
        values[..batch].copy_from_slice(&v[..batch]);
        self.head.out.clear();
        self.head.out.extend_from_slice(out);
        Ok(())
    }

    /// Samples (or, `deterministic`, takes the mode of) an action for each of `batch`
    /// observations, writing the actions `[batch * action_dim]`, their log-probabilities and
    /// the values `[batch]`.
    pub fn act(
        &mut self,
        obs: &[f32],
        batch: usize,
        deterministic: bool,
        rng: &mut Rng,
        actions: &mut [f32],
        log_probs: &mut [f32],
        values: &mut [f32],
    ) -> Result<()> {
        self.forward(obs, batch, values)?;
        self.sample_head(batch, deterministic, rng, actions, log_probs)
    }

    /// [`Policy::act`] without the values: with separate networks only the actor runs
    /// (same actions and log-probabilities, bit for bit; compute the values of the
    /// observations later in one batch with [`Policy::values`]).
    pub fn act_without_values(
        &mut self,
        obs: &[f32],
        batch: usize,
        deterministic: bool,
        rng: &mut Rng,
        actions: &mut [f32],
        log_probs: &mut [f32],
    ) -> Result<()> {
        let out = self.net.forward_policy(obs, batch)?;
        self.head.out.clear();
        self.head.out.extend_from_slice(out);
        self.sample_head(batch, deterministic, rng, actions, log_probs)
    }

    /// Samples (or takes the mode of) the distribution of the outputs in `head.out`.
    fn sample_head(
        &mut self,
        batch: usize,
        deterministic: bool,
        rng: &mut Rng,
        actions: &mut [f32],
        log_probs: &mut [f32],
    ) -> Result<()> {
        let h = &mut self.head;
        h.cache.clear();
        let out = &h.out;
        match &self.dist {
            Dist::Categorical { cat, .. } => {
                h.idx.resize(batch, 0);
                if deterministic {
                    cat.mode(out, &mut h.idx)?;
                } else {
                    cat.sample(out, rng, &mut h.idx)?;
                }
                cat.log_prob(out, &h.idx, &mut log_probs[..batch])?;
                for (a, &i) in actions.iter_mut().zip(&h.idx) {
                    *a = i as f32;
                }
            }
            Dist::Gaussian { g, .. } => {
                let log_std = self.net.log_std();
                let acts = &mut actions[..batch * self.action_dim];
                if deterministic {
                    g.mode(out, acts)?;
                } else {
                    g.sample(out, log_std, rng, acts)?;
                }
                g.log_prob(out, log_std, acts, &mut log_probs[..batch])?;
            }
        }
        Ok(())
    }

    /// The actions to pass to the env for stored `actions` (`[batch * action_dim]`):
    /// discrete indices shifted by the space's `start`, Gaussian samples clipped to the
    /// `Box` bounds (SB3's `np.clip(actions, low, high)`), or, squashed, rescaled from
    /// `(-1, 1)` to them (SB3's `unscale_action`: `low + (a + 1) (high - low) / 2`).
    pub fn env_actions(&mut self, actions: &[f32]) -> ActionsRef<'_> {
        match &self.dist {
            Dist::Categorical { start, .. } => {
                self.env_i64.clear();
                self.env_i64
                    .extend(actions.iter().map(|&a| a as i64 + start));
                ActionsRef::Discrete(&self.env_i64)
            }
            Dist::Gaussian { g, low, high } => {
                self.env_f32.clear();
                let d = low.len();
                let squash = g.is_squashed();
                self.env_f32
                    .extend(actions.iter().enumerate().map(|(i, &a)| {
                        let (lo, hi) = (low[i % d], high[i % d]);
                        let a = if squash {
                            lo + 0.5 * (a + 1.0) * (hi - lo)
                        } else {
                            a
                        };
                        a.clamp(lo, hi)
                    }));
                ActionsRef::Continuous(&self.env_f32)
            }
        }
    }

    /// The values `V(obs)` of `batch` observations (with separate networks only the
    /// critic runs; each row's value depends on that row alone, whatever the batch).
    pub fn values(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) -> Result<()> {
        let v = self.net.forward_value(obs, batch)?;
        out[..batch].copy_from_slice(&v[..batch]);
        Ok(())
    }

    /// Log-probabilities, entropies and values for stored `actions` of `batch`
    /// observations; call [`Policy::backward`] next to backpropagate a loss through them.
    pub fn evaluate_actions(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        batch: usize,
        log_prob: &mut [f32],
        entropy: &mut [f32],
        values: &mut [f32],
    ) -> Result<()> {
        self.forward(obs, batch, values)?;
        self.head.evaluate(
            &self.dist,
            self.net.log_std(),
            actions,
            batch,
            self.action_dim,
            log_prob,
            entropy,
        )
    }

    /// Accumulates into the network's gradients the gradient of
    /// `L = Σ_r d_logp[r] log π(a_r) + d_entropy[r] H_r + d_value[r] V_r` for the batch of the
    /// latest [`Policy::evaluate_actions`].
    pub fn backward(&mut self, d_logp: &[f32], d_entropy: &[f32], d_value: &[f32]) -> Result<()> {
        self.head
            .backward(&self.dist, self.net.log_std(), d_logp, d_entropy)?;
        self.net.backward(Some(&self.head.d_out), Some(d_value))?;
        self.head
            .add_log_std_grad(&self.dist, self.net.log_std_grad_mut());
        Ok(())
    }

    /// The actor and the critic as two parts that can be worked on at the same time (e.g.
    /// on two threads), for separate networks (`None` for a shared trunk). Their
    /// evaluations and gradients have the same bits as [`Policy::evaluate_actions`] and
    /// [`Policy::backward`].
    pub fn split_mut(&mut self) -> Option<(ActorPart<'_>, CriticPart<'_>)> {
        let (actor, critic) = self.net.split_mut()?;
        Some((
            ActorPart {
                net: actor,
                dist: &self.dist,
                head: &mut self.head,
                action_dim: self.action_dim,
            },
            CriticPart { net: critic },
        ))
    }

    /// The env action for one observation (clipped to the space for `Box`).
    pub fn predict(&mut self, obs: &[f32], deterministic: bool, rng: &mut Rng) -> Result<Action> {
        if obs.len() != self.obs_dim {
            return Err(invalid(
                "predict obs",
                format!("{} values", obs.len()),
                &format!("{} values ({})", self.obs_dim, self.obs_space),
            ));
        }
        // Reused one-row action buffer: evaluation calls this once per env step.
        let mut a = std::mem::take(&mut self.pred);
        a.resize(self.action_dim, 0.0);
        let (mut lp, mut v) = ([0.0f32], [0.0f32]);
        let acted = self.act(obs, 1, deterministic, rng, &mut a, &mut lp, &mut v);
        let action = acted.map(|()| match self.env_actions(&a) {
            ActionsRef::Discrete(x) => Action::Discrete(x[0]),
            ActionsRef::Continuous(x) => Action::Continuous(x.to_vec()),
            ActionsRef::MultiDiscrete(x) => Action::MultiDiscrete(x.to_vec()),
        });
        self.pred = a;
        action
    }

    /// A short description of the architecture, compared when loading checkpoints.
    pub fn describe(&self) -> String {
        let s = self.net.spec();
        let squash = match &self.dist {
            Dist::Gaussian { g, .. } if g.is_squashed() => " tanh-squashed",
            _ => "",
        };
        format!(
            "{:?} obs_dim={} policy_dim={} hidden={:?} {:?} log_std_dim={}{squash} ({} params)",
            s.architecture,
            s.obs_dim,
            s.policy_dim,
            s.hidden,
            s.activation,
            s.log_std_dim,
            self.net.num_params()
        )
    }
}

/// The distribution's side of an evaluation: the policy outputs it was computed from and
/// the actions, kept for the backward pass, and the gradient scratch.
#[derive(Clone, Debug, Default)]
struct Head {
    /// Policy outputs of the latest evaluation.
    out: Vec<f32>,
    /// Discrete actions of the latest evaluation.
    idx: Vec<usize>,
    /// Continuous actions of the latest evaluation.
    acts: Vec<f32>,
    d_out: Vec<f32>,
    d_log_std: Vec<f32>,
    /// `d_logp - d_entropy` of a squashed Gaussian.
    d_tmp: Vec<f32>,
    /// Categorical log-softmax and softmax of the latest evaluation (for the backward).
    cache: Vec<f32>,
}

impl Head {
    /// Log-probabilities and entropies of `actions` under the outputs in `self.out`.
    fn evaluate(
        &mut self,
        dist: &Dist,
        log_std: &[f32],
        actions: &[f32],
        batch: usize,
        action_dim: usize,
        log_prob: &mut [f32],
        entropy: &mut [f32],
    ) -> Result<()> {
        match dist {
            Dist::Categorical { cat, .. } => {
                self.idx.clear();
                self.idx
                    .extend(actions[..batch].iter().map(|&a| a as usize));
                cat.log_prob_entropy_cached(
                    &self.out,
                    &self.idx,
                    &mut log_prob[..batch],
                    &mut entropy[..batch],
                    &mut self.cache,
                )?;
            }
            Dist::Gaussian { g, .. } => {
                self.acts.clear();
                self.acts.extend_from_slice(&actions[..batch * action_dim]);
                g.log_prob(&self.out, log_std, &self.acts, &mut log_prob[..batch])?;
                if g.is_squashed() {
                    // No closed form: the one-sample estimate -log π (SB3's).
                    for (h, &lp) in entropy[..batch].iter_mut().zip(&log_prob[..batch]) {
                        *h = -lp;
                    }
                } else {
                    g.entropy(&self.out, log_std, &mut entropy[..batch])?;
                }
            }
        }
        Ok(())
    }

    /// `d_out` (and `d_log_std` for a Gaussian) of `Σ d_logp log π + d_entropy H` for the
    /// latest evaluation.
    fn backward(
        &mut self,
        dist: &Dist,
        log_std: &[f32],
        d_logp: &[f32],
        d_entropy: &[f32],
    ) -> Result<()> {
        self.d_out.resize(self.out.len(), 0.0);
        match dist {
            // The softmax of an evaluation is cached; after `act` it is recomputed.
            Dist::Categorical { cat, .. } if self.cache.len() == 2 * self.out.len() => cat
                .backward_cached(
                    &self.cache,
                    &self.idx,
                    Some(d_logp),
                    Some(d_entropy),
                    &mut self.d_out,
                )?,
            Dist::Categorical { cat, .. } => cat.backward(
                &self.out,
                &self.idx,
                Some(d_logp),
                Some(d_entropy),
                &mut self.d_out,
            )?,
            Dist::Gaussian { g, .. } if g.is_squashed() => {
                // H = -log π (see `evaluate`): its weight moves onto log π.
                self.d_log_std.resize(g.log_std_len(), 0.0);
                self.d_tmp.clear();
                self.d_tmp
                    .extend(d_logp.iter().zip(d_entropy).map(|(&l, &e)| l - e));
                g.backward(
                    &self.out,
                    log_std,
                    &self.acts,
                    Some(&self.d_tmp),
                    None,
                    &mut self.d_out,
                    &mut self.d_log_std,
                )?;
            }
            Dist::Gaussian { g, .. } => {
                self.d_log_std.resize(g.log_std_len(), 0.0);
                g.backward(
                    &self.out,
                    log_std,
                    &self.acts,
                    Some(d_logp),
                    Some(d_entropy),
                    &mut self.d_out,
                    &mut self.d_log_std,
                )?;
            }
        }
        Ok(())
    }

    /// Adds the Gaussian `d_log_std` of the latest backward into the log-std gradient.
    fn add_log_std_grad(&self, dist: &Dist, log_std_grad: &mut [f32]) {
        if let Dist::Gaussian { .. } = dist {
            for (g, d) in log_std_grad.iter_mut().zip(&self.d_log_std) {
                *g += d;
            }
        }
    }
}

/// The actor of a [`Policy`] with separate networks, borrowed apart from the critic by
/// [`Policy::split_mut`].
#[derive(Debug)]
pub struct ActorPart<'a> {
    net: NetPart<'a>,
    dist: &'a Dist,
    head: &'a mut Head,
    action_dim: usize,
}

impl<'a> ActorPart<'a> {
    /// Log-probabilities and entropies of stored `actions` of `batch` observations (the
    /// actor half of [`Policy::evaluate_actions`]).
    pub fn evaluate_actions(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        batch: usize,
        log_prob: &mut [f32],
        entropy: &mut [f32],
    ) -> Result<()> {
        let out = self.net.forward(obs, batch)?;
        self.head.out.clear();
        self.head.out.extend_from_slice(out);
        self.head.evaluate(
            self.dist,
            self.net.log_std(),
            actions,
            batch,
            self.action_dim,
            log_prob,
            entropy,
        )
    }

    /// Accumulates the gradient of `Σ_r d_logp[r] log π(a_r) + d_entropy[r] H_r` for the
    /// latest [`ActorPart::evaluate_actions`].
    pub fn backward(&mut self, d_logp: &[f32], d_entropy: &[f32]) -> Result<()> {
        self.head
            .backward(self.dist, self.net.log_std(), d_logp, d_entropy)?;
        self.net.backward(&self.head.d_out)?;
        self.head
            .add_log_std_grad(self.dist, self.net.log_std_grad_mut());
        Ok(())
    }

    /// The actor network (parameters, gradients, log-std).
    pub fn net(&mut self) -> &mut NetPart<'a> {
        &mut self.net
    }
}

impl<'a> Part<'a> for ActorPart<'a> {
    fn net_part(&mut self) -> &mut NetPart<'a> {
        &mut self.net
    }
}

impl<'a> Part<'a> for CriticPart<'a> {
    fn net_part(&mut self) -> &mut NetPart<'a> {
        &mut self.net
    }
}

/// A policy is what the network engine ([`rlforge_nn::engine`]) differentiates.
impl Model for Policy {
    type Actor<'a> = ActorPart<'a>;
    type Critic<'a> = CriticPart<'a>;

    fn network(&self) -> &ActorCritic {
        &self.net
    }

    fn network_mut(&mut self) -> &mut ActorCritic {
        &mut self.net
    }

    fn split(&mut self) -> Option<(ActorPart<'_>, CriticPart<'_>)> {
        self.split_mut()
    }
}

/// The critic of a [`Policy`] with separate networks (see [`Policy::split_mut`]).
#[derive(Debug)]
pub struct CriticPart<'a> {
    net: NetPart<'a>,
}

impl<'a> CriticPart<'a> {
    /// The values of `batch` observations into `out` (the critic half of
    /// [`Policy::evaluate_actions`]).
    pub fn values(&mut self, obs: &[f32], batch: usize, out: &mut [f32]) -> Result<()> {
        let v = self.net.forward(obs, batch)?;
        out[..batch].copy_from_slice(&v[..batch]);
        Ok(())
    }

    /// Accumulates the gradient of `Σ_r d_value[r] V_r` for the latest
    /// [`CriticPart::values`].
    pub fn backward(&mut self, d_value: &[f32]) -> Result<()> {
        Ok(self.net.backward(d_value)?)
    }

    /// The critic network.
    pub fn net(&mut self) -> &mut NetPart<'a> {
        &mut self.net
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd_check(policy: &mut Policy, obs: &[f32], actions: &[f32], batch: usize) {
        // L = Σ w_l logp + w_e H + w_v V with fixed weights; compare dL/dθ to central
        // finite differences (f32 network, so a loose tolerance).
        let wl: Vec<f32> = (0..batch).map(|i| 0.3 + 0.1 * i as f32).collect();
        let we: Vec<f32> = (0..batch).map(|i| -0.2 + 0.05 * i as f32).collect();
        let wv: Vec<f32> = (0..batch).map(|i| 0.5 - 0.1 * i as f32).collect();
        let loss = |p: &mut Policy| {
            let (mut lp, mut h, mut v) = (vec![0.0; batch], vec![0.0; batch], vec![0.0; batch]);
            p.evaluate_actions(obs, actions, batch, &mut lp, &mut h, &mut v)
                .unwrap();
            (0..batch)
                .map(|i| (wl[i] * lp[i] + we[i] * h[i] + wv[i] * v[i]) as f64)
                .sum::<f64>()
        };
        policy.net_mut().zero_grad();
        loss(policy);
        policy.backward(&wl, &we, &wv).unwrap();
        let grads = policy.net().grads().to_vec();
        let n = grads.len();
        for k in (0..n).step_by((n / 25).max(1)).chain([n - 1]) {
            let orig = policy.net().params()[k];
            let h = 1e-2f32;
            policy.net_mut().params_mut()[k] = orig + h;
            let lp = loss(policy);
            policy.net_mut().params_mut()[k] = orig - h;
            let lm = loss(policy);
            policy.net_mut().params_mut()[k] = orig;
            let fd = (lp - lm) / (2.0 * h as f64);
            assert!(
                (fd - grads[k] as f64).abs() < 2e-2 * (1.0 + fd.abs()),
                "param {k}: fd {fd} vs analytic {}",
                grads[k]
            );
        }
    }

    #[test]
    fn gradients_match_finite_differences_both_architectures_and_spaces() {
        let obs_space = Space::box_f32(&[-1.0; 3], &[1.0; 3]).unwrap();
        let obs: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
        for arch in [Architecture::Separate, Architecture::Shared] {
            let cfg = PolicyConfig {
                hidden: vec![8, 8],
                architecture: arch,
                ..PolicyConfig::default()
            };
            let mut rng = Rng::seed_from_u64(3);
            let disc = Space::discrete(3).unwrap();
            let mut p = Policy::new(&obs_space, &disc, &cfg, &mut rng).unwrap();
            // Larger output weights than the 0.01-gain init so the policy is not uniform.
            for x in p.net_mut().params_mut() {
                *x *= 1.5;
            }
            fd_check(&mut p, &obs, &[0.0, 2.0, 1.0, 2.0], 4);
            let cont = Space::box_f32(&[-2.0, -1.0], &[2.0, 1.0]).unwrap();
            let mut p = Policy::new(&obs_space, &cont, &cfg, &mut rng).unwrap();
            p.net_mut().log_std_mut().copy_from_slice(&[0.2, -0.3]);
            fd_check(&mut p, &obs, &[0.5, -0.2, 1.5, 0.1, -0.7, 0.9, 0.0, 2.5], 4);
            // State-dependent log-std: the head has 2 outputs per action dimension.
            let sd = PolicyConfig {
                log_std: LogStdMode::StateDependent,
                ..cfg.clone()
            };
            let mut p = Policy::new(&obs_space, &cont, &sd, &mut rng).unwrap();
            assert_eq!(p.net().log_std().len(), 0);
            for x in p.net_mut().params_mut() {
                *x *= 1.5;
            }
            fd_check(&mut p, &obs, &[0.5, -0.2, 1.5, 0.1, -0.7, 0.9, 0.0, 2.5], 4);
            // Tanh-squashed (stored actions in (-1, 1)), both log-std modes: the entropy
            // term is -log π, so its weight reaches the parameters through log π.
            for log_std in [LogStdMode::StateIndependent, LogStdMode::StateDependent] {
                let sq = PolicyConfig {
                    squash_output: true,
                    log_std,
                    ..cfg.clone()
                };
                let mut p = Policy::new(&obs_space, &cont, &sq, &mut rng).unwrap();
                for x in p.net_mut().params_mut() {
                    *x *= 1.5;
                }
                fd_check(
                    &mut p,
                    &obs,
                    &[0.5, -0.2, 0.9, 0.1, -0.7, 0.3, 0.0, -0.95],
                    4,
                );
            }
        }
    }

    #[test]
    fn squashed_actions_are_rescaled_to_the_bounds_and_need_finite_bounds() {
        let obs_space = Space::box_f32(&[-1.0], &[1.0]).unwrap();
        let cont = Space::box_f32(&[-2.0, 0.0], &[2.0, 10.0]).unwrap();
        let cfg = PolicyConfig {
            squash_output: true,
            ..PolicyConfig::default()
        };
        let mut rng = Rng::seed_from_u64(1);
        let mut p = Policy::new(&obs_space, &cont, &cfg, &mut rng).unwrap();
        assert!(p.describe().contains("tanh-squashed"));
        assert_eq!(
            p.env_actions(&[-1.0, 1.0, 0.0, 0.5]),
            ActionsRef::Continuous(&[-2.0, 10.0, 0.0, 7.5])
        );
        // Samples lie inside the bounds; their entropy is -log π.
        let (mut a, mut lp, mut v) = (vec![0.0; 6], vec![0.0; 3], vec![0.0; 3]);
        let obs = [0.2f32, -0.5, 0.9];
        p.act(&obs, 3, false, &mut rng, &mut a, &mut lp, &mut v)
            .unwrap();
        assert!(a.iter().all(|x| x.abs() < 1.0), "{a:?}");
        let (mut lp2, mut h) = (vec![0.0; 3], vec![0.0; 3]);
        p.evaluate_actions(&obs, &a, 3, &mut lp2, &mut h, &mut v)
            .unwrap();
        for r in 0..3 {
            assert_eq!(h[r], -lp2[r]);
            assert!((lp[r] - lp2[r]).abs() < 1e-4, "{lp:?} vs {lp2:?}");
        }
        let unbounded = Space::box_f32(&[f32::NEG_INFINITY], &[f32::INFINITY]).unwrap();
        let e = Policy::new(&obs_space, &unbounded, &cfg, &mut rng)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("policy.squash_output") && e.contains("finite"),
            "{e}"
        );
    }

    #[test]
    fn state_dependent_log_std_varies_with_the_state_and_is_validated() {
        let obs_space = Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap();
        let cont = Space::box_f32(&[-1.0], &[1.0]).unwrap();
        let cfg = PolicyConfig {
            log_std: LogStdMode::StateDependent,
            ..PolicyConfig::default()
        };
        let mut rng = Rng::seed_from_u64(5);
        let mut p = Policy::new(&obs_space, &cont, &cfg, &mut rng).unwrap();
        for x in p.net_mut().params_mut() {
            *x *= 4.0;
        }
        // Same action, two states: the entropies differ only through the log-std output.
        let obs = [0.9f32, -0.4, -0.8, 0.3];
        let (mut lp, mut h, mut v) = (vec![0.0; 2], vec![0.0; 2], vec![0.0; 2]);
        p.evaluate_actions(&obs, &[0.1, 0.1], 2, &mut lp, &mut h, &mut v)
            .unwrap();
        assert!((h[0] - h[1]).abs() > 1e-3, "entropies {h:?}");
        let bad = PolicyConfig {
            log_std_init: -0.5,
            ..cfg
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(
            e.contains("policy.log_std_init") && e.contains("state_dependent"),
            "{e}"
        );
    }

    #[test]
    fn gaussian_env_actions_are_clipped_and_discrete_shifted() {
        let obs_space = Space::box_f32(&[-1.0], &[1.0]).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let cont = Space::box_f32(&[-2.0], &[2.0]).unwrap();
        let mut p = Policy::new(&obs_space, &cont, &PolicyConfig::default(), &mut rng).unwrap();
        assert_eq!(
            p.env_actions(&[-5.0, 1.0, 7.0]),
            ActionsRef::Continuous(&[-2.0, 1.0, 2.0])
        );
        let disc = Space::discrete_from(3, -1).unwrap();
        let mut p = Policy::new(&obs_space, &disc, &PolicyConfig::default(), &mut rng).unwrap();
        assert_eq!(p.env_actions(&[0.0, 2.0]), ActionsRef::Discrete(&[-1, 1]));
        let a = p.predict(&[0.3], true, &mut rng).unwrap();
        assert!(disc.contains(a.as_ref()));
        assert!(p.predict(&[0.3, 0.1], true, &mut rng).is_err());
    }

    #[test]
    fn unsupported_action_space_is_named() {
        let obs_space = Space::box_f32(&[-1.0], &[1.0]).unwrap();
        let md = Space::multi_discrete(&[2, 3]).unwrap();
        let e = Policy::new(
            &obs_space,
            &md,
            &PolicyConfig::default(),
            &mut Rng::seed_from_u64(0),
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("MultiDiscrete") || e.to_string().contains("action"),
            "{e}"
        );
    }
}
