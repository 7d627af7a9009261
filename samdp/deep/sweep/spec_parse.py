"""Reading a sweep spec: :func:`load_spec` (a YAML file, with ``base:`` files merged in) and
:func:`parse_spec` (a mapping), each layer checked with errors naming the key
(:class:`~samdp.deep.sweep.spec.SpecError`); the format is documented in :mod:`samdp.deep.sweep.spec`."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from samdp.checks import did_you_mean
from samdp.deep.cli_args import load_yaml
from samdp.deep.sweep.kinds import KIND_MODULES, load_kind
from samdp.deep.sweep.spec import (
    SELECT_BY,
    AttackSpec,
    MoreSeeds,
    OutsideAgent,
    SpecError,
    SweepSpec,
    TrainSpec,
)

__all__ = ["parse_spec", "load_spec"]


def _check_keys(d: dict, allowed: list[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            raise SpecError(f"{where}: unknown key {k!r}{did_you_mean(k, allowed, 2)} "
                            f"(allowed: {', '.join(allowed)})")


_FLOAT_LIKE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def _no_float_strings(v: Any, where: str) -> None:
    """A number in quotes (``"1e-4"``) is a string, which an attack's setting would refuse only in
    a worker: catch it here. (Unquoted, :func:`load_spec` reads ``1e-4`` as a number.)"""
    if isinstance(v, str) and _FLOAT_LIKE.match(v):
        raise SpecError(f"{where}: {v!r} is a string; write the number without quotes")
    if isinstance(v, dict):
        for k, x in v.items():
            _no_float_strings(x, f"{where}.{k}")
    if isinstance(v, list):
        for x in v:
            _no_float_strings(x, where)


def _mapping(v: Any, where: str) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(f"{where} must be a mapping (key: value), got {type(v).__name__}")
    _no_float_strings(v, where)
    return dict(v)


def _str_list(v: Any, where: str) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise SpecError(f"{where} must be a non-empty list of names, got {v!r}")
    if len(set(v)) != len(v):
        raise SpecError(f"{where} lists a name twice: {v}")
    return tuple(v)


def _pos_int(v: Any, where: str) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SpecError(f"{where} must be a positive integer, got {v!r}")
    return v


def _per_method(v: dict, methods: tuple[str, ...], where: str, what: str,
                parse: Any) -> dict[str, Any]:
    """``{method: value, "default": value}``, every method covered, each value by ``parse``."""
    for k in v:
        if k != "default" and k not in methods:
            raise SpecError(f"{where}.{k}: not one of train.methods {list(methods)} "
                            f"(or 'default')")
    missing = [m for m in methods if m not in v]
    if missing and "default" not in v:
        raise SpecError(f"{where} has no {what} for {missing} (add them or 'default')")
    return {k: parse(x, f"{where}.{k}") for k, x in v.items()}


def _steps(v: Any, methods: tuple[str, ...], where: str) -> int | dict[str, int]:
    if not isinstance(v, dict):
        return _pos_int(v, where)
    return _per_method(v, methods, where, "steps", _pos_int)


def _int(v: Any, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where} must be an integer, got {v!r}")
    return v


def _grid(v: Any, where: str) -> dict[str, list[Any]]:
    g = _mapping(v, where)
    for k, vals in g.items():
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{where}.{k} must be a non-empty list of values, got {vals!r}")
    return g


def _method_seeds(v: Any, methods: tuple[str, ...],
                  where: str) -> tuple[int, ...] | dict[str, tuple[int, ...]]:
    """``train.seeds``: one seed list for every method, or ``{method: seeds, "default": seeds}``
    (a mapping whose keys are not ``count``/``start``)."""
    if not isinstance(v, dict) or set(v) <= {"count", "start"}:
        return _seeds(v, where)
    return _per_method(v, methods, where, "seeds", _seeds)


def _seeds(v: Any, where: str) -> tuple[int, ...]:
    if isinstance(v, dict):
        _check_keys(v, ["count", "start"], where)
        start = v.get("start", 0)
        if isinstance(start, bool) or not isinstance(start, int):
            raise SpecError(f"{where}.start must be an integer, got {start!r}")
        return tuple(range(start, start + _pos_int(v.get("count"), f"{where}.count")))
    if isinstance(v, int) and not isinstance(v, bool):
        v = [v]
    if not isinstance(v, list) or not v or not all(
            isinstance(s, int) and not isinstance(s, bool) for s in v):
        raise SpecError(f"{where} must be a list of integers or {{count: N, start: S}}, got {v!r}")
    if len(set(v)) != len(v):
        raise SpecError(f"{where} lists a seed twice: {v}")
    return tuple(v)


def _attack(entry: Any, where: str, known: tuple[str, ...], default_episodes: int,
            learned: bool) -> AttackSpec:
    if isinstance(entry, str):
        entry = {"name": entry}
    if not isinstance(entry, dict):
        raise SpecError(f"{where} must be an attack name or a mapping with 'name', got {entry!r}")
    _check_keys(entry, ["name", "params", "grid", "episodes", "steps", "split", "more_seeds"],
                where)
    split = entry.get("split", True)
    if not isinstance(split, bool):
        raise SpecError(f"{where}.split must be true or false, got {split!r}")
    grid = _grid(entry.get("grid"), f"{where}.grid")
    name = entry.get("name")
    if name not in known:
        raise SpecError(f"{where}: unknown attack {name!r}{did_you_mean(name, known, 2)} "
                        f"(known: {', '.join(known)})")
    steps = entry.get("steps")
    more = entry.get("more_seeds")
    return AttackSpec(name=name, params=_mapping(entry.get("params"), f"{where}.params"),
                      grid=grid,
                      episodes=_pos_int(entry.get("episodes", default_episodes),
                                        f"{where}.episodes"),
                      steps=None if steps is None else _pos_int(steps, f"{where}.steps"),
                      learned=learned, split=split,
                      more_seeds=None if more is None else _more_seeds(
                          more, grid, split, f"{where}.more_seeds"))


def _more_seeds(v: Any, grid: dict[str, list[Any]], split: bool, where: str) -> MoreSeeds:
    """``more_seeds: {KEY: [values], gap: G}``: KEY one of the attack's grid keys."""
    m = _mapping(v, where)
    keys = [k for k in m if k != "gap"]
    if len(keys) != 1 or "gap" not in m:
        raise SpecError(f"{where} must be {{KEY: [values], gap: G}} with KEY one of the "
                        f"attack's grid keys {sorted(grid)}, got {v!r}")
    key = keys[0]
    if key not in grid:
        raise SpecError(f"{where}: {key!r} is not a key of the attack's grid {sorted(grid)}")
    if not split:
        raise SpecError(f"{where}: needs one trial per grid point (split: true)")
    values = _grid({key: m[key]}, where)[key]
    if len(set(map(repr, values))) != len(values) or set(map(repr, values)) & set(
            map(repr, grid[key])):
        raise SpecError(f"{where}.{key}: {values} repeats a value (the grid has {grid[key]})")
    gap = m["gap"]
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not math.isfinite(gap) \
            or gap <= 0:
        raise SpecError(f"{where}.gap must be a positive number (a fraction of the natural "
                        f"return), got {gap!r}")
    return MoreSeeds(key=key, values=tuple(values), gap=float(gap))


def parse_spec(d: Any, source: str = "<spec>") -> SweepSpec:
    """Validate a spec mapping (as loaded from YAML) into a :class:`SweepSpec`.

    Raises
    ------
    SpecError
        Naming ``source`` and the offending key: unknown keys (with close matches), unknown
        methods, environments or attacks, non-positive counts, malformed grids.
    """
    w = source
    if not isinstance(d, dict):
        raise SpecError(f"{w}: a sweep spec must be a mapping with at least 'train', "
                        f"got {type(d).__name__}")
    _check_keys(d, ["name", "kind", "out", "train", "attacks", "selection"], w)
    kind = d.get("kind", "deep")
    if kind not in KIND_MODULES:
        raise SpecError(f"{w}: kind must be one of {', '.join(sorted(KIND_MODULES))}, "
                        f"got {kind!r}")
    kind_mod = load_kind(kind)
    name = d.get("name", Path(source).stem if source != "<spec>" else "sweep")
    if not isinstance(name, str) or not name or "/" in name:
        raise SpecError(f"{w}: name must be a non-empty string without '/', got {name!r}")

    t = _mapping(d.get("train"), f"{w}: train")
    if not t:
        raise SpecError(f"{w}: 'train' is required (envs, methods, seeds)")
    _check_keys(t, ["envs", "methods", "seeds", "steps", "overrides", "per_method", "per_env",
                    "grid", "eval_episodes", "eval_seed", "agents"], f"{w}: train")
    agents = _outside_agents(t.get("agents"), kind_mod, Path(source).parent
                             if source != "<spec>" else Path.cwd(), f"{w}: train.agents")
    if not agents or any(k in t for k in ("envs", "methods", "seeds")):
        for req in ("envs", "methods", "seeds"):
            if req not in t:
                raise SpecError(f"{w}: train.{req} is required"
                                + (" (with train.methods)" if agents else ""))
    envs = _str_list(t["envs"], f"{w}: train.envs") if "envs" in t else ()
    methods = _str_list(t["methods"], f"{w}: train.methods") if "methods" in t else ()
    kind_mod.check_envs(envs, f"{w}: train.envs")
    known_m = kind_mod.known_methods()
    if known_m is not None:
        for m in methods:
            if m not in known_m:
                raise SpecError(f"{w}: train.methods: unknown method {m!r}"
                                f"{did_you_mean(m, known_m, 2)} "
                                f"(known: {', '.join(known_m)})")
    per_method = _mapping(t.get("per_method"), f"{w}: train.per_method")
    per_env = _mapping(t.get("per_env"), f"{w}: train.per_env")
    for k, v in per_method.items():
        if k not in methods:
            raise SpecError(f"{w}: train.per_method.{k}: not one of train.methods {list(methods)}")
        kind_mod.check_overrides((k,), _mapping(v, f"{w}: train.per_method.{k}"),
                         f"{w}: train.per_method.{k}")
    for k, v in per_env.items():
        if k not in envs:
            raise SpecError(f"{w}: train.per_env.{k}: not one of train.envs {list(envs)}")
        kind_mod.check_overrides(methods, _mapping(v, f"{w}: train.per_env.{k}"),
                         f"{w}: train.per_env.{k}")
    overrides = _mapping(t.get("overrides"), f"{w}: train.overrides")
    grid = _grid(t.get("grid"), f"{w}: train.grid")
    kind_mod.check_overrides(methods, overrides, f"{w}: train.overrides")
    for k, values in grid.items():
        for v in values:
            kind_mod.check_overrides(methods, {k: v}, f"{w}: train.grid.{k}")
    for k in ("env_id", "method", "seed", "total_steps"):
        if k in overrides or k in grid:
            raise SpecError(f"{w}: train: set {k!r} through train.envs/methods/seeds/steps, "
                            f"not as an override")
    train = TrainSpec(envs=envs, methods=methods, agents=agents,
                      seeds=_method_seeds(t["seeds"], methods, f"{w}: train.seeds")
                      if "seeds" in t else (),
                      steps=_steps(t.get("steps", 2_000_000), methods, f"{w}: train.steps"),
                      overrides=overrides, per_method={k: dict(v) for k, v in per_method.items()},
                      per_env={k: dict(v) for k, v in per_env.items()}, grid=grid,
                      eval_episodes=_pos_int(t.get("eval_episodes", 10),
                                             f"{w}: train.eval_episodes"),
                      eval_seed=_int(t.get("eval_seed", 0), f"{w}: train.eval_seed"))

    a = _mapping(d.get("attacks"), f"{w}: attacks")
    _check_keys(a, ["episodes", "eps", "seed", "suite", "learned"], f"{w}: attacks")
    episodes = _pos_int(a.get("episodes", 10), f"{w}: attacks.episodes")
    known_a = kind_mod.known_attacks()
    suite_raw, learned_raw = a.get("suite") or [], a.get("learned") or []
    for key, raw in (("suite", suite_raw), ("learned", learned_raw)):
        if not isinstance(raw, list):
            raise SpecError(f"{w}: attacks.{key} must be a list of attacks, got {raw!r}")
    suite = tuple(_attack(e, f"{w}: attacks.suite[{i}]", known_a, episodes, False)
                  for i, e in enumerate(suite_raw))
    learned = tuple(_attack(e, f"{w}: attacks.learned[{i}]", known_a, episodes, True)
                    for i, e in enumerate(learned_raw))
    eps_raw = a.get("eps")
    if eps_raw is None:
        eps: dict[str, float] = {}
    elif isinstance(eps_raw, dict):
        eps = {}
        for k, v in eps_raw.items():
            if k != "default" and k not in train.all_envs():
                raise SpecError(f"{w}: attacks.eps.{k}: not one of the sweep's environments "
                                f"{list(train.all_envs())} (or 'default')")
            eps[k] = _eps(v, f"{w}: attacks.eps.{k}")
    else:
        eps = {"default": _eps(eps_raw, f"{w}: attacks.eps")}
    seed = _int(a.get("seed", 0), f"{w}: attacks.seed")

    s = _mapping(d.get("selection"), f"{w}: selection")
    _check_keys(s, ["by", "learned_on"], f"{w}: selection")
    by = _str_list(s.get("by", list(SELECT_BY)), f"{w}: selection.by")
    learned_on = s.get("learned_on", "median")
    if learned_on not in ("median", "all"):
        raise SpecError(f"{w}: selection.learned_on must be 'median' or 'all', got {learned_on!r}")
    suite_names = {x.name for x in suite}
    if learned and learned_on == "median" and not suite_names & set(by):
        # (with learned_on: all the learned attacks run on every agent: no selection needed)
        raise SpecError(f"{w}: attacks.learned needs selected agents, but none of selection.by "
                        f"{list(by)} is in attacks.suite {sorted(suite_names)} (or set "
                        f"selection.learned_on: all)")
    out = d.get("out")
    if out is not None and not isinstance(out, str):
        raise SpecError(f"{w}: out must be a path string, got {out!r}")
    if suite or learned:
        for e in train.all_envs():
            if e not in eps and "default" not in eps:
                eps[e] = _paper_eps(kind, e, w)
    spec = SweepSpec(name=name, kind=kind, train=train, suite=suite, learned=learned, eps=eps,
                     attack_seed=seed, select_by=by, learned_on=learned_on, out=out, source=source)
    return spec


def _outside_agents(v: Any, kind_mod: Any, base: Path, where: str) -> tuple[OutsideAgent, ...]:
    """``train.agents``: each entry ``SPEC`` or ``{agent: SPEC, env: ENV_ID}``, loaded once here
    by the kind's ``outside_agent(spec, env, where)`` (which names the file at fault)."""
    if v is None:
        return ()
    if not isinstance(v, list) or not v:
        raise SpecError(f"{where} must be a non-empty list of agents, got {v!r}")
    describe = getattr(kind_mod, "outside_agent", None)
    if describe is None:
        raise SpecError(f"{where}: this sweep kind attacks only the agents it trains")
    out: list[OutsideAgent] = []
    for i, e in enumerate(v):
        w = f"{where}[{i}]"
        if isinstance(e, dict):
            _check_keys(e, ["agent", "env"], w)
            spec, env = e.get("agent"), e.get("env")
        else:
            spec, env = e, None
        if not isinstance(spec, str) or not spec:
            raise SpecError(f"{w}: an agent is a string (a run folder, pretrained:NAME, "
                            f"published:PATH), got {spec!r}")
        if env is not None and (not isinstance(env, str) or not env):
            raise SpecError(f"{w}.env must be an environment id, got {env!r}")
        a = OutsideAgent(**describe(_resolve_agent(spec, base), spec, env, w))
        if any((b.label, b.env) == (a.label, a.env) for b in out):
            raise SpecError(f"{w}: {a.label} on {a.env} is listed twice")
        out.append(a)
    return tuple(out)


def _resolve_agent(spec: str, base: Path) -> str:
    """``spec`` with a relative file path resolved against ``base`` (the spec's folder)."""
    prefix, sep, rest = spec.partition(":")
    if sep and prefix == "pretrained":
        return spec
    if sep and prefix == "published":
        return f"published:{(base / rest).resolve()}"
    return str((base / spec).resolve())


def _paper_eps(kind: str, env_id: str, where: str) -> float:
    """The kind's default radius for ``env_id`` when the spec gives none."""
    fn = getattr(load_kind(kind), "paper_eps", None)
    if fn is None:
        raise SpecError(f"{where}: attacks.eps has no radius for {env_id} (add it or 'default')")
    return fn(env_id, where)


def _eps(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise SpecError(f"{where} must be a non-negative number (normalised units), got {v!r}")
    return float(v)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a YAML (or JSON) sweep spec; :class:`SpecError` on any problem.

    Numbers like ``1e-4`` are read as numbers (:func:`samdp.deep.cli_args.load_yaml`).
    """
    p = Path(path)
    return parse_spec(_load_mapping(p, ()), source=str(p))


def _load_mapping(p: Path, chain: tuple[Path, ...]) -> Any:
    """The spec in ``p`` with its ``extends`` base (recursively) merged under it; a list of
    bases merges in order, each over the ones before it, and ``p``'s own keys over them all."""
    if not p.exists():
        raise SpecError(f"sweep spec {p} does not exist"
                        + (f" (extended by {chain[-1]})" if chain else ""))
    try:
        d = load_yaml(p.read_text())
    except ValueError as e:
        raise SpecError(f"{p}: {e}") from None
    if not isinstance(d, dict) or "extends" not in d:
        return d
    base_files = d.pop("extends")
    if isinstance(base_files, str):
        base_files = [base_files]
    if (not isinstance(base_files, list) or not base_files
            or not all(isinstance(f, str) and f for f in base_files)):
        raise SpecError(f"{p}: extends must name a spec file or a list of them, "
                        f"got {base_files!r}")
    merged: dict[str, Any] = {}
    for base_file in base_files:
        base_path = (p.parent / base_file).resolve()
        if base_path in chain or base_path == p.resolve():
            raise SpecError(f"{p}: extends {base_file!r} makes a cycle")
        base = _load_mapping(base_path, (*chain, p.resolve()))
        if not isinstance(base, dict):
            raise SpecError(f"{base_path} (extended by {p}): not a mapping")
        merged = _merged(merged, {k: v for k, v in base.items() if k not in ("name", "out")})
    return _merged(merged, d)


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = (_merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict)
                  else v)
    return out
