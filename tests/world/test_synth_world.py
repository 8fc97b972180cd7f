"""The synthetic world: determinism, road geometry facts, drives on the map and in the right lane, OSM read-back,
the CLI."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tridentnet.cli import main
from tridentnet.scene.classes import DRIVABLE_CLASSES, LANE_MARKING, ROAD, SIDEWALK, VEGETATION
from tridentnet.world.dynamics import arc_length_m, curvature_per_m
from tridentnet.world.format import World
from tridentnet.world.synth import generate_world, synthesize_world
from tridentnet.world.synth.presets import get_preset
from tridentnet.world.synth.semantic_raster import rasterize


@pytest.fixture(scope="module")
def small():
    return generate_world("small", seed=0)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_gives_identical_bytes_and_another_seed_differs(tmp_path):
    a = _files(synthesize_world(tmp_path / "a", "small", seed=3))
    b = _files(synthesize_world(tmp_path / "b", "small", seed=3))
    c = _files(synthesize_world(tmp_path / "c", "small", seed=4))
    assert sorted(a) == sorted(b)
    assert {"manifest.json", "roads.osm", "semantic.png", "semantic.json", "semantic_preview.png"} <= set(a)
    assert sum(k.startswith("drives/") for k in a) >= 6
    for k in a:
        assert a[k] == b[k], k
    assert a["roads.osm"] != c["roads.osm"] and a["semantic.png"] != c["semantic.png"]


def test_road_geometry_facts(small):
    net = small.network
    streets = [r for r in net.roads if r.kind != "ring"]
    widths = np.array([r.lane_width_m for r in net.roads])
    assert widths.min() >= 3.0 and widths.max() <= 3.7
    # every generated curve has a radius of 15-150 m, and no centre line is tighter than 15 m
    assert net.curve_radii_m and min(net.curve_radii_m) >= 15.0 and max(net.curve_radii_m) <= 150.0
    assert any(r <= 40.0 for r in net.curve_radii_m) and any(r >= 60.0 for r in net.curve_radii_m)
    tightest = min(1.0 / max(np.abs(curvature_per_m(r.centre_xy_m, 2.0)).max(), 1e-9) for r in net.roads)
    assert tightest >= 15.0 * 0.95
    # the roundabout: a one-way ring of 3+ pieces through ring nodes, all at its radius
    rb = net.roundabout
    assert rb is not None and 15.0 <= rb.radius_m <= 25.0 and len(rb.junction_ids) >= 3
    ring = [r for r in net.roads if r.kind == "ring"]
    assert len(ring) == len(rb.junction_ids) and all(r.oneway for r in ring)
    for r in ring:
        assert np.allclose(np.hypot(*(r.centre_xy_m - rb.centre_xy_m).T), rb.radius_m, atol=1e-6)
        # counter-clockwise (right-hand traffic): positive curvature
        assert np.all(curvature_per_m(r.centre_xy_m) > 0)
    assert sum(r.oneway for r in streets) >= 2
    assert any(r.oneway and r.lanes == 1 for r in streets) or any(r.oneway and r.lanes == 2 for r in streets)
    degree = Counter(net.degree(j.id) for j in net.junctions if j.kind == "intersection")
    assert degree[3] >= 1 and degree[4] >= 1
    dead = [j for j in net.junctions if j.kind == "dead_end"]
    assert len(dead) >= 2 and all(net.degree(j.id) == 1 for j in dead)
    assert any(not r.marked for r in net.roads) and any(r.marked for r in net.roads)
    # non-orthogonal grid: the straight arms of 4-way crossings meet away from 90°
    off90 = []
    for j in net.junctions:
        if j.kind == "intersection" and net.degree(j.id) == 4:
            dirs = []
            for rid in net.incident_roads(j.id):
                c = net.roads[rid].centre_xy_m
                c = c if net.roads[rid].start == j.id else c[::-1]
                d = c[20] - c[0]
                dirs.append(np.arctan2(d[1], d[0]))
            dirs = np.sort(np.mod(dirs, 2 * np.pi))
            gaps = np.diff(np.concatenate([dirs, dirs[:1] + 2 * np.pi]))
            off90.append(np.abs(np.rad2deg(gaps) - 90.0).max())
    assert off90 and max(off90) >= 5.0


def test_semantic_map_classes_and_resolution(small):
    sm = small.semantic_map
    assert sm.resolution_m_per_px == 0.2 and sm.class_ids.dtype == np.uint8
    ids, n = np.unique(sm.class_ids, return_counts=True)
    share = dict(zip(ids.tolist(), (n / n.sum()).tolist(), strict=True))
    for cls in (ROAD, LANE_MARKING, SIDEWALK, VEGETATION, 3):
        assert share.get(cls, 0.0) > 1e-4, cls
    # the map is north-up: pixel (0, 0) at (x_min, y_max), rows growing south
    m = sm.pixel_from_local
    assert m[0, 0] == pytest.approx(5.0) and m[1, 1] == pytest.approx(-5.0) and m[0, 1] == m[1, 0] == 0.0
    # a road centre point is road (or paint) in the map
    mid = [r.centre_xy_m[len(r.centre_xy_m) // 2] for r in small.network.roads]
    assert np.isin(sm.lookup(np.array(mid)), DRIVABLE_CLASSES).mean() >= 0.9


def test_drives_stay_on_the_road_of_the_map(small):
    clean = rasterize(small.network, small.preset, np.random.default_rng(0), noise=False)
    xy = np.concatenate([d.xy_m for d in small.drives])
    assert np.isin(clean.lookup(xy), DRIVABLE_CLASSES).mean() >= 0.999
    # with the automatic-map noise (wrong-label blobs) still nearly every pose
    assert np.isin(small.semantic_map.lookup(xy), DRIVABLE_CLASSES).mean() >= 0.97


def test_drives_keep_to_the_right_hand_lane_of_two_way_roads(small):
    net = small.network
    pts, road_of, tang = [], [], []
    for r in net.roads:
        c = r.centre_xy_m
        d = np.gradient(c, axis=0)
        pts.append(c)
        road_of.append(np.full(len(c), r.id))
        tang.append(d / np.hypot(*d.T)[:, None])
    pts, road_of, tang = np.concatenate(pts), np.concatenate(road_of), np.concatenate(tang)
    tree = cKDTree(pts)
    junction_xy = np.array([j.xy_m for j in net.junctions])
    checked = right = 0
    for drv in small.drives:
        near_junction = np.min(np.hypot(*(drv.xy_m[:, None, :] - junction_xy[None]).transpose(2, 0, 1)), axis=1)
        dist, idx = tree.query(drv.xy_m)
        for k in np.flatnonzero(near_junction > 20.0):
            road = net.roads[road_of[idx[k]]]
            if road.oneway:
                continue
            heading = np.array([np.cos(drv.yaw_rad[k]), np.sin(drv.yaw_rad[k])])
            t = tang[idx[k]] * np.sign(tang[idx[k]] @ heading)  # tangent in the direction of travel
            left = np.array([-t[1], t[0]]) @ (drv.xy_m[k] - pts[idx[k]])
            checked += 1
            right += -road.lane_width_m < left < -0.5 * road.lane_width_m + 0.6 and abs(t @ heading) > 0.95
    assert checked > 300
    assert right / checked >= 0.99


def test_drive_dynamics_limits_and_destinations(small):
    for d in small.drives:
        dt = np.diff(d.t_s)
        assert np.allclose(dt, 0.1)
        assert d.speed_mps[0] == 0.0 and d.speed_mps[-1] == 0.0
        assert d.speed_mps.max() <= 8.0 + 1e-9
        assert np.abs(np.diff(d.speed_mps) / dt).max() <= 1.5 + 0.05
        assert np.hypot(*(d.xy_m[-1] - d.destination_xy_m)) < 0.5
        assert np.all(np.abs(d.yaw_rad) <= np.pi)
        err = np.hypot(*(d.gps_xy_m - d.xy_m).T)
        assert 0.2 < np.sqrt(np.mean(err**2)) < 5.0
        assert np.abs(np.diff(err)).max() < 0.6  # drifts, does not jump
    moving = sum(int(np.sum(d.speed_mps > 0.2)) for d in small.drives)
    assert len(small.drives) >= 6 and 300 <= moving <= 3000
    assert sum(d.manoeuvres.count("u_turn") for d in small.planned) >= 1
    # some drives halt on the way (stop signs, red lights) for 2-5 s, where their plan says
    halted = 0
    for d, plan in zip(small.drives, small.planned, strict=True):
        s = arc_length_m(d.xy_m)
        inner = np.flatnonzero((d.speed_mps < 1e-6) & (s > 1.0) & (s < s[-1] - 1.0))
        assert (len(inner) > 0) == (len(plan.stops_s_m) > 0)
        if len(inner):
            halted += 1
            assert 20 <= len(inner) <= 51 * len(plan.stops_s_m)
            assert np.abs(s[inner][:, None] - np.array(plan.stops_s_m)[None]).min(axis=1).max() < 0.5
    assert halted >= 1


def test_manoeuvres_are_balanced_on_the_campus_network():
    from tridentnet.world.synth import _rng
    from tridentnet.world.synth.drives import plan_drives
    from tridentnet.world.synth.road_network import build_road_network

    preset = get_preset("campus")
    net = build_road_network(preset, _rng(0, 0))
    planner, planned = plan_drives(net, preset, _rng(0, 1))
    c = Counter(m for d in planned for m in d.manoeuvres)
    trio = np.array([c["left"], c["right"], c["straight"]])
    assert trio.sum() >= 30
    assert trio.min() / trio.sum() >= 0.25 and trio.max() / trio.sum() <= 0.42
    assert c["u_turn"] >= 2
    # the labels agree with the heading change driven through each intersection (15 m before vs after it)
    agree = total = 0
    for d in planned:
        s = arc_length_m(d.path_xy_m)
        labels = iter(d.manoeuvres)
        for a, b in zip(d.edges[:-1], d.edges[1:], strict=True):
            node = planner.edges[a].head
            kind = planner.kind[node]
            if kind == "ring" and (
                net.roads[planner.edges[b].road].kind == "ring" or net.roads[planner.edges[a].road].kind != "ring"
            ):
                continue  # a roundabout passage has one label, at its exit
            label = next(labels)
            if kind != "intersection":
                continue
            k = int(np.argmin(np.hypot(*(d.path_xy_m - net.junctions[node].xy_m).T)))

            def heading(s0, s1, d=d, s=s):
                p0 = [np.interp(s0, s, d.path_xy_m[:, 0]), np.interp(s0, s, d.path_xy_m[:, 1])]
                p1 = [np.interp(s1, s, d.path_xy_m[:, 0]), np.interp(s1, s, d.path_xy_m[:, 1])]
                return np.arctan2(p1[1] - p0[1], p1[0] - p0[0])

            turn = np.rad2deg(
                (heading(s[k] + 14, s[k] + 18) - heading(s[k] - 18, s[k] - 14) + np.pi) % (2 * np.pi) - np.pi
            )
            driven = "straight" if abs(turn) < 35.0 else ("left" if turn > 0 else "right")
            total += 1
            agree += driven == label
    assert total >= 30 and agree / total >= 0.95


def test_osm_file_reads_back_through_the_global_plan(small, tmp_path):
    from tridentnet.globalplan import load_road_graph
    from tridentnet.globalplan.osm_reader import CROSSING, SIGNAL, STOP, read_drivable_ways

    root = synthesize_world(tmp_path / "w", "small", seed=0)
    world = World(root)
    graph = load_road_graph(world.osm_path, world.projection)
    net = small.network
    st = graph.stats()
    assert st["ways"] == len(net.roads) and st["skipped_ways"] == 0 and st["scc"] == 1
    assert st["drivable_km"] == pytest.approx(sum(r.length_m for r in net.roads) / 1000.0, rel=0.02)
    n_signals = sum(j.kind == "intersection" and j.control == "signals" for j in net.junctions)
    n_stops = sum(j.kind == "intersection" and j.control == "stop" for j in net.junctions)
    flags = graph.node_flags
    assert int(np.sum((flags & SIGNAL) > 0)) == n_signals and int(np.sum((flags & STOP) > 0)) == n_stops
    tree = ET.parse(world.osm_path).getroot()
    n_crossings = sum(1 for n in tree.iter("tag") if n.get("k") == "highway" and n.get("v") == "crossing")
    assert n_crossings >= 4
    data = read_drivable_ways(world.osm_path)  # crossing nodes lie inside ways, not at graph nodes
    assert sum(1 for f in data.node_flags.values() if f & CROSSING) == n_crossings
    ways = tree.findall("way")
    tags = [{t.get("k"): t.get("v") for t in w.findall("tag")} for w in ways]
    assert all({"highway", "name", "lanes"} <= set(t) for t in tags)
    assert sum(t.get("oneway") == "yes" for t in tags) == sum(r.oneway for r in net.roads)
    assert sum(t.get("junction") == "roundabout" for t in tags) == len(net.roundabout.junction_ids)
    # imperfect geometry: OSM nodes lie 0.5-3 m (+ simplification) off the true centre lines, never on them
    nodes = {int(n.get("id")): (float(n.get("lat")), float(n.get("lon"))) for n in tree.findall("node")}
    offsets = []
    for w, road in zip(ways, net.roads, strict=True):
        ll = np.array([nodes[int(nd.get("ref"))] for nd in w.findall("nd")])
        xy = world.projection.to_local(ll[:, 0], ll[:, 1])
        d, _ = cKDTree(road.centre_xy_m).query(xy)
        offsets.append(np.median(d))
        assert d.max() <= 3.0 + 1.6
        assert len(xy) < 0.5 * len(road.centre_xy_m)  # simplified node geometry
    assert np.median(offsets) > 0.4


def test_cli_world_synth_end_to_end(tmp_path, capsys):
    out = tmp_path / "world"
    assert main(["world", "synth", "--out", str(out), "--preset", "small", "--seed", "1"]) == 0
    world = World(out)
    assert world.manifest.source == "synthetic" and world.manifest.extra["seed"] == 1
    drives = world.drives()
    assert len(drives) == len(world.manifest.drives) >= 6
    assert world.semantic_map.world_id == world.manifest.world_id
    for d in drives:
        assert np.allclose(d.destination_xy_m, d.xy_m[-1], atol=0.5)
    assert f"{out}: synthetic world" in capsys.readouterr().out


def test_cli_unknown_preset_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "w"
    assert main(["world", "synth", "--out", str(out), "--preset", "metropolis"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "metropolis" in err and "small" in err and "campus" in err
    assert not out.exists()


def test_origin_places_the_osm_around_it_and_bad_origins_are_refused(tmp_path, capsys):
    from tridentnet.globalplan import load_road_graph

    out = tmp_path / "pgh"
    assert main(["world", "synth", "--out", str(out), "--origin", "40.4418,-80.0129"]) == 0
    world = World(out)
    assert (world.manifest.origin_lat_deg, world.manifest.origin_lon_deg) == (40.4418, -80.0129)
    root = ET.parse(world.osm_path).getroot()
    lat = np.array([float(n.get("lat")) for n in root.findall("node")])
    lon = np.array([float(n.get("lon")) for n in root.findall("node")])
    assert np.abs(lat - 40.4418).max() < 0.005 and np.abs(lon + 80.0129).max() < 0.005
    # the same roads as at the default origin: junctions land within the OSM offsets of the true ones
    net = generate_world("small", seed=0).network
    graph = load_road_graph(world.osm_path, world.projection)
    d, _ = cKDTree(graph.node_xy_m).query(np.array([j.xy_m for j in net.junctions]))
    assert d.max() <= 3.0 + 1e-3
    capsys.readouterr()
    for bad in ("91,3", "north,west", "1,2,3"):
        assert main(["world", "synth", "--out", str(tmp_path / "x"), "--origin", bad]) == 2
        assert "--origin" in capsys.readouterr().err


@pytest.mark.slow
def test_campus_yields_enough_h10_s3_samples():
    from tridentnet.world.synth import _rng
    from tridentnet.world.synth.drives import plan_drives
    from tridentnet.world.synth.road_network import build_road_network

    preset = get_preset("campus")
    net = build_road_network(preset, _rng(0, 0))
    _, planned = plan_drives(net, preset, _rng(0, 1))
    x0, y0, x1, y1 = net.bounds_m
    assert 1500 <= x1 - x0 <= 2200 and 1500 <= y1 - y0 <= 2200
    n = 0
    for d in planned:
        log = d.log
        s = arc_length_m(log.xy_m)
        for i in np.flatnonzero(log.speed_mps > 0.2):
            # the reference rule: densify the future to 0.2 m up to 60 m, keep points >= 3 m from the last kept
            ahead = (s >= s[i]) & (s <= s[i] + 60.0)
            fut = log.xy_m[ahead]
            sf = s[ahead] - s[i]
            if sf[-1] < 29.0:
                continue
            dense_s = np.arange(0.0, sf[-1], 0.2)
            dense = np.column_stack([np.interp(dense_s, sf, fut[:, 0]), np.interp(dense_s, sf, fut[:, 1])])
            last, kept = dense[0], 0
            j = 0
            while kept < 10:
                far = np.flatnonzero(np.hypot(*(dense[j:] - last).T) >= 3.0)
                if len(far) == 0:
                    break
                j += int(far[0])
                last = dense[j]
                kept += 1
            n += kept == 10
    assert n >= 9000
    # and through the dataset builder's own selection of samples
    build = pytest.importorskip("tridentnet.data.build")
    cfg = build.resolve_config("h10s3", None, None)
    n_built = sum(len(build.plan_drive_samples(d.log, i, cfg).frames) for i, d in enumerate(planned))
    assert n_built >= 9000
