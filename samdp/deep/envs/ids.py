"""What an environment id names, read from the id alone (no Gymnasium import).

``env_family("Hopper-v5") == env_family("Hopper-v2") == env_family("v2model/Hopper-v5") ==
"Hopper"``: the family ties a ``-v5`` id to the paper's ``-v2`` numbers, the attack radius of
:data:`samdp.deep.attacks.protocol.DEFAULT_EPS`, the preset files of :mod:`samdp.deep.engine.config` and the
rows of the tables.
"""

from __future__ import annotations

__all__ = ["env_family"]


def env_family(env_id: str) -> str:
    """The id without its namespace (``v2model/``) and version (``-v5``): ``"Walker2d"``."""
    return str(env_id).rsplit("/", 1)[-1].split("-v")[0]
