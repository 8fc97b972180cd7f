"""Export a trained TridentNet to ONNX: the map encoders, the prior and the all-modes decoder in one graph.

The graph reads what a vehicle computes each frame and returns the whole mixture; sampling and the choice of
the most likely mode stay outside (numpy, :mod:`tridentnet.deploy.onnx_runtime`)::

    inputs   semantic      (B, S, S) uint8 class ids, heading-up, ego at (S//2, S//2)
             plan          (B, P, P) uint8 codes 0/1/2          (plan_encoder "raster")
             route_points  (B, R, 6) float32                    (plan_encoder "route_points")
    outputs  modes_xy_m    (B, K, H, 2) float32 ego metres (x forward, y left, rear axle)
             modes_cov_m2  (B, K, H, 2, 2) float32 m²
             mode_probs    (B, K) float32, p(z | m)

B is a dynamic axis. The recognition model (posterior, BiLSTM) is left out: it needs the future.

**Class fractions.** The training model's fast CPU path reads pixel pairs as uint16 and looks them up in a
65,536-entry table of packed counts, unpacked with integer shifts; ONNX has no uint16 view of a uint8 tensor and
its ``BitShift`` is unsigned only. The exported graph computes the same fractions in plain ops instead — one
``Equal`` per class against the uint8 ids, a cast to float, and two ``ReduceSum`` (the ``factor`` rows of each
block, then the ``factor`` columns) — so the vehicle feeds raw class ids, exactly as the dataset stores them.
Both give exactly k / factor² per block. (onnxruntime's ``AveragePool`` over the one-hot image is 2.5× slower
than the two sums at batch 1; a ``Gather`` of packed counts per pixel, as in PyTorch, slower still.)

Export runs on the CPU (on CUDA ``GRUCell`` maps to a fused kernel the legacy exporter does not convert); the
H-step decoder loop is unrolled. The TorchScript exporter is the default (fast), the dynamo exporter a choice
(``exporter="dynamo"``). Each export is checked against the PyTorch model through onnxruntime before it is
written (atomically).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from tridentnet import __version__
from tridentnet.batch import MODE_PROBS, MODES_COV_M2, MODES_XY_M
from tridentnet.errors import TridentnetError
from tridentnet.io import atomic_write_bytes
from tridentnet.model.cvae import TridentNet, covariance_from
from tridentnet.model.encoders import ClassFractions

#: ONNX opset of the exported graphs (torch 2.13's default).
OPSET = 20
#: Names of the graph's outputs, in order.
OUTPUT_NAMES: tuple[str, ...] = (MODES_XY_M, MODES_COV_M2, MODE_PROBS)
#: Tolerances of the check an export must pass against PyTorch (metres, probability).
CHECK_ATOL_XY_M = 1e-4
CHECK_ATOL_PROB = 1e-5
#: ``metadata_props`` key holding the JSON description of an export.
METADATA_KEY = "tridentnet"
#: The two exporters of torch 2.13 (see :func:`export_onnx_bytes`).
EXPORTERS: tuple[str, ...] = ("torchscript", "dynamo")


def class_fractions_plain(fractions: ClassFractions, ids: torch.Tensor, size_px: int | None = None) -> torch.Tensor:
    """The fractions of :class:`ClassFractions` in ops every ONNX runtime has.

    Args:
        fractions: the model's module (its class ids and block factor).
        ids: (B, S, S) uint8 class ids.
        size_px: S as a Python int (the export passes the model's input size, so that the traced graph has static
            shapes and no shape arithmetic); None reads it from ``ids``.

    Returns:
        (B, C, S/f, S/f) float32: the share of each class in each f × f block.
    """
    onehot = (ids.unsqueeze(1) == fractions.classes.to(ids.dtype)).to(torch.float32)
    f = fractions.factor
    if f == 1:
        return onehot
    C, S = fractions.channels, size_px if size_px is not None else ids.shape[-1]
    n = S // f
    # -1 for the batch: static shapes, so the graph has no shape arithmetic
    rows = onehot.view(-1, C * n, f, S).sum(2)  # (B, C·n, S): the f rows of each block (contiguous runs)
    return rows.view(-1, C, n, n, f).sum(4) * (1.0 / (f * f))  # counts are exact, / f² is exact


class ExportableTridentNet(nn.Module):
    """The inference part of a :class:`TridentNet` as one traceable module (the graph described above).

    Args:
        model: a trained TridentNet (its weights are shared, not copied).
    """

    def __init__(self, model: TridentNet) -> None:
        super().__init__()
        self.model = model
        self.cfg = model.cfg

    def input_names(self) -> list[str]:
        """The graph's inputs, by the model's plan encoder."""
        enc = self.cfg.plan_encoder
        return ["semantic"] + (["plan"] if enc == "raster" else ["route_points"] if enc == "route_points" else [])

    def forward(self, semantic: torch.Tensor, plan_or_route_points: torch.Tensor | None = None):
        m = self.model
        feats = [m.semantic_encoder(class_fractions_plain(m.semantic_fractions, semantic, self.cfg.semantic_size_px))]
        if m.plan_fractions is not None:
            feats.append(
                m.plan_encoder(class_fractions_plain(m.plan_fractions, plan_or_route_points, self.cfg.plan_size_px))
            )
        elif m.plan_encoder is not None:
            feats.append(m.plan_encoder(plan_or_route_points.float()))
        map_code = m.fusion(torch.cat(feats, dim=-1))
        mu, sigma, rho = m.decode_inference(map_code)
        probs = torch.softmax(m.prior_logits(map_code), dim=-1)
        return mu, covariance_from(sigma, rho), probs

    def example_inputs(self, batch: int = 2, seed: int = 0) -> tuple[torch.Tensor, ...]:
        """Random inputs of the graph's shapes and dtypes (B = ``batch``)."""
        c = self.cfg
        g = torch.Generator().manual_seed(seed)
        sem = torch.randint(0, c.num_classes, (batch, c.semantic_size_px, c.semantic_size_px), generator=g)
        out = [sem.to(torch.uint8)]
        if c.plan_encoder == "raster":
            out.append(torch.randint(0, 3, (batch, c.plan_size_px, c.plan_size_px), generator=g).to(torch.uint8))
        elif c.plan_encoder == "route_points":
            rp = torch.randn(batch, c.route_points_rows, 6, generator=g) * 10.0
            rp[..., 2:] = (rp[..., 2:] > 0).float()
            out.append(rp)
        return tuple(out)


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (the key of an export: which checkpoint it was made from)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def export_onnx_bytes(
    model: TridentNet, metadata: dict | None = None, check: bool = True, exporter: str = "torchscript"
) -> bytes:
    """The serialised ONNX model of ``model`` (see the module docstring), checked against PyTorch.

    Args:
        model: a TridentNet (moved to the CPU and eval mode for the export).
        metadata: JSON-serialisable facts stored in the graph's ``metadata_props["tridentnet"]``.
        check: run the export in onnxruntime on random inputs at two batch sizes and refuse it unless it agrees
            with PyTorch (waypoints and covariances within ``CHECK_ATOL_XY_M``, probabilities ``CHECK_ATOL_PROB``).
        exporter: "torchscript" (``torch.onnx.export(dynamo=False)``: deprecated in torch 2.13 but ~15× faster
            here, 2 s against 30 s on the loaded 2-core machine) or "dynamo" (``torch.export``-based, the default
            of torch 2.13). Both give graphs that pass the same check.

    Raises:
        TridentnetError: the exporter failed or the export disagrees with PyTorch.
    """
    import onnx

    if exporter not in EXPORTERS:
        raise TridentnetError(f"exporter: expected one of {', '.join(EXPORTERS)}, got {exporter!r}")
    model = model.cpu().eval()
    core = ExportableTridentNet(model).eval()
    names = core.input_names()
    args = core.example_inputs(batch=2)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            logging.getLogger("torch.onnx").setLevel(logging.ERROR)  # e.g. "torchvision is not installed"
            if exporter == "dynamo":
                batch = torch.export.Dim("batch", min=1, max=4096)
                program = torch.onnx.export(
                    core,
                    args,
                    input_names=names,
                    output_names=list(OUTPUT_NAMES),
                    dynamic_shapes=tuple({0: batch} for _ in names),
                    opset_version=OPSET,
                    dynamo=True,
                    external_data=False,
                    verbose=False,
                )
                program.optimize()
                proto = program.model_proto
            else:
                buf = io.BytesIO()
                torch.onnx.export(
                    core,
                    args,
                    buf,
                    input_names=names,
                    output_names=list(OUTPUT_NAMES),
                    dynamic_axes={n: {0: "batch"} for n in [*names, *OUTPUT_NAMES]},
                    opset_version=OPSET,
                    dynamo=False,
                )
                proto = onnx.load_from_string(buf.getvalue())
    except Exception as exc:  # noqa: BLE001 - the exporter raises many types; the user gets one line
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TridentnetError(f"ONNX export failed ({exporter}): {first}") from exc
    meta = {
        "tridentnet_version": __version__,
        "opset": OPSET,
        "exporter": exporter,
        "inputs": names,
        "outputs": list(OUTPUT_NAMES),
    }
    meta.update(metadata or {})
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(meta, sort_keys=True)
    onnx.checker.check_model(proto)
    data = proto.SerializeToString()
    if check:
        check_against_torch(data, core)
    return data


def check_against_torch(onnx_bytes: bytes, core: ExportableTridentNet) -> None:
    """Run the export in onnxruntime at batch 1 and 3 and compare with PyTorch; raise when they disagree."""
    from tridentnet.deploy.onnx_runtime import make_session

    session = make_session(onnx_bytes, threads=1, warmup=False)
    for b, seed in ((1, 1), (3, 2)):
        args = core.example_inputs(batch=b, seed=seed)
        with torch.no_grad():
            ref = [t.numpy() for t in core(*args)]
        got = session.run(list(OUTPUT_NAMES), {n: a.numpy() for n, a in zip(core.input_names(), args, strict=True)})
        for name, r, g, tol in zip(
            OUTPUT_NAMES, ref, got, (CHECK_ATOL_XY_M, CHECK_ATOL_XY_M, CHECK_ATOL_PROB), strict=True
        ):
            if r.shape != g.shape or not np.allclose(r, g, rtol=0.0, atol=tol):
                err = float(np.max(np.abs(r - g))) if r.shape == g.shape else float("inf")
                raise TridentnetError(
                    f"ONNX export disagrees with PyTorch on {name} at batch {b} (max |diff| {err:.3g} > {tol:g})"
                )


def read_export_metadata(onnx_path: str | Path) -> dict | None:
    """The ``tridentnet`` metadata of an exported file (None when the file is not ours or unreadable)."""
    import onnx

    try:
        proto = onnx.load(str(onnx_path), load_external_data=False)
    except Exception:  # noqa: BLE001 - a corrupt or foreign file is simply not a reusable export
        return None
    for entry in proto.metadata_props:
        if entry.key == METADATA_KEY:
            try:
                return json.loads(entry.value)
            except json.JSONDecodeError:
                return None
    return None


def export_checkpoint(
    checkpoint: str | Path, out_path: str | Path, check: bool = True, exporter: str = "torchscript"
) -> Path:
    """Export a checkpoint (or a run folder's best.pt) to ``out_path``, atomically.

    The metadata records the checkpoint's SHA-256, its model arguments and input spec.
    """
    from tridentnet.config import to_dict
    from tridentnet.model.checkpoint import checkpoint_path, load_model

    ckpt = checkpoint_path(checkpoint)
    loaded = load_model(ckpt)
    model = loaded.model
    facts = {
        "checkpoint_sha256": file_sha256(ckpt),
        "checkpoint": ckpt.name,
        "model_config": to_dict(model.cfg),
        "input_spec": loaded.input_spec.to_dict(),
    }
    data = export_onnx_bytes(model, facts, check=check, exporter=exporter)
    out = Path(out_path)
    atomic_write_bytes(out, data)
    return out


def cached_export_path(checkpoint_file: Path, sha256: str) -> Path:
    """Where the export of a checkpoint lives: beside it, named by the checkpoint's stem and hash."""
    return checkpoint_file.with_name(f"{checkpoint_file.stem}-{sha256[:16]}.onnx")


def ensure_export(checkpoint: str | Path) -> Path:
    """An up-to-date export of a checkpoint: reuse ``<stem>-<hash>.onnx`` beside it, else export it now.

    The file is keyed by the checkpoint's SHA-256 (in its name and its metadata), so a retrained ``best.pt``
    gets a fresh export; stale exports of the same checkpoint name that this function wrote are removed.
    """
    from tridentnet.model.checkpoint import checkpoint_path

    ckpt = checkpoint_path(checkpoint)
    sha = file_sha256(ckpt)
    path = cached_export_path(ckpt, sha)
    if path.is_file():
        meta = read_export_metadata(path)
        if meta is not None and meta.get("checkpoint_sha256") == sha:
            return path
    export_checkpoint(ckpt, path)
    for stale in ckpt.parent.glob(f"{ckpt.stem}-*.onnx"):
        if stale != path and len(stale.stem) == len(path.stem):
            meta = read_export_metadata(stale)
            if meta is not None and meta.get("checkpoint") == ckpt.name and meta.get("checkpoint_sha256") != sha:
                stale.unlink(missing_ok=True)
    return path
