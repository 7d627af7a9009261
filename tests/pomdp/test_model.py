"""TabularPOMDP: layouts, accessors, beliefs, and one test per kind of malformed input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import tiger_model

from samdp.pomdp import TabularPOMDP


def tiger(**kw) -> TabularPOMDP:
    return tiger_model.tiger(named=True, **kw)


def test_attributes_and_accessors():
    p = tiger()
    assert (p.n_states, p.n_actions, p.n_observations, p.gamma) == (2, 3, 2, 0.95)
    assert p.names.actions == ("listen", "open-left", "open-right")
    assert not p.is_sparse
    assert sp.isspmatrix_csr(p.T(0)) and p.T(0).shape == (2, 2)
    np.testing.assert_array_equal(p.T(0).toarray(), np.eye(2))
    assert isinstance(p.Z(0), np.ndarray) and p.Z(0).shape == (2, 2)
    np.testing.assert_array_equal(p.Z(0), [[0.85, 0.15], [0.15, 0.85]])
    assert p.R.shape == (2, 3) and p.R is p.rewards
    assert p.T(1) is p.T(1)  # cached
    assert p.transition_matrix.shape == (6, 2)
    with pytest.raises(ValueError):
        p.R[0, 0] = 3.0  # read-only
    with pytest.raises(ValueError):
        p.Z(0)[0, 0] = 3.0


def test_sparse_and_dense_layouts_agree():
    rng = np.random.default_rng(0)
    S, A, O = 5, 3, 4
    T = rng.dirichlet(np.ones(S), size=(S, A))
    Z = rng.dirichlet(np.ones(O), size=(S, A))
    R = rng.standard_normal((S, A))
    b0 = rng.dirichlet(np.ones(S))
    d = TabularPOMDP(T, Z, R, 0.9, b0)
    s = TabularPOMDP(sp.csr_matrix(T.reshape(S * A, S)), sp.csr_matrix(Z.reshape(S * A, O)),
                     R, 0.9, b0)
    assert s.is_sparse and not d.is_sparse
    assert s.allclose(d, atol=1e-15)
    for a in range(A):
        np.testing.assert_allclose(s.T(a).toarray(), T[:, a, :], rtol=0, atol=0)
        np.testing.assert_allclose(s.Z(a), Z[:, a, :], rtol=0, atol=0)
    np.testing.assert_array_equal(s.transitions_dense(), T)


def test_rewards_per_transition_reduce_to_expectation():
    rng = np.random.default_rng(1)
    S, A = 4, 2
    T = rng.dirichlet(np.ones(S), size=(S, A))
    R3 = rng.standard_normal((S, A, S))
    p = TabularPOMDP(T, np.ones((S, A, 1)), R3, 0.9, np.full(S, 0.25))
    expected = np.array([[sum(T[s, a, t] * R3[s, a, t] for t in range(S)) for a in range(A)]
                         for s in range(S)])
    np.testing.assert_allclose(p.R, expected, rtol=0, atol=1e-14)
    q = TabularPOMDP(sp.csr_matrix(T.reshape(S * A, S)), np.ones((S, A, 1)), R3, 0.9,
                     np.full(S, 0.25))
    np.testing.assert_allclose(q.R, expected, rtol=0, atol=1e-14)


def test_belief_update_by_hand():
    p = tiger()
    b = p.update_belief(p.initial_belief, 0, 0)  # listen, hear left
    np.testing.assert_allclose(b, [0.85, 0.15])
    b2 = p.update_belief(b, 0, 0)  # 0.85^2 / (0.85^2 + 0.15^2)
    np.testing.assert_allclose(b2[0], 0.7225 / (0.7225 + 0.0225))
    np.testing.assert_allclose(p.observation_probabilities(b, 0), [0.85 * 0.85 + 0.15 * 0.15,
                                                                   0.85 * 0.15 + 0.15 * 0.85])
    det = TabularPOMDP(np.ones((1, 1, 1)), np.array([[[1.0, 0.0]]]), np.zeros((1, 1)), 0.9, [1.0])
    with pytest.raises(ValueError, match="probability 0"):
        det.update_belief([1.0], 0, 1)


def test_gamma_one_is_allowed_but_not_more():
    assert tiger(gamma=1.0).gamma == 1.0
    for g in (1.0001, -0.1, float("nan")):
        with pytest.raises(ValueError, match="gamma"):
            tiger(gamma=g)


# ---------------------------------------------------------------------- malformed input
def _bad_T():
    T = tiger().transitions_dense().copy()
    T[1, 2] = [0.5, 0.4]
    return T


def _neg_T():
    T = tiger().transitions_dense().copy()
    T[0, 1] = [1.2, -0.2]
    return T


def _bad_Z():
    Z = tiger().observations_dense().copy()
    Z[1, 0] = [0.5, 0.6]
    return Z


def _neg_Z():
    Z = tiger().observations_dense().copy()
    Z[0, 2] = [-0.5, 1.5]
    return Z


@pytest.mark.parametrize(
    "kw,words",
    [
        (dict(transitions=_bad_T()), ["transition row", "s=1 ('tiger-right')",
                                      "a=2 ('open-right')", "sums to 0.9"]),
        (dict(transitions=_neg_T()), ["transition probability", "s=0 ('tiger-left')",
                                      "a=1 ('open-left')", "-0.2"]),
        (dict(observations=_bad_Z()), ["observation row", "s'=1 ('tiger-right')",
                                       "a=0 ('listen')", "sums to 1.1"]),
        (dict(observations=_neg_Z()), ["observation probability", "s'=0", "a=2", "-0.5"]),
        (dict(transitions=np.full((2, 3, 3), 1 / 3)), ["(S, A, S)", "(2, 3, 3)"]),
        (dict(observations=np.full((2, 2, 2), 0.5)), ["(S, A, O)", "(2, 2, 2)"]),
        (dict(rewards=np.zeros((2, 2))), ["rewards", "(2, 3)"]),
        (dict(rewards=np.array([[np.nan, 0, 0], [0, 0, 0]])), ["non-finite reward"]),
        (dict(initial_belief=[0.5, 0.6]), ["initial_belief sums to 1.1"]),
        (dict(initial_belief=[1.5, -0.5]), ["initial_belief is negative", "'tiger-right'"]),
        (dict(initial_belief=[1.0]), ["initial_belief must have shape (S,) = (2,)"]),
        (dict(state_names=["a"]), ["state_names: expected 2 names"]),
        (dict(action_names=["x", "x", "y"]), ["unique", "'x'"]),
        (dict(observation_names="ab"), ["one string"]),
        (dict(transitions=sp.csr_matrix(np.ones((5, 2)) / 2)), ["(S*A, S)", "(5, 2)"]),
        (dict(observations=sp.csr_matrix(np.ones((4, 2)) / 2)), ["(S*A, O)", "(4, 2)"]),
    ],
)
def test_malformed_model_raises_naming_the_place(kw, words):
    with pytest.raises(ValueError) as info:
        tiger(**kw)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_sparse_bad_row_names_state_and_action():
    T = tiger().transitions_dense().reshape(6, 2).copy()
    T[3] = [0.2, 0.2]  # row s*A + a = 3 -> s=1, a=0
    with pytest.raises(ValueError, match=r"s=1 \('tiger-right'\), a=0 \('listen'\) sums to 0.4"):
        tiger(transitions=sp.csr_matrix(T))
    T[3] = [1.5, -0.5]
    with pytest.raises(ValueError, match=r"s=1 .*a=0 .*-0.5"):
        tiger(transitions=sp.csr_matrix(T))
