"""Shared by the PA-ATLA tests: a trainer's learnable parameters, and a few rounds of a run."""

import copy

import torch

from samdp.deep.methods.pa_atla_ppo import PAATLATrainer


def params(net: torch.nn.Module) -> torch.Tensor:
    """Every parameter of ``net``, flattened into one tensor (a copy)."""
    return torch.cat([p.detach().flatten().clone() for p in net.parameters()])


def run_rounds(cfg, rounds: int, state: dict | None = None, cls=PAATLATrainer):
    """``rounds`` iterations of ``cls(cfg)`` (from checkpoint ``state`` if given): the agent's and
    the adversary's parameters, each round's (agent, adversary) episode returns, the state."""
    tr = cls(cfg)
    if state is not None:
        tr.load_state_dict(state)
    stats = [tr.iterate() for _ in range(rounds)]
    out = [params(tr.policy_net), params(tr.value_net), params(tr.adv.policy_net),
           params(tr.adv.value_net)]
    ret = [(s.get("ep_return"), s.get("adv_ep_return")) for s in stats]
    saved = copy.deepcopy(tr.state_dict())
    tr.close()
    return out, ret, saved
