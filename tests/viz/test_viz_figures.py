"""Figure 6 panels pixel by pixel, and the plots."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tridentnet.input_spec import InputSpec
from tridentnet.scene.classes import PALETTE_RGB, ROAD, SIDEWALK
from tridentnet.viz import figures as fg
from tridentnet.viz.training_logs import curves_from_history, read_training_curves


def crop() -> np.ndarray:
    sem = np.full((400, 400), SIDEWALK, dtype=np.uint8)
    sem[:, 180:221] = ROAD
    return sem


def test_pixels_from_ego_heading_up():
    uv = fg.pixels_from_ego(np.array([[3.0, 0.0], [0.0, 2.0], [-1.0, -1.0]]), 0.2, (200, 200))
    assert uv.tolist() == [[200, 185], [190, 200], [205, 205]]


def test_scene_panel_colours_at_closed_form_pixels():
    gt = np.array([[10.0, 0.0], [20.0, 0.0]])  # pixels (200, 150), (200, 100)
    best = np.array([[10.0, 6.0], [20.0, 6.0]])  # u = 170: on the sidewalk
    modes = np.stack([best, np.array([[10.0, -10.0], [20.0, -10.0]]), np.array([[30.0, -20.0], [36.0, -20.0]])])
    probs = np.array([0.6, 0.3, 0.1])
    img = fg.scene_panel(crop(), gt, best, modes, probs, InputSpec())
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    assert tuple(img[150, 200]) == fg.GT_RGB and tuple(img[100, 200]) == fg.GT_RGB
    assert tuple(img[150, 170]) == fg.BEST_RGB
    # the rear axle: a red 10 × 10 box centred on pixel (200, 200)
    assert np.all(img[195:205, 195:205] == fg.EGO_RGB)
    assert tuple(img[194, 200]) != fg.EGO_RGB and tuple(img[200, 205]) != fg.EGO_RGB
    # untouched pixels keep the palette
    assert tuple(img[300, 50]) == PALETTE_RGB[SIDEWALK] and tuple(img[300, 200]) == PALETTE_RGB[ROAD]
    # mode 1 (p = 0.3): opacity 0.15 + 0.85 · 0.5; mode 2 (p = 0.1) fainter; both over the sidewalk
    a1 = 0.15 + 0.85 * 0.3 / 0.6
    expect1 = a1 * np.array(fg.MODE_RGB) + (1 - a1) * np.array(PALETTE_RGB[SIDEWALK])
    np.testing.assert_allclose(img[150, 250], expect1, atol=1.5)
    a2 = 0.15 + 0.85 * 0.1 / 0.6
    expect2 = a2 * np.array(fg.MODE_RGB) + (1 - a2) * np.array(PALETTE_RGB[SIDEWALK])
    np.testing.assert_allclose(img[50, 300], expect2, atol=1.5)


def test_plan_panel_scales_codes_and_marks_ego():
    plan = np.zeros((200, 200), dtype=np.uint8)
    plan[:, 96:104] = 1
    plan[:100, 98:102] = 2
    img = fg.plan_panel(plan, 400, (100, 100))
    assert img.shape == (400, 400, 3)
    assert tuple(img[10, 200]) == (0, 255, 0) and tuple(img[300, 194]) == (255, 255, 255)
    assert tuple(img[300, 100]) == (0, 0, 0)
    assert np.all(img[195:205, 195:205] == fg.EGO_RGB)


def test_figure6_panel_and_tile_shapes():
    sample = {"semantic": crop(), "plan": np.zeros((200, 200), np.uint8), "waypoints": np.array([[3.0, 0.0]])}
    pred = {"best_xy_m": np.array([[3.0, 0.2]]), "modes_xy_m": np.zeros((12, 1, 2)), "mode_probs": np.full(12, 1 / 12)}
    panel = fg.figure6_panel(sample, pred, InputSpec(), "caption")
    assert panel.shape == (400 + fg.CAPTION_PX, 804, 3)
    grid = fg.tile([panel] * 5, cols=3, pad_px=4)
    assert grid.shape == (2 * panel.shape[0] + 4, 3 * 804 + 8, 3)


def test_write_png_round_trip(tmp_path):
    img = np.zeros((4, 5, 3), np.uint8)
    img[1, 2] = (255, 0, 0)
    fg.write_png(tmp_path / "a.png", img)
    back = cv2.imread(str(tmp_path / "a.png"))[..., ::-1]
    np.testing.assert_array_equal(back, img)


def test_error_plot_and_loss_curves_are_written(tmp_path):
    gt = np.zeros((5, 10, 2))
    p = fg.plot_error_by_waypoint(gt, {"a": gt + 1.0, "b": gt}, tmp_path / "err.png", 3.0)
    assert cv2.imread(str(p)) is not None
    q = fg.plot_loss_curves(
        {"train/loss": (np.arange(3.0), np.ones(3)), "val/loss": (np.arange(3.0), np.ones(3))}, tmp_path / "loss.png"
    )
    assert cv2.imread(str(q)) is not None
    assert cv2.imread(str(fg.plot_loss_curves({}, tmp_path / "none.png"))) is not None


def test_training_curves_from_history_and_tensorboard(tmp_path):
    history = [
        {"epoch": 1, "step": 10, "train": {"loss": 3.0, "kl": 0.5}, "val": {"ade_full_m": 2.0}},
        {"epoch": 2, "step": 20, "train": {"loss": 2.0, "kl": 0.4}, "val": {"ade_full_m": 1.5}},
    ]
    (tmp_path / "history.json").write_text(json.dumps(history))
    curves = curves_from_history(tmp_path / "history.json")
    np.testing.assert_array_equal(curves["val/ade_full_m"][0], [10.0, 20.0])
    np.testing.assert_array_equal(curves["train/loss"][1], [3.0, 2.0])
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(str(tmp_path / "tensorboard"))
    for step in range(1, 21):
        w.add_scalar("train/loss", 4.0 - 0.1 * step, step)
    w.close()
    curves = read_training_curves(tmp_path)
    assert len(curves["train/loss"][0]) == 20  # per step from TensorBoard
    assert curves["train/loss"][1][-1] == pytest.approx(2.0, abs=1e-6)
    assert "val/ade_full_m" in curves and curves["train/kl"][0].tolist() == [10.0, 20.0]  # per epoch where TB has none


def test_bad_history_is_one_clear_error(tmp_path):
    from tridentnet.errors import InputFileError

    (tmp_path / "history.json").write_text("{not json")
    with pytest.raises(InputFileError, match="history"):
        read_training_curves(tmp_path)
