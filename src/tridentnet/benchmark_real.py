"""``tridentnet benchmark real --out DIR``: the real-data benchmark (``make real``), end to end and resumable.

Steps, each skipped when its output is complete:

1. **import** the shared real recordings (``../shared/data``, or ``--shared``) as worlds under ``DIR/worlds``:
   MONA-East and MONA-West (CommonRoad), SinD 7281 and 8101 (CommonRoad, one world per recording),
   INTERACTION DR_USA_Intersection_EP0 (track CSV + Lanelet2 map), nuScenes mini ``nuscenes_0`` and
   ``nuscenes_1`` (ScenarioNet); every recorded vehicle a drive;
2. **build** an H10-S3 dataset per world (``DIR/data/h10s3/<world>``; ``--h15`` adds H15-S2), zlib-packed, every
   ``--frame-stride`` th frame;
3. **split by recording** (:data:`SPLIT`): training MONA-East, SinD 7281, the first two thirds of EP0 (drives
   that end before 2/3 of the recording's time) and nuscenes_0; testing MONA-West, SinD 8101, the last third of
   EP0 (drives that start after it; drives across the border are in neither) and nuscenes_1 — merged datasets
   ``DIR/data/h10s3/{train,test}`` and one test set per source (``test-<source>``), written down in
   ``DIR/split.json`` and in each merged manifest;
4. **train** TridentNet (default config, ``--set`` overrides) into ``DIR/run`` (resumed if interrupted);
5. **evaluate** the run (and ``--campus-run``, a model trained on the synthetic campus, zero-shot) on each
   source's test set, beside route following and constant heading; the figures over all test recordings are the
   sample-weighted means of the sources' (exact: every metric is a mean over samples);
6. write ``DIR/metrics.json`` and ``DIR/report.md`` (the paper's Table 1 per source and overall).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from tridentnet.cli_args import add_quiet, positive_int
from tridentnet.errors import TridentnetError
from tridentnet.io import atomic_write_json, atomic_write_text

log = logging.getLogger(__name__)

#: The paper's Table 1 (UC San Diego campus data).
PAPER = {
    "h10s3": {"ade_full_m": 1.056, "ade_half_m": 0.337, "fde_m": 2.448, "mde_m": 2.495},
    "h15s2": {"ade_full_m": 2.342, "ade_half_m": 0.754, "fde_m": 6.127},
}
METRIC_KEYS = (("ade_full_m", "ADE_FULL"), ("ade_half_m", "ADE_HALF"), ("fde_m", "FDE"), ("mde_m", "MDE"))
#: EP0 is one recording: its first two thirds (by time) train, its last third tests.
EP0_TRAIN_FRACTION = 2.0 / 3.0


@dataclass(frozen=True)
class Source:
    """One imported recording (or set of recordings) of the benchmark.

    Attributes:
        name: the source's name in the report.
        importer: ``commonroad``, ``interaction`` or ``scenarionet``.
        inputs: paths relative to the shared data folder.
        world: the world folder under ``DIR/worlds`` (the importer may write sub-worlds below it).
        split: ``train``, ``test`` or ``by_time`` (EP0).
        select: only the sub-worlds whose name contains this (SinD's two recordings import together).
    """

    name: str
    importer: str
    inputs: tuple[str, ...]
    world: str
    split: str
    select: str = ""


SPLIT: tuple[Source, ...] = (
    Source("MONA-East", "commonroad", ("commonroad/MONA-East",), "mona-east", "train"),
    Source("MONA-West", "commonroad", ("commonroad/MONA-West",), "mona-west", "test"),
    Source("SinD 7281", "commonroad", ("commonroad/SinD",), "sind", "train", select="7281"),
    Source("SinD 8101", "commonroad", ("commonroad/SinD",), "sind", "test", select="8101"),
    Source(
        "INTERACTION EP0",
        "interaction",
        (
            "interaction/DR_USA_Intersection_EP0/vehicle_tracks_000.csv",
            "interaction/DR_USA_Intersection_EP0/DR_USA_Intersection_EP0.osm",
        ),
        "interaction-ep0",
        "by_time",
    ),
    Source("nuScenes nuscenes_0", "scenarionet", ("scenarionet/nuscenes_0",), "nuscenes_0", "train"),
    Source("nuScenes nuscenes_1", "scenarionet", ("scenarionet/nuscenes_1",), "nuscenes_1", "test"),
)


def _log(msg: str) -> None:
    log.info("benchmark real: %s", msg)


def _cli(argv: list[str]) -> int:
    """``tridentnet ARGV`` in this process; an unknown subcommand (argparse exits) is its exit code."""
    from tridentnet.cli import main

    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2


def import_worlds(out: Path, shared: Path, seed: int = 0) -> dict[str, str]:
    """Step 1. Returns world folder → why it is missing, for the imports that failed (others succeeded)."""
    failed: dict[str, str] = {}
    done: set[str] = set()
    for src in SPLIT:
        if src.world in done:
            continue
        done.add(src.world)
        wdir = out / "worlds" / src.world
        if (wdir / "manifest.json").is_file() or any(wdir.glob("*/manifest.json")):
            _log(f"world {src.world}: already imported")
            continue
        inputs = [str(shared / p) for p in src.inputs]
        missing = [p for p in inputs if not Path(p).exists()]
        if missing:
            failed[src.world] = f"input {missing[0]} is absent"
            continue
        if src.importer == "interaction":
            argv = ["world", "import", "interaction", inputs[0], "--map", inputs[1]]
        else:
            argv = ["world", "import", src.importer, *inputs]
        _log(f"world {src.world}: importing ({src.importer})")
        rc = _cli([*argv, "--out", str(wdir), "--seed", str(seed)])
        if rc != 0:
            failed[src.world] = f"tridentnet {' '.join(argv[:3])} exited {rc}"
    return failed


def source_worlds(out: Path, src: Source) -> list[Path]:
    """The world folders of a source (the importer's one world, or its sub-worlds matching ``select``)."""
    wdir = out / "worlds" / src.world
    if (wdir / "manifest.json").is_file():
        return [wdir]
    return sorted(p.parent for p in wdir.glob("*/manifest.json") if src.select in p.parent.name)


def build_datasets(out: Path, preset: str, frame_stride: int) -> dict[str, str]:
    """Step 2: one packed dataset per world. Returns dataset folder → error for the builds that failed."""
    from tridentnet.data.build import build_dataset, resolve_config

    cfg = resolve_config(preset, None, None, frame_stride=frame_stride, image_codec="zlib")
    failed = {}
    for world in sorted({w for src in SPLIT for w in source_worlds(out, src)}):
        ddir = dataset_dir(out, preset, world)
        _log(f"dataset {ddir.relative_to(out)}: building (resumes)")
        try:
            build_dataset(world, ddir, cfg)
        except TridentnetError as exc:  # e.g. a world whose drives too short for H·S: the report says so
            failed[str(ddir)] = str(exc)
            _log(f"dataset {ddir.name}: {exc}")
    return failed


def dataset_dir(out: Path, preset: str, world: Path) -> Path:
    """The folder of the ``preset`` dataset built from the world folder ``world`` (under ``out/worlds``)."""
    rel = world.relative_to(out / "worlds")
    return out / "data" / preset / "worlds" / "__".join(rel.parts)


def _by_time_assignment(world: Path, ddir: Path) -> tuple[dict[str, str], dict[str, str]]:
    """EP0's split by time: (train assignment, test assignment) drive → split; drives across the border at
    ``EP0_TRAIN_FRACTION`` of the recording's time are in neither."""
    from tridentnet.data.store import DatasetReader
    from tridentnet.world.format import World

    w = World(world, verify=False)
    starts = w.manifest.extra.get("drive_start_s", {})
    if not starts:
        raise TridentnetError(f"{world}: manifest lacks extra.drive_start_s (re-import it) to split EP0 by time")
    ends = {e.id: float(starts[e.id]) + (e.n_frames - 1) * 0.1 for e in w.manifest.drives if e.id in starts}
    t0, t1 = min(starts.values()), max(ends.values())
    border = t0 + EP0_TRAIN_FRACTION * (t1 - t0)
    drives = [d["id"] for d in DatasetReader(ddir).manifest["drives"] if d["split"] is not None]
    train = {d: "train" for d in drives if ends.get(d, 1e18) <= border}
    test = {d: "test" for d in drives if float(starts.get(d, -1e18)) >= border}
    return train, test


def split_datasets(out: Path, preset: str) -> dict:
    """Step 3: the merged train and test datasets and one test set per source; writes ``DIR/split.json``."""
    from tridentnet.data.store import DatasetReader

    root = out / "data" / preset
    train_sources, test_sources = [], []
    per_source: dict[str, list] = {}
    doc: dict = {"rule": "by recording (never by frame)", "preset": preset, "sources": []}
    for src in SPLIT:
        entry = {"source": src.name, "split": src.split, "datasets": []}
        for world in source_worlds(out, src):
            ddir = dataset_dir(out, preset, world)
            if not (ddir / "manifest.json").is_file():
                continue
            entry["datasets"].append(str(ddir.relative_to(out)))
            if src.split == "by_time":
                tr, te = _by_time_assignment(world, ddir)
                train_sources.append((ddir, tr))
                test_sources.append((ddir, te))
                per_source.setdefault(src.name, []).append((ddir, te))
                entry["train_drives"], entry["test_drives"] = sorted(tr), sorted(te)
                entry["border_fraction"] = EP0_TRAIN_FRACTION
            elif src.split == "train":
                train_sources.append((ddir, "train"))
            else:
                test_sources.append((ddir, "test"))
                per_source.setdefault(src.name, []).append((ddir, "test"))
        doc["sources"].append(entry)
    if not train_sources or not test_sources:
        raise TridentnetError(f"{out}: no training or no test dataset was built (see the import/build errors)")

    merged = {"train": _merge_subset(root / "train", train_sources, "train")}
    merged["test"] = _merge_subset(root / "test", test_sources, "test")
    for name, pairs in per_source.items():
        merged[f"test-{name}"] = _merge_subset(root / f"test-{_slug(name)}", pairs, "test")
    doc["datasets"] = {k: str(v.relative_to(out)) for k, v in merged.items()}
    doc["n"] = {k: {s: int(DatasetReader(v).manifest[f"n_{s}"]) for s in ("train", "test")} for k, v in merged.items()}
    atomic_write_json(out / "split.json", doc)
    return {"doc": doc, "datasets": merged}


def _all_drives(ddir: Path) -> list[str]:
    from tridentnet.data.store import DatasetReader

    return [d for ds in DatasetReader(ddir).manifest["splits"].values() for d in ds]


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-")


def _merge_subset(target: Path, pairs: list, split: str) -> Path:
    """Merge ``pairs`` (dataset, ``"train"`` / ``"test"`` / per-drive dict) into ``target``, keeping only the
    drives assigned to ``split`` (a per-drive dict's other drives are left out)."""
    from tridentnet.data.multi import merge_datasets

    sources = []
    for ddir, a in pairs:
        wanted = {}
        for d in _all_drives(ddir):
            assigned = a if isinstance(a, str) else a.get(d)
            wanted[d] = split if assigned == split else "drop"
        if split in wanted.values():
            sources.append((ddir, wanted))
    if not sources:
        raise TridentnetError(f"{target}: no drives for the {split} split")
    merge_datasets(sources, target, note=f"benchmark real: the {split} recordings only")
    return target


def train(out: Path, train_dir: Path, overrides: tuple[str, ...]) -> dict:
    """Step 4: train into ``DIR/run`` (continued with ``--resume`` semantics when interrupted)."""
    from tridentnet.train.config import resolve_config
    from tridentnet.train.loop import main

    run_dir = out / "run"
    last = run_dir / "checkpoints" / "last.pt"
    history = run_dir / "history.json"
    cfg = resolve_config("default", overrides)
    if last.is_file() and history.is_file():
        done = len(json.loads(history.read_text()))
        if done >= cfg.train.epochs:
            _log(f"train: {run_dir} has its {done} epochs")
            return {"epochs_done": done, "run": str(run_dir)}
    return main(cfg, train_dir, run_dir, resume=last.is_file(), overrides=overrides)


def _checkpoint_sha(run_dir: Path) -> str:
    p = run_dir / "checkpoints" / "best.pt"
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""


def evaluate(
    out: Path, run_dir: Path, datasets: dict[str, Path], tag: str, max_samples: int | None = None
) -> dict[str, dict]:
    """Step 5: ``tridentnet evaluate`` of ``run_dir`` on each source's test set (skipped when done for this
    checkpoint), and the overall figures over all test recordings: the sample-weighted mean of the sources'
    (exact, as every Table 1 metric is a mean over samples; each test sample belongs to exactly one source).
    ``max_samples`` caps each source's evaluation at that many samples, evenly spaced (None: all)."""
    import torch

    from tridentnet.evaluation.config import EvalConfig
    from tridentnet.evaluation.runner import evaluate_run

    torch.set_num_threads(1)  # on a shared 2-core machine more threads thrash (10x slower measured)
    sha = _checkpoint_sha(run_dir)
    results = {}
    for name, ddir in datasets.items():
        if not name.startswith("test-"):
            continue
        path = out / "eval" / tag / f"{_slug(name)}.json"
        if path.is_file():
            doc = json.loads(path.read_text())
            if doc.get("checkpoint_sha256") == sha and doc.get("max_samples") == max_samples:
                results[name] = doc
                continue
        _log(f"evaluate {tag} on {name}")
        cfg = EvalConfig(split="test", perturbations=(), timing_frames=0, max_samples=max_samples)
        res = evaluate_run(run_dir, ddir, cfg, out_path=path.with_name(path.stem + ".full.json"))
        doc = {"checkpoint_sha256": sha, "dataset": str(ddir), "max_samples": max_samples, **res.metrics}
        atomic_write_json(path, doc)
        results[name] = doc
    if results:
        results = {"test": pooled(list(results.values())), **results}
    return results


def pooled(docs: list[dict]) -> dict:
    """The sample-weighted mean of the Table 1 metrics (model and baselines) of several evaluations."""
    n = [int(d["n_samples"]) for d in docs]
    total = max(sum(n), 1)

    def mean(get) -> float | None:
        vals = [get(d) for d in docs]
        if any(v is None for v in vals):
            return None
        return float(sum(v * k for v, k in zip(vals, n, strict=True)) / total)

    out: dict = {"n_samples": sum(n), "baselines": {}}
    for key, _ in METRIC_KEYS:
        out[key] = mean(lambda d, key=key: d.get(key))
    for b in ("route_following", "constant_heading"):
        out["baselines"][b] = {
            key: mean(lambda d, key=key, b=b: d.get("baselines", {}).get(b, {}).get(key)) for key, _ in METRIC_KEYS
        }
    return out


def _row(label: str, m: dict) -> str:
    return f"| {label} | " + " | ".join(f"{m[k]:.3f}" if k in m else "–" for k, _ in METRIC_KEYS) + " |"


def write_report(out: Path, preset: str, split: dict, ours: dict, campus: dict, seconds: dict, notes: list) -> Path:
    """Step 6: ``DIR/metrics.json`` and ``DIR/report.md``."""
    order = ["test"] + [k for k in ours if k not in ("test", "train")]
    metrics = {"preset": preset, "split": split["doc"], "seconds": seconds, "notes": notes, "results": {}}
    lines = [
        "# tridentnet real benchmark",
        "",
        "Real recorded traffic (`../shared/data`), every recorded vehicle a drive; split by recording (never by "
        "frame). Training: MONA-East, SinD 7281, the first two thirds of INTERACTION EP0, nuscenes_0. "
        "Testing: MONA-West, SinD 8101, the last third of EP0, nuscenes_1 (the split: `split.json`).",
        "",
        "Samples: " + ", ".join(f"{k} {v['train'] + v['test']}" for k, v in split["doc"]["n"].items()) + ".",
        "",
    ]
    for name in order:
        m = ours[name]
        b = m.get("baselines", {})
        label = "all test recordings" if name == "test" else name.removeprefix("test-")
        entry = {"n_samples": m.get("n_samples"), "model": {k: m.get(k) for k, _ in METRIC_KEYS}}
        entry["route_following"] = {k: b.get("route_following", {}).get(k) for k, _ in METRIC_KEYS}
        entry["constant_heading"] = {k: b.get("constant_heading", {}).get(k) for k, _ in METRIC_KEYS}
        if name in campus:
            entry["campus_zero_shot"] = {k: campus[name].get(k) for k, _ in METRIC_KEYS}
        metrics["results"][name] = entry
        lines += [
            f"## {label} ({m.get('n_samples')} samples)",
            "",
            "| model | " + " | ".join(f"{lab} (m)" for _, lab in METRIC_KEYS) + " |",
            "|---|" + "---:|" * len(METRIC_KEYS),
            _row(f"TridentNet-{preset.upper()}, trained on the real training recordings", m),
            _row("Route following (OSM route from GPS, right lane)", b.get("route_following", {})),
            _row("Constant heading", b.get("constant_heading", {})),
        ]
        if name in campus:
            lines.append(_row("TridentNet, synthetic campus only (zero-shot)", campus[name]))
        lines += [_row(f"TridentNet-{preset.upper()}, UC San Diego data (paper)", PAPER[preset]), ""]
    overall = ours["test"]
    for bname in ("route_following", "constant_heading"):
        bm = overall.get("baselines", {}).get(bname, {})
        for key, lab in (("ade_full_m", "ADE_FULL"), ("fde_m", "FDE")):
            if key in bm and key in overall:
                rel = overall[key] / bm[key] - 1.0
                where = "below" if rel < 0 else "above"
                who = bname.replace("_", " ")
                lines.append(f"- {lab}: {overall[key]:.3f} m, {abs(rel):.0%} {where} {who} ({bm[key]:.3f} m).")
    lines += ["", "## Notes", "", *[f"- {n}" for n in notes], "", "## Time per step (s)", ""]
    lines += [f"- {k}: {v:.0f}" for k, v in seconds.items()]
    atomic_write_json(out / "metrics.json", metrics)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def run_benchmark(
    out_dir: str | Path,
    shared: str | Path,
    overrides: tuple[str, ...] = (),
    frame_stride: int = 10,
    campus_run: str | Path | None = None,
    h15: bool = False,
    eval_max_samples: int | None = None,
) -> Path:
    """Run every step into ``out_dir`` (resumable); returns ``report.md``."""
    out, shared = Path(out_dir), Path(shared)
    if not shared.is_dir():
        raise TridentnetError(f"{shared}: the shared real data folder is absent (see its README)")
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    notes: list[str] = []
    t = time.perf_counter()
    for world, why in import_worlds(out, shared).items():
        notes.append(f"world {world} not imported: {why}")
    seconds["import"] = time.perf_counter() - t
    presets = ["h10s3", "h15s2"] if h15 else ["h10s3"]
    t = time.perf_counter()
    for preset in presets:
        for ddir, why in build_datasets(out, preset, frame_stride).items():
            notes.append(f"dataset {Path(ddir).relative_to(out)} not built: {why}")
    seconds["build"] = time.perf_counter() - t
    split = split_datasets(out, "h10s3")
    t = time.perf_counter()
    train(out, split["datasets"]["train"], overrides)
    seconds["train"] = time.perf_counter() - t
    t = time.perf_counter()
    ours = evaluate(out, out / "run", split["datasets"], "run", eval_max_samples)
    campus = evaluate(out, Path(campus_run), split["datasets"], "campus", eval_max_samples) if campus_run else {}
    seconds["evaluate"] = time.perf_counter() - t
    notes.append(f"training overrides: {', '.join(overrides) or 'none'}; frame stride {frame_stride}")
    if eval_max_samples:
        notes.append(f"each source's test set evaluated on at most {eval_max_samples} samples, evenly spaced")
    return write_report(out, "h10s3", split, ours, campus, seconds, notes)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``benchmark real``."""
    p = subparsers.add_parser("benchmark", help="benchmarks on real data (benchmark real)")
    sub = p.add_subparsers(dest="benchmark_name", metavar="NAME")
    sub.required = True
    r = sub.add_parser(
        "real",
        help="import the shared real recordings, build H10-S3, train, evaluate per source: DIR/report.md",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    r.add_argument("--out", type=Path, default=Path("real"), help="output folder (default: real)")
    default_shared = Path(__file__).resolve().parents[3] / "shared" / "data"
    r.add_argument("--shared", type=Path, default=default_shared, help="the shared real data folder")
    r.add_argument("--campus-run", type=Path, default=None, help="a run trained on the synthetic campus (zero-shot)")
    r.add_argument(
        "--frame-stride", type=positive_int, default=10, help="keep every Nth 10 Hz frame as a sample (default 10)"
    )
    r.add_argument("--h15", action="store_true", help="also build the H15-S2 datasets")
    r.add_argument(
        "--eval-max-samples", type=positive_int, default=None, help="evaluate each test source on at most N samples"
    )
    r.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="training config override"
    )
    add_quiet(r)
    r.set_defaults(
        func=lambda a: (
            run_benchmark(a.out, a.shared, tuple(a.overrides), a.frame_stride, a.campus_run, a.h15, a.eval_max_samples),
            0,
        )[1]
    )
