"""Process faults and rebuilds: two writers on one output folder, stale locks, SIGKILL and SIGINT during a build,
an output under a file, a read-only output, a failing rebuild over a good dataset, corrupted or stale shards,
and resuming a run with another model. Each asserts exit 2 with one line, or a result identical to a clean run,
and that nothing outside ``--out`` changed."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from tridentnet.world.format import World

LOCK = ".tridentnet.lock"


def _build_argv(world: Path, out: Path, *extra: str) -> list:
    return ["dataset", "build", "--world", world, "--out", out, "--preset", "h10s3", "--quiet", *extra]


def _write_lock(folder: Path, pid: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / LOCK).write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "command": "dataset build"}))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield proc.pid
    proc.kill()
    proc.wait()


# ------------------------------------------------------------------------------------------ two writers
@pytest.mark.parametrize(
    "command",
    ["dataset build", "dataset import", "dataset export", "world synth", "world import lanelet2", "train"],
)
def test_a_second_writer_is_refused(command, fault_world, fault_dataset, fault_export, live_pid, tmp_path, cli):
    out = tmp_path / "out"
    _write_lock(out, live_pid)
    before = sorted(p.name for p in out.iterdir())
    argv = {
        "dataset build": _build_argv(fault_world, out),
        "dataset import": ["dataset", "import", fault_export, "--format", "avl-v1", "--out", out, "--quiet"],
        "dataset export": ["dataset", "export", fault_dataset, "--format", "avl-v1", "--out", out, "--quiet"],
        "world synth": ["world", "synth", "--out", out],
        "world import lanelet2": ["world", "import", "lanelet2", tmp_path / "missing.osm", "--out", out],
        "train": ["train", "--data", fault_dataset, "--out", out],
    }[command]
    res = cli(argv)
    assert res.rc == 2
    line = res.error_line()
    assert str(out) in line and f"pid {live_pid}" in line and "in use by dataset build" in line
    assert sorted(p.name for p in out.iterdir()) == before  # nothing written, the other writer's lock kept


def test_a_stale_lock_is_taken_over(tmp_path, cli):
    out = tmp_path / "w"
    _write_lock(out, _dead_pid())
    res = cli(["world", "synth", "--out", out, "--preset", "small"])
    assert res.rc == 0, res.err
    assert World(out).drive_ids() and not (out / LOCK).exists()


def _popen_build(world: Path, out: Path, workers: int) -> subprocess.Popen:
    argv = [sys.executable, "-m", "tridentnet", *map(str, _build_argv(world, out, "--workers", str(workers)))]
    # The child starts with Ctrl-C's default action whatever the test runner's (an xdist worker may ignore SIGINT,
    # and an ignored signal stays ignored across exec, so Python would never raise KeyboardInterrupt).
    return subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _wait_for(path: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout_s, f"{path} did not appear"
        time.sleep(0.01)


@pytest.mark.parametrize("sig, workers", [(signal.SIGKILL, 2), (signal.SIGINT, 2)], ids=["sigkill", "sigint"])
def test_killed_build_is_refused_meanwhile_then_resumes_bit_equal(
    sig, workers, fault_world, fault_dataset, tmp_path, cli, sentinel, tree_digest
):
    out = tmp_path / "out"
    proc = _popen_build(fault_world, out, workers)
    try:
        _wait_for(out / LOCK, proc)
        second = cli(_build_argv(fault_world, out, "--workers", "1"))  # a concurrent second build
        assert second.rc == 2 and "in use by dataset build" in second.error_line(), second
        _wait_for(out / ".staging", proc)
        # Stop the build first, so that the signal lands mid-build however fast the machine is (a small world
        # builds in about a second), then let it run into the signal.
        proc.send_signal(signal.SIGSTOP)
        proc.send_signal(sig)
        proc.send_signal(signal.SIGCONT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    time.sleep(0.2)  # orphaned workers (SIGKILL) get their parent-death signal
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and err.strip().splitlines()[-1] == "tridentnet: interrupted", (
            proc.returncode,
            err,
        )
    res = cli(_build_argv(fault_world, out, "--workers", "1"))
    assert res.rc == 0, res.err
    assert tree_digest(out) == tree_digest(fault_dataset)
    sentinel.check()


# ------------------------------------------------------------------------------------------ output folders
def test_an_output_under_a_file_names_the_file(fault_world, fault_dataset, tmp_path, cli):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file")
    for argv in (
        _build_argv(fault_world, blocker / "ds"),
        ["train", "--data", fault_dataset, "--out", blocker / "run"],
        ["world", "synth", "--out", blocker / "w"],
    ):
        res = cli(argv)
        assert res.rc == 2 and str(blocker) in res.error_line() and "is a file" in res.error_line()
    assert blocker.read_text() == "a file"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders (permissions are not enforced)")
def test_a_read_only_output_folder_is_one_line(fault_world, tmp_path, cli):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        res = cli(_build_argv(fault_world, out))
        assert res.rc == 2 and str(out) in res.error_line()
    finally:
        out.chmod(0o755)


# ------------------------------------------------------------------------------------------ rebuilds
def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize(
    "target, fault",
    [
        ("semantic.npy", "truncate"),
        ("plan.npy", "bitflip"),
        ("route_points.npy", "bitflip"),
        ("frames.npz", "truncate"),
        ("shard.json", "bitflip"),
    ],
)
def test_a_corrupted_shard_is_rebuilt_to_the_same_bytes(
    target, fault, fault_world, fault_dataset, tmp_path, cli, tree_digest
):
    out = _copy(fault_dataset, tmp_path / "d")
    path = out / "shards" / "drive_001" / target
    data = bytearray(path.read_bytes())
    rng = random.Random(f"{target}:{fault}")
    if fault == "truncate":
        data = data[: rng.randrange(len(data))]
    else:
        i = rng.randrange(128, len(data))  # past the .npy header: the array still loads, only the hash tells
        data[i] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(data))
    res = cli(_build_argv(fault_world, out, "--workers", "1"))
    assert res.rc == 0, res.err
    assert tree_digest(out) == tree_digest(fault_dataset)


def _with_far_roads(world: Path) -> None:
    """Replace roads.osm by two short roads at opposite corners of the drives (extents agree, routes fail)."""
    w = World(world)
    xy = np.concatenate([d.xy_m for d in w.drives()])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    nodes, ways = [], []
    for k, (a, b) in enumerate(((lo, lo + [20.0, 0.0]), (hi, hi - [20.0, 0.0]))):
        (lat1, lon1), (lat2, lon2) = w.projection.to_latlon(np.array([a, b]))
        nodes += [f'<node id="{2 * k + 1}" lat="{lat1:.8f}" lon="{lon1:.8f}"/>']
        nodes += [f'<node id="{2 * k + 2}" lat="{lat2:.8f}" lon="{lon2:.8f}"/>']
        ways.append(
            f'<way id="{k + 1}"><nd ref="{2 * k + 1}"/><nd ref="{2 * k + 2}"/><tag k="highway" v="residential"/></way>'
        )
    body = "\n".join(nodes + ways)
    (world / "roads.osm").write_text(f'<?xml version="1.0"?>\n<osm version="0.6">\n{body}\n</osm>\n')
    m = json.loads((world / "manifest.json").read_text())
    m["file_sha256"], m["world_id"] = {}, ""
    (world / "manifest.json").write_text(json.dumps(m))


def test_a_failing_rebuild_leaves_the_dataset_whole(fault_world, fault_dataset, tmp_path, cli, tree_digest):
    other = _copy(fault_world, tmp_path / "other")
    _with_far_roads(other)
    out = _copy(fault_dataset, tmp_path / "d")
    res = cli(_build_argv(other, out, "--workers", "1"))
    assert res.rc == 2 and "got a route" in res.error_line()
    assert tree_digest(out) == tree_digest(fault_dataset)


def test_changed_destination_rebuilds_that_drive(fault_world, fault_dataset, tmp_path, cli, tree_digest):
    world = _copy(fault_world, tmp_path / "w")
    m = json.loads((world / "manifest.json").read_text())
    m["drives"][0]["destination_local_m"] = m["drives"][1]["destination_local_m"]  # another point on a road
    (world / "manifest.json").write_text(json.dumps(m))
    out = _copy(fault_dataset, tmp_path / "d")
    assert cli(_build_argv(world, out, "--workers", "1")).rc == 0
    fresh = tmp_path / "fresh"
    assert cli(_build_argv(world, fresh, "--workers", "1")).rc == 0
    assert tree_digest(out) == tree_digest(fresh)
    old, new = tree_digest(fault_dataset), tree_digest(out)
    assert old["shards/drive_000/plan.npy"] != new["shards/drive_000/plan.npy"]  # routed to the new destination
    assert old["shards/drive_001/plan.npy"] == new["shards/drive_001/plan.npy"]


# ------------------------------------------------------------------------------------------ resume, options
def test_resume_with_another_model_is_one_line(fault_run, fault_dataset, tmp_path, cli, tree_digest):
    run = _copy(fault_run, tmp_path / "run")
    before = tree_digest(run)
    res = cli(["train", "--data", fault_dataset, "--out", run, "--resume", "--set", "model.num_modes=6"])
    assert res.rc == 2
    line = res.error_line()
    assert "last.pt" in line and "model.num_modes" in line and "3 → 6" in line
    last = run / "checkpoints" / "last.pt"
    payload = torch.load(last, weights_only=True)
    key = next(k for k, v in payload["model_state"].items() if v.ndim == 2)
    payload["model_state"][key] = torch.zeros(3, 3)
    torch.save(payload, last)
    before = tree_digest(run)
    for argv in (
        ["train", "--data", fault_dataset, "--out", run, "--resume", "--set", "train.epochs=2"],
        ["evaluate", "--run", last, "--data", fault_dataset, "--out", tmp_path / "m.json", "--timing-frames", "0"],
    ):
        res = cli(argv)
        assert res.rc == 2
        line = res.error_line()
        assert str(last) in line and key in line and "(3, 3)" in line
    assert tree_digest(run) == before


@pytest.mark.parametrize(
    "argv, says",
    [
        (["evaluate", "--run", "R", "--data", "D", "--lane-offset-m", "nan"], "lane_offset_m"),
        (["evaluate", "--run", "R", "--data", "D", "--lane-offset-m", "1e9"], "lane_offset_m"),
        (["evaluate", "--run", "R", "--data", "D", "--batch-size", "100000000"], "batch_size"),
        (["demo", "--out", "X", "--seed", "-1"], "non-negative integer"),
        (["train", "--data", "D", "--out", "X", "--set", "train.batch_size=100000000"], "batch_size"),
        (["train", "--data", "D", "--out", "X", "--set", "train.lr=inf"], "finite number"),
        (["train", "--data", "D", "--out", "X", "--set", "train.grad_clip_norm=nan"], "finite number"),
        (["train", "--data", "D", "--out", "X", "--set", "train.seed=-1"], "train.seed"),
        (["train", "--data", "D", "--out", "X", "--set", "train.max_steps_per_epoch=0"], "max_steps_per_epoch"),
    ],
)
def test_bad_option_values_are_one_line(argv, says, tmp_path, cli):
    res = cli([str(tmp_path / a) if a in ("R", "D", "X") else a for a in argv])
    assert res.rc == 2
    assert says in res.err and "Traceback" not in res.err
    assert not (tmp_path / "X").exists()
