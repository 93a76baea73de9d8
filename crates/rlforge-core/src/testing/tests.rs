use super::*;
use crate::wrappers::TimeLimit;

/// Value iteration on the model exposed by `transition`/`reward`: the ground truth for the
/// closed-form V*.
fn value_iteration(mdp: &TwoStateMdp, gamma: f64) -> [f64; 2] {
    let mut v = [0.0f64; 2];
    // gamma^10000 < 1e-43 for gamma <= 0.99: converged to machine precision.
    for _ in 0..10_000 {
        let mut next = [0.0; 2];
        for (s, n) in next.iter_mut().enumerate() {
            *n = (0..2)
                .map(|a| {
                    let p = mdp.transition(a);
                    TwoStateMdp::reward(s) + gamma * (p[0] * v[0] + p[1] * v[1])
                })
                .fold(f64::NEG_INFINITY, f64::max);
        }
        v = next;
    }
    v
}

#[test]
fn two_state_mdp_closed_form_matches_value_iteration() {
    for p in [0.9, 0.6, 0.5, 0.3, 0.0, 1.0] {
        for gamma in [0.0, 0.5, 0.9, 0.99] {
            let mdp = TwoStateMdp::new(p).unwrap();
            let vi = value_iteration(&mdp, gamma);
            let cf = mdp.optimal_values(gamma);
            let q = mdp.optimal_q(gamma);
            for s in 0..2 {
                assert!(
                    (vi[s] - cf[s]).abs() < 1e-9 * cf[s].abs().max(1.0),
                    "p {p} g {gamma}"
                );
                assert!((q[s][0].max(q[s][1]) - cf[s]).abs() < 1e-9 * cf[s].abs().max(1.0));
                let best = mdp.optimal_action() as usize;
                assert!(q[s][best] >= q[s][1 - best]);
            }
        }
    }
    assert!(TwoStateMdp::new(1.5).is_err());
}

#[test]
fn two_state_mdp_monte_carlo_returns_match_v_star() {
    // Discounted returns of the optimal policy, grouped by initial state; horizon 200 makes
    // the truncation bias gamma^200 * V < 1e-8.
    let gamma: f64 = 0.9;
    let mut env = TimeLimit::new(TwoStateMdp::new(0.8).unwrap(), 200).unwrap();
    let v_star = env.inner().optimal_values(gamma);
    let mut sums = [(0.0f64, 0.0f64, 0usize); 2];
    let (obs, _) = env.reset(Some(77)).unwrap();
    let mut s0 = obs[0] as usize;
    for _ in 0..3000 {
        let (mut g, mut disc) = (0.0, 1.0);
        loop {
            let st = env.step(ActionRef::Discrete(1)).unwrap();
            g += disc * st.reward;
            disc *= gamma;
            if st.status.is_done() {
                break;
            }
        }
        let e = &mut sums[s0];
        e.0 += g;
        e.1 += g * g;
        e.2 += 1;
        s0 = env.reset(None).unwrap().0[0] as usize;
    }
    for s in 0..2 {
        let (sum, sq, n) = sums[s];
        let mean = sum / n as f64;
        let se = ((sq / n as f64 - mean * mean) / n as f64).sqrt();
        assert!(
            (mean - v_star[s]).abs() < 4.0 * se,
            "s{s}: {mean} vs {} (se {se})",
            v_star[s]
        );
    }
}

#[test]
fn identity_envs_reward_copying_the_observation() {
    let mut env = IdentityEnv::new(5, 30).unwrap();
    let (mut obs, _) = env.reset(Some(3)).unwrap();
    let mut total = 0.0;
    for t in 1..=30 {
        let s = env.step(ActionRef::Discrete(obs[0] as i64)).unwrap();
        total += s.reward;
        assert_eq!(s.status.is_truncated(), t == 30);
        obs = s.obs;
    }
    assert_eq!(total, 30.0);
    // A constant policy earns about 1/n per step.
    env.reset(Some(4)).unwrap();
    let mut hits = 0.0;
    for _ in 0..3000 {
        hits += env.step(ActionRef::Discrete(0)).unwrap().reward;
        if env.t >= 30 {
            env.reset(None).unwrap();
        }
    }
    assert!((hits / 3000.0 - 0.2).abs() < 4.0 * (0.2 * 0.8 / 3000.0f64).sqrt());

    let mut b = IdentityEnvBox::new(-1.0, 1.0, 2, 0.05, 10).unwrap();
    let (mut obs, _) = b.reset(Some(3)).unwrap();
    for _ in 0..10 {
        let s = b.step(ActionRef::Continuous(&obs)).unwrap();
        assert_eq!(s.reward, 1.0);
        obs = s.obs;
    }
    let s = b
        .step(ActionRef::Continuous(&[obs[0] + 0.2, obs[1]]))
        .unwrap();
    assert_eq!(s.reward, 0.0);
    assert!(IdentityEnvBox::sb3_default().is_ok());
    assert!(IdentityEnvBox::new(-1.0, f32::INFINITY, 1, 0.05, 10).is_err());
}

#[test]
fn infinite_env_is_truncated_never_terminated() {
    let mut env = TimeLimit::new(InfiniteEnv::new(), 4).unwrap();
    env.reset(None).unwrap();
    let steps: Vec<_> = (0..4)
        .map(|_| env.step(ActionRef::Discrete(0)).unwrap())
        .collect();
    assert!(
        steps
            .iter()
            .all(|s| s.reward == 1.0 && !s.status.is_terminated())
    );
    assert!(steps[3].status.is_truncated());
    // The discounted sum of 1s converges to 1/(1-gamma).
    let gamma: f64 = 0.95;
    let partial: f64 = (0..2000).map(|k| gamma.powi(k)).sum();
    assert!((InfiniteEnv::value(gamma) - partial).abs() < 1e-9);
}

#[test]
fn nan_env_emits_nan_from_step_k() {
    let mut env = NanEnv::new(3, NanTarget::Observation).unwrap();
    env.reset(Some(0)).unwrap();
    for t in 1..=4 {
        let s = env.step(ActionRef::Discrete(0)).unwrap();
        assert_eq!(s.obs[0].is_nan(), t >= 3);
        assert!(s.reward.is_finite());
    }
    let mut env = NanEnv::new(2, NanTarget::Reward).unwrap();
    env.reset(Some(0)).unwrap();
    assert!(env.step(ActionRef::Discrete(0)).unwrap().reward.is_finite());
    assert!(env.step(ActionRef::Discrete(0)).unwrap().reward.is_nan());
    assert!(NanEnv::new(0, NanTarget::Reward).is_err());
}

#[test]
fn seeded_resets_reproduce_the_episode_stream() {
    let run = |env: &mut TwoStateMdp, seed: Option<u64>| -> Vec<f32> {
        let mut v = env.reset(seed).unwrap().0;
        for _ in 0..50 {
            v.extend(env.step(ActionRef::Discrete(1)).unwrap().obs);
        }
        v
    };
    let mut env = TwoStateMdp::new(0.6).unwrap();
    let a = run(&mut env, Some(9));
    let b = run(&mut env, None);
    let c = run(&mut env, Some(9));
    assert_eq!(a, c);
    assert_ne!(a, b);
}
