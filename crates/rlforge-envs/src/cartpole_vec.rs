//! [`CartPoleVec`]: `N` CartPole-v1 envs as one struct-of-arrays [`VectorEnv`], bit-identical
//! to `SyncVectorEnv<TimeLimit<CartPole>>` (either autoreset mode, any thread count) but
//! without the per-env `Env` call, action check and `Info` handling.
//!
//! The state lives in four `f64` arrays (x, x_dot, theta, theta_dot) plus per-env step
//! counters and generators. A step runs over blocks of [`BLOCK`] envs in three passes:
//!
//! 1. `NextStep` resets of the envs whose episode ended last step (scalar, ~5% of envs,
//!    gathered branch-free first so that the random few cost no mispredicted branches);
//! 2. `sin`/`cos` of every pole angle with a certified small-angle kernel (the private
//!    `sincos` module: libm's bits, or a flag), then libm itself for the flagged values
//!    (~7% of sines, ~4% of cosines);
//! 3. the physics of [`crate::cartpole::CartPoleDynamics::step_dynamics`], operation for
//!    operation in the same order, then termination, time limit, rewards and episode
//!    statistics, all branch-free so the compiler vectorises the loop.
//!
//! `SameStep` mode adds a fourth, scalar pass resetting the envs that just ended.
//! Every observation, reward and status has the same bits as the scalar envs (tested below
//! and in `tests/cartpole_vec.rs`).
//!
//! # Kernels and threads
//! [`Kernel::Auto`] picks, at run time, the AVX-512 or else AVX2 build (both with FMA) of
//! the passes on CPUs that have them (the FMA is used only inside the exact products of the
//! sin/cos kernel, never in the physics, whose roundings must match the scalar env; Rust
//! never contracts `a * b + c` by itself) and otherwise [`Kernel::Libm`], the
//! same passes calling `f64::sin`/`f64::cos` ([`Kernel::Portable`], the certified kernel
//! with Dekker's products on the baseline target, is slower than libm there).
//! With `threads > 1` the envs are split into one contiguous task per thread (at least
//! 128 envs each; the calling thread's share adapts to how long the workers take, see the
//! private `Balance`) run on a [`Gang`], a persistent pool whose job (step the lanes of task
//! `t`) is fixed when the env is built, so that a step costs each worker one cache line
//! written by the caller (the epoch) and one written back (its task's stamp): each thread
//! claims its own task first and then takes any task nobody has claimed yet, idle workers
//! spin 50 µs and then park (faster than core's per-step-closure `Pool`, whose job a
//! worker reaches through a chain of lines on the caller's stack; the A/B figures are in
//! `docs/measurements.md`). Actions
//! are checked and packed into bytes by the calling thread first, so the pool threads read
//! 1 byte per env that crossed cores, not 8. Envs are
//! independent and each has its own generator, so results do not depend on the thread
//! count or on which thread ran a task.

mod sincos;

use std::mem::MaybeUninit;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicPtr, AtomicUsize, Ordering};
use std::time::Duration;

use rlforge_core::error::check_len;
use rlforge_core::numpy_random::Generator;
use rlforge_core::{ActionsRef, AutoresetMode, CoreError, Info, Space, Status, VectorEnv};

use crate::cartpole::{CartPole, CartPoleParams, KinematicsIntegrator};

use rlforge_core::vector::pool::{Gang, Job};

/// Gymnasium's reset range `U(-0.05, 0.05)` for each state variable.
const RESET_LOW: f64 = -0.05;
const RESET_HIGH: f64 = 0.05;

/// Envs per block: the block's temporaries stay in L1.
pub const BLOCK: usize = 64;

/// Smallest number of envs per thread task.
const MIN_TASK: usize = 128;

/// How long an idle worker spins for the next step before it parks.
const SPIN: Duration = Duration::from_micros(50);

/// Envs the caller's share moves by, at most once per [`BALANCE_WINDOW`] steps. With the
/// lanes on cache-line boundaries, a split at a multiple of 8 shares no line of the 4- and
/// 8-byte lanes between threads; a step of 64 (sharing none of the byte lanes either)
/// measured slower (`docs/measurements.md`).
const SPLIT_STEP: usize = 8;

/// Steps over which [`Balance`] counts how often the caller waited.
const BALANCE_WINDOW: u32 = 64;

/// Balances the caller's share of the envs against the workers'.
///
/// The caller starts its task at once, while a worker starts only once the new epoch has
/// crossed cores and ends with one more crossing, and the caller alone packs the actions:
/// how the two compare depends on the machine. So the caller's share adapts: over each
/// window of [`BALANCE_WINDOW`] steps, if the caller found a worker's task still running
/// in more than 5/8 of them it takes [`SPLIT_STEP`] more envs, in fewer than 3/8 it gives
/// that many away (each move shifts a few cache lines of state to the other core). On the
/// project's 2-core VM an even split was slower than giving the caller a few more envs
/// (`docs/measurements.md`).
#[derive(Clone, Copy, Debug)]
struct Balance {
    steps: u32,
    waited: u32,
    min: usize,
    max: usize,
}

impl Balance {
    fn new(num_envs: usize, threads: usize) -> Self {
        // Every task keeps at least half a block per thread's even share.
        let share = num_envs / threads.max(1);
        let min = (share / 2).max(SPLIT_STEP) / SPLIT_STEP * SPLIT_STEP;
        // Rounded down to a multiple of SPLIT_STEP too, so the caller's boundary stays on
        // one (`min` is one, and `num_envs - min * (threads - 1) >= min`).
        let max = num_envs.saturating_sub(min * (threads.max(2) - 1)) / SPLIT_STEP * SPLIT_STEP;
        Self {
            steps: 0,
            waited: 0,
            min,
            max,
        }
    }

    /// Counts one step and moves `split` at the end of a window.
    #[inline]
    fn record(&mut self, waited: bool, split: &AtomicUsize) {
        self.steps += 1;
        self.waited += u32::from(waited);
        if self.steps < BALANCE_WINDOW {
            return;
        }
        let b = split.load(Ordering::Relaxed);
        let next = if self.waited * 8 > self.steps * 5 {
            (b + SPLIT_STEP).min(self.max)
        } else if self.waited * 8 < self.steps * 3 {
            b.saturating_sub(SPLIT_STEP).max(self.min)
        } else {
            b
        };
        if next != b {
            split.store(next, Ordering::Relaxed);
        }
        self.steps = 0;
        self.waited = 0;
    }
}

/// Which implementation of the step loop runs. Every kernel gives the same bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// The fastest the CPU supports: [`Kernel::Avx512`], [`Kernel::Avx2`], else
    /// [`Kernel::Libm`] (on baseline SSE2 the exact products of [`Kernel::Portable`] cost
    /// more than they save).
    #[default]
    Auto,
    /// `f64::sin`/`f64::cos` for every env (the reference loop).
    Libm,
    /// The certified sin/cos kernel, compiled for the build's baseline target.
    Portable,
    /// The certified kernel compiled for AVX2 + FMA (x86-64 only, checked at run time).
    Avx2,
    /// The certified kernel compiled for AVX-512 (F, DQ, VL) + FMA (x86-64 only, checked).
    Avx512,
}

/// Options of a [`CartPoleVec`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartPoleVecOptions {
    /// Physical constants (Gymnasium's by default).
    pub params: CartPoleParams,
    /// Time limit (500, CartPole-v1's).
    pub max_episode_steps: u64,
    /// Autoreset mode (`NextStep`, Gymnasium 1.x's default).
    pub autoreset: AutoresetMode,
    /// Threads stepping the envs, the caller's included (1).
    pub threads: usize,
    /// Step loop implementation ([`Kernel::Auto`]).
    pub kernel: Kernel,
}

impl Default for CartPoleVecOptions {
    fn default() -> Self {
        Self {
            params: CartPoleParams::default(),
            max_episode_steps: 500,
            autoreset: AutoresetMode::NextStep,
            threads: 1,
            kernel: Kernel::Auto,
        }
    }
}

/// The kernel actually run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Resolved {
    Libm,
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    has_avx2_fma()
        && std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512bw")
}

impl Kernel {
    fn resolve(self) -> Result<Resolved, CoreError> {
        match self {
            Kernel::Libm => Ok(Resolved::Libm),
            Kernel::Portable => Ok(Resolved::Portable),
            #[cfg(target_arch = "x86_64")]
            Kernel::Auto if has_avx512() => Ok(Resolved::Avx512),
            #[cfg(target_arch = "x86_64")]
            Kernel::Auto if has_avx2_fma() => Ok(Resolved::Avx2),
            // Without FMA the exact products cost more than libm's sin/cos save.
            Kernel::Auto => Ok(Resolved::Libm),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 if has_avx2_fma() => Ok(Resolved::Avx2),
            Kernel::Avx2 => Err(CoreError::InvalidConfig {
                field: "kernel",
                value: "Avx2".into(),
                expected: "a kernel this CPU supports (it lacks AVX2 or FMA): Auto or Portable",
            }),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 if has_avx512() => Ok(Resolved::Avx512),
            Kernel::Avx512 => Err(CoreError::InvalidConfig {
                field: "kernel",
                value: "Avx512".into(),
                expected: "a kernel this CPU supports (it lacks AVX-512 F/DQ/VL/BW or FMA): Auto or Portable",
            }),
        }
    }
}

/// Loop-invariant step constants.
#[derive(Clone, Copy, Debug)]
struct Config {
    p: CartPoleParams,
    total_mass: f64,
    polemass_length: f64,
    semi_implicit: bool,
    alive: f64,
    dead: f64,
    max_steps: u64,
    next_step: bool,
    kernel: Resolved,
}

/// Spare elements at the end of each lane buffer (for aligning its start).
const PAD: usize = 64;

/// Per-env state and output buffers (owned here, used through [`RawLanes`]).
#[derive(Clone, Debug)]
struct Lanes {
    n: usize,
    x: Vec<f64>,
    x_dot: Vec<f64>,
    theta: Vec<f64>,
    theta_dot: Vec<f64>,
    elapsed: Vec<u64>,
    rngs: Vec<Generator>,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    statuses: Vec<Status>,
    autoreset: Vec<bool>,
    was_reset: Vec<bool>,
    final_obs: Vec<f32>,
    final_mask: Vec<bool>,
    ep_return: Vec<f64>,
    done_return: Vec<f64>,
    done_length: Vec<u64>,
}

/// Mutable views of the lanes of a range of envs.
struct LanesMut<'a> {
    x: &'a mut [f64],
    x_dot: &'a mut [f64],
    theta: &'a mut [f64],
    theta_dot: &'a mut [f64],
    elapsed: &'a mut [u64],
    rngs: &'a mut [Generator],
    obs: &'a mut [f32],
    rewards: &'a mut [f64],
    statuses: &'a mut [Status],
    autoreset: &'a mut [bool],
    was_reset: &'a mut [bool],
    final_obs: &'a mut [f32],
    final_mask: &'a mut [bool],
    ep_return: &'a mut [f64],
    done_return: &'a mut [f64],
    done_length: &'a mut [u64],
}

impl Lanes {
    /// Buffers for `n` envs, each `PAD` elements longer so that its lanes can start on a
    /// cache line (see [`Lanes::raw`]).
    fn new(n: usize) -> Self {
        let m = n + PAD;
        Self {
            n,
            x: vec![0.0; m],
            x_dot: vec![0.0; m],
            theta: vec![0.0; m],
            theta_dot: vec![0.0; m],
            elapsed: vec![0; m],
            // The scalar env's stream before its first seeded reset.
            rngs: vec![Generator::unseeded(); m],
            obs: vec![0.0; n * 4 + PAD],
            rewards: vec![0.0; m],
            statuses: vec![Status::Running; m],
            autoreset: vec![false; m],
            was_reset: vec![false; m],
            final_obs: vec![0.0; n * 4 + PAD],
            final_mask: vec![false; m],
            ep_return: vec![0.0; m],
            done_return: vec![0.0; m],
            done_length: vec![0; m],
        }
    }

    /// Pointers to the lanes, each buffer's first on a 64-byte boundary, so that threads
    /// stepping neighbouring ranges split at a multiple of [`SPLIT_STEP`] envs share no
    /// cache line of any buffer wider than a byte per env (faster than the allocator's
    /// 16-byte alignment at 1 and 2 threads, `docs/measurements.md`).
    fn raw(&mut self) -> RawLanes {
        // `Vec::as_mut_ptr`, not the slice's: it materialises no `&mut [T]`, so the
        // pointers carry the `Vec`'s own permission and a later read through the `Vec`
        // (e.g. the derived `Debug`) does not invalidate them (Tree Borrows).
        fn line<T>(v: &mut Vec<T>) -> *mut T {
            let p = v.as_mut_ptr();
            // `PAD` elements of at least one byte cover any offset to the next line; when no
            // offset reaches one (usize::MAX, e.g. a 16-byte-aligned generator at 16 mod 64) stay put.
            let off = match p.align_offset(64) {
                o if o <= PAD => o,
                _ => 0,
            };
            // SAFETY: `off <= PAD` and every buffer has `PAD` spare elements.
            unsafe { p.add(off) }
        }
        RawLanes {
            n: self.n,
            x: line(&mut self.x),
            x_dot: line(&mut self.x_dot),
            theta: line(&mut self.theta),
            theta_dot: line(&mut self.theta_dot),
            elapsed: line(&mut self.elapsed),
            rngs: line(&mut self.rngs),
            obs: line(&mut self.obs),
            rewards: line(&mut self.rewards),
            statuses: line(&mut self.statuses),
            autoreset: line(&mut self.autoreset),
            was_reset: line(&mut self.was_reset),
            final_obs: line(&mut self.final_obs),
            final_mask: line(&mut self.final_mask),
            ep_return: line(&mut self.ep_return),
            done_return: line(&mut self.done_return),
            done_length: line(&mut self.done_length),
        }
    }
}

impl<'a> LanesMut<'a> {
    fn len(&self) -> usize {
        self.x.len()
    }

    /// The lanes of envs `r` (a sub-range of `0..len`).
    #[inline(always)]
    fn range(&mut self, r: Range<usize>) -> LanesMut<'_> {
        let o = r.start * 4..r.end * 4;
        LanesMut {
            x: &mut self.x[r.clone()],
            x_dot: &mut self.x_dot[r.clone()],
            theta: &mut self.theta[r.clone()],
            theta_dot: &mut self.theta_dot[r.clone()],
            elapsed: &mut self.elapsed[r.clone()],
            rngs: &mut self.rngs[r.clone()],
            obs: &mut self.obs[o.clone()],
            rewards: &mut self.rewards[r.clone()],
            statuses: &mut self.statuses[r.clone()],
            autoreset: &mut self.autoreset[r.clone()],
            was_reset: &mut self.was_reset[r.clone()],
            final_obs: &mut self.final_obs[o],
            final_mask: &mut self.final_mask[r.clone()],
            ep_return: &mut self.ep_return[r.clone()],
            done_return: &mut self.done_return[r.clone()],
            done_length: &mut self.done_length[r],
        }
    }

    /// Draws env `j`'s reset state from its generator and writes its observation.
    #[inline(always)]
    fn reset_env(&mut self, j: usize) {
        let r = &mut self.rngs[j];
        self.x[j] = r.uniform(RESET_LOW, RESET_HIGH);
        self.x_dot[j] = r.uniform(RESET_LOW, RESET_HIGH);
        self.theta[j] = r.uniform(RESET_LOW, RESET_HIGH);
        self.theta_dot[j] = r.uniform(RESET_LOW, RESET_HIGH);
        self.elapsed[j] = 0;
        let o = &mut self.obs[j * 4..j * 4 + 4];
        o[0] = self.x[j] as f32;
        o[1] = self.x_dot[j] as f32;
        o[2] = self.theta[j] as f32;
        o[3] = self.theta_dot[j] as f32;
    }
}

/// Shared views of the lanes the accessors read.
struct LanesRef<'a> {
    x: &'a [f64],
    x_dot: &'a [f64],
    theta: &'a [f64],
    theta_dot: &'a [f64],
    obs: &'a [f32],
    rewards: &'a [f64],
    statuses: &'a [Status],
    final_obs: &'a [f32],
    final_mask: &'a [bool],
    was_reset: &'a [bool],
    done_return: &'a [f64],
    done_length: &'a [u64],
}

/// Raw pointers to the lanes. Taken once from the [`Lanes`] at construction; from then on
/// every access, on the calling thread or a worker, goes through them (so no reference
/// derived from the `Vec`s invalidates the pointers the workers hold).
#[derive(Clone, Copy, Debug)]
struct RawLanes {
    n: usize,
    x: *mut f64,
    x_dot: *mut f64,
    theta: *mut f64,
    theta_dot: *mut f64,
    elapsed: *mut u64,
    rngs: *mut Generator,
    obs: *mut f32,
    rewards: *mut f64,
    statuses: *mut Status,
    autoreset: *mut bool,
    was_reset: *mut bool,
    final_obs: *mut f32,
    final_mask: *mut bool,
    ep_return: *mut f64,
    done_return: *mut f64,
    done_length: *mut u64,
}

// SAFETY: the lanes are only written by `CartPoleVec`'s `&mut self` methods, during which
// each thread turns only its own task's range into slices (see `CartPoleVec::step`).
unsafe impl Sync for RawLanes {}
// SAFETY: as above; the buffers are owned by the `CartPoleVec` and outlive its workers.
unsafe impl Send for RawLanes {}

impl RawLanes {
    /// The lanes of envs `r`.
    ///
    /// # Safety
    /// `r` must lie within `0..n`, the `Lanes` must stay alive and otherwise untouched
    /// while the result is used, and no two live results may overlap.
    unsafe fn range(&self, r: Range<usize>) -> LanesMut<'_> {
        debug_assert!(r.start <= r.end && r.end <= self.n);
        let (s, m) = (r.start, r.end - r.start);
        // SAFETY: in bounds of each buffer (`n` envs, `4 n` observation values) and
        // disjoint from every other live range, by the caller's contract.
        unsafe {
            use std::slice::from_raw_parts_mut as mk;
            LanesMut {
                x: mk(self.x.add(s), m),
                x_dot: mk(self.x_dot.add(s), m),
                theta: mk(self.theta.add(s), m),
                theta_dot: mk(self.theta_dot.add(s), m),
                elapsed: mk(self.elapsed.add(s), m),
                rngs: mk(self.rngs.add(s), m),
                obs: mk(self.obs.add(s * 4), m * 4),
                rewards: mk(self.rewards.add(s), m),
                statuses: mk(self.statuses.add(s), m),
                autoreset: mk(self.autoreset.add(s), m),
                was_reset: mk(self.was_reset.add(s), m),
                final_obs: mk(self.final_obs.add(s * 4), m * 4),
                final_mask: mk(self.final_mask.add(s), m),
                ep_return: mk(self.ep_return.add(s), m),
                done_return: mk(self.done_return.add(s), m),
                done_length: mk(self.done_length.add(s), m),
            }
        }
    }
}

/// Caller-owned buffers that [`CartPoleVec::step_into`] also writes a step's results into,
/// each thread the rows of the envs it stepped: observations (`4 * num_envs` values, env
/// after env), rewards, and `terminated`/`truncated` flags (`num_envs` each).
///
/// Why: a thread that reads the rows another core has just written pulls each cache line
/// across (and that core pulls it back when it steps again). Copying every output on the
/// calling thread after a 2-thread step of 1,024 envs cost 1.4 µs of 6.4 µs on the
/// project's 2-core VM (0.6 µs of 8.1 µs on one thread): a fifth of the step for the Python
/// binding, which must hand out fresh arrays. The buffers may be uninitialised (a fresh
/// `numpy.empty`): every element is written.
#[derive(Debug)]
pub struct StepOutputs<'a> {
    /// `4 * num_envs` observation values, env after env (as [`VectorEnv::observations`]).
    pub obs: &'a mut [MaybeUninit<f32>],
    /// One reward per env.
    pub rewards: &'a mut [MaybeUninit<f64>],
    /// `status == Terminated` per env.
    pub terminated: &'a mut [MaybeUninit<bool>],
    /// `status == Truncated` per env.
    pub truncated: &'a mut [MaybeUninit<bool>],
}

/// The pointers of a [`StepOutputs`] for the step running now (null: none), written by the
/// caller before a batch and read by the job after the batch's epoch (which orders them).
#[derive(Debug, Default)]
struct OutSlot {
    obs: AtomicPtr<MaybeUninit<f32>>,
    rewards: AtomicPtr<MaybeUninit<f64>>,
    terminated: AtomicPtr<MaybeUninit<bool>>,
    truncated: AtomicPtr<MaybeUninit<bool>>,
}

impl OutSlot {
    fn set(&self, out: Option<&mut StepOutputs<'_>>) {
        let (o, r, te, tr) = match out {
            Some(out) => (
                out.obs.as_mut_ptr(),
                out.rewards.as_mut_ptr(),
                out.terminated.as_mut_ptr(),
                out.truncated.as_mut_ptr(),
            ),
            None => (
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            ),
        };
        self.obs.store(o, Ordering::Relaxed);
        self.rewards.store(r, Ordering::Relaxed);
        self.terminated.store(te, Ordering::Relaxed);
        self.truncated.store(tr, Ordering::Relaxed);
    }

    /// Writes the results of envs `r` (whose lanes are `l`) into the outputs, if any.
    ///
    /// # Safety
    /// The pointers, if set, come from a [`StepOutputs`] for `n >= r.end` envs that stays
    /// borrowed while this runs, and no other thread writes rows `r` meanwhile.
    #[inline]
    unsafe fn write(&self, l: &LanesMut<'_>, r: Range<usize>) {
        let obs = self.obs.load(Ordering::Relaxed);
        if obs.is_null() {
            return;
        }
        let (s, m) = (r.start, r.len());
        // SAFETY: by the contract, each pointer addresses a buffer covering rows `r`, which
        // only this thread touches now.
        unsafe {
            use std::slice::from_raw_parts_mut as mk;
            write_outputs(
                l,
                mk(obs.add(4 * s), 4 * m),
                mk(self.rewards.load(Ordering::Relaxed).add(s), m),
                mk(self.terminated.load(Ordering::Relaxed).add(s), m),
                mk(self.truncated.load(Ordering::Relaxed).add(s), m),
            );
        }
    }
}

/// Copies the observations, rewards and statuses (as two flags) of the envs of `l`.
#[inline]
fn write_outputs(
    l: &LanesMut<'_>,
    obs: &mut [MaybeUninit<f32>],
    rewards: &mut [MaybeUninit<f64>],
    terminated: &mut [MaybeUninit<bool>],
    truncated: &mut [MaybeUninit<bool>],
) {
    for (o, &x) in obs.iter_mut().zip(l.obs.iter()) {
        o.write(x);
    }
    for (o, &x) in rewards.iter_mut().zip(l.rewards.iter()) {
        o.write(x);
    }
    for ((te, tr), s) in terminated
        .iter_mut()
        .zip(truncated.iter_mut())
        .zip(l.statuses.iter())
    {
        te.write(*s == Status::Terminated);
        tr.write(*s == Status::Truncated);
    }
}

/// `N` CartPole envs with a `max_episode_steps` time limit, stepped as a batch.
/// See the [module docs](self).
pub struct CartPoleVec {
    /// Worker threads (with `threads > 1`); declared first, so they exit before the
    /// buffers they point into are freed.
    gang: Option<Gang>,
    /// The workers' job (with `threads > 1`), for moving the caller's share.
    job: Option<Arc<StepJob>>,
    balance: Balance,
    cfg: Config,
    /// Every access to the lanes goes through these pointers (see [`RawLanes`]).
    raw: RawLanes,
    /// Owns the buffers `raw` points into; not touched after construction.
    _lanes: Lanes,
    /// The last step's actions, checked and packed into bytes (`num_envs` of them), written
    /// by the calling thread before each batch: a pointer into `_packed`.
    packed: *mut u8,
    _packed: Vec<u8>,
    infos: Vec<Info>,
    threads: usize,
    observation_space: Space,
    action_space: Space,
    ready: bool,
}

impl std::fmt::Debug for CartPoleVec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CartPoleVec")
            .field("num_envs", &self.raw.n)
            .field("threads", &self.threads)
            .field("kernel", &self.kernel())
            .field("next_step", &self.cfg.next_step)
            .field(
                "split",
                &self.job.as_ref().map(|j| j.split.load(Ordering::Relaxed)),
            )
            .field("ready", &self.ready)
            .finish_non_exhaustive()
    }
}

// SAFETY: the raw pointers point into buffers this value owns; workers use them only while
// a `&mut self` method runs `Gang::run`.
unsafe impl Send for CartPoleVec {}
// SAFETY: `&self` methods only read the lanes, and nothing writes them meanwhile (writes
// need `&mut self`).
unsafe impl Sync for CartPoleVec {}

/// The job the workers run: step the envs of one task.
///
/// Task 0, the calling thread's, is envs `0..split`; the workers' tasks split the rest
/// evenly. `split` moves by [`SPLIT_STEP`] envs between steps (see [`Balance`]); it is
/// written only by the caller, between batches, and read by the job after the batch's epoch
/// (whose publication orders it).
#[derive(Debug)]
struct StepJob {
    cfg: Config,
    raw: RawLanes,
    packed: *const u8,
    workers: usize,
    split: AtomicUsize,
    /// Where the running step also writes its results ([`CartPoleVec::step_into`]).
    out: OutSlot,
}

// SAFETY: see `CartPoleVec::step`: a task's lanes and actions are touched only by the thread
// that claimed it, while the caller's `step` waits for the batch.
unsafe impl Send for StepJob {}
// SAFETY: as above.
unsafe impl Sync for StepJob {}

impl StepJob {
    /// Envs of task `t`.
    #[inline]
    fn task(&self, t: usize) -> Range<usize> {
        let b = self.split.load(Ordering::Relaxed);
        if t == 0 {
            return 0..b;
        }
        let (rest, k) = (self.raw.n - b, t - 1);
        b + k * rest / self.workers..b + (k + 1) * rest / self.workers
    }

    fn run(&self, t: usize) {
        let r = self.task(t);
        // SAFETY: the tasks' ranges are disjoint and within the lanes, each is claimed by
        // one thread per batch, and the batch runs only inside `CartPoleVec::step` (a
        // `Gang` claim proves its `run` is live), after the caller packed the actions and
        // while it touches neither the lanes nor the actions.
        let (mut lanes, actions) = unsafe {
            (
                self.raw.range(r.clone()),
                std::slice::from_raw_parts(self.packed.add(r.start), r.len()),
            )
        };
        step_lanes(&self.cfg, lanes.range(0..r.len()), actions);
        // SAFETY: `step_into` set the pointers (if any) from outputs it borrows until the
        // batch is over, and rows `r` are this task's alone.
        unsafe { self.out.write(&lanes, r) };
    }
}

impl CartPoleVec {
    /// `num_envs` CartPole-v1 envs (Gymnasium's constants, 500-step limit, `NextStep`).
    pub fn new(num_envs: usize) -> Result<Self, CoreError> {
        Self::with_options(num_envs, CartPoleVecOptions::default())
    }

    /// `num_envs` envs with other constants and time limit (`>= 1` each).
    pub fn with_params(
        num_envs: usize,
        params: CartPoleParams,
        max_episode_steps: u64,
    ) -> Result<Self, CoreError> {
        Self::with_options(
            num_envs,
            CartPoleVecOptions {
                params,
                max_episode_steps,
                ..CartPoleVecOptions::default()
            },
        )
    }

    /// `num_envs` envs with every option (see [`CartPoleVecOptions`]).
    pub fn with_options(num_envs: usize, opts: CartPoleVecOptions) -> Result<Self, CoreError> {
        let invalid = |field, value: String, expected| CoreError::InvalidConfig {
            field,
            value,
            expected,
        };
        if num_envs == 0 {
            return Err(invalid("num_envs", "0".into(), "at least one env"));
        }
        if opts.max_episode_steps == 0 {
            return Err(invalid("max_episode_steps", "0".into(), "at least 1"));
        }
        if opts.threads == 0 {
            return Err(invalid("threads", "0".into(), "at least 1"));
        }
        let kernel = opts.kernel.resolve()?;
        let p = opts.params;
        let proto = CartPole::with_params(p).map_err(|e| CoreError::Env {
            env: "CartPoleVec".into(),
            reason: e.to_string(),
        })?;
        let (alive, dead) = if p.sutton_barto_reward {
            (0.0, -1.0)
        } else {
            (1.0, 1.0)
        };
        let cfg = Config {
            p,
            total_mass: p.total_mass(),
            polemass_length: p.polemass_length(),
            semi_implicit: p.kinematics_integrator == KinematicsIntegrator::SemiImplicitEuler,
            alive,
            dead,
            max_steps: opts.max_episode_steps,
            next_step: opts.autoreset == AutoresetMode::NextStep,
            kernel,
        };
        // One contiguous task per thread (at least MIN_TASK envs each): each thread
        // keeps its envs in its own cache, and a thread that is late has its task taken
        // whole by one that is done. Finer tasks measured slower (`docs/measurements.md`):
        // they get stolen, and each stolen task moves its envs to the other core.
        let threads = opts.threads.min(num_envs.div_ceil(MIN_TASK)).max(1);
        let mut lanes = Lanes::new(num_envs);
        let raw = lanes.raw();
        let mut packed_buf = vec![0u8; num_envs];
        let packed = packed_buf.as_mut_ptr();
        let (gang, job) = if threads > 1 {
            // The caller's task starts at its share in whole blocks.
            let split = num_envs.div_ceil(BLOCK) / threads * BLOCK;
            let job = Arc::new(StepJob {
                cfg,
                raw,
                packed,
                workers: threads - 1,
                split: AtomicUsize::new(split),
                out: OutSlot::default(),
            });
            let j = Arc::clone(&job);
            let run: Job = Box::new(move |t| j.run(t));
            let gang =
                Gang::new(threads - 1, threads, SPIN, run).map_err(|e| CoreError::Worker {
                    chunk: 0,
                    reason: format!("could not spawn worker threads: {e}"),
                })?;
            (Some(gang), Some(job))
        } else {
            (None, None)
        };
        let balance = Balance::new(num_envs, threads);
        Ok(Self {
            gang,
            job,
            balance,
            cfg,
            raw,
            _lanes: lanes,
            packed,
            _packed: packed_buf,
            infos: vec![Info::new(); num_envs],
            threads,
            observation_space: rlforge_core::Env::observation_space(&proto).clone(),
            action_space: rlforge_core::Env::action_space(&proto).clone(),
            ready: false,
        })
    }

    /// Threads stepping the envs (the requested count, capped at one per 128 envs).
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The kernel that runs (after resolving [`Kernel::Auto`]).
    pub fn kernel(&self) -> Kernel {
        match self.cfg.kernel {
            Resolved::Libm => Kernel::Libm,
            Resolved::Portable => Kernel::Portable,
            #[cfg(target_arch = "x86_64")]
            Resolved::Avx2 => Kernel::Avx2,
            #[cfg(target_arch = "x86_64")]
            Resolved::Avx512 => Kernel::Avx512,
        }
    }

    /// Every env's lanes, for writing.
    fn lanes_mut(&mut self) -> LanesMut<'_> {
        // SAFETY: `&mut self`: no worker runs and nothing else reads the lanes.
        unsafe { self.raw.range(0..self.raw.n) }
    }

    /// Every env's lanes, for reading.
    fn lanes(&self) -> LanesRef<'_> {
        let r = &self.raw;
        let n = r.n;
        // SAFETY: in bounds; writes need `&mut self`, so none happens while this lives.
        unsafe {
            use std::slice::from_raw_parts as mk;
            LanesRef {
                x: mk(r.x, n),
                x_dot: mk(r.x_dot, n),
                theta: mk(r.theta, n),
                theta_dot: mk(r.theta_dot, n),
                obs: mk(r.obs, n * 4),
                rewards: mk(r.rewards, n),
                statuses: mk(r.statuses, n),
                final_obs: mk(r.final_obs, n * 4),
                final_mask: mk(r.final_mask, n),
                was_reset: mk(r.was_reset, n),
                done_return: mk(r.done_return, n),
                done_length: mk(r.done_length, n),
            }
        }
    }

    /// Overwrites env `i`'s float64 state `[x, x_dot, theta, theta_dot]` and observation row,
    /// like assigning Gymnasium's `env.unwrapped.state`; step counters and a pending
    /// `NextStep` reset are kept.
    pub fn set_state(&mut self, i: usize, state: [f64; 4]) -> Result<(), CoreError> {
        let n = self.num_envs();
        if i >= n {
            return Err(CoreError::InvalidConfig {
                field: "index",
                value: i.to_string(),
                expected: "an env index below num_envs",
            });
        }
        let l = self.lanes_mut();
        [l.x[i], l.x_dot[i], l.theta[i], l.theta_dot[i]] = state;
        for (o, v) in l.obs[i * 4..i * 4 + 4].iter_mut().zip(state) {
            *o = v as f32;
        }
        Ok(())
    }

    /// Resets every env, env `i` reseeded with `seed(i)` when that is `Some` (`None`
    /// continues its stream).
    fn reset_seeded(&mut self, seed: impl Fn(usize) -> Option<u64>) {
        let mut l = self.lanes_mut();
        for i in 0..l.len() {
            if let Some(s) = seed(i) {
                l.rngs[i] = Generator::new(u128::from(s));
            }
            l.reset_env(i);
        }
        let l = self.lanes_mut();
        l.rewards.fill(0.0);
        l.statuses.fill(Status::Running);
        l.autoreset.fill(false);
        l.was_reset.fill(false);
        l.final_mask.fill(false);
        l.ep_return.fill(0.0);
        l.done_return.fill(0.0);
        l.done_length.fill(0);
        self.ready = true;
    }

    /// Env `i`'s float64 state `[x, x_dot, theta, theta_dot]` (Gymnasium's `state`).
    pub fn state(&self, i: usize) -> Option<[f64; 4]> {
        let l = self.lanes();
        Some([
            *l.x.get(i)?,
            *l.x_dot.get(i)?,
            *l.theta.get(i)?,
            *l.theta_dot.get(i)?,
        ])
    }
}

/// Packs `actions` into `packed` (`a as u8`) and returns the OR of all of them as `u64`
/// (above 1 iff some action is not 0 or 1), vectorised with the kernel's instruction set.
fn pack_actions(kernel: Resolved, actions: &[i64], packed: &mut [u8]) -> u64 {
    #[inline(always)]
    fn pack(actions: &[i64], packed: &mut [u8]) -> u64 {
        let mut any = 0u64;
        for (p, &a) in packed.iter_mut().zip(actions) {
            any |= a as u64;
            *p = a as u8;
        }
        any
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2")]
    fn pack_avx512(actions: &[i64], packed: &mut [u8]) -> u64 {
        pack(actions, packed)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn pack_avx2(actions: &[i64], packed: &mut [u8]) -> u64 {
        pack(actions, packed)
    }
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Resolved::Avx512` is only chosen when the CPU has AVX-512 F/DQ/VL/BW.
        Resolved::Avx512 => unsafe { pack_avx512(actions, packed) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Resolved::Avx2` is only chosen when the CPU has AVX2 and FMA.
        Resolved::Avx2 => unsafe { pack_avx2(actions, packed) },
        _ => pack(actions, packed),
    }
}

/// Steps the envs of `l` with `actions` (checked: 0 or 1, one per env).
fn step_lanes(cfg: &Config, l: LanesMut<'_>, actions: &[u8]) {
    match cfg.kernel {
        Resolved::Libm => step_blocks::<false, false>(cfg, l, actions),
        Resolved::Portable => step_blocks::<true, false>(cfg, l, actions),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Resolved::Avx2` is only chosen when the CPU has AVX2 and FMA.
        Resolved::Avx2 => unsafe { step_blocks_avx2(cfg, l, actions) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Resolved::Avx512` is only chosen when the CPU has these features.
        Resolved::Avx512 => unsafe { step_blocks_avx512(cfg, l, actions) },
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn step_blocks_avx512(cfg: &Config, l: LanesMut<'_>, actions: &[u8]) {
    step_blocks::<true, true>(cfg, l, actions);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn step_blocks_avx2(cfg: &Config, l: LanesMut<'_>, actions: &[u8]) {
    step_blocks::<true, true>(cfg, l, actions);
}

#[inline(always)]
fn step_blocks<const FAST: bool, const FMA: bool>(
    cfg: &Config,
    mut l: LanesMut<'_>,
    actions: &[u8],
) {
    let n = l.len();
    let mut start = 0;
    while start < n {
        let end = (start + BLOCK).min(n);
        step_block::<FAST, FMA>(cfg, l.range(start..end), &actions[start..end]);
        start = end;
    }
}

/// One step of at most [`BLOCK`] envs: the passes of the module docs.
#[inline(always)]
fn step_block<const FAST: bool, const FMA: bool>(
    cfg: &Config,
    mut l: LanesMut<'_>,
    actions: &[u8],
) {
    let m = l.len();
    let p = &cfg.p;
    let actions = &actions[..m];

    // 1. NextStep: envs whose episode ended last step are reset instead of stepped.
    let mut reset = [false; BLOCK];
    let reset = &mut reset[..m];
    if cfg.next_step {
        reset.copy_from_slice(&l.autoreset[..m]);
        for j in flagged(reset) {
            l.reset_env(j);
        }
    }

    // 2. sin and cos of every angle.
    let mut sin = [0.0f64; BLOCK];
    let mut cos = [0.0f64; BLOCK];
    let (sin, cos) = (&mut sin[..m], &mut cos[..m]);
    let theta = &l.theta[..m];
    if FAST {
        // Lanes whose value must come from libm (a reset env's values are discarded below).
        let mut sin_libm = [false; BLOCK];
        let mut cos_libm = [false; BLOCK];
        let (sin_libm, cos_libm) = (&mut sin_libm[..m], &mut cos_libm[..m]);
        for j in 0..m {
            let (s, c, s_ok, c_ok) = sincos::sin_cos::<FMA>(theta[j]);
            sin[j] = s;
            cos[j] = c;
            sin_libm[j] = !(s_ok | reset[j]);
            cos_libm[j] = !(c_ok | reset[j]);
        }
        for j in flagged(sin_libm) {
            sin[j] = theta[j].sin();
        }
        for j in flagged(cos_libm) {
            cos[j] = theta[j].cos();
        }
    } else {
        for j in 0..m {
            if !reset[j] {
                sin[j] = theta[j].sin();
                cos[j] = theta[j].cos();
            }
        }
    }

    // 3. Physics (CartPoleDynamics::step_dynamics, operation for operation); reset envs
    // keep their state. Then time limit and bookkeeping; reset envs report reward 0 and
    // Running. Separate branch-free loops, so the compiler vectorises each.
    let mut force = [0.0f64; BLOCK];
    let force = &mut force[..m];
    for j in 0..m {
        force[j] = if actions[j] == 1 {
            p.force_mag
        } else {
            -p.force_mag
        };
    }
    let state = State {
        x: &mut l.x[..m],
        x_dot: &mut l.x_dot[..m],
        theta: &mut l.theta[..m],
        theta_dot: &mut l.theta_dot[..m],
    };
    if cfg.semi_implicit {
        physics::<true>(cfg, state, force, sin, cos, reset);
    } else {
        physics::<false>(cfg, state, force, sin, cos, reset);
    }
    let (x, x_dot, theta, theta_dot) = (&l.x[..m], &l.x_dot[..m], &l.theta[..m], &l.theta_dot[..m]);
    let obs = &mut l.obs[..m * 4];
    for j in 0..m {
        obs[j * 4] = x[j] as f32;
        obs[j * 4 + 1] = x_dot[j] as f32;
        obs[j * 4 + 2] = theta[j] as f32;
        obs[j * 4 + 3] = theta_dot[j] as f32;
    }
    let mut out = [false; BLOCK];
    let out = &mut out[..m];
    for j in 0..m {
        out[j] = (x[j] < -p.x_threshold)
            | (x[j] > p.x_threshold)
            | (theta[j] < -p.theta_threshold_radians)
            | (theta[j] > p.theta_threshold_radians);
    }
    let (elapsed, rewards, statuses) = (
        &mut l.elapsed[..m],
        &mut l.rewards[..m],
        &mut l.statuses[..m],
    );
    let (autoreset, was_reset, final_mask) = (
        &mut l.autoreset[..m],
        &mut l.was_reset[..m],
        &mut l.final_mask[..m],
    );
    let (done_return, done_length) = (&mut l.done_return[..m], &mut l.done_length[..m]);
    let mut done = [false; BLOCK];
    let mut terminated = [false; BLOCK];
    let (done, terminated) = (&mut done[..m], &mut terminated[..m]);
    for j in 0..m {
        let r = reset[j];
        let term = !r & out[j];
        // The step counter is also the episode length (both restart at every reset).
        let steps = elapsed[j] + u64::from(!r);
        elapsed[j] = steps;
        let truncated = !r & (steps >= cfg.max_steps);
        let d = term | truncated;
        // Termination wins over truncation (Status::from_flags).
        statuses[j] = if term {
            Status::Terminated
        } else if truncated {
            Status::Truncated
        } else {
            Status::Running
        };
        done_length[j] = if d { steps } else { done_length[j] };
        autoreset[j] = d & cfg.next_step;
        was_reset[j] = r;
        final_mask[j] = false;
        done[j] = d;
        terminated[j] = term;
    }
    let ep_return = &mut l.ep_return[..m];
    let (alive, dead) = (cfg.alive, cfg.dead);
    for j in 0..m {
        let reward = if terminated[j] { dead } else { alive };
        let reward = if reset[j] { 0.0 } else { reward };
        rewards[j] = reward;
        let ret = ep_return[j] + reward;
        let d = done[j];
        done_return[j] = if d { ret } else { done_return[j] };
        ep_return[j] = if d { 0.0 } else { ret };
    }

    // 4. SameStep: envs that just ended keep their final observation and are reset now.
    if !cfg.next_step {
        for j in flagged(done) {
            let (o, f) = (&l.obs[j * 4..j * 4 + 4], &mut l.final_obs[j * 4..j * 4 + 4]);
            f.copy_from_slice(o);
            l.final_mask[j] = true;
            l.was_reset[j] = true;
            l.reset_env(j);
        }
    }
}

/// The indices `j` with `flags[j]` set (at most [`BLOCK`] flags), in increasing order.
/// A few lanes per block are set, at random, so a branch per lane would be mispredicted
/// for each of them: the flags are packed into a bit mask first (eight per multiply, see
/// [`mask_of`]) and the set bits are visited with `trailing_zeros`, which measured faster
/// than a branch-free gather of indices into a byte buffer (`docs/measurements.md`).
#[inline(always)]
fn flagged(flags: &[bool]) -> Bits {
    Bits(mask_of(flags))
}

/// Bit `j` set where `flags[j]` is (`flags.len() <= 64`).
#[inline(always)]
fn mask_of(flags: &[bool]) -> u64 {
    let chunks = flags.chunks_exact(8);
    let rest = chunks.remainder();
    let mut mask = 0u64;
    let mut shift = 0;
    for chunk in chunks {
        // Each byte is 0 or 1 (one 8-byte load); the multiply moves byte i to bit 56 + i.
        let x = u64::from_le_bytes(std::array::from_fn(|i| u8::from(chunk[i])));
        mask |= (x.wrapping_mul(0x0102_0408_1020_4080) >> 56) << shift;
        shift += 8;
    }
    for (i, &f) in rest.iter().enumerate() {
        mask |= u64::from(f) << (shift + i);
    }
    mask
}

/// The set bits of a mask, lowest first.
struct Bits(u64);

impl Iterator for Bits {
    type Item = usize;
    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let j = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(j)
    }
}

/// The four state arrays of a block.
struct State<'a> {
    x: &'a mut [f64],
    x_dot: &'a mut [f64],
    theta: &'a mut [f64],
    theta_dot: &'a mut [f64],
}

/// `CartPoleDynamics::step_dynamics` on a block, envs with `keep` set left unchanged.
#[inline(always)]
fn physics<const SEMI_IMPLICIT: bool>(
    cfg: &Config,
    s: State<'_>,
    force: &[f64],
    sin: &[f64],
    cos: &[f64],
    keep: &[bool],
) {
    let p = &cfg.p;
    let m = s.x.len();
    let (force, sin, cos, keep) = (&force[..m], &sin[..m], &cos[..m], &keep[..m]);
    let (xs, x_dots, thetas, theta_dots) = (
        &mut s.x[..m],
        &mut s.x_dot[..m],
        &mut s.theta[..m],
        &mut s.theta_dot[..m],
    );
    let (total_mass, polemass_length) = (cfg.total_mass, cfg.polemass_length);
    for j in 0..m {
        let (x, x_dot, theta, theta_dot) = (xs[j], x_dots[j], thetas[j], theta_dots[j]);
        let (sintheta, costheta) = (sin[j], cos[j]);
        let temp = (force[j] + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
        let thetaacc = (p.gravity * sintheta - costheta * temp)
            / (p.length * (4.0 / 3.0 - p.masspole * (costheta * costheta) / total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta / total_mass;
        let (x1, x_dot1, theta1, theta_dot1) = if SEMI_IMPLICIT {
            let x_dot1 = x_dot + p.tau * xacc;
            let theta_dot1 = theta_dot + p.tau * thetaacc;
            (
                x + p.tau * x_dot1,
                x_dot1,
                theta + p.tau * theta_dot1,
                theta_dot1,
            )
        } else {
            (
                x + p.tau * x_dot,
                x_dot + p.tau * xacc,
                theta + p.tau * theta_dot,
                theta_dot + p.tau * thetaacc,
            )
        };
        let k = keep[j];
        xs[j] = if k { x } else { x1 };
        x_dots[j] = if k { x_dot } else { x_dot1 };
        thetas[j] = if k { theta } else { theta1 };
        theta_dots[j] = if k { theta_dot } else { theta_dot1 };
    }
}

impl CartPoleVec {
    /// [`VectorEnv::step`], also writing the step's observations, rewards and termination
    /// flags into `out` (see [`StepOutputs`]): each thread writes the rows of the envs it
    /// stepped, so that no output crosses cores on its way to the caller's buffers. After an
    /// error `out`'s contents are unspecified (a bad action: untouched).
    pub fn step_into(
        &mut self,
        actions: ActionsRef<'_>,
        mut out: StepOutputs<'_>,
    ) -> rlforge_core::error::Result<()> {
        let n = self.num_envs();
        check_len("obs", out.obs.len(), 4 * n)?;
        check_len("rewards", out.rewards.len(), n)?;
        check_len("terminated", out.terminated.len(), n)?;
        check_len("truncated", out.truncated.len(), n)?;
        self.step_impl(actions, Some(&mut out))
    }

    fn step_impl(
        &mut self,
        actions: ActionsRef<'_>,
        out: Option<&mut StepOutputs<'_>>,
    ) -> rlforge_core::error::Result<()> {
        if !self.ready {
            return Err(CoreError::StepBeforeReset);
        }
        let ActionsRef::Discrete(actions) = actions else {
            return Err(CoreError::ActionKind {
                expected: "discrete",
                found: match actions {
                    ActionsRef::Continuous(_) => "continuous",
                    _ => "multi-discrete",
                },
            });
        };
        let n = self.num_envs();
        check_len("actions", actions.len(), n)?;
        // One vectorisable pass finds out whether every action is 0 or 1 and packs them
        // into bytes: pool threads then read 1 byte per env written by this thread instead
        // of 8 (with 2 threads the worker's tasks took 20-35% longer than the caller's
        // while they read the caller's `i64`s, one cache-line transfer per 8 envs).
        // SAFETY: `packed` points to `num_envs` bytes owned by `self`; no worker runs now.
        let packed = unsafe { std::slice::from_raw_parts_mut(self.packed, n) };
        if pack_actions(self.cfg.kernel, actions, packed) > 1 {
            let i = actions.iter().position(|&a| a != 0 && a != 1).unwrap_or(0);
            return Err(CoreError::InEnv {
                index: i,
                source: Box::new(CoreError::ActionOutOfSpace {
                    action: actions[i].to_string(),
                    space: self.action_space.to_string(),
                }),
            });
        }
        match &mut self.gang {
            None => {
                let cfg = self.cfg;
                // SAFETY: as above.
                let actions = unsafe { std::slice::from_raw_parts(self.packed, n) };
                step_lanes(&cfg, self.lanes_mut(), actions);
                if let Some(out) = out {
                    let l = self.lanes_mut();
                    write_outputs(&l, out.obs, out.rewards, out.terminated, out.truncated);
                }
            }
            Some(gang) => {
                // The workers step their tasks through the same pointers (`StepJob::run`);
                // `&mut self` keeps every other access out until `run` returns, and `out`
                // stays borrowed until then too.
                if let Some(j) = &self.job {
                    j.out.set(out);
                }
                let ran = gang.run();
                if let Some(j) = &self.job {
                    j.out.set(None);
                }
                match ran {
                    Ok(waited) => {
                        if let Some(job) = &self.job {
                            self.balance.record(waited, &job.split);
                        }
                    }
                    Err(t) => {
                        self.ready = false;
                        return Err(CoreError::Worker {
                            chunk: t,
                            reason: "a CartPoleVec step task panicked".into(),
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

impl VectorEnv for CartPoleVec {
    fn num_envs(&self) -> usize {
        self.raw.n
    }
    fn single_observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn single_action_space(&self) -> &Space {
        &self.action_space
    }
    fn obs_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        if self.cfg.next_step {
            AutoresetMode::NextStep
        } else {
            AutoresetMode::SameStep
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> rlforge_core::error::Result<()> {
        self.reset_seeded(|i| seed.map(|s| s.wrapping_add(i as u64)));
        Ok(())
    }

    fn reset_each(&mut self, seeds: &[Option<u64>]) -> rlforge_core::error::Result<()> {
        check_len("seeds", seeds.len(), self.num_envs())?;
        self.reset_seeded(|i| seeds[i]);
        Ok(())
    }

    fn step(&mut self, actions: ActionsRef<'_>) -> rlforge_core::error::Result<()> {
        self.step_impl(actions, None)
    }

    fn observations(&self) -> &[f32] {
        self.lanes().obs
    }
    fn rewards(&self) -> &[f64] {
        self.lanes().rewards
    }
    fn statuses(&self) -> &[Status] {
        self.lanes().statuses
    }
    fn final_observations(&self) -> &[f32] {
        self.lanes().final_obs
    }
    fn final_mask(&self) -> &[bool] {
        self.lanes().final_mask
    }
    fn reset_mask(&self) -> &[bool] {
        self.lanes().was_reset
    }
    fn infos(&self) -> &[Info] {
        &self.infos
    }
    fn final_infos(&self) -> &[Info] {
        &self.infos
    }
    fn episode_returns(&self) -> &[f64] {
        self.lanes().done_return
    }
    fn episode_lengths(&self) -> &[u64] {
        self.lanes().done_length
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::{MakeOptions, make_typed};
    use rlforge_core::Rng;
    use rlforge_core::SyncVectorEnv;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Every kernel this CPU runs.
    fn available_kernels() -> Vec<Kernel> {
        [
            Kernel::Libm,
            Kernel::Portable,
            Kernel::Avx2,
            Kernel::Avx512,
            Kernel::Auto,
        ]
        .into_iter()
        .filter(|k| k.resolve().is_ok())
        .collect()
    }

    /// Steps `fast` and a `SyncVectorEnv<TimeLimit<CartPole>>` side by side, comparing every
    /// output bit for bit; returns the number of episode ends.
    fn compare(fast: &mut CartPoleVec, mode: AutoresetMode, steps: usize, seed: u64) -> usize {
        let n = fast.num_envs();
        let envs = (0..n)
            .map(|_| make_typed::<CartPole>("CartPole-v1", &MakeOptions::default()).unwrap())
            .collect();
        let mut reference = SyncVectorEnv::new(envs, mode).unwrap();
        reference.reset(Some(seed)).unwrap();
        fast.reset(Some(seed)).unwrap();
        assert_eq!(bits(reference.observations()), bits(fast.observations()));
        let mut rng = Rng::seed_from_u64(seed ^ 3);
        let mut actions = vec![0i64; n];
        let mut ends = 0;
        for _ in 0..steps {
            for a in actions.iter_mut() {
                *a = rng.below(2) as i64;
            }
            reference.step(ActionsRef::Discrete(&actions)).unwrap();
            fast.step(ActionsRef::Discrete(&actions)).unwrap();
            assert_eq!(bits(reference.observations()), bits(fast.observations()));
            assert_eq!(reference.rewards(), fast.rewards());
            assert_eq!(reference.statuses(), fast.statuses());
            assert_eq!(reference.reset_mask(), fast.reset_mask());
            assert_eq!(reference.final_mask(), fast.final_mask());
            assert_eq!(reference.episode_returns(), fast.episode_returns());
            assert_eq!(reference.episode_lengths(), fast.episode_lengths());
            if mode == AutoresetMode::SameStep {
                for (i, &f) in fast.final_mask().iter().enumerate() {
                    if f {
                        let r = i * 4..i * 4 + 4;
                        assert_eq!(
                            bits(&reference.final_observations()[r.clone()]),
                            bits(&fast.final_observations()[r])
                        );
                    }
                }
            }
            ends += fast.statuses().iter().filter(|s| s.is_done()).count();
        }
        ends
    }

    #[test]
    fn bit_identical_to_sync_vector_of_scalar_envs() {
        for kernel in available_kernels() {
            for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
                // 37 envs: a partial block.
                let mut fast = CartPoleVec::with_options(
                    37,
                    CartPoleVecOptions {
                        autoreset: mode,
                        kernel,
                        ..CartPoleVecOptions::default()
                    },
                )
                .unwrap();
                let ends = compare(&mut fast, mode, 600, 11);
                assert!(ends > 100, "{ends}");
            }
        }
        // Random actions rarely reach 500 steps: truncation is tested with a short limit.
        let mut short = CartPoleVec::with_params(3, CartPoleParams::default(), 2).unwrap();
        short.reset(Some(0)).unwrap();
        short.step(ActionsRef::Discrete(&[0, 1, 0])).unwrap();
        short.step(ActionsRef::Discrete(&[0, 1, 0])).unwrap();
        assert!(short.statuses().iter().all(|s| *s == Status::Truncated));
    }

    #[test]
    fn other_constants_match_the_scalar_env() {
        // Semi-implicit Euler and Sutton & Barto's rewards, a 60-step limit, a wider angle.
        let p = CartPoleParams {
            kinematics_integrator: KinematicsIntegrator::SemiImplicitEuler,
            sutton_barto_reward: true,
            theta_threshold_radians: 0.3,
            ..CartPoleParams::default()
        };
        let n = 70;
        let envs = (0..n)
            .map(|_| {
                rlforge_core::wrappers::TimeLimit::new(CartPole::with_params(p).unwrap(), 60)
                    .unwrap()
            })
            .collect();
        let mut reference = SyncVectorEnv::new(envs, AutoresetMode::NextStep).unwrap();
        for kernel in available_kernels() {
            let mut fast = CartPoleVec::with_options(
                n,
                CartPoleVecOptions {
                    params: p,
                    max_episode_steps: 60,
                    kernel,
                    ..CartPoleVecOptions::default()
                },
            )
            .unwrap();
            reference.reset(Some(4)).unwrap();
            fast.reset(Some(4)).unwrap();
            let mut rng = Rng::seed_from_u64(6);
            let mut actions = vec![0i64; n];
            let mut failures = 0;
            for _ in 0..400 {
                for a in actions.iter_mut() {
                    *a = rng.below(2) as i64;
                }
                reference.step(ActionsRef::Discrete(&actions)).unwrap();
                fast.step(ActionsRef::Discrete(&actions)).unwrap();
                assert_eq!(bits(reference.observations()), bits(fast.observations()));
                assert_eq!(reference.rewards(), fast.rewards());
                assert_eq!(reference.statuses(), fast.statuses());
                assert_eq!(reference.episode_returns(), fast.episode_returns());
                failures += fast.rewards().iter().filter(|&&r| r == -1.0).count();
            }
            assert!(failures > 100, "{kernel:?}: {failures}");
        }
    }

    /// `step_into` writes exactly what the accessors then return (observations, rewards,
    /// statuses as two flags), for every thread count and both autoreset modes, over enough
    /// steps for the caller's share to move; a plain `step` in between leaves them alone.
    #[test]
    fn step_into_writes_what_the_accessors_return() {
        use std::mem::MaybeUninit;
        let n = 700;
        for autoreset in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            for threads in [1, 2, 3] {
                let mut v = CartPoleVec::with_options(
                    n,
                    CartPoleVecOptions {
                        threads,
                        autoreset,
                        ..CartPoleVecOptions::default()
                    },
                )
                .unwrap();
                v.reset(Some(2)).unwrap();
                let mut rng = Rng::seed_from_u64(4);
                let mut actions = vec![0i64; n];
                // Garbage first, so a row nobody writes would show.
                let mut obs = vec![MaybeUninit::new(f32::NAN); 4 * n];
                let mut rewards = vec![MaybeUninit::new(f64::NAN); n];
                let mut te = vec![MaybeUninit::new(true); n];
                let mut tr = vec![MaybeUninit::new(true); n];
                let mut ends = 0;
                for step in 0..300 {
                    for a in actions.iter_mut() {
                        *a = rng.below(2) as i64;
                    }
                    if step % 7 == 3 {
                        v.step(ActionsRef::Discrete(&actions)).unwrap();
                        continue;
                    }
                    let out = StepOutputs {
                        obs: &mut obs,
                        rewards: &mut rewards,
                        terminated: &mut te,
                        truncated: &mut tr,
                    };
                    v.step_into(ActionsRef::Discrete(&actions), out).unwrap();
                    // SAFETY: `step_into` wrote every element (and they were set before).
                    let got = |x: &[MaybeUninit<f32>]| -> Vec<u32> {
                        x.iter()
                            .map(|o| unsafe { o.assume_init() }.to_bits())
                            .collect()
                    };
                    assert_eq!(got(&obs), bits(v.observations()), "{threads} threads");
                    for i in 0..n {
                        // SAFETY: as above.
                        let (r, t, u) = unsafe {
                            (
                                rewards[i].assume_init(),
                                te[i].assume_init(),
                                tr[i].assume_init(),
                            )
                        };
                        let s = v.statuses()[i];
                        assert_eq!(r.to_bits(), v.rewards()[i].to_bits());
                        assert_eq!((t, u), (s == Status::Terminated, s == Status::Truncated));
                        ends += usize::from(t || u);
                    }
                }
                assert!(ends > 0);
                assert_eq!(v.threads(), threads);
            }
        }
    }

    #[test]
    fn step_into_checks_the_output_lengths() {
        use std::mem::MaybeUninit;
        let mut v = CartPoleVec::new(4).unwrap();
        v.reset(Some(0)).unwrap();
        let (mut obs, mut r, mut te, mut tr) = (
            vec![MaybeUninit::new(0.0f32); 15],
            vec![MaybeUninit::new(0.0f64); 4],
            vec![MaybeUninit::new(false); 4],
            vec![MaybeUninit::new(false); 4],
        );
        let out = StepOutputs {
            obs: &mut obs,
            rewards: &mut r,
            terminated: &mut te,
            truncated: &mut tr,
        };
        let e = v.step_into(ActionsRef::Discrete(&[0; 4]), out).unwrap_err();
        assert!(e.to_string().contains("obs"), "{e}");
    }

    #[test]
    fn threads_give_the_same_bits() {
        let n = 700;
        let run = |threads| {
            let mut v = CartPoleVec::with_options(
                n,
                CartPoleVecOptions {
                    threads,
                    ..CartPoleVecOptions::default()
                },
            )
            .unwrap();
            v.reset(Some(5)).unwrap();
            let mut rng = Rng::seed_from_u64(9);
            let mut actions = vec![0i64; n];
            let mut trace = Vec::new();
            for _ in 0..300 {
                for a in actions.iter_mut() {
                    *a = rng.below(2) as i64;
                }
                v.step(ActionsRef::Discrete(&actions)).unwrap();
                trace.extend(bits(v.observations()));
                trace.extend(v.statuses().iter().map(|&s| s as u32));
            }
            (v.threads(), trace)
        };
        // 300 steps span four balancing windows, so the caller's share may move.
        let (t1, one) = run(1);
        let (t2, two) = run(2);
        let (t3, three) = run(3);
        assert_eq!((t1, t2, t3), (1, 2, 3));
        assert!(one == two);
        assert!(one == three);
    }

    #[test]
    fn balance_moves_the_callers_share_within_bounds() {
        let mut bal = Balance::new(1024, 2);
        assert_eq!((bal.min, bal.max), (256, 768));
        let split = AtomicUsize::new(512);
        let window = |bal: &mut Balance, waits: u32| {
            for k in 0..BALANCE_WINDOW {
                bal.record(k < waits, &split);
            }
            split.load(Ordering::Relaxed)
        };
        // The caller waited in 48/64 steps: it takes 8 more envs; 32/64 keeps the share.
        assert_eq!(window(&mut bal, 48), 520);
        assert_eq!(window(&mut bal, 32), 520);
        assert_eq!(window(&mut bal, 10), 512);
        for _ in 0..100 {
            window(&mut bal, 64);
        }
        assert_eq!(split.load(Ordering::Relaxed), 768);
        for _ in 0..100 {
            window(&mut bal, 0);
        }
        assert_eq!(split.load(Ordering::Relaxed), 256);
        // Three threads: each worker keeps at least half its share.
        let bal = Balance::new(1024, 3);
        assert_eq!((bal.min, bal.max), (168, 1024 - 2 * 168));
    }

    #[test]
    fn flag_masks_list_the_set_flags() {
        let mut rng = Rng::seed_from_u64(3);
        for len in 0..=BLOCK {
            for _ in 0..200 {
                let p = rng.below(4) + 1;
                let flags: Vec<bool> = (0..len).map(|_| rng.below(p) == 0).collect();
                let want: Vec<usize> = (0..len).filter(|&j| flags[j]).collect();
                assert_eq!(flagged(&flags).collect::<Vec<_>>(), want, "{flags:?}");
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert!(CartPoleVec::new(0).is_err());
        let zero_threads = CartPoleVecOptions {
            threads: 0,
            ..CartPoleVecOptions::default()
        };
        assert!(CartPoleVec::with_options(4, zero_threads).is_err());
        let mut v = CartPoleVec::new(2).unwrap();
        assert!(matches!(
            v.step(ActionsRef::Discrete(&[0, 1])),
            Err(CoreError::StepBeforeReset)
        ));
        v.reset(Some(0)).unwrap();
        assert!(v.step(ActionsRef::Discrete(&[0])).is_err());
        assert!(matches!(
            v.step(ActionsRef::Discrete(&[0, 2])),
            Err(CoreError::InEnv { index: 1, .. })
        ));
        assert!(matches!(
            v.step(ActionsRef::Discrete(&[-1, 0])),
            Err(CoreError::InEnv { index: 0, .. })
        ));
        assert!(v.step(ActionsRef::Continuous(&[0.0, 0.0])).is_err());
    }

    #[test]
    fn reset_each_matches_scalar_envs_reset_each() {
        let seeds = [Some(9), None, Some(2), Some(9), None];
        let envs = (0..5)
            .map(|_| make_typed::<CartPole>("CartPole-v1", &MakeOptions::default()).unwrap())
            .collect();
        let mut reference = SyncVectorEnv::new(envs, AutoresetMode::NextStep).unwrap();
        let mut fast = CartPoleVec::new(5).unwrap();
        reference.reset(Some(50)).unwrap();
        fast.reset(Some(50)).unwrap();
        reference.reset_each(&seeds).unwrap();
        fast.reset_each(&seeds).unwrap();
        assert_eq!(bits(reference.observations()), bits(fast.observations()));
        assert_eq!(
            bits(&fast.observations()[0..4]),
            bits(&fast.observations()[12..16])
        );
        assert!(matches!(
            fast.reset_each(&[Some(1); 4]),
            Err(CoreError::BufferLength { what: "seeds", .. })
        ));
        // Stepping after `reset_each` goes on bit-identically.
        for _ in 0..50 {
            reference
                .step(ActionsRef::Discrete(&[1, 0, 1, 0, 1]))
                .unwrap();
            fast.step(ActionsRef::Discrete(&[1, 0, 1, 0, 1])).unwrap();
            assert_eq!(bits(reference.observations()), bits(fast.observations()));
            assert_eq!(reference.statuses(), fast.statuses());
        }
    }

    /// Every (num_envs, threads) `with_options` allows: the first split and any split
    /// Balance can reach give disjoint, covering, non-empty tasks.
    #[test]
    fn balance_bounds_and_tasks_for_every_size() {
        for n in 1..=6000usize {
            for req in 2..=24usize {
                let threads = req.min(n.div_ceil(MIN_TASK)).max(1);
                if threads < 2 {
                    continue;
                }
                let split0 = n.div_ceil(BLOCK) / threads * BLOCK;
                let bal = Balance::new(n, threads);
                assert!(
                    bal.min >= SPLIT_STEP && bal.min <= bal.max,
                    "{n} {threads} {bal:?}"
                );
                assert!(
                    bal.min <= split0 && split0 <= bal.max,
                    "{n} {threads} {split0} {bal:?}"
                );
                assert_eq!(bal.max % SPLIT_STEP, 0, "{n} {threads}");
                let raw = RawLanes {
                    n,
                    x: std::ptr::null_mut(),
                    x_dot: std::ptr::null_mut(),
                    theta: std::ptr::null_mut(),
                    theta_dot: std::ptr::null_mut(),
                    elapsed: std::ptr::null_mut(),
                    rngs: std::ptr::null_mut(),
                    obs: std::ptr::null_mut(),
                    rewards: std::ptr::null_mut(),
                    statuses: std::ptr::null_mut(),
                    autoreset: std::ptr::null_mut(),
                    was_reset: std::ptr::null_mut(),
                    final_obs: std::ptr::null_mut(),
                    final_mask: std::ptr::null_mut(),
                    ep_return: std::ptr::null_mut(),
                    done_return: std::ptr::null_mut(),
                    done_length: std::ptr::null_mut(),
                };
                let job = StepJob {
                    cfg: CartPoleVec::new(1).unwrap().cfg,
                    raw,
                    packed: std::ptr::null(),
                    workers: threads - 1,
                    split: AtomicUsize::new(split0),
                    out: OutSlot::default(),
                };
                // Every split the controller can produce: split0 +- k*8 clamped.
                let mut reach = vec![split0, bal.min, bal.max];
                let mut b = split0;
                while b < bal.max {
                    b = (b + SPLIT_STEP).min(bal.max);
                    reach.push(b);
                }
                let mut b = bal.max;
                while b > bal.min {
                    b = b.saturating_sub(SPLIT_STEP).max(bal.min);
                    reach.push(b);
                }
                for b in reach {
                    job.split.store(b, Ordering::Relaxed);
                    let mut next = 0;
                    for t in 0..threads {
                        let r = job.task(t);
                        assert_eq!(r.start, next, "{n} {threads} split {b} task {t}");
                        assert!(r.end > r.start, "{n} {threads} split {b} task {t} empty");
                        if t > 0 {
                            assert!(r.len() >= bal.min, "{n} {threads} split {b} task {t} {r:?}");
                        }
                        next = r.end;
                    }
                    assert_eq!(next, n);
                }
            }
        }
    }

    /// The split moved to an arbitrary in-bounds value before every step (not only by the
    /// timing-driven controller): same bits as one thread, both autoreset modes.
    #[test]
    fn forced_split_moves_give_the_same_bits() {
        for (n, threads) in [(700usize, 2usize), (1001, 3), (300, 2)] {
            for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
                let mk = |threads| {
                    CartPoleVec::with_options(
                        n,
                        CartPoleVecOptions {
                            threads,
                            autoreset: mode,
                            ..CartPoleVecOptions::default()
                        },
                    )
                    .unwrap()
                };
                let (mut one, mut many) = (mk(1), mk(threads));
                assert_eq!(many.threads(), threads);
                one.reset(Some(21)).unwrap();
                many.reset(Some(21)).unwrap();
                let (lo, hi) = (many.balance.min, many.balance.max);
                let mut rng = Rng::seed_from_u64(77);
                let mut actions = vec![0i64; n];
                for step in 0..400 {
                    for a in actions.iter_mut() {
                        *a = rng.below(2) as i64;
                    }
                    let b = lo + rng.below((hi - lo + 1) as u64) as usize;
                    many.job.as_ref().unwrap().split.store(b, Ordering::Relaxed);
                    one.step(ActionsRef::Discrete(&actions)).unwrap();
                    many.step(ActionsRef::Discrete(&actions)).unwrap();
                    let ctx = format!("n {n} threads {threads} {mode:?} step {step} split {b}");
                    assert_eq!(bits(one.observations()), bits(many.observations()), "{ctx}");
                    assert_eq!(one.rewards(), many.rewards(), "{ctx}");
                    assert_eq!(one.statuses(), many.statuses(), "{ctx}");
                    assert_eq!(one.reset_mask(), many.reset_mask(), "{ctx}");
                    assert_eq!(one.final_mask(), many.final_mask(), "{ctx}");
                    assert_eq!(
                        bits(one.final_observations()),
                        bits(many.final_observations()),
                        "{ctx}"
                    );
                    assert_eq!(one.episode_returns(), many.episode_returns(), "{ctx}");
                    assert_eq!(one.episode_lengths(), many.episode_lengths(), "{ctx}");
                }
                // Moved to another thread between steps (Send), then dropped there.
                std::thread::spawn(move || {
                    many.step(ActionsRef::Discrete(&vec![1; n])).unwrap();
                    one.step(ActionsRef::Discrete(&vec![1; n])).unwrap();
                    assert_eq!(bits(one.observations()), bits(many.observations()));
                })
                .join()
                .unwrap();
            }
        }
    }
}
