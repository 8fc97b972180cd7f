"""Run an exported TridentNet in onnxruntime (CPU): a fixed-size session, numpy in, numpy out.

The session is set up for steady latency on a vehicle computer: a fixed number of intra-op threads, one
inter-op thread, sequential execution, all graph optimisations, and a warm-up run at load.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tridentnet.batch import BEST_COV_M2, BEST_MODE, BEST_XY_M, MODE_PROBS, MODES_COV_M2, MODES_XY_M
from tridentnet.errors import InputFileError, TridentnetError


def make_session(model: str | Path | bytes, threads: int = 2, warmup: bool = True):
    """An onnxruntime ``InferenceSession`` on the CPU.

    Args:
        model: an .onnx path or its bytes.
        threads: ``intra_op_num_threads`` (fixed; 0 lets onnxruntime pick one per core).
        warmup: run once on zero inputs (batch 1) so that the first real frame is not the slow one.
    """
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    src = model if isinstance(model, bytes) else str(model)
    try:
        session = ort.InferenceSession(src, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        where = "<bytes>" if isinstance(model, bytes) else model
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputFileError(where, f"not a loadable ONNX model ({first})") from None
    if warmup:
        feeds = {}
        for inp in session.get_inputs():
            shape = [1 if not isinstance(d, int) else d for d in inp.shape]
            dtype = np.uint8 if inp.type == "tensor(uint8)" else np.float32
            feeds[inp.name] = np.zeros(shape, dtype=dtype)
        session.run(None, feeds)
    return session


class OnnxTridentNet:
    """An exported TridentNet behind the same numpy contract as ``TridentNet.predict``.

    Args:
        onnx_path: the exported file (:func:`tridentnet.deploy.onnx_export.ensure_export`).
        cfg: the model's :class:`~tridentnet.model.config.ModelConfig` (sizes of the inputs).
        threads: onnxruntime intra-op threads.
    """

    def __init__(self, onnx_path: str | Path, cfg, threads: int = 2) -> None:
        self.path = Path(onnx_path)
        self.cfg = cfg
        self.session = make_session(self.path, threads=threads)
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]
        expected = ["semantic"] + (
            ["plan"] if cfg.plan_encoder == "raster" else ["route_points"] if cfg.plan_encoder == "route_points" else []
        )
        if self.input_names != expected:
            raise InputFileError(self.path, f"graph inputs {self.input_names} do not match the model's {expected}")

    def run(
        self, semantic: np.ndarray, plan: np.ndarray | None = None, route_points: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The mixture for a batch.

        Args:
            semantic: (B, S, S) uint8 class ids.
            plan: (B, P, P) uint8 codes (raster plan encoder).
            route_points: (B, R, 6) float32 (route-points encoder).

        Returns:
            "modes_xy_m" (B, K, H, 2) ego metres, "modes_cov_m2" (B, K, H, 2, 2) m², "mode_probs" (B, K) float32
            (the keys of :mod:`tridentnet.batch`).
        """
        feeds = {"semantic": np.ascontiguousarray(semantic, dtype=np.uint8)}
        if "plan" in self.input_names:
            if plan is None:
                raise TridentnetError("plan: required by this model (raster plan encoder)")
            feeds["plan"] = np.ascontiguousarray(plan, dtype=np.uint8)
        elif "route_points" in self.input_names:
            if route_points is None:
                raise TridentnetError("route_points: required by this model (route-points encoder)")
            feeds["route_points"] = np.ascontiguousarray(route_points, dtype=np.float32)
        outs = self.session.run(self.output_names, feeds)
        return dict(zip(self.output_names, outs, strict=True))

    def predict(self, batch: dict) -> dict:
        """``TridentNet.predict``'s contract on torch tensors (for :func:`tridentnet.evaluation.evaluate_model`).

        The prior's most likely mode is ``argmax`` of the probabilities; the posterior is not in the graph.
        """
        import torch

        def np_(key):
            v = batch.get(key)
            return None if v is None else v.detach().cpu().numpy()

        out = self.run(np_("semantic"), np_("plan"), np_("route_points"))
        best = np.argmax(out[MODE_PROBS], axis=-1)
        idx = np.arange(len(best))
        res = {
            BEST_XY_M: out[MODES_XY_M][idx, best],
            BEST_COV_M2: out[MODES_COV_M2][idx, best],
            MODES_XY_M: out[MODES_XY_M],
            MODES_COV_M2: out[MODES_COV_M2],
            MODE_PROBS: out[MODE_PROBS],
            BEST_MODE: best.astype(np.int64),
        }
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in res.items()}

    def eval(self) -> OnnxTridentNet:
        """No-op (the graph is inference-only); lets evaluation code treat it like a torch model."""
        return self
