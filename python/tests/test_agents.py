"""rlforge.PPO & co.: SB3-shaped training, prediction and files, checked against the CLI
(same weights, same files), against Gymnasium's own CartPole (the lecture's snippet), and on
envs written in Python."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from typing import Any, Dict, List, Optional

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import rlforge

ALGOS = [rlforge.PPO, rlforge.A2C, rlforge.A3C, rlforge.REINFORCE, rlforge.ActorCritic]


def cli_train(bin_: str, out: str, algo: str, env: str, seed: int, steps: int) -> None:
    subprocess.run(
        [bin_, "train", algo, env, "--seed", str(seed), "--steps", str(steps), "--out", out,
         "--quiet", "--eval-every", "0"],
        check=True,
        capture_output=True,
    )


def obs_batch(n: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.uniform(-0.2, 0.2, size=(n, 4)).astype(np.float32)


# -- the CLI and Python train the same model ---------------------------------------------


def test_learn_ends_with_the_weights_of_rlforge_train(rlforge_bin: str, tmp_path: Any) -> None:
    out = str(tmp_path / "run")
    cli_train(rlforge_bin, out, "ppo", "CartPole-v1", 3, 30_000)
    cli_model = rlforge.PPO.load(out)
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=3).learn(30_000)
    assert model.num_timesteps == cli_model.num_timesteps
    np.testing.assert_array_equal(model.parameters(), cli_model.parameters())
    obs = obs_batch()
    a, _ = model.predict(obs, deterministic=True)
    b, _ = cli_model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)


def test_the_cli_evaluates_a_model_saved_from_python(rlforge_bin: str, tmp_path: Any) -> None:
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=1).learn(20_000)
    model.save(tmp_path / "model")
    path = tmp_path / "model.safetensors"
    assert path.is_file()
    res = subprocess.run(
        [rlforge_bin, "eval", str(path), "--episodes", "5", "--json"],
        check=True,
        capture_output=True,
        text=True,
    )
    report = json.loads(res.stdout)
    # The CLI's deterministic episodes (reset with seed + k) give the returns that the
    # Python model gives on rlforge's env with the same seeds.
    env = rlforge.make("CartPole-v1")
    returns = []
    for k in range(5):
        obs, _ = env.reset(seed=k)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total += r
            done = term or trunc
        returns.append(total)
    assert report["mean"] == pytest.approx(np.mean(returns), abs=1e-9), (report, returns)


def test_save_load_round_trip_predicts_and_continues_identically(tmp_path: Any) -> None:
    a = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=4).learn(8_192)
    a.save(tmp_path / "a.safetensors")
    b = rlforge.PPO.load(tmp_path / "a")
    np.testing.assert_array_equal(a.parameters(), b.parameters())
    obs = obs_batch()
    np.testing.assert_array_equal(a.predict(obs, deterministic=True)[0],
                                  b.predict(obs, deterministic=True)[0])
    # Continuing after the round trip equals continuing in memory.
    a.learn(8_192)
    b.learn(8_192)
    assert a.num_timesteps == b.num_timesteps == 16_384
    np.testing.assert_array_equal(a.parameters(), b.parameters())


@pytest.mark.parametrize("cls,extra", [(rlforge.A2C, []), (rlforge.A3C, ["--set", "workers=1"])])
def test_continuing_equals_rlforge_resume(
    rlforge_bin: str, tmp_path: Any, cls: Any, extra: List[str]
) -> None:
    """learn(n1) then learn(n2) is the run of n1 + n2 steps resumed after n1, as the CLI's
    pause-and-resume gives it (A3C with one worker, whose runs are deterministic)."""
    out = str(tmp_path / "run")
    subprocess.run(
        [rlforge_bin, "train", cls.algorithm, "CartPole-v1", "--seed", "2", "--steps", "20000",
         "--out", out, "--quiet", "--eval-every", "0", "--checkpoint-every", "1",
         "--stop-after-steps", "10000", *extra],
        check=True, capture_output=True,
    )
    subprocess.run([rlforge_bin, "resume", out, "--quiet"], check=True, capture_output=True)
    cli = cls.load(out)
    kwargs = {"workers": 1} if cls is rlforge.A3C else {}
    model = cls("MlpPolicy", "CartPole-v1", seed=2, checkpoint_every=1, **kwargs)
    model.learn(10_000)
    model.learn(10_000)
    assert model.num_timesteps == cli.num_timesteps == 20_000
    np.testing.assert_array_equal(model.parameters(), cli.parameters())


# -- the lecture's snippet ------------------------------------------------------------------


def test_the_lectures_snippet_balances_gymnasiums_cartpole_for_500_steps(tmp_path: Any) -> None:
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0)
    model.learn(total_timesteps=100_000)
    model.save(tmp_path / "ppo_cartpole")
    del model
    model = rlforge.PPO.load(tmp_path / "ppo_cartpole")
    # The lecture's example, with Gymnasium's 5-tuple API, on Gymnasium's own env.
    env = gymnasium.make("CartPole-v1", render_mode="rgb_array")
    lengths = []
    for episode in range(5):
        obs, info = env.reset(seed=episode)
        steps, done = 0, False
        while not done:
            action, _state = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            frame = env.render()
            steps += 1
            done = terminated or truncated
        assert frame.shape == (400, 600, 3)
        lengths.append(steps)
    assert lengths == [500] * 5


# -- every algorithm ------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_every_algorithm_learns_predicts_saves_and_loads(cls: Any, tmp_path: Any) -> None:
    model = cls("MlpPolicy", "CartPole-v1", seed=0).learn(3_000)
    # Whole updates, as the CLI's --steps: the total rounds down to the update size
    # (REINFORCE's updates are whole episodes and end at or past it).
    assert 1_500 <= model.num_timesteps <= 3_600
    hist = model.history()
    assert hist and hist[-1]["global_step"] == model.num_timesteps
    action, state = model.predict(np.zeros(4, dtype=np.float32), deterministic=True)
    assert state is None and action.shape == () and action.dtype == np.int64
    assert int(action) in (0, 1)
    actions, _ = model.predict(obs_batch(), deterministic=True)
    assert actions.shape == (64,)
    model.save(tmp_path / "m")
    back = cls.load(tmp_path / "m")
    np.testing.assert_array_equal(back.parameters(), model.parameters())
    np.testing.assert_array_equal(back.predict(obs_batch(), deterministic=True)[0], actions)


@pytest.mark.parametrize("cls", [rlforge.PPO, rlforge.A2C, rlforge.REINFORCE,
                                 rlforge.ActorCritic], ids=lambda c: c.__name__)
def test_the_same_seed_trains_bit_identical_models(cls: Any) -> None:
    a = cls("MlpPolicy", "CartPole-v1", seed=9).learn(4_000)
    b = cls("MlpPolicy", "CartPole-v1", seed=9).learn(4_000)
    c = cls("MlpPolicy", "CartPole-v1", seed=10).learn(4_000)
    np.testing.assert_array_equal(a.parameters(), b.parameters())
    assert not np.array_equal(a.parameters(), c.parameters())


def test_continuous_actions_come_back_in_the_box() -> None:
    model = rlforge.PPO("MlpPolicy", "Pendulum-v1", seed=0).learn(4_096)
    action, _ = model.predict(np.array([1.0, 0.0, 0.0], dtype=np.float32))
    assert action.shape == (1,) and action.dtype == np.float32
    assert -2.0 <= float(action[0]) <= 2.0
    batch, _ = model.predict(np.zeros((5, 3), dtype=np.float32))
    assert batch.shape == (5, 1)


def test_stochastic_predictions_are_seeded() -> None:
    def samples(seed: int) -> np.ndarray:
        m = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=seed)
        return m.predict(np.zeros((200, 4), dtype=np.float32))[0]

    a, b = samples(0), samples(0)
    np.testing.assert_array_equal(a, b)
    # An untrained policy is near uniform: both actions come up.
    assert 40 < int(a.sum()) < 160


def test_hyperparameters_reach_the_config() -> None:
    m = rlforge.PPO("MlpPolicy", "CartPole-v1", n_steps=64, num_envs=2, learning_rate=1e-3,
                    policy_kwargs=dict(hidden=[16]))
    cfg = m.config()
    assert "n_steps = 64" in cfg and "num_envs = 2" in cfg and "learning_rate = 0.001" in cfg
    assert m.n_envs == 2
    assert m.parameters().size < 500  # one hidden layer of 16 units
    # Old names still work (the one vocabulary keeps them as aliases).
    assert "n_steps = 32" in rlforge.PPO("MlpPolicy", "CartPole-v1", num_steps=32).config()


# -- callbacks and Ctrl-C -----------------------------------------------------------------


def test_a_callback_sees_every_update_and_can_stop_the_run() -> None:
    seen: List[Dict[str, Any]] = []

    def cb(m: Dict[str, Any]) -> Optional[bool]:
        seen.append(m)
        return m["update"] < 3

    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0).learn(100_000, callback=cb)
    assert [m["update"] for m in seen] == [1, 2, 3]
    per_update = seen[0]["global_step"]
    assert model.num_timesteps == 3 * per_update
    assert {"policy_loss", "value_loss", "entropy", "approx_kl", "episode_returns"} <= set(seen[0])

    class Counter:
        n = 0

        def on_update(self, m: Dict[str, Any]) -> None:
            self.n += 1

    c = Counter()
    rlforge.A2C("MlpPolicy", "CartPole-v1").learn(2_000, callback=c)
    assert c.n > 0


def test_an_exception_in_the_callback_propagates() -> None:
    class Boom(Exception):
        pass

    def cb(m: Dict[str, Any]) -> None:
        if m["update"] == 2:
            raise Boom("stop here")

    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0)
    with pytest.raises(Boom, match="stop here"):
        model.learn(100_000, callback=cb)


CTRL_C = textwrap.dedent(
    """
    import sys, rlforge, numpy as np
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0)
    def cb(m):
        if m["update"] == 1:
            print("training", m["global_step"], flush=True)
    try:
        model.learn(50_000_000, callback=cb)
    except KeyboardInterrupt:
        a, _ = model.predict(np.zeros(4, dtype=np.float32), deterministic=True)
        print("interrupted", model.num_timesteps, int(a), flush=True)
        sys.exit(0)
    print("not interrupted", flush=True)
    """
)


def test_ctrl_c_stops_training_cleanly_and_keeps_the_model() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", CTRL_C], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline().split()
        assert first[0] == "training", first
        per_update = int(first[1])
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    words = out.split()
    assert words[0] == "interrupted", out
    steps = int(words[1])
    # Stopped at an update boundary: whole updates, and far from the end.
    assert 0 < steps < 50_000_000 and steps % per_update == 0, (steps, per_update)


# -- envs written in Python ---------------------------------------------------------------


class Corridor(gymnasium.Env):  # type: ignore[type-arg]
    """Walk right along a corridor of 8 cells: +1 at the end, -0.01 a step, 30 steps."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.pos = 0
        self.t = 0

    def reset(self, *, seed: Optional[int] = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.pos = int(self.np_random.integers(0, 3))
        self.t = 0
        return np.array([self.pos / 7], dtype=np.float32), {}

    def step(self, action: Any) -> Any:
        self.pos = max(0, min(7, self.pos + (1 if int(action) == 1 else -1)))
        self.t += 1
        done = self.pos == 7
        reward = 1.0 if done else -0.01
        return np.array([self.pos / 7], dtype=np.float32), reward, done, self.t >= 30, {}


def test_ppo_learns_a_python_env() -> None:
    env = Corridor()
    model = rlforge.PPO("MlpPolicy", env, seed=0, n_steps=128, num_minibatches=4)
    assert model.n_envs == 1 and model.env_id == "python:Corridor"
    model.learn(6_000)
    # The optimal policy walks right from every start.
    actions, _ = model.predict(np.arange(7, dtype=np.float32)[:, None] / 7, deterministic=True)
    assert actions.tolist() == [1] * 7
    mean, _ = rlforge.evaluate_policy(model, Corridor(), n_eval_episodes=10, seed=0)
    assert mean > 0.9


def test_a_callable_env_trains_on_several_envs_and_a_sync_vector_env_on_its_envs() -> None:
    m = rlforge.A2C("MlpPolicy", Corridor, seed=0, num_envs=4).learn(2_000)
    assert m.n_envs == 4 and m.num_timesteps >= 2_000
    venv = gymnasium.vector.SyncVectorEnv([Corridor for _ in range(3)])
    m = rlforge.PPO("MlpPolicy", venv, seed=0, n_steps=32).learn(500)
    assert m.n_envs == 3


class CorridorVec(gymnasium.vector.VectorEnv):  # type: ignore[type-arg]
    """Corridor written as a numpy vector env, SAME_STEP autoreset (Gymnasium 1.x style)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self.single_observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.pos = np.zeros(num_envs, dtype=np.int64)
        self.t = np.zeros(num_envs, dtype=np.int64)
        self.resets = 0

    def reset(self, *, seed: Any = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.resets += 1
        self.pos = self.np_random.integers(0, 3, self.num_envs)
        self.t[:] = 0
        return (self.pos / 7).astype(np.float32)[:, None], {}

    def step(self, actions: Any) -> Any:
        self.pos = np.clip(self.pos + np.where(np.asarray(actions) == 1, 1, -1), 0, 7)
        self.t += 1
        term = self.pos == 7
        trunc = (self.t >= 30) & ~term
        reward = np.where(term, 1.0, -0.01)
        obs = (self.pos / 7).astype(np.float32)[:, None]
        info: Dict[str, Any] = {}
        done = term | trunc
        if done.any():
            info["final_obs"] = np.array([o if d else None for o, d in zip(obs, done)],
                                         dtype=object)
            info["_final_obs"] = done
            self.pos[done] = self.np_random.integers(0, 3, int(done.sum()))
            self.t[done] = 0
            obs = (self.pos / 7).astype(np.float32)[:, None]
        return obs, reward, term, trunc, info


def test_ppo_learns_a_python_vector_env_stepped_as_a_batch() -> None:
    venv = CorridorVec(4)
    model = rlforge.PPO("MlpPolicy", venv, seed=0, n_steps=64, num_minibatches=4)
    assert model.n_envs == 4 and model.env_id == "python:CorridorVec"
    model.learn(8_000)
    assert venv.resets >= 1
    actions, _ = model.predict(np.arange(7, dtype=np.float32)[:, None] / 7, deterministic=True)
    assert actions.tolist() == [1] * 7
    # NEXT_STEP vector envs other than SyncVectorEnv are refused up front, with the reason.
    other = CorridorVec(2)
    other.metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}
    with pytest.raises(TypeError, match="SAME_STEP"):
        rlforge.PPO("MlpPolicy", other)


def test_gymnasiums_cartpole_trains_through_python() -> None:
    """Gymnasium's own CartPole, stepped from Rust through Python, learns as rlforge's does."""
    model = rlforge.PPO("MlpPolicy", gymnasium.make("CartPole-v1"), seed=0, num_envs=1,
                        n_steps=512, num_minibatches=8)
    model.learn(40_000)
    mean, _ = rlforge.evaluate_policy(model, gymnasium.make("CartPole-v1"), 5, seed=0)
    assert mean >= 300, mean


def test_a_python_model_loads_with_its_env(tmp_path: Any) -> None:
    model = rlforge.PPO("MlpPolicy", Corridor(), seed=0, n_steps=64).learn(256)
    model.save(tmp_path / "c")
    with pytest.raises(ValueError, match="python:Corridor"):
        rlforge.PPO.load(tmp_path / "c")  # not a registry env: needs env=
    back = rlforge.PPO.load(tmp_path / "c", env=Corridor())
    np.testing.assert_array_equal(back.parameters(), model.parameters())
    back.learn(256)
    assert back.num_timesteps == 512


def test_an_rlforge_env_trains_natively() -> None:
    m = rlforge.PPO("MlpPolicy", rlforge.make("CartPole-v1"), seed=3)
    assert m.env_id == "CartPole-v1" and m.n_envs == 8  # the preset's envs, in Rust
    m2 = rlforge.PPO("MlpPolicy", gymnasium.make("rlforge/CartPole-v1"), seed=3)
    assert m2.env_id == "CartPole-v1"
    m3 = rlforge.PPO("MlpPolicy", rlforge.make("CartPole-v1", max_episode_steps=50), seed=3)
    assert m3.env_id.startswith("python:")  # other settings: stepped as a Python env


def test_evaluate_policy_matches_a_hand_loop() -> None:
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0).learn(10_000)
    rets, lens = rlforge.evaluate_policy(model, "CartPole-v1", 4, return_episode_rewards=True,
                                         seed=7)
    env = rlforge.make("CartPole-v1")
    obs, _ = env.reset(seed=7)
    total, n, done = 0.0, 0, False
    while not done:
        a, _ = model.predict(obs, deterministic=True)
        obs, r, term, trunc, _ = env.step(a)
        total, n, done = total + r, n + 1, term or trunc
    assert rets[0] == total and lens[0] == n and len(rets) == 4


# -- bad input ------------------------------------------------------------------------------


class DictObs(Corridor):
    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Dict({"x": spaces.Discrete(2)})


class BadStep(Corridor):
    def step(self, action: Any) -> Any:
        raise RuntimeError("the env broke")


class WrongShape(Corridor):
    def step(self, action: Any) -> Any:
        obs, r, term, trunc, info = super().step(action)
        return np.zeros(3, dtype=np.float32), r, term, trunc, info


def _saved_model() -> str:
    """An untrained PPO model saved once per process (for the bad `load` calls)."""
    import tempfile

    path = os.path.join(tempfile.gettempdir(), f"rlforge-bad-calls-{os.getpid()}.safetensors")
    if not os.path.exists(path):
        rlforge.PPO("MlpPolicy", "CartPole-v1").save(path)
    return path


BAD_CALLS = [
    (lambda: rlforge.PPO("CnnPolicy", "CartPole-v1"), ValueError, "policy"),
    (lambda: rlforge.PPO("MlpPolicy", "NoSuchEnv-v0"), ValueError, "NoSuchEnv-v0"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", batch_size=64), TypeError, "batch_size"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", learning_rate=-1.0), ValueError,
     "learning_rate"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", gamma=1.5), ValueError, "gamma"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", n_steps="many"), ValueError, "n_steps"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", num_envs=0), ValueError, "num_envs"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", policy_kwargs=dict(hidden=[0])),
     ValueError, "hidden"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", policy_kwargs=dict(layers=[8])),
     TypeError, "layers"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", env_id="Pendulum-v1"), ValueError,
     "env_id"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", seed=-1), TypeError, "seed"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1", seed=1.5), TypeError, "seed"),
    (lambda: rlforge.PPO("MlpPolicy", 42), TypeError, "env must be"),
    (lambda: rlforge.PPO("MlpPolicy", DictObs()), TypeError, "observation_space"),
    (lambda: rlforge.PPO("MlpPolicy", Corridor(), num_envs=4), ValueError, "num_envs"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1").learn(0), ValueError, "total_timesteps"),
    (lambda: rlforge.PPO.load(_saved_model(), num_envs=3), ValueError, "num_envs"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1").learn("100"), TypeError,
     "total_timesteps"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1").learn(1000, callback=3), TypeError,
     "callback"),
    (lambda: rlforge.PPO("MlpPolicy", BadStep(), n_steps=64).learn(256), RuntimeError,
     "the env broke"),
    (lambda: rlforge.PPO("MlpPolicy", WrongShape(), n_steps=64).learn(256), ValueError,
     "observation has 3 values"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1").predict(np.zeros(5)), ValueError,
     "shape"),
    (lambda: rlforge.PPO("MlpPolicy", "CartPole-v1").predict(np.array(["a"] * 4)), TypeError,
     "dtype"),
    (lambda: rlforge.PPO.load("/nonexistent/model.safetensors"), FileNotFoundError,
     "nonexistent"),
    (lambda: rlforge.evaluate_policy(rlforge.PPO("MlpPolicy", "CartPole-v1"), "CartPole-v1",
                                     0), ValueError, "n_eval_episodes"),
    (lambda: rlforge.evaluate_policy(rlforge.PPO("MlpPolicy", "CartPole-v1"), 5), TypeError,
     "env"),
]


@pytest.mark.parametrize("call,exc,fragment", BAD_CALLS, ids=[str(i) for i in range(len(BAD_CALLS))])
def test_bad_agent_calls_raise_clear_errors(call: Any, exc: Any, fragment: str) -> None:
    with pytest.raises(exc, match=fragment):
        call()


def test_unreadable_and_mismatched_files_raise_value_errors(tmp_path: Any) -> None:
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="garbage"):
        rlforge.PPO.load(garbage)
    rlforge.PPO("MlpPolicy", "CartPole-v1").learn(256 * 4).save(tmp_path / "ppo")
    with pytest.raises(ValueError, match="algorithm"):
        rlforge.A2C.load(tmp_path / "ppo")
    with pytest.raises(ValueError, match="observation_space"):
        rlforge.PPO.load(tmp_path / "ppo", env=Corridor())
    # The error names the field and value, the way the CLI says it.
    with pytest.raises(ValueError) as e:
        rlforge.PPO("MlpPolicy", "CartPole-v1", clip_range=0.0)
    assert "clip_range = 0" in str(e.value)


def test_verbose_prints_updates_and_the_progress_bar_runs(capsys: Any) -> None:
    model = rlforge.A2C("MlpPolicy", "CartPole-v1", seed=0, verbose=1)
    model.learn(2_000, progress_bar=True, log_interval=10)
    out = capsys.readouterr().out.splitlines()
    assert out and all(line.startswith("update ") for line in out)
    assert [int(line.split()[1]) % 10 for line in out] == [0] * len(out)


def test_vector_envs_of_rlforge_train_natively_and_gymnasium_make_vec_builds_them() -> None:
    venv = rlforge.make_vec("CartPole-v1", 4)
    m = rlforge.PPO("MlpPolicy", venv, seed=0)
    assert m.env_id == "CartPole-v1" and m.n_envs == 4
    g = gymnasium.make_vec("rlforge/CartPole-v1", 3)
    assert isinstance(g, rlforge.RlforgeVectorEnv) and g.num_envs == 3
    obs, _ = g.reset(seed=0)
    assert obs.shape == (3, 4) and obs.dtype == np.float32
    same = rlforge.make_vec("CartPole-v1", 2, autoreset_mode="same_step", max_episode_steps=50)
    m2 = rlforge.PPO("MlpPolicy", same, seed=0, n_steps=64)  # other settings: stepped from Python
    assert m2.env_id.startswith("python:") and m2.n_envs == 2
    m2.learn(512)


def test_learn_releases_the_gil_while_training() -> None:
    """Another Python thread keeps running while a model trains (the GIL is taken back only
    at update boundaries)."""
    import threading

    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0)
    done = threading.Event()
    ticks = [0]

    def spin() -> None:
        while not done.is_set():
            ticks[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    start = time.perf_counter()
    model.learn(30_000)
    elapsed = time.perf_counter() - start
    done.set()
    t.join()
    # A held GIL would leave the spinner only the update boundaries; released, it spins
    # for the whole run (a Python loop does millions of increments a second).
    assert ticks[0] > 200_000 * elapsed, (ticks[0], elapsed)


def test_learn_of_fewer_steps_than_an_update_runs_one_update() -> None:
    """As SB3's ``learn`` collects at least one rollout: the zoo preset's updates are 256
    steps, so ``learn(32)`` after 9,984 steps (39 updates) runs the 40th."""
    model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=1).learn(10_000)
    assert model.num_timesteps == 9_984
    model.learn(32)
    assert model.num_timesteps == 10_240
    model.learn(1)
    assert model.num_timesteps == 10_496
