//! Contract tests of rlforge-nn's public API, as the agents use it: determinism, the
//! `Module` trait as an object, learning on a fixed batch, and a whole Gaussian-policy
//! pipeline (network → distribution → flat gradient incl. the log-std parameter) against
//! finite differences.

use rlforge_core::Rng;
use rlforge_nn::optim::{Adam, AdamConfig, Optimizer, clip_grad_norm};
use rlforge_nn::{
    Activation, ActorCritic, ActorCriticSpec, Architecture, Categorical, DiagGaussian, LogStdMode,
    Mlp, MlpSpec, Module, Parameters, load_safetensors, save_safetensors,
};

fn randn(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.normal() as f32).collect()
}

/// One CleanRL-style PPO minibatch step on a fixed batch; returns the value loss before it.
fn ppo_step(
    ac: &mut ActorCritic,
    adam: &mut Adam,
    obs: &[f32],
    actions: &[usize],
    old_logp: &[f32],
    adv: &[f32],
    returns: &[f32],
) -> f32 {
    let b = actions.len();
    let cat = Categorical::new(2).unwrap();
    ac.zero_grad();
    let (logits, values) = ac.forward(obs, b).unwrap();
    let (logits, values) = (logits.to_vec(), values.to_vec());
    let mut logp = vec![0.0; b];
    let mut ent = vec![0.0; b];
    cat.log_prob_entropy(&logits, actions, &mut logp, &mut ent)
        .unwrap();
    let mut d_logp = vec![0.0; b];
    let mut d_v = vec![0.0; b];
    let mut v_loss = 0.0;
    for i in 0..b {
        let ratio = (logp[i] - old_logp[i]).exp();
        let (u, c) = (-adv[i] * ratio, -adv[i] * ratio.clamp(0.8, 1.2));
        d_logp[i] = if u >= c {
            -adv[i] * ratio / b as f32
        } else {
            0.0
        };
        d_v[i] = 0.5 * (values[i] - returns[i]) / b as f32;
        v_loss += 0.5 * (values[i] - returns[i]).powi(2) / b as f32;
    }
    let d_ent = vec![-0.01 / b as f32; b];
    let mut d_logits = vec![0.0; 2 * b];
    cat.backward(&logits, actions, Some(&d_logp), Some(&d_ent), &mut d_logits)
        .unwrap();
    ac.backward(Some(&d_logits), Some(&d_v)).unwrap();
    let (p, g) = ac.params_and_grads_mut();
    clip_grad_norm(g, 0.5);
    adam.step(p, g).unwrap();
    v_loss
}

fn run(seed: u64, arch: Architecture, steps: usize) -> (Vec<f32>, Vec<f32>) {
    let mut rng = Rng::seed_from_u64(seed);
    let spec = ActorCriticSpec {
        architecture: arch,
        ..ActorCriticSpec::default()
    };
    let mut ac = ActorCritic::new(spec, &mut rng).unwrap();
    let mut adam = Adam::new(AdamConfig::cleanrl(2.5e-3), ac.num_params()).unwrap();
    let b = 64;
    let obs = randn(b * 4, &mut rng);
    let actions: Vec<usize> = (0..b).map(|_| rng.index(2)).collect();
    let old_logp = vec![-std::f32::consts::LN_2; b];
    let adv = randn(b, &mut rng);
    // Returns are a smooth function of the observation, so the critic can fit them.
    let returns: Vec<f32> = (0..b).map(|i| obs[i * 4] - 0.5 * obs[i * 4 + 2]).collect();
    let losses = (0..steps)
        .map(|_| {
            ppo_step(
                &mut ac, &mut adam, &obs, &actions, &old_logp, &adv, &returns,
            )
        })
        .collect();
    (ac.params().to_vec(), losses)
}

#[test]
fn same_seed_gives_bit_identical_training() {
    for arch in [Architecture::Separate, Architecture::Shared] {
        let (a, la) = run(7, arch, 30);
        let (b, lb) = run(7, arch, 30);
        assert_eq!(a, b, "{arch:?}");
        assert_eq!(la, lb);
        let (c, _) = run(8, arch, 30);
        assert_ne!(a, c);
    }
}

#[test]
fn critic_fits_a_fixed_batch() {
    for arch in [Architecture::Separate, Architecture::Shared] {
        let (_, losses) = run(3, arch, 300);
        let (first, last) = (losses[0], *losses.last().unwrap());
        assert!(last < 0.1 * first, "{arch:?}: value loss {first} -> {last}");
    }
}

#[test]
fn module_is_usable_as_a_trait_object() {
    let mut rng = Rng::seed_from_u64(1);
    let spec = MlpSpec::new(&[3, 16, 2], Activation::Relu, Activation::Identity);
    let mut net: Box<dyn Module> = Box::new(Mlp::new_orthogonal(spec, 1.0, &mut rng).unwrap());
    let x = randn(5 * 3, &mut rng);
    let y = net.forward(&x, 5).unwrap().to_vec();
    assert_eq!(y.len(), 10);
    let mut gx = vec![0.0; 15];
    net.zero_grad();
    net.backward(&[1.0; 10], Some(&mut gx)).unwrap();
    assert!(net.grads().iter().any(|&g| g != 0.0));
    assert_eq!(net.input_dim(), 3);
    assert_eq!(net.output_dim(), 2);
    assert_eq!(net.num_params(), 3 * 16 + 16 + 16 * 2 + 2);
}

/// Loss L = Σ_r w_r log π(a_r | s_r) through a Gaussian actor with a state-independent
/// log-std parameter: the flat gradient (network weights and log-std) against central
/// differences of the f32 pipeline, with a tolerance that accounts for f32 round-off.
#[test]
fn gaussian_policy_pipeline_gradient_matches_finite_differences() {
    let mut rng = Rng::seed_from_u64(5);
    let spec = ActorCriticSpec {
        obs_dim: 3,
        policy_dim: 2,
        hidden: vec![8],
        log_std_dim: 2,
        log_std_init: -0.3,
        policy_gain: 1.0,
        ..ActorCriticSpec::default()
    };
    let mut ac = ActorCritic::new(spec, &mut rng).unwrap();
    let g = DiagGaussian::new(2, LogStdMode::StateIndependent).unwrap();
    let b = 6;
    let obs = randn(b * 3, &mut rng);
    let actions = randn(b * 2, &mut rng);
    let w = randn(b, &mut rng);
    let loss = |ac: &mut ActorCritic| -> f64 {
        let log_std = ac.log_std().to_vec();
        let (mean, _) = ac.forward(&obs, b).unwrap();
        let mut lp = vec![0.0; b];
        g.log_prob(mean, &log_std, &actions, &mut lp).unwrap();
        lp.iter().zip(&w).map(|(&l, &w)| l as f64 * w as f64).sum()
    };
    ac.zero_grad();
    let log_std = ac.log_std().to_vec();
    let (mean, _) = ac.forward(&obs, b).unwrap();
    let mean = mean.to_vec();
    let mut d_mean = vec![0.0; b * 2];
    let mut d_ls = vec![0.0; 2];
    g.backward(
        &mean,
        &log_std,
        &actions,
        Some(&w),
        None,
        &mut d_mean,
        &mut d_ls,
    )
    .unwrap();
    ac.backward(Some(&d_mean), None).unwrap();
    for (acc, d) in ac.log_std_grad_mut().iter_mut().zip(&d_ls) {
        *acc += d;
    }
    let grads = ac.grads().to_vec();
    let h = 2e-3f32;
    let critic = ac
        .tensors()
        .into_iter()
        .filter(|t| t.name.starts_with("critic."))
        .map(|t| t.range())
        .collect::<Vec<_>>();
    for i in 0..ac.num_params() {
        let orig = ac.params()[i];
        ac.params_mut()[i] = orig + h;
        let lp = loss(&mut ac);
        ac.params_mut()[i] = orig - h;
        let lm = loss(&mut ac);
        ac.params_mut()[i] = orig;
        let fd = (lp - lm) / (2.0 * h as f64);
        let tol = 2e-3 + 5e-3 * fd.abs();
        assert!(
            (grads[i] as f64 - fd).abs() < tol,
            "param {i}: analytic {} vs fd {fd}",
            grads[i]
        );
        if critic.iter().any(|r| r.contains(&i)) {
            assert_eq!(grads[i], 0.0, "critic got a policy gradient");
        }
    }
}

#[test]
fn checkpoint_round_trip_through_the_public_api() {
    let dir = std::env::temp_dir().join(format!("rlforge-nn-contract-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("agent.safetensors");
    let (params, _) = run(11, Architecture::Separate, 3);
    let mut ac = ActorCritic::new(ActorCriticSpec::default(), &mut Rng::seed_from_u64(0)).unwrap();
    ac.params_mut().copy_from_slice(&params);
    save_safetensors(&ac, &path).unwrap();
    let mut back =
        ActorCritic::new(ActorCriticSpec::default(), &mut Rng::seed_from_u64(99)).unwrap();
    load_safetensors(&mut back, &path).unwrap();
    assert_eq!(back.params(), &params[..]);
    // Same outputs after loading (the small-batch weight cache is refreshed by the load).
    let obs = [0.1f32, -0.2, 0.3, 0.05];
    let a = ac.forward(&obs, 1).unwrap().0.to_vec();
    let b = back.forward(&obs, 1).unwrap().0.to_vec();
    assert_eq!(a, b);
    let wrong = ActorCriticSpec {
        hidden: vec![32, 32],
        ..ActorCriticSpec::default()
    };
    let mut other = ActorCritic::new(wrong, &mut Rng::seed_from_u64(0)).unwrap();
    let err = load_safetensors(&mut other, &path).unwrap_err().to_string();
    assert!(
        err.contains("actor.layers.0.weight") && err.contains("[32, 4]") && err.contains("[64, 4]"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
