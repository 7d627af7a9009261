"""The solvers' answers, frozen: every bit of the bounds, the controller's value and the
vectors, as ``record_frozen.py`` recorded them before the solvers were reorganised (and
``python -m gridworld.figure1``'s bytes).

The recorded numbers come from that platform (numpy, scipy, machine, AVX-512); elsewhere the
floating-point libraries may round differently, so the test skips there (re-record with
``python tests/pomdp/record_frozen.py`` on a new platform, from a commit known to be right).
"""

from __future__ import annotations

import json

import pytest
from record_frozen import (
    FROZEN,
    cases,
    figure1_digests,
    figure1_fingerprint,
    platform_fingerprint,
    problems,
    run_case,
)

RECORD = json.loads(FROZEN.read_text())
CASES = {name: (prob, kw) for name, prob, kw in cases()}


def _same_platform(recorded: dict, now: dict) -> None:
    if recorded != now:
        pytest.skip(f"recorded on {recorded}, this is {now}: the bits may differ")


@pytest.mark.parametrize("name", sorted(CASES))
def test_solver_answers_are_unchanged(name):
    _same_platform(RECORD["platform"], platform_fingerprint())
    prob, kw = CASES[name]
    if name not in RECORD["cases"]:
        pytest.skip(f"{name} was not recorded (its file was absent)")
    problem = problems()[prob]()
    if problem is None:
        pytest.skip(f"{name}: the shared pomdp-files folder is absent")
    want = dict(RECORD["cases"][name])
    assert want.pop("settings") == json.loads(json.dumps(kw))
    assert run_case(problem, kw) == want


def test_every_recorded_case_is_still_run():
    assert set(RECORD["cases"]) <= set(CASES)


@pytest.mark.slow
def test_figure1_writes_the_same_bytes():
    _same_platform(RECORD["figure1"]["platform"], figure1_fingerprint())
    assert figure1_digests() == RECORD["figure1"]["sha256"]
