//! Pins the whole `Env` stream of each classic-control env — seeded and unseeded resets
//! (the RNG draw order), random actions, rewards, statuses, stepping past termination and
//! Acrobot's torque noise — to a hash, so a refactor of the plumbing cannot change a bit
//! of it. Whether the streams are Gymnasium's is `gymnasium_episodes.rs`'s question.

use rlforge_core::{ActionRef, Env, Rng};
use rlforge_envs::acrobot::AcrobotParams;
use rlforge_envs::cartpole::CartPoleParams;
use rlforge_envs::{Acrobot, CartPole, MountainCar, MountainCarContinuous, Pendulum};

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
}

enum Kind {
    Discrete(u64),
    Scalar(f64),
}

/// Hashes `steps` steps of `env` under random actions, resetting at episode ends (seeded
/// every fourth episode, otherwise continuing the stream) and stepping two steps past the
/// end of every third terminated episode.
fn fingerprint<E: Env>(mut env: E, kind: Kind, steps: usize) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let mut rng = Rng::seed_from_u64(99);
    let mut episode = 0u64;
    let (obs, _) = env.reset(Some(5)).unwrap();
    obs.iter().for_each(|v| h.word(v.to_bits() as u64));
    let mut past_end = 0;
    for _ in 0..steps {
        let s = match kind {
            Kind::Discrete(n) => env.step(ActionRef::Discrete(rng.below(n) as i64)),
            Kind::Scalar(m) => {
                let a = [rng.uniform_range(-m, m) as f32];
                env.step(ActionRef::Continuous(&a))
            }
        }
        .unwrap();
        s.obs.iter().for_each(|v| h.word(v.to_bits() as u64));
        h.word(s.reward.to_bits());
        h.word(s.status.is_terminated() as u64);
        if past_end > 0 {
            past_end -= 1;
        } else if s.status.is_done() {
            episode += 1;
            if s.status.is_terminated() && episode % 3 == 0 {
                past_end = 2;
                continue;
            }
            let seed = (episode % 4 == 0).then_some(episode);
            let (obs, _) = env.reset(seed).unwrap();
            obs.iter().for_each(|v| h.word(v.to_bits() as u64));
        }
    }
    h.0
}

#[test]
fn env_streams_are_unchanged() {
    let sutton_barto = CartPole::with_params(CartPoleParams {
        sutton_barto_reward: true,
        ..CartPoleParams::default()
    })
    .unwrap();
    let noisy = Acrobot::with_params(AcrobotParams {
        torque_noise_max: 0.3,
        ..AcrobotParams::default()
    })
    .unwrap();
    let got = [
        fingerprint(CartPole::new(), Kind::Discrete(2), 5000),
        fingerprint(sutton_barto, Kind::Discrete(2), 3000),
        fingerprint(
            CartPole::new().with_reset_bounds(-0.2, 0.1).unwrap(),
            Kind::Discrete(2),
            3000,
        ),
        fingerprint(MountainCar::new(), Kind::Discrete(3), 3000),
        fingerprint(
            MountainCar::new().with_reset_bounds(0.3, 0.45).unwrap(),
            Kind::Discrete(3),
            3000,
        ),
        fingerprint(MountainCarContinuous::new(), Kind::Scalar(1.5), 3000),
        fingerprint(
            MountainCarContinuous::new()
                .with_reset_bounds(0.3, 0.44)
                .unwrap(),
            Kind::Scalar(1.0),
            3000,
        ),
        fingerprint(Acrobot::new(), Kind::Discrete(3), 3000),
        fingerprint(noisy, Kind::Discrete(3), 3000),
        fingerprint(Pendulum::new(), Kind::Scalar(3.0), 3000),
        fingerprint(
            Pendulum::new().with_reset_bounds(-0.5, 2.0).unwrap(),
            Kind::Scalar(2.0),
            3000,
        ),
    ];
    // Re-recorded when the envs switched to Gymnasium's NumPy streams (the stream each env
    // draws from changed; the physics did not). Earlier values, recorded at 3103060 where
    // each env had its own `Env` implementation, pinned rlforge's PCG64 streams.
    let want: [u64; 11] = [
        0x131583ea92aada2c,
        0x04eed6c96fcc8b25,
        0xe10a0fa26c094fba,
        0x5194b04c74b02ae0,
        0x02aac6ba56e9b374,
        0x24745cb378ef073d,
        0x6005f922822fe669,
        0xeeedd1613708b38c,
        0x6d57ae3ce8182689,
        0x147913cdc93dd978,
        0x524b56b4181e2e44,
    ];
    assert_eq!(got, want, "{got:#018x?}");
}
