"""End-to-end training on a tiny dataset: outputs, checkpoint round trip, resume, refusal, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tridentnet.cli import main as cli_main
from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.inference import TrajectoryGenerator
from tridentnet.train.checkpoint import check_compatible, load_checkpoint, read_checkpoint, save_checkpoint
from tridentnet.train.config import resolve_config
from tridentnet.train.loop import autocast_for, cpu_has_bfloat16, train_run

TINY = [
    "model.conv_channels=[8,8,8,8]",
    "model.image_feature_dim=32",
    "model.fusion_hidden=32",
    "model.map_code_dim=32",
    "model.decoder_hidden=32",
    "model.num_modes=4",
    "train.batch_size=8",
    "log.progress=false",
    "loss.kl_anneal_steps=4",
]


def tiny_cfg(*extra: str):
    return resolve_config(None, [*TINY, *extra])


@pytest.fixture(scope="module")
def trained_run(fake_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "run"
    summary = train_run(tiny_cfg("train.epochs=2"), fake_dataset, out)
    return out, summary


def test_run_writes_everything(trained_run, fake_dataset):
    out, summary = trained_run
    for rel in ("config.yaml", "checkpoints/last.pt", "checkpoints/best.pt", "history.json", "loss_curves.png"):
        assert (out / rel).is_file(), rel
    assert list((out / "tensorboard").glob("events.out.tfevents.*"))
    assert (out / "loss_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    history = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    for key in ("loss", "nll", "kl", "mse", "mi", "kl_weight"):
        assert np.isfinite(history[-1]["train"][key])
    assert summary["val"]["ade_full_m"] > 0 and summary["val"]["fde_m"] >= 0
    # validation reports evaluation's metric names, consistent with each other (within the float32 rounding of
    # means summed over batches: the last waypoint's error is never above the largest, per sample)
    val = history[-1]["val"]
    tol = 1e-6 * val["mde_m"]
    assert val["min_ade_k_m"] <= val["ade_full_m"] <= val["mde_m"] + tol
    assert val["min_fde_k_m"] <= val["fde_m"] <= val["mde_m"] + tol
    assert np.isfinite(val["nll"]) and np.isfinite(val["loss_nll"]) and "ade" not in val
    # the dataset's horizon and spacing were adopted and stored
    _, cfg, meta = load_checkpoint(out)
    assert cfg.model.horizon == 10 and cfg.model.step_scale_m == 3.0
    assert meta["dataset"]["horizon"] == 10 and meta["dataset"]["content_sha256"]
    assert meta["input_spec"] == DatasetReader(fake_dataset).input_spec.to_dict()
    assert meta["model_inputs"]["plan_encoder"] == "raster"


def test_checkpoint_round_trip_predictions_identical(trained_run, fake_dataset, tmp_path):
    out, _ = trained_run
    model, cfg, _ = load_checkpoint(out / "checkpoints" / "last.pt")
    batch = {k: torch.from_numpy(v) for k, v in DatasetReader(fake_dataset).split("test").get([0, 1, 2]).items()}
    before = model.predict(batch)
    _, _, meta = load_checkpoint(out / "checkpoints" / "last.pt")
    save_checkpoint(tmp_path / "again.pt", model, cfg, {"dataset": meta["dataset"], "input_spec": meta["input_spec"]})
    raw = torch.load(tmp_path / "again.pt", weights_only=True)  # only tensors and primitives inside
    assert raw["format"] == "tridentnet-checkpoint"
    model2, cfg2, _ = load_checkpoint(tmp_path / "again.pt")
    assert cfg2 == cfg
    after = model2.predict(batch)
    for k in before:
        assert torch.equal(before[k], after[k]), k
    # the deployable API gives the same best trajectory
    gen = TrajectoryGenerator.from_checkpoint(out / "checkpoints" / "last.pt", device="cpu")
    res = gen.generate(batch["semantic"][0].numpy(), batch["plan"][0].numpy(), n_samples=50, seed=1)
    np.testing.assert_allclose(res.best_xy_m, before["best_xy_m"][0].numpy(), rtol=1e-5, atol=1e-5)
    assert res.modes_xy_m.shape == (4, 10, 2) and res.samples_xy_m.shape == (50, 10, 2)
    assert res.mode_probs.sum() == pytest.approx(1.0, abs=1e-5)
    assert res.best_mode == int(np.argmax(res.mode_probs))
    with pytest.raises(TridentnetError, match=r"plan_codes: expected shape \(200, 200\)"):
        gen.generate(batch["semantic"][0].numpy(), np.zeros((100, 100), np.uint8))


def test_resume_equals_uninterrupted(fake_dataset, tmp_path, trained_run):
    out_full, _ = trained_run
    out = tmp_path / "resumed"
    train_run(tiny_cfg("train.epochs=2"), fake_dataset, out, epochs_this_run=1)
    assert read_checkpoint(out / "checkpoints" / "last.pt")["training"]["epoch"] == 1
    with pytest.raises(TridentnetError, match="already holds a run"):
        train_run(tiny_cfg("train.epochs=2"), fake_dataset, out)
    train_run(tiny_cfg(), fake_dataset, out, resume=True)
    a = read_checkpoint(out_full / "checkpoints" / "last.pt")
    b = read_checkpoint(out / "checkpoints" / "last.pt")
    assert b["training"]["epoch"] == 2 and b["training"]["step"] == a["training"]["step"]
    for k, v in a["model_state"].items():
        torch.testing.assert_close(b["model_state"][k], v, rtol=1e-5, atol=1e-6)
    assert b["meta"]["val"]["ade_full_m"] == pytest.approx(a["meta"]["val"]["ade_full_m"], rel=1e-5)


def test_mismatched_checkpoint_refused(trained_run, fake_dataset_h15):
    out, _ = trained_run
    _, _, meta = load_checkpoint(out)
    other = DatasetReader(fake_dataset_h15)
    expected = r"horizon 10 \(checkpoint\) vs 15 .*spacing_m 3\.0 \(checkpoint\) vs 2\.0"
    with pytest.raises(TridentnetError, match=expected):
        check_compatible(meta, other.horizon, other.spacing_m, other.input_spec, "h15s2")
    with pytest.raises(TridentnetError, match="does not match"):
        train_run(tiny_cfg(), fake_dataset_h15, out, resume=True)


def test_cli_train_and_errors(fake_dataset, tmp_path, capsys):
    out = tmp_path / "cli_run"
    rc = cli_main(
        [
            "train",
            "--data",
            str(fake_dataset),
            "--out",
            str(out),
            "--config",
            "quick",
            *[a for s in TINY for a in ("--set", s)],
            "--set",
            "train.epochs=1",
            "--set",
            "log.plot=false",
        ]
    )
    assert rc == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["epochs"] == 1
    assert (out / "checkpoints" / "best.pt").is_file() and not (out / "loss_curves.png").exists()
    rc = cli_main(["train", "--data", str(fake_dataset), "--out", str(tmp_path / "x"), "--set", "train.epoks=1"])
    assert rc == 2
    assert "train.epoks: unknown key" in capsys.readouterr().err
    rc = cli_main(["train", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "y")])
    assert rc == 2


@pytest.mark.skipif(not cpu_has_bfloat16(), reason="this CPU computes no bfloat16 natively (AVX-512 BF16 or AMX)")
def test_amp_on_the_cpu_trains_the_image_encoders_in_bfloat16(trained_run, fake_dataset, tmp_path, caplog):
    """``train.amp`` on a CPU with native bfloat16: the run says so, trains, and validates close to float32's."""
    assert isinstance(autocast_for(torch.device("cpu"), True), torch.autocast)
    with caplog.at_level("INFO", logger="tridentnet"):
        summary = train_run(tiny_cfg("train.epochs=2", "train.amp=true"), fake_dataset, tmp_path / "amp")
    assert "the image encoders run in bfloat16" in caplog.text
    ade, ade_fp32 = summary["val"]["ade_full_m"], trained_run[1]["val"]["ade_full_m"]
    assert np.isfinite(ade) and abs(ade - ade_fp32) < 0.25 * ade_fp32


def test_amp_without_native_bfloat16_is_float32(monkeypatch):
    """Emulated bfloat16 is slower than float32: there ``train.amp`` leaves the CPU in float32."""
    import tridentnet.train.loop as loop

    monkeypatch.setattr(loop, "cpu_has_bfloat16", lambda: False)
    assert not isinstance(loop.autocast_for(torch.device("cpu"), True), torch.autocast)
    assert not isinstance(loop.autocast_for(torch.device("cpu"), False), torch.autocast)
