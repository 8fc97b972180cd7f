"""Episodes from drive logs: the trim of a recorded track that runs past the mapped road's end."""

from __future__ import annotations

import numpy as np

from tridentnet.closedloop import metrics as cm
from tridentnet.closedloop.harness import trim_log_to_map
from tridentnet.closedloop.vehicle import PACIFICA
from tridentnet.scene.classes import ROAD, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.world.format import DriveLog


def _road() -> cm.DrivableArea:
    """0.2 m/px, x ∈ [0, 100) m; road for |y| ≤ 5 m and 20 ≤ x ≤ 100 (it ends at x = 100: the map's edge)."""
    res = 0.2
    ys = 20.0 - res * np.arange(200)
    xs = res * np.arange(500)
    ids = np.where((np.abs(ys)[:, None] <= 5.0) & (xs[None, :] >= 20.0), ROAD, UNKNOWN).astype(np.uint8)
    return cm.DrivableArea.from_semantic_map(SemanticMap.north_up(ids, 0.0, 20.0, res), fill_holes_m=0.0)


def _log(x: np.ndarray, y: np.ndarray) -> DriveLog:
    n = len(x)
    xy = np.stack([x, y], -1)
    return DriveLog("d", 0.1 * np.arange(n) + 5.0, xy, np.zeros(n), np.full(n, 5.0), xy, np.zeros(n), xy[-1])


def test_a_track_running_past_both_ends_of_the_mapped_road_is_cut_where_the_footprint_is_on_it():
    x = np.arange(10.0, 110.0, 0.5)
    log, lead, trail = trim_log_to_map(_log(x, np.zeros_like(x)), _road())
    # Kept: rear corners at x − 1.127 ≥ 20 − 0.3 and front corners at x + 4.049 ≤ 100 + 0.3 (± half a pixel).
    tol = cm.DAC_TOLERANCE_M + 0.1
    assert 20.0 - tol <= log.xy_m[0, 0] - PACIFICA.rear_length_m <= 20.0 - tol + 0.5
    assert 100.0 + tol - 0.5 <= log.xy_m[-1, 0] + PACIFICA.front_length_m <= 100.0 + tol
    assert lead == int(np.searchsorted(x, log.xy_m[0, 0])) and trail == len(x) - lead - len(log.t_s)
    assert np.array_equal(log.destination_xy_m, log.xy_m[-1])
    assert log.t_s[0] == 0.0 and np.allclose(np.diff(log.t_s), 0.1)


def test_a_detour_off_the_road_inside_the_drive_is_kept():
    x = np.arange(30.0, 90.0, 0.5)
    y = np.where((x > 50) & (x < 60), 6.0, 0.0)  # 6 m left: the left corners 7.1 m out
    log = _log(x, y)
    cut, lead, trail = trim_log_to_map(log, _road())
    assert cut is log and lead == trail == 0


def test_the_expert_longest_stop_counts_waits_but_not_the_final_stop():
    from tridentnet.closedloop.harness import episode_from_drive

    # 20 m at 5 m/s, 12 s at a light, 20 m more, then 8 s standing at the destination.
    t = np.arange(0.0, 28.0 + 1e-9, 0.1)
    x = np.interp(t, [0.0, 4.0, 16.0, 20.0, 28.0], [0.0, 20.0, 20.0, 40.0, 40.0])
    log = _log(x, np.zeros_like(x))
    log.t_s[:] = t
    ep = episode_from_drive(log)
    # 0.5 m of progress takes 0.1 s at 5 m/s on either side of the wait.
    assert abs(ep.expert_longest_stop_s - 12.1) < 0.11


def test_a_track_ending_over_a_kerb_but_on_the_road_is_not_cut():
    x = np.arange(30.0, 90.0, 0.5)
    y = np.where(x > 80, 4.5, 0.0)  # the last 10 m with the rear axle on the road, the left corners 0.65 m out
    log = _log(x, y)
    cut, lead, trail = trim_log_to_map(log, _road())
    assert cm.corners_off_drivable(
        np.array([[x[-1] + PACIFICA.front_length_m, 4.5 + PACIFICA.width_m / 2]]), _road()
    ).all()  # the footprint is off the road at the end
    assert cut is log and lead == trail == 0
