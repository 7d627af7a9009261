"""One registry shape (samdp.registry.Registry) for methods, attacks and sweep kinds."""

import pytest

from samdp.registry import Registry


def test_register_get_names():
    r = Registry("colour")
    assert r.register("red", 1) == 1 and r.register("green", 2) == 2
    assert r.names() == ("red", "green") and r.get("green") == 2 and r["red"] == 1
    with pytest.raises(ValueError, match="colour 'red' is already registered"):
        r.register("red", 3)
    assert r.register("red", 3, replace=True) == 3 and r.names() == ("red", "green")
    with pytest.raises(ValueError, match=r"unknown colour 'gren'; did you mean green\?"):
        r.get("gren")
    assert r.get("blue", None) is None  # with a default: dict.get
    with pytest.raises(ValueError, match="non-empty name"):
        r.register("", 0)


def test_the_package_registries_share_the_shape():
    from samdp.deep.attacks import REGISTRY
    from samdp.deep.methods import METHODS
    from samdp.deep.sweep.kinds import KIND_MODULES

    for reg, known, typo in ((METHODS, "sa-ppo", "sa-pp"), (REGISTRY, "mad", "mda"),
                             (KIND_MODULES, "deep", "dep")):
        assert isinstance(reg, Registry) and known in reg.names()
        with pytest.raises(ValueError, match=f"did you mean {known}"):
            reg.get(typo)


def test_a_toy_method_is_one_registration():
    from samdp.deep.methods import METHODS, MethodSpec, get_method, method_names, register_method

    spec = MethodSpec("toy-ppo", "samdp.deep.engine.ppo:PPOTrainer", {"network": "mlp"}, "a toy")
    try:
        assert register_method(spec) is spec
        assert get_method("toy-ppo") is spec and "toy-ppo" in method_names()
        assert spec.label == "toy-ppo"  # the label defaults to the name
        with pytest.raises(ValueError, match="already registered"):
            register_method(spec)
    finally:
        METHODS.pop("toy-ppo", None)


def test_the_pomdp_solvers_share_the_shape():
    from samdp.pomdp import HSVI, SOLVERS

    assert isinstance(SOLVERS, Registry) and "hsvi" in SOLVERS.names()
    assert SOLVERS.get("hsvi") is HSVI
    with pytest.raises(ValueError, match="unknown solver 'persues'; did you mean perseus"):
        SOLVERS.get("persues")
