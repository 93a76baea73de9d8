"""rlforge's environments as :class:`gymnasium.Env` subclasses.

Every env of ``rlforge_envs::registry`` is available as :func:`make` ``(id)`` and, after
``import rlforge``, as ``gymnasium.make("rlforge/<id>")``. The env logic (dynamics, time
limits, episode order, action checks, rendering) is rlforge's Rust code; this module only
converts spaces and delegates.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Optional, SupportsFloat, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import logger

from rlforge import _native
from rlforge._human import HumanWindow
from rlforge._spaces import space_from_native

#: The Gymnasium namespace of rlforge's envs: ``gymnasium.make("rlforge/CartPole-v1")``.
NAMESPACE = "rlforge"

ObsType = Union[int, np.ndarray]
ActType = Union[int, np.integer, np.ndarray]


class RlforgeEnv(gymnasium.Env):  # type: ignore[type-arg]
    """One registered rlforge environment as a :class:`gymnasium.Env`.

    Build it with :func:`make` (or ``gymnasium.make("rlforge/<id>")``). Observations are
    numpy arrays of the observation space's dtype (a Python ``int`` for a ``Discrete``
    space); ``step`` returns Gymnasium's 5-tuple; time limits truncate like Gymnasium's
    ``TimeLimit`` (``truncated=True`` on the last step, ``terminated`` wins when both hold).

    Args:
        id: a registered id, e.g. ``"CartPole-v1"`` (see :func:`list_envs`).
        render_mode: ``None``, ``"rgb_array"`` (``(H, W, 3)`` ``uint8`` frames), ``"ansi"``
            (text, toy-text envs) or ``"human"`` (a pygame window; envs with ``rgb_array``),
            one of ``metadata["render_modes"]``.
        max_episode_steps: overrides the registered time limit.
        disable_time_limit: builds without a time limit (``gymnasium.make`` uses this and
            adds Gymnasium's own ``TimeLimit`` with the same number of steps).
        **kwargs: the env's keywords, e.g. ``is_slippery=False`` for FrozenLake.

    Raises:
        ValueError: an unknown id or a bad keyword value (rlforge's message).
        TypeError: an unknown keyword or a keyword of the wrong type.

    Example:
        >>> import rlforge
        >>> env = rlforge.make("CartPole-v1")
        >>> obs, info = env.reset(seed=0)
        >>> obs.dtype, obs.shape
        (dtype('float32'), (4,))
        >>> obs, reward, terminated, truncated, info = env.step(1)
        >>> reward
        1.0
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        id: str,
        render_mode: Optional[str] = None,
        *,
        max_episode_steps: Optional[int] = None,
        disable_time_limit: bool = False,
        **kwargs: Any,
    ) -> None:
        if isinstance(id, str) and id.startswith(NAMESPACE + "/"):
            id = id[len(NAMESPACE) + 1 :]
        if not isinstance(id, str):
            raise TypeError(f"id must be a str, found {type(id).__name__} {id!r}")
        self._native = _native.NativeEnv(
            id,
            max_episode_steps=max_episode_steps,
            disable_time_limit=disable_time_limit,
            **kwargs,
        )
        native_modes = list(self._native.render_modes)
        # "human" shows the rgb_array frames in a window, as Gymnasium's envs do.
        modes = (["human"] if "rgb_array" in native_modes else []) + native_modes
        self.metadata = {"render_modes": modes, "render_fps": self._native.render_fps}
        if render_mode is not None and render_mode not in modes:
            raise ValueError(
                f"invalid render_mode = {render_mode!r} for `{id}`: expected None or one of {modes}"
            )
        self.render_mode = render_mode
        self.observation_space = space_from_native(self._native.observation_space)
        self.action_space = space_from_native(self._native.action_space)
        self._window: Optional[HumanWindow] = (
            HumanWindow(id, self._native.render_fps) if render_mode == "human" else None
        )
        base = gymnasium.spec(f"{NAMESPACE}/{id}")
        self.spec = dataclasses.replace(
            base,
            kwargs={**base.kwargs, **kwargs},
            max_episode_steps=self._native.max_episode_steps,
        )

    @property
    def env_id(self) -> str:
        """The rlforge id, e.g. ``"CartPole-v1"``."""
        return self._native.id

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[ObsType, Dict[str, Any]]:
        """Starts an episode and returns ``(obs, info)``.

        ``seed`` (an int in ``[0, 2**64)``) reseeds the env's own generator as Gymnasium's
        ``np_random(seed)`` does, so the episode equals Gymnasium's env's with that seed;
        ``None`` continues the stream (before any seed, the stream of ``seed=0``, where
        Gymnasium would use fresh entropy).
        ``options`` must be ``None`` or empty: rlforge's envs take no reset options.
        """
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, found {type(options).__name__}")
        if options:
            raise ValueError(
                f"`{self.env_id}` takes no reset options: got {sorted(map(str, options))}"
            )
        obs, info = self._native.reset(seed)
        # Seeds `self.np_random` as Gymnasium expects of every env; the Rust env's generator
        # (seeded above, the same stream) is the one the env draws from.
        super().reset(seed=seed)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: ActType) -> Tuple[ObsType, SupportsFloat, bool, bool, Dict[str, Any]]:
        """Applies ``action`` and returns ``(obs, reward, terminated, truncated, info)``.

        Raises:
            ResetNeeded: before the first ``reset`` or after the episode ended.
            TypeError: an action of the wrong type or dtype.
            ValueError: an action of the wrong shape, outside the action space, or NaN.
        """
        out = self._native.step(action)
        if self.render_mode == "human":
            self.render()
        return out

    def render(self) -> Union[np.ndarray, str, None]:
        """Renders the current state in ``render_mode``: an ``(H, W, 3)`` ``uint8`` array for
        ``"rgb_array"``, a ``str`` for ``"ansi"``, ``None`` for ``"human"`` (the frame goes to
        the window) and, with a warning, for ``render_mode=None``."""
        if self.render_mode is None:
            logger.warn(
                "You are calling render method without specifying any render mode. "
                f'You can specify the render_mode at initialization, e.g. rlforge.make("{self.env_id}", '
                'render_mode="rgb_array")'
            )
            return None
        if self.render_mode == "human":
            assert self._window is not None
            self._window.show(self._native.render("rgb_array"))
            return None
        return self._native.render(self.render_mode)

    def close(self) -> None:
        """Closes the window of ``render_mode="human"``; safe to call more than once."""
        if self._window is not None:
            self._window.close()

    @property
    def state(self) -> np.ndarray:
        """CartPole's physical state ``[x, x_dot, theta, theta_dot]`` as float64 (like
        Gymnasium's ``env.unwrapped.state``); set it after ``reset`` to start from a chosen
        state. Other envs raise ``AttributeError``."""
        return np.asarray(self._native.state, dtype=np.float64)

    @state.setter
    def state(self, value: Any) -> None:
        self._native.state = [float(x) for x in np.asarray(value, dtype=np.float64).ravel()]

    def __repr__(self) -> str:
        return f"<RlforgeEnv<{self.env_id}>>"


def make(id: str, render_mode: Optional[str] = None, **kwargs: Any) -> RlforgeEnv:
    """Builds the rlforge env registered as ``id`` (``"CartPole-v1"`` or
    ``"rlforge/CartPole-v1"``), with rlforge's time limit: see :class:`RlforgeEnv` for the
    arguments.

    The result is an unwrapped :class:`gymnasium.Env` (``gymnasium.utils.env_checker.check_env``
    accepts it as it is); ``gymnasium.make("rlforge/<id>")`` gives the same env inside
    Gymnasium's usual wrappers.

    Example:
        >>> import rlforge
        >>> env = rlforge.make("FrozenLake-v1", render_mode="ansi", is_slippery=False)
        >>> obs, info = env.reset(seed=0)
        >>> obs
        0
    """
    return RlforgeEnv(id, render_mode=render_mode, **kwargs)


def gymnasium_entry_point(env_id: str, **kwargs: Any) -> RlforgeEnv:
    """The entry point of ``gymnasium.make("rlforge/<id>")``: the env without rlforge's time
    limit, since ``gymnasium.make`` wraps Gymnasium's ``TimeLimit`` (the registered number of
    steps, or its ``max_episode_steps`` argument) around it."""
    return RlforgeEnv(env_id, disable_time_limit=True, **kwargs)


def list_envs() -> List[Dict[str, Any]]:
    """The registered envs, one dict per id with ``id``, ``max_episode_steps``,
    ``reward_threshold``, ``nondeterministic``, ``kwargs``, ``description`` and
    ``render_fps`` (``rlforge envs`` on the command line).

    Example:
        >>> import rlforge
        >>> "CartPole-v1" in [s["id"] for s in rlforge.list_envs()]
        True
    """
    return list(_native.registry())


def register_envs() -> None:
    """Registers every rlforge id with Gymnasium as ``rlforge/<id>`` (``import rlforge``
    does this once)."""
    for spec in _native.registry():
        gym_id = f"{NAMESPACE}/{spec['id']}"
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point="rlforge.envs:gymnasium_entry_point",
            vector_entry_point="rlforge.vector:gymnasium_vector_entry_point",
            kwargs={"env_id": spec["id"]},
            max_episode_steps=spec["max_episode_steps"],
            reward_threshold=spec["reward_threshold"],
            nondeterministic=spec["nondeterministic"],
        )


__all__ = [
    "NAMESPACE",
    "RlforgeEnv",
    "gymnasium_entry_point",
    "list_envs",
    "make",
    "register_envs",
]
