"""Dataset dumping (CONTRACT's recorded dataset layout) and overlays."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import StereoCalibration
from stereotrack.perception.dispio import read_disparity
from stereotrack.sim.output.frames import (
    FrameDumper,
    colorize_disparity,
    draw_overlay,
    mask_box,
    true_disparity,
)
from stereotrack.sim.worlds.camera import StereoFrame, StereoRig

RIG = StereoRig(width=64, height=48)
CALIB = StereoCalibration.ideal(RIG.K, RIG.baseline, (RIG.width, RIG.height))


def _frame(t: float, seed: int) -> StereoFrame:
    rng = np.random.default_rng(seed)
    h, w = RIG.height, RIG.width
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    left[:8, :8] = (255, 0, 0)  # pure red top-left: catches an RGB/BGR swap
    depth = np.full((h, w), np.inf, np.float32)
    depth[20:30, 10:40] = 2.5
    mask = np.zeros((h, w), bool)
    mask[20:30, 10:40] = True
    return StereoFrame(
        t=t,
        left=left,
        right=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
        depth=depth,
        mask=mask,
        T_world_left=np.eye(4),
    )


def _read_rgb(path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img[:, :, ::-1]


def test_dumper_writes_the_dataset_layout(tmp_path):
    out = tmp_path / "frames"
    frames = [_frame(0.1 * k, k) for k in range(3)]
    with FrameDumper(out, CALIB) as dumper:
        assert (out / "calib.yaml").is_file()  # written at once
        for k, fr in enumerate(frames):
            disp = true_disparity(fr, RIG)
            overlay = draw_overlay(
                fr, RIG, box=mask_box(fr.mask), estimate_px=(25.0, 24.6), text="2.50 m"
            )
            dumper.add(
                fr, k, (2.5 + k, -0.25 * k), overlay=overlay if k != 1 else None, disparity=disp
            )
            # flushed as it goes: the CSVs are complete after every add
            assert len((out / "ground_truth.csv").read_text().splitlines()) == k + 2
    for sub in ("left", "right", "disparity", "disparity_preview", "overlay"):
        assert (out / sub).is_dir()
    for k, fr in enumerate(frames):
        name = f"{k:06d}.png"
        assert np.array_equal(_read_rgb(out / "left" / name), fr.left)
        assert np.array_equal(_read_rgb(out / "right" / name), fr.right)
        disp = read_disparity(out / "disparity" / name)  # KITTI 16-bit: measurable
        truth = true_disparity(fr, RIG)
        assert disp.shape == fr.left.shape[:2]
        assert np.array_equal(np.isnan(disp), np.isnan(truth))
        ok = ~np.isnan(truth)
        assert np.abs(disp[ok] - truth[ok]).max() <= 0.5 / 256 + 1e-6
        preview = _read_rgb(out / "disparity_preview" / name)
        assert preview.shape[0] == fr.left.shape[0] and preview.shape[1] > fr.left.shape[1]
        assert not preview[0, 0].any() and preview[25, 20].any()  # invalid black, valid coloured
    assert (out / "overlay" / "000000.png").is_file()
    assert not (out / "overlay" / "000001.png").exists()
    assert np.array_equal(_read_rgb(out / "left" / "000000.png")[0, 0], [255, 0, 0])

    with open(out / "timestamps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["frame", "t"]
    assert [int(r["frame"]) for r in rows] == [0, 1, 2]
    assert [float(r["t"]) for r in rows] == [0.0, 0.1, 0.2]
    with open(out / "ground_truth.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["frame", "t", "true_x", "true_y"]  # trajectory.csv's names
    assert [(float(r["true_x"]), float(r["true_y"])) for r in rows] == [
        (2.5, 0.0),
        (3.5, -0.25),
        (4.5, -0.5),
    ]
    assert rows[1]["t"] == "0.1"  # '%.12g', not repr noise
    assert StereoCalibration.read_opencv_yaml(out / "calib.yaml") == CALIB


def test_dumper_rejects_bad_input(tmp_path):
    dumper = FrameDumper(tmp_path, CALIB)
    fr = _frame(0.0, 0)
    with pytest.raises(ValueError, match="uint8 RGB"):
        dumper.add(fr, 0, (1.0, 0.0), overlay=np.zeros((48, 64), np.uint8))
    with pytest.raises(ValueError, match=">= 0"):
        dumper.add(fr, -1, (1.0, 0.0))
    dumper.close()
    dumper.close()
    with pytest.raises(ValueError, match="closed"):
        dumper.add(fr, 1, (1.0, 0.0))


def test_true_disparity_and_helpers():
    fr = _frame(0.0, 1)
    d = true_disparity(fr, RIG)
    assert d.dtype == np.float32 and d.shape == (48, 64)
    assert np.isnan(d[0, 0])
    assert d[25, 20] == pytest.approx(RIG.fx * RIG.baseline / 2.5)
    assert mask_box(fr.mask) == (10, 20, 39, 29)
    assert mask_box(np.zeros((4, 4), bool)) is None and mask_box(None) is None
    c = colorize_disparity(np.array([[np.nan, 0.0, 5.0, 10.0, np.inf]]), max_disparity=10.0)
    assert c.shape == (1, 5, 3) and c.dtype == np.uint8
    assert not c[0, :2].any() and not c[0, 4].any() and c[0, 2].any()
    assert not np.array_equal(c[0, 2], c[0, 3])


def test_overlay_draws_box_cross_and_text():
    fr = _frame(0.0, 2)
    fr.left[:] = 128
    img = draw_overlay(fr, RIG, box=(10, 20, 39, 29), estimate_px=(50.2, 10.4), text="3.1 m")
    assert img.dtype == np.uint8 and img.shape == fr.left.shape
    assert (fr.left == 128).all()  # the frame is not drawn on
    assert np.array_equal(img[20, 25], [0, 255, 0])  # green box edge
    assert np.array_equal(img[10, 50], [255, 0, 0])  # red cross centre
    assert (img[:8, :20] != 128).any()  # text top-left
    assert np.array_equal(draw_overlay(fr, RIG), fr.left)
