"""Gymnasium's own checker on every registered env (and the keyword variants that change
the spaces): it must pass with no warnings beyond those Gymnasium's own env gives."""

import warnings
from typing import Any, Dict, List

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlforge

# Warnings that Gymnasium's check_env gives Gymnasium's own envs of the same spaces (see
# test_gymnasium_gives_its_own_envs_the_same_warnings): CartPole's observation bounds are
# +-inf, and Pendulum's action space is [-2, 2].
INF_LOW = "A Box observation space minimum value is -infinity"
INF_HIGH = "A Box observation space maximum value is infinity"
NOT_NORMALIZED = "For Box action spaces, we recommend using a symmetric and normalized space"


def expected_warnings(env: gymnasium.Env) -> List[str]:
    out = []
    obs = env.observation_space
    if isinstance(obs, gymnasium.spaces.Box):
        if np.any(obs.low == -np.inf):
            out.append(INF_LOW)
        if np.any(obs.high == np.inf):
            out.append(INF_HIGH)
    act = env.action_space
    if isinstance(act, gymnasium.spaces.Box) and (np.any(act.low < -1) or np.any(act.high > 1)):
        out.append(NOT_NORMALIZED)
    return out


def checker_warnings(env: gymnasium.Env) -> List[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


def assert_only(found: List[str], allowed: List[str]) -> None:
    unexpected = [m for m in found if not any(a in m for a in allowed)]
    assert unexpected == [], unexpected
    # Each allowed warning is one Gymnasium gives too, so it must actually be the case here.
    for a in allowed:
        assert any(a in m for m in found), (a, found)


def test_check_env_passes_on_every_registered_env(env_id: str) -> None:
    env = rlforge.make(env_id)
    assert_only(checker_warnings(env), expected_warnings(env))
    env.close()


@pytest.mark.parametrize(
    "env_id,kwargs",
    [
        ("LectureGrid-v0", {"encoding": "index"}),
        ("LectureGrid-v0", {"encoding": "coords"}),
        ("LectureGrid-v0", {"encoding": "coords_multi_discrete"}),
        ("FrozenLake-v1", {"map_name": "8x8", "is_slippery": False}),
        ("Taxi-v4", {"is_rainy": True, "fickle_passenger": True}),
        ("Pendulum-v1", {"g": 9.81}),
    ],
)
def test_check_env_passes_on_keyword_variants(env_id: str, kwargs: Dict[str, Any]) -> None:
    env = rlforge.make(env_id, **kwargs)
    assert_only(checker_warnings(env), expected_warnings(env))


@pytest.mark.parametrize("render_mode", ["rgb_array", "human"])
def test_check_env_passes_with_a_render_mode(render_mode: str) -> None:
    env = rlforge.make("MountainCar-v0", render_mode=render_mode)
    assert checker_warnings(env) == []
    env.close()


def test_check_env_passes_on_the_gymnasium_make_env() -> None:
    env = gymnasium.make("rlforge/Acrobot-v1")
    assert checker_warnings(env.unwrapped) == []


@pytest.mark.parametrize("gym_id", ["CartPole-v1", "Pendulum-v1"])
def test_gymnasium_gives_its_own_envs_the_same_warnings(gym_id: str) -> None:
    theirs = gymnasium.make(gym_id).unwrapped
    ours = rlforge.make(gym_id)
    assert theirs.observation_space == ours.observation_space
    assert theirs.action_space == ours.action_space
    # Render checks aside (Gymnasium's human mode wants a real window here).
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(theirs, skip_render_check=True)
    assert_only([str(w.message) for w in caught], expected_warnings(ours))
