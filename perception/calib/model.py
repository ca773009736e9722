"""The stereo calibration model: :class:`StereoCalibration`, and finding one in a file.

Semantics are those of ``cv2.stereoCalibrate``: a point X_left in the left camera's optical frame
(X right, Y down, Z forward) is ``X_right = R·X_left + T`` in the right camera's. For a
rectified pair whose right camera sits B to the right of the left one, ``R = I`` and
``T = [-B, 0, 0]``. **T is in metres** here, in every file this package writes and, after the
unit conversion each reader documents, in every file it reads (so depths from ``Q`` come out in
metres). A rectified pair may keep different principal points (Middlebury's ``doffs =
cx_right - cx_left``): then ``Z = f·B / (d + doffs)``, and both ``Q`` and
:meth:`StereoCalibration.depth_from_disparity` say so.

The ``read_*`` methods and :func:`load_calibration` (which picks the reader) read the formats of
:mod:`.formats`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

import stereotrack.perception.calib.formats as formats
from stereotrack.perception.calib.checks import (
    DIST_LENGTHS,
    MAX_BASELINE_M,
    RECT_FIELDS,
    RECT_SHAPES,
    CalibrationError,
    check_camera_matrix,
    check_matrix,
    check_positive_int,
    check_rigid_transform,
    check_vector,
    one_line,
)
from stereotrack.perception.calib.geometry import already_rectified, rectified_geometry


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
        put(self, "M1", check_camera_matrix("M1", self.M1))
        put(self, "M2", check_camera_matrix("M2", self.M2))
        put(self, "D1", check_vector("D1", self.D1, DIST_LENGTHS))
        put(self, "D2", check_vector("D2", self.D2, DIST_LENGTHS))
        R = check_matrix("R", self.R, (3, 3))
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
            raise CalibrationError("R: not a rotation matrix")
        put(self, "R", R)
        T = check_vector("T", self.T, (3,))
        b = float(np.linalg.norm(T))
        if not b > 0:
            raise CalibrationError("T: baseline |T| must be positive (T is in metres)")
        if b > MAX_BASELINE_M:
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

        given = {n: getattr(self, n) for n in RECT_FIELDS}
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
                    f"rectification: cv2.stereoRectify failed ({one_line(exc)})"
                ) from None
            computed = {"R1": r1, "R2": r2, "P1": p1, "P2": p2, "Q": q}
            given = {n: computed[n] if v is None else v for n, v in given.items()}
        for n, v in given.items():
            put(self, n, check_matrix(n, v, RECT_SHAPES[n]))
        if not self.P1[0, 0] > 0:
            raise CalibrationError("P1: rectified focal length P1[0,0] must be positive")
        rectified_geometry(self.P1, self.P2)  # a singular P, a vertical pair or B <= 0: refused
        if self.ndisp is not None:
            put(self, "ndisp", check_positive_int("ndisp", self.ndisp))
            if self.ndisp > 1024:
                raise CalibrationError(f"ndisp: at most 1024 px, got {self.ndisp}")
        if self.T_robot_cam is not None:
            put(self, "T_robot_cam", check_rigid_transform("T_robot_cam", self.T_robot_cam))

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
        Q to match) rather than by ``cv2.stereoRectify``, whose P1 differs slightly from K: a
        dataset processed offline must reproduce the live estimates (the tests check them
        within 1e-9 m).
        """
        K = np.asarray(K, dtype=np.float64)
        T = np.array([-float(baseline), 0.0, 0.0])
        size = tuple(image_size)
        mount = None if T_robot_cam is None else np.asarray(T_robot_cam)
        return cls(**already_rectified(K, K, T), image_size=size, T_robot_cam=mount, ndisp=ndisp)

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
        f, B, _, _, doffs = rectified_geometry(self.P1, self.P2)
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
        formats.write_opencv_yaml(self, path, extra)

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
        return formats.read_opencv_yaml(cls, path, image_size)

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
        return formats.read_ros_pair(cls, left_yaml, right_yaml)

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
        return formats.read_camera_info(cls, left, right, labels)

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
        return formats.read_middlebury(cls, calib_txt)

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
        return formats.read_kitti(cls, calib_cam_to_cam_txt, left, right, image_size)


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
    try:
        return _load_calibration(path)
    except CalibrationError as exc:
        head = str(exc).partition(": ")[0]
        if (
            Path(head).suffix.lower() in (".yaml", ".yml", ".xml", ".json", ".txt")
            or Path(head).exists()
        ):
            raise  # names its file already
        raise CalibrationError(f"{path}: {exc}") from None  # a check that did not name the file


def _load_calibration(path: Path) -> StereoCalibration:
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
            f"{path}: calibration: no calibration in this folder; looked for {formats.LOOKED_FOR}"
        )
    if not path.is_file():
        raise CalibrationError(f"{path}: file: no such calibration file or folder")
    suffix = path.suffix.lower()
    if suffix == ".txt":
        kind = formats.sniff_txt(path)
        if kind is None:
            kind = {"calib.txt": "middlebury", "calib_cam_to_cam.txt": "kitti"}.get(
                path.name.lower()
            )
        if kind == "middlebury":
            return StereoCalibration.read_middlebury(path)
        if kind == "kitti":
            return StereoCalibration.read_kitti(path)
    elif suffix in formats.OPENCV_SUFFIXES:
        pair = formats.ros_sibling(path) if suffix in (".yaml", ".yml") else None
        if pair is not None:
            return StereoCalibration.read_ros_pair(*pair)
        try:
            return StereoCalibration.read_opencv_yaml(path)
        except CalibrationError as exc:
            if str(exc) == f"{path}: M1: missing" and formats.looks_like_ros(path):
                raise CalibrationError(
                    f"{path}: M1: missing; this looks like a single ROS camera_info file: pass "
                    "the folder holding left.yaml and right.yaml"
                ) from None
            raise
    raise CalibrationError(f"{path}: calibration: unknown format; looked for {formats.LOOKED_FOR}")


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
