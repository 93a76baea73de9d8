use rlforge_mdp::model::{Kernel, Transitions};
use rlforge_mdp::random::random_sparse;
use rlforge_mdp::Storage;
use std::time::Instant;
fn main() {
    let m = random_sparse(100_000, 4, 8, 0.95, 42, Storage::Sparse).unwrap();
    let Transitions::Sparse(t) = m.transitions() else { panic!() };
    let v: Vec<f64> = (0..m.n_states()).map(|i| (i as f64).sin()).collect();
    let mut out = vec![0.0; m.n_states()];
    let r = m.row_rewards();
    let g = m.gamma();
    for round in 0..3 {
        let t0 = Instant::now();
        for _ in 0..20 {
            for s in 0..m.n_states() {
                let mut best = f64::NEG_INFINITY;
                for row in m.rows(s) { let q = r[row] + g * t.expect(row, &v); if q > best { best = q; } }
                out[s] = best;
            }
        }
        let a = t0.elapsed().as_secs_f64() / 20.0;
        let (rp, nx, pr) = (t.row_ptr(), t.next(), t.prob());
        let t0 = Instant::now();
        for _ in 0..20 {
            for s in 0..m.n_states() {
                let mut best = f64::NEG_INFINITY;
                for row in m.rows(s) {
                    let (lo, hi) = (rp[row], rp[row + 1]);
                    let mut acc = 0.0;
                    for (p, &j) in pr[lo..hi].iter().zip(&nx[lo..hi]) { acc += p * v[j as usize]; }
                    let q = r[row] + g * acc; if q > best { best = q; } }
                out[s] = best;
            }
        }
        let b = t0.elapsed().as_secs_f64() / 20.0;
        let sw = rlforge_mdp::solve::Sweeper::new(1).unwrap();
        let t0 = Instant::now();
        for _ in 0..20 { rlforge_mdp::solve::bellman_sweep(&m, &sw, &v, &mut out).unwrap(); }
        let c = t0.elapsed().as_secs_f64() / 20.0;
        println!("solver sweep {:.2} ms", c * 1e3);
        let mut sum = 0.0; let big = vec![1.0f64; 1 << 25];
        let t0 = Instant::now();
        for _ in 0..3 { let mut acc = [0.0; 4]; for c in big.chunks_exact(4) { for k in 0..4 { acc[k] += c[k]; } } sum += acc.iter().sum::<f64>(); }
        let bw = 3.0 * (big.len() * 8) as f64 / t0.elapsed().as_secs_f64() / 1e9;
        println!("round {round}: expect {:.2} ms, slices {:.2} ms, bytes {} -> {:.2} / {:.2} GB/s; stream {bw:.2} GB/s {sum}", a*1e3, b*1e3, t.sweep_bytes(), t.sweep_bytes() as f64/a/1e9, t.sweep_bytes() as f64/b/1e9);
    }
}
