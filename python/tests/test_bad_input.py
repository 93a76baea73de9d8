"""Every bad call raises a clean Python exception with rlforge's message (field, value,
expected): ValueError, TypeError or rlforge.ResetNeeded, never a PanicException (which is a
BaseException, so pytest.raises below would not catch it and the test would fail)."""

from typing import Any, Callable, Type

import gymnasium
import numpy as np
import pytest

import rlforge


def fresh(env_id: str, **kwargs: Any) -> rlforge.RlforgeEnv:
    env = rlforge.make(env_id, **kwargs)
    env.reset(seed=0)
    return env


def finished_episode() -> rlforge.RlforgeEnv:
    env = fresh("FrozenLake-v1", is_slippery=False)
    env.step(0)  # left from the start: stays
    env.step(1)  # down
    env.step(2)  # right: the hole at 5
    return env


CASES = [
    # Episode order.
    ("step before reset", lambda: rlforge.make("CartPole-v1").step(0), rlforge.ResetNeeded, "before reset"),
    ("render before reset", lambda: rlforge.make("CartPole-v1", render_mode="rgb_array").render(), rlforge.ResetNeeded, "before reset"),
    ("step after the end", lambda: finished_episode().step(0), rlforge.ResetNeeded, "episode ended"),
    ("step after truncation", lambda: [e := fresh("Pendulum-v1", max_episode_steps=1), e.step(np.zeros(1, np.float32)), e.step(np.zeros(1, np.float32))], rlforge.ResetNeeded, "Truncated"),
    # Discrete actions.
    ("action above the space", lambda: fresh("CartPole-v1").step(2), ValueError, r"outside the action space Discrete\(2\)"),
    ("negative action", lambda: fresh("CartPole-v1").step(-1), ValueError, "outside the action space"),
    ("huge action", lambda: fresh("CartPole-v1").step(2**70), ValueError, "outside the action space"),
    ("numpy action above the space", lambda: fresh("Taxi-v3").step(np.int64(6)), ValueError, r"Discrete\(6\)"),
    ("float action", lambda: fresh("CartPole-v1").step(0.5), TypeError, "must be an integer, found float"),
    ("numpy float action", lambda: fresh("CartPole-v1").step(np.float64(1.0)), TypeError, "must be an integer"),
    ("str action", lambda: fresh("CartPole-v1").step("1"), TypeError, "must be an integer, found str"),
    ("None action", lambda: fresh("CartPole-v1").step(None), TypeError, "must be an integer"),
    ("list action for Discrete", lambda: fresh("CartPole-v1").step([1]), TypeError, "must be an integer"),
    ("array action for Discrete", lambda: fresh("CartPole-v1").step(np.array([1, 0])), TypeError, "must be an integer"),
    # Box actions.
    ("NaN action", lambda: fresh("Pendulum-v1").step(np.array([np.nan], np.float32)), ValueError, "NaN"),
    ("NaN float64 action", lambda: fresh("MountainCarContinuous-v0").step(np.array([np.nan])), ValueError, "NaN"),
    ("wrong shape", lambda: fresh("Pendulum-v1").step(np.zeros(2, np.float32)), ValueError, r"shape \(2,\), expected \(1,\)"),
    ("scalar for a (1,) box", lambda: fresh("Pendulum-v1").step(0.5), ValueError, r"shape \(\), expected \(1,\)"),
    ("2-d action", lambda: fresh("Pendulum-v1").step(np.zeros((1, 1), np.float32)), ValueError, r"shape \(1, 1\)"),
    ("str dtype", lambda: fresh("Pendulum-v1").step(np.array(["a"])), TypeError, "real numbers, found dtype"),
    ("bool dtype", lambda: fresh("Pendulum-v1").step(np.array([True])), TypeError, "found dtype bool"),
    ("complex dtype", lambda: fresh("Pendulum-v1").step(np.array([1j])), TypeError, "found dtype complex"),
    ("object action", lambda: fresh("Pendulum-v1").step(object()), TypeError, "real numbers"),
    ("ragged list", lambda: fresh("Pendulum-v1").step([[1.0], [1.0, 2.0]]), ValueError, "inhomogeneous"),
    # Ids and keywords.
    ("unknown version", lambda: rlforge.make("CartPole-v9"), ValueError, "did you mean `CartPole-v1`"),
    ("malformed id", lambda: rlforge.make("CartPole"), ValueError, "malformed environment id"),
    ("unknown name", lambda: rlforge.make("Humanoid-v4"), ValueError, "registered ids: CartPole-v0"),
    ("id of the wrong type", lambda: rlforge.make(5), TypeError, "id must be a str"),
    ("unknown keyword", lambda: rlforge.make("CartPole-v1", gravity=1.0), TypeError, "no keyword `gravity`; it accepts: sutton_barto_reward"),
    ("keyword on an env with none", lambda: rlforge.make("Taxi-v3", is_rainy=True), TypeError, "no keyword `is_rainy`"),
    ("keyword of the wrong kind", lambda: rlforge.make("Pendulum-v1", g="strong"), ValueError, "invalid g"),
    ("keyword of an unsupported type", lambda: rlforge.make("Pendulum-v1", g=[9.8]), TypeError, "expected a bool, a number or a str"),
    ("probability out of range", lambda: rlforge.make("Taxi-v4", rainy_probability=1.5), ValueError, r"rainy_probability.*\[0, 1\]"),
    ("unknown encoding", lambda: rlforge.make("LectureGrid-v0", encoding="pixels"), ValueError, "one_hot"),
    ("unknown map", lambda: rlforge.make("FrozenLake-v1", map_name="9x9"), ValueError, "map_name"),
    ("zero time limit", lambda: rlforge.make("CartPole-v1", max_episode_steps=0), ValueError, "max_episode_steps"),
    ("negative time limit", lambda: rlforge.make("CartPole-v1", max_episode_steps=-1), ValueError, "max_episode_steps"),
    ("time limit of the wrong type", lambda: rlforge.make("CartPole-v1", max_episode_steps="5"), TypeError, "max_episode_steps must be an int"),
    ("gymnasium.make with an unknown keyword", lambda: gymnasium.make("rlforge/CartPole-v1", gravity=1.0), TypeError, "no keyword `gravity`"),
    # Reset arguments.
    ("negative seed", lambda: rlforge.make("CartPole-v1").reset(seed=-1), ValueError, "invalid seed = -1"),
    ("seed too large", lambda: rlforge.make("CartPole-v1").reset(seed=2**64), ValueError, "invalid seed"),
    ("float seed", lambda: rlforge.make("CartPole-v1").reset(seed=1.5), TypeError, "seed must be an int"),
    ("str seed", lambda: rlforge.make("CartPole-v1").reset(seed="1"), TypeError, "seed must be an int"),
    ("reset options", lambda: rlforge.make("CartPole-v1").reset(options={"low": -0.1}), ValueError, "takes no reset options"),
    ("options of the wrong type", lambda: rlforge.make("CartPole-v1").reset(options=[1]), TypeError, "options must be a dict"),
    # Rendering.
    ("unknown render mode", lambda: rlforge.make("CartPole-v1", render_mode="rgb"), ValueError, "invalid render_mode"),
    ("unsupported render mode", lambda: rlforge.make("CartPole-v1", render_mode="ansi"), ValueError, r"one of \['human', 'rgb_array'\]"),
    # CartPole's state.
    ("state of another env", lambda: fresh("Acrobot-v1").state, AttributeError, "only CartPole"),
    ("state of the wrong length", lambda: setattr(fresh("CartPole-v1"), "state", [0.0, 0.0]), ValueError, "2 elements, expected 4"),
    ("NaN state", lambda: setattr(fresh("CartPole-v1"), "state", [0.0, np.nan, 0.0, 0.0]), ValueError, "not finite"),
]


@pytest.mark.parametrize("name,call,exc,match", CASES, ids=[c[0] for c in CASES])
def test_bad_call_raises_a_clean_exception(
    name: str, call: Callable[[], Any], exc: Type[BaseException], match: str
) -> None:
    with pytest.raises(exc, match=match):
        call()


def test_there_are_at_least_thirty_bad_calls() -> None:
    assert len(CASES) >= 30


def test_an_env_still_works_after_a_bad_call() -> None:
    env = fresh("CartPole-v1")
    with pytest.raises(ValueError):
        env.step(7)
    obs, reward, terminated, truncated, _ = env.step(1)
    assert reward == 1.0 and obs.shape == (4,)


def test_reset_needed_is_a_runtime_error() -> None:
    assert issubclass(rlforge.ResetNeeded, RuntimeError)
