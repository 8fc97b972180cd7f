"""``tridentnet benchmark real --out DIR``: the real-data benchmark (``make real``), end to end and resumable.

Steps, each skipped when its output is complete:

1. **import** the shared real recordings (``../shared/data``, or ``--shared``) as worlds under ``DIR/worlds``:
   MONA-East and MONA-West (CommonRoad), SinD 7281 and 8101 (CommonRoad, one world per recording),
   INTERACTION DR_USA_Intersection_EP0 (track CSV + Lanelet2 map), nuScenes mini ``nuscenes_0`` and
   ``nuscenes_1`` (ScenarioNet); every recorded vehicle a drive;
2. **build** an H10-S3 and an H15-S2 dataset per world (``DIR/data/<preset>/worlds/<world>``; ``--presets``),
   zlib-packed, every ``--frame-stride`` th frame;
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
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tridentnet.cli_args import add_quiet, positive_int
from tridentnet.errors import TridentnetError
from tridentnet.io import atomic_write_json, atomic_write_text, sha256_file

log = logging.getLogger(__name__)

#: The paper's Table 1 (UC San Diego campus data).
PAPER = {
    "h10s3": {"ade_full_m": 1.056, "ade_half_m": 0.337, "fde_m": 2.448, "mde_m": 2.495},
    "h15s2": {"ade_full_m": 2.342, "ade_half_m": 0.754, "fde_m": 6.127},
}
METRIC_KEYS = (("ade_full_m", "ADE_FULL"), ("ade_half_m", "ADE_HALF"), ("fde_m", "FDE"), ("mde_m", "MDE"))
#: EP0 is one recording: its first two thirds (by time) train, its last third tests.
EP0_TRAIN_FRACTION = 2.0 / 3.0
#: ``make real``'s training budget (before ``--set``): 4 epochs of 300 steps of 32 samples (38,400 samples, about
#: 2.3 passes over the 16,509 H10-S3 training samples at frame stride 10), validation on 512 held-out samples.
TRAIN_BUDGET = ("train.epochs=4", "train.max_steps_per_epoch=300", "data.max_val_samples=512")
#: The runs of the benchmark: folder under DIR → (preset, what it is in the report).
RUNS = {
    "run": ("h10s3", "trained on the real training recordings"),
    "run-h15s2": ("h15s2", "trained on the real training recordings"),
    "run-finetune": ("h10s3", "synthetic campus pre-training + real fine-tuning"),
}
MULTIMODAL_KEYS = (
    ("min_ade_at_6_m", "minADE_6"),
    ("min_fde_at_6_m", "minFDE_6"),
    ("miss_rate_at_6", "miss rate @2 m (K=6)"),
)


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
    atomic_write_json(out / split_file(preset), doc)
    return {"doc": doc, "datasets": merged}


def split_file(preset: str) -> str:
    """The split's record under DIR: ``split.json`` for H10-S3, ``split-<preset>.json`` for the others."""
    return "split.json" if preset == "h10s3" else f"split-{preset}.json"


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


def train_model(run_dir: Path, train_dir: Path, overrides: tuple[str, ...], init_from: Path | None = None) -> dict:
    """Step 5: train (``init_from``: fine-tune) into ``run_dir``; a run with its epochs is left as it is, an
    interrupted one continues from its ``last.pt``."""
    from tridentnet.train.config import resolve_config
    from tridentnet.train.loop import train_run

    last = run_dir / "checkpoints" / "last.pt"
    history = run_dir / "history.json"
    cfg = resolve_config("default", overrides)
    if last.is_file() and history.is_file():
        done = len(json.loads(history.read_text()))
        if done >= cfg.train.epochs:
            _log(f"train: {run_dir.name} has its {done} epochs")
            return {"epochs_done": done, "run": str(run_dir)}
    _log(f"train: {run_dir.name}" + (f" (fine-tuning {init_from})" if init_from else ""))
    return train_run(cfg, train_dir, run_dir, resume=last.is_file(), overrides=overrides, init_from=init_from)


def _checkpoint_sha(run_dir: Path) -> str:
    p = run_dir / "checkpoints" / "best.pt"
    return sha256_file(p) if p.is_file() else ""


def evaluate(
    out: Path, run_dir: Path, datasets: dict[str, Path], tag: str, max_samples: int | None = None
) -> dict[str, dict]:
    """Step 6: ``tridentnet evaluate`` of ``run_dir`` on each source's test set (skipped when done for this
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


def _weighted_mean(pairs: list[tuple[float | None, int]]) -> float | None:
    """Σ v·n / Σ n over the pairs with a value and n > 0 (None when there is none)."""
    kept = [(v, n) for v, n in pairs if v is not None and n > 0]
    total = sum(n for _, n in kept)
    return float(sum(v * n for v, n in kept) / total) if total else None


def pooled(docs: list[dict]) -> dict:
    """The sample-weighted mean of several evaluations: the Table 1 metrics (model and baselines), the
    multimodality metrics and the per-manoeuvre metrics (weighted by each manoeuvre's samples)."""
    n = [int(d["n_samples"]) for d in docs]

    def mean(get) -> float | None:
        vals = [get(d) for d in docs]
        if any(v is None for v in vals):
            return None
        return _weighted_mean(list(zip(vals, n, strict=True)))

    out: dict = {"n_samples": sum(n), "baselines": {}}
    for key, _ in METRIC_KEYS:
        out[key] = mean(lambda d, key=key: d.get(key))
    for b in ("route_following", "constant_heading"):
        out["baselines"][b] = {
            key: mean(lambda d, key=key, b=b: d.get("baselines", {}).get(b, {}).get(key)) for key, _ in METRIC_KEYS
        }
    if all("multimodality" in d for d in docs):
        keys = set.intersection(*(set(d["multimodality"]) for d in docs))
        out["multimodality"] = {k: mean(lambda d, k=k: d["multimodality"][k]) for k in sorted(keys)}
    manoeuvres = list(dict.fromkeys(m for d in docs for m in d.get("per_manoeuvre", {})))  # the evaluation's order
    out["per_manoeuvre"] = {}
    for man in manoeuvres:
        rows = [d.get("per_manoeuvre", {}).get(man, {}) for d in docs]
        counts = [int(r.get("n_samples", 0) or 0) for r in rows]
        entry: dict = {"n_samples": sum(counts)}
        for key, _ in METRIC_KEYS:
            entry[key] = _weighted_mean([(r.get(key), c) for r, c in zip(rows, counts, strict=True)])
        out["per_manoeuvre"][man] = entry
    return out


def _fmt(v: float | None, pct: bool = False) -> str:
    if v is None:
        return "–"
    return f"{100 * v:.1f} %" if pct else f"{v:.3f}"


def _row(label: str, m: dict) -> str:
    return f"| {label} | " + " | ".join(_fmt(m.get(k)) for k, _ in METRIC_KEYS) + " |"


def _table1(label: str, preset: str, results: dict[str, dict], name: str) -> list[str]:
    """One source's Table 1 for one preset: every model, the baselines, the paper."""
    tag = preset.upper()
    models = [(k, v) for k, v in results.items() if v.get(name)]
    first = models[0][1][name]
    b = first.get("baselines", {})
    lines = [
        f"### {label} ({first.get('n_samples')} samples)",
        "",
        "| model | " + " | ".join(f"{lab} (m)" for _, lab in METRIC_KEYS) + " |",
        "|---|" + "---:|" * len(METRIC_KEYS),
    ]
    for run_label, by_source in models:
        lines.append(_row(f"TridentNet-{tag}, {run_label}", by_source[name]))
    lines += [
        _row("Route following (OSM route from GPS, right lane)", b.get("route_following", {})),
        _row("Constant heading", b.get("constant_heading", {})),
        _row(f"TridentNet-{tag}, UC San Diego data (paper)", PAPER[preset]),
        "",
    ]
    return lines


def _model_entry(m: dict) -> dict:
    entry = {k: m.get(k) for k, _ in METRIC_KEYS}
    if "multimodality" in m:
        entry["multimodality"] = {k: m["multimodality"].get(k) for k, _ in MULTIMODAL_KEYS}
    return entry


def write_report(
    out: Path,
    splits: dict[str, dict],
    results: dict[str, dict[str, dict]],
    seconds: dict,
    notes: list,
    figures: Sequence[Path] = (),
) -> Path:
    """Step 7: ``DIR/metrics.json`` and ``DIR/report.md``.

    Args:
        out: DIR.
        splits: preset → what :func:`split_datasets` returned.
        results: preset → model label → source (``test`` = all test recordings, ``test-<source>``) → the
            evaluation (:func:`evaluate`); the first model of a preset also gives the baselines' rows.
        seconds: step → wall-clock seconds.
        notes: free lines for the notes section.
        figures: PNGs to show (Figure-6 panels), paths under ``out``.
    """
    metrics: dict = {"presets": {}, "seconds": seconds, "notes": notes}
    lines = [
        "# tridentnet real benchmark",
        "",
        "Real recorded traffic (`../shared/data`), every recorded vehicle a drive; split by recording (never by "
        "frame). Training: MONA-East, SinD 7281, the first two thirds of INTERACTION EP0, nuscenes_0. "
        "Testing: MONA-West, SinD 8101, the last third of EP0, nuscenes_1 (the split: `split.json`).",
        "",
    ]
    for preset, by_model in results.items():
        if not by_model:
            continue
        split = splits[preset]
        tag = preset.upper()
        lines += [
            f"## {tag}",
            "",
            "Samples: " + ", ".join(f"{k} {v['train'] + v['test']}" for k, v in split["doc"]["n"].items()) + ".",
            "",
        ]
        main_label, main = next(iter(by_model.items()))
        doc: dict = {"split": split["doc"], "results": {}}
        order = ["test"] + [k for k in main if k != "test"]
        for name in order:
            m = main[name]
            b = m.get("baselines", {})
            entry = {"n_samples": m.get("n_samples"), "models": {}}
            for label, by_source in by_model.items():
                if name in by_source:
                    entry["models"][label] = _model_entry(by_source[name])
            entry["route_following"] = {k: b.get("route_following", {}).get(k) for k, _ in METRIC_KEYS}
            entry["constant_heading"] = {k: b.get("constant_heading", {}).get(k) for k, _ in METRIC_KEYS}
            doc["results"][name] = entry
            label = "All test recordings" if name == "test" else name.removeprefix("test-")
            lines += _table1(label, preset, by_model, name)
            if name == "test":
                lines += _goal_lines(m) + [""]
                lines += _multimodal_table(by_model) + _manoeuvre_table(main_label, m)
        metrics["presets"][preset] = doc
    if figures:
        lines += ["## Figure 6 on real test scenes (H10-S3 model)", ""]
        lines += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figures] + [""]
    lines += ["## Notes", "", *[f"- {n}" for n in notes], "", "## Time per step (s)", ""]
    lines += [f"- {k}: {v:.0f}" for k, v in seconds.items()]
    lines += [f"- total: {sum(seconds.values()):.0f} (summed over every invocation into this folder: `timing.json`)"]
    atomic_write_json(out / "metrics.json", metrics)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _goal_lines(overall: dict) -> list[str]:
    lines = []
    for bname in ("route_following", "constant_heading"):
        bm = overall.get("baselines", {}).get(bname, {})
        for key, lab in (("ade_full_m", "ADE_FULL"), ("fde_m", "FDE")):
            if bm.get(key) and overall.get(key) is not None:
                rel = overall[key] / bm[key] - 1.0
                where = "below" if rel < 0 else "above"
                who = bname.replace("_", " ")
                lines.append(f"- {lab}: {overall[key]:.3f} m, {abs(rel):.0%} {where} {who} ({bm[key]:.3f} m).")
    return lines


def _multimodal_table(by_model: dict[str, dict]) -> list[str]:
    rows = [
        (label, r["test"]["multimodality"]) for label, r in by_model.items() if "multimodality" in r.get("test", {})
    ]
    if not rows:
        return []
    lines = [
        "Over the 12 modes (all test recordings; modes ranked by probability; miss: no mode ends within 2 m):",
        "",
        "| model | ADE_FULL of z* (m) | " + " | ".join(lab for _, lab in MULTIMODAL_KEYS) + " |",
        "|---|---:|" + "---:|" * len(MULTIMODAL_KEYS),
    ]
    for label, mm in rows:
        ade = by_model[label]["test"].get("ade_full_m")
        cells = [_fmt(mm.get(k), pct=k.startswith("miss")) for k, _ in MULTIMODAL_KEYS]
        lines.append(f"| {label} | {_fmt(ade)} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _manoeuvre_table(label: str, overall: dict) -> list[str]:
    per = overall.get("per_manoeuvre", {})
    if not per:
        return []
    lines = [
        f"Per manoeuvre (the model {label}, all test recordings):",
        "",
        "| manoeuvre | samples | " + " | ".join(f"{lab} (m)" for _, lab in METRIC_KEYS) + " |",
        "|---|---:|" + "---:|" * len(METRIC_KEYS),
    ]
    for man, m in per.items():
        lines.append(f"| {man} | {m['n_samples']} | " + " | ".join(_fmt(m.get(k)) for k, _ in METRIC_KEYS) + " |")
    return [*lines, ""]


def draw_figures(out: Path, run_dir: Path, test_dir: Path, n: int = 4) -> list[Path]:
    """Figures of ``run_dir`` on the real test scenes (``DIR/figures``, ``tridentnet visualize``): Figure 6 (turns
    first), the left/right-turn grids and the error by waypoint; returns those that exist (skipped when drawn)."""
    from tridentnet.viz.visualize import visualize_run

    fig_dir = out / "figures"
    names = ("figure6.png", "grid_left.png", "grid_right.png", "error_by_waypoint.png")
    if not (fig_dir / "error_by_waypoint.png").is_file():  # written last
        _log("figures: Figure 6 on the real test scenes")
        visualize_run(run_dir, test_dir, fig_dir, n=n, device="cpu", progress=False)
    return [fig_dir / name for name in names if (fig_dir / name).is_file()]


def run_benchmark(
    out_dir: str | Path,
    shared: str | Path,
    overrides: tuple[str, ...] = (),
    frame_stride: int = 10,
    campus_run: str | Path | None = None,
    presets: tuple[str, ...] = ("h10s3", "h15s2"),
    eval_max_samples: int | None = 1500,
    finetune_epochs: int = 2,
    campus: bool = True,
    figures: bool = True,
) -> Path:
    """Run every step into ``out_dir`` (resumable); returns ``report.md``.

    ``overrides`` apply after :data:`TRAIN_BUDGET` to every run trained here (``train.threads=1``, …); the
    fine-tuning run trains ``finetune_epochs`` epochs. ``campus_run``: a model trained on the synthetic campus
    (None: train one into ``DIR/campus``); ``campus=False`` skips the zero-shot and fine-tuning rows.
    """
    out, shared = Path(out_dir), Path(shared)
    if not shared.is_dir():
        raise TridentnetError(f"{shared}: the shared real data folder is absent (see its README)")
    unknown = [p for p in presets if p not in PAPER]
    if unknown or "h10s3" not in presets:
        raise TridentnetError(f"presets: {', '.join(presets)}: choose from {', '.join(PAPER)}, h10s3 among them")
    out.mkdir(parents=True, exist_ok=True)
    overrides = (*TRAIN_BUDGET, *overrides)
    # wall-clock seconds per step, summed over every invocation (a resumed run adds what it still had to do)
    timing = out / "timing.json"
    seconds: dict[str, float] = json.loads(timing.read_text()) if timing.is_file() else {}
    notes: list[str] = []

    def timed(step: str, fn, *args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[step] = seconds.get(step, 0.0) + time.perf_counter() - t
            atomic_write_json(timing, seconds)

    for world, why in timed("import", import_worlds, out, shared).items():
        notes.append(f"world {world} not imported: {why}")
    for preset in presets:
        for ddir, why in timed(f"build {preset}", build_datasets, out, preset, frame_stride).items():
            notes.append(f"dataset {Path(ddir).relative_to(out)} not built: {why}")
    splits = {preset: split_datasets(out, preset) for preset in presets}
    if campus and campus_run is None:
        from tridentnet.demo import train_campus_model

        threads = tuple(o for o in overrides if o.startswith("train.threads="))
        campus_run = timed("campus model", train_campus_model, out / "campus", overrides=threads)
        notes.append("synthetic campus model: `make demo`'s world, dataset and training configuration (DIR/campus)")
    elif campus_run is not None:
        notes.append(f"synthetic campus model: {campus_run}")
    results: dict[str, dict[str, dict]] = {p: {} for p in presets}
    for run_name, (preset, label) in RUNS.items():
        if preset not in presets or (run_name == "run-finetune" and campus_run is None):
            continue
        run_dir = out / run_name
        train_dir = splits[preset]["datasets"]["train"]
        if run_name == "run-finetune":
            ft = (*overrides, f"train.epochs={finetune_epochs}")
            timed(f"train {run_name}", train_model, run_dir, train_dir, ft, init_from=Path(campus_run))
        else:
            timed(f"train {run_name}", train_model, run_dir, train_dir, overrides)
        ds = splits[preset]["datasets"]
        results[preset][label] = timed("evaluate", evaluate, out, run_dir, ds, run_name, eval_max_samples)
    if campus_run is not None:
        ds = splits["h10s3"]["datasets"]
        zero_shot = timed("evaluate", evaluate, out, Path(campus_run), ds, "campus", eval_max_samples)
        results["h10s3"]["synthetic campus only (zero-shot)"] = zero_shot
    figs = timed("figures", draw_figures, out, out / "run", splits["h10s3"]["datasets"]["test"]) if figures else []
    notes.append(
        f"training: {', '.join(overrides)}; fine-tuning: {finetune_epochs} epochs; frame stride {frame_stride}"
    )
    if eval_max_samples:
        notes.append(f"each source's test set evaluated on at most {eval_max_samples} samples, evenly spaced")
    return write_report(out, splits, results, seconds, notes, figs)


def _presets(text: str) -> tuple[str, ...]:
    return tuple(p.strip() for p in text.split(",") if p.strip())


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``benchmark real``."""
    p = subparsers.add_parser("benchmark", help="benchmarks on real data (benchmark real)")
    sub = p.add_subparsers(dest="benchmark_name", metavar="NAME")
    sub.required = True
    r = sub.add_parser(
        "real",
        help="import the shared real recordings, build H10-S3 and H15-S2, train, fine-tune, evaluate: DIR/report.md",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    r.add_argument("--out", type=Path, default=Path("real"), help="output folder (default: real)")
    default_shared = Path(__file__).resolve().parents[3] / "shared" / "data"
    r.add_argument("--shared", type=Path, default=default_shared, help="the shared real data folder")
    r.add_argument(
        "--campus-run", type=Path, default=None, help="a run trained on the synthetic campus (default: train one)"
    )
    r.add_argument("--no-campus", action="store_true", help="skip the campus model (zero-shot and fine-tuning rows)")
    r.add_argument(
        "--frame-stride", type=positive_int, default=10, help="keep every Nth 10 Hz frame as a sample (default 10)"
    )
    r.add_argument("--presets", type=_presets, default=("h10s3", "h15s2"), help="default h10s3,h15s2")
    r.add_argument("--finetune-epochs", type=positive_int, default=2, help="epochs of real fine-tuning (default 2)")
    r.add_argument(
        "--eval-max-samples",
        type=positive_int,
        default=1500,
        help="evaluate each test source on at most N samples, evenly spaced (default 1500)",
    )
    r.add_argument("--no-figures", action="store_true", help="skip the Figure-6 panels")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="training config override, after the benchmark's budget (" + ", ".join(TRAIN_BUDGET) + ")",
    )
    add_quiet(r)
    r.set_defaults(
        func=lambda a: (
            run_benchmark(
                a.out,
                a.shared,
                tuple(a.overrides),
                a.frame_stride,
                a.campus_run,
                a.presets,
                a.eval_max_samples,
                a.finetune_epochs,
                campus=not a.no_campus,
                figures=not a.no_figures,
            ),
            0,
        )[1]
    )
