"""Bad input to rlforge.mdp: each case raises ValueError or TypeError whose message names the
field, the value found and what was expected — never a crash or a PanicException."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from rlforge.mdp import MDP, POMDP, GridWorld, MarkovChain


def good():
    """A valid 2-action, 3-state model in pymdptoolbox's layout."""
    P = np.array(
        [
            [[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.2, 0.0, 0.8]],
            [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.5]],
        ]
    )
    R = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, 3.0]])
    return P, R


def sparse(P):
    return [sp.csr_matrix(p) for p in P]


def model():
    P, R = good()
    return MDP.from_arrays(P, R, 0.9)


def bad_row_sum():
    P, R = good()
    P[1, 2, 2] = 0.4
    return P, R


def negative():
    P, R = good()
    P[0, 2, 0], P[0, 2, 2] = -0.2, 1.2
    return P, R


def nan_prob():
    P, R = good()
    P[1, 0, 2] = np.nan
    return P, R


def nan_reward():
    P, R = good()
    R[2, 1] = np.nan
    return P, R


def inf_reward_3d():
    P, _ = good()
    R = np.zeros((2, 3, 3))
    R[0, 1, 1] = np.inf
    return P, R


def csr_bad_index():
    P, R = good()
    mats = sparse(P)
    mats[1].indices[0] = 7
    return mats, R


def csr_negative_index():
    P, R = good()
    mats = sparse(P)
    mats[0].indices[1] = -1
    return mats, R


def csr_bad_indptr():
    P, R = good()
    mats = sparse(P)
    mats[0].indptr[1] = 5
    return mats, R


def csr_row_sum():
    P, R = good()
    mats = sparse(P)
    mats[1].data[0] = 0.7
    return mats, R


# (name, make P and R, gamma, exception, what the message must contain)
ARRAY_CASES = [
    ("row not summing to 1", bad_row_sum, 0.9, ValueError, ["P", "state 2, action 1", "sum to 0.9", "expected 1"]),
    ("negative probability", negative, 0.9, ValueError, ["P", "s'=0 | s=2, a=0", "-0.2", "[0, 1]"]),
    ("NaN probability", nan_prob, 0.9, ValueError, ["P", "probability is NaN", "s=0, a=1, s'=2", "finite"]),
    ("NaN reward (S, A)", nan_reward, 0.9, ValueError, ["R", "NaN", "s=2, a=1", "finite"]),
    ("inf reward (A, S, S)", inf_reward_3d, 0.9, ValueError, ["R", "inf", "s=1, a=0, s'=1", "finite"]),
    ("gamma above 1", good, 1.5, ValueError, ["gamma", "1.5", "0 <= gamma <= 1"]),
    ("gamma negative", good, -0.1, ValueError, ["gamma", "-0.1", "0 <= gamma <= 1"]),
    ("gamma NaN", good, float("nan"), ValueError, ["gamma", "NaN", "finite"]),
    ("gamma a string", good, "0.9", TypeError, ["gamma", "'0.9'", "real number"]),
    ("CSR column out of range", csr_bad_index, 0.9, ValueError, ["P[1].indices[0]", "7", "0..3"]),
    ("CSR negative column", csr_negative_index, 0.9, ValueError, ["P[0].indices[1]", "-1", "0..3"]),
    ("CSR decreasing indptr", csr_bad_indptr, 0.9, ValueError, ["P[0].indptr", "non-decreasing"]),
    ("CSR row not summing to 1", csr_row_sum, 0.9, ValueError, ["P", "state 0, action 1", "sum to 0.7"]),
]


@pytest.mark.parametrize("name,make,gamma,exc,parts", ARRAY_CASES, ids=[c[0] for c in ARRAY_CASES])
def test_bad_arrays(name, make, gamma, exc, parts):
    P, R = make()
    with pytest.raises(exc) as info:
        MDP.from_arrays(P, R, gamma)
    msg = str(info.value)
    for part in parts:
        assert part in msg, f"{name}: {part!r} not in {msg!r}"


SHAPE_CASES = [
    ("P 2-D", lambda P, R: (P[0], R), ValueError, ["P", "(3, 3)", "(A, S, S)"]),
    ("P not square", lambda P, R: (P[:, :, :2], R), ValueError, ["P", "(2, 3, 2)", "square"]),
    ("R wrong length", lambda P, R: (P, np.zeros(4)), ValueError, ["R", "(4,)", "(S,) = (3,)"]),
    ("R as (A, S)", lambda P, R: (P, R.T), ValueError, ["R", "(2, 3)", "R.T"]),
    ("R (A, S, S) wrong", lambda P, R: (P, np.zeros((2, 3, 4))), ValueError, ["R", "(2, 3, 4)", "(A, S, S) = (2, 3, 3)"]),
    ("P complex", lambda P, R: (P.astype(complex), R), TypeError, ["P", "complex128", "real numbers"]),
    ("P of strings", lambda P, R: (P.astype(str), R), TypeError, ["P", "real numbers"]),
    ("R object", lambda P, R: (P, np.array([None, 1, 2], dtype=object)), TypeError, ["R", "object", "real numbers"]),
    ("single sparse P", lambda P, R: (sp.csr_matrix(P[0]), R), TypeError, ["P", "list of A sparse"]),
    ("sparse P matrices of different S", lambda P, R: ([sp.csr_matrix(P[0]), sp.csr_matrix(np.eye(4))], R), ValueError, ["P[1]", "(4, 4)", "(3, 3)"]),
    ("sparse R list too short", lambda P, R: (sparse(P), [sp.csr_matrix(np.zeros((3, 3)))]), ValueError, ["R", "A = 2", "1"]),
    ("empty P list", lambda P, R: ([], R), ValueError, ["P", "empty", "A >= 1"]),
    ("ragged P list", lambda P, R: ([P[0], P[0][:2]], R), ValueError, ["P", "different shapes"]),
]


@pytest.mark.parametrize("name,mutate,exc,parts", SHAPE_CASES, ids=[c[0] for c in SHAPE_CASES])
def test_bad_shapes_and_dtypes(name, mutate, exc, parts):
    P, R = mutate(*good())
    with pytest.raises(exc) as info:
        MDP.from_arrays(P, R, 0.9)
    msg = str(info.value)
    for part in parts:
        assert part in msg, f"{name}: {part!r} not in {msg!r}"


POLICY_CASES = [
    ("too short", [0, 1], ValueError, ["policy", "(2,)", "(3,)"]),
    ("action out of range", [0, 2, 1], ValueError, ["policy[1]", "2", "0..2"]),
    ("negative action", [0, -1, 1], ValueError, ["policy[1]", "-1", "0..2"]),
    ("float actions", np.array([0.0, 1.0, 1.0]), TypeError, ["policy", "float64", "integer"]),
    ("table row not summing to 1", np.array([[0.5, 0.4], [1, 0], [0, 1]]), ValueError, ["policy", "0.9"]),
    ("table negative", np.array([[1.5, -0.5], [1, 0], [0, 1]]), ValueError, ["policy", "-0.5", "negative"]),
    ("table wrong shape", np.ones((3, 3)) / 3, ValueError, ["policy", "(3, 3)", "(3, 2)"]),
]


@pytest.mark.parametrize("name,policy,exc,parts", POLICY_CASES, ids=[c[0] for c in POLICY_CASES])
def test_bad_policies(name, policy, exc, parts):
    m = model()
    for call in (m.evaluate, m.chain):
        with pytest.raises(exc) as info:
            call(policy)
        msg = str(info.value)
        for part in parts:
            assert part in msg, f"{name}: {part!r} not in {msg!r}"


SOLVER_CASES = [
    ("epsilon zero", dict(epsilon=0.0), ValueError, ["epsilon", "0", "> 0"]),
    ("epsilon NaN", dict(epsilon=float("nan")), ValueError, ["epsilon", "NaN", "finite"]),
    ("max_iter zero", dict(max_iter=0), ValueError, ["max_iter", "0", "at least 1"]),
    ("max_iter negative", dict(max_iter=-3), ValueError, ["max_iter", "-3", "at least 1"]),
    ("max_iter float", dict(max_iter=2.5), TypeError, ["max_iter", "2.5", "int"]),
    ("bad stopping", dict(stopping="max"), ValueError, ["stopping", '"max"', '"sup"']),
]


@pytest.mark.parametrize("name,kwargs,exc,parts", SOLVER_CASES, ids=[c[0] for c in SOLVER_CASES])
def test_bad_solver_options(name, kwargs, exc, parts):
    with pytest.raises(exc) as info:
        model().value_iteration(**kwargs)
    msg = str(info.value)
    for part in parts:
        assert part in msg, f"{name}: {part!r} not in {msg!r}"


def test_out_of_iterations_is_a_runtime_error():
    with pytest.raises(RuntimeError, match=r"value iteration did not converge in 2 iterations"):
        model().value_iteration(epsilon=1e-12, max_iter=2)


def test_bad_policy_iteration_evaluation():
    with pytest.raises(ValueError, match=r'evaluation = "lu" is invalid \(expected "auto", "exact" or "iterative"\)'):
        model().policy_iteration(evaluation="lu")


CHAIN_CASES = [
    ("not square", np.ones((2, 3)) / 3, ValueError, ["P", "(2, 3)", "square"]),
    ("row sum", np.array([[0.5, 0.4], [0.5, 0.5]]), ValueError, ["row 0", "0.9", "expected 1"]),
    ("negative", np.array([[1.5, -0.5], [0.5, 0.5]]), ValueError, ["P[0, 1]", "-0.5", "negative"]),
    ("NaN", np.array([[np.nan, 1.0], [0.5, 0.5]]), ValueError, ["P[0, 0]", "NaN", "finite"]),
    ("complex", np.eye(2, dtype=complex), TypeError, ["P", "complex128"]),
]


@pytest.mark.parametrize("name,P,exc,parts", CHAIN_CASES, ids=[c[0] for c in CHAIN_CASES])
def test_bad_chains(name, P, exc, parts):
    with pytest.raises(exc) as info:
        MarkovChain(P)
    msg = str(info.value)
    for part in parts:
        assert part in msg, f"{name}: {part!r} not in {msg!r}"


def test_bad_chain_distributions():
    c = MarkovChain(np.array([[0.9, 0.1], [0.5, 0.5]]))
    with pytest.raises(ValueError, match=r"mu0 has shape \(3,\), expected \(2,\)"):
        c.propagate([1, 0, 0], 2)
    with pytest.raises(ValueError, match=r"mu0: distribution at all entries: sums to 0.5"):
        c.propagate([0.5, 0.0], 2)
    with pytest.raises(ValueError, match=r"gamma = 1 is invalid"):
        c.discounted_visitation([1, 0], 1.0)


def test_bad_beliefs():
    t = POMDP.tiger()
    with pytest.raises(ValueError, match=r"belief has shape \(3,\), expected \(2,\)"):
        t.belief_update([0.2, 0.3, 0.5], 0, 0)
    with pytest.raises(ValueError, match=r"belief .* sums to 0.9"):
        t.belief_update([0.5, 0.4], 0, 0)
    with pytest.raises(ValueError, match=r"action = 3 is out of range \(expected 0..3\)"):
        t.belief_update([0.5, 0.5], 3, 0)
    with pytest.raises(ValueError, match=r'observation = "roar" is not one of \["hear-left", "hear-right"\]'):
        t.belief_update([0.5, 0.5], "listen", "roar")
    with pytest.raises(TypeError, match=r"action must be an int or a name"):
        t.belief_update([0.5, 0.5], 1.5, 0)
    # Listening with the tiger surely left cannot hear it right... with probability 0.15 it can;
    # an impossible observation needs O = 0, which Tiger never has: this one is fine.
    assert t.belief_update([1.0, 0.0], "listen", "hear-right")[0] == 1.0


def test_bad_grids():
    with pytest.raises(ValueError, match=r"grid preset = \"nowhere\" is invalid \(expected one of"):
        GridWorld("nowhere")
    with pytest.raises(ValueError, match=r"<input>:\d+:\d+"):
        GridWorld("gamma = 0.9\n---\nS.Z\n")
    with pytest.raises(TypeError, match=r"preset name or a map's text, found int"):
        GridWorld(3)  # type: ignore[arg-type]
    g = GridWorld("frozenlake-4x4")
    with pytest.raises(ValueError, match=r"slip \"perpendicular\" needs intended"):
        g.with_slip("perpendicular")
    with pytest.raises(ValueError, match=r"gamma = 2 is out of range"):
        g.with_gamma(2.0)
    with pytest.raises(ValueError, match=r"V has shape \(3,\), expected \(16,\)"):
        g.render_values(np.zeros(3))


def test_bad_gymnasium_tables():
    good_table = {0: {0: [(1.0, 1, 0.0, False)]}, 1: {0: [(1.0, 1, 1.0, True)]}}
    MDP.from_gymnasium(good_table, 0.9)
    with pytest.raises(ValueError, match=r"P\[0\]\[0\]\[0\]: next_state = -1 is out of range"):
        MDP.from_gymnasium({0: {0: [(1.0, -1, 0.0, False)]}}, 0.9)
    with pytest.raises(ValueError, match=r"next_state: state 5 is out of range \(expected 0..2\)"):
        MDP.from_gymnasium({0: {0: [(1.0, 5, 0.0, False)]}, 1: {0: [(1.0, 1, 0.0, False)]}}, 0.9)
    with pytest.raises(TypeError, match=r"P\[0\]\[0\]\[0\] = \(1.0, 1\) is not \(prob, next_state, reward, terminated\)"):
        MDP.from_gymnasium({0: {0: [(1.0, 1)]}, 1: {0: [(1.0, 1, 0.0, True)]}}, 0.9)
    with pytest.raises(ValueError, match=r"P is a dict of 2 items without the key 0"):
        MDP.from_gymnasium({1: {0: []}, 2: {0: []}}, 0.9)
    with pytest.raises(ValueError, match=r"sum to 0.5"):
        MDP.from_gymnasium({0: {0: [(0.5, 1, 0.0, False)]}, 1: {0: [(1.0, 1, 0.0, True)]}}, 0.9)
    with pytest.raises(ValueError, match=r"initial_state_distrib has shape \(3,\), expected \(2,\)"):
        MDP.from_gymnasium(good_table, 0.9, [1.0, 0.0, 0.0])


def test_bad_q_values_and_constructor():
    m = model()
    with pytest.raises(ValueError, match=r"V has shape \(2,\), expected \(3,\)"):
        m.q_values([0.0, 1.0])
    with pytest.raises(TypeError, match=r"MDP.from_arrays"):
        MDP(None)
    with pytest.raises(ValueError, match=r'storage = "csr" is invalid \(expected "auto", "dense" or "sparse"\)'):
        MDP.from_arrays(*good(), 0.9, storage="csr")


def test_no_panic_on_degenerate_inputs():
    # Zero states, zero actions, a 0-d array: errors, not crashes.
    for P, R in [
        (np.zeros((1, 0, 0)), np.zeros(0)),
        (np.zeros((0, 3, 3)), np.zeros(3)),
        (np.float64(1.0), np.zeros(1)),
    ]:
        with pytest.raises((ValueError, TypeError)) as info:
            MDP.from_arrays(P, R, 0.9)
        assert "P" in str(info.value)
