"""Closed-form test paths: straight segments and circular arcs, sampled densely with tangent yaw."""

from __future__ import annotations

import math

import numpy as np


def path_from_segments(segments, start=(0.0, 0.0, 0.0), step_m=0.1):
    """Poses along ("line", length_m) and ("arc", radius_m, angle_deg) pieces (angle > 0: left/CCW).

    Returns (xy (N, 2), yaw (N,) unwrapped), sampled every ``step_m`` of arc length.
    """
    x, y, yaw = start
    xs, ys, yaws = [x], [y], [yaw]
    for seg in segments:
        if seg[0] == "line":
            n = max(int(round(seg[1] / step_m)), 1)
            d = seg[1] / n
            for _ in range(n):
                x += d * math.cos(yaw)
                y += d * math.sin(yaw)
                xs.append(x), ys.append(y), yaws.append(yaw)
        else:
            r, ang = seg[1], math.radians(seg[2])
            length = r * abs(ang)
            n = max(int(round(length / step_m)), 1)
            sign = math.copysign(1.0, ang)
            cx, cy = x - sign * r * math.sin(yaw), y + sign * r * math.cos(yaw)
            yaw0 = yaw
            for k in range(1, n + 1):
                yaw = yaw0 + ang * k / n
                x = cx + sign * r * math.sin(yaw)
                y = cy - sign * r * math.cos(yaw)
                xs.append(x), ys.append(y), yaws.append(yaw)
    return np.column_stack([xs, ys]), np.asarray(yaws)
