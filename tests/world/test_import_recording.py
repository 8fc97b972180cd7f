"""The shared core of the recording importers: closed-form checks of its rules."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.errors import InputFileError
from tridentnet.world.importers.recording import (
    AgentTrack,
    MapLane,
    RecordingMap,
    SourceFrame,
    check_track,
    horizontal_crs,
    mark_lines,
    rear_axle_xy_m,
    resample_track,
    select_tracks,
)


def track(tid="1", atype="car", n=50, v=10.0, dt=0.1, yaw=0.0, length=None, is_ego=False):
    t = np.arange(n) * dt
    xy = np.column_stack([v * t * np.cos(yaw), v * t * np.sin(yaw)])
    return AgentTrack(tid, atype, t, xy, np.full(n, yaw), length_m=length, is_ego=is_ego)


def test_rear_axle_behind_the_box_centre():
    yaw = np.deg2rad(30.0)
    for atype, frac in (("car", 0.3), ("truck", 0.25), ("bus", 0.25)):
        tr = track(atype=atype, yaw=yaw, length=8.0)
        back = frac * 8.0 * np.array([np.cos(yaw), np.sin(yaw)])
        np.testing.assert_allclose(rear_axle_xy_m(tr), tr.xy_m - back)
    np.testing.assert_array_equal(rear_axle_xy_m(track(length=None)), track().xy_m)  # unknown length: as is


def test_track_selection():
    parked = track("p", v=0.0)
    parked.xy_m = parked.xy_m + np.random.default_rng(0).normal(0, 0.3, parked.xy_m.shape)  # jitter ≪ 2 m
    short = track("s", n=15)  # 14 m
    ego = track("e", "other", is_ego=True)
    tracks = [track("c"), track("t", "truck"), track("m", "motorcycle"), parked, short, ego]
    sel = select_tracks(tracks, "vehicles", 20.0)
    assert [t.track_id for t in sel.used] == ["c", "t", "e"]
    assert sel.skipped == {"type motorcycle": 1, "parked": 1, "shorter than 20 m": 1}
    assert [t.track_id for t in select_tracks(tracks, "ego", 20.0).used] == ["e"]


def test_bad_tracks_name_the_file(tmp_path):
    tr = track()
    tr.source_file = tmp_path / "rec.xml"
    tr.t_s[10] = tr.t_s[9]
    with pytest.raises(InputFileError, match=r"rec\.xml: track 1: time does not increase \(0\.900 s then 0\.900 s\)"):
        check_track(tr)
    tr = track()
    tr.xy_m[3, 1] = np.nan
    with pytest.raises(InputFileError, match="NaN"):
        check_track(tr)


def test_sparse_tracks_resampled_without_cutting_corners():
    """A 10 m-radius circle at 5 m/s sampled every 0.5 s (SinD): the 10 Hz poses stay within 3 cm of the circle
    (makima), where straight segments between the samples cut inside by up to 7.8 cm; a stop does not
    overshoot."""
    t = np.arange(0.0, 6.01, 0.5)
    ang = 0.5 * t
    xy = 10.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    t10, xy10, _, speed = resample_track(t, xy, ang + np.pi / 2)
    np.testing.assert_allclose(np.diff(t10), 0.1, atol=1e-9)
    r = np.hypot(*xy10.T)
    assert np.max(np.abs(r - 10.0)) < 0.03 and np.median(np.abs(speed[1:-1] - 5.0)) < 0.1
    stop_t = np.arange(12) * 0.5
    stop_x = np.concatenate([np.linspace(0.0, 20.0, 6), np.full(6, 20.0)])
    xs = resample_track(stop_t, np.column_stack([stop_x, 0 * stop_x]), 0 * stop_x)[1][:, 0]
    assert xs.max() <= 20.0 + 1e-9 and np.all(np.diff(xs) >= -1e-9)
    dense = np.arange(0.0, 6.0, 0.1)  # dense sources stay linear (exact on their own samples)
    xy_d = 10.0 * np.column_stack([np.cos(0.5 * dense), np.sin(0.5 * dense)])
    np.testing.assert_allclose(resample_track(dense, xy_d, dense)[1], xy_d, atol=1e-9)


def test_marks_classes_and_frames():
    assert mark_lines("unknown") == [] and mark_lines("none") == []
    assert mark_lines("dashed") == [(0.0, True, False)] and mark_lines("broad_solid") == [(0.0, False, True)]
    assert mark_lines("solid_dashed") == [(0.15, False, False), (-0.15, True, False)]
    lane = MapLane("1", np.array([[0.0, 3.5], [10.0, 3.5]]), np.array([[0.0, 0.0], [10.0, 0.0]]))
    assert RecordingMap(lanes={"1": lane}).classes_mapped() == ["road"]  # unknown marks: lane marking unknown
    lane.left_mark = "none"  # known: no paint
    mapped = RecordingMap(lanes={"1": lane}, vegetation_xy_m=[]).classes_mapped()
    assert mapped == ["road", "lane_marking", "vegetation"]
    assert horizontal_crs("+proj=tmerc +lat_0=48 +geoidgrids=egm96_15.gtx +vunits=m +no_defs") == (
        "+proj=tmerc +lat_0=48 +no_defs"
    )
    local = SourceFrame(None, [100.0, 50.0])
    np.testing.assert_array_equal(local.to_local(np.array([[3.0, 4.0]])), [[3.0, 4.0]])
    geo = SourceFrame("+proj=tmerc +lat_0=48.17 +lon_0=11.59 +k=1 +datum=WGS84 +units=m", [200.0, -300.0])
    np.testing.assert_allclose(geo.to_local(np.array([[200.0, -300.0]])), [[0.0, 0.0]], atol=0.01)  # the centre
    assert abs(geo.rotation_rad) < 1e-3  # the tmerc's convergence 200 m off its meridian is tiny
