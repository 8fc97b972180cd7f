"""``tridentnet demo --out DIR [--quick]``: the main job, end to end on the built-in world.

Synthesize the campus world → build the H10-S3 dataset → train TridentNet → evaluate it beside the baselines →
draw the figures → write ``DIR/report.md`` (with ``metrics.json``). Every step resumes: a step whose output is
complete is skipped, an interrupted dataset build or training run continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from tridentnet.cli_args import add_quiet, non_negative_int
from tridentnet.errors import TridentnetError
from tridentnet.io import atomic_write_text

log = logging.getLogger(__name__)

#: The paper's Table 1 (UC San Diego campus data), for comparison in the report.
PAPER_H10S3 = {"ade_full_m": 1.056, "ade_half_m": 0.337, "fde_m": 2.448, "mde_m": 2.495}


@dataclass(frozen=True)
class DemoPlan:
    """What the demo runs. ``quick`` shrinks every step (the small world, two short epochs)."""

    world_preset: str = "campus"
    dataset_preset: str = "h10s3"
    #: recovery samples (``dataset build --perturb``): half of each training drive's samples off the logged path,
    #: with targets that steer back; without them the model drifts off its lane in closed loop.
    perturb_fraction: float = 0.5
    #: manoeuvre-balanced sampling (``data.manoeuvre_balance``): turns and U-turns drawn more often than their
    #: share of the campus's drives (docs/closed-loop.md: U-turn ADE halved, overall ADE no worse).
    manoeuvre_balance: float = 0.5
    train_config: str = "default"
    train_overrides: tuple[str, ...] = ()
    seed: int = 0
    robustness_samples: int = 1000
    figures_n: int = 8
    closedloop_episodes: int = 3

    @classmethod
    def make(cls, quick: bool, seed: int = 0) -> DemoPlan:
        if quick:
            return cls(
                world_preset="small",
                train_overrides=("train.epochs=3",),
                seed=seed,
                robustness_samples=200,
                figures_n=4,
                closedloop_episodes=2,
            )
        return cls(seed=seed)


@dataclass
class StepClock:
    """Wall-clock seconds per demo step, for the report."""

    seconds: dict[str, float] = field(default_factory=dict)

    def run(self, name: str, fn, *args, **kwargs):
        log.info("== demo: %s ==", name)
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        self.seconds[name] = round(time.perf_counter() - t0, 1)
        log.info("== demo: %s done in %.1f s ==", name, self.seconds[name])
        return out


def _world(out: Path, plan: DemoPlan) -> Path:
    from tridentnet.world.format import World
    from tridentnet.world.synth import synthesize_world

    world_dir = out / "world"
    if (world_dir / "manifest.json").is_file():
        world = World(world_dir)  # verifies checksums; a damaged world is an error, not silently reused
        wanted = f"synth-{plan.world_preset}-seed{plan.seed}"  # the name synthesize_world gives it
        if world.manifest.name != wanted:
            raise TridentnetError(
                f"{out}: holds a demo of world {world.manifest.name!r}, not {wanted!r} "
                "(choose another output folder, or delete it)"
            )
        log.info("world: reusing %s", world_dir)
        return world_dir
    synthesize_world(world_dir, preset=plan.world_preset, seed=plan.seed)
    return world_dir


def _dataset(out: Path, world_dir: Path, plan: DemoPlan) -> Path:
    from tridentnet.data.alternatives import alternatives_current, write_alternatives
    from tridentnet.data.build import build_dataset, resolve_config

    data_dir = out / "dataset"
    build_dataset(
        world_dir, data_dir, resolve_config(plan.dataset_preset, None, None, perturb_fraction=plan.perturb_fraction)
    )
    if not alternatives_current(data_dir):  # the futures into the other exits: `--config modes` trains on them
        write_alternatives(data_dir, world_dir)
    return data_dir


def _train(out: Path, data_dir: Path, plan: DemoPlan) -> dict:
    from tridentnet.train.config import resolve_config
    from tridentnet.train.loop import train_run

    run_dir = out / "run"
    overrides = _train_overrides(plan)
    cfg = resolve_config(plan.train_config, overrides)
    resume = (run_dir / "checkpoints" / "last.pt").is_file()
    if resume:
        from tridentnet.config import to_dict
        from tridentnet.train.checkpoint import read_checkpoint

        stored = read_checkpoint(run_dir / "checkpoints" / "last.pt", which="last")["config"]
        if any(stored.get(k) != to_dict(cfg)[k] for k in ("train", "loss")):
            raise TridentnetError(
                f"{run_dir}: holds a run of another demo configuration (choose another output folder, or delete it)"
            )
        log.info("train: continuing %s", run_dir)
    return train_run(cfg, data_dir, run_dir, resume=resume, overrides=overrides)


def _train_overrides(plan: DemoPlan) -> tuple[str, ...]:
    """The training overrides of the plan: its manoeuvre balance, then its own overrides."""
    balance = (f"data.manoeuvre_balance={plan.manoeuvre_balance:g}",) if plan.manoeuvre_balance else ()
    return (*balance, *plan.train_overrides)


def _evaluate(out: Path, data_dir: Path, plan: DemoPlan):
    from tridentnet.evaluation.config import EvalConfig
    from tridentnet.evaluation.runner import evaluate_run

    return evaluate_run(
        out / "run",
        data_dir,
        EvalConfig(split="test", robustness_samples=plan.robustness_samples),
        world_dir=out / "world",  # the junction-exit metrics: do the modes cover the exits with the route hidden?
        out_path=out / "metrics.json",
        predictions_path=out / "predictions.npz",
        markdown_path=out / "metrics.md",
    )


def _visualize(out: Path, data_dir: Path, plan: DemoPlan, evaluation) -> dict:
    from tridentnet.data.store import DatasetReader
    from tridentnet.evaluation.runner import load_run_model
    from tridentnet.viz.visualize import visualize_model

    reader = DatasetReader(data_dir)
    loaded = load_run_model(out / "run", reader=reader)
    return visualize_model(
        loaded.model,
        reader.split("test"),
        reader.horizon,
        reader.spacing_m,
        reader.input_spec,
        out / "figures",
        n=plan.figures_n,
        run_dir=out / "run",
        arrays=evaluation.arrays,
    )


def _closed_loop(out: Path, plan: DemoPlan) -> dict:
    """Closed-loop driving on the first test drives (``tridentnet drive --backend onnx``) into ``out/closedloop``,
    one GIF."""
    from tridentnet.closedloop.cli import run_drive

    return run_drive(
        out / "world",
        out / "closedloop",
        run=out / "run",
        episodes=plan.closedloop_episodes,
        data=out / "dataset",
        threads=1,
        backend="onnx",  # the same plans as torch, 1.5x faster (docs/closed-loop.md, "Speed")
    )


def _closed_loop_section(closed: dict) -> str:
    """The report's closed-loop section: the summary per planner and the GIF."""
    rows = []
    for name, p in closed["planners"].items():
        s = p["summary"]
        cells = [s["route_completion"], s["drivable_area_compliance"], s["comfort_time_share"], s["composite"]]
        rows.append(f"| {name} | " + " | ".join(f"{v:.3f}" for v in cells) + f" | {s['realtime_factor']:.1f}× |")
    gif = next(iter(sorted(Path(closed["out"]).glob("*.gif"))), None) if "out" in closed else None
    return f"""
## Closed loop ({len(closed["episodes"])} test drives, `tridentnet drive`)

Each planner drives the vehicle (kinematic bicycle, pure pursuit) from the drive's start to its destination at 10 Hz
(`tridentnet_refined`: the model's z* moved sideways where its footprint would cross the crop's road edge);
see [`closedloop/report.md`](closedloop/report.md) for every metric and `docs/closed-loop.md` for their definitions.

| planner | route completion | DAC | comfort (time) | composite (agent-free) | × real time |
|---|---|---|---|---|---|
{chr(10).join(rows)}

{f"![closed loop]({gif.parent.name}/{gif.name})" if gif else ""}
"""


def _verdict(metrics: dict) -> list[str]:
    """Plain statements comparing the model to the baselines and to the paper (computed, not assumed)."""
    lines = []
    for name in ("route_following", "constant_heading"):
        b = metrics.get("baselines", {}).get(name)
        if not b:
            continue
        for key, label in (("ade_full_m", "ADE_FULL"), ("fde_m", "FDE")):
            ours, theirs = metrics[key], b[key]
            word = "beats" if ours < theirs else "does NOT beat"
            lines.append(f"- TridentNet {word} {name.replace('_', ' ')} on {label}: {ours:.3f} m vs {theirs:.3f} m.")
    for key, label in (("ade_full_m", "ADE_FULL"), ("ade_half_m", "ADE_HALF")):
        ours, paper = metrics[key], PAPER_H10S3[key]
        rel = "below" if ours < paper else "above"
        lines.append(
            f"- {label} {ours:.3f} m is {rel} the paper's {paper:.3f} m (different data: the paper's is "
            "UC San Diego campus driving, ours the synthetic campus)."
        )
    return lines


def _report(out: Path, plan: DemoPlan, clock: StepClock, train_summary: dict, evaluation, figures: dict) -> Path:
    from tridentnet.data.store import DatasetReader

    metrics = evaluation.metrics
    reader = DatasetReader(out / "dataset")
    fig_lines = []
    for kind, path in figures.items():
        paths = path if isinstance(path, list) else [path]
        for p in paths[: plan.figures_n]:
            p = Path(p)
            if p.suffix == ".png":
                fig_lines.append(f"![{kind}: {p.stem}]({p.relative_to(out).as_posix()})")
    step_rows = "\n".join(f"| {k} | {v:.1f} |" for k, v in clock.seconds.items())
    recovery = (
        f"; {plan.perturb_fraction:.0%} of each training drive's samples are recovery samples, "
        f"`--perturb {plan.perturb_fraction:g}`"
        if plan.perturb_fraction
        else ""
    )
    train_overrides = _train_overrides(plan)
    overrides = (" + " + ", ".join(train_overrides)) if train_overrides else ""
    text = f"""# tridentnet demo report

The whole system on the built-in world: a synthetic campus (`{plan.world_preset}` preset, seed {plan.seed}) written as
real OSM XML, a semantic map and 10 Hz drive logs; the {evaluation.model_name.removeprefix("TridentNet-")} dataset
({reader.manifest["n_train"]} train / {reader.manifest["n_test"]} test samples, split by drive{recovery});
TridentNet trained with the `{plan.train_config}` configuration{overrides}
for {train_summary.get("epochs_done", "?")} epochs; evaluated on the test split beside the baselines.

## Results (test split, {metrics["n_samples"]} samples)

{evaluation.markdown}

{chr(10).join(_verdict(metrics))}

Full figures: [`metrics.json`](metrics.json); per-sample predictions: [`predictions.npz`](predictions.npz)
(`gt_xy_m`, `best_xy_m`, `modes_xy_m`, `mode_probs`, `sample_id`); the training run: `run/`
(`config.yaml`, `checkpoints/`, `history.json`, TensorBoard logs in `run/tensorboard`).

## Figures

Semantic crop (0.2 m/px, heading up), ground truth blue, most likely mode green, all 12 modes with opacity by
probability, the rear axle in the red box; the global plan beside it.

{chr(10).join(fig_lines)}

## Time per step (this machine)

| step | seconds |
|---|---|
{step_rows}
"""
    path = out / "report.md"
    atomic_write_text(path, text)
    return path


def train_campus_model(out_dir: str | Path, seed: int = 0, overrides: tuple[str, ...] = ()) -> Path:
    """The demo's first three steps into ``out_dir`` (``world/``, ``dataset/``, ``run/``; each resumed or
    reused): a model trained on the synthetic campus with the demo's configuration plus ``overrides`` (e.g.
    ``train.threads=1``). Returns the run folder. ``tridentnet benchmark real`` pre-trains with it."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = replace(DemoPlan.make(False, seed), train_overrides=tuple(overrides))
    data_dir = _dataset(out, _world(out, plan), plan)
    _train(out, data_dir, plan)
    return out / "run"


def run_demo(out_dir: str | Path, quick: bool = False, seed: int = 0) -> Path:
    """Run the demo into ``out_dir``; returns the path of ``report.md``."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TridentnetError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    plan = DemoPlan.make(quick, seed)
    clock = StepClock()
    t0 = time.perf_counter()
    world_dir = clock.run("synthesize the world", _world, out, plan)
    data_dir = clock.run("build the dataset", _dataset, out, world_dir, plan)
    summary = clock.run("train", _train, out, data_dir, plan)
    evaluation = clock.run("evaluate", _evaluate, out, data_dir, plan)
    figures = clock.run("draw the figures", _visualize, out, data_dir, plan, evaluation)
    closed = clock.run("drive closed loop", _closed_loop, out, plan)
    clock.seconds["total"] = round(time.perf_counter() - t0, 1)
    report = _report(out, plan, clock, summary, evaluation, figures)
    closed["out"] = str(out / "closedloop")
    atomic_write_text(report, report.read_text() + _closed_loop_section(closed))
    m = evaluation.metrics
    print(json.dumps({k: round(m[k], 3) for k in ("ade_full_m", "ade_half_m", "fde_m", "mde_m")}))
    log.info("demo: report written to %s (%.0f s in all)", report, clock.seconds["total"])
    return report


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo --out DIR [--quick]``."""
    p = subparsers.add_parser(
        "demo",
        help="the main job: synthesize the campus, build H10-S3, train, evaluate, draw, write report.md",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument("--out", type=Path, default=Path("demo"), help="output folder (default: demo)")
    p.add_argument("--quick", action="store_true", help="a small world and a short training run (a few minutes)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the synthetic world (default 0)")
    add_quiet(p)
    p.set_defaults(func=lambda a: (run_demo(a.out, quick=a.quick, seed=a.seed), 0)[1])
