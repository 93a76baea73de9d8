//! The checker against a corpus of deliberately broken envs: each bug is caught with its
//! own exact message, and the correct envs pass with zero findings.

use rlforge_core::numpy_random::Generator;
use rlforge_core::testing::broken::{BrokenEnv, Bug};
use rlforge_core::testing::{IdentityEnv, IdentityEnvBox, InfiniteEnv, TwoStateMdp};
use rlforge_core::wrappers::{RecordEpisodeStatistics, TimeLimit};
use rlforge_core::{Action, CheckOptions, Env, Space, check_env};

/// The action `check_env` samples at step `k` of its reference rollout (seed 123).
fn sampled_action(space: &Space, k: usize) -> Action {
    let mut rng = Generator::new(123);
    let mut a = space.sample(&mut rng);
    for _ in 1..k {
        a = space.sample(&mut rng);
    }
    a
}

fn expected(bug: Bug) -> String {
    let obs = "Box(-1, 1, [2], float32)";
    match bug {
        Bug::None => unreachable!(),
        Bug::ResetErrors => "reset(Some(123)) failed: BrokenEnv: reset is broken".into(),
        Bug::ResetWrongLength => "reset returned an observation of length 3, expected 2 \
             (the observation space's buffer length)"
            .into(),
        Bug::StepWrongLength => "step returned an observation of length 1, expected 2 \
             (the observation space's buffer length)"
            .into(),
        Bug::ResetObsOutside => {
            format!(
                "reset returned the observation [2.0, 0.0], outside the observation space {obs}"
            )
        }
        Bug::StepObsOutside => {
            format!(
                "step 3 returned the observation [5.0, 0.0], outside the observation space {obs}"
            )
        }
        Bug::ResetNan => "reset returned a non-finite observation element NaN at index 0".into(),
        Bug::StepInf => "step 2 returned a non-finite observation element inf at index 1".into(),
        Bug::RewardNan => "step 4 returned a non-finite reward NaN".into(),
        Bug::StepErrors => format!(
            "step 5 failed on the action {:?} sampled from the action space: \
             BrokenEnv: step 5 crashes",
            sampled_action(&Space::discrete(3).unwrap(), 5)
        ),
        Bug::NoResetAfterDone => "reset(None) after the episode ended at step 10 failed: \
             BrokenEnv: the episode is over"
            .into(),
        Bug::ResetNondeterministic => "reset(Some(123)) is not deterministic: two calls gave \
             different observations or infos"
            .into(),
        Bug::StepNondeterministic => "step 1 is not deterministic: with seed 123 and the same \
             actions two rollouts differ (observation, reward, status or info)"
            .into(),
        Bug::IgnoresSeed => {
            "the seed is ignored: rollouts with seeds [123, 124, 125, 126] are identical".into()
        }
        Bug::NoneReseeds => "reset(None) after reset(Some(123)) restarted the same episode: \
             None must continue the random stream"
            .into(),
        Bug::ResetIntoMismatch => {
            "reset and reset_into disagree for seed 123 (observation or info)".into()
        }
        Bug::StepIntoMismatch => {
            "step and step_into disagree at step 1 (observation, reward, status or info)".into()
        }
        Bug::AcceptsInvalidAction => "step accepted the action Discrete(3) outside the action \
             space Discrete(3), expected an error"
            .into(),
        Bug::SpaceChanges => format!(
            "the observation space changed while stepping, from {obs} to \
             Box(-2, 2, [2], float32)"
        ),
        Bug::RenderFails => "render(rgb_array) failed although rgb_array is declared in \
             render_modes: BrokenEnv: no display"
            .into(),
        Bug::RenderWrongKind => "render(ansi) returned a frame of mode rgb_array".into(),
        Bug::RenderBadImage => "render(rgb_array) returned 23 bytes for a 4x2 image, expected \
             a non-empty image with width * height * 3 = 24 bytes"
            .into(),
        Bug::RenderEmptyText => "render(ansi) returned an empty string".into(),
    }
}

#[test]
fn every_broken_env_is_caught_with_its_own_message() {
    let mut messages = std::collections::HashSet::new();
    for bug in Bug::ALL {
        let mut env = BrokenEnv::new(bug);
        let findings: Vec<String> = check_env(&mut env, &CheckOptions::default())
            .iter()
            .map(|f| f.to_string())
            .collect();
        assert_eq!(findings, vec![expected(bug)], "{bug:?}");
        assert!(
            messages.insert(findings[0].clone()),
            "duplicate message for {bug:?}"
        );
    }
    assert!(Bug::ALL.len() >= 15);
}

#[test]
fn correct_envs_have_zero_findings() {
    let opts = CheckOptions::default();
    assert_eq!(check_env(&mut BrokenEnv::new(Bug::None), &opts), vec![]);
    assert_eq!(
        check_env(&mut IdentityEnv::new(4, 20).unwrap(), &opts),
        vec![]
    );
    assert_eq!(
        check_env(
            &mut IdentityEnvBox::new(-1.0, 1.0, 3, 0.05, 20).unwrap(),
            &opts
        ),
        vec![]
    );
    let mut mdp = TimeLimit::new(TwoStateMdp::new(0.9).unwrap(), 25).unwrap();
    assert_eq!(check_env(&mut mdp, &opts), vec![]);
    // A deterministic env passes once seed sensitivity is not expected of it.
    let mut inf = RecordEpisodeStatistics::new(TimeLimit::new(InfiniteEnv::new(), 7).unwrap());
    let no_seed = CheckOptions {
        seed_sensitive: false,
        ..CheckOptions::default()
    };
    assert_eq!(check_env(&mut inf, &no_seed), vec![]);
    // ... and is reported as ignoring the seed otherwise.
    assert_eq!(check_env(&mut inf, &opts).len(), 1);
}

#[test]
fn boxed_envs_are_checked_too() {
    let mut env: Box<dyn Env> = Box::new(BrokenEnv::new(Bug::RewardNan));
    let f = check_env(&mut env, &CheckOptions::default());
    assert_eq!(f.len(), 1);
    assert_eq!(f[0].to_string(), expected(Bug::RewardNan));
}
