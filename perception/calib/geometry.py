"""The geometry of a horizontally rectified pair: f, B, cx, cy, doffs and OpenCV's ``Q``.

P1, P2 are the rectified 3x4 projections [px]; B comes out in metres because ``P2[0,3] = -f·B``
with B in metres. A pair may keep different principal points (Middlebury's ``doffs =
cx_right - cx_left``): then ``Z = f·B / (d + doffs)``.
"""

from __future__ import annotations

import numpy as np

from stereotrack.perception.calib.checks import CalibrationError


def rectified_geometry(P1: np.ndarray, P2: np.ndarray) -> tuple[float, float, float, float, float]:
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


def q_matrix(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """OpenCV's disparity-to-depth matrix for rectified P1, P2 (the ``cv2.stereoRectify`` form).

    ``Q·(u, v, d, 1) = (u - cx, v - cy, f, (d + doffs)/B)``, i.e. ``Z = f·B/(d + doffs)`` [m].
    """
    f, B, cx, cy, doffs = rectified_geometry(P1, P2)
    return np.array(
        [
            [1.0, 0.0, 0.0, -cx],
            [0.0, 1.0, 0.0, -cy],
            [0.0, 0.0, 0.0, f],
            [0.0, 0.0, 1.0 / B, doffs / B],
        ]
    )


def rectified_pair(K1: np.ndarray, K2: np.ndarray, T: np.ndarray) -> dict[str, np.ndarray]:
    """R1 R2 P1 P2 Q of images that are already rectified (with camera matrices K1, K2)."""
    B = -float(T[0])
    P1 = np.hstack([K1, np.zeros((3, 1))])
    P2 = np.hstack([K2, np.array([[-K2[0, 0] * B], [0.0], [0.0]])])
    return {"R1": np.eye(3), "R2": np.eye(3), "P1": P1, "P2": P2, "Q": q_matrix(P1, P2)}


def already_rectified(M1: np.ndarray, M2: np.ndarray, T: np.ndarray) -> dict[str, np.ndarray]:
    """The calibration fields (all but ``image_size``) of a distortion-free pair whose images
    are already rectified (R = I) with camera matrices M1, M2 and translation T [m]: the
    rectification written out exactly (:func:`rectified_pair`)."""
    return {
        "M1": M1,
        "D1": np.zeros(5),
        "M2": M2,
        "D2": np.zeros(5),
        "R": np.eye(3),
        "T": T,
        **rectified_pair(M1, M2, T),
    }
