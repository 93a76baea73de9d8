//! The `rlforge` command-line tool: solve MDPs, check and convert model files, propagate
//! Markov chains, list and render environments, and train, resume, evaluate and plot agents.
//!
//! `main` maps `run() -> anyhow::Result<ExitCode>` to an exit code, as ripgrep does: an error
//! prints once on stderr as a chain of causes and exits with code 2; a closed stdout pipe
//! (`rlforge solve ... | head`) is not an error.

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench_env;
mod chain;
mod check_env;
mod envs;
mod eval;
mod load;
mod mdp;
mod output;
mod plot;
mod presets;
mod render;
mod resume;
mod run_policy;
mod solve;
mod train;
mod train_td;

/// rlforge: reinforcement learning from exact tabular MDPs to policy-gradient agents.
#[derive(Debug, Parser)]
#[command(name = "rlforge", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve an MDP (a preset or a file) and print its values and greedy policy.
    Solve(solve::Args),
    /// Check or convert MDP files.
    #[command(subcommand)]
    Mdp(mdp::MdpCommand),
    /// Propagate a state distribution through the Markov chain a policy induces.
    Chain(chain::Args),
    /// List the registered environments.
    Envs(envs::Args),
    /// Check a registered environment against the Env contract.
    CheckEnv(check_env::Args),
    /// Roll out a policy in an environment and show its frames (text or GIF).
    Render(render::Args),
    /// Measure vector-env throughput with random actions and autoreset.
    BenchEnv(bench_env::Args),
    /// Train an agent into a run folder (config, checkpoints, metrics, curve).
    Train(train::TrainArgs),
    /// Continue a run from its latest checkpoint.
    Resume(resume::ResumeArgs),
    /// Evaluate a run's policy over N episodes.
    Eval(eval::Args),
    /// Overlay the evaluation curves of runs in one PNG.
    Plot(plot::Args),
    /// List the shipped hyperparameter presets.
    Presets(presets::PresetsArgs),
}

fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Mdp(cmd) => mdp::run(cmd),
        Command::Chain(args) => chain::run(args),
        Command::Envs(args) => envs::run(args),
        Command::CheckEnv(args) => check_env::run(args),
        Command::Render(args) => render::run(args),
        Command::BenchEnv(args) => bench_env::run(args),
        Command::Train(args) => train::run(args),
        Command::Resume(args) => resume::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Presets(args) => presets::run(args),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(err) => {
            if is_broken_pipe(&err) {
                return ExitCode::SUCCESS;
            }
            let mut stderr = std::io::stderr().lock();
            let _ = write!(stderr, "error: {err}");
            for cause in err.chain().skip(1) {
                let _ = write!(stderr, "\n  caused by: {cause}");
            }
            let _ = writeln!(stderr);
            ExitCode::from(2)
        }
    }
}

fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
