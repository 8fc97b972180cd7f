"""InputSpec: validation, the strict dict round trip, and the legacy converter for older manifests and checkpoints."""

from __future__ import annotations

import json

import pytest

from tridentnet.errors import TridentnetError
from tridentnet.input_spec import InputSpec, input_spec_from_legacy


def test_defaults_are_the_builders_and_the_ego_sits_at_the_centre():
    s = InputSpec()
    assert (s.semantic_size_px, s.semantic_resolution_m_per_px, s.plan_size_px, s.plan_resolution_m_per_px) == (
        400,
        0.2,
        200,
        0.5,
    )
    assert s.semantic_ego_pixel_uv == (200, 200) and s.plan_ego_pixel_uv == (100, 100)
    assert s.route_points_rows == 50 and s.semantic_extent_m == pytest.approx(80.0)
    assert InputSpec(semantic_size_px=301).semantic_ego_pixel_uv == (150, 150)


def test_round_trip_through_json_is_exact():
    s = InputSpec(semantic_resolution_m_per_px=0.25, plan_resolution_m_per_px=0.6, semantic_ego_pixel_uv=(200, 300))
    back = InputSpec.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s and back.semantic_ego_pixel_uv == (200, 300)
    assert s.differences(InputSpec()) == [
        "semantic_resolution_m_per_px 0.25 vs 0.2",
        "semantic_ego_pixel_uv (200, 300) vs (200, 200)",
        "plan_resolution_m_per_px 0.6 vs 0.5",
    ]


def test_from_dict_names_missing_and_unknown_keys():
    d = InputSpec().to_dict()
    del d["retry_frames"]
    d["colour"] = "red"
    with pytest.raises(TridentnetError, match=r"^m\.json: input_spec lacks retry_frames; has unknown colour$"):
        InputSpec.from_dict(d, "m.json")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"semantic_size_px": 0}, "semantic_size_px must be a positive integer"),
        ({"plan_resolution_m_per_px": -0.5}, "plan_resolution_m_per_px must be a positive number"),
        ({"route_points_spacing_m": float("nan")}, "route_points_spacing_m must be a positive number"),
        ({"semantic_ego_pixel_uv": (400, 0)}, r"semantic_ego_pixel_uv \(400, 0\) must be integer pixels inside"),
        ({"plan_ego_pixel_uv": (1.5, 2)}, "plan_ego_pixel_uv"),
        ({"retry_frames": True}, "retry_frames must be a positive integer"),
    ],
)
def test_invalid_values_are_one_line(change, message):
    with pytest.raises(TridentnetError, match=message):
        InputSpec(**change)


def test_legacy_manifest_sections_convert():
    manifest = {
        "images": {
            "semantic": {"shape_hw": [320, 320], "resolution_m_per_px": 0.25, "ego_pixel_uv": [160, 160]},
            "plan": {"shape_hw": [160, 160], "resolution_m_per_px": 0.6},
        },
        "route_points": {"n_each": 20, "spacing_m": 3.0},
        "build": {"reroute_distance_m": 12.0},
    }
    s = input_spec_from_legacy(manifest, "old/manifest.json")
    assert s == InputSpec(
        semantic_size_px=320,
        semantic_resolution_m_per_px=0.25,
        plan_size_px=160,
        plan_resolution_m_per_px=0.6,
        route_points_each=20,
        route_points_spacing_m=3.0,
        reroute_distance_m=12.0,
        retry_frames=10,
    )
    del manifest["images"]["plan"]["resolution_m_per_px"]
    with pytest.raises(TridentnetError, match=r"old/manifest\.json: .*images\.plan\.resolution_m_per_px is missing"):
        input_spec_from_legacy(manifest, "old/manifest.json")


def test_legacy_checkpoint_data_spec_converts():
    data_spec = {
        "horizon": 10,
        "spacing_m": 3.0,
        "semantic_size_px": 400,
        "semantic_resolution_m_per_px": 0.2,
        "plan_size_px": 200,
        "plan_resolution_m_per_px": 0.5,
        "route_points_rows": 50,
        "content_sha256": "ab",
    }
    assert input_spec_from_legacy(data_spec, "old.pt") == InputSpec()
    with pytest.raises(TridentnetError, match="data_spec.route_points_rows is missing"):
        input_spec_from_legacy({k: v for k, v in data_spec.items() if k != "route_points_rows"}, "old.pt")
