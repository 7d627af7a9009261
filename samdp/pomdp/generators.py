"""Benchmark POMDPs built in code: RockSample(n, k), Tag and a noisy-sensor navigation maze.

Each generator returns a sparse :class:`~samdp.pomdp.model.TabularPOMDP` (transitions CSR
``(S*A, S)``, observations CSR ``(S*A, O)``), writable with :func:`samdp.pomdp.write_pomdp`.

References (the values they publish for comparison)
---------------------------------------------------
- T. Smith, R. Simmons, "Heuristic search value iteration for POMDPs", UAI 2004: RockSample(n, k);
  RockSample(7, 8) has 12,545 states, 13 actions; HSVI reports a value of about 21.27 at b0 for
  (7, 8) and HSVI2 (UAI 2005) the same; H. Kurniawati, D. Hsu, W. S. Lee, "SARSOP", RSS 2008,
  report 21.27 (HSVI2) and 21.47 (SARSOP) for (7, 8), and -6.36 (HSVI2), -6.03 (SARSOP) for Tag.
- J. Pineau, G. Gordon, S. Thrun, "Point-based value iteration", IJCAI 2003: Tag, 870 states,
  5 actions, 30 observations (PBVI: -9.18).

Conventions where the papers leave details open are stated in each generator's docstring; the
values above are the published ones for the authors' own models, so a small difference can come
from those details.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .model import TabularPOMDP

__all__ = ["rocksample", "tag", "noisy_maze", "ROCKSAMPLE_7_8"]

ROCKSAMPLE_7_8 = ((2, 0), (0, 1), (3, 1), (6, 3), (2, 4), (3, 4), (5, 5), (1, 6))
"""Rock cells ``(x, y)`` of RockSample(7, 8), as in the public RockSample_7_8 layout (start
``(0, 3)``, half-efficiency distance 20)."""

_MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))  # north, south, east, west as (dx, dy)


def _csr(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape) -> sp.csr_matrix:
    M = sp.csr_matrix((vals, (rows, cols)), shape=shape)
    M.sum_duplicates()
    M.eliminate_zeros()
    return M


def rocksample(
    n: int,
    k: int,
    *,
    gamma: float = 0.95,
    rocks: tuple[tuple[int, int], ...] | None = None,
    start: tuple[int, int] | None = None,
    half_efficiency: float = 20.0,
    seed: int = 0,
) -> TabularPOMDP:
    """RockSample(n, k) (Smith & Simmons 2004).

    A rover on an ``n x n`` grid with ``k`` rocks of unknown quality (good / bad, 1/2 each,
    independent). Actions: north, south, east, west, sample, check_1..check_k (``5 + k``).
    Moving off the east edge gives +10 and ends the episode (an absorbing terminal state);
    moving off another edge leaves the rover in place. Sampling a good rock gives +10 and makes
    it bad; sampling a bad rock, or where there is no rock, gives -10. ``check_i`` returns the
    quality of rock i correctly with probability ``(1 + eta) / 2``, ``eta = 2^(-d / d0)``, d
    the Euclidean distance to the rock and ``d0 = half_efficiency``. Observations: good (0),
    bad (1); every other action observes 0.

    Parameters
    ----------
    n, k : int
        Grid size and number of rocks. States ``n * n * 2^k + 1`` (``(7, 8)``: 12,545).
    gamma : float
    rocks : tuple of (x, y), optional
        Rock cells; default: the published layout for ``(7, 8)``, else ``k`` distinct cells drawn
        with ``seed``.
    start : (x, y), optional
        The rover's start; default ``(0, n // 2)``.
    half_efficiency : float
    seed : int

    Returns
    -------
    TabularPOMDP, sparse. State index ``(x * n + y) * 2^k + mask`` (bit i of mask: rock i good),
    terminal state last.
    """
    n, k = int(n), int(k)
    if n < 1 or k < 0 or k > 16:
        raise ValueError(f"rocksample needs n >= 1 and 0 <= k <= 16, got n={n}, k={k}")
    if rocks is None:
        if (n, k) == (7, 8):
            rocks = ROCKSAMPLE_7_8
        else:
            if k > n * n:
                raise ValueError(f"{k} rocks do not fit on a {n} x {n} grid")
            cells = np.random.default_rng(seed).choice(n * n, size=k, replace=False)
            rocks = tuple((int(c // n), int(c % n)) for c in cells)
    rocks = tuple((int(x), int(y)) for x, y in rocks)
    if len(rocks) != k or len(set(rocks)) != k or any(
        not (0 <= x < n and 0 <= y < n) for x, y in rocks
    ):
        raise ValueError(f"rocks must be {k} distinct cells of the {n} x {n} grid, got {rocks}")
    start = (0, n // 2) if start is None else (int(start[0]), int(start[1]))
    M = 1 << k
    S, A, O = n * n * M + 1, 5 + k, 2
    term = S - 1
    s = np.arange(S - 1)
    pos, mask = s // M, s % M
    x, y = pos // n, pos % n
    rock_at = -np.ones(n * n, dtype=np.int64)
    for i, (rx, ry) in enumerate(rocks):
        rock_at[rx * n + ry] = i
    rows, cols, vals = [], [], []
    zr, zc, zv = [], [], []
    R = np.zeros((S, A))
    for a in range(A):
        if a < 4:
            dx, dy = _MOVES[a]
            nx, ny = x + dx, y + dy
            off_east = nx >= n
            inside = (nx >= 0) & (nx < n) & (ny >= 0) & (ny < n)
            nxt = np.where(inside, (nx * n + ny) * M + mask, s)
            nxt = np.where(off_east, term, nxt)
            R[:-1, a] = np.where(off_east, 10.0, 0.0)
        elif a == 4:
            r = rock_at[pos]
            has = r >= 0
            good = has & (((mask >> np.maximum(r, 0)) & 1) == 1)
            nxt = np.where(good, pos * M + (mask & ~(1 << np.maximum(r, 0))), s)
            R[:-1, a] = np.where(good, 10.0, -10.0)
        else:
            nxt = s
        rows.append(s * A + a)
        cols.append(nxt)
        vals.append(np.ones(s.size))
        # observation emitted by the reached state s' (rows s'*A + a)
        if a >= 5:
            i = a - 5
            rx, ry = rocks[i]
            eta = 2.0 ** (-np.hypot(x - rx, y - ry) / half_efficiency)
            good = ((mask >> i) & 1) == 1
            p_good = np.where(good, (1 + eta) / 2, (1 - eta) / 2)
            zr += [s * A + a, s * A + a]
            zc += [np.zeros(s.size, np.int64), np.ones(s.size, np.int64)]
            zv += [p_good, 1 - p_good]
        else:
            zr.append(s * A + a)
            zc.append(np.zeros(s.size, np.int64))
            zv.append(np.ones(s.size))
    ta = np.arange(A)
    rows.append(term * A + ta)
    cols.append(np.full(A, term))
    vals.append(np.ones(A))
    zr.append(term * A + ta)
    zc.append(np.zeros(A, np.int64))
    zv.append(np.ones(A))
    T = _csr(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (S * A, S))
    Z = _csr(np.concatenate(zr), np.concatenate(zc), np.concatenate(zv), (S * A, O))
    b0 = np.zeros(S)
    b0[(start[0] * n + start[1]) * M : (start[0] * n + start[1] + 1) * M] = 1.0 / M
    names = ["north", "south", "east", "west", "sample"] + [f"check{i + 1}" for i in range(k)]
    return TabularPOMDP(T, Z, R, gamma, b0, action_names=names, observation_names=["good", "bad"])


def _tag_cells() -> list[tuple[int, int]]:
    """The 29 cells of Tag: a 10 x 2 corridor (y = 0, 1) and a 3 x 3 room on columns 5-7."""
    cells = [(x, y) for y in range(2) for x in range(10)]
    cells += [(x, y) for y in range(2, 5) for x in range(5, 8)]
    return cells


def tag(*, gamma: float = 0.95, stay_prob: float = 0.2) -> TabularPOMDP:
    """Tag (Pineau, Gordon & Thrun 2003): 870 states, 5 actions, 30 observations.

    The robot and an opponent move on 29 cells (:func:`_tag_cells`). State: (robot cell,
    opponent cell or "tagged"); 29 * 30 = 870. Actions: north, south, east, west, tag. Each move
    costs -1; ``tag`` gives +10 when both are in the same cell (then "tagged", absorbing with
    reward 0) and -10 otherwise. The robot's moves are deterministic (blocked moves stay). The
    opponent stays with ``stay_prob``; otherwise it moves, uniformly among the moves that do not
    bring it closer to the robot in x or in y (a blocked move stays). Observations: the robot's
    cell (0..28), or 29 = "the opponent is in my cell"; the tagged state observes 29.

    Returns
    -------
    TabularPOMDP, sparse; state ``robot * 30 + opponent`` (opponent 29: tagged); initial belief
    robot and opponent uniform over the cells, independent.
    """
    cells = _tag_cells()
    C = len(cells)
    idx = {c: i for i, c in enumerate(cells)}

    def step(i: int, m: int) -> int:
        x, y = cells[i]
        dx, dy = _MOVES[m]
        return idx.get((x + dx, y + dy), i)

    S, A, O = C * (C + 1), 5, C + 1
    rows, cols, vals = [], [], []
    R = np.zeros((S, A))
    zrow = np.zeros(S * A, dtype=np.int64)
    for r in range(C):
        for o in range(C + 1):
            s = r * (C + 1) + o
            for a in range(A):
                if o == C:  # tagged: absorbing
                    rows.append(s * A + a)
                    cols.append(s)
                    vals.append(1.0)
                    continue
                if a == 4 and r == o:
                    rows.append(s * A + a)
                    cols.append(r * (C + 1) + C)
                    vals.append(1.0)
                    R[s, a] = 10.0
                    continue
                R[s, a] = -10.0 if a == 4 else -1.0
                nr = step(r, a) if a < 4 else r
                rx, ry = cells[r]
                ox, oy = cells[o]
                away = [
                    m
                    for m, (dx, dy) in enumerate(_MOVES)
                    if (dx != 0 and dx * (ox - rx) >= 0) or (dy != 0 and dy * (oy - ry) >= 0)
                ]
                dist = {o: stay_prob}
                for m in away:
                    no = step(o, m)
                    dist[no] = dist.get(no, 0.0) + (1.0 - stay_prob) / len(away)
                for no, p in dist.items():
                    rows.append(s * A + a)
                    cols.append(nr * (C + 1) + no)
                    vals.append(p)
    for s in range(S):
        r, o = divmod(s, C + 1)
        zrow[s * A : (s + 1) * A] = C if (o == C or o == r) else r
    T = _csr(np.array(rows), np.array(cols), np.array(vals), (S * A, S))
    Z = _csr(np.arange(S * A), zrow, np.ones(S * A), (S * A, O))
    b0 = np.zeros(S)
    for r in range(C):
        b0[r * (C + 1) : r * (C + 1) + C] = 1.0 / (C * C)
    names = ["north", "south", "east", "west", "tag"]
    return TabularPOMDP(T, Z, R, gamma, b0, action_names=names)


def noisy_maze(
    size: int,
    *,
    gamma: float = 0.95,
    wall_prob: float = 0.2,
    sensor_noise: float = 0.1,
    slip: float = 0.1,
    seed: int = 0,
) -> TabularPOMDP:
    """A navigation maze with noisy wall sensors, of any size and discount.

    A ``size x size`` grid with random walls (each cell a wall with ``wall_prob``; the goal, the
    top-right free cell, is reachable from every free cell kept: cells that cannot reach it are
    dropped). Actions: north, south, east, west; a move goes the intended way with ``1 - slip``,
    else stays (blocked moves stay). Observation: the 4 bits "wall or edge to the N, S, E, W" of
    the reached cell, each flipped independently with ``sensor_noise`` (16 observations).
    Entering the goal gives +1 and restarts uniformly over the free cells (like the
    hallway/MIT navigation files); the initial belief is uniform over the free cells.

    Returns
    -------
    TabularPOMDP, sparse; states are the free cells in row-major order.
    """
    size = int(size)
    if size < 2:
        raise ValueError(f"noisy_maze needs size >= 2, got {size}")
    if not (0.0 <= sensor_noise <= 0.5 and 0.0 <= slip < 1.0 and 0.0 <= wall_prob < 1.0):
        raise ValueError("need 0 <= sensor_noise <= 0.5, 0 <= slip < 1, 0 <= wall_prob < 1")
    rng = np.random.default_rng(seed)
    free = rng.random((size, size)) >= wall_prob
    goal = (size - 1, size - 1)
    free[goal] = True
    # keep the cells connected to the goal (moves are reversible, so reachability is symmetric)
    seen = np.zeros_like(free)
    stack = [goal]
    seen[goal] = True
    while stack:
        x, y = stack.pop()
        for dx, dy in _MOVES:
            u, v = x + dx, y + dy
            if 0 <= u < size and 0 <= v < size and free[u, v] and not seen[u, v]:
                seen[u, v] = True
                stack.append((u, v))
    cells = [(x, y) for x in range(size) for y in range(size) if seen[x, y]]
    idx = {c: i for i, c in enumerate(cells)}
    S, A, O = len(cells), 4, 16
    g = idx[goal]
    start = np.full(S, 1.0 / S)
    rows, cols, vals = [], [], []
    R = np.zeros((S, A))
    bits = np.zeros((S, 4), dtype=np.int64)
    for i, (x, y) in enumerate(cells):
        for m, (dx, dy) in enumerate(_MOVES):
            bits[i, m] = (x + dx, y + dy) not in idx
    for i, (x, y) in enumerate(cells):
        for a, (dx, dy) in enumerate(_MOVES):
            if i == g:  # restart
                rows += [i * A + a] * S
                cols += list(range(S))
                vals += list(start)
                continue
            j = idx.get((x + dx, y + dy), i)
            for t, p in ((j, 1.0 - slip), (i, slip)):
                if p > 0:
                    rows.append(i * A + a)
                    cols.append(t)
                    vals.append(p)
            if j == g:
                R[i, a] = 1.0 - slip
    T = _csr(np.array(rows), np.array(cols), np.array(vals), (S * A, S))
    codes = np.arange(O)
    obits = (codes[:, None] >> np.arange(4)) & 1  # (O, 4)
    flips = (obits[None, :, :] != bits[:, None, :]).sum(axis=2)  # (S, O)
    Zs = sensor_noise**flips * (1.0 - sensor_noise) ** (4 - flips)
    Zfull = np.repeat(Zs, A, axis=0)  # rows s'*A + a
    Z = sp.csr_matrix(Zfull)
    Z.eliminate_zeros()
    return TabularPOMDP(T, Z, R, gamma, start, action_names=["north", "south", "east", "west"])
