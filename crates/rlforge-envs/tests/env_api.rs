//! Contract tests of the classic-control envs through the `Env` trait: reset
//! distributions (Gymnasium's ranges), seeding, action validation, rendering and GIF output.

use rlforge_core::{ActionRef, CoreError, Env, Info, Render, RenderMode, Status};
use rlforge_envs::render::{RgbFrame, write_gif};
use rlforge_envs::{
    Acrobot, CartPole, MakeOptions, MountainCar, MountainCarContinuous, Pendulum, make,
};

/// Mean and range of each state element over `n` seeded resets.
fn reset_stats<E: Env>(
    env: &mut E,
    n: u64,
    state: impl Fn(&E) -> Vec<f64>,
) -> Vec<(f64, f64, f64)> {
    let mut acc: Vec<(f64, f64, f64)> = Vec::new();
    for seed in 0..n {
        env.reset(Some(seed)).unwrap();
        let s = state(env);
        if acc.is_empty() {
            acc = vec![(0.0, f64::INFINITY, f64::NEG_INFINITY); s.len()];
        }
        for (a, v) in acc.iter_mut().zip(s) {
            a.0 += v / n as f64;
            a.1 = a.1.min(v);
            a.2 = a.2.max(v);
        }
    }
    acc
}

/// Uniform on [lo, hi): the sample mean is within 5 standard errors of the midpoint and
/// the extremes are inside and near the ends.
fn assert_uniform(stats: (f64, f64, f64), lo: f64, hi: f64, n: u64) {
    let (mean, min, max) = stats;
    let se = (hi - lo) / (12.0 * n as f64).sqrt();
    assert!(
        (mean - (lo + hi) / 2.0).abs() < 5.0 * se,
        "mean {mean} for U({lo}, {hi})"
    );
    assert!(
        min >= lo && max <= hi,
        "range [{min}, {max}] outside [{lo}, {hi}]"
    );
    assert!(
        min < lo + 0.02 * (hi - lo) && max > hi - 0.02 * (hi - lo),
        "[{min}, {max}]"
    );
}

#[test]
fn reset_distributions_are_gymnasiums() {
    let n = 2000;
    let mut cp = CartPole::new();
    for s in reset_stats(&mut cp, n, |e| e.dynamics.state.to_vec()) {
        assert_uniform(s, -0.05, 0.05, n);
    }
    let mut mc = MountainCar::new();
    let st = reset_stats(&mut mc, n, |e| e.dynamics.state.to_vec());
    assert_uniform(st[0], -0.6, -0.4, n);
    assert_eq!((st[1].1, st[1].2), (0.0, 0.0));
    let mut mcc = MountainCarContinuous::new();
    let st = reset_stats(&mut mcc, n, |e| e.dynamics.state.to_vec());
    assert_uniform(st[0], -0.6, -0.4, n);
    assert!(
        !mcc.dynamics.state_is_f32,
        "reset state is float64 as in Gymnasium"
    );
    let mut ac = Acrobot::new();
    for s in reset_stats(&mut ac, n, |e| e.dynamics.state.to_vec()) {
        assert_uniform(s, -0.1, 0.1, n);
    }
    for v in ac.dynamics.state {
        assert_eq!(
            v, v as f32 as f64,
            "Acrobot's reset state is cast to float32"
        );
    }
    let mut pe = Pendulum::new();
    let st = reset_stats(&mut pe, n, |e| e.dynamics.state.to_vec());
    assert_uniform(st[0], -std::f64::consts::PI, std::f64::consts::PI, n);
    assert_uniform(st[1], -1.0, 1.0, n);
}

#[test]
fn custom_reset_bounds() {
    let mut cp = CartPole::new().with_reset_bounds(-0.2, 0.2).unwrap();
    let n = 1000;
    for s in reset_stats(&mut cp, n, |e| e.dynamics.state.to_vec()) {
        assert_uniform(s, -0.2, 0.2, n);
    }
    assert!(CartPole::new().with_reset_bounds(0.3, 0.1).is_err());
    assert!(Pendulum::new().with_reset_bounds(f64::NAN, 1.0).is_err());
}

#[test]
fn seeding_is_deterministic_and_none_continues_the_stream() {
    let mut a = Acrobot::new();
    let mut b = Acrobot::new();
    assert_eq!(a.reset(Some(11)).unwrap().0, b.reset(Some(11)).unwrap().0);
    let first = a.reset(Some(11)).unwrap().0;
    let second = a.reset(None).unwrap().0;
    assert_ne!(first, second);
    b.reset(Some(11)).unwrap();
    assert_eq!(b.reset(None).unwrap().0, second);
    assert_ne!(a.reset(Some(12)).unwrap().0, first);
}

#[test]
fn bad_actions_and_buffers_are_errors_not_panics() {
    let mut cp = CartPole::new();
    cp.reset(Some(0)).unwrap();
    assert!(matches!(
        cp.step(ActionRef::Discrete(2)),
        Err(CoreError::ActionOutOfSpace { .. })
    ));
    assert!(matches!(
        cp.step(ActionRef::Discrete(-1)),
        Err(CoreError::ActionOutOfSpace { .. })
    ));
    assert!(matches!(
        cp.step(ActionRef::Continuous(&[1.0])),
        Err(CoreError::ActionKind { .. })
    ));
    let mut obs = [0.0f32; 3];
    let mut info = Info::new();
    assert!(matches!(
        cp.step_into(ActionRef::Discrete(0), &mut obs, &mut info),
        Err(CoreError::BufferLength {
            expected: 4,
            found: 3,
            ..
        })
    ));
    assert!(matches!(
        cp.reset_into(None, &mut obs, &mut info),
        Err(CoreError::BufferLength { .. })
    ));

    let mut mcc = MountainCarContinuous::new();
    mcc.reset(Some(0)).unwrap();
    assert!(matches!(
        mcc.step(ActionRef::Continuous(&[0.1, 0.2])),
        Err(CoreError::ActionOutOfSpace { .. })
    ));
    assert!(matches!(
        mcc.step(ActionRef::Continuous(&[f32::NAN])),
        Err(CoreError::NonFinite { .. })
    ));
    assert!(matches!(
        mcc.step(ActionRef::Discrete(0)),
        Err(CoreError::ActionKind { .. })
    ));
    // Out-of-bound continuous actions are clipped, as in Gymnasium (not rejected).
    assert!(mcc.step(ActionRef::Continuous(&[5.0])).is_ok());
    let mut pe = Pendulum::new();
    pe.reset(Some(0)).unwrap();
    pe.step(ActionRef::Continuous(&[-7.0])).unwrap();
    assert_eq!(pe.dynamics.last_u, Some(-2.0));
}

#[test]
fn cartpole_pays_nothing_after_termination() {
    let mut cp = CartPole::new();
    cp.reset(Some(0)).unwrap();
    cp.dynamics.state = [2.39, 5.0, 0.0, 0.0];
    let s = cp.step(ActionRef::Discrete(1)).unwrap();
    assert_eq!((s.reward, s.status), (1.0, Status::Terminated));
    let s = cp.step(ActionRef::Discrete(1)).unwrap();
    assert_eq!((s.reward, s.status), (0.0, Status::Terminated));
    cp.reset(None).unwrap();
    assert_eq!(cp.step(ActionRef::Discrete(1)).unwrap().reward, 1.0);
}

#[test]
fn every_env_renders_gymnasium_sized_rgb_frames() {
    let cases: Vec<(&str, (u32, u32))> = vec![
        ("CartPole-v1", (600, 400)),
        ("MountainCar-v0", (600, 400)),
        ("MountainCarContinuous-v0", (600, 400)),
        ("Acrobot-v1", (500, 500)),
        ("Pendulum-v1", (500, 500)),
    ];
    for (id, (w, h)) in cases {
        let mut env = make(id, &MakeOptions::default()).unwrap();
        assert_eq!(env.render_modes(), &[RenderMode::RgbArray]);
        env.reset(Some(0)).unwrap();
        match env.render(RenderMode::RgbArray).unwrap() {
            Render::RgbArray {
                width,
                height,
                data,
            } => {
                assert_eq!((width, height), (w, h), "{id}");
                assert_eq!(data.len(), (w * h * 3) as usize);
                // Mostly white background, some drawing.
                let white = data.chunks(3).filter(|p| p == &[255, 255, 255]).count();
                let total = (w * h) as usize;
                assert!(
                    white > total / 2 && white < total,
                    "{id}: {white}/{total} white"
                );
            }
            other => panic!("{id}: {other:?}"),
        }
        assert!(matches!(
            env.render(RenderMode::Ansi),
            Err(CoreError::UnsupportedRenderMode { .. })
        ));
    }
}

#[test]
fn an_episode_is_saved_as_an_animated_gif() {
    let mut env = make("CartPole-v1", &MakeOptions::default()).unwrap();
    env.reset(Some(4)).unwrap();
    let mut frames = vec![RgbFrame::try_from(env.render(RenderMode::RgbArray).unwrap()).unwrap()];
    for t in 0..500 {
        let s = env.step(ActionRef::Discrete(t % 2)).unwrap();
        frames.push(RgbFrame::try_from(env.render(RenderMode::RgbArray).unwrap()).unwrap());
        if s.status.is_done() {
            break;
        }
    }
    let dir = std::env::temp_dir().join(format!("rlforge-envs-gif-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cartpole.gif");
    write_gif(&path, &frames, 50.0).unwrap();

    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(&path).unwrap()).unwrap();
    assert_eq!((dec.width(), dec.height()), (600, 400));
    let mut count = 0;
    let mut first = None;
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!(f.delay, 2);
        if first.is_none() {
            first = Some(f.buffer.to_vec());
        }
        count += 1;
    }
    assert_eq!(count, frames.len());
    // Classic-control frames have few colours, so the first frame is stored losslessly.
    let rgba = first.unwrap();
    let rgb: Vec<u8> = rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    assert_eq!(rgb, frames[0].data);
    std::fs::remove_dir_all(&dir).unwrap();
}
