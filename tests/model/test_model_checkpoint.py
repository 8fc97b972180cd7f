"""Checkpoint reading without training code: version 2, the version-1 converter, and the compatibility check."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from tridentnet.config import to_dict
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.input_spec import InputSpec
from tridentnet.model.checkpoint import FORMAT_NAME, check_compatible, load_model, read_checkpoint
from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet

TINY = ModelConfig(conv_channels=(4, 4, 4, 4), image_feature_dim=8, fusion_hidden=8, map_code_dim=8, num_modes=3)
SPEC = InputSpec(semantic_resolution_m_per_px=0.25, plan_resolution_m_per_px=0.6)


def _write(path, version: int, meta: dict, cfg: ModelConfig = TINY) -> TridentNet:
    model = TridentNet(cfg)
    payload = {
        "format": FORMAT_NAME,
        "version": version,
        "config": {"model": to_dict(cfg), "data": {"val_split": "holdout"}},
        "model_state": model.state_dict(),
        "meta": meta,
    }
    torch.save(payload, path)
    return model


def test_version_2_loads_with_its_spec(tmp_path):
    meta = {"input_spec": SPEC.to_dict(), "dataset": {"horizon": 10, "spacing_m": 3.0}, "model_inputs": {}}
    model = _write(tmp_path / "a.pt", 2, meta)
    loaded = load_model(tmp_path / "a.pt")
    assert loaded.input_spec == SPEC and loaded.model_config == TINY and loaded.config["data"]["val_split"] == "holdout"
    for k, v in model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[k], v)
    assert not loaded.model.training


def test_version_1_meta_is_converted(tmp_path):
    old_meta = {
        "data_spec": {
            "horizon": 10,
            "spacing_m": 3.0,
            "semantic_size_px": 400,
            "semantic_resolution_m_per_px": 0.25,
            "plan_size_px": 200,
            "plan_resolution_m_per_px": 0.6,
            "route_points_rows": 50,
            "content_sha256": "c0ffee",
        },
        "input_spec": {"horizon": 10, "plan_encoder": "raster", "semantic_size_px": 400},
        "epoch": 3,
    }
    _write(tmp_path / "old.pt", 1, old_meta)
    meta = read_checkpoint(tmp_path / "old.pt")["meta"]
    assert meta["input_spec"] == SPEC.to_dict()
    assert meta["dataset"] == {"horizon": 10, "spacing_m": 3.0, "content_sha256": "c0ffee"}
    assert meta["model_inputs"]["plan_encoder"] == "raster" and meta["epoch"] == 3 and "data_spec" not in meta
    assert load_model(tmp_path / "old.pt").input_spec == SPEC
    del old_meta["data_spec"]["plan_size_px"]
    _write(tmp_path / "broken.pt", 1, old_meta)
    with pytest.raises(InputFileError, match=r"broken\.pt: has no input_spec .*data_spec\.plan_size_px is missing"):
        read_checkpoint(tmp_path / "broken.pt")


def test_newer_version_and_missing_spec_are_refused(tmp_path):
    _write(tmp_path / "new.pt", 3, {})
    with pytest.raises(InputFileError, match="version 3 is newer"):
        read_checkpoint(tmp_path / "new.pt")
    _write(tmp_path / "nospec.pt", 2, {})
    with pytest.raises(InputFileError, match="input_spec lacks semantic_size_px"):
        read_checkpoint(tmp_path / "nospec.pt")


def test_check_compatible_names_what_the_model_reads():
    meta = {
        "path": "run/best.pt",
        "input_spec": SPEC.to_dict(),
        "dataset": {"horizon": 10, "spacing_m": 3.0},
        "model_inputs": {"plan_encoder": "raster"},
    }
    check_compatible(meta, 10, 3.0, replace(SPEC, reroute_distance_m=30.0))  # replanning does not change inputs
    with pytest.raises(TridentnetError, match=r"plan_resolution_m_per_px 0\.6 \(checkpoint\) vs 0\.5 \(d\)$"):
        check_compatible(meta, 10, 3.0, replace(SPEC, plan_resolution_m_per_px=0.5), "d")
    with pytest.raises(TridentnetError, match=r"horizon 10 \(checkpoint\) vs 15 \(d\); semantic_resolution"):
        check_compatible(meta, 15, 3.0, replace(SPEC, semantic_resolution_m_per_px=0.2), "d")
    # a route-points model does not read the plan raster, but does read the route-point layout
    rp_meta = {**meta, "model_inputs": {"plan_encoder": "route_points"}}
    check_compatible(rp_meta, 10, 3.0, replace(SPEC, plan_resolution_m_per_px=0.5))
    with pytest.raises(TridentnetError, match="route_points_each 25 \\(checkpoint\\) vs 20"):
        check_compatible(rp_meta, 10, 3.0, replace(SPEC, route_points_each=20))
