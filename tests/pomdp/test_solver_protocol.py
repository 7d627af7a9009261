"""The solver protocol: solvers as settings objects, found by name in one registry; settings
that do not fit a solver refused; ``status``, ``to_json`` and ``progress`` of every solve; and a
toy solver that is one class and one registration."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from tiger_model import tiger

from samdp import random_models
from samdp.pomdp import (
    HSVI,
    PBVI,
    SOLVERS,
    HSVIOptions,
    Perseus,
    ProgressRecord,
    SolveResult,
    agent_pomdp,
    blind_lower_bound,
    fast_informed_bound,
    solve,
)
from samdp.pomdp.alphas import init_alphas, lower_at_b0
from samdp.registry import Registry

BIG = 1e5  # a time limit no test reaches


def _same(a: SolveResult, b: SolveResult) -> None:
    assert (a.lower_bound, a.upper_bound, a.iterations, a.work, a.status) == (
        b.lower_bound, b.upper_bound, b.iterations, b.work, b.status)
    assert np.array_equal(a.alpha_vectors, b.alpha_vectors)


def test_the_registry_holds_the_settings_classes():
    assert isinstance(SOLVERS, Registry)
    assert SOLVERS.names() == ("hsvi", "pbvi", "perseus")
    assert [SOLVERS.get(n) for n in SOLVERS.names()] == [HSVI, PBVI, Perseus]
    assert all(SOLVERS.get(n).name == n for n in SOLVERS.names())
    with pytest.raises(ValueError, match=r"unknown solver 'hsv'; did you mean hsvi\?"):
        solve(tiger(), "hsv")


@pytest.mark.parametrize(("name", "kw"), [
    ("hsvi", dict(max_iter=12, zeta=0.3)),
    ("pbvi", dict(max_iter=8, n_beliefs=50, seed=2)),
    ("perseus", dict(max_iter=5, n_beliefs=80, batch=16, seed=3)),
])
def test_a_settings_object_and_a_name_with_keywords_are_the_same_solve(name, kw):
    p = tiger()
    by_object = solve(p, SOLVERS.get(name)(**kw), time_limit=BIG)
    by_name = solve(p, name, time_limit=BIG, **kw)
    by_options = solve(p, name, time_limit=BIG, options=dict(kw))
    _same(by_object, by_name)
    _same(by_object, by_options)
    assert by_object.method == name and by_object.solver == SOLVERS.get(name)(**kw)


def test_the_former_hsvi_options_still_work():
    assert HSVIOptions is HSVI
    a = solve(tiger(), "hsvi", time_limit=BIG, max_iter=10, options=HSVIOptions(sweep_every=2))
    b = solve(tiger(), HSVI(sweep_every=2, max_iter=10), time_limit=BIG)
    _same(a, b)


def test_settings_that_do_not_fit_are_refused():
    p = tiger()
    with pytest.raises(ValueError, match=r"options=HSVI\(.*are not settings of solver 'pbvi'"):
        solve(p, "pbvi", options=HSVIOptions())
    with pytest.raises(ValueError, match="solver 'pbvi' takes no setting 'zeta'.*its settings: "
                                         "max_iter, n_beliefs, seed"):
        solve(p, "pbvi", zeta=0.3)
    with pytest.raises(ValueError, match="solver 'hsvi' takes no setting 'seed'"):
        solve(p, "hsvi", seed=1)
    with pytest.raises(ValueError, match="takes no setting 'max_itr'; did you mean max_iter"):
        solve(p, "hsvi", max_itr=3)
    with pytest.raises(ValueError, match="solver 'perseus' takes no setting 'zeta'"):
        solve(p, "perseus", options={"zeta": 0.1})
    with pytest.raises(ValueError, match="options= goes with a solver's name"):
        solve(p, HSVI(), options=HSVIOptions())
    with pytest.raises(ValueError, match="a solver is a registered name"):
        solve(p, 3)
    with pytest.raises(ValueError, match="progress must be a bool or a callable"):
        solve(p, progress="yes")


def test_a_finite_horizon_takes_its_belief_settings_whatever_the_solver():
    p = random_models.random_pomdp(5, 2, 3, gamma=1.0, seed=0)
    a = solve(p, "hsvi", horizon=3, n_beliefs=40, seed=1)
    b = solve(p, PBVI(n_beliefs=40, seed=1), horizon=3)  # the solver's own settings
    assert (a.lower_bound, a.upper_bound) == (b.lower_bound, b.upper_bound)
    assert a.status in ("converged", "stalled") and a.converged == (a.status == "converged")


def test_status_says_why_the_solve_stopped():
    p = tiger()
    assert solve(p, "hsvi", time_limit=BIG, target_gap=1e-2).status == "converged"
    assert solve(p, "pbvi", time_limit=BIG, max_iter=2).status == "max_iter"
    ticks = iter(np.arange(0.0, 1e6, 1.0))
    res = solve(p, "perseus", time_limit=3.0, n_beliefs=50, timer=lambda: float(next(ticks)))
    assert res.status == "time_limit" and res.message == "time limit reached"
    assert solve(p, horizon=2).status == "converged"  # exact belief tree
    for r in (res, solve(p, "hsvi", time_limit=BIG, max_iter=1)):
        assert r.converged == (r.status == "converged")


def test_to_json_is_json():
    res = solve(tiger(), "perseus", time_limit=BIG, max_iter=3, n_beliefs=60)
    d = json.loads(json.dumps(res.to_json(), allow_nan=False))
    assert d["method"] == "perseus" and d["status"] == "max_iter" and d["iterations"] == 3
    assert d["lower_bound"] == res.lower_bound and d["upper_bound"] == res.upper_bound
    assert d["settings"] == {"max_iter": 3, "n_beliefs": 60, "batch": 64, "seed": 0}
    assert len(d["history"]) == 4 and d["n_states"] == 2


def test_progress_true_prints_a_callable_receives_records_false_is_silent(capsys):
    seen = []
    res = solve(tiger(), "pbvi", time_limit=BIG, max_iter=3, progress=seen.append)
    assert len(seen) == 3 and all(isinstance(r, ProgressRecord) for r in seen)
    assert [tuple(r) for r in seen] == [tuple(r) for r in res.history[1:]]
    assert capsys.readouterr().err == ""
    solve(tiger(), "pbvi", time_limit=BIG, max_iter=3, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and err[0].startswith("pbvi:") and "lower" in err[0] and "gap" in err[0]
    solve(tiger(), "pbvi", time_limit=BIG, max_iter=3, progress=False)
    assert capsys.readouterr().err == ""


@dataclass(frozen=True)
class Blind:
    """A toy solver: the blind policies' lower bound, the FIB upper bound, no iterations."""

    name: ClassVar[str] = "blind"
    note: str = "no search"

    def solve(self, model, ctx):
        al = init_alphas(model)
        upper = float(fast_informed_bound(model).value(model.b0))
        hist = [(ctx.clock.elapsed, lower_at_b0(model, al), upper)]
        ctx.report(hist[-1])
        status = "converged" if upper - hist[0][1] <= ctx.target_gap else "stalled"
        return SolveResult.from_archive(model, al, hist, method=self.name, status=status,
                                        message=self.note, beliefs=model.b0[None].copy(),
                                        clock=ctx.clock, solver=self)


@pytest.fixture
def blind_registered():
    SOLVERS.register("blind", Blind)  # the one registration
    try:
        yield
    finally:
        SOLVERS.pop("blind", None)


def test_a_toy_solver_is_one_class_and_one_registration(blind_registered):
    p = tiger()
    res = solve(p, "blind", note="blind policies only")
    assert res.method == "blind" and res.status == "stalled" and res.message == "blind policies only"
    blind = blind_lower_bound(p).value(p.initial_belief)
    assert res.lower_bound == pytest.approx(blind, abs=1e-9)
    assert res.fsc().value(p) == pytest.approx(res.lower_bound, abs=1e-9)
    with pytest.raises(ValueError, match="solver 'blind' takes no setting 'max_iter'"):
        solve(p, "blind", max_iter=3)
    # Lemma 2's POMDP goes through the same protocol
    rng = np.random.default_rng(1)
    sa = random_models.random_samdp(4, 2, seed=rng, gamma=0.9)
    agent = agent_pomdp(sa, random_models.random_adversary(sa, seed=rng))
    lem = solve(agent, Blind())
    assert lem.timing == "lemma2" and lem.lower_bound <= lem.upper_bound
    assert lem.fsc().value(agent) >= lem.lower_bound - 1e-8  # a valid lower bound
