"""rlforge from Python: rlforge's Rust environments as Gymnasium environments.

``rlforge.make(id)`` returns a :class:`gymnasium.Env` for every registered id, and
``import rlforge`` registers them with Gymnasium as ``rlforge/<id>``.

Example:
    >>> import rlforge
    >>> env = rlforge.make("CartPole-v1")
    >>> obs, info = env.reset(seed=42)
    >>> done = False
    >>> while not done:
    ...     obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    ...     done = terminated or truncated
    >>> import gymnasium
    >>> gymnasium.make("rlforge/CartPole-v1").spec.max_episode_steps
    500
"""

from rlforge._native import ResetNeeded, __version__
from rlforge.envs import NAMESPACE, RlforgeEnv, list_envs, make, register_envs
from rlforge.vector import RlforgeVectorEnv, make_vec

register_envs()

__all__ = [
    "NAMESPACE",
    "ResetNeeded",
    "RlforgeEnv",
    "RlforgeVectorEnv",
    "__version__",
    "list_envs",
    "make",
    "make_vec",
    "register_envs",
]
