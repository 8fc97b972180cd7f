"""ONNX export: the graph, its check, its cache keyed by the checkpoint hash, and parity with PyTorch on 1,000
dataset frames (waypoints, probabilities, most likely mode, evaluation metrics)."""

from __future__ import annotations

import shutil

import numpy as np
import onnx
import pytest
import torch

from tridentnet.cli import main
from tridentnet.data.store import DatasetReader
from tridentnet.deploy.onnx_export import (
    cached_export_path,
    class_fractions_plain,
    file_sha256,
    read_export_metadata,
)
from tridentnet.deploy.onnx_runtime import OnnxTridentNet, make_session
from tridentnet.evaluation import metrics as mt
from tridentnet.evaluation.config import EvalConfig
from tridentnet.evaluation.runner import evaluate_model
from tridentnet.inference import TrajectoryGenerator
from tridentnet.model.checkpoint import load_model
from tridentnet.model.encoders import ClassFractions

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("deploy_run")]


@pytest.mark.parametrize(("num_classes", "factor"), [(6, 4), (3, 2), (6, 1), (6, 3)])
def test_plain_class_fractions_equal_the_packed_lookup(num_classes, factor):
    g = torch.Generator().manual_seed(factor)
    ids = torch.randint(0, num_classes + 2, (3, 24, 24), generator=g).to(torch.uint8)  # ids ≥ C count as none
    ids[0, :factor, :factor] = 1  # one block all class 1
    module = ClassFractions(num_classes, factor, drop_background=True)
    plain = class_fractions_plain(module, ids)
    assert torch.equal(plain, module(ids))  # exactly k / factor² either way
    assert float(plain[0, 0, 0, 0]) == 1.0 and float(plain[0, 1:, 0, 0].sum()) == 0.0


def test_export_cli_writes_a_checked_graph_with_a_dynamic_batch(deploy_run, tmp_path):
    out = tmp_path / "model.onnx"
    assert main(["export", "onnx", "--run", str(deploy_run.run), "--out", str(out)]) == 0
    proto = onnx.load(str(out))
    assert [i.name for i in proto.graph.input] == ["semantic", "plan"]
    assert [o.name for o in proto.graph.output] == ["modes_xy_m", "modes_cov_m2", "mode_probs"]
    ops = {n.op_type for n in proto.graph.node}
    assert "BitShift" not in ops and {"Equal", "ReduceSum"} <= ops  # class fractions in plain ops
    meta = read_export_metadata(out)
    assert meta["checkpoint_sha256"] == file_sha256(deploy_run.run / "checkpoints" / "best.pt")
    assert meta["opset"] == 20 and meta["model_config"]["num_modes"] == 12
    session = make_session(out, threads=1)
    for b in (1, 5):
        feeds = {"semantic": np.zeros((b, 400, 400), np.uint8), "plan": np.ones((b, 200, 200), np.uint8)}
        xy, cov, probs = session.run(None, feeds)
        assert xy.shape == (b, 12, 10, 2) and cov.shape == (b, 12, 10, 2, 2) and probs.shape == (b, 12)
        np.testing.assert_allclose(probs.sum(-1), 1.0, atol=1e-6)


def test_export_cli_refuses_a_missing_run_in_one_line(tmp_path, capsys):
    assert main(["export", "onnx", "--run", str(tmp_path / "nope"), "--out", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "checkpoint not found" in err[0]
    assert not (tmp_path / "m.onnx").exists()


def test_onnx_backend_reuses_an_up_to_date_export_and_replaces_a_stale_one(deploy_run, tmp_path):
    ckpt_dir = tmp_path / "run" / "checkpoints"
    ckpt_dir.mkdir(parents=True)
    ckpt = ckpt_dir / "best.pt"
    shutil.copy(deploy_run.run / "checkpoints" / "best.pt", ckpt)
    first = cached_export_path(ckpt, file_sha256(ckpt))
    shutil.copy(deploy_run.onnx, first)  # the session's export of the same bytes
    stamp = first.stat().st_mtime_ns
    gen = TrajectoryGenerator.from_checkpoint(tmp_path / "run", backend="onnx")
    assert gen.onnx.path == first and first.stat().st_mtime_ns == stamp  # reused, not exported again

    # retrain (here: change one weight and save): the export is redone under the new hash, the stale one removed
    payload = torch.load(ckpt, weights_only=True)
    payload["model_state"]["prior.bias"][0] += 1.0  # one mode more likely (a uniform shift would cancel)
    torch.save(payload, ckpt)
    gen2 = TrajectoryGenerator.from_checkpoint(tmp_path / "run", backend="onnx")
    second = cached_export_path(ckpt, file_sha256(ckpt))
    assert gen2.onnx.path == second != first and second.is_file() and not first.exists()
    assert read_export_metadata(second)["checkpoint_sha256"] == file_sha256(ckpt)
    sem = np.zeros((1, 400, 400), np.uint8)
    plan = np.ones((1, 200, 200), np.uint8)
    p1, p2 = gen.mixture(sem, plan)["mode_probs"], gen2.mixture(sem, plan)["mode_probs"]
    torch_probs = TrajectoryGenerator(load_model(ckpt).model, load_model(ckpt).input_spec, device="cpu").mixture(
        sem, plan
    )["mode_probs"]
    np.testing.assert_allclose(p2, torch_probs, atol=1e-5)
    assert np.abs(p1 - p2).max() > 1e-3  # the old export was of the old weights


#: Two probabilities closer than this are a near-tie: the backends may order them differently.
NEAR_TIE = 2e-5


def test_onnx_matches_torch_on_1000_dataset_frames_and_in_evaluation(deploy_run):
    reader = DatasetReader(deploy_run.dataset)
    torch_gen = TrajectoryGenerator.from_checkpoint(deploy_run.run, device="cpu")
    onnx_gen = TrajectoryGenerator.from_checkpoint(deploy_run.run, backend="onnx")
    assert onnx_gen.onnx.path == deploy_run.onnx
    per_sample = {"torch": [], "onnx": []}
    n_done = flips = ties = 0
    max_xy = max_p = 0.0
    splits = (reader.split("train"), reader.split("test"))
    n_want = min(1000, sum(len(s) for s in splits))  # the first 1,000 frames (the small world has about as many)
    assert n_want >= 900
    for split in splits:
        for start in range(0, len(split), 125):
            idx = np.arange(start, min(start + 125, len(split), start + n_want - n_done))
            if len(idx) == 0:
                break
            b = split.get(idx)
            a, o = torch_gen.mixture(b["semantic"], b["plan"]), onnx_gen.mixture(b["semantic"], b["plan"])
            max_xy = max(max_xy, float(np.abs(a["modes_xy_m"] - o["modes_xy_m"]).max()))
            max_p = max(max_p, float(np.abs(a["mode_probs"] - o["mode_probs"]).max()))
            np.testing.assert_allclose(o["modes_cov_m2"], a["modes_cov_m2"], atol=1e-4)
            top2 = np.sort(a["mode_probs"], axis=1)[:, -2:]
            near = (top2[:, 1] - top2[:, 0]) < NEAR_TIE
            differ = a["mode_probs"].argmax(1) != o["mode_probs"].argmax(1)
            assert not np.any(differ & ~near), "most likely mode differs away from a near-tie"
            flips, ties, n_done = flips + int(differ.sum()), ties + int(near.sum()), n_done + len(idx)
            for name, out in (("torch", a), ("onnx", o)):
                best = out["modes_xy_m"][np.arange(len(idx)), out["mode_probs"].argmax(1)]
                per_sample[name].append(
                    mt.per_sample_metrics(
                        b["waypoints"], best, out["modes_xy_m"], out["modes_cov_m2"], out["mode_probs"]
                    )
                )
    assert n_done == n_want
    assert max_xy < 1e-4 and max_p < 1e-5, (max_xy, max_p)
    agg = {
        name: mt.aggregate(
            {k: None if parts[0][k] is None else np.concatenate([p[k] for p in parts]) for k in mt.METRIC_KEYS}
        )
        for name, parts in per_sample.items()
    }
    compared = [k for k in mt.METRIC_KEYS if agg["torch"][k] is not None]  # compliance needs the crops' geometry
    assert {"ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m", "nll"} <= set(compared)
    for k in compared:  # metres, except nll (nats)
        assert abs(agg["torch"][k] - agg["onnx"][k]) <= 1e-3, (k, agg["torch"][k], agg["onnx"][k])

    # the evaluation pipeline runs the exported graph through the same adapter contract
    model = load_model(deploy_run.run).model
    runtime = OnnxTridentNet(deploy_run.onnx, model.cfg, threads=2)
    cfg = EvalConfig(batch_size=64, max_samples=96, robustness_samples=0, timing_frames=0, progress=False)
    test, spec = reader.split("test"), reader.input_spec
    m_torch = evaluate_model(model, test, reader.horizon, reader.spacing_m, spec, cfg).metrics
    m_onnx = evaluate_model(runtime, test, reader.horizon, reader.spacing_m, spec, cfg).metrics
    for k in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "min_ade_k_m", "min_fde_k_m", "compliance"):
        assert abs(m_torch[k] - m_onnx[k]) <= 1e-3, (k, m_torch[k], m_onnx[k])
