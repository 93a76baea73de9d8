"""rlforge.sb3: the SB3 VecEnv adapter behaves as SB3's DummyVecEnv over Monitor-wrapped
Gymnasium envs (step for step, from the same states), and SB3's PPO learns CartPole on it.

As in test_vec_vs_gymnasium.py, Gymnasium's envs are put in rlforge's start states after
each of their resets (`StartFrom`), since the two seed different generators."""

from typing import Any, List

import gymnasium
import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor  # noqa: E402

import rlforge  # noqa: E402
from rlforge.sb3 import RlforgeVecEnv, make_vec_env  # noqa: E402


class StartFrom(gymnasium.Wrapper):  # type: ignore[type-arg]
    """Gymnasium's CartPole; each reset then puts it in the next queued state."""

    def __init__(self, env: gymnasium.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.starts: List[np.ndarray] = []

    def reset(self, **kwargs: Any) -> Any:
        _, info = self.env.reset(**kwargs)
        assert self.starts, "DummyVecEnv reset an env that rlforge did not reset"
        state = self.starts.pop(0)
        self.env.unwrapped.state = np.array(state, dtype=np.float64)
        return np.array(state, dtype=np.float32), info


def test_import_rlforge_does_not_import_sb3() -> None:
    import subprocess
    import sys

    code = "import sys, rlforge; rlforge.make_vec('CartPole-v1', 2); print('stable_baselines3' in sys.modules, 'torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_adapter_equals_dummy_vec_env_step_for_step() -> None:
    n = 6
    ours = make_vec_env("CartPole-v1", n_envs=n, seed=4)
    assert isinstance(ours, VecEnv)
    wrapped = [StartFrom(Monitor(gymnasium.make("CartPole-v1"))) for _ in range(n)]
    theirs = DummyVecEnv([lambda w=w: w for w in wrapped])
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    o1 = ours.reset()
    for w, s in zip(wrapped, ours.venv.states):
        w.starts.append(s)
    o2 = theirs.reset()
    assert o1.dtype == o2.dtype and o1.tobytes() == o2.tobytes()
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(1100):
        # Even envs balance (reaching the 500-step limit), odd envs act at random.
        a = rng.integers(0, 2, size=n)
        a[::2] = (o1[::2, 2] + 0.5 * o1[::2, 3] > 0).astype(np.int64)
        o1, r1, d1, i1 = ours.step(a)
        for k in np.flatnonzero(d1):
            wrapped[k].starts.append(ours.venv.states[k])
        o2, r2, d2, i2 = theirs.step(a)
        assert o1.tobytes() == o2.tobytes(), t
        assert r1.dtype == r2.dtype == np.float32
        np.testing.assert_array_equal(r1, r2)
        assert d1.dtype == d2.dtype == np.bool_
        np.testing.assert_array_equal(d1, d2)
        assert len(i1) == len(i2) == n
        for k, (x, y) in enumerate(zip(i1, i2)):
            assert sorted(x) == sorted(y), (t, k, x, y)
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            if d1[k]:
                # The episode's last observation, and a reset observation in `obs`.
                assert x["terminal_observation"].tobytes() == y["terminal_observation"].tobytes()
                assert np.all(np.abs(o1[k]) <= 0.05)
                assert x["episode"]["r"] == y["episode"]["r"]
                assert x["episode"]["l"] == y["episode"]["l"]
                ends["truncated" if x["TimeLimit.truncated"] else "terminated"] += 1
    assert ends["truncated"] >= 3 * 2 and ends["terminated"] > 30, ends


def test_seed_then_reset_seeds_env_i_with_seed_plus_i() -> None:
    env = RlforgeVecEnv("CartPole-v1", 3)
    assert env.seed(10) == [10, 11, 12]
    obs = env.reset()
    for i in range(3):
        np.testing.assert_array_equal(obs[i], rlforge.make("CartPole-v1").reset(seed=10 + i)[0])
    unseeded = env.reset()  # seeds are used once
    assert not np.array_equal(obs, unseeded)
    np.testing.assert_array_equal(make_vec_env("CartPole-v1", 3, seed=10).reset(), obs)


def test_attributes_methods_and_render() -> None:
    env = make_vec_env("CartPole-v1", 2, seed=0, render_mode="rgb_array")
    env.reset()
    assert env.render_mode == "rgb_array"
    assert env.get_attr("render_mode") == ["rgb_array", "rgb_array"]
    assert env.get_attr("spec")[0].id == "rlforge/CartPole-v1"
    assert env.has_attr("observation_space") and not env.has_attr("gravity")
    env.set_attr("state", [0.0, 0.0, 0.1, 0.0], indices=1)
    np.testing.assert_array_equal(env.get_attr("state", indices=[1])[0], [0.0, 0.0, 0.1, 0.0])
    with pytest.raises(AttributeError, match="only 'state'"):
        env.set_attr("gravity", 1.0)
    frames = env.env_method("render")
    assert len(frames) == 2 and frames[0].shape == (400, 600, 3)
    big = env.render()
    from stable_baselines3.common.vec_env.base_vec_env import tile_images

    np.testing.assert_array_equal(big, tile_images(frames))  # SB3 tiles one frame per env
    assert not np.array_equal(frames[0], frames[1])
    assert env.env_is_wrapped(Monitor) == [True, True]
    assert env.env_is_wrapped(gymnasium.wrappers.TimeLimit) == [False, False]
    with pytest.raises(AttributeError, match="no method 'seed'"):
        env.env_method("seed", 0)
    env.close()


def test_sb3_wrappers_and_evaluation_run_on_it() -> None:
    env = VecMonitor(make_vec_env("Acrobot-v1", 2, seed=0))
    obs = env.reset()
    assert obs.shape == (2, 6) and obs.dtype == np.float32
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    mean, _ = evaluate_policy(model, make_vec_env("Acrobot-v1", 2, seed=1, max_episode_steps=20), n_eval_episodes=4)
    assert mean == -20.0  # Acrobot never swings up in 20 steps: -1 per step, episode info used


def test_ppo_solves_cartpole_through_the_adapter() -> None:
    """Zoo's PPO settings for CartPole-v1 (8 envs, n_steps 32, 20 epochs, linear schedules)
    reach the maximum return of 500 from seed 0 after 30k steps on this adapter (measured:
    6 of seeds 0-7 reach 500, the lowest mean is 216; DummyVecEnv of Gymnasium's envs with
    the same settings: seeds 3-7 gave 396, 135, 500, 500, 500). The test asserts CartPole's
    classic solving level, 195, over 10 deterministic episodes."""
    torch.set_num_threads(1)
    env = make_vec_env("CartPole-v1", n_envs=8, seed=0)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        ent_coef=0.0,
        learning_rate=lambda f: f * 1e-3,
        clip_range=lambda f: f * 0.2,
        seed=0,
        device="cpu",
    )
    model.learn(30_000)
    assert len(model.ep_info_buffer) > 0  # SB3 saw the episodes' Monitor info
    mean, _ = evaluate_policy(model, make_vec_env("CartPole-v1", 1, seed=1000), n_eval_episodes=10, deterministic=True)
    assert mean >= 195.0, mean
