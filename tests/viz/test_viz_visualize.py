"""visualize_model on a hand-made split with a stub model: every file is written and the panels are right."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from tridentnet.input_spec import InputSpec
from tridentnet.scene.classes import ROAD
from tridentnet.viz import figures as fg
from tridentnet.viz.visualize import choose_samples, visualize_model

H, S = 10, 3.0


class Split:
    def __init__(self, n: int) -> None:
        self.n = n
        self.manoeuvre = np.array([0, 1, 1, 2, 0, 4, 1, 0][:n], dtype=np.uint8)

    def __len__(self):
        return self.n

    def get(self, indices):
        idx = np.atleast_1d(np.asarray(indices))
        gt = np.zeros((len(idx), H, 2), np.float32)
        gt[..., 0] = S * np.arange(1, H + 1)
        rp = np.zeros((len(idx), 50, 6), np.float32)
        rp[:, :, 0] = np.arange(-50, 50, 2.0)
        rp[:, :, 2] = 1.0
        return {
            "semantic": np.full((len(idx), 400, 400), ROAD, np.uint8),
            "plan": np.ones((len(idx), 200, 200), np.uint8),
            "route_points": rp,
            "waypoints": gt,
            "manoeuvre": self.manoeuvre[idx],
            "speed_mps": np.ones(len(idx), np.float32),
            "sample_id": idx.astype(np.int64) + 500,
        }


class Stub:
    def predict(self, batch):
        b = batch["semantic"].shape[0]
        xy = torch.zeros(b, 3, H, 2)
        xy[..., 0] = S * torch.arange(1, H + 1)
        xy[:, 0, :, 1] = 1.0  # the best mode 1 m left of the ground truth
        xy[:, 1, :, 1] = 5.0
        xy[:, 2, :, 1] = -5.0
        cov = torch.eye(2).expand(b, 3, H, 2, 2)
        probs = torch.tensor([0.5, 0.3, 0.2]).expand(b, 3)
        return {
            "best_xy_m": xy[:, 0],
            "best_cov_m2": cov[:, 0],
            "modes_xy_m": xy,
            "modes_cov_m2": cov,
            "mode_probs": probs,
        }


def test_choose_samples_spreads_over_each_manoeuvre():
    chosen = choose_samples(np.array([0, 0, 0, 0, 1, 0, 2]), 2)
    assert chosen[0].tolist() == [0, 5] and chosen[1].tolist() == [4] and chosen[2].tolist() == [6]


def test_visualize_model_writes_every_figure(tmp_path):
    written = visualize_model(
        Stub(),
        Split(8),
        H,
        S,
        InputSpec(),
        tmp_path,
        n=2,
        progress=False,
        manoeuvre_names=("straight", "left", "right", "u_turn", "curve"),
    )
    for name in ("grid_straight", "grid_left", "grid_right", "grid_curve", "figure6", "error_by_waypoint"):
        assert cv2.imread(str(written[name])) is not None, name
    assert "grid_u_turn" not in written and "loss_curves" not in written
    assert len(written["samples"]) == 2
    # figure6: three panels, turns first (left, right, curve), each scene + gap + plan, with a caption
    fig6 = cv2.imread(str(written["figure6"]))[..., ::-1]
    assert fig6.shape == (400 + fg.CAPTION_PX, 3 * 804 + 8, 3)
    # first panel: the best mode green around ego (3 m, 1 m) → pixel (u 195, v 185), beside the blue truth at u 200
    assert tuple(fig6[185, 193]) == fg.BEST_RGB
    assert tuple(fig6[170, 200]) == fg.GT_RGB and tuple(fig6[185, 201]) == fg.GT_RGB
    # plan panel (white roads) with the red box at its centre: x offset 404
    assert tuple(fig6[200, 404 + 200]) == fg.EGO_RGB and tuple(fig6[50, 404 + 50]) == (255, 255, 255)
    grid = cv2.imread(str(written["grid_left"]))
    assert grid.shape[:2] == (400 + fg.CAPTION_PX, 2 * 400 + 4)
