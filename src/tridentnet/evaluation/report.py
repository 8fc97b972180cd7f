"""What ``evaluate`` writes: ``metrics.json``, the Markdown tables (paper Table 1 layout) and predictions.npz.

metrics.json (floats in metres unless named otherwise; None/null where a metric is undefined)::

    {"ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m", "nll", "compliance",
     "n_samples",
     "per_manoeuvre": {"straight": {<the same metric keys>, "n_samples"}, "left": ..., ...},
     "baselines": {"route_following": {<metric keys>, "n_samples", "per_manoeuvre"}, "constant_heading": ...,
                   "posterior_best_mode": ...},
     "inference_ms_per_frame": float (median, batch 1, all K modes),
     "robustness": {"<perturbation>": {"perturbation": {...}, "n_samples", "metrics": {...},
                                       "nominal": {...}, "delta": {...}}}}

predictions.npz (names of :mod:`tridentnet.batch`): ``gt_xy_m`` (N,H,2), ``best_xy_m`` (N,H,2), ``modes_xy_m``
(N,K,H,2), ``mode_probs`` (N,K), ``sample_id`` (N,) int64 — ego frame, metres — plus ``manoeuvre`` (N,) uint8,
``modes_cov_m2`` (N,K,H,2,2) and ``best_mode`` (N,) so that every metric but compliance can be recomputed from
the file alone.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tridentnet.errors import InputFileError, require_file
from tridentnet.evaluation.metrics import METRIC_KEYS
from tridentnet.io import atomic_write_bytes, atomic_write_json, atomic_write_text

#: Required arrays of predictions.npz and their number of dimensions.
PREDICTION_ARRAYS: dict[str, int] = {
    "gt_xy_m": 3,
    "best_xy_m": 3,
    "modes_xy_m": 4,
    "mode_probs": 2,
    "sample_id": 1,
}

#: Human names of the baselines in the tables.
BASELINE_LABELS: dict[str, str] = {
    "route_following": "Route following (OSM, right lane)",
    "constant_heading": "Constant heading",
    "posterior_best_mode": "TridentNet, posterior best mode (upper bound)",
}


def model_label(horizon: int, spacing_m: float) -> str:
    """The paper's model name, e.g. ``TridentNet-H10-S3``."""
    s = f"{spacing_m:g}"
    return f"TridentNet-H{horizon}-S{s}"


def metrics_document(
    model_metrics: Mapping,
    per_manoeuvre: Mapping[str, Mapping],
    baselines: Mapping[str, Mapping],
    inference_ms_per_frame: float | None,
    robustness: Mapping[str, Mapping],
) -> dict:
    """The metrics.json document with exactly the issue's keys (see the module doc)."""
    doc: dict = {key: model_metrics.get(key) for key in METRIC_KEYS}
    doc["n_samples"] = int(model_metrics["n_samples"])
    doc["per_manoeuvre"] = {name: dict(m) for name, m in per_manoeuvre.items()}
    doc["baselines"] = {name: dict(m) for name, m in baselines.items()}
    doc["inference_ms_per_frame"] = None if inference_ms_per_frame is None else float(inference_ms_per_frame)
    doc["robustness"] = {name: dict(r) for name, r in robustness.items()}
    return doc


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def table1_markdown(rows: Sequence[tuple[str, Mapping]], title: str = "") -> str:
    """The paper's Table 1 (Model | ADE_FULL | ADE_HALF | FDE | MDE, metres), then the other metrics.

    Args:
        rows: (name, metrics) per model or baseline, in display order.
        title: a caption line above the tables (e.g. the dataset and split).
    """
    lines = []
    if title:
        lines += [f"**{title}**", ""]
    lines += ["| Model | ADE_FULL (m) | ADE_HALF (m) | FDE (m) | MDE (m) |", "|---|---:|---:|---:|---:|"]
    for name, m in rows:
        lines.append(
            f"| {name} | {_fmt(m.get('ade_full_m'))} | {_fmt(m.get('ade_half_m'))} | "
            f"{_fmt(m.get('fde_m'))} | {_fmt(m.get('mde_m'))} |"
        )
    lines += [
        "",
        "| Model | minADE_K (m) | minFDE_K (m) | NLL (nats/waypoint) | road compliance | samples |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, m in rows:
        comp = m.get("compliance")
        lines.append(
            f"| {name} | {_fmt(m.get('min_ade_k_m'))} | {_fmt(m.get('min_fde_k_m'))} | "
            f"{_fmt(m.get('nll'))} | {'—' if comp is None else f'{100 * comp:.1f} %'} | "
            f"{m.get('n_samples', '—')} |"
        )
    return "\n".join(lines) + "\n"


def per_manoeuvre_markdown(name: str, per_manoeuvre: Mapping[str, Mapping]) -> str:
    """ADE_FULL, ADE_HALF, FDE, MDE, compliance and the sample count of one predictor by manoeuvre."""
    lines = [
        f"**{name} by manoeuvre**",
        "",
        "| Manoeuvre | samples | ADE_FULL (m) | ADE_HALF (m) | FDE (m) | MDE (m) | compliance |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for man, m in per_manoeuvre.items():
        comp = m.get("compliance")
        lines.append(
            f"| {man} | {m.get('n_samples', 0)} | {_fmt(m.get('ade_full_m'))} | {_fmt(m.get('ade_half_m'))}"
            f" | {_fmt(m.get('fde_m'))} | {_fmt(m.get('mde_m'))} | "
            f"{'—' if comp is None else f'{100 * comp:.1f} %'} |"
        )
    return "\n".join(lines) + "\n"


def robustness_markdown(robustness: Mapping[str, Mapping]) -> str:
    """Change of each Table 1 metric (and compliance) under each perturbation."""
    lines = [
        "| Perturbation | samples | ΔADE_FULL (m) | ΔADE_HALF (m) | ΔFDE (m) | ΔMDE (m) | Δcompliance |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in robustness.items():
        d = r["delta"]
        comp = d.get("compliance")
        lines.append(
            f"| {name} | {r.get('n_samples', '—')} | {_fmt(d.get('ade_full_m'))} | "
            f"{_fmt(d.get('ade_half_m'))} | {_fmt(d.get('fde_m'))} | {_fmt(d.get('mde_m'))} | "
            f"{'—' if comp is None else f'{100 * comp:+.1f} pp'} |"
        )
    return "\n".join(lines) + "\n"


def multimodality_markdown(mm: Mapping[str, float]) -> str:
    """The mixture's modes (``metrics.json["multimodality"]``, :mod:`tridentnet.evaluation.multimodality`):
    minADE/minFDE, miss rate and brier-minFDE for each K, then diversity and distinct endpoints."""
    ks = sorted(int(k[len("min_ade_at_") : -2]) for k in mm if k.startswith("min_ade_at_"))
    lines = [
        "| K (most likely modes) | minADE_K (m) | minFDE_K (m) | miss rate @ 2 m | brier-minFDE (m) |",
        "|---:|---:|---:|---:|---:|",
    ]
    for k in ks:
        lines.append(
            f"| {k} | {_fmt(mm[f'min_ade_at_{k}_m'])} | {_fmt(mm[f'min_fde_at_{k}_m'])} | "
            f"{100 * mm[f'miss_rate_at_{k}']:.1f} % | {_fmt(mm[f'brier_min_fde_at_{k}_m'])} |"
        )
    lines.append(
        f"\nModes with p ≥ 0.05: mean pairwise end-point distance {_fmt(mm['mode_diversity_m'])} m; "
        f"{mm['distinct_endpoints']:.2f} distinct end points after 2.5 m NMS (mean per sample)."
    )
    if mm.get("n_junction_samples"):
        lines.append("\n" + exits_markdown(mm))
    return "\n".join(lines) + "\n"


def exits_markdown(mm: Mapping) -> str:
    """Junction exits (``tridentnet evaluate --world``; :mod:`tridentnet.evaluation.exits`): coverage, routed
    exit rate and entropy with the route shown and hidden, calibration against the world's split rates."""
    shown, hidden = mm["exits_route_shown"], mm["exits_route_hidden"]
    lines = [
        f"Junction exits ({mm['n_junction_samples']} samples approaching a junction with ≥ 2 legal exits):",
        "",
        "| route | exit coverage (p ≥ 0.05) | most likely mode takes the driven exit | exit entropy (nats) "
        "| p of modes taking no exit |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, m in (("shown", shown), ("hidden", hidden)):
        no_exit = f"{m['no_exit_share']:.3f}" if "no_exit_share" in m else "–"
        lines.append(
            f"| {name} | {m['exit_coverage']:.3f} | {m['routed_exit_rate']:.3f} | {m['exit_entropy_nats']:.3f} "
            f"| {no_exit} |"
        )
    rh = mm.get("route_hidden") or {}
    if "mode_compliance" in rh:
        lines.append(
            f"\nRoute hidden, modes with p ≥ 0.05: {100 * rh['mode_compliance']:.1f} % of their waypoints on drivable "
            f"classes, {100 * rh['modes_fully_compliant']:.1f} % of them entirely"
            + (
                f" (the ground truth of these samples: {100 * rh['ground_truth_fully_compliant']:.1f} % entirely)."
                if "ground_truth_fully_compliant" in rh
                else "."
            )
        )
    if mm.get("exit_calibration_error") is not None:
        lines.append(
            f"\nExit calibration (route hidden) against the world's true split rates: mean |p − rate| "
            f"{mm['exit_calibration_error']:.3f} over {mm['n_calibration_samples']} samples; ECE {mm['exit_ece']:.3f}."
        )
    return "\n".join(lines)


def report_markdown(doc: Mapping, model_name: str, title: str = "", gt_compliance: float | None = None) -> str:
    """All tables of an evaluation: Table 1 (+ other metrics), per manoeuvre, robustness, latency; with
    ``gt_compliance`` (share of ground-truth waypoints on drivable classes) a line giving the map's noise floor."""
    rows = [(model_name, doc)] + [(BASELINE_LABELS.get(k, k), v) for k, v in doc["baselines"].items()]
    parts = [table1_markdown(rows, title), per_manoeuvre_markdown(model_name, doc["per_manoeuvre"])]
    if doc.get("multimodality"):
        parts.append(multimodality_markdown(doc["multimodality"]))
    if doc.get("robustness"):
        parts.append(robustness_markdown(doc["robustness"]))
    if gt_compliance is not None:
        parts.append(
            f"Ground truth on drivable classes: {100 * gt_compliance:.1f} % of its waypoints (the semantic "
            "map's own ceiling for road compliance).\n"
        )
    if doc.get("inference_ms_per_frame") is not None:
        parts.append(f"Inference: {doc['inference_ms_per_frame']:.2f} ms per frame (median, batch 1, all modes).\n")
    return "\n".join(parts)


def write_metrics(path: str | Path, doc: Mapping) -> None:
    atomic_write_json(path, doc)


def write_markdown(path: str | Path, text: str) -> None:
    """Write the report's Markdown atomically."""
    atomic_write_text(path, text)


def write_predictions(path: str | Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write predictions.npz atomically; the arrays of :data:`PREDICTION_ARRAYS` are required."""
    missing = [k for k in PREDICTION_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"predictions lack {missing}")
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def load_predictions(path: str | Path) -> dict[str, np.ndarray]:
    """Read and check a predictions.npz (shapes consistent); InputFileError with the problem otherwise."""
    p = require_file(path, "predictions file")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (ValueError, OSError) as exc:
        raise InputFileError(p, f"not a readable .npz ({exc})") from exc
    for key, ndim in PREDICTION_ARRAYS.items():
        if key not in arrays:
            raise InputFileError(p, f"lacks array {key!r}")
        if arrays[key].ndim != ndim:
            raise InputFileError(p, f"{key} has shape {arrays[key].shape}, expected {ndim} dimensions")
    n, h = arrays["gt_xy_m"].shape[:2]
    k = arrays["mode_probs"].shape[1]
    expect = {"best_xy_m": (n, h, 2), "modes_xy_m": (n, k, h, 2), "mode_probs": (n, k), "sample_id": (n,)}
    for key, shape in expect.items():
        if arrays[key].shape != shape:
            raise InputFileError(p, f"{key} has shape {arrays[key].shape}, expected {shape}")
    return arrays
