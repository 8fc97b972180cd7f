"""Rig calibration: YAML round trip, one-line errors naming file and key, and AV2's real calibration."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from tridentnet.errors import InputFileError
from tridentnet.sensors.calibration import default_rig, load_rig, read_av2_rig, rig_to_yaml

AV2_LOG = "av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede"


def test_default_camera_looks_forward_and_down():
    rig = default_rig()
    axis = rig.camera.vehicle_from_camera.rotation[:, 2]  # optical axis in the vehicle frame
    np.testing.assert_allclose(axis, [np.cos(np.deg2rad(8.0)), 0.0, -np.sin(np.deg2rad(8.0))], atol=1e-12)
    np.testing.assert_allclose(rig.camera.vehicle_from_camera.rotation[:, 0], [0.0, -1.0, 0.0], atol=1e-12)
    # camera_from_lidar takes the LiDAR's origin to its position seen from the camera.
    p = rig.camera_from_lidar.transform_points(np.zeros((1, 3)))
    q = rig.camera.vehicle_from_camera.inverse().transform_points(rig.lidar.vehicle_from_lidar.translation_m[None])
    np.testing.assert_allclose(p, q)


def test_yaml_round_trip(tmp_path: Path):
    rig = default_rig()
    path = tmp_path / "rig.yaml"
    path.write_text(rig_to_yaml(rig))
    back = load_rig(path)
    assert back.camera.intrinsics == rig.camera.intrinsics
    np.testing.assert_allclose(back.camera.vehicle_from_camera.matrix(), rig.camera.vehicle_from_camera.matrix())
    np.testing.assert_allclose(back.lidar.vehicle_from_lidar.matrix(), rig.lidar.vehicle_from_lidar.matrix())


def _base() -> dict:
    return {
        "format": "tridentnet-rig",
        "camera": {"width_px": 64, "height_px": 48, "fx_px": 40.0, "fy_px": 40.0, "translation_m": [1.0, 0.0, 1.4]},
        "lidar": {"translation_m": [1.0, 0.0, 1.9], "rotation_rpy_deg": [0.0, 0.0, 0.0]},
    }


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["camera"].update(fx_px=-3.0), "camera.fx_px: must be a positive number"),
        (lambda d: d["camera"].pop("height_px"), "camera.height_px: missing"),
        (lambda d: d["camera"].update(zoom=2), "camera.zoom: unknown key"),
        (lambda d: d["lidar"].update(translation_m=[1, 2]), "lidar.translation_m: must be a list of 3 numbers"),
        (lambda d: d["lidar"].update(quaternion_wxyz=[0, 0, 0, 0]), "lidar.quaternion_wxyz: "),
        (lambda d: d.pop("lidar"), "lidar: missing"),
        (lambda d: d.update(format="something"), "format: must be 'tridentnet-rig'"),
        (lambda d: d["camera"].update(distortion="none"), "camera.distortion: must be a list of 3 numbers"),
    ],
)
def test_bad_yaml_names_file_and_key(tmp_path: Path, edit, message: str):
    doc = _base()
    load_rig_path = tmp_path / "rig.yaml"
    load_rig_path.write_text(yaml.safe_dump(doc))
    load_rig(load_rig_path)  # the base document is valid
    edit(doc)
    load_rig_path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFileError) as err:
        load_rig(load_rig_path)
    assert str(err.value).startswith(f"{load_rig_path}: ")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_not_yaml(tmp_path: Path):
    p = tmp_path / "rig.yaml"
    p.write_text("camera: [unclosed\n")
    with pytest.raises(InputFileError, match="not valid YAML"):
        load_rig(p)


@pytest.mark.shared
def test_av2_calibration(shared_data):
    rig = read_av2_rig(shared_data(AV2_LOG) / "calibration")
    k = rig.camera.intrinsics
    assert (k.width_px, k.height_px) == (1550, 2048)  # ring_front_center is portrait
    assert k.fx_px == pytest.approx(1776.04, abs=0.01) and k.has_distortion
    # Optical axis along the vehicle's x, image x to the vehicle's right: within 1°.
    axis = rig.camera.vehicle_from_camera.rotation[:, 2]
    assert np.degrees(np.arccos(axis @ [1.0, 0.0, 0.0])) < 1.0
    assert rig.camera.vehicle_from_camera.rotation[1, 0] < -0.99
    np.testing.assert_allclose(rig.lidar.vehicle_from_lidar.translation_m, [1.35018, 0.0, 1.64042])
    with pytest.raises(InputFileError, match="no sensor 'roof_cam'"):
        read_av2_rig(shared_data(AV2_LOG) / "calibration", camera="roof_cam")
