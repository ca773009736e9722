"""CalibrationError and the checks every matrix of a calibration passes.

Each check returns the value as a read-only float64 array (or an int) and raises
:class:`CalibrationError` with one line naming the field and what is wrong; callers that read a
file prefix the file's name.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

# A baseline this long [m] is a calibration written in millimetres, not a plausible rig.
MAX_BASELINE_M = 10.0
DIST_LENGTHS = (4, 5, 8, 12, 14)  # the distortion vector lengths OpenCV accepts
RECT_FIELDS = ("R1", "R2", "P1", "P2", "Q")  # a calibration's rectification
RECT_SHAPES = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}


class CalibrationError(ValueError):
    """A calibration that cannot be used; the message is one line naming the field."""


def one_line(text: str) -> str:
    """``text`` with every run of white space (newlines too) folded into one space."""
    return " ".join(str(text).split())


def check_matrix(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: not a numeric matrix ({one_line(exc)})") from None
    if a.shape != shape:
        want = "x".join(map(str, shape))
        raise CalibrationError(f"{name}: expected a {want} matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name}: contains non-finite values")
    a.setflags(write=False)
    return a


def check_vector(name: str, value: ArrayLike, lengths: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: not a numeric vector ({one_line(exc)})") from None
    if a.ndim > 2 or (a.ndim == 2 and 1 not in a.shape) or a.size not in lengths:
        want = " or ".join(map(str, lengths))
        raise CalibrationError(f"{name}: expected a vector of {want} values, got shape {a.shape}")
    a = a.reshape(-1)
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name}: contains non-finite values")
    a.setflags(write=False)
    return a


def check_camera_matrix(name: str, value: ArrayLike) -> np.ndarray:
    M = check_matrix(name, value, (3, 3))
    if not (M[0, 0] > 0 and M[1, 1] > 0):
        raise CalibrationError(f"{name}: focal lengths fx, fy must be positive")
    if not np.allclose(M[2], [0.0, 0.0, 1.0]) or M[1, 0] != 0.0:
        raise CalibrationError(f"{name}: not a camera matrix (last row must be [0, 0, 1])")
    if abs(np.linalg.det(M)) < 1e-12 * max(1.0, M[0, 0] * M[1, 1]):
        raise CalibrationError(f"{name}: singular camera matrix")
    return M


def check_rigid_transform(name: str, value: ArrayLike) -> np.ndarray:
    T = check_matrix(name, value, (4, 4))
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise CalibrationError(f"{name}: not a rigid transform (last row must be [0, 0, 0, 1])")
    Rm = T[:3, :3]
    if not (np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-6) and np.linalg.det(Rm) > 0):
        raise CalibrationError(f"{name}: not a rigid transform (top-left 3x3 is not a rotation)")
    return T


def check_positive_int(name: str, value: object) -> int:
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
