"""Streaming OSM reader (pyosmium): the drivable ways of a file, their node geometry and driving-relevant node tags.

Private to the global plan: :func:`read_drivable_ways` is called by :func:`tridentnet.globalplan.load_road_graph`.
Reads ``.osm`` (XML), ``.osm.bz2``, ``.osm.gz`` and ``.osm.pbf``; the format is sniffed from the first bytes, so a
misnamed file is still read and a file that is not OSM is refused with one clear line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import osmium

from tridentnet.errors import InputFileError, require_file

#: ``highway`` values a car may drive on.
DRIVABLE_HIGHWAYS: frozenset[str] = frozenset(
    {
        "motorway", "trunk", "primary", "secondary", "tertiary",
        "motorway_link", "trunk_link", "primary_link", "secondary_link", "tertiary_link",
        "unclassified", "residential", "living_street", "service", "road",
    }
)  # fmt: skip
_NO_ACCESS = frozenset({"no", "private"})
_ONEWAY_FORWARD = frozenset({"yes", "true", "1"})
_ONEWAY_BACKWARD = frozenset({"-1", "reverse"})
_ONEWAY_NO = frozenset({"no", "false", "0"})

#: Node flag bits (``RoadGraph.node_flags``, ``Route.polyline_flags``).
CROSSING = 1
SIGNAL = 2
STOP = 4
GIVE_WAY = 8
_NODE_FLAG_OF_HIGHWAY = {"crossing": CROSSING, "traffic_signals": SIGNAL, "stop": STOP, "give_way": GIVE_WAY}


@dataclass
class DrivableWay:
    """One drivable OSM way, oriented in its direction of travel when it is one-way.

    Attributes:
        way_id: OSM way id.
        node_ids: (k,) int64 OSM node ids in travel order (reversed for ``oneway=-1``).
        lat_deg: (k,) float64 latitudes, degrees.
        lon_deg: (k,) float64 longitudes, degrees.
        oneway: True when the way may be driven only from ``node_ids[0]`` towards ``node_ids[-1]``.
        highway: the ``highway`` tag value.
    """

    way_id: int
    node_ids: npt.NDArray[np.int64]
    lat_deg: npt.NDArray[np.float64]
    lon_deg: npt.NDArray[np.float64]
    oneway: bool
    highway: str


@dataclass
class OsmDrivableData:
    """What :func:`read_drivable_ways` found in a file."""

    ways: list[DrivableWay] = field(default_factory=list)
    node_flags: dict[int, int] = field(default_factory=dict)  # OSM node id -> flag bits
    skipped_ways: int = 0  # drivable ways that reference nodes missing from the file, or have < 2 distinct nodes


def is_drivable(tags: osmium.osm.TagList) -> bool:
    """True for a way a car may drive on (see ``DRIVABLE_HIGHWAYS``, ``area``, ``access`` rules)."""
    if tags.get("highway") not in DRIVABLE_HIGHWAYS:
        return False
    if tags.get("area") == "yes":
        return False
    return all(tags.get(key) not in _NO_ACCESS for key in ("access", "motor_vehicle", "motorcar"))


def oneway_direction(tags: osmium.osm.TagList) -> int:
    """+1 one-way forward, -1 one-way backward, 0 two-way (``oneway``, roundabouts and motorways)."""
    value = tags.get("oneway")
    if value in _ONEWAY_FORWARD:
        return 1
    if value in _ONEWAY_BACKWARD:
        return -1
    if value in _ONEWAY_NO:
        return 0
    if tags.get("junction") in ("roundabout", "circular") or tags.get("highway") == "motorway":
        return 1
    return 0


def _sniff_format(path: Path) -> str:
    """pyosmium format string from the file's first bytes: 'osm', 'osm.bz2', 'osm.gz' or 'pbf'."""
    with path.open("rb") as fh:
        head = fh.read(64)
    if head.startswith(b"BZh"):
        return "osm.bz2"
    if head.startswith(b"\x1f\x8b"):
        return "osm.gz"
    stripped = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if stripped.startswith(b"<"):
        return "osm"
    if len(head) >= 4 and int.from_bytes(head[:4], "big") < 64 * 1024 and b"OSMHeader" in head:
        return "pbf"
    raise InputFileError(path, "not an OSM file (neither OSM XML, bz2/gz-compressed XML nor PBF)")


def read_drivable_ways(path: str | Path) -> OsmDrivableData:
    """Stream ``path`` once and collect its drivable ways with node locations.

    Only objects with a ``highway`` key reach Python (a pyosmium key filter), so large files stay fast.

    Raises:
        InputFileError: the file is missing, unreadable, or not OSM.
    """
    path = require_file(path, "OSM file")
    fmt = _sniff_format(path)
    data = OsmDrivableData()
    processor = (
        osmium.FileProcessor(osmium.io.File(str(path), fmt))
        .with_locations()
        .with_filter(osmium.filter.KeyFilter("highway"))
    )
    try:
        for obj in processor:
            if obj.is_node():
                flag = _NODE_FLAG_OF_HIGHWAY.get(obj.tags.get("highway", ""))
                if flag:
                    data.node_flags[obj.id] = flag
                continue
            if not obj.is_way() or not is_drivable(obj.tags):
                continue
            direction = oneway_direction(obj.tags)
            refs = obj.nodes
            if not all(n.location.valid() for n in refs):
                data.skipped_ways += 1
                continue
            if len({n.ref for n in refs}) < 2:  # a way cut down to one node by an extract: nothing to drive
                data.skipped_ways += 1
                continue
            ids = np.fromiter((n.ref for n in refs), dtype=np.int64, count=len(refs))
            lat = np.fromiter((n.location.lat for n in refs), dtype=np.float64, count=len(refs))
            lon = np.fromiter((n.location.lon for n in refs), dtype=np.float64, count=len(refs))
            if direction < 0:
                ids, lat, lon = ids[::-1].copy(), lat[::-1].copy(), lon[::-1].copy()
            data.ways.append(DrivableWay(obj.id, ids, lat, lon, direction != 0, obj.tags.get("highway")))
    except osmium.InvalidLocationError as exc:  # e.g. lat="NaN": a node coordinate libosmium cannot parse
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputFileError(path, f"invalid node coordinate ({reason})") from None
    except (RuntimeError, ValueError) as exc:  # libosmium parse errors; ValueError: e.g. id="x"
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputFileError(path, f"not a readable OSM file ({reason})") from None
    return data
