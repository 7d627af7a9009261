"""Trial kinds: which code a sweep's trials run, looked up by the spec's ``kind``.

A kind is a module with two trial functions and three spec checks::

    train(params, trial_dir, deps) -> dict      # one training trial's result
    attack(params, trial_dir, deps) -> dict     # one attack trial's result
    known_methods() -> list[str] | None         # None: any method name
    known_attacks() -> tuple[str, ...]
    check_spec(envs, methods, overrides, where) # raise ValueError on a bad env or override

and optionally::

    keep_between_attempts(params) -> tuple[str, ...]  # parts of a trial dir an attempt keeps
    versions() -> dict[str, str]          # package versions, logged at each attempt's start
    RESULT_PACKAGES: tuple[str, ...]      # the packages whose versions change results
    natural(params, trial_dir) -> dict    # a training trial's natural return, measured again

(the last three are what :mod:`samdp.deep.sweep.remeasure` needs).

The package ships one kind, ``deep`` (:mod:`samdp.deep.sweep.deep_trials`: real training and
attacks). Others are registered with :func:`register_kind` by module name or by the path of a
``.py`` file; the path travels with every trial to the workers (local processes or Ray), which
import it there, so a kind registered by a test runs in spawned workers too.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from samdp.registry import Registry

__all__ = ["KIND_MODULES", "register_kind", "load_kind"]

#: Kind name -> module name or ``.py`` path of its module (a :class:`samdp.registry.Registry`).
KIND_MODULES: Registry = Registry("sweep kind", {"deep": "samdp.deep.sweep.deep_trials"}.items(),
                                  listed=lambda: sorted(KIND_MODULES))


def register_kind(name: str, module: str | Path) -> str:
    """Register trial kind ``name``, implemented by ``module`` (a module name or a ``.py`` path;
    registering a name again points it at the new module); returns the module."""
    return KIND_MODULES.register(name, str(module), replace=True)


def load_kind(name: str, module: str | None = None) -> ModuleType:
    """The module of kind ``name`` (``module`` first, then the registry), imported on first use.

    Raises
    ------
    ValueError
        For a kind that is neither given nor registered.
    """
    where = module or KIND_MODULES.get(name)
    if not where.endswith(".py"):
        return importlib.import_module(where)
    key = f"_samdp_sweep_kind_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, where)
        if spec is None or spec.loader is None:
            raise ValueError(f"sweep kind {name!r}: cannot import {where}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]
