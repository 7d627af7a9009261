"""ARCHITECTURE.md's import rules, read from the source of every module (not from what a test
happens to import): the exact theory never imports torch or Gymnasium, the library never imports
the experiment folders or the tests, no private name crosses modules, and no two modules import
each other at import time."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "samdp"
#: the deep half and the user-input layer that reports on it
DEEP = (LIBRARY / "deep",)
EXPERIMENTS = ("gridworld", "paper_figs", "bench", "tests")


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    """Top-level names of every module ``path`` imports, anywhere in the file (function-local
    imports included); relative imports are resolved against its package below ``root``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = path.relative_to(root).with_suffix("").parts[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                out.add(base[0] if base else "")
            elif node.module:
                out.add(node.module.split(".")[0])
    return out


def library_files() -> list[Path]:
    return sorted(LIBRARY.rglob("*.py"))


def test_the_scan_sees_every_kind_of_import(tmp_path):
    f = tmp_path / "samdp" / "sub" / "probe.py"
    f.parent.mkdir(parents=True)
    f.write_text("import os.path\nfrom .. import mdp\n\ndef g():\n    import torch\n"
                 "    from gymnasium import spaces\n")
    assert imported_modules(f, tmp_path) == {"os", "samdp", "torch", "gymnasium"}


@pytest.mark.parametrize("path", [p for p in library_files()
                                  if not any(d in p.parents for d in DEEP)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_exact_theory_never_imports_torch_or_gymnasium(path):
    assert not imported_modules(path) & {"torch", "gymnasium", "stable_baselines3"}


@pytest.mark.parametrize("path", library_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_library_never_imports_an_experiment_or_a_test(path):
    assert not imported_modules(path) & set(EXPERIMENTS)


def private_imports(path: Path) -> list[str]:
    """``module:name`` of every private (``_x``, not dunder) name ``path`` imports from the
    package."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(
                "samdp")):
            out += [f"{'.' * node.level}{node.module or ''}:{a.name}" for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
    return out


@pytest.mark.parametrize("path", library_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_name_is_imported_across_modules(path):
    assert private_imports(path) == []


def module_import_graph(root: Path = ROOT):
    """``networkx.DiGraph`` of the package's modules, an edge ``a -> b`` where ``a`` imports
    ``b`` when it is itself imported (module-level statements; importing ``p.q.m`` runs the
    packages ``p`` and ``p.q`` too). Function-local imports, which run later, are left out."""
    import networkx as nx

    g = nx.DiGraph()
    files = sorted((root / "samdp").rglob("*.py"))

    def name(p: Path) -> str:
        parts = list(p.relative_to(root).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    mods = {name(f): f for f in files}
    for m, f in mods.items():
        pkg = m.split(".") if f.name == "__init__.py" else m.split(".")[:-1]
        ancestors = {".".join(m.split(".")[:i]) for i in range(1, m.count(".") + 2)}
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = (".".join(pkg[:len(pkg) - node.level + 1] + ([node.module] if node.module
                                                                        else []))
                        if node.level else node.module or "")
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
            else:
                continue
            for t in targets:
                parts = t.split(".")
                for i in range(1, len(parts) + 1):
                    dep = ".".join(parts[:i])
                    if dep in mods and dep not in ancestors:
                        g.add_edge(m, dep)
    return g


def test_the_graph_sees_a_circle(tmp_path):
    import networkx as nx

    (tmp_path / "samdp").mkdir()
    (tmp_path / "samdp" / "__init__.py").write_text("")
    (tmp_path / "samdp" / "a.py").write_text("from . import b\n")
    (tmp_path / "samdp" / "b.py").write_text("from .a import x\n\ndef f():\n    import samdp.c\n")
    (tmp_path / "samdp" / "c.py").write_text("import samdp.a\n")
    g = module_import_graph(tmp_path)
    assert sorted(map(sorted, nx.simple_cycles(g))) == [["samdp.a", "samdp.b"]]


def test_no_module_level_import_circle():
    import networkx as nx

    assert list(nx.simple_cycles(module_import_graph())) == []


def test_no_two_modules_share_a_file_name():
    """A file name names one module of the package (``__init__``/``__main__`` aside), so a reader
    who meets ``bounds.py`` or ``atla.py`` knows which one is meant."""
    seen: dict[str, list[str]] = {}
    for p in library_files():
        if p.name not in ("__init__.py", "__main__.py"):
            seen.setdefault(p.name, []).append(str(p.relative_to(ROOT)))
    assert {n: ps for n, ps in seen.items() if len(ps) > 1} == {}


#: the line count above which a module of the deep half is split by concept (ARCHITECTURE.md)
DEEP_MODULE_LINES = 600


@pytest.mark.parametrize("path", [p for p in library_files() if any(d in p.parents for d in DEEP)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_deep_module_outgrows_one_concept(path):
    n = len(path.read_text().splitlines())
    assert n <= DEEP_MODULE_LINES, f"{n} lines: split it by concept into its subpackage"


def test_the_deep_half_is_in_subpackages():
    """``samdp/deep/`` itself holds the commands and what they share, nothing else: every other
    module lives in the subpackage named for what it holds (ARCHITECTURE.md's table)."""
    top = sorted(p.stem for p in (LIBRARY / "deep").glob("*.py"))
    assert top == ["__init__", "atomic_io", "attack", "cli_args", "evaluate", "render",
                   "settings_doc", "train"]
    subs = sorted(p.parent.name for p in (LIBRARY / "deep").glob("*/__init__.py"))
    assert subs == ["agents", "attacks", "engine", "envs", "film", "methods", "sweep", "tabular",
                    "workflows"]
