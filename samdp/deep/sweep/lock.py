"""One sweep per output folder at a time: :class:`SweepLock`, a lock file holding the owner's pid."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ["SweepBusyError", "SweepLock"]


class SweepBusyError(RuntimeError):
    """Another live driver holds the lock of the sweep directory."""


class SweepLock:
    """``OUT/sweep.lock`` with the driver's pid: two drivers on one directory would race.

    A context manager; entering raises :class:`SweepBusyError` (a ``RuntimeError``) while
    another live process holds the lock (a lock left by a killed process is taken over).
    Everything that writes trial records into
    a sweep directory (the sweep, :mod:`~samdp.deep.sweep.remeasure`,
    :func:`~samdp.deep.sweep.adopt.adopt_sweep`) holds it.
    """

    def __init__(self, out: Path) -> None:
        self.path = out / "sweep.lock"

    def __enter__(self) -> SweepLock:
        for _ in range(2):
            try:  # O_EXCL: of two drivers starting at once, exactly one creates the lock
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                try:
                    pid = int(self.path.read_text().strip() or 0)
                except (ValueError, FileNotFoundError):
                    pid = 0
                if pid and pid != os.getpid() and _alive(pid):
                    raise SweepBusyError(f"another sweep (pid {pid}) is running in "
                                       f"{self.path.parent}; wait for it or remove {self.path} "
                                       f"if it is gone") from None
                self.path.unlink(missing_ok=True)  # left by a killed driver
                continue
            os.write(fd, f"{os.getpid()}\n".encode())
            os.close(fd)
            return self
        raise RuntimeError(f"could not take the lock {self.path}")

    def __exit__(self, *exc: Any) -> None:
        self.path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
