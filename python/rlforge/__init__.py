"""rlforge from Python: rlforge's Rust environments as Gymnasium environments, and its
agents shaped like Stable-Baselines3's (``rlforge.PPO``, ``A2C``, ``A3C``, ``REINFORCE``,
``ActorCritic``, ``evaluate_policy``).

``rlforge.make(id)`` returns a :class:`gymnasium.Env` for every registered id,
``rlforge.make_vec(id, n)`` a :class:`gymnasium.vector.VectorEnv`, and ``import rlforge``
registers them with Gymnasium as ``rlforge/<id>``. ``rlforge.mdp`` holds the tabular MDPs and
their exact solvers; ``rlforge.sb3`` (imported on demand) an SB3 ``VecEnv`` adapter.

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
from rlforge.vector import RlforgeVectorEnv, make_vec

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
    "RlforgeVectorEnv",
    "__version__",
    "evaluate_policy",
    "list_envs",
    "make",
    "make_vec",
    "mdp",
    "register_envs",
]
