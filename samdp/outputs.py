"""The one rule for outputs: a result is never overwritten, nor mixed with another run's.

Every command and library function of the package that writes results applies it through this
module (it needs no torch, so ``gridworld/`` and ``paper_figs/`` use it too):

- an output *folder* the command owns (a training run, an attack's folder, a sweep) must be
  missing or empty; a non-empty one is refused by :func:`claim_dir`, with a message naming it and
  the two ways on: ``--resume`` (where the command can continue what is there) or ``--overwrite``;
- an output *file* (``evaluate --out FILE``, a figure) must not exist; an existing one is refused
  by :func:`claim_file` the same way;
- ``--overwrite`` deletes nothing: :func:`set_aside` renames the old folder or file to
  ``NAME.replaced-<time>`` beside it, and the new result is written under the old name.

:func:`check_dir` and :func:`check_file` are the same checks without side effects, for refusing a
request before any work starts; :func:`claim_dir` and :func:`claim_file` check, set aside when
asked, and create the folder. :func:`staged_files` applies the file rule to the files a script
writes into a shared folder (a figure into ``paper_figs/``).
"""

from __future__ import annotations

import filecmp
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

__all__ = ["OutputExistsError", "check_dir", "check_file", "claim_dir", "claim_file",
           "set_aside", "is_empty_dir", "staged_files", "REPLACED_MARK", "OVERWRITE_HELP"]

#: the part of a set-aside name before its time: ``NAME.replaced-20250101-120000``
REPLACED_MARK = ".replaced-"


class OutputExistsError(ValueError):
    """An output folder is not empty, or an output file exists (or one is the other's kind).

    Attributes
    ----------
    path : Path
        The folder or file at fault.
    """

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = Path(path)
        super().__init__(message)


def is_empty_dir(path: str | Path) -> bool:
    """Whether ``path`` is a folder with nothing in it."""
    p = Path(path)
    return p.is_dir() and next(p.iterdir(), None) is None


def set_aside(path: str | Path) -> Path:
    """Rename ``path`` (a file or a folder) to ``NAME.replaced-<YYYYmmdd-HHMMSS>`` beside it
    (``-2``, ``-3``, ... appended if that name is taken) and return the new path. Nothing is
    deleted."""
    p = Path(path)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    target = p.with_name(f"{p.name}{REPLACED_MARK}{stamp}")
    n = 2
    while target.exists():
        target = p.with_name(f"{p.name}{REPLACED_MARK}{stamp}-{n}")
        n += 1
    os.replace(p, target)
    return target


def _check_ancestors(p: Path) -> None:
    """``OutputExistsError`` when the nearest existing folder above ``p`` is in fact a file."""
    for a in p.parents:
        if a.exists():
            if not a.is_dir():
                raise OutputExistsError(a, f"{a} is a file, so {p} cannot be written there; "
                                           "choose another output")
            return


def _ways_on(resume: str | None) -> str:
    if resume:
        return (f"use {resume} to continue what is there, or --overwrite to set it aside "
                f"(renamed NAME{REPLACED_MARK}<time>, nothing deleted), or choose another output")
    return (f"use --overwrite to set it aside (renamed NAME{REPLACED_MARK}<time>, nothing "
            "deleted), or choose another output")


def check_dir(path: str | Path, *, overwrite: bool = False, resume: bool = False,
              resume_option: str | None = "--resume", what: str = "output folder") -> None:
    """Refuse ``path`` as an output folder unless it is missing or empty (or ``resume`` or
    ``overwrite`` says what to do with what is there); nothing is changed.

    Parameters
    ----------
    path : path
        The folder.
    overwrite : bool
        What is there will be set aside (:func:`claim_dir`).
    resume : bool
        What is there will be continued (the caller checks that it can be).
    resume_option : str or None
        How the user asks to continue (named in the message); None where nothing can be
        continued.
    what : str
        What the folder is, for the message.

    Raises
    ------
    OutputExistsError
        ``path`` is a file, or a non-empty folder without ``resume`` or ``overwrite``.
    """
    p = Path(path)
    _check_ancestors(p)
    if p.exists() and not p.is_dir():
        if overwrite:
            return
        raise OutputExistsError(p, f"{p} is a file, not a folder: the {what} must be a folder "
                                   f"(missing or empty); {_ways_on(None)}")
    if p.is_dir() and not is_empty_dir(p) and not (resume or overwrite):
        raise OutputExistsError(p, f"the {what} {p} is not empty (it holds "
                                   f"{_contents(p)}); {_ways_on(resume_option)}")


def check_file(path: str | Path, *, overwrite: bool = False, what: str = "output file") -> None:
    """Refuse ``path`` as an output file if it exists (unless ``overwrite``) or is a folder;
    nothing is changed. Raises :class:`OutputExistsError`."""
    p = Path(path)
    if p.is_dir():
        raise OutputExistsError(p, f"{p} is a folder, not a file: the {what} must be a file "
                                   "path; choose another one")
    if p.exists() and not overwrite:
        raise OutputExistsError(p, f"the {what} {p} exists already; {_ways_on(None)}")
    _check_ancestors(p)


def claim_dir(path: str | Path, *, overwrite: bool = False, resume: bool = False,
              resume_option: str | None = "--resume", what: str = "output folder") -> Path:
    """:func:`check_dir`, then (with ``overwrite`` and something there) :func:`set_aside`, then
    create the folder; returns it. With ``resume`` what is there is kept as it is."""
    p = Path(path)
    check_dir(p, overwrite=overwrite, resume=resume, resume_option=resume_option, what=what)
    if overwrite and not resume and p.exists() and not is_empty_dir(p):
        set_aside(p)
    p.mkdir(parents=True, exist_ok=True)
    return p


def claim_file(path: str | Path, *, overwrite: bool = False, what: str = "output file") -> Path:
    """:func:`check_file`, then (with ``overwrite`` and a file there) :func:`set_aside`, then
    create the file's folder; returns the path (the file is not created)."""
    p = Path(path)
    check_file(p, overwrite=overwrite, what=what)
    if p.exists():
        set_aside(p)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _contents(p: Path, n: int = 3) -> str:
    names = sorted(x.name for x in p.iterdir())
    shown = ", ".join(names[:n])
    return shown + (f" and {len(names) - n} more" if len(names) > n else "")


#: ``--overwrite``'s help in a command writing through :func:`staged_files` with
#: ``same_bytes_ok`` (the figure and table scripts)
OVERWRITE_HELP = ("replace output files whose content changes: the old file is set aside as "
                  "NAME.replaced-<time> (nothing deleted); without it such a file is refused and "
                  "nothing is written. A file re-rendered with the same bytes is left as it is")


@contextmanager
def staged_files(paths: Sequence[str | Path], *, overwrite: bool = False,
                 same_bytes_ok: bool = False) -> Iterator[dict[Path, Path]]:
    """The output rule for files written into a shared folder (a figure script's PNG, PDF and
    JSON beside other files).

    Every one of ``paths`` is checked first (:func:`check_file`: one that exists is refused
    unless ``overwrite`` or ``same_bytes_ok``); the body writes each into the staging path this
    yields for it (same file name, in a hidden folder beside it); when the body returns, each
    staged file is moved into place. An old file with the same bytes is left as it is
    (regenerating an identical figure changes nothing); an old file that differs is set aside
    (:func:`set_aside`) with ``overwrite``, and without it (``same_bytes_ok``: the script's
    output is deterministic, so a re-run normally gives the same bytes) nothing at all is moved
    and the differing files are refused. When the body raises, nothing is moved.

    Raises
    ------
    OutputExistsError
        A path is a folder or lies under a file, or (without ``overwrite`` and
        ``same_bytes_ok``) exists: before the body runs. With ``same_bytes_ok`` and without
        ``overwrite``: a new file differs from the existing one (after the body, nothing moved).
    """
    targets = [Path(p) for p in paths]
    for p in targets:
        check_file(p, overwrite=overwrite or same_bytes_ok)
    for p in targets:
        p.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".staged-", dir=targets[0].parent if targets
                                     else None) as d:
        staged = {p: Path(d) / str(i) / p.name for i, p in enumerate(targets)}
        for f in staged.values():
            f.parent.mkdir()
        yield staged
        ready = {p: f for p, f in staged.items() if f.exists()}
        same = {p for p, f in ready.items()
                if p.is_file() and filecmp.cmp(p, f, shallow=False)}
        differ = [p for p in ready if p.exists() and p not in same]
        if differ and not overwrite:
            raise OutputExistsError(differ[0], f"the output file{'s' if len(differ) > 1 else ''} "
                                    f"{', '.join(map(str, differ))} exist{'' if len(differ) > 1 else 's'} "
                                    "already and the new one differs (nothing was written); "
                                    f"{_ways_on(None)}")
        for p, f in ready.items():
            if p in same:
                continue
            if p.exists():
                set_aside(p)
            shutil.move(f, p)
