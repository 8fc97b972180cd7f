"""Alternative futures at junctions: the paths into the other legal exits, against closed-form geometry on a
hand-made T junction; their loss terms against closed forms; ``tridentnet dataset alternatives`` and training
with them end to end on the small world."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from tridentnet.cli import main
from tridentnet.config import ConfigError
from tridentnet.data.alternatives import (
    ALTERNATIVES_FILE,
    AlternativesConfig,
    alternative_futures,
    alternatives_current,
    bezier,
    load_alternatives,
)
from tridentnet.data.store import DatasetReader, npz_bytes
from tridentnet.data.waypoints import select_spaced
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.evaluation import exits as ex
from tridentnet.model.loss import LossConfig, tridentnet_loss

LANE_M = 1.75


def _t_junction() -> ex.Junction:
    """Node at the origin; roads west, east and south (the approach, driven north on its east lane). Exits are
    the right-hand lanes from 8 m on: west at y = +1.75, east at y = −1.75; lines the centre lines from the node."""
    t = np.arange(0.0, 61.0)
    zero = np.zeros_like(t)
    lines = [np.column_stack([-t, zero]), np.column_stack([t, zero]), np.column_stack([zero, -t])]
    lanes = [np.column_stack([-t[8:], zero[8:] + LANE_M]), np.column_stack([t[8:], zero[8:] - LANE_M])]
    lanes.append(np.column_stack([zero[8:] - LANE_M, -t[8:]]))
    dirs = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0]])
    return ex.Junction(0, np.zeros(2), lanes, dirs, ["west", "east", "south"], lines)


def _right_turn_truth(start_y: float, spacing_m: float = 3.0, horizon: int = 10) -> np.ndarray:
    """(H, 2) local metres: north on x = 1.75 to y = −8, a quarter circle of radius 6.25 m about (8, −8) into the
    east lane (y = −1.75), then east; densified every 0.2 m and spaced by the dataset's rule from the vehicle at
    (1.75, start_y)."""
    straight = np.column_stack([np.full(200, LANE_M), np.linspace(start_y, -8.0, 200)])
    a = np.linspace(np.pi, np.pi / 2, 200)
    arc = np.column_stack([8.0 + 6.25 * np.cos(a), -8.0 + 6.25 * np.sin(a)])
    east = np.column_stack([np.linspace(8.0, 60.0, 400), np.full(400, -LANE_M)])
    path = np.vstack([straight, arc[1:], east[1:]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    grid = np.arange(0.0, s[-1], 0.2)  # densified every 0.2 m as the dataset's rule does
    path = np.column_stack([np.interp(grid, s, path[:, 0]), np.interp(grid, s, path[:, 1])])
    kept = select_spaced(path, horizon, spacing_m)
    assert kept is not None
    return path[kept]


def test_bezier_ends_on_its_points_with_its_tangents():
    a, b = np.array([1.75, -8.0]), np.array([8.0, -1.75])
    c = bezier(a, np.array([0.0, 1.0]), b, np.array([1.0, 0.0]), 0.2)
    assert np.allclose(c[0], a) and np.allclose(c[-1], b)
    first, last = c[1] - c[0], c[-1] - c[-2]
    assert abs(np.arctan2(first[0], first[1])) < np.deg2rad(2) and abs(np.arctan2(last[1], last[0])) < np.deg2rad(2)
    # a right angle: within 6 cm of the circular arc of radius 6.25 m the handles approximate
    r = np.hypot(c[:, 0] - 8.0, c[:, 1] + 8.0)
    assert np.abs(r - 6.25).max() < 0.06


def test_the_right_turning_drive_gets_the_left_turn_into_the_west_lane():
    pose = np.array([[LANE_M, -20.0]])
    yaw = np.array([np.pi / 2])  # heading north
    gt = _right_turn_truth(-20.0)[None]
    alt = alternative_futures([_t_junction()], gt, pose, yaw, spacing_m=3.0)
    assert alt.valid.tolist() == [[True, False, False]]  # one other legal exit (west); south is back
    assert alt.junction.tolist() == [0]
    assert alt.taken_fit_m[0] < 0.1  # the east exit drawn the same way follows the drive's quarter circle
    west = alt.xy_m[0, 0]  # ego frame: x north, y west
    assert west[0] == pytest.approx([3.0, 0.0], abs=0.21)  # 3 m ahead on the lane, the first waypoint
    steps = np.hypot(*np.diff(np.vstack([[0.0, 0.0], west]), axis=0).T)
    assert np.all(steps >= 3.0 - 1e-6) and np.all(steps < 3.0 + 0.21)  # the dataset's spacing rule
    # it ends on the west exit's lane (local y = +1.75, i.e. ego x = 21.75), west of the exit's start (8 m)
    assert west[-1, 0] == pytest.approx(20.0 + LANE_M, abs=0.05)
    assert west[-1, 1] - LANE_M > 8.0
    assert alt.summary()["n_with_alternatives"] == 1


def test_no_alternatives_once_turning_inside_the_junction_or_for_a_badly_fitting_drive():
    j = [_t_junction()]
    gt = _right_turn_truth(-20.0)[None]
    pose = np.array([[LANE_M, -20.0]])
    turned = alternative_futures(j, gt, pose, np.array([np.pi / 2 - np.deg2rad(15)]), 3.0)
    assert not turned.valid.any()  # 15° off the approach road: already turning
    near = np.array([[LANE_M, -7.0]])  # inside the junction area
    assert not alternative_futures(j, _right_turn_truth(-7.0)[None], near, np.array([np.pi / 2]), 3.0).valid.any()
    # a drive that swerves 3.5 m through the junction, ending on the east lane: the taken exit's drawn path lies
    # 7 · 3.5 / 10 = 2.45 m from it (ADE), more than 1.5 m, so the sample gets no alternatives
    off = _right_turn_truth(-20.0)
    off[2:9, 0] -= 3.5
    only_8m = AlternativesConfig(turn_start_m=(8.0,))  # the quarter circle's own start
    bad = alternative_futures(j, off[None], pose, np.array([np.pi / 2]), 3.0, only_8m)
    assert not bad.valid.any() and bad.taken_fit_m[0] == pytest.approx(2.45, abs=0.1)
    bad = alternative_futures(j, off[None], pose, np.array([np.pi / 2]), 3.0)  # the best of the four starts
    assert not bad.valid.any() and 1.5 < bad.taken_fit_m[0] < 2.45
    loose = alternative_futures(j, off[None], pose, np.array([np.pi / 2]), 3.0, AlternativesConfig(max_fit_m=5.0))
    assert loose.valid.any()


def test_alternative_loss_terms_closed_form():
    b, k, h = 2, 3, 4
    modes = torch.zeros(b, k, h, 2)
    modes[:, 1] = 2.0  # mode 1: 2 m off in x and y from the origin (squared error 8 per waypoint)
    alt = torch.zeros(b, 2, h, 2)
    alt[:, 0] = 2.0  # the first alternative is mode 1 exactly
    alt[:, 1] = 3.0  # the second: nearest mode 1 again, 1 m off in x and y (2 per waypoint)
    valid = torch.tensor([[True, True], [True, False]])
    prior = torch.log(torch.tensor([[0.5, 0.25, 0.25]] * b))
    out = {
        "prior_logits": prior,
        "posterior_logits": prior.clone(),
        "modes_xy": modes,
        "modes_sigma": torch.ones(b, k, h, 2),
        "modes_rho": torch.zeros(b, k, h),
    }
    y = torch.zeros(b, h, 2)
    cfg = LossConfig(alt_wta_weight=1.0, alt_prior_weight=0.5)
    hidden = torch.tensor([True, False])
    total, terms = tridentnet_loss(out, y, cfg, 1.0, route_hidden=hidden, alternatives=(alt, valid))
    assert terms["alt_wta"].item() == pytest.approx((0.0 + 2.0 + 0.0) / b)  # summed per sample, mean over B
    # route hidden only in sample 0: its two alternatives' nearest mode is 1, p = 0.25
    assert terms["alt_prior"].item() == pytest.approx(2 * -np.log(0.25) / b, rel=1e-6)
    _, base = tridentnet_loss(out, y, LossConfig(), 1.0, route_hidden=hidden)
    expected = base["loss"].item() + terms["alt_wta"].item() + 0.5 * terms["alt_prior"].item()
    assert total.item() == pytest.approx(expected, rel=1e-6)
    # a floor of 0.3: only modes below it are pushed, by log 0.3 − log p; 0.2 leaves p = 0.25 alone
    _, floored = tridentnet_loss(
        out, y, replace(cfg, alt_prior_floor=0.3), 1.0, route_hidden=hidden, alternatives=(alt, valid)
    )
    assert floored["alt_prior"].item() == pytest.approx(2 * (np.log(0.3) - np.log(0.25)) / b, rel=1e-5)
    _, floored = tridentnet_loss(
        out, y, replace(cfg, alt_prior_floor=0.2), 1.0, route_hidden=hidden, alternatives=(alt, valid)
    )
    assert floored["alt_prior"].item() == 0.0
    with pytest.raises(ConfigError, match="alt_prior_floor"):
        LossConfig(alt_prior_floor=0.0)
    _, val = tridentnet_loss(out, y, cfg, 1.0)  # validation batches carry no alternatives: no such terms
    assert "alt_wta" not in val and val["loss"].item() == pytest.approx(base["loss"].item())


def test_dataset_alternatives_cli_and_training_with_them(small_world, built_dataset, tmp_path, capsys):
    import shutil

    data = tmp_path / "ds"
    shutil.copytree(built_dataset, data)
    reader = DatasetReader(data)
    with pytest.raises(TridentnetError, match="dataset alternatives"):
        load_alternatives(reader, "train")
    png = tmp_path / "alt.png"
    argv = ["dataset", "alternatives", "--data", str(data), "--world", str(small_world), "--png", str(png)]
    assert main([*argv, "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "alternative futures" in printed
    import cv2

    figure = cv2.imread(str(png))
    assert figure is not None and figure.shape[0] >= 400 and figure.shape[1] >= 400
    assert alternatives_current(data)
    xy, valid = load_alternatives(reader, "train")
    n = len(reader.split("train"))
    assert xy.shape == (n, 3, reader.horizon, 2) and valid.shape == (n, 3)
    assert valid.sum() > 0  # the small world's junctions give some samples other exits
    assert np.all(xy[~valid] == 0)
    # each valid alternative starts ahead of the vehicle, S metres (the dataset's rule) from it
    first = np.hypot(*xy[valid][:, 0].T)
    assert np.all(first >= reader.spacing_m - 1e-4) and np.all(first < reader.spacing_m + 0.25)
    run = tmp_path / "run"
    settings = (
        "train.epochs=1",
        "data.max_val_samples=16",
        "data.val_split=test",  # the small world's alternatives lie in its last training drive, else held out
        "data.alternatives=true",
        "loss.alt_wta_weight=1.0",
        "loss.alt_prior_weight=0.1",
        "data.route_dropout_p=0.5",
    )
    argv = ["train", "--data", str(data), "--out", str(run), "--quiet"]
    for s in settings:
        argv += ["--set", s]
    assert main(argv) == 0
    epoch = json.loads((run / "history.json").read_text())[0]
    assert epoch["train"]["alt_wta"] > 0 and np.isfinite(epoch["train"]["alt_prior"])
    # the loss terms without the alternatives are refused before training starts
    refused = ["train", "--data", str(data), "--out", str(tmp_path / "r2"), "--quiet", "--set", "loss.alt_wta_weight=1"]
    assert main(refused) != 0
    # a file written for another build of the dataset is refused
    with np.load(data / ALTERNATIVES_FILE) as z:
        arrays = {k: z[k] for k in z.files}
    record = json.loads(bytes(arrays["record_json"]).decode())
    record["content_sha256"] = "0" * 64
    arrays["record_json"] = np.frombuffer(json.dumps(record).encode(), dtype=np.uint8)
    (data / ALTERNATIVES_FILE).write_bytes(npz_bytes(arrays))
    with pytest.raises(InputFileError, match="content hash"):
        load_alternatives(reader, "train")
    assert not alternatives_current(data)  # the demo writes them again
