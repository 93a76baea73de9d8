//! Runs the real `rlforge` binary: `train` into a run folder (every file checked), `eval`
//! against the library's evaluation of the saved policy, `plot`, `presets`, a pause and
//! `resume` that must give a final policy bit-identical to an uninterrupted run, and bad
//! configurations that must be rejected before any step with exit code 2 and a message
//! naming the field and value. Budgets are small (a few thousand steps per run).

mod common;

use std::path::Path;
use std::process::{Command, Output};

use rlforge_agents::eval::evaluate;
use rlforge_run::runlog;
use rlforge_run::tensorboard::masked_crc32c;

fn rlforge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlforge"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("the rlforge binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> common::Scratch {
    common::scratch("rlforge-train-cli", name)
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
        stdout(o),
        stderr(o)
    );
}

/// The TFRecords of an event file, each checked against its masked CRCs.
fn tfrecords(bytes: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let len_bytes = &bytes[at..at + 8];
        let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
        let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
        assert_eq!(crc, masked_crc32c(len_bytes), "length CRC at {at}");
        let data = &bytes[at + 12..at + 12 + len];
        let crc = u32::from_le_bytes(bytes[at + 12 + len..at + 16 + len].try_into().unwrap());
        assert_eq!(crc, masked_crc32c(data), "data CRC at {at}");
        out.push(data.to_vec());
        at += 16 + len;
    }
    out
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn train_writes_a_complete_run_folder_and_eval_and_plot_read_it() {
    let d = scratch("folder");
    let run = d.join("run");
    // The ppo preset: 8 envs x 32 steps = 256 steps per update; 4096 steps = 16 updates.
    let o = rlforge(&[
        "train",
        "ppo",
        "CartPole-v1",
        "--steps",
        "4096",
        "--eval-every",
        "2048",
        "--eval-episodes",
        "3",
        "--checkpoint-every",
        "4",
        "--seed",
        "7",
        "--out",
        &s(&run),
    ]);
    assert_ok(&o);
    let out = stdout(&o);
    assert!(out.contains(&s(&run)) && out.contains("4096"), "{out}");
    // Not a terminal: one progress line per evaluation on stderr.
    let err = stderr(&o);
    assert!(
        err.contains("step 2048/4096") && err.contains("step 4096/4096"),
        "{err}"
    );

    for f in [
        "config.toml",
        "run.json",
        "metrics.csv",
        "eval.csv",
        "curve.png",
        "final.safetensors",
        "checkpoints/latest.safetensors",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    // config.toml is the resolved config: the preset plus the overrides.
    let config: toml::Table =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
    assert_eq!(config["total_timesteps"].as_integer(), Some(4096));
    assert_eq!(config["n_steps"].as_integer(), Some(32));
    assert_eq!(config["checkpoint_every"].as_integer(), Some(4));
    assert!(!config.contains_key("checkpoint_path"));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["status"], "completed");
    assert_eq!(info["algo"], "ppo");
    assert_eq!(info["env_id"], "CartPole-v1");
    assert_eq!(info["seed"], 7);
    assert_eq!(info["global_step"], 4096);
    assert_eq!(info["updates"], 16);
    assert_eq!(info["library_version"], env!("CARGO_PKG_VERSION"));
    assert!(
        info["command_line"][0]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a == "--eval-every")
    );

    let m = csv_rows(&run.join("metrics.csv"));
    assert_eq!(m.len(), 16);
    let header = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(header.starts_with(runlog::METRICS_HEADER));
    for (i, row) in m.iter().enumerate() {
        assert_eq!(row[0], (i + 1).to_string());
        assert_eq!(row[1], (256 * (i + 1)).to_string());
    }
    let e = csv_rows(&run.join("eval.csv"));
    assert_eq!(e.len(), 2);
    assert_eq!((e[0][0].as_str(), e[1][0].as_str()), ("2048", "4096"));
    assert_eq!(e[1][5], "3");
    assert_eq!(
        info["final_eval"]["mean"].as_f64().unwrap(),
        e[1][1].parse::<f64>().unwrap()
    );

    // The final policy, loaded and evaluated by the library on the run's eval seeds, gives
    // the eval.csv row; `rlforge eval` gives the library's evaluation on its seeds.
    let mut p = runlog::load_policy(&run.join("final.safetensors")).unwrap();
    let lib = evaluate(
        &mut p.policy,
        "CartPole-v1",
        3,
        true,
        runlog::eval_seed(7),
        Some(&p.normalizer),
    )
    .unwrap();
    assert_eq!(lib.mean, e[1][1].parse::<f64>().unwrap());
    let o = rlforge(&[
        "eval",
        &s(&run),
        "--episodes",
        "4",
        "--seed",
        "11",
        "--json",
    ]);
    assert_ok(&o);
    let j: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let lib = evaluate(
        &mut p.policy,
        "CartPole-v1",
        4,
        true,
        11,
        Some(&p.normalizer),
    )
    .unwrap();
    assert_eq!(j["mean"].as_f64().unwrap(), lib.mean);
    assert_eq!(j["episodes"], 4);
    let o = rlforge(&["eval", &s(&run), "--episodes", "2", "--stochastic"]);
    assert_ok(&o);
    assert!(stdout(&o).contains("stochastic"), "{}", stdout(&o));

    // TensorBoard: valid records, a file_version first, then one event per update plus
    // one per evaluation.
    let tb: Vec<_> = std::fs::read_dir(&run)
        .unwrap()
        .flatten()
        .filter(|f| {
            f.file_name()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        })
        .collect();
    assert_eq!(tb.len(), 1);
    let recs = tfrecords(&std::fs::read(tb[0].path()).unwrap());
    assert_eq!(recs.len(), 1 + 16 + 2);
    assert!(recs[0].windows(13).any(|w| w == b"brain.Event:2"));
    assert!(
        recs.iter()
            .any(|r| r.windows(16).any(|w| w == b"eval/mean_reward"))
    );

    // curve.png and `rlforge plot`.
    let png = std::fs::read(run.join("curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let chart = d.join("overlay.png");
    let o = rlforge(&["plot", &s(&run), &s(&run), "--out", &s(&chart)]);
    assert_ok(&o);
    let png = std::fs::read(&chart).unwrap();
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 900);
    // `render --policy <run>`: the trained policy drives the env into a GIF.
    let gif = d.join("policy.gif");
    let o = rlforge(&[
        "render",
        "CartPole-v1",
        "--policy",
        &s(&run),
        "--steps",
        "5",
        "--gif",
        &s(&gif),
    ]);
    assert_ok(&o);
    assert!(stdout(&o).contains("ppo policy from"), "{}", stdout(&o));
    assert_eq!(&std::fs::read(&gif).unwrap()[..6], b"GIF89a");
    let o = rlforge(&[
        "render",
        "Acrobot-v1",
        "--policy",
        &s(&run),
        "--gif",
        &s(&gif),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("trained on `CartPole-v1`"),
        "{}",
        stderr(&o)
    );
    // An existing run is never overwritten.
    let o = rlforge(&[
        "train",
        "ppo",
        "CartPole-v1",
        "--steps",
        "256",
        "--out",
        &s(&run),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("resume"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn resume_after_a_pause_is_bit_identical_to_an_uninterrupted_run() {
    let d = scratch("resume");
    let (a, b) = (d.join("a"), d.join("b"));
    let common = [
        "train",
        "ppo",
        "CartPole-v1",
        "--steps",
        "4096",
        "--checkpoint-every",
        "4",
        "--eval-every",
        "1024",
        "--eval-episodes",
        "2",
        "--seed",
        "3",
        "--quiet",
    ];
    let o = rlforge(&[&common[..], &["--out", &s(&a)]].concat());
    assert_ok(&o);
    let o = rlforge(
        &[
            &common[..],
            &["--out", &s(&b), "--stop-after-steps", "2000"],
        ]
        .concat(),
    );
    assert_ok(&o);
    assert!(stdout(&o).contains("paused at 2048"), "{}", stdout(&o));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["status"], "interrupted");
    assert!(!b.join("final.safetensors").exists());
    // Simulate a crash after the pause: a torn metrics tail is cut back on resume.
    use std::io::Write;
    std::fs::OpenOptions::new()
        .append(true)
        .open(b.join("metrics.csv"))
        .unwrap()
        .write_all(b"9,2304,0.1,1,20")
        .unwrap();
    let o = rlforge(&["resume", &s(&b), "--quiet"]);
    assert_ok(&o);
    let fa = std::fs::read(a.join("final.safetensors")).unwrap();
    let fb = std::fs::read(b.join("final.safetensors")).unwrap();
    assert!(fa == fb, "final.safetensors differ after resume");
    // The logs agree too, except wall-clock columns (wall_time_s, fps).
    let (ma, mb) = (
        csv_rows(&a.join("metrics.csv")),
        csv_rows(&b.join("metrics.csv")),
    );
    assert_eq!(ma.len(), 16);
    assert_eq!(ma.len(), mb.len());
    for (ra, rb) in ma.iter().zip(&mb) {
        assert_eq!(ra[..2], rb[..2]);
        assert_eq!(ra[3..14], rb[3..14]);
    }
    let (ea, eb) = (csv_rows(&a.join("eval.csv")), csv_rows(&b.join("eval.csv")));
    assert_eq!(ea.len(), 4);
    for (ra, rb) in ea.iter().zip(&eb) {
        assert_eq!(ra[..6], rb[..6]);
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["status"], "completed");
    assert_eq!(info["command_line"].as_array().unwrap().len(), 2);
    // Resume to a new, larger total.
    let o = rlforge(&["resume", &s(&a), "--steps", "5120", "--quiet"]);
    assert_ok(&o);
    assert_eq!(csv_rows(&a.join("metrics.csv")).len(), 20);
    let _ = std::fs::remove_dir_all(&d);
}

/// Asserts exit code 2, no panic, stderr mentioning every needle, and no run folder.
#[track_caller]
fn assert_rejected(args: &[&str], needles: &[&str]) {
    let d = scratch("bad");
    let out = d.join("run");
    let mut full: Vec<&str> = args.to_vec();
    let out_s = s(&out);
    full.extend(["--out", &out_s]);
    let o = rlforge(&full);
    let err = stderr(&o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{args:?}\nstdout: {}\nstderr: {err}",
        stdout(&o)
    );
    assert!(!err.contains("panicked"), "panic for {args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr for {args:?} lacks {n:?}:\n{err}");
    }
    assert!(!out.join("run.json").exists(), "{args:?} created a run");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_configs_are_rejected_before_any_step() {
    fn with<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        [&["train", "ppo", "CartPole-v1"][..], extra].concat()
    }
    assert_rejected(&with(&["--set", "learning_rat=1e-3"]), &["learning_rat"]);
    assert_rejected(&with(&["--set", "learning_rate=0"]), &["learning_rate = 0"]);
    assert_rejected(
        &with(&["--set", "learning_rate=-3e-4"]),
        &["learning_rate = -0.0003"],
    );
    assert_rejected(&with(&["--set", "gamma=1.5"]), &["gamma = 1.5"]);
    assert_rejected(&with(&["--set", "gamma=-0.1"]), &["gamma = -0.1"]);
    // The preset's batch is 8 x 32 = 256.
    assert_rejected(
        &with(&["--set", "num_minibatches=512"]),
        &["num_minibatches = 512", "256"],
    );
    assert_rejected(
        &with(&["--set", "num_minibatches=256"]),
        &["num_minibatches = 256", "normalize_advantage"],
    );
    assert_rejected(&with(&["--set", "gamma=high"]), &["gamma", "high"]);
    assert_rejected(
        &with(&["--set", "policy.hidden=[64, 0]"]),
        &["policy.hidden", "[64, 0]"],
    );
    assert_rejected(
        &with(&["--set", "learning_rate"]),
        &["learning_rate", "KEY=VALUE"],
    );
    assert_rejected(&with(&["--envs", "0"]), &["num_envs = 0"]);
    assert_rejected(&with(&["--steps", "10"]), &["total_timesteps = 10"]);
    assert_rejected(&with(&["--checkpoint-every", "0"]), &["--checkpoint-every"]);
    assert_rejected(&["train", "ddpg", "CartPole-v1"], &["ddpg", "ppo", "a2c"]);
    assert_rejected(&["train", "ppo", "CartPol-v1"], &["CartPol-v1"]);
    assert_rejected(
        &["train", "a2c", "CartPole-v1", "--set", "rms_prop_alpha=2"],
        &["rms_prop_alpha = 2"],
    );

    let d = scratch("files");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "gamma = 0.9\ngama = 0.9\n").unwrap();
    assert_rejected(
        &with(&["--config", &s(&bad)]),
        &["gama", "line 2", "bad.toml"],
    );
    let other = d.join("other.toml");
    std::fs::write(&other, "env_id = \"Acrobot-v1\"\n").unwrap();
    assert_rejected(
        &with(&["--config", &s(&other)]),
        &["Acrobot-v1", "CartPole-v1"],
    );
    let o = rlforge(&["eval", &s(&d.join("nope"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("run.json"), "{}", stderr(&o));
    let o = rlforge(&["resume", &s(&d.join("nope"))]);
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn presets_are_listed_and_show_the_zoo_settings() {
    let o = rlforge(&["presets"]);
    assert_ok(&o);
    let out = stdout(&o);
    assert!(
        out.contains("ppo") && out.contains("a2c") && out.contains("CartPole-v1"),
        "{out}"
    );
    let o = rlforge(&["presets", "--show", "ppo", "CartPole-v1"]);
    assert_ok(&o);
    let text = stdout(&o);
    let shown: rlforge_agents::ppo::PpoConfig = toml::from_str(&text).unwrap();
    assert_eq!(shown, rlforge_agents::ppo::PpoConfig::zoo_cartpole());
    // One vocabulary: the new key names, none of the old ones.
    let keys: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_once(" = ").map(|(k, _)| k.trim()))
        .collect();
    for new in ["n_steps", "n_epochs", "normalize_advantage", "clip_range"] {
        assert!(keys.contains(&new), "{new} missing: {text}");
    }
    for old in ["num_steps", "update_epochs", "norm_adv", "clip_coef"] {
        assert!(!keys.contains(&old), "{old} shown: {text}");
    }
    // The old names still work on the command line.
    let run = scratch("old-names");
    let o = rlforge(&[
        "train",
        "ppo",
        "CartPole-v1",
        "--steps",
        "512",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "-q",
        "--set",
        "num_steps=16",
        "--set",
        "norm_adv=false",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let saved: rlforge_agents::ppo::PpoConfig =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
    assert_eq!((saved.n_steps, saved.normalize_advantage), (16, false));
    let o = rlforge(&["presets", "--show", "a2c", "Acrobot-v1"]);
    assert_ok(&o);
    let shown: rlforge_agents::a2c::A2cConfig = toml::from_str(&stdout(&o)).unwrap();
    assert_eq!(shown.env_id, "Acrobot-v1");
    assert_eq!(
        shown.n_steps,
        rlforge_agents::a2c::A2cConfig::default().n_steps
    );
}

/// The actor-critic preset is the measured batch form (the ignored 5-seed test's
/// `ActorCriticConfig::default()`); `--set mode=online` switches to the online form's own
/// settings (`ActorCriticConfig::online()`: 1 env, an update per step, actor lr 1e-4, no
/// clipping) instead of stepping online with the batch form's 8 envs and learning rates,
/// and `--envs` still gives the online form several envs. The written config survives the
/// round trip (no clipping stays none), and the runs complete.
#[test]
fn actor_critic_preset_is_batch_and_mode_online_switches_to_the_online_settings() {
    use rlforge_agents::actor_critic::{ActorCriticConfig, Mode};
    let o = rlforge(&["presets"]);
    assert_ok(&o);
    assert!(stdout(&o).contains("actor_critic"), "{}", stdout(&o));
    let o = rlforge(&["presets", "--show", "actor_critic", "CartPole-v1"]);
    assert_ok(&o);
    let shown: ActorCriticConfig = toml::from_str(&stdout(&o)).unwrap();
    assert_eq!(shown, ActorCriticConfig::default());

    let d = scratch("ac-online");
    let online = ActorCriticConfig::online();
    for (extra, envs) in [(&[][..], 1usize), (&["--envs", "2"][..], 2)] {
        let run = d.join(format!("run{envs}"));
        let mut args = vec![
            "train",
            "actor_critic",
            "CartPole-v1",
            "--set",
            "mode=online",
            "--steps",
            "1000",
            "--eval-every",
            "0",
            "--eval-episodes",
            "1",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let run_s = s(&run);
        args.extend(["--out", &run_s]);
        let o = rlforge(&args);
        assert_ok(&o);
        let text = std::fs::read_to_string(run.join("config.toml")).unwrap();
        let c: ActorCriticConfig = toml::from_str(&text).unwrap();
        assert_eq!(c.mode, Mode::Online, "{text}");
        assert_eq!(c.num_envs, envs, "{text}");
        assert_eq!(
            (c.n_steps, c.learning_rate, c.critic_learning_rate),
            (
                online.n_steps,
                online.learning_rate,
                online.critic_learning_rate
            ),
            "{text}"
        );
        assert_eq!((c.critic_steps, c.max_grad_norm), (1, None), "{text}");
        assert_eq!(c.total_timesteps, 1000);
        let info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
        assert_eq!(info["status"], "completed");
        assert_eq!(info["global_step"], 1000);
        assert_eq!(info["updates"], (1000 / (500 * envs)) as u64);
    }
    // Paused and resumed from its config.toml, the online run (no gradient clipping) ends
    // bit-identical to an uninterrupted one: "no clipping" survives the file.
    let (a, b) = (d.join("a"), d.join("b"));
    let common = [
        "train",
        "actor_critic",
        "CartPole-v1",
        "--set",
        "mode=online",
        "--steps",
        "4000",
        "--checkpoint-every",
        "2",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--seed",
        "4",
        "--quiet",
    ];
    assert_ok(&rlforge(&[&common[..], &["--out", &s(&a)]].concat()));
    let o = rlforge(
        &[
            &common[..],
            &["--out", &s(&b), "--stop-after-steps", "2000"],
        ]
        .concat(),
    );
    assert_ok(&o);
    assert!(stdout(&o).contains("paused at 2000"), "{}", stdout(&o));
    assert_ok(&rlforge(&["resume", &s(&b), "--quiet"]));
    let fa = std::fs::read(a.join("final.safetensors")).unwrap();
    let fb = std::fs::read(b.join("final.safetensors")).unwrap();
    assert!(fa == fb, "final.safetensors differ after resume");
    let _ = std::fs::remove_dir_all(&d);
}

/// A run folder written before the config vocabulary changed (by the binary of commit
/// 3103060: `num_steps`, `update_epochs`, `norm_adv`, `clip_coef` in `config.toml` and in the
/// checkpoint) resumes in today's binary to pinned final weights
/// (`tests/data/old-run-ppo-resumed-final.safetensors`, written by `rlforge resume
/// <run> --steps 4096`). Until the envs switched to Gymnasium's NumPy streams those were
/// the old binary's own weights; the resume resets its envs with boundary seeds, so since
/// then they are the weights of the binary of that switch (re-recorded there, same command).
#[test]
fn an_old_run_folder_resumes_to_the_old_binarys_weights() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let run = scratch("old-run");
    std::fs::create_dir_all(run.join("checkpoints")).unwrap();
    for f in [
        "config.toml",
        "run.json",
        "metrics.csv",
        "eval.csv",
        "final.safetensors",
        "checkpoints/latest.safetensors",
    ] {
        std::fs::copy(data.join("old-run-ppo").join(f), run.join(f)).unwrap();
    }
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        config.contains("norm_adv") && config.contains("num_steps"),
        "{config}"
    );
    let o = rlforge(&["resume", &s(&run), "--steps", "4096", "-q"]);
    assert_ok(&o);
    let got = runlog::load_policy(&run.join("final.safetensors")).unwrap();
    let want = runlog::load_policy(&data.join("old-run-ppo-resumed-final.safetensors")).unwrap();
    use rlforge_nn::Parameters;
    assert_eq!(got.policy.net().params(), want.policy.net().params());
    assert_eq!(got.global_step, 4096);
}

/// README's main job, `rlforge train ppo CartPole-v1` (rl-zoo's preset, 100k steps), leaves
/// a solved agent: for seeds 0, 1 and 2 the run folder's policy evaluates at >= 475 (the
/// registry's threshold) over 20 deterministic episodes, and at 500 for seed 0, the seed
/// of README's command.
#[test]
fn readme_main_job_solves_cartpole_for_several_seeds() {
    let d = scratch("main-job");
    for seed in ["0", "1", "2"] {
        let run = d.join(format!("s{seed}"));
        let o = rlforge(&[
            "train",
            "ppo",
            "CartPole-v1",
            "--seed",
            seed,
            "--out",
            &s(&run),
            "--quiet",
        ]);
        assert_ok(&o);
        let o = rlforge(&["eval", &s(&run), "--episodes", "20", "--json"]);
        assert_ok(&o);
        let j: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        let mean = j["mean"].as_f64().unwrap();
        eprintln!("seed {seed}: eval mean {mean} over 20 episodes");
        assert!(mean >= 475.0, "seed {seed}: eval mean {mean} < 475");
        if seed == "0" {
            assert_eq!(mean, 500.0, "README's command (seed 0)");
        }
    }
}

/// `resume` of a multi-worker A3C run says that it is not bit-identical to an uninterrupted
/// run (even with --quiet); a one-worker run, which is, gets no such note.
#[test]
fn resume_of_multi_worker_a3c_says_it_is_not_bit_identical() {
    let d = scratch("a3c-resume");
    for workers in ["2", "1"] {
        let run = d.join(format!("w{workers}"));
        let set = format!("workers={workers}");
        let o = rlforge(&[
            "train",
            "a3c",
            "CartPole-v1",
            "--steps",
            "2000",
            "--set",
            &set,
            "--checkpoint-every",
            "1",
            "--stop-after-steps",
            "1000",
            "--eval-every",
            "0",
            "--out",
            &s(&run),
            "--quiet",
        ]);
        assert_ok(&o);
        let o = rlforge(&["resume", &s(&run), "--quiet"]);
        assert_ok(&o);
        let note = stderr(&o).contains("not bit-identical");
        assert_eq!(note, workers == "2", "workers {workers}: {}", stderr(&o));
    }
}

/// A NaN injected at an internal site (`--inject-fault SITE@UPDATE`, a hidden test hook)
/// ends `rlforge train` with exit code 2 and a message naming the site and the update; no
/// checkpoint of that update is written, and `rlforge resume` from the last good one ends
/// with exactly the weights of a run that had no fault. For every algorithm, at a site
/// the run reaches at its 6th update (a boundary every 4 updates: the latest file is the
/// 4th).
#[test]
fn a_nan_fault_exits_2_and_the_last_good_checkpoint_resumes_to_the_faultless_run() {
    let d = scratch("fault");
    let cases = [
        ("ppo", "advantage", "advantage"),
        ("a2c", "loss", "loss"),
        ("a3c", "parameters", "parameters"),
        ("actor_critic", "gradient", "gradient norm"),
        ("reinforce", "optimizer state", "optimizer state"),
    ];
    for (algo, site, what) in cases {
        let (a, b) = (d.join(format!("{algo}-a")), d.join(format!("{algo}-b")));
        let mut common = vec![
            "train",
            algo,
            "CartPole-v1",
            "--steps",
            "8000",
            "--checkpoint-every",
            "4",
            "--eval-every",
            "0",
            "--eval-episodes",
            "2",
            "--seed",
            "2",
            "--quiet",
        ];
        if algo == "a3c" {
            common.extend(["--set", "workers=1"]);
        }
        assert_ok(&rlforge(&[&common[..], &["--out", &s(&a)]].concat()));
        let fault = format!("{site}@6");
        let o = rlforge(&[&common[..], &["--out", &s(&b), "--inject-fault", &fault]].concat());
        assert_eq!(o.status.code(), Some(2), "{algo}: {}", stderr(&o));
        let msg = format!("training diverged at update 6: {what} is NaN");
        assert!(stderr(&o).contains(&msg), "{algo}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
        assert!(!b.join("final.safetensors").exists());
        let latest = b.join("checkpoints").join("latest.safetensors");
        let ck = rlforge_agents::checkpoint::load::<serde_json::Value>(&latest).unwrap();
        assert_eq!(ck.state.update, 4, "{algo}");
        let info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
        assert_eq!(info["status"], "failed", "{algo}");
        assert_ok(&rlforge(&["resume", &s(&b), "--quiet"]));
        let fa = std::fs::read(a.join("final.safetensors")).unwrap();
        let fb = std::fs::read(b.join("final.safetensors")).unwrap();
        assert!(
            fa == fb,
            "{algo}: final.safetensors differ after the resume"
        );
    }
    // A site the hook does not know is refused by the argument parser.
    let o = rlforge(&["train", "ppo", "CartPole-v1", "--inject-fault", "weights@3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("expected one of value target"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&d);
}
