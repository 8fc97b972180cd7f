"""Real recordings → worlds: import time and what each shared source yields (drives, km, hours, samples).

For every source in ``../shared/data`` (MONA-East, MONA-West, SinD 7281 and 8101 via ``world import
commonroad``; INTERACTION DR_USA_Intersection_EP0 via ``world import interaction``): the import's wall time, the
drives, km and hours of driving, the tracks used and skipped by reason, the classes mapped, the time step used,
the fraction of drives whose first GPS pose routes to their destination on the world's ``roads.osm``, and the
number of H10-S3 and H15-S2 samples by the dataset builder's own rule (``plan_drive_samples``: the frames that
become samples, without rendering their images). Machine load (``os.getloadavg``) is recorded beside the times.
"""

from __future__ import annotations

import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from _common import SHARED_DATA, write_result
from tridentnet.data.build import plan_drive_samples, resolve_config
from tridentnet.errors import TridentnetError
from tridentnet.globalplan import Router, load_road_graph
from tridentnet.world.format import World
from tridentnet.world.importers.commonroad import import_commonroad
from tridentnet.world.importers.interaction import import_interaction


def describe(path: Path, seconds: float) -> dict:
    world = World(path)
    drives = world.drives()
    router = Router(load_road_graph(world.osm_path, world.projection))
    routed = 0
    for d in drives:
        try:
            router.route(d.gps_xy_m[0], d.destination_xy_m, float(d.gps_yaw_rad[0]))
            routed += 1
        except TridentnetError:
            pass
    samples = {}
    for preset in ("h10s3", "h15s2"):
        cfg = resolve_config(preset, None, None)
        samples[preset] = int(sum(len(plan_drive_samples(d, i, cfg).frames) for i, d in enumerate(drives)))
    extra = world.manifest.extra
    return {
        "import_s": round(seconds, 1),
        "drives": len(drives),
        "km": round(sum(float(np.sum(np.hypot(*np.diff(d.xy_m, axis=0).T))) for d in drives) / 1000.0, 1),
        "hours": round(sum(float(d.t_s[-1]) for d in drives) / 3600.0, 2),
        "tracks_used_by_type": extra["tracks_used_by_type"],
        "tracks_skipped": extra["tracks_skipped"],
        "classes_mapped": world.manifest.classes_mapped,
        "frame": extra["frame"],
        "dt_s": extra["dt_s"],
        "dt_declared_s": extra.get("dt_declared_s"),
        "first_pose_routed_fraction": round(routed / max(len(drives), 1), 3),
        "samples": samples,
        "map_px": list(world.semantic_map.class_ids.shape),
    }


def main() -> None:
    cr = SHARED_DATA / "commonroad"
    ia = SHARED_DATA / "interaction" / "DR_USA_Intersection_EP0"
    figures: dict = {"load_average_1_5_15": list(os.getloadavg()), "cpu_count": os.cpu_count(), "sources": {}}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in ("MONA-East", "MONA-West", "SinD"):
            t0 = time.perf_counter()
            results = import_commonroad([cr / name], Path(tmp) / name, progress=False)
            dt = time.perf_counter() - t0
            for r in results:
                figures["sources"][f"commonroad/{r.name}"] = describe(r.path, dt / len(results))
                print(r.name, figures["sources"][f"commonroad/{r.name}"], flush=True)
        t0 = time.perf_counter()
        r = import_interaction(
            [ia / "vehicle_tracks_000.csv"], ia / "DR_USA_Intersection_EP0.osm", Path(tmp) / "ep0", progress=False
        )
        figures["sources"]["interaction/DR_USA_Intersection_EP0"] = describe(r.path, time.perf_counter() - t0)
    figures["load_average_after"] = list(os.getloadavg())
    figures["note"] = "2-core machine shared with other work: import times are under load (see load averages)"
    write_result("real_import", figures)


if __name__ == "__main__":
    main()
