"""The evaluation pipeline as Python functions: :func:`evaluate_run` (a run folder + a dataset) and
:func:`evaluate_model` (any model with ``predict`` + a dataset split). ``tridentnet evaluate`` and the demo call
these.

One pass over the split predicts with the model, decodes the posterior-best mode, computes the baselines and
scores road compliance while each batch's semantic crops are in memory (so memory stays at the trajectories);
the robustness passes repeat the model on an evenly spaced subset with perturbed inputs.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tridentnet.errors import TridentnetError
from tridentnet.evaluation import baselines as bl
from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.predict import (
    batch_indices,
    predict_numpy,
    recognition_probs_numpy,
    supports_posterior,
    time_inference_ms,
)
from tridentnet.evaluation.report import (
    metrics_document,
    model_label,
    report_markdown,
    write_markdown,
    write_metrics,
    write_predictions,
)
from tridentnet.evaluation.robustness import (
    DEFAULT_PERTURBATIONS,
    Perturbation,
    metric_deltas,
    perturb_batch,
    restore_predictions,
)
from tridentnet.progress import progress as progress_bar

DEFAULT_MANOEUVRE_NAMES: tuple[str, ...] = ("straight", "left", "right", "u_turn", "curve")


@dataclass
class EvaluationResult:
    """What an evaluation produced.

    Attributes:
        metrics: the metrics.json document.
        markdown: the report's tables (Table 1 layout first).
        model_name: e.g. "TridentNet-H10-S3".
        arrays: per-sample arrays, ego frame metres: "gt_xy_ego" (N,H,2), "pred_xy_ego" (N,H,2),
            "modes_xy_ego" (N,K,H,2), "modes_cov_ego" (N,K,H,2,2), "mode_probs" (N,K), "sample_ids" (N,),
            "manoeuvre" (N,), "best_mode" (N,), "posterior_xy_ego", "route_following_xy_ego",
            "constant_heading_xy_ego" (N,H,2).
        paths: files written, by kind ("metrics", "markdown", "predictions").
    """

    metrics: dict
    markdown: str
    model_name: str
    arrays: dict[str, np.ndarray]
    paths: dict[str, Path] = field(default_factory=dict)

    def prediction_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of predictions.npz."""
        keys = (
            "gt_xy_ego",
            "pred_xy_ego",
            "modes_xy_ego",
            "mode_probs",
            "sample_ids",
            "manoeuvre",
            "modes_cov_ego",
            "best_mode",
        )
        return {k: self.arrays[k] for k in keys}


#: How the posterior-best-mode baseline got its posterior, by source.
POSTERIOR_SOURCES = {
    "predict": "model q(z|m,y) via predict(use_posterior=True)",
    "recognition": "model recognition network q(z|m,y)",
    "bayes": "exact p(z|m,y) from the decoded mixture",
}


def _posterior_source(model, batch: dict) -> str:
    if supports_posterior(model):
        return "predict"
    return "recognition" if recognition_probs_numpy(model, batch) is not None else "bayes"


def _posterior_outputs(model, batch: dict, out: dict, source: str) -> dict:
    """Posterior-best-mode trajectory of a batch, with the posterior weights and the modes they weigh."""
    if source == "predict":
        post = predict_numpy(model, batch, use_posterior=True)
        return {
            "xy": post["best_xy"],
            "probs": post.get("mode_probs", out["mode_probs"]),
            "modes_xy": post.get("modes_xy", out["modes_xy"]),
            "modes_cov": post.get("modes_cov", out["modes_cov"]),
        }
    if source == "recognition":
        probs = recognition_probs_numpy(model, batch)
    else:
        gt = np.asarray(batch["waypoints"], dtype=np.float64)
        probs = mt.posterior_mode_probs(out["modes_xy"], out["modes_cov"], out["mode_probs"], gt)
    xy, _ = bl.select_modes(out["modes_xy"], probs)
    return {"xy": xy, "probs": probs, "modes_xy": out["modes_xy"], "modes_cov": out["modes_cov"]}


def _check_outputs(out: dict, n: int, horizon: int) -> None:
    for key in ("best_xy", "modes_xy", "modes_cov", "mode_probs"):
        if key not in out:
            raise TridentnetError(f"the model's predict() returned no {key!r}")
    if out["best_xy"].shape != (n, horizon, 2):
        raise TridentnetError(
            f"the model predicts {out['best_xy'].shape[1]} waypoints but the dataset has horizon "
            f"{horizon}: the run and the dataset do not match"
        )


def _pass(
    model,
    split,
    indices: np.ndarray,
    horizon: int,
    spacing_m: float,
    batch_size: int,
    perturbation: Perturbation | None,
    lane_offset_m: float,
    full: bool,
    desc: str,
    progress: bool,
) -> dict:
    """One pass over ``indices`` of ``split``; returns per-sample arrays (see EvaluationResult.arrays)."""
    source = None
    acc: dict[str, list] = {}

    def put(key, value):
        acc.setdefault(key, []).append(np.asarray(value))

    chunks = batch_indices(len(indices), batch_size)
    for chunk in progress_bar(chunks, desc=desc, unit="batch", disable=not progress, leave=False):
        batch = split.get(indices[chunk])
        model_batch = perturb_batch(batch, perturbation) if perturbation else batch
        out = predict_numpy(model, model_batch)
        _check_outputs(out, len(chunk), horizon)
        if perturbation:
            out = restore_predictions(out, perturbation)
        gt = np.asarray(batch["waypoints"], dtype=np.float64)
        sem = batch["semantic"]
        put("gt_xy_ego", gt)
        put("pred_xy_ego", out["best_xy"])
        put("modes_xy_ego", out["modes_xy"])
        put("modes_cov_ego", out["modes_cov"])
        put("mode_probs", out["mode_probs"])
        put("best_mode", np.argmax(out["mode_probs"], axis=1))
        put("sample_ids", batch["sample_id"])
        put("manoeuvre", batch["manoeuvre"])
        put("compliance_model", mt.per_sample_compliance(out["best_xy"], sem))
        if not full:
            continue
        put("compliance_gt", mt.per_sample_compliance(gt, sem))
        source = source or _posterior_source(model, batch)
        acc["posterior_source"] = [np.array([source])]
        post = _posterior_outputs(model, batch, out, source)
        put("posterior_xy_ego", post["xy"])
        put("posterior_probs", post["probs"])
        put("posterior_modes_xy", post["modes_xy"])
        put("posterior_modes_cov", post["modes_cov"])
        put("compliance_posterior", mt.per_sample_compliance(post["xy"], sem))
        route_xy, fell_back = bl.route_following(batch["route_points"], horizon, spacing_m, lane_offset_m)
        put("route_following_xy_ego", route_xy)
        put("route_fell_back", fell_back)
        put("compliance_route", mt.per_sample_compliance(route_xy, sem))
        const_xy = bl.constant_heading(len(chunk), horizon, spacing_m)
        put("constant_heading_xy_ego", const_xy)
        put("compliance_constant", mt.per_sample_compliance(const_xy, sem))
    return {k: np.concatenate(v) for k, v in acc.items()}


def predict_with_baselines(
    model,
    split,
    indices: np.ndarray,
    horizon: int,
    spacing_m: float,
    batch_size: int = 32,
    lane_offset_m: float = bl.DEFAULT_LANE_OFFSET_M,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Model outputs, posterior best mode and baselines on ``indices`` of ``split`` (the arrays of
    :class:`EvaluationResult`, plus per-sample compliance "compliance_<model|posterior|route|constant>")."""
    a = _pass(
        model,
        split,
        np.asarray(indices, dtype=np.int64),
        horizon,
        spacing_m,
        batch_size,
        None,
        lane_offset_m,
        True,
        "predict",
        progress,
    )
    a.pop("posterior_source", None)
    return a


def _scores(a: dict, xy_key: str, compliance_key: str, modes: tuple[str, str, str] | None) -> dict:
    modes_xy, modes_cov, mode_probs = (a[k] for k in modes) if modes else (None, None, None)
    ps = mt.per_sample_metrics(a["gt_xy_ego"], a[xy_key], modes_xy, modes_cov, mode_probs)
    ps["compliance"] = a[compliance_key]
    return ps


def evaluate_model(
    model,
    split,
    horizon: int,
    spacing_m: float,
    *,
    model_name: str | None = None,
    manoeuvre_names: Sequence[str] = DEFAULT_MANOEUVRE_NAMES,
    batch_size: int = 32,
    lane_offset_m: float = bl.DEFAULT_LANE_OFFSET_M,
    perturbations: Sequence[Perturbation] = DEFAULT_PERTURBATIONS,
    robustness_max_samples: int = 1000,
    timing_frames: int = 20,
    max_samples: int | None = None,
    progress: bool = True,
    title: str = "",
) -> EvaluationResult:
    """Score ``model`` and the baselines on a dataset split.

    Args:
        model: has ``predict(batch) -> dict`` (TridentNet.predict's contract), in eval mode.
        split: a ``SplitView`` (``len``, ``get(indices)``).
        horizon, spacing_m: H and S of the dataset.
        model_name: the table's row name; None → "TridentNet-H{H}-S{S}".
        manoeuvre_names: names by manoeuvre id.
        batch_size: samples per predict call.
        lane_offset_m: route following's right-hand offset from the OSM line.
        perturbations: robustness perturbations (empty: none).
        robustness_max_samples: robustness runs on at most this many samples, evenly spaced over the split.
        timing_frames: frames timed at batch 1 for ``inference_ms_per_frame`` (0: not timed).
        max_samples: evaluate at most this many samples, evenly spaced (None: all).
        progress: show tqdm bars on stderr.
        title: caption of the Markdown table.
    """
    n_all = len(split)
    if n_all == 0:
        raise TridentnetError(f"split {getattr(split, 'name', '')!r} has no samples to evaluate")
    indices = np.arange(n_all)
    if max_samples is not None and max_samples < n_all:
        indices = np.unique(np.linspace(0, n_all - 1, max_samples).astype(np.int64))
    name = model_name or model_label(horizon, spacing_m)
    if hasattr(model, "eval"):
        model.eval()

    a = _pass(model, split, indices, horizon, spacing_m, batch_size, None, lane_offset_m, True, "evaluate", progress)
    man = a["manoeuvre"]
    model_ps = _scores(a, "pred_xy_ego", "compliance_model", ("modes_xy_ego", "modes_cov_ego", "mode_probs"))
    predictors = {
        "route_following": _scores(a, "route_following_xy_ego", "compliance_route", None),
        "constant_heading": _scores(a, "constant_heading_xy_ego", "compliance_constant", None),
        "posterior_best_mode": _scores(
            a,
            "posterior_xy_ego",
            "compliance_posterior",
            ("posterior_modes_xy", "posterior_modes_cov", "posterior_probs"),
        ),
    }
    baselines = {}
    for bname, ps in predictors.items():
        entry = mt.aggregate(ps)
        entry["per_manoeuvre"] = mt.per_manoeuvre(ps, man, manoeuvre_names)
        baselines[bname] = entry
    baselines["route_following"]["n_without_route"] = int(a["route_fell_back"].sum())
    baselines["posterior_best_mode"]["posterior"] = POSTERIOR_SOURCES[str(a.pop("posterior_source")[0])]

    robustness = {}
    if perturbations:
        sub = np.linspace(0, len(indices) - 1, min(len(indices), robustness_max_samples)).astype(np.int64)
        sub = np.unique(sub)
        nominal_sub = {k: v[sub] for k, v in model_ps.items() if v is not None}
        nominal = mt.aggregate({**{k: None for k in mt.METRIC_KEYS}, **nominal_sub})
        for p in perturbations:
            r = _pass(
                model,
                split,
                indices[sub],
                horizon,
                spacing_m,
                batch_size,
                p,
                lane_offset_m,
                False,
                f"robustness {p.name}",
                progress,
            )
            pm = mt.aggregate(
                _scores(r, "pred_xy_ego", "compliance_model", ("modes_xy_ego", "modes_cov_ego", "mode_probs"))
            )
            robustness[p.name] = {
                "perturbation": p.describe(),
                "n_samples": pm["n_samples"],
                "metrics": pm,
                "nominal": nominal,
                "delta": metric_deltas(pm, nominal),
            }

    timing = time_inference_ms(model, split, timing_frames) if timing_frames > 0 else None
    doc = metrics_document(
        mt.aggregate(model_ps),
        mt.per_manoeuvre(model_ps, man, manoeuvre_names),
        baselines,
        None if timing is None else timing["median_ms"],
        robustness,
    )
    arrays = {k: v for k, v in a.items() if not k.startswith("compliance_")}
    arrays["manoeuvre"] = arrays["manoeuvre"].astype(np.uint8)
    arrays["sample_ids"] = arrays["sample_ids"].astype(np.int64)
    gt_compliance = float(np.mean(a["compliance_gt"]))
    return EvaluationResult(doc, report_markdown(doc, name, title, gt_compliance), name, arrays)


def load_run_model(run_dir: str | Path, device: str = "auto", reader=None):
    """``load_checkpoint(run_dir)`` on ``device`` in eval mode, refused (one line naming each difference) when a
    ``reader``'s dataset differs in horizon, spacing or inputs: (model, cfg, meta)."""
    from tridentnet.evaluation.predict import resolve_device
    from tridentnet.train.checkpoint import check_compatible, load_checkpoint

    model, cfg, meta = load_checkpoint(run_dir, device=resolve_device(device))
    if reader is not None:
        from tridentnet.train.torch_data import dataset_spec

        check_compatible(meta, dataset_spec(reader), where=str(reader.root))
    model.eval()
    return model, cfg, meta


def evaluate_run(
    run_dir: str | Path,
    data_dir: str | Path,
    split: str = "test",
    out_path: str | Path | None = None,
    predictions_path: str | Path | None = None,
    markdown_path: str | Path | None = None,
    device: str = "auto",
    **kwargs,
) -> EvaluationResult:
    """Load a run's checkpoint and a dataset, evaluate (see :func:`evaluate_model` for ``kwargs``) and write.

    Args:
        run_dir: training run folder (or checkpoint file) accepted by ``load_checkpoint``.
        data_dir: dataset folder.
        split: "test" (default) or "train".
        out_path: metrics.json to write (None: not written).
        predictions_path: predictions.npz to write (None: not written).
        markdown_path: the tables as Markdown; None → beside ``out_path`` with suffix ``.md`` (if given).
        device: "auto", "cpu", "cuda", ...
    """
    from tridentnet.data.store import DatasetReader
    from tridentnet.evaluation.robustness import check_image_resolutions

    reader = DatasetReader(data_dir)
    check_image_resolutions(reader.manifest, str(data_dir))
    view = reader.split(split)
    model, cfg, _meta = load_run_model(run_dir, device, reader)
    selected_on_test = getattr(getattr(cfg, "data", None), "val_split", "holdout") == "test"
    if selected_on_test and split == "test":
        print(
            f"evaluate: warning: {run_dir} chose its best checkpoint on the test split (data.val_split=test); "
            "these test figures are optimistic",
            file=sys.stderr,
        )
    kwargs.setdefault("manoeuvre_names", reader.manoeuvre_names)
    kwargs.setdefault(
        "title", f"{Path(data_dir).name}, {split} split ({len(view)} samples), H{reader.horizon}-S{reader.spacing_m:g}"
    )
    result = evaluate_model(model, view, reader.horizon, reader.spacing_m, **kwargs)
    result.metrics["model_selected_on_split"] = "test" if selected_on_test else "holdout of train"
    if out_path is not None:
        out_path = Path(out_path)
        write_metrics(out_path, result.metrics)
        result.paths["metrics"] = out_path
        markdown_path = markdown_path or out_path.with_suffix(".md")
    if markdown_path is not None:
        write_markdown(markdown_path, result.markdown)
        result.paths["markdown"] = Path(markdown_path)
    if predictions_path is not None:
        write_predictions(predictions_path, result.prediction_arrays())
        result.paths["predictions"] = Path(predictions_path)
    return result
