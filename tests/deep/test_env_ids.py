"""The environment family of an id: one rule for radii, presets and tables."""

import pytest

from samdp.deep.attacks.protocol import default_eps
from samdp.deep.engine.config import preset_path
from samdp.deep.envs.ids import env_family


@pytest.mark.parametrize("env_id, family", [
    ("Hopper-v5", "Hopper"), ("Hopper-v2", "Hopper"), ("v2model/Walker2d-v5", "Walker2d"),
    ("HalfCheetah-v5", "HalfCheetah"), ("Pendulum-v1", "Pendulum"), ("Ant", "Ant")])
def test_family_drops_namespace_and_version(env_id, family):
    assert env_family(env_id) == family


def test_radius_and_preset_follow_the_family():
    assert default_eps("v2model/Walker2d-v5") == default_eps("Walker2d-v5") == 0.05
    assert preset_path("Hopper-v5", "ppo").name == "hopper_ppo.json"
    assert preset_path("v2model/Walker2d-v5", "ppo") == preset_path("Walker2d-v5", "ppo")
