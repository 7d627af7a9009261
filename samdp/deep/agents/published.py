"""Released agents of the SA-PPO / ATLA code family as our own :class:`~samdp.deep.agents.agent.Agent`.

The authors of SA-PPO, ATLA, PA-AD and WocaR-RL (and the repositories built on their code)
release agents as ``.model`` files: a ``torch.save`` dict with ``policy_model`` and ``val_model``
state dicts, the pickled environment wrappers ``envs`` (whose ``state_filter`` holds the frozen
observation statistics) and, depending on the method, optimisers, an adversary
(``adversary_policy_model``) or a worst-case Q network (``q_model``). ``load_published`` reads
such a file without the authors' code and without running pickled code
(:mod:`samdp.deep.agents.safe_unpickle`), so that every attack runs on it as on our own agents::

    agent = load_published("atla/SAPPO/model-sappo-convex-hopper.model")   # env_id Hopper-v5
    # or, anywhere an agent spec is taken:  --agent published:PATH

What is read, and how it maps onto our agent:

- the layout from the state dict: an MLP policy (``affine_layers.0/1``, tanh, ``final_mean``,
  state-independent ``log_stdev``) or an LSTM one (``embedding_layer`` without activation,
  ``lstm``, ``output_layer``; the inherited ``affine_layers``/``final_mean`` it also saves are
  unused); the value net the same with ``final``. Other keys (optimisers, adversaries, ``q_model``)
  are listed in ``agent.meta["ignored_keys"]``.
- the observation filter ``envs[0].state_filter`` (a ZFilter over a RunningStat ``_n, _M, _S``):
  ``clip((x - M) / (sqrt(S / (n - 1)) + 1e-8), -10, 10)``, which is our normaliser's formula.
- the environment: the pickled gym class (``HopperEnv`` ...), else the file name; ``env_id``
  defaults to the family's ``-v5`` id, and the networks are checked against its spaces.

Observation layouts that differ between the authors' gym ``-v2`` and Gymnasium ``-v5``:

- **Ant**: ``-v2`` observes 111 numbers (13 qpos, 14 qvel, and the clipped external contact
  forces of 14 bodies, 6 each, the world body's first, at entries 27-32); ``-v5`` leaves the world
  body out (105). The world body's entries are always 0 in ``-v2`` (the filter records mean 0 and
  no variance; a file where they are not is refused), so they are dropped together with the
  6 matching input columns of the first layer: the same function of the other 105 entries. (On
  ``-v2`` an attack could also perturb those 6 constant entries; on ``-v5`` they do not exist.)
- **Entries that never varied in training** (variance 0 in the filter, e.g. the contact forces of
  agents trained under MuJoCo 2, which reports them as 0): the agent only ever saw 0 there after
  normalisation, so the loaded normaliser keeps them at 0 (standard deviation 1e30 instead of
  dividing a -v5 force by 1e-8 and clipping it to +-10). Attacks still perturb them, as on -v2.
- **Walker2d**: ``-v5``'s model gives both feet friction 1.9, ``-v2``'s 0.9 and 1.9; the id
  ``v2model/Walker2d-v5`` (see :mod:`samdp.deep.envs.vector`) is Walker2d-v5 on the ``-v2`` model file.

The released adversaries (``attack-*.model``) load with :func:`load_published_adversary` as a
fixed adversary for the "optimal" attack (``--set adversary_file=PATH``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from samdp.deep.agents.agent import Agent
from samdp.deep.agents.safe_unpickle import record_class, record_state, safe_torch_load
from samdp.deep.engine.networks import make_networks
from samdp.deep.engine.normalize import ObsNormalizer

__all__ = ["load_published", "load_published_adversary", "read_published", "PublishedFile",
           "OptimizerRecord", "PublishedFormatError", "PUBLISHED_PREFIX", "ENV_FAMILIES", "published_key",
           "RELEASED_METHODS", "released_method", "authors_adversary_file"]

#: the agent-spec prefix (``--agent published:PATH``)
PUBLISHED_PREFIX = "published:"
#: modules whose pickled objects become inert records (the authors' package, gym, mujoco-py)
_INERT_MODULES = ("policy_gradients", "src.policy_gradients", "gym", "mujoco_py",
                  "numpy.random._pickle")
#: gym class name (or file-name word) -> Gymnasium family, and the ``-v2`` observation sizes
ENV_FAMILIES: dict[str, str] = {"hopper": "Hopper", "walker": "Walker2d", "walker2d": "Walker2d",
                                "halfcheetah": "HalfCheetah", "half_cheetah": "HalfCheetah",
                                "ant": "Ant"}
#: folder of a released file (``atla/<SETTING>/``, ``pa-atla/``, ``wocar/``, as the authors'
#: repositories name them) -> the method of :mod:`samdp.deep.methods` it was trained with (the
#: authors' PA-ATLA-PPO configurations train the agent with the SA-PPO step: ``pa-atla-ppo-sa``)
RELEASED_METHODS: dict[str, str] = {
    "atla/PPO": "ppo", "atla/SAPPO": "sa-ppo", "atla/ATLA-PPO": "atla-ppo",
    "atla/LSTM-PPO": "ppo-lstm", "atla/ATLA-LSTM-PPO": "atla-ppo-lstm",
    "atla/ATLA-LSTM-SAPPO": "atla-ppo-lstm-sa", "pa-atla": "pa-atla-ppo-sa", "wocar": "wocar-ppo"}
_V2_OBS = {"Hopper": 11, "Walker2d": 17, "HalfCheetah": 17, "Ant": 111}
#: Ant-v2's world-body contact-force entries, absent from Ant-v5
_ANT_WORLD = slice(27, 33)
_ZERO_VARIANCE_STD = 1e30
_MLP_POLICY = ("affine_layers.0.weight", "affine_layers.1.weight", "final_mean.weight",
               "log_stdev")
_LSTM_CORE = ("embedding_layer.weight", "lstm.weight_ih_l0", "lstm.weight_hh_l0")


class PublishedFormatError(ValueError):
    """A released ``.model`` file whose content does not have the layout this loader knows."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path}: {problem}")


@dataclass(frozen=True)
class OptimizerRecord:
    """What a released file's saved optimizer (a torch ``Adam.state_dict()``) tells of the run.

    Attributes
    ----------
    initial_lr : float or None
        The learning rate the run started from (its learning-rate scheduler's ``initial_lr``:
        the authors anneal it linearly to 0); None where no scheduler was attached.
    lr : float or None
        The learning rate when the file was saved.
    updates : int or None
        Adam steps taken by the first parameter (optimizer updates over the whole run); None
        where the optimizer holds no state.
    """

    initial_lr: float | None
    lr: float | None
    updates: int | None


def _optimizer_record(opt: Any) -> OptimizerRecord | None:
    """The :class:`OptimizerRecord` of a saved optimizer state dict, or None if ``opt`` is not one."""
    if not isinstance(opt, dict) or not isinstance(opt.get("param_groups"), list):
        return None
    group = opt["param_groups"][0] if opt["param_groups"] else {}
    state = opt.get("state") or {}
    first = next(iter(state.values()), {}) if isinstance(state, dict) else {}
    step = first.get("step") if isinstance(first, dict) else None

    def num(x: Any) -> float | None:
        return None if x is None else float(x)

    return OptimizerRecord(initial_lr=num(group.get("initial_lr")), lr=num(group.get("lr")),
                           updates=None if step is None else int(float(step)))


@dataclass
class PublishedFile:
    """The parts of a released ``.model`` file that define an agent (read, not yet mapped).

    ``filter_mean``, ``filter_s`` ``(obs_dim,)`` float64 and ``filter_n`` are the RunningStat's
    ``_M``, ``_S``, ``_n``; ``family`` is the environment family the file says it was trained on
    (None if it does not say); ``keys`` the top-level keys of the file; ``optimizers`` the
    saved optimizers (``{"policy_opt": OptimizerRecord, ...}``, each top-level ``*_opt`` entry
    that is an optimizer state dict): the learning rates and update counts the authors' run used.
    """

    path: Path
    format: str
    policy: dict[str, torch.Tensor]
    value: dict[str, torch.Tensor] | None
    adversary: dict[str, torch.Tensor] | None
    filter_mean: np.ndarray
    filter_s: np.ndarray
    filter_n: int
    filter_clip: float
    family: str | None
    keys: list[str] = field(default_factory=list)
    optimizers: dict[str, OptimizerRecord] = field(default_factory=dict)

    @property
    def layout(self) -> str:
        """``"mlp"`` or ``"lstm"``: the policy's layout; PublishedFormatError if neither."""
        return _layout(self.path, self.policy, "policy_model")


def published_key(path: str | Path) -> str:
    """The file's path below a ``released-agents`` folder without ``.model``
    (e.g. ``atla/SAPPO/model-sappo-convex-hopper``); else its name without ``.model``."""
    parts = Path(path).resolve().parts
    if "released-agents" in parts:
        rest = parts[len(parts) - parts[::-1].index("released-agents"):]
    else:
        rest = (Path(path).name,)
    key = "/".join(rest)
    return key[:-len(".model")] if key.endswith(".model") else key


def released_method(key: str, network: str | None = None) -> str | None:
    """The training method of released file ``key`` (:func:`published_key`, e.g.
    ``atla/SAPPO/model-sappo-convex-hopper`` -> ``sa-ppo``), or None outside
    :data:`RELEASED_METHODS`' folders; with the file's ``network`` ("mlp"/"lstm"), that
    method's variant for it where one is registered (:func:`samdp.deep.methods.with_network`:
    the LSTM ``pa-atla/pa_atla_halfcheetah`` -> ``pa-atla-ppo-lstm-sa``)."""
    from samdp.deep.methods import with_network

    folder = key.rsplit("/", 1)[0] if "/" in key else ""
    method = RELEASED_METHODS.get(folder)
    return with_network(method, network) if method and network else method


def authors_adversary_file(path: str | Path) -> Path | None:
    """The authors' own learned adversary against released agent ``path``
    (``<SETTING>/model-NAME.model`` -> ``<SETTING>/attack-NAME.model`` beside it), or None."""
    p = Path(path)
    if not p.name.startswith("model-"):
        return None
    f = p.with_name("attack-" + p.name[len("model-"):])
    return f if f.exists() else None


def _file_format(path: Path) -> str:
    with open(path, "rb") as f:
        return "zip" if f.read(4) == b"PK\x03\x04" else "legacy"


def _family_from_name(path: Path) -> str | None:
    words = set(re.split(r"[-_.]", path.name.lower()))
    found = {ENV_FAMILIES[w] for w in words if w in ENV_FAMILIES}
    return found.pop() if len(found) == 1 else None


def _family_from_envs(envs: Any) -> str | None:
    """The family of the gym environment class pickled in ``envs[0]`` (through its wrappers)."""
    if not isinstance(envs, list | tuple) or not envs:
        return None
    obj = record_state(envs[0]).get("env")
    for _ in range(8):  # wrappers
        cls = record_class(obj)
        if cls is None:
            return None
        name = cls.rsplit(".", 1)[-1].lower().removesuffix("env")
        if name in ENV_FAMILIES:
            return ENV_FAMILIES[name]
        obj = record_state(obj).get("env")
    return None


def _state_filter(path: Path, envs: Any) -> tuple[np.ndarray, np.ndarray, int, float]:
    """``(M, S, n, clip)`` of ``envs[0].state_filter`` (a ZFilter with centring and scaling)."""
    try:
        zf = record_state(record_state(envs[0])["state_filter"])
        rs = record_state(zf["rs"])
        mean, s, n = np.asarray(rs["_M"], np.float64), np.asarray(rs["_S"], np.float64), rs["_n"]
    except (KeyError, IndexError, TypeError) as e:
        raise PublishedFormatError(path, "no observation filter (envs[0].state_filter with a "
                                         f"RunningStat _n, _M, _S) in the file: {e!r}") from e
    if not (zf.get("center", True) and zf.get("scale", True)):
        raise PublishedFormatError(path, "the observation filter does not centre and scale "
                                         f"(center={zf.get('center')}, scale={zf.get('scale')})")
    prev = record_class(zf.get("prev_filter"))
    if prev is not None and not prev.endswith(".Identity"):
        raise PublishedFormatError(path, f"the observation filter is chained after {prev}, "
                                         "which this loader does not apply")
    clip = zf.get("clip")
    if int(n) < 2:
        raise PublishedFormatError(path, f"the observation filter has seen {n} observations")
    return mean, s, int(n), float("inf") if clip is None else float(clip)


def read_published(path: str | Path) -> PublishedFile:
    """Read a released ``.model`` file (zip or legacy format) without running pickled code.

    Raises
    ------
    FileNotFoundError, UnsafePickleError, PublishedFormatError
        No file; a pickled global outside the authors' classes (nothing of it runs); a dict
        without ``policy_model`` or an observation filter.
    """
    p = Path(path)
    d = safe_torch_load(p, _INERT_MODULES)
    if not isinstance(d, dict) or not isinstance(d.get("policy_model"), dict):
        got = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise PublishedFormatError(p, f"not a released agent: expected a dict with "
                                      f"'policy_model' and 'val_model', got {got}")
    mean, s, n, clip = _state_filter(p, d.get("envs"))
    family = _family_from_envs(d.get("envs")) or _family_from_name(p)
    return PublishedFile(path=p, format=_file_format(p), policy=d["policy_model"],
                         value=d.get("val_model"), adversary=d.get("adversary_policy_model"),
                         filter_mean=mean, filter_s=s, filter_n=n, filter_clip=clip,
                         family=family, keys=sorted(d),
                         optimizers={k: r for k in sorted(d) if k.endswith("_opt")
                                     and (r := _optimizer_record(d[k])) is not None})


def _layout(path: Path, sd: dict[str, torch.Tensor], what: str) -> str:
    if all(k in sd for k in _LSTM_CORE) and "output_layer.weight" in sd:
        return "lstm"
    if all(k in sd for k in _MLP_POLICY):
        return "mlp"
    raise PublishedFormatError(path, f"the {what} has neither the MLP layout "
                                     f"({', '.join(_MLP_POLICY)}) nor the LSTM one "
                                     f"({', '.join(_LSTM_CORE)}, output_layer.weight); keys: "
                                     f"{', '.join(sorted(sd))}")


def _policy_state(sd: dict[str, torch.Tensor], kind: str) -> dict[str, torch.Tensor]:
    """Our policy net's state dict from the authors' policy state dict."""
    if kind == "mlp":
        return {**_mlp_state(sd, "mean_net", "final_mean"), "log_std": sd["log_stdev"]}
    return {**_lstm_core_state(sd), "head.weight": sd["output_layer.weight"],
            "head.bias": sd["output_layer.bias"], "log_std": sd["log_stdev"]}


def _mlp_state(sd: dict[str, torch.Tensor], ours: str, head: str) -> dict[str, torch.Tensor]:
    """The authors' tanh MLP (``affine_layers.0/1``, then ``head``) as our ``ours.0/2/4``."""
    layers = ("affine_layers.0", "affine_layers.1", head)
    return {f"{ours}.{2 * i}.{k}": sd[f"{theirs}.{k}"] for i, theirs in enumerate(layers)
            for k in ("weight", "bias")}


def _lstm_core_state(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    out = {"embed.weight": sd["embedding_layer.weight"], "embed.bias": sd["embedding_layer.bias"]}
    for k in ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"):
        out[f"lstm.{k}"] = sd[f"lstm.{k}"]
    return out


def _value_state(sd: dict[str, torch.Tensor], kind: str) -> dict[str, torch.Tensor]:
    if kind == "mlp":
        return _mlp_state(sd, "net", "final")
    return {**_lstm_core_state(sd), "head.weight": sd["final.weight"],
            "head.bias": sd["final.bias"]}


def _input_weight_keys(kind: str, net: str) -> tuple[str, ...]:
    return ("embed.weight",) if kind == "lstm" else (f"{net}.0.weight",)


def _drop_inputs(state: dict[str, torch.Tensor], keys: tuple[str, ...], drop: slice
                 ) -> dict[str, torch.Tensor]:
    out = dict(state)
    for k in keys:
        w = state[k]
        out[k] = torch.cat([w[:, :drop.start], w[:, drop.stop:]], dim=1).contiguous()
    return out


def _drop_outputs(state: dict[str, torch.Tensor], kind: str, drop: slice
                  ) -> dict[str, torch.Tensor]:
    out = dict(state)
    head = "head" if kind == "lstm" else "mean_net.4"
    for k in (f"{head}.weight", f"{head}.bias", "log_std"):
        t = state[k]
        out[k] = torch.cat([t[:drop.start], t[drop.stop:]], dim=0).contiguous()
    return out


def _env_spaces(env_id: str) -> tuple[int, np.ndarray, np.ndarray]:
    from samdp.deep.envs.vector import make_env

    env = make_env(env_id)
    try:
        return (int(env.observation_space.shape[0]), env.action_space.low.astype(np.float32),
                env.action_space.high.astype(np.float32))
    finally:
        env.close()


def _resolve_env(pf: PublishedFile, env_id: str | None, obs_dim: int) -> tuple[str, str]:
    """``(env_id, family)``: the given id checked against the file, else the family's -v5 id."""
    family = pf.family
    if env_id is None and family is None:
        by_size = [f for f, n in _V2_OBS.items() if n == obs_dim]
        family = by_size[0] if len(by_size) == 1 else None
    if env_id is None:
        if family is None:
            raise PublishedFormatError(pf.path, f"cannot tell the environment: the file names "
                                                f"no gym class and its {obs_dim}-dim observation "
                                                "fits several; pass env_id (--env)")
        return f"{family}-v5", family
    given = str(env_id).split("-v")[0].split("/")[-1]
    if family is not None and given != family:
        raise PublishedFormatError(pf.path, f"trained on {family} (gym -v2), not {env_id}")
    return str(env_id), given


def _normalizer(mean: np.ndarray, s: np.ndarray, n: int, clip: float) -> ObsNormalizer:
    """Our normaliser with the authors' statistics; never-varying entries held at 0."""
    var = s / n  # population variance: our std is sqrt(var * n / (n - 1)) = sqrt(S / (n - 1))
    var = np.where(s > 0, var, _ZERO_VARIANCE_STD ** 2 * (n - 1) / n)
    norm = ObsNormalizer(mean.shape[0], clip=clip)
    norm.rms.load_state_dict({"mean": mean, "var": var, "count": n})
    return norm


def _ant_filter(pf: PublishedFile) -> tuple[np.ndarray, np.ndarray]:
    m, s = pf.filter_mean, pf.filter_s
    if np.any(m[_ANT_WORLD] != 0) or np.any(s[_ANT_WORLD] != 0):
        raise PublishedFormatError(pf.path, "the Ant-v2 world-body entries (27-32) are not the "
                                            "constant 0 of gym -v2: cannot map the observation "
                                            "to Ant-v5")
    keep = np.r_[0:_ANT_WORLD.start, _ANT_WORLD.stop:m.shape[0]]
    return m[keep], s[keep]


def _arch(sd: dict, kind: str, in_key: str, obs_dim: int, act_dim: int) -> dict:
    """The :func:`make_networks` architecture of a policy state dict in our layout (``sd``, its
    input weight ``in_key``): hidden widths read from its weights."""
    hidden = int(sd[in_key].shape[0])
    return {"kind": kind, "obs_dim": obs_dim, "act_dim": act_dim,
            "hidden": [hidden] if kind == "lstm" else [hidden, int(sd["mean_net.2.weight"]
                                                                  .shape[0])],
            "init_log_std": 0.0}


def load_published(path: str | Path, env_id: str | None = None, *, seed: int = 0) -> Agent:
    """A released agent (``.model`` of the SA-PPO / ATLA code family) as an :class:`Agent`.

    Parameters
    ----------
    path : str or Path
        The file (torch zip or legacy format); ``published:PATH`` is accepted too.
    env_id : str, optional
        Gymnasium id to act in; default the ``-v5`` id of the environment the file was trained on
        (from its pickled gym class, else its name). The networks are checked against its spaces.
    seed : int
        Seeds the agent's stochastic actions.

    Returns
    -------
    Agent
        On raw ``env_id`` observations, with the file's frozen observation statistics;
        ``meta`` records the file, its format, ``published_key``, the layout, the keys ignored
        and the observation mapping applied.

    Raises
    ------
    FileNotFoundError, UnsafePickleError, PublishedFormatError
    """
    s = str(path)
    p = Path(s[len(PUBLISHED_PREFIX):] if s.startswith(PUBLISHED_PREFIX) else s)
    pf = read_published(p)
    kind = pf.layout
    if pf.value is None:
        raise PublishedFormatError(p, "no value net (val_model) in the file")
    pol_sd, val_sd = _policy_state(pf.policy, kind), _value_state(pf.value, kind)
    in_key = _input_weight_keys(kind, "mean_net")[0]
    file_obs = int(pol_sd[in_key].shape[1])
    if pf.filter_mean.shape != (file_obs,):
        raise PublishedFormatError(p, f"the observation filter has {pf.filter_mean.shape[0]} "
                                      f"entries, the policy takes {file_obs}")
    env_id, family = _resolve_env(pf, env_id, file_obs)
    env_obs, low, high = _env_spaces(env_id)
    mean, s2, mapping = pf.filter_mean, pf.filter_s, []
    if family == "Ant" and file_obs == _V2_OBS["Ant"] and env_obs == file_obs - 6:
        mean, s2 = _ant_filter(pf)
        pol_sd = _drop_inputs(pol_sd, (in_key,), _ANT_WORLD)
        val_sd = _drop_inputs(val_sd, _input_weight_keys(kind, "net"), _ANT_WORLD)
        mapping.append("Ant-v2 world-body contact forces (entries 27-32, always 0) dropped")
    obs_dim, act_dim = int(mean.shape[0]), int(pol_sd["log_std"].shape[0])
    if obs_dim != env_obs or act_dim != low.shape[0]:
        raise PublishedFormatError(p, f"the agent observes {obs_dim} and acts in {act_dim} "
                                      f"dimensions; {env_id} observes {env_obs} and acts in "
                                      f"{low.shape[0]}")
    constant = np.flatnonzero(s2 == 0)
    if constant.size:
        mapping.append(f"{constant.size} entries constant in training held at their training "
                       f"value: {constant.tolist()}")
    arch = _arch(pol_sd, kind, in_key, obs_dim, act_dim)
    pol, val = make_networks(arch)
    try:
        pol.load_state_dict({k: v.float() for k, v in pol_sd.items()})
        val.load_state_dict({k: v.float() for k, v in val_sd.items()})
    except RuntimeError as e:
        raise PublishedFormatError(p, f"the networks do not fit the {kind} layout: {e}") from e
    used = {"policy_model", "val_model", "envs"}
    meta = {"env_id": env_id, "method": "published", "source": "published",
            "published_file": str(p), "published_key": published_key(p), "format": pf.format,
            "layout": kind, "trained_on": f"{pf.family or family}-v2 (gym, mujoco-py)",
            "ignored_keys": [k for k in pf.keys if k not in used],
            "observation_mapping": mapping, "filter_count": pf.filter_n,
            "normalization": "the released file's observation filter"}
    return Agent(pol, val, _normalizer(mean, s2, pf.filter_n, pf.filter_clip), low, high, arch,
                 meta, seed=seed)


def load_published_adversary(path: str | Path, victim: Any) -> Agent:
    """The learned adversary of a released ``attack-*.model`` file, for ``victim``.

    The authors' adversary acts on the victim's normalised observation (no filter of its own)
    and perturbs it by ``eps * hardtanh(mean)``: it loads as an :class:`Agent` with an identity
    normaliser and action bounds +-1, which :class:`~samdp.deep.attacks.optimal.OptimalAttack`
    applies as ``s + eps * clip(mean, -1, 1)``. For an Ant-v5 victim the world-body entries
    (27-32) are dropped from the adversary's input and output, as from the victim's input.

    Raises
    ------
    PublishedFormatError
        No ``adversary_policy_model`` in the file, or its size does not fit ``victim``.
    """
    s = str(path)
    p = Path(s[len(PUBLISHED_PREFIX):] if s.startswith(PUBLISHED_PREFIX) else s)
    pf = read_published(p)
    if pf.adversary is None:
        raise PublishedFormatError(p, "no adversary (adversary_policy_model) in the file")
    kind = _layout(p, pf.adversary, "adversary_policy_model")
    sd = _policy_state(pf.adversary, kind)
    in_key = _input_weight_keys(kind, "mean_net")[0]
    n_in, n_out = int(sd[in_key].shape[1]), int(sd["log_std"].shape[0])
    want = int(victim.obs_dim)
    if n_in == n_out == _V2_OBS["Ant"] and want == n_in - 6:
        sd = _drop_outputs(_drop_inputs(sd, (in_key,), _ANT_WORLD), kind, _ANT_WORLD)
        n_in = n_out = want
    if n_in != want or n_out != want:
        raise PublishedFormatError(p, f"the adversary takes {n_in} and outputs {n_out} "
                                      f"numbers; the victim observes {want}")
    arch = _arch(sd, kind, in_key, want, want)
    pol, val = make_networks(arch)
    pol.load_state_dict({k: v.float() for k, v in sd.items()})
    norm = ObsNormalizer(want, clip=float("inf"), eps=0.0)
    # identity: mean 0 and std sqrt(var * n / (n - 1)) = 1 exactly
    norm.rms.load_state_dict({"mean": np.zeros(want), "var": np.full(want, 0.5), "count": 2})
    meta = {"env_id": getattr(victim, "meta", {}).get("env_id"), "source": "published",
            "published_file": str(p), "published_key": published_key(p), "format": pf.format,
            "layout": kind, "adversary_settings": {"adversary_file": str(p)}}
    return Agent(pol, val, norm, -np.ones(want, np.float32), np.ones(want, np.float32), arch,
                 meta)
