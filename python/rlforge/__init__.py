"""rlforge from Python: rlforge's Rust environments as Gymnasium environments, and its
agents shaped like Stable-Baselines3's (``rlforge.PPO``, ``A2C``, ``A3C``, ``REINFORCE``,
``ActorCritic``, ``evaluate_policy``).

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
from rlforge.agents import A2C, A3C, PPO, REINFORCE, ActorCritic, BaseAlgorithm, evaluate_policy
from rlforge.envs import NAMESPACE, RlforgeEnv, list_envs, make, register_envs
from rlforge import mdp

register_envs()

__all__ = [
    "A2C",
    "A3C",
    "ActorCritic",
    "BaseAlgorithm",
    "NAMESPACE",
    "PPO",
    "REINFORCE",
    "ResetNeeded",
    "RlforgeEnv",
    "__version__",
    "evaluate_policy",
    "list_envs",
    "make",
    "mdp",
    "register_envs",
]
