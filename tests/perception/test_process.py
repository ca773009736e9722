"""Offline processing of recorded datasets (`stereotrack process`) and `stereotrack disparity`."""

import csv
import shutil

import cv2
import numpy as np
import pytest

from stereotrack.perception.dispio import read_disparity
from stereotrack.sim.cli import main


def run_cli(*args):
    return main([str(a) for a in args])


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def live_run(tmp_path_factory, proxy):
    out = tmp_path_factory.mktemp("live") / "run"
    assert run_cli("run", "follow_circle", *proxy, "--duration", 2, "--dump-images",
                   "--out", out, "--no-plots") == 0  # fmt: skip
    return out


def test_offline_reproduces_the_live_estimates(live_run, tmp_path, capsys):
    est = tmp_path / "est.csv"
    assert run_cli("process", live_run / "frames", "--out", est) == 0
    assert "60 frames: 60 valid" in capsys.readouterr().out
    offline = rows(est)
    live = rows(live_run / "trajectory.csv")[::4]  # the camera runs at 1/4 of the control rate
    assert len(offline) == len(live) == 60
    for o, li in zip(offline, live, strict=True):
        assert abs(float(o["est_x"]) - float(li["est_x"])) <= 1e-9
        assert abs(float(o["est_y"]) - float(li["est_y"])) <= 1e-9
        assert abs(float(o["err_x"]) - (float(li["est_x"]) - float(li["true_x"]))) <= 1e-9
    assert {"frame", "t", "est_x", "est_y", "range", "bearing", "valid", "reason", "n_pixels",
            "sigma_range", "err_x", "err_y"} <= set(offline[0])  # fmt: skip


def test_bad_frames_are_skipped_with_a_reason(live_run, tmp_path, capsys):
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    (data / "right" / "000003.png").unlink()  # missing partner
    truncated = data / "left" / "000005.png"
    truncated.write_bytes(truncated.read_bytes()[:200])
    small = cv2.imread(str(data / "left" / "000007.png"))
    cv2.imwrite(str(data / "left" / "000007.png"), small[:100, :100])  # size mismatch
    est = tmp_path / "est.csv"
    assert run_cli("process", data, "--out", est) == 0
    assert "3 bad frames skipped" in capsys.readouterr().out
    out = {int(r["frame"]): r for r in rows(est)}
    assert len(out) == 60
    assert out[3]["valid"] == "0" and "missing right image" in out[3]["reason"]
    assert out[5]["valid"] == "0" and "unreadable" in out[5]["reason"]
    assert out[7]["valid"] == "0" and "size" in out[7]["reason"]
    assert out[10]["valid"] == "1"
    assert run_cli("process", data, "--out", tmp_path / "strict.csv", "--strict") == 2
    err = capsys.readouterr().err
    assert "missing right image" in err and err.count("\n") == 1


def test_bad_calibration_exits_2(live_run, tmp_path, capsys):
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    text = (data / "calib.yaml").read_text()
    (data / "calib.yaml").write_text(text.replace("T: !!opencv-matrix", "Tx: !!opencv-matrix"))
    assert run_cli("process", data, "--out", tmp_path / "e.csv") == 2
    err = capsys.readouterr().err
    assert "calib.yaml" in err and "T" in err and err.count("\n") == 1


def test_calibration_contradicting_the_images_exits_2(live_run, tmp_path, capsys):
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    text = (data / "calib.yaml").read_text()
    (data / "calib.yaml").write_text(text.replace("image_width: 320", "image_width: 640"))
    assert run_cli("process", data, "--out", tmp_path / "e.csv") == 2
    err = capsys.readouterr().err
    assert "640" in err and "320" in err and err.count("\n") == 1
    assert not (tmp_path / "e.csv").exists()


def test_oracle_offline_uses_the_dumped_masks(live_run, tmp_path, capsys):
    est = tmp_path / "o.csv"
    assert run_cli("process", live_run / "frames", "--detector", "oracle", "--out", est) == 0
    assert all(r["detector"] == "oracle" and r["valid"] == "1" for r in rows(est))
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    shutil.rmtree(data / "mask")
    assert run_cli("process", data, "--detector", "oracle", "--out", tmp_path / "x.csv") == 2
    assert "mask" in capsys.readouterr().err


@pytest.fixture(scope="module")
def motorcycle(tmp_path_factory):
    """Middlebury 2014 Motorcycle at quarter size (scikit-image ships it), with a Middlebury
    calib.txt scaled to it (focal, principal points, doffs ÷ 4; baseline in mm unchanged)."""
    skdata = pytest.importorskip("skimage.data")
    left, right, gt = skdata.stereo_motorcycle()
    root = tmp_path_factory.mktemp("mb")
    cv2.imwrite(str(root / "im0.png"), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(root / "im1.png"), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    h, w = left.shape[:2]
    f, cx0, cx1, cy = 3979.911 / 4, 1244.772 / 4, 1369.115 / 4, 1019.507 / 4
    (root / "calib.txt").write_text(
        f"cam0=[{f} 0 {cx0}; 0 {f} {cy}; 0 0 1]\ncam1=[{f} 0 {cx1}; 0 {f} {cy}; 0 0 1]\n"
        f"doffs={cx1 - cx0}\nbaseline=193.001\nwidth={w}\nheight={h}\nndisp=72\n"
    )
    return root, gt


@pytest.mark.parametrize("suffix", [".pfm", ".npy", ".png"])
def test_disparity_command_honours_ndisp(motorcycle, tmp_path, suffix):
    root, gt = motorcycle
    out = tmp_path / f"d{suffix}"
    assert run_cli("disparity", root / "im0.png", root / "im1.png", "--calib",
                   root / "calib.txt", "--matcher", "sgbm", "--out", out) == 0  # fmt: skip
    d = read_disparity(out)
    assert d.dtype == np.float32 and d.shape == gt.shape
    valid = np.isfinite(d)
    assert valid.mean() > 0.7 and np.nanmax(d) <= 80  # ndisp 72 → 80 disparities (×16)
    known = valid & np.isfinite(gt)
    bad2 = np.mean(np.abs(d[known] - gt[known]) > 2.0)
    assert bad2 < 0.25


def test_disparity_command_bad_input(motorcycle, tmp_path, capsys):
    root, _ = motorcycle
    assert run_cli("disparity", root / "im0.png", root / "nope.png", "--out",
                   tmp_path / "d.pfm") == 2  # fmt: skip
    assert "nope.png" in capsys.readouterr().err
    assert run_cli("disparity", root / "im0.png", root / "im1.png", "--out",
                   tmp_path / "d.tiff") == 2  # fmt: skip
    assert not (tmp_path / "d.tiff").exists()
