"""Small ``.model`` files in the released agents' layout, written by the tests themselves.

The authors' classes are imitated by classes of the same module and name (``policy_gradients.
custom_env.Env``, ``policy_gradients.torch_utils.ZFilter``, ``gym.envs.mujoco.hopper.HopperEnv``
...), pickled from fake modules that are removed again, so the loader under test never has them
to import. ``reference_mean`` is the authors' forward pass written out in numpy.
"""

from __future__ import annotations

import contextlib
import sys
import types
from pathlib import Path

import numpy as np
import torch

_FAKE = {
    "policy_gradients": (), "policy_gradients.custom_env": ("Env",),
    "policy_gradients.torch_utils": ("ZFilter", "RunningStat", "Identity", "RewardFilter"),
    "gym": (), "gym.wrappers": (), "gym.wrappers.time_limit": ("TimeLimit",),
    "gym.envs": (), "gym.envs.mujoco": (),
    "gym.envs.mujoco.hopper": ("HopperEnv",), "gym.envs.mujoco.ant": ("AntEnv",),
    "gym.envs.mujoco.walker2d": ("Walker2dEnv",),
}


@contextlib.contextmanager
def fake_author_modules():
    """Put the imitation modules in ``sys.modules`` for pickling, and take them out after."""
    made = {}
    for name, classes in _FAKE.items():
        mod = types.ModuleType(name)
        for cls in classes:
            setattr(mod, cls, type(cls, (), {"__module__": name, "__qualname__": cls}))
        made[name] = mod
    saved = {k: sys.modules.get(k) for k in made}
    sys.modules.update(made)
    try:
        yield made
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


def _obj(mods: dict, module: str, cls: str, **attrs):
    o = getattr(mods[module], cls)()
    o.__dict__.update(attrs)
    return o


def mlp_state(obs_dim: int, out_dim: int, head: str, rng: np.random.Generator,
              hidden: int = 64) -> dict[str, torch.Tensor]:
    def t(*shape: int) -> torch.Tensor:
        return torch.from_numpy(rng.normal(0.0, 0.3, shape).astype(np.float32))

    sd = {"affine_layers.0.weight": t(hidden, obs_dim), "affine_layers.0.bias": t(hidden),
          "affine_layers.1.weight": t(hidden, hidden), "affine_layers.1.bias": t(hidden),
          f"{head}.weight": t(out_dim, hidden), f"{head}.bias": t(out_dim)}
    if head == "final_mean":
        sd["log_stdev"] = t(out_dim)
    return sd


def lstm_state(obs_dim: int, out_dim: int, head: str, rng: np.random.Generator,
               hidden: int = 64) -> dict[str, torch.Tensor]:
    def t(*shape: int) -> torch.Tensor:
        return torch.from_numpy(rng.normal(0.0, 0.3, shape).astype(np.float32))

    sd = {"embedding_layer.weight": t(hidden, obs_dim), "embedding_layer.bias": t(hidden),
          "lstm.weight_ih_l0": t(4 * hidden, hidden), "lstm.weight_hh_l0": t(4 * hidden, hidden),
          "lstm.bias_ih_l0": t(4 * hidden), "lstm.bias_hh_l0": t(4 * hidden),
          f"{'output_layer' if head == 'final_mean' else 'final'}.weight": t(out_dim, hidden),
          f"{'output_layer' if head == 'final_mean' else 'final'}.bias": t(out_dim)}
    if head == "final_mean":  # the inherited MLP layers the authors' LSTM policy saves, unused
        sd.update({k: v for k, v in mlp_state(obs_dim, out_dim, head, rng, hidden).items()})
    return sd


def write_released(path: Path, *, kind: str = "mlp", env: str = "hopper", obs_dim: int = 11,
                   act_dim: int = 3, legacy: bool = False, seed: int = 0,
                   adversary: bool = False, extra: dict | None = None,
                   filter_mean: np.ndarray | None = None,
                   filter_s: np.ndarray | None = None) -> dict:
    """Write a released-layout file; returns its policy/value/adversary state dicts and filter."""
    rng = np.random.default_rng(seed)
    make = mlp_state if kind == "mlp" else lstm_state
    pol, val = make(obs_dim, act_dim, "final_mean", rng), make(obs_dim, 1, "final", rng)
    n = 1000
    mean = rng.normal(0, 1, obs_dim) if filter_mean is None else filter_mean
    s = rng.uniform(0.5, 3.0, obs_dim) * (n - 1) if filter_s is None else filter_s
    env_cls = {"hopper": ("gym.envs.mujoco.hopper", "HopperEnv"),
               "ant": ("gym.envs.mujoco.ant", "AntEnv"),
               "walker": ("gym.envs.mujoco.walker2d", "Walker2dEnv"), None: None}[env]
    with fake_author_modules() as mods:
        inner = _obj(mods, *env_cls) if env_cls else None
        tl = _obj(mods, "gym.wrappers.time_limit", "TimeLimit", env=inner,
                  _max_episode_steps=1000)
        rs = _obj(mods, "policy_gradients.torch_utils", "RunningStat", _n=n, _M=mean, _S=s)
        zf = _obj(mods, "policy_gradients.torch_utils", "ZFilter", center=True, scale=True,
                  clip=10.0, rs=rs, prev_filter=_obj(mods, "policy_gradients.torch_utils",
                                                     "Identity"))
        e = _obj(mods, "policy_gradients.custom_env", "Env", env=tl, state_filter=zf)
        d = {"policy_model": pol, "val_model": val, "policy_opt": {"state": {}},
             "val_opt": {"state": {}}, "envs": [e]}
        if adversary:
            d["adversary_policy_model"] = make(obs_dim, obs_dim, "final_mean", rng)
            d["adversary_val_model"] = make(obs_dim, 1, "final", rng)
        d.update(extra or {})
        if legacy:
            torch.save(d, path, _use_new_zipfile_serialization=False)
        else:
            torch.save(d, path)
    return {"policy": pol, "value": val, "adversary": d.get("adversary_policy_model"),
            "mean": mean, "s": s, "n": n}


def _np(sd: dict, k: str) -> np.ndarray:
    return sd[k].numpy().astype(np.float64)


def reference_filter(x: np.ndarray, mean: np.ndarray, s: np.ndarray, n: int) -> np.ndarray:
    """The authors' ZFilter at test time: ``clip((x - M) / (sqrt(S / (n - 1)) + 1e-8), -10, 10)``."""
    return np.clip((x - mean) / (np.sqrt(s / (n - 1)) + 1e-8), -10.0, 10.0)


def reference_mlp(sd: dict, x: np.ndarray, head: str = "final_mean") -> np.ndarray:
    h = np.tanh(x @ _np(sd, "affine_layers.0.weight").T + _np(sd, "affine_layers.0.bias"))
    h = np.tanh(h @ _np(sd, "affine_layers.1.weight").T + _np(sd, "affine_layers.1.bias"))
    return h @ _np(sd, f"{head}.weight").T + _np(sd, f"{head}.bias")


def reference_lstm(sd: dict, xs: np.ndarray) -> np.ndarray:
    """Means of the authors' LSTM policy over one episode ``xs`` ``(T, obs_dim)``: embedding
    (no activation), LSTM with gates (input, forget, cell, output), zero start state."""
    H = sd["lstm.weight_hh_l0"].shape[1]
    h, c, out = np.zeros(H), np.zeros(H), []
    for x in xs:
        e = x @ _np(sd, "embedding_layer.weight").T + _np(sd, "embedding_layer.bias")
        g = (e @ _np(sd, "lstm.weight_ih_l0").T + _np(sd, "lstm.bias_ih_l0")
             + h @ _np(sd, "lstm.weight_hh_l0").T + _np(sd, "lstm.bias_hh_l0"))
        i, f = 1 / (1 + np.exp(-g[:H])), 1 / (1 + np.exp(-g[H:2 * H]))
        cc, o = np.tanh(g[2 * H:3 * H]), 1 / (1 + np.exp(-g[3 * H:]))
        c = f * c + i * cc
        h = o * np.tanh(c)
        out.append(h @ _np(sd, "output_layer.weight").T + _np(sd, "output_layer.bias"))
    return np.array(out)
