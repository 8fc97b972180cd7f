"""Fault injection over every format we read: each case mutates one file of a valid input, runs the command
that reads it (in-process) and asserts the promise of the README — exit 2 with one line naming the file and no
traceback, or a correct result — and that no file outside ``--out`` changed (the input and a sentinel tree are
hashed before and after).

The suite is a table. A new format is one :class:`Format` row (how to get a valid input, the command that
reads it, what a correct result is) plus its rows in :data:`CASES`; the byte-level faults (seeded truncations
and bit flips) then cover it through :data:`BYTE_TARGETS`. ``docs/reliability.md`` lists what is tried.
"""

from __future__ import annotations

import json
import random
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tridentnet.data.store import DatasetReader

TINY_TOWN = Path(__file__).resolve().parents[2] / "src" / "tridentnet" / "assets" / "tiny_town.osm"
Mutation = Callable[[Path, random.Random], None]


# ---------------------------------------------------------------------------------------------- mutations
def truncate(path: Path, rng: random.Random) -> None:
    """Cut the file at a seeded point in its first 95 % (a write interrupted half-way)."""
    data = path.read_bytes()
    path.write_bytes(data[: rng.randrange(0, max(1, int(len(data) * 0.95)))])


def bitflip(path: Path, rng: random.Random, n: int = 3) -> None:
    """Flip ``n`` seeded bits (a bad disk, a bad copy)."""
    data = bytearray(path.read_bytes())
    for _ in range(n):
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(data))


def json_set(*keys: object, value: object) -> Mutation:
    """Set ``doc[k0][k1]... = value`` (Python's json writes NaN and Infinity literals, as other tools do)."""

    def mutate(path: Path, rng: random.Random) -> None:
        doc = json.loads(path.read_text())
        node = doc
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value(node[keys[-1]]) if callable(value) else value
        path.write_text(json.dumps(doc))

    return mutate


def text_replace(old: str, new: str) -> Mutation:
    def mutate(path: Path, rng: random.Random) -> None:
        text = path.read_text()
        assert old in text, f"{old!r} not in {path}"
        path.write_text(text.replace(old, new, 1))

    return mutate


def attr_set(attr: str, value: str) -> Mutation:
    """Set the first XML attribute ``attr`` of the file to ``value`` (quotes kept)."""
    import re

    def mutate(path: Path, rng: random.Random) -> None:
        text = path.read_text()
        pattern = rf"\b{attr}=(['\"])[^'\"]*\1"
        new, n = re.subn(pattern, lambda m: f"{attr}={m.group(1)}{value}{m.group(1)}", text, count=1)
        assert n == 1, f"no {attr}= in {path}"
        path.write_text(new)

    return mutate


def csv_rows(edit: Callable[[np.ndarray], np.ndarray]) -> Mutation:
    """Rewrite a drive log's rows through ``edit`` (N, 8) → (M, 8), keeping its header."""

    def mutate(path: Path, rng: random.Random) -> None:
        header = path.read_text().splitlines()[0]
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        body = "\n".join(",".join(repr(float(v)) for v in row) for row in edit(table.copy()))
        path.write_text(header + "\n" + body + "\n")

    return mutate


def npy_edit(edit: Callable[[np.ndarray], np.ndarray]) -> Mutation:
    def mutate(path: Path, rng: random.Random) -> None:
        np.save(path, edit(np.load(path, allow_pickle=False)), allow_pickle=False)

    return mutate


def _teleport(t: np.ndarray) -> np.ndarray:
    t[len(t) // 2 :, 1] += 300.0
    return t


def _set(row: int, col: int, v: float) -> Callable[[np.ndarray], np.ndarray]:
    def edit(t: np.ndarray) -> np.ndarray:
        t[row, col] = v
        return t

    return edit


def _reverse_time(t: np.ndarray) -> np.ndarray:
    t[[10, 11], 0] = t[[11, 10], 0]
    return t


def _repeat_time(t: np.ndarray) -> np.ndarray:
    t[11, 0] = t[10, 0]
    return t


def _spin(t: np.ndarray) -> np.ndarray:
    t[len(t) // 2 :, 3] += np.pi
    return t


# ---------------------------------------------------------------------------------------------- formats
@dataclass(frozen=True)
class Format:
    """A format we read: where a valid input comes from, the command that reads it, what success must give."""

    name: str
    source: Callable[[pytest.FixtureRequest], Path]  # a valid input (file or folder), not to be modified
    argv: Callable[[Path, Path], list]  # (input copy, --out) → the command line
    ok: Callable[[Path, str], None]  # (--out, stdout) of a command that succeeded: assert it is right


def _fixture(name: str) -> Callable[[pytest.FixtureRequest], Path]:
    return lambda request: request.getfixturevalue(name)


def _shared(rel: str) -> Callable[[pytest.FixtureRequest], Path]:
    return lambda request: request.getfixturevalue("shared_data")(rel)


def _dataset_ok(out: Path, stdout: str) -> None:
    info = DatasetReader(out).info()
    assert info["n_train"] + info["n_test"] > 0


def _world_ok(out: Path, stdout: str) -> None:
    from tridentnet.world.format import World

    assert World(out).drive_ids()


def _worlds_ok(out: Path, stdout: str) -> None:
    """One world at ``out`` or several under it (importers of recordings write one per area)."""
    from tridentnet.world.format import World

    roots = [out] if (out / "manifest.json").is_file() else sorted(p.parent for p in out.glob("*/manifest.json"))
    assert roots and all(World(r).drive_ids() for r in roots)


def _osm_ok(out: Path, stdout: str) -> None:
    assert "drivable edges" in stdout


def _metrics_ok(out: Path, stdout: str) -> None:
    assert json.loads((out / "metrics.json").read_text())["n_samples"] > 0


BUILD = ["--preset", "h10s3", "--workers", "1", "--quiet"]
FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("osm", lambda r: TINY_TOWN, lambda i, o: ["osm-info", i], _osm_ok),
        Format(
            "osm-route",
            lambda r: TINY_TOWN,
            lambda i, o: ["route", "--osm", i, "--start", "32.8801,-117.2335,90", "--goal", "32.8815,-117.2329"],
            lambda o, s: None,
        ),
        Format(
            "world",
            _fixture("fault_world"),
            lambda i, o: ["dataset", "build", "--world", i, "--out", o, *BUILD],
            _dataset_ok,
        ),
        Format(
            "dataset",
            _fixture("fault_dataset"),
            lambda i, o: ["dataset", "export", i, "--format", "avl-v1", "--out", o, "--quiet"],
            lambda o, s: None,
        ),
        Format(
            "dataset-info", _fixture("fault_dataset"), lambda i, o: ["dataset", "info", i, "--json"], lambda o, s: None
        ),
        Format(
            "avl-v1",
            _fixture("fault_export"),
            lambda i, o: ["dataset", "import", i, "--format", "avl-v1", "--out", o, "--quiet"],
            _dataset_ok,
        ),
        Format(
            "config",
            lambda r: Path(__file__).parents[2] / "src" / "tridentnet" / "configs" / "quick.yaml",
            lambda i, o: ["train", "--data", o.parent / "no-such-dataset", "--out", o, "--config", i],
            lambda o, s: pytest.fail("a config with no dataset cannot succeed"),
        ),
        Format(
            "checkpoint",
            lambda r: r.getfixturevalue("fault_run") / "checkpoints" / "last.pt",
            lambda i, o: [
                "evaluate",
                "--run",
                i,
                "--data",
                o.parent / "data",
                "--out",
                o / "metrics.json",
                "--robustness-samples",
                "0",
                "--timing-frames",
                "0",
                "--max-samples",
                "8",
            ],
            _metrics_ok,
        ),
        Format(
            "lanelet2",
            _shared("lanelet2/karlsruhe_mapping_example.osm"),
            lambda i, o: ["world", "import", "lanelet2", i, "--out", o, "--drives", "1"],
            _world_ok,
        ),
        Format(
            "commonroad",
            _shared("commonroad/MONA-East/C-DEU_MONAEast-2_1040_T-1119.xml"),
            lambda i, o: ["world", "import", "commonroad", i, "--out", o],
            _worlds_ok,
        ),
        Format(
            "scenarionet",
            _shared("scenarionet/nuscenes_0/sd_nuscenes_v1.0-mini_scene-0061.pkl"),
            lambda i, o: ["world", "import", "scenarionet", i, "--out", o],
            _worlds_ok,
        ),
        Format(
            "av2",
            _shared("av2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76"),
            lambda i, o: ["world", "import", "av2", i, "--out", o],
            _world_ok,
        ),
    )
}


@dataclass(frozen=True)
class Case:
    """One fault: ``mutation`` applied to ``target`` (relative to the input; "" = the input file itself).

    ``expect`` "error": exit 2 with one line naming ``names`` (default: the target's file name);
    "either": that, or success checked by the format's ``ok``.
    """

    fmt: str
    target: str
    mutation: Mutation
    label: str
    expect: str = "error"
    names: str | None = None
    seed: int = 0

    @property
    def id(self) -> str:
        return f"{self.fmt}:{self.target or 'file'}:{self.label}"


FIRST_DRIVE = "drives/drive_000.csv"
MANIFEST = "manifest.json"
SHARD = "shards/drive_000"
SEQ = "drive_000"

#: Targeted faults: each must be refused (exit 2, one line naming the file).
CASES: list[Case] = [
    # OSM (pyosmium)
    Case("osm", "", attr_set("lat", "NaN"), "lat-nan"),
    Case("osm", "", attr_set("lon", "500"), "lon-500"),
    Case("osm", "", attr_set("lat", "1e308"), "lat-1e308", expect="either"),  # an invalid location: way skipped
    Case("osm", "", attr_set("lat", "abc"), "lat-text"),
    Case("osm", "", attr_set("id", "x"), "id-text"),
    Case("osm-route", "", attr_set("lat", "NaN"), "lat-nan"),
    # world: names that become paths, wrong types, absurd values, duplicates
    Case("world", MANIFEST, json_set("drives", 0, "id", value="../../sentinel/victim"), "id-escapes"),
    Case("world", MANIFEST, json_set("drives", 0, "id", value="/abs"), "id-absolute"),
    Case("world", MANIFEST, json_set("drives", 0, "file", value="../sentinel/data.csv"), "file-escapes"),
    Case("world", MANIFEST, json_set("drives", 0, "file", value="/etc/passwd"), "file-absolute"),
    Case("world", MANIFEST, json_set("osm_file", value="../sentinel/data.csv"), "osm-file-escapes"),
    Case("world", MANIFEST, json_set("drives", 1, "id", value="drive_000"), "duplicate-id"),
    Case("world", MANIFEST, json_set("origin_lat_deg", value="abc"), "origin-text"),
    Case("world", MANIFEST, json_set("origin_lat_deg", value=float("nan")), "origin-nan"),
    Case("world", MANIFEST, json_set("origin_lon_deg", value=500), "origin-500"),
    Case("world", MANIFEST, json_set("drives", 0, "destination_local_m", value=[float("nan"), 0.0]), "dest-nan"),
    Case("world", MANIFEST, json_set("drives", 0, "destination_local_m", value=[1e7, 0.0]), "dest-10000km"),
    Case("world", MANIFEST, json_set("drives", 0, "destination_local_m", value=[5000.0, 0.0]), "dest-off-roads"),
    Case("world", MANIFEST, json_set("drives", 0, "destination_local_m", value="north"), "dest-text"),
    Case("world", MANIFEST, json_set("drives", value={"a": 1}), "drives-object"),
    Case("world", MANIFEST, json_set("drives", 0, value=7), "drive-number"),
    Case("world", MANIFEST, json_set("version", value=99), "version-newer"),
    # drive logs (checksums removed so the log's own validation speaks)
    *[
        Case("world-nohash", FIRST_DRIVE, csv_rows(edit), label, names="drive_000.csv")
        for label, edit in (
            ("teleport-300m", _teleport),
            ("x-1e308", _set(20, 1, 1e308)),
            ("x-nan", _set(20, 1, float("nan"))),
            ("speed-inf", _set(20, 4, float("inf"))),
            ("time-reversed", _reverse_time),
            ("time-repeated", _repeat_time),
            ("yaw-spin", _spin),
        )
    ],
    Case("world-nohash", FIRST_DRIVE, text_replace(",", ";"), "wrong-separator", names="drive_000.csv"),
    # a dataset's manifest and shards (read by export)
    Case("dataset", MANIFEST, json_set("horizon", value="ten"), "horizon-text"),
    Case("dataset", MANIFEST, json_set("spacing_m", value=-3), "spacing-negative"),
    Case("dataset", MANIFEST, json_set("drives", 0, "id", value="../../sentinel/victim"), "id-escapes"),
    Case("dataset", MANIFEST, json_set("splits", "train", value=["nope"]), "split-unknown-drive"),
    Case("dataset", MANIFEST, json_set("drives", 1, "id", value="drive_000"), "duplicate-id"),
    Case("dataset", MANIFEST, json_set("n_train", value=None), "count-null"),
    Case("dataset", f"{SHARD}/waypoints.npy", npy_edit(lambda a: np.where(a == a.flat[0], np.nan, a)), "waypoints-nan"),
    Case("dataset", f"{SHARD}/waypoints.npy", npy_edit(lambda a: a[:, :3]), "waypoints-shape"),
    Case("dataset", f"{SHARD}/semantic.npy", npy_edit(lambda a: a[:-1]), "semantic-short"),
    Case("dataset", f"{SHARD}/semantic.npy", truncate, "semantic-truncated"),
    Case("dataset", f"{SHARD}/frames.npz", truncate, "frames-truncated"),
    Case("dataset", f"{SHARD}/drive.npz", truncate, "drive-truncated"),
    Case("dataset-info", MANIFEST, json_set("splits", value=[]), "splits-list"),
    Case("dataset-info", MANIFEST, truncate, "truncated"),
    # avl-v1
    Case("avl-v1", "sequences.json", json_set("sequences", 0, "name", value="../sentinel/victim"), "name-escapes"),
    Case("avl-v1", "sequences.json", json_set("sequences", 0, "name", value="."), "name-dot"),
    Case("avl-v1", "sequences.json", json_set("sequences", 1, "name", value=SEQ), "duplicate-name"),
    Case("avl-v1", "sequences.json", json_set("sequences", value=[1, 2]), "sequences-numbers"),
    Case("avl-v1", "sequences.json", json_set("horizon", value="ten"), "horizon-text"),
    Case("avl-v1", f"{SEQ}/poses.npy", npy_edit(lambda a: np.where(a == a.flat[0], np.nan, a)), "poses-nan"),
    Case("avl-v1", f"{SEQ}/poses.npy", npy_edit(lambda a: a[:, :3]), "poses-shape"),
    Case("avl-v1", f"{SEQ}/speed.npy", truncate, "speed-truncated"),
    # training config (a YAML file)
    Case("config", "", text_replace("train:", "train:\n  lr: .nan"), "lr-nan"),
    Case("config", "", text_replace("train:", "train:\n  lr: .inf"), "lr-inf"),
    Case("config", "", text_replace("train:", "train:\n  seed: -1"), "seed-negative"),
    Case("config", "", text_replace("train:", "train:\n  max_steps_per_epoch: 0"), "steps-zero"),
    Case("config", "", text_replace("train:", "train:\n  batch_size: ten"), "batch-text"),
    Case("config", "", text_replace("train:", "train:\n  epochs: 3"), "duplicate-key"),
    Case("config", "", text_replace("train:", "train:\n  grad_clip_norm: -1"), "clip-negative"),
    Case("config", "", text_replace("train:", "train:\n  lrr: 0.1"), "unknown-key"),
    Case("config", "", text_replace("train:", "train: [1, 2]\nx:"), "section-list"),
    # checkpoints
    Case("checkpoint", "", truncate, "truncated"),
    Case("checkpoint", "", lambda p, r: p.write_bytes(b"PK\x03\x04" + bytes(100)), "zip-garbage"),
    # Lanelet2 and AV2 (real files from ../shared/data)
    Case("lanelet2", "", attr_set("lat", "NaN"), "lat-nan"),
    Case("lanelet2", "", attr_set("lon", "500"), "lon-500"),
    Case("lanelet2", "", attr_set("lat", "inf"), "lat-inf"),
    Case("lanelet2", "", truncate, "truncated"),
    Case("av2", "city_SE3_egovehicle.feather", lambda p, r: _feather_set(p, "tx_m", 5, float("nan")), "tx-nan"),
    Case("av2", "city_SE3_egovehicle.feather", lambda p, r: _feather_set(p, "ty_m", 5, 1e308), "ty-1e308"),
    Case("av2", "city_SE3_egovehicle.feather", truncate, "truncated"),
]

#: Byte-level faults over one file of each format, seeded: the result is an error naming the file or correct.
BYTE_TARGETS: list[tuple[str, str, str]] = [
    ("osm", "", "either"),
    ("world", MANIFEST, "error"),  # the manifest's checksums or JSON catch every flip and cut
    ("world", FIRST_DRIVE, "error"),
    ("world", "roads.osm", "error"),
    ("world", "semantic.png", "error"),
    ("dataset-info", MANIFEST, "either"),
    ("avl-v1", "sequences.json", "either"),
    ("avl-v1", f"{SEQ}/poses.npy", "either"),
    ("avl-v1", f"{SEQ}/semantic/10.png", "either"),
    ("config", "", "either"),
    ("commonroad", "", "either"),
    ("scenarionet", "", "either"),
]
SEEDS = (0, 1, 2)
for fmt, target, expect in BYTE_TARGETS:
    for seed in SEEDS:
        for label, mutation in (("truncate", truncate), ("bitflip", bitflip)):
            if label == "truncate" and expect == "either" and target.endswith(".png"):
                continue  # a cut PNG is always refused: covered by the "error" rows' kind
            CASES.append(Case(fmt, target, mutation, f"{label}-{seed}", expect, seed=seed))


def _feather_set(path: Path, column: str, row: int, value: float) -> None:
    import pyarrow as pa
    import pyarrow.feather as feather

    table = feather.read_table(path)
    arr = table.column(column).to_numpy().copy()
    arr[row] = value
    table = table.set_column(table.column_names.index(column), column, pa.array(arr))
    feather.write_feather(table, path)


def _prepare_input(case: Case, request, tmp_path: Path) -> tuple[Path, Path]:
    """Copy the format's valid input to ``tmp_path/in`` and return (input, the file to mutate)."""
    fmt_name = "world" if case.fmt == "world-nohash" else case.fmt
    src = FORMATS[fmt_name].source(request)
    dst = tmp_path / "in" / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        dst.parent.mkdir(parents=True)
        shutil.copy(src, dst)
    if case.fmt == "world-nohash":
        m = json.loads((dst / MANIFEST).read_text())
        m["file_sha256"] = {}
        (dst / MANIFEST).write_text(json.dumps(m))
    target = dst / case.target if case.target else dst
    return dst, target


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_fault(case: Case, request, tmp_path, cli, sentinel, tree_digest):
    inp, target = _prepare_input(case, request, tmp_path)
    case.mutation(target, random.Random(f"{case.id}:{case.seed}"))
    fmt = FORMATS["world" if case.fmt == "world-nohash" else case.fmt]
    out = tmp_path / "out"
    if fmt.name == "checkpoint":
        (tmp_path / "data").symlink_to(request.getfixturevalue("fault_dataset"))
    before = tree_digest(tmp_path / "in")
    res = cli(fmt.argv(inp, out))
    assert res.rc in (0, 2), (res.rc, res.err[-2000:])
    if case.expect == "error":
        assert res.rc == 2, f"accepted a fault: {res.out[-500:]}"
    if res.rc == 2:
        line = res.error_line()
        name = case.names or (target.name if case.target or target.is_file() else inp.name)
        assert name in line or str(out.parent / "no-such-dataset") in line, line
    else:
        fmt.ok(out, res.out)
    assert tree_digest(tmp_path / "in") == before, "the command changed its input"
    sentinel.check()
    assert not (out / ".tridentnet.lock").exists()


def test_every_format_has_cases():
    covered = {"world" if c.fmt == "world-nohash" else c.fmt for c in CASES}
    assert covered == set(FORMATS)
