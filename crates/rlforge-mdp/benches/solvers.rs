//! Benchmarks of the exact solvers (criterion, wall time):
//! - `memory/stream_read_256MiB`: a streaming read of 256 MiB of f64 — the machine's
//!   practical memory bandwidth, to compare with the sweeps' GB/s;
//! - `vi_sweep/{sparse_1e5x4x8, grid_1000x1000, dense_2000x4}/threads=T`: one Jacobi
//!   Bellman sweep; throughput is `Kernel::sweep_bytes` (transition data read per sweep);
//! - `solve/vi_sparse_1e5x4x8`: a full value-iteration solve (γ = 0.95, ε = 1e-2);
//! - `solve/pi_sparse_1e4x4x8`: policy iteration on 10⁴ states (γ = 0.95, ε = 1e-6,
//!   iterative evaluation);
//! - `build/random_sparse_1e5x4x8`: generating and validating the 10⁵-state model;
//! - `build/from_arrays_1e5x4x8/threads=T`: the direct import of pymdptoolbox's arrays
//!   (`from_pymdptoolbox_arrays_direct_threads`: one CSR matrix per action, successors
//!   unsorted, R of shape (S, A)), the Rust half of the Python package's `MDP.from_arrays`.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p rlforge-mdp --bench solvers [-- FILTER]`.
//! Models are built lazily, only for the benchmarks that run.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rlforge_mdp::import::{CsrArrays, PArrays, RArrays, from_pymdptoolbox_arrays_direct_threads};
use rlforge_mdp::model::Kernel;
use rlforge_mdp::random::{random_dense, random_sparse};
use rlforge_mdp::solve::{SolveOptions, Sweeper, bellman_sweep, policy_iteration, value_iteration};
use rlforge_mdp::{Mdp, MdpBuilder, Storage, with_kernel};
use std::hint::black_box;
use std::sync::LazyLock;
use std::time::Duration;

static SPARSE_1E5: LazyLock<Mdp> =
    LazyLock::new(|| random_sparse(100_000, 4, 8, 0.95, 42, Storage::Sparse).unwrap());
static SPARSE_1E4: LazyLock<Mdp> =
    LazyLock::new(|| random_sparse(10_000, 4, 8, 0.95, 42, Storage::Sparse).unwrap());
static DENSE_2000: LazyLock<Mdp> =
    LazyLock::new(|| random_dense(2000, 4, 0.95, 42, Storage::Dense).unwrap());
static GRID_1000: LazyLock<Mdp> = LazyLock::new(|| grid(1000, 1000));

/// A slippery `rows x cols` grid world: actions up/right/down/left move as intended w.p.
/// 0.8 and to each perpendicular side w.p. 0.1 (bumping into the border stays); reward −1
/// per step; the bottom-right cell is terminal; γ = 0.99.
fn grid(rows: usize, cols: usize) -> Mdp {
    let n = rows * cols;
    let goal = n - 1;
    let mut b = MdpBuilder::new(n, 4);
    b.gamma(0.99).storage(Storage::Sparse).reserve(n * 4 * 3);
    b.terminal(goal);
    let moves: [(isize, isize); 4] = [(-1, 0), (0, 1), (1, 0), (0, -1)];
    for s in 0..n {
        if s == goal {
            continue;
        }
        let (r, c) = ((s / cols) as isize, (s % cols) as isize);
        let target = |d: usize| {
            let (dr, dc) = moves[d];
            let (r2, c2) = (r + dr, c + dc);
            if r2 < 0 || c2 < 0 || r2 >= rows as isize || c2 >= cols as isize {
                s
            } else {
                r2 as usize * cols + c2 as usize
            }
        };
        for a in 0..4 {
            b.transition(s, a, target(a), 0.8, -1.0);
            b.transition(s, a, target((a + 1) % 4), 0.1, -1.0);
            b.transition(s, a, target((a + 3) % 4), 0.1, -1.0);
        }
    }
    b.build().unwrap()
}

fn sweep_bytes(m: &Mdp) -> u64 {
    with_kernel!(m, |k| k.sweep_bytes()) as u64
}

fn memory(c: &mut Criterion) {
    let mut g = c.benchmark_group("memory");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    let buf = LazyLock::new(|| vec![1.0f64; 32 << 20]);
    g.throughput(Throughput::Bytes(256 << 20));
    g.bench_function("stream_read_256MiB", |b| {
        let buf: &Vec<f64> = &buf;
        b.iter(|| {
            let mut acc = [0.0f64; 8];
            for c in buf.chunks_exact(8) {
                for k in 0..8 {
                    acc[k] += c[k];
                }
            }
            black_box(acc.iter().sum::<f64>())
        })
    });
    g.finish();
}

fn vi_sweep(c: &mut Criterion) {
    let mut g = c.benchmark_group("vi_sweep");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    let models: [(&str, &LazyLock<Mdp>); 3] = [
        ("sparse_1e5x4x8", &SPARSE_1E5),
        ("grid_1000x1000", &GRID_1000),
        ("dense_2000x4", &DENSE_2000),
    ];
    for (name, model) in models {
        for threads in [1usize, 2] {
            let id = BenchmarkId::new(name, format!("threads={threads}"));
            // Throughput needs the model's size, so the model is built when this id runs.
            if !c_filter_matches(&format!("vi_sweep/{name}/threads={threads}")) {
                continue;
            }
            let m: &Mdp = model;
            g.throughput(Throughput::Bytes(sweep_bytes(m)));
            let sw = Sweeper::new(threads).unwrap();
            let v: Vec<f64> = (0..m.n_states()).map(|i| (i % 97) as f64 * 0.01).collect();
            let mut out = vec![0.0; m.n_states()];
            g.bench_function(id, |b| {
                b.iter(|| black_box(bellman_sweep(m, &sw, &v, &mut out).unwrap()))
            });
        }
    }
    g.finish();
}

/// Whether the command line's benchmark filter (first free argument, a substring as in
/// criterion) selects `id`; no filter selects everything.
fn c_filter_matches(id: &str) -> bool {
    let filter = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-') && a != "bench");
    filter.is_none_or(|f| id.contains(&f))
}

fn solve(c: &mut Criterion) {
    let mut g = c.benchmark_group("solve");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("vi_sparse_1e5x4x8", |b| {
        let m: &Mdp = &SPARSE_1E5;
        let opts = SolveOptions {
            epsilon: 1e-2,
            ..Default::default()
        };
        b.iter(|| black_box(value_iteration(m, &opts).unwrap().iterations))
    });
    g.bench_function("pi_sparse_1e4x4x8", |b| {
        let m: &Mdp = &SPARSE_1E4;
        let opts = SolveOptions::default();
        b.iter(|| black_box(policy_iteration(m, &opts).unwrap().iterations))
    });
    g.finish();
}

/// pymdptoolbox's arrays of a random S x A x K model: per action (indptr, indices, data) of
/// an (S, S) CSR matrix with K unsorted successors a row, and R (S, A).
struct ToolboxArrays {
    ns: usize,
    mats: Vec<(Vec<i32>, Vec<i32>, Vec<f64>)>,
    reward: Vec<f64>,
}

fn toolbox_arrays(ns: usize, na: usize, k: usize) -> ToolboxArrays {
    let mut rng = rlforge_core::Rng::seed_from_u64(42);
    let indptr: Vec<i32> = (0..=ns).map(|s| (s * k) as i32).collect();
    let mats = (0..na)
        .map(|_| {
            let (mut ix, mut d) = (Vec::with_capacity(ns * k), Vec::with_capacity(ns * k));
            for _ in 0..ns {
                let w: Vec<f64> = (0..k).map(|_| rng.uniform() + 1e-3).collect();
                let t: f64 = w.iter().sum();
                for x in w {
                    ix.push(rng.index(ns) as i32);
                    d.push(x / t);
                }
            }
            (indptr.clone(), ix, d)
        })
        .collect();
    let reward = (0..ns * na).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
    ToolboxArrays { ns, mats, reward }
}

static ARRAYS_1E5: LazyLock<ToolboxArrays> = LazyLock::new(|| toolbox_arrays(100_000, 4, 8));

fn build(c: &mut Criterion) {
    let mut g = c.benchmark_group("build");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for threads in [1usize, 2] {
        g.bench_function(
            BenchmarkId::new("from_arrays_1e5x4x8", format!("threads={threads}")),
            |b| {
                let a: &ToolboxArrays = &ARRAYS_1E5;
                let mats: Vec<CsrArrays<'_, i32>> = a
                    .mats
                    .iter()
                    .map(|(indptr, indices, data)| CsrArrays {
                        shape: (a.ns, a.ns),
                        indptr,
                        indices,
                        data,
                    })
                    .collect();
                b.iter(|| {
                    let m = from_pymdptoolbox_arrays_direct_threads(
                        PArrays::Csr(&mats),
                        RArrays::PerStateAction(&a.reward),
                        0.95,
                        Storage::Auto,
                        threads,
                    )
                    .unwrap();
                    black_box(m.n_entries())
                })
            },
        );
    }
    g.bench_function("random_sparse_1e5x4x8", |b| {
        b.iter(|| {
            black_box(
                random_sparse(100_000, 4, 8, 0.95, 42, Storage::Sparse)
                    .unwrap()
                    .n_entries(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, memory, vi_sweep, solve, build);
criterion_main!(benches);
