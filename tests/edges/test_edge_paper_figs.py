"""The figure scripts of ``paper_figs/`` follow the output rule: re-rendering the same bytes
changes nothing (so running a script twice succeeds), a file whose content would change is
refused with a message naming it and ``--overwrite`` (exit status 2, no traceback, no file
changed), and ``--overwrite`` sets the old file aside as ``NAME.replaced-<time>``."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest
from conftest import ROOT, needs_deep, refused, run_main, tree_hashes

pytestmark = needs_deep

sys.path.insert(0, str(ROOT / "paper_figs"))


def _script(name: str):
    import importlib

    return importlib.import_module(name)


@pytest.fixture(scope="module")
def sweeps() -> list[str]:
    return [str(p) for p in _script("tables").shipped_sweeps()]


def test_tables_twice_then_a_changed_table_is_refused_then_set_aside(sweeps, tmp_path, capsys):
    main = _script("tables").main
    argv = [*sweeps, "--out-dir", str(tmp_path), "--no-published"]
    code, text = run_main(main, argv, capsys)
    assert code == 0, text
    before = tree_hashes(tmp_path)
    # the same data again: the same bytes, nothing changed and nothing set aside
    code, text = run_main(main, argv, capsys)
    assert code == 0, text
    assert tree_hashes(tmp_path) == before
    table1 = tmp_path / "table1.md"
    table1.write_text("my edited table\n")
    refused(main, argv, capsys, [str(table1), "differs", "--overwrite"], [tmp_path])
    assert not list(tmp_path.glob("*.replaced-*"))
    code, text = run_main(main, [*argv, "--overwrite"], capsys)
    assert code == 0, text
    (aside,) = tmp_path.glob("table1.md.replaced-*")
    assert aside.read_text() == "my edited table\n"
    assert tree_hashes(table1)[str(table1)] == before[str(table1)]  # the rendered table again
    assert len(list(tmp_path.glob("*.replaced-*"))) == 1  # only the file that changed


def test_tables_output_below_a_file_refused_before_any_work(sweeps, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x\n")
    refused(_script("tables").main, [*sweeps, "--out-dir", str(f / "t"), "--no-published"],
            capsys, [str(f), "is a file"], [tmp_path])


def test_worst_case_figure_a_differing_png_refused(sweeps, tmp_path, capsys):
    png = tmp_path / "w.png"
    png.write_bytes(b"an older figure")
    refused(_script("worst_case").main, [*sweeps, "--out", str(png)], capsys,
            [str(png), "differs", "--overwrite"], [tmp_path])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.png"]  # not even the JSON


def test_head_to_head_re_render_allowed_a_changed_file_refused(tmp_path, capsys):
    hh = _script("head_to_head")
    folder = tmp_path / "published_agents"
    shutil.copytree(hh.FOLDER, folder)
    code, text = run_main(hh.main, ["--folder", str(folder)], capsys)
    assert code == 0, text  # the shipped files are what the shipped sources give
    assert not list(folder.glob("*.replaced-*"))
    md = folder / "head_to_head.md"
    md.write_text("edited\n")
    refused(hh.main, ["--folder", str(folder)], capsys, [str(md), "--overwrite"], [folder])


def test_kappa_sweep_a_differing_csv_refused(tmp_path, capsys):
    from samdp.deep.sweep.backends import InlineBackend
    from samdp.deep.sweep.kinds import register_kind
    from samdp.deep.sweep.runner import run_sweep
    from samdp.deep.sweep.spec_parse import load_spec

    register_kind("toy", ROOT / "tests" / "deep" / "sweep_toy.py")
    out = tmp_path / "k"
    spec = load_spec(ROOT / "tests" / "deep" / "specs" / "toy_kappa.yaml")
    assert run_sweep(spec, out, InlineBackend(), progress=False).complete
    figs = tmp_path / "figs"
    figs.mkdir()
    csv = figs / "kappa.csv"
    csv.write_text("kappa\n")
    refused(_script("kappa_sweep").main, [str(out), "--out", str(figs / "kappa.png")], capsys,
            [str(csv), "differs", "--overwrite"], [figs])


def _suite(tmp_path: Path) -> Path:
    suite = tmp_path / "suite.json"
    suite.write_text(json.dumps({
        "agent": "pretrained:hopper-ppo", "natural": {"mean": 3000.0, "std": 10.0},
        "attacks": {"random": {"mean": 2500.0, "std": 20.0, "eps": 0.075}},
        "worst": "random"}))
    return suite


@pytest.mark.filterwarnings("ignore:No artists with labels")
def test_hopper_attacks_a_differing_json_refused_then_set_aside(tmp_path, capsys):
    main = _script("hopper_attacks").main
    figs = tmp_path / "figs"
    figs.mkdir()
    old = figs / "a.json"
    old.write_text("{}\n")
    argv = ["--suite", str(_suite(tmp_path)), "--curves", "--out", str(figs / "a")]
    refused(main, argv, capsys, [str(old), "differs", "--overwrite"], [tmp_path])
    code, text = run_main(main, [*argv, "--overwrite"], capsys)
    assert code == 0, text
    (aside,) = figs.glob("a.json.replaced-*")
    assert aside.read_text() == "{}\n" and (figs / "a.png").exists()


def test_hopper_attacks_missing_suite_is_one_line(tmp_path, capsys):
    refused(_script("hopper_attacks").main, ["--suite", str(tmp_path / "nope.json"), "--curves",
                                             "--out", str(tmp_path / "a")], capsys,
            [str(tmp_path / "nope.json")], [tmp_path])
    assert not list(tmp_path.iterdir())


def test_hopper_curves_twice_is_allowed_a_changed_png_refused(tmp_path, capsys):
    main = _script("hopper_curves").main
    png = tmp_path / "c.png"
    argv = ["--runs", str(tmp_path / "no-runs"), "--out", str(png)]  # the shipped logs
    code, text = run_main(main, argv, capsys)
    assert code == 0, text
    before = tree_hashes(tmp_path)
    assert run_main(main, argv, capsys)[0] == 0
    assert tree_hashes(tmp_path) == before
    png.write_bytes(b"not the figure")
    refused(main, argv, capsys, [str(png), "differs", "--overwrite"], [tmp_path])


def test_hopper_checkpoints_refuses_to_extend_its_json_before_evaluating(tiny_run, tmp_path,
                                                                        capsys, monkeypatch):
    hc = _script("hopper_checkpoints")
    runs = tmp_path / "runs"
    shutil.copytree(tiny_run, runs / "hopper-ppo")
    out = tmp_path / "figs" / "ck"
    out.parent.mkdir()
    out.with_suffix(".json").write_text("{}\n")  # evaluations of earlier checkpoints: none

    def no_work(*a, **k):
        raise AssertionError("evaluated before the refusal")

    monkeypatch.setattr(hc, "run_episodes", no_work)
    refused(hc.main, ["--runs", str(runs), "--episodes", "1", "--out", str(out)], capsys,
            [str(out.with_suffix(".json")), "--overwrite", "not in"], [tmp_path])
    refused(hc.main, ["--runs", str(runs), "--episodes", "0", "--out", str(out)], capsys,
            ["--episodes"], [tmp_path])
