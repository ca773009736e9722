"""Stereo calibration: the OpenCV model, rectification and its FileStorage YAML file.

Semantics are those of ``cv2.stereoCalibrate``: a point X_left in the left camera's optical frame
(X right, Y down, Z forward) is ``X_right = R·X_left + T`` in the right camera's. For a
rectified pair whose right camera sits B to the right of the left one, ``R = I`` and
``T = [-B, 0, 0]``. **T is in metres** here, in every file this module writes and in every file
it reads (so depths from ``Q`` come out in metres).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["CalibrationError", "StereoCalibration"]

# A baseline this long [m] is a calibration written in millimetres, not a plausible rig.
_MAX_BASELINE_M = 10.0
_DIST_LENGTHS = (4, 5, 8, 12, 14)  # the distortion vector lengths OpenCV accepts
_RECT_FIELDS = ("R1", "R2", "P1", "P2", "Q")
_RECT_SHAPES = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}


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


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """A calibrated stereo pair and its rectification.

    Attributes:
        M1, M2: 3x3 camera matrices of the left/right camera [px].
        D1, D2: distortion coefficients (OpenCV order k1 k2 p1 p2 [k3 ...]); zeros(5) for an
            ideal pair.
        R: 3x3 rotation and T: (3,) translation **[m]** with ``X_right = R·X_left + T``.
        image_size: (width, height) [px].
        R1, R2, P1, P2, Q: rectification (rotations, 3x4 projections, 4x4 disparity-to-depth
            matrix). Any left as None is computed with ``cv2.stereoRectify`` (alpha=0,
            ``CALIB_ZERO_DISPARITY``); ``Q`` maps (u, v, disparity [px], 1) to metres.

    Raises CalibrationError (one line naming the field) on ill-shaped or non-finite matrices,
    singular camera matrices, a non-rotation R, a zero baseline, a right camera that is not to
    the right of the left one (T[0] must be negative), or a baseline over 10 m (a file in mm).
    Two calibrations compare equal when every matrix is exactly equal.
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

    # ----------------------------------------------------------------- constructors
    @classmethod
    def ideal(cls, K: ArrayLike, baseline: float, image_size: tuple[int, int]) -> StereoCalibration:
        """A distortion-free rectified pair: ``M1 = M2 = K``, ``R = I``, ``T = [-B, 0, 0]`` [m]."""
        return cls(
            M1=K,
            D1=np.zeros(5),
            M2=K,
            D2=np.zeros(5),
            R=np.eye(3),
            T=np.array([-float(baseline), 0.0, 0.0]),
            image_size=tuple(image_size),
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

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StereoCalibration):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if f.name == "image_size":
                if tuple(a) != tuple(b):
                    return False
            elif not np.array_equal(a, b):
                return False
        return True

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    # ----------------------------------------------------------------- files
    def write_opencv_yaml(self, path: str | os.PathLike) -> None:
        """Write an OpenCV FileStorage YAML file (as the ``cv2.stereoCalibrate`` samples do).

        Nodes: ``M1 D1 M2 D2 R T R1 R2 P1 P2 Q image_width image_height``. T is written in
        METRES (Middlebury's ``baseline`` is in millimetres; this file is not).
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
        finally:
            fs.release()

    @classmethod
    def read_opencv_yaml(
        cls, path: str | os.PathLike, image_size: tuple[int, int] | None = None
    ) -> StereoCalibration:
        """Read an OpenCV FileStorage YAML/XML calibration (T in METRES).

        Required nodes: ``M1 D1 M2 D2 R T``, and ``image_width``/``image_height`` unless
        ``image_size`` (width, height) is given (the file's values win). Optional:
        ``R1 R2 P1 P2 Q`` (missing ones are computed with ``cv2.stereoRectify``).

        Raises CalibrationError with one line ``"<path>: <field>: <what is wrong>"``.
        """
        path = Path(path)
        if not path.is_file():
            raise CalibrationError(f"{path}: file: no such calibration file")
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:  # a parse error surfaces as SystemError
            cause = exc.__cause__ if isinstance(exc.__cause__, cv2.error) else exc
            text = str(cause).split(" error: ", 1)[-1]  # drop OpenCV's source-file prefix
            msg = f"{path}: file: not an OpenCV FileStorage YAML/XML file ({_one_line(text)})"
            raise CalibrationError(msg) from None
        if not fs.isOpened():
            raise CalibrationError(f"{path}: file: not an OpenCV FileStorage file")
        try:
            values: dict[str, object] = {}
            for name in ("M1", "D1", "M2", "D2", "R", "T", *_RECT_FIELDS):
                node = fs.getNode(name)
                if node.empty() or node.isNone():
                    if name in _RECT_FIELDS:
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
        finally:
            fs.release()
        try:
            return cls(image_size=(size[0], size[1]), **values)  # type: ignore[arg-type]
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from None
