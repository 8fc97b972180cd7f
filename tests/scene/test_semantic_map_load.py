"""Hand-written semantic map sidecars: each malformed field is one InputFileError naming the sidecar."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tridentnet.errors import InputFileError
from tridentnet.scene.semantic_map import SemanticMap


@pytest.fixture()
def saved(tmp_path):
    png = tmp_path / "semantic.png"
    SemanticMap.north_up(np.ones((4, 6), np.uint8), -10.0, 20.0, 0.5).save(png, preview=False)
    return png


def test_extent_is_the_outer_pixel_edges(saved):
    smap = SemanticMap.load(saved)
    # pixel centres x -10 .. -7.5, y 20 .. 18.5; edges half a pixel (0.25 m) further out
    assert smap.extent_local_m() == pytest.approx((-10.25, 18.25, -7.25, 20.25))


@pytest.mark.parametrize(
    "edit, problem",
    [
        (lambda s: s.pop("pixel_from_local"), "lacks 'pixel_from_local'"),
        (lambda s: s.update(pixel_from_local=[[2, 0], [0, 2]]), "3×3"),
        (lambda s: s.update(pixel_from_local=[[2, 0, 0], [0, float("nan"), 0], [0, 0, 1]]), "finite"),
        (lambda s: s.update(pixel_from_local=[[0, 0, 0], [0, 0, 0], [0, 0, 1]]), "invertible"),
        (lambda s: s.update(pixel_from_local="identity"), "3×3"),
        (lambda s: s.update(resolution_m_per_px=-1), "resolution_m_per_px"),
        (lambda s: s.pop("shape_hw"), "lacks 'shape_hw'"),
        (lambda s: s.update(shape_hw=4), "shape_hw"),
        (lambda s: s.update(version="one"), "version"),
    ],
)
def test_malformed_sidecar(saved, edit, problem):
    side_path = saved.with_suffix(".json")
    side = json.loads(side_path.read_text())
    edit(side)
    side_path.write_text(json.dumps(side))
    with pytest.raises(InputFileError, match=problem) as exc:
        SemanticMap.load(saved)
    assert exc.value.path == side_path


def test_sidecar_that_is_a_list(saved):
    saved.with_suffix(".json").write_text("[1, 2]")
    with pytest.raises(InputFileError, match="not a tridentnet semantic map sidecar"):
        SemanticMap.load(saved)
