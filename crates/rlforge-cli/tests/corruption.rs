//! Corrupted checkpoints and policy files are refused, none loaded silently: 1,000 random
//! corruptions of each kind of file a run writes (single-bit flips anywhere in the file,
//! truncations, random byte runs overwritten) are each refused by the loader with a message
//! naming the file, and a sample of them by `rlforge eval` with exit code 2. The intact
//! files still load, and a file of the version before checksums (`tests/data/old-run-ppo`)
//! still loads.

mod common;

use std::path::Path;
use std::process::Command;

use rlforge_agents::checkpoint;
use rlforge_core::Rng;
use rlforge_run::runlog;

/// One random corruption of `bytes`: a bit flip (3 in 4), a truncation or an overwritten
/// run of 1-16 random bytes.
fn corrupt(bytes: &[u8], rng: &mut Rng) -> (Vec<u8>, String) {
    let mut b = bytes.to_vec();
    match rng.below(8) {
        0 => {
            let len = rng.below(b.len() as u64) as usize;
            b.truncate(len);
            (b, format!("truncated to {len}"))
        }
        1 => {
            let at = rng.below(b.len() as u64) as usize;
            let n = (1 + rng.below(16) as usize).min(b.len() - at);
            let mut changed = false;
            for x in &mut b[at..at + n] {
                let y = rng.below(256) as u8;
                changed |= y != *x;
                *x = y;
            }
            if !changed {
                b[at] ^= 1;
            }
            (b, format!("{n} bytes overwritten at {at}"))
        }
        _ => {
            let bit = rng.below(8 * b.len() as u64) as usize;
            b[bit / 8] ^= 1 << (bit % 8);
            (b, format!("bit {bit} flipped"))
        }
    }
}

fn train_run(dir: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args([
            "train",
            "ppo",
            "CartPole-v1",
            "--steps",
            "2048",
            "--checkpoint-every",
            "1",
        ])
        .args(["--eval-every", "0", "--quiet", "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_thousand_corruptions_of_each_file_are_all_refused() {
    let d = common::scratch("rlforge-corruption", "all");
    let run = d.join("run");
    train_run(&run);
    let files = [
        ("policy file", run.join("final.safetensors")),
        ("checkpoint", run.join("checkpoints/latest.safetensors")),
    ];
    let mut rng = Rng::seed_from_u64(2026);
    let target = d.join("corrupted.safetensors");
    for (kind, file) in &files {
        let bytes = std::fs::read(file).unwrap();
        // The intact file loads through both readers that take it.
        runlog::load_policy(file).unwrap();
        if *kind == "checkpoint" {
            checkpoint::load::<serde_json::Value>(file).unwrap();
        }
        let mut refused = 0;
        for _ in 0..1000 {
            let (bad, how) = corrupt(&bytes, &mut rng);
            std::fs::write(&target, &bad).unwrap();
            let policy = runlog::load_policy(&target);
            let ck = checkpoint::load::<serde_json::Value>(&target);
            let name = target.display().to_string();
            match (&policy, &ck) {
                (Err(e), Err(f)) => {
                    for msg in [e.to_string(), f.to_string()] {
                        assert!(msg.contains(&name), "{kind}, {how}: {msg}");
                    }
                    refused += 1;
                }
                _ => panic!(
                    "{kind}, {how}: loaded (policy {:?}, checkpoint {:?})",
                    policy.err().map(|e| e.to_string()),
                    ck.err().map(|e| e.to_string())
                ),
            }
        }
        eprintln!("{kind}: {refused} of 1000 corruptions refused");
        assert_eq!(refused, 1000);
    }
}

/// `rlforge eval` of a corrupted file exits with code 2 and says the file is corrupted.
#[test]
fn eval_refuses_a_corrupted_file_with_exit_code_2() {
    let d = common::scratch("rlforge-corruption", "eval");
    let run = d.join("run");
    train_run(&run);
    let file = run.join("final.safetensors");
    let mut bytes = std::fs::read(&file).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&file, &bytes).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(["eval"])
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("checksum mismatch") && err.contains("final.safetensors"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// A run folder of the version before checksums still loads (its files have exactly the
/// metadata keys such files had).
#[test]
fn files_written_before_checksums_still_load() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/old-run-ppo");
    runlog::load_policy(&data.join("final.safetensors")).unwrap();
    checkpoint::load::<serde_json::Value>(&data.join("checkpoints/latest.safetensors")).unwrap();
}
