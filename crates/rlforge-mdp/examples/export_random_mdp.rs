//! Writes a seeded random sparse MDP (`rlforge_mdp::random::random_sparse`) as raw
//! little-endian `.npy` arrays, for comparing solvers across languages
//! (`scripts/bench_pymdptoolbox.py` reads them):
//!
//! * `next.npy`   — `<u4`, shape (S, A, K): successor states of each (s, a);
//! * `prob.npy`   — `<f8`, shape (S, A, K): their probabilities;
//! * `reward.npy` — `<f8`, shape (S, A): expected rewards R(s, a);
//! * `meta.json`  — S, A, K, γ, seed.
//!
//! Usage: `cargo run --release -p rlforge-mdp --example export_random_mdp -- DIR [S A K GAMMA SEED]`
//! (defaults 100000 4 8 0.95 42).

use rlforge_mdp::model::Transitions;
use rlforge_mdp::random::random_sparse;
use rlforge_mdp::{Mdp, Storage};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `.npy` version 1.0: magic, header length, a Python dict literal padded with
/// spaces to a multiple of 64 bytes, then the raw data.
fn write_npy(path: &Path, descr: &str, shape: &[usize], data: &[u8]) -> std::io::Result<()> {
    let shape_txt = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_txt}, }}");
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let tmp = path.with_extension("npy.tmp");
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(data)?;
    f.sync_all()?;
    std::fs::rename(tmp, path)
}

fn f64_bytes(xs: &[f64]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn export(mdp: &Mdp, k: usize, seed: u64, dir: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let Transitions::Sparse(t) = mdp.transitions() else {
        return Err("expected sparse storage".into());
    };
    let (s, a) = (mdp.n_states(), mdp.n_actions());
    if t.next().len() != s * a * k {
        return Err(format!("expected {} entries, found {}", s * a * k, t.next().len()).into());
    }
    std::fs::create_dir_all(dir)?;
    let next: Vec<u8> = t.next().iter().flat_map(|x| x.to_le_bytes()).collect();
    write_npy(&dir.join("next.npy"), "<u4", &[s, a, k], &next)?;
    write_npy(
        &dir.join("prob.npy"),
        "<f8",
        &[s, a, k],
        &f64_bytes(t.prob()),
    )?;
    write_npy(
        &dir.join("reward.npy"),
        "<f8",
        &[s, a],
        &f64_bytes(mdp.row_rewards()),
    )?;
    let meta = format!(
        "{{\"n_states\": {s}, \"n_actions\": {a}, \"n_succ\": {k}, \"gamma\": {}, \"seed\": {seed}}}\n",
        mdp.gamma()
    );
    std::fs::write(dir.join("meta.json"), meta)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        return Err("usage: export_random_mdp DIR [S A K GAMMA SEED]".into());
    };
    let num =
        |i: usize, default: &str| -> String { args.get(i).cloned().unwrap_or(default.into()) };
    let s: usize = num(1, "100000").parse()?;
    let a: usize = num(2, "4").parse()?;
    let k: usize = num(3, "8").parse()?;
    let gamma: f64 = num(4, "0.95").parse()?;
    let seed: u64 = num(5, "42").parse()?;
    let t0 = std::time::Instant::now();
    let mdp = random_sparse(s, a, k, gamma, seed, Storage::Sparse)?;
    eprintln!(
        "generated {s}x{a}x{k} in {:.3} s",
        t0.elapsed().as_secs_f64()
    );
    export(&mdp, k, seed, &dir)?;
    eprintln!("wrote {}", dir.display());
    Ok(())
}
