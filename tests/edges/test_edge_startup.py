"""``python -m`` entry points: --help loads neither torch nor Gymnasium; without the [deep] extra
every ``samdp.deep`` command (--help included) says in one line what to install."""

import pytest
from conftest import ROOT, deep_available, needs_deep, run_module

DEEP_COMMANDS = ["samdp.deep.evaluate", "samdp.deep.attack", "samdp.deep.train",
                 "samdp.deep.sweep"]


@needs_deep
@pytest.mark.parametrize("module", DEEP_COMMANDS)
def test_help_imports_neither_torch_nor_gymnasium(module):
    r = run_module(module, ["--help"], env={"PYTHONPROFILEIMPORTTIME": "1"})
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout and "--overwrite" in r.stdout
    imported = {line.split("|")[-1].strip() for line in r.stderr.splitlines()
                if line.startswith("import time:")}
    assert "torch" not in imported and "gymnasium" not in imported, sorted(imported)[:20]
    if module == "samdp.deep.attack":
        assert "numpy" not in imported


@pytest.fixture
def without_torch(tmp_path):
    """A folder whose sitecustomize hides torch (an interpreter without the [deep] extra)."""
    d = tmp_path / "site"
    d.mkdir()
    (d / "sitecustomize.py").write_text("import sys\nsys.modules['torch'] = None\n")
    return d


@pytest.mark.parametrize("module", DEEP_COMMANDS)
def test_without_the_deep_extra_one_line_says_what_to_install(module, without_torch, tmp_path):
    before = sorted(p.name for p in tmp_path.iterdir())
    for args in (["--help"], ["--agent", "x", "--out", str(tmp_path / "o")]):
        r = run_module(module, args, extra_path=[without_torch])
        assert r.returncode == 1, r.stderr
        assert "Traceback" not in r.stderr and "ModuleNotFoundError" not in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1, r.stderr
        assert f"python -m {module}" in r.stderr and "[deep]" in r.stderr
        assert "torch" in r.stderr and "pip install" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_import_samdp_deep_stays_cheap_and_checks_nothing_when_imported():
    """``import samdp.deep`` (not ``python -m``) loads no torch and never exits, even without
    the extra: the check runs for ``python -m samdp.deep.*`` only."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['torch'] = None\nimport samdp.deep\n"
            "print(sorted(m for m in ('torch', 'gymnasium', 'numpy') if sys.modules.get(m)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.skipif(not deep_available(), reason="needs the [deep] extra")
def test_ctrl_c_is_one_line_not_a_traceback(tmp_path, capsys, monkeypatch):
    from samdp.deep import evaluate

    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "natural_evaluation", interrupt)
    before = sorted(tmp_path.iterdir())
    code = evaluate.main(["--agent", "pretrained:hopper-ppo", "--episodes", "1", "--out",
                          str(tmp_path / "e.json")])
    err = capsys.readouterr().err
    assert code == 130 and "Traceback" not in err
    assert "interrupted" in err and "not written" in err
    assert sorted(tmp_path.iterdir()) == before


def test_launched_module_reads_the_interpreter_options():
    from samdp.cli import launched_module

    assert launched_module(["python", "-m", "samdp.deep.train"]) == "samdp.deep.train"
    assert launched_module(["python", "-X", "importtime", "-W", "ignore", "-B", "-m",
                            "samdp.deep.attack", "--help"]) == "samdp.deep.attack"
    assert launched_module(["python", "-msamdp.deep.evaluate"]) == "samdp.deep.evaluate"
    assert launched_module(["python", "-c", "import samdp.deep"]) is None
    assert launched_module(["python", "script.py", "-m", "samdp.deep.train"]) is None
