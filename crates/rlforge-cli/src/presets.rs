//! `rlforge presets`: the shipped (algorithm, env) hyperparameter presets, or one resolved
//! config as TOML (`--show <algo> <env>`).

use std::process::ExitCode;

use rlforge_agents::algo::Algo;
use rlforge_envs::registry;
use rlforge_run::presets::{self, Source};

use crate::output::print;
use crate::train::parse_algo;

/// Arguments of `rlforge presets`.
#[derive(Debug, clap::Args)]
pub struct PresetsArgs {
    /// Print the resolved config of this algorithm (with ENV) as TOML instead of the list.
    #[arg(long, value_parser = parse_algo, requires = "env")]
    show: Option<Algo>,
    /// The env of --show.
    env: Option<String>,
}

/// Runs `rlforge presets`.
pub fn run(args: PresetsArgs) -> anyhow::Result<ExitCode> {
    if let (Some(algo), Some(env)) = (args.show, &args.env) {
        registry::spec(env)?;
        let (config, source) = presets::resolve(algo, env)?;
        let head = match source {
            Source::Preset(p) => {
                format!("# presets/{}/{}.toml: {}\n", p.algo, p.env_id, p.summary())
            }
            Source::Defaults => format!("# no preset for {algo} on {env}: {algo} defaults\n"),
        };
        print(&format!("{head}{}", config.to_toml()?))?;
        return Ok(ExitCode::SUCCESS);
    }
    let list = presets::list();
    let w = list
        .iter()
        .map(|p| p.env_id.len())
        .max()
        .unwrap_or(3)
        .max(3);
    let a = list.iter().map(|p| p.algo.len()).max().unwrap_or(4).max(4);
    let mut text = format!("{:<a$} {:<w$}  source\n", "algo", "env");
    for p in &list {
        text.push_str(&format!(
            "{:<a$} {:<w$}  {}\n",
            p.algo,
            p.env_id,
            p.summary()
        ));
    }
    let names: Vec<&str> = Algo::ALL.iter().map(|a| a.name()).collect();
    text.push_str(&format!(
        "\nOther (algorithm, env) pairs use the algorithm's defaults ({}); `rlforge presets --show <algo> <env>` prints a resolved config.\n",
        names.join(", ")
    ));
    print(&text)?;
    Ok(ExitCode::SUCCESS)
}
