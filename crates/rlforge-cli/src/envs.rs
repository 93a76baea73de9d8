//! `rlforge envs`: the environment registry as an aligned table or JSON.

use std::process::ExitCode;

use rlforge_envs::registry::{self, MakeOptions};
use serde_json::json;

use crate::output::{num, print, print_json};

/// Arguments of `rlforge envs`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
}

/// One registry row, with the spaces of a freshly built env.
struct Row {
    id: &'static str,
    obs: String,
    act: String,
    limit: Option<u64>,
    threshold: Option<f64>,
    description: &'static str,
}

fn rows() -> anyhow::Result<Vec<Row>> {
    registry::list()
        .iter()
        .map(|s| {
            let env = registry::make(s.id, &MakeOptions::default())?;
            Ok(Row {
                id: s.id,
                obs: env.observation_space().to_string(),
                act: env.action_space().to_string(),
                limit: s.max_episode_steps,
                threshold: s.reward_threshold,
                description: s.description,
            })
        })
        .collect()
}

/// Runs `rlforge envs`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rows = rows()?;
    if args.json {
        let list: Vec<_> = rows
            .iter()
            .map(|r| {
                json!({
                    "id": r.id,
                    "observation_space": r.obs,
                    "action_space": r.act,
                    "max_episode_steps": r.limit,
                    "reward_threshold": r.threshold.map(num),
                    "description": r.description,
                })
            })
            .collect();
        print_json(&json!(list))?;
        return Ok(ExitCode::SUCCESS);
    }
    let dash = || "-".to_owned();
    let table: Vec<[String; 5]> = rows
        .iter()
        .map(|r| {
            [
                r.id.to_owned(),
                r.obs.clone(),
                r.act.clone(),
                r.limit.map_or_else(dash, |n| n.to_string()),
                r.threshold.map_or_else(dash, |t| t.to_string()),
            ]
        })
        .collect();
    let header = [
        "ID",
        "OBSERVATION",
        "ACTION",
        "TIME LIMIT",
        "REWARD THRESHOLD",
    ];
    let mut widths = header.map(str::len);
    for row in &table {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    let mut line = |cells: &[&str]| {
        let mut l = String::new();
        for (i, (cell, w)) in cells.iter().zip(widths).enumerate() {
            if i + 1 == cells.len() {
                l.push_str(cell);
            } else {
                let pad = w - cell.chars().count();
                l.push_str(cell);
                l.push_str(&" ".repeat(pad + 2));
            }
        }
        out.push_str(l.trim_end());
        out.push('\n');
    };
    line(&header);
    for row in &table {
        line(&row.each_ref().map(String::as_str));
    }
    print(&out)?;
    Ok(ExitCode::SUCCESS)
}
