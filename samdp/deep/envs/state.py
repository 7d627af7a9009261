"""Capture and restore the full state of a (vector) environment, for bit-identical resumes.

:func:`capture_env_state` walks a vector environment's sub-environments and, in each, the chain
of wrappers down to the base environment (every layer's ``.env``; a custom environment that
holds an inner one as ``.env``, such as the adversary's MDP, is walked through too). Of every
layer it records the plain state: numbers, booleans, ``None``, numpy arrays (and lists or tuples
of them), numpy random generators (their bit-generator state), and a MuJoCo ``MjData`` as its
full integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``: time, qpos, qvel, act,
warm start, controls, mocap, user data; what MuJoCo needs to continue bit for bit). So a
``TimeLimit``'s step counter, an environment's ``np_random`` and the simulator all come back.
Objects (spaces, models, networks, renderers, callables) are left alone: they are rebuilt, the
same, by the environment's constructor.

:func:`restore_env_state` writes such a record back into a freshly built environment of the
same construction (the same ids and wrappers); a record of another construction is refused with
a ``ValueError``. Environments run in subprocesses (``AsyncVectorEnv``) cannot be captured:
:func:`capture_env_state` returns None for them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["capture_env_state", "restore_env_state"]

_SKIP = frozenset({"env", "envs", "env_fns", "spec", "_cached_spec", "metadata", "_metadata",
                   "observation_space", "action_space", "single_observation_space",
                   "single_action_space", "_observation_space", "_action_space", "model",
                   "_saved_kwargs", "_ezpickle_args", "_ezpickle_kwargs", "mujoco_renderer"})
_SCALARS = (bool, int, float, type(None), np.bool_, np.integer, np.floating)


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:  # environments without MuJoCo
        return None
    return mujoco


def _layers(env: Any) -> list[Any]:
    out, seen = [], set()
    while env is not None and id(env) not in seen:
        seen.add(id(env))
        out.append(env)
        env = getattr(env, "__dict__", {}).get("env")
    return out


def _capture_value(value: Any, owner: Any) -> tuple[str, Any] | None:
    mj = _mujoco()
    if isinstance(value, _SCALARS):
        return ("scalar", value)
    if isinstance(value, np.ndarray):
        return ("array", value.copy())
    if isinstance(value, np.random.Generator):
        return ("generator", value.bit_generator.state)
    if isinstance(value, list | tuple) and value and all(isinstance(x, np.ndarray)
                                                          for x in value):
        return ("arrays", (type(value).__name__, [x.copy() for x in value]))
    if mj is not None and isinstance(value, mj.MjData):
        model = owner.__dict__.get("model")
        if model is None:
            raise ValueError(f"{type(owner).__name__} holds MjData without its model")
        spec = mj.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mj.mj_stateSize(model, spec))
        mj.mj_getState(model, value, state, spec)
        return ("mjdata", state)
    return None


def _capture_layer(layer: Any) -> dict[str, Any]:
    rec: dict[str, Any] = {}
    for k, v in vars(layer).items():
        if k in _SKIP:
            continue
        c = _capture_value(v, layer)
        if c is not None:
            rec[k] = c
    return {"type": type(layer).__name__, "attrs": rec}


def capture_env_state(venv: Any) -> dict[str, Any] | None:
    """The state of vector environment ``venv`` (see the module docstring); None when its
    environments live in other processes.

    Returns
    -------
    dict or None
        ``{"vector": layer record, "envs": [[layer record, ...] per sub-environment]}``.
    """
    envs = getattr(venv, "envs", None)
    if envs is None:
        return None
    return {"vector": _capture_layer(venv),
            "envs": [[_capture_layer(layer) for layer in _layers(e)] for e in envs]}


def _restore_layer(layer: Any, rec: dict[str, Any], where: str) -> None:
    if type(layer).__name__ != rec["type"]:
        raise ValueError(f"{where}: the saved environment state is of a {rec['type']}, this "
                         f"environment has a {type(layer).__name__} there (another construction)")
    mj = _mujoco()
    for k, (kind, v) in rec["attrs"].items():
        if kind == "scalar":
            setattr(layer, k, v)
        elif kind == "array":
            setattr(layer, k, np.array(v, copy=True))
        elif kind == "arrays":
            typ, xs = v
            xs = [np.array(x, copy=True) for x in xs]
            setattr(layer, k, tuple(xs) if typ == "tuple" else xs)
        elif kind == "generator":
            g = layer.__dict__.get(k)
            if not isinstance(g, np.random.Generator) or \
                    type(g.bit_generator).__name__ != v["bit_generator"]:
                g = np.random.Generator(getattr(np.random, v["bit_generator"])())
                setattr(layer, k, g)
            g.bit_generator.state = v
        elif kind == "mjdata":
            if mj is None:
                raise ValueError(f"{where}: the saved state holds MuJoCo data; install mujoco")
            data, model = layer.__dict__.get(k), layer.__dict__.get("model")
            spec = mj.mjtState.mjSTATE_INTEGRATION
            if data is None or model is None or mj.mj_stateSize(model, spec) != len(v):
                raise ValueError(f"{where}: the saved MuJoCo state does not fit this model")
            mj.mj_setState(model, data, np.asarray(v, dtype=np.float64), spec)
        else:
            raise ValueError(f"{where}: unknown entry {kind!r} in the saved environment state")


def restore_env_state(venv: Any, state: dict[str, Any]) -> None:
    """Write ``state`` (:func:`capture_env_state` of an environment built the same way) into
    ``venv``.

    Raises
    ------
    ValueError
        When ``venv`` is built differently (other sub-environment count or wrapper chain).
    """
    envs = getattr(venv, "envs", None)
    if envs is None:
        raise ValueError("this vector environment runs its environments in other processes; "
                         "its state cannot be restored")
    if len(envs) != len(state["envs"]):
        raise ValueError(f"the saved environment state has {len(state['envs'])} environments, "
                         f"this vector environment {len(envs)}")
    _restore_layer(venv, state["vector"], "vector environment")
    for i, (e, recs) in enumerate(zip(envs, state["envs"], strict=True)):
        layers = _layers(e)
        if len(layers) != len(recs):
            raise ValueError(f"environment {i}: the saved state has {len(recs)} wrapper layers, "
                             f"this one {len(layers)} (another construction)")
        for layer, rec in zip(layers, recs, strict=True):
            _restore_layer(layer, rec, f"environment {i}")
