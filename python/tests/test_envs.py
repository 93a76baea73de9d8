"""rlforge.make and gymnasium.make("rlforge/..."): spaces, dtypes, seeding, time limits,
rendering."""

import sys

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import rlforge


def rollout(env: gymnasium.Env, seed: int, steps: int) -> list:
    """(obs, reward, terminated, truncated) of up to `steps` steps with seeded actions."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [np.asarray(obs).copy()]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append((np.asarray(obs).copy(), reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


def test_make_returns_an_unwrapped_gymnasium_env(env_id: str) -> None:
    env = rlforge.make(env_id)
    assert isinstance(env, gymnasium.Env)
    assert env.unwrapped is env
    assert env.spec is not None and env.spec.id == f"rlforge/{env_id}"
    obs, info = env.reset(seed=0)
    assert isinstance(info, dict)
    assert obs in env.observation_space
    space = env.observation_space
    if isinstance(space, spaces.Discrete):
        assert type(obs) is int
    else:
        assert isinstance(obs, np.ndarray) and obs.dtype == space.dtype
        assert obs.shape == space.shape
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs in space
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool


def test_spaces_match_gymnasium() -> None:
    pairs = [
        ("CartPole-v1", "CartPole-v1"),
        ("MountainCar-v0", "MountainCar-v0"),
        ("MountainCarContinuous-v0", "MountainCarContinuous-v0"),
        ("Acrobot-v1", "Acrobot-v1"),
        ("Pendulum-v1", "Pendulum-v1"),
        ("FrozenLake-v1", "FrozenLake-v1"),
        ("CliffWalking-v1", "CliffWalking-v1"),
        ("Taxi-v4", "Taxi-v4"),
    ]
    for ours, theirs in pairs:
        a, b = rlforge.make(ours), gymnasium.make(theirs).unwrapped
        assert a.observation_space == b.observation_space, ours
        assert a.action_space == b.action_space, ours
        assert a.observation_space.dtype == b.observation_space.dtype, ours


def test_multi_discrete_observations() -> None:
    env = rlforge.make("LectureGrid-v0", encoding="coords_multi_discrete")
    assert isinstance(env.observation_space, spaces.MultiDiscrete)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.int64 and obs in env.observation_space
    env = rlforge.make("LectureGrid-v0", encoding="index")
    assert isinstance(env.observation_space, spaces.Discrete)


def test_seeded_resets_and_rollouts_are_deterministic(env_id: str) -> None:
    a = rollout(rlforge.make(env_id), seed=7, steps=50)
    b = rollout(rlforge.make(env_id), seed=7, steps=50)
    assert len(a) == len(b)
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]


def test_unseeded_reset_continues_the_stream() -> None:
    env = rlforge.make("CartPole-v1")
    first, _ = env.reset(seed=1)
    second, _ = env.reset()
    again_first, _ = env.reset(seed=1)
    again_second, _ = env.reset()
    np.testing.assert_array_equal(first, again_first)
    np.testing.assert_array_equal(second, again_second)
    assert not np.array_equal(first, second)
    other, _ = env.reset(seed=2)
    assert not np.array_equal(first, other)


# Gymnasium itself warns that CartPole-v0 and Taxi-v3 have newer versions.
@pytest.mark.filterwarnings("ignore:.*is out of date:DeprecationWarning")
def test_gymnasium_make_works_after_import(env_id: str) -> None:
    env = gymnasium.make(f"rlforge/{env_id}")
    assert isinstance(env.unwrapped, rlforge.RlforgeEnv)
    registered = next(s for s in rlforge.list_envs() if s["id"] == env_id)
    assert env.spec.max_episode_steps == registered["max_episode_steps"]
    # Same seed, same episode as rlforge.make's env.
    a = rollout(env, seed=3, steps=30)
    b = rollout(rlforge.make(env_id), seed=3, steps=30)
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]


def test_gymnasium_make_takes_keywords_and_wrappers() -> None:
    env = gymnasium.make("rlforge/FrozenLake-v1", is_slippery=False)
    env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(2)  # right
    assert obs == 1
    wrapped = gymnasium.wrappers.RecordEpisodeStatistics(gymnasium.make("rlforge/CartPole-v1"))
    wrapped.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = wrapped.step(wrapped.action_space.sample())
        done = terminated or truncated
    assert "episode" in info


@pytest.mark.parametrize("maker", ["rlforge", "gymnasium"])
def test_time_limit_truncates_on_the_last_step(maker: str) -> None:
    # Pendulum never terminates: only the time limit ends its episodes.
    if maker == "rlforge":
        env = rlforge.make("Pendulum-v1")
    else:
        env = gymnasium.make("rlforge/Pendulum-v1")
    env.reset(seed=0)
    flags = []
    for _ in range(200):
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        flags.append((terminated, truncated))
    assert flags[:-1] == [(False, False)] * 199
    assert flags[-1] == (False, True)


@pytest.mark.parametrize("maker", ["rlforge", "gymnasium"])
def test_max_episode_steps_overrides_the_limit(maker: str) -> None:
    if maker == "rlforge":
        env = rlforge.make("Pendulum-v1", max_episode_steps=700)
    else:
        env = gymnasium.make("rlforge/Pendulum-v1", max_episode_steps=700)
    assert env.spec.max_episode_steps == 700
    env.reset(seed=0)
    n = 0
    truncated = False
    while not truncated:
        _, _, _, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        n += 1
    assert n == 700


def test_terminal_step_is_not_truncated() -> None:
    env = rlforge.make("FrozenLake-v1", is_slippery=False)
    env.reset(seed=0)
    # Down, down, right, right, down, right: the goal of the 4x4 map.
    for a in [1, 1, 2, 2, 1]:
        env.step(a)
    obs, reward, terminated, truncated, _ = env.step(2)
    assert (obs, reward, terminated, truncated) == (15, 1.0, True, False)


def test_rgb_array_frames(env_id: str) -> None:
    env = rlforge.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 0 and frame.shape[1] > 0
    env.step(env.action_space.sample())
    assert env.render().shape == frame.shape


@pytest.mark.parametrize(
    "env_id,shape",
    [("CartPole-v1", (400, 600, 3)), ("MountainCar-v0", (400, 600, 3)), ("Pendulum-v1", (500, 500, 3))],
)
def test_classic_control_frames_have_gymnasiums_size(env_id: str, shape: tuple) -> None:
    env = rlforge.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == shape


def test_ansi_frames() -> None:
    env = rlforge.make("FrozenLake-v1", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str) and "S" in text and "G" in text
    assert "ansi" not in rlforge.make("CartPole-v1").metadata["render_modes"]


def test_human_mode_opens_a_window() -> None:
    pygame = pytest.importorskip("pygame")
    env = rlforge.make("CartPole-v1", render_mode="human")
    env.reset(seed=0)  # renders, as Gymnasium's envs do in human mode
    assert env.render() is None
    assert pygame.display.get_surface().get_size() == (600, 400)
    env.step(0)
    env.close()
    env.close()


def test_human_mode_without_pygame_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # `import pygame` raises ImportError
    with pytest.raises(gymnasium.error.DependencyNotInstalled, match="pygame"):
        rlforge.make("CartPole-v1", render_mode="human")


def test_human_mode_without_a_display_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(gymnasium.error.Error, match="needs a display.*DISPLAY"):
        rlforge.make("CartPole-v1", render_mode="human")


def test_render_without_a_mode_warns_and_returns_none() -> None:
    env = rlforge.make("CartPole-v1")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None


def test_returned_observations_are_fresh_arrays() -> None:
    env = rlforge.make("Acrobot-v1")
    a, _ = env.reset(seed=0)
    b, *_ = env.step(1)
    assert not np.shares_memory(a, b)


def gymnasium_id(env_id: str) -> str:
    """The Gymnasium 1.4 id of an rlforge id (Gymnasium 1.4 has only Taxi-v4)."""
    return "Taxi-v4" if env_id == "Taxi-v3" else env_id


def same_bits(ours: object, theirs: object) -> bool:
    """Whether two observations (arrays or ints) have the same value bits, in ours' dtype."""
    a = np.asarray(ours)
    return a.tobytes() == np.asarray(theirs, a.dtype).tobytes()


def test_seeded_resets_and_episodes_equal_gymnasiums(env_id: str) -> None:
    """reset(seed=s), reset() and episodes with seeded `action_space` samples give
    Gymnasium's bits, for every registered id that Gymnasium also has."""
    gid = gymnasium_id(env_id)
    if gid not in gymnasium.registry:
        pytest.skip(f"{env_id} is rlforge's own")
    for seed in (0, 1, 42, 2**32 + 3):
        ours, theirs = rlforge.make(env_id), gymnasium.make(gid)
        for episode in range(3):
            s = seed if episode != 1 else None  # reset() continues the stream
            o1, _ = ours.reset(seed=s)
            o2, _ = theirs.reset(seed=s)
            assert same_bits(o1, o2), (seed, episode)
            ours.action_space.seed(seed + episode)
            theirs.action_space.seed(seed + episode)
            for t in range(60):
                a1, a2 = ours.action_space.sample(), theirs.action_space.sample()
                assert same_bits(a1, a2)
                o1, r1, te1, tr1, _ = ours.step(a1)
                o2, r2, te2, tr2, _ = theirs.step(a2)
                assert same_bits(o1, o2), (seed, t)
                assert (float(r1), te1, tr1) == (float(r2), te2, tr2), (seed, t)
                if te1 or tr1:
                    break
