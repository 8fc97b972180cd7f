"""Closed-loop simulation speed: simulated seconds per wall-clock second (and per process CPU second) of the
whole loop, planner included, and the planner's latency per 10 Hz call, on the ``small`` synthetic world.

The TridentNet planners use an untrained model of the default architecture (the same compute as a trained one),
in torch (one thread, as ``tridentnet drive``) and in onnxruntime (``--backend onnx``, one intra-op thread; also
with the plan refined on the drivable area, ``tridentnet_refined``); each planner drives the world's first two
drives. ``tridentnet_onnx_2_workers`` runs the same two episodes in two
forked processes at once (``--workers 2``: both cores of a 2-core machine), its figure the simulated seconds over
the wall-clock time both took together. The figures depend on the machine's load: the JSON records the load
average; "per CPU s" divides by the process's CPU time instead of the wall clock."""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

from _common import write_result
from tridentnet.closedloop import planners as cp
from tridentnet.closedloop.harness import SimConfig, episode_from_drive, junction_nodes_xy_m, run_episode
from tridentnet.closedloop.metrics import DrivableArea
from tridentnet.deploy.onnx_export import export_onnx_bytes
from tridentnet.globalplan import Router, load_road_graph
from tridentnet.inference import OnlinePlanner, TrajectoryGenerator
from tridentnet.input_spec import InputSpec
from tridentnet.model.cvae import TridentNet
from tridentnet.train.config import resolve_config
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world

N_EPISODES = 2
_FORKED: dict = {}


def _onnx_model(world: World, onnx_path: Path) -> cp.TridentNetPlanner:
    gen = TrajectoryGenerator(_FORKED["net"], InputSpec(), device="cpu", backend="onnx", onnx_path=onnx_path, threads=1)
    return cp.TridentNetPlanner(OnlinePlanner(gen, world.semantic_map, world.osm_path, world.projection))


def _forked_episode(i: int) -> tuple[float, float]:
    """Episode i with a model of this (forked) process: (simulated s, CPU s)."""
    if "planner" not in _FORKED:
        _FORKED["planner"] = _onnx_model(_FORKED["world"], _FORKED["onnx_path"])
    r = run_episode(_FORKED["eps"][i], _FORKED["planner"], SimConfig())
    return float(r.t_s[-1]) + 0.1, r.cpu_s


def main() -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)  # as `tridentnet drive`: on a loaded machine 2 threads made each call ~20x slower
    with tempfile.TemporaryDirectory() as tmp:
        world_dir = Path(tmp) / "world"
        synthesize_world(world_dir, preset="small", seed=0)
        world = World(world_dir)
        graph = load_road_graph(world.osm_path, projection=world.projection)
        net = TridentNet(resolve_config("default").model)
        gen = TrajectoryGenerator(net, InputSpec(), device="cpu")
        online = OnlinePlanner(gen, world.semantic_map, world.osm_path, world.projection)
        model = cp.TridentNetPlanner(online)
        onnx_path = Path(tmp) / "model.onnx"
        onnx_path.write_bytes(export_onnx_bytes(net))
        _FORKED.update(net=net, world=world, onnx_path=onnx_path)
        model_onnx = _onnx_model(world, onnx_path)
        drivable = DrivableArea.from_semantic_map(world.semantic_map)
        junctions = junction_nodes_xy_m(graph)
        eps = [
            episode_from_drive(world.load_drive(d), i, junctions) for i, d in enumerate(world.drive_ids()[:N_EPISODES])
        ]
        _FORKED["eps"] = eps
        planners = {
            "tridentnet": model,
            "tridentnet_onnx": model_onnx,
            "tridentnet_refined_onnx": cp.RefinedPlanner(model_onnx),
            "best_of_modes_onnx": cp.BestOfModesPlanner(model_onnx, drivable),
            "expert": cp.ExpertPlanner(),
            "route_following": cp.RouteFollowingPlanner(Router(graph)),
            "constant_heading": cp.ConstantHeadingPlanner(),
        }
        figures: dict = {}
        sim = SimConfig()
        for name, planner in planners.items():
            wall = cpu = sim_s = 0.0
            lat = []
            for ep in eps:
                r = run_episode(ep, planner, sim)
                wall += r.wall_s
                cpu += r.cpu_s
                sim_s += float(r.t_s[-1]) + sim.dt_s
                lat.append(r.latency_ms)
            lat_ms = np.concatenate(lat)
            figures[name] = {
                "simulated_s": round(sim_s, 1),
                "realtime_factor_wall": round(sim_s / wall, 1),
                "realtime_factor_per_cpu_s": round(sim_s / cpu, 1),
                "planner_latency_ms": {
                    "p50": round(float(np.percentile(lat_ms, 50)), 2),
                    "p99": round(float(np.percentile(lat_ms, 99)), 2),
                    "deadlines_missed_100ms": int(np.sum(lat_ms > 100.0)),
                    "calls": len(lat_ms),
                },
            }
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
            t0 = time.perf_counter()
            outs = list(pool.map(_forked_episode, range(len(eps))))
            elapsed = time.perf_counter() - t0
        sim_s = sum(o[0] for o in outs)
        figures["tridentnet_onnx_2_workers"] = {
            "simulated_s": round(sim_s, 1),
            "realtime_factor_throughput_wall": round(sim_s / elapsed, 1),
            "realtime_factor_per_cpu_s": round(sim_s / sum(o[1] for o in outs), 1),
            "note": "episodes in 2 forked processes at once; wall = both together, model loading included",
        }
    figures["load_average_1_5_15_min"] = [round(v, 2) for v in os.getloadavg()]
    figures["torch_threads"] = torch.get_num_threads()
    figures["note"] = "2-core machine shared with other work; wall-clock figures are slower under load"
    figures["date_utc"] = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    write_result("closedloop", figures)


if __name__ == "__main__":
    main()
