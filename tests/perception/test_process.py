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


def test_process_prints_its_accuracy_against_the_ground_truth(live_run, tmp_path, capsys):
    """With ground_truth.csv, `process` ends with a line of accuracy figures; on the live run's
    own frames they are the figures the run measured in the loop (its summary.json, folded
    step by step by the runner, not from the offline rows)."""
    import json
    import re

    assert run_cli("process", live_run / "frames", "--out", tmp_path / "est.csv") == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith("against ground_truth.csv (60 valid frames): "), line
    got = dict(re.findall(r"(range bias|range RMSE|bearing RMSE) ([-+\d.e]+)", line))
    live = json.loads((live_run / "summary.json").read_text())["perception"]
    assert float(got["range bias"]) == pytest.approx(live["range_bias"], rel=1e-3)
    assert float(got["range RMSE"]) == pytest.approx(live["range_rmse"], rel=1e-3)
    assert float(got["bearing RMSE"]) == pytest.approx(live["bearing_rmse_deg"], rel=1e-3)
    # without ground truth, no accuracy line
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    (data / "ground_truth.csv").unlink()
    assert run_cli("process", data, "--out", tmp_path / "no_gt.csv") == 0
    assert "ground_truth" not in capsys.readouterr().out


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
    # stopped at frame 3: the rows before it, under a name that says the output is partial
    assert not (tmp_path / "strict.csv").exists() and "strict.partial.csv" in err
    assert [int(r["frame"]) for r in rows(tmp_path / "strict.partial.csv")] == [0, 1, 2]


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


TIMESTAMP_CASES = {
    "nan": ("frame,t\n0,0.0\n1,nan\n", "line 3: not a finite number"),
    "inf": ("frame,t\n0,0.0\n1,inf\n", "line 3: not a finite number"),
    "duplicate frame": ("frame,t\n0,0.0\n1,0.1\n1,0.2\n", "line 4: frame 1 listed twice"),
    "out of order": ("frame,t\n0,0.2\n1,0.1\n", "t of frame 1 (0.1) is not after frame 0's"),
    "equal times": ("frame,t\n0,0.1\n1,0.1\n", "t of frame 1 (0.1) is not after frame 0's"),
    "binary": (b"\xff\xfe\x00\x01" * 40, "not a text CSV file"),
    "no t column": ("frame,time\n0,0.0\n", "missing column(s) t"),
    "word": ("frame,t\n0,zero\n", "line 2: not a number"),
}


@pytest.mark.parametrize("case", sorted(TIMESTAMP_CASES))
def test_bad_timestamps_are_refused_naming_the_file(case, live_run, tmp_path, capsys):
    """A dataset's timestamps.csv must be finite, one row per frame, rising with the frame."""
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    content, want = TIMESTAMP_CASES[case]
    path = data / "timestamps.csv"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    assert run_cli("process", data, "--out", tmp_path / "e.csv") == 2
    err = capsys.readouterr().err
    assert f"{path}: " in err and want in err and err.count("\n") == 1, err
    assert not (tmp_path / "e.csv").exists()


def test_binary_ground_truth_is_refused(live_run, tmp_path, capsys):
    data = tmp_path / "frames"
    shutil.copytree(live_run / "frames", data)
    (data / "ground_truth.csv").write_bytes(b"\x89PNG\r\n\x1a\n\xff" * 30)
    assert run_cli("process", data, "--out", tmp_path / "e.csv") == 2
    err = capsys.readouterr().err
    assert "ground_truth.csv: not a text CSV file" in err and err.count("\n") == 1


def test_a_run_folder_points_at_its_frames(live_run, tmp_path, capsys):
    assert run_cli("process", live_run, "--out", tmp_path / "e.csv") == 2
    assert "process that folder" in capsys.readouterr().err


@pytest.mark.parametrize("n", ["0", "-16", "100000", "1025", "x"])
def test_disparity_range_out_of_bounds_is_refused(n, motorcycle, tmp_path, capsys):
    root, _ = motorcycle
    assert run_cli("disparity", root / "im0.png", root / "im1.png", "--num-disparities", n,
                   "--out", tmp_path / "d.npy") == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "--num-disparities" in err and err.count("\n") == 1
    assert not (tmp_path / "d.npy").exists()


def test_calibration_problems_name_the_file(live_run, tmp_path, capsys):
    """A calibration that parses but cannot be a horizontal pair (B <= 0, singular P1, an
    ndisp no matcher takes) is refused with the file named."""
    text = (live_run / "frames" / "calib.yaml").read_text()
    p2 = text.index("P2:")
    data = text.index("data:", p2)
    row = text[data : text.index("]", data)]
    f_b = row.split(",")[3].strip()
    bad = {
        "baseline": text[:data] + row.replace(f_b, f_b.lstrip("-"), 1) + text[data + len(row) :],
        "ndisp": text.replace("ndisp: 64", "ndisp: 5000"),
    }
    for name, content in bad.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(content)
        assert run_cli("process", live_run / "frames", "--calib", path,
                       "--out", tmp_path / "e.csv") == 2  # fmt: skip
        err = capsys.readouterr().err
        assert err.startswith(f"stereotrack: error: {path}: ") and err.count("\n") == 1, err


@pytest.mark.parametrize("case", ["missing folder", "file as folder", "folder as file"])
def test_an_output_path_that_cannot_be_written_is_refused_first(case, live_run, tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    for name in ("dir.csv", "dir.npy"):
        (tmp_path / name).mkdir()
    where = {"missing folder": tmp_path / "nope", "file as folder": a_file,
             "folder as file": tmp_path}[case]  # fmt: skip
    want = {"missing folder": "does not exist", "file as folder": "is not a folder",
            "folder as file": "is a folder"}[case]  # fmt: skip
    frames = live_run / "frames"
    for args in (["process", frames, "--out", where / "dir.csv"],
                 ["disparity", frames / "left" / "000000.png", frames / "right" / "000000.png",
                  "--out", where / "dir.npy"]):  # fmt: skip
        assert run_cli(*args) == 2
        err = capsys.readouterr().err
        assert err.startswith("stereotrack: error: --out ") and want in err, err
        assert err.count("\n") == 1
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.rglob("*.partial.csv"))
