"""rlforge's CartPole steps equal Gymnasium's CartPole-v1 step for step from the same state.

Both envs are put in one state: rlforge's reset state (read through `env.state`, the
float64 physics state) or a chosen one (written through it), copied into Gymnasium's
`env.unwrapped.state`. (The seeded streams are equal too, so `reset(seed=s)` alone gives both
the same state: see test_envs.py's `test_seeded_resets_and_episodes_equal_gymnasiums`.)"""

from typing import Callable, List

import gymnasium
import numpy as np
import pytest

import rlforge


def balancing(obs: np.ndarray) -> int:
    """Pushes toward where the pole falls: long episodes that reach the time limit."""
    return int(obs[2] + 0.5 * obs[3] > 0)


def compare(state: List[float], policy: Callable[[np.ndarray], int], ours: rlforge.RlforgeEnv) -> int:
    theirs = gymnasium.make("CartPole-v1")
    theirs.reset(seed=0)
    theirs.unwrapped.state = np.array(state, dtype=np.float64)
    ours.state = state
    obs = np.array(state, dtype=np.float32)
    steps = 0
    while True:
        a = policy(obs)
        o1, r1, te1, tr1, _ = ours.step(a)
        o2, r2, te2, tr2, _ = theirs.step(a)
        steps += 1
        assert o1.dtype == o2.dtype == np.float32
        assert o1.tobytes() == o2.tobytes(), (steps, o1, o2)
        assert (r1, te1, tr1) == (r2, te2, tr2), steps
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        obs = o1
        if te1 or tr1:
            return steps


@pytest.mark.parametrize("seed", range(5))
def test_from_rlforges_reset_state(seed: int) -> None:
    ours = rlforge.make("CartPole-v1")
    obs, _ = ours.reset(seed=seed)
    state = ours.state
    assert state.dtype == np.float64
    np.testing.assert_array_equal(obs, state.astype(np.float32))
    rng = np.random.default_rng(seed)
    steps = compare(list(state), lambda o: int(rng.integers(2)), ours)
    assert steps < 500  # random play falls: termination compared


def test_until_the_time_limit() -> None:
    ours = rlforge.make("CartPole-v1")
    ours.reset(seed=0)
    assert compare(list(ours.state), balancing, ours) == 500  # truncation compared


@pytest.mark.parametrize(
    "state", [[0.0, 0.0, 0.0, 0.0], [1.5, -0.3, 0.15, 0.4], [-2.3, 1.0, -0.2, -1.5]]
)
def test_from_chosen_states(state: List[float]) -> None:
    ours = rlforge.make("CartPole-v1")
    ours.reset(seed=0)
    compare(state, balancing, ours)
