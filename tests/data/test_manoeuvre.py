"""Manoeuvre labels on closed-form paths."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from tridentnet.data.manoeuvre import CURVE, LEFT, MANOEUVRE_NAMES, RIGHT, STRAIGHT, U_TURN, label_manoeuvre
from tridentnet.geometry.polyline import arc_length_m

_spec = importlib.util.spec_from_file_location("mn_paths", Path(__file__).with_name("paths.py"))
paths = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paths)


def label(segments, start_yaw=0.7):
    xy, yaw = paths.path_from_segments(segments, start=(1.0, 2.0, start_yaw), step_m=0.2)
    return label_manoeuvre(arc_length_m(xy), yaw)


def test_names_and_ids():
    assert MANOEUVRE_NAMES == ("straight", "left", "right", "u_turn", "curve")
    assert (STRAIGHT, LEFT, RIGHT, U_TURN, CURVE) == (0, 1, 2, 3, 4)


@pytest.mark.parametrize(
    "segments, expected",
    [
        ([("line", 30.0)], STRAIGHT),
        ([("line", 10.0), ("arc", 200.0, 5.0), ("line", 5.0)], STRAIGHT),  # 5° drift
        ([("line", 10.0), ("arc", 9.0, 90.0), ("line", 8.0)], LEFT),  # intersection turn
        ([("line", 12.0), ("arc", 7.0, -90.0), ("line", 8.0)], RIGHT),
        ([("line", 5.0), ("arc", 12.0, 60.0), ("line", 12.0)], LEFT),  # a 60° turn at a skewed junction
        ([("line", 5.0), ("arc", 5.0, 180.0), ("line", 6.0)], U_TURN),
        ([("arc", 6.0, -170.0), ("line", 10.0)], U_TURN),
        ([("arc", 80.0, 25.0)], CURVE),  # gentle bend, 35 m
        ([("arc", 40.0, 57.0)], CURVE),  # 57° spread over 40 m: never 40° within 15 m
        ([("arc", 30.0, 30.0), ("arc", 30.0, -30.0)], CURVE),  # S-bend: net 0°, 30° deviation
    ],
)
def test_labels(segments, expected):
    got = label(segments)
    assert got == expected, MANOEUVRE_NAMES[got]
    # a mirror image swaps left and right, and the label does not depend on the start heading
    mirrored = [(s[0], s[1], -s[2]) if s[0] == "arc" else s for s in segments]
    swap = {LEFT: RIGHT, RIGHT: LEFT}
    assert label(mirrored, start_yaw=-2.9) == swap.get(expected, expected)


def test_unwrapped_heading_is_required_across_pi():
    """A straight path heading due west (yaw ≈ ±π) is straight when yaw is unwrapped."""
    yaw = np.unwrap(np.where(np.arange(50) % 2 == 0, np.pi - 1e-3, -np.pi + 1e-3))
    assert label_manoeuvre(np.arange(50) * 0.6, yaw) == STRAIGHT
