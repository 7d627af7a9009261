"""Behaviour frozen: every training method and every attack gives bit-identical results to the
ones recorded in ``frozen_hashes.json``.

This test exists so that a refactor (moving modules, splitting them, renaming) provably changes no
behaviour: each method of ``samdp.deep.methods.METHODS`` trains for 256 steps on Hopper-v5 and
each attack of ``samdp.deep.attacks.REGISTRY`` runs two episodes on a tiny budget
(``record_deep_frozen.py`` says what exactly), and the sha256 of the trained parameters' and of the
episode returns' exact float bytes must equal the recorded ones. A method or an attack that is
missing from the file (a new one) is not checked; one recorded but no longer registered fails.

Bit-exact float results only compare on the same platform, so the golden file records a
fingerprint (Python, torch, numpy, mujoco versions, CPU architecture and the instruction sets that
pick the BLAS kernels); on another platform the test skips, naming what differs.

When behaviour changes on purpose (a fixed bug, a new default), re-record from the new code with
``PYTHONPATH=. python tests/deep/record_deep_frozen.py`` and commit ``frozen_hashes.json`` with the
change, saying in the commit which hashes changed and why.
"""

import json

import pytest
from record_deep_frozen import GOLDEN, compute, fingerprint

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def golden():
    return json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module")
def current(golden):
    here = fingerprint()
    differ = {k: (golden["fingerprint"].get(k), v) for k, v in here.items()
              if golden["fingerprint"].get(k) != v}
    if differ:
        pytest.skip("bit-exact hashes were recorded on another platform (recorded, here): "
                    f"{differ}; re-record with python tests/deep/record_deep_frozen.py to use them here")
    return compute()


def test_every_method_trains_as_recorded(golden, current):
    changed = sorted(m for m, h in golden["methods"].items() if current["methods"].get(m) != h)
    assert not changed, f"training changed (or is gone) for method(s): {changed}"


def test_every_attack_runs_as_recorded(golden, current):
    changed = sorted(a for a, h in golden["attacks"].items() if current["attacks"].get(a) != h)
    assert not changed, f"results changed (or the attack is gone) for attack(s): {changed}"
