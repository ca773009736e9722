"""Stereo calibrations: the OpenCV model, the calibration files users have, rectification.

:class:`StereoCalibration` follows ``cv2.stereoCalibrate`` (``X_right = R·X_left + T``, **T in
metres**); :func:`load_calibration` reads OpenCV FileStorage YAML/XML, a ROS ``camera_info``
pair, Middlebury ``calib.txt`` or KITTI ``calib_cam_to_cam.txt``; :class:`Rectifier` warps raw
image pairs into the rectified geometry. The modules: :mod:`.checks` (CalibrationError, the
checks of the matrices), :mod:`.geometry` (a rectified pair's f, B, doffs and Q), :mod:`.model`
(StereoCalibration, load_calibration), :mod:`.formats` (the readers and the writer),
:mod:`.rectify` (Rectifier).
"""

from stereotrack.perception.calib.checks import CalibrationError
from stereotrack.perception.calib.model import (
    StereoCalibration,
    check_image_size,
    load_calibration,
)
from stereotrack.perception.calib.rectify import Rectifier

__all__ = [
    "CalibrationError",
    "Rectifier",
    "StereoCalibration",
    "check_image_size",
    "load_calibration",
]
