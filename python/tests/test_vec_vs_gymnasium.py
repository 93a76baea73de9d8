"""rlforge.make_vec equals gymnasium.vector.SyncVectorEnv of Gymnasium's own envs step for
step: observations (bit for bit), rewards, terminated, truncated, and autoreset in both
modes, including truncation at the time limit.

The Gymnasium envs are wrapped in `StartFrom`, which sets `env.unwrapped.state` after each
of Gymnasium's resets to the state rlforge's env reset to (read through
`RlforgeVectorEnv.states`), as test_cartpole_vs_gymnasium.py does for one env. Since the
streams became Gymnasium's that is a no-op check (`test_seeded_vector_resets_equal_gymnasiums`
compares them without it). The toy-text envs compared below start
from a fixed state, so they need no help."""

from typing import Any, Callable, Dict, List

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import rlforge

MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]


class StartFrom(gymnasium.Wrapper):  # type: ignore[type-arg]
    """Gymnasium's CartPole; each reset then puts it in the next queued state."""

    def __init__(self, env: gymnasium.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.starts: List[np.ndarray] = []

    def reset(self, **kwargs: Any) -> Any:
        _, info = self.env.reset(**kwargs)
        # Every Gymnasium reset must have its rlforge counterpart queued: a reset that
        # rlforge did not do is a difference in autoreset behaviour.
        assert self.starts, "Gymnasium reset an env that rlforge did not reset"
        state = self.starts.pop(0)
        self.env.unwrapped.state = np.array(state, dtype=np.float64)
        # CartPole's reset observation is its state in float32.
        return np.array(state, dtype=np.float32), info


def balancing(obs: np.ndarray) -> np.ndarray:
    """Pushes toward where each pole falls: episodes that reach the time limit."""
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)


def compare_infos(ours: Dict[str, Any], theirs: Dict[str, Any], mode: AutoresetMode) -> None:
    assert sorted(ours) == sorted(theirs)
    if mode == AutoresetMode.SAME_STEP and "final_obs" in theirs:
        np.testing.assert_array_equal(ours["_final_obs"], theirs["_final_obs"])
        np.testing.assert_array_equal(ours["_final_info"], theirs["_final_info"])
        assert ours["final_obs"].dtype == theirs["final_obs"].dtype == object
        for a, b in zip(ours["final_obs"], theirs["final_obs"]):
            if b is None:
                assert a is None
            else:
                assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
        assert ours["final_info"] == theirs["final_info"] == {}


def run_cartpole(
    env_id: str,
    autoreset: AutoresetMode,
    n: int,
    steps: int,
    seed: int,
    policy: Callable[[np.ndarray, np.random.Generator], np.ndarray],
    **make_kwargs: Any,
) -> Dict[str, int]:
    mode = autoreset
    ours = rlforge.make_vec(env_id, n, autoreset_mode=mode, **make_kwargs)
    wrapped = [StartFrom(gymnasium.make(env_id)) for _ in range(n)]
    theirs = SyncVectorEnv([lambda w=w: w for w in wrapped], autoreset_mode=mode)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.metadata["autoreset_mode"] == theirs.metadata["autoreset_mode"] == mode

    o1, _ = ours.reset(seed=seed)
    for w, s in zip(wrapped, ours.states):
        w.starts.append(s)
    o2, _ = theirs.reset(seed=seed)
    assert o1.dtype == o2.dtype == np.float32 and o1.tobytes() == o2.tobytes()
    rng = np.random.default_rng(seed)
    counts = {"terminated": 0, "truncated": 0, "resets": 0, "last_ended": 0}
    for t in range(steps):
        a = policy(o1, rng)
        o1, r1, te1, tr1, i1 = ours.step(a)
        # The envs rlforge reset in this step start Gymnasium's resets from the same state.
        reset = ours.reset_mask()
        for k in np.flatnonzero(reset):
            wrapped[k].starts.append(ours.states[k])
        o2, r2, te2, tr2, i2 = theirs.step(a)
        assert all(not w.starts for w in wrapped), f"step {t}: rlforge reset an env Gymnasium did not"
        assert o1.shape == o2.shape and o1.dtype == o2.dtype
        assert o1.tobytes() == o2.tobytes(), (t, np.flatnonzero((o1 != o2).any(axis=1)))
        assert r1.dtype == r2.dtype == np.float64
        np.testing.assert_array_equal(r1, r2)
        assert te1.dtype == tr1.dtype == np.bool_
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        compare_infos(i1, i2, mode)
        theirs_states = np.array([w.unwrapped.state for w in wrapped])
        np.testing.assert_array_equal(ours.states, theirs_states)
        counts["terminated"] += int(te1.sum())
        counts["truncated"] += int(tr1.sum())
        counts["resets"] += int(reset.sum())
        counts["last_ended"] = int((te1 | tr1).sum())
    return counts


def mixed(o: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Even envs balance (and reach the time limit), odd envs act at random (and fall)."""
    a = rng.integers(0, 2, size=len(o))
    a[::2] = balancing(o)[::2]
    return a


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("backend", [{"mode": "auto"}, {"mode": "sync"}, {"mode": "sync", "threads": 2}])
def test_cartpole_v1_equals_gymnasium_sync_vector_env(mode: AutoresetMode, backend: Dict[str, Any]) -> None:
    counts = run_cartpole("CartPole-v1", mode, 8, 1100, 3, mixed, **backend)
    # Both endings and the resets after them were compared.
    assert counts["truncated"] >= 4 * 2, counts  # the balancing envs, twice each
    assert counts["terminated"] > 50, counts
    ended = counts["terminated"] + counts["truncated"]
    if mode == AutoresetMode.SAME_STEP:
        assert counts["resets"] == ended
    else:
        # NEXT_STEP resets on the step after the end: the last step's endings are pending.
        assert counts["resets"] == ended - counts["last_ended"]


@pytest.mark.parametrize("mode", MODES)
def test_cartpole_v0_truncates_at_200(mode: AutoresetMode) -> None:
    counts = run_cartpole("CartPole-v0", mode, 4, 450, 5, mixed)
    assert counts["truncated"] >= 2 * 2, counts


@pytest.mark.parametrize("mode", MODES)
def test_cartpole_with_threads_on_the_batch(mode: AutoresetMode) -> None:
    # 256 envs: CartPoleVec splits them over 2 threads (at least 128 envs per thread).
    assert rlforge.make_vec("CartPole-v1", 256, threads=2).threads == 2
    counts = run_cartpole("CartPole-v1", mode, 256, 60, 1, lambda o, r: r.integers(0, 2, size=len(o)), threads=2)
    assert counts["terminated"] > 0


def run_toy_text(env_id: str, mode: AutoresetMode, actions: np.ndarray, **kwargs: Any) -> Dict[str, int]:
    n = actions.shape[1]
    ours = rlforge.make_vec(env_id, n, autoreset_mode=mode, **kwargs)
    theirs = gymnasium.make_vec(env_id, n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs)
    assert ours.observation_space == theirs.observation_space
    o1, _ = ours.reset(seed=0)
    o2, _ = theirs.reset(seed=0)
    np.testing.assert_array_equal(o1, o2)
    counts = {"terminated": 0, "truncated": 0}
    for t, a in enumerate(actions):
        o1, r1, te1, tr1, i1 = ours.step(a)
        o2, r2, te2, tr2, i2 = theirs.step(a)
        assert o1.dtype == o2.dtype == np.int64
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {t}")
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        # Gymnasium's toy-text envs add {"prob": ...} to every info; rlforge's add none, so
        # only the autoreset entries are compared.
        if mode == AutoresetMode.SAME_STEP:
            assert ("final_obs" in i1) == ("final_obs" in i2)
            if "final_obs" in i2:
                np.testing.assert_array_equal(i1["_final_obs"], i2["_final_obs"])
                for x, y in zip(i1["final_obs"], i2["final_obs"]):
                    assert x == y
        counts["terminated"] += int(te1.sum())
        counts["truncated"] += int(tr1.sum())
    return counts


@pytest.mark.parametrize("mode", MODES)
def test_frozen_lake_equals_gymnasium(mode: AutoresetMode) -> None:
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(260, 6))
    actions[:, 0] = 0  # env 0 stays at the start (left into the wall): truncated at 100
    actions[:, 1] = np.tile([2, 2, 1, 1, 1, 2], 44)[:260]  # env 1 walks to the goal
    counts = run_toy_text("FrozenLake-v1", mode, actions, is_slippery=False)
    assert counts["truncated"] >= 2 and counts["terminated"] > 20, counts


@pytest.mark.parametrize("mode", MODES)
def test_cliff_walking_equals_gymnasium(mode: AutoresetMode) -> None:
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 4, size=(120, 4))
    actions[:, 0] = np.tile([0] + [1] * 11 + [2], 10)[:120]  # up, right x 11, down: the goal
    counts = run_toy_text("CliffWalking-v1", mode, actions)
    assert counts["terminated"] >= 4, counts  # the walk reaches the goal again and again


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize(
    "env_id,kwargs",
    [
        ("CartPole-v1", {}),
        ("MountainCar-v0", {}),
        ("Acrobot-v1", {}),
        ("Pendulum-v1", {}),
        ("MountainCarContinuous-v0", {}),
        ("FrozenLake-v1", {}),
        ("CliffWalkingSlippery-v1", {}),
        ("Taxi-v4", {"is_rainy": True, "fickle_passenger": True}),
    ],
)
def test_seeded_vector_resets_equal_gymnasiums(mode: AutoresetMode, env_id: str, kwargs: Dict[str, Any]) -> None:
    """With the streams Gymnasium's, env i seeded with seed + i and autoresets continuing
    its stream give Gymnasium's vector env's bits with no state copied across."""
    n, steps = 4, 240
    ours = rlforge.make_vec(env_id, n, autoreset_mode=mode, **kwargs)
    theirs = gymnasium.make_vec(env_id, n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs)
    o1, _ = ours.reset(seed=11)
    o2, _ = theirs.reset(seed=11)
    assert o1.tobytes() == o2.astype(o1.dtype).tobytes()
    theirs.action_space.seed(3)
    ends = 0
    for t in range(steps):
        a = theirs.action_space.sample()
        o1, r1, te1, tr1, _ = ours.step(a)
        o2, r2, te2, tr2, _ = theirs.step(a)
        assert o1.tobytes() == o2.astype(o1.dtype).tobytes(), (t, o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        ends += int((te1 | tr1).sum())
    assert ends > 0 or env_id.startswith(("MountainCar", "Acrobot", "CliffWalking", "Taxi"))
