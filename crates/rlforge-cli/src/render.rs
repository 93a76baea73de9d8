//! `rlforge render <id>`: roll out a policy and show the frames: text frames on stdout for
//! ansi envs, or an animated GIF (`--gif out.gif`) for rgb_array envs.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use rlforge_core::numpy_random::Generator;
use rlforge_core::{Env, Render, RenderMode};
use rlforge_envs::RgbFrame;
use rlforge_envs::registry::{self, MakeOptions};

use crate::output::print;
use crate::run_policy::{RunPolicy, load_run_policy_seeded};

/// Where actions come from.
enum Actor {
    /// Uniformly random actions from the action space (seeded by --seed).
    Random,
    /// A trained policy from a run folder (its greedy action).
    Run(Box<RunPolicy>),
}

/// Arguments of `rlforge render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A registered id, e.g. `CartPole-v1` or `FrozenLake-v1`.
    id: String,
    /// The policy that picks actions: `random`, or a run folder written by `rlforge train`
    /// (its trained policy acts greedily).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Number of steps to roll out (episodes that end are reset and continued).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Seed of the env and of the policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the rgb_array frames as an animated GIF to this file.
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Frames per second of the GIF.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
}

/// Runs `rlforge render`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut env = registry::make(&args.id, &MakeOptions::default())?;
    let mode = if args.gif.is_some() {
        RenderMode::RgbArray
    } else {
        RenderMode::Ansi
    };
    if !env.render_modes().contains(&mode) {
        let modes: Vec<String> = env.render_modes().iter().map(|m| m.to_string()).collect();
        if args.gif.is_some() {
            bail!(
                "`{}` cannot render images for --gif (its render modes: {}); omit --gif to print text frames",
                args.id,
                modes.join(", ")
            );
        }
        bail!(
            "`{}` has no text frames (its render modes: {}); pass --gif out.gif",
            args.id,
            modes.join(", ")
        );
    }
    let mut actor = if args.policy == "random" {
        Actor::Random
    } else {
        let p = load_run_policy_seeded(Path::new(&args.policy), args.seed)?;
        if p.env_id() != args.id {
            bail!(
                "--policy {}: the run was trained on `{}`, not `{}`",
                args.policy,
                p.env_id(),
                args.id
            );
        }
        Actor::Run(Box::new(p))
    };
    // Gymnasium's `action_space.seed(seed)`.
    let mut rng = Generator::new(u128::from(args.seed));
    let action_space = env.action_space().clone();
    let (mut obs, _) = env.reset(Some(args.seed))?;
    let mut frames = Vec::new();
    let mut text = String::new();
    let mut record = |env: &mut Box<dyn Env>, step: u64| -> anyhow::Result<()> {
        match env.render(mode)? {
            Render::Ansi(t) => {
                text.push_str(&format!("--- step {step}\n"));
                text.push_str(&t);
            }
            Render::RgbArray {
                width,
                height,
                data,
            } => frames.push(RgbFrame {
                width,
                height,
                data,
            }),
        }
        Ok(())
    };
    record(&mut env, 0)?;
    let (mut episodes, mut ret, mut returns) = (0u64, 0.0, Vec::new());
    for step in 1..=args.steps {
        let action = match &mut actor {
            Actor::Random => action_space.sample(&mut rng),
            Actor::Run(p) => p.act(&obs, true)?,
        };
        let s = env.step(action.as_ref())?;
        obs = s.obs;
        ret += s.reward;
        record(&mut env, step)?;
        if s.status.is_done() {
            episodes += 1;
            returns.push(ret);
            ret = 0.0;
            if step < args.steps {
                obs = env.reset(None)?.0;
            }
        }
    }
    let who = match &actor {
        Actor::Random => "random actions".to_owned(),
        Actor::Run(p) => format!(
            "{} policy from {} (trained {} steps)",
            p.algorithm(),
            p.file().display(),
            p.global_step()
        ),
    };
    let summary = format!(
        "{} steps of {who}, {episodes} finished episode(s), returns {:?}\n",
        args.steps, returns
    );
    match &args.gif {
        Some(path) => {
            rlforge_envs::render::write_gif(path, &frames, args.fps)
                .with_context(|| format!("writing {}", path.display()))?;
            print(&format!(
                "wrote {} frames to {}; {summary}",
                frames.len(),
                path.display()
            ))?;
        }
        None => {
            text.push_str(&summary);
            print(&text)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
