"""Polylines: arc length along a path of points.

A polyline is an array (M, 2) of points in one metric frame (local or ego metres); its arc length at point i is
the summed length of the straight segments before it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def arc_length_m(xy_m: npt.ArrayLike) -> FloatArray:
    """Cumulative arc length along a polyline.

    Args:
        xy_m: (M, 2) points, metres, in any metric frame.

    Returns:
        (M,) float64 metres from the first point: 0 at the first, the polyline's length at the last
        (an empty array for M = 0).
    """
    p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(p))
    if len(p) > 1:
        np.cumsum(np.hypot(*np.diff(p, axis=0).T), out=out[1:])
    return out


def polyline_length_m(xy_m: npt.ArrayLike) -> float:
    """Total length in metres of a polyline (M, 2); 0 for fewer than two points."""
    s = arc_length_m(xy_m)
    return float(s[-1]) if len(s) else 0.0
