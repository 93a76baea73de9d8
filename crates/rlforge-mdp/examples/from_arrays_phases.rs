//! Times the phases of `MDP.from_arrays` + `value_iteration(stopping="span")` in Rust alone,
//! on the arrays `python/bench/mdp.py` builds (one CSR matrix per action, successors
//! unsorted, R of shape (S, A)): the direct import, then the solve, each best of N.
//!
//! `from_arrays_phases [S] [A] [K] [THREADS] [REPEAT]` (defaults 100000 4 8 1 5); THREADS
//! is used by both phases. `PHASES=build` or `PHASES=solve` repeats one phase only (for
//! `perf record`). Prints wall and CPU time (of the calling thread: meaningful for
//! THREADS=1) of each phase, best of REPEAT. Build with `--release`.

use rlforge_core::Rng;
use rlforge_mdp::Storage;
use rlforge_mdp::import::{CsrArrays, PArrays, RArrays, from_pymdptoolbox_arrays_direct_threads};
use rlforge_mdp::solve::{SolveOptions, Stopping, value_iteration};
use std::time::Instant;

/// CPU seconds of the calling thread so far (Linux: /proc/thread-self/schedstat), or NaN.
fn thread_cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("integer arguments"))
        .collect();
    let arg = |i: usize, d: usize| args.get(i).copied().unwrap_or(d);
    let (ns, na, k, threads, repeat) =
        (arg(0, 100_000), arg(1, 4), arg(2, 8), arg(3, 1), arg(4, 5));
    let mode = std::env::var("PHASES").unwrap_or_else(|_| "all".into());

    let mut rng = Rng::seed_from_u64(42);
    let indptr: Vec<i32> = (0..=ns).map(|s| (s * k) as i32).collect();
    let mut indices = Vec::new();
    let mut data = Vec::new();
    for _ in 0..na {
        let mut ix = Vec::with_capacity(ns * k);
        let mut d = Vec::with_capacity(ns * k);
        for _ in 0..ns {
            let w: Vec<f64> = (0..k).map(|_| rng.uniform() + 1e-3).collect();
            let t: f64 = w.iter().sum();
            for x in w {
                ix.push(rng.index(ns) as i32);
                d.push(x / t);
            }
        }
        indices.push(ix);
        data.push(d);
    }
    let reward: Vec<f64> = (0..ns * na).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
    let mats: Vec<CsrArrays<'_, i32>> = (0..na)
        .map(|a| CsrArrays {
            shape: (ns, ns),
            indptr: &indptr,
            indices: &indices[a],
            data: &data[a],
        })
        .collect();

    let build = || {
        from_pymdptoolbox_arrays_direct_threads(
            PArrays::Csr(&mats),
            RArrays::PerStateAction(&reward),
            0.95,
            Storage::Auto,
            threads,
        )
        .unwrap()
    };
    let opts = SolveOptions {
        epsilon: 0.01,
        stopping: Stopping::Span,
        threads,
        ..Default::default()
    };
    let (mut tb, mut ts) = (f64::INFINITY, f64::INFINITY);
    let (mut cb, mut cs) = (f64::INFINITY, f64::INFINITY);
    let mut m = build();
    for _ in 0..repeat {
        if mode != "solve" {
            drop(m);
            let (t, c) = (Instant::now(), thread_cpu());
            m = build();
            tb = tb.min(t.elapsed().as_secs_f64());
            cb = cb.min(thread_cpu() - c);
        }
        if mode != "build" {
            let (t, c) = (Instant::now(), thread_cpu());
            let sol = value_iteration(&m, &opts).unwrap();
            ts = ts.min(t.elapsed().as_secs_f64());
            cs = cs.min(thread_cpu() - c);
            std::hint::black_box(sol.iterations);
        }
    }
    let sol = value_iteration(&m, &opts).unwrap();
    println!(
        "S={ns} A={na} K={k} threads={threads}: build {tb:.4} s (CPU of this thread {cb:.4}), solve {ts:.4} s (CPU {cs:.4}) ({} sweeps + 1), V[0] = {}",
        sol.iterations, sol.v[0]
    );
}
