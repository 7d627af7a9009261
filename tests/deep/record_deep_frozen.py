"""Record the behaviour-frozen hashes: ``python tests/deep/record_deep_frozen.py`` rewrites
``tests/deep/frozen_hashes.json`` (read by ``test_behaviour_frozen.py``).

Every training method of ``samdp.deep.methods.METHODS`` trains for a few hundred steps on
Hopper-v5 with a 8-8 network, and every attack of ``samdp.deep.attacks.REGISTRY`` runs on a
tiny budget (two episodes) against a small agent; what is hashed is the exact float bytes of the
trained parameters and of the episode returns. Only the public library (``samdp.deep``'s names)
is called, so a move of modules inside the package leaves this script unchanged.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent / "frozen_hashes.json"
ENV = "Hopper-v5"
EPS = 0.075
#: the tiny training budget of every method (two iterations of 128 steps)
TRAIN = dict(total_steps=256, num_steps=128, num_minibatches=2, epochs=1, hidden=(8, 8),
             bptt_len=16, tensorboard=False, checkpoint_every=0)
#: per-attack settings (``overrides`` of run_attack) and training budget in steps
ATTACK = {
    "random": ({}, None),
    "critic": ({"steps": 2}, None),
    "mad": ({"steps": 2}, None),
    "snooping": ({"episodes": 1, "epochs": 1}, None),
    "rs": ({"steps_per_iteration": 64, "epochs": 1, "num_minibatches": 2, "attack_steps": 2}, 64),
    "optimal": ({"num_steps": 64}, 64),
    "paad": ({"num_steps": 64, "actor_steps": 2}, 64),
    "optimal-memory": ({"num_steps": 64}, 64),
    "paad-memory": ({"num_steps": 64, "actor_steps": 2}, 64),
}


def fingerprint() -> dict:
    """What decides the float results bit for bit: library versions, CPU architecture and the
    instruction sets that pick the BLAS/oneDNN kernels."""
    import mujoco
    import numpy
    import torch

    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    return {"python": ".".join(map(str, sys.version_info[:2])), "torch": torch.__version__,
            "numpy": numpy.__version__, "mujoco": mujoco.__version__,
            "machine": platform.machine(), "system": platform.system(),
            "cpu_flags": sorted(flags & {"avx", "avx2", "fma", "avx512f", "avx512_bf16",
                                         "avx512_vnni", "amx_tile", "sse4_2"})}


def digest_tensors(tensors) -> str:
    h = hashlib.sha256()
    for name, t in tensors:
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def digest_agent(agent) -> str:
    """sha256 of every parameter and buffer of the agent's networks (and its normaliser)."""
    import torch

    items = []
    for attr in ("policy_net", "value_net"):
        net = getattr(agent, attr, None)
        if isinstance(net, torch.nn.Module):
            items += [(f"{attr}.{k}", v) for k, v in sorted(net.state_dict().items())]
    rms = agent.normalizer.state_dict()["rms"]
    items += [(f"normalizer.{k}", torch.as_tensor(rms[k], dtype=torch.float64))
              for k in ("mean", "var", "count")]
    return digest_tensors(items)


def digest_floats(xs) -> str:
    import numpy as np

    return hashlib.sha256(np.asarray(xs, dtype=np.float64).tobytes()).hexdigest()


def train(method: str, folder: Path):
    import torch

    from samdp.deep import resolve_config, train_agent

    torch.set_num_threads(1)
    cfg = resolve_config(ENV, method, seed=0, overrides=TRAIN)
    return train_agent(cfg, folder / method)


def compute(methods=None, attacks=None) -> dict:
    """``{"methods": {name: sha}, "attacks": {name: sha}}`` from the current code."""
    import torch

    from samdp.deep import REGISTRY, run_attack
    from samdp.deep.methods import METHODS

    torch.set_num_threads(1)
    out: dict = {"methods": {}, "attacks": {}}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        agents = {}
        for m in (METHODS.names() if methods is None else methods):
            agents[m] = train(m, folder)
            out["methods"][m] = digest_agent(agents[m])
        victims = {"mlp": agents.get("ppo") or train("ppo", folder),
                   "lstm": agents.get("ppo-lstm") or train("ppo-lstm", folder)}
        for a in (REGISTRY.names() if attacks is None else attacks):
            overrides, steps = ATTACK.get(a, ({}, None))
            kind = "lstm" if a.endswith("-memory") else "mlp"
            r = run_attack(victims[kind], a, eps=EPS, episodes=2, seed=0, steps=steps,
                           overrides=overrides)
            out["attacks"][a] = digest_floats([*r.episodes, r.natural_mean])
    return out


def main() -> None:
    GOLDEN.write_text(json.dumps({"fingerprint": fingerprint(), **compute()}, indent=2) + "\n")
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main()
