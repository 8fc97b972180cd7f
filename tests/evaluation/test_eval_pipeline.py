"""evaluate_model on a hand-made split with a stub model whose every metric is known in closed form."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.config import EvalConfig
from tridentnet.evaluation.report import load_predictions, table1_markdown, write_predictions
from tridentnet.evaluation.robustness import Perturbation
from tridentnet.evaluation.runner import evaluate_model
from tridentnet.input_spec import InputSpec
from tridentnet.scene.classes import ROAD, SIDEWALK

H, S, K = 10, 3.0, 2


class FakeSplit:
    """N straight-ahead samples on a 4 m wide road along ego x; the route runs along ego x."""

    name = "test"

    def __init__(self, n: int) -> None:
        self.n = n
        sem = np.full((400, 400), SIDEWALK, dtype=np.uint8)
        sem[:, 190:211] = ROAD
        self.sem = sem
        gt = np.zeros((n, H, 2), dtype=np.float32)
        gt[..., 0] = S * np.arange(1, H + 1)
        gt[..., 1] = np.linspace(0.0, 1.0, n)[:, None]  # sample i drives 0..1 m left of the route, parallel
        self.gt = gt
        rp = np.zeros((50, 6), dtype=np.float32)
        rp[:, 0] = np.arange(-50, 50, 2.0)
        rp[:, 2] = 1.0
        self.rp = rp
        self.manoeuvre = (np.arange(n) % 2).astype(np.uint8)  # straight / left alternately

    def __len__(self) -> int:
        return self.n

    def get(self, indices):
        idx = np.atleast_1d(np.asarray(indices))
        return {
            "semantic": np.repeat(self.sem[None], len(idx), axis=0),
            "plan": np.zeros((len(idx), 200, 200), dtype=np.uint8),
            "route_points": np.repeat(self.rp[None], len(idx), axis=0),
            "waypoints": self.gt[idx],
            "manoeuvre": self.manoeuvre[idx],
            "speed_mps": np.ones(len(idx), dtype=np.float32),
            "sample_id": idx.astype(np.int64) + 1000,
        }


class StubModel:
    """Mode 0 (p = 0.7): straight ahead every S; mode 1 (p = 0.3): 4 m to the left. Unit covariances."""

    def predict(self, batch):
        b = batch["semantic"].shape[0]
        straight = torch.zeros(b, H, 2)
        straight[..., 0] = S * torch.arange(1, H + 1)
        modes = torch.stack([straight, straight + torch.tensor([0.0, 4.0])], dim=1)
        cov = torch.eye(2).expand(b, K, H, 2, 2)
        probs = torch.tensor([[0.7, 0.3]]).expand(b, K)
        return {
            "best_xy_m": modes[:, 0],
            "best_cov_m2": cov[:, 0],
            "modes_xy_m": modes,
            "modes_cov_m2": cov,
            "mode_probs": probs,
        }


@pytest.fixture(scope="module")
def result():
    return evaluate_model(
        StubModel(),
        FakeSplit(9),
        H,
        S,
        InputSpec(),
        EvalConfig(
            batch_size=4,
            lane_offset_m=0.0,
            timing_frames=3,
            perturbations=(
                Perturbation("fwd", "reference", dx_m=1.0),
                Perturbation("cal", "calibration", dy_m=0.5, dyaw_deg=2.0),
            ),
            progress=False,
        ),
    )


def test_metrics_document_has_exactly_the_issue_keys(result):
    assert list(result.metrics) == [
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
    ]
    assert set(result.metrics["baselines"]) == {"route_following", "constant_heading", "posterior_best_mode"}
    assert set(result.metrics["per_manoeuvre"]) == {"straight", "left", "right", "u_turn", "curve"}
    json.dumps(result.metrics)  # serialisable
    assert result.metrics["inference_ms_per_frame"] > 0


def test_multimodality_section_matches_the_module(result):
    from tridentnet.evaluation.multimodality import multimodality_metrics

    a = result.arrays
    expected = multimodality_metrics(a["gt_xy_m"], a["modes_xy_m"], a["mode_probs"])
    assert result.metrics["multimodality"] == pytest.approx(expected)
    assert "minADE_K" in result.markdown


def test_model_metrics_in_closed_form(result):
    lateral = np.linspace(0.0, 1.0, 9)  # the best mode is off by exactly this at every waypoint
    m = result.metrics
    assert m["n_samples"] == 9
    for key in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m"):
        assert m[key] == pytest.approx(lateral.mean())
    # NLL per waypoint: mixture of N(0, I)·0.7 at lateral offset e and N(4 left)·0.3 at offset 4 − e
    e = lateral
    dens = (0.7 * np.exp(-0.5 * e**2) + 0.3 * np.exp(-0.5 * (4.0 - e) ** 2)) / (2 * np.pi)
    assert m["nll"] == pytest.approx(np.mean(-np.log(dens)))
    assert m["compliance"] == pytest.approx(1.0)  # the straight line stays on the road
    assert m["per_manoeuvre"]["straight"]["n_samples"] == 5
    assert m["per_manoeuvre"]["straight"]["ade_full_m"] == pytest.approx(lateral[::2].mean())
    assert m["per_manoeuvre"]["left"]["ade_full_m"] == pytest.approx(lateral[1::2].mean())


def test_baselines_in_closed_form(result):
    b = result.metrics["baselines"]
    lateral = np.linspace(0.0, 1.0, 9)
    # route along ego x, no lane offset: route following = constant heading = the model's best mode here
    for name in ("route_following", "constant_heading"):
        assert b[name]["ade_full_m"] == pytest.approx(lateral.mean())
        assert b[name]["nll"] is None
        assert b[name]["min_ade_k_m"] == b[name]["ade_full_m"]
    assert b["route_following"]["n_without_route"] == 0
    # posterior: mode 1 (4 m left) is never nearer than mode 0 (lateral ≤ 1 m) → same as the model
    assert b["posterior_best_mode"]["ade_full_m"] == pytest.approx(lateral.mean())
    assert "exact" in b["posterior_best_mode"]["posterior"]


def test_robustness_deltas_in_closed_form(result):
    r = result.metrics["robustness"]
    # the stub ignores its inputs: a calibration error changes nothing
    assert r["cal"]["delta"]["ade_full_m"] == pytest.approx(0.0)
    # with the reference 1 m forward its straight line maps back to (3i + 1, 0): 1 m longitudinal error added
    lateral = np.linspace(0.0, 1.0, 9)
    expected = np.mean(np.hypot(1.0, lateral))
    assert r["fwd"]["metrics"]["ade_full_m"] == pytest.approx(expected)
    assert r["fwd"]["delta"]["ade_full_m"] == pytest.approx(expected - lateral.mean())
    assert r["fwd"]["n_samples"] == 9


def test_predictions_file_recomputes_the_metrics(result, tmp_path):
    path = tmp_path / "preds.npz"
    write_predictions(path, result.prediction_arrays())
    z = load_predictions(path)
    assert z["gt_xy_m"].shape == (9, H, 2) and z["modes_xy_m"].shape == (9, K, H, 2)
    assert z["mode_probs"].shape == (9, K) and z["sample_id"].tolist() == list(range(1000, 1009))
    ps = mt.per_sample_metrics(z["gt_xy_m"], z["best_xy_m"], z["modes_xy_m"], z["modes_cov_m2"], z["mode_probs"])
    agg = mt.aggregate(ps)
    for key in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m", "nll"):
        assert agg[key] == pytest.approx(result.metrics[key])


def test_markdown_table_has_one_row_per_model_and_baseline(result):
    first_table = result.markdown.split("\n\n")[0]
    assert "| Model | ADE_FULL (m) | ADE_HALF (m) | FDE (m) | MDE (m) |" in first_table
    rows = [ln for ln in first_table.splitlines() if ln.startswith("| ") and "Model" not in ln]
    assert len(rows) == 4 and rows[0].startswith("| TridentNet-H10-S3 |")
    md = table1_markdown([("x", {"ade_full_m": 1.23456})])
    assert "| x | 1.235 | — | — | — |" in md


def test_bad_predictions_file_is_one_clear_error(tmp_path):
    from tridentnet.errors import InputFileError

    p = tmp_path / "bad.npz"
    np.savez(p, gt_xy_m=np.zeros((2, 10, 2)))
    with pytest.raises(InputFileError, match="lacks array 'best_xy_m'"):
        load_predictions(p)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputFileError, match="not a readable"):
        load_predictions(tmp_path / "junk.npz")


def test_horizon_mismatch_is_refused():
    from tridentnet.errors import TridentnetError

    with pytest.raises(TridentnetError, match="horizon"):
        cfg = EvalConfig(robustness_samples=0, timing_frames=0, progress=False)
        evaluate_model(StubModel(), FakeSplit(2), 15, 2.0, InputSpec(), cfg)


class CountingPosteriorModel(StubModel):
    """The stub with a recognition model: q(z|m, y) puts all weight on mode 1; counts its calls."""

    def __init__(self) -> None:
        self.calls: list[bool] = []

    def predict(self, batch, with_posterior: bool = False):
        self.calls.append(with_posterior)
        out = super().predict(batch)
        if with_posterior:
            out["posterior_probs"] = torch.tensor([[0.0, 1.0]]).expand(batch["semantic"].shape[0], K)
        return out


def test_one_model_pass_per_batch_gives_prior_and_posterior():
    model = CountingPosteriorModel()
    cfg = EvalConfig(batch_size=4, robustness_samples=0, timing_frames=0, progress=False, lane_offset_m=0.0)
    m = evaluate_model(model, FakeSplit(9), H, S, InputSpec(), cfg).metrics
    assert model.calls == [True, True, True]  # 9 samples in batches of 4: three calls, each with the posterior
    post = m["baselines"]["posterior_best_mode"]
    assert "same pass" in post["posterior"]
    # the posterior picks mode 1 (4 m left): its error is 4 − lateral; the model's own best mode is unchanged
    lateral = np.linspace(0.0, 1.0, 9)
    assert post["ade_full_m"] == pytest.approx(np.mean(4.0 - lateral))
    assert m["ade_full_m"] == pytest.approx(lateral.mean())
