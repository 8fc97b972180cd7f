"""``tridentnet benchmark real``: the split by recording (whole sources, EP0 by time), the merged datasets, the
report — on small synthetic worlds standing in for the real recordings."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tridentnet.benchmark_real import (
    EP0_TRAIN_FRACTION,
    dataset_dir,
    run_benchmark,
    split_datasets,
    write_report,
)
from tridentnet.data.build import build_dataset, resolve_config
from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    """DIR with the small synthetic world standing in for MONA-East (train), MONA-West (test) and EP0 (by time)."""
    out = tmp_path_factory.mktemp("real")
    src = synthesize_world(tmp_path_factory.mktemp("w") / "small", preset="small", seed=0)
    cfg = resolve_config("h10s3", None, None, frame_stride=5, image_codec="zlib")
    for name in ("mona-east", "mona-west", "interaction-ep0"):
        shutil.copytree(src, out / "worlds" / name)
    # EP0: drives start 0, 60, 120, ... s on the recording's clock
    mpath = out / "worlds" / "interaction-ep0" / "manifest.json"
    m = json.loads(mpath.read_text())
    m["extra"]["drive_start_s"] = {d["id"]: 60.0 * i for i, d in enumerate(m["drives"])}
    mpath.write_text(json.dumps(m))
    # one build, copied: the three worlds are copies of one (same files, same shards)
    first = dataset_dir(out, "h10s3", out / "worlds" / "mona-east")
    build_dataset(out / "worlds" / "mona-east", first, cfg, workers=1, progress=False)
    for name in ("mona-west", "interaction-ep0"):
        shutil.copytree(first, dataset_dir(out, "h10s3", out / "worlds" / name))
    return out


def _n(ddir) -> int:
    m = DatasetReader(ddir).manifest
    return m["n_train"] + m["n_test"]


def test_split_by_recording(layout):
    split = split_datasets(layout, "h10s3")
    ds = split["datasets"]
    east = _n(dataset_dir(layout, "h10s3", layout / "worlds" / "mona-east"))
    west = _n(dataset_dir(layout, "h10s3", layout / "worlds" / "mona-west"))
    # EP0 by time, recomputed independently from the world's drive starts and lengths
    w = World(layout / "worlds" / "interaction-ep0")
    starts = w.manifest.extra["drive_start_s"]
    ends = {e.id: starts[e.id] + (e.n_frames - 1) * 0.1 for e in w.manifest.drives}
    border = min(starts.values()) + EP0_TRAIN_FRACTION * (max(ends.values()) - min(starts.values()))
    ep0 = DatasetReader(dataset_dir(layout, "h10s3", layout / "worlds" / "interaction-ep0")).manifest
    n_of = {d["id"]: d["n_samples"] for d in ep0["drives"] if d["split"]}
    ep0_train = sum(n for d, n in n_of.items() if ends[d] <= border)
    ep0_test = sum(n for d, n in n_of.items() if starts[d] >= border)
    assert ep0_train > 0 and ep0_test > 0 and ep0_train + ep0_test <= sum(n_of.values())
    train, test = DatasetReader(ds["train"]), DatasetReader(ds["test"])
    assert train.manifest["n_train"] == east + ep0_train and train.manifest["n_test"] == 0
    assert test.manifest["n_test"] == west + ep0_test and test.manifest["n_train"] == 0
    assert DatasetReader(ds["test-MONA-West"]).manifest["n_test"] == west
    assert DatasetReader(ds["test-INTERACTION EP0"]).manifest["n_test"] == ep0_test
    doc = json.loads((layout / "split.json").read_text())
    ep0_doc = next(s for s in doc["sources"] if s["source"] == "INTERACTION EP0")
    assert set(ep0_doc["train_drives"]).isdisjoint(ep0_doc["test_drives"])
    assert doc["n"]["train"]["train"] == east + ep0_train
    # no drive of a test recording is in training
    assert not set(train.manifest["splits"]["train"]) & set(test.manifest["splits"]["test"])


def test_report_tables(layout, tmp_path):
    split = split_datasets(layout, "h10s3")
    m = {"n_samples": 10, "ade_full_m": 1.0, "ade_half_m": 0.5, "fde_m": 2.0, "mde_m": 2.1}
    m["baselines"] = {
        "route_following": {"ade_full_m": 2.0, "ade_half_m": 1.0, "fde_m": 4.0, "mde_m": 4.0},
        "constant_heading": {"ade_full_m": 4.0, "ade_half_m": 1.0, "fde_m": 8.0, "mde_m": 8.0},
    }
    m["multimodality"] = {"min_ade_at_6_m": 0.5, "min_fde_at_6_m": 1.0, "miss_rate_at_6": 0.25}
    m["per_manoeuvre"] = {"straight": {"n_samples": 10, "ade_full_m": 1.0, "fde_m": 2.0}}
    ft = {**m, "ade_full_m": 0.9}
    results = {"h10s3": {"trained on the real training recordings": {"test": m, "test-MONA-West": m},
                         "fine-tuned": {"test": ft, "test-MONA-West": ft}}}  # fmt: skip
    path = write_report(tmp_path, {"h10s3": split}, results, {"train": 1.0}, ["a note"])
    text = path.read_text()
    assert "| TridentNet-H10S3, trained on the real training recordings | 1.000 | 0.500 | 2.000 | 2.100 |" in text
    assert "| TridentNet-H10S3, fine-tuned | 0.900 | 0.500 | 2.000 | 2.100 |" in text
    assert "| TridentNet-H10S3, UC San Diego data (paper) | 1.056 | 0.337 | 2.448 | 2.495 |" in text
    assert "- ADE_FULL: 1.000 m, 50% below route following (2.000 m)." in text
    assert "- FDE: 2.000 m, 75% below constant heading (8.000 m)." in text
    assert "| trained on the real training recordings | 1.000 | 0.500 | 1.000 | 25.0 % |" in text
    assert "| straight | 10 | 1.000 | – | 2.000 | – |" in text
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    res = metrics["presets"]["h10s3"]["results"]
    assert res["test-MONA-West"]["constant_heading"]["fde_m"] == 8.0
    assert np.isclose(res["test"]["models"]["fine-tuned"]["ade_full_m"], 0.9)
    assert res["test"]["models"]["fine-tuned"]["multimodality"]["miss_rate_at_6"] == 0.25


def test_benchmark_end_to_end(layout, tiny_run, tmp_path):
    """Every step on the stand-in worlds with a tiny budget: trained, fine-tuned (from the session's tiny run as the
    campus model) and zero-shot rows, figures; a second call redoes nothing."""
    out = tmp_path / "real"
    shutil.copytree(layout, out)
    (tmp_path / "shared").mkdir()  # the other sources are absent: their imports fail, noted in the report
    tiny = ("train.epochs=1", "train.max_steps_per_epoch=2", "train.batch_size=8", "data.max_val_samples=16")
    kwargs = dict(frame_stride=5, campus_run=tiny_run.run, presets=("h10s3",), eval_max_samples=24)
    report = run_benchmark(out, tmp_path / "shared", tiny, finetune_epochs=1, **kwargs)
    text = report.read_text()
    for label in ("trained on the real training recordings", "synthetic campus pre-training + real fine-tuning",
                  "synthetic campus only (zero-shot)"):  # fmt: skip
        assert f"| TridentNet-H10S3, {label} |" in text
    assert "world sind not imported" in text and "![figure6](figures/figure6.png)" in text
    metrics = json.loads((out / "metrics.json").read_text())
    overall = metrics["presets"]["h10s3"]["results"]["test"]
    assert len(overall["models"]) == 3
    test_n = DatasetReader(out / "data" / "h10s3" / "test").manifest["n_test"]
    west_n = DatasetReader(out / "data" / "h10s3" / "test-mona-west").manifest["n_test"]
    assert overall["n_samples"] == min(24, west_n) + min(24, test_n - west_n)  # each source capped at 24
    from tridentnet.model.checkpoint import read_checkpoint

    ft = read_checkpoint(out / "run-finetune")
    assert ft["meta"]["init_from"]["path"] == read_checkpoint(tiny_run.run)["path"]
    assert ft["config"]["train"]["epochs"] == 1 and ft["config"]["train"]["max_steps_per_epoch"] == 2
    stamp = (out / "run" / "checkpoints" / "last.pt").stat().st_mtime_ns
    run_benchmark(out, tmp_path / "shared", tiny, finetune_epochs=1, **kwargs)
    assert (out / "run" / "checkpoints" / "last.pt").stat().st_mtime_ns == stamp
    assert "- total: " in report.read_text() and (out / "timing.json").is_file()


def test_pooled_is_the_sample_weighted_mean():
    from tridentnet.benchmark_real import pooled

    a = {"n_samples": 1, "ade_full_m": 1.0, "ade_half_m": 1.0, "fde_m": 1.0, "mde_m": 1.0}
    b = {"n_samples": 3, "ade_full_m": 2.0, "ade_half_m": 2.0, "fde_m": 5.0, "mde_m": 5.0}
    for d, v in ((a, 4.0), (b, 8.0)):
        d["baselines"] = {k: {"ade_full_m": v, "ade_half_m": v, "fde_m": v, "mde_m": v} for k in
                          ("route_following", "constant_heading")}  # fmt: skip
    p = pooled([a, b])
    assert p["n_samples"] == 4 and p["ade_full_m"] == pytest.approx(1.75) and p["fde_m"] == pytest.approx(4.0)
    assert p["baselines"]["route_following"]["fde_m"] == pytest.approx(7.0)


def test_missing_shared_folder(tmp_path):
    with pytest.raises(TridentnetError, match="shared real data folder is absent"):
        run_benchmark(tmp_path / "out", tmp_path / "nothing")
