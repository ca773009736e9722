"""The bad-input corpus of recorded datasets (``stereotrack process DATASET``): folders,
images, ``timestamps.csv``, ``ground_truth.csv`` and calibration files, each case with its
outcome.

Refused (exit 2, one line naming the file and the field, no estimates file): what makes the
whole dataset unusable or ambiguous (a missing side, a bad table, a bad calibration).
A bad-frame row (exit 0, that frame ``valid = 0`` with the reason, the others processed; with
``--strict`` refused): what spoils one frame (a missing partner, an unreadable image, a size
mismatch). Accepted: what a recording may well look like (extra columns, CRLF, a BOM, grey
or 16-bit images, non-numeric names). The images are 64x48 noise made here."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import StereoCalibration
from stereotrack.sim.cli import main

W, H, N = 64, 48, 3
K = np.array([[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A good dataset: N noise pairs, calib.yaml (B = 0.1 m), timestamps.csv."""
    d = tmp_path_factory.mktemp("dataset") / "good"
    (d / "left").mkdir(parents=True)
    (d / "right").mkdir()
    rng = np.random.default_rng(0)
    for i in range(N):
        img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
        cv2.imwrite(str(d / "left" / f"{i:06d}.png"), img)
        cv2.imwrite(str(d / "right" / f"{i:06d}.png"), np.roll(img, -4, axis=1))
    StereoCalibration.ideal(K, 0.1, (W, H)).write_opencv_yaml(d / "calib.yaml")
    (d / "timestamps.csv").write_text("frame,t\n" + "".join(f"{i},{i / 30}\n" for i in range(N)))
    return d


def write(rel: str, content: str | bytes):
    """An edit: write ``content`` to DATASET/rel."""

    def edit(d: Path) -> None:
        path = d / rel
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8", newline="")

    return edit


def remove(rel: str):
    def edit(d: Path) -> None:
        path = d / rel
        shutil.rmtree(path) if path.is_dir() else path.unlink()

    return edit


def image(rel: str, array: np.ndarray):
    return lambda d: cv2.imwrite(str(d / rel), array)


def both(*edits):
    def edit(d: Path) -> None:
        for e in edits:
            e(d)

    return edit


def calib_text(d: Path) -> str:
    return (d / "calib.yaml").read_text()


def calib_edit(old: str, new: str):
    """Replace ``old`` in calib.yaml by ``new`` (the case fails if ``old`` is not there)."""

    def edit(d: Path) -> None:
        text = calib_text(d)
        assert old in text, old
        (d / "calib.yaml").write_text(text.replace(old, new, 1))

    return edit


def _matrix_row(name: str, values: str):
    """calib.yaml's ``data`` of matrix ``name`` replaced by ``values``."""

    def edit(d: Path) -> None:
        text = calib_text(d)
        head, _, rest = text.partition(f"{name}: !!opencv-matrix")
        start = rest.index("data: [")
        end = rest.index("]", start)
        (d / "calib.yaml").write_text(f"{head}{name}: !!opencv-matrix{rest[:start]}data: "
                                       f"[{values}]{rest[end + 1:]}")  # fmt: skip

    return edit


MIDDLEBURY = (
    "cam0=[50 0 32; 0 50 24; 0 0 1]\ncam1=[50 0 32; 0 50 24; 0 0 1]\ndoffs=0\n"
    "baseline=100\nwidth=64\nheight=48\n"
)
ROS = (
    "image_width: 64\nimage_height: 48\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
    "  data: [50, 0, 32, 0, 50, 24, 0, 0, 1]\ndistortion_model: plumb_bob\n"
    "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
    "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    "projection_matrix:\n  rows: 3\n  cols: 4\n"
    "  data: [50, 0, 32, {tx}, 0, 50, 24, 0, 0, 0, 1, 0]\n"
)


def ros_pair(left_tx: str = "0", right_tx: str = "-5", right_extra: str = ""):
    """calib.yaml removed, a ROS camera_info pair in its place (right P[0,3] = -fx·B)."""

    def edit(d: Path) -> None:
        (d / "calib.yaml").unlink()
        (d / "left.yaml").write_text(ROS.format(tx=left_tx))
        (d / "right.yaml").write_text(ROS.format(tx=right_tx) + right_extra)

    return edit


def middlebury(text: str):
    def edit(d: Path) -> None:
        (d / "calib.yaml").unlink()
        (d / "calib.txt").write_text(text)

    return edit


TS = "timestamps.csv"
GT = "ground_truth.csv"
GT_HEAD = "frame,t,true_x,true_y\n"
NOISE = np.random.default_rng(1).integers(0, 255, (H, W, 3), dtype=np.uint8)

# (id, edit of the dataset, fragments of the one-line error; "{d}" is the dataset folder)
REFUSED = [
    ("no such dataset", lambda d: shutil.rmtree(d), ["{d}: no such dataset folder"]),
    (
        "no images at all",
        both(remove("left"), remove("right")),
        ["{d}: no images in left/ and right/"],
    ),
    ("no left folder", remove("left"), ["{d}/left: no such folder"]),
    ("no right folder", remove("right"), ["{d}/right: no such folder"]),
    (
        "an empty left folder",
        both(remove("left"), lambda d: (d / "left").mkdir()),
        ["{d}/left: no images in it"],
    ),
    (
        "left is a file",
        both(remove("left"), write("left", "x")),
        ["{d}/left: a file, not a folder"],
    ),
    (
        "only text files in right",
        both(remove("right"), lambda d: (d / "right").mkdir(), write("right/000000.txt", "x")),
        ["{d}/right: no images"],
    ),
    (
        "every image another size",
        lambda d: [cv2.imwrite(str(p), NOISE[:40, :60]) for p in sorted(d.glob("*/*.png"))],
        ["image_size: the images are 60x40 px but the calibration is for 64x48 px"],
    ),
    (
        "timestamps: nan",
        write(TS, "frame,t\n0,0\n1,nan\n2,0.1\n"),
        ["{d}/timestamps.csv: line 3: not a finite number"],
    ),
    (
        "timestamps: inf",
        write(TS, "frame,t\n0,0\n1,inf\n2,0.1\n"),
        ["{d}/timestamps.csv: line 3: not a finite number"],
    ),
    (
        "timestamps: -inf",
        write(TS, "frame,t\n0,-inf\n1,0\n2,0.1\n"),
        ["timestamps.csv: line 2: not a finite number"],
    ),
    (
        "timestamps: out of order",
        write(TS, "frame,t\n0,0.2\n1,0.1\n2,0.3\n"),
        ["timestamps.csv: t of frame 1 (0.1) is not after frame 0's (0.2)"],
    ),
    (
        "timestamps: equal times",
        write(TS, "frame,t\n0,0\n1,0.1\n2,0.1\n"),
        ["timestamps.csv: t of frame 2 (0.1) is not after"],
    ),
    (
        "timestamps: a frame twice",
        write(TS, "frame,t\n0,0\n1,0.1\n1,0.2\n2,0.3\n"),
        ["timestamps.csv: line 4: frame 1 listed twice"],
    ),
    ("timestamps: empty file", write(TS, ""), ["timestamps.csv: missing column(s) frame, t"]),
    (
        "timestamps: no t column",
        write(TS, "frame\n0\n1\n2\n"),
        ["timestamps.csv: missing column(s) t"],
    ),
    (
        "timestamps: semicolons",
        write(TS, "frame;t\n0;0\n"),
        ["timestamps.csv: missing column(s) frame, t"],
    ),
    (
        "timestamps: a word",
        write(TS, "frame,t\n0,zero\n"),
        ["timestamps.csv: line 2: not a number"],
    ),
    (
        "timestamps: a fractional frame",
        write(TS, "frame,t\n0.5,0\n"),
        ["timestamps.csv: line 2: not a number"],
    ),
    (
        "timestamps: a short row",
        write(TS, "frame,t\n0,0\n1\n2,0.2\n"),
        ["timestamps.csv: line 3: not a number"],
    ),
    (
        "timestamps: a long row",
        write(TS, "frame,t\n0,0,5\n1,0.1\n"),
        ["timestamps.csv: line 2: more cells than the 2 columns"],
    ),
    ("timestamps: a NUL byte", write(TS, "frame,t\n0,0\x00\n"), ["timestamps.csv: line 2"]),
    (
        "timestamps: binary",
        write(TS, bytes(range(256))),
        ["timestamps.csv: not a text CSV file (not UTF-8)"],
    ),
    (
        "timestamps: latin-1",
        write(TS, "frame,t,note\n0,0,caf\xe9\n".encode("latin-1")),
        ["timestamps.csv: not a text CSV file"],
    ),
    (
        "timestamps: a folder",
        both(remove(TS), lambda d: (d / TS).mkdir()),
        ["timestamps.csv: not a file"],
    ),
    (
        "truth: nan",
        write(GT, GT_HEAD + "0,0,nan,0\n"),
        ["{d}/ground_truth.csv: line 2: not a finite number"],
    ),
    (
        "truth: inf",
        write(GT, GT_HEAD + "0,0,1,inf\n"),
        ["ground_truth.csv: line 2: not a finite number"],
    ),
    (
        "truth: a missing column",
        write(GT, "frame,t,true_x\n0,0,1\n"),
        ["ground_truth.csv: missing column(s) true_y"],
    ),
    (
        "truth: a frame twice",
        write(GT, GT_HEAD + "0,0,1,0\n0,0,1,0\n"),
        ["ground_truth.csv: line 3: frame 0 listed twice"],
    ),
    (
        "truth: times out of order",
        write(GT, GT_HEAD + "0,0.2,1,0\n1,0.1,1,0\n"),
        ["ground_truth.csv: t of frame 1 (0.1) is not after"],
    ),
    ("truth: empty file", write(GT, ""), ["ground_truth.csv: missing column(s)"]),
    ("truth: words", write(GT, GT_HEAD + "0,0,a,b\n"), ["ground_truth.csv: line 2: not a number"]),
    (
        "truth: binary",
        write(GT, b"\xff\xfe\x00\x01" * 20),
        ["ground_truth.csv: not a text CSV file"],
    ),
    (
        "calibration: none",
        remove("calib.yaml"),
        ["{d}: calibration: no calibration in this folder"],
    ),
    (
        "calibration: empty",
        write("calib.yaml", ""),
        ["calib.yaml: file: not an OpenCV FileStorage"],
    ),
    ("calibration: binary", write("calib.yaml", b"\x00\xff" * 50), ["calib.yaml: file: "]),
    ("calibration: not YAML", write("calib.yaml", "%YAML:1.0\nM1: [unclosed\n"), ["calib.yaml: "]),
    (
        "calibration: no M1",
        calib_edit("M1: !!opencv-matrix", "M9: !!opencv-matrix"),
        ["calib.yaml: M1: missing"],
    ),
    (
        "calibration: no T",
        calib_edit("T: !!opencv-matrix", "Tx: !!opencv-matrix"),
        ["calib.yaml: T: missing"],
    ),
    (
        "calibration: M1 a number",
        calib_edit("M1: !!opencv-matrix", "M1: 3\nM1x: !!opencv-matrix"),
        ["calib.yaml: M1: not a matrix"],
    ),
    (
        "calibration: M1 with nan",
        _matrix_row("M1", "5.0e+01, 0., .nan, 0., 5.0e+01, 2.4e+01, 0., 0., 1."),
        ["calib.yaml: M1: contains non-finite values"],
    ),
    (
        "calibration: M1 of negative focal length",
        _matrix_row("M1", "-50., 0., 32., 0., 50., 24., 0., 0., 1."),
        ["calib.yaml: M1: focal lengths fx, fy must be positive"],
    ),
    (
        "calibration: a singular P1",
        _matrix_row("P1", "0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0."),
        ["calib.yaml: P1"],
    ),
    (
        "calibration: a negative P2 baseline",
        _matrix_row("P2", "50., 0., 32., 5., 0., 50., 24., 0., 0., 0., 1., 0."),
        ["calib.yaml: P2: rectified baseline", "must be positive"],
    ),
    (
        "calibration: T of the wrong sign",
        _matrix_row("T", "0.1, 0., 0."),
        ["calib.yaml: T: T[0] must be negative"],
    ),
    (
        "calibration: T in millimetres",
        _matrix_row("T", "-100., 0., 0."),
        ["calib.yaml: T: baseline |T| = 100 m is implausible"],
    ),
    (
        "calibration: R not a rotation",
        _matrix_row("R", "2., 0., 0., 0., 1., 0., 0., 0., 1."),
        ["calib.yaml: R: not a rotation matrix"],
    ),
    ("calibration: D of 3 values", calib_edit("cols: 5", "cols: 3"), ["calib.yaml: "]),
    (
        "calibration: ndisp 0",
        calib_edit("image_width:", "ndisp: 0\nimage_width:"),
        ["calib.yaml: ndisp: expected a positive integer, got 0"],
    ),
    (
        "calibration: ndisp -16",
        calib_edit("image_width:", "ndisp: -16\nimage_width:"),
        ["calib.yaml: ndisp: expected a positive integer"],
    ),
    (
        "calibration: ndisp 100000",
        calib_edit("image_width:", "ndisp: 100000\nimage_width:"),
        ["calib.yaml: ndisp: at most 1024 px, got 100000"],
    ),
    (
        "calibration: ndisp a word",
        calib_edit("image_width:", "ndisp: lots\nimage_width:"),
        ["calib.yaml: ndisp: not an integer"],
    ),
    (
        "calibration: width a float",
        calib_edit("image_width: 64", "image_width: 64.5"),
        ["calib.yaml: image_width: not an integer"],
    ),
    (
        "calibration: no image size",
        calib_edit("image_width: 64", "image_widht: 64"),
        ["calib.yaml: image_width: missing"],
    ),
    (
        "calibration: smaller than the block",
        both(
            calib_edit("image_width: 64", "image_width: 3"),
            calib_edit("image_height: 48", "image_height: 3"),
            lambda d: [cv2.imwrite(str(p), NOISE[:3, :3]) for p in sorted(d.glob("*/*.png"))],
        ),
        ["image_size: 3x3 px is smaller than the 5 px matching block"],
    ),
    (
        "ROS: no right.yaml",
        both(ros_pair(), remove("right.yaml")),
        ["right.yaml: file: no such calibration file"],
    ),
    (
        "ROS: right camera on the left",
        ros_pair(right_tx="5"),
        ["right.yaml: projection_matrix: P[0,3] = 5 must be negative"],
    ),
    (
        "ROS: left and right swapped",
        ros_pair(left_tx="-5", right_tx="0"),
        ["left.yaml: projection_matrix: P[0,3] and P[1,3] must be 0"],
    ),
    (
        "ROS: a baseline in millimetres",
        ros_pair(right_tx="-5000"),
        ["right.yaml: projection_matrix: baseline", "implausible"],
    ),
    (
        "ROS: a key given twice",
        ros_pair(right_extra="K: [50, 0, 32, 0, 50, 24, 0, 0, 1]\n"),
        ["right.yaml: camera_matrix: given twice"],
    ),
    (
        "ROS: a second document",
        ros_pair(right_extra="---\nimage_width: 64\n"),
        ["right.yaml: file: more than one YAML document"],
    ),
    (
        "ROS: an unknown distortion model",
        both(
            ros_pair(),
            lambda d: (d / "left.yaml").write_text(
                (d / "left.yaml").read_text().replace("plumb_bob", "fisheye")
            ),
        ),
        ["left.yaml: distortion_model: 'fisheye' is not supported"],
    ),
    (
        "ROS: rows x cols wrong",
        both(
            ros_pair(),
            lambda d: (d / "left.yaml").write_text(
                (d / "left.yaml").read_text().replace("rows: 3\n  cols: 4", "rows: 3\n  cols: 3")
            ),
        ),
        ["left.yaml: projection_matrix: rows x cols = 3x3 but data has 12 values"],
    ),
    (
        "Middlebury: baseline in metres",
        middlebury(MIDDLEBURY.replace("baseline=100", "baseline=0.1")),
        ["calib.txt: baseline: 0.1 mm is implausible"],
    ),
    (
        "Middlebury: a negative baseline",
        middlebury(MIDDLEBURY.replace("baseline=100", "baseline=-100")),
        ["calib.txt: baseline: must be positive"],
    ),
    (
        "Middlebury: no doffs",
        middlebury(MIDDLEBURY.replace("doffs=0\n", "")),
        ["calib.txt: doffs: missing"],
    ),
    (
        "Middlebury: ndisp 0",
        middlebury(MIDDLEBURY + "ndisp=0\n"),
        ["calib.txt: ndisp: expected a positive integer"],
    ),
    (
        "Middlebury: ndisp 100000",
        middlebury(MIDDLEBURY + "ndisp=100000\n"),
        ["calib.txt: ndisp: at most 1024 px"],
    ),
    (
        "Middlebury: cam0 not 3x3",
        middlebury(MIDDLEBURY.replace("cam0=[50 0 32; 0 50 24; 0 0 1]", "cam0=[50 0 32; 0 50 24]")),
        ["calib.txt: cam0: expected a 3x3 matrix"],
    ),
    (
        "Middlebury: a word",
        middlebury(MIDDLEBURY.replace("width=64", "width=sixty")),
        ["calib.txt: width: not a number"],
    ),
]

# (id, edit, {frame: reason fragment} of the bad-frame rows)
BAD_FRAMES = [
    ("a missing right image", remove("right/000001.png"), {1: "missing right image"}),
    ("a missing left image", remove("left/000002.png"), {2: "missing left image"}),
    ("an extra right image", image("right/000009.png", NOISE), {9: "missing left image"}),
    (
        "a truncated image",
        write("left/000001.png", b"\x89PNG\r\n\x1a\n garbage"),
        {1: "unreadable or truncated image"},
    ),
    ("an empty image file", write("right/000000.png", b""), {0: "unreadable or truncated image"}),
    ("text named .png", write("left/000002.png", "hello"), {2: "unreadable"}),
    (
        "a folder named .png",
        both(remove("left/000001.png"), lambda d: (d / "left/000001.png").mkdir()),
        {1: "unreadable"},
    ),
    (
        "one pair of two sizes",
        image("right/000001.png", NOISE[:40, :60]),
        {1: "size mismatch (left 64x48"},
    ),
    (
        "one pair of another size",
        both(image("right/000002.png", NOISE[:40, :60]), image("left/000002.png", NOISE[:40, :60])),
        {2: "contradicts the calibration's 64x48"},
    ),
]

# (id, edit, check of the rows or None)
ACCEPTED = [
    ("as recorded", lambda d: None, None),
    ("no timestamps", remove(TS), lambda rows: all(r["t"] == "nan" for r in rows)),
    ("timestamps with a header only", write(TS, "frame,t\n"), None),
    ("timestamps of some frames", write(TS, "frame,t\n0,0\n"), lambda rows: rows[1]["t"] == "nan"),
    ("timestamps of more frames", write(TS, "frame,t\n0,0\n1,0.1\n2,0.2\n3,0.3\n99,9\n"), None),
    ("timestamps: extra columns", write(TS, "frame,t,exposure\n0,0,1\n1,0.1,1\n2,0.2,1\n"), None),
    (
        "timestamps: columns swapped",
        write(TS, "t,frame\n0,0\n0.5,1\n1,2\n"),
        lambda rows: rows[1]["t"] == "0.5",
    ),
    ("timestamps: CRLF", write(TS, "frame,t\r\n0,0\r\n1,0.1\r\n2,0.2\r\n"), None),
    (
        "timestamps: a BOM",
        write(TS, "\ufeffframe,t\n0,0\n1,0.25\n2,0.5\n"),
        lambda rows: rows[1]["t"] == "0.25",
    ),
    (
        "timestamps: spaces after commas",
        write(TS, "frame, t\n0, 0\n1, 0.25\n2, 0.5\n"),
        lambda rows: rows[2]["t"] == "0.5",
    ),
    ("timestamps: quoted", write(TS, '"frame","t"\n"0","0"\n"1","0.1"\n"2","0.2"\n'), None),
    ("timestamps: negative times", write(TS, "frame,t\n0,-1\n1,-0.9\n2,-0.8\n"), None),
    ("timestamps: a blank line", write(TS, "frame,t\n0,0\n\n1,0.1\n2,0.2\n"), None),
    (
        "truth: the old column names",
        write(GT, "frame,t,target_x,target_y\n0,0,1,0\n1,0.1,1,0\n2,0.2,1,0\n"),
        lambda rows: "err_x" in rows[0],
    ),
    (
        "truth: of one frame",
        write(GT, GT_HEAD + "1,0.1,1.5,0\n"),
        lambda rows: rows[0]["err_x"] == "nan",
    ),
    ("grey images", image("left/000001.png", NOISE[:, :, 0]), None),
    ("16-bit images", image("left/000001.png", NOISE[:, :, 0].astype(np.uint16) * 256), None),
    ("RGBA images", image("left/000001.png", np.dstack([NOISE, NOISE[:, :, :1]])), None),
    (
        "names that are not numbers",
        lambda d: [p.rename(p.with_name("img_" + p.name)) for p in sorted(d.glob("*/*.png"))],
        lambda rows: [r["frame"] for r in rows] == ["0", "1", "2"],
    ),
    ("a ROS camera_info pair", ros_pair(), None),
    ("a Middlebury calib.txt", middlebury(MIDDLEBURY + "ndisp=17\n"), None),
]


def _dataset(template: Path, tmp_path: Path, edit) -> Path:
    d = tmp_path / "data"
    shutil.copytree(template, d)
    edit(d)
    return d


def test_the_corpus_has_its_size():
    assert len(REFUSED) + len(BAD_FRAMES) + len(ACCEPTED) >= 40


@pytest.mark.parametrize(
    ("edit", "fragments"), [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED]
)
def test_a_bad_dataset_is_refused(edit, fragments, template, tmp_path, refused):
    d = _dataset(template, tmp_path, edit)
    out = tmp_path / "est.csv"
    refused("process", d, "--out", out, fragments=[f.format(d=d) for f in fragments],
            absent=[out, tmp_path / "est.partial.csv"])  # fmt: skip


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    ("edit", "bad"), [c[1:] for c in BAD_FRAMES], ids=[c[0] for c in BAD_FRAMES]
)
def test_a_bad_frame_is_a_row_or_with_strict_an_error(edit, bad, template, tmp_path, capsys,
                                                      refused):  # fmt: skip
    d = _dataset(template, tmp_path, edit)
    out = tmp_path / "est.csv"
    assert main(["process", str(d), "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    rows = {int(r["frame"]): r for r in _rows(out)}
    for frame, reason in bad.items():
        assert rows[frame]["valid"] == "0" and reason in rows[frame]["reason"], rows[frame]
    assert all(r["reason"] for f, r in rows.items() if f not in bad)  # processed: a reason
    assert not any("missing" in r["reason"] for f, r in rows.items() if f not in bad)
    strict = tmp_path / "strict.csv"
    refused("process", d, "--out", strict, "--strict", fragments=[bad[min(bad)], "partial"],
            absent=[strict])  # fmt: skip


@pytest.mark.parametrize(("edit", "check"), [c[1:] for c in ACCEPTED], ids=[c[0] for c in ACCEPTED])
def test_an_odd_but_good_dataset_is_processed(edit, check, template, tmp_path, capsys):
    d = _dataset(template, tmp_path, edit)
    out = tmp_path / "est.csv"
    assert main(["process", str(d), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and f"wrote {out}" in captured.out
    rows = _rows(out)
    assert len(rows) == N and not any("missing" in r["reason"] for r in rows)
    if check is not None:
        assert check(rows), rows
