//! Resolving what the user names on the command line: a grid-world preset, a map file, an
//! MDP file, or a policy.

use std::path::Path;

use anyhow::{Context, bail};
use rlforge_mdp::grid::{self, GridWorld};
use rlforge_mdp::{Mdp, Policy};
use serde::Deserialize;

/// A model ready to solve, with its grid layout when it came from a grid world.
#[derive(Debug)]
pub struct Loaded {
    /// What to call it in output.
    pub name: String,
    /// The model.
    pub mdp: Mdp,
    /// The grid world it was compiled from, if any.
    pub grid: Option<GridWorld>,
}

/// Map files: plain text with this extension (any other text extension is tried as a map
/// when it is not .json or .toml).
const MAP_EXTENSIONS: &[&str] = &["map", "txt", "grid"];

/// Loads `target`: a preset name (see `rlforge solve --help`), a map file (.map/.txt/.grid),
/// or an MDP file (.json/.toml in rlforge's format). `gamma` overrides the model's discount.
pub fn load(target: &str, gamma: Option<f64>) -> anyhow::Result<Loaded> {
    let mut loaded = if grid::resolve_preset(target).is_some() {
        let g = grid::preset(target)?;
        Loaded {
            name: g.name().to_string(),
            mdp: g.to_mdp()?,
            grid: Some(g),
        }
    } else {
        let path = Path::new(target);
        if !path.exists() {
            bail!(
                "{target:?} is neither a preset nor an existing file (presets: {})",
                grid::presets().join(", ")
            );
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if ext == "json" || ext == "toml" {
            let mdp = rlforge_mdp::io::read_mdp(path)?;
            Loaded {
                name: target.to_string(),
                mdp,
                grid: None,
            }
        } else if MAP_EXTENSIONS.contains(&ext.as_str()) {
            let g = GridWorld::from_file(path)?;
            let mdp = g.to_mdp()?;
            Loaded {
                name: g.name().to_string(),
                mdp,
                grid: Some(g),
            }
        } else {
            bail!(
                "{target}: unknown file type {ext:?} (expected .json or .toml for an MDP file, \
                 or .map, .txt, .grid for a grid map)"
            );
        }
    };
    if let Some(g) = gamma {
        if let Some(world) = loaded.grid.take() {
            let world = world.with_gamma(g)?;
            loaded.mdp = world.to_mdp()?;
            loaded.grid = Some(world);
        } else {
            loaded.mdp = loaded.mdp.with_gamma(g)?;
        }
    }
    Ok(loaded)
}

/// A policy file: either one action per state (`actions`, by index or name) or a full table
/// of probabilities (`table[s][a]`, one row per state, one column per action).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyFile {
    /// One action per state (index or name); terminal states may hold anything.
    actions: Option<Vec<ActionName>>,
    /// π(a|s) for every state and action.
    table: Option<Vec<Vec<f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum ActionName {
    Index(usize),
    Name(String),
}

/// Reads `--policy`: `uniform`, or a JSON/TOML policy file.
pub fn policy(spec: &str, mdp: &Mdp) -> anyhow::Result<Policy> {
    if spec == "uniform" || spec == "random" {
        return Ok(Policy::uniform(mdp));
    }
    let path = Path::new(spec);
    let text = std::fs::read_to_string(path).with_context(|| {
        format!("--policy {spec:?}: not 'uniform' and not a readable policy file")
    })?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let file: PolicyFile = match ext.as_str() {
        "json" => {
            serde_json::from_str(&text).with_context(|| format!("{spec}: invalid policy JSON"))?
        }
        "toml" => toml::from_str(&text).with_context(|| format!("{spec}: invalid policy TOML"))?,
        _ => bail!("{spec}: unknown policy file type {ext:?} (expected .json or .toml)"),
    };
    match (file.actions, file.table) {
        (Some(actions), None) => {
            let labels = mdp.action_labels();
            let idx = actions
                .into_iter()
                .enumerate()
                .map(|(s, a)| match a {
                    ActionName::Index(i) => Ok(i),
                    ActionName::Name(n) => labels.iter().position(|l| *l == n).ok_or_else(|| {
                        anyhow::anyhow!(
                            "{spec}: actions[{s}] = {n:?} is not an action name (expected one of {labels:?})"
                        )
                    }),
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Ok(Policy::deterministic(mdp, &idx)
                .with_context(|| format!("{spec}: invalid policy"))?)
        }
        (None, Some(table)) => {
            Ok(Policy::from_table(mdp, &table)
                .with_context(|| format!("{spec}: invalid policy"))?)
        }
        (Some(_), Some(_)) => bail!("{spec}: give either `actions` or `table`, not both"),
        (None, None) => bail!("{spec}: a policy file needs `actions` (one per state) or `table`"),
    }
}

/// Resolves `--state`: an index, a state label such as "(2,0)", or "start" (the most likely
/// start state).
pub fn state(spec: Option<&str>, mdp: &Mdp) -> anyhow::Result<usize> {
    let start = || {
        let st = mdp.start();
        (0..st.len()).fold(0, |best, s| if st[s] > st[best] { s } else { best })
    };
    let Some(spec) = spec else { return Ok(start()) };
    if spec == "start" {
        return Ok(start());
    }
    if let Ok(i) = spec.parse::<usize>() {
        if i >= mdp.n_states() {
            bail!(
                "--state {i} is out of range (expected 0..{})",
                mdp.n_states()
            );
        }
        return Ok(i);
    }
    let norm = |x: &str| x.chars().filter(|c| !c.is_whitespace()).collect::<String>();
    if let Some(labels) = mdp.state_labels() {
        if let Some(i) = labels.iter().position(|l| norm(l) == norm(spec)) {
            return Ok(i);
        }
    }
    bail!(
        "--state {spec:?} is not a state index (0..{}), a state label, or 'start'",
        mdp.n_states()
    )
}
