"""The training loop, readable top to bottom: :func:`train_one_epoch`, :func:`evaluate`, :func:`train_run`.

A run folder::

    RUN/config.yaml              the resolved configuration
    RUN/checkpoints/last.pt      end of the latest epoch, with optimizer/scheduler/RNG state (to resume)
    RUN/checkpoints/best.pt      lowest validation ade_full_m so far
    RUN/history.json             per-epoch training terms and validation metrics (named as in evaluation.metrics)
    RUN/loss_curves.png          the same as curves
    RUN/tensorboard/             event files (``tensorboard --logdir RUN/tensorboard``)

``tridentnet train`` runs the same under ``torchrun --nproc_per_node=N`` (see :mod:`tridentnet.train.distributed`).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import random
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.torch_version import TorchVersion

from tridentnet.config import apply_overrides, dump_yaml, from_dict
from tridentnet.data.alternatives import ALT_VALID, ALT_XY_M
from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.evaluation.metrics import half_horizon
from tridentnet.evaluation.route_conditions import ROUTE_HIDDEN
from tridentnet.io import atomic_write_json, sha256_file
from tridentnet.model.cvae import TridentNet
from tridentnet.model.loss import LossConfig, gaussian_log_prob, tridentnet_loss
from tridentnet.model.offroad import OFFROAD_FIELD, CropGeometry, offroad_per_mode
from tridentnet.progress import progress
from tridentnet.train.checkpoint import (
    check_compatible,
    check_resume_model,
    load_model_state,
    read_checkpoint,
    save_checkpoint,
    unwrap,
)
from tridentnet.train.config import OptimConfig, TrainConfig
from tridentnet.train.distributed import DistContext, all_reduce_sum, barrier, init_distributed, shutdown
from tridentnet.train.host_memory import retain_freed_host_memory
from tridentnet.train.torch_data import dataset_record, eval_loader, train_loader, train_val_datasets
from tridentnet.viz.training_logs import write_loss_curves

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------------- pieces
def make_optimizer(model: nn.Module, cfg: OptimConfig) -> torch.optim.AdamW:
    """The training loop's AdamW (lr, weight decay from ``cfg``).

    ``fused=True`` (one kernel per parameter group; torch ≥ 2.4 on the CPU): on the default model ~1.2 ms per
    step against ~3.4 ms for ``foreach`` (the multi-tensor loop), equal to it within float32 rounding, not bit for
    bit. Older torch gets ``foreach``.
    """
    fused = TorchVersion(torch.__version__) >= "2.4"
    return torch.optim.AdamW(
        model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=fused or None, foreach=not fused or None
    )


def lr_factor(step: int, total_steps: int, cfg: OptimConfig) -> float:
    """Multiplier of the peak lr at optimizer step ``step``: onecycle, cosine or constant (floor lr/1000)."""
    if cfg.schedule == "constant":
        return 1.0
    warm = int(cfg.warmup_fraction * total_steps) if cfg.schedule == "onecycle" else 0
    if step < warm:
        return 0.04 + 0.96 * step / max(1, warm)
    t = min(1.0, (step - warm) / max(1, total_steps - warm))
    return 1e-3 + (1 - 1e-3) * 0.5 * (1 + math.cos(math.pi * t))


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    """The batch with every tensor moved to ``device`` (non-blocking)."""
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@functools.cache
def cpu_has_bfloat16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX-512 BF16 or AMX, through oneDNN); without it bfloat16
    convolutions are emulated and slower than float32."""
    try:
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # a torch without these probes
        return False


def autocast_for(device: torch.device, amp: bool) -> contextlib.AbstractContextManager:
    """With ``amp``, the mixed-precision context of the model's forward: bfloat16 (float16 where CUDA lacks
    bfloat16) on CUDA, bfloat16 on a CPU that computes it natively (:func:`cpu_has_bfloat16`); a no-op otherwise.
    The model runs only its image encoders in it (:meth:`tridentnet.model.cvae.TridentNet.encode_map`)."""
    if amp and device.type == "cuda":
        dtype = torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
        return torch.autocast("cuda", dtype=dtype)
    if amp and device.type == "cpu" and cpu_has_bfloat16():
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def rng_state() -> dict[str, Any]:
    """Every RNG's state as tensors and primitives (loadable with weights_only)."""
    np_state: Any = np.random.get_state()  # noqa: NPY002 - the legacy global RNG is what others may use
    py_state = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached": float(np_state[4]),
        },
        "python": [py_state[0], list(py_state[1]), py_state[2]],
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore every RNG from :func:`rng_state`'s output."""
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    n = state["numpy"]
    keys = n["keys"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", keys, n["pos"], n["has_gauss"], n["cached"]))  # noqa: NPY002
    p = state["python"]
    random.setstate((p[0], tuple(p[1]), p[2]))


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's legacy global and torch's RNGs."""
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002
    torch.manual_seed(seed)


# ---------------------------------------------------------------------------------------------------- epoch
def offroad_distances(
    out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], loss_cfg: LossConfig, crop: CropGeometry | None
) -> torch.Tensor | None:
    """(B, K) how far (m) the modes' footprints lie off the batch's own crops' roads, when the loss weighs it.

    The batch holds the crops' distance fields (:data:`~tridentnet.model.offroad.OFFROAD_FIELD`, made by the
    datasets of :func:`~tridentnet.train.torch_data.train_val_datasets` with ``offroad_field``).
    """
    if loss_cfg.offroad_weight <= 0:
        return None
    if crop is None or OFFROAD_FIELD not in batch:
        raise TridentnetError("loss.offroad_weight > 0 needs the batches' off-road fields and the crop geometry")
    return offroad_per_mode(out["modes_xy"], batch[OFFROAD_FIELD], crop)


def train_one_epoch(
    model: nn.Module,
    loader,
    optimizer: torch.optim.Optimizer,
    scheduler,
    loss_cfg: LossConfig,
    ctx: DistContext,
    step: int,
    epoch: int,
    cfg: TrainConfig,
    scaler=None,
    writer=None,
    crop: CropGeometry | None = None,
) -> tuple[dict[str, float], int]:
    """One pass over the training batches (``crop``: the semantic crops' geometry, for the off-road term).

    Returns:
        (means of the loss terms over the epoch's samples, across ranks; the optimizer step count after it).
    """
    model.train()
    sums: dict[str, float] = {}
    n_seen = 0
    n_batches = (
        len(loader) if cfg.train.max_steps_per_epoch is None else min(len(loader), cfg.train.max_steps_per_epoch)
    )
    bar = progress(
        total=n_batches,
        desc=f"epoch {epoch + 1}/{cfg.train.epochs}",
        unit="batch",
        leave=False,
        disable=not (ctx.is_main and cfg.log.progress),
        summary=False,  # off a terminal the epoch's own line below says it all
    )
    t0 = time.perf_counter()
    for i, batch in enumerate(loader):
        if i >= n_batches:
            break
        batch = to_device(batch, ctx.device)
        kl_weight = loss_cfg.kl_weight_at(step)
        logit_bound = loss_cfg.logit_bound_at(step, cfg.model.logit_bound)
        with autocast_for(ctx.device, cfg.train.amp):
            out = model(batch, logit_bound=logit_bound)  # float32 outputs: autocast ends with the image encoders
        offroad = offroad_distances(out, batch, loss_cfg, crop)
        alternatives = (batch[ALT_XY_M], batch[ALT_VALID]) if ALT_XY_M in batch else None
        loss, terms = tridentnet_loss(
            out, batch["waypoints"].float(), loss_cfg, kl_weight, offroad, batch.get(ROUTE_HIDDEN), alternatives
        )
        terms["logit_bound"] = torch.tensor(logit_bound)
        if not torch.isfinite(loss):
            raise TridentnetError(f"epoch {epoch + 1} step {step}: loss is {loss.item()} (lower train.lr?)")
        optimizer.zero_grad(set_to_none=True)
        if scaler is not None:
            scaler.scale(loss).backward()
            scaler.unscale_(optimizer)
        else:
            loss.backward()
        if cfg.train.grad_clip_norm is not None:
            terms["grad_norm"] = nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip_norm).detach()
        if scaler is not None:
            scaler.step(optimizer)
            scaler.update()
        else:
            optimizer.step()
        scheduler.step()
        step += 1
        b = len(batch["waypoints"])
        n_seen += b
        values = {k: float(v) for k, v in terms.items()}
        for k, v in values.items():
            sums[k] = sums.get(k, 0.0) + v * b
        if writer is not None and step % cfg.log.every_steps == 0:
            for k, v in values.items():
                writer.add_scalar(f"train/{k}", v, step)
            writer.add_scalar("train/lr", optimizer.param_groups[0]["lr"], step)
        bar.update(1)
        if i % 5 == 0:
            bar.set_postfix(loss=f"{values['loss']:.3f}", ade_mse=f"{values['mse']:.2f}", refresh=False)
    bar.close()
    sums["n"] = float(n_seen)
    sums["seconds"] = time.perf_counter() - t0
    sums = all_reduce_sum(sums, ctx)
    n = max(sums.pop("n"), 1.0)
    seconds = sums.pop("seconds") / ctx.world_size
    means = {k: v / n for k, v in sums.items()}
    means["samples_per_s"] = n / max(seconds, 1e-9)
    return means, step


@torch.inference_mode()
def evaluate(
    model: nn.Module,
    loader,
    loss_cfg: LossConfig,
    ctx: DistContext,
    amp: bool = False,
    crop: CropGeometry | None = None,
) -> dict[str, float]:
    """Validation metrics over every sample (across ranks), in metres / nats.

    Returns:
        The metrics of :mod:`tridentnet.evaluation.metrics` under its names and definitions ("ade_full_m",
        "ade_half_m", "fde_m", "mde_m" of the most likely mode z* = argmax p(z|m); "min_ade_k_m", "min_fde_k_m"
        over the K modes; "nll", the prior mixture's per-waypoint NLL; compliance is left to ``evaluate``), and the
        loss terms ("loss", "kl", "mse", "mi", "modes_used"; the loss's own NLL term as "loss_nll").
    """
    net = unwrap(model)
    net.eval()
    sums: dict[str, float] = {}
    n = 0
    for batch in loader:
        batch = to_device(batch, ctx.device)
        y = batch["waypoints"].float()
        with autocast_for(ctx.device, amp):
            out = net(batch)
        _, terms = tridentnet_loss(out, y, loss_cfg, loss_cfg.kl_weight, offroad_distances(out, batch, loss_cfg, crop))
        log_p = torch.log_softmax(out["prior_logits"], -1)
        best = log_p.argmax(-1)
        idx = torch.arange(len(best), device=best.device)
        err = (out["modes_xy"][idx, best] - y).norm(dim=-1)  # (B, H)
        err_all = (out["modes_xy"] - y.unsqueeze(1)).norm(dim=-1)  # (B, K, H)
        ll = gaussian_log_prob(y.unsqueeze(1), out["modes_xy"], out["modes_sigma"], out["modes_rho"])  # (B, K, H)
        mixture_nll = -torch.logsumexp(log_p.unsqueeze(-1) + ll, dim=1).mean(-1)  # (B,) per waypoint
        b = len(y)
        per = {
            **{("loss_nll" if k == "nll" else k): v * b for k, v in terms.items() if k != "kl_weight"},
            "ade_full_m": err.mean(-1).sum(),
            "ade_half_m": err[:, : half_horizon(err.shape[1])].mean(-1).sum(),
            "fde_m": err[:, -1].sum(),
            "mde_m": err.max(-1).values.sum(),
            "min_ade_k_m": err_all.mean(-1).min(-1).values.sum(),
            "min_fde_k_m": err_all[..., -1].min(-1).values.sum(),
            "nll": mixture_nll.sum(),
        }
        for k, v in per.items():
            sums[k] = sums.get(k, 0.0) + float(v)
        n += b
    sums["n"] = float(n)
    sums = all_reduce_sum(sums, ctx)
    total = max(sums.pop("n"), 1.0)
    return {k: v / total for k, v in sums.items()}


# ---------------------------------------------------------------------------------------------------- outputs
#: Files of a run folder written through :func:`tridentnet.io.atomic_open`, relative to the run folder.
RUN_FILES = ("config.yaml", "history.json", "loss_curves.png", "checkpoints/last.pt", "checkpoints/best.pt")


def remove_stray_temp_files(out_dir: Path) -> list[Path]:
    """Delete the temporary files a kill -9 during an atomic write leaves beside a run's files.

    :func:`tridentnet.io.atomic_open` writes ``.<name>.<random>.tmp`` beside ``<name>`` and renames it onto
    ``<name>`` only when complete, so ``<name>`` itself is never half-written; a killed write leaves only such a
    temporary file, which no reader opens. Only files of that pattern for the names in :data:`RUN_FILES` go.

    Returns:
        The paths removed.
    """
    removed = []
    for rel in RUN_FILES:
        target = out_dir / rel
        if target.parent.is_dir():
            for tmp in target.parent.glob(f".{target.name}.*.tmp"):
                tmp.unlink(missing_ok=True)
                removed.append(tmp)
    return removed


def _prepare_config(cfg: TrainConfig, reader: DatasetReader, data_dir: Path) -> TrainConfig:
    """Adopt the dataset's horizon and spacing (as the decoder's step scale); refuse input sizes the model cannot
    read (the dataset's input spec) and alternative-future loss terms without the alternatives."""
    if (cfg.loss.alt_wta_weight > 0 or cfg.loss.alt_prior_weight > 0) and not cfg.data.alternatives:
        raise TridentnetError(
            "loss.alt_wta_weight / loss.alt_prior_weight > 0 need the alternative futures: set data.alternatives=true"
        )
    m = cfg.model
    if m.horizon != reader.horizon or m.step_scale_m != reader.spacing_m:
        m = replace(m, horizon=int(reader.horizon), step_scale_m=float(reader.spacing_m))
    spec = reader.input_spec
    for key, needs in (("semantic_size_px", None), ("plan_size_px", "raster"), ("route_points_rows", "route_points")):
        if needs is not None and m.plan_encoder != needs:
            continue
        if getattr(m, key) != getattr(spec, key):
            raise TridentnetError(
                f"{data_dir}: {key} is {getattr(spec, key)} but model.{key} is {getattr(m, key)} "
                f"(set model.{key}={getattr(spec, key)}"
                + (" and a fitting input size)" if needs != "route_points" else ")")
            )
    return replace(cfg, model=m)


# ---------------------------------------------------------------------------------------------------- run
def resume_from(
    last_path: Path, overrides: tuple[str, ...], reader: DatasetReader, data_dir: Path
) -> tuple[TrainConfig, dict[str, Any]]:
    """Read the checkpoint a resumed run continues from.

    Args:
        last_path: the run's ``checkpoints/last.pt``.
        overrides: ``key=value`` settings applied on top of the stored configuration (e.g. more epochs).
        reader: the dataset the run continues on (its horizon, spacing and input spec must match).
        data_dir: that dataset's folder (for error messages).

    Returns:
        (the stored configuration with ``overrides`` applied, the checkpoint as read by ``read_checkpoint``).

    Raises:
        TridentnetError: no checkpoint, overrides that change its model, or one trained on a dataset of another
            layout.
    """
    if not last_path.is_file():
        raise TridentnetError(f"{last_path.parent.parent}: nothing to resume (no checkpoints/last.pt)")
    stored = read_checkpoint(last_path)
    cfg = apply_overrides(from_dict(TrainConfig, stored["config"]), overrides)
    check_resume_model(stored["config"], cfg, last_path)
    check_compatible(
        {**stored["meta"], "path": str(last_path)},
        reader.horizon,
        reader.spacing_m,
        reader.input_spec,
        str(data_dir),
    )
    return cfg, stored


def init_from_checkpoint(
    path: str | Path, cfg: TrainConfig, reader: DatasetReader, data_dir: Path, overrides: tuple[str, ...] = ()
) -> tuple[TrainConfig, dict[str, Any]]:
    """Read the checkpoint a fine-tuning run starts from (its weights; a fresh optimizer and schedule).

    The run takes the checkpoint's model arguments (its weights fit only them); the rest of ``cfg`` (epochs,
    learning rate, loss, data) is the new run's.

    Args:
        path: a checkpoint file or a run folder (its ``checkpoints/best.pt``).
        cfg: the new run's resolved configuration.
        reader: the dataset to fine-tune on (its horizon, spacing and input spec must match the checkpoint's).
        data_dir: that dataset's folder (for error messages).
        overrides: the run's ``key=value`` settings: a ``model.*`` one that differs from the checkpoint is refused.

    Returns:
        (``cfg`` with the checkpoint's model section, the checkpoint as read by ``read_checkpoint``).

    Raises:
        TridentnetError: a missing or unreadable checkpoint, one trained on data of another layout, or a
            ``model.*`` override its weights do not fit.
    """
    stored = read_checkpoint(path)
    meta = {**stored["meta"], "path": stored["path"]}
    check_compatible(meta, reader.horizon, reader.spacing_m, reader.input_spec, str(data_dir))
    model_cfg = from_dict(TrainConfig, stored["config"]).model
    wanted = apply_overrides(replace(cfg, model=model_cfg), tuple(o for o in overrides if o.startswith("model.")))
    if wanted.model != model_cfg:
        changed = [k for k, v in vars(wanted.model).items() if v != getattr(model_cfg, k)]
        raise TridentnetError(
            f"{stored['path']}: cannot fine-tune with model.{changed[0]} changed: its weights are for the stored "
            "model arguments (drop the model.* setting)"
        )
    return replace(cfg, model=model_cfg), stored


def restore_training_state(
    stored: dict[str, Any], model: nn.Module, optimizer: torch.optim.Optimizer, scheduler, scaler
) -> tuple[int, int, list[dict[str, Any]], float]:
    """Load a checkpoint's weights, optimizer, scheduler, scaler and RNG states in place.

    Returns:
        (epochs done, optimizer steps done, history so far, best validation ADE so far in metres).
    """
    last_path = stored.get("path", "checkpoint")
    load_model_state(unwrap(model), stored["model_state"], last_path)
    tr = stored["training"]
    try:
        optimizer.load_state_dict(tr["optimizer"])
    except (ValueError, KeyError, RuntimeError) as exc:
        raise TridentnetError(f"{last_path}: optimizer state does not fit the model ({exc})") from None
    scheduler.load_state_dict(tr["scheduler"])
    if scaler is not None and tr.get("scaler"):
        scaler.load_state_dict(tr["scaler"])
    set_rng_state(tr["rng"])
    return tr["epoch"], tr["step"], list(tr["history"]), tr["best_ade"]


def prepare_run_folder(out_dir: Path, cfg: TrainConfig, resumed: bool, history: list[dict[str, Any]], step: int):
    """Make the run folder ready for this invocation (rank 0 only).

    Creates it, removes temporary files a kill left, rewrites ``history.json`` on resume (a kill between
    ``last.pt`` and ``history.json`` leaves the latter one epoch behind), writes the resolved ``config.yaml`` and
    opens the TensorBoard writer.

    Returns:
        The ``SummaryWriter``, or None when ``log.tensorboard`` is off.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stray_temp_files(out_dir)
    if resumed:
        atomic_write_json(out_dir / "history.json", history)
    dump_yaml(cfg, out_dir / "config.yaml")
    if not cfg.log.tensorboard:
        return None
    from torch.utils.tensorboard import SummaryWriter

    # On resume, TensorBoard drops the killed run's events after the checkpoint: those of steps ≥ step + 1.
    # (Not ≥ step: the last completed epoch logged its validation at exactly `step`.)
    return SummaryWriter(str(out_dir / "tensorboard"), purge_step=step + 1 if resumed else None)


def train_run(
    cfg: TrainConfig,
    data_dir: str | Path,
    out_dir: str | Path,
    resume: bool = False,
    overrides: tuple[str, ...] = (),
    epochs_this_run: int | None = None,
    init_from: str | Path | None = None,
) -> dict[str, Any]:
    """Train a model on the dataset ``data_dir`` into the run folder ``out_dir``.

    With ``resume``, the run continues from ``out_dir/checkpoints/last.pt`` with the stored configuration
    (``overrides`` are applied on top, e.g. more epochs) and ends where an uninterrupted run would.
    ``epochs_this_run`` ends this invocation early after that many epochs (the schedule still spans
    ``train.epochs``), as a time-limited job or a kill would; resuming continues it.
    ``init_from`` (a checkpoint or run folder) fine-tunes: the new run starts from its weights and model
    arguments, with a fresh optimizer and schedule; a resumed run continues from its own ``last.pt`` instead.

    Returns:
        The summary: final and best validation metrics, epochs run, paths.
    """
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    ckpt_dir = out_dir / "checkpoints"
    last_path = ckpt_dir / "last.pt"
    reader = DatasetReader(data_dir)
    stored = None
    if resume:
        cfg, stored = resume_from(last_path, overrides, reader, data_dir)
    elif last_path.exists():
        raise TridentnetError(f"{out_dir}: already holds a run; resume it or choose another run folder")
    init = None
    if init_from is not None and stored is None:
        cfg, init = init_from_checkpoint(init_from, cfg, reader, data_dir, overrides)
    cfg = _prepare_config(cfg, reader, data_dir)

    ctx = init_distributed(cfg.train.device)
    if cfg.train.threads and ctx.device.type == "cpu":
        torch.set_num_threads(cfg.train.threads)
    if ctx.device.type == "cpu":
        retain_freed_host_memory()  # each step reuses the pages the last one freed (~15 % of a step's CPU time)
    seed_everything(cfg.train.seed)

    train_ds, val_ds = train_val_datasets(reader, cfg.data, cfg.train.seed, cfg.loss.offroad_weight > 0)
    spec = reader.input_spec
    ego_uv = spec.semantic_ego_pixel_uv or (spec.semantic_size_px // 2, spec.semantic_size_px // 2)  # set by InputSpec
    crop = CropGeometry(spec.semantic_size_px, spec.semantic_resolution_m_per_px, ego_uv)
    loader, sampler = train_loader(
        train_ds,
        cfg.train.batch_size,
        cfg.train.seed,
        ctx.rank,
        ctx.world_size,
        cfg.data.num_workers,
        cfg.data.manoeuvre_balance,
    )
    val_loader = eval_loader(val_ds, cfg.train.batch_size, ctx.rank, ctx.world_size, cfg.data.num_workers)
    steps_per_epoch = (
        len(loader) if cfg.train.max_steps_per_epoch is None else min(len(loader), cfg.train.max_steps_per_epoch)
    )
    total_steps = max(1, steps_per_epoch * cfg.train.epochs)

    # torch's stubs leave memory_format out of Module.to, which accepts it
    model: nn.Module = TridentNet(cfg.model).to(  # type: ignore[call-overload]
        ctx.device, memory_format=torch.channels_last
    )
    optimizer = make_optimizer(model, cfg.train)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(s, total_steps, cfg.train))
    use_scaler = cfg.train.amp and ctx.device.type == "cuda" and not torch.cuda.is_bf16_supported()
    scaler = torch.amp.GradScaler("cuda") if use_scaler else None

    history: list[dict[str, Any]] = []
    start_epoch, step, best_ade = 0, 0, math.inf
    if stored is not None:
        start_epoch, step, history, best_ade = restore_training_state(stored, model, optimizer, scheduler, scaler)
    elif init is not None:
        load_model_state(model, init["model_state"], init["path"])
    if ctx.distributed:
        model = nn.parallel.DistributedDataParallel(
            model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None
        )

    writer = None
    if ctx.is_main:
        writer = prepare_run_folder(out_dir, cfg, stored is not None, history, step)
        n_params = sum(p.numel() for p in unwrap(model).parameters())
        todo = (
            f"epochs {start_epoch + 1}..{cfg.train.epochs}"
            if start_epoch < cfg.train.epochs
            else f"already trained ({cfg.train.epochs} epochs; raise train.epochs to train more)"
        )
        log.info(
            "tridentnet train: %d train / %d val samples, H=%d, %.2f M parameters, device %s, %d process(es), %s",
            len(train_ds),
            len(val_ds),
            cfg.model.horizon,
            n_params / 1e6,
            ctx.device,
            ctx.world_size,
            todo,
        )
        if cfg.train.amp and ctx.device.type == "cpu":
            if cpu_has_bfloat16():
                log.info("train.amp: the image encoders run in bfloat16 (this CPU computes it natively)")
            else:
                log.info("train.amp: this CPU has no native bfloat16 (AVX-512 BF16 or AMX); training in float32")
    meta_base = {
        "dataset": dataset_record(reader),
        "input_spec": reader.input_spec.to_dict(),
        "data_dir": str(data_dir),
    }
    if init is not None:
        meta_base["init_from"] = {"path": init["path"], "sha256": sha256_file(Path(init["path"]))}
    elif stored is not None and "init_from" in stored["meta"]:
        meta_base["init_from"] = stored["meta"]["init_from"]

    stop_at = cfg.train.epochs
    for epoch in range(start_epoch, cfg.train.epochs):
        sampler.set_epoch(epoch)
        train_means, step = train_one_epoch(
            model, loader, optimizer, scheduler, cfg.loss, ctx, step, epoch, cfg, scaler, writer, crop
        )
        val = evaluate(model, val_loader, cfg.loss, ctx, cfg.train.amp, crop)
        history.append({"epoch": epoch + 1, "step": step, "train": train_means, "val": val})
        improved = val["ade_full_m"] < best_ade
        best_ade = min(best_ade, val["ade_full_m"])
        if ctx.is_main:
            meta = {**meta_base, "epoch": epoch + 1, "step": step, "val": val}
            training = {
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "scaler": scaler.state_dict() if scaler is not None else {},
                "rng": rng_state(),
                "epoch": epoch + 1,
                "step": step,
                "history": history,
                "best_ade": best_ade,
            }
            if improved:
                save_checkpoint(ckpt_dir / "best.pt", model, cfg, meta)
            save_checkpoint(last_path, model, cfg, meta, training)
            atomic_write_json(out_dir / "history.json", history)
            if writer is not None:
                for k, v in val.items():
                    writer.add_scalar(f"val/{k}", v, step)
                writer.add_scalar("train/samples_per_s", train_means["samples_per_s"], step)
                writer.flush()
            if cfg.log.plot:
                write_loss_curves(history, out_dir / "loss_curves.png")
            offroad = f" offroad {train_means['offroad']:.3f}" if "offroad" in train_means else ""
            log.info(
                f"epoch {epoch + 1}/{cfg.train.epochs}: train loss {train_means['loss']:.3f} "
                f"(nll {train_means['nll']:.3f} kl {train_means['kl']:.3f} mse {train_means['mse']:.3f} "
                f"mi {train_means['mi']:.3f}{offroad}, {train_means['samples_per_s']:.0f} samples/s) | val ADE "
                f"{val['ade_full_m']:.3f} m FDE {val['fde_m']:.3f} m minADE {val['min_ade_k_m']:.3f} m "
                f"nll {val['nll']:.3f}"
                f"{' *' if improved else ''}"
            )
        barrier(ctx)
        if epochs_this_run is not None and epoch + 1 - start_epoch >= epochs_this_run:
            stop_at = epoch + 1
            break
    if writer is not None:
        writer.close()
    shutdown(ctx)
    last = history[-1]["val"] if history else {}
    return {
        "epochs_done": stop_at if history else start_epoch,
        "val": last,
        "best_ade_full_m": best_ade,
        "run": str(out_dir),
        "history": history,
    }
