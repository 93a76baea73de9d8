//! Times the phases of `MDP.from_arrays` + `value_iteration(stopping="span")` in Rust alone,
//! on the arrays `python/bench/mdp.py` builds (one CSR matrix per action, successors
//! unsorted, R of shape (S, A)): the direct import, then the solve, each best of N.
//!
//! `from_arrays_phases [S] [A] [K] [THREADS] [REPEAT]` (defaults 100000 4 8 1 5). Build with
//! `--release`; meant for `perf record` as much as for the figures it prints.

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
    if mode == "exp2" {
        exp::run2(&m);
        return;
    }
    if mode == "exp" {
        exp::run(&m);
        return;
    }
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

#[allow(dead_code)]
pub mod exp {
    use rlforge_mdp::{Mdp, Transitions};
    use std::time::Instant;

    fn best(f: &mut dyn FnMut() -> f64) -> (f64, f64) {
        let mut b = f64::INFINITY;
        let mut x = 0.0;
        for _ in 0..15 {
            let t = Instant::now();
            x = std::hint::black_box(f());
            b = b.min(t.elapsed().as_secs_f64());
        }
        (b, x)
    }

    #[inline]
    fn dot4(p: &[f64], j: &[u32], v: &[f64]) -> f64 {
        let mut s = 0.0;
        let (pc, jc) = (p.chunks_exact(4), j.chunks_exact(4));
        let (pr, jr) = (pc.remainder(), jc.remainder());
        for (p, j) in pc.zip(jc) {
            s += p[0] * v[j[0] as usize];
            s += p[1] * v[j[1] as usize];
            s += p[2] * v[j[2] as usize];
            s += p[3] * v[j[3] as usize];
        }
        for (p, &j) in pr.iter().zip(jr) {
            s += p * v[j as usize];
        }
        s
    }

    pub fn run2(m: &Mdp) {
        let Transitions::Sparse(t) = m.transitions() else {
            panic!()
        };
        let (rp, nx, pr) = (t.row_ptr(), t.next(), t.prob());
        let rw = m.row_rewards();
        let g = m.gamma();
        let n = m.n_states();
        let na = m.n_actions();
        let v: Vec<f64> = (0..n).map(|i| (i % 97) as f64 * 0.01).collect();
        let mut out = vec![0.0; n];
        for round in 0..3 {
            let (tb, x) = best(&mut || {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (s, o) in out.iter_mut().enumerate() {
                    let rows = &rp[s * na..(s + 1) * na + 1];
                    let mut bestq = f64::NEG_INFINITY;
                    for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                        let mut acc = 0.0;
                        for (p, &j) in pr[w[0]..w[1]].iter().zip(&nx[w[0]..w[1]]) {
                            acc += p * v[j as usize];
                        }
                        let q = r + g * acc;
                        bestq = if q > bestq { q } else { bestq };
                    }
                    let d = bestq - v[s];
                    lo = if d < lo { d } else { lo };
                    hi = if d > hi { d } else { hi };
                    *o = bestq;
                }
                hi - lo
            });
            println!("{round} per-state windows: {:.2} ms ({x})", tb * 1e3);
            let (tb, x) = best(&mut || {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (s, o) in out.iter_mut().enumerate() {
                    let rows = &rp[s * na..(s + 1) * na + 1];
                    let mut bestq = f64::NEG_INFINITY;
                    for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                        let acc = dot4(&pr[w[0]..w[1]], &nx[w[0]..w[1]], &v);
                        let q = r + g * acc;
                        bestq = if q > bestq { q } else { bestq };
                    }
                    let d = bestq - v[s];
                    lo = if d < lo { d } else { lo };
                    hi = if d > hi { d } else { hi };
                    *o = bestq;
                }
                hi - lo
            });
            println!(
                "{round} per-state windows, unrolled by 4: {:.2} ms ({x})",
                tb * 1e3
            );
            let (tb, x) = best(&mut || {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (s, o) in out.iter_mut().enumerate() {
                    let mut bestq = f64::NEG_INFINITY;
                    for row in s * na..(s + 1) * na {
                        let acc = dot4(&pr[rp[row]..rp[row + 1]], &nx[rp[row]..rp[row + 1]], &v);
                        let q = rw[row] + g * acc;
                        bestq = if q > bestq { q } else { bestq };
                    }
                    let d = bestq - v[s];
                    lo = if d < lo { d } else { lo };
                    hi = if d > hi { d } else { hi };
                    *o = bestq;
                }
                hi - lo
            });
            println!("{round} per-row, unrolled by 4: {:.2} ms ({x})", tb * 1e3);
            let (tb, x) = best(&mut || {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (s, o) in out.iter_mut().enumerate() {
                    let rows = &rp[s * na..(s + 1) * na + 1];
                    let mut bestq = f64::NEG_INFINITY;
                    for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                        let mut acc = [0.0; 2];
                        for (p, j) in pr[w[0]..w[1]].chunks(2).zip(nx[w[0]..w[1]].chunks(2)) {
                            acc[0] += p[0] * v[j[0] as usize];
                            acc[1] += p[1] * v[j[1] as usize];
                        }
                        let q = r + g * (acc[0] + acc[1]);
                        bestq = if q > bestq { q } else { bestq };
                    }
                    let d = bestq - v[s];
                    lo = if d < lo { d } else { lo };
                    hi = if d > hi { d } else { hi };
                    *o = bestq;
                }
                hi - lo
            });
            println!(
                "{round} DIAGNOSTIC 2 chains per row (other sums): {:.2} ms ({x})",
                tb * 1e3
            );
            let (tb, x) = best(&mut || {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (s, o) in out.iter_mut().enumerate() {
                    let base = rp[s * na];
                    let mut bestq = f64::NEG_INFINITY;
                    let p = &pr[base..base + 32];
                    let j = &nx[base..base + 32];
                    let mut acc = [0.0f64; 4];
                    for k in 0..8 {
                        for r in 0..4 {
                            acc[r] += p[r * 8 + k] * v[j[r * 8 + k] as usize];
                        }
                    }
                    for r in 0..4 {
                        let q = rw[s * na + r] + g * acc[r];
                        bestq = if q > bestq { q } else { bestq };
                    }
                    let d = bestq - v[s];
                    lo = if d < lo { d } else { lo };
                    hi = if d > hi { d } else { hi };
                    *o = bestq;
                }
                hi - lo
            });
            println!("{round} fixed 4x8 interleaved: {:.2} ms ({x})", tb * 1e3);
            for th in [1, 2] {
                let sw = rlforge_mdp::solve::Sweeper::new(th).unwrap();
                let (tb, x) =
                    best(&mut || rlforge_mdp::solve::bellman_sweep(m, &sw, &v, &mut out).unwrap());
                println!(
                    "{round} library bellman_sweep threads={th}: {:.2} ms ({x})",
                    tb * 1e3
                );
            }
        }
    }

    pub fn run(m: &Mdp) {
        let Transitions::Sparse(t) = m.transitions() else {
            panic!()
        };
        let (rp, nx, pr) = (t.row_ptr(), t.next(), t.prob());
        let rw = m.row_rewards();
        let g = m.gamma();
        let n = m.n_states();
        let na = m.n_actions();
        let v: Vec<f64> = (0..n).map(|i| (i % 97) as f64 * 0.01).collect();
        let mut out = vec![0.0; n];
        let (tb, _) = best(&mut || {
            let mut a = 0.0;
            for (p, &j) in pr.iter().zip(nx) {
                a += p + j as f64;
            }
            a
        });
        println!("stream prob+next: {:.2} ms", tb * 1e3);
        let (tb, _) = best(&mut || {
            let mut a = [0.0f64; 8];
            for (c, d) in pr.chunks_exact(8).zip(nx.chunks_exact(8)) {
                for k in 0..8 {
                    a[k] += c[k] + d[k] as f64;
                }
            }
            a.iter().sum()
        });
        println!("stream prob+next (8 acc): {:.2} ms", tb * 1e3);
        let (tb, _) = best(&mut || {
            let mut a = 0.0;
            for (p, &j) in pr.iter().zip(nx) {
                a += p * v[j as usize];
            }
            a
        });
        println!("one chain gather: {:.2} ms", tb * 1e3);
        let (tb, x) = best(&mut || {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for s in 0..n {
                let mut bestq = f64::NEG_INFINITY;
                for row in s * na..(s + 1) * na {
                    let (a, b) = (rp[row], rp[row + 1]);
                    let mut acc = 0.0;
                    for (p, &j) in pr[a..b].iter().zip(&nx[a..b]) {
                        acc += p * v[j as usize];
                    }
                    let q = rw[row] + g * acc;
                    bestq = if q > bestq { q } else { bestq };
                }
                let d = bestq - v[s];
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                out[s] = bestq;
            }
            hi - lo
        });
        println!("per-state loop as now: {:.2} ms ({x})", tb * 1e3);
        // State-at-a-time with the rows' ranges read once.
        let (tb, x) = best(&mut || {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (s, o) in out.iter_mut().enumerate() {
                let rows = &rp[s * na..(s + 1) * na + 1];
                let mut bestq = f64::NEG_INFINITY;
                for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                    let mut acc = 0.0;
                    for (p, &j) in pr[w[0]..w[1]].iter().zip(&nx[w[0]..w[1]]) {
                        acc += p * v[j as usize];
                    }
                    let q = r + g * acc;
                    bestq = if q > bestq { q } else { bestq };
                }
                let d = bestq - v[s];
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                *o = bestq;
            }
            hi - lo
        });
        println!("per-state windows: {:.2} ms ({x})", tb * 1e3);
        // Four rows' chains interleaved when all rows of a state have 8 entries.
        let (tb, x) = best(&mut || {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (s, o) in out.iter_mut().enumerate() {
                let base = rp[s * na];
                let mut bestq = f64::NEG_INFINITY;
                let p = &pr[base..base + 32];
                let j = &nx[base..base + 32];
                let mut acc = [0.0f64; 4];
                for k in 0..8 {
                    for r in 0..4 {
                        acc[r] += p[r * 8 + k] * v[j[r * 8 + k] as usize];
                    }
                }
                for r in 0..4 {
                    let q = rw[s * na + r] + g * acc[r];
                    bestq = if q > bestq { q } else { bestq };
                }
                let d = bestq - v[s];
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                *o = bestq;
            }
            hi - lo
        });
        println!("fixed 4x8 interleaved: {:.2} ms ({x})", tb * 1e3);
        let mut vp = vec![0.0f64; 1 << 17];
        vp[..n].copy_from_slice(&v);
        let vpa: &[f64; 1 << 17] = vp.as_slice().try_into().unwrap();
        let (tb, x) = best(&mut || {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (s, o) in out.iter_mut().enumerate() {
                let rows = &rp[s * na..(s + 1) * na + 1];
                let mut bestq = f64::NEG_INFINITY;
                for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                    let mut acc = 0.0;
                    for (p, &j) in pr[w[0]..w[1]].iter().zip(&nx[w[0]..w[1]]) {
                        acc += p * vpa[j as usize & ((1 << 17) - 1)];
                    }
                    let q = r + g * acc;
                    bestq = if q > bestq { q } else { bestq };
                }
                let d = bestq - v[s];
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                *o = bestq;
            }
            hi - lo
        });
        println!(
            "per-state windows, no v bounds check: {:.2} ms ({x})",
            tb * 1e3
        );
        let (tb, x) = best(&mut || {
            let mut a = 0.0;
            for (p, &j) in pr.iter().zip(nx) {
                a += p * v[(j & 0x3fff) as usize];
            }
            a
        });
        println!("one chain gather, v in L1: {:.2} ms {x}", tb * 1e3);
        let (tb, x) = best(&mut || {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (s, o) in out.iter_mut().enumerate() {
                let rows = &rp[s * na..(s + 1) * na + 1];
                let mut bestq = f64::NEG_INFINITY;
                for (w, &r) in rows.windows(2).zip(&rw[s * na..(s + 1) * na]) {
                    let mut acc = 0.0;
                    for (p, &j) in pr[w[0]..w[1]].iter().zip(&nx[w[0]..w[1]]) {
                        acc += p * v[(j & 0x3fff) as usize];
                    }
                    let q = r + g * acc;
                    bestq = if q > bestq { q } else { bestq };
                }
                let d = bestq - v[s];
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                *o = bestq;
            }
            hi - lo
        });
        println!("per-state windows, v in L1: {:.2} ms ({x})", tb * 1e3);
        println!("fixed 4x8 interleaved: {:.2} ms ({x})", tb * 1e3);
    }
}
