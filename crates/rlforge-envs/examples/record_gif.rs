//! Records one episode of a registered env with uniformly random actions as an animated
//! GIF: `cargo run -p rlforge-envs --example record_gif -- Acrobot-v1 acrobot.gif [seed]`.

use std::path::PathBuf;

use rlforge_core::numpy_random::Generator;
use rlforge_core::{Env, RenderMode};
use rlforge_envs::render::{RgbFrame, write_gif};
use rlforge_envs::{EnvsError, MakeOptions, make};

fn main() -> Result<(), EnvsError> {
    let mut args = std::env::args().skip(1);
    let id = args.next().unwrap_or_else(|| "CartPole-v1".to_owned());
    let out = PathBuf::from(args.next().unwrap_or_else(|| "episode.gif".to_owned()));
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let fps = match id.split('-').next() {
        Some("CartPole") | Some("CartPoleNoVel") => 50.0,
        Some("Acrobot") => 15.0,
        _ => 30.0,
    };

    let mut env = make(&id, &MakeOptions::default())?;
    let mut rng = Generator::new(u128::from(seed));
    env.reset(Some(seed))?;
    let mut frames = vec![RgbFrame::try_from(env.render(RenderMode::RgbArray)?)?];
    loop {
        let action = env.action_space().sample(&mut rng);
        let step = env.step(action.as_ref())?;
        frames.push(RgbFrame::try_from(env.render(RenderMode::RgbArray)?)?);
        if step.status.is_done() {
            break;
        }
    }
    write_gif(&out, &frames, fps)?;
    println!("{id}: {} frames -> {}", frames.len(), out.display());
    Ok(())
}
