"""Evaluation and figures at image resolutions other than the builder's defaults (0.25 m/px crops, 0.6 m/px plans)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tridentnet.cli import main
from tridentnet.data.build import BuildConfig, build_dataset
from tridentnet.data.store import DatasetReader
from tridentnet.evaluation.config import EvalConfig
from tridentnet.evaluation.report import load_predictions
from tridentnet.evaluation.runner import evaluate_model
from tridentnet.input_spec import InputSpec
from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, ROAD, SIDEWALK
from tridentnet.train.checkpoint import save_checkpoint
from tridentnet.train.config import TrainConfig

SPEC = InputSpec(semantic_resolution_m_per_px=0.25, plan_resolution_m_per_px=0.6)
H, S = 10, 3.0


def hand_compliance(xy_m: np.ndarray, crops: np.ndarray, res: float, ego_uv: tuple[int, int]) -> np.ndarray:
    """Share of waypoints on road / lane marking / crosswalk: u = u0 − y / res, v = v0 − x / res, nearest pixel."""
    out = np.zeros(len(xy_m))
    for i, (pts, crop) in enumerate(zip(xy_m, crops, strict=True)):
        ok = 0
        for x, y in pts:
            u, v = round(ego_uv[0] - y / res), round(ego_uv[1] - x / res)
            if 0 <= u < crop.shape[1] and 0 <= v < crop.shape[0] and crop[v, u] in (ROAD, LANE_MARKING, CROSSWALK):
                ok += 1
        out[i] = ok / len(pts)
    return out


@pytest.mark.slow
@pytest.mark.xdist_group("evaluation_tiny_run")
def test_dataset_at_025_and_06_m_per_px_evaluates_and_draws(tiny_run, tmp_path, capsys):
    build_dataset(tiny_run.world, tmp_path / "data", BuildConfig(H, S, input_spec=SPEC), workers=1, progress=False)
    reader = DatasetReader(tmp_path / "data")
    assert reader.input_spec == SPEC
    assert json.loads((tmp_path / "data" / "manifest.json").read_text())["input_spec"] == SPEC.to_dict()
    # an untrained (but real) model of this dataset's inputs, saved as a run
    model_cfg = ModelConfig(
        horizon=H, step_scale_m=S, num_modes=4, conv_channels=(4, 4, 4, 4), image_feature_dim=8, fusion_hidden=16
    )
    torch.manual_seed(0)
    meta = {"input_spec": reader.input_spec, "dataset": {"horizon": H, "spacing_m": S}}
    save_checkpoint(tmp_path / "run" / "checkpoints" / "best.pt", TridentNet(model_cfg), TrainConfig(model_cfg), meta)

    args = ["--run", str(tmp_path / "run"), "--data", str(tmp_path / "data"), "--device", "cpu"]
    rc = main(
        [
            "evaluate",
            *args,
            "--out",
            str(tmp_path / "metrics.json"),
            "--predictions",
            str(tmp_path / "preds.npz"),
            "--set",
            "max_samples=16",
            "--set",
            "robustness_samples=4",
            "--set",
            "timing_frames=0",
            "--set",
            "progress=false",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["n_samples"] == 16 and set(m["robustness"]) == {"calibration_0.5m_2deg", "reference_forward_1m"}
    z = load_predictions(tmp_path / "preds.npz")
    view = reader.split("test")
    index_of = {int(s): i for i, s in enumerate(view.sample_ids)}
    crops = view.get([index_of[int(s)] for s in z["sample_id"]])["semantic"]
    expected = hand_compliance(z["best_xy_m"], crops, 0.25, (200, 200))
    assert m["compliance"] == pytest.approx(expected.mean(), abs=1e-12)
    np.testing.assert_allclose(z["gt_xy_m"], view.get([index_of[int(s)] for s in z["sample_id"]])["waypoints"])

    rc = main(["visualize", *args, "--out", str(tmp_path / "fig"), "--n", "1", "--error-samples", "4"])
    assert rc == 0 and (tmp_path / "fig" / "figure6.png").is_file()


class RoadSplit:
    """Samples on a road 5 m wide (|y| ≤ 2.5 m) in a 0.25 m/px crop whose ego pixel is (200, 300)."""

    name = "test"
    spec = InputSpec(semantic_resolution_m_per_px=0.25, semantic_ego_pixel_uv=(200, 300), plan_resolution_m_per_px=0.6)

    def __init__(self, n: int) -> None:
        self.n = n
        sem = np.full((400, 400), SIDEWALK, dtype=np.uint8)
        sem[:, 190:211] = ROAD  # u = 200 − y / 0.25 for |y| ≤ 2.5 m
        self.sem = sem
        self.manoeuvre = np.zeros(n, np.uint8)

    def __len__(self) -> int:
        return self.n

    def get(self, indices):
        idx = np.atleast_1d(np.asarray(indices))
        gt = np.zeros((len(idx), H, 2), np.float32)
        gt[..., 0] = S * np.arange(1, H + 1)
        rp = np.zeros((len(idx), 50, 6), np.float32)
        rp[:, :, 0] = np.arange(-50, 50, 2.0)
        rp[:, :, 2] = 1.0
        return {
            "semantic": np.repeat(self.sem[None], len(idx), axis=0),
            "plan": np.zeros((len(idx), 200, 200), np.uint8),
            "route_points": rp,
            "waypoints": gt,
            "manoeuvre": self.manoeuvre[idx],
            "speed_mps": np.ones(len(idx), np.float32),
            "sample_id": idx.astype(np.int64),
        }


class LateralModel:
    """One mode: straight ahead 2.2 m left of the ego (on the road at 0.25 m/px; off it if read at 0.2 m/px)."""

    def predict(self, batch):
        b = batch["semantic"].shape[0]
        xy = torch.zeros(b, 1, H, 2)
        xy[..., 0] = S * torch.arange(1, H + 1)
        xy[..., 1] = 2.2
        cov = torch.eye(2).expand(b, 1, H, 2, 2)
        probs = torch.ones(b, 1)
        return {
            "best_xy_m": xy[:, 0],
            "best_cov_m2": cov[:, 0],
            "modes_xy_m": xy,
            "modes_cov_m2": cov,
            "mode_probs": probs,
        }


def test_compliance_uses_the_specs_resolution_and_ego_pixel():
    split = RoadSplit(3)
    cfg = EvalConfig(robustness_samples=0, timing_frames=0, progress=False, lane_offset_m=0.0)
    m = evaluate_model(LateralModel(), split, H, S, split.spec, cfg).metrics
    # ego (x, 2.2) → u = 200 − 8.8 → 191 (road); v = 300 − x / 0.25 ≥ 180 for x ≤ 30 (inside the crop)
    assert m["compliance"] == pytest.approx(1.0)
    # with the ego pixel at the centre, the last waypoints (x > 50 m) would leave the crop; here they all count
    crops = split.get([0])["semantic"]
    assert hand_compliance(np.full((1, H, 2), [0.0, 2.2]), crops, 0.2, (200, 300))[0] == 0.0  # u = 189 at 0.2 m/px
    assert m["baselines"]["constant_heading"]["compliance"] == pytest.approx(1.0)
