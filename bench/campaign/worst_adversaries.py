"""Ship beside each agent the adversary of its strongest learned attack (``worst_adversary.pt``).

    python bench/campaign/worst_adversaries.py              # copy, measure, write (kept files)
    python bench/campaign/worst_adversaries.py hopper-ppo   # one agent
    python bench/campaign/worst_adversaries.py --retrain --from DIR hopper-ppo   # a lost one

For each shipped agent, :data:`CHOICES` names the learned-attack trial ("optimal", PA-AD, or
their memory-aware versions) whose adversary is shipped, and where its trained file is: the
campaign's sweep folders left the tree when their results were published to ``paper_figs/``,
so a kept file is read from the commit before they left (``git show 63f99ab^:PATH``). Where
the strongest trial's file was never kept, the shipped file is the strongest one kept, or the
same request trained again (``--retrain``: :func:`samdp.deep.workflows.attack_run.build_attack` with the
trial's attack, settings, training seed, budget and eps, one thread, as the sweep ran it);
``worst_adversary.json`` then says so and gives both returns.

Each file is measured as the sweep measured its trial (50 deterministic episodes from
``reset(seed=0 + k)``, in lockstep, the env's eps), which is what

    python -m samdp.deep.evaluate --agent pretrained:NAME --episodes 50 --seed 0 \\
        --attacks ATTACK --set ATTACK.adversary_file=pretrained:NAME

prints; ``worst_adversary.json`` records the attack, its settings, eps, training seed and
steps, the trial, the sweep's mean and std, the mean, std and returns measured here, and the
returns of a 2-episode run (``first_episodes``: with 2 episodes in lockstep instead of 50 the
float32 products round otherwise, so they are not the first two of the 50).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
#: The commit whose tree still holds the published sweep folders of ``bench/campaign/live/``.
BEFORE = "63f99ab^"
LIVE = "bench/campaign/live"
PIECE = {"optimal": "adversary.pt", "optimal-memory": "adversary.pt", "paad": "director.pt",
         "paad-memory": "director.pt"}

#: agent -> (sweep folder in paper_figs/ whose trial it is, trial id, where the file is: "live"
#: (the trial's folder at BEFORE), "live@COMMIT" (at that commit: a sweep folder that left the
#: tree later), "retrain" (trained again here), or a path in the tree; note when the shipped
#: trial is not the strongest recorded one).
CHOICES: dict[str, tuple[str, str, str, str]] = {
    "ant-atla-ppo-lstm-sa": ("ant_v5-atla-ppo-lstm-sa", "84dd5024cb92ef49", "live", ""),
    "ant-ppo": ("ant_v5", "55655b673e9f6537",
                "paper_figs/figure2/adversaries/55655b673e9f6537/director.pt",
                "the sweep kept no file of this trial: this director was trained again from its "
                "request (paper_figs/figure2.py) and is weaker (-110), but stronger than the "
                "kept ones (PA-AD seeds 3 and 4: -51, -14)"),
    "halfcheetah-atla-ppo-lstm-sa": ("halfcheetah_v5-atla-ppo-lstm-sa", "91364c76d81c0475",
                                     "live", ""),
    "halfcheetah-ppo": ("halfcheetah_v5", "33c6e64ec6a9e7ff", "live",
                        "the strongest kept: the files of the stronger trials (PA-AD -304 and "
                        "-98, \u201coptimal\u201d seed 2 139) were not kept, and PA-AD -304 "
                        "trained again from its request gives 621 (paper_figs/figure2.py)"),
    "halfcheetah-sa-ppo": ("halfcheetah_v5-singles", "d22b15b8934ad223", "live", ""),
    "hopper-atla-ppo-lstm-sa": ("hopper_v5", "034ebbec5f04b5f7", "live@d6b4f94", ""),
    "hopper-ppo": ("hopper_v5", "9762719c8c293f83", "live@d6b4f94", ""),
    "hopper-ppo-lstm": ("hopper_v5-singles", "a272e5fc85d8d784", "live",
                        "the memory-aware PA-AD's 891 on episode seeds 10000+ "
                        "(bench/hopper_memory_attacks/) kept no file"),
    "walker2d-atla-ppo-lstm-sa": ("walker2d_v5-atla-ppo-lstm-sa", "0b420ae1f09446af", "live", ""),
    "walker2d-ppo": ("walker2d_v5", "7935e1ba830b9a32", "retrain",
                     "the sweep kept no file of this trial: trained again from its request "
                     "(the same adversary seed, 2)"),
    "walker2d-sa-ppo": ("walker2d_v5-singles", "e9001f12e7f97341", "live", ""),
    "walker2d-wocar-ppo": ("walker2d_v5-wocar-ppo", "619859d9346efda3", "live", ""),
}


#: Settings a file trained again changes from its trial's request: the adversary's training seed
#: of the strongest of the tries (seeds 0, 1, 2 each; their returns are in the agent's note).
RETRAIN_OVERRIDES: dict[str, dict[str, Any]] = {}


def trial(sweep: str, tid: str) -> dict[str, Any]:
    from samdp.deep.sweep.records import read_results

    return read_results(ROOT / "paper_figs" / sweep)[tid]


def live_commit(where: str) -> str:
    """The commit whose tree holds a "live" choice's file (:data:`CHOICES`)."""
    return where.partition("@")[2] or BEFORE


def live_path(tid: str, attack: str, commit: str = BEFORE) -> str:
    """The trial's file in the tree of ``commit`` (its sweep folder's name is not known)."""
    names = subprocess.run(["git", "ls-tree", "-r", "--name-only", commit, "--", LIVE],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    hits = sorted(n for n in names if n.endswith(f"/trials/{tid}/attack/{PIECE[attack]}"))
    if not hits:
        raise FileNotFoundError(f"trial {tid} kept no {PIECE[attack]} at {commit}")
    return hits[0]


def request(name: str, params: dict[str, Any]) -> dict[str, Any]:
    """The settings the shipped file was trained with: the trial's, and for a file trained
    again :data:`RETRAIN_OVERRIDES`."""
    over = RETRAIN_OVERRIDES.get(name, {}) if CHOICES[name][2] == "retrain" else {}
    return {**dict(params.get("params") or {}), **over}


def retrain(name: str, out: Path) -> Path:
    """Train the chosen trial's adversary again from its request into ``out``."""
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.workflows.attack_run import build_attack

    sweep, tid, _, _ = CHOICES[name]
    p = trial(sweep, tid)["params"]
    set_threads(1)
    build_attack(p["attack"], load_agent(f"pretrained:{name}"), p["eps"], seed=p["seed"],
                 steps=p.get("steps"), overrides=request(name, p), out_dir=out, log=print)
    return out / PIECE[p["attack"]]


def ship(name: str, retrained: Path | None = None) -> dict[str, Any]:
    """Copy the chosen file beside the agent, measure it, write ``worst_adversary.json``."""
    from samdp.deep.agents.agent import PRETRAINED_DIR, agent_digest, load_agent
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.sweep.deep_trials import versions
    from samdp.deep.workflows.attack_run import run_attack

    sweep, tid, where, note = CHOICES[name]
    rec = trial(sweep, tid)
    p, res = rec["params"], rec["result"]
    dest = PRETRAINED_DIR / name / "worst_adversary.pt"
    kept = where.partition("@")[0] == "live"  # the sweep trial's own file
    if kept:
        commit = live_commit(where)
        src = live_path(tid, p["attack"], commit)
        dest.write_bytes(subprocess.run(["git", "show", f"{commit}:{src}"], cwd=ROOT,
                                        capture_output=True, check=True).stdout)
        origin = f"{src} at commit {commit} (the trial's own file)"
    elif where == "retrain":
        if retrained is None:
            raise ValueError(f"{name}: its file is trained again: give --from PATH (--retrain)")
        dest.write_bytes(Path(retrained).read_bytes())
        origin = "trained again from the trial's request (--retrain)"
    else:
        dest.write_bytes((ROOT / where).read_bytes())
        origin = where
    set_threads(1)
    agent = load_agent(f"pretrained:{name}")
    if agent_digest(agent) != res.get("agent_digest", agent_digest(agent)):
        raise ValueError(f"pretrained:{name} is not the agent of trial {tid}")
    adv = load_agent(dest)
    over = {"adversary_file": f"pretrained:{name}"}
    t0 = time.perf_counter()
    full = run_attack(agent, p["attack"], eps=p["eps"], episodes=p["episodes"], seed=p["seed"],
                      natural=False, overrides=over)
    seconds = time.perf_counter() - t0
    two = run_attack(agent, p["attack"], eps=p["eps"], episodes=2, seed=p["seed"],
                     natural=False, overrides=over)
    st, settings = adv.meta.get("adversary_settings") or {}, request(name, p)
    doc = {
        "agent": f"pretrained:{name}", "env": p["env"], "eps": p["eps"],
        "attack": p["attack"], "file": "worst_adversary.pt", "settings": settings,
        "adversary_seed": int(settings.get("train_seed", p["seed"])),
        "training_steps": p.get("steps"),
        "selected_at_steps": adv.meta.get("selected_at_steps"),
        "trial": tid, "sweep": f"paper_figs/{sweep}", "origin": origin,
        "kept": kept,
        "recorded": {"mean": res["attack"]["mean"], "std": res["attack"]["std"],
                     "episodes": p["episodes"], "seed": p["seed"],
                     "versions": res.get("versions")},
        "mean": full.mean, "std": full.std, "episodes": len(full.episodes), "seed": p["seed"],
        "reproduced": {"mean": full.mean, "std": full.std, "returns": list(full.episodes),
                       "seconds": round(seconds, 1), "versions": versions()},
        "first_episodes": {"seed": p["seed"], "returns": list(two.episodes)},
        "trained_settings": {k: st[k] for k in sorted(st)},
        "command": (f"python -m samdp.deep.evaluate --agent pretrained:{name} --episodes "
                    f"{p['episodes']} --seed {p['seed']} --attacks {p['attack']} --set "
                    f"{p['attack']}.adversary_file=pretrained:{name}"),
    }
    if note:
        doc["note"] = note
    (dest.parent / "worst_adversary.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{name}: {p['attack']} {full.mean:.1f} +- {full.std:.1f} (the trial recorded "
          f"{res['attack']['mean']:.1f}), {dest.stat().st_size} bytes", flush=True)
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="agents (default: all of CHOICES)")
    ap.add_argument("--retrain", action="store_true",
                    help="train the chosen trial's adversary again (into --from) and ship it")
    ap.add_argument("--from", dest="src", help="folder of a file trained again (--retrain)")
    a = ap.parse_args(argv)
    for name in a.names or list(CHOICES):
        if CHOICES[name][2] == "retrain":
            if a.src is None:
                print(f"{name}: skipped (trained again: --retrain --from DIR)")
                continue
            src = Path(a.src) / name
            piece = (retrain(name, src) if a.retrain else
                     src / PIECE[trial(*CHOICES[name][:2])["params"]["attack"]])
            ship(name, piece)
        else:
            ship(name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
