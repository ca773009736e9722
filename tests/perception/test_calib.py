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
    ideal = StereoCalibration.ideal(K, 0.12, SIZE)  # its rectification is written out exactly
    for name in ("M1", "D1", "M2", "D2", "R", "T"):
        assert np.array_equal(getattr(c, name), getattr(ideal, name)), name
    for name in ("R1", "R2", "P1", "P2", "Q"):  # cv2.stereoRectify's, within ~1e-5
        assert np.allclose(getattr(c, name), getattr(ideal, name), atol=1e-4), name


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


# =====================================================================================
# Other calibration formats, load_calibration, Rectifier
# =====================================================================================
from stereotrack.perception.calib import (  # noqa: E402
    Rectifier,
    check_image_size,
    load_calibration,
)

MIDDLEBURY_MOTORCYCLE = """\
cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]
cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]
doffs=124.343
baseline=193.001
width=2964
height=1988
ndisp=270
isint=0
vmin=23
vmax=245
dyavg=0
dymax=0
"""

KITTI_CAM_TO_CAM = """\
calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_00: 1.392000e+03 5.120000e+02
K_00: 9.842439e+02 0.000000e+00 6.900000e+02 0.000000e+00 9.808141e+02 2.331966e+02 0.000000e+00 0.000000e+00 1.000000e+00
S_rect_02: 1.242000e+03 3.750000e+02
R_rect_02: 9.998817e-01 1.511453e-02 -2.841595e-03 -1.511724e-02 9.998853e-01 -9.338510e-04 2.827154e-03 9.766976e-04 9.999955e-01
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_rect_03: 1.242000e+03 3.750000e+02
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""  # noqa: E501

ROS_F, ROS_B, ROS_SIZE = 525.0, 0.12, (640, 480)
ROS_K = np.array([[ROS_F, 0.0, 319.5], [0.0, ROS_F, 239.5], [0.0, 0.0, 1.0]])


def _flat(a) -> str:
    return "[" + ", ".join(repr(float(x)) for x in np.asarray(a, float).ravel()) + "]"


def _ros_yaml(K, D, R, P, size=ROS_SIZE, form="calibration", model="plumb_bob") -> str:
    """A camera_info file as the camera_calibration package, rostopic or ros2 topic write it."""
    w, h = size
    if form == "calibration":

        def mat(name, a, rows, cols):
            return f"{name}:\n  rows: {rows}\n  cols: {cols}\n  data: {_flat(a)}\n"

        return (
            f"image_width: {w}\nimage_height: {h}\ncamera_name: narrow_stereo/left\n"
            + mat("camera_matrix", K, 3, 3)
            + f"distortion_model: {model}\n"
            + mat("distortion_coefficients", D, 1, len(np.ravel(D)))
            + mat("rectification_matrix", R, 3, 3)
            + mat("projection_matrix", P, 3, 4)
        )
    if form == "message":  # rostopic echo (ROS 1)
        return (
            "header:\n  seq: 0\n  stamp:\n    secs: 0\n    nsecs: 0\n"
            '  frame_id: "left_camera_optical_frame"\n'
            f'height: {h}\nwidth: {w}\ndistortion_model: "{model}"\n'
            f"D: {_flat(D)}\nK: {_flat(K)}\nR: {_flat(R)}\nP: {_flat(P)}\n"
            "binning_x: 0\nbinning_y: 0\n"
            "roi:\n  x_offset: 0\n  y_offset: 0\n  height: 0\n  width: 0\n  do_rectify: False\n"
            "---\n"
        )
    assert form == "ros2"  # ros2 topic echo: lowercase keys, block sequences at column 0

    def seq(name, a):
        return f"{name}:\n" + "".join(f"- {float(x)!r}\n" for x in np.ravel(a))

    return (
        "header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\n"
        f"height: {h}\nwidth: {w}\ndistortion_model: {model}\n"
        + seq("d", D)
        + seq("k", K)
        + f"r: {_flat(R)}\n"
        + seq("p", P)
        + "binning_x: 0\nbinning_y: 0\n"
        + "roi:\n  x_offset: 0\n  y_offset: 0\n  height: 0\n  width: 0\n  do_rectify: false\n"
        + "---\n"
    )


def _ros_pair_files(folder, calib, form="calibration"):
    """left.yaml/right.yaml describing ``calib`` (R = rectifying rotation, P = rectified)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, M, D, R, P in (
        ("left", calib.M1, calib.D1, calib.R1, calib.P1),
        ("right", calib.M2, calib.D2, calib.R2, calib.P2),
    ):
        (folder / f"{name}.yaml").write_text(_ros_yaml(M, D, R, P, calib.image_size, form))
    return folder / "left.yaml", folder / "right.yaml"


def _ideal_ros_files(folder, form="calibration", **override):
    folder.mkdir(parents=True, exist_ok=True)
    eye, zeros = np.eye(3), np.zeros(5)
    P1 = np.hstack([ROS_K, np.zeros((3, 1))])
    P2 = np.hstack([ROS_K, [[-ROS_F * ROS_B], [0.0], [0.0]]])
    left = override.pop("left", {})
    right = override.pop("right", {})
    (folder / "left.yaml").write_text(
        _ros_yaml(**{"K": ROS_K, "D": zeros, "R": eye, "P": P1, "form": form, **left})
    )
    (folder / "right.yaml").write_text(
        _ros_yaml(**{"K": ROS_K, "D": zeros, "R": eye, "P": P2, "form": form, **right})
    )
    return folder / "left.yaml", folder / "right.yaml"


def _z_from_q(calib, u, v, d):
    disp = np.zeros((calib.image_size[1], calib.image_size[0]), np.float32)
    disp[v, u] = d
    return cv2.reprojectImageTo3D(disp, calib.Q)[v, u]


def _distorted_calib() -> StereoCalibration:
    """A real-looking rig: small k1, a few mrad of relative rotation, slight y/z offset."""
    K1 = np.array([[500.0, 0.0, 322.0], [0.0, 501.0, 238.0], [0.0, 0.0, 1.0]])
    K2 = np.array([[503.0, 0.0, 317.0], [0.0, 503.5, 243.0], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(np.array([0.003, -0.004, 0.002]))
    return StereoCalibration(
        M1=K1,
        D1=[-0.06, 0.02, 0.0005, -0.0003, 0.0],
        M2=K2,
        D2=[-0.05, 0.015, -0.0004, 0.0002, 0.0],
        R=R,
        T=[-0.12, 0.002, 0.001],
        image_size=(640, 480),
    )


# ----------------------------------------------------------------- Middlebury
def test_middlebury_motorcycle(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(MIDDLEBURY_MOTORCYCLE)
    c = StereoCalibration.read_middlebury(path)
    f, B, doffs = 3979.911, 0.193001, 124.343
    assert c.image_size == (2964, 1988) and c.ndisp == 270
    assert c.focal_px == pytest.approx(f) and c.baseline == pytest.approx(B)  # mm -> m
    assert np.array_equal(c.T, [-B, 0.0, 0.0])
    assert c.doffs == pytest.approx(doffs, abs=1e-9)
    assert c.M2[0, 2] == pytest.approx(1369.115)  # principal points kept, not re-rectified
    for (u, v), d in {(100, 50): 20.0, (1244, 1019): 150.5, (2900, 1900): 260.0}.items():
        Z = f * B / (d + doffs)  # Middlebury's formula, metres
        assert _z_from_q(c, u, v, d)[2] == pytest.approx(Z, rel=1e-6)
        assert c.depth_from_disparity(d) == pytest.approx(Z, rel=1e-12)
        X, Y, _ = _z_from_q(c, u, v, d)
        assert X == pytest.approx((u - 1244.772) * Z / f, rel=1e-5, abs=1e-6)
        assert Y == pytest.approx((v - 1019.507) * Z / f, rel=1e-5, abs=1e-6)
    z = c.depth_from_disparity(np.array([[np.nan, -doffs - 1.0, 0.0]]))
    assert np.isnan(z[0, :2]).all() and z[0, 2] == pytest.approx(f * B / doffs)
    r = Rectifier(c)
    assert r.is_identity and r.doffs == pytest.approx(doffs, abs=1e-9)
    assert r.baseline == pytest.approx(B) and r.focal_px == pytest.approx(f)
    assert (r.cx, r.cy) == (pytest.approx(1244.772), pytest.approx(1019.507))
    # through our own YAML, ndisp and all
    c.write_opencv_yaml(tmp_path / "calib.yaml")
    back = StereoCalibration.read_opencv_yaml(tmp_path / "calib.yaml")
    assert back == c and back.ndisp == 270 and back.doffs == pytest.approx(doffs, abs=1e-9)


# ----------------------------------------------------------------- KITTI
def test_kitti_cam_to_cam(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(KITTI_CAM_TO_CAM)
    c = StereoCalibration.read_kitti(path)
    f = 721.5377
    B = (4.485728e01 - (-3.395242e02)) / f  # (P_02[0,3] - P_03[0,3]) / fx, fx·t_x in px·m
    assert B == pytest.approx(0.532, abs=1e-3)
    assert c.image_size == (1242, 375) and c.ndisp is None
    assert c.focal_px == pytest.approx(f)
    assert -c.T[0] == pytest.approx(B, rel=1e-4) and c.baseline == pytest.approx(B, rel=1e-4)
    assert abs(c.T[1]) < 0.005 and abs(c.T[2]) < 0.001  # KITTI's few-mm misalignment, kept
    r = Rectifier(c)
    assert r.is_identity and r.doffs == 0.0 and r.baseline == pytest.approx(B, rel=1e-4)
    for (u, v), d in {(30, 20): 10.0, (609, 172): 45.25, (1200, 360): 120.0}.items():
        Z = f * r.baseline / d
        assert _z_from_q(c, u, v, d)[2] == pytest.approx(Z, rel=1e-6)
        assert c.depth_from_disparity(d) == pytest.approx(Z, rel=1e-12)
    gray = StereoCalibration.read_kitti(path, left="02", right="03", image_size=(10, 10))
    assert gray.image_size == (1242, 375)  # the file's S_rect wins
    no_size = tmp_path / "nosize.txt"
    no_size.write_text("\n".join(ln for ln in KITTI_CAM_TO_CAM.splitlines() if "S_rect" not in ln))
    with pytest.raises(CalibrationError, match=r"S_rect_02: missing"):
        StereoCalibration.read_kitti(no_size)
    assert StereoCalibration.read_kitti(no_size, image_size=(1242, 375)).image_size == (1242, 375)


# ----------------------------------------------------------------- ROS camera_info
@pytest.mark.parametrize("form", ["calibration", "message", "ros2"])
def test_ros_pair_ideal_rig(tmp_path, form):
    left, right = _ideal_ros_files(tmp_path, form=form)
    c = StereoCalibration.read_ros_pair(left, right)
    assert c.image_size == ROS_SIZE
    assert c.focal_px == ROS_F and c.baseline == pytest.approx(ROS_B, rel=1e-12)
    assert np.allclose(c.T, [-ROS_B, 0, 0], atol=1e-15) and np.array_equal(c.R, np.eye(3))
    assert np.array_equal(c.M1, ROS_K) and np.array_equal(c.D2, np.zeros(5))
    Z = ROS_F * ROS_B / 21.0
    assert _z_from_q(c, 100, 400, 21.0)[2] == pytest.approx(Z, rel=1e-6)
    assert Rectifier(c).is_identity
    assert load_calibration(tmp_path) == c == load_calibration(left) == load_calibration(right)


def test_ros_pair_recovers_extrinsics(tmp_path):
    """R = R2ᵀ·R1 and T = R2ᵀ·t from the rectified P's: a distorted rig survives a round trip."""
    c = _distorted_calib()
    c2 = StereoCalibration.read_ros_pair(*_ros_pair_files(tmp_path, c))
    assert np.allclose(c2.R, c.R, atol=1e-12) and np.allclose(c2.T, c.T, atol=1e-12)
    for n in ("M1", "M2", "D1", "D2", "R1", "R2", "P1", "P2"):
        assert np.allclose(getattr(c2, n), getattr(c, n), atol=1e-12), n
    assert np.allclose(c2.Q, c.Q, rtol=1e-9, atol=1e-9)


def test_ros_rational_polynomial_and_empty_d(tmp_path):
    left, right = _ideal_ros_files(
        tmp_path,
        left={"D": [0.1, 0.01, 0, 0, 0.001, 0.1, 0.01, 0.001], "model": "rational_polynomial"},
        right={"D": []},
    )
    c = StereoCalibration.read_ros_pair(left, right)
    assert c.D1.shape == (8,) and np.array_equal(c.D2, np.zeros(5))
    assert not Rectifier(c).is_identity


# ----------------------------------------------------------------- T_robot_cam, ndisp
def test_t_robot_cam_round_trip(tmp_path):
    # camera optical frame (x right, y down, z forward) -> robot (x forward, y left, z up)
    Rm = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rm, [0.1, 0.06, 0.9]
    c = StereoCalibration.ideal(K, 0.12, SIZE, T_robot_cam=T)
    assert np.array_equal(c.T_robot_cam, T)
    c.write_opencv_yaml(tmp_path / "calib.yaml")
    assert "T_robot_cam" in (tmp_path / "calib.yaml").read_text()
    back = load_calibration(tmp_path)
    assert back == c and np.array_equal(back.T_robot_cam, T)
    assert back != StereoCalibration.ideal(K, 0.12, SIZE)  # None vs a transform
    # other formats, and our files without the node, leave it None
    StereoCalibration.ideal(K, 0.12, SIZE).write_opencv_yaml(tmp_path / "plain.yaml")
    assert "T_robot_cam" not in (tmp_path / "plain.yaml").read_text()
    assert StereoCalibration.read_opencv_yaml(tmp_path / "plain.yaml").T_robot_cam is None
    bad = T.copy()
    bad[:3, :3] *= 2.0
    with pytest.raises(CalibrationError, match=r"^T_robot_cam: not a rigid transform"):
        StereoCalibration.ideal(K, 0.12, SIZE, T_robot_cam=bad)
    bad = T.copy()
    bad[3, 0] = 1.0
    with pytest.raises(CalibrationError, match=r"^T_robot_cam: .*last row"):
        StereoCalibration.ideal(K, 0.12, SIZE, T_robot_cam=bad)
    path = _write_bad(tmp_path / "bad.yaml", T_robot_cam=np.eye(3))
    with pytest.raises(CalibrationError, match=rf"^{re.escape(str(path))}: T_robot_cam: .*4x4"):
        StereoCalibration.read_opencv_yaml(path)


@pytest.mark.parametrize("ndisp", [0, -16, 2.5, True, "64"])
def test_bad_ndisp(ndisp):
    with pytest.raises(CalibrationError, match=r"^ndisp: expected a positive integer"):
        StereoCalibration(
            K, np.zeros(5), K, np.zeros(5), np.eye(3), [-0.1, 0, 0], SIZE, ndisp=ndisp
        )
    assert (
        StereoCalibration(
            K, np.zeros(5), K, np.zeros(5), np.eye(3), [-0.1, 0, 0], SIZE, ndisp=np.int64(64)
        ).ndisp
        == 64
    )


# ----------------------------------------------------------------- load_calibration
def test_load_calibration_dispatch(tmp_path):
    mb = tmp_path / "mb"
    mb.mkdir()
    (mb / "calib.txt").write_text(MIDDLEBURY_MOTORCYCLE)
    kitti = tmp_path / "kitti"
    kitti.mkdir()
    (kitti / "calib_cam_to_cam.txt").write_text(KITTI_CAM_TO_CAM)
    (kitti / "000000.txt").write_text(KITTI_CAM_TO_CAM)  # KITTI scene-flow names
    ours = tmp_path / "ours"
    ours.mkdir()
    ideal = StereoCalibration.ideal(K, 0.12, SIZE)
    ideal.write_opencv_yaml(ours / "calib.yaml")
    ideal.write_opencv_yaml(tmp_path / "stereo.yml")

    assert load_calibration(mb).ndisp == 270
    assert load_calibration(mb / "calib.txt").baseline == pytest.approx(0.193001)
    assert load_calibration(kitti).image_size == (1242, 375)
    assert load_calibration(kitti / "calib_cam_to_cam.txt") == load_calibration(
        kitti / "000000.txt"
    )
    assert load_calibration(ours) == ideal == load_calibration(str(tmp_path / "stereo.yml"))

    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("nothing here\n")
    for path in (empty, empty / "notes.txt", tmp_path / "nope", tmp_path / "x.ini"):
        if path.suffix == ".ini":
            path.write_text("[x]\n")
        with pytest.raises(CalibrationError) as info:
            load_calibration(path)
        msg = str(info.value)
        assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
        if path.name != "nope":
            for want in ("calib.yaml", "left.yaml", "right.yaml", "calib.txt", "calib_cam_to_cam"):
                assert want in msg, msg
    # a ROS left.yaml without its right.yaml
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    left, right = _ideal_ros_files(lonely)
    right.unlink()
    with pytest.raises(CalibrationError, match=rf"^{re.escape(str(right))}: file: no such"):
        load_calibration(left)
    with pytest.raises(CalibrationError, match=rf"^{re.escape(str(right))}: file: no such"):
        load_calibration(lonely)
    # one camera_info under another name: say what it is
    single = tmp_path / "cam.yaml"
    single.write_text(left.read_text())
    with pytest.raises(CalibrationError, match=r"M1: missing.*ROS camera_info"):
        load_calibration(single)


# ----------------------------------------------------------------- bad files
def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


@pytest.mark.parametrize(
    ("edit", "field", "what"),
    [
        (("baseline=193.001\n", ""), "baseline", "missing"),
        (("baseline=193.001", "baseline=0"), "baseline", "positive"),
        (("baseline=193.001", "baseline=-5"), "baseline", "positive"),
        (("baseline=193.001", "baseline=0.193001"), "baseline", "millimetres"),
        (("baseline=193.001", "baseline=abc"), "baseline", "not a number"),
        (("doffs=124.343", "doffs=100"), "doffs", "contradicts"),
        (("cam0=[3979.911 0 1244.772; ", "cam0=["), "cam0", "3x3"),
        (("0 3979.911 1019.507; 0 0 1]\ncam1", "0 3979.911 1019.507 0 0 1]\ncam1"), "cam0", "3x3"),
        (("cam0=[3979.911 0", "cam0=[0 0"), "cam0", "positive"),
        (
            (
                "cam1=[3979.911 0 1369.115; 0 3979.911 1019.507",
                "cam1=[3979.911 0 1369.115; 0 3979.911 1020.5",
            ),
            "cam1",
            "rectified",
        ),
        (("width=2964", "width=2964.5"), "width", "integer"),
        (("height=1988\n", ""), "height", "missing"),
        (("ndisp=270", "ndisp=0"), "ndisp", "positive integer"),
        (("ndisp=270", "ndisp=270\nndisp=280"), "ndisp", "twice"),
        (("isint=0", "isint 0"), "line 8", "key="),
    ],
)
def test_bad_middlebury(tmp_path, edit, field, what):
    path = tmp_path / "calib.txt"
    path.write_text(_edit(MIDDLEBURY_MOTORCYCLE, *edit))
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{path}: {field}: "), msg
    assert re.search(what, msg), msg


@pytest.mark.parametrize(
    ("edit", "kw", "field", "what"),
    [
        (("P_rect_03:", "P_rect_13:"), {}, "P_rect_03", "missing"),
        (("2.729905e-03", ""), {}, "P_rect_03", "12 numbers"),
        (("3.395242e+02 0.000000e+00", "3.395242e+02 x"), {}, "P_rect_03", "not a number"),
        (("", ""), {"left": "03", "right": "02"}, "P_rect_02", "right of camera 03"),
        (("", ""), {"left": "02", "right": "02"}, "right", "same camera"),
        (("", ""), {"left": "2"}, "left", "two digits"),
        (("S_rect_03: 1.242000e+03", "S_rect_03: 1.240000e+03"), {}, "S_rect_03", "differs"),
        (("S_rect_02: 1.242000e+03", "S_rect_02: 1.242500e+03"), {}, "S_rect_02", "integer"),
        (
            ("-3.395242e+02 0.000000e+00 7.215377e+02", "-3.395242e+02 0.000000e+00 7.315377e+02"),
            {},
            "P_rect_03",
            "rectified pair",
        ),
        (("P_rect_02: 7.215377e+02", "P_rect_02: 0"), {}, "P_rect_02", "positive"),
    ],
)
def test_bad_kitti(tmp_path, edit, kw, field, what):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(_edit(KITTI_CAM_TO_CAM, *edit) if edit[0] else KITTI_CAM_TO_CAM)
    with pytest.raises(CalibrationError) as info:
        StereoCalibration.read_kitti(path, **kw)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{path}: {field}: "), msg
    assert re.search(what, msg), msg


@pytest.mark.parametrize(
    ("side", "override", "field", "what"),
    [
        ("left", {"K": np.zeros((3, 3))}, "camera_matrix", "positive"),
        ("left", {"K": np.eye(2)}, "camera_matrix", "rows x cols|3x3"),
        ("right", {"R": np.ones((3, 3))}, "rectification_matrix", "rotation"),
        (
            "right",
            {"P": np.hstack([ROS_K, [[ROS_F * ROS_B], [0], [0]]])},
            "projection_matrix",
            "negative",
        ),
        (
            "right",
            {"P": np.hstack([ROS_K, [[-ROS_F * 120.0], [0], [0]]])},
            "projection_matrix",
            "implausible",
        ),
        (
            "left",
            {"P": np.hstack([ROS_K, [[-ROS_F * ROS_B], [0], [0]]])},
            "projection_matrix",
            "swapped",
        ),
        ("right", {"size": (320, 240)}, "image_width", "differs"),
        (
            "left",
            {"model": "equidistant", "D": [0.1, 0.0, 0.0, 0.0]},
            "distortion_model",
            "not supported",
        ),
        ("left", {"D": [0.1, 0.0, 0.0]}, "distortion_coefficients", "vector"),
    ],
)
def test_bad_ros(tmp_path, side, override, field, what):
    left, right = _ideal_ros_files(tmp_path, **{side: override})
    with pytest.raises(CalibrationError) as info:
        StereoCalibration.read_ros_pair(left, right)
    msg = str(info.value)
    path = left if side == "left" else right
    assert "\n" not in msg and msg.startswith(f"{path}: {field}: "), msg
    assert re.search(what, msg), msg


@pytest.mark.parametrize(
    ("old", "new", "field", "what"),
    [
        ("camera_matrix:", "camera_matrx:", "camera_matrix", "missing"),
        ("image_width: 640", "image_width: 640.5", "image_width", "integer"),
        ("image_height: 480\n", "", "image_height", "missing"),
        (
            "  rows: 3\n  cols: 3\n  data: [525.0",
            "  rows: 3\n  cols: 2\n  data: [525.0",
            "camera_matrix",
            "rows x cols",
        ),
        ("data: [525.0", "data: ['a'", "camera_matrix", "element 0 is not a number"),
        ("camera_name: narrow_stereo/left\n", "K: [1, 2]\n", "camera_matrix", "twice"),
        ("image_width: 640", "image_width: 640\n---\nimage_width: 640", "file", "more than one"),
        ("image_width: 640", "image_width: [640", "file", "ROS camera_info"),
    ],
)
def test_bad_ros_yaml(tmp_path, old, new, field, what):
    left, _ = _ideal_ros_files(tmp_path)
    left.write_text(_edit(left.read_text(), old, new))
    with pytest.raises(CalibrationError) as info:
        load_calibration(tmp_path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{left}: {field}: "), msg
    assert re.search(what, msg), msg


def test_check_image_size():
    c = StereoCalibration.ideal(K, 0.12, SIZE)
    check_image_size(c, SIZE, "left/000000.png")
    with pytest.raises(CalibrationError) as info:
        check_image_size(c, (640, 480), "left/000000.png")
    msg = str(info.value)
    assert msg.startswith("left/000000.png: image_size: ") and "640x480" in msg and "320x240" in msg


# ----------------------------------------------------------------- Rectifier
def test_rectifier_identity_for_ideal_pairs():
    c = StereoCalibration.ideal(K, 0.12, SIZE)
    r = Rectifier(c)
    assert r.is_identity
    assert r.focal_px == pytest.approx(F, rel=1e-6) and r.baseline == pytest.approx(0.12)
    assert r.doffs == 0.0 and (r.cx, r.cy) == (pytest.approx(160.0), pytest.approx(119.0))
    assert r.Q is c.Q and r.image_size == SIZE
    left = np.zeros((240, 320, 3), np.uint8)
    right = np.ones((240, 320, 3), np.uint8)
    out = r.rectify(left, right)
    assert out[0] is left and out[1] is right
    with pytest.raises(CalibrationError, match=r"^right image: image_size: .*321x240.*320x240"):
        r.rectify(left, np.zeros((240, 321, 3), np.uint8))
    assert r.depth_from_disparity(12.0) == pytest.approx(F * 0.12 / 12.0, rel=1e-6)


def _texture(h, w, seed):
    """A smooth random texture (float32, ~0..1): features of a few pixels."""
    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 2.0)
    return (t - t.min()) / (t.max() - t.min())


def _raw_from_rectified(rect, M, D, R_i, P_i):
    """Warp a rectified image back into a raw (distorted, unrotated) camera image."""
    h, w = rect.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    rp = (
        cv2.undistortPoints(pts, M, D, R=R_i, P=P_i, criteria=crit)
        .reshape(h, w, 2)
        .astype(np.float32)
    )
    return cv2.remap(rect, rp[..., 0], rp[..., 1], cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def test_rectifier_aligns_rows_of_a_distorted_pair():
    c = _distorted_calib()
    r = Rectifier(c)
    assert not r.is_identity and r.doffs == pytest.approx(0.0, abs=1e-9)
    assert r.baseline == pytest.approx(c.baseline, rel=1e-9)
    w, h = c.image_size
    # a textured fronto-parallel plane at depth Z: in the rectified pair a constant disparity
    disp = 24
    Z = r.focal_px * r.baseline / disp
    assert r.depth_from_disparity(disp) == pytest.approx(Z)
    wide = _texture(h, w + disp, seed=3)
    left_rect, right_rect = wide[:, :w], wide[:, disp:]  # right(u) = left(u + d)
    raw_l = _raw_from_rectified(left_rect, c.M1, c.D1, c.R1, c.P1)
    raw_r = _raw_from_rectified(right_rect, c.M2, c.D2, c.R2, c.P2)
    out_l, out_r = r.rectify(raw_l, raw_r)
    assert out_l.shape == raw_l.shape and out_l.dtype == np.float32

    m = 40  # stay clear of the borders the warps leave undefined
    inner = (slice(m, h - m), slice(m, w - m - disp))
    assert np.abs(out_l - left_rect)[inner].mean() < 0.01
    assert np.abs(out_r - right_rect)[inner].mean() < 0.01

    def mismatch(a, b, dy):
        """Mean |a(u + d, v) - b(u, v + dy)|: 0 when corresponding points share a row."""
        return np.abs(np.roll(a, -disp, axis=1) - np.roll(b, -dy, axis=0))[inner].mean()

    errs = {dy: mismatch(out_l, out_r, dy) for dy in (-2, -1, 0, 1, 2)}
    assert min(errs, key=errs.get) == 0 and errs[0] < 0.25 * min(errs[1], errs[-1]), errs
    assert mismatch(raw_l, raw_r, 0) > 3 * errs[0]  # unrectified, rows do not correspond

    # uint8 images go through the same maps
    u8 = r.rectify((raw_l * 255).astype(np.uint8), (raw_r * 255).astype(np.uint8))
    assert u8[0].dtype == np.uint8 and u8[0].shape == (h, w)


def test_a_vertical_pair_is_refused():
    with pytest.raises(CalibrationError, match=r"^P2: vertical stereo"):
        StereoCalibration(K, np.zeros(5), K, np.zeros(5), np.eye(3), [-0.05, 0.2, 0.0], SIZE)
