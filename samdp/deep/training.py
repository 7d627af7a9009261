"""Training as a library: resolve a config, train an agent into a run directory.

:func:`resolve_config` merges, later winning: the config class's defaults < the method's
defaults (:mod:`samdp.deep.methods`) < the preset ``configs/<env>_<method>.json`` (the paper's
hyperparameter table) < a config file < the explicit ``steps``, ``seed``, ``threads`` <
``overrides``. Every layer is checked by :func:`samdp.deep.cli_args.coerce_fields` (unknown keys
with suggestions, types, booleans) and the result by the config class (ranges), before anything
is written. :func:`train_agent` runs the training and writes the run directory; the
``python -m samdp.deep.train`` command is a thin layer over both.

Examples
--------
>>> from samdp.deep import resolve_config, train_agent
>>> cfg = resolve_config("Pendulum-v1", "ppo", steps=2048, seed=0,
...                      overrides={"tensorboard": False})          # doctest: +SKIP
>>> agent = train_agent(cfg, "runs/pendulum")                        # doctest: +SKIP
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .cli_args import coerce_fields
from .config import config_from_dict, load_config_file, preset_path
from .methods import get_method

__all__ = ["resolve_config", "resume_config", "train_agent", "CSV_FIELDS"]

CSV_FIELDS = ["iteration", "steps", "time_s", "fps", "ep_return", "ep_return_100", "ep_length",
              "episodes", "pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac", "std",
              "policy_lr", "value_lr", "ratio_dev0", "rollout_s", "update_s"]


def resolve_config(env: str | None = None, method: str | None = None, *, steps: int | None = None,
                   seed: int | None = None, overrides: Mapping[str, Any] | None = None,
                   config: str | Path | Mapping[str, Any] | None = None,
                   threads: int | None = None, where: str = "overrides") -> Any:
    """The fully resolved training config of ``method`` on ``env``.

    Parameters
    ----------
    env : str or None
        Gymnasium id (default: the config class's, Hopper-v5).
    method : str or None
        Registered training method (default ``"ppo"``).
    steps, seed, threads : int or None
        Total environment steps, seed, torch threads (None: from the layers below).
    overrides : mapping or None
        Config fields, applied last (values may be strings, as ``--set`` gives them).
    config : path, mapping or None
        A JSON/YAML config file (or its content), applied after the preset.
    where : str
        What ``overrides`` are called in error messages (the CLI says ``--set``).

    Returns
    -------
    PPOConfig
        An instance of the method's config class.

    Raises
    ------
    ValueError
        Unknown method, environment or key (with suggestions), a value of the wrong type, or a
        value out of range; naming the layer it came from.
    """
    from .envs import check_env_id

    method = method or "ppo"
    spec = get_method(method)
    cfg_cls = spec.load_trainer().config_cls
    env_id = env or cfg_cls().env_id
    check_env_id(env_id)

    def layer(values: Mapping[str, Any], name: str) -> dict[str, Any]:
        return coerce_fields(cfg_cls, values, name, what="config key")

    d: dict[str, Any] = {"method": method}
    d.update(layer(spec.overrides, f"the defaults of method {method!r}"))
    preset = preset_path(env_id, method)
    if preset.exists():
        d.update(layer(load_config_file(preset), str(preset)))
    if config is not None:
        if isinstance(config, Mapping):
            d.update(layer(config, "config"))
        else:
            d.update(layer(load_config_file(config), f"config file {config}"))
    d["env_id"] = env_id
    for key, value in (("total_steps", steps), ("seed", seed), ("threads", threads)):
        if value is not None:
            d.update(layer({key: value}, key))
    d.update(layer(overrides or {}, where))
    return config_from_dict(cfg_cls, d, where="the merged configuration")


def resume_config(out: str | Path, *, steps: int | None = None,
                  threads: int | None = None) -> Any:
    """The config of the run in ``out`` (its ``config.json``), with a new ``steps`` budget or
    ``threads`` count; for :func:`train_agent` with ``resume=True``."""
    out = Path(out)
    if not (out / "checkpoint.pt").exists() or not (out / "config.json").exists():
        raise ValueError(f"{out}: no checkpoint.pt/config.json there, nothing to resume")
    d = json.loads((out / "config.json").read_text())
    if steps is not None:
        d["total_steps"] = steps
    if threads is not None:
        d["threads"] = threads
    spec = get_method(d.get("method", "ppo"))
    return config_from_dict(spec.load_trainer().config_cls, d, where=str(out / "config.json"))


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v


def _atomic_torch_save(obj: Any, path: Path) -> None:
    import torch

    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _save(trainer, out: Path, final: bool = False) -> None:
    from .policy import save_agent

    _atomic_torch_save(trainer.state_dict(), out / "checkpoint.pt")
    agent = trainer.agent()
    (out / "checkpoints").mkdir(exist_ok=True)
    save_agent(agent, out / "checkpoints" / f"agent_iter{trainer.iteration:05d}.pt")
    if final:
        save_agent(agent, out / "agent.pt")
    save_artifacts = getattr(trainer, "save_artifacts", None)
    if save_artifacts is not None:  # e.g. ATLA's adversary.pt
        save_artifacts(out, final)


def train_agent(config: Any, out: str | Path, *, resume: bool = False,
                progress: bool = False) -> Any:
    """Train an agent with ``config`` and write the run into directory ``out``.

    Parameters
    ----------
    config : PPOConfig
        A resolved config (:func:`resolve_config`, or :func:`resume_config` to continue a run);
        its ``method`` names the trainer.
    out : str or Path
        Run directory: ``config.json``, ``log.csv``, ``tb/``, ``checkpoint.pt``,
        ``checkpoints/agent_iterNNNNN.pt`` and the final ``agent.pt``.
    resume : bool
        Continue the run in ``out`` from its ``checkpoint.pt``.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    samdp.deep.policy.Agent
        The trained agent, as :func:`samdp.deep.load_agent` reads it from ``out/agent.pt``.

    Raises
    ------
    ValueError
        When ``out`` already holds a run (and ``resume`` is False) or holds no checkpoint to
        resume.
    KeyboardInterrupt
        After saving a checkpoint, so that the run can be resumed.
    """
    import torch

    out = Path(out)
    if resume and not (out / "checkpoint.pt").exists():
        raise ValueError(f"{out}: no checkpoint.pt to resume")
    if not resume and (out / "checkpoint.pt").exists():
        raise ValueError(f"{out} already holds a run; resume it or choose another directory")
    cfg = config
    trainer = get_method(cfg.method).load_trainer()(cfg)
    if resume:
        trainer.load_state_dict(torch.load(out / "checkpoint.pt", map_location="cpu",
                                           weights_only=False))
        print(f"resumed {out} at iteration {trainer.iteration}, step {trainer.steps}",
              file=sys.stderr)
    else:
        out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    # log.csv: CSV_FIELDS first, then any extra scalar stats of the method (e.g. ATLA's adversary
    # statistics), fixed by the first iteration; a resumed run keeps the file's header and clock
    fields: list[str] | None = None
    t_offset = 0.0
    log_path = out / "log.csv"
    if resume and log_path.exists():
        with open(log_path, newline="") as f:
            rows = list(csv.DictReader(f))
            fields = list(rows[0].keys()) if rows else None
        if rows and rows[-1].get("time_s"):
            t_offset = float(rows[-1]["time_s"])
        csv_f = open(log_path, "a", newline="")
    else:
        csv_f = open(log_path, "w", newline="")
    writer = None
    tb = None
    if cfg.tensorboard:
        try:
            from torch.utils.tensorboard import SummaryWriter

            tb = SummaryWriter(str(out / "tb"), purge_step=trainer.iteration or None)
        except ImportError:
            print("tensorboard not installed: writing only log.csv", file=sys.stderr)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.num_iterations * cfg.batch_size, initial=trainer.steps,
                   unit="step", dynamic_ncols=True, desc=f"{cfg.method} {cfg.env_id}")
    t_start = time.time() - t_offset
    try:
        while not trainer.done:
            stats = trainer.iterate()
            stats["time_s"] = time.time() - t_start
            if writer is None:
                if fields is None:
                    fields = CSV_FIELDS + sorted(k for k, v in stats.items() if k not in
                                                 CSV_FIELDS and isinstance(v, int | float))
                    writer = csv.DictWriter(csv_f, fieldnames=fields, extrasaction="ignore")
                    writer.writeheader()
                else:
                    writer = csv.DictWriter(csv_f, fieldnames=fields, extrasaction="ignore")
            writer.writerow({k: _fmt(stats.get(k, math.nan)) for k in fields})
            csv_f.flush()
            if tb is not None:
                for k, v in stats.items():
                    if k not in ("iteration", "steps", "time_s") and \
                            isinstance(v, int | float) and not math.isnan(v):
                        tb.add_scalar(k, v, trainer.steps)
            if bar is not None:
                bar.update(cfg.batch_size)
                bar.set_postfix(ret=f"{stats['ep_return_100']:.0f}", sps=f"{stats['fps']:.0f}")
            if cfg.checkpoint_every and trainer.iteration % cfg.checkpoint_every == 0:
                _save(trainer, out)
    except KeyboardInterrupt:
        _save(trainer, out)
        raise
    finally:
        if bar is not None:
            bar.close()
        if tb is not None:
            tb.close()
        csv_f.close()
    _save(trainer, out, final=True)
    trainer.close()
    print(f"done: {trainer.steps} steps, {trainer.iteration} iterations; agent in {out}/agent.pt",
          file=sys.stderr)
    from .policy import load_agent

    return load_agent(out / "agent.pt")
