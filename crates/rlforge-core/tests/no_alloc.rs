//! The vector-env hot path allocates nothing: a counting global allocator sees zero
//! allocations over many steps (including autoresets) once the buffers exist.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rlforge_core::testing::{IdentityEnv, InfiniteEnv};
use rlforge_core::vector::ThreadedOptions;
use rlforge_core::wrappers::{CheckFinite, OrderEnforcing, RecordEpisodeStatistics, TimeLimit};
use rlforge_core::{ActionsRef, AutoresetMode, SyncVectorEnv, ThreadedVectorEnv, VectorEnv};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count_step_allocations<V: VectorEnv>(v: &mut V, actions: &[i64], steps: usize) -> usize {
    v.reset(Some(1)).unwrap();
    // Warm-up: first autoresets, first infos.
    for _ in 0..50 {
        v.step(ActionsRef::Discrete(actions)).unwrap();
    }
    ALLOCS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    for _ in 0..steps {
        v.step(ActionsRef::Discrete(actions)).unwrap();
    }
    COUNTING.store(false, Ordering::Relaxed);
    ALLOCS.load(Ordering::Relaxed)
}

// One test function so the global counter is not shared by concurrently running tests.
#[test]
fn stepping_vector_envs_does_not_allocate() {
    let n = 16;
    let actions = vec![0i64; n];
    let mk = || {
        RecordEpisodeStatistics::new(OrderEnforcing::new(CheckFinite::new(
            TimeLimit::new(IdentityEnv::new(4, 1000).unwrap(), 7).unwrap(),
        )))
    };
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        let mut sync = SyncVectorEnv::new((0..n).map(|_| mk()).collect(), mode).unwrap();
        assert_eq!(
            count_step_allocations(&mut sync, &actions, 2000),
            0,
            "sync {mode:?}"
        );
        let opts = ThreadedOptions {
            threads: 2,
            min_chunk: 1,
            ..ThreadedOptions::default()
        };
        let mut thr =
            ThreadedVectorEnv::with_options((0..n).map(|_| mk()).collect(), mode, opts).unwrap();
        assert_eq!(thr.threads(), 2);
        assert_eq!(
            count_step_allocations(&mut thr, &actions, 2000),
            0,
            "threaded {mode:?}"
        );
    }
    let mut inf = SyncVectorEnv::new(
        (0..n)
            .map(|_| TimeLimit::new(InfiniteEnv::new(), 3).unwrap())
            .collect(),
        AutoresetMode::NextStep,
    )
    .unwrap();
    assert_eq!(count_step_allocations(&mut inf, &actions, 2000), 0);
}
