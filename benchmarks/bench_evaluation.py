"""Evaluation throughput: metrics over a test split, the route-following baseline, the robustness re-warp and
the Figure 6 scene panel. Synthetic inputs of the dataset's shapes (H10-S3, K = 12, 400 × 400 crops); the model
itself is timed by the model's benchmark and by ``evaluate`` (``inference_ms_per_frame``)."""

from __future__ import annotations

import numpy as np

from _common import summary_ms, time_calls, write_result
from tridentnet.evaluation import baselines as bl
from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.robustness import DEFAULT_PERTURBATIONS, perturb_batch
from tridentnet.input_spec import InputSpec
from tridentnet.viz.figures import scene_panel

N, K, H, S = 3000, 12, 10, 3.0
SPEC = InputSpec()


def main() -> None:
    rng = np.random.default_rng(0)
    gt = np.zeros((N, H, 2))
    gt[..., 0] = S * np.arange(1, H + 1)
    modes = gt[:, None] + rng.normal(scale=1.0, size=(N, K, H, 2))
    cov = np.broadcast_to(np.diag([0.5, 0.3]), (N, K, H, 2, 2)).copy()
    probs = rng.dirichlet(np.ones(K), size=N)
    sem = rng.integers(0, 6, size=(64, 400, 400), dtype=np.uint8)
    best = modes[:, 0]

    t_metrics = time_calls(lambda: mt.per_sample_metrics(gt, best, modes, cov, probs), n=5, warmup=1)
    t_compliance = time_calls(lambda: mt.per_sample_compliance(best[:64], sem, SPEC.semantic_resolution_m_per_px), n=20)

    # L-shaped routes (50 m ahead, a left turn 10 m ahead), 2 m apart, like route_points_ego's output
    rp = np.zeros((256, 50, 6), dtype=np.float32)
    s = np.arange(25) * 2.0
    nxt = np.where(s[:, None] <= 10.0, np.column_stack([s, 0 * s]), np.column_stack([10 + 0 * s, s - 10.0]))
    rp[:, 25:, :2] = nxt
    rp[:, 25:, 2] = 1.0
    rp[:, :25, 0] = np.arange(-50.0, 0.0, 2.0)
    rp[:, :25, 2] = 1.0
    t_route = time_calls(lambda: bl.route_following(rp, H, S), n=5, warmup=1) / len(rp)

    batch = {"semantic": sem, "plan": sem[:, :200, :200].copy(), "route_points": rp[:64]}
    t_warp = {
        p.name: time_calls(lambda p=p: perturb_batch(batch, p, SPEC), n=5, warmup=1) / len(sem)
        for p in DEFAULT_PERTURBATIONS
    }
    t_panel = time_calls(lambda: scene_panel(sem[0], gt[0], best[0], modes[0], probs[0], SPEC), n=30)

    write_result(
        "evaluation",
        {
            "metrics_all_3000_samples": summary_ms(t_metrics),
            "compliance_per_sample_ms": float(np.median(t_compliance) / 64),
            "route_following_per_sample_ms": float(np.median(t_route)),
            "robustness_perturb_per_sample_ms": {k: float(np.median(v)) for k, v in t_warp.items()},
            "scene_panel_12_modes": summary_ms(t_panel),
            "note": "2-core machine shared with other work; figures are noisy",
        },
    )


if __name__ == "__main__":
    main()
