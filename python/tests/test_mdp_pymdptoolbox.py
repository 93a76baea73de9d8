"""rlforge.mdp against pymdptoolbox itself, on its own example models.

Ground truth:
* V* is pymdptoolbox's PolicyIteration with matrix evaluation (a linear solve per policy),
  whose final V is exact up to round-off;
* value iteration is compared two ways: (1) rlforge's default rule (sup-norm, Puterman
  Thm 6.3.1) with a tiny epsilon, whose V is within epsilon/2 of V*, against pymdptoolbox's
  V* to 1e-9, and its policy against pymdptoolbox's VI and PI policies; (2) pymdptoolbox's
  own iteration semantics with ``stopping="span"``: the same number of sweeps as
  pymdptoolbox's ``ValueIteration`` and the same V up to the constant that rlforge adds
  (the midpoint of MacQueen's bounds), so ``V_rlforge - V_pymdptoolbox`` is constant;
* policy evaluation against ``PolicyIteration._evalPolicyMatrix`` (a linear solve).
"""

from __future__ import annotations

import numpy as np
import pytest

mdptoolbox = pytest.importorskip("mdptoolbox")
import mdptoolbox.example  # noqa: E402
import mdptoolbox.mdp  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from rlforge.mdp import MDP  # noqa: E402

TOL = 1e-9


def forest(S: int, r1: float, r2: float, p: float, is_sparse: bool = False):
    return mdptoolbox.example.forest(S=S, r1=r1, r2=r2, p=p, is_sparse=is_sparse)


def rand(S: int, A: int, seed: int, is_sparse: bool = False):
    # pymdptoolbox's generator draws from numpy's global state.
    np.random.seed(seed)
    return mdptoolbox.example.rand(S, A, is_sparse=is_sparse)


# (name, P, R, gamma): forest with a few sizes and parameters, rand dense and sparse.
MODELS = [
    ("forest-3", *forest(3, 4, 2, 0.1), 0.9),
    ("forest-10", *forest(10, 4, 2, 0.1), 0.95),
    ("forest-50-sparse", *forest(50, 10, 5, 0.05, is_sparse=True), 0.9),
    ("forest-30-p0.3", *forest(30, 20, 1, 0.3), 0.99),
    ("rand-20x3", *rand(20, 3, seed=1), 0.9),
    ("rand-40x4", *rand(40, 4, seed=2), 0.95),
    ("rand-30x4-sparse", *rand(30, 4, seed=3, is_sparse=True), 0.9),
    ("rand-60x2-sparse", *rand(60, 2, seed=4, is_sparse=True), 0.8),
]
IDS = [m[0] for m in MODELS]


def exact_pi(P, R, gamma):
    pi = mdptoolbox.mdp.PolicyIteration(P, R, gamma, eval_type="matrix")
    pi.run()
    return pi


@pytest.fixture(params=MODELS, ids=IDS)
def model(request):
    return request.param[1:]


def test_value_iteration_converges_to_pymdptoolbox_optimum(model):
    P, R, gamma = model
    pi = exact_pi(P, R, gamma)
    vi = mdptoolbox.mdp.ValueIteration(P, R, gamma, epsilon=1e-12, max_iter=10**6)
    vi.run()
    sol = MDP.from_arrays(P, R, gamma).value_iteration(epsilon=1e-11)
    np.testing.assert_allclose(sol.V, np.array(pi.V), rtol=0, atol=TOL)
    np.testing.assert_array_equal(sol.policy, np.array(pi.policy))
    np.testing.assert_array_equal(sol.policy, np.array(vi.policy))
    assert sol.method == "value iteration"
    assert sol.iterations > 1 and sol.residual < 1e-10


@pytest.mark.parametrize("epsilon", [0.01, 1e-4])
def test_value_iteration_span_rule_matches_pymdptoolbox_iterations(model, epsilon):
    P, R, gamma = model
    vi = mdptoolbox.mdp.ValueIteration(P, R, gamma, epsilon=epsilon)
    vi.run()
    sol = MDP.from_arrays(P, R, gamma).value_iteration(epsilon=epsilon, stopping="span")
    if vi.iter == vi.max_iter:
        # pymdptoolbox also stops at the bound its constructor computes (_boundIter) when
        # that comes first; rlforge has no such rule and sweeps on to the span test.
        assert sol.iterations >= vi.iter
        return
    assert sol.iterations == vi.iter
    shift = sol.V - np.array(vi.V)
    # The same iterate up to one constant (rlforge centres it between MacQueen's bounds).
    assert np.ptp(shift) < TOL
    # That constant makes rlforge's V epsilon/2-accurate.
    v_star = np.array(exact_pi(P, R, gamma).V)
    assert np.abs(sol.V - v_star).max() < epsilon / 2


def test_policy_iteration_matches_pymdptoolbox(model):
    P, R, gamma = model
    pi = exact_pi(P, R, gamma)
    for evaluation in ("exact", "auto"):
        sol = MDP.from_arrays(P, R, gamma).policy_iteration(evaluation=evaluation)
        np.testing.assert_allclose(sol.V, np.array(pi.V), rtol=0, atol=TOL)
        np.testing.assert_array_equal(sol.policy, np.array(pi.policy))
        # Both start from the policy greedy for R and count evaluations.
        assert sol.iterations == pi.iter
    it = MDP.from_arrays(P, R, gamma).policy_iteration(evaluation="iterative", epsilon=1e-11)
    np.testing.assert_allclose(it.V, np.array(pi.V), rtol=0, atol=TOL)
    np.testing.assert_array_equal(it.policy, np.array(pi.policy))


def test_policy_evaluation_matches_pymdptoolbox_linear_solve(model):
    P, R, gamma = model
    A = len(P)
    S = P[0].shape[0]
    rng = np.random.default_rng(S * 100 + A)
    m = MDP.from_arrays(P, R, gamma)
    for _ in range(3):
        policy = rng.integers(0, A, size=S)
        ref = mdptoolbox.mdp.PolicyIteration(P, R, gamma, policy0=policy)
        ref._evalPolicyMatrix()
        expected = np.asarray(ref.V).ravel()
        for method in ("exact", "iterative"):
            v = m.evaluate(policy, method=method)
            np.testing.assert_allclose(v, expected, rtol=0, atol=TOL)
        # The same policy as a one-hot probability table.
        table = np.eye(A)[policy]
        np.testing.assert_allclose(m.evaluate(table), expected, rtol=0, atol=TOL)


def test_q_values_are_pymdptoolbox_bellman_operator(model):
    P, R, gamma = model
    m = MDP.from_arrays(P, R, gamma)
    V = np.linspace(-1.0, 2.0, m.n_states)
    ref = mdptoolbox.mdp.ValueIteration(P, R, gamma)
    policy, v_next = ref._bellmanOperator(V)
    Q = m.q_values(V)
    np.testing.assert_allclose(Q.max(axis=1), v_next, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(Q.argmax(axis=1), policy)
    # Expected rewards: pymdptoolbox's R(s, a) after _computeReward.
    np.testing.assert_allclose(m.R, np.column_stack(ref.R), rtol=0, atol=1e-12)


def test_every_reward_layout_means_what_pymdptoolbox_means():
    P, _ = rand(12, 3, seed=7)
    rng = np.random.default_rng(7)
    r1 = rng.normal(size=12)  # (S,)
    r2 = rng.normal(size=(12, 3))  # (S, A)
    r3 = rng.normal(size=(3, 12, 12))  # (A, S, S)
    P_sparse = [sp.csr_matrix(P[a]) for a in range(3)]
    for R in (r1, r2, r3, [sp.csr_matrix(r3[a]) for a in range(3)], list(r3)):
        ref = mdptoolbox.mdp.ValueIteration(P, R, 0.9)
        expected = np.column_stack(ref.R)
        for p in (P, P_sparse, list(P)):
            m = MDP.from_arrays(p, R, 0.9)
            np.testing.assert_allclose(m.R, expected, rtol=0, atol=1e-12)
            pi = exact_pi(P, R, 0.9)
            np.testing.assert_allclose(
                m.policy_iteration().V, np.array(pi.V), rtol=0, atol=TOL
            )


def test_sparse_formats_and_index_dtypes_build_the_same_model():
    P, R = rand(25, 3, seed=11, is_sparse=True)
    base = MDP.from_arrays(P, R, 0.9).policy_iteration()
    variants = [
        [m.tocsc() for m in P],
        [m.tocoo() for m in P],
        [sp.csr_array(m) for m in P],
        [m.toarray() for m in P],
        np.stack([m.toarray() for m in P]),
    ]
    wide = [m.copy() for m in P]
    for m in wide:
        m.indptr = m.indptr.astype(np.int64)
        m.indices = m.indices.astype(np.int64)
    variants.append(wide)
    # An unsorted row with a duplicated column (scipy adds duplicates up).
    dup = [sp.csr_matrix(m) for m in P]
    d0 = dup[0]
    lo, hi = d0.indptr[0], d0.indptr[1]
    cols, vals = d0.indices[lo:hi].copy(), d0.data[lo:hi].copy()
    new_cols = np.concatenate([cols[::-1], cols[:1]])
    new_vals = np.concatenate([vals[::-1], [0.0]])
    new_vals[-1] = new_vals[len(cols) - 1] / 2
    new_vals[len(cols) - 1] /= 2
    indptr = d0.indptr.copy()
    indptr[1:] += 1
    dup[0] = sp.csr_matrix(
        (
            np.concatenate([new_vals, d0.data[hi:]]),
            np.concatenate([new_cols, d0.indices[hi:]]),
            indptr,
        ),
        shape=d0.shape,
    )
    assert not dup[0].has_canonical_format
    variants.append(dup)
    for v in variants:
        sol = MDP.from_arrays(v, R, 0.9).policy_iteration()
        np.testing.assert_allclose(sol.V, base.V, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(sol.policy, base.policy)


def test_storage_choice_does_not_change_the_solution():
    P, R = rand(30, 3, seed=5)
    sols = {
        s: MDP.from_arrays(P, R, 0.9, storage=s).value_iteration(epsilon=1e-10)
        for s in ("dense", "sparse", "auto")
    }
    assert MDP.from_arrays(P, R, 0.9, storage="dense").storage == "dense"
    assert MDP.from_arrays(P, R, 0.9, storage="sparse").storage == "sparse"
    for s in ("sparse", "auto"):
        np.testing.assert_allclose(sols[s].V, sols["dense"].V, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(sols[s].policy, sols["dense"].policy)


def test_to_arrays_round_trips_through_pymdptoolbox():
    P, R = forest(8, 4, 2, 0.1)
    m = MDP.from_arrays(P, R, 0.9)
    P2, R2 = m.to_arrays()
    np.testing.assert_array_equal(P2, P)
    np.testing.assert_allclose(R2, R, rtol=0, atol=0)


def test_threads_do_not_change_results():
    P, R = rand(50, 3, seed=9)
    m = MDP.from_arrays(P, R, 0.95)
    one = m.value_iteration(epsilon=1e-9, threads=1)
    two = m.value_iteration(epsilon=1e-9, threads=2)
    default = m.value_iteration(epsilon=1e-9)  # all cores
    for sol in (two, default):
        np.testing.assert_array_equal(one.V, sol.V)
        np.testing.assert_array_equal(one.Q, sol.Q)
        assert one.iterations == sol.iterations


def test_from_arrays_builds_the_same_model_on_any_number_of_threads():
    # 5000 states span several of the import's fixed chunks: one scipy CSR matrix per
    # action with 4 unsorted successors a row, R of shape (S, A).
    S, A, K = 5000, 3, 4
    rng = np.random.default_rng(4)
    indptr = np.arange(0, S * K + 1, K, dtype=np.int32)
    P = []
    for _ in range(A):
        w = rng.random((S, K)) + 1e-3
        w /= w.sum(axis=1, keepdims=True)
        cols = rng.integers(0, S, size=(S, K), dtype=np.int32)
        P.append(sp.csr_matrix((w.ravel(), cols.ravel(), indptr), shape=(S, S)))
    R = rng.standard_normal((S, A))
    models = [MDP.from_arrays(P, R, 0.9, threads=t) for t in (1, 2, 3, 0)]
    sols = [m.value_iteration(epsilon=1e-6, threads=1) for m in models]
    for m, sol in zip(models[1:], sols[1:]):
        np.testing.assert_array_equal(m.R, models[0].R)
        np.testing.assert_array_equal(sol.V, sols[0].V)
        np.testing.assert_array_equal(sol.Q, sols[0].Q)
    # A bad row is reported the same way (the first in row order) on any number of threads.
    bad = [p.tocsr(copy=True) for p in P]
    bad[1].data[bad[1].indptr[4000]] += 0.5
    bad[0].data[bad[0].indptr[3000]] += 0.25
    msgs = set()
    for t in (1, 2, 3):
        with pytest.raises(ValueError) as e:
            MDP.from_arrays(bad, R, 0.9, threads=t)
        msgs.add(str(e.value))
    assert len(msgs) == 1 and "state 3000, action 0" in msgs.pop()
