"""rlforge's agents the way Stable-Baselines3 shapes them.

``rlforge.PPO("MlpPolicy", env, seed=0, **hyperparameters)`` with ``learn``, ``predict``,
``save`` and ``load``; the same for :class:`A2C`, :class:`A3C`, :class:`REINFORCE` and
:class:`ActorCritic`, and :func:`evaluate_policy`. Training runs in Rust with the GIL
released; the hyperparameter names are the Rust config's (``rlforge presets --show``
prints them), and the files are the CLI's: a model trained with ``rlforge train`` loads
here and the reverse, with identical predictions.

A new model starts from the same config as ``rlforge train <algo> <env>``: the shipped
preset for the pair (e.g. the RL Zoo's CartPole settings for PPO) if there is one, else
the algorithm's defaults, then your hyperparameters (``preset=False`` starts from the
defaults). So ``PPO("MlpPolicy", "CartPole-v1", seed=3).learn(100_000)`` ends with the
weights of ``rlforge train ppo CartPole-v1 --seed 3 --steps 100000``.

``env`` is a registry id, an env of :func:`rlforge.make` (or ``gymnasium.make("rlforge/...")``),
any :class:`gymnasium.Env` you wrote (trained as one env, stepped from Rust through Python),
a callable returning such an env (one per ``num_envs``), a
:class:`gymnasium.vector.SyncVectorEnv` of such envs, or any
:class:`gymnasium.vector.VectorEnv` in ``SAME_STEP`` autoreset mode (stepped as a batch).

Example:
    >>> import rlforge
    >>> model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0)
    >>> model = model.learn(total_timesteps=20_000)
    >>> env = rlforge.make("CartPole-v1")
    >>> obs, info = env.reset(seed=0)
    >>> action, _state = model.predict(obs, deterministic=True)
    >>> obs, reward, terminated, truncated, info = env.step(action)
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces

from rlforge import _native
from rlforge._spaces import space_from_native, space_to_native
from rlforge.envs import NAMESPACE, RlforgeEnv, make

#: The only policy name: a multi-layer perceptron (its shape is ``policy_kwargs``).
POLICIES = ("MlpPolicy",)

#: The file suffix ``save`` adds to a path without one (SB3 adds ``.zip``).
SUFFIX = ".safetensors"

PathLike = Union[str, "os.PathLike[str]"]
Callback = Callable[[Dict[str, Any]], Optional[bool]]


class _EnvAdapter:
    """A Python env as the Rust training loop steps it: flat float32 observations, actions
    converted to the env's types, ``(obs, reward, terminated, truncated)`` steps."""

    def __init__(self, env: gymnasium.Env) -> None:  # type: ignore[type-arg]
        self.env = env
        self.obs_space = env.observation_space
        act = env.action_space
        self.act_space = act
        if isinstance(act, spaces.Discrete):
            self._action: Callable[[Any], Any] = int
        elif isinstance(act, spaces.Box):
            self._action = lambda a: np.asarray(a, dtype=act.dtype).reshape(act.shape)
        elif isinstance(act, spaces.MultiBinary):
            self._action = lambda a: np.asarray(a, dtype=np.int8)
        else:
            self._action = lambda a: np.asarray(a, dtype=np.int64)

    def _obs(self, obs: Any) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(obs, dtype=np.float32).ravel())

    def reset(self, seed: Optional[int]) -> np.ndarray:
        obs, _info = self.env.reset(seed=seed)
        return self._obs(obs)

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool]:
        obs, reward, terminated, truncated, _info = self.env.step(self._action(action))
        return self._obs(obs), float(reward), bool(terminated), bool(truncated)


class _VectorAdapter:
    """A Python vector env in ``SAME_STEP`` autoreset mode as the Rust loop steps it: flat
    float32 observations, actions shaped for the env, and the final observations of the
    envs whose episodes ended (``infos["final_obs"]``, where ``infos["_final_obs"]``)."""

    def __init__(self, venv: gymnasium.vector.VectorEnv) -> None:  # type: ignore[type-arg]
        self.venv = venv
        self.num_envs = int(venv.num_envs)
        act = venv.single_action_space
        n = self.num_envs
        if isinstance(act, spaces.Discrete):
            self._actions: Callable[[np.ndarray], Any] = lambda a: a.astype(np.int64)
        elif isinstance(act, spaces.Box):
            self._actions = lambda a: a.reshape((n,) + act.shape).astype(act.dtype)
        elif isinstance(act, spaces.MultiBinary):
            self._actions = lambda a: a.reshape(n, -1).astype(np.int8)
        else:
            self._actions = lambda a: a.reshape(n, -1).astype(np.int64)

    def _flat(self, obs: Any) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(obs, dtype=np.float32).reshape(-1))

    def reset(self, seed: Optional[int]) -> np.ndarray:
        obs, _info = self.venv.reset(seed=seed)
        return self._flat(obs)

    def step(self, actions: np.ndarray) -> Tuple[Any, ...]:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions(actions))
        n = self.num_envs
        flat = np.asarray(obs, dtype=np.float32).reshape(n, -1)
        final = np.zeros_like(flat)
        mask = np.asarray(info.get("_final_obs", np.zeros(n, dtype=bool)), dtype=bool)
        for i in np.flatnonzero(mask):
            final[i] = np.asarray(info["final_obs"][i], dtype=np.float32).reshape(-1)
        return (
            np.ascontiguousarray(flat.reshape(-1)),
            np.asarray(rewards, dtype=np.float64).tolist(),
            np.asarray(terminated, dtype=bool).tolist(),
            np.asarray(truncated, dtype=bool).tolist(),
            np.ascontiguousarray(final.reshape(-1)),
            mask.tolist(),
        )


def _native_id(env: Any) -> Optional[str]:
    """The registry id of an rlforge env built with its registered settings, else None."""
    inner = getattr(env, "unwrapped", None)
    if not isinstance(inner, RlforgeEnv):
        return None
    base = gymnasium.spec(f"{NAMESPACE}/{inner.env_id}")
    spec = getattr(env, "spec", None) or inner.spec
    same = (
        spec is not None
        and {k: v for k, v in spec.kwargs.items() if k != "disable_time_limit"} == base.kwargs
        and spec.max_episode_steps == base.max_episode_steps
    )
    return inner.env_id if same else None


class _EnvPlan:
    """How the Rust loop gets its envs: from the registry (``factory`` None) or from
    Python (``factory(i)`` returns the adapter of env ``i``)."""

    def __init__(
        self,
        env_id: str,
        spaces: Optional[Tuple[Any, Any]] = None,
        factory: Optional[Callable[[int], _EnvAdapter]] = None,
        num_envs: Optional[int] = None,
        env: Any = None,
        vector: Optional[_VectorAdapter] = None,
    ) -> None:
        self.env_id = env_id
        self.spaces = spaces
        self.factory = factory
        self.num_envs = num_envs
        self.env = env
        self.vector = vector


def _python_name(env: Any) -> str:
    return "python:" + type(getattr(env, "unwrapped", env)).__name__


def _check_spaces(env: Any) -> Tuple[Any, Any]:
    for field in ("observation_space", "action_space"):
        if not isinstance(getattr(env, field, None), spaces.Space):
            raise TypeError(
                f"env {env!r}: {field} must be a gymnasium.spaces.Space, found "
                f"{type(getattr(env, field, None)).__name__}"
            )
    return (
        space_to_native(env.observation_space, "observation_space"),
        space_to_native(env.action_space, "action_space"),
    )


def _plan(env: Any) -> _EnvPlan:
    """What ``env`` (an id, an env, a callable or a vector env) gives the Rust loop."""
    if isinstance(env, str):
        if env.startswith(NAMESPACE + "/"):
            env = env[len(NAMESPACE) + 1 :]
        return _EnvPlan(env)
    if isinstance(env, gymnasium.vector.VectorEnv):
        from rlforge.vector import RlforgeVectorEnv

        if isinstance(env, RlforgeVectorEnv):
            base = gymnasium.spec(f"{NAMESPACE}/{env.env_id}")
            if (
                env.spec is not None
                and env.spec.kwargs == base.kwargs
                and env.spec.max_episode_steps == base.max_episode_steps
            ):
                # Registered settings: the Rust loop builds the same envs itself.
                return _EnvPlan(env.env_id, num_envs=int(env.num_envs), env=env)
        mode = env.metadata.get("autoreset_mode")
        if mode == gymnasium.vector.AutoresetMode.SAME_STEP:
            for field in ("single_observation_space", "single_action_space"):
                if not isinstance(getattr(env, field, None), spaces.Space):
                    raise TypeError(f"vector env {env!r}: {field} must be a gymnasium space")
            spaces_ = (
                space_to_native(env.single_observation_space, "single_observation_space"),
                space_to_native(env.single_action_space, "single_action_space"),
            )
            return _EnvPlan(
                "python:" + type(env).__name__,
                spaces_,
                num_envs=int(env.num_envs),
                env=env,
                vector=_VectorAdapter(env),
            )
        subs = getattr(env, "envs", None)
        if not isinstance(subs, (list, tuple)) or not subs:
            raise TypeError(
                f"env {type(env).__name__}: rlforge trains on a vector env in SAME_STEP "
                "autoreset mode (metadata['autoreset_mode']), rlforge.make_vec's, or a "
                "gymnasium.vector.SyncVectorEnv (its .envs are stepped from Rust); found "
                f"autoreset_mode {mode}"
            )
        spaces_ = _check_spaces(subs[0])
        adapters = [_EnvAdapter(e) for e in subs]
        return _EnvPlan(
            _python_name(subs[0]),
            spaces_,
            lambda i: adapters[i],
            num_envs=len(adapters),
            env=env,
        )
    if isinstance(env, gymnasium.Env):
        native_id = _native_id(env)
        if native_id is not None:
            return _EnvPlan(native_id, env=env)
        spaces_ = _check_spaces(env)
        adapter = _EnvAdapter(env)

        def one(i: int) -> _EnvAdapter:
            if i != 0:
                raise ValueError(
                    "an env instance is one env: pass a callable that makes an env to "
                    "train on num_envs > 1 envs"
                )
            return adapter

        return _EnvPlan(_python_name(env), spaces_, one, num_envs=1, env=env)
    if callable(env):
        probe = env()
        if not isinstance(probe, gymnasium.Env):
            raise TypeError(
                f"env callable returned {type(probe).__name__}: expected a gymnasium.Env"
            )
        spaces_ = _check_spaces(probe)
        made: Dict[int, _EnvAdapter] = {0: _EnvAdapter(probe)}

        def build(i: int) -> _EnvAdapter:
            if i not in made:
                made[i] = _EnvAdapter(env())
            return made[i]

        return _EnvPlan(_python_name(probe), spaces_, build, env=probe)
    raise TypeError(
        f"env must be a registry id, a gymnasium.Env, a callable making one or a "
        f"gymnasium.vector.SyncVectorEnv, found {type(env).__name__} {env!r}"
    )


class BaseAlgorithm:
    """What every rlforge model shares (SB3's ``BaseAlgorithm``): see the module docs.

    Args:
        policy: ``"MlpPolicy"`` (the network's shape is ``policy_kwargs``).
        env: a registry id, a :class:`gymnasium.Env`, a callable making one, or a
            :class:`gymnasium.vector.SyncVectorEnv` / ``rlforge.make_vec`` vector env.
        seed: the run's seed (initial weights, env resets, actions): same seed, same
            config, bit-identical training.
        preset: start from the shipped preset for ``(algorithm, env)`` like
            ``rlforge train`` (``True``) or from the algorithm's defaults (``False``).
        policy_kwargs: the network's settings (the config's ``policy`` table, e.g.
            ``dict(hidden=[64, 64], activation="tanh")``).
        verbose: 0 silent; 1 prints one line per update.
        **hyperparameters: the algorithm's config keys (``learning_rate``, ``n_steps``,
            ``num_envs``, ``gamma``, ...; ``rlforge presets --show`` lists them).

    Raises:
        TypeError: an unknown hyperparameter (the message lists the valid ones), or an
            env rlforge cannot train on.
        ValueError: a bad value (field, value, what was expected) or an unknown env id.
    """

    #: The Rust name of the algorithm (``"ppo"``, ...).
    algorithm: str = ""

    def __init__(
        self,
        policy: str = "MlpPolicy",
        env: Any = "CartPole-v1",
        seed: int = 0,
        *,
        preset: bool = True,
        policy_kwargs: Optional[Dict[str, Any]] = None,
        verbose: int = 0,
        **hyperparameters: Any,
    ) -> None:
        if policy not in POLICIES:
            raise ValueError(f"invalid policy = {policy!r}: expected one of {list(POLICIES)}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise TypeError(f"seed must be a non-negative int, found {seed!r}")
        self._plan = _plan(env)
        if policy_kwargs is not None:
            if "policy" in hyperparameters:
                raise TypeError("pass the network's settings once: policy_kwargs or policy")
            hyperparameters["policy"] = dict(policy_kwargs)
        if self._plan.num_envs is not None:
            key = "envs_per_worker" if self.algorithm == "a3c" else "num_envs"
            given = hyperparameters.get(key)
            if given is not None and given != self._plan.num_envs:
                raise ValueError(
                    f"invalid {key} = {given!r}: the env given has {self._plan.num_envs} envs"
                )
            hyperparameters[key] = self._plan.num_envs
        self.verbose = int(verbose)
        self._native = _native.NativeAgent(
            self.algorithm,
            self._plan.env_id,
            hyperparameters=hyperparameters,
            preset=bool(preset),
            seed=int(seed),
            spaces=self._plan.spaces,
        )
        self._set_spaces()

    def _set_spaces(self) -> None:
        obs, act = self._native.spaces
        self.observation_space = space_from_native(obs)
        self.action_space = space_from_native(act)

    @classmethod
    def _wrap(cls, native: Any, plan: Optional[_EnvPlan]) -> "BaseAlgorithm":
        self = cls.__new__(cls)
        self._native = native
        self._plan = plan if plan is not None else _EnvPlan(native.env_id)
        self.verbose = 0
        self._set_spaces()
        return self

    # -- training ------------------------------------------------------------------------

    def learn(
        self,
        total_timesteps: int,
        callback: Optional[Callback] = None,
        progress_bar: bool = False,
        log_interval: int = 1,
    ) -> "BaseAlgorithm":
        """Trains ``total_timesteps`` more env steps and returns the model.

        The first call trains from the seed's initial weights; later calls continue from
        the last update's state (optimizer, generator, normalisation, counters), the way
        ``rlforge resume`` continues a run.

        Args:
            total_timesteps: env steps to train (all envs), at least 1.
            callback: called after each update with a dict of its metrics (``update``,
                ``global_step``, ``episode_returns``, ``policy_loss``, ...); returning
                ``False`` stops training there (SB3's ``_on_step`` convention), keeping
                what was learned. An object with an ``on_update(metrics)`` method works
                too.
            progress_bar: a progress bar on stderr.
            log_interval: with ``verbose=1``, print every this many updates.

        Raises:
            KeyboardInterrupt: Ctrl-C, checked at each update boundary: training stops
                there and the model keeps what it learned (with a Python env, Ctrl-C
                inside its ``step`` ends the run without this call's updates).
            ValueError: a bad argument, or the run failed (the message says why).
        """
        if isinstance(total_timesteps, bool) or not isinstance(
            total_timesteps, (int, np.integer)
        ):
            raise TypeError(f"total_timesteps must be an int, found {total_timesteps!r}")
        if total_timesteps < 1:
            raise ValueError(
                f"invalid total_timesteps = {total_timesteps}: expected at least 1 env step"
            )
        cb = callback
        if cb is not None and not callable(cb):
            on_update = getattr(cb, "on_update", None)
            if not callable(on_update):
                raise TypeError(
                    f"callback must be callable or have an on_update method, found {cb!r}"
                )
            cb = on_update
        if self.verbose >= 1:
            user = cb
            every = max(1, int(log_interval))

            def cb(m: Dict[str, Any]) -> Optional[bool]:
                if m["update"] % every == 0:
                    rets = m["episode_returns"]
                    mean = f"{np.mean(rets):.1f}" if rets else "-"
                    print(
                        f"update {m['update']}  steps {m['global_step']}  "
                        f"return {mean}  fps {m['fps']:.0f}"
                    )
                return None if user is None else user(m)

        self._native.learn(
            int(total_timesteps),
            callback=cb,
            env_factory=self._plan.factory,
            vector_env=self._plan.vector,
            progress_bar=bool(progress_bar),
            env_name=self._plan.env_id,
        )
        return self

    # -- acting --------------------------------------------------------------------------

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> Tuple[np.ndarray, None]:
        """The action for one observation, or the actions for a batch (SB3's ``predict``).

        Args:
            observation: one observation of the observation space, or a batch of them
                (an extra leading axis).
            state, episode_start: accepted for SB3 compatibility (no recurrent policies);
                the returned state is ``None``.
            deterministic: the most likely action instead of a sample.

        Returns:
            ``(action, None)``: an int64 0-d array (``Discrete``) or an array of the action
            space's shape for one observation; a leading batch axis for a batch.
        """
        obs = np.asarray(observation)
        space = self.observation_space
        single_shape = (1,) if isinstance(space, spaces.Discrete) else tuple(space.shape or ())
        if isinstance(space, spaces.Discrete):
            vectorized = obs.ndim == 1
        else:
            vectorized = obs.shape != single_shape
            if vectorized and obs.shape[1:] != single_shape:
                raise ValueError(
                    f"observation has shape {obs.shape}: expected {single_shape} for one "
                    f"observation or (n, *{single_shape}) for a batch ({space})"
                )
        if not np.issubdtype(obs.dtype, np.number) and obs.dtype != np.bool_:
            raise TypeError(f"observation must be numbers, found dtype {obs.dtype}")
        flat = np.ascontiguousarray(obs, dtype=np.float32).reshape(-1, int(np.prod(single_shape)))
        actions = self._native.predict(flat, bool(deterministic))
        act = self.action_space
        if isinstance(act, spaces.Box):
            actions = actions.reshape((-1,) + tuple(act.shape)).astype(act.dtype, copy=False)
        if not vectorized:
            actions = actions[0] if actions.ndim > 1 else np.asarray(actions[0])
        return actions, None

    # -- files ---------------------------------------------------------------------------

    def save(self, path: PathLike) -> None:
        """Writes the model to ``path`` atomically (``.safetensors`` is added to a path
        without a suffix): a training checkpoint, the CLI's format, which
        :meth:`load`, ``rlforge eval`` and ``rlforge render`` read."""
        self._native.save(_with_suffix(path))

    @classmethod
    def load(cls, path: PathLike, env: Any = None, **hyperparameters: Any) -> "BaseAlgorithm":
        """Loads a model saved by :meth:`save`, a CLI checkpoint or policy file, or a run
        folder of ``rlforge train`` (its ``final.safetensors``).

        ``env`` is needed for a model trained on a Python env (its spaces are checked
        against the file's), and is the env further ``learn`` calls train on.
        ``hyperparameters`` (as SB3's ``load(..., **kwargs)``) change the loaded model's
        settings for its next ``learn`` calls, e.g. ``PPO.load(path, learning_rate=1e-4)``
        (what Ray Tune's PBT does); the env, the network, the number of envs and the step
        budget are fixed by the trained state and raise ``ValueError`` if given.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not an rlforge file, or one of another algorithm or other spaces.
        """
        p = os.fspath(path)
        if not os.path.exists(p) and os.path.exists(p + SUFFIX):
            p = p + SUFFIX
        plan = _plan(env) if env is not None else None
        native = _native.NativeAgent.load(
            p,
            spaces=plan.spaces if plan is not None else None,
            algo=cls.algorithm or None,
        )
        if hyperparameters:
            native.set_hyperparameters(hyperparameters)
        return cls._wrap(native, plan)

    # -- what SB3 users look up ----------------------------------------------------------

    @property
    def num_timesteps(self) -> int:
        """Env steps trained so far."""
        return int(self._native.num_timesteps)

    @property
    def seed(self) -> int:
        """The run's seed."""
        return int(self._native.seed)

    @property
    def env_id(self) -> str:
        """The env id the model records (``python:<Class>`` for a Python env)."""
        return str(self._native.env_id)

    @property
    def n_envs(self) -> int:
        """Number of envs training steps."""
        return int(self._native.num_envs)

    def get_env(self) -> Any:
        """The env given to the constructor or ``load`` (``None`` for a registry id)."""
        return self._plan.env

    def config(self) -> str:
        """The full config as TOML (the form of a run folder's ``config.toml``)."""
        return str(self._native.config_toml())

    def history(self) -> List[Dict[str, Any]]:
        """The metrics of the last ``learn`` call's updates, one dict each."""
        return list(self._native.history())

    def parameters(self) -> np.ndarray:
        """The policy's parameters as one flat float32 array (a copy)."""
        return np.asarray(self._native.parameters())

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(env={self.env_id!r}, seed={self.seed}, "
            f"num_timesteps={self.num_timesteps})"
        )


def _with_suffix(path: PathLike) -> str:
    p = os.fspath(path)
    return p if os.path.splitext(p)[1] else p + SUFFIX


class PPO(BaseAlgorithm):
    """Proximal Policy Optimization (clipped surrogate, GAE), as CleanRL's ``ppo.py``.

    See :class:`BaseAlgorithm` for the arguments. Example:

        >>> import rlforge
        >>> model = rlforge.PPO("MlpPolicy", "CartPole-v1", seed=0, n_epochs=4)
    """

    algorithm = "ppo"


class A2C(BaseAlgorithm):
    """Advantage Actor-Critic (synchronous, n-step returns), as SB3's ``A2C``."""

    algorithm = "a2c"


class A3C(BaseAlgorithm):
    """Asynchronous Advantage Actor-Critic (worker threads on shared parameters). With
    one worker it is deterministic; with several, the interleaving of their updates is
    not: then ``learn`` continues from the state of the last applied update (the
    shared parameters and optimizer, with the generator and statistics of the worker that
    applied it), as ``rlforge resume`` does."""

    algorithm = "a3c"


class REINFORCE(BaseAlgorithm):
    """REINFORCE (Monte Carlo policy gradient, reward-to-go, optional baselines)."""

    algorithm = "reinforce"


class ActorCritic(BaseAlgorithm):
    """The lecture's actor-critic (batch or online, shared or separate networks)."""

    algorithm = "actor_critic"


def evaluate_policy(
    model: Any,
    env: Any,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    return_episode_rewards: bool = False,
    seed: Optional[int] = None,
) -> Union[Tuple[float, float], Tuple[List[float], List[int]]]:
    """Runs ``n_eval_episodes`` episodes of ``model`` on ``env`` (SB3's ``evaluate_policy``).

    Args:
        model: anything with SB3's ``predict(obs, deterministic=...)``.
        env: a registry id or a :class:`gymnasium.Env`.
        seed: seeds the first reset (later episodes continue the env's stream).

    Returns:
        ``(mean, std)`` of the episode returns, or with ``return_episode_rewards`` the
        lists of returns and lengths.
    """
    if isinstance(n_eval_episodes, bool) or not isinstance(n_eval_episodes, (int, np.integer)):
        raise TypeError(f"n_eval_episodes must be an int, found {n_eval_episodes!r}")
    if n_eval_episodes < 1:
        raise ValueError(f"invalid n_eval_episodes = {n_eval_episodes}: expected at least 1")
    if isinstance(env, str):
        env = make(env)
    if not isinstance(env, gymnasium.Env):
        raise TypeError(f"env must be a registry id or a gymnasium.Env, found {env!r}")
    returns: List[float] = []
    lengths: List[int] = []
    for i in range(n_eval_episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            steps += 1
            done = bool(terminated or truncated)
        returns.append(total)
        lengths.append(steps)
    if return_episode_rewards:
        return returns, lengths
    return float(np.mean(returns)), float(np.std(returns))
