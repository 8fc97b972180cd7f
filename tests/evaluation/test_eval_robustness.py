"""Rigid perturbations of the inputs against closed-form pixel positions."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.evaluation.robustness import (
    Perturbation,
    metric_deltas,
    perturb_batch,
    restore_predictions,
    warp_ego_images,
)
from tridentnet.geometry.se2 import Pose2
from tridentnet.input_spec import InputSpec


def marked(v: int, u: int, size: int = 400) -> np.ndarray:
    img = np.zeros((1, size, size), dtype=np.uint8)
    img[0, v, u] = 7
    return img


def where(img: np.ndarray) -> tuple[int, int]:
    v, u = np.argwhere(img[0] == 7)[0]
    return int(v), int(u)


def test_warp_shift_forward_moves_content_up():
    # ego (2, 0) m → pixel (u=200, v=190); shifted by 1 m forward → ego (3, 0) → v = 185
    out = warp_ego_images(marked(190, 200), Pose2(1.0, 0.0, 0.0).matrix(), 0.2, None)
    assert where(out) == (185, 200)


def test_warp_rotation_by_90_degrees():
    # ego (2, 0) rotated +90° (CCW) → ego (0, 2): u = 200 - 10 = 190, v = 200
    out = warp_ego_images(marked(190, 200), Pose2(0.0, 0.0, np.pi / 2).matrix(), 0.2, None)
    assert where(out) == (200, 190)


def test_warp_fills_outside_with_zero_and_keeps_ids():
    img = np.full((1, 400, 400), 3, dtype=np.uint8)
    out = warp_ego_images(img, Pose2(0.0, 0.5, 0.0).matrix(), 0.2, None)  # content moves 0.5 m left = 2.5 px
    assert set(np.unique(out).tolist()) == {0, 3}
    # the right-hand band (u ≥ 397.5) now comes from outside the stored crop
    assert np.all(out[0, :, -2:] == 0) and np.all(out[0, :, :-3] == 3)


def test_reference_forward_re_centres_images_and_route_points():
    p = Perturbation("fwd", "reference", dx_m=1.0)
    rp = np.zeros((1, 50, 6), dtype=np.float32)
    rp[0, 25:, 0] = np.arange(25) * 2.0
    rp[0, 25:, 2] = 1.0
    rp[0, :25, 0] = 99.0  # invalid rows stay as they are
    batch = {"semantic": marked(190, 200), "plan": marked(96, 100, 200), "route_points": rp}
    out = perturb_batch(batch, p, InputSpec())
    assert where(out["semantic"]) == (195, 200)  # ego (2,0) is ref (1,0): 5 px nearer the centre
    assert where(out["plan"]) == (98, 100)  # ego (2,0) at 0.5 m/px is v=96; ref (1,0) is v=98
    np.testing.assert_allclose(out["route_points"][0, 25:, 0], np.arange(25) * 2.0 - 1.0)
    np.testing.assert_allclose(out["route_points"][0, :25, 0], 99.0)
    assert batch["route_points"][0, 25, 0] == 0.0  # input untouched


def test_calibration_changes_only_the_semantic_crop():
    p = Perturbation("cal", "calibration", dy_m=0.5, dyaw_deg=2.0)
    plan = marked(96, 100, 200)
    out = perturb_batch({"semantic": marked(190, 200), "plan": plan}, p, InputSpec())
    assert out["plan"] is plan
    v, u = where(out["semantic"])
    q = Pose2(0.0, 0.5, np.deg2rad(2.0)).to_parent(np.array([2.0, 0.0]))
    assert (v, u) == (int(np.rint(200 - q[0] / 0.2)), int(np.rint(200 - q[1] / 0.2)))


def test_restore_predictions_inverts_the_reference_move():
    p = Perturbation("turned", "reference", dx_m=1.0, dy_m=-0.5, dyaw_deg=30.0)
    ego_xy = np.random.default_rng(0).normal(size=(2, 3, 4, 2))
    cov_ego = np.broadcast_to(np.diag([1.0, 0.25]), (2, 3, 4, 2, 2))
    ref_from_ego = p.pose.inverse_matrix()
    rot = ref_from_ego[:2, :2]
    pred_ref = {
        "modes_xy_m": ego_xy @ rot.T + ref_from_ego[:2, 2],
        "modes_cov_m2": rot @ cov_ego @ rot.T,
        "mode_probs": np.full((2, 3), 1 / 3),
    }
    back = restore_predictions(pred_ref, p)
    np.testing.assert_allclose(back["modes_xy_m"], ego_xy, atol=1e-12)
    np.testing.assert_allclose(back["modes_cov_m2"], cov_ego, atol=1e-12)
    assert back["mode_probs"] is pred_ref["mode_probs"]


def test_metric_deltas():
    d = metric_deltas({"ade_full_m": 1.5, "nll": None}, {"ade_full_m": 1.0, "nll": 2.0})
    assert d["ade_full_m"] == pytest.approx(0.5) and d["nll"] is None


def test_unknown_kind_is_refused():
    from tridentnet.errors import TridentnetError

    with pytest.raises(TridentnetError, match="kind"):
        Perturbation("x", "lidar")


def test_reference_forward_at_another_resolution_and_ego_pixel():
    # a 0.25 m/px crop with the ego at (u 100, v 150) of 200 × 200; a 0.6 m/px plan with the ego at its centre
    spec = InputSpec(
        semantic_size_px=200,
        semantic_resolution_m_per_px=0.25,
        semantic_ego_pixel_uv=(100, 150),
        plan_size_px=100,
        plan_resolution_m_per_px=0.6,
    )
    p = Perturbation("fwd", "reference", dx_m=3.0)
    # ego (6, 0) m: v = 150 - 6 / 0.25 = 126 in the crop; v = 50 - 6 / 0.6 = 40 in the plan
    out = perturb_batch({"semantic": marked(126, 100, 200), "plan": marked(40, 50, 100)}, p, spec)
    assert where(out["semantic"]) == (138, 100)  # ref (3, 0): v = 150 - 12
    assert where(out["plan"]) == (45, 50)  # ref (3, 0): v = 50 - 5
