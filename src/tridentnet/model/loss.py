"""The TridentNet training loss (paper eq. 7) with the measures that keep the K modes in use.

    loss = nll_weight · −Σ_z q(z|m,y) · (1/H) Σ_t log N(y_t; μ_{z,t}, Σ_{z,t})   exact enumeration of the K modes
           + β · max(KL(q ‖ p), free_bits)                             β annealed from 0 (see kl_weight_at)
           + mse_weight · (1/H) Σ_t ‖y_t − μ_{z*,t}‖²                  z* the most likely mode
           − mi_weight · I(y; z)                                        I = H(E_b d) − E_b H(d), d = q or p
           + wta_weight · min_z (1/H) Σ_t ‖y_t − μ_{z,t}‖²              best-of-K (winner takes all)
           + prior_nll_weight · −(1/H) log Σ_z p(z|m) Π_t N(y_t; μ_{z,t}, Σ_{z,t})   the prior mixture's NLL
           + offroad_weight · Σ_z w_z · offroad(μ_z)                    footprints off the crop's road (offroad.py)
           + alt_wta_weight · Σ_a min_z (1/H) Σ_t ‖y^a_t − μ_{z,t}‖²    best-of-K on each alternative future y^a
           + alt_prior_weight · Σ_a max(0, log floor − log p(z^a | m))   route hidden: z^a the mode nearest y^a

The mutual information is computed as Trajectron++ does (``mutual_inf_mc``: the entropy of the batch-mean
distribution minus the mean entropy) on the posterior q(z|m,y) (``mi_on="posterior"``), on the prior p(z|m)
(``"prior"``, Trajectron++'s choice) or on both (``"both"``, their sum).

The alternative futures (:mod:`tridentnet.data.alternatives`) are the paths into a junction's other legal exits: the
best-of-K term on them teaches the decoder a mode for each exit whatever the route shows, and where the route was
hidden the prior term gives the mode nearest each one mass: with the KL term (β = 1) pulling the prior to q of the
exit driven, the prior's optimum with floor 1 (plain −log p) is p(z) ∝ q(z) + alt_prior_weight · [z is an
alternative's mode], so an exit no training drive takes from this approach still gets about w / (1 + w) of the
mass, and every exit's share moves toward uniform; a floor below 1 (``alt_prior_floor``) pushes only the exits
given less than it, leaving the split rates of exits the data does take to the data.

The prior mixture's NLL scores the distribution the model predicts at inference (the prior's weights on the
decoded modes) as a proper scoring rule: its gradient on the prior's logits is p(z|m) − r_z, r_z the share of
the ground truth's likelihood mode z explains, so p(z|m) is trained toward the frequency with which each mode is
the one that happens, without the free-bits floor or the posterior encoder in between (the KL term trains the
prior only toward q, and not at all while the batch's KL is below the floor).

Every term is returned for logging. Positions in ego metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from tridentnet.config import ConfigError

LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class LossConfig:
    """Weights of the loss terms.

    Attributes:
        kl_weight: final β of the KL term.
        kl_anneal_steps: optimizer steps over which β rises from 0 to kl_weight (linear); 0 = constant.
        free_bits: floor of the batch-mean KL (nats); below it the KL exerts no pull (free bits).
        mi_weight: weight of the mutual information I(y; z) under q, subtracted (keeps modes in use).
        mse_weight: weight of the MSE of the most likely mode (paper eq. 7).
        mse_mode: which distribution picks the most likely mode in training: "prior" p(z|m) (the paper's z*),
            "posterior" q(z|m,y), or "prior_where_shown": the prior's z* on the samples whose route was shown and
            the posterior's mode on those whose route was hidden (route dropout), where the prior cannot know the
            exit and the posterior names the mode that explains the drive.
        loglik_max: optional per-step upper clamp of the log-likelihood (the reference uses 6); None = off.
        mi_on: the distribution the MI term is computed on: "posterior", "prior" or "both" (see module doc).
        wta_weight: weight of the best-of-K (winner-takes-all) squared error of the mode nearest the truth.
        nll_weight: weight of the reconstruction NLL (0 with every other term but the MSE: the MSE-only control).
        prior_nll_weight: weight of the NLL of the ground truth under the prior's mixture (per waypoint, see the
            module doc); 0 = off (the term is then neither computed nor logged).
        logit_bound_start: the bound of the prior and posterior logits at step 0 when the bound is annealed (as
            Trajectron++ anneals its z_logit_clip, 0.05 → 5.0) to the model's ``logit_bound``; None = no annealing,
            the model's bound throughout. See :meth:`logit_bound_at`.
        logit_bound_crossover_steps: the optimizer step at which an annealed bound is half-way (Trajectron++: 300).
        logit_bound_divisor: the sigmoid's width is crossover / divisor steps (Trajectron++: 5).
        offroad_weight: weight (per metre) of the mean distance by which a mode's planned footprint corners lie off
            the drivable classes of the sample's crop (:mod:`tridentnet.model.offroad`), averaged over the modes
            with the weights ``offroad_weighting`` names (held fixed: the term moves the modes, not the
            responsibilities); 0 = off.
        mse_route_hidden: False: the MSE of the picked mode leaves out the samples whose route was hidden in
            training (route dropout), whose exit at a junction the prior cannot know (asked for it, the prior's
            z* is pulled between the exits); their NLL, KL and MI terms stay.
        offroad_weighting: the weights w_z of the off-road term: "posterior" q(z|m,y) (the modes that explain
            the ground truth), "prior" p(z|m) (the modes the planner would execute or sample) or "uniform" 1/K
            (every mode).
        alt_wta_weight: weight of the best-of-K squared error of the mode nearest each of the sample's alternative
            futures (the paths into a junction's other legal exits, ``data.alternatives``); 0 = off.
        alt_prior_weight: weight of max(0, log alt_prior_floor − log p(z^a|m)) of the mode z^a nearest each
            alternative future, on the samples whose route was hidden (route dropout); 0 = off.
        alt_prior_floor: the term is max(0, log floor − log p(z^a|m)): it pushes an alternative's mode only while
            its probability lies below the floor, so an exit the data already gives that much is left to the data
            (its split rates stay calibrated); 1 = plain −log p(z^a|m).
    """

    kl_weight: float = 1.0
    kl_anneal_steps: int = 200
    free_bits: float = 0.07
    mi_weight: float = 1.0
    mse_weight: float = 1.0
    mse_mode: Literal["prior", "posterior", "prior_where_shown"] = "prior"
    loglik_max: float | None = None
    mi_on: Literal["posterior", "prior", "both"] = "posterior"
    wta_weight: float = 0.0
    nll_weight: float = 1.0
    prior_nll_weight: float = 0.0
    logit_bound_start: float | None = None
    logit_bound_crossover_steps: int = 300
    logit_bound_divisor: float = 5.0
    offroad_weight: float = 0.0
    offroad_weighting: Literal["posterior", "prior", "uniform"] = "posterior"
    mse_route_hidden: bool = True
    alt_wta_weight: float = 0.0
    alt_prior_weight: float = 0.0
    alt_prior_floor: float = 1.0

    def __post_init__(self) -> None:
        if self.mse_mode not in ("prior", "posterior", "prior_where_shown"):
            raise ConfigError(f"mse_mode: must be 'prior', 'posterior' or 'prior_where_shown', got {self.mse_mode!r}")
        if self.mi_on not in ("posterior", "prior", "both"):
            raise ConfigError(f"mi_on: must be 'posterior', 'prior' or 'both', got {self.mi_on!r}")
        if self.offroad_weighting not in ("posterior", "prior", "uniform"):
            raise ConfigError(
                f"offroad_weighting: must be 'posterior', 'prior' or 'uniform', got {self.offroad_weighting!r}"
            )
        names = (
            "kl_weight",
            "free_bits",
            "mi_weight",
            "mse_weight",
            "wta_weight",
            "nll_weight",
            "prior_nll_weight",
            "offroad_weight",
            "alt_wta_weight",
            "alt_prior_weight",
        )
        for name in names:
            if getattr(self, name) < 0:
                raise ConfigError(f"{name}: must be ≥ 0, got {getattr(self, name)}")
        if not 0 < self.alt_prior_floor <= 1:
            raise ConfigError(f"alt_prior_floor: must be in (0, 1], got {self.alt_prior_floor}")
        if self.kl_anneal_steps < 0:
            raise ConfigError(f"kl_anneal_steps: must be ≥ 0, got {self.kl_anneal_steps}")
        if self.logit_bound_start is not None and not self.logit_bound_start > 0:
            raise ConfigError(f"logit_bound_start: must be > 0 or null, got {self.logit_bound_start}")
        if self.logit_bound_crossover_steps < 1:
            raise ConfigError(f"logit_bound_crossover_steps: must be ≥ 1, got {self.logit_bound_crossover_steps}")
        if not self.logit_bound_divisor > 0:
            raise ConfigError(f"logit_bound_divisor: must be > 0, got {self.logit_bound_divisor}")

    def kl_weight_at(self, step: int) -> float:
        """β at optimizer step ``step`` (0-based)."""
        if self.kl_anneal_steps == 0:
            return self.kl_weight
        return self.kl_weight * min(1.0, step / self.kl_anneal_steps)

    def logit_bound_at(self, step: int, final_bound: float) -> float:
        """The logit bound at optimizer step ``step`` (0-based), for a model whose ``logit_bound`` is final_bound.

        Without annealing (``logit_bound_start`` None) the final bound. With it Trajectron++'s sigmoid ramp:
        start + (final − start) · σ((step − crossover) / (crossover / divisor)): σ(−divisor) of the way (0.7 % for
        divisor 5) at step 0, half-way at the crossover, 99.3 % of the way at twice it. Inference always uses the
        final bound (the model's own ``logit_bound``).
        """
        if self.logit_bound_start is None:
            return final_bound
        width = self.logit_bound_crossover_steps / self.logit_bound_divisor
        ramp = 0.5 * (1.0 + math.tanh(0.5 * (step - self.logit_bound_crossover_steps) / width))  # σ, overflow-free
        return self.logit_bound_start + (final_bound - self.logit_bound_start) * ramp


def gaussian_log_prob(xy: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor, rho: torch.Tensor) -> torch.Tensor:
    """log N(xy; μ, Σ) of bivariate normals with per-axis σ and correlation ρ.

    Args:
        xy: (..., 2) points; mu (..., 2); sigma (..., 2) > 0; rho (...) in (−1, 1). Broadcastable.

    Returns:
        (...) log densities (per m²).
    """
    d = (xy - mu) / sigma
    dx, dy = d[..., 0], d[..., 1]
    one_m_r2 = 1.0 - rho * rho
    quad = (dx * dx + dy * dy - 2.0 * rho * dx * dy) / one_m_r2
    return -LOG_2PI - torch.log(sigma).sum(-1) - 0.5 * torch.log(one_m_r2) - 0.5 * quad


def mutual_information(log_d: torch.Tensor, d: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Trajectron++'s ``mutual_inf_mc`` of a batch of categoricals: H(E_b d) − E_b H(d), nats.

    Args:
        log_d: (B, K) log-probabilities.
        d: (B, K) the probabilities ``log_d.exp()`` when the caller has them (the loss passes its q, so that the
            gradient of the default loss is the same node for node, and training bit for bit, as before the
            option existed).

    Returns:
        (the mutual information between the batch index and z, the entropy H(E_b d) of the mean distribution).
    """
    d = log_d.exp() if d is None else d
    d_mean = d.mean(0)
    h_marginal = -(d_mean * torch.log(d_mean.clamp_min(1e-12))).sum()
    h_conditional = -(d * log_d).sum(-1).mean()
    return h_marginal - h_conditional, h_marginal


def tridentnet_loss(
    out: dict[str, torch.Tensor],
    waypoints_xy_m: torch.Tensor,
    cfg: LossConfig,
    kl_weight: float,
    offroad: torch.Tensor | None = None,
    route_hidden: torch.Tensor | None = None,
    alternatives: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The loss of one batch.

    Args:
        out: the model's forward output ("prior_logits", "posterior_logits" (B, K), "modes_xy" (B, K, H, 2),
            "modes_sigma" (B, K, H, 2), "modes_rho" (B, K, H)).
        waypoints_xy_m: ground truth (B, H, 2) ego metres.
        cfg: the weights.
        kl_weight: the current β (see :meth:`LossConfig.kl_weight_at`).
        offroad: (B, K) how far (m) each mode's footprint lies off the road
            (:func:`tridentnet.model.offroad.offroad_per_mode`), needed when ``cfg.offroad_weight`` > 0.
        route_hidden: (B,) bool, the samples whose route was hidden (route dropout); with
            ``cfg.mse_route_hidden`` False they are left out of the MSE, with ``cfg.mse_mode``
            "prior_where_shown" their MSE is on the posterior's mode (None: none hidden).
        alternatives: (xy (B, A, H, 2) ego metres, valid (B, A) bool), the alternative futures
            (:mod:`tridentnet.data.alternatives`; training batches carry them with ``data.alternatives``), scored
            when ``cfg.alt_wta_weight`` or ``cfg.alt_prior_weight`` > 0; None (validation): no such terms.

    Returns:
        (total loss, terms) with terms "loss", "nll", "kl", "mse", "mi" (of the distribution ``cfg.mi_on`` names),
        "wta", "kl_weight", "modes_used" (the perplexity exp(H(E_b q)) of the batch's mean posterior, 1 … K),
        "prior_modes_used" (the same of the prior), "prior_nll" where ``cfg.prior_nll_weight`` > 0 and "offroad"
        where ``cfg.offroad_weight`` > 0, "alt_wta" / "alt_prior" where their weights are > 0 and the batch has
        alternatives, all detached scalars.
    """
    y = waypoints_xy_m.unsqueeze(1)  # (B, 1, H, 2)
    ll = gaussian_log_prob(y, out["modes_xy"], out["modes_sigma"], out["modes_rho"])  # (B, K, H)
    if cfg.loglik_max is not None:
        ll = ll.clamp(max=cfg.loglik_max)
    ll_mode = ll.mean(-1)  # (B, K)
    log_q = torch.log_softmax(out["posterior_logits"], dim=-1)
    log_p = torch.log_softmax(out["prior_logits"], dim=-1)
    q = log_q.exp()
    nll = -(q * ll_mode).sum(-1).mean()
    kl = (q * (log_q - log_p)).sum(-1).mean()
    kl_term = kl.clamp(min=cfg.free_bits) if cfg.free_bits > 0 else kl
    mi_q, h_q = mutual_information(log_q, q)
    mi_p, h_p = mutual_information(log_p)
    mi = {"posterior": mi_q, "prior": mi_p, "both": mi_q + mi_p}[cfg.mi_on]
    if cfg.mse_mode == "prior_where_shown":
        best = out["prior_logits"].argmax(-1)
        if route_hidden is not None:
            best = torch.where(route_hidden.bool(), out["posterior_logits"].argmax(-1), best)
    else:
        best = (out["prior_logits"] if cfg.mse_mode == "prior" else out["posterior_logits"]).argmax(-1)
    best_xy = out["modes_xy"][torch.arange(len(best), device=best.device), best]  # (B, H, 2)
    sq_err = ((best_xy - waypoints_xy_m) ** 2).sum(-1).mean(-1)  # (B,)
    if not cfg.mse_route_hidden and route_hidden is not None:
        shown = (~route_hidden.bool()).to(sq_err.dtype)
        mse = (sq_err * shown).sum() / shown.sum().clamp(min=1.0)
    else:
        mse = sq_err.mean()
    wta = ((out["modes_xy"] - y) ** 2).sum(-1).mean(-1).min(-1).values.mean()
    total = cfg.nll_weight * nll + kl_weight * kl_term + cfg.mse_weight * mse - cfg.mi_weight * mi
    if cfg.wta_weight > 0:
        total = total + cfg.wta_weight * wta
    terms = {
        "loss": total.detach(),
        "nll": nll.detach(),
        "kl": kl.detach(),
        "mse": mse.detach(),
        "mi": mi.detach(),
        "wta": wta.detach(),
        "kl_weight": torch.tensor(float(kl_weight)),
        "modes_used": h_q.detach().exp(),
        "prior_modes_used": h_p.detach().exp(),
    }
    if cfg.prior_nll_weight > 0:
        prior_nll = -(torch.logsumexp(log_p + ll.sum(-1), dim=-1) / ll.shape[-1]).mean()
        total = total + cfg.prior_nll_weight * prior_nll
        terms["loss"] = total.detach()
        terms["prior_nll"] = prior_nll.detach()
    if cfg.offroad_weight > 0:
        if offroad is None:
            raise ValueError("loss.offroad_weight > 0 needs the off-road distances of the modes (model.offroad)")
        if cfg.offroad_weighting == "posterior":
            weights = q.detach()
        elif cfg.offroad_weighting == "prior":
            weights = log_p.detach().exp()
        else:
            weights = torch.full_like(offroad, 1.0 / offroad.shape[-1])
        offroad_term = (weights * offroad).sum(-1).mean()
        total = total + cfg.offroad_weight * offroad_term
        terms["loss"] = total.detach()
        terms["offroad"] = offroad_term.detach()
    if (cfg.alt_wta_weight > 0 or cfg.alt_prior_weight > 0) and alternatives is not None:
        alt_xy, alt_valid = alternatives
        valid = alt_valid.to(out["modes_xy"].dtype)  # (B, A)
        err = ((out["modes_xy"].unsqueeze(1) - alt_xy.unsqueeze(2)) ** 2).sum(-1).mean(-1)  # (B, A, K)
        nearest = err.min(-1)
        # Sums over the alternatives, means over the batch: each alternative weighs as much as a sample's own term.
        alt_wta = (nearest.values * valid).sum() / len(valid)
        hidden = route_hidden.to(valid.dtype).unsqueeze(1) if route_hidden is not None else torch.zeros_like(valid)
        below = (math.log(cfg.alt_prior_floor) - log_p.gather(1, nearest.indices)).clamp(min=0.0)
        alt_prior = (below * valid * hidden).sum() / len(valid)
        total = total + cfg.alt_wta_weight * alt_wta + cfg.alt_prior_weight * alt_prior
        terms["loss"] = total.detach()
        terms["alt_wta"] = alt_wta.detach()
        terms["alt_prior"] = alt_prior.detach()
    return total, terms
