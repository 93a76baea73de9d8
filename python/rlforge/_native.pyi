"""Type stubs of the extension module ``rlforge._native`` (crates/rlforge-py)."""

from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np

__version__: str

class ResetNeeded(RuntimeError):
    """Raised when an env is stepped or rendered before ``reset``, or stepped after its
    episode ended (Gymnasium's ``ResetNeeded``)."""

SpaceTuple = Tuple[Any, ...]

def registry() -> List[Dict[str, Any]]:
    """The registered environments, one dict per spec with keys ``id``,
    ``max_episode_steps``, ``reward_threshold``, ``nondeterministic``, ``kwargs``,
    ``description`` and ``render_fps``."""

class NativeEnv:
    """One registered rlforge environment with numpy observations; ``rlforge.make`` wraps it
    in a ``gymnasium.Env``."""

    def __init__(
        self,
        id: str,
        *,
        max_episode_steps: Optional[int] = None,
        disable_time_limit: bool = False,
        **kwargs: Union[bool, float, int, str],
    ) -> None: ...
    @property
    def id(self) -> str:
        """The registered id, e.g. ``"CartPole-v1"``."""
    @property
    def observation_space(self) -> SpaceTuple:
        """The observation space as a tuple (see ``rlforge._spaces``)."""
    @property
    def action_space(self) -> SpaceTuple:
        """The action space as a tuple (see ``rlforge._spaces``)."""
    @property
    def render_modes(self) -> List[str]:
        """The modes ``render`` supports: ``"rgb_array"`` and/or ``"ansi"``."""
    @property
    def render_fps(self) -> int:
        """Gymnasium's ``metadata["render_fps"]`` for this env."""
    @property
    def max_episode_steps(self) -> Optional[int]:
        """The step at which episodes are truncated, or ``None`` without a time limit."""
    @property
    def state(self) -> List[float]:
        """CartPole's state ``[x, x_dot, theta, theta_dot]``; ``AttributeError`` for other envs."""
    @state.setter
    def state(self, value: List[float]) -> None: ...
    def reset(self, seed: Optional[int] = None) -> Tuple[Union[int, np.ndarray], Dict[str, Any]]:
        """Starts an episode: ``(obs, info)``."""
    def step(
        self, action: Any
    ) -> Tuple[Union[int, np.ndarray], float, bool, bool, Dict[str, Any]]:
        """Applies an action: ``(obs, reward, terminated, truncated, info)``."""
    def render(self, mode: str) -> Union[np.ndarray, str]:
        """Renders in ``mode`` (``"rgb_array"`` or ``"ansi"``)."""

# --- agents (rlforge.agents wraps NativeAgent) -------------------------------------------

class NativeAgent:
    """An rlforge agent; use ``rlforge.PPO``, ``rlforge.A2C``, ... which wrap it."""

    def __init__(
        self,
        algo: str,
        env_id: str,
        *,
        hyperparameters: Optional[Dict[str, Any]] = None,
        preset: bool = True,
        seed: int = 0,
        spaces: Optional[Tuple[SpaceTuple, SpaceTuple]] = None,
    ) -> None: ...
    def learn(
        self,
        total_timesteps: int,
        *,
        callback: Optional[Callable[[Dict[str, Any]], Optional[bool]]] = None,
        env_factory: Optional[Callable[[int], Any]] = None,
        vector_env: Optional[Any] = None,
        progress_bar: bool = False,
        env_name: Optional[str] = None,
    ) -> int:
        """Trains ``total_timesteps`` more env steps; returns the number of updates run."""
    def predict(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions for a float32 batch of raw observations (n × obs_dim)."""
    def save(self, path: str) -> None:
        """Writes the agent atomically (a checkpoint, or a policy file)."""
    @staticmethod
    def load(
        path: str,
        *,
        spaces: Optional[Tuple[SpaceTuple, SpaceTuple]] = None,
        algo: Optional[str] = None,
    ) -> "NativeAgent":
        """Loads a checkpoint, a policy file or a run folder."""
    @property
    def algorithm(self) -> str: ...
    @property
    def env_id(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def num_timesteps(self) -> int: ...
    @property
    def updates(self) -> int: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def has_training_state(self) -> bool: ...
    @property
    def spaces(self) -> Tuple[SpaceTuple, SpaceTuple]: ...
    def config_toml(self) -> str:
        """The config as TOML."""
    def history(self) -> List[Dict[str, Any]]:
        """The last ``learn`` call's update metrics."""
    def parameters(self) -> np.ndarray:
        """The policy's flat float32 parameters."""
