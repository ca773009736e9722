"""Rectification: warping raw image pairs into the rectified geometry of a calibration."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from stereotrack.perception.calib.checks import CalibrationError
from stereotrack.perception.calib.geometry import rectified_geometry
from stereotrack.perception.calib.model import StereoCalibration, check_image_size

# Rectification maps that move no pixel further than this [px] are the identity.
_IDENTITY_TOL_PX = 1e-3


class Rectifier:
    """Warps raw image pairs into the rectified geometry of a :class:`StereoCalibration`.

    The ``cv2.initUndistortRectifyMap`` maps of both cameras are computed once, as CV_32FC1
    (exact, where CV_16SC2 maps are quantised to 1/32 px).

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
        f, B, cx, cy, doffs = rectified_geometry(calib.P1, calib.P2)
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
