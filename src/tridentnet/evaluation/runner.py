"""The evaluation pipeline as Python functions: :func:`evaluate_run` (a run folder + a dataset) and
:func:`evaluate_model` (any model with ``predict`` + a dataset split). ``tridentnet evaluate`` and the demo call
these.

One pass over the split runs the model once per batch (the prior's and the posterior's mode probabilities come
from the same decode), picks the posterior-best mode, computes the baselines and scores road compliance while each
batch's semantic crops are in memory (so memory stays at the trajectories); the robustness passes repeat the
model on an evenly spaced subset with perturbed inputs. Settings: :class:`~tridentnet.evaluation.config.EvalConfig`;
image geometry: the dataset's :class:`~tridentnet.input_spec.InputSpec` (any size and resolution).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tridentnet.batch import BEST_XY_M, MODE_PROBS, MODES_COV_M2, MODES_XY_M, POSTERIOR_PROBS, SampleBatch
from tridentnet.data.manoeuvre import MANOEUVRE_NAMES
from tridentnet.errors import TridentnetError
from tridentnet.evaluation import baselines as bl
from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.config import EvalConfig
from tridentnet.evaluation.multimodality import multimodality_metrics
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
    Perturbation,
    metric_deltas,
    perturb_batch,
    restore_predictions,
)
from tridentnet.input_spec import InputSpec
from tridentnet.progress import progress as progress_bar

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from tridentnet.data.store import DatasetReader, SplitView
    from tridentnet.model.checkpoint import LoadedModel

#: Keys of predictions.npz (a subset of :attr:`EvaluationResult.arrays`).
PREDICTION_FILE_KEYS: tuple[str, ...] = (
    "gt_xy_m",
    "best_xy_m",
    "modes_xy_m",
    "modes_cov_m2",
    "mode_probs",
    "best_mode",
    "sample_id",
    "manoeuvre",
)


@dataclass
class EvaluationResult:
    """What an evaluation produced.

    Attributes:
        metrics: the metrics.json document.
        markdown: the report's tables (Table 1 layout first).
        model_name: e.g. "TridentNet-H10-S3".
        arrays: per-sample arrays, ego frame metres (names as in :mod:`tridentnet.batch`): "gt_xy_m" (N,H,2),
            "best_xy_m" (N,H,2), "modes_xy_m" (N,K,H,2), "modes_cov_m2" (N,K,H,2,2), "mode_probs" (N,K),
            "best_mode" (N,), "sample_id" (N,) int64, "manoeuvre" (N,) uint8, "posterior_probs" (N,K),
            "posterior_xy_m", "route_following_xy_m", "constant_heading_xy_m" (N,H,2), "route_fell_back" (N,).
        paths: files written, by kind ("metrics", "markdown", "predictions", "mode_fans", "exit_calibration").
    """

    metrics: dict
    markdown: str
    model_name: str
    arrays: dict[str, np.ndarray]
    paths: dict[str, Path] = field(default_factory=dict)
    #: what the exit figures draw (:func:`tridentnet.evaluation.exit_eval.evaluate_exits`); empty without a world.
    exit_figure: dict = field(default_factory=dict)

    def prediction_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of predictions.npz (:data:`PREDICTION_FILE_KEYS`)."""
        return {k: self.arrays[k] for k in PREDICTION_FILE_KEYS}


#: How the posterior-best-mode baseline got its posterior, by source.
POSTERIOR_SOURCES = {
    "predict": "model q(z|m,y) via predict(with_posterior=True), same pass as the prior",
    "recognition": "model recognition network q(z|m,y)",
    "bayes": "exact p(z|m,y) from the decoded mixture",
}


def _posterior_source(model: object, batch: SampleBatch) -> str:
    if supports_posterior(model):
        return "predict"
    return "recognition" if recognition_probs_numpy(model, batch) is not None else "bayes"


def _posterior_probs(model: object, batch: SampleBatch, out: dict[str, np.ndarray], source: str) -> np.ndarray:
    """(B, K) posterior mode weights of a batch whose prediction is ``out``."""
    if source == "predict":
        return out[POSTERIOR_PROBS]
    if source == "recognition":
        return recognition_probs_numpy(model, batch)
    gt = np.asarray(batch["waypoints"], dtype=np.float64)
    return mt.posterior_mode_probs(out[MODES_XY_M], out[MODES_COV_M2], out[MODE_PROBS], gt)


def _check_outputs(out: dict[str, np.ndarray], n: int, horizon: int) -> None:
    for key in (BEST_XY_M, MODES_XY_M, MODES_COV_M2, MODE_PROBS):
        if key not in out:
            raise TridentnetError(f"the model's predict() returned no {key!r}")
    if out[BEST_XY_M].shape != (n, horizon, 2):
        raise TridentnetError(
            f"the model predicts {out[BEST_XY_M].shape[1]} waypoints but the dataset has horizon "
            f"{horizon}: the run and the dataset do not match"
        )


def _pass(
    model: object,
    split: SplitView,
    indices: np.ndarray,
    horizon: int,
    spacing_m: float,
    input_spec: InputSpec,
    batch_size: int,
    perturbation: Perturbation | None,
    lane_offset_m: float,
    full: bool,
    desc: str,
    progress: bool,
) -> dict[str, np.ndarray]:
    """One pass over ``indices`` of ``split``; returns per-sample arrays (see EvaluationResult.arrays).

    ``full``: also the posterior best mode, the baselines and the ground truth's compliance (the nominal pass);
    otherwise the model alone (a robustness pass).
    """
    source = None
    acc: dict[str, list] = {}
    res, ego_uv = input_spec.semantic_resolution_m_per_px, input_spec.semantic_ego_pixel_uv

    def put(key: str, value: np.ndarray) -> None:
        acc.setdefault(key, []).append(np.asarray(value))

    def compliance(xy: np.ndarray, sem: np.ndarray) -> np.ndarray:
        return mt.per_sample_compliance(xy, sem, res, ego_uv)

    chunks = batch_indices(len(indices), batch_size)
    for chunk in progress_bar(chunks, desc=desc, unit="batch", disable=not progress, leave=False):
        batch = split.get(indices[chunk])
        model_batch = perturb_batch(batch, perturbation, input_spec) if perturbation else batch
        if full and source is None:
            source = _posterior_source(model, batch)
        out = predict_numpy(model, model_batch, with_posterior=full and source == "predict")
        _check_outputs(out, len(chunk), horizon)
        if perturbation:
            out = restore_predictions(out, perturbation)
        gt = np.asarray(batch["waypoints"], dtype=np.float64)
        sem = batch["semantic"]
        put("gt_xy_m", gt)
        put("best_xy_m", out[BEST_XY_M])
        put("modes_xy_m", out[MODES_XY_M])
        put("modes_cov_m2", out[MODES_COV_M2])
        put("mode_probs", out[MODE_PROBS])
        put("best_mode", np.argmax(out[MODE_PROBS], axis=1))
        put("sample_id", batch["sample_id"])
        put("manoeuvre", batch["manoeuvre"])
        put("compliance_model", compliance(out[BEST_XY_M], sem))
        if not full:
            continue
        put("compliance_gt", compliance(gt, sem))
        acc["posterior_source"] = [np.array([source])]
        post_probs = _posterior_probs(model, batch, out, source)
        post_xy, _ = bl.select_modes(out[MODES_XY_M], post_probs)
        put("posterior_xy_m", post_xy)
        put("posterior_probs", post_probs)
        put("compliance_posterior", compliance(post_xy, sem))
        route_xy, fell_back = bl.route_following(batch["route_points"], horizon, spacing_m, lane_offset_m)
        put("route_following_xy_m", route_xy)
        put("route_fell_back", fell_back)
        put("compliance_route", compliance(route_xy, sem))
        const_xy = bl.constant_heading(len(chunk), horizon, spacing_m)
        put("constant_heading_xy_m", const_xy)
        put("compliance_constant", compliance(const_xy, sem))
    return {k: np.concatenate(v) for k, v in acc.items()}


def predict_with_baselines(
    model: object,
    split: SplitView,
    indices: np.ndarray,
    horizon: int,
    spacing_m: float,
    input_spec: InputSpec,
    batch_size: int = 32,
    lane_offset_m: float = bl.DEFAULT_LANE_OFFSET_M,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Model outputs, posterior best mode and baselines on ``indices`` of ``split`` (the arrays of
    :class:`EvaluationResult`, plus per-sample compliance "compliance_<model|posterior|route|constant|gt>")."""
    a = _pass(
        model,
        split,
        np.asarray(indices, dtype=np.int64),
        horizon,
        spacing_m,
        input_spec,
        batch_size,
        None,
        lane_offset_m,
        True,
        "predict",
        progress,
    )
    a.pop("posterior_source", None)
    return a


def _scores(
    a: dict[str, np.ndarray], xy_key: str, compliance_key: str, modes: tuple[str, str, str] | None
) -> dict[str, np.ndarray | None]:
    modes_xy, modes_cov, mode_probs = (a[k] for k in modes) if modes else (None, None, None)
    ps = mt.per_sample_metrics(a["gt_xy_m"], a[xy_key], modes_xy, modes_cov, mode_probs)
    ps["compliance"] = a[compliance_key]
    return ps


_MODEL_MIXTURE = ("modes_xy_m", "modes_cov_m2", "mode_probs")


def evaluate_model(
    model: object,
    split: SplitView,
    horizon: int,
    spacing_m: float,
    input_spec: InputSpec,
    cfg: EvalConfig | None = None,
    manoeuvre_names: Sequence[str] = MANOEUVRE_NAMES,
    world_dir: str | Path | None = None,
    dataset_world_id: str | None = None,
) -> EvaluationResult:
    """Score ``model`` and the baselines on a dataset split.

    Args:
        model: has ``predict(batch) -> Prediction`` (TridentNet.predict's contract), in eval mode.
        split: a ``SplitView`` (``len``, ``get(indices)``).
        horizon: H of the dataset.
        spacing_m: S of the dataset, metres.
        input_spec: the dataset's input spec (crop and plan geometry for compliance and robustness warps).
        cfg: the settings (None: :class:`EvalConfig` defaults); ``cfg.split`` and ``cfg.device`` are not used here.
        manoeuvre_names: names by manoeuvre id.
        world_dir: the dataset's world: adds the junction-exit metrics (route shown and hidden;
            :mod:`tridentnet.evaluation.exit_eval`) to ``multimodality`` (None: not computed).
        dataset_world_id: the dataset's world id, checked against ``world_dir``'s.
    """
    cfg = cfg or EvalConfig()
    n_all = len(split)
    if n_all == 0:
        raise TridentnetError(f"split {getattr(split, 'name', '')!r} has no samples to evaluate")
    indices = np.arange(n_all)
    if cfg.max_samples is not None and cfg.max_samples < n_all:
        indices = np.unique(np.linspace(0, n_all - 1, cfg.max_samples).astype(np.int64))
    name = cfg.model_name or model_label(horizon, spacing_m)
    if hasattr(model, "eval"):
        model.eval()

    def run(idx: np.ndarray, perturbation: Perturbation | None, full: bool, desc: str) -> dict[str, np.ndarray]:
        return _pass(
            model,
            split,
            idx,
            horizon,
            spacing_m,
            input_spec,
            cfg.batch_size,
            perturbation,
            cfg.lane_offset_m,
            full,
            desc,
            cfg.progress,
        )

    a = run(indices, None, True, "evaluate")
    man = a["manoeuvre"]
    model_ps = _scores(a, "best_xy_m", "compliance_model", _MODEL_MIXTURE)
    predictors = {
        "route_following": _scores(a, "route_following_xy_m", "compliance_route", None),
        "constant_heading": _scores(a, "constant_heading_xy_m", "compliance_constant", None),
        "posterior_best_mode": _scores(
            a, "posterior_xy_m", "compliance_posterior", ("modes_xy_m", "modes_cov_m2", "posterior_probs")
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
    perturbations = cfg.active_perturbations
    if perturbations:
        sub = np.linspace(0, len(indices) - 1, min(len(indices), cfg.robustness_samples)).astype(np.int64)
        sub = np.unique(sub)
        nominal_sub = {k: v[sub] for k, v in model_ps.items() if v is not None}
        nominal = mt.aggregate({**{k: None for k in mt.METRIC_KEYS}, **nominal_sub})
        for p in perturbations:
            r = run(indices[sub], p, False, f"robustness {p.name}")
            pm = mt.aggregate(_scores(r, "best_xy_m", "compliance_model", _MODEL_MIXTURE))
            robustness[p.name] = {
                "perturbation": p.describe(),
                "n_samples": pm["n_samples"],
                "metrics": pm,
                "nominal": nominal,
                "delta": metric_deltas(pm, nominal),
            }

    timing = time_inference_ms(model, split, cfg.timing_frames) if cfg.timing_frames > 0 else None
    doc = metrics_document(
        mt.aggregate(model_ps),
        mt.per_manoeuvre(model_ps, man, manoeuvre_names),
        baselines,
        None if timing is None else timing["median_ms"],
        robustness,
    )
    doc["multimodality"] = multimodality_metrics(a["gt_xy_m"], a["modes_xy_m"], a["mode_probs"])
    exit_figure: dict = {}
    if world_dir is not None:
        from tridentnet.evaluation.exit_eval import evaluate_exits

        exit_doc, exit_figure = evaluate_exits(
            model,
            split,
            indices,
            a,
            world_dir,
            dataset_world_id,
            cfg.batch_size,
            cfg.progress,
            cfg.lane_offset_m,
            input_spec,
        )
        doc["multimodality"].update(exit_doc)
    arrays = {k: v for k, v in a.items() if not k.startswith("compliance_")}
    arrays["manoeuvre"] = arrays["manoeuvre"].astype(np.uint8)
    arrays["sample_id"] = arrays["sample_id"].astype(np.int64)
    gt_compliance = float(np.mean(a["compliance_gt"]))
    result = EvaluationResult(doc, report_markdown(doc, name, cfg.title, gt_compliance), name, arrays)
    result.exit_figure = exit_figure
    return result


def load_run_model(run_dir: str | Path, device: str = "auto", reader: DatasetReader | None = None) -> LoadedModel:
    """A run's model (``model.checkpoint.load_model``) on ``device`` in eval mode, refused (one line naming each
    difference) when a ``reader``'s dataset differs in horizon, spacing or the inputs the model reads."""
    from tridentnet.evaluation.predict import resolve_device
    from tridentnet.model.checkpoint import check_compatible, load_model

    loaded = load_model(run_dir, device=resolve_device(device))
    if reader is not None:
        check_compatible(loaded.meta, reader.horizon, reader.spacing_m, reader.input_spec, where=str(reader.root))
    return loaded


def evaluate_run(
    run_dir: str | Path,
    data_dir: str | Path,
    cfg: EvalConfig | None = None,
    out_path: str | Path | None = None,
    predictions_path: str | Path | None = None,
    markdown_path: str | Path | None = None,
    world_dir: str | Path | None = None,
) -> EvaluationResult:
    """Load a run's checkpoint and a dataset, evaluate (:func:`evaluate_model`) and write.

    Args:
        run_dir: training run folder (or checkpoint file) accepted by ``load_model``.
        data_dir: dataset folder.
        cfg: the settings (split, device, ...; None: defaults).
        out_path: metrics.json to write (None: not written).
        predictions_path: predictions.npz to write (None: not written).
        markdown_path: the tables as Markdown; None → beside ``out_path`` with suffix ``.md`` (if given).
        world_dir: the dataset's world, for the junction-exit metrics; with ``out_path`` the figures
            ``<stem>_mode_fans.png`` and ``<stem>_exit_calibration.png`` are written beside it.
    """
    from dataclasses import replace

    from tridentnet.data.store import DatasetReader

    cfg = cfg or EvalConfig()
    reader = DatasetReader(data_dir)
    view = reader.split(cfg.split)
    loaded = load_run_model(run_dir, cfg.device, reader)
    selected_on_test = loaded.config.get("data", {}).get("val_split", "holdout") == "test"
    if selected_on_test and cfg.split == "test":
        log.warning(
            "%s chose its best checkpoint on the test split (data.val_split=test); these test figures are optimistic",
            run_dir,
        )
    if not cfg.title:
        cfg = replace(
            cfg,
            title=f"{Path(data_dir).name}, {cfg.split} split ({len(view)} samples), "
            f"H{reader.horizon}-S{reader.spacing_m:g}",
        )
    world_id = (reader.manifest.get("world") or {}).get("world_id")
    result = evaluate_model(
        loaded.model,
        view,
        reader.horizon,
        reader.spacing_m,
        reader.input_spec,
        cfg,
        reader.manoeuvre_names,
        world_dir=world_dir,
        dataset_world_id=world_id,
    )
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
    if out_path is not None and result.exit_figure:
        from tridentnet.evaluation.exit_figures import write_mode_fans, write_reliability

        fans = write_mode_fans(result.exit_figure, out_path.with_name(f"{out_path.stem}_mode_fans.png"))
        mm = result.metrics["multimodality"]
        cal = write_reliability(
            mm["exit_reliability"], out_path.with_name(f"{out_path.stem}_exit_calibration.png"), mm["exit_ece"]
        )
        for kind, p in (("mode_fans", fans), ("exit_calibration", cal)):
            if p is not None:
                result.paths[kind] = p
    return result
