"""Typed config: YAML round trip, unknown keys with their full path, --set coercion, presets."""

from __future__ import annotations

import pytest
import yaml

from tridentnet.config import ConfigError, apply_overrides, dump_yaml, from_dict, load_yaml, to_dict
from tridentnet.errors import InputFileError
from tridentnet.train.config import TrainConfig, resolve_config


def test_yaml_round_trip(tmp_path):
    cfg = apply_overrides(from_dict(TrainConfig, {}), ["model.conv_channels=[8, 16, 16, 16]", "loss.loglik_max=6"])
    path = tmp_path / "c.yaml"
    dump_yaml(cfg, path)
    back = load_yaml(TrainConfig, path)
    assert back == cfg
    assert to_dict(back)["model"]["conv_channels"] == [8, 16, 16, 16]


def test_unknown_key_names_full_path(tmp_path):
    with pytest.raises(ConfigError, match=r"^train\.lrr: unknown key"):
        from_dict(TrainConfig, {"train": {"lrr": 1}})
    with pytest.raises(ConfigError, match=r"^modle: unknown key"):
        from_dict(TrainConfig, {"modle": {}})
    p = tmp_path / "bad.yaml"
    p.write_text("loss:\n  kl_wieght: 2\n")
    with pytest.raises(InputFileError, match=r"bad\.yaml: loss\.kl_wieght: unknown key"):
        load_yaml(TrainConfig, p)
    with pytest.raises(ConfigError, match=r"model\.nope: unknown key"):
        apply_overrides(from_dict(TrainConfig, {}), ["model.nope=3"])


def test_set_coercion():
    cfg = apply_overrides(
        from_dict(TrainConfig, {}),
        [
            "train.epochs=3",
            "train.lr=1e-3",
            "train.amp=true",
            "train.grad_clip_norm=null",
            "model.num_modes=6",
            "loss.kl_weight=2",
            "train.device=cuda:1",
            "model.plan_encoder=route_points",
        ],
    )
    assert cfg.train.epochs == 3 and isinstance(cfg.train.epochs, int)
    assert cfg.train.lr == 1e-3 and isinstance(cfg.train.lr, float)
    assert cfg.train.amp is True and cfg.train.grad_clip_norm is None
    assert cfg.loss.kl_weight == 2.0 and isinstance(cfg.loss.kl_weight, float)
    assert cfg.model.num_modes == 6 and cfg.train.device == "cuda:1"
    assert cfg.model.plan_encoder == "route_points"
    with pytest.raises(ConfigError, match=r"train\.epochs: expected an integer, got 'many'"):
        apply_overrides(cfg, ["train.epochs=many"])
    with pytest.raises(ConfigError, match=r"model\.plan_encoder: 'pixels' is not one of"):
        apply_overrides(cfg, ["model.plan_encoder=pixels"])
    with pytest.raises(ConfigError, match=r"train\.batch_size: must be ≥ 1"):
        apply_overrides(cfg, ["train.batch_size=0"])
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_overrides(cfg, ["train.epochs"])


@pytest.mark.parametrize("name", ["default", "quick", "reference", "modes", "closedloop"])
def test_presets_load(name):
    cfg = resolve_config(name)
    assert cfg == from_dict(TrainConfig, yaml.safe_load(dump_yaml(cfg)))
    if name == "reference":
        assert cfg.model.semantic_input_px == 200 and cfg.model.image_feature_dim == 1024
    if name == "default":
        assert cfg == from_dict(TrainConfig, {})  # the preset spells out the built-in defaults
    if name == "modes":
        assert cfg.data.route_dropout_p == 0.5 and cfg.data.alternatives and not cfg.loss.mse_route_hidden
        assert cfg.loss.alt_wta_weight == 1.0 and cfg.loss.alt_prior_floor == 0.15
        assert cfg.loss.offroad_weight == 30.0 and cfg.loss.offroad_weighting == "prior"
        assert cfg.model == resolve_config("default").model
    if name == "closedloop":
        assert cfg.loss.offroad_weight == 30.0 and cfg.data.manoeuvre_balance == 0.5
        assert cfg.model == resolve_config("default").model
