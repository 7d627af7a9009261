"""Adversaries with memory (:class:`FiniteStateAdversary`) and the exact value of a controller
against one (:func:`evaluate_fsc`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from samdp.policy import as_policy_matrix
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import validate_initial_belief
from samdp.samdp import SAMDP

from .controllers import controller_tables, moore_classes

if TYPE_CHECKING:
    from .worst_case import FSCWorstCase

__all__ = ["FiniteStateAdversary", "evaluate_fsc"]


@dataclass(frozen=True, repr=False)
class FiniteStateAdversary:
    """An adversary with memory: shows ``show[z, s]`` at memory z and true state s.

    Attributes
    ----------
    show : ndarray (Z, S) int
        The shown state (must lie in B(s)).
    next_memory : ndarray (Z, S, Z)
        ``next_memory[z, s, z']``: distribution of the memory after showing at (z, s).
    start : int
        Initial memory.

    A state adversary ``nu`` (S,) is the one-memory case; the node-aware worst case of a controller
    is the adversary that simulates that controller's node (:meth:`from_worst_case`).
    """

    show: np.ndarray
    next_memory: np.ndarray
    start: int

    @property
    def n_memories(self) -> int:
        return int(self.show.shape[0])

    def __repr__(self) -> str:
        kind = "deterministic" if self.deterministic else "stochastic"
        return (
            f"FiniteStateAdversary(memories={self.n_memories}, states={self.show.shape[1]}, "
            f"start={self.start}, {kind} memory updates)"
        )

    @classmethod
    def from_states(cls, adversary: np.ndarray) -> FiniteStateAdversary:
        """A memoryless state adversary ``nu[s] = s_hat`` (S,) int."""
        nu = np.asarray(adversary, dtype=np.int64)
        return cls(nu[None, :].copy(), np.ones((1, nu.size, 1)), 0)

    @property
    def deterministic(self) -> bool:
        """Deterministic memory updates."""
        return bool(np.all((self.next_memory == 0) | (self.next_memory == 1)))

    def minimized(self) -> FiniteStateAdversary:
        """Merge memories that behave identically (deterministic memory updates only; otherwise
        returned as is). The adversary's effect on any agent is unchanged."""
        if not self.deterministic:
            return self
        nxt = self.next_memory.argmax(axis=2)  # (Z, S)
        cls = moore_classes(self.show, nxt)
        n = int(cls.max()) + 1
        rep = np.zeros(n, dtype=np.int64)
        rep[cls[::-1]] = np.arange(self.n_memories)[::-1]
        # keep only the classes reachable from the start
        new_next = cls[nxt[rep]]  # (n, S)
        seen = {int(cls[self.start])}
        stack = [int(cls[self.start])]
        while stack:
            c = stack.pop()
            for d in np.unique(new_next[c]):
                if int(d) not in seen:
                    seen.add(int(d))
                    stack.append(int(d))
        keep = np.array(sorted(seen), dtype=np.int64)
        relabel = np.full(n, -1, dtype=np.int64)
        relabel[keep] = np.arange(keep.size)
        show = self.show[rep[keep]]
        nm = np.zeros((keep.size, self.show.shape[1], keep.size))
        idx = relabel[new_next[keep]]  # (K, S)
        nm[np.arange(keep.size)[:, None], np.arange(self.show.shape[1])[None, :], idx] = 1.0
        return FiniteStateAdversary(show.copy(), nm, int(relabel[cls[self.start]]))

    @classmethod
    def from_worst_case(
        cls,
        samdp: SAMDP,
        fsc: FiniteStateController,
        worst: FSCWorstCase,
        observation_states: np.ndarray | None = None,
        unseen: str = "error",
    ) -> FiniteStateAdversary:
        """The optimal node-aware adversary of ``worst``, as an adversary that simulates ``fsc``.

        Memory z = the controller's node (z = N: ``START``); it shows ``worst.adversary[z, s]`` and
        updates its simulated node by the controller's rule on what it showed. Exact (it achieves
        ``worst.value``) when the controller's node updates and start are deterministic (its
        actions may be random); otherwise its simulated node is sampled independently of the
        agent's and it is weaker.
        """
        S = samdp.n_states
        _, eta, _ = controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
        N = fsc.n_nodes
        show = worst.adversary
        nxt = np.zeros((N + 1, S, N + 1))
        z = np.arange(N + 1)[:, None]
        nxt[:, :, :N] = np.nan_to_num(eta[z, show, :])
        bad = np.abs(nxt.sum(axis=2) - 1.0) > 1e-8
        nxt[bad] = 0.0
        nxt[bad, N] = 1.0  # never used: shows outside the controller's alphabet were refused above
        return cls(show.copy(), nxt, N)


def _adversary_chain(
    samdp: SAMDP, fsc: FiniteStateController, adversary: FiniteStateAdversary, psi, eta
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Markov chain over (m, z, s) of controller vs finite-state adversary: (P, r)."""
    mdp = samdp.mdp
    S = mdp.n_states
    N = psi.shape[0]
    M = N + 1
    Z = adversary.n_memories
    P = mdp.transitions_dense()
    Pn = np.einsum("na,sat->nst", psi, P)  # (N, S, S)
    Rn = psi @ mdp.expected_rewards.T  # (N, S)
    show = adversary.show  # (Z, S)
    rows, cols, vals = [], [], []
    r = np.zeros((M, Z, S))
    s_idx = np.arange(S)
    for m in range(M):
        for z in range(Z):
            D = eta[m, show[z], :]  # (S, N): node distribution at each true state
            if np.isnan(D).any():
                raise ValueError("the adversary shows a state the controller has no observation for")
            r[m, z] = (D * Rn.T).sum(axis=1)
            # P((n, z', s') | m, z, s) = D[s, n] * next[z, s, z'] * Pn[n, s, s']
            blk = np.einsum("sn,sy,nst->snyt", D, adversary.next_memory[z], Pn)
            si, ni, yi, ti = np.nonzero(blk)
            rows.append((m * Z + z) * S + s_idx[si])
            cols.append((ni * Z + yi) * S + ti)
            vals.append(blk[si, ni, yi, ti])
    n = M * Z * S
    Pc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    return Pc, r.reshape(n)


def evaluate_fsc(
    samdp: SAMDP,
    fsc: FiniteStateController,
    adversary: FiniteStateAdversary | np.ndarray | None,
    observation_states: np.ndarray | None = None,
    initial_belief: np.ndarray | None = None,
    unseen: str = "error",
) -> float:
    """Exact value of a controller against a fixed (finite-state) adversary, at the initial belief.

    Parameters
    ----------
    adversary : FiniteStateAdversary, ndarray (S,) int, or None
        None: no attack (the controller observes the true state, whether or not s is in B(s)).
    observation_states, initial_belief, unseen
        As in :func:`fsc_worst_case`.

    Independent of :meth:`FiniteStateController.evaluate`: one sparse linear solve over
    (controller memory, adversary memory, state) triples.
    """
    S = samdp.n_states
    if adversary is None:
        adversary = FiniteStateAdversary.from_states(np.arange(S))
    elif not isinstance(adversary, FiniteStateAdversary):
        nu = np.asarray(adversary)
        as_policy_matrix(nu, S, S, allowed=samdp.allowed, what="adversary",
                         action_word="perturbed state")
        adversary = FiniteStateAdversary.from_states(nu)
    psi, eta, _ = controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
    b0 = validate_initial_belief(initial_belief, S)
    Pc, r = _adversary_chain(samdp, fsc, adversary, psi, eta)
    n = Pc.shape[0]
    v = spla.spsolve((sp.identity(n, format="csc") - samdp.mdp.gamma * Pc).tocsc(), r)
    N, Z = fsc.n_nodes, adversary.n_memories
    v = np.asarray(v).reshape(N + 1, Z, S)
    return float(b0 @ v[N, adversary.start])
