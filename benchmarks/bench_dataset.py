"""Dataset build and load throughput.

Build: ``tridentnet dataset build`` (H10-S3, 2 worker processes) on a synthetic world, samples per second of
wall time (graph loading and process start included). Load: random batches of 32 through
``DatasetReader.split("train").get(idx)`` then ``torch.from_numpy`` of every array (memory-mapped .npy, warm
page cache), samples per second. Targets on 2 cores: build ≥ 200 samples/s, load ≥ 2,000 samples/s.

Usage: ``python benchmarks/bench_dataset.py [--preset small|campus] [--batches N]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import write_result


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small", help="synthetic world preset")
    ap.add_argument("--batches", type=int, default=200, help="load batches to time")
    args = ap.parse_args()

    import torch

    from tridentnet.data.build import build_dataset, resolve_config
    from tridentnet.data.store import DatasetReader
    from tridentnet.world.synth import synthesize_world

    with tempfile.TemporaryDirectory(prefix="bench_dataset_") as tmp:
        world = synthesize_world(Path(tmp) / "world", preset=args.preset, seed=0)
        cfg = resolve_config("h10s3", None, None)
        t0 = time.perf_counter()
        manifest = build_dataset(world, Path(tmp) / "ds", cfg, workers=2, progress=False)
        build_s = time.perf_counter() - t0
        n_samples = manifest["n_train"] + manifest["n_test"]

        view = DatasetReader(Path(tmp) / "ds").split("train")
        rng = np.random.default_rng(0)

        def load_batch() -> None:
            batch = view.get(rng.integers(0, len(view), 32))
            {k: torch.from_numpy(v) for k, v in batch.items()}

        for _ in range(10):
            load_batch()
        t0 = time.perf_counter()
        for _ in range(args.batches):
            load_batch()
        load_s = time.perf_counter() - t0

    figures = {
        "world_preset": args.preset,
        "build_samples": int(n_samples),
        "build_wall_s": round(build_s, 3),
        "build_samples_per_s": round(n_samples / build_s, 1),
        "build_target_samples_per_s": 200,
        "load_batch_size": 32,
        "load_batches": args.batches,
        "load_samples_per_s": round(32 * args.batches / load_s, 1),
        "load_target_samples_per_s": 2000,
        "note": "2-core machine shared with other work; timings are noisy",
    }
    write_result("dataset", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
