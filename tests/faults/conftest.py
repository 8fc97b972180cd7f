"""Session inputs of the fault-injection suite: one valid input of every format we read, made small so a case
runs in well under a second, and the helpers every case uses (the CLI in-process, a sentinel tree, digests)."""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.world.format import DriveLog, World, write_world
from tridentnet.world.synth import synthesize_world

#: a model small enough to train a step in a second (the checkpoint cases need a real run folder).
TINY_MODEL = [
    "model.conv_channels=[4,4,4,4]",
    "model.image_feature_dim=16",
    "model.fusion_hidden=16",
    "model.map_code_dim=16",
    "model.decoder_hidden=16",
    "model.num_modes=3",
]
TINY_TRAIN = [
    *TINY_MODEL,
    "train.batch_size=8",
    "train.epochs=1",
    "train.max_steps_per_epoch=1",
    "data.max_val_samples=8",
    "log.progress=false",
    "log.tensorboard=false",
    "log.plot=false",
]


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path → SHA-256 of every file under ``root`` (hidden files included); {} if ``root`` is absent."""
    if not root.exists():
        return {}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


_PROGRESS = re.compile(r"^[^:]*:\s+\d+%\|.*\|")


@pytest.fixture(name="tree_digest")
def tree_digest_fixture():
    """:func:`tree_digest` for test modules (which cannot import this conftest)."""
    return tree_digest


@dataclass
class CliResult:
    rc: int
    out: str
    err: str

    def error_line(self) -> str:
        """The one stderr line of a refused command (asserting there is exactly one and no traceback)."""
        # tqdm progress lines (importers draw them on any stderr) are not messages; everything else is
        lines = [ln for ln in self.err.strip().splitlines() if ln.strip() and not _PROGRESS.search(ln)]
        assert "Traceback" not in self.err, self.err
        assert len(lines) == 1, lines
        assert lines[0].startswith("tridentnet"), lines[0]
        return lines[0]


@pytest.fixture
def cli(capsys):
    """Run ``tridentnet ARGV`` in-process; argparse usage errors (SystemExit) become their exit code."""

    def run(argv: list[str]) -> CliResult:
        capsys.readouterr()
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = int(exc.code or 0)
        cap = capsys.readouterr()
        return CliResult(rc, cap.out, cap.err)

    return run


@pytest.fixture
def sentinel(tmp_path):
    """A tree beside every case's input and output that no command may change; ``check()`` asserts it."""
    root = tmp_path / "sentinel"
    (root / "victim").mkdir(parents=True)
    (root / "victim" / "precious.txt").write_text("the user's file\n")
    (root / "data.csv").write_text("t_s,x_m\n0,0\n")

    class Sentinel:
        path = root
        before = tree_digest(root)

        def check(self) -> None:
            assert tree_digest(root) == self.before, "a file outside --out changed"

    return Sentinel()


@pytest.fixture(scope="session")
def fault_world(tmp_path_factory) -> Path:
    """The ``small`` synthetic world cut to 3 drives of 150 frames (about 300 H10-S3 samples)."""
    full = tmp_path_factory.mktemp("faults") / "small"
    synthesize_world(full, preset="small", seed=0)
    w = World(full)
    drives = []
    for d in w.drives()[:3]:
        k = slice(0, 150)
        drives.append(
            DriveLog(
                d.drive_id,
                d.t_s[k],
                d.xy_m[k],
                d.yaw_rad[k],
                d.speed_mps[k],
                d.gps_xy_m[k],
                d.gps_yaw_rad[k],
                np.asarray(d.destination_xy_m),
            )
        )
    out = full.parent / "world"
    manifest = w.manifest
    manifest.name = "faults"
    write_world(out, manifest, w.semantic_map, drives, osm_xml=(full / "roads.osm").read_text())
    return out


@pytest.fixture(scope="session")
def fault_dataset(fault_world, tmp_path_factory) -> Path:
    """The H10-S3 dataset of :func:`fault_world`, built in-process."""
    out = tmp_path_factory.mktemp("faults") / "dataset"
    argv = ["dataset", "build", "--world", fault_world, "--out", out, "--preset", "h10s3", "--workers", "1"]
    assert main([str(a) for a in [*argv, "--quiet"]]) == 0
    return out


@pytest.fixture(scope="session")
def fault_export(fault_dataset, tmp_path_factory) -> Path:
    """:func:`fault_dataset` exported in the avl-v1 layout."""
    out = tmp_path_factory.mktemp("faults") / "v1"
    assert main(["dataset", "export", str(fault_dataset), "--format", "avl-v1", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def fault_run(fault_dataset, tmp_path_factory) -> Path:
    """A one-step training run of a tiny model on :func:`fault_dataset` (a real run folder with checkpoints)."""
    out = tmp_path_factory.mktemp("faults") / "run"
    argv = ["train", "--data", str(fault_dataset), "--out", str(out)]
    for s in TINY_TRAIN:
        argv += ["--set", s]
    assert main(argv) == 0
    return out
