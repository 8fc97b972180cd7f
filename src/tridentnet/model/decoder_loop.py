"""The decoder's GRU loop over the H steps as one autograd node, for training.

:meth:`tridentnet.model.cvae.TridentNet.decode_inference` regroups the decoder into, per step, the GRU's gates
and one matmul of the new hidden state with the stacked ``[W_hh; W_o]`` (the next step's hidden projection and
this step's outputs), with the input projection's constant part computed once before the loop. Under autograd
that loop records ~15 nodes per step and computes each weight gradient as H small matmuls. :class:`GRUDecoderLoop`
runs the same forward ops (so its outputs are bit-identical to ``decode_inference``'s loop) without recording
them, keeps the few per-step tensors the backward needs, and in its backward

- walks the steps backwards with one matmul per step (the gradient of the new hidden state through
  ``[W_hh; W_o]``) and the gates' elementwise derivatives;
- computes the weight gradients once, after the loop, as one matmul over all H + 1 hidden states and their
  gradients stacked (instead of one per step).

Rows are samples × modes (R = B·K); n = the GRU's hidden size. Only first derivatives (no double backward).
"""

from __future__ import annotations

from typing import Any

import torch


class GRUDecoderLoop(torch.autograd.Function):
    """``out = loop(gi_const, h0, w_step, b_step, w_mu_t)``, all H steps of the decoder's GRU.

    Forward arguments (float tensors on one device):
        gi_const: (R, 3n) the input projection's constant part ``W_ih[:, :K+D] · [z, h_m] + b_ih``.
        h0: (R, n) the initial hidden state.
        w_step: (3n + 5, n) the stacked ``[W_hh; W_o]`` (GRU hidden weights, then the output layer's).
        b_step: (3n + 5,) the stacked ``[b_hh; b_o]``.
        w_mu_t: (2, 3n) the input weights of the position feedback, ``W_ih[:, K+D:]ᵀ / H``.
        horizon: H.
        delta: "delta" position mode (the feedback accumulates) rather than "absolute".

    Returns:
        (R, H, 5) the raw outputs ``o_t`` of every step: μ (2) in units of step_scale_m (per-step increments in
        delta mode), σ (2) before softplus, ρ before tanh.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any,
        gi_const: torch.Tensor,
        h0: torch.Tensor,
        w_step: torch.Tensor,
        b_step: torch.Tensor,
        w_mu_t: torch.Tensor,
        horizon: int,
        delta: bool,
    ) -> torch.Tensor:
        R, n_h = h0.shape
        n3 = 3 * n_h
        w_step_t = w_step.t().contiguous()  # (n, 3n + 5)
        # Kept for the backward, each step writing straight into its slot: the hidden states h_0 … h_H, the
        # gates [r, z] and candidates n of every step, h_t − n_t, and the stacked matmul's results
        # [gh_{t+1}, o_t] (row 0: gh_0 alone).
        hs = h0.new_empty(horizon + 1, R, n_h)
        rzs = h0.new_empty(horizon, R, 2 * n_h)
        cands = h0.new_empty(horizon, R, n_h)
        diffs = h0.new_empty(horizon, R, n_h)
        steps = h0.new_empty(horizon + 1, R, n3 + 5)
        outs = h0.new_empty(R, horizon, 5)
        hs[0] = h0
        steps[0, :, :n3] = torch.nn.functional.linear(h0, w_step[:n3], b_step[:n3])
        gi = gi_const
        for t in range(horizon):  # the ops of TridentNet.decode_inference, in the same order
            gh, h = steps[t, :, :n3], hs[t]
            rz = torch.sigmoid(gi[:, : 2 * n_h] + gh[:, : 2 * n_h], out=rzs[t])
            cand = torch.tanh(torch.addcmul(gi[:, 2 * n_h :], rz[:, :n_h], gh[:, 2 * n_h :]), out=cands[t])
            diff = torch.sub(h, cand, out=diffs[t])
            h = torch.addcmul(cand, rz[:, n_h:], diff, out=hs[t + 1])  # (1 − z)·n + z·h
            o = torch.addmm(b_step, h, w_step_t, out=steps[t + 1])[:, n3:]
            outs[:, t] = o
            if t + 1 < horizon:
                gi = torch.addmm(gi if delta else gi_const, o[:, :2], w_mu_t)
        ctx.save_for_backward(w_step, w_mu_t, hs, rzs, cands, diffs, steps)
        ctx.delta = delta
        return outs

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, d_outs: torch.Tensor) -> tuple[torch.Tensor | None, ...]:  # type: ignore[override]
        w_step, w_mu_t, hs, rzs, cands, diffs, steps = ctx.saved_tensors
        H, R, n_h = cands.shape
        n2, n3 = 2 * n_h, 3 * n_h
        aten = torch.ops.aten
        # ∂L/∂[gh_{t+1}, o_t], the stacked matmul's results, rows as in ``steps`` (o of row 0 is not used)
        d_steps = hs.new_empty(H + 1, R, n3 + 5)
        d_steps[H, :, :n3] = 0.0  # gh_H is not used
        d_steps[0, :, n3:] = 0.0
        d_gis = hs.new_empty(H, R, n3)  # ∂L/∂gi_t, total (through the gates and, in delta mode, later steps)
        d_rz = hs.new_empty(R, n2)  # ∂L/∂[r, z] of one step
        dh = hs.new_zeros(R, n_h)  # ∂L/∂h_{t+1} through the next step's update gate, z·h
        for t in range(H - 1, -1, -1):
            d_step = d_steps[t + 1]
            d_step[:, n3:] = d_outs[:, t]
            if t + 1 < H:  # gi_{t+1} = (gi_t or gi_const) + o_t[:2] · w_mu_t
                d_step[:, n3 : n3 + 2].addmm_(d_gis[t + 1], w_mu_t.t())
            dh = dh.addmm(d_step, w_step)  # ∂L/∂h_{t+1} in all: + ∂L/∂step_t · ∂step_t/∂h_{t+1}
            rz, d_gi, d_gh = rzs[t], d_gis[t], d_steps[t, :, :n3]
            dh_z = dh * rz[:, n_h:]
            d_pre_n = aten.tanh_backward.grad_input(dh - dh_z, cands[t], grad_input=d_gi[:, n2:])
            torch.mul(d_pre_n, steps[t, :, n2:n3], out=d_rz[:, :n_h])  # ∂/∂r = ∂/∂pre_n · gh_n
            torch.mul(dh, diffs[t], out=d_rz[:, n_h:])  # ∂/∂z = ∂/∂h' · (h − n)
            aten.sigmoid_backward.grad_input(d_rz, rz, grad_input=d_gi[:, :n2])
            d_gh[:, :n2] = d_gi[:, :n2]
            torch.mul(d_pre_n, rz[:, :n_h], out=d_gh[:, n2:])
            if ctx.delta and t + 1 < H:  # gi_{t+1} = gi_t + …: its gradient flows on to gi_t
                d_gi.add_(d_gis[t + 1])
            dh = dh_z
        dh0 = dh.addmm(d_steps[0], w_step)  # gh_0 = W_hh · h_0 + b_hh
        # delta: gi_0 = gi_const and every later gi_t sums on from it; absolute: every gi_t = gi_const + …
        d_gi_const = d_gis[0] if ctx.delta else d_gis.sum(0)
        flat_d_steps = d_steps.view(-1, n3 + 5)
        d_w_step = flat_d_steps.t().mm(hs.view(-1, n_h))  # (3n + 5, n): all steps in one matmul
        d_b_step = flat_d_steps.sum(0)
        # ∂L/∂w_mu_t = Σ_{t < H−1} o_t[:2]ᵀ · ∂L/∂gi_{t+1}
        o_mu = steps[1:H, :, n3 : n3 + 2].reshape(-1, 2)
        d_w_mu_t = o_mu.t().mm(d_gis[1:].view(-1, n3))
        return d_gi_const, dh0, d_w_step, d_b_step, d_w_mu_t, None, None


def gru_decoder_loop(
    gi_const: torch.Tensor,
    h0: torch.Tensor,
    w_step: torch.Tensor,
    b_step: torch.Tensor,
    w_mu_t: torch.Tensor,
    horizon: int,
    delta: bool,
) -> torch.Tensor:
    """:class:`GRUDecoderLoop` applied: (R, H, 5) raw outputs of every step (see its docstring)."""
    out = GRUDecoderLoop.apply(gi_const, h0, w_step, b_step, w_mu_t, horizon, delta)
    return out  # type: ignore[no-any-return]
