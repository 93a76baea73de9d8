//! Scaffolding shared by the algorithm test files (`mod common;` in each): the truncation
//! test on an env whose observation moves ([`PhaseEnv`]), the determinism and resume checks, the CartPole
//! threshold window, the lecture's grid world with exploring starts, and an env wrapper
//! recording the observations an agent sees (for the normalisation statistics). Each check
//! takes a closure that trains, so that every algorithm runs it with its own config.

// Each test file uses a different subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rlforge_agents::tabular::TabularReport;
use rlforge_agents::train::{Control, RunOptions, TrainResult, UpdateMetrics};
use rlforge_agents::{AgentsError, Result};
use rlforge_core::testing::InfiniteEnv;
use rlforge_core::wrappers::TimeLimit;
use rlforge_core::{ActionRef, Env, Info, RunningMeanStd, Space, StepInfo};
use rlforge_envs::toy_text::{MdpEnv, ObsEncoding};
use rlforge_mdp::GridWorld;
use rlforge_mdp::grid::preset_source;

/// The metrics without their wall-clock part, for bit-identical comparisons.
pub fn strip(h: &[UpdateMetrics]) -> Vec<UpdateMetrics> {
    h.iter().map(UpdateMetrics::deterministic_part).collect()
}

/// A fresh scratch directory `rlforge-<name>-<pid>` under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rlforge-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A callback stopping the run after update `k`.
pub fn stop_at(k: u64) -> impl FnMut(&UpdateMetrics) -> Control {
    move |m: &UpdateMetrics| {
        if m.update == k {
            Control::Stop
        } else {
            Control::Continue
        }
    }
}

// ---------------------------------------------------------------------------------------
// An env that runs forever
// ---------------------------------------------------------------------------------------

/// SB3's `InfiniteEnv` (reward 1 forever, constant observation) under an 8-step time limit
/// (for tests that need an env that runs forever).
pub fn infinite(_: usize) -> Result<Box<dyn Env>> {
    Ok(Box::new(
        TimeLimit::new(InfiniteEnv::new(), 8).map_err(AgentsError::from)?,
    ))
}

// ---------------------------------------------------------------------------------------
// Truncation with an observation that moves: what is bootstrapped from is visible
// ---------------------------------------------------------------------------------------

/// Phases of [`PhaseEnv`].
pub const PHASES: usize = 4;
/// [`PhaseEnv`]'s reward in each phase.
pub const PHASE_REWARDS: [f64; PHASES] = [1.0, 0.0, 0.5, 0.0];
/// The time limit over [`PhaseEnv`]: 7 steps see phases 0, 1, 2, 3, 0, 1, 2; the reset
/// observation is phase 0, the last step's observation before stepping phase 2, and the
/// final observation (after the 7th step) phase 3: three different bootstraps.
pub const PHASE_LIMIT: u64 = 7;
/// The discount of the phase tests.
pub const PHASE_GAMMA: f64 = 0.9;

/// A cycle of [`PHASES`] phases that never terminates: the observation is the phase one-hot,
/// the reward [`PHASE_REWARDS`] of the phase stepped from, actions are ignored, reset goes
/// to phase 0.
pub struct PhaseEnv {
    obs_space: Space,
    act_space: Space,
    phase: usize,
}

impl PhaseEnv {
    pub fn new() -> Self {
        Self {
            obs_space: Space::box_f32(&[0.0; PHASES], &[1.0; PHASES]).unwrap(),
            act_space: Space::discrete(2).unwrap(),
            phase: 0,
        }
    }
    fn write(&self, obs: &mut [f32]) {
        obs.fill(0.0);
        obs[self.phase] = 1.0;
    }
}

impl Env for PhaseEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(
        &mut self,
        _seed: Option<u64>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        self.phase = 0;
        self.write(obs);
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        self.act_space.check_action(action)?;
        let reward = PHASE_REWARDS[self.phase];
        self.phase = (self.phase + 1) % PHASES;
        self.write(obs);
        Ok(StepInfo::new(reward, rlforge_core::Status::Running))
    }
}

/// [`PhaseEnv`] under the [`PHASE_LIMIT`]-step time limit.
pub fn phase_env(_: usize) -> Result<Box<dyn Env>> {
    Ok(Box::new(
        TimeLimit::new(PhaseEnv::new(), PHASE_LIMIT).map_err(AgentsError::from)?,
    ))
}

/// What the value target of the truncated last step bootstraps from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bootstrap {
    /// V(final observation): right.
    Final,
    /// V(the autoreset's observation): a collector bug.
    Reset,
    /// V(the observation before the last step): another.
    PreStep,
    /// Nothing (truncation treated as termination, SB3 issue #633): the negative control.
    None,
}

/// The values the critic converges to on the phase env (episodes whole in every rollout)
/// when its targets are λ-returns (λ = 0: TD(0); 1: Monte Carlo) whose truncated last step
/// bootstraps as `rule` says: the fixed point V(p) = mean over the visits of phase p of
/// the λ-return, found by damped iteration. For [`Bootstrap::Final`] it is the exact
/// infinite-horizon value of the cycle for every λ.
pub fn phase_fixed_point(lambda: f64, rule: Bootstrap) -> [f64; PHASES] {
    let g = PHASE_GAMMA;
    let t_max = PHASE_LIMIT as usize;
    let phase = |t: usize| t % PHASES;
    let mut v = [0.0f64; PHASES];
    for _ in 0..20_000 {
        let mut ret = vec![0.0f64; t_max];
        for t in (0..t_max).rev() {
            let r = PHASE_REWARDS[phase(t)];
            ret[t] = if t == t_max - 1 {
                r + g * match rule {
                    Bootstrap::Final => v[phase(t_max)],
                    Bootstrap::Reset => v[0],
                    Bootstrap::PreStep => v[phase(t)],
                    Bootstrap::None => 0.0,
                }
            } else {
                r + g * ((1.0 - lambda) * v[phase(t + 1)] + lambda * ret[t + 1])
            };
        }
        for (p, vp) in v.iter_mut().enumerate() {
            let visits: Vec<f64> = (0..t_max)
                .filter(|&t| phase(t) == p)
                .map(|t| ret[t])
                .collect();
            let mean = visits.iter().sum::<f64>() / visits.len() as f64;
            *vp = 0.5 * *vp + 0.5 * mean;
        }
    }
    v
}

/// The infinite-horizon value of each phase: Σ_j γ^j r(p + j) / (1 − γ^P).
pub fn phase_values_exact() -> [f64; PHASES] {
    let g = PHASE_GAMMA;
    let mut v = [0.0; PHASES];
    for (p, vp) in v.iter_mut().enumerate() {
        let cycle: f64 = (0..PHASES)
            .map(|j| g.powi(j as i32) * PHASE_REWARDS[(p + j) % PHASES])
            .sum();
        *vp = cycle / (1.0 - g.powi(PHASES as i32));
    }
    v
}

/// The critic's V of every phase after `train` (given the run options with the
/// [`phase_env`] factory).
pub fn phase_values(train: impl FnOnce(RunOptions<'_>) -> TrainResult) -> [f64; PHASES] {
    let opts = RunOptions {
        env_factory: Some(&phase_env),
        ..RunOptions::default()
    };
    let mut r = train(opts);
    let mut out = [0.0; PHASES];
    for (p, o) in out.iter_mut().enumerate() {
        let mut obs = [0.0f32; PHASES];
        obs[p] = 1.0;
        let mut v = [0.0f32];
        r.policy.values(&obs, 1, &mut v).unwrap();
        *o = v[0] as f64;
    }
    out
}

fn max_diff(a: &[f64; PHASES], b: &[f64; PHASES]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The truncation test on [`PhaseEnv`], whose observation differs at the three places a
/// collector could bootstrap from: `values(handle_timeout)` is the critic's V per phase
/// trained with λ-returns of `lambda` (γ = [`PHASE_GAMMA`], every rollout of whole
/// episodes). With truncations bootstrapped, V must be the exact infinite-horizon value of
/// every phase within `tol`; bootstrapping from the reset or the pre-step observation would
/// converge more than `3 tol` away from it (checked here on the fixed points), so either
/// bug fails. The negative control (truncation as termination) must converge to its own
/// fixed point within `tol`.
pub fn assert_truncation_bootstrap(
    name: &str,
    lambda: f64,
    tol: f64,
    values: impl Fn(bool) -> [f64; PHASES],
) {
    let exact = phase_values_exact();
    let right = phase_fixed_point(lambda, Bootstrap::Final);
    assert!(max_diff(&right, &exact) < 1e-9, "{right:?} vs {exact:?}");
    for bug in [Bootstrap::Reset, Bootstrap::PreStep] {
        let d = max_diff(&phase_fixed_point(lambda, bug), &exact);
        assert!(
            d > 3.0 * tol,
            "{name}: {bug:?} is only {d} from the right values"
        );
    }
    let control = phase_fixed_point(lambda, Bootstrap::None);
    let good = values(true);
    let bad = values(false);
    eprintln!(
        "{name}: V with bootstrap {good:.3?} (exact {exact:.3?}), without {bad:.3?} \
         (its fixed point {control:.3?})"
    );
    assert!(
        max_diff(&good, &exact) < tol,
        "{name}: V = {good:?}, expected {exact:?} within {tol}"
    );
    assert!(
        max_diff(&bad, &control) < tol,
        "{name}: negative control V = {bad:?}, expected its fixed point {control:?} within {tol}"
    );
}

// ---------------------------------------------------------------------------------------
// Determinism and resume
// ---------------------------------------------------------------------------------------

/// `train(seed, env_threads)` twice at one thread and once at two gives bit-identical
/// weights and metrics, and `seed + 1` different weights. Returns the first run.
pub fn assert_bit_identical(
    name: &str,
    seed: u64,
    train: impl Fn(u64, usize) -> TrainResult,
) -> TrainResult {
    let a = train(seed, 1);
    let b = train(seed, 1);
    let threaded = train(seed, 2);
    assert_eq!(a.params_hash(), b.params_hash(), "{name}");
    assert_eq!(a.params_hash(), threaded.params_hash(), "{name}");
    assert_eq!(strip(&a.history), strip(&b.history), "{name}");
    assert_eq!(strip(&a.history), strip(&threaded.history), "{name}");
    let other = train(seed + 1, 1);
    assert_ne!(a.params_hash(), other.params_hash(), "{name}");
    a
}

/// The three runs of a resume check.
pub struct Resumed {
    /// The run that never stopped.
    pub full: TrainResult,
    /// The run stopped after the checkpoint.
    pub part: TrainResult,
    /// The run resumed from that checkpoint.
    pub resumed: TrainResult,
}

/// `train(options)` must write its checkpoints to `checkpoint` with a boundary at update
/// `stop`: a run stopped there by the callback and resumed from the checkpoint ends with
/// the weights of a run that never stopped, and its metrics are the rest of that run's.
pub fn assert_resume_is_bit_identical(
    name: &str,
    checkpoint: &Path,
    stop: u64,
    train: impl Fn(RunOptions<'_>) -> TrainResult,
) -> Resumed {
    let full = train(RunOptions::default());
    let mut cb = stop_at(stop);
    let part = train(RunOptions {
        callback: Some(&mut cb),
        ..RunOptions::default()
    });
    assert!(part.stopped_early && part.updates == stop, "{name}");
    let resumed = train(RunOptions {
        resume_from: Some(checkpoint.to_path_buf()),
        ..RunOptions::default()
    });
    assert_eq!(resumed.updates, full.updates, "{name}");
    assert_eq!(resumed.params_hash(), full.params_hash(), "{name}");
    assert_eq!(
        strip(&resumed.history),
        strip(&full.history[stop as usize..]),
        "{name}"
    );
    Resumed {
        full,
        part,
        resumed,
    }
}

// ---------------------------------------------------------------------------------------
// CartPole threshold
// ---------------------------------------------------------------------------------------

/// CartPole-v1's registry threshold.
pub const CARTPOLE_THRESHOLD: f64 = 475.0;

/// Adds `m`'s finished episodes to `window`; whether the mean of the last 100 training
/// episodes has reached [`CARTPOLE_THRESHOLD`].
pub fn mean_100_reached(window: &mut Vec<f64>, m: &UpdateMetrics) -> bool {
    window.extend(&m.episode_returns);
    let k = window.len().saturating_sub(100);
    window.len() >= 100 && window[k..].iter().sum::<f64>() / 100.0 >= CARTPOLE_THRESHOLD
}

// ---------------------------------------------------------------------------------------
// The lecture's 3x4 grid world
// ---------------------------------------------------------------------------------------

/// The lecture's 3x4 world with every free cell a start cell (exploring starts, so every
/// state is visited; the optimal policy and V^π do not depend on the start distribution),
/// one-hot observations.
pub fn lecture_grid() -> MdpEnv {
    let src = preset_source("lecture-3x4").unwrap();
    let (header, map) = src.split_once("---\n").unwrap();
    let text = format!("{header}---\n{}", map.replace('.', "S"));
    MdpEnv::from_grid(&GridWorld::parse(&text).unwrap())
        .unwrap()
        .with_encoding(ObsEncoding::OneHot)
        .unwrap()
}

/// [`lecture_grid`] under a 100-step time limit, as an env factory.
pub fn lecture_grid_factory(_: usize) -> Result<Box<dyn Env>> {
    Ok(Box::new(
        TimeLimit::new(lecture_grid(), 100).map_err(AgentsError::from)?,
    ))
}

/// The contract's grid-world check: at least 8 states compared, the greedy policy equals
/// value iteration's wherever there is no tie, and the critic is within 0.05 of the exact
/// `V^π` of the learned policy.
pub fn assert_matches_exact(name: &str, r: &TabularReport) {
    eprintln!(
        "{name}: {} states compared ({} ties), mismatches {:?}, critic max error {:.4} at state {}",
        r.compared.len(),
        r.ties.len(),
        r.greedy_mismatches,
        r.critic_max_error,
        r.critic_worst_state
    );
    assert!(r.compared.len() >= 8, "{name}: {:?}", r.compared);
    assert!(r.greedy_matches(), "{name}: {:?}", r.greedy_mismatches);
    assert!(
        r.critic_max_error <= 0.05,
        "{name}: critic {:?} vs exact {:?}",
        r.critic,
        r.exact_v
    );
}

// ---------------------------------------------------------------------------------------
// Observations seen, for the normalisation statistics
// ---------------------------------------------------------------------------------------

/// Wraps an env and appends to a shared list every observation an agent on a `SameStep`
/// vector env sees: those of `reset` and of steps that do not end the episode (after an
/// episode's last step the vector env shows the autoreset's observation instead).
pub struct Recorder {
    inner: Box<dyn Env>,
    seen: Arc<Mutex<Vec<f32>>>,
}

impl Recorder {
    /// Records `inner`'s observations into `seen`.
    pub fn new(inner: Box<dyn Env>, seen: Arc<Mutex<Vec<f32>>>) -> Self {
        Self { inner, seen }
    }
}

impl Env for Recorder {
    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        self.inner.reset_into(seed, obs, info)?;
        self.seen.lock().unwrap().extend_from_slice(obs);
        Ok(())
    }
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        let step = self.inner.step_into(action, obs, info)?;
        if !step.status.is_done() {
            self.seen.lock().unwrap().extend_from_slice(obs);
        }
        Ok(step)
    }
}

/// `rms` holds the statistics of the rows of `seen` (`dim` values each), merged with
/// Gymnasium's prior (mean 0, variance 1, pseudo-count 1e-4): ground truth from a two-pass
/// mean and population variance, merged with the prior independently.
pub fn assert_statistics_of(name: &str, rms: &RunningMeanStd, seen: &[f32], dim: usize) {
    let n = (seen.len() / dim) as f64;
    assert!(n > 0.0, "{name}: nothing recorded");
    let c = rlforge_core::running_stats::RMS_INITIAL_COUNT;
    let tot = c + n;
    assert!(
        (rms.count - tot).abs() < 1e-6,
        "{name}: count {} vs {tot} observations",
        rms.count
    );
    for j in 0..dim {
        let xs = seen.chunks_exact(dim).map(|r| r[j] as f64);
        let m = xs.clone().sum::<f64>() / n;
        let v = xs.map(|x| (x - m) * (x - m)).sum::<f64>() / n;
        let mean = m * n / tot;
        let var = (c + v * n + m * m * c * n / tot) / tot;
        assert!(
            (rms.mean[j] - mean).abs() <= 1e-9 * (1.0 + mean.abs()),
            "{name}: mean[{j}] {} vs {mean}",
            rms.mean[j]
        );
        assert!(
            (rms.var[j] - var).abs() <= 1e-8 * (1.0 + var),
            "{name}: var[{j}] {} vs {var}",
            rms.var[j]
        );
    }
}
