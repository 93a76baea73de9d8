"""rlforge's vector envs as Stable-Baselines3 ``VecEnv``\\ s (needs ``stable-baselines3``).

:class:`RlforgeVecEnv` runs ``n_envs`` rlforge envs in one Rust vector env (see
:func:`rlforge.make_vec`) and speaks SB3's ``VecEnv`` dialect, as ``DummyVecEnv`` over
``Monitor``-wrapped envs does: ``step`` auto-resets finished envs in the same step, the
episode's last observation is ``infos[i]["terminal_observation"]``, every info carries
``"TimeLimit.truncated"``, and finished episodes carry Monitor's ``infos[i]["episode"]``
(``r``, ``l``, ``t``) so that SB3's ``ep_info_buffer`` and ``evaluate_policy`` see them (the
returns and lengths are counted in Rust). This module is not imported by ``import rlforge``:
SB3 and torch stay optional.

Example:
    >>> from stable_baselines3 import PPO
    >>> from rlforge.sb3 import make_vec_env
    >>> env = make_vec_env("CartPole-v1", n_envs=8, seed=0)
    >>> model = PPO("MlpPolicy", env, n_steps=16, verbose=0).learn(256)
"""

from __future__ import annotations

import time
from typing import Any, Dict, List, Optional, Sequence, Type

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from rlforge.vector import RlforgeVectorEnv

#: The info keys of an env's autoreset, which SB3 names per env instead.
_AUTORESET_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


def _unbatch(infos: Dict[str, Any], n: int) -> List[Dict[str, Any]]:
    """Gymnasium's vector infos (``info[key]`` with mask ``info["_key"]``) as one dict per
    env, the autoreset keys left out."""
    out: List[Dict[str, Any]] = [{} for _ in range(n)]
    for key, values in infos.items():
        if key.startswith("_") or key in _AUTORESET_KEYS:
            continue
        mask = infos.get(f"_{key}")
        for i in range(n):
            if mask is None or mask[i]:
                out[i][key] = values[i]
    return out


class RlforgeVecEnv(VecEnv):
    """``n_envs`` copies of the rlforge env ``env_id`` as an SB3 ``VecEnv`` (see the module
    docs for the conventions).

    Args:
        env_id: a registered id, e.g. ``"CartPole-v1"``.
        n_envs: number of envs.
        seed: seeds the first ``reset`` (env ``i`` with ``seed + i``), as SB3's
            ``make_vec_env`` does; ``None`` leaves the envs unseeded.
        threads: threads stepping the batch (default 1).
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` then tiles one frame per env).
        **kwargs: ``max_episode_steps``, ``mode`` and the env's keywords (see
            :class:`rlforge.RlforgeVectorEnv`).

    ``get_attr``/``set_attr``/``env_method`` reach what the Rust envs expose: the
    attributes ``render_mode``, ``spec``, ``metadata``, ``observation_space``,
    ``action_space`` and (CartPole) ``state``, settable ``state``, and the method
    ``render``; anything else raises ``AttributeError`` (so ``has_attr`` is False).
    ``env_is_wrapped(Monitor)`` is True, since every env reports Monitor's episode info.
    """

    def __init__(
        self,
        env_id: str,
        n_envs: int = 1,
        *,
        seed: Optional[int] = None,
        threads: Optional[int] = None,
        render_mode: Optional[str] = None,
        **kwargs: Any,
    ) -> None:
        self.venv = RlforgeVectorEnv(
            env_id,
            n_envs,
            autoreset_mode=AutoresetMode.SAME_STEP,
            render_mode=render_mode,
            threads=threads,
            **kwargs,
        )
        super().__init__(
            self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space
        )
        self._actions: Optional[np.ndarray] = None
        self._t_start = time.time()
        if seed is not None:
            self.seed(seed)

    def reset(self) -> VecEnvObs:
        """Resets every env (with the seeds of the last :meth:`seed` call, once) and returns
        the observations."""
        if any(self._options):
            raise ValueError(
                f"`{self.venv.env_id}` takes no reset options: got {self._options[0]!r}"
            )
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, infos = self.venv.reset(seed=seeds)
        self.reset_infos = _unbatch(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Stores the actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Steps every env: ``(obs, rewards, dones, infos)`` with float32 rewards and one info
        dict per env, as ``DummyVecEnv`` returns them."""
        if self._actions is None:
            raise RuntimeError("step_wait called without step_async")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        dones = terminated | truncated
        # See https://github.com/openai/gym/issues/3102: SB3 bootstraps from the terminal
        # observation where this is True (rlforge's statuses are never both).
        time_limit = truncated & ~terminated
        per_env = _unbatch(infos, self.num_envs)
        for i, info in enumerate(per_env):
            info["TimeLimit.truncated"] = bool(time_limit[i])
        finished = np.flatnonzero(dones)
        if finished.size:
            returns, lengths = self.venv.episode_statistics()
            elapsed = round(time.time() - self._t_start, 6)
            final_obs = infos["final_obs"]
            for i in finished:
                per_env[i]["terminal_observation"] = final_obs[i]
                # Monitor's keys: return (rounded as Monitor rounds it), length, wall time.
                per_env[i]["episode"] = {
                    "r": round(float(returns[i]), 6),
                    "l": int(lengths[i]),
                    "t": elapsed,
                }
        return obs, rewards.astype(np.float32), dones, per_env

    def close(self) -> None:
        """Closes the vector env."""
        self.venv.close()

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        """One ``rgb_array`` frame per env (``render_mode="rgb_array"`` only)."""
        if self.render_mode != "rgb_array":
            raise ValueError(
                f"get_images needs render_mode = 'rgb_array', found {self.render_mode!r}"
            )
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def _single(self, attr_name: str, i: int) -> Any:
        if attr_name == "render_mode":
            return self.venv.render_mode
        if attr_name == "spec":
            return self.venv.spec
        if attr_name == "metadata":
            return {k: v for k, v in self.venv.metadata.items() if k != "autoreset_mode"}
        if attr_name == "observation_space":
            return self.venv.single_observation_space
        if attr_name == "action_space":
            return self.venv.single_action_space
        if attr_name == "state":
            return self.venv.states[i]
        raise AttributeError(
            f"rlforge env `{self.venv.env_id}` has no attribute {attr_name!r} reachable from "
            "SB3: expected one of render_mode, spec, metadata, observation_space, "
            "action_space, state"
        )

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> List[Any]:
        """``attr_name`` of each env in ``indices`` (see the class docs for which exist)."""
        return [self._single(attr_name, i) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets ``state`` (CartPole's ``[x, x_dot, theta, theta_dot]``) of each env in
        ``indices``; other attributes raise ``AttributeError``."""
        if attr_name != "state":
            raise AttributeError(
                f"cannot set {attr_name!r} on rlforge env `{self.venv.env_id}`: only 'state' "
                "(CartPole) is settable"
            )
        for i in self._get_indices(indices):
            self.venv.set_state(i, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> List[Any]:
        """Calls ``render`` (the only method the Rust envs expose) of each env in
        ``indices``; other names raise ``AttributeError``."""
        if method_name != "render" or method_args or method_kwargs:
            raise AttributeError(
                f"rlforge env `{self.venv.env_id}` has no method {method_name!r} callable from "
                "SB3 (only render(), without arguments)"
            )
        targets = list(self._get_indices(indices))
        if self.venv.render_mode is None:
            return [None for _ in targets]
        return [self.venv._native.render(i, self.venv.render_mode) for i in targets]

    def env_is_wrapped(
        self, wrapper_class: Type[gymnasium.Wrapper], indices: VecEnvIndices = None  # type: ignore[type-arg]
    ) -> List[bool]:
        """True for SB3's ``Monitor`` (each env reports its episode info), else False."""
        wrapped = isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]


def make_vec_env(
    env_id: str, n_envs: int = 1, seed: Optional[int] = None, **kwargs: Any
) -> RlforgeVecEnv:
    """SB3's ``make_vec_env`` for rlforge's envs: ``n_envs`` envs in one Rust vector env,
    seeded with ``seed + i`` at the first reset (see :class:`RlforgeVecEnv`).

    Example:
        >>> from rlforge.sb3 import make_vec_env
        >>> env = make_vec_env("CartPole-v1", n_envs=4, seed=0)
        >>> env.reset().shape
        (4, 4)
    """
    return RlforgeVecEnv(env_id, n_envs, seed=seed, **kwargs)


__all__ = ["RlforgeVecEnv", "make_vec_env"]
