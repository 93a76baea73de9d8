//! One minibatch-gradient API for the on-policy updates: an [`Engine`] computes the
//! gradient of a [`Loss`] on a minibatch of rows, clips it by the global norm and takes the
//! optimizer step, in one of three ways chosen once at construction ([`EngineConfig`]):
//!
//! - **one pass**: forward, loss and backward of the whole minibatch on the calling thread;
//! - **row shards** (`shards > 1`): the minibatch's rows split into contiguous ranges, each
//!   differentiated on its own copy of the model on its own thread with the constants of
//!   the whole minibatch, the gradients then summed in shard order (the results depend on
//!   the number of shards, through the summation order, but not on the threads);
//! - **actor/critic split** (separate networks, Adam or RMSprop): the actor's terms and the
//!   critic's terms of the loss as two jobs, run in turn on this thread (`threads = 1`) or at
//!   the same time on two (`threads = 2`), each with its own slices of Adam's moments; the
//!   global norm joins the two networks' sums of squares in a fixed order, so the results
//!   do not depend on the thread count. A minibatch's Adam step is applied at the start of
//!   the next job run (or by [`Session::finish`]), which saves one hand-off per minibatch.
//!
//! Per network this is exactly the one-pass sequence zero-grad, forward, loss, backward,
//! clip, step, so one pass and the split give the same parameters bit for bit. Every
//! fork-join runs on [`rlforge_core::vector::pool::Pool`].
//!
//! An update is a [`Session`]: `engine.session(model, optimizer, max_norm)`, then one
//! [`Session::step`] per minibatch (with that minibatch's loss), then [`Session::finish`].

use std::ops::{AddAssign, Range};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use rlforge_core::fault;
use rlforge_core::vector::pool::Pool;

use crate::actor_critic::{ActorCritic, Architecture, NetPart};
use crate::error::NnError;
use crate::module::Parameters;
use crate::optim::{
    AdamStep, AdamSteps, AnyOptimizer, GroupOptimizer, Optimizer, RmsPropStep, RmsPropSteps,
    clip_checked, clip_coefficient, scale_grads, sum_of_squares,
};

/// A model the engine differentiates: an [`ActorCritic`] network plus whatever the loss
/// needs beside it (e.g. the action distribution), and, for separate networks, its actor
/// and critic borrowed apart.
pub trait Model: Clone + Send {
    /// The actor (with the log-std vector) of a split model.
    type Actor<'a>: Part<'a>
    where
        Self: 'a;
    /// The critic of a split model.
    type Critic<'a>: Part<'a>
    where
        Self: 'a;
    /// The network.
    fn network(&self) -> &ActorCritic;
    /// The network, mutable.
    fn network_mut(&mut self) -> &mut ActorCritic;
    /// The actor and the critic as two parts (separate networks), or `None` (shared trunk).
    fn split(&mut self) -> Option<(Self::Actor<'_>, Self::Critic<'_>)>;
}

/// One network of a split [`Model`].
pub trait Part<'a>: Send {
    /// Its parameters, gradients and log-std.
    fn net_part(&mut self) -> &mut NetPart<'a>;
}

impl<'a> Part<'a> for NetPart<'a> {
    fn net_part(&mut self) -> &mut NetPart<'a> {
        self
    }
}

impl Model for ActorCritic {
    type Actor<'a> = NetPart<'a>;
    type Critic<'a> = NetPart<'a>;

    fn network(&self) -> &ActorCritic {
        self
    }

    fn network_mut(&mut self) -> &mut ActorCritic {
        self
    }

    fn split(&mut self) -> Option<(NetPart<'_>, NetPart<'_>)> {
        self.split_mut()
    }
}

/// A loss over minibatches of rows (indices into the loss's own batch, e.g. a rollout
/// buffer). The engine zeroes the gradients before calling any of the `*_gradient`
/// methods, which run forward, loss and backward and return the row sums of the loss's
/// statistics. The actor's and the critic's terms must add up to the whole: for separate
/// networks `actor_gradient` and `critic_gradient` leave in each network exactly the
/// gradient `gradient` leaves there.
pub trait Loss<M: Model>: Sync {
    /// Constants of one minibatch computed over all its rows (e.g. advantage statistics),
    /// shared by its shards.
    type Consts: Copy + Send + Sync;
    /// Row sums of the statistics (losses, KL, ...): added in shard order, and the actor's
    /// added to the critic's.
    type Sums: Copy + Default + Send + AddAssign;
    /// Reused buffers of one gradient computation.
    type Scratch: Default + Send;
    /// The loss's error type.
    type Error: From<NnError> + Send;

    /// The constants of the minibatch `rows`.
    fn consts(&self, rows: &[usize]) -> Self::Consts;
    /// Forward, loss and backward of `rows` through the whole model.
    fn gradient(
        &self,
        model: &mut M,
        rows: &[usize],
        k: &Self::Consts,
        s: &mut Self::Scratch,
    ) -> Result<Self::Sums, Self::Error>;
    /// The actor's terms of [`Loss::gradient`] (split models only).
    fn actor_gradient(
        &self,
        actor: &mut M::Actor<'_>,
        rows: &[usize],
        k: &Self::Consts,
        s: &mut Self::Scratch,
    ) -> Result<Self::Sums, Self::Error>;
    /// Checks the sums of one minibatch before its gradient is clipped and stepped (e.g.
    /// that the loss is finite); the default accepts them.
    fn check(&self, sums: &Self::Sums) -> Result<(), Self::Error> {
        let _ = sums;
        Ok(())
    }
    /// The critic's terms of [`Loss::gradient`] (split models only).
    fn critic_gradient(
        &self,
        critic: &mut M::Critic<'_>,
        rows: &[usize],
        k: &Self::Consts,
        s: &mut Self::Scratch,
    ) -> Result<Self::Sums, Self::Error>;
}

/// What a session's steps update: the whole model ([`AnyOptimizer`]) or one group of its
/// parameters ([`GroupOptimizer`], e.g. only the critic of an actor-critic, with its own
/// learning rate). The actor/critic split needs the whole model's Adam or RMSprop.
pub trait Stepper: Send {
    /// Clips the gradients it steps to the global norm `max_norm` (if any), takes one
    /// optimizer step and returns the norm before clipping; a non-finite norm is
    /// [`NnError::NonFinite`] and nothing changes.
    fn clip_and_step(
        &mut self,
        params: &mut [f32],
        grads: &mut [f32],
        max_norm: Option<f32>,
    ) -> Result<f32, NnError>;
    /// The whole model's optimizer (`None` for a parameter group).
    fn whole(&mut self) -> Option<&mut AnyOptimizer>;
    /// The optimizer that steps (the group's own for a parameter group).
    fn optimizer_mut(&mut self) -> &mut AnyOptimizer;
}

impl Stepper for AnyOptimizer {
    fn clip_and_step(
        &mut self,
        params: &mut [f32],
        grads: &mut [f32],
        max_norm: Option<f32>,
    ) -> Result<f32, NnError> {
        let grad_norm = clip_checked(grads, max_norm)?;
        self.step(params, grads)?;
        Ok(grad_norm)
    }

    fn whole(&mut self) -> Option<&mut AnyOptimizer> {
        Some(self)
    }

    fn optimizer_mut(&mut self) -> &mut AnyOptimizer {
        self
    }
}

impl Stepper for GroupOptimizer {
    fn clip_and_step(
        &mut self,
        params: &mut [f32],
        grads: &mut [f32],
        max_norm: Option<f32>,
    ) -> Result<f32, NnError> {
        self.step(params, grads, max_norm)
    }

    fn whole(&mut self) -> Option<&mut AnyOptimizer> {
        None
    }

    fn optimizer_mut(&mut self) -> &mut AnyOptimizer {
        &mut self.optimizer
    }
}

/// How an [`Engine`] computes its gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EngineConfig {
    /// Row shards of each minibatch gradient (1: no sharding).
    pub shards: usize,
    /// Threads of the actor/critic split (1 or 2).
    pub threads: usize,
    /// Use the actor/critic split when `shards == 1`, the model has separate networks and
    /// the optimizer is elementwise (Adam or RMSprop); else one pass.
    pub split: bool,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            shards: 1,
            threads: 1,
            split: false,
        }
    }
}

/// What one minibatch step computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stepped<S> {
    /// Row sums of the loss's statistics.
    pub sums: S,
    /// The global gradient norm before clipping.
    pub grad_norm: f32,
}

/// Computes minibatch gradients and optimizer steps of one model (see the module docs),
/// for losses whose scratch type is `S` (the loss itself may change every update).
pub struct Engine<M: Model, S> {
    inner: Inner<M, S>,
}

enum Inner<M: Model, S> {
    OnePass {
        scratch: S,
    },
    Sharded {
        pool: Pool,
        shards: Vec<Mutex<Shard<M, S>>>,
    },
    Split {
        pool: Pool,
        actor: S,
        critic: S,
    },
}

/// One row shard: its copy of the model, its scratch and its rows of the minibatch.
struct Shard<M, S> {
    model: M,
    scratch: S,
    rows: Vec<usize>,
}

impl<M: Model, S> std::fmt::Debug for Engine<M, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mode = match &self.inner {
            Inner::OnePass { .. } => "one pass".to_owned(),
            Inner::Sharded { shards, .. } => format!("{} row shards", shards.len()),
            Inner::Split { pool, .. } => {
                format!("actor/critic split, {} threads", pool.workers() + 1)
            }
        };
        f.debug_struct("Engine").field("mode", &mode).finish()
    }
}

/// How long idle engine threads spin before parking.
const SPIN: Duration = Duration::from_micros(100);

/// A pool of `workers` threads for `tasks` tasks; if a thread cannot be started, one that
/// runs every task on the caller (the same results).
fn pool(workers: usize, tasks: usize) -> Result<Pool, NnError> {
    Pool::new(workers, tasks, SPIN)
        .or_else(|_| Pool::new(0, tasks, SPIN))
        .map_err(|e| NnError::Thread {
            what: "gradient engine",
            message: e.to_string(),
        })
}

/// Locks an engine job (never contended: each run works on each job once, on one thread;
/// a poisoned lock only means a job panicked, which the pool reports).
fn guard<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Rows of shard `k` of `shards` over a minibatch of `m` rows (contiguous, sizes differ by
/// at most one).
pub fn shard_rows(m: usize, shards: usize, k: usize) -> Range<usize> {
    k * m / shards..(k + 1) * m / shards
}

impl<M: Model, S: Default + Send> Engine<M, S> {
    /// The engine `config` selects for `model` and `optimizer` (see [`EngineConfig`]).
    pub fn new(config: EngineConfig, model: &M, optimizer: &AnyOptimizer) -> Result<Self, NnError> {
        if config.shards == 0 || !(1..=2).contains(&config.threads) {
            return Err(NnError::InvalidConfig {
                field: "engine",
                value: format!("shards = {}, threads = {}", config.shards, config.threads),
                expected: "shards >= 1 and threads 1 or 2",
            });
        }
        let inner = if config.shards > 1 {
            let shards = (0..config.shards)
                .map(|_| {
                    Mutex::new(Shard {
                        model: model.clone(),
                        scratch: S::default(),
                        rows: Vec::new(),
                    })
                })
                .collect();
            Inner::Sharded {
                pool: pool(config.shards - 1, config.shards)?,
                shards,
            }
        } else if config.split
            && model.network().spec().architecture == Architecture::Separate
            && matches!(optimizer, AnyOptimizer::Adam(_) | AnyOptimizer::RmsProp(_))
        {
            Inner::Split {
                pool: pool(config.threads - 1, 2)?,
                actor: S::default(),
                critic: S::default(),
            }
        } else {
            Inner::OnePass {
                scratch: S::default(),
            }
        };
        Ok(Self { inner })
    }

    /// Starts an update of `model` with `optimizer` (the whole model's, or one parameter
    /// group's in one pass or row shards), clipping each minibatch gradient to the global
    /// norm `max_norm` (no clipping for `None`).
    pub fn session<'s, L: Loss<M, Scratch = S>>(
        &'s mut self,
        model: &'s mut M,
        optimizer: &'s mut dyn Stepper,
        max_norm: Option<f32>,
    ) -> Result<Session<'s, M, L>, L::Error> {
        Ok(Session(match &mut self.inner {
            Inner::OnePass { scratch } => SessionInner::OnePass {
                model,
                optimizer,
                scratch,
                max_norm,
            },
            Inner::Sharded { pool, shards } => SessionInner::Sharded {
                model,
                optimizer,
                pool,
                outs: shards.iter().map(|_| Mutex::new(None)).collect(),
                shards,
                max_norm,
            },
            Inner::Split {
                pool,
                actor,
                critic,
            } => {
                let not_split = || NnError::InvalidConfig {
                    field: "engine",
                    value: "actor/critic split".into(),
                    expected: "separate networks and the whole model's Adam or RMSprop",
                };
                let optimizer = optimizer.whole().ok_or_else(not_split)?;
                let n = model.network().num_params();
                let state_len = match &*optimizer {
                    AnyOptimizer::Adam(a) => a.exp_avg().len(),
                    AnyOptimizer::RmsProp(r) => r.square_avg().len(),
                    _ => n,
                };
                if state_len != n {
                    return Err(NnError::Length {
                        what: "engine session optimizer state",
                        expected: n,
                        found: state_len,
                    }
                    .into());
                }
                let (mut a, c) = model.split().ok_or_else(not_split)?;
                let (ra, rl) = (a.net_part().range(), a.net_part().log_std_range());
                // Flat layout: [actor | critic | log_std]; each state buffer splits the same
                // way (an empty one, e.g. RMSprop's momentum when off, into three empties).
                let split3 = |buf: &'s mut [f32]| -> [&'s mut [f32]; 3] {
                    if buf.is_empty() {
                        return [&mut [], &mut [], &mut []];
                    }
                    let (a, rest) = buf.split_at_mut(ra.end);
                    let (c, ls) = rest.split_at_mut(rl.start - ra.end);
                    [a, c, ls]
                };
                let (steps, bufs): (Steps<'s>, [&'s mut [f32]; 3]) = match optimizer {
                    AnyOptimizer::Adam(adam) => {
                        let (steps, m, v) = adam.split_mut();
                        (Steps::Adam(steps), [m, v, &mut []])
                    }
                    AnyOptimizer::RmsProp(rms) => {
                        let (steps, sq, mom, ga) = rms.split_mut();
                        (Steps::RmsProp(steps), [sq, mom, ga])
                    }
                    _ => return Err(not_split().into()),
                };
                let [b0, b1, b2] = bufs;
                let [a0, c0, l0] = split3(b0);
                let [a1, c1, l1] = split3(b1);
                let [a2, c2, l2] = split3(b2);
                SessionInner::Split(SplitSession {
                    pool,
                    steps,
                    actor: Mutex::new(Job {
                        part: a,
                        state: [a0, a1, a2],
                        state_log_std: [l0, l1, l2],
                        scratch: actor,
                        out: None,
                    }),
                    critic: Mutex::new(Job {
                        part: c,
                        state: [c0, c1, c2],
                        state_log_std: [&mut [], &mut [], &mut []],
                        scratch: critic,
                        out: None,
                    }),
                    pending: None,
                    max_norm,
                })
            }
        }))
    }
}

/// The latest result of a job: `None` until it ran.
type Outcome<T, E> = Option<Result<T, E>>;

/// One update in progress (see [`Engine::session`]); end it with [`Session::finish`],
/// which applies a split session's last step (dropping it unfinished loses that step, and
/// debug builds fail loudly).
#[must_use = "an update session must end with Session::finish"]
pub struct Session<'s, M: Model + 's, L: Loss<M>>(SessionInner<'s, M, L>);

// One per update, never moved in a hot path: boxing the split state would only add a
// pointer chase per minibatch.
#[allow(clippy::large_enum_variant)]
enum SessionInner<'s, M: Model + 's, L: Loss<M>> {
    OnePass {
        model: &'s mut M,
        optimizer: &'s mut dyn Stepper,
        scratch: &'s mut L::Scratch,
        max_norm: Option<f32>,
    },
    Sharded {
        model: &'s mut M,
        optimizer: &'s mut dyn Stepper,
        pool: &'s mut Pool,
        shards: &'s [Mutex<Shard<M, L::Scratch>>],
        /// Each shard's latest result.
        outs: Vec<Mutex<Outcome<L::Sums, L::Error>>>,
        max_norm: Option<f32>,
    },
    Split(SplitSession<'s, M, L>),
}

impl<M: Model, L: Loss<M>> std::fmt::Debug for Session<'_, M, L> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Session")
    }
}

/// The job of one network of a split session: its part, its slices of the optimizer's
/// state buffers for its network and its log-std (Adam: `m, v`; RMSprop: square average,
/// momentum, gradient average), its scratch and its latest result.
struct Job<'s, P, L: Loss<M>, M: Model> {
    part: P,
    state: [&'s mut [f32]; 3],
    state_log_std: [&'s mut [f32]; 3],
    scratch: &'s mut L::Scratch,
    out: Outcome<(L::Sums, f64, f64), L::Error>,
}

/// The step counter of the split session's optimizer.
enum Steps<'s> {
    Adam(AdamSteps<'s>),
    RmsProp(RmsPropSteps<'s>),
}

/// The scalars of one optimizer step, applied by each job to its own slices.
#[derive(Clone, Debug)]
enum StepScalars {
    Adam(AdamStep),
    RmsProp(RmsPropStep),
}

impl Steps<'_> {
    fn begin_step(&mut self) -> StepScalars {
        match self {
            Steps::Adam(s) => StepScalars::Adam(s.begin_step()),
            Steps::RmsProp(s) => StepScalars::RmsProp(s.begin_step()),
        }
    }
}

impl StepScalars {
    fn apply(&self, p: &mut [f32], g: &[f32], state: &mut [&mut [f32]; 3]) -> Result<(), NnError> {
        let [s0, s1, s2] = state;
        match self {
            StepScalars::Adam(step) => step.apply(p, g, s0, s1),
            StepScalars::RmsProp(step) => step.apply(p, g, s0, s1, s2),
        }
    }
}

/// A split session's state.
struct SplitSession<'s, M: Model + 's, L: Loss<M>> {
    pool: &'s mut Pool,
    steps: Steps<'s>,
    actor: Mutex<Job<'s, M::Actor<'s>, L, M>>,
    critic: Mutex<Job<'s, M::Critic<'s>, L, M>>,
    /// The clip factor and step scalars of the minibatch whose step is still to apply.
    pending: Option<(Option<f32>, StepScalars)>,
    max_norm: Option<f32>,
}

impl<'s, M: Model + 's, L: Loss<M>> Session<'s, M, L> {
    /// The gradient of `loss` on the minibatch `rows`, clipped, and the optimizer step (in
    /// a split session the step is applied by the next `step` or by [`Session::finish`]).
    /// A non-finite gradient norm is an [`NnError::NonFinite`] and no step is taken.
    pub fn step(&mut self, loss: &L, rows: &[usize]) -> Result<Stepped<L::Sums>, L::Error> {
        let k = loss.consts(rows);
        match &mut self.0 {
            SessionInner::OnePass {
                model,
                optimizer,
                scratch,
                max_norm,
            } => {
                model.network_mut().zero_grad();
                let sums = loss.gradient(model, rows, &k, scratch)?;
                loss.check(&sums)?;
                let (params, grads) = model.network_mut().params_and_grads_mut();
                fault::poison("gradient", grads);
                let grad_norm = optimizer.clip_and_step(params, grads, *max_norm)?;
                Ok(Stepped { sums, grad_norm })
            }
            SessionInner::Sharded {
                model,
                optimizer,
                pool,
                shards,
                outs,
                max_norm,
            } => {
                let n = shards.len();
                for (i, sh) in shards.iter().enumerate() {
                    let mut sh = guard(sh);
                    sh.rows.clear();
                    sh.rows
                        .extend_from_slice(&rows[shard_rows(rows.len(), n, i)]);
                    sh.model
                        .network_mut()
                        .params_mut()
                        .copy_from_slice(model.network().params());
                }
                let outs = &*outs;
                pool.run(&|t| {
                    let mut sh = guard(&shards[t]);
                    let Shard {
                        model,
                        scratch,
                        rows,
                    } = &mut *sh;
                    model.network_mut().zero_grad();
                    *guard(&outs[t]) = Some(loss.gradient(model, rows, &k, scratch));
                })
                .map_err(|_| NnError::WorkerPanicked {
                    what: "gradient engine (row shards)",
                })?;
                let mut sums = L::Sums::default();
                for (i, sh) in shards.iter().enumerate() {
                    let sh = guard(sh);
                    let part = guard(&outs[i]).take().ok_or(NnError::WorkerPanicked {
                        what: "gradient engine (row shards)",
                    })??;
                    sums += part;
                    let g = sh.model.network().grads();
                    let dst = model.network_mut().grads_mut();
                    if i == 0 {
                        dst.copy_from_slice(g);
                    } else {
                        for (d, &x) in dst.iter_mut().zip(g) {
                            *d += x;
                        }
                    }
                }
                loss.check(&sums)?;
                let (params, grads) = model.network_mut().params_and_grads_mut();
                fault::poison("gradient", grads);
                let grad_norm = optimizer.clip_and_step(params, grads, *max_norm)?;
                Ok(Stepped { sums, grad_norm })
            }
            SessionInner::Split(s) => s.step(loss, Some((rows, &k))),
        }
    }

    /// Ends the update: applies a split session's pending step. (The fault hook's
    /// `"parameters"` and `"optimizer state"` sites, [`rlforge_core::fault`], are here, for
    /// the whole model's optimizer.)
    pub fn finish(self, loss: &L) -> Result<(), L::Error> {
        match self.0 {
            SessionInner::Split(mut s) => {
                let out = s.step(loss, None).map(|_| ());
                s.pending = None;
                out
            }
            SessionInner::OnePass {
                model, optimizer, ..
            }
            | SessionInner::Sharded {
                model, optimizer, ..
            } => {
                // (A parameter group's session is one of several in an update: its caller
                // places these sites at the update's end.)
                if let Some(whole) = optimizer.whole() {
                    fault::poison("parameters", model.network_mut().params_mut());
                    fault::poison("optimizer state", whole.state_mut()[0]);
                }
                Ok(())
            }
        }
    }
}

impl<M: Model, L: Loss<M>> Drop for SplitSession<'_, M, L> {
    fn drop(&mut self) {
        debug_assert!(
            self.pending.is_none() || std::thread::panicking(),
            "a split engine session was dropped with a step pending: call Session::finish"
        );
    }
}

impl<'s, M: Model + 's, L: Loss<M>> SplitSession<'s, M, L> {
    /// One run of the two jobs: the pending step, then (with `input`) the gradient of the
    /// minibatch and its sums of squares; the caller then forms the global norm
    /// `sqrt((actor + critic) + log_std)`, the clip factor and the next Adam scalars.
    fn step(
        &mut self,
        loss: &L,
        input: Option<(&[usize], &L::Consts)>,
    ) -> Result<Stepped<L::Sums>, L::Error> {
        let pending = self.pending.take();
        let pending = pending.as_ref();
        let (actor, critic) = (&self.actor, &self.critic);
        self.pool
            .run(&|t| {
                if t == 0 {
                    let mut job = guard(actor);
                    job.out = Some(run_job(&mut job, pending, input, |part, rows, k, s| {
                        loss.actor_gradient(part, rows, k, s)
                    }));
                } else {
                    let mut job = guard(critic);
                    job.out = Some(run_job(&mut job, pending, input, |part, rows, k, s| {
                        loss.critic_gradient(part, rows, k, s)
                    }));
                }
            })
            .map_err(|_| NnError::WorkerPanicked {
                what: "gradient engine (actor/critic split)",
            })?;
        let lost = || NnError::WorkerPanicked {
            what: "gradient engine (actor/critic split)",
        };
        let (a, a_sq, a_sq_ls) = guard(actor).out.take().ok_or_else(lost)??;
        let (c, c_sq, _) = guard(critic).out.take().ok_or_else(lost)??;
        if input.is_none() {
            return Ok(Stepped {
                sums: L::Sums::default(),
                grad_norm: 0.0,
            });
        }
        // The global norm over [actor | critic | log_std], in that order.
        let norm = ((a_sq + c_sq) + a_sq_ls).sqrt() as f32;
        if !norm.is_finite() {
            return Err(NnError::NonFinite {
                what: "gradient norm",
                value: norm as f64,
            }
            .into());
        }
        let mut sums = a;
        sums += c;
        loss.check(&sums)?;
        let coef = self.max_norm.and_then(|m| clip_coefficient(norm, m));
        self.pending = Some((coef, self.steps.begin_step()));
        Ok(Stepped {
            sums,
            grad_norm: norm,
        })
    }
}

/// One job's share of a split run: the pending (clipped) Adam step on its network and
/// log-std, then the gradient of its terms and its sums of squares `(network, log-std)`.
fn run_job<'s, 'p, P: Part<'p>, L: Loss<M>, M: Model>(
    job: &mut Job<'s, P, L, M>,
    pending: Option<&(Option<f32>, StepScalars)>,
    input: Option<(&[usize], &L::Consts)>,
    gradient: impl FnOnce(&mut P, &[usize], &L::Consts, &mut L::Scratch) -> Result<L::Sums, L::Error>,
) -> Result<(L::Sums, f64, f64), L::Error> {
    let Job {
        part,
        state,
        state_log_std,
        scratch,
        ..
    } = job;
    if let Some((coef, step)) = pending {
        let (p, g, lp, lg) = part.net_part().params_and_grads_mut();
        if let Some(c) = coef {
            scale_grads(g, *c);
            scale_grads(lg, *c);
        }
        step.apply(p, g, state)?;
        step.apply(lp, lg, state_log_std)?;
        if input.is_none() {
            // The update's last step (`Session::finish`).
            fault::poison("parameters", p);
            fault::poison("optimizer state", state[0]);
        }
    }
    let Some((rows, k)) = input else {
        return Ok((L::Sums::default(), 0.0, 0.0));
    };
    part.net_part().zero_grad();
    let sums = gradient(part, rows, k, scratch)?;
    fault::poison("gradient", part.net_part().params_and_grads_mut().1);
    let net = part.net_part();
    Ok((
        sums,
        sum_of_squares(net.grads()),
        sum_of_squares(net.log_std_grad()),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ActorCriticSpec;
    use crate::optim::{Adam, AdamConfig, Sgd, SgdConfig, clip_grad_norm, global_norm};
    use rlforge_core::Rng;

    /// `L = ½ mean(|π(x)|²) + ½ mean((V(x) − y)²)` over rows of fixed inputs `x`, targets `y`.
    struct Quadratic {
        obs: Vec<f32>,
        y: Vec<f32>,
        /// Make every gradient NaN (to test the non-finite check).
        poison: bool,
        /// Panic in the critic's gradient (to test a job that panics on a worker).
        panic: bool,
    }

    #[derive(Default)]
    struct Scratch {
        x: Vec<f32>,
        d_pi: Vec<f32>,
        d_v: Vec<f32>,
    }

    #[derive(Clone, Copy, Default, Debug, PartialEq)]
    struct Sums(f64, f64);

    impl AddAssign for Sums {
        fn add_assign(&mut self, o: Sums) {
            self.0 += o.0;
            self.1 += o.1;
        }
    }

    const OBS: usize = 3;
    const PI: usize = 2;

    impl Quadratic {
        fn gather(&self, rows: &[usize], s: &mut Scratch) {
            s.x.clear();
            for &i in rows {
                s.x.extend_from_slice(&self.obs[i * OBS..(i + 1) * OBS]);
            }
        }

        fn policy_terms(&self, out: &[f32], inv: f32, s: &mut Scratch) -> Sums {
            let scale = if self.poison { f32::NAN } else { inv };
            s.d_pi = out.iter().map(|o| o * scale).collect();
            Sums(out.iter().map(|&o| 0.5 * (o * o) as f64).sum(), 0.0)
        }

        fn value_terms(&self, rows: &[usize], v: &[f32], inv: f32, s: &mut Scratch) -> Sums {
            assert!(!self.panic, "a loss that panics");
            s.d_v = rows
                .iter()
                .zip(v)
                .map(|(&i, &v)| (v - self.y[i]) * inv)
                .collect();
            Sums(
                0.0,
                rows.iter()
                    .zip(v)
                    .map(|(&i, &v)| 0.5 * ((v - self.y[i]) as f64).powi(2))
                    .sum(),
            )
        }
    }

    impl Loss<ActorCritic> for Quadratic {
        type Consts = f32;
        type Sums = Sums;
        type Scratch = Scratch;
        type Error = NnError;

        fn consts(&self, rows: &[usize]) -> f32 {
            1.0 / rows.len() as f32
        }

        fn gradient(
            &self,
            net: &mut ActorCritic,
            rows: &[usize],
            inv: &f32,
            s: &mut Scratch,
        ) -> Result<Sums, NnError> {
            self.gather(rows, s);
            let (pi, v) = net.forward(&s.x, rows.len())?;
            let (pi, v) = (pi.to_vec(), v.to_vec());
            let mut out = self.policy_terms(&pi, *inv, s);
            out += self.value_terms(rows, &v, *inv, s);
            net.backward(Some(&s.d_pi), Some(&s.d_v))?;
            Ok(out)
        }

        fn actor_gradient(
            &self,
            actor: &mut NetPart<'_>,
            rows: &[usize],
            inv: &f32,
            s: &mut Scratch,
        ) -> Result<Sums, NnError> {
            self.gather(rows, s);
            let pi = actor.forward(&s.x, rows.len())?.to_vec();
            let out = self.policy_terms(&pi, *inv, s);
            actor.backward(&s.d_pi)?;
            Ok(out)
        }

        fn critic_gradient(
            &self,
            critic: &mut NetPart<'_>,
            rows: &[usize],
            inv: &f32,
            s: &mut Scratch,
        ) -> Result<Sums, NnError> {
            self.gather(rows, s);
            let v = critic.forward(&s.x, rows.len())?.to_vec();
            let out = self.value_terms(rows, &v, *inv, s);
            critic.backward(&s.d_v)?;
            Ok(out)
        }
    }

    fn setup(n: usize) -> (ActorCritic, Quadratic) {
        let spec = ActorCriticSpec {
            obs_dim: OBS,
            policy_dim: PI,
            hidden: vec![8],
            log_std_dim: 0,
            ..ActorCriticSpec::default()
        };
        let net = ActorCritic::new(spec, &mut Rng::seed_from_u64(3)).unwrap();
        let obs = (0..n * OBS).map(|i| (i as f32 * 0.37).sin()).collect();
        let y = (0..n).map(|i| (i as f32 * 0.9).cos()).collect();
        (
            net,
            Quadratic {
                obs,
                y,
                poison: false,
                panic: false,
            },
        )
    }

    /// Runs `batches` through an engine of `config` with Adam; returns the parameters and
    /// the per-step results.
    fn run(
        config: EngineConfig,
        batches: &[Vec<usize>],
        max_norm: Option<f32>,
    ) -> (Vec<f32>, Vec<Stepped<Sums>>) {
        run_with(config, batches, max_norm, adam)
    }

    fn adam(n: usize) -> AnyOptimizer {
        AnyOptimizer::Adam(Adam::new(AdamConfig::cleanrl(1e-2), n).unwrap())
    }

    fn rmsprop(n: usize) -> AnyOptimizer {
        let c = crate::optim::RmsPropConfig {
            momentum: 0.5,
            centered: true,
            ..crate::optim::RmsPropConfig::sb3_a2c(1e-2)
        };
        AnyOptimizer::RmsProp(crate::optim::RmsProp::new(c, n).unwrap())
    }

    fn run_with(
        config: EngineConfig,
        batches: &[Vec<usize>],
        max_norm: Option<f32>,
        make: fn(usize) -> AnyOptimizer,
    ) -> (Vec<f32>, Vec<Stepped<Sums>>) {
        let (mut net, loss) = setup(32);
        let mut opt = make(net.num_params());
        let mut engine: Engine<ActorCritic, Scratch> = Engine::new(config, &net, &opt).unwrap();
        let mut session = engine.session(&mut net, &mut opt, max_norm).unwrap();
        let steps = batches
            .iter()
            .map(|rows| session.step(&loss, rows).unwrap())
            .collect();
        session.finish(&loss).unwrap();
        (net.params().to_vec(), steps)
    }

    fn batches() -> Vec<Vec<usize>> {
        let mut order: Vec<usize> = (0..32).collect();
        let mut rng = Rng::seed_from_u64(8);
        let mut out = Vec::new();
        for _ in 0..3 {
            rng.shuffle(&mut order);
            out.extend(order.chunks(8).map(<[usize]>::to_vec));
        }
        out
    }

    /// The split (at 1 and 2 threads) leaves the same parameters as the one pass bit for
    /// bit; the sharded sum is the one-pass gradient up to rounding.
    #[test]
    fn every_engine_computes_the_one_pass_update() {
        let b = batches();
        // The one-pass reference: a shared-trunk net would change the model, so run the one
        // pass by hand with the same clip and Adam.
        let (mut net, loss) = setup(32);
        let mut adam = Adam::new(AdamConfig::cleanrl(1e-2), net.num_params()).unwrap();
        let mut s = Scratch::default();
        let mut want = Vec::new();
        for rows in &b {
            net.zero_grad();
            let sums = loss
                .gradient(&mut net, rows, &loss.consts(rows), &mut s)
                .unwrap();
            let (p, g) = net.params_and_grads_mut();
            let norm = clip_grad_norm(g, 0.5);
            adam.step(p, g).unwrap();
            want.push((sums, norm));
        }
        for threads in [1, 2] {
            let (params, steps) = run(
                EngineConfig {
                    shards: 1,
                    threads,
                    split: true,
                },
                &b,
                Some(0.5),
            );
            assert_eq!(params, net.params(), "split, {threads} threads");
            for (s, (w, wn)) in steps.iter().zip(&want) {
                assert_eq!(s.sums, *w);
                assert!((s.grad_norm - wn).abs() <= 1e-6 * wn);
            }
        }
        let (params, _) = run(
            EngineConfig {
                split: true,
                shards: 3,
                threads: 1,
            },
            &b,
            Some(0.5),
        );
        for (a, w) in params.iter().zip(net.params()) {
            assert!((a - w).abs() < 1e-4, "3 shards: {a} vs {w}");
        }
        // Two runs of the same engine give the same bits.
        assert_eq!(
            run(
                EngineConfig {
                    split: true,
                    shards: 3,
                    threads: 1
                },
                &b,
                Some(0.5)
            )
            .0,
            params
        );
    }

    /// RMSprop (with momentum and centering, so every state buffer splits) in the split
    /// engine leaves the parameters of the one pass, at 1 and 2 threads.
    #[test]
    fn the_split_steps_rmsprop_like_the_one_pass() {
        let b = batches();
        let one = EngineConfig {
            split: false,
            shards: 1,
            threads: 1,
        };
        let (want, _) = run_with(one, &b, Some(0.5), rmsprop);
        for threads in [1, 2] {
            let cfg = EngineConfig {
                split: true,
                shards: 1,
                threads,
            };
            assert_eq!(
                run_with(cfg, &b, Some(0.5), rmsprop).0,
                want,
                "{threads} threads"
            );
        }
    }

    #[test]
    fn one_pass_for_other_optimizers_and_no_clip_without_a_limit() {
        let (mut net, loss) = setup(16);
        let mut opt = AnyOptimizer::Sgd(
            Sgd::new(
                SgdConfig {
                    lr: 0.0,
                    ..SgdConfig::default()
                },
                net.num_params(),
            )
            .unwrap(),
        );
        let mut engine: Engine<ActorCritic, Scratch> =
            Engine::new(EngineConfig::default(), &net, &opt).unwrap();
        assert!(format!("{engine:?}").contains("one pass"));
        let rows: Vec<usize> = (0..16).collect();
        let mut session = engine.session(&mut net, &mut opt, None).unwrap();
        let step = session.step(&loss, &rows).unwrap();
        session.finish(&loss).unwrap();
        // Without a limit the gradient is left unclipped: its norm is the reported one.
        let norm = global_norm(net.grads());
        assert_eq!(norm, step.grad_norm);
        assert!(norm > 0.5, "{norm}");
    }

    /// A loss that panics on a worker (or on the caller) is an error, not a hang or an
    /// abort, in every mode.
    #[test]
    fn a_panicking_loss_is_an_error() {
        for (split, shards, threads) in [(false, 1, 1), (false, 2, 1), (true, 1, 2), (true, 1, 1)] {
            let config = EngineConfig {
                split,
                shards,
                threads,
            };
            let (mut net, mut loss) = setup(8);
            loss.panic = true;
            let mut opt = adam(net.num_params());
            let mut engine: Engine<ActorCritic, Scratch> = Engine::new(config, &net, &opt).unwrap();
            let mut session = engine.session(&mut net, &mut opt, Some(0.5)).unwrap();
            let rows: Vec<usize> = (0..8).collect();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                session.step(&loss, &rows)
            }));
            match r {
                // One pass runs on the caller: the panic is the caller's own.
                Err(_) => assert!(!split && shards == 1, "{config:?}"),
                Ok(e) => {
                    let e = e.unwrap_err();
                    assert!(
                        matches!(e, NnError::WorkerPanicked { .. }),
                        "{config:?}: {e}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_non_finite_gradient_is_an_error_and_no_step() {
        for config in [
            EngineConfig::default(),
            EngineConfig {
                split: true,
                shards: 2,
                threads: 1,
            },
            EngineConfig {
                split: true,
                shards: 1,
                threads: 2,
            },
        ] {
            let (mut net, mut loss) = setup(8);
            loss.poison = true;
            let before = net.params().to_vec();
            let mut opt =
                AnyOptimizer::Adam(Adam::new(AdamConfig::cleanrl(1e-2), net.num_params()).unwrap());
            let mut engine: Engine<ActorCritic, Scratch> = Engine::new(config, &net, &opt).unwrap();
            let mut session = engine.session(&mut net, &mut opt, Some(0.5)).unwrap();
            let e = session
                .step(&loss, &(0..8).collect::<Vec<_>>())
                .unwrap_err();
            assert!(
                matches!(
                    e,
                    NnError::NonFinite {
                        what: "gradient norm",
                        ..
                    }
                ),
                "{config:?}: {e}"
            );
            session.finish(&loss).unwrap();
            assert_eq!(net.params(), &before[..], "{config:?}");
        }
        let (net, _) = setup(4);
        let opt = AnyOptimizer::Adam(Adam::new(AdamConfig::default(), net.num_params()).unwrap());
        for bad in [
            EngineConfig {
                split: true,
                shards: 0,
                threads: 1,
            },
            EngineConfig {
                split: true,
                shards: 1,
                threads: 3,
            },
        ] {
            assert!(Engine::<ActorCritic, Scratch>::new(bad, &net, &opt).is_err());
        }
    }
}
