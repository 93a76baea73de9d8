"""Type stubs of the extension module ``rlforge._native`` (crates/rlforge-py)."""

from typing import Any, Dict, List, Optional, Tuple, Union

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
