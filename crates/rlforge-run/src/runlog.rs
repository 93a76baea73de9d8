//! The run folder of a training run, and the [`RunLogger`] callback that fills it:
//!
//! | file | what | written |
//! |---|---|---|
//! | `config.toml` | the resolved config (without `checkpoint_path`, which the folder decides) | atomically, at the start |
//! | `run.json` | [`RunInfo`]: algorithm, env, seed, library version, command line, status, final eval | atomically, at start, end and on failure |
//! | `checkpoints/latest.safetensors` | the whole training state at the last checkpoint boundary | atomically, by the training loop |
//! | `final.safetensors` | the final policy and normaliser ([`save_policy`]) | atomically, at the end |
//! | `metrics.csv` | one row per update ([`METRICS_HEADER`]) | appended, one `write` per update |
//! | `eval.csv` | one row per periodic evaluation ([`EVAL_HEADER`]) | appended, one `write` per evaluation |
//! | `events.out.tfevents.<t>.rlforge` | the same scalars for TensorBoard | appended, one `write` per update |
//! | `curve.png` | eval mean (min-max band) and episode return against env steps | atomically, at every evaluation |
//!
//! # Crash safety of the logs
//! The CSV and event files are append-only: each update's rows reach the OS in a single
//! `write` of whole lines (or whole TFRecords) before the next update starts, so a killed
//! process loses at most the update in progress and never leaves a torn row for a reader
//! of the finished update; the files are fsynced at every checkpoint boundary and on
//! close. (Rewriting them atomically after every update would cost O(updates²) bytes and
//! an fsync per update, which is most of a CartPole run's time.) Everything else is
//! written with [`rlforge_core::fs::write_atomic`].
//!
//! # Resume
//! [`RunLogger::resume`] cuts `metrics.csv` and `eval.csv` back to the checkpoint's update
//! (rewriting them atomically), so a resumed run's logs equal an uninterrupted run's but
//! for wall-clock columns; TensorBoard gets a new event file in the same folder (its
//! reader merges the files of a folder).

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use rlforge_core::{Rng, Space};
use rlforge_envs::registry::{MakeOptions, make};
use rlforge_nn::io::{load_safetensors_bytes, to_safetensors_bytes, verify};

use crate::plot::{LineChart, PALETTE, Series};
use crate::tensorboard::EventWriter;
use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::checkpoint::{self, FORMAT_VERSION};
use rlforge_agents::error::{AgentsError, Result, invalid};
use rlforge_agents::eval::{EvalResult, evaluate};
use rlforge_agents::policy::{Policy, PolicyConfig};
use rlforge_agents::rollout::Normalizer;
use rlforge_agents::train::{AgentView, Callback, Control, TrainResult, UpdateMetrics};

/// The resolved config.
pub const CONFIG_FILE: &str = "config.toml";
/// The run's [`RunInfo`].
pub const RUN_FILE: &str = "run.json";
/// Per-update metrics.
pub const METRICS_FILE: &str = "metrics.csv";
/// Periodic evaluations.
pub const EVAL_FILE: &str = "eval.csv";
/// The learning curve.
pub const CURVE_FILE: &str = "curve.png";
/// The final policy.
pub const FINAL_FILE: &str = "final.safetensors";
/// The latest checkpoint, relative to the run folder.
pub const LATEST_CHECKPOINT: &str = "checkpoints/latest.safetensors";
/// The `format` of `run.json`.
pub const RUN_FORMAT: &str = "rlforge-run/1";
/// The metadata key of a policy file's JSON [`PolicyMeta`].
pub const POLICY_KEY: &str = "rlforge.policy";
/// Columns of `metrics.csv`.
pub const METRICS_HEADER: &str = "update,global_step,wall_time_s,episodes,episode_return_mean,episode_length_mean,policy_loss,value_loss,entropy,approx_kl,clip_fraction,explained_variance,learning_rate,grad_norm,fps";
/// Columns of `eval.csv`.
pub const EVAL_HEADER: &str = "global_step,mean,std,min,max,episodes,wall_time_s";

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AgentsError + '_ {
    move |source| AgentsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    rlforge_core::fs::write_atomic(path, bytes).map_err(io_err(path))
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(io_err(path))
}

// ---------------------------------------------------------------------------------------
// Time stamps
// ---------------------------------------------------------------------------------------

/// Seconds since the Unix epoch, now.
pub fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The UTC civil date and time `(year, month, day, hour, minute, second)` of `unix_secs`
/// (Howard Hinnant's `civil_from_days`, proleptic Gregorian).
pub fn utc_civil(unix_secs: i64) -> (i64, u32, u32, u32, u32, u32) {
    let days = unix_secs.div_euclid(86_400);
    let secs = unix_secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y,
        m,
        d,
        (secs / 3600) as u32,
        (secs % 3600 / 60) as u32,
        (secs % 60) as u32,
    )
}

/// ISO 8601 UTC, e.g. `2026-12-13T09:33:56Z`.
pub fn utc_iso(unix_secs: f64) -> String {
    let (y, mo, d, h, mi, s) = utc_civil(unix_secs.floor() as i64);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
}

/// A compact UTC stamp for folder names, e.g. `20261213-093356`.
pub fn utc_compact(unix_secs: f64) -> String {
    let (y, mo, d, h, mi, s) = utc_civil(unix_secs.floor() as i64);
    format!("{y:04}{mo:02}{d:02}-{h:02}{mi:02}{s:02}")
}

/// `root/<algo>-<env>-s<seed>-<UTC stamp>`, with `-2`, `-3`, ... appended if that exists.
pub fn default_run_dir(
    root: &Path,
    algo: Algo,
    env_id: &str,
    seed: u64,
    unix_secs: f64,
) -> PathBuf {
    let base = format!(
        "{}-{env_id}-s{seed}-{}",
        algo.name(),
        utc_compact(unix_secs)
    );
    let mut p = root.join(&base);
    let mut k = 2;
    while p.exists() {
        p = root.join(format!("{base}-{k}"));
        k += 1;
    }
    p
}

// ---------------------------------------------------------------------------------------
// run.json
// ---------------------------------------------------------------------------------------

/// Where a run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Training (or killed while training: resume from the latest checkpoint).
    Running,
    /// Ran its whole budget.
    Completed,
    /// Stopped at the first evaluation reaching the env's reward threshold.
    Solved,
    /// Paused at a checkpoint boundary (resume to continue).
    Interrupted,
    /// Stopped by an error (see `error`).
    Failed,
}

/// An evaluation's summary, as in `eval.csv` and `run.json`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Env steps of training when it ran.
    pub global_step: u64,
    /// Mean return.
    pub mean: f64,
    /// Population std of the returns.
    pub std: f64,
    /// Lowest return.
    pub min: f64,
    /// Highest return.
    pub max: f64,
    /// Number of episodes.
    pub episodes: usize,
    /// Wall time of training when it ran (seconds since the run started).
    pub wall_time_s: f64,
}

impl EvalSummary {
    /// The summary of `r` at `global_step`.
    pub fn of(r: &EvalResult, global_step: u64, wall_time_s: f64) -> Self {
        let min = r.returns.iter().copied().fold(f64::INFINITY, f64::min);
        let max = r.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Self {
            global_step,
            mean: r.mean,
            std: r.std,
            min,
            max,
            episodes: r.returns.len(),
            wall_time_s,
        }
    }
}

/// The contents of `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// [`RUN_FORMAT`].
    pub format: String,
    /// Algorithm name.
    pub algo: String,
    /// Env id.
    pub env_id: String,
    /// Training seed.
    pub seed: u64,
    /// `rlforge-agents` version.
    pub library_version: String,
    /// The command line of the run (and of each resume, appended).
    pub command_line: Vec<Vec<String>>,
    /// Status.
    pub status: RunStatus,
    /// The periodic evaluation settings (reused on resume).
    pub eval: EvalSettings,
    /// Start time, ISO 8601 UTC.
    pub started_utc: String,
    /// End time, if ended.
    pub finished_utc: Option<String>,
    /// Env steps done.
    pub global_step: u64,
    /// Updates done.
    pub updates: u64,
    /// Training wall time in seconds (summed over resumes).
    pub wall_time_s: f64,
    /// Env steps per second of training wall time.
    pub steps_per_second: f64,
    /// The final evaluation.
    pub final_eval: Option<EvalSummary>,
    /// First periodic evaluation reaching the env's reward threshold, if any.
    pub solved_at: Option<EvalSummary>,
    /// The error that stopped the run.
    pub error: Option<String>,
}

impl RunInfo {
    /// A new run's info (status `running`).
    pub fn new(
        algo: Algo,
        env_id: &str,
        seed: u64,
        eval: EvalSettings,
        command_line: Vec<String>,
    ) -> Self {
        Self {
            format: RUN_FORMAT.into(),
            algo: algo.name().into(),
            env_id: env_id.into(),
            seed,
            library_version: env!("CARGO_PKG_VERSION").into(),
            command_line: vec![command_line],
            status: RunStatus::Running,
            eval,
            started_utc: utc_iso(unix_now()),
            finished_utc: None,
            global_step: 0,
            updates: 0,
            wall_time_s: 0.0,
            steps_per_second: 0.0,
            final_eval: None,
            solved_at: None,
            error: None,
        }
    }
}

// ---------------------------------------------------------------------------------------
// The folder
// ---------------------------------------------------------------------------------------

/// A run folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Creates the folder (and `checkpoints/`); an existing run (a `run.json`) is an error.
    pub fn create(root: &Path) -> Result<Self> {
        if root.join(RUN_FILE).exists() {
            return Err(invalid(
                "--out",
                root.display(),
                "a folder without a run in it (resume an existing run with `rlforge resume`)",
            ));
        }
        let ck = root.join("checkpoints");
        std::fs::create_dir_all(&ck).map_err(io_err(&ck))?;
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// Opens an existing run folder (one with a `run.json`).
    pub fn open(root: &Path) -> Result<Self> {
        let f = root.join(RUN_FILE);
        if !f.is_file() {
            return Err(AgentsError::Io {
                path: f,
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "not a run folder (no run.json)",
                ),
            });
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// `<run>/<name>`.
    pub fn file(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }

    /// Writes `config.toml` (with `checkpoint_path` left out).
    pub fn write_config(&self, config: &AlgoConfig) -> Result<()> {
        let mut c = config.clone();
        c.set_checkpoint(c.checkpoint_every(), None);
        let text = format!(
            "# Resolved {} config of this run (`rlforge train`); checkpoint_path is the run's\n# checkpoints/latest.safetensors.\n{}",
            c.algo(),
            c.to_toml()?
        );
        write_atomic(&self.file(CONFIG_FILE), text.as_bytes())
    }

    /// Reads `config.toml` as a config of `algo`, with `checkpoint_path` set to this
    /// folder's latest checkpoint.
    pub fn read_config(&self, algo: Algo) -> Result<AlgoConfig> {
        let mut c = algo.config_from_toml(&read_text(&self.file(CONFIG_FILE))?)?;
        c.set_checkpoint(c.checkpoint_every(), Some(self.file(LATEST_CHECKPOINT)));
        Ok(c)
    }

    /// Writes `run.json`.
    pub fn write_info(&self, info: &RunInfo) -> Result<()> {
        let mut s = serde_json::to_string_pretty(info).map_err(|e| AgentsError::Io {
            path: self.file(RUN_FILE),
            source: std::io::Error::other(e),
        })?;
        s.push('\n');
        write_atomic(&self.file(RUN_FILE), s.as_bytes())
    }

    /// Reads `run.json`.
    pub fn read_info(&self) -> Result<RunInfo> {
        let path = self.file(RUN_FILE);
        serde_json::from_str(&read_text(&path)?).map_err(|e| AgentsError::Io {
            path,
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        })
    }

    /// The policy to evaluate or render: `final.safetensors`, else the latest checkpoint.
    pub fn policy_file(&self) -> Result<PathBuf> {
        [FINAL_FILE, LATEST_CHECKPOINT]
            .iter()
            .map(|f| self.file(f))
            .find(|p| p.is_file())
            .ok_or_else(|| AgentsError::Io {
                path: self.file(FINAL_FILE),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "the run has neither final.safetensors nor checkpoints/latest.safetensors",
                ),
            })
    }

    /// Reads `eval.csv`'s rows.
    pub fn read_evals(&self) -> Result<Vec<EvalSummary>> {
        let text = read_text(&self.file(EVAL_FILE))?;
        Ok(text.lines().skip(1).filter_map(parse_eval_row).collect())
    }
}

// ---------------------------------------------------------------------------------------
// Policy files
// ---------------------------------------------------------------------------------------

/// What a policy file records besides the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// [`FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// `rlforge-agents` version of the writer.
    pub library_version: String,
    /// Algorithm that trained it.
    pub algorithm: String,
    /// Env id.
    pub env_id: String,
    /// Observation space, formatted.
    pub observation_space: String,
    /// Action space, formatted.
    pub action_space: String,
    /// [`Policy::describe`].
    pub network: String,
    /// Network shape.
    pub policy: PolicyConfig,
    /// Observation normalisation (frozen).
    pub normalizer: Normalizer,
    /// Training seed.
    pub seed: u64,
    /// Env steps of training.
    pub global_step: u64,
    /// Updates of training.
    pub updates: u64,
}

/// Writes `policy` and `meta` as safetensors (one metadata key, so the bytes are a pure
/// function of the contents: two identical runs give identical files), atomically.
pub fn save_policy(path: &Path, policy: &Policy, meta: &PolicyMeta) -> Result<()> {
    let json = serde_json::to_string(meta).map_err(|e| AgentsError::CheckpointFormat {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let bytes = to_safetensors_bytes(
        policy.net(),
        Some(HashMap::from([(POLICY_KEY.to_owned(), json)])),
    )?;
    write_atomic(path, &bytes)
}

/// A loaded policy with what it needs to act.
#[derive(Clone, Debug)]
pub struct LoadedPolicy {
    /// The network.
    pub policy: Policy,
    /// Observation normalisation.
    pub normalizer: Normalizer,
    /// Env id it was trained on.
    pub env_id: String,
    /// Algorithm.
    pub algorithm: String,
    /// Env steps of training.
    pub global_step: u64,
    /// Training seed.
    pub seed: u64,
    /// Updates of training.
    pub updates: u64,
    /// For a training checkpoint: its config (JSON) and the file's bytes, to continue from.
    pub training: Option<Training>,
}

/// What a training checkpoint holds beyond a policy (see [`LoadedPolicy::training`]).
#[derive(Clone, Debug)]
pub struct Training {
    /// The config the checkpoint records (its state's `config`).
    pub config: serde_json::Value,
    /// The checkpoint file's bytes.
    pub bytes: Vec<u8>,
}

/// Loads a policy file ([`save_policy`]) or a training checkpoint (`checkpoint::save`):
/// the network is rebuilt from the recorded shape and the env's spaces, checked against the
/// recorded description, then filled with the weights.
pub fn load_policy(path: &Path) -> Result<LoadedPolicy> {
    load_policy_with(path, None)
}

/// [`load_policy`] for a policy trained on an env outside the registry (a Python env):
/// `spaces` (observation, action) replace the registry env's, and must equal the spaces
/// the file records.
pub fn load_policy_with(path: &Path, spaces: Option<(&Space, &Space)>) -> Result<LoadedPolicy> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let fmt = |message: String| AgentsError::CheckpointFormat {
        path: path.to_path_buf(),
        message,
    };
    // A policy file or a training checkpoint (their metadata keys before checksums).
    let legacy: &[&[&str]] = &[&[POLICY_KEY], &[rlforge_agents::checkpoint::STATE_KEY]];
    verify(&bytes, path, legacy).map_err(|e| match e {
        rlforge_nn::NnError::Format { message, .. } => fmt(message),
        other => other.into(),
    })?;
    let (_, meta) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| fmt(e.to_string()))?;
    let map = meta.metadata().clone().unwrap_or_default();
    let (env_id, algorithm, network, policy_cfg, normalizer, counts, recorded, config) =
        if let Some(json) = map.get(POLICY_KEY) {
            let m: PolicyMeta = serde_json::from_str(json).map_err(|e| fmt(e.to_string()))?;
            (
                m.env_id,
                m.algorithm,
                m.network,
                m.policy,
                m.normalizer,
                (m.global_step, m.seed, m.updates),
                (m.observation_space, m.action_space),
                None,
            )
        } else if map.contains_key(checkpoint::STATE_KEY) {
            let ck = checkpoint::load::<serde_json::Value>(path)?;
            let s = ck.state;
            let policy_cfg: PolicyConfig = match s.config.get("policy") {
                Some(v) => serde_json::from_value(v.clone()).map_err(|e| fmt(e.to_string()))?,
                None => PolicyConfig::default(),
            };
            (
                s.env_id,
                s.algorithm,
                s.network,
                policy_cfg,
                s.normalizer,
                (s.global_step, s.seed, s.update),
                (s.observation_space, s.action_space),
                Some(s.config),
            )
        } else {
            return Err(fmt(format!(
                "no {POLICY_KEY:?} or {:?} metadata (not an rlforge policy or checkpoint)",
                checkpoint::STATE_KEY
            )));
        };
    let registry_env;
    let (obs_space, act_space) = match spaces {
        Some((o, a)) => {
            for (field, given, found) in [
                ("observation_space", o.to_string(), &recorded.0),
                ("action_space", a.to_string(), &recorded.1),
            ] {
                if &given != found {
                    return Err(AgentsError::CheckpointMismatch {
                        path: path.to_path_buf(),
                        field,
                        expected: given,
                        found: found.clone(),
                    });
                }
            }
            (o, a)
        }
        None => {
            registry_env = make(&env_id, &MakeOptions::default())?;
            (
                registry_env.observation_space(),
                registry_env.action_space(),
            )
        }
    };
    // The initial weights are overwritten; any seed will do.
    let mut policy = Policy::new(
        obs_space,
        act_space,
        &policy_cfg,
        &mut Rng::seed_from_u64(0),
    )?;
    if policy.describe() != network {
        return Err(AgentsError::CheckpointMismatch {
            path: path.to_path_buf(),
            field: "network",
            expected: policy.describe(),
            found: network,
        });
    }
    load_safetensors_bytes(policy.net_mut(), &bytes, path)?;
    let (global_step, seed, updates) = counts;
    Ok(LoadedPolicy {
        policy,
        normalizer,
        env_id,
        algorithm,
        global_step,
        seed,
        updates,
        training: config.map(|config| Training { config, bytes }),
    })
}

// ---------------------------------------------------------------------------------------
// CSV logs
// ---------------------------------------------------------------------------------------

/// A CSV number: empty for NaN, shortest round-trip form otherwise.
fn cell(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

fn parse_cell(s: &str) -> f64 {
    s.trim().parse().unwrap_or(f64::NAN)
}

fn parse_eval_row(line: &str) -> Option<EvalSummary> {
    let f: Vec<&str> = line.split(',').collect();
    if f.len() < 7 {
        return None;
    }
    Some(EvalSummary {
        global_step: f[0].trim().parse().ok()?,
        mean: parse_cell(f[1]),
        std: parse_cell(f[2]),
        min: parse_cell(f[3]),
        max: parse_cell(f[4]),
        episodes: f[5].trim().parse().ok()?,
        wall_time_s: parse_cell(f[6]),
    })
}

/// The `metrics.csv` row of `m`.
pub fn metrics_row(m: &UpdateMetrics, wall_time_s: f64) -> String {
    let n = m.episode_returns.len();
    let mean = |xs: &[f64]| {
        if xs.is_empty() {
            f64::NAN
        } else {
            xs.iter().sum::<f64>() / xs.len() as f64
        }
    };
    let lens: Vec<f64> = m.episode_lengths.iter().map(|&l| l as f64).collect();
    format!(
        "{},{},{},{n},{},{},{},{},{},{},{},{},{},{},{}\n",
        m.update,
        m.global_step,
        format_args!("{wall_time_s:.4}"),
        cell(mean(&m.episode_returns)),
        cell(mean(&lens)),
        cell(m.policy_loss),
        cell(m.value_loss),
        cell(m.entropy),
        cell(m.approx_kl),
        cell(m.clip_fraction),
        cell(m.explained_variance),
        cell(m.learning_rate),
        cell(m.grad_norm),
        format_args!("{:.1}", m.fps),
    )
}

/// The `eval.csv` row of `e`.
pub fn eval_row(e: &EvalSummary) -> String {
    format!(
        "{},{},{},{},{},{},{:.4}\n",
        e.global_step,
        cell(e.mean),
        cell(e.std),
        cell(e.min),
        cell(e.max),
        e.episodes,
        e.wall_time_s
    )
}

/// An append-only CSV file (see the module docs for the crash-safety argument).
#[derive(Debug)]
struct CsvLog {
    file: File,
    path: PathBuf,
}

impl CsvLog {
    /// Writes `header` and `rows` atomically, then opens the file for appending.
    fn start(path: PathBuf, header: &str, rows: &[String]) -> Result<Self> {
        let mut text = format!("{header}\n");
        for r in rows {
            text.push_str(r);
        }
        write_atomic(&path, text.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io_err(&path))?;
        Ok(Self { file, path })
    }

    /// Appends whole lines in one `write`.
    fn append(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .map_err(io_err(&self.path))
    }

    fn sync(&self) -> Result<()> {
        self.file.sync_all().map_err(io_err(&self.path))
    }
}

// ---------------------------------------------------------------------------------------
// The logging callback
// ---------------------------------------------------------------------------------------

/// Periodic evaluation settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSettings {
    /// Evaluate every this many env steps (at the first update reaching each multiple;
    /// 0: never).
    pub every: u64,
    /// Episodes per evaluation.
    pub episodes: usize,
    /// Episode `k` of every evaluation is reset with seed `seed + k`.
    pub seed: u64,
    /// Stop training at the first evaluation with a mean of at least this.
    pub stop_at: Option<f64>,
}

impl EvalSettings {
    /// Every 10k env steps, 20 episodes, seeds from [`eval_seed`]`(train_seed)`, no stop.
    pub fn default_for(train_seed: u64) -> Self {
        Self {
            every: 10_000,
            episodes: 20,
            seed: eval_seed(train_seed),
            stop_at: None,
        }
    }
}

/// The first reset seed of the evaluation episodes of a run with `train_seed`: derived
/// from it (SplitMix64) so evaluation episodes differ from training ones, and fixed over
/// the run so every evaluation sees the same episodes.
pub fn eval_seed(train_seed: u64) -> u64 {
    rlforge_core::rng::splitmix64(train_seed ^ 0x6576_616c_5f73_6565)
}

/// What the progress hook is told after every update.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Updates done.
    pub update: u64,
    /// Env steps done.
    pub global_step: u64,
    /// The run's total env steps.
    pub total_timesteps: u64,
    /// Mean return of the last 100 finished training episodes (NaN before the first).
    pub recent_return: f64,
    /// Env steps per second of this session.
    pub fps: f64,
    /// The evaluation run after this update, if one ran.
    pub eval: Option<EvalSummary>,
}

/// The progress hook of a [`RunLogger`].
pub type ProgressHook<'a> = Box<dyn FnMut(&Progress) + 'a>;

/// A [`Callback`] writing the run folder's logs: `metrics.csv` and TensorBoard scalars
/// every update, a deterministic evaluation on a separate env every
/// [`EvalSettings::every`] env steps (to `eval.csv`, TensorBoard and `curve.png`), an
/// optional early stop when solved or at a pause step, and a progress hook.
/// The first I/O or evaluation error ends training with that error.
pub struct RunLogger<'a> {
    dir: RunDir,
    env_id: String,
    title: String,
    total_timesteps: u64,
    checkpoint_every: u64,
    eval: EvalSettings,
    last_eval_block: u64,
    metrics: CsvLog,
    evals: CsvLog,
    tb: EventWriter,
    session_start: Instant,
    session_first_step: u64,
    wall_offset: f64,
    recent: VecDeque<f64>,
    update_points: Vec<(f64, f64)>,
    eval_points: Vec<EvalSummary>,
    last_metrics: Option<UpdateMetrics>,
    progress: Option<ProgressHook<'a>>,
    pause_at: Option<u64>,
    paused: bool,
    solved_at: Option<EvalSummary>,
}

impl std::fmt::Debug for RunLogger<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunLogger")
            .field("dir", &self.dir)
            .field("env_id", &self.env_id)
            .field("eval", &self.eval)
            .finish_non_exhaustive()
    }
}

impl<'a> RunLogger<'a> {
    /// A logger for a fresh run of `config` in `dir` (creates the logs).
    pub fn new(dir: &RunDir, config: &AlgoConfig, eval: EvalSettings) -> Result<Self> {
        Self::start(dir, config, eval, 0, 0)
    }

    /// A logger continuing `dir` from a checkpoint at (`update`, `global_step`): the logs
    /// are cut back to that point.
    pub fn resume(
        dir: &RunDir,
        config: &AlgoConfig,
        eval: EvalSettings,
        update: u64,
        global_step: u64,
    ) -> Result<Self> {
        Self::start(dir, config, eval, update, global_step)
    }

    fn start(
        dir: &RunDir,
        config: &AlgoConfig,
        eval: EvalSettings,
        update: u64,
        global_step: u64,
    ) -> Result<Self> {
        let (mut kept_metrics, mut kept_evals) = (Vec::new(), Vec::new());
        // The window of recent episode returns restarts empty after a resume (the CSV
        // keeps only per-update means); it only feeds the progress display and TensorBoard.
        let (mut update_points, mut eval_points, recent) =
            (Vec::new(), Vec::new(), VecDeque::new());
        let mut wall_offset = 0.0;
        if update > 0 {
            let path = dir.file(METRICS_FILE);
            if let Ok(text) = std::fs::read_to_string(&path) {
                for line in text.lines().skip(1) {
                    let f: Vec<&str> = line.split(',').collect();
                    let Some(u) = f.first().and_then(|u| u.parse::<u64>().ok()) else {
                        continue;
                    };
                    if u > update || f.len() < 5 {
                        continue;
                    }
                    wall_offset = parse_cell(f[2]);
                    let ret = parse_cell(f[4]);
                    let step = parse_cell(f[1]);
                    if ret.is_finite() {
                        update_points.push((step, ret));
                    }
                    kept_metrics.push(format!("{line}\n"));
                }
            }
            if let Ok(rows) = dir.read_evals() {
                for e in rows.into_iter().filter(|e| e.global_step <= global_step) {
                    kept_evals.push(eval_row(&e));
                    eval_points.push(e);
                }
            }
        }
        let metrics = CsvLog::start(dir.file(METRICS_FILE), METRICS_HEADER, &kept_metrics)?;
        let evals = CsvLog::start(dir.file(EVAL_FILE), EVAL_HEADER, &kept_evals)?;
        let tb = EventWriter::create(dir.path(), unix_now()).or_else(|_| {
            // Two sessions within one second: step the stamp on.
            EventWriter::create(dir.path(), unix_now() + 1.0)
        })?;
        let solved_at = eval
            .stop_at
            .and_then(|t| eval_points.iter().find(|e| e.mean >= t).copied());
        Ok(Self {
            dir: dir.clone(),
            env_id: config.env_id().to_owned(),
            title: format!(
                "{} {}",
                config.algo().name().to_uppercase(),
                config.env_id()
            ),
            total_timesteps: config.total_timesteps(),
            checkpoint_every: config.checkpoint_every(),
            last_eval_block: global_step.checked_div(eval.every).unwrap_or(0),
            eval,
            metrics,
            evals,
            tb,
            session_start: Instant::now(),
            session_first_step: global_step,
            wall_offset,
            recent,
            update_points,
            eval_points,
            last_metrics: None,
            progress: None,
            pause_at: None,
            paused: false,
            solved_at,
        })
    }

    /// Calls `hook` after every update (e.g. to drive a progress bar).
    pub fn on_progress(&mut self, hook: impl FnMut(&Progress) + 'a) {
        self.progress = Some(Box::new(hook));
    }

    /// Stops training at the first checkpoint boundary at or after `global_step` env steps
    /// (a pause: the run can be resumed bit-identically from there).
    pub fn pause_at(&mut self, global_step: u64) {
        self.pause_at = Some(global_step);
    }

    /// Whether training stopped at the pause step.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// The first evaluation that reached `stop_at`, if any.
    pub fn solved_at(&self) -> Option<EvalSummary> {
        self.solved_at
    }

    /// Every evaluation so far (including those before a resume).
    pub fn evals(&self) -> &[EvalSummary] {
        &self.eval_points
    }

    /// Training wall time so far (seconds, over all sessions).
    pub fn wall_time_s(&self) -> f64 {
        self.wall_offset + self.session_start.elapsed().as_secs_f64()
    }

    /// Env steps per second of this session, up to `global_step`.
    pub fn session_fps(&self, global_step: u64) -> f64 {
        (global_step.saturating_sub(self.session_first_step)) as f64
            / self.session_start.elapsed().as_secs_f64().max(1e-9)
    }

    /// Evaluates `policy` (deterministic actions, [`EvalSettings`] seeds) and records it
    /// (`eval.csv`, TensorBoard, `curve.png`).
    pub fn evaluate_and_record(
        &mut self,
        policy: &Policy,
        normalizer: &Normalizer,
        global_step: u64,
    ) -> Result<EvalSummary> {
        let mut p = policy.clone();
        let r = evaluate(
            &mut p,
            &self.env_id,
            self.eval.episodes,
            true,
            self.eval.seed,
            Some(normalizer),
        )?;
        let e = EvalSummary::of(&r, global_step, self.wall_time_s());
        self.evals.append(&eval_row(&e))?;
        let wall = unix_now();
        self.tb.add_scalars(
            wall,
            global_step as i64,
            &[
                ("eval/mean_reward", e.mean as f32),
                ("eval/std_reward", e.std as f32),
                ("eval/min_reward", e.min as f32),
                ("eval/max_reward", e.max as f32),
            ],
        );
        self.tb.flush()?;
        self.eval_points.push(e);
        self.write_curve()?;
        Ok(e)
    }

    /// The learning-curve chart of this run.
    pub fn curve(&self) -> LineChart {
        curve_chart(&self.title, &self.update_points, &self.eval_points)
    }

    /// Writes `curve.png`.
    pub fn write_curve(&self) -> Result<()> {
        self.curve().write_png(&self.dir.file(CURVE_FILE))
    }

    /// After training: evaluates the final policy unless the last evaluation was at its
    /// step, writes `final.safetensors` and `curve.png`, fsyncs the logs, and returns the
    /// final evaluation.
    pub fn finish(
        mut self,
        config: &AlgoConfig,
        seed: u64,
        result: &TrainResult,
    ) -> Result<EvalSummary> {
        let last = self
            .eval_points
            .last()
            .filter(|e| e.global_step == result.global_step)
            .copied();
        let final_eval = match last {
            Some(e) => e,
            None => {
                self.evaluate_and_record(&result.policy, &result.normalizer, result.global_step)?
            }
        };
        let policy = &result.policy;
        let meta = PolicyMeta {
            format_version: FORMAT_VERSION,
            library_version: env!("CARGO_PKG_VERSION").to_owned(),
            algorithm: config.algo().name().to_owned(),
            env_id: config.env_id().to_owned(),
            observation_space: policy.observation_space().to_string(),
            action_space: policy.action_space().to_string(),
            network: policy.describe(),
            policy: policy_config(config)?,
            normalizer: result.normalizer.clone(),
            seed,
            global_step: result.global_step,
            updates: result.updates,
        };
        save_policy(&self.dir.file(FINAL_FILE), policy, &meta)?;
        self.write_curve()?;
        self.close()?;
        Ok(final_eval)
    }

    /// Flushes and fsyncs every log.
    pub fn close(self) -> Result<()> {
        self.metrics.sync()?;
        self.evals.sync()?;
        self.tb.close()
    }

    fn record(&mut self, m: &UpdateMetrics, agent: AgentView<'_>) -> Result<Control> {
        let wall_s = self.wall_time_s();
        self.metrics.append(&metrics_row(m, wall_s))?;
        for &r in &m.episode_returns {
            self.recent.push_back(r);
            if self.recent.len() > 100 {
                self.recent.pop_front();
            }
        }
        let ep_mean = rlforge_agents::train::mean(&m.episode_returns);
        if ep_mean.is_finite() {
            self.update_points.push((m.global_step as f64, ep_mean));
        }
        let recent = rlforge_agents::train::mean(self.recent.make_contiguous());
        let wall = unix_now();
        let mut scalars = vec![
            ("train/policy_loss", m.policy_loss as f32),
            ("train/value_loss", m.value_loss as f32),
            ("train/entropy", m.entropy as f32),
            ("train/approx_kl", m.approx_kl as f32),
            ("train/clip_fraction", m.clip_fraction as f32),
            ("train/explained_variance", m.explained_variance as f32),
            ("train/learning_rate", m.learning_rate as f32),
            ("train/grad_norm", m.grad_norm as f32),
            ("time/fps", m.fps as f32),
        ];
        if recent.is_finite() {
            scalars.push(("rollout/ep_rew_mean", recent as f32));
        }
        self.tb.add_scalars(wall, m.global_step as i64, &scalars);
        self.tb.flush()?;
        let boundary = self.checkpoint_every > 0 && m.update % self.checkpoint_every == 0;
        if boundary {
            self.metrics.sync()?;
            self.evals.sync()?;
        }

        let mut control = Control::Continue;
        let mut eval = None;
        if self.eval.every > 0 && m.global_step / self.eval.every > self.last_eval_block {
            self.last_eval_block = m.global_step / self.eval.every;
            let e = self.evaluate_and_record(agent.policy, agent.normalizer, m.global_step)?;
            if self.solved_at.is_none() && self.eval.stop_at.is_some_and(|t| e.mean >= t) {
                self.solved_at = Some(e);
                control = Control::Stop;
            }
            eval = Some(e);
        }
        if boundary && self.pause_at.is_some_and(|p| m.global_step >= p) {
            self.paused = true;
            control = Control::Stop;
        }
        self.last_metrics = Some(m.clone());
        if let Some(hook) = self.progress.as_mut() {
            hook(&Progress {
                update: m.update,
                global_step: m.global_step,
                total_timesteps: self.total_timesteps,
                recent_return: recent,
                fps: m.fps,
                eval,
            });
        }
        Ok(control)
    }
}

impl Callback for RunLogger<'_> {
    fn on_update(&mut self, metrics: &UpdateMetrics, agent: AgentView<'_>) -> Result<Control> {
        self.record(metrics, agent)
    }
}

/// The network shape of `config` (its `policy` table).
pub fn policy_config(config: &AlgoConfig) -> Result<PolicyConfig> {
    match config.get("policy") {
        Some(v) => v.try_into().map_err(|e: toml::de::Error| {
            invalid("policy", "the config's policy table", e.message())
        }),
        None => Ok(PolicyConfig::default()),
    }
}

/// A learning-curve chart: per-update mean episode return (thin) and evaluation mean with
/// its min-max band, against env steps.
pub fn curve_chart(title: &str, update_points: &[(f64, f64)], evals: &[EvalSummary]) -> LineChart {
    let mut chart = LineChart::new(title, "env steps", "return");
    chart.series.push(Series {
        width: 1.0,
        ..Series::new("train episodes", [170, 170, 170], update_points.to_vec())
    });
    let pts = evals
        .iter()
        .map(|e| (e.global_step as f64, e.mean))
        .collect();
    let band = evals
        .iter()
        .map(|e| (e.global_step as f64, e.min, e.max))
        .collect();
    chart
        .series
        .push(Series::new("eval mean (min-max)", PALETTE[0], pts).with_band(band));
    chart
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates_match_known_instants() {
        assert_eq!(utc_civil(0), (1970, 1, 1, 0, 0, 0));
        // 2000-02-29T12:34:56Z (a leap day of a year divisible by 400).
        assert_eq!(utc_civil(951_827_696), (2000, 2, 29, 12, 34, 56));
        // 1969-12-31T23:59:59Z.
        assert_eq!(utc_civil(-1), (1969, 12, 31, 23, 59, 59));
        // 2038-01-19T03:14:08Z, one past i32::MAX.
        assert_eq!(utc_civil(2_147_483_648), (2038, 1, 19, 3, 14, 8));
        assert_eq!(utc_iso(1_700_000_000.7), "2023-11-14T22:13:20Z");
        assert_eq!(utc_compact(1_700_000_000.0), "20231114-221320");
    }

    #[test]
    fn rows_round_trip_and_nan_is_empty() {
        let e = EvalSummary {
            global_step: 10_240,
            mean: 487.25,
            std: 12.5,
            min: 400.0,
            max: 500.0,
            episodes: 20,
            wall_time_s: 1.5,
        };
        assert_eq!(parse_eval_row(eval_row(&e).trim_end()), Some(e));
        let m = UpdateMetrics {
            update: 3,
            global_step: 768,
            episode_returns: vec![10.0, 20.0],
            episode_lengths: vec![10, 20],
            policy_loss: f64::NAN,
            ..UpdateMetrics::default()
        };
        let row = metrics_row(&m, 0.25);
        let f: Vec<&str> = row.trim_end().split(',').collect();
        assert_eq!(f.len(), METRICS_HEADER.split(',').count());
        assert_eq!(&f[..7], ["3", "768", "0.2500", "2", "15", "15", ""]);
    }

    #[test]
    fn run_dirs_are_named_and_never_reused() {
        let root = std::env::temp_dir().join(format!("rlforge-runlog-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let p = default_run_dir(&root, Algo::Ppo, "CartPole-v1", 3, 1_700_000_000.0);
        assert_eq!(p, root.join("ppo-CartPole-v1-s3-20231114-221320"));
        let d = RunDir::create(&p).unwrap();
        assert!(p.join("checkpoints").is_dir());
        let info = RunInfo::new(
            Algo::Ppo,
            "CartPole-v1",
            3,
            EvalSettings::default_for(3),
            vec!["rlforge".into()],
        );
        d.write_info(&info).unwrap();
        assert_eq!(d.read_info().unwrap(), info);
        assert!(RunDir::create(&p).is_err());
        let p2 = default_run_dir(&root, Algo::Ppo, "CartPole-v1", 3, 1_700_000_000.0);
        assert_eq!(p2, root.join("ppo-CartPole-v1-s3-20231114-221320-2"));
        let mut c = Algo::Ppo.default_config();
        c.set_checkpoint(4, Some(p.join(LATEST_CHECKPOINT)));
        d.write_config(&c).unwrap();
        let text = std::fs::read_to_string(p.join(CONFIG_FILE)).unwrap();
        assert!(!text.contains("checkpoint_path ="), "{text}");
        assert_eq!(d.read_config(Algo::Ppo).unwrap(), c);
        assert!(RunDir::open(&root).is_err());
        let _ = std::fs::remove_dir_all(&root);
    }
}
