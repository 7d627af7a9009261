"""PPO's update of the LSTM networks, for :class:`samdp.deep.engine.ppo.PPOTrainer`: episode
segments cut into ``bptt_len``-step chunks, the state entering each chunk recomputed every epoch,
truncated BPTT over minibatches of chunks (in one pass where there is one minibatch), and the
forward of padded sequences trimmed to their real steps."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from samdp.deep.engine.networks import LSTMState, gaussian_log_prob
from samdp.deep.engine.rollout import RolloutBuffer, build_sequence_layout, compute_gae

__all__ = ["LSTMUpdate", "length_groups", "forward_trimmed", "TRIM_GROUPS"]

TRIM_GROUPS = 4  # groups of similar real length per chunk column (see _chunked_forward)


def length_groups(lengths: torch.Tensor, n_groups: int = TRIM_GROUPS
                  ) -> list[tuple[torch.Tensor, int]]:
    """Split sequences into ``n_groups`` groups of similar real length, longest first.

    Parameters
    ----------
    lengths : Tensor of int, shape (M,)
        Real length of each sequence (its real steps are a prefix, the rest padding), M >= 1.
    n_groups : int
        Number of groups (at most M are made).

    Returns
    -------
    list of (Tensor of int, int)
        ``(idx, L)`` per group: indices into ``lengths`` (sorted by decreasing length, stable;
        the concatenated ``idx`` are a permutation of ``0 .. M - 1``) and the group's longest
        real length ``L``. A causal network run on ``x[idx, :L]`` gives every real step's output
        of a run on the whole padded batch.
    """
    order = torch.argsort(lengths, descending=True, stable=True)
    return [(g, int(lengths[g].max()))
            for g in torch.tensor_split(order, min(n_groups, order.numel()))]


def forward_trimmed(net: Any, x: torch.Tensor, state: LSTMState, lengths: torch.Tensor,
                    n_groups: int = TRIM_GROUPS) -> tuple[torch.Tensor, LSTMState]:
    """A recurrent ``net`` over padded sequences, each group of similar real length
    (:func:`length_groups`) cut after its longest real step.

    Parameters
    ----------
    net : callable
        ``net(x (n, L, D), LSTMState) -> (out (n, L, ...), LSTMState)``, causal.
    x : Tensor, shape (M, C, D)
        Sequences whose real steps are a prefix (``lengths``), the rest padding.
    state : LSTMState
        Entering each sequence, ``h``, ``c`` of shape ``(layers, M, H)``.
    lengths : Tensor of int, shape (M,)
        Real steps per sequence, at least one in all.

    Returns
    -------
    out : Tensor, shape (M, C, ...)
        In the order of ``x``: the network's outputs on the real steps (the values a run over the
        whole padded batch gives), zeros on the padded slots.
    state : LSTMState
        After each sequence's group length ``L`` (its own last state only where it is that long,
        e.g. a full sequence); a sequence without a real step keeps ``state``.
    """
    C = x.shape[1]
    groups = length_groups(lengths, n_groups)  # longest first
    if groups[0][1] == 0:
        raise ValueError("forward_trimmed: no sequence has a real step")
    outs, hs, cs = [], [], []
    for idx, L in groups:
        h0, c0 = state.h[:, idx], state.c[:, idx]
        if L == 0:  # no real step: zeros shaped like the first (longest) group's output
            outs.append(outs[0].new_zeros((idx.numel(), *outs[0].shape[1:])))
            hs.append(h0)
            cs.append(c0)
            continue
        out, st = net(x[idx, :L], LSTMState(h0, c0))
        if L < C:
            out = torch.nn.functional.pad(out, [0, 0] * (out.dim() - 2) + [0, C - L])
        outs.append(out)
        hs.append(st.h)
        cs.append(st.c)
    inv = torch.argsort(torch.cat([idx for idx, _ in groups]))  # grouped -> x's order
    return (torch.cat(outs)[inv],
            LSTMState(torch.cat(hs, 1)[:, inv], torch.cat(cs, 1)[:, inv]))



class LSTMUpdate:
    """The LSTM update of :class:`~samdp.deep.engine.ppo.PPOTrainer` (a mixin: it reads the
    trainer's ``config``, networks, ``rng``, ``_rollout_start_state``, ``_losses``, ``_step``,
    ``_wants_stats``, ``_update_stats`` and ``update_backend``)."""

    def extra_policy_loss_seq(self, x: torch.Tensor, state: LSTMState, mean: torch.Tensor,
                              mask: torch.Tensor) -> torch.Tensor | None:
        """LSTM form of :meth:`extra_policy_loss`, on a minibatch of BPTT chunks.

        ``x (M, C, D)`` chunks, ``state`` the (detached) policy state entering each chunk,
        ``mean (M, C, A)`` with its graph, ``mask (M, C)`` the real steps. Default: the per-step
        hook on the real steps. (A recurrent SA regulariser overrides it: it must perturb whole
        chunks; one that reads real steps only sets :attr:`seq_loss_masks_padding`.)
        """
        return self.extra_policy_loss(x[mask], mean[mask])


    def _segment_init_states(self, layout, which: int) -> LSTMState:
        """Initial (h, c) of every segment for the policy (which=0) or value net (which=1)."""
        h0, c0 = self._rollout_start_state[2 * which], self._rollout_start_state[2 * which + 1]
        keep = ~layout.starts_episode[:, None]
        h = np.where(keep, h0[layout.env], 0.0).astype(np.float32)
        c = np.where(keep, c0[layout.env], 0.0).astype(np.float32)
        return LSTMState(torch.from_numpy(h)[None], torch.from_numpy(c)[None])

    def _prepare_lstm(self, buf: RolloutBuffer) -> dict[str, Any]:
        cfg = self.config
        T, N = buf.r_t.shape
        L = build_sequence_layout(buf.done_t, buf.episode_start, cfg.bptt_len)
        x = torch.from_numpy(L.inputs(buf.obs, buf.next_obs))
        act = torch.from_numpy(L.gather(buf.act))
        valid = torch.from_numpy(L.valid)
        s_pol, s_val = self._segment_init_states(L, 0), self._segment_init_states(L, 1)
        with torch.no_grad():
            mean, _ = self.policy_net(x, s_pol)
            old_logp = gaussian_log_prob(act, mean, self.policy_net.log_std)
            v_pad, _ = self.value_net(x, s_val)
        v_pad_np = v_pad.numpy()
        v_next_pad = np.zeros_like(v_pad_np)
        v_next_pad[:, :-1] = v_pad_np[:, 1:]
        v = L.scatter(v_pad_np, T, N)
        v_next = L.scatter(v_next_pad, T, N)
        adv, ret = compute_gae(buf.r_t, v, v_next, buf.terminated_t, buf.done_t, cfg.gamma,
                               cfg.gae_lambda)
        B, P = L.valid.shape
        K, C = P // cfg.bptt_len, cfg.bptt_len

        def chunks(t: torch.Tensor) -> torch.Tensor:  # (B, P, ...) -> (B*K, C, ...)
            return t.reshape(B * K, C, *t.shape[2:])

        keep = chunks(valid).any(dim=1)
        return {"x": x, "s_pol": s_pol, "s_val": s_val, "keep": keep, "B": B, "K": K,
                "valid_rows": chunks(valid).sum(dim=1),
                "xc": chunks(x)[keep], "act": chunks(act)[keep], "valid": chunks(valid)[keep],
                "old_logp": chunks(old_logp)[keep], "old_v": chunks(v_pad)[keep],
                "adv": chunks(torch.from_numpy(L.gather(adv)))[keep],
                "ret": chunks(torch.from_numpy(L.gather(ret)))[keep]}

    @staticmethod
    def _stack_chunk_states(states: list[LSTMState], keep: torch.Tensor) -> LSTMState:
        # states[k].h: (1, B, H) -> (1, B, K, H) -> (1, B*K, H), segment-major like chunks()
        h = torch.stack([s.h for s in states], dim=2).flatten(1, 2)[:, keep]
        c = torch.stack([s.c for s in states], dim=2).flatten(1, 2)[:, keep]
        return LSTMState(h.contiguous(), c.contiguous())

    def _chunked_forward(self, net, d: dict[str, Any], init: LSTMState, trim: bool = False
                         ) -> tuple[torch.Tensor, LSTMState]:
        """``net`` over every kept chunk, with gradient, in the order of ``d["xc"]``, and the
        (detached) state entering each chunk.

        One pass of truncated BPTT: chunk column ``k`` of all segments, from the detached state
        after column ``k - 1``. At the epoch's parameters this is the same function as
        :meth:`_LSTMCore.chunk_states` (a no-gradient pass) followed by a forward of all chunks
        from those states, without the first pass. Valid for one minibatch per epoch only (the
        parameters do not change between chunks).

        ``trim``: run each column's chunks in up to ``TRIM_GROUPS`` groups of similar real length
        (:func:`length_groups`), each cut after its longest real step (real steps are a prefix of
        every chunk, and only a full chunk carries its state on). Outputs on the padded slots are
        then zeros instead of the network's output on padding: only for losses that mask those
        slots out.
        """
        B, K, C = d["B"], d["K"], self.config.bptt_len
        keep = d["keep"].view(B, K)
        n_valid = d["valid_rows"].view(B, K)  # real steps in each chunk
        h, c = init.h, init.c
        outs, hs, cs, ids = [], [], [], []
        for k in range(K):
            rows = torch.nonzero(keep[:, k]).squeeze(1)
            if rows.numel() == 0:
                break
            hk, ck = h[:, rows], c[:, rows]
            xk = d["x"][rows, k * C:(k + 1) * C]
            if trim:
                out, st = forward_trimmed(net, xk, LSTMState(hk, ck), n_valid[rows, k])
            else:
                out, st = net(xk, LSTMState(hk, ck))
            outs.append(out)
            hs.append(hk)
            cs.append(ck)
            ids.append(rows * K + k)
            if k + 1 < K:  # rows with a next chunk are full (length C), so their state is right
                h, c = h.clone(), c.clone()
                h[:, rows] = st.h.detach()
                c[:, rows] = st.c.detach()
        # column-major -> the segment-major order of the kept chunks (that of d["xc"])
        order = torch.argsort(torch.cat(ids))
        return (torch.cat(outs)[order],
                LSTMState(torch.cat(hs, 1)[:, order], torch.cat(cs, 1)[:, order]))

    def _update_lstm(self, buf: RolloutBuffer) -> dict[str, float]:
        cfg = self.config
        d = self._prepare_lstm(buf)
        M = d["xc"].shape[0]
        n_mb = min(cfg.num_minibatches, M)
        one_pass = n_mb == 1 and self.update_backend == "numpy"
        # padded outputs of the policy are only masked out when no regulariser reads them
        trim = (type(self).extra_policy_loss_seq is LSTMUpdate.extra_policy_loss_seq
                or self.seq_loss_masks_padding)
        first: dict[str, float] = {}
        st: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            if one_pass:  # chunk states and the gradient forward in one pass (same function)
                mean_all, sp = self._chunked_forward(self.policy_net, d, d["s_pol"], trim=trim)
                v_all, sv = self._chunked_forward(self.value_net, d, d["s_val"], trim=True)
            else:
                sp = self._stack_chunk_states(
                    self.policy_net.chunk_states(d["x"], cfg.bptt_len, d["s_pol"]), d["keep"])
                sv = self._stack_chunk_states(
                    self.value_net.chunk_states(d["x"], cfg.bptt_len, d["s_val"]), d["keep"])
            perm = torch.from_numpy(self.rng.permutation(M))
            for k, mb in enumerate(torch.tensor_split(perm, n_mb)):
                xb = d["xc"][mb]
                if one_pass:
                    mean, v = mean_all[mb], v_all[mb]
                else:
                    mean, _ = self.policy_net(xb, LSTMState(sp.h[:, mb], sp.c[:, mb]))
                    v, _ = self.value_net(xb, LSTMState(sv.h[:, mb], sv.c[:, mb]))
                mask = d["valid"][mb]
                pg, vl, ent, st = self._losses(
                    mean, self.policy_net.log_std, d["act"][mb], d["old_logp"][mb], d["adv"][mb],
                    v, d["old_v"][mb], d["ret"][mb], mask=mask,
                    want_stats=self._wants_stats(epoch, k, n_mb))
                self._step(pg + vl - cfg.entropy_coef * ent, self.extra_policy_loss_seq(
                    xb, LSTMState(sp.h[:, mb], sp.c[:, mb]), mean, mask))
                if epoch == 0 and k == 0:
                    first = st
        return {**self._update_stats(first, st), "chunks": float(M)}
