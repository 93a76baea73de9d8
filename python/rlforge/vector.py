"""rlforge's vector environments as :class:`gymnasium.vector.VectorEnv` subclasses.

:func:`make_vec` ``(id, num_envs)`` batches ``num_envs`` copies of a registered env in one of
rlforge's Rust vector envs: CartPole's struct-of-arrays ``CartPoleVec`` for CartPole-v0/v1,
``SyncVectorEnv`` (or, with ``threads > 1``, ``ThreadedVectorEnv``) of the registry's envs
otherwise. The envs step in Rust with the GIL released; this module only converts spaces
and arguments and delegates.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import logger
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from rlforge import _native
from rlforge._spaces import space_from_native

#: rlforge's envs are registered with Gymnasium under this namespace (see ``rlforge.envs``).
_NAMESPACE = "rlforge"

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def _autoreset_name(mode: Union[AutoresetMode, str]) -> str:
    """``"next_step"`` or ``"same_step"`` for an :class:`AutoresetMode` or its name."""
    if isinstance(mode, AutoresetMode):
        if mode == AutoresetMode.DISABLED:
            raise ValueError(
                "invalid autoreset_mode = AutoresetMode.DISABLED: rlforge's vector envs always "
                'autoreset; expected AutoresetMode.NEXT_STEP or SAME_STEP ("next_step"/"same_step")'
            )
        return "next_step" if mode == AutoresetMode.NEXT_STEP else "same_step"
    if isinstance(mode, str):
        key = mode.lower().replace("-", "_")
        key = {"nextstep": "next_step", "samestep": "same_step"}.get(key, key)
        if key in _MODES:
            return key
        raise ValueError(
            f'invalid autoreset_mode = {mode!r}: expected "next_step", "same_step" or a '
            "gymnasium.vector.AutoresetMode"
        )
    raise TypeError(
        "autoreset_mode must be a gymnasium.vector.AutoresetMode or a str, found "
        f"{type(mode).__name__} {mode!r}"
    )


class RlforgeVectorEnv(gymnasium.vector.VectorEnv):  # type: ignore[type-arg]
    """``num_envs`` copies of one registered rlforge env as a :class:`gymnasium.vector.VectorEnv`.

    Build it with :func:`make_vec`. ``reset`` and ``step`` return fresh numpy arrays in
    Gymnasium's vector layout: observations ``(num_envs, *obs_shape)`` of the single env's
    dtype, rewards float64, ``terminated``/``truncated`` bool, and infos as Gymnasium's
    ``SyncVectorEnv`` gives them (``info[key]`` over envs with the mask ``info["_key"]``;
    in ``SAME_STEP`` mode ``final_obs``/``final_info`` for the envs whose episode ended).

    Autoreset (``metadata["autoreset_mode"]``): in ``NEXT_STEP`` mode (Gymnasium's default)
    the step after an episode ended resets that env, ignores its action and returns its reset
    observation with reward 0; in ``SAME_STEP`` mode the env is reset in the step that ended
    its episode and the final observation is ``info["final_obs"][i]``.

    Args:
        id: a registered id, e.g. ``"CartPole-v1"`` (or ``"rlforge/CartPole-v1"``).
        num_envs: number of envs (at least 1).
        autoreset_mode: a :class:`gymnasium.vector.AutoresetMode` (``NEXT_STEP`` or
            ``SAME_STEP``) or ``"next_step"``/``"same_step"``.
        render_mode: ``None``, ``"rgb_array"`` or ``"ansi"`` (one of the single env's
            modes): ``render()`` returns a tuple with one frame per env, as Gymnasium's
            ``SyncVectorEnv`` does.
        mode: ``"auto"`` (CartPole's struct-of-arrays batch for CartPole, the per-env
            vector env otherwise), ``"batched"`` (CartPole only) or ``"sync"`` (the per-env
            vector env).
        threads: threads stepping the batch, the caller's included (default 1). Results do
            not depend on it.
        max_episode_steps: overrides the registered time limit.
        **kwargs: the env's keywords, e.g. ``sutton_barto_reward=True`` for CartPole.

    Raises:
        ValueError: an unknown id, a bad count or mode, or a bad keyword value.
        TypeError: an unknown keyword or an argument of the wrong type.

    Example:
        >>> import numpy as np, rlforge
        >>> envs = rlforge.make_vec("CartPole-v1", 8)
        >>> obs, infos = envs.reset(seed=42)
        >>> obs.shape, obs.dtype
        ((8, 4), dtype('float32'))
        >>> obs, rewards, terminated, truncated, infos = envs.step(np.ones(8, dtype=np.int64))
        >>> rewards.dtype, terminated.dtype
        (dtype('float64'), dtype('bool'))
    """

    def __init__(
        self,
        id: str,
        num_envs: int,
        *,
        autoreset_mode: Union[AutoresetMode, str] = AutoresetMode.NEXT_STEP,
        render_mode: Optional[str] = None,
        mode: str = "auto",
        threads: Optional[int] = None,
        max_episode_steps: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(id, str) and id.startswith(_NAMESPACE + "/"):
            id = id[len(_NAMESPACE) + 1 :]
        if not isinstance(id, str):
            raise TypeError(f"id must be a str, found {type(id).__name__} {id!r}")
        if not isinstance(mode, str):
            raise TypeError(f"mode must be a str, found {type(mode).__name__} {mode!r}")
        reset_name = _autoreset_name(autoreset_mode)
        self._native = _native.NativeVectorEnv(
            id,
            num_envs,
            autoreset_mode=reset_name,
            mode=mode,
            threads=threads,
            max_episode_steps=max_episode_steps,
            **kwargs,
        )
        modes = list(self._native.render_modes)
        if render_mode is not None and render_mode not in modes:
            raise ValueError(
                f"invalid render_mode = {render_mode!r} for `{id}`: expected None or one of {modes}"
            )
        self.num_envs = self._native.num_envs
        self.render_mode = render_mode
        self.metadata = {
            "autoreset_mode": _MODES[reset_name],
            "render_modes": modes,
            "render_fps": self._native.render_fps,
        }
        self.single_observation_space = space_from_native(self._native.single_observation_space)
        self.single_action_space = space_from_native(self._native.single_action_space)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        base = gymnasium.spec(f"{_NAMESPACE}/{id}")
        self.spec = dataclasses.replace(
            base,
            kwargs={**base.kwargs, **kwargs},
            max_episode_steps=self._native.max_episode_steps,
        )

    @property
    def env_id(self) -> str:
        """The rlforge id, e.g. ``"CartPole-v1"``."""
        return str(self._native.id)

    @property
    def backend(self) -> str:
        """The Rust vector env stepping the batch: ``"CartPoleVec"``, ``"SyncVectorEnv"``
        or ``"ThreadedVectorEnv"``."""
        return str(self._native.backend)

    @property
    def threads(self) -> int:
        """Threads stepping the batch, the caller's included."""
        return int(self._native.threads)

    def reset(
        self,
        *,
        seed: Optional[Union[int, Sequence[Optional[int]]]] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Resets every env and returns ``(obs, infos)``.

        ``seed``: ``None`` (each env continues its generator's stream), an int (env ``i``
        gets ``seed + i``, as in Gymnasium) or a list of ``num_envs`` ints or ``None``\\ s.
        The streams are Gymnasium's: a seed gives the start states Gymnasium's envs give
        for it. ``options`` must be ``None`` or empty: rlforge's
        envs take no reset options (nor Gymnasium's ``reset_mask``, which only the
        ``DISABLED`` autoreset mode needs).
        """
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, found {type(options).__name__}")
        if options:
            raise ValueError(
                f"`{self.env_id}` takes no reset options: got {sorted(map(str, options))}"
            )
        out = self._native.reset(seed)  # checks the seed
        if isinstance(seed, int) and not isinstance(seed, bool):
            # Seeds `self.np_random` as Gymnasium's VectorEnv.reset does.
            super().reset(seed=seed)
        return out  # type: ignore[no-any-return]

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Steps every env and returns ``(obs, rewards, terminated, truncated, infos)``.

        ``actions`` is an array of ``action_space``'s shape, ``(num_envs,)`` integers for a
        ``Discrete`` single space; it is read in place (no copy) when it is C-contiguous
        ``int64`` (``float32`` for ``Box``), converted otherwise.

        The four arrays are new on every step, never views of the envs' buffers, so results
        kept from an earlier step do not change (as with Gymnasium's ``SyncVectorEnv`` and
        its default ``copy=True``). For CartPole the threads stepping the envs write them
        directly, each the rows of its own envs, so no copy follows the step.

        Raises:
            ResetNeeded: before the first ``reset``, or after an env failed mid-step.
            TypeError: actions of the wrong kind or dtype.
            ValueError: actions of the wrong shape, or outside the action space (the message
                names the env).
        """
        return self._native.step(actions)  # type: ignore[no-any-return]

    def render(self) -> Optional[Tuple[Any, ...]]:
        """One frame per env in ``render_mode`` (a tuple, like Gymnasium's ``SyncVectorEnv``):
        ``(H, W, 3)`` ``uint8`` arrays for ``"rgb_array"``, ``str`` for ``"ansi"``;
        ``None`` with a warning for ``render_mode=None``."""
        if self.render_mode is None:
            logger.warn(
                "You are calling render method without specifying any render mode. "
                f'You can specify the render_mode at initialization, e.g. rlforge.make_vec("{self.env_id}", '
                f'{self.num_envs}, render_mode="rgb_array")'
            )
            return None
        return tuple(self._native.render(i, self.render_mode) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the Rust batch (and its threads) is freed with the object."""

    @property
    def states(self) -> np.ndarray:
        """CartPole's physical states, a ``(num_envs, 4)`` float64 array (row ``i`` is env
        ``i``'s ``[x, x_dot, theta, theta_dot]``, Gymnasium's ``env.unwrapped.state``);
        ``AttributeError`` for other envs."""
        return self._native.states  # type: ignore[no-any-return]

    def set_state(self, index: int, state: Any) -> None:
        """Puts CartPole env ``index`` in ``state`` ``[x, x_dot, theta, theta_dot]`` (after
        ``reset``: its next step starts from it)."""
        self._native.set_state(
            index, [float(x) for x in np.asarray(state, dtype=np.float64).ravel()]
        )

    def episode_statistics(self) -> Tuple[np.ndarray, np.ndarray]:
        """``(returns, lengths)`` of the episodes that ended on the last step: float64 and
        int64 arrays over envs, valid where that step's ``terminated | truncated`` holds
        (the ``NEXT_STEP`` reset step is not counted)."""
        return self._native.episode_statistics()  # type: ignore[no-any-return]

    def reset_mask(self) -> np.ndarray:
        """Which envs were reset during the last step (``NEXT_STEP``: their action was
        ignored and their reward 0 belongs to no transition)."""
        return self._native.reset_mask()  # type: ignore[no-any-return]

    def __repr__(self) -> str:
        return f"RlforgeVectorEnv({self.env_id}, num_envs={self.num_envs}, backend={self.backend})"


_VECTOR_KWARGS = ("autoreset_mode", "threads", "mode")


def make_vec(
    id: str,
    num_envs: int = 1,
    vectorization_mode: Optional[Any] = None,
    vector_kwargs: Optional[Dict[str, Any]] = None,
    wrappers: Optional[List[Any]] = None,
    *,
    autoreset_mode: Union[AutoresetMode, str, None] = None,
    render_mode: Optional[str] = None,
    threads: Optional[int] = None,
    **kwargs: Any,
) -> RlforgeVectorEnv:
    """Batches ``num_envs`` copies of the rlforge env ``id`` in a Rust vector env (see
    :class:`RlforgeVectorEnv`), with ``gymnasium.make_vec``'s arguments where they apply.

    Args:
        id: a registered id (``"CartPole-v1"`` or ``"rlforge/CartPole-v1"``).
        num_envs: number of envs.
        vectorization_mode: ``None`` or ``"vector_entry_point"`` (rlforge's own batch:
            ``CartPoleVec`` for CartPole, the per-env ``SyncVectorEnv`` otherwise), or
            ``"sync"`` (the per-env vector env for every id). ``"async"`` is refused:
            rlforge steps envs on threads (``threads=N``), not processes.
        vector_kwargs: ``gymnasium.make_vec``'s dict for the vector env; ``autoreset_mode``,
            ``threads`` and ``mode`` are accepted.
        wrappers: must be empty (the envs are Rust values; Python wrappers cannot wrap them).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``, or
            ``"next_step"``/``"same_step"``.
        render_mode: ``None``, ``"rgb_array"`` or ``"ansi"``.
        threads: threads stepping the batch (default 1).
        **kwargs: ``mode`` (see :class:`RlforgeVectorEnv`), ``max_episode_steps`` and the
            env's keywords.

    Example:
        >>> import rlforge
        >>> from gymnasium.vector import AutoresetMode
        >>> envs = rlforge.make_vec("CartPole-v1", 4, autoreset_mode=AutoresetMode.SAME_STEP)
        >>> envs.metadata["autoreset_mode"]
        <AutoresetMode.SAME_STEP: 'SameStep'>
        >>> envs.observation_space.shape
        (4, 4)
    """
    options: Dict[str, Any] = {}
    if vector_kwargs is not None:
        if not isinstance(vector_kwargs, dict):
            raise TypeError(
                f"vector_kwargs must be a dict or None, found {type(vector_kwargs).__name__}"
            )
        unknown = sorted(set(vector_kwargs) - set(_VECTOR_KWARGS))
        if unknown:
            raise TypeError(
                f"unknown vector_kwargs {unknown}: rlforge's vector envs accept {list(_VECTOR_KWARGS)}"
            )
        options.update(vector_kwargs)
    if autoreset_mode is not None:
        options["autoreset_mode"] = autoreset_mode
    if threads is not None:
        options["threads"] = threads
    if "mode" in kwargs:
        options["mode"] = kwargs.pop("mode")
    mode_name = getattr(vectorization_mode, "value", vectorization_mode)
    if mode_name is None or mode_name == "vector_entry_point":
        options.setdefault("mode", "auto")
    elif mode_name == "sync":
        options["mode"] = "sync"
    elif mode_name == "async":
        raise ValueError(
            'invalid vectorization_mode = "async": rlforge steps its envs on threads in one '
            'process; expected None, "vector_entry_point" or "sync" (and threads=N to use N threads)'
        )
    else:
        raise ValueError(
            f"invalid vectorization_mode = {vectorization_mode!r}: expected None, "
            '"vector_entry_point" or "sync"'
        )
    if wrappers:
        raise ValueError(
            f"wrappers = {wrappers!r}: rlforge's vector envs batch Rust envs, which Python "
            "wrappers cannot wrap; wrap the vector env instead (gymnasium.wrappers.vector)"
        )
    return RlforgeVectorEnv(id, num_envs, render_mode=render_mode, **options, **kwargs)


def gymnasium_vector_entry_point(num_envs: int, env_id: str, **kwargs: Any) -> RlforgeVectorEnv:
    """``gymnasium.make_vec("rlforge/<id>", n)``'s vector entry point (the default
    ``vectorization_mode``): an :class:`RlforgeVectorEnv` of ``num_envs`` envs."""
    return RlforgeVectorEnv(env_id, num_envs, **kwargs)


__all__ = ["RlforgeVectorEnv", "gymnasium_vector_entry_point", "make_vec"]
