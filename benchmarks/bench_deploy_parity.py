"""ONNX against PyTorch on 1,000 dataset frames: the largest differences, best-mode disagreements, near-ties, and
the export time of both exporters. The same recipe as tests/deploy/conftest.py: the ``small`` synthetic world
(seed 2), H10-S3, one short training epoch.

``python benchmarks/bench_deploy_parity.py`` → benchmarks/results/deploy_parity.json.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import write_result
from tridentnet.cli import main as cli
from tridentnet.data.store import DatasetReader
from tridentnet.deploy.onnx_export import export_onnx_bytes
from tridentnet.evaluation import metrics as mt
from tridentnet.inference import TrajectoryGenerator
from tridentnet.model.checkpoint import load_model
from tridentnet.world.synth import synthesize_world

N_FRAMES = 1000
NEAR_TIE = 2e-5


def make_run(root: Path) -> tuple[Path, Path]:
    synthesize_world(root / "world", preset="small", seed=2, progress=False)
    ds, run = root / "h10s3", root / "run"
    cli(["dataset", "build", "--world", str(root / "world"), "--out", str(ds), "--preset", "h10s3", "--quiet"])
    sets = ["train.epochs=1", "train.batch_size=32", "data.max_train_samples=160", "data.max_val_samples=32"]
    cli(["train", "--data", str(ds), "--out", str(run), *[a for s in sets for a in ("--set", s)]])
    return ds, run


def main() -> int:
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        ds, run = make_run(Path(tmp))
        export_s = {}
        model = load_model(run).model
        for exporter in ("torchscript", "dynamo"):
            t0 = time.perf_counter()
            export_onnx_bytes(model, exporter=exporter)
            export_s[exporter] = time.perf_counter() - t0
        reader = DatasetReader(ds)
        tg = TrajectoryGenerator.from_checkpoint(run, device="cpu")
        og = TrajectoryGenerator.from_checkpoint(run, backend="onnx")
        d_xy = d_cov = d_p = 0.0
        gaps, differ, per = [], [], {"torch": [], "onnx": []}
        n = 0
        for split in (reader.split("train"), reader.split("test")):
            for s in range(0, len(split), 125):
                idx = np.arange(s, min(s + 125, len(split), s + N_FRAMES - n))
                if len(idx) == 0:
                    break
                b = split.get(idx)
                a, o = tg.mixture(b["semantic"], b["plan"]), og.mixture(b["semantic"], b["plan"])
                d_xy = max(d_xy, float(np.abs(a["modes_xy_m"] - o["modes_xy_m"]).max()))
                d_cov = max(d_cov, float(np.abs(a["modes_cov_m2"] - o["modes_cov_m2"]).max()))
                d_p = max(d_p, float(np.abs(a["mode_probs"] - o["mode_probs"]).max()))
                top2 = np.sort(a["mode_probs"], 1)[:, -2:]
                gaps.append(top2[:, 1] - top2[:, 0])
                differ.append(a["mode_probs"].argmax(1) != o["mode_probs"].argmax(1))
                for name, out in (("torch", a), ("onnx", o)):
                    best = out["modes_xy_m"][np.arange(len(idx)), out["mode_probs"].argmax(1)]
                    per[name].append(
                        mt.per_sample_metrics(
                            b["waypoints"],
                            best,
                            out["modes_xy_m"],
                            out["modes_cov_m2"],
                            out["mode_probs"],
                        )
                    )
                n += len(idx)
    g, d = np.concatenate(gaps), np.concatenate(differ)
    agg = {
        name: mt.aggregate(
            {k: None if parts[0][k] is None else np.concatenate([p[k] for p in parts]) for k in mt.METRIC_KEYS}
        )
        for name, parts in per.items()
    }
    figures = {
        "frames": n,
        "max_abs_diff": {"modes_xy_m": d_xy, "modes_cov_m2": d_cov, "mode_probs": d_p},
        "best_mode_differs": int(d.sum()),
        "near_ties_below": NEAR_TIE,
        "near_ties": int((g < NEAR_TIE).sum()),
        "smallest_top2_gap": float(g.min()),
        "metrics_torch": agg["torch"],
        "metrics_onnx": agg["onnx"],
        "max_metric_diff": max(
            abs(agg["torch"][k] - agg["onnx"][k]) for k in mt.METRIC_KEYS if agg["torch"][k] is not None
        ),
        "export_s": export_s,
        "load_average_1_5_15_min": {"before": list(load_before), "after": list(os.getloadavg())},
    }
    write_result("deploy_parity", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
