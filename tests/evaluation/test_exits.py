"""Junction-exit metrics against closed forms on a hand-made T junction, junctions read from an OSM file written
here, and ``tridentnet evaluate --world`` end to end on the tiny run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tridentnet.evaluation import exits as ex
from tridentnet.evaluation.report import exits_markdown


def _t_junction() -> ex.Junction:
    """Node at the origin; outgoing edges west, east and south (the approach), centre lines from 8 m on."""
    t = np.arange(8.0, 61.0)
    zero = np.zeros_like(t)
    lines = [np.column_stack([-t, zero]), np.column_stack([t, zero]), np.column_stack([zero, -t])]
    dirs = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0]])
    return ex.Junction(0, np.zeros(2), lines, dirs, ["west", "east", "south"])


def _approach_sample(end_xy: tuple[float, float]) -> np.ndarray:
    """A ground truth (1, 10, 2) from (0, −17) up the approach and into the exit ending at ``end_xy``."""
    pts = np.vstack([np.column_stack([np.full(5, 1.7), np.linspace(-17, -4, 5)]), np.linspace([0, 0], end_xy, 6)[1:]])
    return pts[None]


def test_samples_approaching_the_t_junction_and_their_taken_exit():
    j = [_t_junction()]
    gt = np.concatenate([_approach_sample((16.0, -1.7)), _approach_sample((-16.0, 1.7)), _approach_sample((0, 12))])
    pose = np.array([[1.7, -20.0]] * 3)
    js = ex.find_junction_samples(j, gt, pose)
    assert js.index.tolist() == [0, 1]  # the third ends between the exits: no exit taken
    assert js.taken.tolist() == [1, 0] and js.legal == [[0, 1], [0, 1]]  # south (back to the vehicle) not legal
    # a wide right turn passes 7.8 m from the node: through the junction area (8 m), so it approaches; the former
    # 6 m pass radius left out every such turn (the fork world's J1 right turns pass 6.1 m from the node)
    wide = np.array([[1.7, -14.0], [1.7, -9.0], [5.0, -6.0], [9.0, -2.5], [13.0, -1.7], [17.0, -1.7], [22.0, -1.7]])
    wide_pose = np.array([[1.7, -20.0]])
    assert ex.find_junction_samples(j, wide[None], wide_pose).taken.tolist() == [1]
    assert len(ex.find_junction_samples(j, wide[None], wide_pose, pass_radius_m=6.0).index) == 0
    # a junction behind the vehicle (driving away from it) is not approached
    away = np.column_stack([np.full(10, 1.7), np.linspace(-25, -40, 10)])[None]
    assert len(ex.find_junction_samples(j, away, np.array([[1.7, -20.0]])).index) == 0


def test_only_samples_whose_exit_decision_is_open_and_observable_approach():
    j = [_t_junction()]
    east = _approach_sample((16.0, -1.7))
    north = np.array([[1.7, -20.0]])
    # heading north (yaw 90°) on the approach, 20 m out: approaching; 2° off still is, 4° off is already turning
    for yaw_deg, n in ((90.0, 1), (92.0, 1), (88.0, 1), (86.0, 0), (94.0, 0)):
        assert len(ex.find_junction_samples(j, east, north, np.deg2rad([yaw_deg])).index) == n, yaw_deg
    # inside the junction area (7.5 m from the node, < 8 m): the turn is under way, not approaching
    near = np.vstack([np.column_stack([np.full(3, 1.7), np.linspace(-6, -3, 3)]), np.linspace([0, 0], [21, -1.7], 8)])
    assert len(ex.find_junction_samples(j, near[None], np.array([[1.7, -7.3]])).index) == 0
    assert len(ex.find_junction_samples(j, near[None], np.array([[1.7, -8.3]])).index) == 1
    # the horizon (its path length) must reach 8 + 4 m past the node beyond the vehicle's distance to it, whichever
    # exit is taken: 32.8 m from 20.1 m out does, 31.1 m (ending 6 m into the east exit) does not
    js = ex.find_junction_samples(j, _approach_sample((16.0, -1.7)), north)
    assert js.index.tolist() == [0] and js.taken.tolist() == [1]
    assert len(ex.find_junction_samples(j, _approach_sample((14.0, -1.7)), north).index) == 0
    # a tight turn that cuts the corner reaches 4 m into its exit with a 21.2 m path from 16 m out, but a wider
    # turn from there would not: the decision is not observable, the sample is not counted (no outcome bias)
    tight = np.vstack(
        [np.column_stack([np.full(5, 1.7), np.linspace(-13.5, -6, 5)]), np.linspace([1.7, -6], [12, -1.7], 6)[1:]]
    )
    assert ex.exit_of(tight[-1], j[0], [0, 1], 2.0, 4.0) == 1
    assert len(ex.find_junction_samples(j, tight[None], np.array([[1.7, -16.0]])).index) == 0
    # a margin of 0: the horizon need only reach the exits' start
    assert len(ex.find_junction_samples(j, _approach_sample((14.0, -1.7)), north, decision_margin_m=0.0).index) == 1


def test_coverage_routed_rate_entropy_and_calibration_closed_form():
    j = [_t_junction()]
    js = ex.find_junction_samples(j, _approach_sample((16.0, -1.7)), np.array([[1.7, -20.0]]))
    modes = np.zeros((1, 3, 10, 2))
    modes[0, 0, -1] = (-15.0, 1.5)  # west
    modes[0, 1, -1] = (15.0, -1.5)  # east (the taken exit)
    modes[0, 2, -1] = (0.0, 10.0)  # straight on, between the exits: none
    exits = ex.mode_exits(j, js, modes)
    assert exits.tolist() == [[0, 1, -1]]
    probs = np.array([[0.5, 0.3, 0.2]])
    m = ex.exit_metrics(js, exits, probs)
    assert m["exit_coverage"] == 1.0 and m["routed_exit_rate"] == 0.0  # the most likely mode goes west
    assert m["no_exit_share"] == pytest.approx(0.2)  # the straight-on mode's mass, reported on its own
    q = np.array([0.5, 0.3]) / 0.8
    assert m["exit_entropy_nats"] == pytest.approx(float(-(q * np.log(q)).sum()))
    cal = ex.calibration(js, exits, probs, [{0: 0.5, 1: 0.5}])
    assert cal["exit_calibration_error"] == pytest.approx((0.0 + 0.2) / 2)
    # (p 0.5, not taken) in bin 5 and (p 0.3, taken) in bin 3: ECE = ½·0.5 + ½·0.7
    assert cal["exit_ece"] == pytest.approx(0.6)
    assert [b["n"] for b in cal["reliability"]] == [1, 1]
    m = ex.exit_metrics(js, exits, np.array([[0.03, 0.9, 0.07]]))
    assert m["exit_coverage"] == 0.5 and m["routed_exit_rate"] == 1.0  # west's mode is below p = 0.05
    assert ex.sample_coverage(js, exits, np.array([[0.03, 0.9, 0.07]])).tolist() == [0.5]
    doc = {"n_junction_samples": 1, "exits_route_shown": m, "exits_route_hidden": m, **cal, "n_calibration_samples": 1}
    assert "| hidden | 0.500 | 1.000 |" in exits_markdown(doc)


def test_junctions_from_an_osm_t_junction(tmp_path):
    from tridentnet.geometry.projection import LocalProjection
    from tridentnet.globalplan import load_road_graph

    proj = LocalProjection(32.88, -117.23)
    xy = {1: (0.0, 0.0), 2: (-100.0, 0.0), 3: (100.0, 0.0), 4: (0.0, -100.0), 5: (100.0, 50.0)}
    ll = {k: proj.to_latlon(np.array([v]))[0] for k, v in xy.items()}
    nodes = "".join(f'<node id="{k}" version="1" lat="{a:.8f}" lon="{b:.8f}"/>' for k, (a, b) in ll.items())
    way = '<way id="{}" version="1">{}<tag k="highway" v="residential"/>{}</way>'
    ways = way.format(1, '<nd ref="2"/><nd ref="1"/><nd ref="3"/><nd ref="5"/>', "")
    ways += way.format(2, '<nd ref="1"/><nd ref="4"/>', '<tag k="oneway" v="yes"/>')  # leaves the junction only
    path = tmp_path / "t.osm"
    path.write_text(f'<?xml version="1.0"?><osm version="0.6">{nodes}{ways}</osm>')
    graph = load_road_graph(path, proj, cache=False)
    junctions = ex.junctions_of(graph)
    assert len(junctions) == 1
    jn = junctions[0]
    assert np.allclose(jn.xy_m, 0.0, atol=0.05) and len(jn.exits) == 3  # west, east, south (one-way out)
    # each exit's (right-hand lane) centre line starts 8 m past the node, 1.75 m right of the road's line
    ends = sorted(tuple(np.round(e[0], 2)) for e in jn.exits)
    assert np.allclose(ends, [(-8.0, 1.75), (-1.75, -8.0), (8.0, -1.75)], atol=0.05)
    centre = ex.junctions_of(graph, lane_offset_m=0.0)[0]
    assert np.allclose(sorted(tuple(e[0]) for e in centre.exits), [(-8, 0), (0, -8), (8, 0)], atol=0.05)
    # approaching from the east: west and south are legal, a sample turning south takes the one-way
    gt = np.column_stack([np.linspace(15, 1, 5), np.zeros(5)])
    gt = np.vstack([gt, np.column_stack([np.zeros(5), np.linspace(-4, -16, 5)])])[None]
    js = ex.find_junction_samples(junctions, gt, np.array([[20.0, 0.0]]))
    assert len(js.index) == 1 and sorted(jn.labels[e] for e in js.legal[0]) == sorted(
        jn.labels[e] for e in range(3) if jn.directions[e][0] < 0.5
    )
    assert math.isclose(jn.exits[js.taken[0]][0][1], -8.0, abs_tol=0.5)


@pytest.mark.slow
@pytest.mark.xdist_group("evaluation_tiny_run")
def test_evaluate_with_world_writes_exit_metrics_and_figures(tiny_run, tmp_path, capsys):
    from tridentnet.cli import main

    out = tmp_path / "metrics.json"
    argv = ["evaluate", "--run", str(tiny_run.run), "--data", str(tiny_run.dataset), "--world", str(tiny_run.world)]
    argv += ["--out", str(out), "--max-samples", "300", "--robustness-samples", "0", "--timing-frames", "0"]
    assert main([*argv, "--quiet"]) == 0
    mm = json.loads(out.read_text())["multimodality"]
    assert mm["n_junction_samples"] > 0
    for key in ("exit_coverage", "routed_exit_rate", "exit_entropy_route_shown_nats", "exit_entropy_route_hidden_nats"):
        assert 0.0 <= mm[key] <= (math.log(12) if "entropy" in key else 1.0)
    assert mm["exit_calibration_error"] is None  # the small world records no split rates
    per_j = mm["junctions"].values()
    assert all("exit_calibration_error" not in j for j in per_j)
    mean_coverage = sum(j["exit_coverage_route_hidden"] * j["n_samples"] for j in per_j) / mm["n_junction_samples"]
    assert mean_coverage == pytest.approx(mm["exit_coverage"])
    assert mm["route_hidden"]["min_ade_at_1_m"] > 0
    assert 0.0 <= mm["route_hidden"]["modes_fully_compliant"] <= mm["route_hidden"]["mode_compliance"] <= 1.0
    assert 0.5 < mm["route_hidden"]["ground_truth_fully_compliant"] <= 1.0  # the drives keep to the road
    assert (tmp_path / "metrics_mode_fans.png").stat().st_size > 10_000
    assert "Junction exits" in out.with_suffix(".md").read_text()
    # another world than the dataset's: one line, exit 2
    capsys.readouterr()
    from tridentnet.world.synth import synthesize_world

    other = synthesize_world(tmp_path / "other", "small", seed=5)
    argv[argv.index(str(tiny_run.world))] = str(other)
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(other) in err and "dataset was built from" in err


def test_a_synthetic_worlds_exits_come_from_its_true_network_and_fall_back_to_the_osm(tmp_path):
    from scipy.spatial import cKDTree

    from tridentnet.evaluation.exit_eval import TRUE_JUNCTION_MATCH_M, load_world_junctions
    from tridentnet.world.format import World
    from tridentnet.world.synth import synthesize_world, true_road_network

    root = synthesize_world(tmp_path / "w", "small", seed=3)
    _world, graph, junctions, _rates, source = load_world_junctions(root, None)
    assert source.startswith("true road network") and "seed 3" in source
    net = true_road_network(World(root))[0]
    osm = ex.junctions_of(graph)
    offsets = [min(float(np.hypot(*(o.xy_m - j.xy_m))) for o in osm) for j in junctions]
    assert max(offsets) <= TRUE_JUNCTION_MATCH_M and max(offsets) > 0.5  # the OSM nodes are offset, the truth not
    edges = {e.id: e for e in net.directed_edges()}
    for jn in junctions:
        assert np.allclose(jn.xy_m, net.junctions[jn.node].xy_m)
        for line in jn.exits:  # every exit line lies on a true right-hand lane, from 8 m past the node on
            if len(line) == 0:
                continue
            lane_d = min(
                float(np.max(cKDTree(net.edge_lane(e)).query(line)[0])) for e in edges.values() if e.tail == jn.node
            )
            assert lane_d < 0.6  # resampled at 1 m from the 0.5 m true line
            assert float(np.hypot(*(line[0] - jn.xy_m))) == pytest.approx(8.0, abs=1.0)
    # a manifest whose seed does not regenerate this world: its road graph is used
    manifest = root / "manifest.json"
    doc = json.loads(manifest.read_text())
    doc["extra"]["seed"] = 4
    manifest.write_text(json.dumps(doc))
    assert load_world_junctions(root, None)[4] == "the world's road graph (roads.osm)"
