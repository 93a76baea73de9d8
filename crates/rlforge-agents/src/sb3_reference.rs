//! Test support for the loss tests: central finite differences, and one update of
//! Stable-Baselines3 itself, recorded by
//! `scripts/record_sb3_updates.py` into `tests/data/sb3_updates.json`, and the pieces the
//! PPO and A2C tests need to replay it in rlforge (the same starting parameters and rollout)
//! and compare the gradient, its norm, the parameters after the step and the losses.

use rlforge_core::{Rng, Space};
use rlforge_nn::Parameters;
use serde_json::Value;

use crate::policy::{Policy, PolicyConfig};
use crate::rollout::RolloutBuffer;

const DATA: &str = include_str!("../tests/data/sb3_updates.json");

/// One recorded SB3 update.
pub(crate) struct Case {
    pub(crate) algo: String,
    pub(crate) env_id: String,
    doc: Value,
}

/// Every recorded case of `algo` (`"ppo"` or `"a2c"`).
pub(crate) fn cases(algo: &str) -> Vec<Case> {
    let doc: Value = serde_json::from_str(DATA).expect("sb3_updates.json parses");
    doc["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .filter(|c| c["algo"] == algo)
        .map(|c| Case {
            algo: c["algo"].as_str().unwrap().to_owned(),
            env_id: c["env_id"].as_str().unwrap().to_owned(),
            doc: c.clone(),
        })
        .collect()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

impl Case {
    /// A hyperparameter as SB3 was given it.
    pub(crate) fn hyper(&self, key: &str) -> f64 {
        self.doc["hyperparameters"][key].as_f64().expect(key)
    }

    /// A loss or statistic SB3 logged (`train/<key>`).
    pub(crate) fn logged(&self, key: &str) -> f64 {
        self.doc["logged"][key].as_f64().expect(key)
    }

    /// SB3's gradient norm before clipping.
    pub(crate) fn grad_norm(&self) -> f64 {
        self.doc["grad_norm"].as_f64().unwrap()
    }

    /// Rows of the rollout (one minibatch).
    pub(crate) fn rows(&self) -> usize {
        self.doc["rows"].as_u64().unwrap() as usize
    }

    /// rlforge's policy for the case's spaces (separate 16-16 tanh networks, SB3's
    /// `net_arch=[16, 16]`) with SB3's starting parameters.
    pub(crate) fn policy(&self) -> Policy {
        let (obs, act) = match self.env_id.as_str() {
            "CartPole-v1" => (
                Space::box_f32(&[-5.0; 4], &[5.0; 4]).unwrap(),
                Space::discrete(2).unwrap(),
            ),
            "Pendulum-v1" => (
                Space::box_f32(&[-1.0, -1.0, -8.0], &[1.0, 1.0, 8.0]).unwrap(),
                Space::box_f32(&[-2.0], &[2.0]).unwrap(),
            ),
            other => panic!("no spaces for {other}"),
        };
        let cfg = PolicyConfig {
            hidden: vec![16, 16],
            ..PolicyConfig::default()
        };
        let mut p = Policy::new(&obs, &act, &cfg, &mut Rng::seed_from_u64(0)).unwrap();
        let before = &self.doc["params_before"];
        let tensors = p.net().tensors();
        let params = p.net_mut().params_mut();
        for t in &tensors {
            let v = floats(&before[&t.name]);
            assert_eq!(v.len(), t.shape.iter().product::<usize>(), "{}", t.name);
            params[t.offset..t.offset + v.len()].copy_from_slice(&v);
        }
        assert_eq!(tensors.len(), before.as_object().unwrap().len());
        p
    }

    /// The recorded rollout as a one-env buffer.
    pub(crate) fn buffer(&self, policy: &Policy) -> RolloutBuffer {
        let (m, od, ad) = (self.rows(), policy.obs_dim(), policy.action_dim());
        let mut b = RolloutBuffer::new(m, 1, od, ad);
        b.obs = floats(&self.doc["obs"]);
        b.actions = floats(&self.doc["actions"]);
        b.log_probs = floats(&self.doc["old_log_probs"]);
        b.values = floats(&self.doc["old_values"]);
        b.advantages = floats(&self.doc["advantages"]);
        b.returns = floats(&self.doc["returns"]);
        assert_eq!((b.obs.len(), b.actions.len()), (m * od, m * ad));
        b
    }

    /// Asserts that `flat` (a parameter-shaped buffer of `policy`) equals SB3's recorded
    /// `key` (`"grad_after_clip"` or `"params_after"`) tensor by tensor, within `rel` of
    /// each tensor's largest magnitude; returns the largest such relative error. With
    /// `from_start`, the step is compared: `flat` and SB3's values less the starting
    /// parameters (the step is about the learning rate, far below the parameters).
    pub(crate) fn assert_close(
        &self,
        policy: &Policy,
        flat: &[f32],
        key: &str,
        from_start: bool,
        rel: f32,
    ) -> f32 {
        let mut worst = 0.0f32;
        for t in policy.net().tensors() {
            let mut want = floats(&self.doc[key][&t.name]);
            let mut got = flat[t.offset..t.offset + want.len()].to_vec();
            if from_start {
                let start = floats(&self.doc["params_before"][&t.name]);
                for ((g, w), s) in got.iter_mut().zip(&mut want).zip(&start) {
                    *g -= s;
                    *w -= s;
                }
            }
            let scale = want.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-12);
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                let e = (g - w).abs() / scale;
                worst = worst.max(e);
                assert!(
                    e <= rel,
                    "{} {} {key} {}[{i}]: rlforge {g} vs SB3 {w} (scale {scale})",
                    self.algo,
                    self.env_id,
                    t.name
                );
            }
        }
        worst
    }

    /// Asserts each `(name, rlforge's, SB3's)` loss within 1e-5 (relative to 1 + |SB3's|).
    pub(crate) fn assert_losses(&self, losses: &[(&str, f64, f64)]) {
        for (name, got, want) in losses {
            assert!(
                (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                "{} {} {name}: rlforge {got} vs SB3 {want}",
                self.algo,
                self.env_id
            );
        }
    }

    /// With `policy`'s gradient of the recorded rollout computed: clips it to SB3's
    /// `max_grad_norm` (the norm before clipping must be SB3's), applies `step` (the
    /// optimizer, on parameters and gradient), and asserts the clipped gradient and the
    /// step equal SB3's.
    pub(crate) fn assert_clip_and_step(
        &self,
        policy: &mut Policy,
        step: impl FnOnce(&mut [f32], &mut [f32]),
    ) {
        let (params, g) = policy.net_mut().params_and_grads_mut();
        let max = self.hyper("max_grad_norm") as f32;
        let norm = rlforge_nn::optim::clip_grad_norm(g, max) as f64;
        let want = self.grad_norm();
        assert!(
            (norm - want).abs() <= 1e-5 * want,
            "{} {}: gradient norm {norm} vs SB3 {want}",
            self.algo,
            self.env_id
        );
        step(params, g);
        let grads = policy.net().grads().to_vec();
        let eg = self.assert_close(policy, &grads, "grad_after_clip", false, 1e-4);
        let after = policy.net().params().to_vec();
        let ep = self.assert_close(policy, &after, "params_after", true, 2e-4);
        eprintln!(
            "{} {}: worst relative error gradient {eg:.1e}, step {ep:.1e}",
            self.algo, self.env_id
        );
    }
}

/// Asserts `policy`'s accumulated gradient (left by `loss`, which recomputes it and returns
/// the total loss) against central finite differences of that loss in every third
/// parameter (an f32 network: a loose tolerance).
pub(crate) fn assert_finite_differences(
    policy: &mut Policy,
    what: &str,
    mut loss: impl FnMut(&mut Policy) -> f64,
) {
    loss(policy);
    let grads = policy.net().grads().to_vec();
    for k in (0..grads.len()).step_by(3) {
        let orig = policy.net().params()[k];
        let h = 1e-3f32;
        policy.net_mut().params_mut()[k] = orig + h;
        let lp = loss(policy);
        policy.net_mut().params_mut()[k] = orig - h;
        let lm = loss(policy);
        policy.net_mut().params_mut()[k] = orig;
        let fd = (lp - lm) / (2.0 * h as f64);
        assert!(
            (fd - grads[k] as f64).abs() < 3e-3 + 2e-2 * fd.abs(),
            "{what} param {k}: fd {fd} vs {}",
            grads[k]
        );
    }
}
