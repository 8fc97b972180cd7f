"""TridentNet speed: training throughput (batch 32) and peak RSS, inference latency at batch 1 (all K modes),
parameters and FLOPs per sample, for the default and the reference configs; and how far from the compute bound.

The image downsampling (class fractions from the uint8 ids) runs inside the model and is included in every
figure; it is also timed alone. Each figure has its baseline measured in the same run, interleaved with it, so
that a loaded machine slows both alike. Training: each variant runs in a fresh child process (the host-memory
setting is per process), alternating — the training step as the loop runs it now (the training decoder as one
autograd node, fused AdamW, freed host memory kept for the next step) against the step as it was before that
change (``decode``'s GRUCell loop, foreach AdamW, glibc's default malloc) — and each part of the step is also timed
alone. Batch-1 inference is split into its stages (class fractions, encoders, the decoder loop, the mixture's
outputs) and also timed in onnxruntime on the same weights, beside the code before the inference speed work (the
old class fractions, the training decoder in ``predict``, the old exported graph). Figures are per-call medians
and the best call; the machine's load average is recorded before and after.
``python benchmarks/bench_model.py`` → benchmarks/results/model.json.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from _common import summary_ms, time_calls, write_result
from tridentnet.model.cvae import TridentNet, covariance_from
from tridentnet.model.loss import tridentnet_loss
from tridentnet.train.config import resolve_config
from tridentnet.train.host_memory import retain_freed_host_memory
from tridentnet.train.loop import autocast_for, cpu_has_bfloat16, make_optimizer

#: Sustained fp32 GEMM/conv rate of this 2-core machine, as measured by the lead (GFLOP/s).
MACHINE_GFLOPS = 200.0
BATCH = 32


def make_batch(B: int, H: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "semantic": torch.randint(0, 6, (B, 400, 400), generator=g, dtype=torch.uint8),
        "plan": torch.randint(0, 3, (B, 200, 200), generator=g, dtype=torch.uint8),
        "route_points": torch.randn(B, 50, 6, generator=g),
        "waypoints": torch.cumsum(torch.rand(B, H, 2, generator=g) * 3, 1),
    }


def predict_flops_of(model: TridentNet, batch: dict[str, torch.Tensor]) -> int:
    counter = FlopCounterMode(display=False)
    with counter:
        model.predict(batch)
    return int(counter.get_total_flops())


def forward_flops(model: TridentNet, batch: dict[str, torch.Tensor], decoder: str = "decode_training") -> int:
    """FLOPs of the model's forward as it runs (``decoder="decode_training"``) or with the plain GRUCell loop that
    defines the function (``"decode"``: the input projection of the constant [z, h_m] recomputed every step)."""
    if decoder != "decode_training":
        model.decode_training = getattr(model, decoder)
    counter = FlopCounterMode(display=False)
    try:
        with counter, torch.no_grad():
            model(batch)
    finally:
        model.__dict__.pop("decode_training", None)
    return int(counter.get_total_flops())


def baseline_fractions(module, ids: torch.Tensor) -> torch.Tensor:
    """The class fractions as computed before this commit's change (int64 pair indices, one (2, 4) reduction,
    unpack then a channels_last copy): the in-run baseline. Bit-identical to ``module(ids)``."""
    B, S, _ = ids.shape
    f = module.factor
    n = S // f
    pairs = ids.contiguous().view(torch.int16).long() & 0xFFFF
    packed = module.pair_lut[pairs].view(B, n, f, n, f // 2).sum((2, 4), dtype=torch.int32)
    counts = (packed.unsqueeze(1) >> module.shifts) & ((1 << module.bits) - 1)
    return counts.float().mul_(1.0 / (f * f)).contiguous(memory_format=torch.channels_last)


def baseline_predict(model: TridentNet, one: dict[str, torch.Tensor]) -> None:
    """``predict`` as it was before: the old fractions and the training decoder (``decode``)."""
    with torch.inference_mode():
        frac = baseline_fractions if model.semantic_fractions.packed else (lambda m, x: m(x))
        feats = [model.semantic_encoder(frac(model.semantic_fractions, one["semantic"]))]
        if model.plan_fractions is not None:
            pf = model.plan_fractions
            feats.append(model.plan_encoder(baseline_fractions(pf, one["plan"]) if pf.packed else pf(one["plan"])))
        elif model.plan_encoder is not None:
            feats.append(model.plan_encoder(one["route_points"].float()))
        map_code = model.fusion(torch.cat(feats, dim=-1))
        mu, sigma, rho = model.decode(map_code)
        probs = torch.softmax(model.prior_logits(map_code), dim=-1)
        cov = covariance_from(sigma, rho)
        best = probs.argmax(dim=-1)
        idx = torch.arange(len(best))
        mu[idx, best], cov[idx, best]


def inference_split(model: TridentNet, one: dict[str, torch.Tensor], calls: int) -> dict[str, float]:
    """Median milliseconds of each stage of a batch-1 prediction, each timed alone (their sum is close to, not
    exactly, the whole): class fractions of the two images, the two encoders and the fusion, the decoder (all
    H steps over all K modes at once: a batch of K rows; the inference decoder and, as the baseline, the
    training one), and the mixture's outputs."""
    with torch.inference_mode():
        sem_frac = model.semantic_fractions(one["semantic"])
        plan_in = model.plan_fractions(one["plan"]) if model.plan_fractions is not None else one.get("route_points")
        map_code = model.encode_map(one)
        mu, sigma, rho = model.decode_inference(map_code)

        def fractions() -> None:
            model.semantic_fractions(one["semantic"])
            if model.plan_fractions is not None:
                model.plan_fractions(one["plan"])

        def encoders() -> None:
            feats = [model.semantic_encoder(sem_frac)]
            if model.plan_encoder is not None:
                feats.append(model.plan_encoder(plan_in.float()))
            model.fusion(torch.cat(feats, dim=-1))

        def outputs() -> None:
            torch.softmax(model.prior_logits(map_code), dim=-1).argmax(dim=-1)
            covariance_from(sigma, rho)

        out = {
            "class_fractions": time_calls(fractions, calls, warmup=3),
            "encoders_and_fusion": time_calls(encoders, calls, warmup=3),
            "decoder_all_steps": time_calls(lambda: model.decode_inference(map_code), calls, warmup=3),
            "decoder_all_steps_baseline_training_decoder": time_calls(lambda: model.decode(map_code), calls, warmup=3),
            "mixture_outputs": time_calls(outputs, calls, warmup=3),
        }
    return {k: round(float(np.median(v)), 4) for k, v in out.items()} | {"horizon": model.cfg.horizon}


class BaselineExport(torch.nn.Module):
    """The exported graph as it was before: ``AveragePool`` of the one-hot images and the training decoder."""

    def __init__(self, model: TridentNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, semantic: torch.Tensor, plan: torch.Tensor):
        m = self.model

        def frac(module, ids):
            onehot = (ids.unsqueeze(1) == module.classes.to(ids.dtype)).to(torch.float32)
            return torch.nn.functional.avg_pool2d(onehot, module.factor) if module.factor > 1 else onehot

        feats = [m.semantic_encoder(frac(m.semantic_fractions, semantic)), m.plan_encoder(frac(m.plan_fractions, plan))]
        map_code = m.fusion(torch.cat(feats, dim=-1))
        mu, sigma, rho = m.decode(map_code)
        return mu, covariance_from(sigma, rho), torch.softmax(m.prior_logits(map_code), dim=-1)


def onnx_sessions(model: TridentNet) -> dict:
    """onnxruntime sessions (2 intra-op threads, the project's settings) of the export and of the baseline graph."""
    import io
    import warnings

    from tridentnet.deploy.onnx_export import export_onnx_bytes
    from tridentnet.deploy.onnx_runtime import make_session

    sessions = {"onnxruntime": make_session(export_onnx_bytes(model.float(), check=False), threads=2)}
    if model.plan_fractions is not None:
        buf = io.BytesIO()
        args = (torch.zeros(1, 400, 400, dtype=torch.uint8), torch.zeros(1, 200, 200, dtype=torch.uint8))
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            torch.onnx.export(BaselineExport(model).eval(), args, buf, input_names=["semantic", "plan"], dynamo=False)
        sessions["onnxruntime_baseline"] = make_session(buf.getvalue(), threads=2)
    return sessions


def latency_rounds(model: TridentNet, one: dict[str, torch.Tensor], calls: int, rounds: int) -> dict:
    """Batch-1 latency of torch ``predict`` and of onnxruntime, each beside its in-run baseline (the code before
    this change), interleaved in ``rounds`` rounds of ``calls`` calls: per-round medians, the median of all calls
    and the best call."""
    try:
        sessions = onnx_sessions(model)
    except ImportError as exc:  # the deploy extra is not installed
        sessions, skipped = {}, str(exc)
    else:
        skipped = None
    feeds = {"semantic": one["semantic"].numpy()}
    if model.plan_fractions is not None:
        feeds["plan"] = one["plan"].numpy()
    elif model.plan_encoder is not None:
        feeds["route_points"] = one["route_points"].numpy()
    fns = {"torch": lambda: model.predict(one), "torch_baseline": lambda: baseline_predict(model, one)}
    fns |= {name: (lambda s=s: s.run(None, feeds)) for name, s in sessions.items()}
    samples: dict[str, list[np.ndarray]] = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            samples[name].append(time_calls(fn, calls, warmup=5))
    out: dict = {}
    for name, per_round in samples.items():
        every = np.concatenate(per_round)
        out[name] = summary_ms(every) | {
            "best_ms": float(every.min()),
            "round_medians_ms": [round(float(np.median(r)), 4) for r in per_round],
        }
    if skipped:
        out["onnxruntime_skipped"] = skipped
    return out


def compiled_latency(model: TridentNet, one: dict[str, torch.Tensor], calls: int, rounds: int) -> dict:
    """Batch-1 ``predict`` compiled by ``torch.compile`` (inductor: generated C++ kernels, needs a C++ compiler at
    run time), interleaved with eager ``predict`` in ``rounds`` rounds: compile seconds, the largest difference of
    the outputs from eager, per-call medians and best calls. Not used by the package: a measurement of what the
    supported compiler gives on this machine."""
    fn = torch.compile(TridentNet.predict.__wrapped__)  # predict without its inference_mode wrapper

    def compiled():
        with torch.inference_mode():
            return fn(model, one)

    t0 = time.perf_counter()
    got = compiled()
    compile_s = time.perf_counter() - t0
    want = model.predict(one)
    diff = max(float((got[k].float() - want[k].float()).abs().max()) for k in want)
    samples: dict[str, list[np.ndarray]] = {"torch_eager": [], "torch_compile": []}
    for _ in range(rounds):
        samples["torch_eager"].append(time_calls(lambda: model.predict(one), calls, warmup=5))
        samples["torch_compile"].append(time_calls(compiled, calls, warmup=5))
    out: dict = {"compile_s": round(compile_s, 1), "max_abs_diff_from_eager": diff}
    for name, per_round in samples.items():
        every = np.concatenate(per_round)
        out[name] = summary_ms(every) | {"best_ms": float(every.min())}
    return out


def train_child(name: str, variant: str, steps: int, threads: int = 2) -> dict:
    """Training steps of one variant, in this process (a fresh child of :func:`train_rounds`), on ``threads``.

    Variants: "new", the float32 step as ``tridentnet train --set train.amp=false`` runs it (host memory kept,
    ``make_optimizer``'s fused AdamW, ``forward`` with ``decode_training``); "amp", the same step with
    ``train.amp`` as ``tridentnet train`` runs it by default (the image encoders in bfloat16 on a CPU that computes
    it natively; float32 elsewhere, and then the same step as "new"); "baseline", the step before the second pass
    (glibc's default malloc, foreach AdamW, ``forward`` with ``decode``'s GRUCell loop); "split", each part of the
    "new" step timed alone.

    Returns:
        "step_ms" (each timed step, wall clock), "step_cpu_ms" (the process's CPU time per step: on one thread the
        work itself, barely touched by other jobs' load), "minor_faults_per_step", "peak_rss_mb"; for "split" the
        per-part medians (ms).
    """
    if variant in ("new", "amp", "split"):
        retain_freed_host_memory()
    torch.set_num_threads(threads)
    cfg = resolve_config(name)
    torch.manual_seed(0)
    model = TridentNet(cfg.model).to(memory_format=torch.channels_last)
    batch = make_batch(BATCH, cfg.model.horizon)
    if variant == "baseline":
        model.decode_training = model.decode
        opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay, foreach=True)
    else:
        opt = make_optimizer(model, cfg.train)

    autocast = autocast_for(torch.device("cpu"), variant == "amp")

    def step() -> None:
        with autocast:
            out = model(batch)
        loss, _ = tridentnet_loss(out, batch["waypoints"], cfg.loss, cfg.loss.kl_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    if variant == "split":
        return train_split(model, batch, cfg, step, steps)
    for _ in range(2):  # warm-up
        step()
    faults0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    step_ms, cpu_ms = [], []
    for _ in range(steps):
        t0, c0 = time.perf_counter(), time.process_time()
        step()
        step_ms.append((time.perf_counter() - t0) * 1e3)
        cpu_ms.append((time.process_time() - c0) * 1e3)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0
    return {
        "step_ms": step_ms,
        "step_cpu_ms": cpu_ms,
        "minor_faults_per_step": round(faults / steps),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


def train_split(model: TridentNet, batch: dict[str, torch.Tensor], cfg, step, calls: int) -> dict:
    """Median ms of each part of a training step at batch 32, forward and backward, each timed alone (their sum is
    close to, not exactly, the step): the class fractions (no backward: the inputs are ids), each image encoder
    (its convs, FC and LeakyReLUs), the fusion, prior and posterior (with its BiLSTM), the decoder (the training
    one and, as the baseline, ``decode``), the loss, the optimizer step (fused and foreach), the whole step."""
    sem_in = model.semantic_fractions(batch["semantic"])
    plan_in = model.plan_fractions(batch["plan"]) if model.plan_fractions is not None else None
    map_code = model.encode_map(batch).detach().requires_grad_()
    out = model(batch)
    out = {k: v.detach().requires_grad_() for k, v in out.items()}
    grads = torch.Generator().manual_seed(1)

    def f_and_b(fn):
        """``fn``'s forward then its backward with fixed random gradients of its outputs (a tensor or a tuple)."""

        def outputs() -> tuple:
            r = fn()
            return r if isinstance(r, tuple) else (r,)

        g = [torch.randn(o.shape, generator=grads) for o in outputs()]
        return lambda: torch.autograd.backward(outputs(), g)

    def fractions() -> None:
        with torch.no_grad():
            model.semantic_fractions(batch["semantic"])
            if model.plan_fractions is not None:
                model.plan_fractions(batch["plan"])

    def heads():
        return model.prior_logits(map_code), model.posterior_logits(map_code, batch["waypoints"])

    def loss() -> None:
        tridentnet_loss(out, batch["waypoints"], cfg.loss, cfg.loss.kl_weight)[0].backward()

    parts = {
        "class_fractions": fractions,
        "semantic_encoder": f_and_b(lambda: model.semantic_encoder(sem_in)),
        "decoder_training": f_and_b(lambda: model.decode_training(map_code)),
        "decoder_baseline_decode": f_and_b(lambda: model.decode(map_code)),
        "prior_and_posterior": f_and_b(heads),
        "loss": loss,
    }
    if plan_in is not None:
        parts["plan_encoder"] = f_and_b(lambda: model.plan_encoder(plan_in))
    step()  # the optimizer's state exists
    fused = make_optimizer(model, cfg.train)
    foreach = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr, foreach=True)
    step()
    foreach.load_state_dict(fused.state_dict())
    parts |= {"optimizer_fused": fused.step, "optimizer_foreach_baseline": foreach.step, "whole_step": step}
    return {k: round(float(np.median(time_calls(fn, calls, warmup=2))), 2) for k, fn in parts.items()}


def train_rounds(name: str, steps: int, rounds: int) -> dict:
    """The "new", "amp" and "baseline" training steps of :func:`train_child`, each in a fresh child process,
    alternating ``rounds`` times (so that all see the same load) on 2 threads, "new" and "baseline" again on 1 thread
    (its CPU times), then the "split" once."""

    def child(variant: str, threads: int = 2) -> dict:
        cmd = [sys.executable, __file__, "--train-child", name, variant, str(steps), str(threads)]
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        return json.loads(done.stdout.strip().splitlines()[-1])

    runs: dict = {"new": [], "amp": [], "baseline": [], "new_1_thread": [], "baseline_1_thread": []}
    for _ in range(rounds):
        for variant in ("new", "amp", "baseline"):
            runs[variant].append(child(variant))
    for _ in range(rounds):
        for variant in ("new", "baseline"):
            runs[f"{variant}_1_thread"].append(child(variant, threads=1))
    runs["split"] = child("split")
    return runs


def bench(name: str, train_steps: int, infer_calls: int) -> dict:
    cfg = resolve_config(name)
    torch.manual_seed(0)
    model = TridentNet(cfg.model).to(memory_format=torch.channels_last)
    H = cfg.model.horizon
    n_params = sum(p.numel() for p in model.parameters())
    batch = make_batch(BATCH, H)
    fwd_flops = forward_flops(model, batch) / BATCH  # what the training forward executes
    fwd_flops_decode = forward_flops(model, batch, decoder="decode") / BATCH  # the function with decode's loop
    train_flops = 3 * fwd_flops  # backward ≈ 2 × forward
    runs = train_rounds(name, train_steps, rounds=2)
    step_ms = np.concatenate([r["step_ms"] for r in runs["new"]])
    base_ms = np.concatenate([r["step_ms"] for r in runs["baseline"]])
    amp_ms = np.concatenate([r["step_ms"] for r in runs["amp"]])
    sps = BATCH / (np.median(step_ms) / 1e3)
    amp_sps = BATCH / (np.median(amp_ms) / 1e3)
    best_sps = BATCH / (step_ms.min() / 1e3)
    bound_sps = MACHINE_GFLOPS * 1e9 / train_flops
    bound_sps_decode = MACHINE_GFLOPS * 1e9 / (3 * fwd_flops_decode)
    model.eval()
    one = {k: v[:1] for k, v in batch.items() if k != "waypoints"}
    # the model's function without waypoints (encoders, prior, all K modes), its FLOPs counted with decode's loop as
    # before; what predict executes is counted apart below
    infer_flops = forward_flops(model, one, decoder="decode")
    bound_ms = infer_flops / (MACHINE_GFLOPS * 1e9) * 1e3
    predict_flops = predict_flops_of(model, one)  # what predict executes (the inference decoder hoists FLOPs)
    frac = model.semantic_fractions
    ds_ms = summary_ms(time_calls(lambda: frac(batch["semantic"]), 5, warmup=1))["median_ms"]
    if frac.packed:
        base_calls = time_calls(lambda: baseline_fractions(frac, batch["semantic"]), 5, warmup=1)
        ds_base_ms = summary_ms(base_calls)["median_ms"]
    else:
        ds_base_ms = ds_ms
    split = inference_split(model, one, infer_calls)
    lat = latency_rounds(model, one, infer_calls, rounds=3)
    compiled = compiled_latency(model, one, infer_calls, rounds=3) if name == "default" else None
    infer, onnx = lat["torch"], lat.get("onnxruntime", {})
    fig = {
        "parameters": n_params,
        "forward_mflop_per_sample": round(fwd_flops / 1e6, 1),
        "forward_mflop_per_sample_with_decode": round(fwd_flops_decode / 1e6, 1),
        "train_mflop_per_sample": round(train_flops / 1e6, 1),
        "train_samples_per_s": round(float(sps), 1),
        "train_samples_per_s_baseline_same_run": round(float(BATCH / (np.median(base_ms) / 1e3)), 1),
        "train_step_ms": summary_ms(step_ms) | {"best_ms": float(step_ms.min())},
        "train_step_ms_baseline_same_run": summary_ms(base_ms) | {"best_ms": float(base_ms.min())},
        "train_round_medians_ms": {
            k: [round(float(np.median(r["step_ms"])), 2) for r in v] for k, v in runs.items() if k != "split"
        },
        "train_step_cpu_ms_1_thread": {
            k: summary_ms(np.concatenate([r["step_cpu_ms"] for r in runs[f"{k}_1_thread"]]))
            for k in ("new", "baseline")
        },
        "train_amp_bfloat16_native": cpu_has_bfloat16(),
        "train_amp_samples_per_s": round(float(amp_sps), 1),
        "train_amp_step_ms": summary_ms(amp_ms) | {"best_ms": float(amp_ms.min())},
        "train_amp_x_float32_bound": round(float(amp_sps / bound_sps), 3),
        "train_compute_bound_samples_per_s": round(bound_sps, 1),
        "train_fraction_of_bound": round(float(sps / bound_sps), 3),
        "train_fraction_of_bound_best_step": round(float(best_sps / bound_sps), 3),
        "train_compute_bound_samples_per_s_at_decode_flops": round(bound_sps_decode, 1),
        "train_fraction_of_bound_at_decode_flops": round(float(sps / bound_sps_decode), 3),
        "train_fraction_of_bound_at_decode_flops_baseline": round(
            float(BATCH / (np.median(base_ms) / 1e3) / bound_sps_decode), 3
        ),
        "train_minor_page_faults_per_step": {
            k: [r["minor_faults_per_step"] for r in v] for k, v in runs.items() if k != "split"
        },
        "train_peak_rss_mb": {k: max(r["peak_rss_mb"] for r in v) for k, v in runs.items() if k != "split"},
        "train_split_ms_batch32": runs["split"],
        "semantic_downsample_ms_per_batch32": round(ds_ms, 2),
        "semantic_downsample_ms_per_batch32_baseline": round(ds_base_ms, 2),
        "inference_batch1": infer,
        "inference_mflop": round(infer_flops / 1e6, 1),
        "inference_compute_bound_ms": round(bound_ms, 3),
        "inference_x_over_bound": round(infer["median_ms"] / bound_ms, 2),
        "inference_split_median_ms": split,
        "inference_predict_mflop": round(predict_flops / 1e6, 1),
        "inference_predict_compute_bound_ms": round(predict_flops / (MACHINE_GFLOPS * 1e9) * 1e3, 3),
        "inference_best_x_over_bound": round(infer["best_ms"] / bound_ms, 2),
        "inference_onnxruntime_batch1": onnx,
        "inference_onnxruntime_x_over_bound": round(onnx["median_ms"] / bound_ms, 2) if "median_ms" in onnx else None,
        "inference_onnxruntime_best_x_over_bound": round(onnx["best_ms"] / bound_ms, 2) if onnx else None,
        "inference_baselines_same_run": {k: v for k, v in lat.items() if k not in ("torch", "onnxruntime")},
        "inference_torch_compile_batch1": compiled,
        "inference_torch_compile_x_over_bound": (
            round(compiled["torch_compile"]["median_ms"] / bound_ms, 2) if compiled else None
        ),
        "num_modes": cfg.model.num_modes,
        "inputs": {
            "semantic_px": cfg.model.semantic_input_px,
            "plan_px": cfg.model.plan_input_px,
            "plan_encoder": cfg.model.plan_encoder,
        },
    }
    print(
        f"[{name}] {n_params / 1e6:.2f} M params, {train_flops / 1e6:.0f} MFLOP/train sample: "
        f"{sps:.0f} samples/s, step {np.median(step_ms):.1f} ms (baseline {np.median(base_ms):.1f} ms; compute "
        f"bound {bound_sps:.0f}/s at {MACHINE_GFLOPS:.0f} GFLOP/s, {100 * sps / bound_sps:.0f}% of it; "
        f"{100 * sps / bound_sps_decode:.0f}% of {bound_sps_decode:.0f}/s at decode's FLOPs); train.amp "
        f"{amp_sps:.0f} samples/s ({amp_sps / bound_sps:.2f}x the float32 bound); "
        f"inference batch 1 median {infer['median_ms']:.2f} ms "
        f"p99 {infer['p99_ms']:.2f} ms best {infer['best_ms']:.2f} ms (bound {bound_ms:.2f} ms, "
        f"{infer['median_ms'] / bound_ms:.1f}x); onnxruntime median {onnx.get('median_ms', float('nan')):.2f} ms "
        f"best {onnx.get('best_ms', float('nan')):.2f} ms ({onnx.get('median_ms', float('nan')) / bound_ms:.1f}x); "
        f"baselines { ({k: round(v['median_ms'], 2) for k, v in lat.items() if isinstance(v, dict)}) }; split {split}"
    )
    return fig


def main() -> None:
    if len(sys.argv) == 6 and sys.argv[1] == "--train-child":
        print(json.dumps(train_child(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))))
        return
    torch.set_num_threads(2)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    figures = {"default": bench("default", train_steps=10, infer_calls=100)}
    figures["peak_rss_mb_after_default"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["reference"] = bench("reference", train_steps=3, infer_calls=30)
    figures["peak_rss_mb_after_reference"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["targets"] = {"train_samples_per_s": 150, "inference_median_ms": 8}
    figures["torch_threads"] = torch.get_num_threads()
    figures["wall_s"] = round(time.perf_counter() - t0, 1)
    figures["load_average_1_5_15"] = {"before": list(load_before), "after": list(os.getloadavg())}
    write_result("model", figures)


if __name__ == "__main__":
    main()
