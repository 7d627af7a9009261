"""How the authors trained their released agents, read from the files, beside our presets.

    python bench/released_training_settings.py                 # every released file, markdown
    python bench/released_training_settings.py --root DIR      # another released-agents folder

A released ``.model`` file keeps the optimizers of its run (``policy_opt``, ``val_opt`` and, for
ATLA and PA-ATLA, ``adversary_policy_opt`` and ``adversary_val_opt``: torch ``Adam`` state dicts
with a linear-annealing scheduler): the scheduler's ``initial_lr`` is the learning rate the run
started from, and Adam's step count the number of updates, from which the number of PPO
iterations follows (the authors' code: 10 epochs of 32 minibatches per iteration for an MLP, 10
epochs of one full-batch update for an LSTM; 2048 agent steps per iteration). With the policy
std and, where the file keeps it, the std of the adversary the agent was trained against at the
end, these are facts of the authors' training that need none of their code
(:func:`samdp.deep.agents.published.read_published`). Each is printed beside the value of our
preset for the same method and environment (``samdp/deep/configs/``); a differing value is
marked ``*``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch

from samdp.deep.agents.published import (
    RELEASED_METHODS,
    published_key,
    read_published,
    released_method,
)
from samdp.deep.engine.config import preset_path

ROOT = Path(__file__).resolve().parents[1]
RELEASED = ROOT.parent / "shared" / "released-agents"
#: updates per PPO iteration in the authors' code, by network (epochs x minibatches)
AUTHORS_UPDATES_PER_ITERATION = {"mlp": 10 * 32, "lstm": 10 * 1}
#: agent steps per PPO iteration in the authors' code
AUTHORS_STEPS_PER_ITERATION = 2048
#: (column, optimizer key of the released file, key of our preset)
LEARNING_RATES = (("policy lr", "policy_opt", "policy_lr"), ("value lr", "val_opt", "value_lr"),
                  ("adversary lr", "adversary_policy_opt", "adv_policy_lr"),
                  ("adversary value lr", "adversary_val_opt", "adv_value_lr"))


def released_files(root: Path = RELEASED) -> list[Path]:
    """The released agents under ``root``: the ``model-*.model`` files of the ATLA settings and
    every ``.model`` file of the other folders of :data:`RELEASED_METHODS`, sorted."""
    out = []
    for folder in RELEASED_METHODS:
        pattern = "model-*.model" if folder.startswith("atla/") else "*.model"
        out += sorted((root / folder).glob(pattern))
    return out


def _std(state: dict[str, torch.Tensor] | None) -> float | None:
    if not state or "log_stdev" not in state:
        return None
    return float(torch.exp(state["log_stdev"].float()).mean())


def our_preset(env_family: str, method: str) -> dict[str, Any]:
    """Our preset of ``method`` on ``env_family`` (``samdp/deep/configs/``), {} if none."""
    p = preset_path(f"{env_family}-v5", method)
    return json.loads(p.read_text()) if p.exists() else {}


def training_facts(path: Path) -> dict[str, Any]:
    """What released file ``path`` says of its training, beside our preset.

    Returns
    -------
    dict
        ``key``, ``env`` (family), ``method`` (the released folder's method, its variant for the
        file's network where one is registered), ``layout`` (``mlp``/``lstm``), per learning rate
        of :data:`LEARNING_RATES` ``{"released": initial lr or None, "ours": preset or None}``
        under ``lrs``, ``updates`` (the policy optimizer's), ``iterations`` and ``agent_steps``
        (from the updates, the authors' minibatching), ``ours_steps`` (the preset's
        ``total_steps``), ``policy_std`` and ``adversary_std`` (mean over dimensions, the
        adversary's where the file keeps it).
    """
    pf = read_published(path)
    key = published_key(path)
    layout = pf.layout
    method = released_method(key, layout) or ""
    preset = our_preset(pf.family or "", method) if pf.family else {}
    lrs = {col: {"released": getattr(pf.optimizers.get(opt), "initial_lr", None),
                 "ours": preset.get(ours)} for col, opt, ours in LEARNING_RATES}
    pol = pf.optimizers.get("policy_opt")
    updates = None if pol is None else pol.updates
    iters = None if updates is None else updates / AUTHORS_UPDATES_PER_ITERATION[layout]
    return {"key": key, "env": pf.family, "method": method, "layout": layout, "lrs": lrs,
            "updates": updates, "iterations": iters,
            "agent_steps": None if iters is None else iters * AUTHORS_STEPS_PER_ITERATION,
            "ours_steps": preset.get("total_steps"), "policy_std": _std(pf.policy),
            "adversary_std": _std(pf.adversary)}


def _lr(x: dict[str, float | None]) -> str:
    r, o = x["released"], x["ours"]
    if r is None and o is None:
        return ""
    mark = "*" if r is not None and o is not None and abs(r - o) > 1e-12 * max(r, o) else ""
    return f"{'-' if r is None else f'{r:g}'} / {'-' if o is None else f'{o:g}'}{mark}"


def _steps(f: dict[str, Any]) -> str:
    r, o = f["agent_steps"], f["ours_steps"]
    if r is None:
        return ""
    mark = "*" if o is not None and abs(r - o) > 0.02 * o else ""
    return f"{r / 1e6:.2f}M ({f['iterations']:.0f} it.) / {'-' if o is None else f'{o / 1e6:g}M'}{mark}"


def markdown(facts: list[dict[str, Any]]) -> str:
    """The facts as one markdown table: released / ours per column, ``*`` where they differ."""
    head = ["env", "released file", "layout", *[c for c, _, _ in LEARNING_RATES],
            "agent steps (released / our preset)", "policy std", "adversary std (end)"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in facts:
        cells = [f["env"] or "?", f"`{f['key']}`", f["layout"],
                 *[_lr(f["lrs"][c]) for c, _, _ in LEARNING_RATES], _steps(f),
                 "" if f["policy_std"] is None else f"{f['policy_std']:.3f}",
                 "" if f["adversary_std"] is None else f"{f['adversary_std']:.3f}"]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=RELEASED,
                    help="the released-agents folder (default: ../shared/released-agents)")
    args = ap.parse_args(argv)
    files = released_files(args.root)
    if not files:
        print(f"no released agents under {args.root}", file=sys.stderr)
        return 1
    print("Each cell: released (the run's starting learning rate, from its saved optimizer) / "
          "our preset; * where they differ.\n")
    print(markdown([training_facts(p) for p in files]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
