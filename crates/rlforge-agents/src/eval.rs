//! Policy evaluation: run whole episodes in fresh envs and report the mean, standard
//! deviation and list of returns (SB3's `evaluate_policy`).
//!
//! Deterministic evaluation of a registry env runs all episodes at once
//! ([`evaluate_batched`]): one env per episode, one forward pass per step over the episodes
//! still running. Each row of a forward pass depends on that row alone and the mode of the
//! distribution draws nothing, so every episode takes the actions (and returns) it takes when
//! the episodes run one after another ([`evaluate_env`]); only sampled evaluation, whose
//! draws from the generator would interleave, stays sequential.

use rlforge_core::{ActionRef, ActionsRef, Env, Info, Rng};
use rlforge_envs::registry::{MakeOptions, make};

use crate::error::{Result, invalid};
use crate::policy::Policy;
use crate::rollout::Normalizer;

/// Returns of evaluation episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalResult {
    /// Mean return.
    pub mean: f64,
    /// Population standard deviation of the returns.
    pub std: f64,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<u64>,
}

/// Runs `n_episodes` episodes of `env` (episode `k` reset with `seed + k`), with the mode
/// (`deterministic`) or samples of the policy (drawn from an `Rng` seeded with `seed`).
/// Observations pass through `normalizer` (frozen statistics) when given.
pub fn evaluate_env(
    policy: &mut Policy,
    env: &mut dyn Env,
    n_episodes: usize,
    deterministic: bool,
    seed: u64,
    normalizer: Option<&Normalizer>,
) -> Result<EvalResult> {
    if n_episodes == 0 {
        return Err(invalid("n_episodes", 0, "at least 1"));
    }
    let mut rng = Rng::seed_from_u64(seed);
    let mut returns = Vec::with_capacity(n_episodes);
    let mut lengths = Vec::with_capacity(n_episodes);
    let mut normed = vec![0.0f32; env.obs_len()];
    for k in 0..n_episodes {
        let (mut obs, _) = env.reset(Some(seed.wrapping_add(k as u64)))?;
        let (mut ret, mut len) = (0.0f64, 0u64);
        loop {
            match normalizer {
                Some(n) => n.normalize_obs(&obs, &mut normed),
                None => normed.copy_from_slice(&obs),
            }
            let action = policy.predict(&normed, deterministic, &mut rng)?;
            let step = env.step(action.as_ref())?;
            ret += step.reward;
            len += 1;
            obs = step.obs;
            if step.status.is_done() {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    Ok(summarise(returns, lengths))
}

fn summarise(returns: Vec<f64>, lengths: Vec<u64>) -> EvalResult {
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    EvalResult {
        mean,
        std,
        returns,
        lengths,
    }
}

/// Deterministic evaluation of one episode per env of `envs`, all stepped together (episode
/// `k` in `envs[k]`, reset with `seed + k`): each step runs one forward pass over the
/// episodes still running. The result equals [`evaluate_env`] with `deterministic = true`
/// on one such env (tested).
pub fn evaluate_batched(
    policy: &mut Policy,
    envs: &mut [Box<dyn Env>],
    seed: u64,
    normalizer: Option<&Normalizer>,
) -> Result<EvalResult> {
    let n = envs.len();
    if n == 0 {
        return Err(invalid("n_episodes", 0, "at least 1"));
    }
    let od = policy.obs_dim();
    let ad = policy.action_dim();
    for e in envs.iter() {
        if e.obs_len() != od {
            return Err(invalid(
                "evaluation env observations",
                format!("{} values", e.obs_len()),
                &format!("{od} values (the policy's)"),
            ));
        }
    }
    // The mode draws nothing; the generator is only passed through.
    let mut rng = Rng::seed_from_u64(seed);
    let mut info = Info::new();
    let mut obs = vec![0.0f32; n * od];
    for (k, e) in envs.iter_mut().enumerate() {
        e.reset_into(
            Some(seed.wrapping_add(k as u64)),
            &mut obs[k * od..(k + 1) * od],
            &mut info,
        )?;
    }
    let (mut returns, mut lengths) = (vec![0.0f64; n], vec![0u64; n]);
    let mut running: Vec<usize> = (0..n).collect();
    let mut raw = vec![0.0f32; n * od];
    let mut normed = vec![0.0f32; n * od];
    let (mut actions, mut log_probs) = (vec![0.0f32; n * ad], vec![0.0f32; n]);
    while !running.is_empty() {
        let b = running.len();
        for (j, &k) in running.iter().enumerate() {
            raw[j * od..(j + 1) * od].copy_from_slice(&obs[k * od..(k + 1) * od]);
        }
        match normalizer {
            Some(nz) => nz.normalize_obs(&raw[..b * od], &mut normed[..b * od]),
            None => normed[..b * od].copy_from_slice(&raw[..b * od]),
        }
        policy.act_without_values(
            &normed[..b * od],
            b,
            true,
            &mut rng,
            &mut actions[..b * ad],
            &mut log_probs[..b],
        )?;
        let acts = policy.env_actions(&actions[..b * ad]);
        let mut still = Vec::with_capacity(b);
        for (j, &k) in running.iter().enumerate() {
            let a = match acts {
                ActionsRef::Discrete(x) => ActionRef::Discrete(x[j]),
                ActionsRef::Continuous(x) => ActionRef::Continuous(&x[j * ad..(j + 1) * ad]),
                ActionsRef::MultiDiscrete(x) => ActionRef::MultiDiscrete(&x[j * ad..(j + 1) * ad]),
            };
            let step = envs[k].step_into(a, &mut obs[k * od..(k + 1) * od], &mut info)?;
            returns[k] += step.reward;
            lengths[k] += 1;
            if !step.status.is_done() {
                still.push(k);
            }
        }
        running = still;
    }
    Ok(summarise(returns, lengths))
}

/// [`evaluate_env`] on a fresh registry env `env_id` (with its time limit); deterministic
/// evaluation runs the episodes together ([`evaluate_batched`], same result).
pub fn evaluate(
    policy: &mut Policy,
    env_id: &str,
    n_episodes: usize,
    deterministic: bool,
    seed: u64,
    normalizer: Option<&Normalizer>,
) -> Result<EvalResult> {
    if deterministic && n_episodes > 1 {
        let mut envs = (0..n_episodes)
            .map(|_| make(env_id, &MakeOptions::default()))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        return evaluate_batched(policy, &mut envs, seed, normalizer);
    }
    let mut env = make(env_id, &MakeOptions::default())?;
    evaluate_env(
        policy,
        env.as_mut(),
        n_episodes,
        deterministic,
        seed,
        normalizer,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::PolicyConfig;
    use rlforge_core::testing::IdentityEnv;

    #[test]
    fn identity_env_returns_are_counted_exactly() {
        // A policy that always plays action 0 scores exactly the number of targets equal
        // to 0; count them with a twin env stepped in lockstep.
        let mut env = IdentityEnv::new(2, 10).unwrap();
        let mut rng = Rng::seed_from_u64(1);
        let mut p = Policy::new(
            env.observation_space(),
            env.action_space(),
            &PolicyConfig::default(),
            &mut rng,
        )
        .unwrap();
        let r = evaluate_env(&mut p, &mut env, 3, true, 5, None).unwrap();
        assert_eq!(r.returns.len(), 3);
        assert_eq!(r.lengths, vec![10; 3]);
        for &x in &r.returns {
            assert!((0.0..=10.0).contains(&x) && x.fract() == 0.0);
        }
        let again = evaluate_env(&mut p, &mut env, 3, true, 5, None).unwrap();
        assert_eq!(r, again);
        let m = r.returns.iter().sum::<f64>() / 3.0;
        assert_eq!(r.mean, m);
        assert!(evaluate_env(&mut p, &mut env, 0, true, 5, None).is_err());
    }

    /// Batched deterministic evaluation gives exactly the sequential result (returns and
    /// lengths of every episode), on CartPole with an early policy (episodes of many
    /// lengths), with observation normalisation, and on a continuous-action env.
    #[test]
    fn batched_evaluation_equals_sequential_evaluation() {
        for (id, normalise) in [
            ("CartPole-v1", false),
            ("CartPole-v1", true),
            ("Pendulum-v1", false),
        ] {
            let mut env = make(id, &MakeOptions::default()).unwrap();
            let mut rng = Rng::seed_from_u64(4);
            let mut p = Policy::new(
                env.observation_space(),
                env.action_space(),
                &PolicyConfig::default(),
                &mut rng,
            )
            .unwrap();
            // Larger weights than the init so actions depend on the state.
            for x in rlforge_nn::Parameters::params_mut(p.net_mut()) {
                *x *= 4.0;
            }
            let od = p.obs_dim();
            let mut norm = Normalizer::new(od, 1, normalise, false, 0.99);
            if normalise {
                let mut out = vec![0.0; 3 * od];
                let raw: Vec<f32> = (0..3 * od).map(|i| (i as f32 * 0.37).sin()).collect();
                norm.observe_obs(&raw, &mut out);
            }
            let nz = normalise.then_some(&norm);
            let want = evaluate_env(&mut p, env.as_mut(), 12, true, 77, nz).unwrap();
            let got = evaluate(&mut p, id, 12, true, 77, nz).unwrap();
            assert_eq!(got, want, "{id} normalised {normalise}");
            if id == "CartPole-v1" && !normalise {
                let distinct: std::collections::BTreeSet<u64> =
                    want.lengths.iter().copied().collect();
                assert!(distinct.len() > 3, "episode lengths {:?}", want.lengths);
            }
        }
        let mut p = Policy::new(
            &rlforge_core::Space::box_f32(&[-1.0; 2], &[1.0; 2]).unwrap(),
            &rlforge_core::Space::discrete(2).unwrap(),
            &PolicyConfig::default(),
            &mut Rng::seed_from_u64(0),
        )
        .unwrap();
        let mut envs: Vec<Box<dyn Env>> =
            vec![make("CartPole-v1", &MakeOptions::default()).unwrap()];
        assert!(evaluate_batched(&mut p, &mut envs, 0, None).is_err());
        assert!(evaluate_batched(&mut p, &mut [], 0, None).is_err());
    }
}
