"""Finite-state controllers (policy graphs) for POMDPs: exact evaluation, simulation, graphs.

A controller has N nodes. Node n plays ``actions[n]`` (or draws from ``actions[n, :]``); after
observation o it moves to node ``transitions[n, o]`` (or draws from ``transitions[n, o, :]``).
Timing is Cassandra's: act, the state moves s -> s', then o ~ Z[s', a, o] is seen, then the node
moves. The controller starts in ``start`` (a node or a distribution over nodes), or, with
``start_from_observation`` (O,), in the node chosen by a *first observation* seen before the first
action (the Lemma 2 convention of :mod:`samdp.pomdp.lemma2`: SA-MDP agents see a perturbed state
before acting).

Exact values ``W[n, s]`` (node n, true state s, about to act) solve the linear system over
(node, state) pairs ``W = r + gamma * M W`` (:func:`samdp.pomdp.linsolve.solve_discounted`: dense
LU when small, else sparse LU or Krylov, the answer certified by its residual).

References: N. Meuleau et al., "Solving POMDPs by searching the space of finite policies",
UAI 1999 (policy graphs); E. Hansen, "Solving POMDPs by searching in policy space", UAI 1998
(controller evaluation by a linear system over node-state pairs).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .compiled import compile_pomdp
from .fsc_blocks import deterministic_by_blocks, deterministic_entries, solve_by_components
from .lemma2 import AgentPOMDP
from .linsolve import DENSE_MAX, solve_discounted

__all__ = ["FiniteStateController", "SimulationResult"]


@dataclass(frozen=True)
class SimulationResult:
    """Monte-Carlo estimate of a controller's discounted return.

    Attributes
    ----------
    returns : ndarray (n_episodes,)
        Discounted return of each episode, truncated after ``steps`` steps.
    mean : float
    stderr : float
        Standard error of the mean, ``std(returns, ddof=1) / sqrt(n)``.
    steps : int
        Truncation horizon; the truncation bias is at most ``gamma**steps * max|W|``.
    """

    returns: np.ndarray
    mean: float
    stderr: float
    steps: int


def _as_rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


class FiniteStateController:
    """A finite-state controller; immutable (arrays are copied and made read-only).

    Parameters
    ----------
    actions : array (N,) int, or (N, A) row-stochastic
        Action of each node (or the node's action distribution).
    transitions : array (N, O) int, or (N, O, N) with ``transitions[n, o, :]`` a distribution
        Next node after observation o.
    start : int or array (N,), default 0
        Start node, or a distribution over start nodes (standard timing: no first observation).
    start_from_observation : array (O,) int, optional
        Start node as a function of a first observation seen before the first action (Lemma 2
        timing). When given, :meth:`value` and :meth:`simulate` use it instead of ``start``.

    Raises
    ------
    ValueError
        Shapes that disagree, node ids out of range, distributions not summing to 1.
    """

    def __init__(self, actions, transitions, start=0, start_from_observation=None) -> None:
        act = np.asarray(actions)
        tr = np.asarray(transitions)
        if act.ndim not in (1, 2):
            raise ValueError(f"actions must have shape (N,) or (N, A), got {act.shape}")
        N = act.shape[0]
        if N == 0:
            raise ValueError("a controller needs at least one node")
        if act.ndim == 1:
            if not np.issubdtype(act.dtype, np.integer) or act.min() < 0:
                raise ValueError("actions (N,) must be non-negative integers")
            act = act.astype(np.int64)
        else:
            act = act.astype(np.float64)
            _check_dist(act, "actions[n, :]")
        if tr.ndim == 2:
            if tr.shape[0] != N:
                raise ValueError(f"transitions has {tr.shape[0]} rows, expected N={N}")
            if not np.issubdtype(tr.dtype, np.integer) or tr.min() < 0 or tr.max() >= N:
                raise ValueError(f"transitions (N, O) must hold node ids in [0, {N})")
            tr = tr.astype(np.int64)
        elif tr.ndim == 3:
            if tr.shape[0] != N or tr.shape[2] != N:
                raise ValueError(f"transitions (N, O, N) expected with N={N}, got {tr.shape}")
            tr = tr.astype(np.float64)
            _check_dist(tr, "transitions[n, o, :]")
        else:
            raise ValueError(f"transitions must be (N, O) or (N, O, N), got {tr.shape}")
        st = np.asarray(start)
        if st.ndim == 0:
            if not (0 <= int(st) < N):
                raise ValueError(f"start node {int(st)} out of range [0, {N})")
            dist = np.zeros(N)
            dist[int(st)] = 1.0
        else:
            if st.shape != (N,):
                raise ValueError(f"start distribution must have shape ({N},), got {st.shape}")
            dist = st.astype(np.float64)
            _check_dist(dist[None], "start")
        sfo = None
        if start_from_observation is not None:
            sfo = np.asarray(start_from_observation)
            if sfo.shape != (tr.shape[1],) or not np.issubdtype(sfo.dtype, np.integer):
                raise ValueError(
                    f"start_from_observation must be an int array of shape ({tr.shape[1]},)"
                )
            if sfo.min() < 0 or sfo.max() >= N:
                raise ValueError(f"start_from_observation holds node ids outside [0, {N})")
            sfo = sfo.astype(np.int64)
            sfo.flags.writeable = False
        for x in (act, tr, dist):
            x.flags.writeable = False
        self.actions = act
        self.transitions = tr
        self.start = dist
        self.start_from_observation = sfo

    # ------------------------------------------------------------------ basics
    @property
    def n_nodes(self) -> int:
        return self.actions.shape[0]

    @property
    def n_observations(self) -> int:
        return self.transitions.shape[1]

    @property
    def deterministic(self) -> bool:
        """Deterministic actions and node transitions."""
        return self.actions.ndim == 1 and self.transitions.ndim == 2

    def __repr__(self) -> str:
        kind = "deterministic" if self.deterministic else "stochastic"
        return f"FiniteStateController(n_nodes={self.n_nodes}, {kind})"

    def _action_probs(self, A: int) -> np.ndarray:
        if self.actions.ndim == 2:
            if self.actions.shape[1] != A:
                raise ValueError(f"controller has {self.actions.shape[1]} actions, POMDP has {A}")
            return self.actions
        if self.actions.max() >= A:
            raise ValueError(f"controller uses action {self.actions.max()}, POMDP has {A}")
        out = np.zeros((self.n_nodes, A))
        out[np.arange(self.n_nodes), self.actions] = 1.0
        return out

    def _node_probs(self) -> np.ndarray:
        """(N, O, N) transition probabilities."""
        if self.transitions.ndim == 3:
            return self.transitions
        N, O = self.transitions.shape
        out = np.zeros((N, O, N))
        out[np.arange(N)[:, None], np.arange(O)[None, :], self.transitions] = 1.0
        return out

    def _check(self, k) -> None:
        if self.n_observations != k.n_observations:
            raise ValueError(
                f"controller has {self.n_observations} observations, POMDP has {k.n_observations}"
            )

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, pomdp, method: str = "auto", solver=None) -> np.ndarray:
        """Exact values ``W[n, s]`` (N, S): expected discounted return from node n, state s.

        Standard timing (about to act from node n); for an ``AgentPOMDP``, over its hidden states.

        One linear solve of size N*S (:func:`samdp.pomdp.linsolve.solve_discounted`): dense LU
        up to ``linsolve.DENSE_MAX`` unknowns; above, a sparse LU (SuperLU) or a Krylov solve
        (first at moderate discount on large systems), each answer accepted only when its
        residual certifies a sup-norm error below 1e-10 relative. The matrix has at most
        ``N * nnz(T) * O`` entries, built without loops over states (deterministic controllers: one
        per node, successor node and nonzero of T, observations summed first, zeros left out,
        ``fsc_blocks.deterministic_entries``).
        Deterministic controllers whose node graph splits into small strongly connected sets
        (plan graphs, policy graphs of point-based solvers) are first solved set by set from the
        sinks up, without the whole system (``deterministic_by_blocks``: a node that only
        leads to solved nodes is one Bellman backup). The last result is kept (the controller
        is immutable), so a second call on the same model costs nothing.

        Parameters
        ----------
        pomdp : TabularPOMDP or AgentPOMDP
        method : {"auto", "dense", "splu", "krylov"}
            Way of solving the system (see ``solve_discounted``); "auto" picks by size and
            discount.
        solver : callable, optional
            ``solver(M, r, gamma) -> x`` instead of ``solve_discounted`` for every system (the
            point-based solvers' bounded-cost evaluation, :class:`samdp.pomdp.linsolve.
            BoundedSolver`, whose answers need not be exact); with it, nothing is memoised.

        Raises
        ------
        ValueError
            For gamma = 1 (the system can be singular) or a controller/POMDP mismatch;
            :class:`samdp.pomdp.linsolve.EvaluationError` (a ValueError) when the system cannot
            be solved to the certified tolerance (its message says what was tried).
        """
        k = compile_pomdp(_standard(pomdp))
        self._check(k)
        if not k.gamma < 1.0:
            raise ValueError("FSC evaluation needs gamma < 1 (infinite horizon)")
        memo = self.__dict__.get("_memo")
        if solver is not None:
            memo = None
            method = "auto"
        elif memo is not None and memo[0] is k and memo[1] == method:
            return memo[2].copy()
        N, S, A = self.n_nodes, k.n_states, k.n_actions
        pa = self._action_probs(A)  # (N, A)
        if method == "auto" and self.deterministic and N * S > DENSE_MAX:
            W = deterministic_by_blocks(k, self.actions, self.transitions, solver)
            if W is not None:
                if solver is None:
                    self.__dict__["_memo"] = (k, method, W)
                return W.copy()
        rows, cols, vals = [], [], []
        if self.transitions.ndim == 2:
            succ = self.transitions  # (N, O)
        for a in range(A):
            nodes = np.nonzero(pa[:, a] > 0)[0]
            if nodes.size == 0:
                continue
            if self.transitions.ndim == 2:
                # entry (n, s) -> (succ[n, o], s') with weight pa[n, a] T[a][s, s'] Z[a][s', o]
                r, c, v = deterministic_entries(k, a, nodes, succ[nodes])
                rows.append(r)
                cols.append(c)
                vals.append(pa[r // S, a] * v)
            else:
                Ta = k.T[a].tocoo()
                s, s2, t = Ta.row, Ta.col, Ta.data  # (nnz,)
                w = t[:, None] * k.Z[a][s2, :]  # (nnz, O): P(s', o | s, a)
                # eta[n, o, n']: weight sum_o w[e, o] * eta[n, o, n'] -> (N_a, nnz, N)
                eta = self.transitions[nodes]  # (Na, O, N)
                Wt = np.einsum("eo,nom->nem", w, eta)
                nn, ee, mm = np.nonzero(Wt)
                rows.append(nodes[nn] * S + s[ee])
                cols.append(mm * S + s2[ee])
                vals.append(pa[nodes[nn], a] * Wt[nn, ee, mm])
        n = N * S
        rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        if n <= DENSE_MAX and method in ("auto", "dense"):
            M = np.bincount(rows * n + cols, weights=vals, minlength=n * n).reshape(n, n)
        else:
            M = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
        r = (pa @ k.R.T).reshape(n)  # r[n, s] = sum_a pa[n, a] R[s, a]
        if solver is not None:
            return solver(M, r, k.gamma).reshape(N, S)
        x = solve_by_components(M, r, k.gamma, N, S) if method == "auto" and n > DENSE_MAX else None
        if x is None:
            x = solve_discounted(M, r, k.gamma, method=method)[0]
        W = x.reshape(N, S)
        self.__dict__["_memo"] = (k, method, W)
        return W.copy()

    def value(self, pomdp, first_observation_matrix: np.ndarray | None = None) -> float:
        """Exact value at the POMDP's initial belief.

        Standard timing: ``b0 @ (start @ W)``. With ``start_from_observation`` (Lemma 2 timing):
        ``sum_s b0[s] sum_o F[s, o] W[start_from_observation[o], s]``, where ``F`` is
        ``first_observation_matrix`` (S, O) = P(first observation o | initial state s); when not
        given, ``F = Z(a)`` if the observation model does not depend on the action (as in Lemma 2's
        agent POMDP), else a ValueError.

        Given an ``AgentPOMDP`` (``SAMDP.agent_pomdp(nu)``), the Lemma-2 value: ``F`` is its
        ``first_observation_matrix`` and the controller needs ``start_from_observation``.
        """
        pomdp, first_observation_matrix = self._lemma2_args(pomdp, first_observation_matrix)
        k = compile_pomdp(pomdp)
        W = self.evaluate(pomdp)
        return float(k.b0 @ self._state_values(k, W, first_observation_matrix))

    def state_values(self, pomdp, first_observation_matrix=None) -> np.ndarray:
        """Value per initial state (S,), under the controller's start rule (see :meth:`value`)."""
        pomdp, first_observation_matrix = self._lemma2_args(pomdp, first_observation_matrix)
        k = compile_pomdp(pomdp)
        return self._state_values(k, self.evaluate(pomdp), first_observation_matrix)

    def _lemma2_args(self, pomdp, F):
        """``(standard-timing POMDP, first-observation matrix)`` for an ``AgentPOMDP``."""
        if not isinstance(pomdp, AgentPOMDP):
            return pomdp, F
        if self.start_from_observation is None:
            raise ValueError(
                "an AgentPOMDP is played in Lemma-2 timing (observe, then act): the controller "
                "needs start_from_observation (e.g. FiniteStateController.from_prestep, or the "
                "controller of solve(agent_pomdp).fsc())"
            )
        if F is not None:
            raise ValueError("first_observation_matrix is taken from the AgentPOMDP; do not pass it")
        return pomdp.standard_timing_pomdp, pomdp.first_observation_matrix

    def _first_obs(self, k, F):
        if F is None:
            if not np.allclose(k.Z, k.Z[0][None]):
                raise ValueError(
                    "start_from_observation needs first_observation_matrix (S, O) when the "
                    "observation model depends on the action"
                )
            F = k.Z[0]
        F = np.asarray(F, dtype=float)
        if F.shape != (k.n_states, k.n_observations):
            raise ValueError(
                f"first_observation_matrix must be ({k.n_states}, {k.n_observations}), "
                f"got {F.shape}"
            )
        return F

    def _state_values(self, k, W, F) -> np.ndarray:
        if self.start_from_observation is None:
            return self.start @ W
        F = self._first_obs(k, F)
        return np.einsum("so,os->s", F, W[self.start_from_observation])

    # ------------------------------------------------------------------ simulation
    def simulate(
        self,
        pomdp,
        steps: int,
        rng=None,
        n_episodes: int = 1000,
        first_observation_matrix: np.ndarray | None = None,
    ) -> SimulationResult:
        """Monte-Carlo discounted returns from the initial belief, all episodes in lockstep.

        Rewards are the expected ``R[s, a]`` of each visited (state, action) (what the value
        counts); states, observations, actions and nodes are sampled.

        Parameters
        ----------
        pomdp : TabularPOMDP
        steps : int
            Steps per episode (truncation horizon).
        rng : numpy Generator or seed
        n_episodes : int
        first_observation_matrix : ndarray (S, O), optional
            See :meth:`value`; only used with ``start_from_observation``.
        """
        pomdp, first_observation_matrix = self._lemma2_args(pomdp, first_observation_matrix)
        k = compile_pomdp(pomdp)
        self._check(k)
        rng = _as_rng(rng)
        n, S, A = int(n_episodes), k.n_states, k.n_actions
        if n < 2:
            raise ValueError("n_episodes must be >= 2 (for a standard error)")
        s = _sample_rows(np.broadcast_to(k.b0, (n, S)), rng)
        if self.start_from_observation is not None:
            F = self._first_obs(k, first_observation_matrix)
            node = self.start_from_observation[_sample_rows(F[s], rng)]
        else:
            node = _sample_rows(np.broadcast_to(self.start, (n, self.n_nodes)), rng)
        pa = self._action_probs(A)
        Tcum = k.T_stack  # rows a*S + s
        cum = np.cumsum(Tcum.data)
        ret = np.zeros(n)
        disc = 1.0
        for _ in range(int(steps)):
            a = self.actions[node] if self.actions.ndim == 1 else _sample_rows(pa[node], rng)
            ret += disc * k.R[s, a]
            disc *= k.gamma
            s = _sample_csr_rows(Tcum, cum, a * S + s, rng)
            o = _sample_rows(k.Z[a, s, :], rng)
            if self.transitions.ndim == 2:
                node = self.transitions[node, o]
            else:
                node = _sample_rows(self.transitions[node, o, :], rng)
        return SimulationResult(ret, float(ret.mean()), float(ret.std(ddof=1) / np.sqrt(n)), steps)

    # ------------------------------------------------------------------ structure
    def successors_of(self, n: int) -> np.ndarray:
        """Nodes reachable in one step from node n (under any observation)."""
        if self.transitions.ndim == 2:
            return np.unique(self.transitions[n])
        return np.nonzero(self.transitions[n].sum(axis=0) > 0)[0]

    def prune(self) -> FiniteStateController:
        """Controller restricted to the nodes reachable from the start (renumbered in BFS order).

        Values of the kept nodes are unchanged (unreachable nodes never influence them).
        """
        if self.start_from_observation is not None:
            roots = np.unique(self.start_from_observation)
        else:
            roots = np.nonzero(self.start > 0)[0]
        seen = np.zeros(self.n_nodes, dtype=bool)
        order = []
        q = deque(int(r) for r in roots)
        seen[roots] = True
        while q:
            n = q.popleft()
            order.append(n)
            for m in self.successors_of(n):
                if not seen[m]:
                    seen[m] = True
                    q.append(int(m))
        keep = np.asarray(order, dtype=np.int64)
        new = np.full(self.n_nodes, -1, dtype=np.int64)
        new[keep] = np.arange(keep.size)
        act = self.actions[keep]
        if self.transitions.ndim == 2:
            tr = new[self.transitions[keep]]
        else:
            tr = self.transitions[keep][:, :, keep]
        start = self.start[keep]
        if start.sum() <= 0:  # the start node is only a placeholder under start_from_observation
            start = 0
        sfo = None if self.start_from_observation is None else new[self.start_from_observation]
        return FiniteStateController(act, tr, start, sfo)

    def to_networkx(self, pomdp=None):
        """``networkx.MultiDiGraph``: node attrs ``action`` (id or distribution), ``label``;
        one edge per (node, observation, next node) with ``observation`` and ``probability``.
        Names come from the POMDP when given."""
        import networkx as nx

        an, on = _names(_standard(pomdp))
        g = nx.MultiDiGraph()
        for n in range(self.n_nodes):
            if self.actions.ndim == 1:
                a = int(self.actions[n])
                g.add_node(n, action=a, label=f"{n}: {an(a)}")
            else:
                g.add_node(n, action=self.actions[n].copy(), label=f"{n}: stochastic")
        for n in range(self.n_nodes):
            for o in range(self.n_observations):
                if self.transitions.ndim == 2:
                    g.add_edge(n, int(self.transitions[n, o]), observation=o, label=on(o),
                               probability=1.0)
                else:
                    for m in np.nonzero(self.transitions[n, o] > 0)[0]:
                        g.add_edge(n, int(m), observation=o, label=on(o),
                                   probability=float(self.transitions[n, o, m]))
        return g

    def to_dot(self, pomdp=None) -> str:
        """Graphviz DOT text; edges with the same endpoints are merged, labelled by observations."""
        an, on = _names(_standard(pomdp))
        lines = ["digraph fsc {", "  rankdir=LR;"]
        starts = (
            set(np.unique(self.start_from_observation).tolist())
            if self.start_from_observation is not None
            else set(np.nonzero(self.start > 0)[0].tolist())
        )
        for n in range(self.n_nodes):
            lab = an(int(self.actions[n])) if self.actions.ndim == 1 else "stochastic"
            shape = "doublecircle" if n in starts else "circle"
            lines.append(f'  n{n} [label="{n}: {_esc(lab)}", shape={shape}];')
        edges: dict[tuple[int, int], list[str]] = {}
        for n in range(self.n_nodes):
            for o in range(self.n_observations):
                if self.transitions.ndim == 2:
                    targets = [(int(self.transitions[n, o]), "")]
                else:
                    targets = [
                        (int(m), f" ({self.transitions[n, o, m]:.2g})")
                        for m in np.nonzero(self.transitions[n, o] > 0)[0]
                    ]
                for m, p in targets:
                    edges.setdefault((n, m), []).append(on(o) + p)
        for (n, m), labs in edges.items():
            lines.append(f'  n{n} -> n{m} [label="{_esc(", ".join(labs))}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------------ constructors
    @classmethod
    def memoryless(cls, policy_per_observation, start=None) -> FiniteStateController:
        """One node per observation o, acting ``policy_per_observation[o]``; the node is the
        last observation.

        Parameters
        ----------
        policy_per_observation : array (O,) int or (O, A) row-stochastic
        start : int, array (O,), or None
            None (default): Lemma 2 timing, the start node is the first observation
            (``start_from_observation = arange(O)``). Otherwise the start node (standard timing,
            the first action is that of node ``start``) or a distribution over nodes.
        """
        pol = np.asarray(policy_per_observation)
        O = pol.shape[0]
        tr = np.tile(np.arange(O), (O, 1))
        if start is None:
            return cls(pol, tr, 0, np.arange(O))
        return cls(pol, tr, start)

    @classmethod
    def from_plans(cls, actions, successors, start: int) -> FiniteStateController:
        """Controller of a solver's conditional plans, pruned to those reachable from ``start``.

        Node i plays ``actions[i]`` and continues as ``successors[i, o]``; when each plan's value
        vector was computed by backing up its successors' vectors, the controller's exact node
        values are those vectors (the recursion is the controller's linear system).
        """
        return cls(np.asarray(actions), np.asarray(successors), int(start)).prune()

    @classmethod
    def from_alpha_vectors(cls, pomdp, vectors, actions, beliefs) -> FiniteStateController:
        """Standard policy-graph extraction: nodes = alpha vectors, node action = the vector's
        action; the edge for observation o goes to the best vector at the belief reached from the
        node's witness belief (a belief of ``beliefs`` where the vector is best, or where it is
        closest to best). Zero-probability observations go to the best vector at ``b @ T[a]``.
        Start = best vector at b0. The value is *not* guaranteed to reach the vectors' values.
        """
        k = compile_pomdp(pomdp)
        V = np.asarray(vectors, dtype=float)
        act = np.asarray(actions, dtype=np.int64)
        B = np.atleast_2d(np.asarray(beliefs, dtype=float))
        B = np.concatenate([k.b0[None], B])
        sc = B @ V.T  # (n, K)
        margin = sc - sc.max(axis=1, keepdims=True)  # <= 0, 0 where the vector is best
        wit = B[margin.argmax(axis=0)]  # (K, S)
        K, O, S = V.shape[0], k.n_observations, k.n_states
        tr = np.zeros((K, O), dtype=np.int64)
        for a in np.unique(act):
            sel = np.nonzero(act == a)[0]
            bt = np.asarray(k.TT[a] @ wit[sel].T).T  # (n_a, S)
            default = (bt @ V.T).argmax(axis=1)
            nb = bt[:, :, None] * k.Z[a][None]  # (n_a, S, O)
            scores = np.matmul(nb.transpose(0, 2, 1), V.T)  # (n_a, O, K), by BLAS
            best = scores.argmax(axis=2)
            p = nb.sum(axis=1)
            tr[sel] = np.where(p > 0, best, default[:, None])
        start = int((V @ k.b0).argmax())
        del S
        return cls(act, tr, start).prune()

    @classmethod
    def from_prestep(cls, fsc: FiniteStateController) -> FiniteStateController:
        """Controller for Lemma 2 timing from one solved on ``AgentPOMDP.prestep_pomdp()``.

        The prestep POMDP's extra start state is left by the first action; the controller's start
        node then moves by the first observation, so ``start_from_observation[o]`` =
        ``transitions[start, o]`` (deterministic controllers with one start node).
        """
        if not fsc.deterministic or np.count_nonzero(fsc.start) != 1:
            raise ValueError("from_prestep needs a deterministic controller with one start node")
        s0 = int(np.argmax(fsc.start))
        return cls(fsc.actions, fsc.transitions, s0, fsc.transitions[s0]).prune()


def _check_dist(x: np.ndarray, what: str) -> None:
    if (x < 0).any() or not np.allclose(x.sum(axis=-1), 1.0, atol=1e-8):
        raise ValueError(f"{what} must be probability distributions (non-negative, sum 1)")


def _sample_rows(P: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One sample per row of a row-stochastic (n, K) array."""
    c = np.cumsum(P, axis=1)
    u = rng.random((P.shape[0], 1)) * c[:, -1:]
    return np.minimum((c <= u).sum(axis=1), P.shape[1] - 1)


def _sample_csr_rows(M: sp.csr_matrix, cum: np.ndarray, rows: np.ndarray, rng) -> np.ndarray:
    """One column sampled from each CSR row in ``rows`` (the rows are distributions)."""
    lo, hi = M.indptr[rows], M.indptr[rows + 1]
    base = np.where(lo > 0, cum[np.maximum(lo - 1, 0)], 0.0)
    tot = cum[hi - 1] - base
    u = base + rng.random(rows.size) * tot
    j = np.searchsorted(cum, u, side="right")
    j = np.clip(j, lo, hi - 1)
    return M.indices[j]


def _standard(pomdp):
    """The standard-timing POMDP of an ``AgentPOMDP``, else ``pomdp`` itself."""
    return pomdp.standard_timing_pomdp if isinstance(pomdp, AgentPOMDP) else pomdp


def _names(pomdp):
    an = on = None
    if pomdp is not None:
        an = getattr(pomdp, "action_names", None)
        on = getattr(pomdp, "observation_names", None)
    return (
        (lambda a: an[a]) if an else (lambda a: f"a{a}"),
        (lambda o: on[o]) if on else (lambda o: f"o{o}"),
    )


def _esc(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', '\\"')
