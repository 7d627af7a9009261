"""Crash-safe files: atomic writes, append-safe CSV logs, and clear errors for damaged files.

Every file the deep half of the package writes goes through here:

- :func:`write_bytes_atomic` (and :func:`write_text_atomic`, :func:`write_json_atomic`,
  :func:`torch_save_atomic` on top of it) writes a temporary file ``.NAME.PID.tmp`` in the same
  directory, ``fsync``\\ s it, renames it over ``NAME`` (``os.replace``, atomic on POSIX) and
  ``fsync``\\ s the directory. A reader, or a process killed at any moment, sees either the old
  file or the complete new one, never a part; a kill leaves at most a stray ``.*.tmp`` file
  (:func:`remove_stale_temporaries` deletes them).
- :class:`CsvLog` appends each row as one complete line in a single ``write`` and flushes it;
  :func:`truncate_csv` cuts a log back to the rows of a given iteration (for a resume) and drops
  a last line that a kill cut short.
- :func:`torch_load_checked` and :func:`read_json_checked` raise :class:`DamagedFileError` (a
  ``ValueError``) naming the file, what is wrong with it (empty, cut short, not this kind of
  file) and what to do, instead of the serialiser's own exception.

Fault injection (for the package's crash tests): when the environment variable
``SAMDP_FAULT_KILL`` is ``POINT@N`` (``POINT`` a shell pattern), the process kills itself with
``SIGKILL`` the ``N``-th time it reaches a point whose name matches. Points are
``mid:NAME`` (half of ``NAME``'s temporary file written), ``replaced:NAME`` (just after the
rename) and those the training loop names (``iteration:K``, after iteration ``K``'s log rows).
"""

from __future__ import annotations

import csv
import fnmatch
import io
import json
import math
import os
import signal
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["DamagedFileError", "write_bytes_atomic", "write_text_atomic", "write_json_atomic",
           "torch_save_atomic", "torch_load_checked", "read_json_checked", "CsvLog",
           "truncate_csv", "remove_stale_temporaries", "fault_point", "FAULT_ENV",
           "torch_archive_root"]

#: environment variable of the fault-injection hook (see the module docstring)
FAULT_ENV = "SAMDP_FAULT_KILL"
_fault_hits: dict[str, int] = {}


class DamagedFileError(ValueError):
    """A file exists but cannot be read: empty, cut short, or not the expected kind of file.

    Attributes
    ----------
    path : Path
        The file.
    """

    def __init__(self, path: str | Path, problem: str, remedy: str) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path}: {problem}. {remedy}")


def fault_point(name: str) -> None:
    """Kill this process with SIGKILL if :data:`FAULT_ENV` asks for it at ``name`` (tests only)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    pattern, _, nth = spec.rpartition("@")
    if not pattern or not fnmatch.fnmatchcase(name, pattern):
        return
    _fault_hits[pattern] = _fault_hits.get(pattern, 0) + 1
    if _fault_hits[pattern] == int(nth):
        os.kill(os.getpid(), signal.SIGKILL)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # a platform without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, ``os.replace``); with ``fsync``
    (default) the file and its directory are synced too, so that it survives a power loss."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            half = len(data) // 2
            f.write(data[:half])
            if os.environ.get(FAULT_ENV):
                f.flush()
                fault_point(f"mid:{path.name}")
            f.write(data[half:])
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if fsync:
        _fsync_dir(path.parent)
    fault_point(f"replaced:{path.name}")


def write_text_atomic(path: str | Path, text: str, fsync: bool = True) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes_atomic(path, text.encode(), fsync=fsync)


def write_json_atomic(path: str | Path, obj: Any, fsync: bool = True, *,
                      indent: int | None = 1, sort_keys: bool = True) -> None:
    """Write ``obj`` as JSON (one trailing newline) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n",
                      fsync=fsync)


def torch_save_atomic(obj: Any, path: str | Path) -> None:
    """``torch.save(obj, path)``, atomically, byte for byte the file ``torch.save`` writes (its
    archive is named after the file, so it is first saved under the same name in a private
    temporary directory)."""
    import tempfile

    import torch

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="samdp-save-") as d:
        staged = Path(d) / path.name
        torch.save(obj, staged)
        data = staged.read_bytes()
    write_bytes_atomic(path, data)


def remove_stale_temporaries(directory: str | Path) -> list[Path]:
    """Delete the ``.*.tmp`` files a killed writer left in ``directory``; returns them."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    stale = sorted(directory.glob(".*.tmp"))
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def _check_nonempty(path: Path, what: str, remedy: str) -> None:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file ({what})")
    if path.stat().st_size == 0:
        raise DamagedFileError(path, f"the {what} is empty (0 bytes; a write was interrupted)",
                               remedy)


def torch_load_checked(path: str | Path, *, what: str, remedy: str,
                       weights_only: bool = True) -> Any:
    """``torch.load(path)`` on CPU, raising :class:`DamagedFileError` for a damaged file.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file should be, for the message (e.g. ``"agent file"``).
    remedy : str
        What the user should do about a damaged one (a sentence).
    weights_only : bool
        ``torch.load``'s safe mode (tensors and plain Python only).
    """
    import pickle
    import zipfile

    import torch

    path = Path(path)
    _check_nonempty(path, what, remedy)
    try:
        return torch.load(path, map_location="cpu", weights_only=weights_only)
    except (EOFError, OSError, RuntimeError, pickle.UnpicklingError, zipfile.BadZipFile,
            UnicodeDecodeError, ValueError, KeyError, AttributeError, ImportError) as e:
        if isinstance(e, FileNotFoundError):
            raise
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(4)
        if head != b"PK\x03\x04":
            kind = "not a torch file (unknown content)"
        elif torch_archive_root(path) is None:
            kind = "cut short or corrupted (a torch zip archive that does not read back)"
        else:
            kind = (f"an intact torch file, but not a {what} (it holds objects a {what} does "
                    "not)")
        raise DamagedFileError(path, f"the {what} ({size} bytes) is {kind}: "
                                     f"{type(e).__name__}: {str(e).splitlines()[0][:200]}",
                               remedy) from e


def torch_archive_root(path: str | Path) -> str | None:
    """The name of the top folder of the intact ``torch.save`` zip archive ``path`` (``torch.save``
    names it after the file it wrote: ``"checkpoint"`` for a ``checkpoint.pt``), or None when
    ``path`` is not a zip archive or does not read back whole (cut short, a bad CRC). Reads the
    archive only (nothing is unpickled)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            if z.testzip() is not None:
                return None
            pkl = [n for n in z.namelist() if n.endswith("/data.pkl")]
    except (OSError, zipfile.BadZipFile, EOFError, ValueError):
        return None
    return pkl[0].split("/", 1)[0] if pkl else None


def read_json_checked(path: str | Path, *, what: str, remedy: str) -> Any:
    """``json.loads`` of ``path``, raising :class:`DamagedFileError` for a damaged file."""
    path = Path(path)
    _check_nonempty(path, what, remedy)
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DamagedFileError(path, f"the {what} is not valid JSON (cut short or corrupted: "
                                     f"{e})", remedy) from e


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v


class CsvLog:
    """An append-safe CSV log: each row is one complete line, written in one ``write``.

    Parameters
    ----------
    path : str or Path
        The log; created with a header row if missing or empty.
    fields : sequence of str
        Columns; a row's missing keys are written empty, extra keys ignored.

    Floats are written with 6 significant digits, NaN as an empty field; lines end in CRLF, as
    :mod:`csv` writes them.
    """

    def __init__(self, path: str | Path, fields: Sequence[str]) -> None:
        self.path = Path(path)
        self.fields = list(fields)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if os.fstat(self._fd).st_size == 0:
            self._write_line(self.fields)

    def _write_line(self, values: Iterable[Any]) -> None:
        s = io.StringIO()
        csv.writer(s, lineterminator="\r\n").writerow(values)
        os.write(self._fd, s.getvalue().encode())

    def write(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` (a mapping of column -> value)."""
        self._write_line(_fmt(row.get(k, math.nan)) for k in self.fields)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def truncate_csv(path: str | Path, max_iteration: int, column: str = "iteration"
                 ) -> list[str] | None:
    """Cut the CSV log ``path`` back to its rows with ``column <= max_iteration``, atomically.

    A last line without its newline (a kill while it was written) is dropped too. Returns the
    header (None when the file is missing or empty).

    Raises
    ------
    DamagedFileError
        When the header has no ``column`` or a complete row's ``column`` is not a number.
    """
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return None
    text = path.read_bytes().decode(errors="replace")
    lines = text.split("\n")
    complete = lines[:-1]  # the piece after the last newline is cut short (or empty)
    if not complete:
        write_text_atomic(path, "")
        return None
    header = next(csv.reader([complete[0].rstrip("\r")]))
    if column not in header:
        raise DamagedFileError(path, f"its header has no {column!r} column (not a log of this "
                                     f"package, or its first line is damaged)",
                               "Move it aside and resume again (a new log is started).")
    col = header.index(column)
    kept = [complete[0]]
    for n, line in enumerate(complete[1:], start=2):
        if not line.strip():
            continue
        row = next(csv.reader([line.rstrip("\r")]))
        try:
            it = float(row[col])
        except (IndexError, ValueError):
            raise DamagedFileError(path, f"line {n} has no number in column {column!r}: "
                                         f"{line[:80]!r}",
                                   "Fix or delete that line and resume again.") from None
        if it <= max_iteration:
            kept.append(line)
    new = "\n".join(kept) + "\n"
    if new != text:
        write_text_atomic(path, new)
    return header
