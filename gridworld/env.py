"""The paper's gridworld (ATLA paper, Section 3.1 and Figure 1) as an exact SA-MDP.

Layout characters: ``#`` wall, ``S`` start (red square), ``G`` target (blue circle), ``T`` trap
(green triangle), ``.`` free cell. Rows may be indented; blank lines before and after are ignored.

Dynamics (deterministic, as in the paper):

- Four actions, ``0 up, 1 down, 2 left, 3 right``. A move into a wall or off the grid keeps the
  agent where it is.
- Entering the target pays ``+1`` and ends the episode: the target cell is an absorbing state with
  zero reward (a terminal state is absorbing with zero reward, as everywhere in the package).
- Entering a trap pays ``-1`` each time; traps do not end the episode. "Entering" means moving into
  the trap from another cell: bumping into a wall while standing on a trap pays nothing.
- ``gamma = 0.9`` for agent and adversary (the adversary's reward is minus the agent's, Lemma 1).

Perturbation sets (the adversary "may perturb the observation to adjacent states along four
directions", Figure 1): ``B(s) = {s}`` plus the up/down/left/right neighbours of s that exist,
are not walls and are not the target. Walls and cells off the grid are not states, so they cannot
be shown. The target is excluded because it is terminal: the agent's action there is never used
and every action ties, so showing it would make the attack depend on the solver's tie-breaking
rather than on the agent's policy. ``B(target) = {target}``.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np

from samdp import SAMDP, TabularMDP

__all__ = ["GridWorld", "Rollout", "ACTIONS", "ACTION_NAMES", "MOVES", "parse_layout"]

ACTION_NAMES = ("up", "down", "left", "right")
ACTIONS = tuple(range(4))
#: (row, column) displacement of each action.
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))
LAYOUT_CHARS = {"#": "wall", "S": "start", "G": "target", "T": "trap", ".": "free"}


def parse_layout(layout: str) -> list[str]:
    """Normalise an ASCII layout into equal-length rows and validate it.

    Raises
    ------
    ValueError
        Empty layout, ragged rows, an unknown character, no or several starts/targets.
    """
    if not isinstance(layout, str):
        raise ValueError(f"layout must be a str, got {type(layout).__name__}")
    text = textwrap.dedent(layout).strip("\n")
    rows = [row.rstrip() for row in text.split("\n")]
    if not rows or all(not row for row in rows):
        raise ValueError("layout is empty: give rows of '#', 'S', 'G', 'T', '.'")
    width = len(rows[0])
    for r, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"ragged layout: row {r} has {len(row)} characters but row 0 has {width}; "
                "every row must have the same length (use '#' for walls, '.' for free cells)"
            )
        for c, ch in enumerate(row):
            if ch not in LAYOUT_CHARS:
                allowed = ", ".join(f"'{k}' {v}" for k, v in LAYOUT_CHARS.items())
                raise ValueError(
                    f"unknown character {ch!r} at row {r}, column {c}; allowed: {allowed}"
                )
    for ch, word in (("S", "start"), ("G", "target")):
        where = [(r, c) for r, row in enumerate(rows) for c, x in enumerate(row) if x == ch]
        if not where:
            raise ValueError(f"layout has no {word} cell {ch!r}; exactly one is required")
        if len(where) > 1:
            raise ValueError(
                f"layout has {len(where)} {word} cells {ch!r} at (row, column) "
                f"{', '.join(map(str, where))}; exactly one is required"
            )
    return rows


@dataclass(frozen=True)
class Rollout:
    """A deterministic trajectory of the gridworld.

    Attributes
    ----------
    states : ndarray (H+1,) int
        True states s_0..s_H (state ids; ``GridWorld.cells`` gives their cells).
    observed : ndarray (H,) int
        The state shown to the agent at each step (``states[:-1]`` when unattacked).
    actions : ndarray (H,) int
    rewards : ndarray (H,)
    nodes : ndarray (H,) int or None
        Controller node used at each step (FSC agents only).
    reached_target : bool
    undiscounted_return : float
        Sum of ``rewards`` (the episode ends at the target; later steps pay 0).
    discounted_return : float
        ``sum_t gamma^t r_t``.
    cycle : tuple of int
        The states of the loop the trajectory ends in (empty if it reaches the target or the
        horizon comes first); found by the repeat of the full (state, controller) configuration.
    """

    states: np.ndarray
    observed: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    nodes: np.ndarray | None
    reached_target: bool
    undiscounted_return: float
    discounted_return: float
    cycle: tuple[int, ...]


class GridWorld:
    """The paper's gridworld built from an ASCII layout.

    Parameters
    ----------
    layout : str
        Rows of ``#`` wall, ``S`` start, ``G`` target, ``T`` trap, ``.`` free (see module doc).
    gamma : float
        Discount factor of agent and adversary (paper: 0.9).
    target_reward, trap_reward : float
        Reward for entering the target (ends the episode) and for each entry into a trap.

    Attributes
    ----------
    rows : list of str
        The normalised layout.
    height, width : int
    cells : tuple of (row, column)
        ``cells[s]`` is the grid cell of state s; states are the non-wall cells in reading order.
    state_of : dict (row, column) -> int
    start, target : int
        State ids.
    traps : tuple of int
    mdp : TabularMDP
        S states (one per non-wall cell), 4 actions; the target is absorbing with zero reward.
    samdp : SAMDP
        ``mdp`` with the perturbation sets of the module doc.
    next_state : ndarray (S, A) int
        The deterministic successor ``next_state[s, a]``.
    initial_belief : ndarray (S,)
        One-hot at the start.

    Raises
    ------
    ValueError
        A malformed layout (see :func:`parse_layout`) or a target that cannot be reached from
        the start.
    """

    def __init__(
        self,
        layout: str,
        gamma: float = 0.9,
        target_reward: float = 1.0,
        trap_reward: float = -1.0,
    ) -> None:
        rows = parse_layout(layout)
        self.layout = "\n".join(rows)
        self.rows = rows
        self.height, self.width = len(rows), len(rows[0])
        cells = [(r, c) for r in range(self.height) for c in range(self.width) if rows[r][c] != "#"]
        self.cells = tuple(cells)
        self.state_of = {cell: s for s, cell in enumerate(cells)}
        kind = {s: rows[r][c] for s, (r, c) in enumerate(cells)}
        self.start = next(s for s, k in kind.items() if k == "S")
        self.target = next(s for s, k in kind.items() if k == "G")
        self.traps = tuple(s for s, k in kind.items() if k == "T")
        self.walls = tuple(
            (r, c) for r in range(self.height) for c in range(self.width) if rows[r][c] == "#"
        )
        S, A = len(cells), len(ACTIONS)
        self.n_states, self.n_actions = S, A
        self.gamma = float(gamma)

        nxt = np.empty((S, A), dtype=np.int64)
        for s, (r, c) in enumerate(cells):
            for a, (dr, dc) in enumerate(MOVES):
                nxt[s, a] = self.state_of.get((r + dr, c + dc), s)
        nxt[self.target] = self.target  # absorbing
        nxt.setflags(write=False)
        self.next_state = nxt
        reach = self._reachable(self.start)
        if self.target not in reach:
            raise ValueError(
                f"the target at {cells[self.target]} cannot be reached from the start at "
                f"{cells[self.start]}; open a path through the walls"
            )

        trap_mask = np.zeros(S, dtype=bool)
        trap_mask[list(self.traps)] = True
        R = np.zeros((S, A))
        moved = nxt != np.arange(S)[:, None]
        R[(nxt == self.target) & moved] = target_reward
        R[trap_mask[nxt] & moved] = trap_reward
        R[self.target] = 0.0
        P = np.zeros((S, A, S))
        P[np.arange(S)[:, None], np.arange(A)[None, :], nxt] = 1.0
        names = [self.cell_name(s) for s in range(S)]
        self.mdp = TabularMDP(P, R, gamma, state_names=names, action_names=ACTION_NAMES)
        allowed = np.zeros((S, S), dtype=bool)
        for s in range(S):
            for s_hat in self.neighbours(s):
                allowed[s, s_hat] = True
        self.samdp = SAMDP(self.mdp, allowed)
        b0 = np.zeros(S)
        b0[self.start] = 1.0
        b0.setflags(write=False)
        self.initial_belief = b0

    # ------------------------------------------------------------------ geometry
    def cell_name(self, s: int) -> str:
        r, c = self.cells[s]
        return f"({r},{c})"

    def neighbours(self, s: int) -> list[int]:
        """B(s): s itself, then its up/down/left/right neighbours that are states, not the target."""
        if s == self.target:
            return [s]
        r, c = self.cells[s]
        out = [s]
        for dr, dc in MOVES:
            t = self.state_of.get((r + dr, c + dc))
            if t is not None and t != self.target:
                out.append(t)
        return out

    def _reachable(self, s0: int) -> set[int]:
        seen, stack = {s0}, [s0]
        while stack:
            s = stack.pop()
            for t in self.next_state[s]:
                if int(t) not in seen:
                    seen.add(int(t))
                    stack.append(int(t))
        return seen

    def is_terminal(self, s: int) -> bool:
        return s == self.target

    # ------------------------------------------------------------------ simulation
    def rollout(
        self,
        policy: np.ndarray,
        adversary: np.ndarray | None = None,
        horizon: int = 100,
        start: int | None = None,
    ) -> Rollout:
        """Run a deterministic memoryless policy, optionally under a deterministic adversary.

        Parameters
        ----------
        policy : ndarray (S,) int
            ``policy[s_hat]``: the action taken on observing s_hat.
        adversary : ndarray (S,) int, optional
            ``adversary[s]``: the state shown at true state s (default: the truth).
        horizon : int
            Number of steps (the paper's "-infinity" is shown as the return over 100 steps).
        """
        pol = np.asarray(policy, dtype=np.int64)
        nu = np.arange(self.n_states) if adversary is None else np.asarray(adversary, dtype=np.int64)

        def act(_node, s_hat):
            return int(pol[s_hat]), None

        return self._run(lambda s, _node: int(nu[s]), act, None, horizon, start)

    def rollout_controller(
        self,
        action_of_node,
        next_node,
        first_node,
        adversary: np.ndarray,
        horizon: int = 100,
        start: int | None = None,
    ) -> Rollout:
        """Run a deterministic finite-state controller under a deterministic adversary.

        Parameters
        ----------
        action_of_node : callable node -> action
        next_node : callable (node, action, s_hat) -> node
            The controller's update on the observation after its action.
        first_node : callable s_hat -> node
            The start node, chosen by the first observation.
        adversary : ndarray (S,) int
        """
        nu = np.asarray(adversary, dtype=np.int64)
        state = {"node": None, "a": None}

        def act(node, s_hat):
            if state["node"] is None:
                node = first_node(s_hat)
            else:
                node = next_node(state["node"], state["a"], s_hat)
            a = int(action_of_node(node))
            state["node"], state["a"] = node, a
            return a, node

        return self._run(lambda s, _n: int(nu[s]), act, state, horizon, start)

    def _run(self, show, act, memory, horizon, start) -> Rollout:
        s = self.start if start is None else int(start)
        states, observed, actions, rewards, nodes = [s], [], [], [], []
        seen: dict = {}
        cycle: tuple[int, ...] = ()
        R = self.mdp.expected_rewards
        for t in range(horizon):
            if s == self.target:
                break
            key = (s, None if memory is None else (memory["node"], memory["a"]))
            if not cycle and key in seen:
                cycle = tuple(states[seen[key]: t])
            seen.setdefault(key, t)
            s_hat = show(s, None)
            a, node = act(None, s_hat)
            observed.append(s_hat)
            actions.append(a)
            nodes.append(node)
            rewards.append(float(R[s, a]))
            s = int(self.next_state[s, a])
            states.append(s)
        rew = np.array(rewards)
        disc = float((rew * self.gamma ** np.arange(rew.size)).sum())
        return Rollout(
            states=np.array(states, dtype=np.int64),
            observed=np.array(observed, dtype=np.int64),
            actions=np.array(actions, dtype=np.int64),
            rewards=rew,
            nodes=None if memory is None else np.array(nodes, dtype=np.int64),
            reached_target=bool(states[-1] == self.target),
            undiscounted_return=float(rew.sum()),
            discounted_return=disc,
            cycle=cycle,
        )

    def __repr__(self) -> str:
        return (
            f"GridWorld({self.height}x{self.width}, S={self.n_states}, traps={len(self.traps)}, "
            f"gamma={self.gamma})"
        )
