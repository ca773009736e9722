"""`stereotrack calibrate` on chessboards rendered by the PyBullet rig (sim.worlds.boards).

The truth is the rig itself: its focal length, principal point and baseline. The baseline for
the RMS is OpenCV's own stereo_calib sample recipe, implemented here on the same images.
"""

from __future__ import annotations

import csv
import shutil

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import StereoCalibration, load_calibration
from stereotrack.perception.calib.chessboard import (
    ChessboardParams,
    calibrate_stereo,
    detect_corners,
    pair_images,
    parse_board,
)
from stereotrack.sim.cli import main
from stereotrack.sim.worlds.boards import ChessboardScene, board_object_points
from stereotrack.sim.worlds.camera import StereoRig

COLS, ROWS, SQUARE = 9, 6, 0.04


def _render_set(root, rig, n, seed, **pose):
    """n rendered pairs as left/leftNN.png, right/rightNN.png (file-name numbers pair them)."""
    (root / "left").mkdir(parents=True)
    (root / "right").mkdir()
    rng = np.random.default_rng(seed)
    renders = []
    with ChessboardScene(rig, COLS, ROWS, SQUARE) as scene:
        for k, r in enumerate(scene.pairs(n, rng, **pose)):
            cv2.imwrite(str(root / "left" / f"left{k:02d}.png"), r.left[:, :, ::-1])
            cv2.imwrite(str(root / "right" / f"right{k:02d}.png"), r.right[:, :, ::-1])
            renders.append(r)
    return renders


@pytest.fixture(scope="module")
def vga(tmp_path_factory):
    """13 pairs of 640×480 images of a 9×6-corner board, as OpenCV's own samples are."""
    rig = StereoRig(width=640, height=480)
    root = tmp_path_factory.mktemp("vga")
    return rig, root, _render_set(root, rig, 13, seed=7)


def sample_recipe_rms(pairs) -> tuple[float, int]:
    """OpenCV's samples/cpp/stereo_calib.cpp: findChessboardCorners (adaptive threshold,
    normalised; retried at 2× scale), cornerSubPix 11×11, initCameraMatrix2D, then
    stereoCalibrate with the sample's flags. Returns (RMS [px], pairs used)."""
    obj = np.array(
        [[k * SQUARE, j * SQUARE, 0] for j in range(ROWS) for k in range(COLS)], np.float32
    ).reshape(-1, 1, 3)
    left, right = [], []
    for pair in pairs:
        found = []
        for path in (pair.left, pair.right):
            img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            ok = False
            for scale in (1, 2):
                timg = img if scale == 1 else cv2.resize(img, None, fx=scale, fy=scale)
                ok, corners = cv2.findChessboardCorners(
                    timg,
                    (COLS, ROWS),
                    flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE,
                )
                if ok:
                    corners = corners / scale
                    break
            if not ok:
                break
            crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 0.01)
            found.append(cv2.cornerSubPix(img, corners, (11, 11), (-1, -1), crit))
        if len(found) == 2:
            left.append(found[0])
            right.append(found[1])
    size = (640, 480)
    objs = [obj] * len(left)
    M1 = cv2.initCameraMatrix2D(objs, left, size, 0)
    M2 = cv2.initCameraMatrix2D(objs, right, size, 0)
    flags = (
        cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_USE_INTRINSIC_GUESS
        | cv2.CALIB_SAME_FOCAL_LENGTH | cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_FIX_K3
        | cv2.CALIB_FIX_K4 | cv2.CALIB_FIX_K5
    )  # fmt: skip
    rms, *_ = cv2.stereoCalibrate(
        objs, left, right, M1, None, M2, None, size, flags=flags,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5),
    )  # fmt: skip
    return float(rms), len(left)


@pytest.mark.slow
def test_rendered_corners_land_on_the_rig_projection(vga):
    """The board renderer itself: detected corners sit on the rig's projection of the board
    (so the rig is the truth the calibration is compared with)."""
    rig, _, renders = vga
    obj = board_object_points(COLS, ROWS, SQUARE)
    T_right_left = np.eye(4)
    T_right_left[0, 3] = -rig.baseline
    errors = []
    for r in renders[:4]:
        for img, T in ((r.left, r.T_left_board), (r.right, T_right_left @ r.T_left_board)):
            truth = rig.project((T[:3, :3] @ obj.T).T + T[:3, 3])
            found = detect_corners(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), COLS, ROWS)
            assert found, "board not found"
            for corners in found.values():
                c = corners.reshape(-1, 2)
                e = min(np.abs(c - truth).max(), np.abs(c[::-1] - truth).max())
                errors.append(e)
    assert max(errors) < 0.6  # px, worst corner of any image (read noise 1.5 grey levels)


@pytest.mark.slow
def test_calibrate_recovers_the_rig_and_beats_the_sample_recipe(vga, tmp_path, capsys):
    rig, root, _ = vga
    out = tmp_path / "cal" / "calib.yaml"
    out.parent.mkdir()  # a missing folder is refused (bad input), not made
    assert main(["calibrate", str(root / "left"), str(root / "right" / "*.png"), "--board",
                 "9x6", "--square", str(SQUARE), "--out", str(out), "--plot"]) == 0  # fmt: skip
    report = capsys.readouterr().out
    assert "RMS reprojection error" in report and "pairs used" in report
    calib = load_calibration(out)
    for M in (calib.M1, calib.M2):
        for got, want in ((M[0, 0], rig.fx), (M[1, 1], rig.fy), (M[0, 2], rig.cx),
                          (M[1, 2], rig.cy)):  # fmt: skip
            assert got == pytest.approx(want, rel=0.005)
    assert calib.baseline == pytest.approx(rig.baseline, rel=0.005)
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    rms = fs.getNode("rms").real()
    epi = fs.getNode("epipolar_error").real()
    used = int(fs.getNode("pairs_used").real())
    fs.release()
    sample_rms, sample_used = sample_recipe_rms(pair_images(root / "left", root / "right")[0])
    assert sample_used == 13
    assert used >= 10
    assert rms < sample_rms
    assert 0 < epi < 0.2  # px: rectified rows agree
    # the ROS camera_info pair beside it is the same calibration
    ros = load_calibration(out.parent / "left.yaml")
    for name in ("M1", "D1", "M2", "D2", "R1", "R2", "P1", "P2"):
        assert np.allclose(getattr(ros, name), getattr(calib, name), rtol=0, atol=1e-9)
    assert np.allclose(ros.T, calib.T, atol=1e-9)
    assert (out.parent / "calib_errors.png").is_file()
    assert (out.parent / "calib_rectified.png").is_file()


@pytest.mark.slow
def test_an_inconsistent_pair_is_dropped_and_reported(vga, tmp_path):
    """A pair whose right image shows the board at another pose: both images have a board,
    the stereo geometry contradicts the rest, so it is dropped (and named)."""
    _, root, _ = vga
    data = tmp_path / "set"
    shutil.copytree(root, data)
    shutil.copy(data / "right" / "right03.png", data / "right" / "right13.png")
    shutil.copy(data / "left" / "left05.png", data / "left" / "left13.png")
    pairs, unmatched = pair_images(data / "left", data / "right")
    assert len(pairs) == 14 and unmatched == 0
    result = calibrate_stereo(pairs, ChessboardParams(cols=COLS, rows=ROWS, square=SQUARE))
    assert [p.name for p in result.dropped] == ["0013"]
    assert len(result.used) == 13
    assert "0013" in result.report()


@pytest.fixture(scope="module")
def qvga_calibration(tmp_path_factory):
    """A calibration of the default run's rig (320×240) from 25 rendered pairs."""
    rig = StereoRig(width=320, height=240)
    root = tmp_path_factory.mktemp("qvga")
    _render_set(root, rig, 25, seed=12, fill=(0.5, 0.9))
    out = root / "cal" / "calib.yaml"
    out.parent.mkdir()
    assert main(["calibrate", str(root / "left"), str(root / "right"), "--board", "9x6",
                 "--square", str(SQUARE), "--out", str(out)]) == 0  # fmt: skip
    return load_calibration(out)


def _errors(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["valid"] == "1"]
    e = np.array([[float(r["err_x"]), float(r["err_y"])] for r in rows])
    return len(rows), float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.mark.slow
def test_a_dataset_processes_with_the_calibration_as_with_the_truth(
    qvga_calibration, tmp_path, proxy
):
    run = tmp_path / "run"
    assert main(["run", "follow_circle", *proxy, "--duration", "2", "--dump-images", "--out",
                 str(run), "--no-plots"]) == 0  # fmt: skip
    truth = load_calibration(run / "frames")
    cal = qvga_calibration
    mounted = StereoCalibration(
        M1=cal.M1, D1=cal.D1, M2=cal.M2, D2=cal.D2, R=cal.R, T=cal.T, image_size=cal.image_size,
        T_robot_cam=truth.T_robot_cam, ndisp=truth.ndisp,
    )  # fmt: skip
    mounted.write_opencv_yaml(tmp_path / "calibrated.yaml")
    assert main(["process", str(run / "frames"), "--out", str(tmp_path / "true.csv")]) == 0
    assert main(["process", str(run / "frames"), "--calib", str(tmp_path / "calibrated.yaml"),
                 "--out", str(tmp_path / "cal.csv")]) == 0  # fmt: skip
    n_true, rms_true = _errors(tmp_path / "true.csv")
    n_cal, rms_cal = _errors(tmp_path / "cal.csv")
    assert n_cal == n_true == 60
    assert rms_cal < rms_true + 0.01  # m: within a centimetre of the true calibration's


def _subset(root, dest, n):
    (dest / "l").mkdir(parents=True)
    (dest / "r").mkdir()
    for k in range(n):
        shutil.copy(root / "left" / f"left{k:02d}.png", dest / "l" / f"{k}.png")
        shutil.copy(root / "right" / f"right{k:02d}.png", dest / "r" / f"{k}.png")
    return str(dest / "l"), str(dest / "r")


@pytest.mark.slow
def test_calibrate_bad_input_exits_2(vga, tmp_path, capsys):
    _, root, _ = vga
    few = _subset(root, tmp_path / "few", 4)
    five = _subset(root, tmp_path / "five", 5)
    odd = _subset(root, tmp_path / "odd", 5)
    img = cv2.imread(str(tmp_path / "odd" / "r" / "2.png"))
    cv2.imwrite(str(tmp_path / "odd" / "r" / "2.png"), cv2.resize(img, (320, 240)))
    cases = [
        ([*few, "--board", "9x6"], "need at least 5"),
        ([*five, "--board", "8x6"], "--board 8x6"),
        ([*five, "--board", "9by6"], "COLSxROWS"),
        ([str(tmp_path / "none"), five[1], "--board", "9x6"], "no images"),
        ([*odd, "--board", "9x6"], "2.png: image size 320x240"),
    ]
    for args, message in cases:
        out = tmp_path / "out.yaml"
        code = main(["calibrate", *args, "--square", "0.04", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2, args
        assert message in err and err.count("\n") == 1, err
        assert not out.exists()


def test_parse_board_and_pairing(tmp_path):
    assert parse_board("9x6") == (9, 6) and parse_board(" 7 X 5 ") == (7, 5)
    with pytest.raises(ValueError):
        parse_board("1x6")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for name in ("left1.png", "left2.png", "left10.png"):
        (tmp_path / "a" / name).write_bytes(b"")
    for name in ("right10.png", "right2.png", "right3.png"):
        (tmp_path / "b" / name).write_bytes(b"")
    pairs, unmatched = pair_images(tmp_path / "a", tmp_path / "b")
    assert [(p.left.name, p.right.name) for p in pairs] == [
        ("left2.png", "right2.png"),
        ("left10.png", "right10.png"),
    ]
    assert unmatched == 2
