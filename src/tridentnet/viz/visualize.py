"""``visualize`` as Python functions: :func:`visualize_run` (run folder + dataset) and :func:`visualize_model`.

Writes into ``out_dir``: ``figure6.png`` (three samples side by side, turns first: the paper's Figure 6 with
all modes and the global plan), ``samples/<sample_id>.png`` (one Figure 6 panel per chosen sample),
``grid_<manoeuvre>.png`` (up to n scene panels per manoeuvre), ``loss_curves.png`` (from the run's
history.json / TensorBoard logs), ``error_by_waypoint.png`` (mean error against waypoint index for the model,
its posterior best mode and the baselines).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tridentnet.batch import BEST_XY_M, MODE_PROBS, MODES_XY_M
from tridentnet.data.manoeuvre import CURVE, LEFT, MANOEUVRE_NAMES, RIGHT, STRAIGHT, U_TURN
from tridentnet.evaluation.predict import predict_numpy
from tridentnet.input_spec import InputSpec
from tridentnet.viz import figures as fg
from tridentnet.viz.training_logs import read_training_curves

if TYPE_CHECKING:
    from tridentnet.data.store import SplitView

#: Manoeuvres shown first in figure6.png.
TURNS_FIRST: tuple[int, ...] = (LEFT, RIGHT, U_TURN, CURVE, STRAIGHT)


def _manoeuvres(split: SplitView) -> np.ndarray:
    m = getattr(split, "manoeuvre", None)
    return np.asarray(m) if m is not None else np.asarray(split.get(np.arange(len(split)))["manoeuvre"])


def choose_samples(manoeuvre: np.ndarray, n_per_manoeuvre: int) -> dict[int, np.ndarray]:
    """Up to ``n_per_manoeuvre`` split indices per manoeuvre id, evenly spaced over that manoeuvre's samples."""
    out = {}
    for mid in np.unique(manoeuvre):
        idx = np.flatnonzero(manoeuvre == mid)
        pick = np.unique(np.linspace(0, len(idx) - 1, min(len(idx), n_per_manoeuvre)).astype(np.int64))
        out[int(mid)] = idx[pick]
    return out


def visualize_model(
    model: object,
    split: SplitView,
    horizon: int,
    spacing_m: float,
    input_spec: InputSpec,
    out_dir: str | Path,
    *,
    n: int = 8,
    run_dir: str | Path | None = None,
    arrays: dict[str, np.ndarray] | None = None,
    manoeuvre_names: Sequence[str] = MANOEUVRE_NAMES,
    error_samples: int = 500,
    batch_size: int = 32,
    progress: bool = True,
) -> dict[str, Path | list[Path]]:
    """Draw every figure (see the module doc) and return the paths written, by kind.

    Args:
        model: has ``predict`` (TridentNet's contract).
        split: a SplitView.
        horizon: H of the dataset.
        spacing_m: S of the dataset, metres.
        input_spec: the dataset's image geometry (crop and plan resolution, ego pixels).
        out_dir: folder to write into.
        n: samples per manoeuvre grid (and the number of single-sample panels).
        run_dir: the training run, for the loss curves (None: no loss curves).
        arrays: an :class:`~tridentnet.evaluation.runner.EvaluationResult`'s ``arrays`` for the error plot
            (None: predicted here on up to ``error_samples`` samples).
        manoeuvre_names: names by id.
        error_samples: samples for the error plot when ``arrays`` is None.
        batch_size: samples per predict call.
        progress: tqdm bars.
    """
    from tridentnet.evaluation.runner import predict_with_baselines

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path | list[Path]] = {}
    if hasattr(model, "eval"):
        model.eval()
    chosen = choose_samples(_manoeuvres(split), max(1, n))
    scene_panels: dict[int, list[np.ndarray]] = {}
    full_panels: dict[int, list[tuple[int, np.ndarray]]] = {}
    for mid, idx in chosen.items():
        name = manoeuvre_names[mid] if mid < len(manoeuvre_names) else str(mid)
        for start in range(0, len(idx), batch_size):
            batch = split.get(idx[start : start + batch_size])
            pred = predict_numpy(model, batch)
            for j in range(len(batch["sample_id"])):
                sample = {k: batch[k][j] for k in ("semantic", "plan", "waypoints")}
                p = {k: pred[k][j] for k in (BEST_XY_M, MODES_XY_M, MODE_PROBS)}
                ade = float(np.linalg.norm(p[BEST_XY_M] - sample["waypoints"], axis=-1).mean())
                text = f"{int(batch['sample_id'][j])}  {name}  ADE {ade:.2f} m  p* {float(p[MODE_PROBS].max()):.2f}"
                scene = fg.scene_panel(
                    sample["semantic"], sample["waypoints"], p[BEST_XY_M], p[MODES_XY_M], p[MODE_PROBS], input_spec
                )
                scene_panels.setdefault(mid, []).append(fg.caption(scene, text))
                panel = fg.figure6_panel(sample, p, input_spec, text)
                full_panels.setdefault(mid, []).append((int(batch["sample_id"][j]), panel))
        written[f"grid_{name}"] = fg.write_png(out / f"grid_{name}.png", fg.tile(scene_panels[mid], cols=4))

    # single panels, round-robin over manoeuvres (turns first) so that each kind appears
    order = [m for m in TURNS_FIRST if m in full_panels] + [m for m in full_panels if m not in TURNS_FIRST]
    round_robin = [
        full_panels[m][i]
        for i in range(max(len(v) for v in full_panels.values()))
        for m in order
        if i < len(full_panels[m])
    ]
    singles = []
    for sid, panel in round_robin[: max(1, n)]:
        singles.append(fg.write_png(out / "samples" / f"{sid}.png", panel))
    written["samples"] = singles
    written["figure6"] = fg.write_png(out / "figure6.png", fg.tile([p for _, p in round_robin[:3]], cols=3))

    if run_dir is not None:
        written["loss_curves"] = fg.plot_loss_curves(read_training_curves(run_dir), out / "loss_curves.png")

    if arrays is None:
        n_all = len(split)
        idx = np.unique(np.linspace(0, n_all - 1, min(n_all, error_samples)).astype(np.int64))
        arrays = predict_with_baselines(
            model, split, idx, horizon, spacing_m, input_spec, batch_size, progress=progress
        )
    lines = {"TridentNet (most likely mode)": arrays["best_xy_m"]}
    for key, label in (
        ("posterior_xy_m", "posterior best mode"),
        ("route_following_xy_m", "route following"),
        ("constant_heading_xy_m", "constant heading"),
    ):
        if key in arrays:
            lines[label] = arrays[key]
    written["error_by_waypoint"] = fg.plot_error_by_waypoint(
        arrays["gt_xy_m"], lines, out / "error_by_waypoint.png", spacing_m
    )
    return written


def visualize_run(
    run_dir: str | Path,
    data_dir: str | Path,
    out_dir: str | Path,
    n: int = 8,
    split: str = "test",
    device: str = "auto",
    **kwargs: object,
) -> dict[str, Path | list[Path]]:
    """Load a run and a dataset, then :func:`visualize_model` (``kwargs`` pass through)."""
    from tridentnet.data.store import DatasetReader
    from tridentnet.evaluation.runner import load_run_model

    reader = DatasetReader(data_dir)
    view = reader.split(split)
    if len(view) == 0:
        from tridentnet.errors import TridentnetError

        raise TridentnetError(f"{data_dir}: split {split!r} has no samples to draw")
    loaded = load_run_model(run_dir, device, reader)
    kwargs.setdefault("manoeuvre_names", reader.manoeuvre_names)
    return visualize_model(
        loaded.model,
        view,
        reader.horizon,
        reader.spacing_m,
        reader.input_spec,
        out_dir,
        n=n,
        run_dir=run_dir,
        **kwargs,
    )
