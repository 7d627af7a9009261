"""Result objects of the deep half print a one-line summary, not their arrays."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from test_attacks import tiny_agent  # noqa: E402  (tests/deep is on sys.path)

from samdp.deep.workflows.attack_suite import run_attack_suite  # noqa: E402


def test_suite_and_attack_results_print_short_summaries():
    suite = run_attack_suite(tiny_agent("mlp", seed=2), "random,critic", episodes=3, seed=1)
    text = repr(suite)
    assert "\n" not in text and len(text) < 200
    assert "worst " + suite.worst in text and f"{suite.natural.mean:.0f}" in text
    r = suite.attacks["critic"]
    assert repr(r) == f"AttackResult({r.summary()})" and len(repr(r)) < 200
    assert str(len(r.episodes)) + " episodes" in repr(r)
