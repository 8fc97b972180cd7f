"""The planner step on the vehicle: end-to-end ``OnlinePlanner.plan`` latency at batch 1, torch and onnx, with each
stage's share; resident-memory growth over many steps; allocation growth from replanning.

One step = crop the semantic map at the localised pose, advance the route (or replan) from the GNSS fix, render
the global plan and route points, run the model (all 12 modes), build the result (trajectories in the local frame).
The world is the ``small`` synthetic world, driven along its drives in a loop; the model has the default
configuration (random weights: latency does not depend on training). Threads: 2 (torch and onnxruntime).

``python benchmarks/bench_online.py [--steps N] [--memory-steps N]`` → benchmarks/results/online.json.
The machine's load average (``os.getloadavg``) is recorded with the figures: on a shared machine they are upper
bounds.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch

from _common import write_result
from tridentnet.geometry.se2 import Pose2, heading_deg_from_yaw
from tridentnet.globalplan import GlobalPlanRenderer, Replanner
from tridentnet.inference import GnssFix, OnlinePlanner, VehicleObservation
from tridentnet.model.cvae import TridentNet
from tridentnet.train.checkpoint import save_checkpoint
from tridentnet.train.config import TrainConfig
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world

GOAL_P50_MS, GOAL_P99_MS = 5.0, 10.0
THREADS = 2
#: 10 Hz stamps, increasing across every loop of the drives.
_CLOCK = itertools.count(1)


def rss_mb() -> float:
    """Resident set size of this process now, MB (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def observations(world: World) -> list[tuple[list[VehicleObservation], tuple[float, float]]]:
    """Per drive: its 10 Hz observations (localised pose + GNSS fix with heading) and its goal (lat, lon)."""
    out = []
    proj = world.projection
    for drive in world.drives():
        latlon = proj.to_latlon(drive.gps_xy_m)
        obs = []
        for k in range(len(drive)):
            pose = Pose2(float(drive.xy_m[k, 0]), float(drive.xy_m[k, 1]), float(drive.yaw_rad[k]))
            fix = GnssFix(float(latlon[k, 0]), float(latlon[k, 1]), heading_deg_from_yaw(float(drive.gps_yaw_rad[k])))
            obs.append(VehicleObservation(0.0, pose, fix))
        goal = proj.to_latlon(drive.destination_xy_m)
        out.append((obs, (float(goal[0]), float(goal[1]))))
    return out


class Timed:
    """Replaces a class's method with a timed one (summing wall ms since the last ``take()``) until ``restore()``."""

    def __init__(self, cls, name: str) -> None:
        self.cls, self.name, self.orig, self.ms = cls, name, getattr(cls, name), 0.0
        orig = self.orig

        def timed(obj, *a, **kw):
            t0 = time.perf_counter()
            try:
                return orig(obj, *a, **kw)
            finally:
                self.ms += (time.perf_counter() - t0) * 1e3

        setattr(cls, name, timed)

    def take(self) -> float:
        v, self.ms = self.ms, 0.0
        return v

    def restore(self) -> None:
        setattr(self.cls, self.name, self.orig)


def drive_loop(planner: OnlinePlanner, drives, n_steps: int, on_step=None):
    """Step the planner ``n_steps`` times along the drives in turn (stamps 0.1 s apart); yield each step."""
    i = 0
    while True:
        for obs, goal in drives:
            planner.set_destination_latlon(*goal)
            for ob in obs:
                if i >= n_steps:
                    return
                t = next(_CLOCK) * 0.1
                fix = GnssFix(ob.fix.latitude_deg, ob.fix.longitude_deg, ob.fix.heading_deg, t)
                yield planner.plan(VehicleObservation(t, ob.pose_local, fix))
                i += 1


def bench_latency(planner: OnlinePlanner, drives, n_steps: int, warmup: int = 30) -> dict:
    list(drive_loop(planner, drives, warmup))
    route, render = Timed(Replanner, "update"), Timed(GlobalPlanRenderer, "render_codes")
    total, stages = [], {"crop": [], "route": [], "render": [], "route_points": [], "model": [], "result": []}
    replans = 0
    try:
        for ms, s in _timed_steps(planner, drives, n_steps):
            total.append(ms)
            r, rd = route.take(), render.take()
            stages["crop"].append(s.stage_ms["crop"])
            stages["route"].append(r)
            stages["render"].append(rd)
            stages["route_points"].append(max(0.0, s.stage_ms["route_and_plan"] - r - rd))
            stages["model"].append(s.stage_ms["model"])
            stages["result"].append(s.stage_ms["result"])
            replans += int(s.replanned)
    finally:
        route.restore()
        render.restore()
    t = np.asarray(total)
    mean_total = float(np.mean(t))
    return {
        "p50_ms": float(np.percentile(t, 50)),
        "p95_ms": float(np.percentile(t, 95)),
        "p99_ms": float(np.percentile(t, 99)),
        "mean_ms": mean_total,
        "max_ms": float(t.max()),
        "n_steps": len(t),
        "replans": replans,
        "stage_mean_ms": {k: float(np.mean(v)) for k, v in stages.items()},
        "stage_share": {k: float(np.mean(v)) / mean_total for k, v in stages.items()},
        "meets_goals": bool(np.percentile(t, 50) <= GOAL_P50_MS and np.percentile(t, 99) <= GOAL_P99_MS),
    }


def _timed_steps(planner, drives, n_steps):
    gen = drive_loop(planner, drives, n_steps)
    while True:
        t0 = time.perf_counter()
        try:
            s = next(gen)
        except StopIteration:
            return
        yield (time.perf_counter() - t0) * 1e3, s


def bench_memory(planner: OnlinePlanner, drives, n_steps: int) -> dict:
    """RSS at every 1/10 of ``n_steps`` steps (after a warm-up of 500), the growth and its slope per 100,000."""
    list(drive_loop(planner, drives, 500))
    gc.collect()
    marks, rss = [], []
    every = max(1, n_steps // 10)
    for i, _ in enumerate(drive_loop(planner, drives, n_steps)):
        if i % every == 0:
            marks.append(i)
            rss.append(rss_mb())
    marks.append(n_steps)
    rss.append(rss_mb())
    slope = float(np.polyfit(marks, rss, 1)[0]) if len(marks) > 2 else 0.0
    return {
        "steps": n_steps,
        "rss_start_mb": rss[0],
        "rss_end_mb": rss[-1],
        "growth_mb": rss[-1] - rss[0],
        "fitted_growth_mb_per_100k_steps": slope * 100_000,
        "extrapolated": n_steps < 100_000,
        "rss_mb_at_steps": dict(zip(map(str, marks), rss, strict=True)),
    }


def bench_replan_allocations(planner: OnlinePlanner, drives, n_replans: int) -> dict:
    """Python heap (tracemalloc) after ``n_replans`` forced replans (route + plan render + route points), against
    after the first fifth of them: a leak would grow it by a constant amount per replan."""
    obs, goal = drives[0]
    planner.set_destination_latlon(*goal)
    inputs = planner._inputs
    a, b = obs[0].pose_local, obs[len(obs) // 2].pose_local

    def replans(n: int) -> None:
        for i in range(n):
            inputs.replanner.route = None  # as when the vehicle left the route: the next update reroutes
            inputs.plan(a if i % 2 == 0 else b)
            assert inputs.replanner.replanned

    replans(20)
    gc.collect()
    tracemalloc.start()
    replans(n_replans // 5)
    gc.collect()
    early = tracemalloc.get_traced_memory()[0]
    replans(n_replans - n_replans // 5)
    gc.collect()
    late = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    return {
        "replans": n_replans,
        "traced_bytes_after_first_fifth": early,
        "traced_bytes_after_all": late,
        "growth_bytes_per_replan": (late - early) / (n_replans - n_replans // 5),
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed steps per backend (default 1000)")
    ap.add_argument("--torch-steps", type=int, default=None, help="timed torch steps (default: --steps)")
    ap.add_argument("--memory-steps", type=int, default=5000, help="steps of the RSS run (default 5000)")
    ap.add_argument("--replans", type=int, default=500, help="forced replans of the allocation run (default 500)")
    args = ap.parse_args(argv)
    torch.set_num_threads(THREADS)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        synthesize_world(root / "world", preset="small", seed=0, progress=False)
        cfg = TrainConfig()
        torch.manual_seed(0)
        save_checkpoint(root / "run" / "checkpoints" / "best.pt", TridentNet(cfg.model), cfg, meta={})
        world = World(root / "world")
        drives = observations(world)
        figures: dict = {"threads": THREADS, "world": "small synthetic (seed 0)", "model": "default config"}
        for backend in ("torch", "onnx"):
            planner = OnlinePlanner.from_world(root / "run", root / "world", device="cpu", backend=backend)
            planner.generator.model.requires_grad_(False)
            n = args.steps if backend == "onnx" or args.torch_steps is None else args.torch_steps
            figures[backend] = bench_latency(planner, drives, n)
            print(f"{backend}: p50 {figures[backend]['p50_ms']:.2f} ms, p99 {figures[backend]['p99_ms']:.2f} ms")
        planner = OnlinePlanner.from_world(root / "run", root / "world", device="cpu", backend="onnx")
        figures["memory_onnx"] = bench_memory(planner, drives, args.memory_steps)
        figures["replan_allocations"] = bench_replan_allocations(planner, drives, args.replans)
    figures["goals"] = {"p50_ms": GOAL_P50_MS, "p99_ms": GOAL_P99_MS, "rss_growth_mb_per_100k_steps": 10.0}
    figures["load_average_1_5_15_min"] = {"before": list(load_before), "after": list(os.getloadavg())}
    figures["note"] = (
        "measured on the shared 2-core development machine while other jobs ran (see load_average): latency "
        "figures are upper bounds; RSS growth over memory_onnx.steps steps is extrapolated to 100,000 by a linear fit"
    )
    write_result("online", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
