"""Helpers of the edge tests: each user mistake is one clear message, before any work, and no
existing file changes.

:func:`refused` runs a command's ``main`` in this process and checks the four things every edge
test checks: the exit status (2), that no traceback reached the user (an exception escaping
``main`` fails the test; the text is searched for ``Traceback`` too), that the message names the
thing at fault, and that no file under the given folders changed (SHA-256 of every file, and the
set of files, before and after).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def tree_hashes(*roots: Path) -> dict[str, str]:
    """SHA-256 of every file under ``roots`` (a file root: that file), by path."""
    out = {}
    for root in roots:
        root = Path(root)
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for p in files:
            out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def run_main(main: Callable[[list[str]], int], argv: Sequence[str], capsys) -> tuple[int, str]:
    """``main(argv)``'s exit status (an argparse exit included) and its stdout + stderr."""
    capsys.readouterr()
    try:
        code = main(list(argv))
    except SystemExit as e:
        code = e.code
    got = capsys.readouterr()
    return code, got.out + got.err


def refused(main: Callable[[list[str]], int], argv: Sequence[str], capsys, names: Iterable[str],
            roots: Iterable[Path] = (), status: int = 2) -> str:
    """Run ``main(argv)``; assert exit status ``status``, no traceback, every one of ``names`` in
    the message, and no file under ``roots`` changed; returns the message."""
    roots = [Path(r) for r in roots]
    before = tree_hashes(*roots)
    code, text = run_main(main, argv, capsys)
    assert code == status, text
    assert "Traceback" not in text, text
    for n in names:
        assert str(n) in text, (n, text)
    assert tree_hashes(*roots) == before, "a file changed"
    return text


def run_module(module: str, args: Sequence[str], env: dict[str, str] | None = None,
               cwd: Path | None = None, extra_path: Sequence[Path] = ()) -> subprocess.CompletedProcess:
    """``python -m module args`` in a fresh interpreter (``extra_path`` first on its path)."""
    path = os.pathsep.join([*map(str, extra_path), str(ROOT), os.environ.get("PYTHONPATH", "")])
    e = dict(os.environ, PYTHONPATH=path, **(env or {}))
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          env=e, cwd=cwd or ROOT, timeout=300)


def deep_available() -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("torch", "gymnasium"))


needs_deep = pytest.mark.skipif(not deep_available(), reason="needs the [deep] extra")

TINY = ["--env", "Pendulum-v1", "--set", "num_steps=64", "--set", "num_minibatches=2",
        "--set", "epochs=1", "--set", "tensorboard=false", "--no-progress", "--steps", "128"]


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """A finished two-iteration Pendulum run (agent.pt, checkpoint.pt, checkpoints/, log)."""
    if not deep_available():
        pytest.skip("needs the [deep] extra")
    import torch

    from samdp.deep import train

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("edges") / "run"
    assert train.main(TINY + ["--out", str(out)]) == 0
    return out


@pytest.fixture
def run_copy(tiny_run, tmp_path) -> Path:
    """A copy of :func:`tiny_run` this test may change."""
    import shutil

    dst = tmp_path / "run"
    shutil.copytree(tiny_run, dst)
    return dst
