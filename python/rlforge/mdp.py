"""Tabular MDPs, exact solvers, Markov chains, grid worlds and the Tiger POMDP.

The models and algorithms are rlforge's Rust code (``rlforge_mdp``); this module converts
numpy and scipy inputs and delegates. Build a model from

* pymdptoolbox's arrays: :meth:`MDP.from_arrays` (``P`` of shape ``(A, S, S)`` or a list of
  ``A`` scipy sparse ``(S, S)`` matrices; ``R`` of shape ``(S,)``, ``(S, A)`` or
  ``(A, S, S)``, with pymdptoolbox's meaning of each),
* a grid world: :meth:`MDP.from_grid` (a preset name or a map, see ``docs/grid-format.md``),
  or :class:`GridWorld` for the map itself,
* a Gymnasium toy-text table: :meth:`MDP.from_gymnasium` (``env.unwrapped.P``),

then solve it with :meth:`MDP.value_iteration` or :meth:`MDP.policy_iteration` (both return
a :class:`Solution`), evaluate a policy with :meth:`MDP.evaluate`, or turn a policy into a
:class:`MarkovChain`. :meth:`POMDP.tiger` is the Tiger problem with exact belief updates.

Conventions (the Rust solvers'): terminal states have value 0 and no actions; ``Q`` holds
NaN where an action is unavailable; a policy is an ``(S,)`` int64 array with ``-1`` on
terminal states; ties go to the lowest action index.

Bad input raises ``ValueError`` (a problem in the model, a policy or a parameter; the
message names the field, the value and what was expected) or ``TypeError`` (an argument of
the wrong kind); a solver that reaches ``max_iter`` raises ``RuntimeError``.

Example:
    >>> import numpy as np
    >>> from rlforge.mdp import MDP
    >>> P = np.array([[[0.5, 0.5], [0.8, 0.2]], [[0.0, 1.0], [0.1, 0.9]]])  # (A, S, S)
    >>> R = np.array([[5.0, 10.0], [-1.0, 2.0]])                            # (S, A)
    >>> m = MDP.from_arrays(P, R, gamma=0.96)
    >>> sol = m.value_iteration(epsilon=1e-8)
    >>> sol.policy  # the same as pymdptoolbox's PolicyIteration(P, R, 0.96)
    array([1, 0])
    >>> np.round(sol.V, 4)
    array([100.6787,  94.457 ])
"""

from __future__ import annotations

from typing import Any, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from rlforge import _native

__all__ = [
    "MDP",
    "GridWorld",
    "MarkovChain",
    "POMDP",
    "Solution",
    "grid_presets",
]

ArrayLike = Any


class Solution(NamedTuple):
    """The result of a solver (a named tuple: ``V, policy = sol.V, sol.policy`` or unpack).

    Attributes:
        V: state values, ``(S,)`` float64 (0 at terminal states).
        Q: ``Q = R + gamma P V`` of the returned ``V``, ``(S, A)`` float64, NaN where an
            action is unavailable (every action of a terminal state).
        policy: the greedy action of each state, ``(S,)`` int64, lowest index on ties, ``-1``
            on terminal states.
        iterations: sweeps for value iteration, policy evaluations for policy iteration.
        sweeps: Bellman sweeps over the model in total (evaluation sweeps included).
        residual: the Bellman residual ``max |L V - V|`` of ``V``; for ``gamma < 1`` it
            certifies ``max |V - V*| <= residual / (1 - gamma)``.
        elapsed: wall time of the solve, seconds.
        method: the solver's name.
    """

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    iterations: int
    sweeps: int
    residual: float
    elapsed: float
    method: str


def _csr_parts(m: Any, field: str, a: int) -> Tuple[Tuple[int, int], Any, Any, Any]:
    """``(shape, indptr, indices, data)`` of a scipy sparse matrix, as CSR (no copy when it
    already is one)."""
    try:
        csr = m.tocsr()
    except Exception as e:  # a scipy method failing is the caller's input
        raise TypeError(f"{field}[{a}] could not be converted to CSR: {e}") from e
    shape = tuple(int(x) for x in csr.shape)
    if len(shape) != 2:
        raise ValueError(f"{field}[{a}] has shape {shape}, expected (S, S)")
    return (shape[0], shape[1]), csr.indptr, csr.indices, csr.data


def _is_sparse(x: Any) -> bool:
    """Whether ``x`` is a scipy sparse matrix or array (without importing scipy)."""
    return hasattr(x, "tocsr") and hasattr(x, "nnz")


def _matrices(x: Any, field: str) -> Union[np.ndarray, List[Tuple[Any, ...]], Any]:
    """``P`` or ``R`` in the form the native builder takes: an array (a list of dense
    matrices is stacked), or a list of CSR tuples when any matrix of the list is sparse."""
    if _is_sparse(x):
        raise TypeError(
            f"{field} is a single sparse matrix; pass a list of A sparse (S, S) matrices, "
            "one per action (pymdptoolbox's layout)"
        )
    if isinstance(x, (list, tuple)) and len(x) == 0:
        raise ValueError(f"{field} is an empty list, expected A >= 1 matrices of shape (S, S)")
    if isinstance(x, (list, tuple)) and any(_is_sparse(m) for m in x):
        parts = []
        for a, m in enumerate(x):
            if not _is_sparse(m):
                import scipy.sparse

                m = scipy.sparse.csr_matrix(np.asarray(m))
            parts.append(_csr_parts(m, field, a))
        return parts
    if isinstance(x, (list, tuple)):
        # A list of dense matrices (pymdptoolbox accepts one per action): stacked.
        try:
            return np.asarray(x)
        except ValueError as e:
            raise ValueError(
                f"{field} is a list of matrices of different shapes ({e}); expected A "
                "matrices of shape (S, S)"
            ) from e
    return x


def _same_index_dtype(*lists: Any) -> None:
    """Gives every CSR tuple of ``lists`` (in place) int32 indices when all have them, else
    int64: the native builder reads one index type."""
    tuples = [t for lst in lists if isinstance(lst, list) for t in lst]
    if not tuples:
        return
    narrow = all(t[1].dtype == np.int32 and t[2].dtype == np.int32 for t in tuples)
    want = np.int32 if narrow else np.int64
    for lst in lists:
        if isinstance(lst, list):
            for i, (shape, indptr, indices, data) in enumerate(lst):
                lst[i] = (
                    shape,
                    np.ascontiguousarray(indptr, dtype=want),
                    np.ascontiguousarray(indices, dtype=want),
                    data,
                )


class MarkovChain:
    """A finite Markov chain with row-stochastic transitions ``P[i, j] = Pr(j | i)``.

    Build it from a matrix (``MarkovChain(P)``) or from a policy on a model
    (:meth:`MDP.chain`; terminal states are absorbing).

    Args:
        P: a square ``(S, S)`` array whose rows are distributions.

    Raises:
        ValueError: ``P`` is not square, or an entry is negative or not finite, or a row
            does not sum to 1 (within 1e-9); the message names the entry or row.

    Example:
        >>> import numpy as np
        >>> from rlforge.mdp import MarkovChain
        >>> c = MarkovChain(np.array([[0.9, 0.1], [0.5, 0.5]]))
        >>> c.propagate([1.0, 0.0], 2)
        array([0.86, 0.14])
        >>> np.round(c.stationary(), 6)
        array([0.833333, 0.166667])
    """

    def __init__(self, P: ArrayLike) -> None:
        self._native = _native.NativeChain.from_matrix(P)

    @classmethod
    def _wrap(cls, native: Any) -> "MarkovChain":
        c = cls.__new__(cls)
        c._native = native
        return c

    @property
    def n_states(self) -> int:
        """The number of states."""
        return int(self._native.n_states)

    @property
    def P(self) -> np.ndarray:
        """The ``(S, S)`` row-stochastic matrix (a new array)."""
        return self._native.matrix()

    def propagate(self, mu0: ArrayLike, n: int) -> np.ndarray:
        """The state distribution after ``n`` steps from ``mu0`` (``mu0 @ P^n``)."""
        return self._native.propagate(mu0, n)

    def stationary(self) -> np.ndarray:
        """The stationary distribution ``pi = pi P`` (``ValueError`` unless the chain has
        exactly one closed class, which makes it unique)."""
        return self._native.stationary()

    def closed_classes(self) -> List[List[int]]:
        """The closed communicating classes, each a sorted list of states."""
        return self._native.closed_classes()

    def discounted_visitation(self, mu0: ArrayLike, gamma: float) -> np.ndarray:
        """The normalised discounted visitation ``(1 - gamma) sum_t gamma^t mu_t`` from
        ``mu0``, for ``0 <= gamma < 1``."""
        return self._native.discounted_visitation(mu0, gamma)

    def __repr__(self) -> str:
        return f"MarkovChain(n_states={self.n_states})"


class MDP:
    """A validated tabular MDP.

    Build one with :meth:`from_arrays`, :meth:`from_grid` or :meth:`from_gymnasium` (the
    constructor is not public). Every available (state, action) pair has its successors;
    terminal states (from grid worlds and Gymnasium tables) have none and value 0.

    Example:
        >>> import mdptoolbox.example
        >>> from rlforge.mdp import MDP
        >>> P, R = mdptoolbox.example.forest(S=3, r1=4, r2=2, p=0.1)
        >>> m = MDP.from_arrays(P, R, gamma=0.9)
        >>> m.policy_iteration().policy
        array([0, 0, 0])
    """

    def __init__(self, _native_mdp: Any, _grid: Optional["GridWorld"] = None) -> None:
        if not isinstance(_native_mdp, _native.NativeMdp):
            raise TypeError(
                "build an MDP with MDP.from_arrays, MDP.from_grid or MDP.from_gymnasium"
            )
        self._native = _native_mdp
        self._grid = _grid

    @classmethod
    def from_arrays(
        cls, P: Any, R: Any, gamma: float, *, storage: str = "auto", threads: int = 0
    ) -> "MDP":
        """A model from pymdptoolbox's arrays, validated in one pass (the GIL released).

        Args:
            P: transitions ``P[a][s, s']``: an ``(A, S, S)`` array, or a list of ``A``
                ``(S, S)`` matrices (numpy arrays or scipy sparse matrices of any format;
                CSR is read without a copy). Every row must sum to 1 (within 1e-9) and
                every entry be finite and non-negative.
            R: rewards, as pymdptoolbox's ``MDP._computeReward`` reads them: ``(S,)`` is
                r(s) for every action, ``(S, A)`` is r(s, a) (``R[s, a]``), ``(A, S, S)`` (or
                a list of ``A`` ``(S, S)`` matrices, sparse or dense) is r(s, a, s'), of which
                only the expectation under ``P`` counts for the solvers.
            gamma: the discount, ``0 <= gamma <= 1``.
            storage: ``"auto"`` (dense when at least a quarter of the entries are non-zero
                and the matrix is small, sparse otherwise), ``"dense"`` or ``"sparse"``.
            threads: threads of the pass over the rows, 0 (the default) for all cores; the
                model, and the error reported for a bad input (the first in row order), are
                the same for any number.

        Raises:
            ValueError: a shape mismatch, a row not summing to 1, a negative, NaN or
                infinite probability, a non-finite reward, ``gamma`` out of range; the
                message names the array (``P``, ``P[2].indices[7]``, ``R``), the value and
                what was expected.
            TypeError: an array of non-real dtype, or ``gamma`` not a number.

        Example:
            >>> import mdptoolbox.example
            >>> P, R = mdptoolbox.example.rand(10, 3, is_sparse=True)  # list of sparse P[a]
            >>> MDP.from_arrays(P, R, 0.9).n_states
            10
        """
        p = _matrices(P, "P")
        r = _matrices(R, "R")
        _same_index_dtype(p, r)
        return cls(_native.NativeMdp.from_arrays(p, r, gamma, storage, threads))

    @classmethod
    def from_grid(cls, grid: Union[str, "GridWorld"]) -> "MDP":
        """The exact model of a grid world: a preset name (see :func:`grid_presets`), a map
        as text (``docs/grid-format.md``) or a :class:`GridWorld`.

        Example:
            >>> m = MDP.from_grid("frozenlake-4x4")
            >>> m.n_states, m.n_actions
            (16, 4)
        """
        if not isinstance(grid, GridWorld):
            grid = GridWorld(grid)
        return cls(grid._native.to_mdp(), grid)

    @classmethod
    def from_gymnasium(
        cls,
        P: Any,
        gamma: float,
        initial_state_distrib: Optional[ArrayLike] = None,
    ) -> "MDP":
        """A model from a Gymnasium toy-text table ``env.unwrapped.P``: ``P[s][a]`` is a
        list of ``(prob, next_state, reward, terminated)``.

        ``terminated`` is mapped onto terminal states: a state entered only by terminating
        entries becomes terminal; a state also entered otherwise (or with start
        probability) keeps its transitions and gets a terminal copy, state
        ``S + k`` (see :attr:`terminal_copies`). Without ``initial_state_distrib`` episodes
        start uniformly over the non-terminal states.

        Example:
            >>> import gymnasium
            >>> env = gymnasium.make("FrozenLake-v1")
            >>> m = MDP.from_gymnasium(env.unwrapped.P, 0.99,
            ...                        env.unwrapped.initial_state_distrib)
            >>> int(m.terminal.sum())  # 4 holes and the goal
            5
        """
        return cls(_native.NativeMdp.from_gymnasium(P, gamma, initial_state_distrib))

    # -- properties --------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        """The number of states S."""
        return int(self._native.n_states)

    @property
    def n_actions(self) -> int:
        """The number of actions A."""
        return int(self._native.n_actions)

    @property
    def gamma(self) -> float:
        """The discount."""
        return float(self._native.gamma)

    @property
    def terminal(self) -> np.ndarray:
        """Terminal flags, ``(S,)`` bool."""
        return self._native.terminal

    @property
    def start(self) -> np.ndarray:
        """The start distribution, ``(S,)``."""
        return self._native.start

    @property
    def R(self) -> np.ndarray:
        """Expected rewards R(s, a), ``(S, A)``, NaN where an action is unavailable."""
        return self._native.reward_table()

    @property
    def storage(self) -> str:
        """How transitions are stored: ``"dense"`` or ``"sparse"``."""
        return str(self._native.storage)

    @property
    def n_entries(self) -> int:
        """Stored transition entries (non-zeros when sparse)."""
        return int(self._native.n_entries)

    @property
    def state_labels(self) -> Optional[List[str]]:
        """State names (grid cells, Gymnasium terminal copies), or ``None``."""
        return self._native.state_labels

    @property
    def action_labels(self) -> List[str]:
        """Action names (``"0"``, ``"1"``, ... unless the source names them)."""
        return self._native.action_labels

    @property
    def grid(self) -> Optional["GridWorld"]:
        """The grid world this model was built from, or ``None``."""
        return self._grid

    @property
    def terminal_copies(self) -> List[int]:
        """For :meth:`from_gymnasium`: ``terminal_copies[k]`` is the table state whose
        terminal copy is state ``n_source_states + k``; empty otherwise."""
        g = self._native.gymnasium_states
        return [] if g is None else list(g[1])

    def with_gamma(self, gamma: float) -> "MDP":
        """The same model with another discount."""
        return MDP(self._native.with_gamma(gamma), self._grid)

    def to_arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        """pymdptoolbox arrays ``(P, R)`` of the model: ``P`` ``(A, S, S)`` and ``R``
        ``(S, A)`` (expected rewards); terminal states become absorbing zero-reward
        self-loops (``ValueError`` if a non-terminal state lacks an action)."""
        return self._native.to_arrays()

    # -- solvers -----------------------------------------------------------------------

    def value_iteration(
        self,
        epsilon: float = 1e-6,
        max_iter: int = 100_000,
        *,
        stopping: str = "sup",
        threads: int = 0,
    ) -> Solution:
        """Value iteration from ``V = 0`` with Jacobi sweeps (the GIL released).

        Args:
            epsilon: target accuracy: the policy is epsilon-optimal and
                ``max |V - V*| < epsilon / 2``.
            max_iter: sweep limit (reaching it raises ``RuntimeError``).
            stopping: ``"sup"`` stops at the first ``k`` with
                ``max |V_k+1 - V_k| < epsilon (1 - gamma) / (2 gamma)`` (Puterman Thm 6.3.1);
                ``"span"`` uses pymdptoolbox's rule,
                ``max(V_k+1 - V_k) - min(V_k+1 - V_k) < epsilon (1 - gamma) / gamma``: it runs
                the same number of sweeps as pymdptoolbox's ``ValueIteration`` (unless
                pymdptoolbox stops first at the iteration bound its constructor computes,
                ``_boundIter``, which rlforge does not have) and returns pymdptoolbox's ``V``
                plus the constant that centres it between MacQueen's bounds (so within
                ``epsilon / 2`` of ``V*``, which pymdptoolbox's is not).
            threads: worker threads of the sweeps, 0 (the default) for all cores; the
                result is bit for bit the same for any number (each state's backup is
                computed the same way on whichever thread runs it).

        Example:
            >>> import mdptoolbox.example
            >>> P, R = mdptoolbox.example.forest()
            >>> MDP.from_arrays(P, R, 0.9).value_iteration(epsilon=0.01).policy
            array([0, 0, 0])
        """
        return Solution(*self._native.value_iteration(epsilon, max_iter, stopping, threads))

    def policy_iteration(
        self,
        epsilon: float = 1e-6,
        max_iter: int = 100_000,
        *,
        evaluation: str = "auto",
        threads: int = 0,
    ) -> Solution:
        """Policy iteration (Howard) from the policy greedy for the immediate reward, as
        pymdptoolbox starts; stops when the policy is stable (the GIL released).

        Args:
            epsilon: accuracy of the iterative evaluations (the final policy is
                epsilon/2-optimal); unused by exact evaluation.
            max_iter: limit on policy evaluations (reaching it raises ``RuntimeError``).
            evaluation: ``"exact"`` (dense LU of ``(I - gamma P_pi) V = R_pi``, as
                pymdptoolbox's ``eval_type="matrix"``), ``"iterative"`` or ``"auto"``
                (exact up to 512 states).
            threads: worker threads of the iterative sweeps, 0 (the default) for all cores;
                the result does not depend on it.
        """
        return Solution(
            *self._native.policy_iteration(epsilon, max_iter, evaluation, threads)
        )

    def evaluate(
        self,
        policy: ArrayLike,
        *,
        method: str = "auto",
        epsilon: float = 1e-10,
        max_iter: int = 1_000_000,
    ) -> np.ndarray:
        """The value ``V^pi`` of a policy, ``(S,)``.

        Args:
            policy: ``(S,)`` integer actions (``-1`` allowed on terminal states, where it
                is ignored — e.g. a :class:`Solution`'s policy) or an ``(S, A)`` table of
                probabilities pi(a | s).
            method: ``"exact"`` (dense LU, up to 4096 states), ``"iterative"`` (sweeps until
                ``max |V - V^pi| <= epsilon`` is guaranteed) or ``"auto"``.
            epsilon: accuracy of the iterative method.
            max_iter: sweep limit of the iterative method.

        Raises:
            ValueError: a policy of the wrong length, an action out of range or unavailable,
                a probability row not summing to 1.
            TypeError: a 1-D policy that is not integers.

        Example:
            >>> import mdptoolbox.example
            >>> P, R = mdptoolbox.example.forest(S=3)
            >>> MDP.from_arrays(P, R, 0.9).evaluate([0, 0, 0]).round(4)
            array([26.244, 29.484, 33.484])
        """
        return self._native.evaluate(policy, method, epsilon, max_iter)

    def q_values(self, V: ArrayLike) -> np.ndarray:
        """``Q = R + gamma P V``, ``(S, A)`` (NaN where an action is unavailable)."""
        return self._native.q_values(V)

    def chain(self, policy: ArrayLike) -> MarkovChain:
        """The Markov chain of a policy (as :meth:`evaluate` takes it); terminal states are
        absorbing."""
        return MarkovChain._wrap(self._native.chain(policy))

    def __repr__(self) -> str:
        return (
            f"MDP(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"gamma={self.gamma}, storage={self.storage!r})"
        )


class GridWorld:
    """A grid world map (``docs/grid-format.md``): a preset or a map of your own.

    Args:
        source: a preset name (see :func:`grid_presets`, case-insensitive) or the text of a
            map.

    Example:
        >>> from rlforge.mdp import GridWorld, MDP
        >>> g = GridWorld("frozenlake-4x4")
        >>> g.shape
        (4, 4)
        >>> sol = MDP.from_grid(g.with_gamma(0.9)).value_iteration()
        >>> print(g.render_policy(sol.policy))  # doctest: +SKIP
    """

    def __init__(self, source: str) -> None:
        if not isinstance(source, str):
            raise TypeError(
                f"a GridWorld is made from a preset name or a map's text, found {type(source).__name__}"
            )
        if "\n" in source:
            self._native = _native.NativeGrid.parse(source)
        else:
            self._native = _native.NativeGrid.preset(source)

    @classmethod
    def from_file(cls, path: str) -> "GridWorld":
        """A map read from a file."""
        return cls._wrap(_native.NativeGrid.from_file(path))

    @classmethod
    def _wrap(cls, native: Any) -> "GridWorld":
        g = cls.__new__(cls)
        g._native = native
        return g

    @property
    def name(self) -> str:
        """The map's name."""
        return str(self._native.name)

    @property
    def shape(self) -> Tuple[int, int]:
        """``(rows, cols)``."""
        return tuple(self._native.shape)  # type: ignore[return-value]

    @property
    def n_states(self) -> int:
        """The number of states (non-wall cells, row by row)."""
        return int(self._native.n_states)

    @property
    def gamma(self) -> float:
        """The map's discount."""
        return float(self._native.gamma)

    @property
    def step_reward(self) -> float:
        """The reward of every step."""
        return float(self._native.step_reward)

    @property
    def slip(self) -> str:
        """The slip model: ``"none"``, ``"perpendicular"``, ``"random"`` or ``"other"``."""
        return str(self._native.slip)

    @property
    def action_labels(self) -> List[str]:
        """Action names in action order."""
        return self._native.action_labels

    @property
    def start_states(self) -> List[int]:
        """The start states."""
        return self._native.start_states

    def with_gamma(self, gamma: float) -> "GridWorld":
        """The same map with another discount."""
        return GridWorld._wrap(self._native.with_gamma(gamma))

    def with_step_reward(self, step_reward: float) -> "GridWorld":
        """The same map with another step reward."""
        return GridWorld._wrap(self._native.with_step_reward(step_reward))

    def with_slip(self, kind: str, intended: Optional[float] = None) -> "GridWorld":
        """The same map with another slip model (``"none"``, or ``"perpendicular"``,
        ``"random"``, ``"other"`` with ``intended``, the probability of moving as
        intended)."""
        return GridWorld._wrap(self._native.with_slip(kind, intended))

    def state_at(self, row: int, col: int) -> Optional[int]:
        """The state of a cell (``None`` for a wall or outside the map)."""
        return self._native.state_at(row, col)

    def coords(self, state: int) -> Optional[Tuple[int, int]]:
        """The ``(row, col)`` of a state (``None`` out of range)."""
        return self._native.coords(state)

    def to_text(self) -> str:
        """The map as text."""
        return str(self._native.to_text())

    def to_mdp(self) -> MDP:
        """The exact model (same as :meth:`MDP.from_grid`)."""
        return MDP.from_grid(self)

    def render_values(self, V: ArrayLike, decimals: int = 2) -> str:
        """Values drawn on the map, as text."""
        return str(self._native.render_values(V, decimals))

    def render_policy(self, policy: Sequence[int]) -> str:
        """A policy (``(S,)`` actions, ``-1`` for none) drawn as arrows on the map."""
        return str(self._native.render_policy([int(a) for a in policy]))

    def __repr__(self) -> str:
        return f"GridWorld({self.name!r}, shape={self.shape})"


def grid_presets() -> List[str]:
    """The names of the built-in grid worlds."""
    return list(_native.NativeGrid.presets())


class POMDP:
    """A POMDP with exact Bayesian belief updates,
    ``b'(s') = O(o | s', a) sum_s P(s' | s, a) b(s) / Pr(o | b, a)``.

    Build the Tiger problem with :meth:`tiger`.

    Example:
        >>> from rlforge.mdp import POMDP
        >>> t = POMDP.tiger()
        >>> t.belief_update([0.5, 0.5], "listen", "hear-left")
        array([0.85, 0.15])
    """

    def __init__(self, _native_pomdp: Any) -> None:
        if not isinstance(_native_pomdp, _native.NativePomdp):
            raise TypeError("build a POMDP with POMDP.tiger()")
        self._native = _native_pomdp

    @classmethod
    def tiger(cls) -> "POMDP":
        """The Tiger problem (Kaelbling, Littman & Cassandra 1998): states ``tiger-left``,
        ``tiger-right``; actions ``listen`` (reward -1, hears the right side with
        probability 0.85), ``open-left``, ``open-right`` (+10 or -100, then the tiger is
        placed again at random); observations ``hear-left``, ``hear-right``; gamma 0.95."""
        return cls(_native.NativePomdp.tiger())

    @property
    def mdp(self) -> MDP:
        """The underlying MDP (states, actions, transitions, rewards)."""
        return MDP(self._native.mdp())

    @property
    def observation_labels(self) -> List[str]:
        """Observation names."""
        return self._native.observation_labels

    @property
    def O(self) -> np.ndarray:  # noqa: E743 (the usual name of the observation model)
        """The observation model ``O[a, s', o] = Pr(o | s', a)``, ``(A, S, O)``."""
        return self._native.observation_table()

    def initial_belief(self) -> np.ndarray:
        """The initial belief (the start distribution)."""
        return self._native.initial_belief()

    def belief_update(self, belief: ArrayLike, action: Union[int, str], obs: Union[int, str]) -> np.ndarray:
        """The belief after taking ``action`` and observing ``obs`` (indices or names).

        Raises:
            ValueError: the belief is not a distribution over the states, the action or
                observation is out of range, or the observation has probability 0.
        """
        return self._native.belief_update(belief, action, obs)

    def observation_distribution(self, belief: ArrayLike, action: Union[int, str]) -> np.ndarray:
        """``Pr(o | b, a)`` for every observation."""
        return self._native.observation_distribution(belief, action)

    def expected_reward(self, belief: ArrayLike, action: Union[int, str]) -> float:
        """``sum_s b(s) R(s, a)``."""
        return float(self._native.expected_reward(belief, action))

    def __repr__(self) -> str:
        m = self.mdp
        return f"POMDP(n_states={m.n_states}, n_actions={m.n_actions}, n_observations={len(self.observation_labels)})"
