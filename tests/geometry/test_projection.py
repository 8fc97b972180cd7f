"""The local metric frame: lat/lon ↔ metres round trips and the meridian arc computed independently."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from tridentnet.geometry.projection import LocalProjection

WGS84_A_M = 6378137.0
WGS84_F = 1 / 298.257223563


def meridian_arc_m(lat0_deg: float, lat1_deg: float) -> float:
    """Length along the meridian between two latitudes on the WGS84 ellipsoid (numerical integral)."""
    e2 = WGS84_F * (2 - WGS84_F)

    def radius(phi: float) -> float:
        return WGS84_A_M * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5

    return quad(radius, math.radians(lat0_deg), math.radians(lat1_deg))[0]


@pytest.mark.parametrize("origin", [(32.8801, -117.2340), (-33.86, 151.2), (0.0, 0.0), (60.17, 24.94)])
def test_round_trip_within_20_km(origin):
    proj = LocalProjection(*origin)
    rng = np.random.default_rng(1)
    xy = rng.uniform(-20_000, 20_000, size=(200, 2))
    latlon = proj.to_latlon(xy)
    np.testing.assert_allclose(proj.to_local(latlon[:, 0], latlon[:, 1]), xy, atol=1e-6)
    np.testing.assert_allclose(proj.to_local(*origin), [0.0, 0.0], atol=1e-9)
    assert LocalProjection.from_dict(proj.to_dict()) == proj


@pytest.mark.parametrize("lat0", [0.0, 32.88, -45.0])
def test_north_is_plus_y_by_the_meridian_arc(lat0):
    proj = LocalProjection(lat0, 10.0)
    xy = proj.to_local(lat0 + 0.1, 10.0)  # on the central meridian: scale 1, so y is the arc length
    assert xy[0] == pytest.approx(0.0, abs=1e-6)
    assert xy[1] == pytest.approx(meridian_arc_m(lat0, lat0 + 0.1), abs=1e-3)


def test_east_is_plus_x_and_bad_origin_refused():
    proj = LocalProjection(32.88, -117.23)
    x, y = proj.to_local(32.88, -117.22)
    assert x > 900 and abs(y) < 5  # 0.01° of longitude ≈ 935 m at 32.9° N, slightly north of the tangent line
    with pytest.raises(ValueError, match="not a valid lat/lon"):
        LocalProjection(91.0, 0.0)
