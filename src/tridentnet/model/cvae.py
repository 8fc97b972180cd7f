"""TridentNet: a conditional VAE with a categorical latent that generates the next H ego-frame waypoints.

    m = (plan, semantic crop)  →  h_m (map code)
    p(z | m)      = softmax(prior(h_m))                       z ∈ {1 … K}
    q(z | m, y)   = softmax(posterior([h_m, BiLSTM(y)]))      (training only)
    p(y | m, z)   = Π_t N(y_t; μ_t, Σ_t),  (μ_t, Σ_t) from a GRU fed [z, h_m, μ_{t−1}]

All K modes are decoded in one batched pass (K is folded into the batch); nothing is sampled in training.
Frames and units: every position is in the ego frame (x forward, y left, rear axle), metres.
"""

from __future__ import annotations

import torch
from torch import nn

from tridentnet.batch import (
    BEST_COV_M2,
    BEST_MODE,
    BEST_XY_M,
    MODE_PROBS,
    MODES_COV_M2,
    MODES_XY_M,
    POSTERIOR_PROBS,
    ModelBatch,
    Prediction,
)
from tridentnet.model.config import NUM_PLAN_CODES, ModelConfig
from tridentnet.model.decoder_loop import gru_decoder_loop
from tridentnet.model.encoders import ClassFractions, ConvEncoder, FutureEncoder, RoutePointsEncoder


def bounded_logits(raw: torch.Tensor, bound: float) -> torch.Tensor:
    """Mean-centre logits over the last axis and bound them softly to ±bound (``bound · tanh(x / bound)``).

    The reference clips at ±2.5; the tanh keeps the same range without a zero-gradient region. The centring comes
    before the bound, so the bounded logits need not be mean zero: one mode at +bound against K − 1 at −bound gives
    the largest p(z), 1 / (1 + (K − 1) e^(−2 · bound)) (0.931 for 2.5 and K = 12), approached as the raw logits
    spread (a raw spread of 20 gives 0.84) while the tanh's gradient vanishes.
    """
    centred = raw - raw.mean(dim=-1, keepdim=True)
    return bound * torch.tanh(centred / bound)


def _autocast_enabled(device_type: str) -> bool:
    """Whether autocast (mixed precision) is on for this device type."""
    try:
        return torch.is_autocast_enabled(device_type)
    except TypeError:  # torch < 2.4 takes no argument (and answers for CUDA)
        return torch.is_autocast_enabled() if device_type == "cuda" else False


def _float32_region(device_type: str) -> torch.autocast:
    """A region where autocast is off (float32 throughout), whatever the caller turned on."""
    return torch.autocast(device_type, enabled=False)


def covariance_from(sigma_m: torch.Tensor, rho: torch.Tensor) -> torch.Tensor:
    """Per-axis σ (..., 2) metres and correlation ρ (...) → covariance (..., 2, 2) m²."""
    sx, sy = sigma_m[..., 0], sigma_m[..., 1]
    cxy = rho * sx * sy
    return torch.stack([torch.stack([sx * sx, cxy], -1), torch.stack([cxy, sy * sy], -1)], -2)


class TridentNet(nn.Module):
    """The CVAE. Build with a :class:`ModelConfig`; ``TridentNet(cfg)`` is all a checkpoint needs.

    Batches are :class:`tridentnet.batch.ModelBatch` dicts of tensors: "semantic" (B, S, S) uint8 class ids;
    "plan" (B, P, P) uint8 codes (when ``plan_encoder == "raster"``); "route_points" (B, R, 6) float32 (when
    "route_points"); and for training "waypoints" (B, H, 2) float32 ego metres.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        K, D = cfg.num_modes, cfg.map_code_dim
        self.semantic_fractions = ClassFractions(
            cfg.num_classes, cfg.semantic_size_px // cfg.semantic_input_px, cfg.drop_background
        )
        self.semantic_encoder = ConvEncoder(
            cfg.semantic_channels,
            cfg.semantic_input_px,
            cfg.conv_channels,
            cfg.conv_kernels,
            cfg.conv_stride,
            cfg.image_feature_dim,
        )
        features = cfg.image_feature_dim
        self.plan_fractions: ClassFractions | None = None
        self.plan_encoder: nn.Module | None = None
        if cfg.plan_encoder == "raster":
            self.plan_fractions = ClassFractions(
                NUM_PLAN_CODES, cfg.plan_size_px // cfg.plan_input_px, cfg.drop_background
            )
            self.plan_encoder = ConvEncoder(
                cfg.plan_channels,
                cfg.plan_input_px,
                cfg.conv_channels,
                cfg.conv_kernels,
                cfg.conv_stride,
                cfg.image_feature_dim,
            )
            features += cfg.image_feature_dim
        elif cfg.plan_encoder == "route_points":
            self.plan_encoder = RoutePointsEncoder(
                cfg.route_points_rows, cfg.route_points_hidden, cfg.image_feature_dim
            )
            features += cfg.image_feature_dim
        self.fusion = nn.Sequential(
            nn.Linear(features, cfg.fusion_hidden),
            nn.LeakyReLU(0.01),
            nn.Linear(cfg.fusion_hidden, D),
            nn.LeakyReLU(0.01),
        )
        self.prior = nn.Linear(D, K)
        self.future_encoder = FutureEncoder(cfg.future_hidden)
        self.posterior = nn.Linear(D + self.future_encoder.out_dim, K)
        self.decoder_init = nn.Linear(K + D, cfg.decoder_hidden)
        self.decoder = nn.GRUCell(K + D + 2, cfg.decoder_hidden)
        self.decoder_out = nn.Linear(cfg.decoder_hidden, 5)  # μ (2), σ (2) before softplus, ρ before tanh
        self.register_buffer("mode_onehots", torch.eye(K), persistent=False)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, (nn.Linear, nn.Conv2d)):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        # Start with σ ≈ 1 m (softplus(0.54) + sigma_min_m ≈ 1) and, in delta mode, one step straight ahead.
        with torch.no_grad():
            self.decoder_out.bias[2:4].fill_(0.54)
            self.decoder_out.weight[:2].mul_(0.1)
            if self.cfg.position_mode == "delta":
                self.decoder_out.bias[0].fill_(1.0)

    # ------------------------------------------------------------------ encoders
    def encode_map(self, batch: ModelBatch) -> torch.Tensor:
        """Map code h_m (B, map_code_dim) float32 from the batch's images (and/or route points).

        Under autocast (``train.amp``: mixed precision) only the image encoders, the convolutions and their FCs,
        run in the lower precision; their features are cast back and the fusion runs in float32, as does everything
        after it in :meth:`forward` (the waypoints' metres need float32's 24-bit mantissa, not bfloat16's 8).
        """
        feats = [self.semantic_encoder(self.semantic_fractions(batch["semantic"]))]
        if self.plan_fractions is not None:
            feats.append(self.plan_encoder(self.plan_fractions(batch["plan"])))
        elif self.plan_encoder is not None:
            feats.append(self.plan_encoder(batch["route_points"].float()))
        with _float32_region(feats[0].device.type):
            return self.fusion(torch.cat([f.float() for f in feats], dim=-1))

    def prior_logits(self, map_code: torch.Tensor, logit_bound: float | None = None) -> torch.Tensor:
        """log p(z | m) up to a constant, (B, K), bounded to ±logit_bound (None: the model's ``cfg.logit_bound``;
        training passes an annealed bound, ``LossConfig.logit_bound_at``)."""
        bound = self.cfg.logit_bound if logit_bound is None else logit_bound
        return bounded_logits(self.prior(map_code), bound)

    def posterior_logits(
        self, map_code: torch.Tensor, waypoints_xy_m: torch.Tensor, logit_bound: float | None = None
    ) -> torch.Tensor:
        """log q(z | m, y) up to a constant, (B, K); waypoints (B, H, 2) ego metres; logit_bound as for the prior."""
        code = torch.cat([map_code, self.future_encoder(waypoints_xy_m)], dim=-1)
        bound = self.cfg.logit_bound if logit_bound is None else logit_bound
        return bounded_logits(self.posterior(code), bound)

    # ------------------------------------------------------------------ decoder
    def decode(self, map_code: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Decode every mode of every sample in one batched pass.

        Args:
            map_code: (B, D).

        Returns:
            mu_xy_m (B, K, H, 2) ego metres, sigma_m (B, K, H, 2) metres (≥ sigma_min_m), rho (B, K, H) in
            (−rho_max, rho_max).
        """
        cfg = self.cfg
        B, D = map_code.shape
        K, H = cfg.num_modes, cfg.horizon
        z = self.mode_onehots.to(map_code.dtype).unsqueeze(0).expand(B, K, K)
        zc = torch.cat([z, map_code.unsqueeze(1).expand(B, K, D)], dim=-1).reshape(B * K, K + D)
        h = torch.tanh(self.decoder_init(zc))
        mu = map_code.new_zeros(B * K, 2)
        outs = []
        scale = cfg.step_scale_m
        for _ in range(H):  # a loop over time steps only; samples and modes are in the batch
            h = self.decoder(torch.cat([zc, mu * (1.0 / (scale * H))], dim=-1), h)
            o = self.decoder_out(h)
            mu = mu + scale * o[:, :2] if cfg.position_mode == "delta" else scale * o[:, :2]
            outs.append(torch.cat([mu, o[:, 2:]], dim=-1))
        out = torch.stack(outs, dim=1).view(B, K, H, 5)
        sigma = nn.functional.softplus(out[..., 2:4]) + cfg.sigma_min_m
        rho = cfg.rho_max * torch.tanh(out[..., 4])
        return out[..., :2], sigma, rho

    def _decoder_operands(
        self, map_code: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The regrouped decoder's operands (see :meth:`decode_inference`), differentiable in the parameters.

        Args:
            map_code: (B, D).

        Returns:
            gi_const (B·K, 3·n_h) the GRU input projection's constant part ``W_ih[:, :K+D] · [z, h_m] + b_ih``;
            h0 (B·K, n_h) the initial hidden state; w_step (3·n_h + 5, n_h) the stacked ``[W_hh; W_o]``;
            b_step (3·n_h + 5,) ``[b_hh; b_o]``; w_mu_t (2, 3·n_h) the input weights of the position feedback
            ``μ_{t−1} / (scale·H)`` divided by H (the feedback is ``o[:2]`` summed, or ``o[:2]``, over H).
        """
        cfg = self.cfg
        K, H, D = cfg.num_modes, cfg.horizon, cfg.map_code_dim
        gru = self.decoder

        def per_mode(weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
            """``weight · [z_k, h_m] + bias`` for every sample and mode, (B·K, out): the one-hot z_k picks
            column k, so it is the map code's projection plus one column per mode (no [z, h_m] rows built)."""
            from_map = nn.functional.linear(map_code, weight[:, K:], bias)  # (B, out)
            return (from_map.unsqueeze(1) + weight[:, :K].t().unsqueeze(0)).reshape(-1, weight.shape[0])

        h0 = torch.tanh(per_mode(self.decoder_init.weight, self.decoder_init.bias))
        gi_const = per_mode(gru.weight_ih[:, : K + D], gru.bias_ih)
        w_step = torch.cat([gru.weight_hh, self.decoder_out.weight])
        b_step = torch.cat([gru.bias_hh, self.decoder_out.bias])
        w_mu_t = gru.weight_ih[:, K + D :].t() * (1.0 / H)
        return gi_const, h0, w_step, b_step, w_mu_t

    def _mixture_from_raw(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Raw step outputs (B, K, H, 5) → (mu_xy_m, sigma_m, rho) as :meth:`decode` returns them."""
        cfg = self.cfg
        scale = cfg.step_scale_m
        mu = scale * (out[..., :2].cumsum(dim=2) if cfg.position_mode == "delta" else out[..., :2])
        sigma = nn.functional.softplus(out[..., 2:4]) + cfg.sigma_min_m
        rho = cfg.rho_max * torch.tanh(out[..., 4])
        return mu, sigma, rho

    def decode_inference(self, map_code: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`decode` with fewer, larger ops per step, for inference (``predict`` and the ONNX export).

        The same function of the same parameters, regrouped (equal to :meth:`decode` within float32 rounding,
        not bit for bit; training runs the same ops through :meth:`decode_training`):

        - the GRU's input is ``[z, h_m, μ_{t−1} / (scale·H)]``; its ``[z, h_m]`` part does not change over the
          steps, so ``W_ih[:, :K+D] · [z, h_m] + b_ih`` is computed once, before the loop, and (as for the initial
          state) as the map code's projection plus the column of W that the one-hot z picks;
        - the ``μ`` part changes by ``o_t[:2] / H`` per step in "delta" mode (``μ_t = μ_{t−1} + scale·o_t[:2]``)
          and is ``o_t[:2] / H`` in "absolute" mode, a rank-2 update of the input projection;
        - one matmul of ``h_t`` with the stacked ``[W_hh; W_o]`` (transposed once, contiguous) gives the next
          step's hidden projection and this step's outputs;
        - the gates use ``addcmul`` (two ops fewer per step); positions are summed once after the loop.

        Args:
            map_code: (B, D).

        Returns:
            As :meth:`decode`: mu_xy_m (B, K, H, 2) ego metres, sigma_m (B, K, H, 2) metres, rho (B, K, H).
        """
        cfg = self.cfg
        K, H, n_h = cfg.num_modes, cfg.horizon, self.decoder.hidden_size
        gi_const, h, w_step, b_step, w_mu_t = self._decoder_operands(map_code)
        w_step_t = w_step.t().contiguous()  # (n_h, 3·n_h + 5)
        gi = gi_const
        gh = nn.functional.linear(h, self.decoder.weight_hh, self.decoder.bias_hh)
        outs = []
        for _ in range(H):
            rz = torch.sigmoid(gi[:, : 2 * n_h] + gh[:, : 2 * n_h])
            n = torch.tanh(torch.addcmul(gi[:, 2 * n_h :], rz[:, :n_h], gh[:, 2 * n_h :]))
            h = torch.addcmul(n, rz[:, n_h:], h - n)  # (1 − z)·n + z·h
            step = torch.addmm(b_step, h, w_step_t)
            gh, o = step[:, : 3 * n_h], step[:, 3 * n_h :]
            gi = torch.addmm(gi if cfg.position_mode == "delta" else gi_const, o[:, :2], w_mu_t)
            outs.append(o)
        out = torch.stack(outs, dim=1).view(-1, K, H, 5)  # (B, K, H, 5); -1 keeps shape ops out of an export
        return self._mixture_from_raw(out)

    def decode_training(self, map_code: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`decode_inference`'s ops with the GRU loop as one autograd node (:mod:`tridentnet.model.decoder_loop`),
        for training: the same forward values as :meth:`decode_inference` (bit for bit), a hand-written backward
        that computes each weight gradient in one matmul over all H steps. Under autocast (mixed precision) it
        falls back to :meth:`decode_inference` recorded by autograd.

        Args:
            map_code: (B, D).

        Returns:
            As :meth:`decode`: mu_xy_m (B, K, H, 2) ego metres, sigma_m (B, K, H, 2) metres, rho (B, K, H).
        """
        if _autocast_enabled(map_code.device.type):
            return self.decode_inference(map_code)
        cfg = self.cfg
        gi_const, h0, w_step, b_step, w_mu_t = self._decoder_operands(map_code)
        out = gru_decoder_loop(gi_const, h0, w_step, b_step, w_mu_t, cfg.horizon, cfg.position_mode == "delta")
        return self._mixture_from_raw(out.view(-1, cfg.num_modes, cfg.horizon, 5))

    # ------------------------------------------------------------------ entry points
    def forward(self, batch: dict[str, torch.Tensor], logit_bound: float | None = None) -> dict[str, torch.Tensor]:
        """Everything the loss needs; ``logit_bound`` bounds both logits (None: ``cfg.logit_bound``).

        Returns:
            "prior_logits" (B, K); "posterior_logits" (B, K) when the batch has "waypoints"; "modes_xy"
            (B, K, H, 2) ego metres; "modes_sigma" (B, K, H, 2) metres; "modes_rho" (B, K, H).
        """
        map_code = self.encode_map(batch)
        with _float32_region(map_code.device.type):  # autocast, if on, ends with the image encoders
            mu, sigma, rho = self.decode_training(map_code)
            prior = self.prior_logits(map_code, logit_bound)
            out = {"prior_logits": prior, "modes_xy": mu, "modes_sigma": sigma, "modes_rho": rho}
            if "waypoints" in batch:
                out["posterior_logits"] = self.posterior_logits(map_code, batch["waypoints"].float(), logit_bound)
        return out

    @torch.inference_mode()
    def predict(self, batch: ModelBatch, with_posterior: bool = False) -> Prediction:
        """Inference: the most likely mode z* = argmax p(z|m) and the whole mixture (keys of
        :mod:`tridentnet.batch`).

        With ``with_posterior`` (analysis only: it reads the batch's "waypoints") the same pass also returns
        "posterior_probs" (B, K) = q(z|m, y) of the recognition model; the modes do not depend on it.

        Returns:
            "best_xy_m" (B, H, 2) ego metres, "best_cov_m2" (B, H, 2, 2) m², "best_mode" (B,) int64,
            "modes_xy_m" (B, K, H, 2), "modes_cov_m2" (B, K, H, 2, 2), "mode_probs" (B, K) = p(z | m)
            [, "posterior_probs" (B, K)].
        """
        map_code = self.encode_map(batch)
        mu, sigma, rho = self.decode_inference(map_code)
        probs = torch.softmax(self.prior_logits(map_code), dim=-1)
        cov = covariance_from(sigma, rho)
        best = probs.argmax(dim=-1)
        idx = torch.arange(len(best), device=best.device)
        out: Prediction = {
            BEST_XY_M: mu[idx, best],
            BEST_COV_M2: cov[idx, best],
            BEST_MODE: best,
            MODES_XY_M: mu,
            MODES_COV_M2: cov,
            MODE_PROBS: probs,
        }
        if with_posterior:
            out[POSTERIOR_PROBS] = torch.softmax(self.posterior_logits(map_code, batch["waypoints"].float()), dim=-1)
        return out
