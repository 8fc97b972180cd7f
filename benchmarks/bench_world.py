"""Synthetic world generation: wall time and peak memory of ``tridentnet world synth`` for each preset.

Each preset runs in a fresh child process (so that its peak resident memory, from ``wait4``, is its own),
timed end to end including the interpreter start and all file writes. Figures: seconds, MiB, and the world's
size (frames, usable frames, semantic map pixels, bytes on disk).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_result

CHILD = """
import sys, time
from tridentnet.world.synth import synthesize_world
t0 = time.perf_counter()
synthesize_world(sys.argv[1], sys.argv[2], seed=0, progress=False)
print(time.perf_counter() - t0)
"""


def run_preset(preset: str, out: Path) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), preset], stdout=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    inner = float(proc.stdout.read().decode().strip() or "nan")
    proc.stdout.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"world synth --preset {preset} failed")
    manifest = json.loads((out / "manifest.json").read_text())
    side = json.loads((out / "semantic.json").read_text())
    st = manifest["extra"]["stats"]
    disk = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {
        "wall_s": round(wall, 2),
        "synthesize_s": round(inner, 2),
        "peak_rss_mib": round(usage.ru_maxrss / 1024.0, 1),
        "drives": st["drives"],
        "frames": st["frames"],
        "usable_frames_30m": st["usable_frames_30m"],
        "road_km": st["road_km"],
        "semantic_map_px": side["shape_hw"],
        "disk_mib": round(disk / 2**20, 2),
    }


def main() -> None:
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in ("small", "campus"):
            figures[preset] = run_preset(preset, Path(tmp) / preset)
            print(f"{preset}: {figures[preset]}", flush=True)
    write_result("world", figures)


if __name__ == "__main__":
    main()
