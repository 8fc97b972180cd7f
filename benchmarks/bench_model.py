"""TridentNet speed: training throughput (batch 32) and peak RSS, inference latency at batch 1 (all K modes),
parameters and FLOPs per sample, for the default and the reference configs; and how far from the compute bound.

The image downsampling (class fractions from the uint8 ids) runs inside the model and is included in every
figure; it is also timed alone. Batch-1 inference is split into its stages (class fractions, encoders, the decoder
loop, the mixture's outputs) and also timed in onnxruntime on the same weights. Each figure has its baseline
measured in the same run, interleaved with it: the code before the speed work (the old class fractions, the
training decoder in ``predict``, the old exported graph), so that a loaded machine slows both alike. Figures are
per-call medians and the best call; the machine's load average is recorded before and after.
``python benchmarks/bench_model.py`` → benchmarks/results/model.json.
"""

from __future__ import annotations

import os
import resource
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from _common import summary_ms, time_calls, write_result
from tridentnet.model.cvae import TridentNet, covariance_from
from tridentnet.model.loss import tridentnet_loss
from tridentnet.train.config import resolve_config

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


def forward_flops(model: TridentNet, batch: dict[str, torch.Tensor]) -> int:
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        model(batch)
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


def bench(name: str, train_steps: int, infer_calls: int) -> dict:
    cfg = resolve_config(name)
    torch.manual_seed(0)
    model = TridentNet(cfg.model).to(memory_format=torch.channels_last)
    H = cfg.model.horizon
    n_params = sum(p.numel() for p in model.parameters())
    batch = make_batch(BATCH, H)
    fwd_flops = forward_flops(model, batch) / BATCH
    train_flops = 3 * fwd_flops  # backward ≈ 2 × forward
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, foreach=True)  # as the training loop
    opt_base = torch.optim.AdamW(model.parameters(), lr=1e-3)  # the per-parameter loop: the baseline

    def step(optimizer=opt):
        out = model(batch)
        loss, _ = tridentnet_loss(out, batch["waypoints"], cfg.loss, cfg.loss.kl_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    def with_baseline_fractions(fn):  # the step as before: the old fractions (bit-identical), per-parameter AdamW
        def run() -> None:
            mods = [m for m in (model.semantic_fractions, model.plan_fractions) if m is not None and m.packed]
            for m in mods:
                m.forward = lambda ids, m=m: baseline_fractions(m, ids)
            try:
                fn()
            finally:
                for m in mods:
                    del m.forward

        return run

    model.train()
    rounds: dict[str, list[np.ndarray]] = {"new": [], "baseline": []}
    for _ in range(2):  # interleaved, so that both see the same load
        rounds["new"].append(time_calls(step, train_steps, warmup=2))
        rounds["baseline"].append(time_calls(with_baseline_fractions(lambda: step(opt_base)), train_steps, warmup=2))
    step_ms = np.concatenate(rounds["new"])
    base_ms = np.concatenate(rounds["baseline"])
    sps = BATCH / (np.median(step_ms) / 1e3)
    best_sps = BATCH / (step_ms.min() / 1e3)
    bound_sps = MACHINE_GFLOPS * 1e9 / train_flops
    model.eval()
    one = {k: v[:1] for k, v in batch.items() if k != "waypoints"}
    infer_flops = forward_flops(model, one)  # the model's forward without waypoints: encoders, prior, all K modes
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
    infer, onnx = lat["torch"], lat.get("onnxruntime", {})
    fig = {
        "parameters": n_params,
        "forward_mflop_per_sample": round(fwd_flops / 1e6, 1),
        "train_mflop_per_sample": round(train_flops / 1e6, 1),
        "train_samples_per_s": round(float(sps), 1),
        "train_step_ms": summary_ms(step_ms) | {"best_ms": float(step_ms.min())},
        "train_step_ms_baseline_same_run": summary_ms(base_ms) | {"best_ms": float(base_ms.min())},
        "train_compute_bound_samples_per_s": round(bound_sps, 1),
        "train_fraction_of_bound": round(float(sps / bound_sps), 3),
        "train_fraction_of_bound_best_step": round(float(best_sps / bound_sps), 3),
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
        "num_modes": cfg.model.num_modes,
        "inputs": {
            "semantic_px": cfg.model.semantic_input_px,
            "plan_px": cfg.model.plan_input_px,
            "plan_encoder": cfg.model.plan_encoder,
        },
    }
    print(
        f"[{name}] {n_params / 1e6:.2f} M params, {train_flops / 1e6:.0f} MFLOP/train sample: "
        f"{sps:.0f} samples/s (compute bound {bound_sps:.0f}/s at {MACHINE_GFLOPS:.0f} GFLOP/s, "
        f"{100 * sps / bound_sps:.0f}% of it); inference batch 1 median {infer['median_ms']:.2f} ms "
        f"p99 {infer['p99_ms']:.2f} ms best {infer['best_ms']:.2f} ms (bound {bound_ms:.2f} ms, "
        f"{infer['median_ms'] / bound_ms:.1f}x); onnxruntime median {onnx.get('median_ms', float('nan')):.2f} ms "
        f"best {onnx.get('best_ms', float('nan')):.2f} ms ({onnx.get('median_ms', float('nan')) / bound_ms:.1f}x); "
        f"baselines { ({k: round(v['median_ms'], 2) for k, v in lat.items() if isinstance(v, dict)}) }; split {split}"
    )
    return fig


def main() -> None:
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
