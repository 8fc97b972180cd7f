"""End to end: ``tridentnet drive`` on the small synthetic world with a tiny trained run."""

from __future__ import annotations

import json

import pytest

from tridentnet.cli import main
from tridentnet.closedloop.cli import PLANNERS, SUMMARY_KEYS, TIMING_KEYS

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("closedloop_tiny_run")]


def _strip_timing(episodes: list[dict]) -> list[dict]:
    return [{k: v for k, v in e.items() if k not in TIMING_KEYS} for e in episodes]


def test_drive_writes_the_documented_metrics_and_the_expert_scores_near_one(tiny_drive_run, tmp_path):
    out = tmp_path / "drive"
    args = ["drive", "--run", str(tiny_drive_run.run), "--world", str(tiny_drive_run.world), "--out", str(out)]
    assert main([*args, "--episodes", "2", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["planners"]) == set(PLANNERS)
    for name, p in m["planners"].items():
        assert set(SUMMARY_KEYS) <= set(p["summary"]), name
        assert all(0.0 <= p["summary"][k] <= 1.0 for k in SUMMARY_KEYS), name
        assert len(p["episodes"]) == 2
    assert {"p50", "p99"} <= set(m["planner_latency_ms"])
    # The test split of the run's dataset names the episodes.
    split = json.loads((tiny_drive_run.dataset / "manifest.json").read_text())["splits"]["test"]
    assert m["episodes"] == split[:2]
    expert = m["planners"]["expert"]["summary"]
    assert expert["route_completion"] == 1.0 and expert["reached_share"] == 1.0
    assert expert["ego_progress"] > 0.9 and expert["driving_direction_compliance"] == 1.0
    assert expert["lateral_mean_m"] < 0.3
    # Constant heading cannot follow the turns of the small world's drives.
    assert m["planners"]["constant_heading"]["summary"]["route_completion"] < expert["route_completion"]
    report = (out / "report.md").read_text()
    assert "| tridentnet |" in report and "agent-free" in report
    assert (out / "summary.png").stat().st_size > 0
    assert len(list(out.glob("tridentnet_*.gif"))) == 1


def test_drive_is_deterministic_for_a_seed_and_the_same_in_parallel_workers(tiny_drive_run, tmp_path):
    runs = []
    for name, workers in (("a", "1"), ("b", "1"), ("c", "2")):
        out = tmp_path / name
        args = ["drive", "--run", str(tiny_drive_run.run), "--world", str(tiny_drive_run.world), "--out", str(out)]
        opts = ["--episodes", "2", "--planners", "tridentnet,route_following", "--gifs", "0", "--workers", workers]
        assert main([*args, *opts, "--quiet"]) == 0
        runs.append(json.loads((out / "metrics.json").read_text()))
    for p in ("tridentnet", "route_following"):
        a, b, c = (_strip_timing(r["planners"][p]["episodes"]) for r in runs)
        assert a == b  # the same episodes twice: identical metrics
        assert a == c  # two worker processes: the same metrics, in the same order
    assert runs[2]["planners"]["tridentnet"]["summary"]["workers"] == 2


def test_drive_rejects_bad_input_in_one_line(tiny_drive_run, tmp_path, capsys):
    world = str(tiny_drive_run.world)
    assert main(["drive", "--world", world, "--out", str(tmp_path / "x"), "--planners", "tridentnet"]) == 2
    assert "--run is required" in capsys.readouterr().err
    assert (
        main(["drive", "--world", world, "--out", str(tmp_path / "x"), "--drives", "nope", "--planners", "expert"]) == 2
    )
    assert "no drive 'nope'" in capsys.readouterr().err
    assert (
        main(
            [
                "drive",
                "--world",
                str(tmp_path / "missing"),
                "--out",
                str(tmp_path / "x"),
                "--drives",
                "all",
                "--planners",
                "expert",
            ]
        )
        == 2
    )
    assert "world folder not found" in capsys.readouterr().err


def test_drive_with_the_lqr_tracker_judges_dac_on_the_true_geometry(tiny_drive_run, tmp_path):
    out = tmp_path / "lqr"
    args = ["drive", "--world", str(tiny_drive_run.world), "--out", str(out), "--drives", "all", "--episodes", "2"]
    assert main([*args, "--planners", "expert,constant_heading", "--controller", "lqr", "--gifs", "0", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["settings"]["tracker"] == "lqr"
    assert m["drivable_area_source"].startswith("true geometry of the synthetic world (preset small")
    expert = m["planners"]["expert"]["summary"]
    assert expert["reached_share"] == 1.0 and expert["lateral_mean_m"] < 0.3
    assert "tracker lqr" in (out / "report.md").read_text()
