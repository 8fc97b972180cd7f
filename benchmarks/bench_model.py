"""TridentNet speed: training throughput (batch 32) and peak RSS, inference latency at batch 1 (all K modes),
parameters and FLOPs per sample, for the default and the reference configs; and how far from the compute bound.

The image downsampling (class fractions from the uint8 ids) runs inside the model and is included in every
figure; it is also timed alone. Batch-1 inference is split into its stages (class fractions, encoders, the decoder
loop, the mixture's outputs) and also timed in onnxruntime on the same weights.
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
from tridentnet.model.cvae import TridentNet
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


def forward_flops(model: TridentNet, batch: dict[str, torch.Tensor]) -> int:
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        model(batch)
    return int(counter.get_total_flops())


def inference_split(model: TridentNet, one: dict[str, torch.Tensor], calls: int) -> dict[str, float]:
    """Median milliseconds of each stage of a batch-1 prediction, each timed alone (their sum is close to, not
    exactly, the whole): class fractions of the two images, the two encoders and the fusion, the decoder (one
    GRUCell step per waypoint over all K modes at once: a batch of K rows), and the mixture's outputs."""
    from tridentnet.model.cvae import covariance_from

    with torch.inference_mode():
        sem_frac = model.semantic_fractions(one["semantic"])
        plan_in = model.plan_fractions(one["plan"]) if model.plan_fractions is not None else one.get("route_points")
        map_code = model.encode_map(one)
        mu, sigma, rho = model.decode(map_code)

        def fractions() -> None:
            model.semantic_fractions(one["semantic"])
            if model.plan_fractions is not None:
                model.plan_fractions(one["plan"])

        def encoders() -> None:
            feats = [model.semantic_encoder(sem_frac)]
            if model.plan_encoder is not None:
                feats.append(model.plan_encoder(plan_in.float()))
            model.fusion(torch.cat(feats, dim=-1))

        def decoder_step() -> None:  # one step of the loop, for the per-step cost
            zc = torch.zeros(model.cfg.num_modes, model.decoder.input_size - 2)
            h = torch.zeros(model.cfg.num_modes, model.decoder.hidden_size)
            h = model.decoder(torch.cat([zc, torch.zeros(model.cfg.num_modes, 2)], dim=-1), h)
            model.decoder_out(h)

        def outputs() -> None:
            torch.softmax(model.prior_logits(map_code), dim=-1).argmax(dim=-1)
            covariance_from(sigma, rho)

        out = {
            "class_fractions": time_calls(fractions, calls, warmup=3),
            "encoders_and_fusion": time_calls(encoders, calls, warmup=3),
            "decoder_all_steps": time_calls(lambda: model.decode(map_code), calls, warmup=3),
            "decoder_one_step": time_calls(decoder_step, calls, warmup=3),
            "mixture_outputs": time_calls(outputs, calls, warmup=3),
        }
    return {k: round(float(np.median(v)), 4) for k, v in out.items()} | {"horizon": model.cfg.horizon}


def onnx_inference(model: TridentNet, one: dict[str, torch.Tensor], calls: int) -> dict:
    """Batch-1 latency of the same weights exported to ONNX and run by onnxruntime (2 threads), or why not."""
    try:
        from tridentnet.deploy.onnx_export import ExportableTridentNet, export_onnx_bytes
        from tridentnet.deploy.onnx_runtime import make_session
    except ImportError as exc:  # the deploy extra is not installed
        return {"skipped": str(exc)}
    session = make_session(export_onnx_bytes(model.float(), check=False), threads=2)
    names = ExportableTridentNet(model).input_names()
    feeds = {"semantic": one["semantic"].numpy()}
    if len(names) > 1:
        feeds[names[1]] = one[names[1]].numpy()
    return summary_ms(time_calls(lambda: session.run(None, feeds), calls, warmup=5))


def bench(name: str, train_steps: int, infer_calls: int) -> dict:
    cfg = resolve_config(name)
    torch.manual_seed(0)
    model = TridentNet(cfg.model).to(memory_format=torch.channels_last)
    H = cfg.model.horizon
    n_params = sum(p.numel() for p in model.parameters())
    batch = make_batch(BATCH, H)
    fwd_flops = forward_flops(model, batch) / BATCH
    train_flops = 3 * fwd_flops  # backward ≈ 2 × forward
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)

    def step():
        out = model(batch)
        loss, _ = tridentnet_loss(out, batch["waypoints"], cfg.loss, cfg.loss.kl_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    model.train()
    step_ms = time_calls(step, train_steps, warmup=2)
    sps = BATCH / (np.median(step_ms) / 1e3)
    bound_sps = MACHINE_GFLOPS * 1e9 / train_flops
    model.eval()
    one = {k: v[:1] for k, v in batch.items() if k != "waypoints"}
    infer = summary_ms(time_calls(lambda: model.predict(one), infer_calls, warmup=5))
    infer_flops = forward_flops(model, one)  # no waypoints: encoders, prior, decoder of all K modes
    bound_ms = infer_flops / (MACHINE_GFLOPS * 1e9) * 1e3
    frac = model.semantic_fractions
    ds_ms = summary_ms(time_calls(lambda: frac(batch["semantic"]), 5, warmup=1))["median_ms"]
    split = inference_split(model, one, infer_calls)
    onnx = onnx_inference(model, one, infer_calls)
    fig = {
        "parameters": n_params,
        "forward_mflop_per_sample": round(fwd_flops / 1e6, 1),
        "train_mflop_per_sample": round(train_flops / 1e6, 1),
        "train_samples_per_s": round(float(sps), 1),
        "train_step_ms": summary_ms(step_ms),
        "train_compute_bound_samples_per_s": round(bound_sps, 1),
        "train_fraction_of_bound": round(float(sps / bound_sps), 3),
        "semantic_downsample_ms_per_batch32": round(ds_ms, 2),
        "inference_batch1": infer,
        "inference_mflop": round(infer_flops / 1e6, 1),
        "inference_compute_bound_ms": round(bound_ms, 3),
        "inference_x_over_bound": round(infer["median_ms"] / bound_ms, 2),
        "inference_split_median_ms": split,
        "inference_onnxruntime_batch1": onnx,
        "inference_onnxruntime_x_over_bound": round(onnx["median_ms"] / bound_ms, 2) if "median_ms" in onnx else None,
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
        f"p99 {infer['p99_ms']:.2f} ms (bound {bound_ms:.2f} ms, {infer['median_ms'] / bound_ms:.1f}x); onnxruntime "
        f"{onnx.get('median_ms', float('nan')):.2f} ms; split {split}"
    )
    return fig


def main() -> None:
    torch.set_num_threads(2)
    t0 = time.perf_counter()
    figures = {"default": bench("default", train_steps=15, infer_calls=100)}
    figures["peak_rss_mb_after_default"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["reference"] = bench("reference", train_steps=4, infer_calls=30)
    figures["peak_rss_mb_after_reference"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["targets"] = {"train_samples_per_s": 150, "inference_median_ms": 8}
    figures["torch_threads"] = torch.get_num_threads()
    figures["wall_s"] = round(time.perf_counter() - t0, 1)
    figures["load_average_at_end"] = list(os.getloadavg())
    write_result("model", figures)


if __name__ == "__main__":
    main()
