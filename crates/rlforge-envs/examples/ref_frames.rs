//! Renders each classic-control env at a fixed state to PNG, for side-by-side comparison
//! with Gymnasium's pygame pictures: `cargo run -p rlforge-envs --example ref_frames -- DIR`.

use std::path::PathBuf;

use rlforge_envs::render::write_png;
use rlforge_envs::{Acrobot, CartPole, EnvsError, MountainCar, MountainCarContinuous, Pendulum};

fn main() -> Result<(), EnvsError> {
    let dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".to_owned()));
    let mut cp = CartPole::new();
    cp.dynamics.state = [0.5, 0.0, 0.15, 0.0];
    write_png(&dir.join("cartpole.png"), &cp.render_frame()?)?;
    let mut mc = MountainCar::new();
    mc.dynamics.state = [-0.5, 0.0];
    write_png(&dir.join("mountain_car.png"), &mc.render_frame()?)?;
    let mut mcc = MountainCarContinuous::new();
    mcc.dynamics.state = [0.3, 0.0];
    write_png(
        &dir.join("mountain_car_continuous.png"),
        &mcc.render_frame()?,
    )?;
    let mut ac = Acrobot::new();
    ac.dynamics.state = [0.8, 1.2, 0.0, 0.0];
    write_png(&dir.join("acrobot.png"), &ac.render_frame()?)?;
    let mut pe = Pendulum::new();
    pe.dynamics.state = [0.7, 0.0];
    pe.dynamics.last_u = Some(1.5);
    write_png(&dir.join("pendulum.png"), &pe.render_frame()?)?;
    Ok(())
}
