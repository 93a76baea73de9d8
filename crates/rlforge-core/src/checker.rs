//! [`check_env`]: an environment checker modelled on Gymnasium's
//! `gymnasium/utils/env_checker.py` (and the passive checker), returning typed
//! [`Finding`]s with exact, stable messages instead of warnings.
//!
//! What it checks, in order (a failure that makes later checks meaningless stops them):
//! 1. `reset(Some(seed))` succeeds and returns an observation of the right length, finite
//!    and inside the observation space.
//! 2. A rollout of `steps` steps with actions sampled from the action space: every step
//!    succeeds, observations have the right length, are finite and inside the space,
//!    rewards are finite, and `reset(None)` works after each episode end.
//! 3. Determinism: the same seed and actions give the same observations, rewards,
//!    statuses and infos.
//! 4. Seeding (unless `seed_sensitive` is off): different seeds give different rollouts,
//!    and `reset(None)` continues the stream instead of restarting it.
//! 5. `reset`/`step` agree with `reset_into`/`step_into`.
//! 6. An action outside the action space is rejected with an error.
//! 7. The spaces did not change while stepping.
//! 8. Every declared render mode renders a frame of its kind (non-empty text, an RGB
//!    image with `width * height * 3` bytes).

use std::fmt;

use crate::env::{Action, Env, Info, Render, RenderMode, Status};
use crate::numpy_random::Generator;
use crate::space::Space;

/// Which call produced an observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Call {
    /// `reset`.
    Reset,
    /// `step`.
    Step,
}

impl fmt::Display for Call {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Call::Reset => "reset",
            Call::Step => "step",
        })
    }
}

/// "reset", "reset after step k" or "step k".
fn at(call: Call, step: usize) -> String {
    match (call, step) {
        (Call::Reset, 0) => "reset".into(),
        (Call::Reset, k) => format!("reset after step {k}"),
        (Call::Step, k) => format!("step {k}"),
    }
}

/// One problem found by [`check_env`]. `step` numbers count `step` calls from the start
/// of a rollout (1-based, across episodes).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Finding {
    /// The first `reset` failed.
    #[error("reset(Some({seed})) failed: {error}")]
    ResetFailed {
        /// The seed.
        seed: u64,
        /// The error message.
        error: String,
    },
    /// An observation of the wrong length.
    #[error(
        "{call} returned an observation of length {found}, expected {expected} (the observation space's buffer length)"
    )]
    ObsLength {
        /// Which call.
        call: Call,
        /// Required length.
        expected: usize,
        /// Returned length.
        found: usize,
    },
    /// A NaN or infinite observation element.
    #[error("{} returned a non-finite observation element {value} at index {index}", at(*call, *step))]
    NonFiniteObservation {
        /// Which call.
        call: Call,
        /// Steps taken before (reset) or including (step) this call.
        step: usize,
        /// Element index.
        index: usize,
        /// The value.
        value: f32,
    },
    /// An observation outside the observation space.
    #[error("{} returned the observation {obs:?}, outside the observation space {space}", at(*call, *step))]
    ObsOutsideSpace {
        /// Which call.
        call: Call,
        /// Steps taken before (reset) or including (step) this call.
        step: usize,
        /// The observation.
        obs: Vec<f32>,
        /// The observation space.
        space: String,
    },
    /// A NaN or infinite reward.
    #[error("step {step} returned a non-finite reward {reward}")]
    NonFiniteReward {
        /// Step number.
        step: usize,
        /// The reward.
        reward: f64,
    },
    /// `step` failed on an action sampled from the action space.
    #[error("step {step} failed on the action {action:?} sampled from the action space: {error}")]
    StepFailed {
        /// Step number.
        step: usize,
        /// The action.
        action: Action,
        /// The error message.
        error: String,
    },
    /// `reset(None)` failed after an episode ended.
    #[error("reset(None) after the episode ended at step {step} failed: {error}")]
    ResetAfterEpisodeFailed {
        /// Step that ended the episode.
        step: usize,
        /// The error message.
        error: String,
    },
    /// Two `reset(Some(seed))` calls gave different observations or infos.
    #[error(
        "reset(Some({seed})) is not deterministic: two calls gave different observations or infos"
    )]
    ResetNotDeterministic {
        /// The seed.
        seed: u64,
    },
    /// Two rollouts with the same seed and actions diverged.
    #[error(
        "step {step} is not deterministic: with seed {seed} and the same actions two rollouts differ (observation, reward, status or info)"
    )]
    StepNotDeterministic {
        /// The seed.
        seed: u64,
        /// First step that differs.
        step: usize,
    },
    /// Rollouts with different seeds were identical.
    #[error("the seed is ignored: rollouts with seeds {seeds:?} are identical")]
    SeedIgnored {
        /// The seeds tried.
        seeds: Vec<u64>,
    },
    /// `reset(None)` restarted the stream of the last seed.
    #[error(
        "reset(None) after reset(Some({seed})) restarted the same episode: None must continue the random stream"
    )]
    UnseededResetRestarts {
        /// The seed.
        seed: u64,
    },
    /// `reset` and `reset_into` disagree.
    #[error("reset and reset_into disagree for seed {seed} (observation or info)")]
    ResetIntoMismatch {
        /// The seed.
        seed: u64,
    },
    /// `step` and `step_into` disagree.
    #[error("step and step_into disagree at step {step} (observation, reward, status or info)")]
    StepIntoMismatch {
        /// First step that differs.
        step: usize,
    },
    /// An action outside the action space was accepted.
    #[error(
        "step accepted the action {action:?} outside the action space {space}, expected an error"
    )]
    InvalidActionAccepted {
        /// The action.
        action: Action,
        /// The action space.
        space: String,
    },
    /// A space changed while stepping.
    #[error("the {which} space changed while stepping, from {before} to {after}")]
    SpaceChanged {
        /// `"observation"` or `"action"`.
        which: &'static str,
        /// The space before.
        before: String,
        /// The space after.
        after: String,
    },
    /// A declared render mode failed.
    #[error("render({mode}) failed although {mode} is declared in render_modes: {error}")]
    RenderFailed {
        /// The mode.
        mode: RenderMode,
        /// The error message.
        error: String,
    },
    /// A render returned a frame of another mode.
    #[error("render({mode}) returned a frame of mode {found}")]
    RenderWrongKind {
        /// The mode asked for.
        mode: RenderMode,
        /// The mode of the frame.
        found: RenderMode,
    },
    /// An RGB frame with a bad size.
    #[error(
        "render(rgb_array) returned {len} bytes for a {width}x{height} image, expected a non-empty image with width * height * 3 = {expected} bytes"
    )]
    RenderBadImage {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes returned.
        len: usize,
        /// Bytes expected.
        expected: usize,
    },
    /// An empty text frame.
    #[error("render(ansi) returned an empty string")]
    RenderEmptyText,
}

/// Options of [`check_env`].
#[derive(Clone, Debug, PartialEq)]
pub struct CheckOptions {
    /// Seed of the rollouts (Gymnasium's checker uses 123).
    pub seed: u64,
    /// Steps per rollout.
    pub steps: usize,
    /// Whether the env is expected to use its seed (turn off for envs without randomness,
    /// such as [`InfiniteEnv`](crate::testing::InfiniteEnv)).
    pub seed_sensitive: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            seed: 123,
            steps: 100,
            seed_sensitive: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Event {
    Reset(Vec<u32>, Info),
    Step(Vec<u32>, u64, Status, Info),
}

fn bits(obs: &[f32]) -> Vec<u32> {
    obs.iter().map(|x| x.to_bits()).collect()
}

#[derive(Clone, Copy, PartialEq)]
enum Api {
    Allocating,
    Into,
}

struct Rollout {
    events: Vec<Event>,
    /// Whether the rollout was cut short by a failure.
    fatal: bool,
}

/// Checks one observation; returns whether it was usable (right length).
fn check_obs(
    space: &Space,
    call: Call,
    step: usize,
    obs: &[f32],
    findings: &mut Vec<Finding>,
    seen: &mut Seen,
) -> bool {
    let expected = space.buffer_len();
    if obs.len() != expected {
        findings.push(Finding::ObsLength {
            call,
            expected,
            found: obs.len(),
        });
        return false;
    }
    if let Some(index) = obs.iter().position(|x| !x.is_finite()) {
        if !seen.non_finite_obs {
            seen.non_finite_obs = true;
            findings.push(Finding::NonFiniteObservation {
                call,
                step,
                index,
                value: obs[index],
            });
        }
    } else if !space.contains_buffer(obs) && !seen.outside {
        seen.outside = true;
        findings.push(Finding::ObsOutsideSpace {
            call,
            step,
            obs: obs.to_vec(),
            space: space.to_string(),
        });
    }
    true
}

#[derive(Default)]
struct Seen {
    non_finite_obs: bool,
    outside: bool,
    non_finite_reward: bool,
}

fn do_reset<E: Env + ?Sized>(
    env: &mut E,
    seed: Option<u64>,
    api: Api,
) -> crate::error::Result<(Vec<f32>, Info)> {
    match api {
        Api::Allocating => env.reset(seed),
        Api::Into => {
            let mut obs = vec![0.0; env.observation_space().buffer_len()];
            let mut info = Info::new();
            env.reset_into(seed, &mut obs, &mut info)?;
            Ok((obs, info))
        }
    }
}

/// One rollout; findings are recorded only when `findings` is given.
fn rollout<E: Env + ?Sized>(
    env: &mut E,
    obs_space: &Space,
    act_space: &Space,
    seed: Option<u64>,
    action_seed: u64,
    steps: usize,
    stop_at_end: bool,
    api: Api,
    findings: Option<&mut Vec<Finding>>,
) -> Rollout {
    let mut scratch = Vec::new();
    let findings_ref = findings.unwrap_or(&mut scratch);
    let mut seen = Seen::default();
    let mut events = Vec::with_capacity(steps + 8);
    let mut arng = Generator::new(u128::from(action_seed));
    let (obs, info) = match do_reset(env, seed, api) {
        Ok(x) => x,
        Err(e) => {
            findings_ref.push(Finding::ResetFailed {
                seed: seed.unwrap_or(0),
                error: e.to_string(),
            });
            return Rollout {
                events,
                fatal: true,
            };
        }
    };
    if !check_obs(obs_space, Call::Reset, 0, &obs, findings_ref, &mut seen) {
        return Rollout {
            events,
            fatal: true,
        };
    }
    events.push(Event::Reset(bits(&obs), info));
    let mut obs_buf = vec![0.0; obs_space.buffer_len()];
    for step in 1..=steps {
        let action = act_space.sample(&mut arng);
        let result = match api {
            Api::Allocating => env
                .step(action.as_ref())
                .map(|s| (s.obs, s.reward, s.status, s.info)),
            Api::Into => {
                let mut info = Info::new();
                env.step_into(action.as_ref(), &mut obs_buf, &mut info)
                    .map(|s| (obs_buf.clone(), s.reward, s.status, info))
            }
        };
        let (obs, reward, status, info) = match result {
            Ok(x) => x,
            Err(e) => {
                findings_ref.push(Finding::StepFailed {
                    step,
                    action,
                    error: e.to_string(),
                });
                return Rollout {
                    events,
                    fatal: true,
                };
            }
        };
        if !check_obs(obs_space, Call::Step, step, &obs, findings_ref, &mut seen) {
            return Rollout {
                events,
                fatal: true,
            };
        }
        if !reward.is_finite() && !seen.non_finite_reward {
            seen.non_finite_reward = true;
            findings_ref.push(Finding::NonFiniteReward { step, reward });
        }
        events.push(Event::Step(bits(&obs), reward.to_bits(), status, info));
        if status.is_done() {
            if stop_at_end {
                break;
            }
            match do_reset(env, None, api) {
                Ok((obs, info)) => {
                    if !check_obs(obs_space, Call::Reset, step, &obs, findings_ref, &mut seen) {
                        return Rollout {
                            events,
                            fatal: true,
                        };
                    }
                    events.push(Event::Reset(bits(&obs), info));
                }
                Err(e) => {
                    findings_ref.push(Finding::ResetAfterEpisodeFailed {
                        step,
                        error: e.to_string(),
                    });
                    return Rollout {
                        events,
                        fatal: true,
                    };
                }
            }
        }
    }
    Rollout {
        events,
        fatal: false,
    }
}

/// The step number of event `i` of a rollout (steps up to and including it).
fn step_of(events: &[Event], i: usize) -> usize {
    events[..=i]
        .iter()
        .filter(|e| matches!(e, Event::Step(..)))
        .count()
}

fn first_difference(a: &[Event], b: &[Event]) -> Option<usize> {
    let n = a.len().min(b.len());
    (0..n)
        .find(|&i| a[i] != b[i])
        .or(if a.len() != b.len() { Some(n) } else { None })
}

/// An action that is certainly outside `space`: one past the end for discrete spaces, a
/// wrong-length vector for boxes and multi-discrete spaces, 2s for bits.
fn invalid_action(space: &Space) -> Option<Action> {
    match space {
        Space::Discrete(d) => d
            .start()
            .checked_add(d.n() as i64)
            .filter(|_| d.n() <= i64::MAX as u64)
            .map(Action::Discrete),
        Space::Box(b) => Some(Action::Continuous(vec![0.0; b.len() + 1])),
        Space::MultiDiscrete(m) => Some(Action::MultiDiscrete(vec![0; m.len() + 1])),
        Space::MultiBinary(m) => Some(Action::MultiDiscrete(vec![2; m.n()])),
    }
}

/// Checks `env` against the Env contract; an empty list means no problem was found.
pub fn check_env<E: Env + ?Sized>(env: &mut E, options: &CheckOptions) -> Vec<Finding> {
    let mut findings = Vec::new();
    let obs_space = env.observation_space().clone();
    let act_space = env.action_space().clone();
    let seed = options.seed;
    let steps = options.steps;

    // 1-2. The reference rollout, with every per-value check.
    let a = rollout(
        env,
        &obs_space,
        &act_space,
        Some(seed),
        seed,
        steps,
        false,
        Api::Allocating,
        Some(&mut findings),
    );
    if matches!(findings.first(), Some(Finding::ResetFailed { .. })) {
        return findings;
    }
    if !a.fatal {
        // 3. Determinism.
        let b = rollout(
            env,
            &obs_space,
            &act_space,
            Some(seed),
            seed,
            steps,
            false,
            Api::Allocating,
            None,
        );
        let deterministic = match first_difference(&a.events, &b.events) {
            None => true,
            Some(0) => {
                findings.push(Finding::ResetNotDeterministic { seed });
                false
            }
            Some(i) => {
                findings.push(Finding::StepNotDeterministic {
                    seed,
                    step: step_of(&b.events, i.min(b.events.len().saturating_sub(1))).max(1),
                });
                false
            }
        };
        if deterministic {
            // 4. Seeding.
            if options.seed_sensitive {
                let others: Vec<u64> = (1..=3).map(|k| seed.wrapping_add(k)).collect();
                let all_same = others.iter().all(|&s| {
                    rollout(
                        env,
                        &obs_space,
                        &act_space,
                        Some(s),
                        seed,
                        steps,
                        false,
                        Api::Allocating,
                        None,
                    )
                    .events
                        == a.events
                });
                if all_same {
                    let mut seeds = vec![seed];
                    seeds.extend(others);
                    findings.push(Finding::SeedIgnored { seeds });
                } else {
                    let first = rollout(
                        env,
                        &obs_space,
                        &act_space,
                        Some(seed),
                        seed,
                        steps,
                        true,
                        Api::Allocating,
                        None,
                    );
                    let next = rollout(
                        env,
                        &obs_space,
                        &act_space,
                        None,
                        seed,
                        steps,
                        true,
                        Api::Allocating,
                        None,
                    );
                    if !first.fatal && !next.fatal && first.events == next.events {
                        findings.push(Finding::UnseededResetRestarts { seed });
                    }
                }
            }
            // 5. Allocating and in-place APIs agree.
            let c = rollout(
                env,
                &obs_space,
                &act_space,
                Some(seed),
                seed,
                steps,
                false,
                Api::Into,
                None,
            );
            match first_difference(&a.events, &c.events) {
                None => {}
                Some(0) => findings.push(Finding::ResetIntoMismatch { seed }),
                Some(i) => findings.push(Finding::StepIntoMismatch {
                    step: step_of(&a.events, i.min(a.events.len() - 1)).max(1),
                }),
            }
        }
    }

    // 6. Out-of-space actions are rejected.
    if let Some(bad) = invalid_action(&act_space)
        && env.reset(Some(seed)).is_ok()
        && env.step(bad.as_ref()).is_ok()
    {
        findings.push(Finding::InvalidActionAccepted {
            action: bad,
            space: act_space.to_string(),
        });
    }

    // 7. Spaces are stable.
    for (which, before, after) in [
        ("observation", &obs_space, env.observation_space()),
        ("action", &act_space, env.action_space()),
    ] {
        if before != after {
            findings.push(Finding::SpaceChanged {
                which,
                before: before.to_string(),
                after: after.to_string(),
            });
        }
    }

    // 8. Render modes.
    let modes = env.render_modes().to_vec();
    if !modes.is_empty() && env.reset(Some(seed)).is_ok() {
        for mode in modes {
            match env.render(mode) {
                Err(e) => findings.push(Finding::RenderFailed {
                    mode,
                    error: e.to_string(),
                }),
                Ok(frame) if frame.mode() != mode => findings.push(Finding::RenderWrongKind {
                    mode,
                    found: frame.mode(),
                }),
                Ok(Render::Ansi(text)) if text.is_empty() => {
                    findings.push(Finding::RenderEmptyText)
                }
                Ok(Render::RgbArray {
                    width,
                    height,
                    data,
                }) => {
                    let expected = width as usize * height as usize * 3;
                    if expected == 0 || data.len() != expected {
                        findings.push(Finding::RenderBadImage {
                            width,
                            height,
                            len: data.len(),
                            expected,
                        });
                    }
                }
                Ok(_) => {}
            }
        }
    }
    findings
}
