//! `rlforge mdp check|convert`: validate MDP files, listing every problem; convert between
//! rlforge's JSON and TOML, grid maps and the layouts of other tools.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Subcommand, ValueEnum};
use rlforge_mdp::Mdp;

use crate::load;
use crate::output::print;

/// `rlforge mdp` subcommands.
#[derive(Debug, Subcommand)]
pub enum MdpCommand {
    /// Validate an MDP file (.json/.toml) or grid map and list every problem found.
    Check {
        /// The file to check.
        file: PathBuf,
    },
    /// Convert a model to rlforge's JSON or TOML format (chosen by the output extension).
    Convert {
        /// Input: an rlforge MDP file, a grid map or preset, a Gymnasium toy-text `P` table
        /// (JSON, with --from gymnasium), or pymdptoolbox's transition array P.npy shaped
        /// (A,S,S) (with --from pymdptoolbox and --rewards).
        input: String,
        /// Output file (.json or .toml).
        output: PathBuf,
        /// The layout of the input.
        #[arg(long, value_enum, default_value_t = From::Auto)]
        from: From,
        /// pymdptoolbox rewards (.npy) shaped (S,A), (S,) or (A,S,S).
        #[arg(long)]
        rewards: Option<PathBuf>,
        /// Discount of the converted model (required for layouts that carry none).
        #[arg(long)]
        gamma: Option<f64>,
    },
}

/// Input layouts of `rlforge mdp convert`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum From {
    /// rlforge files, grid maps and presets, told apart by name and extension.
    Auto,
    /// Gymnasium toy-text `P[s][a] = [(prob, next, reward, terminated), ...]` as JSON.
    Gymnasium,
    /// pymdptoolbox arrays as .npy files.
    Pymdptoolbox,
}

/// Runs `rlforge mdp ...`.
pub fn run(cmd: MdpCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        MdpCommand::Check { file } => check(&file),
        MdpCommand::Convert {
            input,
            output,
            from,
            rewards,
            gamma,
        } => {
            let mdp = read_any(&input, from, rewards.as_deref(), gamma)?;
            rlforge_mdp::io::write_mdp(&mdp, &output)
                .with_context(|| format!("writing {}", output.display()))?;
            print(&format!(
                "wrote {}: {} states, {} actions, {} transitions, gamma {}\n",
                output.display(),
                mdp.n_states(),
                mdp.n_actions(),
                mdp.n_entries(),
                mdp.gamma()
            ))?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn check(file: &Path) -> anyhow::Result<ExitCode> {
    let ext = file
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let problems: Vec<String> = if ext == "json" || ext == "toml" {
        rlforge_mdp::io::check_file(file)
            .iter()
            .map(ToString::to_string)
            .collect()
    } else {
        match rlforge_mdp::grid::GridWorld::from_file(file).and_then(|g| g.to_mdp()) {
            Ok(_) => Vec::new(),
            Err(e) => vec![e.to_string()],
        }
    };
    if problems.is_empty() {
        let summary = if ext == "json" || ext == "toml" {
            let m = rlforge_mdp::io::read_mdp(file)?;
            format!(
                "{} states, {} actions, gamma {}",
                m.n_states(),
                m.n_actions(),
                m.gamma()
            )
        } else {
            "grid map".to_string()
        };
        print(&format!("{}: ok ({summary})\n", file.display()))?;
        return Ok(ExitCode::SUCCESS);
    }
    let mut s = String::new();
    for p in &problems {
        let _ = writeln!(s, "{p}");
    }
    let _ = writeln!(s, "{}: {} problem(s)", file.display(), problems.len());
    eprint!("{s}");
    Ok(ExitCode::from(2))
}

fn read_any(
    input: &str,
    from: From,
    rewards: Option<&Path>,
    gamma: Option<f64>,
) -> anyhow::Result<Mdp> {
    match from {
        From::Auto => {
            if rewards.is_some() {
                bail!("--rewards goes with --from pymdptoolbox");
            }
            Ok(load::load(input, gamma)?.mdp)
        }
        From::Gymnasium => {
            let gamma = gamma
                .context("--from gymnasium needs --gamma (Gymnasium tables carry no discount)")?;
            Ok(rlforge_mdp::import::read_gymnasium(input, gamma)
                .with_context(|| format!("{input}: not a valid Gymnasium P table"))?
                .mdp)
        }
        From::Pymdptoolbox => {
            let r = rewards.context("--from pymdptoolbox needs --rewards R.npy")?;
            let gamma = gamma.context("--from pymdptoolbox needs --gamma")?;
            Ok(
                rlforge_mdp::import::read_pymdptoolbox_npy(Path::new(input), r, gamma)
                    .with_context(|| format!("importing {input} with rewards {}", r.display()))?,
            )
        }
    }
}
