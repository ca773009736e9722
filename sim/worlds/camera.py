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
  ``cx = W/2`` and ``cy = H/2 - 1``, half a pixel right of / above the image centre. Measured:
  the mask centroids of flat square markers facing the camera land on
  :meth:`StereoRig.project` to ~0.02 px at 320×240 and 640×480 (and at odd sizes), against the
  0.5 px offsets that ``((W-1)/2, (H-1)/2)`` leaves (``tests/test_camera.py``).
- OpenGL/EGL (``'egl'``) samples pixel centres, which gives the usual ``((W-1)/2, (H-1)/2)``
  (the OpenGL rule; measured the same way through PyBullet's eglRenderer plugin on Mesa's
  llvmpipe software OpenGL, which loads even on a machine without a GPU).

Set ``StereoRig.renderer`` to the name :func:`select_renderer` returns so ``K`` matches.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from glob import glob
from typing import Literal

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike

__all__ = [
    "StereoFrame",
    "StereoRig",
    "pose_matrix",
    "render_stereo",
    "select_renderer",
]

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


@dataclass(frozen=True)
class StereoRig:
    """A rectified, distortion-free stereo pair mounted on the robot base.

    Attributes:
        width, height: image size [px].
        vfov: vertical field of view [rad]; pixels are square, so f = (H/2)/tan(vfov/2) [px].
        baseline: B [m]; the left camera is at robot +y = +B/2, the right one at -B/2.
        mount_forward: camera centres ahead of the axle midpoint (robot +x) [m].
        mount_height: camera centres above the *floor* [m] (not above the base frame).
        pitch: REP-103 pitch about robot +y [rad]; positive looks down, so the default -0.15
            looks slightly up.
        near, far: OpenGL clip planes [m].
        renderer: the renderer whose pixel sampling the intrinsics follow, 'tiny' or 'egl'
            (see the module docstring); it changes only ``cx``, ``cy``.
    """

    width: int = 320
    height: int = 240
    vfov: float = math.radians(45.0)
    baseline: float = 0.12
    mount_forward: float = 0.10
    mount_height: float = 0.60
    pitch: float = -0.15
    near: float = 0.05
    far: float = 30.0
    renderer: Literal["tiny", "egl"] = "tiny"

    def __post_init__(self) -> None:
        if self.renderer not in ("tiny", "egl"):
            raise ValueError(f"renderer must be 'tiny' or 'egl', not {self.renderer!r}")
        if not (self.width > 0 and self.height > 0):
            raise ValueError("image size must be positive")
        if not (0.0 < self.vfov < math.pi):
            raise ValueError("vfov must be in (0, pi) rad")
        if not self.baseline > 0:
            raise ValueError("baseline must be positive")
        if not (0.0 < self.near < self.far):
            raise ValueError("clip planes need 0 < near < far")

    # ----------------------------------------------------------------- intrinsics
    @property
    def fx(self) -> float:
        """Focal length [px] (square pixels: fx = fy)."""
        return (self.height / 2.0) / math.tan(self.vfov / 2.0)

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
        Z to ~0.02 mm at 1–6 m with the default clip planes (measured in the tests).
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


@dataclass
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


@dataclass(frozen=True)
class RightCameraError:
    """How the *rendered* right camera departs from the nominal rig that perception assumes:
    a calibration error. ``baseline_scale`` multiplies the baseline (the right camera moves,
    the left stays); ``yaw``, ``pitch``, ``roll`` [rad] rotate the right camera about its own
    optical Y (down), X (right) and Z (forward) axes; ``cx_offset`` [px] shifts its principal
    point (a content shift of +cx_offset px in its image)."""

    baseline_scale: float = 1.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    cx_offset: float = 0.0

    def apply(self, T_world_right: np.ndarray, T_world_left: np.ndarray) -> np.ndarray:
        """The rendered right camera's pose, given the nominal poses of both cameras."""
        T = T_world_right.copy()
        left_origin = T_world_left[:3, 3]
        T[:3, 3] = left_origin + self.baseline_scale * (T_world_right[:3, 3] - left_origin)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        r_yaw = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        r_pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
        r_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
        T[:3, :3] = T[:3, :3] @ r_yaw @ r_pitch @ r_roll
        return T

    def projection(self, rig: StereoRig) -> list[float]:
        """The right camera's projection matrix, its principal point shifted by cx_offset."""
        proj = list(rig.projection_matrix)
        # x_ndc = m0·x/(−z) − m8 (column-major, eye looks along −z): shift by 2·du/W
        proj[8] -= 2.0 * self.cx_offset / rig.width
        return proj

    @property
    def is_nominal(self) -> bool:
        return (self.baseline_scale, self.yaw, self.pitch, self.roll, self.cx_offset) == (
            1.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip


def _render(
    client: int,
    rig: StereoRig,
    T_world_cam: np.ndarray,
    renderer: int,
    want_seg: bool,
    projection: list[float] | None = None,
    light_direction: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One ``getCameraImage``: (H×W×3 uint8 RGB, H×W float32 z-buffer, H×W int32 seg or None).
    ``light_direction``: towards the light, world frame (None: the renderer's default)."""
    w, h = rig.width, rig.height
    light = {} if light_direction is None else {"lightDirection": list(light_direction)}
    _, _, rgba, zbuf, seg = p.getCameraImage(
        w,
        h,
        viewMatrix=rig.view_matrix(T_world_cam),
        projectionMatrix=projection or rig.projection_matrix,
        renderer=renderer,
        flags=0 if want_seg else p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
        **light,
    )
    # Row-major with row 0 at the top of the image (numpy arrays when PyBullet has numpy,
    # flat lists otherwise). Without the segmentation flag the seg buffer is uninitialised
    # memory, not -1: never read it then.
    rgb = np.ascontiguousarray(np.reshape(np.asarray(rgba, dtype=np.uint8), (h, w, 4))[:, :, :3])
    depth = np.reshape(np.asarray(zbuf, dtype=np.float32), (h, w))
    return rgb, depth, (np.reshape(np.asarray(seg), (h, w)) if want_seg else None)


def render_stereo(
    client: int,
    rig: StereoRig,
    base_pos: ArrayLike,
    base_quat: ArrayLike,
    base_height: float,
    *,
    t: float,
    mask_body: int | None = None,
    renderer: int = p.ER_TINY_RENDERER,
    right_error: RightCameraError | None = None,
    people: Mapping[int, int] | None = None,
    light_direction: Sequence[float] | None = None,
) -> StereoFrame:
    """Render the left and right images of ``rig`` on the robot base at the given pose.

    Args:
        client: PyBullet physics client id.
        rig: the stereo rig.
        base_pos, base_quat: world pose of the base frame [m], quaternion (x, y, z, w).
        base_height: base frame height over flat floor [m] (= wheel radius).
        t: timestamp to store [s].
        mask_body: body unique id whose left-image pixels to return as ``mask``; None skips the
            segmentation buffer (``ER_NO_SEGMENTATION_MASK``) for both images.
        renderer: ``p.ER_TINY_RENDERER`` or ``p.ER_BULLET_HARDWARE_OPENGL`` (see
            :func:`select_renderer`).
        right_error: render the right camera with this calibration error (perception keeps
            assuming ``rig``).
        people: body unique id → person id, for the frame's ``people`` segmentation (None:
            no people image).
        light_direction: the direction towards the light in the world frame, both images
            (TinyRenderer shades with it; None: PyBullet's default).
    """
    T_left, T_right = rig.camera_poses(base_pos, base_quat, base_height)
    projection = None
    if right_error is not None and not right_error.is_nominal:
        T_right = right_error.apply(T_right, T_left)
        projection = right_error.projection(rig)
    want_seg = mask_body is not None or bool(people)
    left, zbuf, seg = _render(client, rig, T_left, renderer, want_seg, None, light_direction)
    right, _, _ = _render(client, rig, T_right, renderer, False, projection, light_direction)
    # default flags: the seg buffer holds the body unique id (-1 for background)
    mask = None if seg is None or mask_body is None else (seg == mask_body)
    ids = None
    if people:
        lut = np.full(max(max(people), int(seg.max())) + 2, -1, dtype=np.int16)
        for body, pid in people.items():
            lut[body + 1] = pid
        ids = lut[seg + 1]
    return StereoFrame(
        t=float(t),
        left=left,
        right=right,
        depth=rig.depth_to_metric(zbuf),
        mask=mask,
        T_world_left=T_left,
        people=ids,
    )


def select_renderer(client: int, preference: str = "auto") -> tuple[int, str, int | None]:
    """Pick PyBullet's renderer for ``client``: ``(renderer constant, 'tiny' | 'egl', plugin id)``.

    ``preference``:

    - ``'tiny'``: the CPU TinyRenderer, plugin id None.
    - ``'egl'``: OpenGL through PyBullet's ``eglRenderer`` plugin; RuntimeError if it cannot be
      loaded.
    - ``'auto'``: EGL only when a GPU device node (``/dev/nvidia0`` or ``/dev/dri/renderD*``)
      exists, the plugin is installed and ``p.loadPlugin`` returns >= 0; TinyRenderer otherwise.
      On this project's CPU-only machines (no such device nodes) 'auto' is always 'tiny'.

    Pass the name on as ``StereoRig(renderer=name)``: the two renderers put the principal point
    half a pixel apart. Once the EGL plugin is loaded it renders *every* ``getCameraImage`` of
    that client, whatever ``renderer=`` says, until ``p.unloadPlugin(plugin_id)``. Explicit
    'egl' does load on a machine without a GPU through Mesa's llvmpipe software OpenGL, which
    is slower than TinyRenderer at 320×240 and faster at 640×480.
    """
    if preference not in ("tiny", "egl", "auto"):
        raise ValueError(f"renderer must be 'tiny', 'egl' or 'auto', not {preference!r}")
    if preference == "tiny":
        return p.ER_TINY_RENDERER, "tiny", None
    has_gpu = os.path.exists("/dev/nvidia0") or bool(glob("/dev/dri/renderD*"))
    if has_gpu or preference == "egl":
        spec = importlib.util.find_spec("eglRenderer")
        if spec is not None and spec.origin:
            plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
            if plugin >= 0:
                return p.ER_BULLET_HARDWARE_OPENGL, "egl", plugin
    if preference == "egl":
        raise RuntimeError("the EGL renderer plugin (pybullet's eglRenderer) could not be loaded")
    return p.ER_TINY_RENDERER, "tiny", None
