"""Cassandra's ``.pomdp`` file format: the writer (the reader is :mod:`samdp.pomdp.fileformat`).

Every array is written exactly (numbers as Python's shortest round-trip ``repr``), so
``read_pomdp(write_pomdp(p))`` reproduces the model; rewards are the expected ``R[s, a]``.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterator

import numpy as np

from .fileformat import KEYWORDS, NAME_RE
from .model import TabularPOMDP

__all__ = ["format_pomdp", "write_pomdp"]


def _safe_names(names: tuple[str, ...] | None, what: str) -> tuple[str, ...] | None:
    if names is None:
        return None
    if all(NAME_RE.match(n) and n not in KEYWORDS for n in names):
        return names
    out: list[str] = []
    for n in names:
        m = re.sub(r"[^A-Za-z0-9_\-]", "_", n)
        if not m or not m[0].isalpha() or m in KEYWORDS:
            m = "n_" + m
        base, k = m, 1
        while m in out or m in names and m != n:
            m, k = f"{base}_{k}", k + 1
        out.append(m)
    warnings.warn(
        f"write_pomdp: some {what} names are not valid .pomdp names (or are keywords); "
        "wrote them renamed: "
        + ", ".join(f"{a!r}->{b!r}" for a, b in zip(names, out, strict=True) if a != b),
        UserWarning,
        stacklevel=3,
    )
    return tuple(out)


def _num(x: float) -> str:
    return repr(float(x))


def _lines(pomdp: TabularPOMDP) -> Iterator[str]:
    S, A, O = pomdp.n_states, pomdp.n_actions, pomdp.n_observations
    sn = _safe_names(pomdp.state_names, "state")
    an = _safe_names(pomdp.action_names, "action")
    on = _safe_names(pomdp.observation_names, "observation")

    def lab(names, i):
        return names[i] if names is not None else str(i)

    yield "# written by samdp.pomdp.write_pomdp; rewards are expected immediate rewards R[s, a]"
    yield f"discount: {_num(pomdp.gamma)}"
    yield "values: reward"
    yield "states: " + (" ".join(sn) if sn is not None else str(S))
    yield "actions: " + (" ".join(an) if an is not None else str(A))
    yield "observations: " + (" ".join(on) if on is not None else str(O))
    yield "start:"
    yield " ".join(_num(x) for x in pomdp.initial_belief)
    yield ""
    for a in range(A):
        Ta = pomdp.T(a)
        for s in range(S):
            lo, hi = Ta.indptr[s], Ta.indptr[s + 1]
            for j, p in zip(Ta.indices[lo:hi], Ta.data[lo:hi], strict=True):
                yield f"T: {lab(an, a)} : {lab(sn, s)} : {lab(sn, int(j))} {_num(p)}"
    yield ""
    Z0 = pomdp.Z(0)
    same = all(np.array_equal(pomdp.Z(a), Z0) for a in range(1, A))
    for a in [None] if same else range(A):
        Za = Z0 if a is None else pomdp.Z(a)
        alab = "*" if a is None else lab(an, a)
        for s, o in zip(*np.nonzero(Za), strict=True):
            yield f"O: {alab} : {lab(sn, int(s))} : {lab(on, int(o))} {_num(Za[s, o])}"
    yield ""
    R = pomdp.R
    for a in range(A):
        for s in np.flatnonzero(R[:, a]):
            yield f"R: {lab(an, a)} : {lab(sn, int(s))} : * : * {_num(R[s, a])}"


def format_pomdp(pomdp: TabularPOMDP) -> str:
    """The ``.pomdp`` text of a POMDP (see :func:`write_pomdp`)."""
    return "\n".join(_lines(pomdp)) + "\n"


def write_pomdp(pomdp: TabularPOMDP, path: str | os.PathLike) -> None:
    """Write a POMDP in Cassandra's ``.pomdp`` format.

    Sparse single entries in a stable order (T by action, state, next state; O by action --
    ``*`` when every action has the same observation matrix --, next state, observation; R by
    action, state), numbers as Python's shortest round-trip ``repr``, so that
    ``read_pomdp(write_pomdp(p))`` reproduces every array exactly. Rewards are written as
    ``R: a : s : * : * R[s, a]`` (the model keeps only expected rewards). Names that are not valid
    in the format, or are keywords, are renamed with a ``UserWarning``; unnamed sets are written
    as counts.
    """
    text = format_pomdp(pomdp)
    with open(os.fspath(path), "w", encoding="utf-8") as fh:
        fh.write(text)
