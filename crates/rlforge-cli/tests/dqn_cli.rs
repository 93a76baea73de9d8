//! `rlforge train dqn` with the real binary: the run folder from the zoo preset, and a
//! pause and `resume` whose final policy is bit-identical to an uninterrupted run's (the
//! replay buffer and target network are restored from `checkpoints/latest.replay.safetensors`).

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn rlforge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("the rlforge binary runs")
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[track_caller]
fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn dqn_trains_pauses_and_resumes_bit_identically() {
    let d = common::scratch("rlforge-dqn-cli", "resume");
    let (a, b) = (d.join("a"), d.join("b"));
    // The CartPole preset (train_freq 256: 16 updates), a smaller network for speed.
    let args = [
        "train",
        "dqn",
        "CartPole-v1",
        "--steps",
        "4096",
        "--checkpoint-every",
        "4",
        "--eval-every",
        "2048",
        "--eval-episodes",
        "2",
        "--set",
        "policy.hidden=[32, 32]",
        "--seed",
        "3",
        "--quiet",
    ];
    let o = rlforge(&[&args[..], &["--out", &s(&a)]].concat());
    assert_ok(&o);
    for f in [
        "config.toml",
        "run.json",
        "metrics.csv",
        "eval.csv",
        "final.safetensors",
        "checkpoints/latest.safetensors",
        "checkpoints/latest.replay.safetensors",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    let config = std::fs::read_to_string(a.join("config.toml")).unwrap();
    assert!(
        config.contains("train_freq = 256") && config.contains("gradient_steps = 128"),
        "{config}"
    );
    let o = rlforge(&[&args[..], &["--out", &s(&b), "--stop-after-steps", "2000"]].concat());
    assert_ok(&o);
    assert!(!b.join("final.safetensors").exists());
    let o = rlforge(&["resume", &s(&b), "--quiet"]);
    assert_ok(&o);
    let fa = std::fs::read(a.join("final.safetensors")).unwrap();
    let fb = std::fs::read(b.join("final.safetensors")).unwrap();
    assert!(fa == fb, "final.safetensors differ after resume");
    // Without the replay state the resume is refused, naming the file.
    let o = rlforge(
        &[
            &args[..],
            &["--out", &s(&d.join("c")), "--stop-after-steps", "2000"],
        ]
        .concat(),
    );
    assert_ok(&o);
    std::fs::remove_file(d.join("c/checkpoints/latest.replay.safetensors")).unwrap();
    let o = rlforge(&["resume", &s(&d.join("c")), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("latest.replay.safetensors"), "{err}");
}
