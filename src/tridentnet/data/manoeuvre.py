"""Manoeuvre labels derived from a sample's future path, for per-manoeuvre metrics.

The label looks at the heading along the densified future path from the current pose to the last
ground-truth waypoint (arc length ``s`` in metres, unwrapped yaw ψ(s) in radians), with
Δψ(s) = ψ(s) − ψ(0) and Δψ_end its value at the horizon's end:

1. ``u_turn`` (3)  if |Δψ_end| ≥ 150°;
2. ``left`` (1) / ``right`` (2)  if |Δψ_end| ≥ 45° and the turn is sharp: somewhere along the path the heading
   changes by ≥ 40° in the direction of Δψ_end within a 15 m stretch (an intersection turn, radius ≲ 20 m);
   left for Δψ_end > 0 (counter-clockwise), right otherwise;
3. ``straight`` (0)  if max_s |Δψ(s)| < 15°;
4. ``curve`` (4)  otherwise (a gradual bend, a turn spread over a long arc, or an S-bend).
"""

from __future__ import annotations

import math

import numpy as np

STRAIGHT = 0
LEFT = 1
RIGHT = 2
U_TURN = 3
CURVE = 4

#: id → name, as in docs/architecture.md.
MANOEUVRE_NAMES: tuple[str, ...] = ("straight", "left", "right", "u_turn", "curve")

STRAIGHT_MAX_DEG = 15.0
TURN_MIN_DEG = 45.0
U_TURN_MIN_DEG = 150.0
SHARP_WINDOW_M = 15.0
SHARP_MIN_DEG = 40.0


def label_manoeuvre(s_m: np.ndarray, yaw_rad: np.ndarray) -> int:
    """Manoeuvre id of a future path.

    Args:
        s_m: (M,) arc length from the current pose along the future, metres, non-decreasing, s_m[0] = 0.
        yaw_rad: (M,) heading along the future, radians, unwrapped (continuous, no 2π jumps).

    Returns:
        One of STRAIGHT, LEFT, RIGHT, U_TURN, CURVE.
    """
    s = np.asarray(s_m, dtype=np.float64)
    dpsi = np.asarray(yaw_rad, dtype=np.float64) - float(yaw_rad[0])
    end = float(dpsi[-1])
    if abs(end) >= math.radians(U_TURN_MIN_DEG):
        return U_TURN
    if abs(end) >= math.radians(TURN_MIN_DEG):
        # largest heading change, signed like the net turn, over any stretch of at most SHARP_WINDOW_M
        j = np.searchsorted(s, s + SHARP_WINDOW_M, side="right") - 1
        change = (dpsi[j] - dpsi) * math.copysign(1.0, end)
        if float(change.max()) >= math.radians(SHARP_MIN_DEG):
            return LEFT if end > 0 else RIGHT
    if float(np.abs(dpsi).max()) < math.radians(STRAIGHT_MAX_DEG):
        return STRAIGHT
    return CURVE
