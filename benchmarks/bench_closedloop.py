"""Closed-loop simulation speed: simulated seconds per wall-clock second (and per process CPU second) of the
whole loop, planner included, and the planner's latency per 10 Hz call, on the ``small`` synthetic world.

The TridentNet planners use an untrained model of the default architecture (the same compute as a trained one);
each planner drives the world's first drives. The figures depend on the machine's load: the JSON records the
load average; "per CPU s" divides by the process's CPU time instead of the wall clock."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from _common import write_result
from tridentnet.closedloop import planners as cp
from tridentnet.closedloop.harness import SimConfig, episode_from_drive, junction_nodes_xy_m, run_episode
from tridentnet.closedloop.metrics import DrivableArea
from tridentnet.globalplan import Router, load_road_graph
from tridentnet.inference import OnlinePlanner, TrajectoryGenerator
from tridentnet.input_spec import InputSpec
from tridentnet.model.cvae import TridentNet
from tridentnet.train.config import resolve_config
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world

N_EPISODES = 2


def main() -> None:
    torch.manual_seed(0)
    torch.set_num_threads(2)
    with tempfile.TemporaryDirectory() as tmp:
        world_dir = Path(tmp) / "world"
        synthesize_world(world_dir, preset="small", seed=0)
        world = World(world_dir)
        graph = load_road_graph(world.osm_path, projection=world.projection)
        gen = TrajectoryGenerator(TridentNet(resolve_config("default").model), InputSpec(), device="cpu")
        online = OnlinePlanner(gen, world.semantic_map, world.osm_path, world.projection)
        model = cp.TridentNetPlanner(online)
        drivable = DrivableArea.from_semantic_map(world.semantic_map)
        junctions = junction_nodes_xy_m(graph)
        eps = [
            episode_from_drive(world.load_drive(d), i, junctions) for i, d in enumerate(world.drive_ids()[:N_EPISODES])
        ]
        planners = {
            "tridentnet": model,
            "best_of_modes": cp.BestOfModesPlanner(model, drivable),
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
    figures["load_average_1_5_15_min"] = [round(v, 2) for v in os.getloadavg()]
    figures["torch_threads"] = torch.get_num_threads()
    figures["note"] = "2-core machine shared with other work; wall-clock figures are slower under load"
    figures["date_utc"] = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    write_result("closedloop", figures)


if __name__ == "__main__":
    main()
