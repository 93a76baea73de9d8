//! `rlforge train <algo> <env>` (and the session code `rlforge resume` continues a run
//! through): build the
//! config (preset or defaults, then `--config`, `--set`, `--steps`, `--envs`), validate it
//! before any step, train into a run folder with periodic deterministic evaluation and a
//! progress bar, and print a summary.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rlforge_agents::algo::{Algo, AlgoConfig};
use rlforge_agents::train::RunOptions;
use rlforge_envs::registry;
use rlforge_run::presets::{self, Source};
use rlforge_run::runlog::{
    self, EvalSettings, EvalSummary, Progress, RunDir, RunInfo, RunLogger, RunStatus,
};

use crate::output::print;
use crate::train_td;

/// Checkpoint boundaries (and env resets) about every this many env steps by default.
const CHECKPOINT_STEPS: u64 = 10_000;

pub(crate) fn parse_algo(s: &str) -> Result<Algo, String> {
    s.parse::<Algo>().map_err(|e| e.to_string())
}

/// What `train` trains: a network algorithm or a tabular TD method.
#[derive(Clone, Copy, Debug)]
pub enum TrainAlgo {
    /// PPO, A2C, ... into a run folder.
    Deep(Algo),
    /// Q-learning, SARSA, ... on a tabular env, printed (see `train_td`).
    Tabular(train_td::Method),
}

fn parse_train_algo(s: &str) -> Result<TrainAlgo, String> {
    match parse_algo(s) {
        Ok(a) => Ok(TrainAlgo::Deep(a)),
        Err(deep) => s
            .parse::<train_td::Method>()
            .map(TrainAlgo::Tabular)
            .map_err(|_| format!("{deep}; or a tabular method: {}", train_td::NAMES)),
    }
}

fn parse_set(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_owned(), v.trim().to_owned())),
        _ => Err(format!(
            "`{s}` is not KEY=VALUE (e.g. --set learning_rate=3e-4 or --set policy.hidden=[32,32])"
        )),
    }
}

/// Arguments of `rlforge train`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  rlforge train ppo CartPole-v1\n  rlforge train a2c CartPole-v1 --set learning_rate=1e-3 --steps 200000 --seed 3\n  rlforge train ppo Acrobot-v1 --config my.toml --until-solved\nSee `rlforge presets` for the shipped hyperparameters."
)]
pub struct TrainArgs {
    /// The algorithm (ppo, a2c, ...) or a tabular method (q_learning, sarsa,
    /// expected_sarsa, n_step_sarsa).
    #[arg(value_parser = parse_train_algo)]
    algo: TrainAlgo,
    /// A registered env id, e.g. CartPole-v1 (see `rlforge envs`).
    env: String,
    /// A TOML file of config keys, laid over the preset (or the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override one config key (dotted for tables), after --config; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_set)]
    set: Vec<(String, String)>,
    /// Training seed (same seed and config: bit-identical run).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Total env steps (overrides total_timesteps).
    #[arg(long)]
    steps: Option<u64>,
    /// Number of parallel envs (overrides num_envs).
    #[arg(long)]
    envs: Option<u64>,
    /// The run folder [default: runs/{algo}-{env}-s{seed}-{UTC time}].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Evaluate every this many env steps (0: only at the end).
    #[arg(long, default_value_t = 10_000)]
    eval_every: u64,
    /// Deterministic episodes per evaluation.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    eval_episodes: u64,
    /// Stop at the first periodic evaluation reaching the env's reward threshold.
    #[arg(long)]
    until_solved: bool,
    /// Checkpoint boundary every this many updates [default: about every 10k env steps].
    #[arg(long, value_name = "UPDATES")]
    checkpoint_every: Option<u64>,
    /// No progress bar or progress lines (the summary is still printed).
    #[arg(long, short)]
    quiet: bool,
    /// Pause at the first checkpoint boundary at or after this many env steps, leaving the
    /// run resumable (used to test `resume`).
    #[arg(long, hide = true)]
    stop_after_steps: Option<u64>,
    /// A test hook: a NaN in `SITE` (value target, advantage, loss, gradient, parameters,
    /// optimizer state) at update `UPDATE`; the run must stop there with exit code 2.
    #[arg(long, hide = true, value_name = "SITE@UPDATE", value_parser = parse_fault)]
    inject_fault: Option<(&'static str, u64)>,
}

/// `SITE@UPDATE` of `--inject-fault`.
fn parse_fault(s: &str) -> Result<(&'static str, u64), String> {
    let (site, update) = s
        .rsplit_once('@')
        .ok_or_else(|| format!("{s:?}: expected SITE@UPDATE"))?;
    let site = rlforge_core::fault::SITES
        .into_iter()
        .find(|&k| k == site)
        .ok_or_else(|| {
            let sites = rlforge_core::fault::SITES.join(", ");
            format!("{site:?}: expected one of {sites}")
        })?;
    let update = update
        .parse()
        .map_err(|_| format!("{update:?}: expected an update number"))?;
    Ok((site, update))
}

/// The config of `rlforge train`'s arguments, validated, and where it started from.
fn build_config(algo: Algo, args: &TrainArgs) -> anyhow::Result<(AlgoConfig, Source)> {
    registry::spec(&args.env)?;
    let (mut config, source) = presets::resolve(algo, &args.env)?;
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading --config {}", path.display()))?;
        config
            .merge_toml(&text)
            .with_context(|| format!("in --config {}", path.display()))?;
    }
    for (k, v) in &args.set {
        config.set(k, v).context("in --set")?;
    }
    if config.env_id() != args.env {
        bail!(
            "env_id = {:?} in the config differs from the env argument {:?}; drop env_id from the config or pass the env it names",
            config.env_id(),
            args.env
        );
    }
    if let Some(s) = args.steps {
        config.set_total_timesteps(s);
    }
    if let Some(n) = args.envs {
        config.set_num_envs(n).context("--envs")?;
    }
    let every = match args.checkpoint_every {
        Some(0) => bail!(
            "--checkpoint-every 0: expected at least 1 update (checkpoints make the run resumable)"
        ),
        Some(n) => n,
        None => config.updates_per(CHECKPOINT_STEPS),
    };
    config.set_checkpoint(every, None);
    config.validate()?;
    Ok((config, source))
}

/// Runs `rlforge train`.
pub fn run(args: TrainArgs) -> anyhow::Result<ExitCode> {
    let algo = match args.algo {
        TrainAlgo::Deep(a) => a,
        TrainAlgo::Tabular(m) => {
            if args.envs.is_some() || args.out.is_some() || args.until_solved {
                bail!("--envs, --out and --until-solved are for the network algorithms, not {m}");
            }
            return train_td::run(
                m,
                &args.env,
                args.config.as_deref(),
                &args.set,
                args.steps,
                args.seed,
                args.quiet,
            );
        }
    };
    let (mut config, source) = build_config(algo, &args)?;
    let stop_at = if args.until_solved {
        let spec = registry::spec(&args.env)?;
        Some(spec.reward_threshold.with_context(|| {
            format!(
                "--until-solved: {} has no reward_threshold in the registry (see `rlforge envs`)",
                args.env
            )
        })?)
    } else {
        None
    };
    let eval = EvalSettings {
        every: args.eval_every,
        episodes: args.eval_episodes as usize,
        stop_at,
        ..EvalSettings::default_for(args.seed)
    };
    let out = match &args.out {
        Some(d) => d.clone(),
        None => runlog::default_run_dir(
            Path::new("runs"),
            algo,
            &args.env,
            args.seed,
            runlog::unix_now(),
        ),
    };
    let dir = RunDir::create(&out)?;
    config.set_checkpoint(
        config.checkpoint_every(),
        Some(dir.file(runlog::LATEST_CHECKPOINT)),
    );
    dir.write_config(&config)?;
    let info = RunInfo::new(algo, &args.env, args.seed, eval, std::env::args().collect());
    dir.write_info(&info)?;
    if !args.quiet {
        let from = match source {
            Source::Preset(p) => format!("preset presets/{}/{}.toml", p.algo, p.env_id),
            Source::Defaults => format!("{algo} defaults (no preset for {})", args.env),
        };
        eprintln!(
            "training {} on {} (seed {}, {} steps, {from}) -> {}",
            algo,
            args.env,
            args.seed,
            config.total_timesteps(),
            dir.path().display()
        );
    }
    let logger = RunLogger::new(&dir, &config, eval)?;
    session(Session {
        dir,
        config,
        seed: args.seed,
        info,
        logger,
        resume_from: None,
        quiet: args.quiet,
        pause_at: args.stop_after_steps,
        fault: args.inject_fault,
    })
}

/// One training session into a run folder (a new run or a resumed one).
pub(crate) struct Session<'a> {
    pub(crate) dir: RunDir,
    pub(crate) config: AlgoConfig,
    pub(crate) seed: u64,
    pub(crate) info: RunInfo,
    pub(crate) logger: RunLogger<'a>,
    pub(crate) resume_from: Option<PathBuf>,
    pub(crate) quiet: bool,
    pub(crate) pause_at: Option<u64>,
    pub(crate) fault: Option<(&'static str, u64)>,
}

fn fmt_return(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.1}")
    } else {
        "-".into()
    }
}

fn fmt_eval(e: &EvalSummary) -> String {
    format!(
        "{:.1} ± {:.1} (min {}, max {}, {} episodes)",
        e.mean,
        e.std,
        fmt_return(e.min),
        fmt_return(e.max),
        e.episodes
    )
}

/// Trains, records the outcome in `run.json` and prints the summary.
pub(crate) fn session(s: Session<'_>) -> anyhow::Result<ExitCode> {
    let Session {
        dir,
        config,
        seed,
        mut info,
        mut logger,
        resume_from,
        quiet,
        pause_at,
        fault,
    } = s;
    // Runs do whole updates: the bar ends at the last update's step.
    let spu = config.steps_per_update().max(1);
    let total = config.total_timesteps() / spu * spu;
    let start_step = info.global_step;
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let pb = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        pb.set_style(
            ProgressStyle::with_template(
                "{elapsed:>4} [{bar:30.cyan/blue}] {human_pos}/{human_len} steps  ETA {eta}  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        pb.set_position(start_step);
        pb
    });
    {
        let bar = bar.clone();
        let mut last_eval: Option<EvalSummary> = None;
        logger.on_progress(move |p: &Progress| {
            if let Some(e) = p.eval {
                last_eval = Some(e);
            }
            let eval = last_eval.map_or(String::new(), |e| format!("  eval {:.1}", e.mean));
            match &bar {
                Some(pb) => {
                    pb.set_position(p.global_step);
                    pb.set_message(format!(
                        "{:.0} steps/s  return {}{eval}",
                        p.fps,
                        fmt_return(p.recent_return)
                    ));
                }
                // Not a terminal: one line per evaluation.
                None if !quiet && p.eval.is_some() => eprintln!(
                    "step {}/{}  {:.0} steps/s  return {}{eval}",
                    p.global_step,
                    p.total_timesteps,
                    p.fps,
                    fmt_return(p.recent_return)
                ),
                None => {}
            }
        });
    }
    if let Some(p) = pause_at {
        logger.pause_at(p);
    }
    let result = config.train_with(
        seed,
        RunOptions {
            callback: Some(&mut logger),
            resume_from,
            fault,
            ..RunOptions::default()
        },
    );
    if let Some(pb) = &bar {
        pb.finish_and_clear();
    }
    let failed = |dir: &RunDir, mut info: RunInfo, e: &anyhow::Error| {
        info.status = RunStatus::Failed;
        info.error = Some(format!("{e:#}"));
        info.finished_utc = Some(runlog::utc_iso(runlog::unix_now()));
        let _ = dir.write_info(&info);
    };
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            let e = anyhow::Error::from(e).context(format!("training {}", dir.path().display()));
            failed(&dir, info, &e);
            return Err(e);
        }
    };
    let wall = logger.wall_time_s();
    let fps = logger.session_fps(result.global_step);
    let paused = logger.paused();
    let solved = logger.solved_at();
    info.global_step = result.global_step;
    info.updates = result.updates;
    info.wall_time_s = wall;
    info.steps_per_second = fps;
    info.solved_at = solved;
    if paused {
        logger.close()?;
        info.status = RunStatus::Interrupted;
        dir.write_info(&info)?;
        print(&format!(
            "paused at {} steps ({} updates); continue with `rlforge resume {}`\n",
            result.global_step,
            result.updates,
            dir.path().display()
        ))?;
        return Ok(ExitCode::SUCCESS);
    }
    let final_eval = match logger.finish(&config, seed, &result) {
        Ok(e) => e,
        Err(e) => {
            let e = anyhow::Error::from(e).context("finishing the run");
            failed(&dir, info, &e);
            return Err(e);
        }
    };
    info.status = if solved.is_some() {
        RunStatus::Solved
    } else {
        RunStatus::Completed
    };
    info.final_eval = Some(final_eval);
    info.finished_utc = Some(runlog::utc_iso(runlog::unix_now()));
    dir.write_info(&info)?;
    let threshold = registry::spec(config.env_id())
        .ok()
        .and_then(|s| s.reward_threshold);
    let verdict = match threshold {
        Some(t) if final_eval.mean >= t => format!("  (solved: threshold {t})"),
        Some(t) => format!("  (threshold {t} not reached)"),
        None => String::new(),
    };
    let mut text = format!(
        "run     {}\nsteps   {} in {:.2} s ({:.0} steps/s), {} updates{}\neval    {}{verdict}\n",
        dir.path().display(),
        result.global_step,
        wall,
        fps,
        result.updates,
        if result.stopped_early {
            ", stopped early"
        } else {
            ""
        },
        fmt_eval(&final_eval),
    );
    if let Some(e) = solved {
        text.push_str(&format!(
            "solved  at {} steps, {:.2} s into training (first evaluation >= threshold)\n",
            e.global_step, e.wall_time_s
        ));
    }
    print(&text)?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_needs_an_equals_sign() {
        assert_eq!(
            parse_set("policy.hidden=[32, 32]").unwrap(),
            ("policy.hidden".into(), "[32, 32]".into())
        );
        assert_eq!(parse_set("a==b").unwrap(), ("a".into(), "=b".into()));
        assert!(
            parse_set("learning_rate")
                .unwrap_err()
                .contains("learning_rate")
        );
        assert!(parse_set("=3").is_err());
    }
}
