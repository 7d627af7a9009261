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

import contextlib
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from samdp.checks import check_progress
from samdp.deep.atomic_io import (
    CsvLog,
    DamagedFileError,
    fault_point,
    read_json_checked,
    remove_stale_temporaries,
    torch_load_checked,
    torch_save_atomic,
    truncate_csv,
    write_text_atomic,
)
from samdp.deep.cli_args import coerce_fields
from samdp.deep.engine.config import config_from_dict, load_config_file, preset_path
from samdp.deep.methods import get_method
from samdp.outputs import check_dir, claim_dir

__all__ = ["resolve_config", "resume_config", "run_config", "train_agent", "check_run_dir",
           "load_checkpoint", "CSV_FIELDS"]

CSV_FIELDS = ["iteration", "steps", "time_s", "fps", "ep_return", "ep_return_100", "ep_length",
              "episodes", "pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac", "std",
              "policy_lr", "value_lr", "ratio_dev0", "rollout_s", "update_s"]


def resolve_config(env_id: str | None = None, method: str | None = None, *,
                   steps: int | None = None,
                   seed: int | None = None, overrides: Mapping[str, Any] | None = None,
                   config: str | Path | Mapping[str, Any] | None = None,
                   threads: int | None = None, where: str = "overrides") -> Any:
    """The fully resolved training config of ``method`` on ``env_id``.

    Parameters
    ----------
    env_id : str or None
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
    from samdp.deep.envs.vector import check_env_id

    method = method or "ppo"
    spec = get_method(method)
    cfg_cls = spec.load_trainer().config_cls
    env_id = env_id or cfg_cls().env_id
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


def run_config(out_dir: str | Path, *, steps: int | None = None, threads: int | None = None) -> Any:
    """The config of the run in ``out_dir`` (its ``config.json``, finished or not), with a new
    ``steps`` budget or ``threads`` count.

    Raises
    ------
    ValueError
        No ``config.json`` there; :class:`~samdp.deep.atomic_io.DamagedFileError` for a damaged
        one.
    """
    out = Path(out_dir)
    if not (out / "config.json").exists():
        raise ValueError(f"{out}: no config.json there, not a run directory")
    d = read_json_checked(out / "config.json", what="run's config file",
                          remedy="Restore it from the sweep's spec (or re-create it with the "
                                 "run's settings) and resume again, or start a new run.")
    if not isinstance(d, dict):
        raise DamagedFileError(out / "config.json", "it does not hold a config (a JSON object)",
                               "Start a new run.")
    if steps is not None:
        d["total_steps"] = steps
    if threads is not None:
        d["threads"] = threads
    spec = get_method(d.get("method", "ppo"))
    return config_from_dict(spec.load_trainer().config_cls, d, where=str(out / "config.json"))


def resume_config(out_dir: str | Path, *, steps: int | None = None,
                  threads: int | None = None) -> Any:
    """The config of the unfinished run in ``out_dir`` (:func:`run_config`), for
    :func:`train_agent` with ``resume=True``.

    Raises
    ------
    ValueError
        No run to resume there; :class:`~samdp.deep.atomic_io.DamagedFileError` for a damaged
        ``config.json``.
    """
    out = Path(out_dir)
    if not (out / "checkpoint.pt").exists() or not (out / "config.json").exists():
        raise ValueError(f"{out}: no checkpoint.pt/config.json there, nothing to resume")
    return run_config(out, steps=steps, threads=threads)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The training state in a ``checkpoint.pt`` (``trainer.state_dict()``).

    Raises
    ------
    samdp.deep.atomic_io.DamagedFileError
        (a ``ValueError``) The file is empty, cut short or not a checkpoint, naming it.
    """
    path = Path(path)
    snaps = path.parent / "checkpoints"
    remedy = ("It cannot be resumed from: move it aside and start the run again (the agent "
              f"snapshots in {snaps}/ are intact and loadable with load_agent).")
    d = torch_load_checked(path, what="training checkpoint", remedy=remedy, weights_only=False)
    if not isinstance(d, dict) or "iteration" not in d or "policy" not in d:
        raise DamagedFileError(path, "not a training checkpoint of this package (no iteration "
                                     "or policy in it)", remedy)
    return d


def _save(trainer, out: Path, final: bool = False) -> None:
    """Snapshots first, ``checkpoint.pt`` last: a kill before it is complete resumes from the
    previous checkpoint and writes the same snapshots again (every file atomically)."""
    from samdp.deep.agents.agent import save_agent

    agent = trainer.agent()
    (out / "checkpoints").mkdir(exist_ok=True)
    save_agent(agent, out / "checkpoints" / f"agent_iter{trainer.iteration:05d}.pt")
    save_artifacts = getattr(trainer, "save_artifacts", None)
    if save_artifacts is not None:  # e.g. ATLA's adversary snapshots
        save_artifacts(out, False)
    torch_save_atomic(trainer.state_dict(), out / "checkpoint.pt")
    if final:
        save_agent(agent, out / "agent.pt")
        if save_artifacts is not None:  # e.g. ATLA's adversary.pt
            save_artifacts(out, True)


def _open_logs(out: Path, resume: bool, iteration: int) -> tuple[list[str] | None, float]:
    """On resume: cut ``log.csv`` and the method's extra logs back to the checkpoint's
    iteration (rows logged after it are logged again) and drop a last line cut short; returns
    log.csv's header (None when new) and its last ``time_s``."""
    header, t_offset = None, 0.0
    log_path = out / "log.csv"
    if not resume:
        for p in [log_path, *out.glob("*_log.csv")]:
            p.unlink(missing_ok=True)
        return None, 0.0
    for p in out.glob("*_log.csv"):
        truncate_csv(p, iteration)
    header = truncate_csv(log_path, iteration)
    if header is not None:
        t_offset = logged_training_time(out) or 0.0
    return header, t_offset


def read_run_log(out: str | Path) -> list[dict[str, str]]:
    """The rows of the ``log.csv`` of the run in ``out`` (column -> text, one per iteration),
    or ``[]`` without a log. A shipped agent's folder keeps its log gzipped (``log.csv.gz``),
    read where there is no ``log.csv``."""
    import csv
    import gzip

    log_path = Path(out) / "log.csv"
    opener: Any = open
    if not log_path.exists():
        log_path, opener = log_path.with_suffix(".csv.gz"), gzip.open
        if not log_path.exists():
            return []
    with opener(log_path, "rt", newline="") as f:
        return list(csv.DictReader(f))


def last_logged_row(out: str | Path) -> dict[str, str] | None:
    """The last row of the run log in ``out`` (:func:`read_run_log`), or None without a log or
    a logged iteration."""
    rows = read_run_log(out)
    return rows[-1] if rows else None


def logged_training_time(out: str | Path) -> float | None:
    """Seconds of training of the run in ``out``: the last ``time_s`` of its ``log.csv`` (the
    clock continues across a resumed run's parts), or None without a log."""
    row = last_logged_row(out)
    return float(row["time_s"]) if row and row.get("time_s") else None


@contextlib.contextmanager
def _deferred_interrupt():
    """While training (main thread only): the first Ctrl-C (SIGINT) sets ``flag["hit"]`` and
    the loop stops after the current iteration, with a checkpoint; a second one stops at once."""
    flag = {"hit": False}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: Any) -> None:
        if flag["hit"]:
            raise KeyboardInterrupt
        flag["hit"] = True
        print("\ninterrupt: finishing this iteration, then writing a checkpoint (Ctrl-C again "
              "to stop at once, without one)", file=sys.stderr)

    prev = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, prev)


def check_run_dir(out_dir: str | Path, overwrite: bool = False) -> None:
    """Refuse ``out_dir`` as the folder of a new run unless it is missing or empty (or
    ``overwrite``): the output rule of :mod:`samdp.outputs`, whose message names ``--resume OUT``
    where ``out_dir`` holds a run that can be continued. Nothing is changed."""
    out = Path(out_dir)
    resumable = out.is_dir() and (out / "checkpoint.pt").exists()
    check_dir(out, overwrite=overwrite, resume_option=f"--resume {out}" if resumable else None,
              what="run folder")


def train_agent(config: Any, out_dir: str | Path, *, resume: bool = False,
                progress: bool | Callable[[dict], None] = False,
                overwrite: bool = False) -> Any:
    """Train an agent with ``config`` and write the run into the folder ``out_dir``.

    Parameters
    ----------
    config : PPOConfig
        A resolved config (:func:`resolve_config`, or :func:`resume_config` to continue a run);
        its ``method`` names the trainer.
    out_dir : str or Path
        Run directory: ``config.json``, ``log.csv``, ``tb/``, ``checkpoint.pt``,
        ``checkpoints/agent_iterNNNNN.pt`` and the final ``agent.pt``. Every file is written
        atomically (``log.csv`` row by row, append-safely).
    resume : bool
        Continue the run in ``out_dir`` from its ``checkpoint.pt``. The checkpoint holds the full
        state, the environments mid-episode included (simulator, time-limit counters, random
        generators, episode statistics in progress), so the resumed run is bit-identical to an
        uninterrupted one on the same CPU model (agent files and every log column but the
        timings); ``log.csv`` is
        cut back to the checkpoint's iteration first. Environments in subprocesses
        (``vectorization="async"``) are not captured: they restart at a fresh episode.
    progress : bool or callable
        True: a progress bar on standard error; a callable: it receives each iteration's
        statistics (the ``log.csv`` row, a dict); False: silent.
    overwrite : bool
        A new run into a non-empty ``out_dir`` sets what is there aside (renamed
        ``OUT_DIR.replaced-<time>``, nothing deleted); without it a non-empty ``out_dir`` is refused
        (:func:`check_run_dir`).

    Returns
    -------
    samdp.deep.agents.agent.Agent
        The trained agent, as :func:`samdp.deep.load_agent` reads it from ``out_dir/agent.pt``.

    Raises
    ------
    ValueError
        When ``out_dir`` is not empty (and neither ``resume`` nor ``overwrite`` is set; a
        :class:`samdp.outputs.OutputExistsError`) or holds no checkpoint to resume, or when
        resuming with a budget (``config.total_steps``) below the steps already trained, or
        with both ``resume`` and ``overwrite``;
        :class:`~samdp.deep.atomic_io.DamagedFileError` when its checkpoint or log is
        damaged.
    KeyboardInterrupt
        On Ctrl-C (SIGINT): the current iteration is finished and a checkpoint written first,
        so that the run can be resumed; a second Ctrl-C stops at once, and the run resumes from
        its previous checkpoint.
    """
    check_progress(progress)
    out = Path(out_dir)
    if resume and overwrite:
        raise ValueError("resume continues the run in out_dir and overwrite sets it aside: give "
                         "one of them")
    if resume and not (out / "checkpoint.pt").exists():
        raise ValueError(f"{out}: no checkpoint.pt to resume")
    if not resume:
        check_run_dir(out, overwrite=overwrite)
        claim_dir(out, overwrite=overwrite, resume_option=None, what="run folder")
    cfg = config
    state = load_checkpoint(out / "checkpoint.pt") if resume else None
    trainer = get_method(cfg.method).load_trainer()(cfg)
    if state is not None:
        trainer.load_state_dict(state)
        del state
        if trainer.iteration > cfg.num_iterations:  # checked before anything is written
            trainer.close()
            raise ValueError(f"{out} has trained {trainer.steps} steps ({trainer.iteration} "
                             f"iterations), more than the {cfg.total_steps} steps asked for: "
                             f"--steps may only extend a run (give --steps {trainer.steps} or "
                             "more, or none to keep the run's budget)")
        print(f"resumed {out} at iteration {trainer.iteration}, step {trainer.steps}",
              file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    for d in (out, out / "checkpoints"):  # left by a killed writer
        remove_stale_temporaries(d)
    write_text_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2) + "\n")
    # log.csv: CSV_FIELDS first, then any extra scalar stats of the method (e.g. ATLA's adversary
    # statistics), fixed by the first iteration; a resumed run keeps the file's header and clock
    fields, t_offset = _open_logs(out, resume, trainer.iteration)
    drain = getattr(trainer, "drain_logs", None)
    logs: dict[str, CsvLog] = {}
    tb = None
    if cfg.tensorboard:
        from torch.utils.tensorboard import SummaryWriter  # the [deep] extra installs it

        tb = SummaryWriter(str(out / "tb"), purge_step=trainer.iteration or None)
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=cfg.num_iterations * cfg.batch_size, initial=trainer.steps,
                   unit="step", dynamic_ncols=True, desc=f"{cfg.method} {cfg.env_id}")
    t_start = time.time() - t_offset
    stack = contextlib.ExitStack()
    try:
        interrupt = stack.enter_context(_deferred_interrupt())
        while not trainer.done:
            stats = trainer.iterate()
            stats["time_s"] = time.time() - t_start
            if "log.csv" not in logs:
                if fields is None:
                    fields = CSV_FIELDS + sorted(k for k, v in stats.items() if k not in
                                                 CSV_FIELDS and isinstance(v, int | float))
                logs["log.csv"] = CsvLog(out / "log.csv", fields)
            logs["log.csv"].write(stats)
            for name, (cols, rows) in (drain() if drain is not None else {}).items():
                if name not in logs:
                    logs[name] = CsvLog(out / name, cols)
                for r in rows:
                    logs[name].write(r)
            fault_point(f"iteration:{trainer.iteration}")
            if tb is not None:
                for k, v in stats.items():
                    if k not in ("iteration", "steps", "time_s") and \
                            isinstance(v, int | float) and not math.isnan(v):
                        tb.add_scalar(k, v, trainer.steps)
            if bar is not None:
                bar.update(cfg.batch_size)
                bar.set_postfix(ret=f"{stats['ep_return_100']:.0f}", sps=f"{stats['fps']:.0f}")
            elif callable(progress):
                progress(dict(stats))
            if interrupt["hit"]:
                _save(trainer, out)
                raise KeyboardInterrupt
            if cfg.checkpoint_every and trainer.iteration % cfg.checkpoint_every == 0:
                _save(trainer, out)
    finally:
        stack.close()
        if bar is not None:
            bar.close()
        if tb is not None:
            tb.close()
        for log in logs.values():
            log.close()
    _save(trainer, out, final=True)
    trainer.close()
    print(f"done: {trainer.steps} steps, {trainer.iteration} iterations; agent in {out}/agent.pt",
          file=sys.stderr)
    from samdp.deep.agents.agent import load_agent

    return load_agent(out / "agent.pt")
