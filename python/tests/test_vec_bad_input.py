"""Every bad call to make_vec and its vector env raises a clean Python exception naming the
field, the value and what was expected (ValueError, TypeError or rlforge.ResetNeeded), never
a PanicException (a BaseException, which pytest.raises below would not catch)."""

from typing import Any, Callable, Type

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rlforge


def fresh(env_id: str = "CartPole-v1", n: int = 4, **kwargs: Any) -> rlforge.RlforgeVectorEnv:
    envs = rlforge.make_vec(env_id, n, **kwargs)
    envs.reset(seed=0)
    return envs


def ints(*a: int) -> np.ndarray:
    return np.array(a, dtype=np.int64)


CASES = [
    # Construction.
    ("unknown id", lambda: rlforge.make_vec("CartPole-v9", 2), ValueError, "did you mean `CartPole-v1`"),
    ("id not a str", lambda: rlforge.make_vec(3, 2), TypeError, "id must be a str"),
    ("zero envs", lambda: rlforge.make_vec("CartPole-v1", 0), ValueError, "num_envs = 0: expected at least 1"),
    ("negative envs", lambda: rlforge.make_vec("MountainCar-v0", -2), ValueError, "num_envs = -2"),
    ("float envs", lambda: rlforge.make_vec("CartPole-v1", 2.5), TypeError, "num_envs must be an int"),
    ("zero threads", lambda: rlforge.make_vec("CartPole-v1", 2, threads=0), ValueError, "threads = 0"),
    ("bad autoreset str", lambda: rlforge.make_vec("CartPole-v1", 2, autoreset_mode="sometimes"), ValueError, "autoreset_mode = 'sometimes'"),
    ("disabled autoreset", lambda: rlforge.make_vec("CartPole-v1", 2, autoreset_mode=AutoresetMode.DISABLED), ValueError, "always autoreset"),
    ("autoreset of a wrong type", lambda: rlforge.make_vec("CartPole-v1", 2, autoreset_mode=1), TypeError, "autoreset_mode must be"),
    ("async", lambda: rlforge.make_vec("CartPole-v1", 2, vectorization_mode="async"), ValueError, "threads"),
    ("unknown vectorization mode", lambda: rlforge.make_vec("CartPole-v1", 2, vectorization_mode="fast"), ValueError, "vectorization_mode = 'fast'"),
    ("batched for another env", lambda: rlforge.make_vec("Acrobot-v1", 2, mode="batched"), ValueError, "CartPole's only"),
    ("unknown mode", lambda: rlforge.make_vec("CartPole-v1", 2, mode="gpu"), ValueError, "mode = \"gpu\""),
    ("wrappers", lambda: rlforge.make_vec("CartPole-v1", 2, wrappers=[lambda e: e]), ValueError, "wrappers"),
    ("unknown vector kwarg", lambda: rlforge.make_vec("CartPole-v1", 2, vector_kwargs={"copy": False}), TypeError, "unknown vector_kwargs \\['copy'\\]"),
    ("unknown env keyword", lambda: rlforge.make_vec("CartPole-v1", 2, gravity=3.0), TypeError, "gravity"),
    ("bad env keyword value", lambda: rlforge.make_vec("Pendulum-v1", 2, g=float("nan")), ValueError, "g"),
    ("zero max_episode_steps", lambda: rlforge.make_vec("CartPole-v1", 2, max_episode_steps=0), ValueError, "max_episode_steps"),
    ("bad render mode", lambda: rlforge.make_vec("CartPole-v1", 2, render_mode="ansi"), ValueError, "render_mode = 'ansi'"),
    # Reset.
    ("seed list too short", lambda: fresh().reset(seed=[1, 2]), ValueError, "seed has 2 entries, expected num_envs = 4"),
    ("negative seed", lambda: fresh().reset(seed=-1), ValueError, "seed = -1"),
    ("negative seed in a list", lambda: fresh().reset(seed=[0, 1, -1, 2]), ValueError, r"seed\[2\]"),
    ("float seed", lambda: fresh().reset(seed=1.5), TypeError, "seed must be"),
    ("str seed", lambda: fresh().reset(seed="abc"), TypeError, "seed must be"),
    ("bool seed", lambda: fresh().reset(seed=True), TypeError, "seed must be an int"),
    ("reset options", lambda: fresh().reset(options={"reset_mask": np.ones(4, bool)}), ValueError, "no reset options"),
    # Step.
    ("step before reset", lambda: rlforge.make_vec("CartPole-v1", 2).step(ints(0, 1)), rlforge.ResetNeeded, "before reset"),
    ("generic step before reset", lambda: rlforge.make_vec("Acrobot-v1", 2).step(ints(0, 1)), rlforge.ResetNeeded, "before reset"),
    ("too few actions", lambda: fresh().step(ints(0, 1)), ValueError, r"shape \(2,\), expected \(4,\)"),
    ("2-d discrete actions", lambda: fresh().step(np.zeros((4, 1), np.int64)), ValueError, r"expected \(4,\)"),
    ("float actions", lambda: fresh().step(np.zeros(4)), TypeError, "array of integers"),
    ("bool actions", lambda: fresh().step(np.zeros(4, bool)), TypeError, "array of integers"),
    ("action outside", lambda: fresh().step(ints(0, 1, 2, 0)), ValueError, r"env 2.*outside the action space Discrete\(2\)"),
    ("negative action", lambda: fresh().step(ints(-1, 0, 0, 0)), ValueError, "env 0"),
    ("generic action outside", lambda: fresh("Taxi-v3", 3).step(ints(0, 6, 0)), ValueError, "env 1"),
    ("box actions of the wrong shape", lambda: fresh("Pendulum-v1", 3).step(np.zeros(3, np.float32)), ValueError, r"expected \(3, 1\)"),
    ("NaN box action", lambda: fresh("Pendulum-v1", 3).step(np.array([[0.0], [np.nan], [0.0]])), ValueError, "env 1"),
    ("box action out of range", lambda: fresh("MountainCarContinuous-v0", 2).step(np.array([[0.0], [3.0]])), ValueError, "env 1"),
    ("str actions", lambda: fresh().step("left"), TypeError, "actions must be an array"),
    ("object actions", lambda: fresh().step([None] * 4), TypeError, "actions must be an array"),
    # State and render.
    ("state index out of range", lambda: fresh().set_state(4, [0.0] * 4), ValueError, "index = 4"),
    ("state of the wrong length", lambda: fresh().set_state(0, [0.0] * 3), ValueError, "state has 3 elements"),
    ("state not finite", lambda: fresh().set_state(0, [0.0, np.inf, 0.0, 0.0]), ValueError, r"state\[1\]"),
    ("state of another env", lambda: fresh("Acrobot-v1").set_state(0, [0.0] * 4), AttributeError, "only CartPole"),
]


@pytest.mark.parametrize("name,call,exc,match", CASES, ids=[c[0] for c in CASES])
def test_bad_call_raises_a_clean_exception(
    name: str, call: Callable[[], Any], exc: Type[BaseException], match: str
) -> None:
    with pytest.raises(exc, match=match):
        call()


def test_a_batch_still_works_after_a_bad_step() -> None:
    for env_id in ["CartPole-v1", "Taxi-v3"]:
        envs = fresh(env_id, 3)
        ref = fresh(env_id, 3)
        with pytest.raises(ValueError):
            envs.step(ints(0, 0, 9))
        # The bad batch was refused before any env stepped: both go on identically.
        np.testing.assert_array_equal(envs.step(ints(1, 0, 1))[0], ref.step(ints(1, 0, 1))[0])
