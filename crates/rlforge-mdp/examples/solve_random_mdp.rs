//! Times rlforge's solvers on a random sparse MDP, end to end (build the `Mdp` from arrays
//! with `MdpBuilder`, then solve) and solve alone; prints one JSON object.
//!
//! * `solve_random_mdp npy DIR [EPSILON] [THREADS] [METHODS]` reads the arrays written by
//!   the `export_random_mdp` example (the same model `scripts/bench_pymdptoolbox.py` solves);
//! * `solve_random_mdp gen S A K GAMMA SEED [EPSILON] [THREADS] [METHODS]` generates it in
//!   memory with `random_sparse` (reports generation time and peak memory).
//!
//! METHODS is a comma list of `vi`, `vi-span` (value iteration with the span stopping rule,
//! as pymdptoolbox), `gs`, `pi`, `pi-exact` (dense LU evaluation), `mpi` (default `vi,pi`).
//! Build with `--release`.

use rlforge_mdp::random::random_sparse;
use rlforge_mdp::solve::{
    EvalMethod, Solution, SolveOptions, Stopping, gauss_seidel, modified_policy_iteration,
    policy_iteration, value_iteration,
};
use rlforge_mdp::{Mdp, MdpBuilder, Storage};
use std::path::Path;
use std::time::Instant;

/// Reads an `.npy` file written by `export_random_mdp`: returns (shape, raw data bytes).
fn read_npy(path: &Path, descr: &str) -> Result<(Vec<usize>, Vec<u8>), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(path)?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(format!("{}: not an .npy file", path.display()).into());
    }
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + hlen])?;
    if !header.contains(&format!("'descr': '{descr}'")) {
        return Err(format!(
            "{}: expected dtype {descr}, header {header}",
            path.display()
        )
        .into());
    }
    let open = header.find("'shape': (").ok_or("no shape")? + 10;
    let close = open + header[open..].find(')').ok_or("bad shape")?;
    let shape = header[open..close]
        .split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| x.parse::<usize>())
        .collect::<Result<Vec<_>, _>>()?;
    Ok((shape, bytes[10 + hlen..].to_vec()))
}

/// Builds the model from (S, A, K) successor/probability arrays and (S, A) rewards.
fn build(
    next: &[u32],
    prob: &[f64],
    reward: &[f64],
    (s, a, k): (usize, usize, usize),
    gamma: f64,
) -> rlforge_mdp::Result<Mdp> {
    let mut b = MdpBuilder::new(s, a);
    b.gamma(gamma).storage(Storage::Sparse).reserve(s * a * k);
    for row in 0..s * a {
        let (st, ac) = (row / a, row % a);
        let r = reward[row];
        for e in row * k..(row + 1) * k {
            // r(s, a, s') = R(s, a) keeps the expected reward R(s, a).
            b.transition(st, ac, next[e] as usize, prob[e], r);
        }
    }
    b.build()
}

/// CPU time of this process in seconds (all threads, from `/proc/self/task/*/schedstat`):
/// on a loaded machine wall time mostly measures the other processes.
fn cpu_s() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut ns = 0u64;
    for t in tasks.flatten() {
        if let Ok(s) = std::fs::read_to_string(t.path().join("schedstat")) {
            ns += s
                .split_whitespace()
                .next()
                .and_then(|x| x.parse().ok())
                .unwrap_or(0);
        }
    }
    ns as f64 * 1e-9
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).map(str::to_string))
        })
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mode = args.first().map(String::as_str).unwrap_or("");
    let mut out = Vec::new();
    let (mdp, rest) = match mode {
        "npy" => {
            let dir = Path::new(args.get(1).ok_or("npy needs DIR")?);
            let (shape, nb) = read_npy(&dir.join("next.npy"), "<u4")?;
            let (_, pb) = read_npy(&dir.join("prob.npy"), "<f8")?;
            let (_, rb) = read_npy(&dir.join("reward.npy"), "<f8")?;
            let meta = std::fs::read_to_string(dir.join("meta.json"))?;
            let gamma: f64 = meta
                .split("\"gamma\":")
                .nth(1)
                .and_then(|t| t.split([',', '}']).next())
                .ok_or("meta.json: no gamma")?
                .trim()
                .parse()?;
            let next: Vec<u32> = nb.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            let f64s = |b: &[u8]| -> Vec<f64> {
                b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
            };
            let (prob, reward) = (f64s(&pb), f64s(&rb));
            let dims = (shape[0], shape[1], shape[2]);
            let (t0, c0) = (Instant::now(), cpu_s());
            let mdp = build(&next, &prob, &reward, dims, gamma)?;
            out.push(format!(
                "\"build_s\": {:.6}, \"build_cpu_s\": {:.6}",
                t0.elapsed().as_secs_f64(),
                cpu_s() - c0
            ));
            (mdp, &args[2..])
        }
        "gen" => {
            let p = |i: usize| args.get(i).ok_or("gen needs S A K GAMMA SEED");
            let (s, a, k): (usize, usize, usize) = (p(1)?.parse()?, p(2)?.parse()?, p(3)?.parse()?);
            let (gamma, seed): (f64, u64) = (p(4)?.parse()?, p(5)?.parse()?);
            let (t0, c0) = (Instant::now(), cpu_s());
            let mdp = random_sparse(s, a, k, gamma, seed, Storage::Sparse)?;
            out.push(format!(
                "\"generate_s\": {:.6}, \"generate_cpu_s\": {:.6}",
                t0.elapsed().as_secs_f64(),
                cpu_s() - c0
            ));
            out.push(format!("\"rss_after_generate_mib\": {:.1}", peak_rss_mib()));
            (mdp, &args[6..])
        }
        _ => return Err("usage: solve_random_mdp (npy DIR | gen S A K GAMMA SEED) [EPSILON] [THREADS] [METHODS]".into()),
    };
    let epsilon: f64 = rest.first().map_or(Ok(0.01), |x| x.parse())?;
    let threads: usize = rest.get(1).map_or(Ok(1), |x| x.parse())?;
    let methods = rest.get(2).map_or("vi,pi", String::as_str);
    let opts = SolveOptions {
        epsilon,
        threads,
        ..Default::default()
    };
    out.push(format!(
        "\"states\": {}, \"rows\": {}, \"entries\": {}, \"gamma\": {}, \"epsilon\": {epsilon}, \"threads\": {threads}",
        mdp.n_states(),
        mdp.n_rows(),
        mdp.n_entries(),
        mdp.gamma()
    ));
    for m in methods.split(',') {
        let mut o = opts.clone();
        let solve: fn(&Mdp, &SolveOptions) -> rlforge_mdp::Result<Solution> = match m {
            "vi" => value_iteration,
            "vi-span" => {
                o.stopping = Stopping::Span;
                value_iteration
            }
            "pi" => policy_iteration,
            "pi-exact" => {
                o.evaluation = EvalMethod::Exact;
                policy_iteration
            }
            "gs" => gauss_seidel,
            "mpi" => modified_policy_iteration,
            other => return Err(format!("unknown method {other}").into()),
        };
        let (t0, c0) = (Instant::now(), cpu_s());
        let sol = solve(&mdp, &o)?;
        let (secs, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
        let v0 = sol.v[0];
        out.push(format!(
            "\"{m}\": {{\"solve_s\": {secs:.6}, \"solve_cpu_s\": {cpu:.6}, \"iterations\": {}, \"sweeps\": {}, \"residual\": {:e}, \"v0\": {v0}}}",
            sol.iterations, sol.sweeps, sol.residual
        ));
    }
    out.push(format!("\"peak_rss_mib\": {:.1}", peak_rss_mib()));
    println!("{{{}}}", out.join(", "));
    Ok(())
}
