"""EvalConfig: YAML and --set like training's config, validated, round-tripping."""

from __future__ import annotations

import pytest

from tridentnet.cli import main
from tridentnet.config import ConfigError, dump_yaml, from_dict, to_dict
from tridentnet.evaluation.config import EvalConfig, resolve_eval_config
from tridentnet.evaluation.robustness import DEFAULT_PERTURBATIONS, Perturbation


def test_yaml_then_overrides(tmp_path):
    path = tmp_path / "eval.yaml"
    path.write_text("batch_size: 16\nperturbations:\n  - {name: left_1m, kind: calibration, dy_m: 1.0}\n")
    cfg = resolve_eval_config(path, ["max_samples=5", "lane_offset_m=0"])
    assert cfg.batch_size == 16 and cfg.max_samples == 5 and cfg.lane_offset_m == 0.0
    assert cfg.perturbations == (Perturbation("left_1m", "calibration", dy_m=1.0),)
    assert from_dict(EvalConfig, to_dict(cfg)) == cfg
    (tmp_path / "again.yaml").write_text(dump_yaml(cfg))
    assert resolve_eval_config(tmp_path / "again.yaml") == cfg


def test_defaults_and_skipping_robustness():
    cfg = resolve_eval_config()
    assert cfg == EvalConfig() and cfg.active_perturbations == DEFAULT_PERTURBATIONS
    assert resolve_eval_config(None, ["robustness_samples=0"]).active_perturbations == ()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("batchsize=3", "batchsize: unknown key"),
        ("batch_size=0", "batch_size: must be ≥ 1"),
        ("max_samples=0", "max_samples: must be ≥ 1"),
        ("device=tpu", "device: 'tpu' is not"),
    ],
)
def test_bad_settings_are_refused(override, message):
    with pytest.raises(ConfigError, match=message):
        resolve_eval_config(None, [override])


def test_cli_refuses_a_bad_setting_in_one_line(tmp_path, capsys):
    rc = main(["evaluate", "--run", str(tmp_path), "--data", str(tmp_path), "--set", "batch_size=0"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "batch_size: must be ≥ 1, got 0" in err[0]
