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
    def set_hyperparameters(self, hyperparameters: Dict[str, Any]) -> None:
        """Changes hyperparameters for the next ``learn`` calls."""
        ...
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
# ---------------------------------------------------------------------------------------------
# rlforge.mdp (crates/rlforge-py/src/mdp.rs): tabular models, solvers, chains, grids, POMDPs.
# Use the wrappers of ``rlforge.mdp``; these are the native classes behind them.
# ---------------------------------------------------------------------------------------------

# (shape, indptr, indices, data) of one scipy CSR matrix; indices int32 or int64.
CsrTuple = Tuple[Tuple[int, int], np.ndarray, np.ndarray, np.ndarray]
# (V, Q, policy, iterations, sweeps, residual, elapsed, method): ``rlforge.mdp.Solution``.
SolutionTuple = Tuple[np.ndarray, np.ndarray, np.ndarray, int, int, float, float, str]

class NativeMdp:
    """A validated tabular MDP (``rlforge_mdp::Mdp``); ``rlforge.mdp.MDP`` wraps it."""

    @staticmethod
    def from_arrays(
        p: Union[np.ndarray, List[CsrTuple]],
        r: Union[np.ndarray, List[CsrTuple]],
        gamma: float,
        storage: str = "auto",
        threads: int = 0,
    ) -> "NativeMdp":
        """Builds from pymdptoolbox arrays (``P`` (A, S, S) or A CSR tuples; ``R`` (S,),
        (S, A), (A, S, S) or A CSR tuples), validated in one pass with the GIL released."""
    @staticmethod
    def from_gymnasium(
        table: Any, gamma: float, initial_state_distrib: Optional[Any] = None
    ) -> "NativeMdp":
        """Builds from a Gymnasium toy-text table ``P[s][a]`` = list of
        ``(prob, next_state, reward, terminated)``."""
    @property
    def n_states(self) -> int:
        """The number of states S."""
    @property
    def n_actions(self) -> int:
        """The number of actions A."""
    @property
    def gamma(self) -> float:
        """The discount."""
    @property
    def n_entries(self) -> int:
        """Stored transition entries."""
    @property
    def storage(self) -> str:
        """``"dense"`` or ``"sparse"``."""
    @property
    def terminal(self) -> np.ndarray:
        """Terminal flags, (S,) bool."""
    @property
    def start(self) -> np.ndarray:
        """The start distribution, (S,)."""
    @property
    def state_labels(self) -> Optional[List[str]]:
        """State names, or ``None``."""
    @property
    def action_labels(self) -> List[str]:
        """Action names."""
    @property
    def gymnasium_states(self) -> Optional[Tuple[int, List[int]]]:
        """For a Gymnasium import: ``(n_source_states, terminal_copies)``."""
    def with_gamma(self, gamma: float) -> "NativeMdp":
        """The same model with another discount."""
    def reward_table(self) -> np.ndarray:
        """R(s, a) as (S, A), NaN where unavailable."""
    def to_arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        """pymdptoolbox arrays ``(P (A, S, S), R (S, A))``."""
    def value_iteration(
        self, epsilon: float, max_iter: int, stopping: str, threads: int
    ) -> SolutionTuple:
        """Value iteration (``stopping`` ``"sup"`` or ``"span"``)."""
    def policy_iteration(
        self, epsilon: float, max_iter: int, evaluation: str, threads: int
    ) -> SolutionTuple:
        """Policy iteration (``evaluation`` ``"auto"``, ``"exact"`` or ``"iterative"``)."""
    def evaluate(self, policy: Any, method: str, epsilon: float, max_iter: int) -> np.ndarray:
        """V of a policy ((S,) actions or (S, A) probabilities)."""
    def q_values(self, v: Any) -> np.ndarray:
        """Q = R + gamma P V as (S, A)."""
    def chain(self, policy: Any) -> "NativeChain":
        """The Markov chain of a policy."""

class NativeChain:
    """A finite Markov chain (``rlforge_mdp::MarkovChain``); ``rlforge.mdp.MarkovChain``
    wraps it."""

    @staticmethod
    def from_matrix(p: Any) -> "NativeChain":
        """A chain from a row-stochastic (S, S) matrix."""
    @property
    def n_states(self) -> int:
        """The number of states."""
    def matrix(self) -> np.ndarray:
        """The row-stochastic matrix."""
    def propagate(self, mu0: Any, n: int) -> np.ndarray:
        """The distribution after ``n`` steps."""
    def stationary(self) -> np.ndarray:
        """The stationary distribution."""
    def closed_classes(self) -> List[List[int]]:
        """The closed communicating classes."""
    def discounted_visitation(self, mu0: Any, gamma: float) -> np.ndarray:
        """(1 - gamma) sum_t gamma^t mu_t."""

class NativeGrid:
    """A grid world (``rlforge_mdp::GridWorld``); ``rlforge.mdp.GridWorld`` wraps it."""

    @staticmethod
    def preset(name: str) -> "NativeGrid":
        """A built-in preset."""
    @staticmethod
    def presets() -> List[str]:
        """The preset names."""
    @staticmethod
    def parse(text: str) -> "NativeGrid":
        """A map from text."""
    @staticmethod
    def from_file(path: str) -> "NativeGrid":
        """A map from a file."""
    @property
    def name(self) -> str:
        """The map's name."""
    @property
    def shape(self) -> Tuple[int, int]:
        """(rows, cols)."""
    @property
    def n_states(self) -> int:
        """The number of states."""
    @property
    def gamma(self) -> float:
        """The discount."""
    @property
    def step_reward(self) -> float:
        """The step reward."""
    @property
    def slip(self) -> str:
        """The slip model's keyword."""
    @property
    def action_labels(self) -> List[str]:
        """Action names."""
    @property
    def start_states(self) -> List[int]:
        """The start states."""
    def with_gamma(self, gamma: float) -> "NativeGrid":
        """Another discount."""
    def with_step_reward(self, step_reward: float) -> "NativeGrid":
        """Another step reward."""
    def with_slip(self, kind: str, intended: Optional[float] = None) -> "NativeGrid":
        """Another slip model."""
    def state_at(self, row: int, col: int) -> Optional[int]:
        """The state of a cell."""
    def coords(self, s: int) -> Optional[Tuple[int, int]]:
        """The cell of a state."""
    def to_text(self) -> str:
        """The map as text."""
    def to_mdp(self) -> NativeMdp:
        """The exact model."""
    def render_values(self, v: Any, decimals: int) -> str:
        """Values on the map."""
    def render_policy(self, policy: List[int]) -> str:
        """A policy as arrows."""

class NativePomdp:
    """A POMDP (``rlforge_mdp::Pomdp``); ``rlforge.mdp.POMDP`` wraps it."""

    @staticmethod
    def tiger() -> "NativePomdp":
        """The Tiger problem."""
    def mdp(self) -> NativeMdp:
        """The underlying MDP."""
    @property
    def observation_labels(self) -> List[str]:
        """Observation names."""
    def initial_belief(self) -> np.ndarray:
        """The initial belief."""
    def observation_table(self) -> np.ndarray:
        """O(o | s', a) as (A, S, O)."""
    def belief_update(self, belief: Any, action: Union[int, str], obs: Union[int, str]) -> np.ndarray:
        """The belief after an action and an observation."""
    def observation_distribution(self, belief: Any, action: Union[int, str]) -> np.ndarray:
        """P(o | b, a)."""
    def expected_reward(self, belief: Any, action: Union[int, str]) -> float:
        """sum_s b(s) R(s, a)."""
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
