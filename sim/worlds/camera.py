"""The robot's stereo camera pair rendered with PyBullet.

Frames (all transforms are 4x4 homogeneous, ``T_a_b`` maps points from frame b to frame a):

- world: x, y on the floor, z up.
- robot base: REP-103 (x forward, y left, z up), origin at the driving-wheel axle midpoint, which
  stands ``base_height`` (= wheel radius) above the floor.
- camera: OpenCV optical frame (X right, Y down, Z forward along the optical axis). The left
  camera sits at robot ``+y = +B/2``, the right one at ``-B/2``; both share one orientation, so
  the pair is rectified and the right camera is the left one moved by ``+B`` along camera X.

Pixel coordinates (u, v) are *pixel-index* coordinates: the centre of image column i is at u = i
and row 0 is the top of the image. The principal point depends on how the renderer samples a
pixel, with the projection matrix left exactly as ``p.computeProjectionMatrixFOV`` makes it:

- TinyRenderer (``'tiny'``, the CPU renderer) evaluates pixel (i, j) at the *integer* window
  coordinate (i, j) (its rasteriser loops over integer points, bullet3
  ``examples/TinyRenderer/our_gl.cpp``), and PyBullet flips the rows so row 0 is the top. So
  ``cx = W/2`` and ``cy = H/2 - 1``, half a pixel right of / above the image centre (the
  tests check that the mask centroids of flat square markers facing the camera land where
  :meth:`StereoRig.project` puts them).
- OpenGL/EGL (``'egl'``) samples pixel centres, which gives the usual ``((W-1)/2, (H-1)/2)``
  (the OpenGL rule; PyBullet's eglRenderer plugin on Mesa's llvmpipe software OpenGL loads
  even on a machine without a GPU).

Set ``StereoRig.renderer`` to the name :func:`select_renderer` returns so ``K`` matches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass as plain_dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.sim.params import PARAMS

__all__ = ["CalibrationError", "CameraParams", "StereoFrame", "StereoRig", "pose_matrix"]

# OpenCV optical frame (X right, Y down, Z forward) expressed in the REP-103 robot frame
# (x forward, y left, z up), before the mount pitch: columns are the camera axes.
_R_ROBOT_OPTICAL = np.array(
    [
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)
# OpenGL camera frame (X right, Y up, Z backward) from the OpenCV optical frame.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def pose_matrix(pos: ArrayLike, quat: ArrayLike) -> np.ndarray:
    """4x4 transform from a position [m] and a PyBullet quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(c) for c in quat)
    n = x * x + y * y + z * z + w * w
    if not n > 0:
        raise ValueError("quaternion has zero norm")
    s = 2.0 / n
    T = np.eye(4)
    T[:3, :3] = [
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ]
    T[:3, 3] = np.asarray(pos, dtype=float).reshape(3)
    return T


RendererChoice = Literal["auto", "tiny", "egl"]
"""``auto`` uses PyBullet's EGL plugin where a GPU is present, TinyRenderer (CPU) otherwise."""


@dataclass(frozen=True, config=PARAMS)
class CameraParams:
    """The stereo pair on the robot (section ``[camera]``): both cameras share one orientation
    (a rectified pair), the left one at +baseline/2 along the robot's y axis, the right one at
    −baseline/2. Pixels are square, so f = (height/2)/tan(vfov/2). The mount is given in the
    robot frame (REP-103): ``mount_forward`` ahead of the axle midpoint, ``mount_height`` above
    the floor, ``pitch`` about the robot's y axis (positive looks down; the default −0.15 rad
    looks 8.6° up, to see a person's torso from close by). The frame rate is
    ``rates.perception``."""

    baseline: StrictFloat = Field(0.12, gt=0, description="[m] B")
    width: StrictInt = Field(320, ge=16, le=8192, description="[px]")
    height: StrictInt = Field(240, ge=16, le=8192, description="[px]")
    vfov: StrictFloat = Field(
        math.radians(45.0), gt=0, lt=math.pi, description="[rad] vertical field of view"
    )
    mount_forward: StrictFloat = Field(0.10, ge=-1.0, le=1.0, description="[m] ahead of the axle")
    mount_height: StrictFloat = Field(0.60, gt=0, le=3.0, description="[m] above the floor")
    pitch: StrictFloat = Field(
        -0.15, ge=-math.pi / 2, le=math.pi / 2, description="[rad] positive looks down"
    )
    near: StrictFloat = Field(0.05, gt=0, description="[m] OpenGL near clip plane")
    far: StrictFloat = Field(30.0, gt=0, description="[m] OpenGL far clip plane")
    renderer: RendererChoice = "auto"

    @model_validator(mode="after")
    def _clip_planes(self) -> CameraParams:
        if not self.near < self.far:
            raise ValueError(f"near: {self.near} must be < far ({self.far})")
        return self

    @property
    def focal_px(self) -> float:
        """Focal length f [px] (square pixels: fx = fy)."""
        return (self.height / 2.0) / math.tan(self.vfov / 2.0)

    @property
    def hfov(self) -> float:
        """Horizontal field of view [rad]: 2·atan((width/2)/f)."""
        return 2.0 * math.atan(0.5 * self.width / self.focal_px)


@dataclass(frozen=True, config=PARAMS)
class StereoRig(CameraParams):
    """A rectified, distortion-free stereo pair mounted on the robot base: the camera
    parameters with the renderer resolved (``tiny`` or ``egl``, see the module docstring), which
    fixes where the principal point is."""

    renderer: Literal["tiny", "egl"] = "tiny"

    # ----------------------------------------------------------------- intrinsics
    @property
    def fx(self) -> float:
        """Focal length [px] (square pixels: fx = fy)."""
        return self.focal_px

    @property
    def fy(self) -> float:
        """Focal length [px] (= fx)."""
        return self.fx

    @property
    def cx(self) -> float:
        """Principal point column [px], pixel-index convention: W/2 ('tiny'), (W-1)/2 ('egl')."""
        return self.width / 2.0 if self.renderer == "tiny" else (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        """Principal point row [px], pixel-index convention: H/2-1 ('tiny'), (H-1)/2 ('egl')."""
        return self.height / 2.0 - 1.0 if self.renderer == "tiny" else (self.height - 1) / 2.0

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (same for both cameras)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @cached_property
    def projection_matrix(self) -> list[float]:
        """PyBullet's 16-float OpenGL projection matrix, computed once."""
        # lazily: the rig's geometry is used without the simulator
        from stereotrack.sim.worlds.bullet import p

        return list(
            p.computeProjectionMatrixFOV(
                math.degrees(self.vfov), self.width / self.height, self.near, self.far
            )
        )

    # ----------------------------------------------------------------- extrinsics
    def mount_pose_robot(
        self, base_height: float, side: Literal["left", "right"] = "left"
    ) -> np.ndarray:
        """4x4 robot-base-from-camera transform ``T_base_cam`` (left camera by default).

        Args:
            base_height: height [m] of the base frame over the floor (= wheel radius); the
                camera's z in the base frame is ``mount_height - base_height``.
            side: ``'left'`` (robot +y = +B/2) or ``'right'`` (-B/2).
        """
        c, s = math.cos(self.pitch), math.sin(self.pitch)
        r_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # rotation about +y
        if side == "left":
            y = self.baseline / 2.0
        elif side == "right":
            y = -self.baseline / 2.0
        else:
            raise ValueError(f"side must be 'left' or 'right', not {side!r}")
        T = np.eye(4)
        T[:3, :3] = r_pitch @ _R_ROBOT_OPTICAL
        T[:3, 3] = [self.mount_forward, y, self.mount_height - base_height]
        return T

    def camera_poses(
        self, base_pos: ArrayLike, base_quat: ArrayLike, base_height: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """World-from-camera transforms ``(T_world_left, T_world_right)`` of the optical frames.

        Args:
            base_pos: base frame origin in the world [m].
            base_quat: base orientation, PyBullet quaternion (x, y, z, w); the full 6-DoF pose is
                used, so chassis pitch and roll move the cameras too.
            base_height: z [m] of the base frame when the robot stands on flat floor (= wheel
                radius), so that ``mount_height`` is measured from the floor.
        """
        T_world_base = pose_matrix(base_pos, base_quat)
        return (
            T_world_base @ self.mount_pose_robot(base_height, "left"),
            T_world_base @ self.mount_pose_robot(base_height, "right"),
        )

    @staticmethod
    def view_matrix(T_world_cam: np.ndarray) -> list[float]:
        """PyBullet's 16-float view matrix (column-major, like ``p.computeViewMatrix``).

        ``T_world_cam`` is the OpenCV optical frame's pose; the view matrix is the inverse pose
        of the matching OpenGL camera frame (X right, Y up, Z backward).
        """
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_cam must be 4x4, got shape {T.shape}")
        T_world_gl = T @ _CV_TO_GL
        R, t = T_world_gl[:3, :3], T_world_gl[:3, 3]
        V = np.eye(4)
        V[:3, :3] = R.T
        V[:3, 3] = -R.T @ t
        return V.flatten(order="F").tolist()

    # ----------------------------------------------------------------- image geometry
    def depth_to_metric(self, zbuffer: ArrayLike) -> np.ndarray:
        """Metric depth Z [m] along the optical axis from PyBullet's nonlinear depth buffer.

        ``Z = far·near / (far - (far - near)·d)`` for buffer values d in [0, 1]; d = 1 (nothing
        hit, the far plane) gives ``inf``. Returns float32. TinyRenderer's float32 buffer gives
        Z to a fraction of a millimetre at 1–6 m with the default clip planes (the tests
        check it).
        """
        d = np.asarray(zbuffer, dtype=np.float64)
        n, f = self.near, self.far
        with np.errstate(divide="ignore"):
            z = np.where(d >= 1.0, np.inf, f * n / (f - (f - n) * d))
        return z.astype(np.float32)

    def project(self, points_cam: ArrayLike) -> np.ndarray:
        """(N, 2) pixel coordinates (u, v) of (N, 3) points in the optical frame [m].

        Pixel-index convention: the centre of column i is u = i, row 0 is the top.
        """
        P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        z = P[:, 2]
        u = self.fx * P[:, 0] / z + self.cx
        v = self.fy * P[:, 1] / z + self.cy
        return np.stack([u, v], axis=1)


@plain_dataclass
class StereoFrame:
    """One rendered stereo pair.

    Attributes:
        t: simulation time [s].
        left, right: H×W×3 uint8 RGB images, row 0 at the top.
        depth: H×W float32 metric depth Z [m] along the left camera's optical axis, inf where
            nothing was hit.
        mask: H×W bool, pixels of the requested body in the left image; None if not requested.
        T_world_left: 4x4 world-from-left-camera (OpenCV optical frame) transform.
        people: H×W int16, the id of the person each left-image pixel shows (−1: nobody);
            None if the world has no people to segment.
    """

    t: float
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    mask: np.ndarray | None
    T_world_left: np.ndarray
    people: np.ndarray | None = None

    def person_mask(self, pid: int) -> np.ndarray | None:
        """H×W bool: the left-image pixels of person ``pid`` (None without people)."""
        return None if self.people is None else self.people == pid


@dataclass(frozen=True, config=PARAMS)
class CalibrationError:
    """How the *rendered* right camera departs from the nominal rig that perception assumes
    (in section ``[noise]``): ``calib_baseline_scale`` multiplies the baseline (the right camera
    moves, the left stays); ``calib_yaw``, ``calib_pitch``, ``calib_roll`` rotate the right
    camera about its own optical Y (down), X (right) and Z (forward) axes;
    ``calib_cx_offset`` shifts its principal point (a content shift of that many pixels)."""

    calib_baseline_scale: StrictFloat = Field(1.0, gt=0.5, lt=2.0, description="[-]")
    calib_yaw: StrictFloat = Field(0.0, ge=-0.2, le=0.2, description="[rad]")
    calib_pitch: StrictFloat = Field(0.0, ge=-0.2, le=0.2, description="[rad]")
    calib_roll: StrictFloat = Field(0.0, ge=-0.2, le=0.2, description="[rad]")
    calib_cx_offset: StrictFloat = Field(0.0, ge=-50, le=50, description="[px]")

    def apply(self, T_world_right: np.ndarray, T_world_left: np.ndarray) -> np.ndarray:
        """The rendered right camera's pose, given the nominal poses of both cameras."""
        T = T_world_right.copy()
        left_origin = T_world_left[:3, 3]
        T[:3, 3] = left_origin + self.calib_baseline_scale * (T_world_right[:3, 3] - left_origin)
        cy, sy = math.cos(self.calib_yaw), math.sin(self.calib_yaw)
        cp, sp = math.cos(self.calib_pitch), math.sin(self.calib_pitch)
        cr, sr = math.cos(self.calib_roll), math.sin(self.calib_roll)
        r_yaw = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        r_pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
        r_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
        T[:3, :3] = T[:3, :3] @ r_yaw @ r_pitch @ r_roll
        return T

    def projection(self, rig: StereoRig) -> list[float]:
        """The right camera's projection matrix, its principal point shifted by cx_offset."""
        proj = list(rig.projection_matrix)
        # x_ndc = m0·x/(−z) − m8 (column-major, eye looks along −z): shift by 2·du/W
        proj[8] -= 2.0 * self.calib_cx_offset / rig.width
        return proj

    @property
    def is_nominal(self) -> bool:
        return (
            self.calib_baseline_scale, self.calib_yaw, self.calib_pitch, self.calib_roll,
            self.calib_cx_offset,
        ) == (
            1.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
