"""Datasets from several worlds as one: ``tridentnet dataset merge SRC[:train|:test|:keep]... --out DIR``.

A merged dataset is a dataset folder (format ``tridentnet-dataset`` v1, read by :class:`DatasetReader`,
so ``train``, ``evaluate`` and ``visualize`` run on it unchanged) whose ``manifest.json`` lists the drives of
every source and where their shards are (``shard_paths``: drive id → folder relative to the merged dataset);
no sample is copied. The split is by recording, never by frame: a source marked ``:train`` or ``:test`` goes
whole into that split, ``:keep`` (the default) keeps its own split by drive, and the Python API also takes a
per-drive assignment (:func:`merge_datasets`). The manifest records every source (path, content hash, how its
drives were assigned) and the resulting split, so every figure computed on it can be reproduced.

Drive ids become ``<source name>__<drive id>`` (source name = the source folder's name, made unique) and drive
indices are renumbered 0, 1, … over the merged drives, so sample ids (``index · 1,000,000 + frame``) stay
unique. The new order interleaves the sources, each source's drives (in their own order) spread evenly over the
index range: training's validation hold-out (the drives with the highest indices, ``train/torch_data.py``)
then takes about the same share of every source, instead of whole sources that would never be trained on. All
sources must share the horizon, spacing and input spec (image sizes, resolutions, route-point layout).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from tridentnet import __version__
from tridentnet.data.manoeuvre import MANOEUVRE_NAMES
from tridentnet.data.store import FORMAT_NAME, FORMAT_VERSION, SAMPLE_ID_STRIDE, SPLITS, DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.io import atomic_write_json

ASSIGNMENTS = ("keep", "train", "test")
#: joins a source's name and its drive id into the merged drive id (which stays one path component).
ID_SEPARATOR = "__"
#: manifest entries every source must agree on.
MUST_MATCH = ("horizon", "spacing_m", "route_points")


def parse_source(spec: str) -> tuple[str, str]:
    """``"DIR"`` / ``"DIR:train"`` / ``"DIR:test"`` / ``"DIR:keep"`` → (DIR, assignment)."""
    head, sep, tail = spec.rpartition(":")
    if sep and tail in ASSIGNMENTS and head:
        return head, tail
    return spec, "keep"


def _compare(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def merge_datasets(
    sources: list[tuple[str | Path, str | dict[str, str]]],
    out: str | Path,
    note: str = "",
) -> dict:
    """Write a merged dataset at ``out`` over the shards of ``sources``; returns its manifest.

    Args:
        sources: (dataset folder, assignment) pairs; the assignment is ``"keep"``, ``"train"``, ``"test"`` or a
            dict drive id → ``"train"`` / ``"test"`` / ``"drop"`` (left out) covering every drive with samples
            of that source.
        out: the merged dataset folder (created; an existing one of this kind is rewritten).
        note: free text recorded in the manifest (e.g. the rule behind a per-drive assignment).

    Raises:
        TridentnetError: no sources, a source that is not a dataset, sources with different rules or image
            layouts, an unknown assignment, or ``out`` holding something other than a dataset.
    """
    from tridentnet.world.format import refuse_foreign_folder

    if not sources:
        raise TridentnetError("dataset merge: give at least one source dataset")
    out = Path(out)
    refuse_foreign_folder(out, FORMAT_NAME)
    readers = [(DatasetReader(p), a) for p, a in sources]
    ref = readers[0][0].manifest
    reader_spec = readers[0][0].input_spec
    names: list[str] = []
    drives, splits, shard_paths, source_docs = [], {s: [] for s in SPLITS}, {}, []
    counts = {s: dict.fromkeys(MANOEUVRE_NAMES, 0) for s in SPLITS}
    n = dict.fromkeys(SPLITS, 0)
    out.mkdir(parents=True, exist_ok=True)
    for reader, assign in readers:
        m = reader.manifest
        for key in MUST_MATCH:
            if not _compare(m.get(key), ref.get(key)):
                raise TridentnetError(
                    f"{reader.root}: its {key} ({json.dumps(m.get(key))[:80]}) differs from "
                    f"{readers[0][0].root}'s; only datasets built with the same rule and image layout merge"
                )
        if reader.input_spec != reader_spec:
            raise TridentnetError(
                f"{reader.root}: its input spec ({reader.input_spec}) differs from {readers[0][0].root}'s "
                f"({reader_spec}); only datasets built with the same image sizes, resolutions and layouts merge"
            )
        base = reader.root.resolve().name or "dataset"
        name, k = base, 2
        while name in names:
            name, k = f"{base}-{k}", k + 1
        names.append(name)
        own_split = {d: s for s, ds in m["splits"].items() for d in ds}
        if isinstance(assign, dict):
            missing = sorted(d for d in own_split if d not in assign)
            bad = sorted({str(v) for v in assign.values() if v not in (*SPLITS, "drop")})
            if missing or bad:
                raise TridentnetError(
                    f"{reader.root}: per-drive assignment lacks {missing[:3]} or names unknown splits {bad}"
                )
            split_of = {d: assign[d] for d in own_split if assign[d] != "drop"}
            how = "per drive"
        elif assign in ASSIGNMENTS:
            split_of = {d: (s if assign == "keep" else assign) for d, s in own_split.items()}
            how = assign
        else:
            raise TridentnetError(f"{reader.root}: unknown assignment {assign!r} (use keep, train or test)")
        mine = [d for d in m["drives"] if d["id"] in split_of]
        for k, d in enumerate(mine):
            mid = f"{name}{ID_SEPARATOR}{d['id']}"
            s = split_of[d["id"]]
            rank = ((k + 0.5) / len(mine), len(names))  # spread over the index range (see the module docstring)
            drives.append({"id": mid, "index": rank, "n_samples": int(d["n_samples"]), "split": s})
            shard_paths[mid] = os.path.relpath(reader.root.resolve() / "shards" / d["id"], out.resolve())
            n[s] += int(d["n_samples"])
        for s in m["splits"]:
            view = reader.split(s)
            drive_of = view.sample_ids // SAMPLE_ID_STRIDE
            index_of = {d["id"]: int(d["index"]) for d in m["drives"]}
            for drive_id in view.drive_ids:
                if drive_id not in split_of:
                    continue
                labels = view.manoeuvre[drive_of == index_of[drive_id]]
                for j, mname in enumerate(MANOEUVRE_NAMES):
                    counts[split_of[drive_id]][mname] += int(np.count_nonzero(labels == j))
        source_docs.append(
            {
                "name": name,
                "path": str(reader.root.resolve()),
                "content_sha256": str(m.get("content_sha256", "")),
                "world": m.get("world", {}),
                "assignment": how,
                "n_train": sum(
                    int(d["n_samples"]) for d in m["drives"] if d["id"] in split_of and split_of[d["id"]] == "train"
                ),
                "n_test": sum(
                    int(d["n_samples"]) for d in m["drives"] if d["id"] in split_of and split_of[d["id"]] == "test"
                ),
            }
        )
    drives.sort(key=lambda d: d["index"])
    for i, d in enumerate(drives):
        d["index"] = i
        splits[d["split"]].append(d["id"])
    content = json.dumps(
        [{"sha": s["content_sha256"], "assignment": s["assignment"]} for s in source_docs] + [splits], sort_keys=True
    ).encode()
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "created_by": f"tridentnet {__version__} dataset merge",
        "horizon": ref["horizon"],
        "spacing_m": ref["spacing_m"],
        "world": {"name": "+".join(names), "source": "merged", "sources": [s["world"] for s in source_docs]},
        "build": ref.get("build", {}),
        "input_spec": reader_spec.to_dict(),
        "images": ref.get("images", {}),
        "route_points": ref.get("route_points", {}),
        "waypoints": ref.get("waypoints", {}),
        "manoeuvre_names": list(MANOEUVRE_NAMES),
        "sample_id": "drive index * 1000000 + frame",
        "drives": drives,
        "split_rule": {"by": "recording (merge of datasets)", "note": note},
        "merged_from": source_docs,
        "shard_paths": shard_paths,
        "splits": splits,
        "n_train": n["train"],
        "n_test": n["test"],
        "manoeuvres": counts,
        "content_sha256": hashlib.sha256(content).hexdigest(),
    }
    atomic_write_json(out / "manifest.json", manifest)
    return manifest
