use super::*;
use crate::env::{ActionRef, Info, StepInfo};
use crate::numpy_random::Generator;
use crate::rng::Rng;
use crate::testing::{IdentityEnv, reseed};
use crate::wrappers::TimeLimit;

/// Observation `[t]` (steps into the episode), reward `t`, terminates at step `len`.
#[derive(Debug, Clone)]
struct CounterEnv {
    obs_space: Space,
    act_space: Space,
    len: u64,
    t: u64,
}

impl CounterEnv {
    fn new(len: u64) -> Self {
        Self {
            obs_space: Space::box_uniform(0.0, 100.0, &[1]).unwrap(),
            act_space: Space::discrete(2).unwrap(),
            len,
            t: 0,
        }
    }
}

impl Env for CounterEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(&mut self, _: Option<u64>, obs: &mut [f32], _: &mut Info) -> Result<()> {
        self.t = 0;
        obs[0] = 0.0;
        Ok(())
    }
    fn step_into(&mut self, a: ActionRef<'_>, obs: &mut [f32], _: &mut Info) -> Result<StepInfo> {
        self.act_space.check_action(a)?;
        if a.discrete()? == 1 && self.len == 99 {
            panic!("CounterEnv(99) panics on action 1");
        }
        self.t += 1;
        obs[0] = self.t as f32;
        let status = if self.t >= self.len {
            Status::Terminated
        } else {
            Status::Running
        };
        Ok(StepInfo::new(self.t as f64, status))
    }
}

/// A noisy 2-D random walk with continuous actions that terminates on leaving the unit
/// box: episode lengths vary, so autoresets happen at different times in different envs.
#[derive(Debug, Clone)]
struct WalkEnv {
    obs_space: Space,
    act_space: Space,
    x: [f32; 2],
    rng: Generator,
}

impl WalkEnv {
    fn new() -> Self {
        Self {
            obs_space: Space::box_uniform(-2.0, 2.0, &[2]).unwrap(),
            act_space: Space::box_uniform(-1.0, 1.0, &[2]).unwrap(),
            x: [0.0; 2],
            rng: Generator::unseeded(),
        }
    }
}

impl Env for WalkEnv {
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32], info: &mut Info) -> Result<()> {
        reseed(&mut self.rng, seed);
        self.x = [
            self.rng.uniform(-0.5, 0.5) as f32,
            self.rng.uniform(-0.5, 0.5) as f32,
        ];
        obs.copy_from_slice(&self.x);
        info.insert("reset", true);
        Ok(())
    }
    fn step_into(
        &mut self,
        a: ActionRef<'_>,
        obs: &mut [f32],
        info: &mut Info,
    ) -> Result<StepInfo> {
        self.act_space.check_action(a)?;
        let a = a.continuous()?;
        for i in 0..2 {
            self.x[i] += 0.2 * a[i] + 0.1 * self.rng.standard_normal() as f32;
        }
        obs.copy_from_slice(&self.x);
        let out = self.x.iter().any(|v| v.abs() > 1.0);
        if out {
            info.insert("left_at", self.x[0] as f64);
        }
        Ok(StepInfo::new(
            -(self.x[0] as f64).abs(),
            if out {
                Status::Terminated
            } else {
                Status::Running
            },
        ))
    }
}

fn counter_envs(lens: &[u64]) -> Vec<CounterEnv> {
    lens.iter().map(|&l| CounterEnv::new(l)).collect()
}

#[test]
fn next_step_autoreset_follows_gymnasium() {
    let mut v = SyncVectorEnv::new(counter_envs(&[2, 3]), AutoresetMode::NextStep).unwrap();
    assert_eq!(
        v.step(ActionsRef::Discrete(&[0, 0])),
        Err(CoreError::StepBeforeReset)
    );
    v.reset(Some(0)).unwrap();
    assert_eq!(v.observations(), [0.0, 0.0]);
    use Status::*;
    // (obs, reward, status) per env, per step: env 0 has episodes of 2, env 1 of 3.
    let want = [
        ([1.0, 1.0], [1.0, 1.0], [Running, Running]),
        ([2.0, 2.0], [2.0, 2.0], [Terminated, Running]),
        ([0.0, 3.0], [0.0, 3.0], [Running, Terminated]),
        ([1.0, 0.0], [1.0, 0.0], [Running, Running]),
        ([2.0, 1.0], [2.0, 1.0], [Terminated, Running]),
    ];
    for (obs, rew, st) in want {
        v.step(ActionsRef::Discrete(&[0, 0])).unwrap();
        assert_eq!(v.observations(), obs);
        assert_eq!(v.rewards(), rew);
        assert_eq!(v.statuses(), st);
        assert_eq!(v.final_mask(), [false, false]);
        for i in 0..2 {
            // Reset steps are exactly those with obs 0 after a step.
            assert_eq!(v.reset_mask()[i], obs[i] == 0.0);
            if st[i].is_done() {
                let len = if i == 0 { 2.0 } else { 3.0 };
                // 1 + 2 (+ 3): the reset step's reward 0 is not part of any episode.
                assert_eq!(v.episode_returns()[i], len * (len + 1.0) / 2.0);
                assert_eq!(v.episode_lengths()[i], len as u64);
            }
        }
    }
}

#[test]
fn same_step_autoreset_keeps_the_final_observation() {
    let mut v = SyncVectorEnv::new(counter_envs(&[2, 3]), AutoresetMode::SameStep).unwrap();
    v.reset(None).unwrap();
    use Status::*;
    let want = [
        ([1.0, 1.0], [1.0, 1.0], [Running, Running]),
        ([0.0, 2.0], [2.0, 2.0], [Terminated, Running]),
        ([1.0, 0.0], [1.0, 3.0], [Running, Terminated]),
        ([0.0, 1.0], [2.0, 1.0], [Terminated, Running]),
    ];
    for (obs, rew, st) in want {
        v.step(ActionsRef::Discrete(&[1, 1])).unwrap();
        assert_eq!(v.observations(), obs);
        assert_eq!(v.rewards(), rew);
        assert_eq!(v.statuses(), st);
        for i in 0..2 {
            assert_eq!(v.final_mask()[i], st[i].is_done());
            assert_eq!(v.reset_mask()[i], st[i].is_done());
            if st[i].is_done() {
                let len: f32 = if i == 0 { 2.0 } else { 3.0 };
                assert_eq!(v.final_observations()[i], len);
                assert_eq!(v.episode_returns()[i], (len * (len + 1.0) / 2.0) as f64);
            }
        }
    }
}

#[test]
fn same_step_moves_the_step_info_to_final_infos() {
    let envs: Vec<WalkEnv> = (0..3).map(|_| WalkEnv::new()).collect();
    let mut v = SyncVectorEnv::new(envs, AutoresetMode::SameStep).unwrap();
    v.reset(Some(4)).unwrap();
    assert!(v.infos().iter().all(|i| i.contains_key("reset")));
    let mut seen = 0;
    for _ in 0..200 {
        v.step(ActionsRef::Continuous(&[1.0; 6])).unwrap();
        for i in 0..3 {
            if v.final_mask()[i] {
                seen += 1;
                assert!(v.final_infos()[i].contains_key("left_at"));
                assert!(v.infos()[i].contains_key("reset"));
                let x = v.final_observations()[2 * i..2 * i + 2].to_vec();
                assert!(x.iter().any(|c| c.abs() > 1.0), "{x:?}");
            } else {
                assert!(v.final_infos()[i].is_empty());
            }
        }
    }
    assert!(seen > 10);
}

#[test]
fn vector_reset_seeds_env_i_with_seed_plus_i() {
    let mk = || TimeLimit::new(IdentityEnv::new(1000, 5).unwrap(), 5).unwrap();
    let mut v = SyncVectorEnv::new(vec![mk(), mk(), mk()], AutoresetMode::NextStep).unwrap();
    v.reset(Some(40)).unwrap();
    for i in 0..3 {
        let (o, _) = mk().reset(Some(40 + i as u64)).unwrap();
        assert_eq!(v.observations()[i], o[0]);
    }
    let seeded = v.observations().to_vec();
    v.reset(None).unwrap();
    assert_ne!(v.observations(), &seeded[..]);
}

#[test]
fn reset_each_seeds_env_i_with_seeds_i_sync_and_threaded() {
    let mk = || TimeLimit::new(IdentityEnv::new(1000, 5).unwrap(), 5).unwrap();
    let seeds = [Some(7), None, Some(3), Some(7)];
    let mut sync =
        SyncVectorEnv::new((0..4).map(|_| mk()).collect(), AutoresetMode::NextStep).unwrap();
    let opts = ThreadedOptions {
        threads: 2,
        min_chunk: 1,
        ..ThreadedOptions::default()
    };
    let mut threaded = ThreadedVectorEnv::with_options(
        (0..4).map(|_| mk()).collect(),
        AutoresetMode::NextStep,
        opts,
    )
    .unwrap();
    for v in [&mut sync as &mut dyn VectorEnv, &mut threaded] {
        // Equal seeds give equal starts; `None` continues env 1's stream (a fresh draw,
        // not its seeded start again).
        v.reset(Some(100)).unwrap();
        let seeded_1 = v.observations()[1];
        v.reset_each(&seeds).unwrap();
        let obs = v.observations().to_vec();
        assert_eq!(obs[0], mk().reset(Some(7)).unwrap().0[0]);
        assert_eq!(obs[0], obs[3]);
        assert_eq!(obs[2], mk().reset(Some(3)).unwrap().0[0]);
        let mut cont = mk();
        cont.reset(Some(101)).unwrap();
        assert_eq!(obs[1], cont.reset(None).unwrap().0[0]);
        assert_ne!(obs[1], seeded_1);
        // `reset(Some(s))` is `reset_each` with `s + i`.
        v.reset_each(&[Some(5), Some(6), Some(7), Some(8)]).unwrap();
        let each = v.observations().to_vec();
        v.reset(Some(5)).unwrap();
        assert_eq!(v.observations(), &each[..]);
        assert!(matches!(
            v.reset_each(&[Some(1)]),
            Err(CoreError::BufferLength {
                what: "seeds",
                expected: 4,
                found: 1
            })
        ));
    }
}

/// Every buffer of a vector env, bit for bit.
#[derive(Debug, PartialEq)]
struct Snapshot {
    obs: Vec<u32>,
    rewards: Vec<u64>,
    statuses: Vec<Status>,
    final_obs: Vec<u32>,
    final_mask: Vec<bool>,
    reset_mask: Vec<bool>,
    infos: Vec<Info>,
    final_infos: Vec<Info>,
    returns: Vec<u64>,
    lengths: Vec<u64>,
}

fn snapshot<V: VectorEnv>(v: &V) -> Snapshot {
    let fo: Vec<u32> = v
        .final_observations()
        .chunks(v.obs_dim())
        .zip(v.final_mask())
        .flat_map(|(row, &m)| row.iter().map(move |x| if m { x.to_bits() } else { 0 }))
        .collect();
    Snapshot {
        obs: v.observations().iter().map(|x| x.to_bits()).collect(),
        rewards: v.rewards().iter().map(|x| x.to_bits()).collect(),
        statuses: v.statuses().to_vec(),
        final_obs: fo,
        final_mask: v.final_mask().to_vec(),
        reset_mask: v.reset_mask().to_vec(),
        infos: v.infos().to_vec(),
        final_infos: v.final_infos().to_vec(),
        returns: v.episode_returns().iter().map(|x| x.to_bits()).collect(),
        lengths: v.episode_lengths().to_vec(),
    }
}

#[test]
fn threaded_is_bit_identical_to_sync_at_any_thread_count() {
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        let n = 7;
        let mut reference =
            SyncVectorEnv::new((0..n).map(|_| WalkEnv::new()).collect(), mode).unwrap();
        let mut arng = Rng::seed_from_u64(11);
        let actions: Vec<Vec<f32>> = (0..150)
            .map(|_| {
                (0..2 * n)
                    .map(|_| arng.uniform_range(-1.0, 1.0) as f32)
                    .collect()
            })
            .collect();
        reference.reset(Some(100)).unwrap();
        let mut want = vec![snapshot(&reference)];
        for a in &actions {
            reference.step(ActionsRef::Continuous(a)).unwrap();
            want.push(snapshot(&reference));
        }
        for (threads, chunks_per_thread) in [
            (1, 1),
            (2, 1),
            (3, 1),
            (2, 3),
            (3, 2),
            (4, 1),
            (7, 1),
            (9, 2),
        ] {
            let envs: Vec<Box<dyn Env>> = (0..n)
                .map(|_| Box::new(WalkEnv::new()) as Box<dyn Env>)
                .collect();
            let opts = ThreadedOptions {
                threads,
                min_chunk: 1,
                chunks_per_thread,
                ..ThreadedOptions::default()
            };
            let mut t = ThreadedVectorEnv::with_options(envs, mode, opts).unwrap();
            assert_eq!(t.chunks(), (threads * chunks_per_thread).min(n));
            assert_eq!(t.threads(), threads.min(n));
            t.reset(Some(100)).unwrap();
            assert!(snapshot(&t) == want[0], "{threads} threads, reset");
            for (k, a) in actions.iter().enumerate() {
                t.step(ActionsRef::Continuous(a)).unwrap();
                assert!(
                    snapshot(&t) == want[k + 1],
                    "{mode:?}, {threads} threads, step {k}"
                );
            }
        }
    }
}

#[test]
fn errors_name_the_lowest_failing_env() {
    let mk = || TimeLimit::new(IdentityEnv::new(3, 50).unwrap(), 50).unwrap();
    let actions = [0, 1, 2, 7, 0, -1, 1];
    let mut sync =
        SyncVectorEnv::new((0..7).map(|_| mk()).collect(), AutoresetMode::NextStep).unwrap();
    let opts = ThreadedOptions {
        threads: 3,
        min_chunk: 1,
        chunks_per_thread: 1,
        ..ThreadedOptions::default()
    };
    let mut thr = ThreadedVectorEnv::with_options(
        (0..7).map(|_| mk()).collect(),
        AutoresetMode::NextStep,
        opts,
    )
    .unwrap();
    assert_eq!(thr.chunks(), 3);
    for v in [&mut sync as &mut dyn VectorEnv, &mut thr] {
        v.reset(Some(1)).unwrap();
        match v.step(ActionsRef::Discrete(&actions)).unwrap_err() {
            CoreError::InEnv { index, source } => {
                assert_eq!(index, 3);
                assert!(matches!(*source, CoreError::ActionOutOfSpace { .. }));
            }
            e => panic!("{e}"),
        }
        // The batch must be reset after an error.
        assert_eq!(
            v.step(ActionsRef::Discrete(&[0; 7])),
            Err(CoreError::StepBeforeReset)
        );
        v.reset(None).unwrap();
        assert_eq!(
            v.step(ActionsRef::Discrete(&[0; 6])),
            Err(CoreError::BufferLength {
                what: "actions",
                expected: 7,
                found: 6
            })
        );
        assert_eq!(
            v.step(ActionsRef::Continuous(&[0.0; 7])),
            Err(CoreError::ActionKind {
                expected: "discrete",
                found: "continuous"
            })
        );
        assert!(v.step(ActionsRef::Discrete(&[0; 7])).is_ok());
    }
}

#[test]
fn default_chunking_keeps_small_batches_on_the_caller() {
    let t = ThreadedVectorEnv::new(counter_envs(&[3; 8]), AutoresetMode::NextStep, 2).unwrap();
    assert_eq!((t.chunks(), t.threads()), (1, 1));
    let t = ThreadedVectorEnv::new(counter_envs(&[3; 1024]), AutoresetMode::NextStep, 2).unwrap();
    assert_eq!((t.chunks(), t.threads()), (8, 2));
    let bad = ThreadedOptions {
        min_chunk: 0,
        ..ThreadedOptions::default()
    };
    assert!(
        ThreadedVectorEnv::with_options(counter_envs(&[3]), AutoresetMode::NextStep, bad).is_err()
    );
}

#[test]
fn construction_is_validated() {
    assert!(SyncVectorEnv::<CounterEnv>::new(vec![], AutoresetMode::NextStep).is_err());
    assert!(ThreadedVectorEnv::new(counter_envs(&[2]), AutoresetMode::NextStep, 0).is_err());
    let mixed: Vec<Box<dyn Env>> = vec![
        Box::new(IdentityEnv::new(2, 5).unwrap()),
        Box::new(IdentityEnv::new(3, 5).unwrap()),
    ];
    assert!(matches!(
        SyncVectorEnv::new(mixed, AutoresetMode::NextStep),
        Err(CoreError::MismatchedSpaces {
            index: 1,
            which: "observation",
            ..
        })
    ));
}

#[test]
fn a_panicking_env_on_a_worker_is_reported() {
    // Env 3 (alone in chunk 3) panics on action 1.
    let opts = ThreadedOptions {
        threads: 2,
        min_chunk: 1,
        ..ThreadedOptions::default()
    };
    let mut v = ThreadedVectorEnv::with_options(
        counter_envs(&[5, 5, 5, 99]),
        AutoresetMode::NextStep,
        opts,
    )
    .unwrap();
    assert_eq!(v.chunks(), 4);
    v.reset(None).unwrap();
    assert!(matches!(
        v.step(ActionsRef::Discrete(&[0, 0, 0, 1])),
        Err(CoreError::Worker { chunk: 3, .. })
    ));
    v.reset(None).unwrap();
    assert!(v.step(ActionsRef::Discrete(&[0, 0, 0, 0])).is_ok());
}
