"""The fork world: drives split between exits at the recorded rates (binomial tolerance), exits read back from the
drive logs themselves, the road graph has exactly the layout's junctions, and `dataset build` runs on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tridentnet.cli import main
from tridentnet.data.store import DatasetReader
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world
from tridentnet.world.synth.fork import FORK_SPLITS


@pytest.fixture(scope="module")
def fork_world(tmp_path_factory):
    return World(synthesize_world(tmp_path_factory.mktemp("fork") / "world", "fork", seed=0))


def _exit_of(xy_end: np.ndarray, splits: list[dict], junction: str) -> str:
    """The exit road of ``junction`` whose recorded centre line is nearest to a drive's last position."""
    entry = next(s for s in splits if s["junction"] == junction)
    d = {e["road"]: cKDTree(np.asarray(e["centre_xy_m"])).query(xy_end)[0] for e in entry["exits"]}
    return min(d, key=d.get)


def test_exit_counts_match_the_split_rates_within_binomial_tolerance(fork_world):
    splits = fork_world.manifest.extra["junction_splits"]
    recorded = fork_world.manifest.extra["drive_exits"]
    drives = fork_world.drives()
    assert len(drives) == 80
    # Each drive's exits, found independently from where its log ends (J2's exits also end near J2's link).
    final = {}
    for d in drives:
        at_j1 = _exit_of(d.xy_m[-1], splits, "J1")
        path = [at_j1] if at_j1 == "west" or np.hypot(*(d.xy_m[-1] - [130.0, 0.0])) < 25 else []
        if not path:
            path = ["east_link", _exit_of(d.xy_m[-1], splits, "J2")]
        final[d.drive_id] = path
        assert recorded[d.drive_id] == path
        assert d.xy_m[0, 1] < -35.0 and abs(d.xy_m[0, 0]) < 3.0  # starts on the entry road, south of J1
    for entry in splits:
        junction, (approach, rates) = entry["junction"], FORK_SPLITS[entry["junction"]]
        through = [p for p in final.values() if approach == "entry" or approach in p]
        n = len(through)
        assert entry["n_drives"] == n and n >= 30
        for ex in entry["exits"]:
            k = sum(ex["road"] in p for p in through)
            assert ex["n_drives"] == k and ex["rate"] == rates[ex["road"]]
            sd = math.sqrt(n * ex["rate"] * (1 - ex["rate"]))
            assert abs(k - n * ex["rate"]) <= 3 * sd, (junction, ex["road"], k, n)


def test_road_graph_has_the_two_junctions_with_their_exits(fork_world):
    from tridentnet.globalplan import load_road_graph

    g = load_road_graph(fork_world.osm_path, fork_world.projection)
    out_degree = np.bincount(g.edge_from, minlength=g.n_nodes)
    junctions = g.node_xy_m[out_degree == 3]
    assert len(junctions) == 2
    for entry in fork_world.manifest.extra["junction_splits"]:
        # exact OSM geometry in the fork world: the graph's junction node is the true one
        assert np.min(np.hypot(*(junctions - entry["xy_m"]).T)) < 0.05


def test_dataset_build_runs_on_the_fork_world(fork_world, tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["dataset", "build", "--world", str(fork_world.root), "--out", str(out), "--preset", "h10s3"]
    assert main([*args, "--frame-stride", "25", "--image-codec", "zlib", "--quiet"]) == 0
    reader = DatasetReader(out)
    n = len(reader.split("train")) + len(reader.split("test"))
    assert n > 500
    plan = reader.split("train").get(np.arange(50))["plan"]
    assert (plan == 2).any(axis=(1, 2)).mean() > 0.95  # the route is drawn on (almost) every sample
    capsys.readouterr()
