"""Every training and attack setting is documented, and the CLIs list them with their values."""

import dataclasses

import pytest

from samdp.deep import attack as attack_cli
from samdp.deep import train as train_cli
from samdp.deep.attacks.attack_registry import attack_names, get_attack
from samdp.deep.methods import get_method, method_names
from samdp.deep.settings_doc import describe_settings, field_docs, format_settings


@dataclasses.dataclass(frozen=True)
class _Base:
    """A toy.

    Attributes
    ----------
    alpha, beta : float
        Two rates that share
        one entry (:func:`samdp.deep.train_agent`, ``code``).
    gamma : int
    delta
        No type given.

    Notes
    -----
    zeta : int
        Not an attribute: another section.
    """

    alpha: float = 0.1
    beta: float = 0.2
    gamma: int = 3
    delta: str = "d"
    epsilon: tuple = dataclasses.field(default_factory=tuple)


@dataclasses.dataclass(frozen=True)
class _Child(_Base):
    """A toy's child.

    Attributes
    ----------
    gamma : int
        Redefined here.
    """

    omega: int = dataclasses.field(default=0)


def test_numpydoc_attribute_entries_are_read_over_the_bases():
    docs = field_docs(_Child)
    assert docs["alpha"] == docs["beta"] == ("Two rates that share one entry "
                                             "(samdp.deep.train_agent, code).")
    assert docs["gamma"] == "Redefined here."  # the subclass's entry wins
    assert docs["delta"] == "No type given."
    assert "zeta" not in docs and "epsilon" not in docs and "omega" not in docs
    assert field_docs(_Base)["gamma"] == ""  # an entry without a description


def test_describe_settings_gives_defaults_of_a_class_and_values_of_an_instance():
    rows = {r.name: r for r in describe_settings(_Child)}
    assert list(rows) == ["alpha", "beta", "gamma", "delta", "epsilon", "omega"]
    assert rows["alpha"].value == 0.1 and rows["epsilon"].value == () and rows["alpha"].type == "float"
    inst = {r.name: r.value for r in describe_settings(_Child(alpha=0.5, omega=7))}
    assert inst["alpha"] == 0.5 and inst["omega"] == 7
    text = format_settings(describe_settings(_Child), width=40)
    assert "alpha = 0.1  (float)\n    Two rates that share one entry" in text
    with pytest.raises(TypeError, match="dataclass"):
        describe_settings(object())


def _settings_classes():
    classes = {get_method(m).load_trainer().config_cls for m in method_names()}
    classes |= {get_attack(a).settings for a in attack_names() if get_attack(a).settings}
    return sorted(classes, key=lambda c: c.__name__)


@pytest.mark.parametrize("cls", _settings_classes(), ids=lambda c: c.__name__)
def test_every_training_and_attack_setting_is_documented(cls):
    undocumented = [r.name for r in describe_settings(cls) if not r.doc]
    assert undocumented == [], f"{cls.__name__}: fields without a description: {undocumented}"


def test_train_list_settings_prints_the_resolved_config_and_writes_nothing(tmp_path, capsys,
                                                                           monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = train_cli.main(["--env", "Walker2d-v5", "--method", "wocar-ppo", "--list-settings",
                         "--set", "wocar_eps=-1", "--steps", "4096"])
    out = capsys.readouterr().out
    assert rc == 0 and list(tmp_path.iterdir()) == []
    assert "total_steps = 4096  (int)" in out
    assert "wocar_eps = -1.0  (float)" in out and "Negative: attack_eps" in out
    assert "env_id = 'Walker2d-v5'" in out
    assert train_cli.main(["--method", "ppo", "--list-settings", "--set", "no_such_key=1"]) == 2


def test_attack_list_settings_needs_no_agent(capsys):
    assert attack_cli.main(["--attack", "paad", "--list-settings", "--set", "steps=5"]) == 0
    out = capsys.readouterr().out
    assert "steps = 5  (int)" in out and "actor_objective = 'projection'  (str)" in out
    assert attack_cli.main(["--attack", "random", "--list-settings"]) == 0
    assert "takes no settings" in capsys.readouterr().out
    assert attack_cli.main(["--attack", "mad", "--list-settings", "--set", "stepz=3"]) == 2
    assert "stepz" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        attack_cli.main(["--attack", "mad"])
    assert e.value.code == 2
    assert "required: --agent, --out" in capsys.readouterr().err


def test_train_list_settings_of_a_run_directory_reads_its_config(tmp_path, capsys):
    import json

    from samdp.deep.workflows.training import resolve_config, run_config

    cfg = resolve_config("Hopper-v5", "sa-ppo", steps=8192, seed=7)
    (tmp_path / "config.json").write_text(json.dumps(dataclasses.asdict(cfg)))
    assert run_config(tmp_path) == cfg  # a finished run (no checkpoint.pt) has its settings too
    assert train_cli.main(["--resume", str(tmp_path), "--list-settings", "--steps", "4096"]) == 0
    out = capsys.readouterr().out
    assert "seed = 7  (int)" in out and "total_steps = 4096  (int)" in out
    assert "method = 'sa-ppo'" in out
    with pytest.raises(ValueError, match="no config.json there"):
        run_config(tmp_path / "nothing")
