//! Tiny persistent fork-join pools for microsecond-scale batches of a fixed number of
//! tasks, with owner-first claiming and stealing: [`Pool`] runs a closure given per batch
//! (`ThreadedVectorEnv`, the network gradient engine of `rlforge-nn`); [`Gang`] runs a job fixed at
//! construction, for lock-step batches where every cache line crossing cores counts
//! (`rlforge_envs`' `CartPoleVec`). The rest of this text describes [`Pool`]; [`Gang`]'s
//! protocol is in its own docs.
//!
//! `run(f)` calls `f(t)` exactly once for every task `t < tasks`. Participant `p` (the
//! calling thread is 0, workers are 1..) owns a contiguous range of tasks and claims those
//! first, so each env stays in one core's cache from step to step; then it steals tasks
//! nobody has claimed yet, so a worker that is slow to wake (a loaded machine, a parked
//! thread) never stalls a batch: the caller just runs its tasks. Idle workers spin for a
//! short budget and then park, so back-to-back batches cost no syscalls while an idle
//! pool costs no CPU.
//!
//! # Safety argument
//! Batch `e` claims task `t` by a compare-exchange of `stamps[t]` from `e - 1` to `e`; every
//! batch claims every task exactly once, so before batch `e` starts all stamps are `e - 1`.
//! A successful claim therefore proves batch `e` is unfinished, and `run` does not return
//! before all its tasks are done, so the batch (on the caller's stack, published before the
//! epoch) is alive while the claimed task runs. A failed claim touches only atomics.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

/// The state of one batch, on the caller's stack.
struct Batch<'a> {
    f: &'a (dyn Fn(usize) + Sync),
    tasks: usize,
    done: AtomicUsize,
    /// `task + 1` of a task that panicked (0: none).
    panicked: AtomicUsize,
    waiter: Thread,
}

/// A claim stamp on its own cache line, so claims of different tasks do not contend.
#[repr(align(64))]
struct Stamp(AtomicU64);

struct Shared {
    epoch: AtomicU64,
    batch: AtomicPtr<()>,
    stamps: Box<[Stamp]>,
    participants: usize,
    shutdown: AtomicBool,
    spin: Duration,
}

impl Shared {
    fn tasks(&self) -> usize {
        self.stamps.len()
    }

    /// Participant `p`'s own tasks: a contiguous range.
    fn own(&self, p: usize) -> std::ops::Range<usize> {
        let n = self.tasks();
        p * n / self.participants..(p + 1) * n / self.participants
    }

    /// Claims and runs, in batch `epoch`, first `p`'s own tasks and then any unclaimed one.
    #[inline]
    fn work(&self, p: usize, epoch: u64, batch: Option<&Batch<'_>>) {
        let own = self.own(p);
        let order = own.clone().chain(own.end..self.tasks()).chain(0..own.start);
        for t in order {
            if self.stamps[t]
                .0
                .compare_exchange(epoch - 1, epoch, Ordering::AcqRel, Ordering::Relaxed)
                .is_ok()
            {
                match batch {
                    Some(b) => run_task(b, t),
                    None => {
                        // SAFETY: the claim proves batch `epoch` is unfinished (see the
                        // module docs); its pointer was published before the epoch we
                        // acquired and is replaced only after the batch finished.
                        let b =
                            unsafe { &*(self.batch.load(Ordering::Acquire) as *const Batch<'_>) };
                        run_task(b, t);
                    }
                }
            }
        }
    }
}

/// Spins for `budget`, then parks until `ready()` holds. Callers guarantee an `unpark`
/// after the condition becomes true.
#[inline]
fn wait_until(budget: Duration, mut ready: impl FnMut() -> bool) {
    if spin_for(budget, &mut ready) {
        return;
    }
    while !ready() {
        thread::park();
    }
}

/// Runs task `t` of `batch`, records a panic, and counts it done (waking the caller if it
/// was the last one). `batch` must not be used after the count.
#[inline]
fn run_task(batch: &Batch<'_>, t: usize) {
    if catch_unwind(AssertUnwindSafe(|| (batch.f)(t))).is_err() {
        batch.panicked.store(t + 1, Ordering::Relaxed);
    }
    let waiter = batch.waiter.clone();
    let tasks = batch.tasks;
    if batch.done.fetch_add(1, Ordering::AcqRel) + 1 == tasks {
        waiter.unpark();
    }
}

/// The worker threads of a [`Pool`] or [`Gang`]: handles for waking and joining them.
#[derive(Default)]
struct Workers {
    handles: Vec<JoinHandle<()>>,
    threads: Vec<Thread>,
}

impl Workers {
    /// Spawns workers `1..=n` named `{name}-{k}`, each running `body(&shared, k)`, and
    /// returns once all of them run, so thread start-up (and its allocations) is over
    /// before the first batch. On an error the workers already started stay here, for the
    /// owner's `Drop` to stop and join.
    fn spawn<S: Send + Sync + 'static>(
        &mut self,
        shared: &Arc<S>,
        name: &str,
        n: usize,
        body: fn(&S, usize),
    ) -> std::io::Result<()> {
        let started = Arc::new(AtomicUsize::new(0));
        let creator = thread::current();
        for k in 1..=n {
            let (shared, started, creator) =
                (Arc::clone(shared), Arc::clone(&started), creator.clone());
            let h = thread::Builder::new()
                .name(format!("{name}-{k}"))
                .spawn(move || {
                    started.fetch_add(1, Ordering::AcqRel);
                    creator.unpark();
                    drop((creator, started));
                    body(&shared, k)
                })?;
            self.threads.push(h.thread().clone());
            self.handles.push(h);
        }
        while started.load(Ordering::Acquire) < n {
            thread::park();
        }
        Ok(())
    }

    fn len(&self) -> usize {
        self.handles.len()
    }

    fn unpark_all(&self) {
        for t in &self.threads {
            t.unpark();
        }
    }

    /// Wakes every worker and waits for it to exit (the owner has told them to).
    fn join_all(&mut self) {
        self.unpark_all();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// A persistent fork-join pool of `workers` threads for batches of a fixed number of
/// tasks (see the [module docs](self)); used by `ThreadedVectorEnv` and `rlforge-nn`'s
/// gradient engine.
pub struct Pool {
    shared: Arc<Shared>,
    workers: Workers,
    epoch: u64,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("workers", &self.workers.len())
            .field("tasks", &self.shared.tasks())
            .finish()
    }
}

impl Pool {
    /// A pool running batches of `tasks >= 1` tasks on the caller plus `workers` threads.
    pub fn new(workers: usize, tasks: usize, spin: Duration) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            batch: AtomicPtr::new(std::ptr::null_mut()),
            stamps: (0..tasks.max(1))
                .map(|_| Stamp(AtomicU64::new(0)))
                .collect(),
            participants: workers + 1,
            shutdown: AtomicBool::new(false),
            spin,
        });
        let mut pool = Pool {
            shared,
            workers: Workers::default(),
            epoch: 0,
        };
        let shared = Arc::clone(&pool.shared);
        pool.workers
            .spawn(&shared, "rlforge-vec", workers, worker_loop)?;
        Ok(pool)
    }

    /// Number of extra threads.
    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// Calls `f(t)` once for every task; returns `Err(t)` if task `t` panicked (the panic
    /// is caught wherever the task ran, after which every other task still finishes).
    pub fn run(&mut self, f: &(dyn Fn(usize) + Sync)) -> Result<(), usize> {
        let tasks = self.shared.tasks();
        if self.workers.len() == 0 || tasks == 1 {
            let mut failed = None;
            for t in 0..tasks {
                if catch_unwind(AssertUnwindSafe(|| f(t))).is_err() && failed.is_none() {
                    failed = Some(t);
                }
            }
            return failed.map_or(Ok(()), Err);
        }
        let batch = Batch {
            f,
            tasks,
            done: AtomicUsize::new(0),
            panicked: AtomicUsize::new(0),
            waiter: thread::current(),
        };
        let s = &*self.shared;
        self.epoch += 1;
        s.batch
            .store(&batch as *const Batch<'_> as *mut (), Ordering::Release);
        s.epoch.store(self.epoch, Ordering::Release);
        self.workers.unpark_all();
        s.work(0, self.epoch, Some(&batch));
        wait_until(s.spin, || batch.done.load(Ordering::Acquire) == tasks);
        s.batch.store(std::ptr::null_mut(), Ordering::Release);
        match batch.panicked.load(Ordering::Relaxed) {
            0 => Ok(()),
            t => Err(t - 1),
        }
    }
}

fn worker_loop(s: &Shared, p: usize) {
    let mut seen = 0u64;
    loop {
        wait_until(s.spin, || {
            s.epoch.load(Ordering::Acquire) != seen || s.shutdown.load(Ordering::Acquire)
        });
        // The epoch first, then `shutdown`: the drop publishes `shutdown` before its
        // batch-less epoch, so a worker that read that epoch sees `shutdown` and never
        // claims in it (checking `shutdown` first let a worker descheduled in between read
        // the drop's epoch and dereference the null batch pointer).
        seen = s.epoch.load(Ordering::Acquire);
        if s.shutdown.load(Ordering::Acquire) {
            return;
        }
        s.work(p, seen, None);
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // `shutdown` is published before the (batch-less) epoch bump that wakes workers,
        // so no worker claims in it.
        self.shared.shutdown.store(true, Ordering::Release);
        self.shared.epoch.store(self.epoch + 1, Ordering::Release);
        self.workers.join_all();
    }
}

/// A value on its own cache line.
#[repr(align(64))]
struct Line<T>(T);

/// A persistent fork-join pool whose job is fixed at construction: [`Gang::run`] only
/// publishes a new epoch, and each thread calls the job for its own tasks (then steals any
/// task nobody has claimed). For lock-step batches of a few microseconds, where [`Pool`]'s
/// per-batch closure costs a chain of cache-line transfers between cores before a worker
/// can start (the batch on the caller's stack, the closure, the data it points to) and
/// after it ends (a shared counter, the caller's `Thread` handle).
///
/// A `Gang` costs, per batch and worker, one line the caller writes (the epoch) and one
/// the worker writes (its task's stamp), and no syscall while the threads spin.
///
/// # Protocol
/// Task `t`'s stamp is `2e - 1` while batch `e` runs it and `2e` once it is done. A thread
/// claims `t` in batch `e` by a compare-exchange from `2(e - 1)`, after a plain load shows
/// that value (so that a thread checking another's task does not take its line away);
/// `run` returns once every stamp is `2e`. A claim therefore proves batch `e` is unfinished,
/// so the job runs only while `run` (and whatever borrow its caller holds) is live. Parking
/// on either side uses a flag published before the last check (sequentially consistent on
/// both sides), so an `unpark` is sent only to a thread that may be parked.
pub struct Gang {
    shared: Arc<GangShared>,
    workers: Workers,
    epoch: u64,
}

/// The job of a [`Gang`]: called with a task index.
pub type Job = Box<dyn Fn(usize) + Send + Sync>;

struct GangShared {
    /// The running (or last) batch; `u64::MAX` asks workers to exit. Written by the caller.
    epoch: Line<AtomicU64>,
    /// Per task: `2e - 1` while batch `e` runs it, `2e` when done.
    stamps: Box<[Line<AtomicU64>]>,
    /// Per worker: set while it may be parked.
    parked: Box<[Line<AtomicBool>]>,
    /// Set while the caller may be parked waiting for tasks.
    caller_parked: Line<AtomicBool>,
    /// The thread to wake when `caller_parked` is set.
    caller: Mutex<Option<Thread>>,
    /// `task + 1` of a task that panicked in the running batch (0: none).
    panicked: AtomicUsize,
    job: Job,
    participants: usize,
    spin: Duration,
}

impl GangShared {
    fn tasks(&self) -> usize {
        self.stamps.len()
    }

    /// Claims and runs, in batch `e`, first participant `p`'s own tasks, then any other.
    #[inline]
    fn work(&self, p: usize, e: u64) {
        let n = self.tasks();
        let own = p * n / self.participants..(p + 1) * n / self.participants;
        let order = own.clone().chain(own.end..n).chain(0..own.start);
        let (free, running, done) = (2 * (e - 1), 2 * e - 1, 2 * e);
        for t in order {
            let stamp = &self.stamps[t].0;
            if stamp.load(Ordering::Relaxed) != free
                || stamp
                    .compare_exchange(free, running, Ordering::AcqRel, Ordering::Relaxed)
                    .is_err()
            {
                continue;
            }
            if let Err(payload) = catch_unwind(AssertUnwindSafe(|| (self.job)(t))) {
                // The lowest panicking task, whichever thread ran it.
                let _ = self
                    .panicked
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |p| {
                        (p == 0 || t + 1 < p).then_some(t + 1)
                    });
                // Dropping the payload could panic again and unwind out of the batch.
                std::mem::forget(payload);
            }
            stamp.store(done, Ordering::SeqCst);
            if self.caller_parked.0.load(Ordering::SeqCst)
                && let Some(th) = self
                    .caller
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .as_ref()
            {
                th.unpark();
            }
        }
    }

    fn all_done(&self, e: u64) -> bool {
        self.stamps
            .iter()
            .all(|s| s.0.load(Ordering::SeqCst) == 2 * e)
    }
}

/// Spins until `ready()` or for `budget`; whether `ready()` held.
#[inline]
fn spin_for(budget: Duration, mut ready: impl FnMut() -> bool) -> bool {
    if ready() {
        return true;
    }
    let start = Instant::now();
    loop {
        for _ in 0..64 {
            std::hint::spin_loop();
            if ready() {
                return true;
            }
        }
        if start.elapsed() >= budget {
            return false;
        }
    }
}

impl std::fmt::Debug for Gang {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gang")
            .field("workers", &self.workers.len())
            .field("tasks", &self.shared.tasks())
            .finish()
    }
}

impl Gang {
    /// A gang running `job` on `tasks` tasks per batch (none with 0), on the caller plus `workers`
    /// threads that spin `spin` for the next batch before they park.
    pub fn new(workers: usize, tasks: usize, spin: Duration, job: Job) -> std::io::Result<Self> {
        let shared = Arc::new(GangShared {
            epoch: Line(AtomicU64::new(0)),
            stamps: (0..tasks).map(|_| Line(AtomicU64::new(0))).collect(),
            parked: (0..workers).map(|_| Line(AtomicBool::new(false))).collect(),
            caller_parked: Line(AtomicBool::new(false)),
            caller: Mutex::new(None),
            panicked: AtomicUsize::new(0),
            job,
            participants: workers + 1,
            spin,
        });
        let mut gang = Gang {
            shared,
            workers: Workers::default(),
            epoch: 0,
        };
        let shared = Arc::clone(&gang.shared);
        gang.workers
            .spawn(&shared, "rlforge-gang", workers, gang_worker)?;
        Ok(gang)
    }

    /// Number of extra threads.
    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    /// Runs the job once for every task; `Ok(waited)` says whether the caller, done with
    /// its own tasks, found another's still running (callers balance their tasks with it);
    /// `Err(t)` if task `t` panicked, the lowest such `t` (every other task still ran).
    pub fn run(&mut self) -> Result<bool, usize> {
        let s = &*self.shared;
        if self.workers.len() == 0 {
            let mut failed = None;
            for t in 0..s.tasks() {
                if let Err(payload) = catch_unwind(AssertUnwindSafe(|| (s.job)(t))) {
                    failed = failed.or(Some(t));
                    std::mem::forget(payload);
                }
            }
            return failed.map_or(Ok(false), Err);
        }
        self.epoch += 1;
        let e = self.epoch;
        // Written only after a panic: the line is read by every worker in each batch.
        if s.panicked.load(Ordering::Relaxed) != 0 {
            s.panicked.store(0, Ordering::Relaxed);
        }
        s.epoch.0.store(e, Ordering::SeqCst);
        for (k, th) in self.workers.threads.iter().enumerate() {
            if s.parked[k].0.load(Ordering::SeqCst) {
                th.unpark();
            }
        }
        s.work(0, e);
        let done = |e| {
            s.stamps
                .iter()
                .all(|st| st.0.load(Ordering::Acquire) == 2 * e)
        };
        let waited = !done(e);
        if waited && !spin_for(s.spin, || done(e)) {
            *s.caller.lock().unwrap_or_else(|e| e.into_inner()) = Some(thread::current());
            s.caller_parked.0.store(true, Ordering::SeqCst);
            while !s.all_done(e) {
                thread::park();
            }
            s.caller_parked.0.store(false, Ordering::Relaxed);
        }
        match s.panicked.load(Ordering::Relaxed) {
            0 => Ok(waited),
            t => Err(t - 1),
        }
    }
}

fn gang_worker(s: &GangShared, p: usize) {
    let mut seen = 0u64;
    loop {
        if !spin_for(s.spin, || s.epoch.0.load(Ordering::Acquire) != seen) {
            s.parked[p - 1].0.store(true, Ordering::SeqCst);
            while s.epoch.0.load(Ordering::SeqCst) == seen {
                thread::park();
            }
            s.parked[p - 1].0.store(false, Ordering::Relaxed);
        }
        let e = s.epoch.0.load(Ordering::Acquire);
        if e == u64::MAX {
            return;
        }
        seen = e;
        s.work(p, e);
    }
}

impl Drop for Gang {
    fn drop(&mut self) {
        self.shared.epoch.0.store(u64::MAX, Ordering::SeqCst);
        self.workers.join_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: a worker woken by the last batch's epoch that read the drop's
    /// (batch-less) epoch after checking `shutdown` claimed a task of it and dereferenced
    /// the null batch pointer. Many short-lived pools, with the drop right after a batch
    /// the caller may have finished alone, exercise that window.
    #[test]
    fn dropping_right_after_a_batch_never_runs_a_batchless_epoch() {
        for i in 0..5_000 {
            let mut pool = Pool::new(1 + i % 2, 3, Duration::ZERO).unwrap();
            let n = AtomicU64::new(0);
            for _ in 0..(i % 3) + 1 {
                pool.run(&|_| {
                    n.fetch_add(1, Ordering::Relaxed);
                })
                .unwrap();
            }
            drop(pool);
            assert_eq!(n.load(Ordering::Relaxed), 3 * ((i % 3) + 1) as u64);
        }
    }

    #[test]
    fn every_task_runs_once_per_batch() {
        for (workers, tasks) in [(3, 10), (1, 2), (2, 7), (3, 2)] {
            let mut pool = Pool::new(workers, tasks, Duration::from_micros(20)).unwrap();
            let counts: Vec<AtomicU64> = (0..tasks).map(|_| AtomicU64::new(0)).collect();
            for _ in 0..500 {
                pool.run(&|k| {
                    counts[k].fetch_add(1, Ordering::Relaxed);
                })
                .unwrap();
            }
            for c in &counts {
                assert_eq!(c.load(Ordering::Relaxed), 500);
            }
        }
    }

    #[test]
    fn parked_workers_wake_up_and_share_the_work() {
        // Zero spin budget: workers park between batches.
        let mut pool = Pool::new(2, 3, Duration::ZERO).unwrap();
        let total = AtomicU64::new(0);
        for _ in 0..100 {
            pool.run(&|k| {
                std::thread::sleep(Duration::from_micros(20));
                total.fetch_add(k as u64 + 1, Ordering::Relaxed);
            })
            .unwrap();
        }
        assert_eq!(total.load(Ordering::Relaxed), 100 * 6);
    }

    #[test]
    fn panics_are_reported_and_the_pool_survives() {
        let mut pool = Pool::new(1, 4, Duration::from_micros(10)).unwrap();
        let r = pool.run(&|k| {
            if k == 2 {
                panic!("task 2 panics");
            }
        });
        assert_eq!(r, Err(2));
        assert_eq!(pool.run(&|_| {}), Ok(()));
        let mut alone = Pool::new(0, 3, Duration::ZERO).unwrap();
        assert_eq!(alone.run(&|k| assert!(k != 1)), Err(1));
    }

    #[test]
    fn gang_runs_every_task_once_per_batch() {
        for (workers, tasks, spin) in [(1, 2, 20), (2, 7, 20), (3, 2, 20), (1, 3, 0), (0, 4, 0)] {
            let counts: Arc<Vec<AtomicU64>> =
                Arc::new((0..tasks).map(|_| AtomicU64::new(0)).collect());
            let c = Arc::clone(&counts);
            let job: Job = Box::new(move |k| {
                if spin == 0 {
                    std::thread::sleep(Duration::from_micros(30));
                }
                c[k].fetch_add(1, Ordering::Relaxed);
            });
            let mut gang = Gang::new(workers, tasks, Duration::from_micros(spin), job).unwrap();
            for _ in 0..300 {
                gang.run().unwrap();
            }
            drop(gang);
            for c in counts.iter() {
                assert_eq!(c.load(Ordering::Relaxed), 300);
            }
        }
    }

    #[test]
    fn gang_reports_panics_and_survives() {
        let job: Job = Box::new(|k| {
            if k == 1 {
                panic!("task 1 panics");
            }
        });
        let mut gang = Gang::new(1, 3, Duration::from_micros(10), job).unwrap();
        assert_eq!(gang.run(), Err(1));
        assert_eq!(gang.run(), Err(1));
        let mut alone = Gang::new(0, 2, Duration::ZERO, Box::new(|_| {})).unwrap();
        assert_eq!(alone.run(), Ok(false));
    }
}

#[cfg(test)]
mod gang_stress {
    //! Stress tests of [`Gang`]'s protocol: parking paths, panics, callers on other threads.
    use super::*;
    use crate::Rng;
    use std::sync::atomic::AtomicI64;

    #[test]
    fn gang_with_zero_tasks_runs_nothing() {
        for workers in [0, 2] {
            let calls = Arc::new(AtomicU64::new(0));
            let c = calls.clone();
            let mut g = Gang::new(
                workers,
                0,
                Duration::ZERO,
                Box::new(move |_| {
                    c.fetch_add(1, Ordering::SeqCst);
                }),
            )
            .unwrap();
            for _ in 0..10 {
                assert_eq!(g.run(), Ok(false));
            }
            drop(g);
            assert_eq!(calls.load(Ordering::SeqCst), 0, "workers {workers}");
        }
    }

    fn plan(seed: u64, e: u64, t: usize) -> (u64, u64, bool) {
        let mut r = Rng::child(seed, e * 64 + t as u64);
        (r.below(8), r.below(200), r.below(50) == 0)
    }

    /// Random sleeps on both sides, zero or tiny spin so that both the
    /// worker and the caller parking paths run; random panics; the gang moved between
    /// calling threads. Every batch checks: each task ran exactly once, never outside `run`,
    /// and nothing is still running when `run` returns.
    /// Runs 2 s (`GANG_STRESS_SECS` for longer); the lowest panicking task is reported.
    #[test]
    fn gang_stress() {
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if info.payload().downcast_ref::<&str>() != Some(&"planned") {
                default_hook(info);
            }
        }));
        let deadline = Instant::now()
            + Duration::from_secs(
                std::env::var("GANG_STRESS_SECS")
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(2),
            );
        let mut rng = Rng::seed_from_u64(1);
        let mut batches = 0u64;
        let mut configs = 0u64;
        while Instant::now() < deadline {
            let workers = 1 + rng.below(3) as usize;
            let tasks = 1 + rng.below(6) as usize;
            let spin = [0, 0, 1, 5][rng.below(4) as usize];
            let seed = rng.next_u64();
            // batch number the caller is in (0: none), set by the test around `run`.
            let inside = Arc::new(AtomicU64::new(0));
            let counts: Arc<Vec<AtomicU64>> =
                Arc::new((0..tasks).map(|_| AtomicU64::new(0)).collect());
            let running = Arc::new(AtomicI64::new(0));
            let bad = Arc::new(AtomicU64::new(0));
            let (i2, c2, r2, b2) = (inside.clone(), counts.clone(), running.clone(), bad.clone());
            let job: Job = Box::new(move |t| {
                r2.fetch_add(1, Ordering::SeqCst);
                let e = i2.load(Ordering::SeqCst);
                if e == 0 {
                    b2.fetch_add(1, Ordering::SeqCst); // ran outside run
                }
                let (kind, us, panics) = plan(seed, e, t);
                match kind {
                    0 => std::thread::sleep(Duration::from_micros(us)),
                    1 => std::thread::yield_now(),
                    _ => {}
                }
                let prev = c2[t].fetch_add(1, Ordering::SeqCst);
                if prev + 1 != e {
                    b2.fetch_add(1 << 20, Ordering::SeqCst); // ran twice / in a wrong batch
                }
                r2.fetch_sub(1, Ordering::SeqCst);
                if panics {
                    std::panic::panic_any("planned");
                }
            });
            let gang = Gang::new(workers, tasks, Duration::from_micros(spin), job).unwrap();
            let gang = std::sync::Mutex::new(gang);
            let n = 200 + rng.below(800);
            let mut e = 0u64;
            // Move the gang between three calling threads (a new `caller` each time).
            for _hop in 0..3 {
                let hop_seed = rng.next_u64();
                std::thread::scope(|sc| {
                    sc.spawn(|| {
                        let mut g = gang.lock().unwrap();
                        let mut r = Rng::seed_from_u64(hop_seed);
                        for _ in 0..n / 3 {
                            e += 1;
                            inside.store(e, Ordering::SeqCst);
                            let res = g.run();
                            inside.store(0, Ordering::SeqCst);
                            assert_eq!(
                                running.load(Ordering::SeqCst),
                                0,
                                "a task still runs after run returned"
                            );
                            for (t, c) in counts.iter().enumerate() {
                                assert_eq!(c.load(Ordering::SeqCst), e, "task {t} batch {e}");
                            }
                            let planned: Vec<usize> =
                                (0..tasks).filter(|&t| plan(seed, e, t).2).collect();
                            match res {
                                Ok(_) => assert!(planned.is_empty(), "batch {e}: missed panic"),
                                Err(t) => assert_eq!(
                                    planned.first(),
                                    Some(&t),
                                    "batch {e}: Err({t}), {planned:?}"
                                ),
                            }
                            match r.below(6) {
                                0 => std::thread::sleep(Duration::from_micros(r.below(300))),
                                1 => std::thread::yield_now(),
                                _ => {}
                            }
                        }
                    });
                });
            }
            batches += e;
            drop(gang);
            assert_eq!(bad.load(Ordering::SeqCst), 0);
            configs += 1;
        }
        eprintln!("gang_stress: {configs} gangs, {batches} batches");
    }
}
