"""``tridentnet drive``: closed-loop episodes in a world, the model beside the baselines.

``tridentnet drive --run RUN --world DIR [--episodes N | --drives test] --out DIR`` writes ``DIR/metrics.json``
(``planners`` → name → ``summary`` + ``episodes``; ``planner_latency_ms``), ``DIR/report.md``, a summary PNG
and the chosen episodes' GIFs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from tridentnet.cli_args import add_quiet, non_negative_int, positive_float, positive_int
from tridentnet.errors import TridentnetError

#: Every planner, in report order.
PLANNERS = ("tridentnet", "tridentnet_refined", "best_of_modes", "expert", "route_following", "constant_heading")
MODEL_PLANNERS = ("tridentnet", "tridentnet_refined", "best_of_modes")
#: The issue's summary keys (means over episodes, 0 … 1).
SUMMARY_KEYS = (
    "route_completion",
    "drivable_area_compliance",
    "driving_direction_compliance",
    "making_progress",
    "ego_progress",
    "comfort",
    "composite",
)
#: Further means reported beside them.
EXTRA_MEAN_KEYS = (
    "comfort_time_share",
    "drivable_area_violation_share",
    "outside_route_lanes_share",
    "routed_exit_rate",
    "plan_consistency_m",
    "mode_switches_per_min",
    "lateral_mean_m",
    "lateral_p95_m",
)
#: Episode fields that depend on the wall clock (everything else is deterministic for a seed).
TIMING_KEYS = ("latency_ms", "deadlines_missed", "wall_s", "cpu_s", "realtime_factor")


def _test_drive_ids(world, run: Path | None, data: Path | None) -> list[str]:
    """The test split's drive ids of the dataset the run was trained on (or ``data``), checked against the world."""
    from tridentnet.data.store import DatasetReader

    if data is None:
        if run is None:
            raise TridentnetError("--drives test needs --run (its training dataset) or --data; or use --drives all")
        from tridentnet.model.checkpoint import read_checkpoint

        d = read_checkpoint(run).get("meta", {}).get("data_dir")
        if not d or not Path(d).is_dir():
            raise TridentnetError(
                f"{run}: its training dataset ({d}) is not here to name the test drives; pass --data or --drives all"
            )
        data = Path(d)
    reader = DatasetReader(data)
    wid = reader.manifest.get("world", {}).get("world_id")
    if wid and world.manifest.world_id and wid != world.manifest.world_id:
        raise TridentnetError(
            f"{data}: is a dataset of world {wid!r}, not of {world.root} ({world.manifest.world_id!r}); "
            "use --drives all (or IDs) for another world"
        )
    ids = list(reader.manifest.get("splits", {}).get("test", []))
    if not ids:
        raise TridentnetError(f"{data}: has no test drives")
    return ids


def select_drive_ids(world, drives: str, episodes: int | None, run: Path | None, data: Path | None) -> list[str]:
    """The drives to run: "test" (the run's test split), "all", or comma-separated ids; the first ``episodes``."""
    if drives == "test":
        ids = _test_drive_ids(world, run, data)
    elif drives == "all":
        ids = world.drive_ids()
    else:
        ids = [d.strip() for d in drives.split(",") if d.strip()]
    known = set(world.drive_ids())
    missing = [d for d in ids if d not in known]
    if missing:
        raise TridentnetError(f"{world.root}: no drive {missing[0]!r} in manifest.json")
    if episodes is not None:
        if episodes < 1:
            raise TridentnetError(f"--episodes must be at least 1, got {episodes}")
        ids = ids[:episodes]
    return ids


def _mean(values) -> float | None:
    v = [float(x) for x in values if x is not None]
    return float(np.mean(v)) if v else None


def summarise(
    episodes: list[dict], latencies_ms: np.ndarray, sim_s: float, wall_s: float, dt_s: float, cpu_s: float = 0.0
) -> dict:
    """A planner's summary over its episode records."""
    out = {k: _mean(e[k] for e in episodes) for k in SUMMARY_KEYS}
    out.update({k: _mean(e[k] for e in episodes) for k in EXTRA_MEAN_KEYS})
    out["episodes"] = len(episodes)
    out["reached_share"] = _mean(e["end_reason"] == "reached" for e in episodes)
    reasons: dict[str, int] = {}
    for e in episodes:
        reasons[e["end_reason"]] = reasons.get(e["end_reason"], 0) + 1
    out["end_reasons"] = reasons
    failed_on: dict[str, int] = {}
    for e in episodes:
        for name in e.get("comfort_violations", {}):
            failed_on[name] = failed_on.get(name, 0) + 1
    out["comfort_failed_on"] = failed_on  # episodes out of comfort on each signal
    per_turn = {}
    for turn in ("straight", "left", "right"):
        n = sum(e["per_manoeuvre"][turn]["junctions"] for e in episodes)
        ok = sum(
            (e["per_manoeuvre"][turn]["routed_exit_rate"] or 0.0) * e["per_manoeuvre"][turn]["junctions"]
            for e in episodes
        )
        per_turn[turn] = {"junctions": n, "routed_exit_rate": ok / n if n else None}
    out["per_manoeuvre"] = per_turn
    out["latency_ms"] = {
        "p50": float(np.percentile(latencies_ms, 50)) if len(latencies_ms) else None,
        "p99": float(np.percentile(latencies_ms, 99)) if len(latencies_ms) else None,
        "deadline_ms": dt_s * 1e3,
        "deadlines_missed": int(np.sum(latencies_ms > dt_s * 1e3)),
        "calls": len(latencies_ms),
    }
    out["simulated_s"] = round(sim_s, 1)
    out["wall_s"] = round(wall_s, 2)
    out["cpu_s"] = round(cpu_s, 2)
    out["realtime_factor"] = sim_s / wall_s if wall_s > 0 else None
    out["realtime_factor_per_cpu_s"] = sim_s / cpu_s if cpu_s > 0 else None
    return out


def _make_planner(name: str, ctx: dict):
    from tridentnet.closedloop import planners as cp

    h, s = ctx["horizon"], ctx["spacing_m"]
    if name == "expert":
        return cp.ExpertPlanner(h, s)
    if name == "route_following":
        return cp.RouteFollowingPlanner(ctx["router"], h, s, ctx.get("input_spec"))
    if name == "constant_heading":
        return cp.ConstantHeadingPlanner(h, s)
    if name == "tridentnet":
        return ctx["model"]
    if name == "tridentnet_refined":
        return cp.RefinedPlanner(ctx["model"])
    if name == "best_of_modes":
        return cp.BestOfModesPlanner(ctx["model"], ctx["drivable"], controller=ctx["tracker"])
    raise TridentnetError(f"--planners: unknown planner {name!r} (choose from {', '.join(PLANNERS)})")


#: What :func:`_run_job` needs: set in the parent (one process) or inherited by forked workers.
_WORKER_STATE: dict | None = None


def _set_state(state: dict) -> None:
    global _WORKER_STATE
    _WORKER_STATE = state


def _planner_for(name: str):
    """The planner ``name`` of this process (built once; a forked worker loads its own model)."""
    st = _WORKER_STATE
    assert st is not None, "_set_state runs before any planner is built"
    cache = st.setdefault("planners", {})
    if name not in cache:
        ctx = dict(st["ctx"])
        if name in MODEL_PLANNERS:
            if st.get("model") is None:
                from tridentnet.closedloop.planners import TridentNetPlanner

                run, root, threads, backend = st["model_args"]
                st["model"] = TridentNetPlanner.from_run(run, root, threads=threads, backend=backend)
            ctx["model"] = st["model"]
        cache[name] = _make_planner(name, ctx)
    return cache[name]


def _run_job(job: tuple[str, int]):
    """One episode of one planner: (its metrics record, its result without the modes, its GIF path or None)."""
    from tridentnet.closedloop import figures
    from tridentnet.closedloop.harness import run_episode, score_episode

    p_name, i = job
    st = _WORKER_STATE
    ep = st["eps"][i]
    want_gif = p_name == st["gif_planner"] and i < st["gifs"]
    res = run_episode(ep, _planner_for(p_name), st["sim"], controller=st["tracker"], keep_modes=want_gif)
    rec = score_episode(res, ep, st["drivable"], st["sim"])
    gif = None
    if want_gif:
        frames = figures.episode_frames(res, st["smap"], ep.spec.expert_path_xy_m)
        gif = figures.write_gif(st["out"] / f"{p_name}_{ep.episode_id}.gif", frames)
    res.modes_xy_m = res.mode_probs = None  # keep only what the summary figure needs
    return rec, res, gif


def run_drive(
    world_dir: str | Path,
    out_dir: str | Path,
    run: str | Path | None = None,
    drives: str = "test",
    episodes: int | None = None,
    data: str | Path | None = None,
    planners: tuple[str, ...] = PLANNERS,
    sim=None,
    gifs: int = 1,
    threads: int = 0,
    progress: bool = True,
    controller: str = "pure_pursuit",
    backend: str = "torch",
    workers: int = 1,
) -> dict:
    """Run closed-loop episodes and write ``metrics.json``, ``report.md`` and the figures into ``out_dir``.

    Args:
        world_dir: a tridentnet world folder.
        out_dir: output folder (created).
        run: a training run folder or checkpoint (needed by the model planners and by ``drives="test"``).
        drives: "test", "all" or comma-separated drive ids.
        episodes: run at most this many (the first of the selection).
        data: the dataset whose test split names the drives (default: the run's training dataset).
        planners: which planners (see :data:`PLANNERS`).
        sim: a :class:`tridentnet.closedloop.harness.SimConfig` (None: defaults).
        gifs: how many episodes get a GIF (the first ones, for the first model planner, else the first planner).
        threads: torch CPU threads (0: leave as is; ``tridentnet drive`` uses 1: one model call at a time gains
            little from a second thread, and on a loaded machine two threads made each call ~20× slower).
        progress: show a progress bar on stderr.
        controller: the tracker, "pure_pursuit" or "lqr" (:mod:`tridentnet.closedloop.controllers`).
        backend: the model's runtime, "torch" or "onnx" (onnxruntime, ``threads`` intra-op threads; the export is
            made beside the checkpoint once, see :meth:`tridentnet.inference.TrajectoryGenerator.from_checkpoint`).
        workers: episodes run in this many processes at once (forked; each loads its own model). The metrics
            are the same for any number (each episode is seeded by its index); ``realtime_factor_throughput``
            is the planner's simulated seconds over the wall-clock time all its episodes took together.

    Returns:
        The metrics dict written to ``metrics.json``.
    """
    global _WORKER_STATE
    from tridentnet.closedloop import figures
    from tridentnet.closedloop.controllers import TRACKERS, make_tracker
    from tridentnet.closedloop.harness import (
        SimConfig,
        episode_from_drive,
        junction_nodes_xy_m,
        trim_log_to_map,
    )
    from tridentnet.closedloop.metrics import DrivableArea, corners_off_drivable
    from tridentnet.closedloop.planners import TridentNetPlanner
    from tridentnet.closedloop.vehicle import footprint_corners_local_m
    from tridentnet.globalplan import Router, load_road_graph
    from tridentnet.io import atomic_write_json, atomic_write_text
    from tridentnet.progress import progress as progress_bar
    from tridentnet.world.format import World

    sim = sim or SimConfig()
    if controller not in TRACKERS:
        raise TridentnetError(f"--controller: unknown tracker {controller!r} (choose from {', '.join(TRACKERS)})")
    tracker = make_tracker(controller, sim.dt_s)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TridentnetError(f"{out}: exists and is not a folder")
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise TridentnetError(f"--planners: unknown planner {unknown[0]!r} (choose from {', '.join(PLANNERS)})")
    if any(p in MODEL_PLANNERS for p in planners) and run is None:
        raise TridentnetError("--run is required for the model planners (" + ", ".join(MODEL_PLANNERS) + ")")
    world = World(world_dir)
    run = Path(run) if run is not None else None
    ids = select_drive_ids(world, drives, episodes, run, Path(data) if data is not None else None)
    out.mkdir(parents=True, exist_ok=True)
    graph = load_road_graph(world.osm_path, projection=world.projection)
    ctx: dict = {"router": Router(graph), "horizon": 10, "spacing_m": 3.0, "tracker": tracker}
    if run is not None:
        model = TridentNetPlanner.from_run(run, world.root, threads=threads, backend=backend)
        meta = model.online.generator.meta
        spacing = meta.get("dataset", {}).get("spacing_m", meta.get("data_spec", {}).get("spacing_m", 3.0))
        ctx.update(model=model, horizon=model.horizon, spacing_m=float(spacing), input_spec=model.online.spec)
    smap = world.semantic_map
    # Planners (best of modes) see the semantic map; DAC is judged on the world's true map where it has one.
    if "best_of_modes" in planners:
        ctx["drivable"] = DrivableArea.from_semantic_map(smap)
    drivable, drivable_source = DrivableArea.from_world(world)
    junctions = junction_nodes_xy_m(graph)
    eps, trimmed = [], {}
    for i, d in enumerate(ids):
        log, lead, trail = trim_log_to_map(world.load_drive(d), drivable)
        if lead or trail:
            trimmed[d] = {"start_poses": lead, "end_poses": trail}
        eps.append(episode_from_drive(log, i, junctions))
    gif_planner = next((p for p in planners if p in MODEL_PLANNERS), planners[0])
    results: dict[str, list] = {p: [] for p in planners}
    records: dict[str, list] = {p: [] for p in planners}
    elapsed: dict[str, float] = {}
    bar = progress_bar(total=len(eps) * len(planners), desc="drive", unit="episode", disable=not progress)
    gif_paths = []
    state = {
        "ctx": {k: v for k, v in ctx.items() if k != "model"},
        "model": ctx.get("model"),
        "model_args": (run, world.root, threads, backend),
        "eps": eps,
        "sim": sim,
        "tracker": tracker,
        "drivable": drivable,
        "smap": smap,
        "out": out,
        "gif_planner": gif_planner,
        "gifs": gifs,
    }
    pool = None
    if workers > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        _WORKER_STATE = {**state, "model": None}  # each worker loads its own model (onnxruntime is not fork-safe)
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))
    else:
        _set_state(state)
    try:
        for p_name in planners:
            t0 = time.perf_counter()
            jobs = [(p_name, i) for i in range(len(eps))]
            outs = pool.map(_run_job, jobs) if pool is not None else map(_run_job, jobs)
            for rec, res, gif in outs:
                records[p_name].append(rec)
                results[p_name].append(res)
                if gif is not None:
                    gif_paths.append(gif)
                bar.set_postfix_str(f"{p_name} {rec['episode']}: {rec['end_reason']}")
                bar.update(1)
            elapsed[p_name] = time.perf_counter() - t0
    finally:
        if pool is not None:
            pool.shutdown()
        _WORKER_STATE = None
    bar.close()
    # The logged drives' own footprint on the drivable area: the ceiling DAC can reach in this world.
    log_dac = []
    for ep in eps:
        log = ep.spec
        c = footprint_corners_local_m(log.expert_xy_m, ep.expert_yaw_rad)
        log_dac.append(0.0 if corners_off_drivable(c, drivable).any() else 1.0)
    planners_out = {}
    for p_name in planners:
        eps_rec = records[p_name]
        lat = np.concatenate([r.latency_ms for r in results[p_name]]) if results[p_name] else np.zeros(0)
        sim_s = sum(float(r.t_s[-1]) + sim.dt_s for r in results[p_name])
        wall = sum(r.wall_s for r in results[p_name])
        cpu = sum(r.cpu_s for r in results[p_name])
        summary = summarise(eps_rec, lat, sim_s, wall, sim.dt_s, cpu)
        summary["workers"] = workers
        summary["elapsed_s"] = round(elapsed[p_name], 2)
        summary["realtime_factor_throughput"] = sim_s / elapsed[p_name] if elapsed[p_name] > 0 else None
        planners_out[p_name] = {"summary": summary, "episodes": eps_rec}
    lat_planner = next((p for p in planners if p == "tridentnet"), planners[0])
    metrics = {
        "format": "tridentnet-closedloop",
        "version": 1,
        "world": {"name": world.manifest.name, "source": world.manifest.source, "path": str(world.root)},
        "run": str(run) if run is not None else None,
        "episodes": ids,
        "settings": {
            "dt_s": sim.dt_s,
            "substeps": sim.substeps,
            "start_speed": sim.start_speed,
            "goal_radius_m": sim.goal_radius_m,
            "max_deviation_m": sim.max_deviation_m,
            "blocked_s": sim.blocked_s,
            "time_limit_factor": sim.time_limit_factor,
            "road_speed_mps": sim.road_speed_mps,
            "speed_profile": {
                "lat_accel_mps2": sim.lat_accel_mps2,
                "accel_mps2": sim.accel_mps2,
                "brake_mps2": sim.brake_mps2,
            },
            "gps_sigma_m": sim.gps_sigma_m,
            "seed": sim.seed,
            "vehicle": "nuPlan Pacifica (wheelbase 3.089 m, 2.297 x 5.176 m)",
            "tracker": controller,
            "model_backend": backend if run is not None else None,
        },
        "machine": {"cpus": os.cpu_count(), "load_average_1_5_15_min": [round(v, 2) for v in os.getloadavg()]},
        "drivable_area_source": drivable_source,
        "logs_trimmed_to_map": trimmed,
        "expert_log_drivable_area_compliance": _mean(log_dac),
        "planners": planners_out,
        "planner_latency_ms": {"planner": lat_planner, **planners_out[lat_planner]["summary"]["latency_ms"]},
        "not_applicable": {"collisions": "no other traffic in the worlds", "ttc": "no other traffic in the worlds"},
    }
    atomic_write_json(out / "metrics.json", metrics)
    png = figures.summary_png(
        out / "summary.png",
        smap,
        results,
        [e.spec.expert_path_xy_m for e in eps],
        title=f"{world.manifest.name}: {len(eps)} episodes",
    )
    atomic_write_text(out / "report.md", report_markdown(metrics, [png, *gif_paths], out))
    return metrics


_COLUMNS = (
    "planner", "route completion", "reached", "DAC (episodes)", "off drivable (time)", "DDC", "EP",
    "comfort (episodes)", "comfort (time)", "composite (agent-free)", "outside route lanes", "routed exit",
    "lateral to expert mean / p95 (m)", "plan consistency (m)", "mode switches / min", "× real time (wall)",
    "× real time (per CPU s)",
)  # fmt: skip
_TABLE_HEADER = "| " + " | ".join(_COLUMNS) + " |\n|" + "---|" * len(_COLUMNS)


def _fmt(v, pct: bool = False) -> str:
    if v is None:
        return "–"
    return f"{100 * v:.1f} %" if pct else f"{v:.3f}"


def report_markdown(metrics: dict, figures_paths: list[Path], out: Path) -> str:
    """``report.md``: the summary table per planner, end reasons, latency, figures."""
    rows = []
    for name, p in metrics["planners"].items():
        s = p["summary"]
        rows.append(
            f"| {name} | {_fmt(s['route_completion'], True)} | {_fmt(s['reached_share'], True)} | "
            f"{_fmt(s['drivable_area_compliance'], True)} | {_fmt(s['drivable_area_violation_share'], True)} | "
            f"{_fmt(s['driving_direction_compliance'])} | {_fmt(s['ego_progress'])} | {_fmt(s['comfort'], True)} | "
            f"{_fmt(s['comfort_time_share'], True)} | {_fmt(s['composite'])} | "
            f"{_fmt(s['outside_route_lanes_share'], True)} | {_fmt(s['routed_exit_rate'], True)} | "
            f"{_fmt(s['lateral_mean_m'])} / {_fmt(s['lateral_p95_m'])} | {_fmt(s['plan_consistency_m'])} | "
            f"{_fmt(s['mode_switches_per_min'])} | {s['realtime_factor']:.1f}× | "
            f"{s['realtime_factor_per_cpu_s']:.1f}× |"
        )
    ends = "\n".join(
        f"- {n}: " + ", ".join(f"{k} {v}" for k, v in p["summary"]["end_reasons"].items())
        for n, p in metrics["planners"].items()
    )
    turns = "\n".join(
        f"- {n}: "
        + ", ".join(
            f"{t} {_fmt(v['routed_exit_rate'], True)} of {v['junctions']}"
            for t, v in p["summary"]["per_manoeuvre"].items()
        )
        for n, p in metrics["planners"].items()
    )
    lat = metrics["planner_latency_ms"]
    figs = "\n".join(f"![{f.stem}]({f.relative_to(out).as_posix()})" for f in figures_paths)
    s = metrics["settings"]
    return f"""# Closed-loop driving: {metrics["world"]["name"]}

{len(metrics["episodes"])} episodes (start and destination of each drive: {", ".join(metrics["episodes"])}); planner at
{1 / s["dt_s"]:.0f} Hz of simulated time, tracker {s["tracker"].replace("_", " ")}, kinematic bicycle
({s["vehicle"]}); episode ends: within {s["goal_radius_m"]:g} m of the destination, > {s["max_deviation_m"]:g} m
from the expert path, no progress for {s["blocked_s"]:g} s longer than the expert's own longest stop, or
{s["time_limit_factor"]:g}× the expert's time.
Run: `{metrics["run"]}`.

{_TABLE_HEADER}
{chr(10).join(rows)}

Drivable area (DAC): {metrics["drivable_area_source"]}; {len(metrics["logs_trimmed_to_map"])} of the drives began or
ended with their footprint off the mapped road (a map clipped to the scene) and were cut to where it is on it. The
logged drives themselves (the expert's footprint, not simulated) keep every corner on the drivable area in
{_fmt(metrics["expert_log_drivable_area_compliance"], True)} of these episodes: the ceiling for DAC in this world.
The composite is DAC·DDC·MP·(5·EP + 2·C)/7, nuPlan's score without the terms that need other traffic; it is not
comparable with published nuPlan scores. Collisions and TTC: N/A (no other traffic).

End reasons:
{ends}

Routed exits at the route's junctions, by the expert's manoeuvre there:
{turns}

Planner latency ({lat["planner"]}, wall clock per call): p50 {_fmt(lat["p50"])} ms, p99 {_fmt(lat["p99"])} ms,
{lat["deadlines_missed"]} of {lat["calls"]} calls over the {lat["deadline_ms"]:.0f} ms deadline. Machine:
{metrics["machine"]["cpus"]} CPUs, load average {metrics["machine"]["load_average_1_5_15_min"]} (1/5/15 min) at the end
of the run; wall-clock figures are slower under load, "per CPU s" divides by the process's CPU time instead.

{figs}
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``drive``."""
    p = subparsers.add_parser(
        "drive",
        help="closed-loop driving: the model and the baselines drive the world's episodes",
        description="Closed-loop episodes (start and destination of each drive): the planner at 10 Hz, a "
        "tracker (pure pursuit or LQR), a kinematic bicycle; nuPlan-style metrics for the model, best-of-modes, "
        "expert replay, route following and constant heading. Writes OUT/metrics.json, OUT/report.md, "
        "OUT/summary.png and GIFs.",
    )
    p.add_argument("--run", type=Path, default=None, help="training run folder (or checkpoint file)")
    p.add_argument("--world", required=True, type=Path, help="world folder")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--drives", default="test", help="test (the run's test split; default), all, or ID,ID,...")
    p.add_argument("--episodes", type=positive_int, default=None, help="run only the first N of those drives")
    p.add_argument("--data", type=Path, default=None, help="dataset naming the test drives (default: the run's)")
    p.add_argument("--planners", default=",".join(PLANNERS), help=f"comma-separated (default {','.join(PLANNERS)})")
    p.add_argument("--start-speed", choices=("logged", "rest"), default="logged", help="initial speed (default logged)")
    p.add_argument(
        "--speed-limit", type=positive_float, default=None, help="road limit, m/s (default: the expert's top speed)"
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="seeds the GPS errors (default 0)")
    p.add_argument("--gifs", type=non_negative_int, default=1, help="episodes animated as GIFs (default 1)")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: the loop is sequential, and on a busy machine more threads are slower)",
    )
    p.add_argument(
        "--controller",
        choices=("pure_pursuit", "lqr"),
        default="pure_pursuit",
        help="tracker: pure pursuit (default) or nuPlan-style LQR",
    )
    p.add_argument(
        "--backend",
        choices=("torch", "onnx"),
        default="torch",
        help="model runtime: torch (default) or onnx (onnxruntime; exports the checkpoint beside it once)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="episodes simulated in parallel processes (default 1; 2 uses both cores of a 2-core machine)",
    )
    add_quiet(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tridentnet.closedloop.harness import SimConfig

    if args.speed_limit is not None and not args.speed_limit > 0:
        raise TridentnetError(f"--speed-limit must be positive, got {args.speed_limit}")
    if args.gifs < 0:
        raise TridentnetError(f"--gifs must be 0 or more, got {args.gifs}")
    planners = tuple(p.strip() for p in args.planners.split(",") if p.strip())
    sim = SimConfig(start_speed=args.start_speed, road_speed_mps=args.speed_limit, seed=args.seed)
    t0 = time.perf_counter()
    m = run_drive(
        args.world,
        args.out,
        args.run,
        args.drives,
        args.episodes,
        args.data,
        planners,
        sim,
        args.gifs,
        args.threads,
        progress=not args.quiet,
        controller=args.controller,
        backend=args.backend,
        workers=args.workers,
    )
    brief = {
        n: {k: (round(v, 3) if isinstance(v, float) else v) for k, v in p["summary"].items() if k in SUMMARY_KEYS}
        for n, p in m["planners"].items()
    }
    print(json.dumps(brief))
    print(f"drive: {args.out / 'report.md'} written ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0
