"""Dataset build and load throughput, and disk per sample, raw and zlib-packed shards.

Build: ``tridentnet dataset build`` (H10-S3, 2 worker processes) on a synthetic world, samples per second of
wall time (graph loading and process start included), once with raw ``.npy`` images and once with
``--image-codec zlib``. Disk: bytes of the shards per sample, and what 100,000 samples would take. Load: random
batches of 32 through ``DatasetReader.split("train").get(idx)`` then ``torch.from_numpy`` (warm page cache),
and the training DataLoader itself (``tridentnet.train.torch_data``: shuffled batches of 32 delivered as
tensors, 0 and 2 worker processes), samples per second. Targets on 2 cores: build ≥ 200 samples/s, load ≥
2,000 samples/s (raw) and ≥ 300 samples/s, the training rate, through the DataLoader (packed); ≤ 5 GB for
100,000 samples.

Usage: ``python benchmarks/bench_dataset.py [--preset small|campus] [--batches N]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import write_result


def _disk_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in (root / "shards").rglob("*") if p.is_file())


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small", help="synthetic world preset")
    ap.add_argument("--batches", type=int, default=200, help="load batches to time")
    args = ap.parse_args()

    import torch

    from tridentnet.data.build import build_dataset, resolve_config
    from tridentnet.data.store import DatasetReader
    from tridentnet.train.torch_data import BatchDataset, train_loader
    from tridentnet.world.synth import synthesize_world

    figures: dict = {"world_preset": args.preset, "load_batch_size": 32, "load_batches": args.batches}
    with tempfile.TemporaryDirectory(prefix="bench_dataset_") as tmp:
        world = synthesize_world(Path(tmp) / "world", preset=args.preset, seed=0)
        for codec in ("raw", "zlib"):
            cfg = resolve_config("h10s3", None, None, image_codec=codec)
            out = Path(tmp) / f"ds-{codec}"
            t0 = time.perf_counter()
            manifest = build_dataset(world, out, cfg, workers=2, progress=False)
            build_s = time.perf_counter() - t0
            n_samples = manifest["n_train"] + manifest["n_test"]
            per_sample = _disk_bytes(out) / n_samples
            view = DatasetReader(out).split("train")
            rng = np.random.default_rng(0)

            def load_batch(view=view, rng=rng) -> None:
                batch = view.get(rng.integers(0, len(view), 32))
                {k: torch.from_numpy(v) for k, v in batch.items()}

            for _ in range(10):
                load_batch()
            t0 = time.perf_counter()
            for _ in range(args.batches):
                load_batch()
            load_s = time.perf_counter() - t0
            loader_rates = {}
            for workers in (0, 2):
                ds = BatchDataset(view, np.arange(len(view)))
                loader, sampler = train_loader(ds, 32, seed=0, num_workers=workers)
                sampler.set_epoch(0)
                it = iter(loader)
                next(it)  # worker start-up not timed
                t0 = time.perf_counter()
                n = 0
                for _, batch in zip(range(args.batches), it, strict=False):
                    n += int(batch["waypoints"].shape[0])
                loader_rates[f"workers_{workers}"] = round(n / (time.perf_counter() - t0), 1)
                del it, loader
            figures[codec] = {
                "build_samples": int(n_samples),
                "build_wall_s": round(build_s, 3),
                "build_samples_per_s": round(n_samples / build_s, 1),
                "disk_bytes_per_sample": round(per_sample),
                "disk_gb_per_100k_samples": round(per_sample * 1e5 / 1e9, 2),
                "load_get_samples_per_s": round(32 * args.batches / load_s, 1),
                "train_loader_samples_per_s": loader_rates,
            }
    figures["targets"] = {
        "build_samples_per_s": 200,
        "load_get_samples_per_s": 2000,
        "train_loader_samples_per_s": 300,
        "disk_gb_per_100k_samples": 5.0,
    }
    figures["load_average_1_5_15"] = [round(x, 2) for x in os.getloadavg()]
    figures["note"] = "2-core machine shared with other work (load average above); timings are noisy"
    write_result("dataset", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
