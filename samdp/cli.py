"""How every ``python -m ...`` command of the package reports a user's mistake: one line, no
traceback.

A command's ``main`` runs its library call through :func:`report_errors`, which turns the
package's own error types (``ValueError`` and its subclasses: damaged files, sweep spec errors,
outputs that exist, a victim lacking what an attack needs) and the expected I/O errors
(``OSError``: a missing file, a folder given for a file, no permission) into
``PROG: error: MESSAGE`` on stderr and exit status 2. Anything else is a bug and keeps its
traceback.

:func:`check_extra` makes every ``python -m samdp.deep.*`` command, ``--help`` included, print one
line saying what to install when the ``[deep]`` extra is missing (it runs from
``samdp/deep/__init__.py``, before any of its modules import torch). No torch here.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable, Sequence

__all__ = ["USER_ERRORS", "error_line", "report_errors", "fail", "launched_module",
           "missing_modules", "check_extra", "DEEP_MODULES"]

#: the errors a command reports as the user's: the package's own (ValueError subclasses) and I/O
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)

#: modules of the ``[deep]`` extra that the deep commands import (import name -> what to install)
DEEP_MODULES = {"torch": "torch", "gymnasium": "gymnasium[mujoco]", "mujoco": "mujoco",
                "yaml": "pyyaml", "tqdm": "tqdm", "threadpoolctl": "threadpoolctl"}


def error_line(e: BaseException) -> str:
    """The message of ``e`` on one line (an ``OSError`` as ``FILE: what is wrong``)."""
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.filename}: {e.strerror}"
    text = str(e) or type(e).__name__
    return " ".join(text.split("\n")) if "\n" in text else text


def fail(prog: str, message: str, status: int = 2) -> int:
    """Print ``PROG: error: MESSAGE`` on stderr; return ``status`` (for ``return fail(...)``)."""
    print(f"{prog}: error: {message}", file=sys.stderr, flush=True)
    return status


def report_errors(prog: str, body: Callable[[], int], status: int = 2,
                  also: tuple[type[BaseException], ...] = (),
                  interrupted: str = "") -> int:
    """``body()``, with :data:`USER_ERRORS` (and the command's own ``also``) reported by
    :func:`fail` (exit status ``status``), and Ctrl-C (``KeyboardInterrupt``) as one line,
    ``PROG: interrupted`` plus ``interrupted`` (what was kept, how to go on), exit status 130."""
    try:
        return body()
    except (*USER_ERRORS, *also) as e:
        return fail(prog, error_line(e), status)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted" + (f"; {interrupted}" if interrupted else ""),
              file=sys.stderr, flush=True)
        return 130


def launched_module(argv: Sequence[str] | None = None) -> str | None:
    """The module of ``python -m MODULE`` that started this interpreter, else None
    (read from ``sys.orig_argv``)."""
    args = list(sys.orig_argv if argv is None else argv)
    i = 1
    while i < len(args):
        a = args[i]
        if a == "-m":
            return args[i + 1] if i + 1 < len(args) else None
        if a.startswith("-m"):
            return a[2:]
        if a == "-c" or a.startswith("-c") or not a.startswith("-") or a == "-":
            return None
        i += 2 if a in ("-X", "-W") else 1  # these take their value as the next argument
    return None


def missing_modules(modules: Sequence[str]) -> list[str]:
    """Those of ``modules`` that cannot be imported (found without importing them)."""
    out = []
    for m in modules:
        try:
            found = importlib.util.find_spec(m) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(m)
    return out


def check_extra(package: str = "samdp.deep", extra: str = "deep",
                modules: dict[str, str] | None = None) -> None:
    """When this interpreter runs ``python -m package...`` and a module of the extra is missing,
    print one line saying what to install and exit with status 1; otherwise do nothing."""
    mod = launched_module()
    if mod is None or not (mod == package or mod.startswith(package + ".")):
        return
    modules = DEEP_MODULES if modules is None else modules
    missing = missing_modules(list(modules))
    if missing:
        names = ", ".join(modules[m] for m in missing)
        print(f"python -m {mod} needs the [{extra}] extra, which is not installed (missing: "
              f"{names}): pip install 'samdp[{extra}]' (in a checkout: pip install -e '.[{extra}]'; "
              "install the pinned torch first, as the README says)", file=sys.stderr)
        raise SystemExit(1)
