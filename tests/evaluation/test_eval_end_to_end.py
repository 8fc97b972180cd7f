"""``tridentnet evaluate`` and ``tridentnet visualize`` end to end on a tiny trained run (see conftest.py)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.store import DatasetReader
from tridentnet.evaluation import baselines as bl
from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.report import load_predictions

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("evaluation_tiny_run")]  # one trained run per worker

ISSUE_KEYS = [
    "ade_full_m",
    "ade_half_m",
    "fde_m",
    "mde_m",
    "min_ade_k_m",
    "min_fde_k_m",
    "nll",
    "compliance",
    "n_samples",
    "per_manoeuvre",
    "baselines",
    "inference_ms_per_frame",
    "robustness",
    "multimodality",
    "model_selected_on_split",
]


@pytest.fixture(scope="module")
def evaluated(tiny_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate")
    rc = main(
        [
            "evaluate",
            "--run",
            str(tiny_run.run),
            "--data",
            str(tiny_run.dataset),
            "--out",
            str(out / "metrics.json"),
            "--predictions",
            str(out / "preds.npz"),
            "--robustness-samples",
            "16",
            "--timing-frames",
            "5",
        ]
    )
    assert rc == 0
    return out


def test_metrics_json_holds_the_issue_keys_and_sane_values(evaluated, tiny_run):
    m = json.loads((evaluated / "metrics.json").read_text())
    assert list(m) == ISSUE_KEYS
    n_test = len(DatasetReader(tiny_run.dataset).split("test"))
    assert m["n_samples"] == n_test > 0
    assert m["ade_half_m"] <= m["mde_m"] and m["min_ade_k_m"] <= m["ade_full_m"] + 1e-9
    assert m["min_fde_k_m"] <= m["fde_m"] + 1e-9 and m["fde_m"] <= m["mde_m"] + 1e-9
    assert 0.0 <= m["compliance"] <= 1.0 and np.isfinite(m["nll"])
    assert m["inference_ms_per_frame"] > 0
    assert set(m["baselines"]) == {"route_following", "constant_heading", "posterior_best_mode"}
    assert sum(v["n_samples"] for v in m["per_manoeuvre"].values()) == n_test
    for r in m["robustness"].values():
        assert r["n_samples"] == min(16, n_test) and set(r["delta"]) >= {"ade_full_m", "fde_m", "compliance"}
    assert (evaluated / "metrics.md").read_text().startswith("**")


def test_predictions_reproduce_the_metrics(evaluated, tiny_run):
    m = json.loads((evaluated / "metrics.json").read_text())
    z = load_predictions(evaluated / "preds.npz")
    split = DatasetReader(tiny_run.dataset).split("test")
    np.testing.assert_array_equal(z["sample_id"], split.sample_ids)
    np.testing.assert_allclose(z["gt_xy_m"], split.get(np.arange(len(split)))["waypoints"], atol=1e-6)
    agg = mt.aggregate(
        mt.per_sample_metrics(z["gt_xy_m"], z["best_xy_m"], z["modes_xy_m"], z["modes_cov_m2"], z["mode_probs"])
    )
    for key in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m", "nll"):
        assert agg[key] == pytest.approx(m[key], rel=1e-9)
    # the baselines recomputed independently from the dataset
    batch = split.get(np.arange(len(split)))
    route_xy, _ = bl.route_following(batch["route_points"], 10, 3.0)
    assert mt.aggregate(mt.per_sample_metrics(batch["waypoints"], route_xy))["ade_full_m"] == pytest.approx(
        m["baselines"]["route_following"]["ade_full_m"], rel=1e-9
    )
    const = bl.constant_heading(len(split), 10, 3.0)
    assert mt.aggregate(mt.per_sample_metrics(batch["waypoints"], const))["fde_m"] == pytest.approx(
        m["baselines"]["constant_heading"]["fde_m"], rel=1e-9
    )


def test_ground_truth_lies_on_the_road_of_its_crop(evaluated, tiny_run):
    # an independent check of the pixel convention on real samples: the driven path is on drivable classes,
    # its mirror image (a left/right flip of the frame) is not
    reader = DatasetReader(tiny_run.dataset)
    split = reader.split("test")
    batch = split.get(np.arange(len(split)))
    gt = batch["waypoints"].astype(np.float64)
    res = reader.input_spec.semantic_resolution_m_per_px
    assert mt.per_sample_compliance(gt, batch["semantic"], res).mean() > 0.9
    mirrored = gt * np.array([1.0, -1.0])
    assert mt.per_sample_compliance(mirrored, batch["semantic"], res).mean() < 0.8
    assert "Ground truth on drivable classes" in (evaluated / "metrics.md").read_text()


def test_visualize_writes_the_figures(tiny_run, tmp_path):
    rc = main(
        [
            "visualize",
            "--run",
            str(tiny_run.run),
            "--data",
            str(tiny_run.dataset),
            "--out",
            str(tmp_path),
            "--n",
            "2",
            "--error-samples",
            "32",
        ]
    )
    assert rc == 0
    for name in ("figure6.png", "loss_curves.png", "error_by_waypoint.png"):
        assert cv2.imread(str(tmp_path / name)) is not None, name
    assert list(tmp_path.glob("grid_*.png")) and len(list((tmp_path / "samples").glob("*.png"))) == 2


def test_evaluate_refuses_a_dataset_of_another_horizon(tiny_run, tmp_path, capsys):
    other = tmp_path / "h15s2"
    assert (
        main(
            [
                "dataset",
                "build",
                "--world",
                str(tiny_run.world),
                "--out",
                str(other),
                "--preset",
                "h15s2",
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    capsys.readouterr()
    rc = main(["evaluate", "--run", str(tiny_run.run), "--data", str(other), "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "horizon" in err[0]


def test_evaluate_missing_dataset_is_one_line(tmp_path, capsys):
    rc = main(
        [
            "evaluate",
            "--run",
            str(tmp_path / "run"),
            "--data",
            str(tmp_path / "nope"),
            "--out",
            str(tmp_path / "m.json"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "nope" in err[0]
