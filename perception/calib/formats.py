"""The calibration files users have: readers for four formats and the OpenCV YAML writer.

- OpenCV FileStorage YAML/XML (``M1 D1 M2 D2 R T`` ...), T in metres — what
  :meth:`.StereoCalibration.write_opencv_yaml` writes and recorded datasets hold.
- A pair of ROS ``camera_info`` YAML files (the ``camera_calibration`` form, ``rostopic echo``
  and ``ros2 topic echo`` output), P in pixels with the right ``P[0,3] = -fx·B``, B in metres.
- Middlebury ``calib.txt``, baseline in millimetres.
- KITTI ``calib_cam_to_cam.txt``, ``P_rect_xx[0,3] = fx·t_x`` [px·m].

Each reader converts to the conventions of :class:`.StereoCalibration` (T in metres,
``X_right = R·X_left + T``) and builds its result with the ``make`` it is given (the class
itself, so that this module need not import the model); the units and keys are documented on
the ``StereoCalibration.read_*`` methods. Errors are :class:`.CalibrationError` with one line
``"<file>: <field>: <problem>"``. The helpers at the end tell the formats apart for
:func:`.load_calibration`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from stereotrack.perception.calib.checks import (
    DIST_LENGTHS,
    MAX_BASELINE_M,
    RECT_FIELDS,
    CalibrationError,
    check_camera_matrix,
    check_matrix,
    check_vector,
    one_line,
)
from stereotrack.perception.calib.geometry import already_rectified, q_matrix

C = TypeVar("C")

# Middlebury baselines are tens to hundreds of millimetres; under 1 mm is a file in metres.
_MIN_MIDDLEBURY_BASELINE_MM = 1.0


# --------------------------------------------------------------------- files
def read_text(path: Path) -> str:
    """The UTF-8 text of a calibration file; CalibrationError naming the file otherwise."""
    if not path.is_file():
        raise CalibrationError(f"{path}: file: no such calibration file")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise CalibrationError(f"{path}: file: not a text file") from None
    except OSError as exc:
        raise CalibrationError(f"{path}: file: cannot be read ({one_line(exc)})") from None


def open_filestorage(path: Path, text: str | None = None, what: str = "") -> cv2.FileStorage:
    """Open ``path`` (or ``text`` read from it) with ``cv2.FileStorage`` for reading."""
    what = what or "an OpenCV FileStorage YAML/XML file"
    try:
        if text is None:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        else:
            fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:  # a parse error surfaces as SystemError
        cause = exc.__cause__ if isinstance(exc.__cause__, cv2.error) else exc
        msg = str(cause).split(" error: ", 1)[-1]  # drop OpenCV's source-file prefix
        raise CalibrationError(f"{path}: file: not {what} ({one_line(msg)})") from None
    if not fs.isOpened():
        raise CalibrationError(f"{path}: file: not {what}")
    return fs


def present(node: cv2.FileNode) -> bool:
    """Whether a FileStorage node exists and holds a value."""
    return not (node.empty() or node.isNone())


# --------------------------------------------------------------------- OpenCV FileStorage
def write_opencv_yaml(
    calib: Any, path: str | os.PathLike, extra: dict[str, int | float] | None = None
) -> None:
    """The writer behind :meth:`.StereoCalibration.write_opencv_yaml` (documented there)."""
    path = Path(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise OSError(f"{path}: cannot open for writing")
    try:
        fs.writeComment("stereotrack stereo calibration; T in metres, X_right = R X_left + T")
        fs.write("M1", np.asarray(calib.M1))
        fs.write("D1", np.asarray(calib.D1).reshape(1, -1))
        fs.write("M2", np.asarray(calib.M2))
        fs.write("D2", np.asarray(calib.D2).reshape(1, -1))
        fs.write("R", np.asarray(calib.R))
        fs.write("T", np.asarray(calib.T).reshape(3, 1))
        for n in RECT_FIELDS:
            fs.write(n, np.asarray(getattr(calib, n)))
        fs.write("image_width", int(calib.image_size[0]))
        fs.write("image_height", int(calib.image_size[1]))
        if calib.ndisp is not None:
            fs.write("ndisp", int(calib.ndisp))
        if calib.T_robot_cam is not None:
            fs.writeComment("T_robot_cam: X_robot = T_robot_cam (X_left_camera, 1), metres")
            fs.write("T_robot_cam", np.asarray(calib.T_robot_cam))
        for key, value in (extra or {}).items():
            fs.write(key, value)
    finally:
        fs.release()


def read_opencv_yaml(
    make: Callable[..., C], path: str | os.PathLike, image_size: tuple[int, int] | None = None
) -> C:
    """The reader behind :meth:`.StereoCalibration.read_opencv_yaml` (documented there)."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: file: no such calibration file")
    fs = open_filestorage(path)
    try:
        values: dict[str, object] = {}
        for name in ("M1", "D1", "M2", "D2", "R", "T", *RECT_FIELDS, "T_robot_cam"):
            node = fs.getNode(name)
            if node.empty() or node.isNone():
                if name in RECT_FIELDS or name == "T_robot_cam":
                    continue
                raise CalibrationError(f"{path}: {name}: missing")
            try:
                m = node.mat() if node.isMap() else None
            except cv2.error:
                m = None
            if m is None:
                raise CalibrationError(f"{path}: {name}: not a matrix (!!opencv-matrix)")
            values[name] = m
        size = []
        for i, name in enumerate(("image_width", "image_height")):
            node = fs.getNode(name)
            if node.empty() or node.isNone():
                if image_size is None:
                    raise CalibrationError(f"{path}: {name}: missing")
                size.append(image_size[i])
                continue
            if not node.isInt():
                raise CalibrationError(f"{path}: {name}: not an integer")
            size.append(int(node.real()))
        node = fs.getNode("ndisp")
        if present(node):
            if not node.isInt():
                raise CalibrationError(f"{path}: ndisp: not an integer")
            values["ndisp"] = int(node.real())
    finally:
        fs.release()
    try:
        return make(image_size=(size[0], size[1]), **values)  # type: ignore[arg-type]
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


# --------------------------------------------------------------------- ROS camera_info
def read_ros_pair(
    make: Callable[..., C], left_yaml: str | os.PathLike, right_yaml: str | os.PathLike
) -> C:
    """The reader behind :meth:`.StereoCalibration.read_ros_pair` (documented there)."""
    left, right = Path(left_yaml), Path(right_yaml)
    return ros_pair_from_cameras(make, _read_ros_camera(left), _read_ros_camera(right), left, right)


def read_camera_info(make: Callable[..., C], left: dict, right: dict, labels: tuple[str, str]) -> C:
    """The reader behind :meth:`.StereoCalibration.from_camera_info` (documented there)."""
    cams = []
    for label, fields_ in zip(labels, (left, right), strict=True):
        try:
            cams.append(ros_camera(
                int(fields_["width"]), int(fields_["height"]),
                {k: np.asarray(fields_[k], dtype=np.float64).ravel() for k in "KDRP"},
                str(fields_.get("distortion_model") or ""),
                {"width": "width", "height": "height", "K": "K", "D": "D", "R": "R", "P": "P"},
            ))  # fmt: skip
        except CalibrationError as exc:
            raise CalibrationError(f"{label}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{label}: not a CameraInfo ({one_line(exc)})") from None
    return ros_pair_from_cameras(make, cams[0], cams[1], labels[0], labels[1])


def ros_pair_from_cameras(make: Callable[..., C], l_cam: dict, r_cam: dict, left, right) -> C:
    """The pair from two validated ROS cameras (:func:`ros_camera`); ``left``, ``right`` name
    the sources in errors."""
    left_name = getattr(left, "name", left)
    if l_cam["size"] != r_cam["size"]:
        lw, lh = l_cam["size"]
        rw, rh = r_cam["size"]
        raise CalibrationError(
            f"{right}: {r_cam['names']['width']}: image size {rw}x{rh} differs from "
            f"{left_name}'s {lw}x{lh}"
        )
    P1, P2 = l_cam["P"], r_cam["P"]
    if np.any(P1[:2, 3] != 0):
        raise CalibrationError(
            f"{left}: {l_cam['names']['P']}: P[0,3] and P[1,3] must be 0 for the left camera "
            f"(got {P1[0, 3]:g}, {P1[1, 3]:g}; are left and right swapped?)"
        )
    pname = r_cam["names"]["P"]
    B = -float(P2[0, 3]) / float(P2[0, 0])
    if not B > 0:
        raise CalibrationError(
            f"{right}: {pname}: P[0,3] = {P2[0, 3]:g} must be negative (ROS: P[0,3] = -fx·B "
            "for the right camera, B > 0 in metres)"
        )
    if abs(P2[1, 3]) > abs(P2[0, 3]):
        raise CalibrationError(
            f"{right}: {pname}: vertical stereo (|P[1,3]| > |P[0,3]|) is not supported"
        )
    if B > MAX_BASELINE_M:
        raise CalibrationError(
            f"{right}: {pname}: baseline B = -P[0,3]/fx = {B:g} m is implausible; ROS's P is "
            "in pixels with P[0,3] = -fx·B, B in metres"
        )
    t = np.linalg.solve(P2[:, :3], P2[:, 3]) - np.linalg.solve(P1[:, :3], P1[:, 3])
    R1, R2 = l_cam["R"], r_cam["R"]
    try:
        return make(
            M1=l_cam["K"],
            D1=l_cam["D"],
            M2=r_cam["K"],
            D2=r_cam["D"],
            R=R2.T @ R1,
            T=R2.T @ t,
            image_size=l_cam["size"],
            R1=R1,
            R2=R2,
            P1=P1,
            P2=P2,
            Q=q_matrix(P1, P2),
        )
    except CalibrationError as exc:
        raise CalibrationError(f"{right}: {exc}") from None


_ROS_KEYS = {
    "width": ("image_width", "width"),
    "height": ("image_height", "height"),
    "K": ("camera_matrix", "K", "k"),
    "D": ("distortion_coefficients", "D", "d"),
    "R": ("rectification_matrix", "R", "r"),
    "P": ("projection_matrix", "P", "p"),
}
_ROS_MODELS = {"plumb_bob": DIST_LENGTHS, "rational_polynomial": (8,)}
_YAML_KEY_ONLY = re.compile(r"[^\s#-][^#]*:\s*(#.*)?")


def _ros_yaml_text(path: Path, text: str) -> str:
    """camera_info YAML made digestible for ``cv2.FileStorage``.

    Drops ``%`` directives and ``---``/``...`` document markers (``rostopic echo`` ends a message
    with ``---``), rejects a second document, and indents block-sequence items written at
    their key's own indentation (``ros2 topic echo`` writes ``k:`` then ``- 500.0`` at column 0,
    which YAML allows and OpenCV's parser does not).
    """
    out: list[str] = []
    seen = ended = False
    parent: int | None = None  # indentation of the last 'key:' line without a value
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.rstrip()
        s = line.lstrip(" ")
        if not s or s.startswith("#"):
            continue
        if line.startswith("%"):
            continue
        if line in ("---", "...") or line.startswith("--- "):
            ended = ended or seen
            continue
        if ended:
            raise CalibrationError(f"{path}: file: more than one YAML document (line {lineno})")
        seen = True
        indent = len(line) - len(s)
        if s == "-" or s.startswith("- "):
            if parent is not None and indent == parent:
                line = "  " + line
        elif _YAML_KEY_ONLY.fullmatch(s):
            parent = indent
        else:
            parent = None
        out.append(line)
    return "\n".join(out) + "\n"


def _ros_node(fs: cv2.FileStorage, path: Path, what: str) -> tuple[str, cv2.FileNode]:
    names = _ROS_KEYS[what]
    found = [(n, fs.getNode(n)) for n in names if present(fs.getNode(n))]
    if not found:
        others = f" (nor {', '.join(names[1:])})" if len(names) > 1 else ""
        raise CalibrationError(f"{path}: {names[0]}: missing{others}")
    if len(found) > 1:
        raise CalibrationError(f"{path}: {found[0][0]}: given twice, also as {found[1][0]}")
    return found[0]


def _ros_numbers(path: Path, name: str, node: cv2.FileNode) -> np.ndarray:
    declared: tuple[int, int] | None = None
    seq = node
    if node.isMap():
        dims = []
        for k in ("rows", "cols"):
            n = node.getNode(k)
            if not (present(n) and n.isInt() and n.real() >= 0):
                raise CalibrationError(f"{path}: {name}: '{k}' missing or not an integer")
            dims.append(int(n.real()))
        declared = (dims[0], dims[1])
        seq = node.getNode("data")
        if not present(seq):
            raise CalibrationError(f"{path}: {name}: 'data' missing")
    if not seq.isSeq():
        raise CalibrationError(
            f"{path}: {name}: expected a list of numbers or a {{rows, cols, data}} map"
        )
    values = []
    for i in range(seq.size()):
        e = seq.at(i)
        if not (e.isInt() or e.isReal()):
            raise CalibrationError(f"{path}: {name}: element {i} is not a number")
        values.append(e.real())
    if declared is not None and declared[0] * declared[1] != len(values):
        raise CalibrationError(
            f"{path}: {name}: rows x cols = {declared[0]}x{declared[1]} but data has "
            f"{len(values)} values"
        )
    a = np.array(values, dtype=np.float64)
    return a.reshape(declared) if declared is not None and a.size else a


def _read_ros_camera(path: Path) -> dict:
    """One camera_info file: K, D, R (rectifying rotation), P (rectified projection), size."""
    fs = open_filestorage(
        path, _ros_yaml_text(path, read_text(path)), "a ROS camera_info YAML file"
    )
    try:
        names: dict[str, str] = {}
        size = []
        for what in ("width", "height"):
            name, node = _ros_node(fs, path, what)
            if not node.isInt() or node.real() <= 0:
                raise CalibrationError(f"{path}: {name}: expected a positive integer")
            size.append(int(node.real()))
            names[what] = name
        model_node = fs.getNode("distortion_model")
        model = model_node.string() if present(model_node) and model_node.isString() else ""
        arrays = {}
        for what in ("K", "D", "R", "P"):
            name, node = _ros_node(fs, path, what)
            names[what] = name
            arrays[what] = _ros_numbers(path, name, node)
    finally:
        fs.release()
    try:
        return ros_camera(size[0], size[1], arrays, model, names)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def ros_camera(width: int, height: int, arrays: dict, model: str, names: dict) -> dict:
    """A validated ROS camera: K (3x3), D, R (3x3 rotation), P (3x4), size (width, height);
    ``names`` are the source's field names, for the errors."""
    cam: dict = {"names": dict(names)}
    for what, v in (("width", width), ("height", height)):
        if not v > 0:
            raise CalibrationError(f"{names[what]}: expected a positive integer")
    cam["size"] = (int(width), int(height))
    for what, shape in (("K", (3, 3)), ("D", None), ("R", (3, 3)), ("P", (3, 4))):
        name = names[what]
        a = np.asarray(arrays[what], dtype=np.float64)
        if what == "D":
            if a.size == 0:  # ROS: an empty D means no distortion
                a = np.zeros(5)
            lengths = _ROS_MODELS.get(model or "plumb_bob")
            if lengths is None:
                raise CalibrationError(
                    f"distortion_model: {model!r} is not supported (OpenCV's pinhole "
                    f"model: {', '.join(_ROS_MODELS)})"
                )
            cam[what] = check_vector(name, a, lengths)
            continue
        if a.size != shape[0] * shape[1]:
            want = "x".join(map(str, shape))
            raise CalibrationError(
                f"{name}: expected a {want} matrix ({shape[0] * shape[1]} values), got "
                f"{a.size} values"
            )
        a = a.reshape(shape)
        if what == "K":
            a = check_camera_matrix(name, a)
        elif what == "R":
            a = check_matrix(name, a, shape)
            if not (np.allclose(a.T @ a, np.eye(3), atol=1e-6) and np.linalg.det(a) > 0):
                raise CalibrationError(f"{name}: not a rotation matrix")
        else:
            a = check_matrix(name, a, shape)
            check_camera_matrix(name, a[:, :3])
        cam[what] = a
    return cam


# --------------------------------------------------------------------- Middlebury and KITTI
def read_middlebury(make: Callable[..., C], calib_txt: str | os.PathLike) -> C:
    """The reader behind :meth:`.StereoCalibration.read_middlebury` (documented there)."""
    path = Path(calib_txt)
    entries = _key_values(path, read_text(path), "=")

    def get(key: str) -> str:
        if key not in entries:
            raise CalibrationError(f"{path}: {key}: missing")
        return entries[key]

    cams = []
    for key in ("cam0", "cam1"):
        M = _middlebury_matrix(path, key, get(key))
        try:
            cams.append(check_camera_matrix(key, M))
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None
    cam0, cam1 = cams
    for (i, j), what in (((0, 0), "fx"), ((1, 1), "fy"), ((1, 2), "cy"), ((0, 1), "skew")):
        if abs(cam1[i, j] - cam0[i, j]) > 1e-6 * max(1.0, abs(cam0[i, j])):
            raise CalibrationError(
                f"{path}: cam1: {what} = {cam1[i, j]:g} differs from cam0's {cam0[i, j]:g}: "
                "not a rectified pair"
            )
    doffs = _float_value(path, "doffs", get("doffs"))
    if abs(doffs - (cam1[0, 2] - cam0[0, 2])) > 0.01:
        raise CalibrationError(
            f"{path}: doffs: {doffs:g} px contradicts cam1 cx - cam0 cx = "
            f"{cam1[0, 2] - cam0[0, 2]:g} px"
        )
    baseline_mm = _float_value(path, "baseline", get("baseline"))
    if not baseline_mm > 0:
        raise CalibrationError(f"{path}: baseline: must be positive, got {baseline_mm:g} mm")
    if baseline_mm < _MIN_MIDDLEBURY_BASELINE_MM:
        raise CalibrationError(
            f"{path}: baseline: {baseline_mm:g} mm is implausible; Middlebury's baseline is "
            "in millimetres, not metres"
        )
    size = (_int_value(path, "width", get("width")), _int_value(path, "height", get("height")))
    ndisp = _int_value(path, "ndisp", entries["ndisp"]) if "ndisp" in entries else None
    T = np.array([-baseline_mm / 1000.0, 0.0, 0.0])
    try:
        return make(**already_rectified(cam0, cam1, T), image_size=size, ndisp=ndisp)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def read_kitti(
    make: Callable[..., C],
    calib_cam_to_cam_txt: str | os.PathLike,
    left: str = "02",
    right: str = "03",
    image_size: tuple[int, int] | None = None,
) -> C:
    """The reader behind :meth:`.StereoCalibration.read_kitti` (documented there)."""
    path = Path(calib_cam_to_cam_txt)
    for which, cam in (("left", left), ("right", right)):
        if not re.fullmatch(r"\d\d", str(cam)):
            raise CalibrationError(
                f"{path}: {which}: camera must be two digits such as '02', got {cam!r}"
            )
    if left == right:
        raise CalibrationError(f"{path}: right: same camera as left ({left!r})")
    entries = _key_values(path, read_text(path), ":")

    def numbers(key: str, n: int) -> np.ndarray:
        if key not in entries:
            raise CalibrationError(f"{path}: {key}: missing")
        return _float_list(path, key, entries[key], n)

    pl_name, pr_name = f"P_rect_{left}", f"P_rect_{right}"
    Pl = numbers(pl_name, 12).reshape(3, 4)
    Pr = numbers(pr_name, 12).reshape(3, 4)
    try:
        K = check_camera_matrix(pl_name, Pl[:, :3])
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    if not np.allclose(Pr[:, :3], K, rtol=1e-6, atol=1e-9):
        raise CalibrationError(
            f"{path}: {pr_name}: its 3x3 part differs from {pl_name}'s: not a rectified pair"
        )
    t = np.linalg.solve(K, Pr[:, 3]) - np.linalg.solve(K, Pl[:, 3])
    B = -float(t[0])
    if not B > 0:
        raise CalibrationError(
            f"{path}: {pr_name}: camera {right} must be to the right of camera {left} "
            f"(baseline B = (P_rect_{left}[0,3] - P_rect_{right}[0,3])/fx = {B:g} m)"
        )
    if B > MAX_BASELINE_M:
        raise CalibrationError(
            f"{path}: {pr_name}: baseline {B:g} m is implausible (P_rect[0,3] = fx·t_x, "
            "t_x in metres)"
        )
    size: tuple[int, int] | None = None
    for cam in (left, right):
        key = f"S_rect_{cam}"
        if key not in entries:
            continue
        wh = numbers(key, 2)
        if not all(v > 0 and v == int(v) for v in wh):
            raise CalibrationError(f"{path}: {key}: expected positive integer width height")
        s = (int(wh[0]), int(wh[1]))
        if size is not None and s != size:
            raise CalibrationError(f"{path}: {key}: {s[0]}x{s[1]} differs from {size}")
        size = s
    if size is None:
        if image_size is None:
            raise CalibrationError(f"{path}: S_rect_{left}: missing (or pass image_size)")
        size = (image_size[0], image_size[1])
    try:
        return make(**already_rectified(K, K, t), image_size=size)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def _key_values(path: Path, text: str, sep: str) -> dict[str, str]:
    """``key<sep>value`` lines (blank lines and ``#`` comments skipped); duplicates rejected."""
    entries: dict[str, str] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        key, found, value = line.partition(sep)
        key = key.strip()
        if not found or not key or re.search(r"\s", key):
            raise CalibrationError(
                f"{path}: line {lineno}: expected 'key{sep} value', got {one_line(line)[:60]!r}"
            )
        if key in entries:
            raise CalibrationError(f"{path}: {key}: given twice (line {lineno})")
        entries[key] = value.strip()
    return entries


def _float_value(path: Path, key: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise CalibrationError(f"{path}: {key}: not a number: {text!r}") from None
    if not np.isfinite(v):
        raise CalibrationError(f"{path}: {key}: not a finite number: {text!r}")
    return v


def _int_value(path: Path, key: str, text: str) -> int:
    v = _float_value(path, key, text)
    if v != int(v) or v <= 0:
        raise CalibrationError(f"{path}: {key}: expected a positive integer, got {text!r}")
    return int(v)


def _float_list(path: Path, key: str, text: str, n: int) -> np.ndarray:
    parts = text.replace(",", " ").split()
    if len(parts) != n:
        raise CalibrationError(f"{path}: {key}: expected {n} numbers, got {len(parts)}")
    return np.array([_float_value(path, key, p) for p in parts])


def _middlebury_matrix(path: Path, key: str, text: str) -> np.ndarray:
    m = re.fullmatch(r"\[(.*)\]", text.strip())
    rows = m.group(1).split(";") if m else []
    if len(rows) != 3:
        raise CalibrationError(
            f"{path}: {key}: expected a 3x3 matrix '[a b c; d e f; g h i]', got {text!r}"
        )
    return np.vstack([_float_list(path, key, r, 3) for r in rows])


# --------------------------------------------------------------------- telling the formats apart
OPENCV_SUFFIXES = (".yaml", ".yml", ".xml", ".json")
LOOKED_FOR = (
    "an OpenCV FileStorage file (.yaml/.yml/.xml), calib.yaml, left.yaml + right.yaml "
    "(ROS camera_info), calib.txt (Middlebury), calib_cam_to_cam.txt (KITTI)"
)


def sniff_txt(path: Path) -> str | None:
    """``"middlebury"`` (a ``cam0=`` line), ``"kitti"`` (a ``P_rect_xx:`` line) or None."""
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:65536]
    except OSError:
        return None
    if re.search(r"^\s*cam0\s*=", head, re.MULTILINE):
        return "middlebury"
    if re.search(r"^\s*P_rect_\d\d\s*:", head, re.MULTILINE):
        return "kitti"
    return None


def ros_sibling(path: Path) -> tuple[Path, Path] | None:
    """(left, right) when ``path`` is ``left.*`` or ``right.*`` (ROS camera_info), else None."""
    stem, suffix = path.stem.lower(), path.suffix
    if stem == "left":
        return path, path.with_name("right" + suffix)
    if stem == "right":
        return path.with_name("left" + suffix), path
    return None


def looks_like_ros(path: Path) -> bool:
    """Whether a YAML file has the keys of a single ROS camera_info file."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    return re.search(r"^(camera_matrix|projection_matrix|K|P)\s*:", text, re.MULTILINE) is not None
