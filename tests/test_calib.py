"""Stereo calibration: ideal pairs, rectification, and strict OpenCV FileStorage files."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import CalibrationError, StereoCalibration

F = 289.706
K = np.array([[F, 0.0, 160.0], [0.0, F, 119.0], [0.0, 0.0, 1.0]])
SIZE = (320, 240)


def test_ideal_pair():
    c = StereoCalibration.ideal(K, 0.12, SIZE)
    assert c.baseline == pytest.approx(0.12)
    assert np.array_equal(c.T, [-0.12, 0.0, 0.0])
    assert np.array_equal(c.D1, np.zeros(5)) and np.array_equal(c.R, np.eye(3))
    assert c.focal_px == pytest.approx(F, rel=1e-7)
    assert np.allclose(c.R1, np.eye(3)) and np.allclose(c.R2, np.eye(3))
    # right projection: P2[0,3] = -f·B (CALIB_ZERO_DISPARITY: same principal point)
    assert c.P2[0, 3] == pytest.approx(-F * 0.12, rel=1e-6)
    assert np.allclose(c.P1[:, :3], K, atol=1e-4) and np.allclose(c.P2[:, :3], K, atol=1e-4)
    assert c.image_size == SIZE


def test_round_trip(tmp_path):
    c = StereoCalibration.ideal(K, 0.12, SIZE)
    path = tmp_path / "calib.yaml"
    c.write_opencv_yaml(path)
    text = path.read_text()
    assert "T in metres" in text
    back = StereoCalibration.read_opencv_yaml(path)
    assert back == c
    assert back.image_size == SIZE and back.baseline == c.baseline
    assert back != StereoCalibration.ideal(K, 0.10, SIZE)


def test_q_reprojects_disparity_to_depth():
    c = StereoCalibration.ideal(K, 0.12, SIZE)
    disp = np.zeros((SIZE[1], SIZE[0]), np.float32)
    for (u, v), d in {(40, 30): 5.0, (160, 119): 12.5, (300, 200): 34.8}.items():
        disp[v, u] = d
        xyz = cv2.reprojectImageTo3D(disp, c.Q)[v, u]
        Z = F * 0.12 / d
        assert xyz[2] == pytest.approx(Z, rel=1e-5)
        assert xyz[0] == pytest.approx((u - 160.0) * Z / F, rel=1e-5, abs=1e-6)
        assert xyz[1] == pytest.approx((v - 119.0) * Z / F, rel=1e-5, abs=1e-6)


def test_missing_rectification_is_computed(tmp_path):
    """A file with only M1 D1 M2 D2 R T (the stereoCalibrate sample's intrinsics+extrinsics)."""
    path = tmp_path / "min.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, m in (("M1", K), ("D1", np.zeros((1, 5))), ("M2", K), ("D2", np.zeros((1, 5)))):
        fs.write(name, m)
    fs.write("R", np.eye(3))
    fs.write("T", np.array([[-0.12], [0.0], [0.0]]))
    fs.release()
    with pytest.raises(CalibrationError, match="image_width: missing"):
        StereoCalibration.read_opencv_yaml(path)
    c = StereoCalibration.read_opencv_yaml(path, image_size=SIZE)
    assert c == StereoCalibration.ideal(K, 0.12, SIZE)


def _write_bad(path, **override):
    """An ideal calibration file with some nodes replaced (None = left out)."""
    good = StereoCalibration.ideal(K, 0.12, SIZE)
    nodes = {n: getattr(good, n) for n in ("M1", "D1", "M2", "D2", "R", "T")}
    nodes["T"] = nodes["T"].reshape(3, 1)
    nodes.update(override)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in nodes.items():
        if value is not None:
            fs.write(name, value)
    fs.write("image_width", SIZE[0])
    fs.write("image_height", SIZE[1])
    fs.release()
    return path


@pytest.mark.parametrize(
    ("override", "field", "what"),
    [
        ({"T": None}, "T", "missing"),
        ({"T": np.zeros((3, 1))}, "T", "baseline"),
        ({"T": np.array([[-120.0], [0.0], [0.0]])}, "T", "millimetres"),
        ({"T": np.array([[0.12], [0.0], [0.0]])}, "T", "negative"),
        ({"M1": np.array([[F, 0, 160.0], [0, 0.0, 119.0], [0, 0, 1]])}, "M1", "positive"),
        ({"M1": np.array([[F, 0, 160.0], [0, F, 119.0], [0, 0, 0.0]])}, "M1", "camera matrix"),
        ({"M2": np.eye(2)}, "M2", "3x3"),
        ({"D1": np.zeros((1, 3))}, "D1", "vector"),
        ({"R": np.ones((3, 3))}, "R", "rotation"),
        ({"T": np.zeros((2, 2))}, "T", "vector"),
        ({"R": "identity"}, "R", "not a matrix"),
    ],
)
def test_bad_files_name_file_and_field(tmp_path, override, field, what):
    path = _write_bad(tmp_path / "bad.yaml", **override)
    with pytest.raises(CalibrationError) as info:
        StereoCalibration.read_opencv_yaml(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {field}: "), msg
    assert re.search(what, msg), msg
    assert isinstance(info.value, ValueError)


def test_singular_camera_matrix():
    M = np.array([[F, F, 160.0], [0.0, 0.0, 119.0], [0.0, 0.0, 1.0]])  # fy = 0 and rank 2
    with pytest.raises(CalibrationError, match="M2"):
        StereoCalibration(K, np.zeros(5), M, np.zeros(5), np.eye(3), [-0.12, 0, 0], SIZE)
    M = np.array([[F, F * 1e13, 160.0], [0.0, F, 119.0], [0.0, 0.0, 1.0]])
    StereoCalibration(K, np.zeros(5), M, np.zeros(5), np.eye(3), [-0.12, 0, 0], SIZE)


def test_unreadable_files(tmp_path):
    with pytest.raises(CalibrationError, match=r"nope\.yaml: file: no such"):
        StereoCalibration.read_opencv_yaml(tmp_path / "nope.yaml")
    junk = tmp_path / "junk.yaml"
    junk.write_text("this: [is not: {opencv\n")
    with pytest.raises(CalibrationError) as info:
        StereoCalibration.read_opencv_yaml(junk)
    assert str(info.value).startswith(f"{junk}: ") and "\n" not in str(info.value)
    wrong = tmp_path / "size.yaml"
    _write_bad(wrong)
    text = wrong.read_text().replace("image_width: 320", "image_width: 32.5")
    wrong.write_text(text)
    with pytest.raises(CalibrationError, match="image_width: not an integer"):
        StereoCalibration.read_opencv_yaml(wrong)
