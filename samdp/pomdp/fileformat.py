"""Cassandra's ``.pomdp`` file format: the reader (the writer is :mod:`samdp.pomdp.pomdp_writer`).

The format is described at https://pomdp.org/code/pomdp-file-spec.html (grammar:
https://pomdp.org/code/pomdp-file-grammar.html). Supported in full:

* preamble ``discount:``, ``values: reward|cost``, ``states:`` / ``actions:`` / ``observations:``
  given by a count or by a list of names, in any order;
* ``start:`` as a probability vector, a state name or index, ``uniform``; ``start include: ...`` /
  ``start exclude: ...`` (uniform over the listed / the other states); default uniform;
* ``T:``, ``O:`` and ``R:`` entries with ``*`` wildcards, names or indices; single entries, rows,
  whole matrices, and the keywords ``identity`` (T matrices; O when S = O), ``uniform`` (T and O
  rows and matrices) and ``reset`` (a T row equal to the start distribution);
* ``#`` comments anywhere, free line breaks; later entries override earlier ones.

Reading conventions (documented choices):

* **Rewards are reduced at read time** to the expected immediate reward
  ``R[s, a] = sum_{s', o} T[s, a, s'] Z[s', a, o] R(a, s, s', o)`` -- what every value function
  depends on; ``values: cost`` is negated. The ``(s', o)`` detail of a file is not kept, so a
  read -> write -> read round trip is exact on ``R[s, a]`` (the writer writes ``R[s, a]`` only).
* **Row sums.** Published files round probabilities (``0.333333`` x 3), so, as in pomdp-solve, a
  row is accepted when it sums to 1 within ``FORMAT_TOLERANCE = 1e-5``; a row within that
  tolerance but off by more than the model's ``1e-8`` is rescaled to sum to 1 (rows already within
  1e-8 are kept bit for bit). A row further off -- e.g. one that no entry sets, summing to 0 -- is
  an error naming the line, unless ``repair=True``, which fixes it and warns saying exactly what
  was changed (zero T row -> self-loop, zero O row -> uniform, other rows -> rescaled).
"""

from __future__ import annotations

import os
import re
import warnings
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from samdp.pomdp.model import ROW_SUM_TOL, TabularPOMDP

__all__ = [
    "FORMAT_TOLERANCE",
    "KEYWORDS",
    "PomdpFormatError",
    "NAME_RE",
    "PomdpFormatWarning",
    "parse_pomdp",
    "read_pomdp",
]

FORMAT_TOLERANCE = 1e-5
"""Row sums within this of 1 are accepted in files (the tolerance of pomdp-solve's reader)."""

KEYWORDS = frozenset(
    {
        "discount", "values", "states", "actions", "observations", "start", "include",
        "exclude", "reward", "cost", "uniform", "identity", "reset", "T", "O", "R", "E",
    }
)
"""Words a state/action/observation name may not be (the writer renames such names)."""

_TOP = ("discount", "values", "states", "actions", "observations", "start", "T", "O", "R")
_NUMBER_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\Z")
_INT_RE = re.compile(r"\d+\Z")
#: A name of a state, action or observation (the format's identifiers).
NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*\Z")
_TOKEN_RE = re.compile(r":|[^\s:]+")
_DATA_WORDS = ("uniform", "identity", "reset")
_ROLES = {  # what each ':'-separated part of an entry names
    "T": ("actions", "states", "states"),
    "O": ("actions", "states", "observations"),
    "R": ("actions", "states", "states", "observations"),
}
_MAX_DENSE = 200_000_000  # entries of the largest dense array the reader allocates
_DENSE_REWARD_MAX = 20_000_000  # observation-dependent rewards: largest A*S*S*O reduced densely


class _RowStore:
    """The rows ``(a, s)`` of a T or O table as ``{column: value}`` dicts, filled entry by entry
    (later entries override earlier ones): memory proportional to the entries the file sets, not
    to ``A * S * n``. ``line[a, s]`` is the last line that set something in row ``(a, s)``."""

    def __init__(self, A: int, S: int, n: int) -> None:
        self.A, self.S, self.n = A, S, n
        self.rows: list[dict[int, dict[int, float]]] = [{} for _ in range(A)]
        self.line = np.zeros((A, S), dtype=np.int64)

    @staticmethod
    def _each(i, n: int):
        return range(n) if isinstance(i, slice) else (int(i),)

    def set(self, a, s, c, x: float, line: int) -> None:
        """Entry ``(a, s, c) = x``; any of the three may be a ``*`` (a slice)."""
        for aa in self._each(a, self.A):
            ra = self.rows[aa]
            for ss in self._each(s, self.S):
                row = ra.setdefault(ss, {})
                if isinstance(c, slice):
                    row.update(dict.fromkeys(range(self.n), x))
                else:
                    row[int(c)] = x
        self.line[a, s] = line

    def set_row(self, a, s, vec: np.ndarray, line: int) -> None:
        """Row ``(a, s)`` = ``vec`` (n,)."""
        nz = np.flatnonzero(vec)
        d = dict(zip(nz.tolist(), vec[nz].tolist(), strict=True))
        for aa in self._each(a, self.A):
            ra = self.rows[aa]
            for ss in self._each(s, self.S):
                ra[ss] = dict(d)
        self.line[a, s] = line

    def set_matrix(self, a, M: np.ndarray | None, line: int) -> None:
        """Matrix of action(s) ``a`` = ``M`` (S, n); ``None``: the identity."""
        for aa in self._each(a, self.A):
            if M is None:
                self.rows[aa] = {s: {s: 1.0} for s in range(self.S)}
            else:
                for s in range(self.S):
                    self.set_row(aa, s, M[s], line)
        self.line[a] = line

    def sums(self) -> np.ndarray:
        """Row sums (A, S)."""
        out = np.zeros((self.A, self.S))
        for a, ra in enumerate(self.rows):
            for s, row in ra.items():
                out[a, s] = sum(row.values())
        return out

    def csr(self) -> sp.csr_matrix:
        """The table as CSR ``(S*A, n)``, row ``s*A + a`` (the model's layout)."""
        r, c, v = [], [], []
        A = self.A
        for a, ra in enumerate(self.rows):
            for s, row in ra.items():
                r.extend([s * A + a] * len(row))
                c.extend(row.keys())
                v.extend(row.values())
        M = sp.csr_matrix(
            (np.asarray(v, dtype=np.float64), (np.asarray(r, np.int64), np.asarray(c, np.int64))),
            shape=(self.S * A, self.n),
        )
        M.sum_duplicates()
        M.eliminate_zeros()
        M.sort_indices()
        return M


class PomdpFormatError(ValueError):
    """A malformed ``.pomdp`` file: the message names the file, the line and what is wrong.

    Attributes
    ----------
    path : str
        The file (or ``"<string>"``).
    line : int or None
        1-based line number of the offending entry.
    reason : str
        The message without the location prefix.
    """

    def __init__(self, reason: str, *, line: int | None, path: str) -> None:
        self.reason, self.line, self.path = reason, line, path
        where = f"{path}, line {line}" if line is not None else path
        super().__init__(f"{where}: {reason}")


class PomdpFormatWarning(UserWarning):
    """A legal but adjusted ``.pomdp`` file: rows rescaled within the format's rounding
    tolerance, or (with ``repair=True``) rows repaired. One warning per file, saying what."""


class _Tok(NamedTuple):
    text: str
    line: int


# A line that is one whole single-entry ``T: a : s : s' p`` or ``O: a : s' : o p`` (no wildcard):
# the bulk of large generated files. Runs of such lines skip the token-by-token parser (they are
# read as one batch, with the same checks and the same error messages, see ``_Parser.batch``).
_SIMPLE_RE = re.compile(
    r"\s*([TO])\s*:\s*([^\s:*#]+)\s*:\s*([^\s:*#]+)\s*:\s*([^\s:*#]+)\s+"
    r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*\Z"
)
_BATCH = "\x00"  # text of the token standing for a run of simple lines (see ``_tokenize``)


def _tokenize(text: str, batch: bool = True) -> tuple[list[_Tok], dict[int, list[tuple]]]:
    """Tokens of ``text``, and the runs of simple single-entry lines (``_SIMPLE_RE``).

    A run is one token (text ``_BATCH``) at position i in the list, its lines in ``runs[i]`` as
    ``(kind, action, state, column, number, line)``. A simple line is kept in a run only when
    the next non-blank line starts a new entry (a keyword of ``_TOP``), so that data running on
    into the next line is read, and refused, by the ordinary parser. ``batch=False``: no runs
    (every line token by token; the reference the tests compare the runs with).
    """
    toks: list[_Tok] = []
    runs: dict[int, list[tuple]] = {}
    run: list[tuple] = []
    findall = _TOKEN_RE.findall
    simple = _SIMPLE_RE.match if batch else (lambda _: None)

    def flush() -> None:
        if run:
            runs[len(toks)] = run[:]
            toks.append(_Tok(_BATCH, run[0][5]))
            run.clear()

    for i, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("#", 1)[0] if "#" in raw else raw
        m = simple(body)
        if m is not None:
            run.append((*m.groups(), i))
            continue
        parts = findall(body)
        if not parts:
            continue
        if run and parts[0] not in _TOP:
            last = run.pop()
            flush()
            toks.extend([_Tok(t, last[5]) for t in findall(_lines_text(last))])
        flush()
        toks.extend([_Tok(t, i) for t in parts])
    flush()
    return toks, runs


def _lines_text(entry: tuple) -> str:
    kind, a, s, c, x, _ = entry
    return f"{kind} : {a} : {s} : {c} {x}"


def _is_number(t: str) -> bool:
    return _NUMBER_RE.match(t) is not None


class _Parser:
    """One pass over the tokens; dense internal layout ``T[a, s, s']``, ``Z[a, s', o]``."""

    def __init__(self, text: str, path: str, repair: bool, batch: bool = True) -> None:
        self.toks, self.runs = _tokenize(text, batch)
        self.pos = 0
        self.path = path
        self.repair = repair
        self.gamma: float | None = None
        self.cost = False
        self.sizes: dict[str, int] = {}
        self.names: dict[str, tuple[str, ...] | None] = {}
        self.start: np.ndarray | None = None
        self.start_line: int | None = None
        self.reset_used_line: int | None = None
        self.T: _RowStore | None = None
        self.Z: _RowStore | None = None
        self.last_line = {"T": None, "O": None}
        self.r_entries: list[tuple[int, tuple, str, np.ndarray]] = []
        self.text = text  # for quoting a line in an error (split only then)
        self.n_lines = text.count("\n") + 1
        self.rescaled: dict[str, int] = {}
        self.max_dev = 0.0
        self.cache: dict[str, dict[str, int]] = {}

    # ------------------------------------------------------------------ small parsers
    def err(self, reason: str, line: int | None) -> PomdpFormatError:
        return PomdpFormatError(reason, line=line, path=self.path)

    def line_text(self, line: int) -> str:
        """The text of line ``line`` (1-based), stripped, for quoting in a message."""
        lines = self.text.splitlines()
        return lines[line - 1].strip() if 0 < line <= len(lines) else ""

    def stray(self, i: int, after: str | None = None) -> PomdpFormatError:
        """The error for token ``i``, which starts no entry: an unknown keyword (``word:``),
        a keyword missing its ':', or a stray word; ``after``: the entry it follows, when it is
        the surplus of a one-value entry. Names the token's own line and quotes it."""
        t = self.toks[i]
        nxt = self.toks[i + 1] if i + 1 < len(self.toks) else None
        if nxt is not None and nxt.text == ":" and t.text not in _TOP:
            what = f"unknown keyword {t.text + ':'!r}"
        elif t.text in _TOP:
            what = f"{t.text!r} without its ':'"
        else:
            what = f"unexpected {t.text!r}"
            if after is not None:
                what += f" after {after!r}"
        return self.err(
            f"{what} (the line reads {self.line_text(t.line)!r}); an entry starts with one "
            "of discount:, values:, states:, actions:, observations:, start:, T:, O:, R:",
            t.line,
        )

    def peek(self, k: int = 0) -> _Tok | None:
        i = self.pos + k
        return self.toks[i] if i < len(self.toks) else None

    def at_top(self) -> bool:
        t, u = self.peek(), self.peek(1)
        if t is not None and t.text == _BATCH and self.pos in self.runs:
            return True
        if t is None or u is None or t.text not in _TOP:
            return False
        if t.text == "start":
            return u.text in (":", "include", "exclude")
        return u.text == ":"

    def next(self, what: str, line: int) -> _Tok:
        t = self.peek()
        if t is None:
            raise self.err(f"file ends while reading {what}", line)
        if t.text == _BATCH and self.pos in self.runs:
            self._unbatch()
            t = self.peek()
        self.pos += 1
        return t

    def _unbatch(self) -> None:
        """Put the run at the current position back as ordinary tokens (an unfinished entry
        before it reads on into its first line, as it would without runs)."""
        run = self.runs.pop(self.pos)
        toks = [_Tok(t, e[5]) for e in run for t in _TOKEN_RE.findall(_lines_text(e))]
        self.toks[self.pos : self.pos + 1] = toks
        shift = len(toks) - 1
        self.runs = {(i + shift if i > self.pos else i): r for i, r in self.runs.items()}

    def expect_colon(self, after: str, line: int) -> None:
        t = self.next(f"':' after {after!r}", line)
        if t.text != ":":
            raise self.err(f"expected ':' after {after!r}, found {t.text!r}", t.line)

    def data(self, names: bool = False) -> list[_Tok]:
        """The tokens up to the next entry: numbers and matrix keywords (or any, for names)."""
        out = []
        while self.peek() is not None and not self.at_top():
            t = self.toks[self.pos]
            if not names and not _is_number(t.text) and t.text not in _DATA_WORDS:
                break
            u = self.peek(1)
            if u is not None and u.text == ":":
                break  # "word :" starts an entry (an unknown keyword): never data
            out.append(t)
            self.pos += 1
        return out

    # ------------------------------------------------------------------ driver
    def parse(self) -> TabularPOMDP:
        while self.pos < len(self.toks):
            if self.pos in self.runs:
                self.batch(self.runs[self.pos])
                self.pos += 1
                continue
            if not self.at_top():
                raise self.stray(self.pos)
            key = self.toks[self.pos]
            self.pos += 1
            if key.text == "start":
                self.parse_start(key)
                continue
            self.pos += 1  # the ':'
            if key.text == "discount":
                self.parse_discount(key)
            elif key.text == "values":
                self.parse_values(key)
            elif key.text in ("states", "actions", "observations"):
                self.parse_names(key)
            else:
                self.parse_entry(key)
        return self.finish()

    # ------------------------------------------------------------------ preamble
    def surplus(self, vals: list[_Tok], key: _Tok) -> None:
        """Refuse what follows the one value of ``key`` (read by :meth:`data` just now),
        naming the line of the first surplus token: a word after ``values: reward`` is an entry
        gone wrong there, not a wrong value on the ``values:`` line."""
        if len(vals) > 1:
            raise self.stray(self.pos - len(vals) + 1, after=f"{key.text}: {vals[0].text}")

    def parse_discount(self, key: _Tok) -> None:
        vals = self.data(names=True)
        if len(vals) > 1 and _is_number(vals[0].text) and not _is_number(vals[1].text):
            self.surplus(vals, key)
        if len(vals) != 1 or not _is_number(vals[0].text):
            got = " ".join(v.text for v in vals) or "nothing"
            raise self.err(f"discount: expects one number, got {got!r}", key.line)
        g = float(vals[0].text)
        if not 0.0 <= g <= 1.0:  # also rejects an overflowing "1e400"
            raise self.err(f"discount must be in [0, 1], got {g}", key.line)
        self.gamma = g

    def parse_values(self, key: _Tok) -> None:
        vals = self.data(names=True)
        if vals and vals[0].text in ("reward", "cost"):
            self.surplus(vals, key)
        if len(vals) != 1 or vals[0].text not in ("reward", "cost"):
            got = " ".join(v.text for v in vals) or "nothing"
            raise self.err(f"values: expects 'reward' or 'cost', got {got!r}", key.line)
        self.cost = vals[0].text == "cost"

    def parse_names(self, key: _Tok) -> None:
        what = key.text
        if self.T is not None:
            raise self.err(f"{what}: must come before the T:/O:/R: entries", key.line)
        if what in self.sizes:
            raise self.err(f"{what}: is declared twice", key.line)
        vals = self.data(names=True)
        if not vals:
            raise self.err(f"{what}: expects a count or a list of names, got nothing", key.line)
        if _INT_RE.match(vals[0].text):
            self.surplus(vals, key)
        if len(vals) == 1 and _INT_RE.match(vals[0].text):
            n = int(vals[0].text)
            if n <= 0:
                raise self.err(f"{what}: the count must be positive, got {n}", key.line)
            self.sizes[what], self.names[what] = n, None
            return
        names = []
        for v in vals:
            if not NAME_RE.match(v.text) or v.text in KEYWORDS:
                raise self.err(
                    f"{what}: {v.text!r} is not a valid name (a letter, then letters, digits, "
                    "'_' or '-'; not a keyword) nor a single count",
                    v.line,
                )
            if v.text in names:
                raise self.err(f"{what}: the name {v.text!r} appears twice", v.line)
            names.append(v.text)
        self.sizes[what], self.names[what] = len(names), tuple(names)

    def need_sizes(self, line: int) -> tuple[int, int, int]:
        missing = [w for w in ("states", "actions", "observations") if w not in self.sizes]
        if missing:
            raise self.err(
                f"{', '.join(m + ':' for m in missing)} must be declared before this entry", line
            )
        return self.sizes["states"], self.sizes["actions"], self.sizes["observations"]

    def index(self, what: str, tok: _Tok, wildcard: bool = True) -> int | slice:
        t = tok.text
        if t == "*" and wildcard:
            return slice(None)
        n = self.sizes[what]
        if _INT_RE.match(t):
            i = int(t)
            if i >= n:
                raise self.err(f"{what[:-1]} index {i} is out of range 0..{n - 1}", tok.line)
            return i
        names = self.names[what]
        if names is not None and t in names:
            return names.index(t)
        known = ""
        if names is not None:
            known = f" (known: {', '.join(names[:8])}{', ...' if n > 8 else ''})"
        raise self.err(f"unknown {what[:-1]} {t!r}{known}", tok.line)

    def parse_start(self, key: _Tok) -> None:
        S = self.need_sizes(key.line)[0]
        if self.reset_used_line is not None:
            raise self.err(
                f"start: comes after a 'reset' row (line {self.reset_used_line}) that used the "
                "default uniform start; declare start: first",
                key.line,
            )
        t = self.next("start:", key.line)
        mode = "vector"
        if t.text in ("include", "exclude"):
            mode = t.text
            self.expect_colon(f"start {mode}", t.line)
        elif t.text != ":":
            raise self.err(
                f"expected ':' or include/exclude after 'start', found {t.text!r}", t.line
            )
        vals = self.data(names=True)
        if not vals:
            raise self.err("start: expects a distribution, a state, or 'uniform'", key.line)
        if mode == "vector" and len(vals) > 1 and not _is_number(vals[0].text) and (
            vals[0].text == "uniform" or vals[1].line > vals[0].line
        ):
            self.surplus(vals, _Tok("start", key.line))
        b = np.zeros(S)
        if mode in ("include", "exclude"):
            idx = sorted({self._state_index(v) for v in vals})
            chosen = np.zeros(S, dtype=bool)
            chosen[idx] = True
            if mode == "exclude":
                chosen = ~chosen
            if not chosen.any():
                raise self.err("start exclude: excludes every state", key.line)
            b[chosen] = 1.0 / chosen.sum()
        elif len(vals) == 1 and vals[0].text == "uniform":
            b[:] = 1.0 / S
        elif len(vals) == 1 and S == 1 and vals[0].text == "0":
            b[0] = 1.0  # "start: 0" with one state: the state index, not a zero vector
        elif len(vals) == 1 and (
            not _is_number(vals[0].text) or (S > 1 and _INT_RE.match(vals[0].text))
        ):
            b[self._state_index(vals[0])] = 1.0
        else:
            b = self.numbers(vals, S, "start: distribution over the states", key.line, prob=True)
        self.start, self.start_line = b, key.line

    def _state_index(self, tok: _Tok) -> int:
        return int(self.index("states", tok, wildcard=False))  # never a slice here

    def numbers(
        self, vals: list[_Tok], n: int, what: str, line: int, prob: bool
    ) -> np.ndarray:
        if len(vals) != n:
            bad = next((v for v in vals if not _is_number(v.text)), None)
            if bad is not None:
                raise self.err(f"unexpected {bad.text!r} in {what} (expected numbers)", bad.line)
            raise self.err(f"{what} expects {n} number(s), got {len(vals)}", line)
        out = np.empty(n)
        for k, v in enumerate(vals):
            if not _is_number(v.text):
                raise self.err(f"unexpected {v.text!r} in {what} (expected a number)", v.line)
            x = float(v.text)
            if not np.isfinite(x):
                raise self.err(f"number {v.text} in {what} overflows a double", v.line)
            if prob and not (0.0 <= x <= 1.0 + FORMAT_TOLERANCE):
                raise self.err(f"probability {v.text} in {what} is outside [0, 1]", v.line)
            out[k] = x
        return out

    # ------------------------------------------------------------------ T / O / R
    def alloc(self, line: int) -> None:
        if self.T is not None:
            return
        S, A, O = self.need_sizes(line)
        self.T = _RowStore(A, S, S)
        self.Z = _RowStore(A, S, O)

    def parse_entry(self, key: _Tok) -> None:
        self.alloc(key.line)
        S, A, O = self.need_sizes(key.line)
        kind = key.text
        n_parts = 4 if kind == "R" else 3
        spec = [self.next(f"the action of {kind}:", key.line)]
        while len(spec) < n_parts and self.peek() is not None and self.peek().text == ":":
            self.pos += 1
            spec.append(self.next(f"{kind}: entry", key.line))
        if self.peek() is not None and self.peek().text == ":":
            raise self.err(f"{kind}: entry has too many ':'-separated parts", self.peek().line)
        idx = tuple(self.index(r, t) for r, t in zip(_ROLES[kind], spec, strict=False))
        vals = self.data()
        label = f"{kind}: " + " : ".join(t.text for t in spec)
        line = key.line
        if kind == "T":
            self.entry_T(idx, vals, label, line, S)
        elif kind == "O":
            self.entry_O(idx, vals, label, line, S, O)
        else:
            self.entry_R(idx, vals, label, line, S, O)

    def batch(self, run: list[tuple]) -> None:
        """Entries ``T: a : s : s' p`` / ``O: a : s' : o p`` of a run of simple lines, in order.

        Indices and numbers go through fast look-ups; anything they do not accept (an index out
        of range or unknown, a probability outside [0, 1]) is handed to the ordinary parser for
        that line, which raises its usual error.
        """
        line0 = run[0][5]
        self.alloc(line0)
        S, A, O = self.need_sizes(line0)
        look = {w: self._lookup(w) for w in ("actions", "states", "observations")}
        la, ls, lo = look["actions"], look["states"], look["observations"]
        top = 1.0 + FORMAT_TOLERANCE
        stores = {"T": (self.T, ls), "O": (self.Z, lo)}
        last = {}
        for entry in run:
            kind, a_t, s_t, c_t, x_t, line = entry
            M, lc = stores[kind]
            a, s, c = la.get(a_t), ls.get(s_t), lc.get(c_t)
            x = float(x_t)
            if a is None or s is None or c is None or not (0.0 <= x <= top):
                self._slow_entry(entry)  # raises, or reads a legal entry the look-ups missed
                continue
            row = M.rows[a].get(s)
            if row is None:
                row = M.rows[a][s] = {}
            row[c] = x
            M.line[a, s] = line
            last[kind] = line
        for kind, line in last.items():
            self.last_line[kind] = max(self.last_line[kind] or 0, line)

    def _lookup(self, what: str) -> dict[str, int]:
        """Index of every plain spelling of a ``what`` (decimal index or name)."""
        if what not in self.cache:
            n, names = self.sizes[what], self.names[what]
            d = {str(i): i for i in range(n)}
            if names is not None:
                d.update((nm, i) for i, nm in enumerate(names) if nm not in d)
            self.cache[what] = d
        return self.cache[what]

    def _slow_entry(self, entry: tuple) -> None:
        """Parse one simple line with the ordinary parser (for its checks and messages)."""
        line = entry[5]
        toks, pos = self.toks, self.pos
        self.toks = [_Tok(t, line) for t in _TOKEN_RE.findall(_lines_text(entry))]
        self.pos = 2  # after "T :" (or "O :"), as the main loop leaves it
        try:
            self.parse_entry(self.toks[0])
        finally:
            self.toks, self.pos = toks, pos

    def _keyword(self, vals: list[_Tok]) -> str | None:
        if len(vals) == 1 and vals[0].text in ("uniform", "identity", "reset"):
            return vals[0].text
        return None

    def entry_T(self, idx, vals, label, line, S) -> None:
        kw = self._keyword(vals)
        a = idx[0]
        if len(idx) == 3:
            (x,) = self.numbers(vals, 1, label, line, prob=True)
            self.T.set(a, idx[1], idx[2], float(x), line)
        elif len(idx) == 2:
            if kw == "uniform":
                row = np.full(S, 1.0 / S)
            elif kw == "reset":
                if self.start is None:
                    self.reset_used_line = line
                    row = np.full(S, 1.0 / S)
                else:
                    row = self.start
            elif kw == "identity":
                raise self.err(f"'identity' is for whole matrices, not the row {label}", line)
            else:
                row = self.numbers(vals, S, f"{label} (a row over next states)", line, prob=True)
            self.T.set_row(a, idx[1], row, line)
        else:
            if kw == "uniform":
                self._dense_ok(S * S, label, line)
                M = np.full((S, S), 1.0 / S)
            elif kw == "identity":
                M = None
            elif kw == "reset":
                raise self.err(f"'reset' is for rows (T: a : s reset), not {label}", line)
            else:
                M = self.numbers(vals, S * S, f"{label} (an S x S matrix)", line, prob=True)
                M = M.reshape(S, S)
            self.T.set_matrix(a, M, line)
        self.last_line["T"] = line

    def _dense_ok(self, n: int, label: str, line: int) -> None:
        if n > _MAX_DENSE:
            raise self.err(f"{label}: a dense matrix of {n} entries is too large to read", line)

    def entry_O(self, idx, vals, label, line, S, O) -> None:
        kw = self._keyword(vals)
        a = idx[0]
        if kw == "reset":
            raise self.err(f"'reset' is only meaningful for T: rows, not {label}", line)
        if len(idx) == 3:
            (x,) = self.numbers(vals, 1, label, line, prob=True)
            self.Z.set(a, idx[1], idx[2], float(x), line)
        elif len(idx) == 2:
            if kw == "uniform":
                row = np.full(O, 1.0 / O)
            elif kw == "identity":
                raise self.err(f"'identity' is for whole matrices, not the row {label}", line)
            else:
                row = self.numbers(vals, O, f"{label} (a row over observations)", line, prob=True)
            self.Z.set_row(a, idx[1], row, line)
        else:
            if kw == "uniform":
                self._dense_ok(S * O, label, line)
                M = np.full((S, O), 1.0 / O)
            elif kw == "identity":
                if S != O:
                    raise self.err(
                        f"'identity' in {label} needs as many observations as states", line
                    )
                M = None
            else:
                M = self.numbers(vals, S * O, f"{label} (an S x O matrix)", line, prob=True)
                M = M.reshape(S, O)
            self.Z.set_matrix(a, M, line)
        self.last_line["O"] = line

    def entry_R(self, idx, vals, label, line, S, O) -> None:
        if len(idx) < 2:
            raise self.err(f"{label}: an R: entry needs at least 'action : start-state'", line)
        if any(v.text in ("uniform", "identity", "reset") for v in vals):
            raise self.err(f"{label}: rewards take numbers, not keywords", line)
        if len(idx) == 4:
            data = self.numbers(vals, 1, label, line, prob=False)
        elif len(idx) == 3:
            data = self.numbers(vals, O, f"{label} (a row over observations)", line, prob=False)
        else:
            data = self.numbers(vals, S * O, f"{label} (an S x O matrix)", line, prob=False)
            data = data.reshape(S, O)
        self.r_entries.append((line, idx, label, data))

    # ------------------------------------------------------------------ assembly
    def _rows(self, M: _RowStore, kind: str, repairs: list[str]) -> None:
        """Check/rescale the rows of ``M`` in place; ``M.line[a, s]``: last line setting it."""
        sn, an = self.names["states"], self.names["actions"]
        where = M.line
        sums = M.sums()
        bad = np.abs(sums - 1.0) > FORMAT_TOLERANCE
        if bad.any() and not self.repair:
            a, s = (int(i) for i in np.argwhere(bad)[0])
            line = int(where[a, s]) or None
            head = "T" if kind == "transition" else "O"
            if line:
                setter = f"last set on line {line}"
            elif self.last_line[head] is not None:
                setter = (
                    f"no {head}: entry sets it; the {head}: entries end on line "
                    f"{self.last_line[head]}"
                )
            else:
                setter = f"the file has no {head}: entries"
            if line is None:
                line = self.last_line[head] or self.n_lines
            state_word = "s" if kind == "transition" else "s'"
            raise self.err(
                f"{kind} row {head}: {_nm(an, a)} : {_nm(sn, s)} ({state_word}={s}, a={a}) sums "
                f"to {sums[a, s]:.10g}, not 1 (tolerance {FORMAT_TOLERANCE}; {setter}); "
                f"{int(bad.sum())} such row(s) in all. Pass repair=True to accept the file with "
                "explicit repairs",
                line,
            )
        fixed_zero, fixed_scale = [], []
        for a, s in np.argwhere(bad):
            row = M.rows[a].setdefault(int(s), {})
            if sums[a, s] <= 0.0:
                row.clear()
                if kind == "transition":
                    row[int(s)] = 1.0
                else:
                    row.update(dict.fromkeys(range(M.n), 1.0 / M.n))
                fixed_zero.append(f"(a={_nm(an, a)}, s={_nm(sn, s)})")
            else:
                for j in row:
                    row[j] /= sums[a, s]
                fixed_scale.append(f"(a={_nm(an, a)}, s={_nm(sn, s)}, sum {sums[a, s]:.6g})")
        if fixed_zero:
            how = "self-loops" if kind == "transition" else "uniform over observations"
            repairs.append(
                f"made {len(fixed_zero)} {kind} row(s) that sum to 0 {how}: "
                + ", ".join(fixed_zero)
            )
        if fixed_scale:
            repairs.append(
                f"rescaled {len(fixed_scale)} {kind} row(s) to sum to 1: " + ", ".join(fixed_scale)
            )
        # rounding in published files: rescale rows within the format's tolerance
        off = (np.abs(sums - 1.0) > ROW_SUM_TOL) & ~bad
        if off.any():
            self.rescaled[kind] = int(off.sum())
            self.max_dev = max(self.max_dev, float(np.abs(sums[off] - 1.0).max()))
            for a, s in np.argwhere(off):
                row = M.rows[a][int(s)]
                for j in row:
                    row[j] /= sums[a, s]

    def finish(self) -> TabularPOMDP:
        if self.gamma is None:
            raise self.err("no 'discount:' given", None)
        S, A, O = self.need_sizes(self.n_lines)
        self.alloc(self.n_lines)
        repairs: list[str] = []
        self._rows(self.T, "transition", repairs)
        self._rows(self.Z, "observation", repairs)
        T, Z = self.T.csr(), self.Z.csr()
        b0 = np.full(S, 1.0 / S) if self.start is None else self.start.copy()
        total = b0.sum()
        if abs(total - 1.0) > FORMAT_TOLERANCE:
            if not self.repair or total <= 0.0:
                raise self.err(
                    f"start: distribution sums to {total:.10g}, not 1 (tolerance "
                    f"{FORMAT_TOLERANCE})",
                    self.start_line,
                )
            repairs.append(f"rescaled the start distribution (sum {total:.6g}) to sum to 1")
            b0 /= total
        elif abs(total - 1.0) > ROW_SUM_TOL:
            self.rescaled["start"] = 1
            self.max_dev = max(self.max_dev, abs(total - 1.0))
            b0 /= total
        R = self.rewards(S, A, O, T, Z)
        if self.cost:
            R = -R
        # stacklevel 4: finish <- parse <- read_pomdp/parse_pomdp <- the caller
        if self.rescaled:
            what = " and ".join(
                f"{n} {k} row(s)" if k != "start" else "the start distribution"
                for k, n in self.rescaled.items()
            )
            warnings.warn(
                f"{self.path}: rescaled to sum to 1: {what}, which summed to 1 only within the "
                f"format's tolerance {FORMAT_TOLERANCE} (max deviation {self.max_dev:.3g})",
                PomdpFormatWarning,
                stacklevel=4,
            )
        if repairs:
            warnings.warn(
                f"{self.path}: repaired (repair=True): " + "; ".join(repairs),
                PomdpFormatWarning,
                stacklevel=4,
            )
        try:
            return TabularPOMDP(
                T,
                Z,
                R,
                self.gamma,
                b0,
                self.names["states"],
                self.names["actions"],
                self.names["observations"],
            )
        except ValueError as e:  # should not happen after the checks above; keep the location
            raise self.err(str(e), None) from e

    def rewards(self, S: int, A: int, O: int, T: sp.csr_matrix, Z: sp.csr_matrix) -> np.ndarray:
        """Apply the R: entries in order (later overrides) and reduce to ``R[s, a]``.

        ``T`` and ``Z`` are the CSR tables (rows ``s*A + a``). The reward table is kept only as
        detailed as the entries need: ``(A, S)`` when no entry names an end state or
        observation; per-row overrides of single end states (sparse) when none names an
        observation; else dense ``(A, S, S, O)``, for problems up to ``_DENSE_REWARD_MAX``.
        """
        def star(i) -> bool:
            return isinstance(i, slice)

        entries = self.r_entries
        if all(len(idx) == 4 and star(idx[2]) and star(idx[3]) for _, idx, _, _ in entries):
            R2 = np.zeros((A, S))
            for _, idx, _, data in entries:
                R2[idx[0], idx[1]] = data[0]
            return R2.T.copy()
        if all(len(idx) == 4 and star(idx[3]) for _, idx, _, _ in entries):
            # base[a, s] for "s' = *", then overrides {s': value} per row (a, s)
            base = np.zeros((A, S))
            over: dict[tuple[int, int], dict[int, float]] = {}
            each = _RowStore._each
            for _, idx, _, data in entries:
                if star(idx[2]):
                    base[idx[0], idx[1]] = data[0]
                    for a in each(idx[0], A):
                        for s in each(idx[1], S):
                            over.pop((a, s), None)
                else:
                    for a in each(idx[0], A):
                        for s in each(idx[1], S):
                            over.setdefault((a, s), {})[int(idx[2])] = float(data[0])
            R = base.T.copy()  # rows of T sum to 1
            for (a, s), d in over.items():
                row = T.getrow(s * A + a)
                vals = dict(zip(row.indices.tolist(), row.data.tolist(), strict=True))
                R[s, a] += sum(vals.get(t, 0.0) * (v - base[a, s]) for t, v in d.items())
            return R
        if A * S * S * O > _DENSE_REWARD_MAX:
            raise self.err(
                "rewards depend on the observation and the problem is too large for the dense "
                f"reward reduction (A*S*S*O = {A * S * S * O} > {_DENSE_REWARD_MAX})",
                entries[0][0],
            )
        R4 = np.zeros((A, S, S, O))
        for _, idx, _, data in entries:
            if len(idx) == 4:
                R4[idx[0], idx[1], idx[2], idx[3]] = data[0]
            elif len(idx) == 3:
                R4[idx[0], idx[1], idx[2], :] = data
            else:
                R4[idx[0], idx[1], :, :] = data
        Td = T.toarray().reshape(S, A, S).transpose(1, 0, 2)
        Zd = Z.toarray().reshape(S, A, O).transpose(1, 0, 2)
        return np.einsum("ast,ato,asto->sa", Td, Zd, R4)


def _nm(names: tuple[str, ...] | None, i) -> str:
    i = int(i)
    return names[i] if names is not None else str(i)


# ---------------------------------------------------------------------- public reading
def parse_pomdp(text: str, *, path: str = "<string>", repair: bool = False) -> TabularPOMDP:
    """Parse the text of a ``.pomdp`` file (see :func:`read_pomdp`)."""
    return _Parser(text, path, repair).parse()


def read_pomdp(path: str | os.PathLike, repair: bool = False) -> TabularPOMDP:
    """Read a POMDP in Cassandra's ``.pomdp`` format.

    Parameters
    ----------
    path : str or PathLike
    repair : bool
        Accept rows that do not sum to 1 (beyond the format's 1e-5 rounding tolerance), fixing
        them and warning (``UserWarning``) with the list of what was changed: a zero transition
        row becomes a self-loop, a zero observation row uniform, any other bad row is rescaled.

    Returns
    -------
    TabularPOMDP
        Sparse transitions CSR ``(S*A, S)`` and observations CSR ``(S*A, O)`` (rows ``s*A + a``;
        ``transitions_dense()`` / ``observations_dense()`` give the dense arrays of small
        problems); rewards reduced to the expectation ``R[s, a]`` (module docstring); names when
        the file gives names. The reader keeps only the entries the file sets, so its memory
        follows the file's nonzeros (its speed on a 12,545-state RockSample file:
        bench/RESULTS.md).

    Raises
    ------
    PomdpFormatError
        (a ``ValueError``) naming the file, the line and what is wrong: unknown names, wrong
        counts of numbers, probabilities outside [0, 1], rows not summing to 1, a missing
        preamble item, unknown keywords and stray words (named on their own line, quoted).
    """
    p = os.fspath(path)
    with open(p, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    return _Parser(text, os.path.basename(p), repair).parse()
