"""The local metric frame: lat/lon (WGS84) ↔ metres (x east, y north) around a reference point.

A transverse Mercator projection centred on the reference (pyproj / PROJ): scale error below 1e-5 within
20 km of it, far inside the 0.1 % budget, and exact inverses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from pyproj import Transformer


@dataclass(frozen=True)
class LocalProjection:
    """lat/lon ↔ local metres around ``(origin_lat_deg, origin_lon_deg)``; stored with every graph/world."""

    origin_lat_deg: float
    origin_lon_deg: float
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.origin_lat_deg <= 90.0 and -180.0 <= self.origin_lon_deg <= 180.0):
            raise ValueError(f"origin ({self.origin_lat_deg}, {self.origin_lon_deg}) is not a valid lat/lon")
        proj = (
            f"+proj=tmerc +lat_0={self.origin_lat_deg!r} +lon_0={self.origin_lon_deg!r} +k=1 "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        object.__setattr__(self, "_fwd", Transformer.from_crs("EPSG:4326", proj, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(proj, "EPSG:4326", always_xy=True))

    def to_local(self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """lat, lon (degrees, same shape S) → local xy, shape S + (2,), metres."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        lon = np.asarray(lon_deg, dtype=np.float64)
        x, y = self._fwd.transform(lon, lat)
        return np.stack([np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)], axis=-1)

    def to_latlon(self, xy_local_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Local xy (..., 2), metres → (..., 2) of (lat, lon) degrees."""
        xy = np.asarray(xy_local_m, dtype=np.float64)
        lon, lat = self._inv.transform(xy[..., 0], xy[..., 1])
        return np.stack([np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)], axis=-1)

    def to_dict(self) -> dict[str, float]:
        return {"origin_lat_deg": self.origin_lat_deg, "origin_lon_deg": self.origin_lon_deg}

    @classmethod
    def from_dict(cls, d: dict[str, float]) -> LocalProjection:
        return cls(float(d["origin_lat_deg"]), float(d["origin_lon_deg"]))
