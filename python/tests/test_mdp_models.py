"""rlforge.mdp's other model sources and tools against ground truth: Gymnasium's FrozenLake
table (a Bellman fixed point computed from the table itself), grid presets, Markov chains
(numpy eigenvectors and matrix powers) and the Tiger POMDP (the belief-update formula by
hand)."""

from __future__ import annotations

import doctest

import gymnasium
import numpy as np
import pytest

import rlforge
from rlforge.mdp import MDP, POMDP, GridWorld, MarkovChain, grid_presets

TOL = 1e-9


def table_optimum(P, gamma, n_iter=20000):
    """V* of a Gymnasium table by value iteration on the table itself (numpy), with
    Gymnasium's meaning of ``terminated``: no bootstrap after it."""
    S = len(P)
    A = max(len(P[s]) for s in P)
    V = np.zeros(S)
    for _ in range(n_iter):
        Q = np.full((S, A), -np.inf)
        for s in P:
            for a in P[s]:
                Q[s, a] = sum(p * (r + (0.0 if d else gamma * V[n])) for p, n, r, d in P[s][a])
        new = Q.max(axis=1)
        if np.abs(new - V).max() < 1e-14:
            return new, Q
        V = new
    raise AssertionError("reference value iteration did not converge")


@pytest.mark.parametrize(
    "kwargs", [{}, {"is_slippery": False}, {"map_name": "8x8"}], ids=["4x4", "4x4-det", "8x8"]
)
def test_frozenlake_table_import_has_gymnasium_values(kwargs):
    env = gymnasium.make("FrozenLake-v1", **kwargs)
    u = env.unwrapped
    gamma = 0.95
    m = MDP.from_gymnasium(u.P, gamma, u.initial_state_distrib)
    S = len(u.P)
    assert (m.n_states, m.n_actions) == (S, 4)
    assert m.terminal_copies == []
    desc = u.desc.ravel()
    np.testing.assert_array_equal(m.terminal, np.isin(desc, [b"H", b"G"]))
    np.testing.assert_array_equal(m.start, u.initial_state_distrib)
    v_ref, q_ref = table_optimum(u.P, gamma)
    sol = m.value_iteration(epsilon=1e-12)
    np.testing.assert_allclose(sol.V, v_ref, rtol=0, atol=TOL)
    live = ~m.terminal
    np.testing.assert_allclose(sol.Q[live], q_ref[live], rtol=0, atol=TOL)
    assert np.isnan(sol.Q[~live]).all() and (sol.policy[~live] == -1).all()
    # Expected immediate rewards straight from the table.
    for s in range(S):
        if live[s]:
            for a in range(4):
                assert m.R[s, a] == pytest.approx(sum(p * r for p, _, r, _ in u.P[s][a]), abs=1e-15)


def test_frozenlake_preset_is_gymnasium_frozenlake():
    env = gymnasium.make("FrozenLake-v1")
    u = env.unwrapped
    from_table = MDP.from_gymnasium(u.P, 0.9, u.initial_state_distrib).value_iteration(epsilon=1e-12)
    preset = MDP.from_grid(GridWorld("FrozenLake-v1").with_gamma(0.9)).value_iteration(epsilon=1e-12)
    np.testing.assert_allclose(preset.V, from_table.V, rtol=0, atol=TOL)
    np.testing.assert_array_equal(preset.policy, from_table.policy)


def test_taxi_table_splits_states_entered_both_ways():
    u = gymnasium.make("Taxi-v4").unwrapped
    m = MDP.from_gymnasium(u.P, 0.9, u.initial_state_distrib)
    assert m.n_states == 500 + len(m.terminal_copies) and len(m.terminal_copies) == 4
    v_ref, _ = table_optimum(u.P, 0.9)
    sol = m.policy_iteration()
    np.testing.assert_allclose(sol.V[:500], v_ref, rtol=0, atol=1e-8)


def test_grid_presets_build_and_render():
    names = grid_presets()
    assert "russell-norvig-4x3" in names and len(names) >= 8
    for name in names:
        g = GridWorld(name)
        m = MDP.from_grid(g)
        assert m.n_states == g.n_states and m.grid is g
        sol = m.value_iteration()
        text = g.render_policy(sol.policy)
        assert text.count("\n") >= g.shape[0] - 1
        assert len(g.render_values(sol.V)) > 0


def test_russell_norvig_values_are_the_textbook_values():
    # AIMA 3rd ed., Fig. 17.3: utilities of the 4x3 world with step reward -0.04, gamma 1.
    g = GridWorld("russell-norvig-4x3")
    sol = MDP.from_grid(g).value_iteration(epsilon=1e-10)
    v = {(r, c): sol.V[g.state_at(r, c)] for r in range(3) for c in range(4) if g.state_at(r, c) is not None}
    assert v[(2, 0)] == pytest.approx(0.705, abs=5e-4)
    assert v[(0, 2)] == pytest.approx(0.918, abs=5e-4)
    assert v[(0, 0)] == pytest.approx(0.812, abs=5e-4)


def test_grid_map_text_and_modifiers():
    g = GridWorld("frozenlake-4x4")
    again = GridWorld(g.to_text())
    assert again.n_states == g.n_states and again.shape == g.shape
    slippery = g.with_slip("perpendicular", 1 / 3).with_gamma(0.9)
    ref = GridWorld("frozenlake-4x4-slippery").with_gamma(0.9)
    np.testing.assert_allclose(
        MDP.from_grid(slippery).value_iteration(epsilon=1e-12).V,
        MDP.from_grid(ref).value_iteration(epsilon=1e-12).V,
        rtol=0,
        atol=TOL,
    )
    assert g.coords(g.state_at(3, 2)) == (3, 2)


def random_chain(n, seed):
    rng = np.random.default_rng(seed)
    P = rng.random((n, n)) * (rng.random((n, n)) < 0.5) + np.eye(n, k=1) + np.eye(n, k=-(n - 1))
    return P / P.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("n,seed", [(2, 0), (7, 1), (40, 2)])
def test_stationary_distribution_is_numpy_eigenvector(n, seed):
    P = random_chain(n, seed)
    w, vecs = np.linalg.eig(P.T)
    k = np.argmin(np.abs(w - 1.0))
    pi = np.real(vecs[:, k])
    pi /= pi.sum()
    c = MarkovChain(P)
    np.testing.assert_allclose(c.stationary(), pi, rtol=0, atol=TOL)
    np.testing.assert_allclose(c.P, P, rtol=0, atol=0)


def test_propagate_is_the_matrix_power():
    P = random_chain(9, 3)
    mu0 = np.zeros(9)
    mu0[4] = 1.0
    c = MarkovChain(P)
    for n in (0, 1, 5, 50):
        np.testing.assert_allclose(c.propagate(mu0, n), mu0 @ np.linalg.matrix_power(P, n), rtol=0, atol=1e-12)
    gamma = 0.9
    d = (1 - gamma) * mu0 @ np.linalg.inv(np.eye(9) - gamma * P)
    np.testing.assert_allclose(c.discounted_visitation(mu0, gamma), d, rtol=0, atol=1e-12)


def test_policy_chain_is_the_policy_rows_of_p():
    import mdptoolbox.example

    P, R = mdptoolbox.example.forest(S=6, p=0.2)
    m = MDP.from_arrays(P, R, 0.9)
    policy = np.array([0, 1, 1, 0, 1, 0])
    c = m.chain(policy)
    np.testing.assert_allclose(c.P, P[policy, np.arange(6)], rtol=0, atol=0)
    # From 0 the policy waits (to 1, or back to 0 w.p. 0.2); 1 cuts back to 0.
    assert c.closed_classes() == [[0, 1]]


def test_stationary_needs_one_closed_class():
    c = MarkovChain(np.eye(3))
    with pytest.raises(ValueError, match="closed classes"):
        c.stationary()
    assert c.closed_classes() == [[0], [1], [2]]


def tiger_by_hand(b, action, obs):
    """KLC 1998: b'(s') = O(o|s',a) sum_s P(s'|s,a) b(s) / Pr(o|b,a), Tiger's numbers."""
    b = np.asarray(b, dtype=float)
    if action == 0:  # listen: the state stays; the tiger's side is heard w.p. 0.85
        pred = b
        O = np.array([0.85, 0.15]) if obs == 0 else np.array([0.15, 0.85])
    else:  # opening a door resets the tiger uniformly; the observation says nothing
        pred = np.array([0.5, 0.5])
        O = np.array([0.5, 0.5])
    post = O * pred
    return post / post.sum()


@pytest.mark.parametrize("b0", [0.5, 0.1, 0.97, 0.0])
@pytest.mark.parametrize("action", [0, 1, 2])
@pytest.mark.parametrize("obs", [0, 1])
def test_tiger_belief_update_is_the_formula(b0, action, obs):
    t = POMDP.tiger()
    b = [b0, 1 - b0]
    np.testing.assert_allclose(t.belief_update(b, action, obs), tiger_by_hand(b, action, obs), rtol=0, atol=1e-15)


def test_tiger_by_names_and_repeated_listening():
    t = POMDP.tiger()
    assert t.mdp.action_labels == ["listen", "open-left", "open-right"]
    assert t.observation_labels == ["hear-left", "hear-right"]
    b = t.initial_belief()
    for k in range(1, 4):
        b = t.belief_update(b, "listen", "hear-left")
        # k agreeing observations: odds 0.85^k : 0.15^k.
        assert b[0] == pytest.approx(0.85**k / (0.85**k + 0.15**k), abs=1e-15)
    assert t.observation_distribution([0.5, 0.5], "listen") == pytest.approx([0.5, 0.5])
    assert t.expected_reward([1.0, 0.0], "open-left") == -100.0
    assert t.O.shape == (3, 2, 2)


def test_docstring_examples_run():
    failures, tests = doctest.testmod(rlforge.mdp, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tests > 5
    assert failures == 0
