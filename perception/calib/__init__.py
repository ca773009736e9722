"""Stereo calibration: the OpenCV model, rectification, and the calibration files users have.

Semantics are those of ``cv2.stereoCalibrate``: a point X_left in the left camera's optical frame
(X right, Y down, Z forward) is ``X_right = R·X_left + T`` in the right camera's. For a
rectified pair whose right camera sits B to the right of the left one, ``R = I`` and
``T = [-B, 0, 0]``. **T is in metres** here, in every file this module writes and, after the
unit conversion each reader documents, in every file it reads (so depths from ``Q`` come out in
metres).

Files read (:func:`load_calibration` picks the reader):

- OpenCV FileStorage YAML/XML (``M1 D1 M2 D2 R T`` ...), T in metres:
  :meth:`StereoCalibration.read_opencv_yaml`, written by
  :meth:`StereoCalibration.write_opencv_yaml`.
- A pair of ROS ``camera_info`` YAML files, P in pixels with the right ``P[0,3] = -fx·B``, B in
  metres: :meth:`StereoCalibration.read_ros_pair`.
- Middlebury ``calib.txt``, baseline in millimetres: :meth:`StereoCalibration.read_middlebury`.
- KITTI ``calib_cam_to_cam.txt``, ``P_rect_xx[0,3] = fx·t_x`` [px·m]:
  :meth:`StereoCalibration.read_kitti`.

A rectified pair may keep different principal points (Middlebury's ``doffs = cx_right -
cx_left``): then ``Z = f·B / (d + doffs)``, and both ``Q`` and
:meth:`StereoCalibration.depth_from_disparity` say so. :class:`Rectifier` warps raw image pairs
into the rectified geometry.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CalibrationError",
    "Rectifier",
    "StereoCalibration",
    "check_image_size",
    "load_calibration",
]

# A baseline this long [m] is a calibration written in millimetres, not a plausible rig.
_MAX_BASELINE_M = 10.0
_DIST_LENGTHS = (4, 5, 8, 12, 14)  # the distortion vector lengths OpenCV accepts
_RECT_FIELDS = ("R1", "R2", "P1", "P2", "Q")
_RECT_SHAPES = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}
# Middlebury baselines are tens to hundreds of millimetres; under 1 mm is a file in metres.
_MIN_MIDDLEBURY_BASELINE_MM = 1.0
# Rectification maps that move no pixel further than this [px] are the identity.
_IDENTITY_TOL_PX = 1e-3


class CalibrationError(ValueError):
    """A calibration that cannot be used; the message is one line naming the field."""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _matrix(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: not a numeric matrix ({_one_line(exc)})") from None
    if a.shape != shape:
        want = "x".join(map(str, shape))
        raise CalibrationError(f"{name}: expected a {want} matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name}: contains non-finite values")
    a.setflags(write=False)
    return a


def _vector(name: str, value: ArrayLike, lengths: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: not a numeric vector ({_one_line(exc)})") from None
    if a.ndim > 2 or (a.ndim == 2 and 1 not in a.shape) or a.size not in lengths:
        want = " or ".join(map(str, lengths))
        raise CalibrationError(f"{name}: expected a vector of {want} values, got shape {a.shape}")
    a = a.reshape(-1)
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name}: contains non-finite values")
    a.setflags(write=False)
    return a


def _camera_matrix(name: str, value: ArrayLike) -> np.ndarray:
    M = _matrix(name, value, (3, 3))
    if not (M[0, 0] > 0 and M[1, 1] > 0):
        raise CalibrationError(f"{name}: focal lengths fx, fy must be positive")
    if not np.allclose(M[2], [0.0, 0.0, 1.0]) or M[1, 0] != 0.0:
        raise CalibrationError(f"{name}: not a camera matrix (last row must be [0, 0, 1])")
    if abs(np.linalg.det(M)) < 1e-12 * max(1.0, M[0, 0] * M[1, 1]):
        raise CalibrationError(f"{name}: singular camera matrix")
    return M


def _rigid_transform(name: str, value: ArrayLike) -> np.ndarray:
    T = _matrix(name, value, (4, 4))
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise CalibrationError(f"{name}: not a rigid transform (last row must be [0, 0, 0, 1])")
    Rm = T[:3, :3]
    if not (np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-6) and np.linalg.det(Rm) > 0):
        raise CalibrationError(f"{name}: not a rigid transform (top-left 3x3 is not a rotation)")
    return T


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool | np.bool_):
        ok = False
    else:
        try:
            n = int(value)  # type: ignore[call-overload]
            ok = n == value and n > 0
        except (TypeError, ValueError, OverflowError):
            ok = False
    if not ok:
        raise CalibrationError(f"{name}: expected a positive integer, got {value!r}")
    return n


def _rectified_geometry(P1: np.ndarray, P2: np.ndarray) -> tuple[float, float, float, float, float]:
    """(f [px], B [m], cx [px], cy [px], doffs [px]) of a horizontally rectified pair.

    B comes from the optical centres ``t = inv(P[:, :3])·P[:, 3]`` (P in pixels, t in metres);
    doffs = cx_right - cx_left (0 under ``CALIB_ZERO_DISPARITY``).
    """
    K1, K2 = P1[:, :3], P2[:, :3]
    if abs(P2[1, 3]) > abs(P2[0, 3]):
        raise CalibrationError(
            "P2: vertical stereo (|P2[1,3]| > |P2[0,3]|) is not supported; the right camera "
            "must be beside the left one"
        )
    try:
        t1 = np.linalg.solve(K1, P1[:, 3])
        t2 = np.linalg.solve(K2, P2[:, 3])
    except np.linalg.LinAlgError:
        raise CalibrationError("P1/P2: singular rectified camera matrix") from None
    B = float(t1[0] - t2[0])
    if not B > 0:
        raise CalibrationError(
            f"P2: rectified baseline {B:g} m must be positive (P2[0,3] = -f·B, B in metres)"
        )
    f, cx, cy = float(P1[0, 0]), float(P1[0, 2]), float(P1[1, 2])
    return f, B, cx, cy, float(P2[0, 2] - P1[0, 2])


def _q_matrix(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """OpenCV's disparity-to-depth matrix for rectified P1, P2 (the ``cv2.stereoRectify`` form).

    ``Q·(u, v, d, 1) = (u - cx, v - cy, f, (d + doffs)/B)``, i.e. ``Z = f·B/(d + doffs)`` [m].
    """
    f, B, cx, cy, doffs = _rectified_geometry(P1, P2)
    return np.array(
        [
            [1.0, 0.0, 0.0, -cx],
            [0.0, 1.0, 0.0, -cy],
            [0.0, 0.0, 0.0, f],
            [0.0, 0.0, 1.0 / B, doffs / B],
        ]
    )


def _rectified_pair(K1: np.ndarray, K2: np.ndarray, T: np.ndarray) -> dict[str, np.ndarray]:
    """R1 R2 P1 P2 Q of images that are already rectified (with camera matrices K1, K2)."""
    B = -float(T[0])
    P1 = np.hstack([K1, np.zeros((3, 1))])
    P2 = np.hstack([K2, np.array([[-K2[0, 0] * B], [0.0], [0.0]])])
    return {"R1": np.eye(3), "R2": np.eye(3), "P1": P1, "P2": P2, "Q": _q_matrix(P1, P2)}


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise CalibrationError(f"{path}: file: no such calibration file")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise CalibrationError(f"{path}: file: not a text file") from None
    except OSError as exc:
        raise CalibrationError(f"{path}: file: cannot be read ({_one_line(exc)})") from None


def _open_filestorage(path: Path, text: str | None = None, what: str = "") -> cv2.FileStorage:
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
        raise CalibrationError(f"{path}: file: not {what} ({_one_line(msg)})") from None
    if not fs.isOpened():
        raise CalibrationError(f"{path}: file: not {what}")
    return fs


def _present(node: cv2.FileNode) -> bool:
    return not (node.empty() or node.isNone())


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """A calibrated stereo pair and its rectification.

    Attributes:
        M1, M2: 3x3 camera matrices of the left/right camera [px].
        D1, D2: distortion coefficients (OpenCV order k1 k2 p1 p2 [k3 ...]); zeros(5) for an
            ideal pair.
        R: 3x3 rotation and T: (3,) translation **[m]** with ``X_right = R·X_left + T``.
        image_size: (width, height) [px].
        R1, R2, P1, P2, Q: rectification (rotations, 3x4 projections [px], 4x4 disparity-to-depth
            matrix). Any left as None is computed with ``cv2.stereoRectify`` (alpha=0,
            ``CALIB_ZERO_DISPARITY``); ``Q`` maps (u, v, disparity [px], 1) to metres.
        ndisp: the disparity search range [px] the dataset recommends (Middlebury's ``ndisp``),
            or None.
        T_robot_cam: optional 4x4 rigid transform [m] from the left camera's optical frame to
            the robot base frame: ``X_robot = T_robot_cam·(X_cam, 1)`` (datasets written by our
            simulator); None when unknown.

    Raises CalibrationError (one line naming the field) on ill-shaped or non-finite matrices,
    singular camera matrices, a non-rotation R, a zero baseline, a right camera that is not to
    the right of the left one (T[0] must be negative), a baseline over 10 m (a file in mm), a
    non-positive ndisp or a T_robot_cam that is not rigid.
    Two calibrations compare equal when every matrix (and ndisp) is exactly equal.
    """

    M1: np.ndarray
    D1: np.ndarray
    M2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    image_size: tuple[int, int]
    R1: np.ndarray | None = None
    R2: np.ndarray | None = None
    P1: np.ndarray | None = None
    P2: np.ndarray | None = None
    Q: np.ndarray | None = None
    ndisp: int | None = None
    T_robot_cam: np.ndarray | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__  # frozen dataclass
        put(self, "M1", _camera_matrix("M1", self.M1))
        put(self, "M2", _camera_matrix("M2", self.M2))
        put(self, "D1", _vector("D1", self.D1, _DIST_LENGTHS))
        put(self, "D2", _vector("D2", self.D2, _DIST_LENGTHS))
        R = _matrix("R", self.R, (3, 3))
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
            raise CalibrationError("R: not a rotation matrix")
        put(self, "R", R)
        T = _vector("T", self.T, (3,))
        b = float(np.linalg.norm(T))
        if not b > 0:
            raise CalibrationError("T: baseline |T| must be positive (T is in metres)")
        if b > _MAX_BASELINE_M:
            raise CalibrationError(
                f"T: baseline |T| = {b:g} m is implausible; T must be in metres, not millimetres"
            )
        if not T[0] < 0:
            raise CalibrationError(
                "T: T[0] must be negative (right camera to the right of the left one: "
                "T = [-B, 0, 0] m for a rectified pair)"
            )
        put(self, "T", T)
        try:
            w, h = (int(s) for s in self.image_size)
            ok = (w, h) == tuple(self.image_size) and w > 0 and h > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise CalibrationError(
                f"image_size: expected positive integers (width, height), got {self.image_size!r}"
            )
        put(self, "image_size", (w, h))

        given = {n: getattr(self, n) for n in _RECT_FIELDS}
        if any(v is None for v in given.values()):
            try:
                r1, r2, p1, p2, q, *_ = cv2.stereoRectify(
                    self.M1,
                    self.D1,
                    self.M2,
                    self.D2,
                    (w, h),
                    self.R,
                    self.T.reshape(3, 1),
                    flags=cv2.CALIB_ZERO_DISPARITY,
                    alpha=0,
                )
            except cv2.error as exc:
                raise CalibrationError(
                    f"rectification: cv2.stereoRectify failed ({_one_line(exc)})"
                ) from None
            computed = {"R1": r1, "R2": r2, "P1": p1, "P2": p2, "Q": q}
            given = {n: computed[n] if v is None else v for n, v in given.items()}
        for n, v in given.items():
            put(self, n, _matrix(n, v, _RECT_SHAPES[n]))
        if not self.P1[0, 0] > 0:
            raise CalibrationError("P1: rectified focal length P1[0,0] must be positive")
        if self.ndisp is not None:
            put(self, "ndisp", _positive_int("ndisp", self.ndisp))
        if self.T_robot_cam is not None:
            put(self, "T_robot_cam", _rigid_transform("T_robot_cam", self.T_robot_cam))

    # ----------------------------------------------------------------- constructors
    @classmethod
    def ideal(
        cls,
        K: ArrayLike,
        baseline: float,
        image_size: tuple[int, int],
        *,
        T_robot_cam: ArrayLike | None = None,
        ndisp: int | None = None,
    ) -> StereoCalibration:
        """A distortion-free rectified pair: ``M1 = M2 = K``, ``R = I``, ``T = [-B, 0, 0]`` [m].

        ``baseline`` B in metres; ``T_robot_cam`` and ``ndisp`` see the class docstring. The
        rectification is written out exactly (R1 = R2 = I, P1 = [K|0], P2 = [K|(−f·B, 0, 0)],
        Q to match) rather than by ``cv2.stereoRectify``, whose P1 differs from K by ~1e-5 px:
        a dataset processed offline must reproduce the live estimates to 1e-9 m.
        """
        K = np.asarray(K, dtype=np.float64)
        return cls._already_rectified(
            K,
            K,
            np.array([-float(baseline), 0.0, 0.0]),
            tuple(image_size),
            T_robot_cam=None if T_robot_cam is None else np.asarray(T_robot_cam),
            ndisp=ndisp,
        )

    @classmethod
    def _already_rectified(
        cls, M1: np.ndarray, M2: np.ndarray, T: np.ndarray, image_size: tuple, **extra
    ) -> StereoCalibration:
        """A distortion-free pair whose images are already rectified (R = I), with its
        rectification written out exactly (:func:`_rectified_pair`)."""
        return cls(
            M1=M1,
            D1=np.zeros(5),
            M2=M2,
            D2=np.zeros(5),
            R=np.eye(3),
            T=T,
            image_size=image_size,
            **_rectified_pair(M1, M2, T),
            **extra,
        )

    # ----------------------------------------------------------------- derived values
    @property
    def baseline(self) -> float:
        """B = |T| [m]."""
        return float(np.linalg.norm(self.T))

    @property
    def focal_px(self) -> float:
        """Rectified focal length P1[0,0] [px]."""
        return float(self.P1[0, 0])

    @property
    def doffs(self) -> float:
        """cx_right - cx_left of the rectified pair, P2[0,2] - P1[0,2] [px] (Middlebury's doffs).

        0 for ``CALIB_ZERO_DISPARITY``; depth is ``Z = f·B / (d + doffs)``.
        """
        return float(self.P2[0, 2] - self.P1[0, 2])

    def depth_from_disparity(self, disparity: ArrayLike) -> np.ndarray | float:
        """Depth Z = f·B / (d + doffs) [m] of rectified disparities d [px] (the same Z as ``Q``).

        f and doffs [px] and B [m] are those of the rectified pair (P1, P2). Returns a float for
        a scalar, else a float64 array of d's shape; NaN where d is not finite or d + doffs <= 0.
        """
        f, B, _, _, doffs = _rectified_geometry(self.P1, self.P2)
        d = np.asarray(disparity, dtype=np.float64)
        den = d + doffs
        ok = np.isfinite(den) & (den > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(ok, (f * B) / np.where(ok, den, 1.0), np.nan)
        return float(z) if z.ndim == 0 else z

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StereoCalibration):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if f.name == "image_size":
                if tuple(a) != tuple(b):
                    return False
            elif a is None or b is None:
                if a is not b:
                    return False
            elif not np.array_equal(a, b):
                return False
        return True

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    # ----------------------------------------------------------------- files
    def write_opencv_yaml(
        self, path: str | os.PathLike, extra: dict[str, int | float] | None = None
    ) -> None:
        """Write an OpenCV FileStorage YAML file (as the ``cv2.stereoCalibrate`` samples do).

        Nodes: ``M1 D1 M2 D2 R T R1 R2 P1 P2 Q image_width image_height``, plus ``ndisp`` and
        ``T_robot_cam`` (4x4, metres) when set, then the scalars of ``extra`` (e.g. a
        calibration's ``rms``; readers ignore them). T is written in METRES (Middlebury's
        ``baseline`` is in millimetres; this file is not).
        """
        path = Path(path)
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise OSError(f"{path}: cannot open for writing")
        try:
            fs.writeComment("stereotrack stereo calibration; T in metres, X_right = R X_left + T")
            fs.write("M1", np.asarray(self.M1))
            fs.write("D1", np.asarray(self.D1).reshape(1, -1))
            fs.write("M2", np.asarray(self.M2))
            fs.write("D2", np.asarray(self.D2).reshape(1, -1))
            fs.write("R", np.asarray(self.R))
            fs.write("T", np.asarray(self.T).reshape(3, 1))
            for n in _RECT_FIELDS:
                fs.write(n, np.asarray(getattr(self, n)))
            fs.write("image_width", int(self.image_size[0]))
            fs.write("image_height", int(self.image_size[1]))
            if self.ndisp is not None:
                fs.write("ndisp", int(self.ndisp))
            if self.T_robot_cam is not None:
                fs.writeComment("T_robot_cam: X_robot = T_robot_cam (X_left_camera, 1), metres")
                fs.write("T_robot_cam", np.asarray(self.T_robot_cam))
            for key, value in (extra or {}).items():
                fs.write(key, value)
        finally:
            fs.release()

    @classmethod
    def read_opencv_yaml(
        cls, path: str | os.PathLike, image_size: tuple[int, int] | None = None
    ) -> StereoCalibration:
        """Read an OpenCV FileStorage YAML/XML calibration (T in METRES).

        Required nodes: ``M1 D1 M2 D2 R T``, and ``image_width``/``image_height`` unless
        ``image_size`` (width, height) is given (the file's values win). Optional:
        ``R1 R2 P1 P2 Q`` (missing ones are computed with ``cv2.stereoRectify``), ``ndisp``
        [px] and ``T_robot_cam`` (4x4 rigid transform, metres).

        Raises CalibrationError with one line ``"<path>: <field>: <what is wrong>"``.
        """
        path = Path(path)
        if not path.is_file():
            raise CalibrationError(f"{path}: file: no such calibration file")
        fs = _open_filestorage(path)
        try:
            values: dict[str, object] = {}
            for name in ("M1", "D1", "M2", "D2", "R", "T", *_RECT_FIELDS, "T_robot_cam"):
                node = fs.getNode(name)
                if node.empty() or node.isNone():
                    if name in _RECT_FIELDS or name == "T_robot_cam":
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
            if _present(node):
                if not node.isInt():
                    raise CalibrationError(f"{path}: ndisp: not an integer")
                values["ndisp"] = int(node.real())
        finally:
            fs.release()
        try:
            return cls(image_size=(size[0], size[1]), **values)  # type: ignore[arg-type]
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None

    @classmethod
    def read_ros_pair(
        cls, left_yaml: str | os.PathLike, right_yaml: str | os.PathLike
    ) -> StereoCalibration:
        """Read a stereo pair from two ROS ``camera_info`` YAML files.

        Units: K and P in pixels; the right camera's ``P[0,3] = -fx'·B`` with B in **metres**
        (ROS's convention, so T comes out in metres unchanged). Accepted keys: ``image_width``/
        ``width``, ``image_height``/``height``, ``camera_matrix``/``K``, ``distortion_coefficients``
        /``D``, ``rectification_matrix``/``R``, ``projection_matrix``/``P`` (ROS 2's lowercase
        ``k d r p`` too), each either the ``camera_calibration`` form ``{rows, cols, data}`` or a
        plain list; ``distortion_model`` plumb_bob or rational_polynomial (default plumb_bob).
        Other keys (``camera_name``, ``header``, ``roi`` ...) are ignored.

        ROS's R is each camera's rectifying rotation (OpenCV's R1/R2) and P its rectified
        projection (P1/P2); the extrinsics follow as ``R = R2ᵀ·R1``, ``T = R2ᵀ·t`` with
        ``t = inv(P2[:, :3])·P2[:, 3] - inv(P1[:, :3])·P1[:, 3]``.

        Raises CalibrationError ``"<file>: <field>: <problem>"``.
        """
        left, right = Path(left_yaml), Path(right_yaml)
        return cls._from_ros_cameras(_read_ros_camera(left), _read_ros_camera(right), left, right)

    @classmethod
    def from_camera_info(
        cls,
        left: dict,
        right: dict,
        labels: tuple[str, str] = ("left camera_info", "right camera_info"),
    ) -> StereoCalibration:
        """A stereo pair from two ``sensor_msgs/CameraInfo`` messages' fields.

        ``left`` and ``right`` map ``width``, ``height`` [px], ``K`` (9), ``D``, ``R`` (9),
        ``P`` (12) and ``distortion_model`` (the message's fields, ROS 1's upper-case or ROS 2's
        lower-case names already mapped to these); units and checks as
        :meth:`read_ros_pair`. ``labels`` name the sources in errors (e.g. the bag topics).
        """
        cams = []
        for label, fields_ in zip(labels, (left, right), strict=True):
            try:
                cams.append(_ros_camera(
                    int(fields_["width"]), int(fields_["height"]),
                    {k: np.asarray(fields_[k], dtype=np.float64).ravel() for k in "KDRP"},
                    str(fields_.get("distortion_model") or ""),
                    {"width": "width", "height": "height", "K": "K", "D": "D", "R": "R",
                     "P": "P"},
                ))  # fmt: skip
            except CalibrationError as exc:
                raise CalibrationError(f"{label}: {exc}") from None
            except (KeyError, TypeError, ValueError) as exc:
                raise CalibrationError(f"{label}: not a CameraInfo ({_one_line(exc)})") from None
        return cls._from_ros_cameras(cams[0], cams[1], labels[0], labels[1])

    @classmethod
    def _from_ros_cameras(cls, l_cam: dict, r_cam: dict, left, right) -> StereoCalibration:
        """The pair from two validated ROS cameras (:func:`_ros_camera`); ``left``, ``right``
        name the sources in errors."""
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
        if B > _MAX_BASELINE_M:
            raise CalibrationError(
                f"{right}: {pname}: baseline B = -P[0,3]/fx = {B:g} m is implausible; ROS's P is "
                "in pixels with P[0,3] = -fx·B, B in metres"
            )
        t = np.linalg.solve(P2[:, :3], P2[:, 3]) - np.linalg.solve(P1[:, :3], P1[:, 3])
        R1, R2 = l_cam["R"], r_cam["R"]
        try:
            return cls(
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
                Q=_q_matrix(P1, P2),
            )
        except CalibrationError as exc:
            raise CalibrationError(f"{right}: {exc}") from None

    @classmethod
    def read_middlebury(cls, calib_txt: str | os.PathLike) -> StereoCalibration:
        """Read a Middlebury stereo ``calib.txt`` (2014/2021 datasets).

        Keys: ``cam0``, ``cam1`` (``[f 0 cx; 0 f cy; 0 0 1]`` [px]), ``doffs`` (cx1 - cx0 [px]),
        ``baseline`` in **millimetres** (converted to metres: T = [-baseline/1000, 0, 0]),
        ``width``, ``height`` [px], optional ``ndisp`` [px] (kept as :attr:`ndisp`); ``vmin vmax
        isint dyavg dymax`` and unknown keys are ignored.

        The images are already rectified (R = R1 = R2 = I, no distortion) but keep different
        principal points: P1 = [cam0 | 0], P2 = [cam1 | (-f·B, 0, 0)], so that Q and
        :meth:`depth_from_disparity` give Middlebury's ``Z = f·B / (d + doffs)`` [m].

        Raises CalibrationError ``"<file>: <field>: <problem>"``.
        """
        path = Path(calib_txt)
        entries = _key_values(path, _read_text(path), "=")

        def get(key: str) -> str:
            if key not in entries:
                raise CalibrationError(f"{path}: {key}: missing")
            return entries[key]

        cams = []
        for key in ("cam0", "cam1"):
            M = _middlebury_matrix(path, key, get(key))
            try:
                cams.append(_camera_matrix(key, M))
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
            return cls._already_rectified(cam0, cam1, T, size, ndisp=ndisp)
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None

    @classmethod
    def read_kitti(
        cls,
        calib_cam_to_cam_txt: str | os.PathLike,
        left: str = "02",
        right: str = "03",
        image_size: tuple[int, int] | None = None,
    ) -> StereoCalibration:
        """Read a rectified pair from KITTI's ``calib_cam_to_cam.txt`` (raw data, scene flow).

        Uses ``P_rect_<left>``, ``P_rect_<right>`` (3x4) and ``S_rect_<left>`` (width height; or
        ``image_size`` when the file has none). KITTI's ``P_rect_xx = K·[I | t_xx]`` project
        points of the rectified camera-0 frame, so ``P_rect_xx[:, 3] = K·t_xx`` is in
        **pixels·metres** (``P[0,3] = fx·t_x``) and ``t_xx = inv(K)·P_rect_xx[:, 3]`` in metres;
        camera xx sits at ``-t_xx``. With the colour cameras, t_02 ≈ +0.06 m and t_03 ≈ -0.47 m:
        B = t_02[0] - t_03[0] ≈ 0.53 m. The images are rectified: M1 = M2 = K, no distortion,
        R = R1 = R2 = I, T = t_right - t_left [m] (its mm-sized y/z parts, which KITTI ignores,
        are kept in T but not in P2 = [K | (-fx·B, 0, 0)]).

        Raises CalibrationError ``"<file>: <field>: <problem>"``.
        """
        path = Path(calib_cam_to_cam_txt)
        for which, cam in (("left", left), ("right", right)):
            if not re.fullmatch(r"\d\d", str(cam)):
                raise CalibrationError(
                    f"{path}: {which}: camera must be two digits such as '02', got {cam!r}"
                )
        if left == right:
            raise CalibrationError(f"{path}: right: same camera as left ({left!r})")
        entries = _key_values(path, _read_text(path), ":")

        def numbers(key: str, n: int) -> np.ndarray:
            if key not in entries:
                raise CalibrationError(f"{path}: {key}: missing")
            return _float_list(path, key, entries[key], n)

        pl_name, pr_name = f"P_rect_{left}", f"P_rect_{right}"
        Pl = numbers(pl_name, 12).reshape(3, 4)
        Pr = numbers(pr_name, 12).reshape(3, 4)
        try:
            K = _camera_matrix(pl_name, Pl[:, :3])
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
        if B > _MAX_BASELINE_M:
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
            return cls._already_rectified(K, K, t, size)
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None


# --------------------------------------------------------------------- text formats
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
                f"{path}: line {lineno}: expected 'key{sep} value', got {_one_line(line)[:60]!r}"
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


# --------------------------------------------------------------------- ROS camera_info
_ROS_KEYS = {
    "width": ("image_width", "width"),
    "height": ("image_height", "height"),
    "K": ("camera_matrix", "K", "k"),
    "D": ("distortion_coefficients", "D", "d"),
    "R": ("rectification_matrix", "R", "r"),
    "P": ("projection_matrix", "P", "p"),
}
_ROS_MODELS = {"plumb_bob": _DIST_LENGTHS, "rational_polynomial": (8,)}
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
    found = [(n, fs.getNode(n)) for n in names if _present(fs.getNode(n))]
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
            if not (_present(n) and n.isInt() and n.real() >= 0):
                raise CalibrationError(f"{path}: {name}: '{k}' missing or not an integer")
            dims.append(int(n.real()))
        declared = (dims[0], dims[1])
        seq = node.getNode("data")
        if not _present(seq):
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
    fs = _open_filestorage(
        path, _ros_yaml_text(path, _read_text(path)), "a ROS camera_info YAML file"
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
        model = model_node.string() if _present(model_node) and model_node.isString() else ""
        arrays = {}
        for what in ("K", "D", "R", "P"):
            name, node = _ros_node(fs, path, what)
            names[what] = name
            arrays[what] = _ros_numbers(path, name, node)
    finally:
        fs.release()
    try:
        return _ros_camera(size[0], size[1], arrays, model, names)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def _ros_camera(width: int, height: int, arrays: dict, model: str, names: dict) -> dict:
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
            cam[what] = _vector(name, a, lengths)
            continue
        if a.size != shape[0] * shape[1]:
            want = "x".join(map(str, shape))
            raise CalibrationError(
                f"{name}: expected a {want} matrix ({shape[0] * shape[1]} values), got "
                f"{a.size} values"
            )
        a = a.reshape(shape)
        if what == "K":
            a = _camera_matrix(name, a)
        elif what == "R":
            a = _matrix(name, a, shape)
            if not (np.allclose(a.T @ a, np.eye(3), atol=1e-6) and np.linalg.det(a) > 0):
                raise CalibrationError(f"{name}: not a rotation matrix")
        else:
            a = _matrix(name, a, shape)
            _camera_matrix(name, a[:, :3])
        cam[what] = a
    return cam


# --------------------------------------------------------------------- dispatch and checks
_OPENCV_SUFFIXES = (".yaml", ".yml", ".xml", ".json")
_LOOKED_FOR = (
    "an OpenCV FileStorage file (.yaml/.yml/.xml), calib.yaml, left.yaml + right.yaml "
    "(ROS camera_info), calib.txt (Middlebury), calib_cam_to_cam.txt (KITTI)"
)


def _sniff_txt(path: Path) -> str | None:
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:65536]
    except OSError:
        return None
    if re.search(r"^\s*cam0\s*=", head, re.MULTILINE):
        return "middlebury"
    if re.search(r"^\s*P_rect_\d\d\s*:", head, re.MULTILINE):
        return "kitti"
    return None


def _ros_sibling(path: Path) -> tuple[Path, Path] | None:
    stem, suffix = path.stem.lower(), path.suffix
    if stem == "left":
        return path, path.with_name("right" + suffix)
    if stem == "right":
        return path.with_name("left" + suffix), path
    return None


def load_calibration(path: str | os.PathLike) -> StereoCalibration:
    """Read a stereo calibration in whichever supported format ``path`` is.

    ``path`` may be:

    - a folder holding (first match wins) ``calib.yaml``/``calib.yml`` (OpenCV FileStorage),
      ``left.yaml`` + ``right.yaml`` (ROS camera_info), ``calib.txt`` (Middlebury) or
      ``calib_cam_to_cam.txt`` (KITTI, cameras 02/03);
    - ``left.yaml`` or ``right.yaml`` (ROS; the other one is its sibling);
    - a ``.txt`` file: Middlebury when it has a ``cam0=`` line, KITTI when it has ``P_rect_xx:``;
    - any other ``.yaml``/``.yml``/``.xml``/``.json``: OpenCV FileStorage (T in metres).

    Units as the readers document: T in metres in the result whatever the source.
    Raises CalibrationError ``"<file>: <field>: <problem>"``; for a path that is none of these,
    one naming the path and what was looked for.
    """
    path = Path(path)
    if path.is_dir():
        for name in ("calib.yaml", "calib.yml"):
            if (path / name).is_file():
                return StereoCalibration.read_opencv_yaml(path / name)
        for suffix in (".yaml", ".yml"):
            left, right = path / f"left{suffix}", path / f"right{suffix}"
            if left.is_file() or right.is_file():
                return StereoCalibration.read_ros_pair(left, right)
        if (path / "calib.txt").is_file():
            return StereoCalibration.read_middlebury(path / "calib.txt")
        if (path / "calib_cam_to_cam.txt").is_file():
            return StereoCalibration.read_kitti(path / "calib_cam_to_cam.txt")
        raise CalibrationError(
            f"{path}: calibration: no calibration in this folder; looked for {_LOOKED_FOR}"
        )
    if not path.is_file():
        raise CalibrationError(f"{path}: file: no such calibration file or folder")
    suffix = path.suffix.lower()
    if suffix == ".txt":
        kind = _sniff_txt(path)
        if kind is None:
            kind = {"calib.txt": "middlebury", "calib_cam_to_cam.txt": "kitti"}.get(
                path.name.lower()
            )
        if kind == "middlebury":
            return StereoCalibration.read_middlebury(path)
        if kind == "kitti":
            return StereoCalibration.read_kitti(path)
    elif suffix in _OPENCV_SUFFIXES:
        pair = _ros_sibling(path) if suffix in (".yaml", ".yml") else None
        if pair is not None:
            return StereoCalibration.read_ros_pair(*pair)
        try:
            return StereoCalibration.read_opencv_yaml(path)
        except CalibrationError as exc:
            if str(exc) == f"{path}: M1: missing" and _looks_like_ros(path):
                raise CalibrationError(
                    f"{path}: M1: missing; this looks like a single ROS camera_info file: pass "
                    "the folder holding left.yaml and right.yaml"
                ) from None
            raise
    raise CalibrationError(f"{path}: calibration: unknown format; looked for {_LOOKED_FOR}")


def _looks_like_ros(path: Path) -> bool:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    return re.search(r"^(camera_matrix|projection_matrix|K|P)\s*:", text, re.MULTILINE) is not None


def check_image_size(
    calib: StereoCalibration, size: tuple[int, int], source: str | os.PathLike
) -> None:
    """Raise CalibrationError unless images of ``size`` (width, height) [px] fit ``calib``.

    The message names ``source`` (an image file, a dataset ...) and both sizes.
    """
    w, h = int(size[0]), int(size[1])
    cw, ch = calib.image_size
    if (w, h) != (cw, ch):
        raise CalibrationError(
            f"{source}: image_size: the images are {w}x{h} px but the calibration is for "
            f"{cw}x{ch} px"
        )


# --------------------------------------------------------------------- rectification
class Rectifier:
    """Warps raw image pairs into the rectified geometry of a :class:`StereoCalibration`.

    The ``cv2.initUndistortRectifyMap`` maps of both cameras are computed once, as CV_32FC1
    (at 640x480 ``cv2.remap`` with them is ~1.6x faster than CV_16SC2 on grey images — what
    the matchers use — ~10% slower on RGB ones, and exact instead of 1/32-px quantised).

    ``is_identity`` is True when the images need no warping: no distortion, R = R1 = R2 = I and
    the rectified intrinsics (P1, P2) equal M1, M2 to within 0.001 px anywhere in the image (as
    for :meth:`StereoCalibration.ideal` and rendered pairs); :meth:`rectify` then returns its
    inputs themselves, at no cost, and no maps are built.

    Attributes of the rectified pair: ``focal_px`` f [px], ``baseline`` B [m], ``cx``, ``cy``
    [px] (left), ``doffs`` = cx_right - cx_left [px] (0 for ``CALIB_ZERO_DISPARITY``), ``Q``,
    ``image_size`` (width, height) [px]. Depth: ``Z = f·B / (d + doffs)``.
    """

    def __init__(self, calib: StereoCalibration, interpolation: int = cv2.INTER_LINEAR) -> None:
        self.calib = calib
        self.interpolation = int(interpolation)
        f, B, cx, cy, doffs = _rectified_geometry(calib.P1, calib.P2)
        self.focal_px, self.baseline, self.cx, self.cy, self.doffs = f, B, cx, cy, doffs
        self.Q = calib.Q
        self.image_size = calib.image_size
        self.is_identity = _is_identity(calib)
        self._maps: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
        if not self.is_identity:
            self._maps = tuple(
                cv2.initUndistortRectifyMap(M, D, Rr, P, calib.image_size, cv2.CV_32FC1)
                for M, D, Rr, P in (
                    (calib.M1, calib.D1, calib.R1, calib.P1),
                    (calib.M2, calib.D2, calib.R2, calib.P2),
                )
            )

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(left_r, right_r): the raw pair warped into the rectified images (same size/dtype).

        Pixels that fall outside the raw images are 0. Raises CalibrationError when an image's
        size is not the calibration's.
        """
        for name, img in (("left image", left), ("right image", right)):
            shape = np.shape(img)
            if len(shape) < 2:
                raise CalibrationError(f"{name}: image_size: not an image (shape {shape})")
            check_image_size(self.calib, (shape[1], shape[0]), name)
        if self.is_identity:
            return left, right
        out = []
        for img, (mx, my) in zip((left, right), self._maps, strict=True):
            out.append(cv2.remap(img, mx, my, self.interpolation, borderMode=cv2.BORDER_CONSTANT))
        return out[0], out[1]

    def depth_from_disparity(self, disparity: ArrayLike) -> np.ndarray | float:
        """Z = f·B / (d + doffs) [m]; see :meth:`StereoCalibration.depth_from_disparity`."""
        return self.calib.depth_from_disparity(disparity)


def _is_identity(c: StereoCalibration) -> bool:
    if np.any(c.D1 != 0) or np.any(c.D2 != 0):
        return False
    eye = np.eye(3)
    if not all(np.allclose(m, eye, rtol=0.0, atol=1e-9) for m in (c.R, c.R1, c.R2)):
        return False
    w, h = c.image_size
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    for M, P in ((c.M1, c.P1), (c.M2, c.P2)):
        # With D = 0 and R_i = I, a rectified pixel p comes from raw pixel M·inv(P[:, :3])·p: an
        # affine map here, so its largest displacement is at a corner.
        src = M @ np.linalg.solve(P[:, :3], corners)
        src = src[:2] / src[2]
        if np.max(np.abs(src - corners[:2])) > _IDENTITY_TOL_PX:
            return False
    return True
