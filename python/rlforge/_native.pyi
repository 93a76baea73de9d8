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

# ---- vector envs (crates/rlforge-py/src/vector.rs; wrapped by rlforge.vector) ----

from typing import Sequence  # noqa: E402

class NativeVectorEnv:
    """``num_envs`` copies of one registered env stepped as a batch in Rust (``CartPoleVec``,
    ``SyncVectorEnv`` or ``ThreadedVectorEnv``); use ``rlforge.make_vec``."""

    def __init__(
        self,
        id: str,
        num_envs: int,
        *,
        autoreset_mode: str = "next_step",
        mode: str = "auto",
        threads: Optional[int] = None,
        max_episode_steps: Optional[int] = None,
        **kwargs: Union[bool, float, int, str],
    ) -> None: ...
    @property
    def id(self) -> str:
        """The registered id, e.g. ``"CartPole-v1"``."""
    @property
    def num_envs(self) -> int:
        """Number of envs in the batch."""
    @property
    def single_observation_space(self) -> SpaceTuple:
        """The observation space of one env (see ``rlforge._spaces``)."""
    @property
    def single_action_space(self) -> SpaceTuple:
        """The action space of one env (see ``rlforge._spaces``)."""
    @property
    def autoreset_mode(self) -> str:
        """``"next_step"`` or ``"same_step"``."""
    @property
    def backend(self) -> str:
        """``"CartPoleVec"``, ``"SyncVectorEnv"`` or ``"ThreadedVectorEnv"``."""
    @property
    def threads(self) -> int:
        """Threads stepping the batch, the caller's included."""
    @property
    def render_modes(self) -> List[str]:
        """The modes ``render`` supports."""
    @property
    def render_fps(self) -> int:
        """Gymnasium's ``metadata["render_fps"]`` for this env."""
    @property
    def max_episode_steps(self) -> Optional[int]:
        """The step at which episodes are truncated, or ``None``."""
    @property
    def states(self) -> np.ndarray:
        """CartPole's ``(num_envs, 4)`` float64 states; ``AttributeError`` for other envs."""
    def set_state(self, index: int, state: List[float]) -> None:
        """Puts CartPole env ``index`` in ``state``."""
    def reset(
        self, seed: Union[None, int, Sequence[Optional[int]]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Resets every env: ``(obs, infos)``."""
    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Steps every env: ``(obs, rewards, terminated, truncated, infos)``."""
    def reset_mask(self) -> np.ndarray:
        """Which envs were reset during the last step."""
    def episode_statistics(self) -> Tuple[np.ndarray, np.ndarray]:
        """``(returns, lengths)`` of the episodes that ended on the last step."""
    def render(self, index: int, mode: str) -> Union[np.ndarray, str]:
        """Renders env ``index`` in ``mode``."""
