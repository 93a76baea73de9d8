"""rlforge.make_vec: Gymnasium's vector API (spaces, dtypes, metadata, infos, wrappers),
equality with rlforge's single envs for every registered id, seeding and determinism
(same seed, same outputs; threads and backends do not change them)."""

from typing import Any, List, Tuple

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import rlforge

MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]


def random_actions(envs: rlforge.RlforgeVectorEnv, steps: int, seed: int) -> List[Any]:
    envs.action_space.seed(seed)
    return [envs.action_space.sample() for _ in range(steps)]


def rollout(envs: rlforge.RlforgeVectorEnv, seed: Any, actions: List[Any]) -> List[Tuple[Any, ...]]:
    out: List[Tuple[Any, ...]] = [envs.reset(seed=seed)]
    for a in actions:
        out.append(envs.step(a))
    return out


def assert_same(a: List[Tuple[Any, ...]], b: List[Tuple[Any, ...]]) -> None:
    assert len(a) == len(b)
    for t, (x, y) in enumerate(zip(a, b)):
        for u, v in zip(x, y):
            if isinstance(u, dict):
                assert sorted(u) == sorted(v), t
                for k in u:
                    if k == "final_obs":
                        assert all((p is None and q is None) or np.array_equal(p, q) for p, q in zip(u[k], v[k])), t
                    elif k != "final_info":
                        np.testing.assert_array_equal(u[k], v[k])
            else:
                assert u.dtype == v.dtype and u.tobytes() == v.tobytes(), t


def test_make_vec_is_a_gymnasium_vector_env(env_id: str) -> None:
    """Gymnasium has no checker for vector envs (1.4's env_checker takes one Env); its
    passive checker's space and observation checks run here on the batched spaces, with
    warnings as errors, beside checks of the vector API's shapes and dtypes."""
    import warnings

    from gymnasium.utils.passive_env_checker import check_action_space, check_obs, check_observation_space

    envs = rlforge.make_vec(env_id, 3)
    single = rlforge.make(env_id)
    assert isinstance(envs, gymnasium.vector.VectorEnv)
    assert envs.num_envs == 3
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == batch_space(single.observation_space, 3)
    assert envs.action_space == batch_space(single.action_space, 3)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.spec is not None and envs.spec.max_episode_steps == single.spec.max_episode_steps
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_observation_space(envs.observation_space)
        check_action_space(envs.action_space)
        obs, infos = envs.reset(seed=0)
        check_obs(obs, envs.observation_space, "reset")
    assert isinstance(infos, dict)
    assert obs in envs.observation_space and obs.dtype == envs.observation_space.dtype
    for a in random_actions(envs, 30, 0):
        obs, rew, te, tr, infos = envs.step(a)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_obs(obs, envs.observation_space, "step")
        assert obs in envs.observation_space
        assert obs.dtype == envs.observation_space.dtype
        assert rew.shape == te.shape == tr.shape == (3,)
        assert rew.dtype == np.float64 and te.dtype == np.bool_ and tr.dtype == np.bool_
        assert isinstance(infos, dict)
    envs.close()
    assert envs.closed


def test_backend_choice() -> None:
    assert rlforge.make_vec("CartPole-v1", 4).backend == "CartPoleVec"
    assert rlforge.make_vec("CartPole-v0", 4).backend == "CartPoleVec"
    assert rlforge.make_vec("rlforge/CartPole-v1", 4).backend == "CartPoleVec"
    assert rlforge.make_vec("CartPole-v1", 4, vectorization_mode="sync").backend == "SyncVectorEnv"
    assert rlforge.make_vec("MountainCar-v0", 4).backend == "SyncVectorEnv"
    threaded = rlforge.make_vec("MountainCar-v0", 64, threads=2)
    assert threaded.backend == "ThreadedVectorEnv" and threaded.threads == 2
    assert rlforge.make_vec("CartPole-v1", 4, vectorization_mode=gymnasium.VectorizeMode.VECTOR_ENTRY_POINT).backend == "CartPoleVec"


@pytest.mark.parametrize("mode", MODES)
def test_each_env_equals_rlforges_single_env(env_id: str, mode: AutoresetMode) -> None:
    """Env i of make_vec(seed=s) is rlforge.make(id) reset with s + i and stepped with the
    same actions, autoreset as Gymnasium's vector envs do (the single envs are checked
    against Gymnasium's in test_cartpole_vs_gymnasium.py and the Rust tests)."""
    n, steps = 3, 250
    envs = rlforge.make_vec(env_id, n, autoreset_mode=mode, max_episode_steps=40)
    singles = [rlforge.make(env_id, max_episode_steps=40) for _ in range(n)]
    obs, _ = envs.reset(seed=10)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=10 + i)
        np.testing.assert_array_equal(obs[i], o)
    pending = [False] * n
    ends = 0
    for t, a in enumerate(random_actions(envs, steps, 1)):
        obs, rew, te, tr, infos = envs.step(a)
        for i, e in enumerate(singles):
            if mode == AutoresetMode.NEXT_STEP and pending[i]:
                o, _ = e.reset()
                want = (o, 0.0, False, False)
                pending[i] = False
            else:
                o, r, te_i, tr_i, _ = e.step(a[i])
                want = (o, r, te_i, tr_i)
                if te_i or tr_i:
                    ends += 1
                    if mode == AutoresetMode.SAME_STEP:
                        assert infos["_final_obs"][i]
                        np.testing.assert_array_equal(infos["final_obs"][i], o)
                        o, _ = e.reset()
                        want = (o, r, te_i, tr_i)
                    else:
                        pending[i] = True
            np.testing.assert_array_equal(obs[i], want[0], err_msg=f"{env_id} step {t} env {i}")
            assert (rew[i], te[i], tr[i]) == want[1:], (t, i)
    assert ends > 0


@pytest.mark.parametrize("mode", MODES)
def test_same_seed_same_outputs(mode: AutoresetMode) -> None:
    for env_id in ["CartPole-v1", "Acrobot-v1", "Pendulum-v1", "Taxi-v3"]:
        a = rlforge.make_vec(env_id, 5, autoreset_mode=mode)
        actions = random_actions(a, 300, 2)
        first = rollout(a, 7, actions)
        assert_same(first, rollout(rlforge.make_vec(env_id, 5, autoreset_mode=mode), 7, actions))
        assert_same(first, rollout(a, 7, actions))  # reseeding the same object


@pytest.mark.parametrize("mode", MODES)
def test_threads_and_backends_do_not_change_results(mode: AutoresetMode) -> None:
    n = 512  # enough for CartPoleVec to split across 2 threads
    base = rlforge.make_vec("CartPole-v1", n, autoreset_mode=mode)
    actions = random_actions(base, 120, 3)
    want = rollout(base, 11, actions)
    for kwargs in [{"threads": 2}, {"mode": "sync"}, {"mode": "sync", "threads": 2}]:
        other = rlforge.make_vec("CartPole-v1", n, autoreset_mode=mode, **kwargs)
        assert_same(want, rollout(other, 11, actions))
    pend = rlforge.make_vec("Pendulum-v1", 64, autoreset_mode=mode)
    actions = random_actions(pend, 60, 4)
    assert_same(rollout(pend, 1, actions), rollout(rlforge.make_vec("Pendulum-v1", 64, autoreset_mode=mode, threads=2), 1, actions))


def test_seed_lists() -> None:
    envs = rlforge.make_vec("CartPole-v1", 4)
    by_int, _ = envs.reset(seed=20)
    by_list, _ = envs.reset(seed=[20, 21, 22, 23])
    np.testing.assert_array_equal(by_int, by_list)
    by_array, _ = envs.reset(seed=np.arange(20, 24))
    np.testing.assert_array_equal(by_int, by_array)
    by_numpy_int, _ = envs.reset(seed=np.uint32(20))
    np.testing.assert_array_equal(by_int, by_numpy_int)
    mixed, _ = envs.reset(seed=[23, None, np.int64(5), 23])
    np.testing.assert_array_equal(mixed[0], by_int[3])
    np.testing.assert_array_equal(mixed[3], by_int[3])
    single = rlforge.make("CartPole-v1")
    np.testing.assert_array_equal(mixed[2], single.reset(seed=5)[0])
    assert not np.array_equal(mixed[1], by_int[1])  # None continued env 1's stream
    generic = rlforge.make_vec("Acrobot-v1", 3)
    a, _ = generic.reset(seed=[4, 4, None])
    np.testing.assert_array_equal(a[0], a[1])
    np.testing.assert_array_equal(a[0], rlforge.make("Acrobot-v1").reset(seed=4)[0])


def test_unseeded_reset_continues_each_stream() -> None:
    envs = rlforge.make_vec("CartPole-v1", 3)
    first, _ = envs.reset(seed=0)
    again, _ = envs.reset()
    assert not np.array_equal(first, again)


def test_returned_arrays_are_fresh() -> None:
    # 512 envs with 2 threads: CartPoleVec's worker fills its half of each array.
    for n, kwargs in [(8, {"mode": "batched"}), (8, {"mode": "sync"}), (512, {"threads": 2})]:
        envs = rlforge.make_vec("CartPole-v1", n, **kwargs)
        obs0, _ = envs.reset(seed=0)
        keep = obs0.copy()
        out = envs.step(np.ones(n, dtype=np.int64))
        kept = [x.copy() for x in out[:4]]
        later = envs.step(np.zeros(n, dtype=np.int64))
        np.testing.assert_array_equal(obs0, keep)
        for x, y, z in zip(out[:4], kept, later[:4]):
            np.testing.assert_array_equal(x, y)
            # Each its own writeable, C-contiguous array, sharing memory with no other.
            assert x.flags.c_contiguous and x.flags.writeable, kwargs
            assert not np.shares_memory(x, z), kwargs
        for x in out[:4]:
            assert all(not np.shares_memory(x, y) for y in out[:4] if y is not x)
        out[0][:] = np.nan  # a returned array is the caller's: writing into it changes no env
        np.testing.assert_array_equal(envs.step(np.ones(n, dtype=np.int64))[0], _replay(n, kwargs, [1, 0, 1]))


def _replay(n: int, kwargs: Any, actions: List[int]) -> np.ndarray:
    """The observations after a step of all-``a`` for each ``a`` in ``actions``, from
    ``reset(seed=0)``."""
    envs = rlforge.make_vec("CartPole-v1", n, **kwargs)
    obs, _ = envs.reset(seed=0)
    for a in actions:
        obs = envs.step(np.full(n, a, dtype=np.int64))[0]
    return obs


def test_step_releases_the_gil() -> None:
    """Another Python thread runs while the envs step, with one thread and with two. With
    the switch interval raised out of reach, a thread that holds the GIL keeps it until it
    releases it itself, so the spinner (which gives the GIL back after each tick) can only
    tick while a step has released it."""
    import sys
    import threading
    import time

    n = 1 << 18  # about a millisecond a step
    interval = sys.getswitchinterval()
    sys.setswitchinterval(60.0)
    try:
        for threads in (1, 2):
            envs = rlforge.make_vec("CartPole-v1", n, threads=threads)
            envs.reset(seed=0)
            actions = np.ones(n, dtype=np.int64)
            started, done = threading.Event(), threading.Event()
            ticks = [0]

            def spin() -> None:
                started.set()
                while not done.is_set():
                    ticks[0] += 1
                    time.sleep(0)  # releases the GIL

            t = threading.Thread(target=spin)
            t.start()
            started.wait()
            before = ticks[0]
            for _ in range(50):
                envs.step(actions)
            during = ticks[0] - before
            done.set()
            t.join()
            assert during >= 10, (threads, during)
    finally:
        sys.setswitchinterval(interval)


def test_actions_of_other_dtypes_and_layouts_are_accepted() -> None:
    envs = rlforge.make_vec("CartPole-v1", 6)
    ref = rlforge.make_vec("CartPole-v1", 6)
    envs.reset(seed=3)
    ref.reset(seed=3)
    a = np.array([0, 1, 1, 0, 1, 0], dtype=np.int64)
    for variant in [a.astype(np.int32), a.astype(np.uint8), list(a), np.repeat(a, 2)[::2], torch_like(a)]:
        o1 = envs.step(variant)[0]
        o2 = ref.step(a)[0]
        np.testing.assert_array_equal(o1, o2)
    box = rlforge.make_vec("Pendulum-v1", 3)
    box_ref = rlforge.make_vec("Pendulum-v1", 3)
    box.reset(seed=0)
    box_ref.reset(seed=0)
    u = np.array([[0.5], [-1.25], [2.0]])
    np.testing.assert_array_equal(box.step(u)[0], box_ref.step(u.astype(np.float32))[0])


def torch_like(a: np.ndarray) -> Any:
    """An object with `__array__` (as a torch tensor has)."""

    class ArrayLike:
        def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
            return a

    return ArrayLike()


def test_episode_statistics_match_gymnasiums_wrapper() -> None:
    """Rust's per-env returns and lengths equal what Gymnasium's RecordEpisodeStatistics
    vector wrapper computes on top of the same vector env."""
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(rlforge.make_vec("CartPole-v1", 8))
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(200):
        _, _, te, tr, infos = envs.step(rng.integers(0, 2, size=8))
        returns, lengths = envs.unwrapped.episode_statistics()
        done = te | tr
        if done.any():
            seen += int(done.sum())
            np.testing.assert_array_equal(infos["_episode"], done)
            np.testing.assert_array_equal(infos["episode"]["r"][done], returns[done])
            np.testing.assert_array_equal(infos["episode"]["l"][done], lengths[done])
    assert seen > 20


def test_gymnasium_vector_wrappers_run_on_it() -> None:
    envs = rlforge.make_vec("CartPole-v1", 4)
    envs = gymnasium.wrappers.vector.NormalizeObservation(envs)
    envs = gymnasium.wrappers.vector.ClipReward(envs, min_reward=0.0, max_reward=0.5)
    envs.reset(seed=0)
    obs, rew, *_ = envs.step(np.ones(4, dtype=np.int64))
    assert obs.shape == (4, 4) and (rew == 0.5).all()


def test_render_returns_one_frame_per_env() -> None:
    envs = rlforge.make_vec("CartPole-v1", 2, render_mode="rgb_array")
    envs.reset(seed=0)
    envs.set_state(1, [1.0, 0.0, 0.1, 0.0])
    frames = envs.render()
    single = rlforge.make("CartPole-v1", render_mode="rgb_array")
    single.reset(seed=0)
    assert isinstance(frames, tuple) and len(frames) == 2
    np.testing.assert_array_equal(frames[0], single.render())
    single.state = [1.0, 0.0, 0.1, 0.0]
    np.testing.assert_array_equal(frames[1], single.render())
    sync = rlforge.make_vec("CartPole-v1", 2, render_mode="rgb_array", mode="sync")
    sync.reset(seed=0)
    np.testing.assert_array_equal(sync.render()[0], frames[0])
    text = rlforge.make_vec("FrozenLake-v1", 2, render_mode="ansi")
    text.reset(seed=0)
    ansi = text.render()
    assert ansi is not None and all(isinstance(f, str) and "S" in f for f in ansi)
    with pytest.warns(UserWarning, match="render_mode"):
        assert rlforge.make_vec("CartPole-v1", 2).render() is None


def test_set_state_starts_the_next_step_there() -> None:
    for mode in ["batched", "sync"]:
        envs = rlforge.make_vec("CartPole-v1", 3, mode=mode)
        envs.reset(seed=0)
        envs.set_state(2, [0.0, 0.0, 0.3, 0.0])  # beyond 12 degrees: terminates at once
        np.testing.assert_array_equal(envs.states[2], [0.0, 0.0, 0.3, 0.0])
        _, _, te, _, _ = envs.step(np.zeros(3, dtype=np.int64))
        assert list(te) == [False, False, True]
    with pytest.raises(AttributeError, match="only CartPole"):
        rlforge.make_vec("Acrobot-v1", 2).states
