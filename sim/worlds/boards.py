"""Chessboard calibration images rendered by the stereo rig (PyBullet, CPU renderer).

A flat chessboard (black squares as an exact mesh on a white plate, no texture, so the corners
sit exactly where the geometry puts them) is placed at poses drawn from a generator in front of
a :class:`~.camera.StereoRig`, and both cameras render it. These images stand in for the
chessboard pictures a user takes of a real rig: ``stereotrack calibrate`` on them must recover
the rig's own intrinsics and baseline.

Rendering realism: each image is rendered ``supersample`` times larger and box-filtered down
(pixels integrate light over their area, so board edges are anti-aliased as a real sensor's
are), the projection shifted so that the filtered image keeps the rig's principal point exactly;
pixels where nothing was hit show a random block background that is identical in both images
(a background at infinity, zero disparity); Gaussian read noise is added last.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from stereotrack.sim.worlds.bullet import p
from stereotrack.sim.worlds.camera import StereoRig

__all__ = ["BoardRender", "ChessboardScene", "board_object_points"]

# Albedo of the board's white plate and black squares, and the light of the CPU renderer:
# mostly ambient, so a tilted board keeps its contrast.
_WHITE, _BLACK = 0.92, 0.07
_LIGHT = {"lightAmbientCoeff": 0.75, "lightDiffuseCoeff": 0.3, "lightSpecularCoeff": 0.0}
_PLATE_DEPTH = 0.002  # [m] thickness of the white plate
_PLATE_GAP = 0.0005  # [m] the plate starts this far behind the squares (no z-fighting)
_SAMPLE_TRIES = 10_000


def board_object_points(cols: int, rows: int, square: float) -> np.ndarray:
    """(cols·rows, 3) inner-corner coordinates [m] in the board frame, row by row, z = 0
    (OpenCV's order: ``cols`` corners per row)."""
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(i.size)], axis=1)


@dataclass(frozen=True)
class BoardRender:
    """One rendered pair: RGB uint8 images and the board's pose in the left optical frame
    (``T_left_board``: board frame → left camera, the board frame's origin at the first inner
    corner, x along a row of corners, y down the columns, z into the board)."""

    left: np.ndarray
    right: np.ndarray
    T_left_board: np.ndarray


class ChessboardScene:
    """A chessboard of ``cols`` × ``rows`` inner corners with squares of ``square`` metres,
    rendered by ``rig`` (its own PyBullet client; use as a context manager or ``close()``).

    Args:
        rig: the stereo rig (its size, focal length, baseline; TinyRenderer sampling).
        cols, rows: inner corners per row and per column.
        square: square side [m].
        margin: white border around the squares [squares].
        supersample: render this many times larger and box-filter down (>= 1).
        noise_sigma: Gaussian read noise [grey levels], 0 for none.
    """

    def __init__(
        self,
        rig: StereoRig,
        cols: int = 9,
        rows: int = 6,
        square: float = 0.04,
        *,
        margin: float = 1.0,
        supersample: int = 2,
        noise_sigma: float = 1.5,
    ) -> None:
        if rig.renderer != "tiny":
            raise ValueError("ChessboardScene renders with TinyRenderer: rig.renderer='tiny'")
        if cols < 2 or rows < 2 or not square > 0 or margin < 0 or supersample < 1:
            raise ValueError(
                "board needs cols, rows >= 2, square > 0, margin >= 0 and supersample >= 1"
            )
        self.rig, self.cols, self.rows, self.square = rig, int(cols), int(rows), float(square)
        self.margin, self.s, self.noise_sigma = float(margin), int(supersample), float(noise_sigma)
        self._hi = dataclasses.replace(rig, width=rig.width * self.s, height=rig.height * self.s)
        self._projection = self._shifted_projection()
        self.client = p.connect(p.DIRECT)
        try:
            self._bodies = self._build()
        except Exception:
            self.close()
            raise

    # ----------------------------------------------------------------- scene
    def _shifted_projection(self) -> list[float]:
        """The hi-res projection whose box-filtered image has the rig's principal point.

        A box filter of factor s maps hi-res pixel index u' to u = (u' - (s-1)/2)/s, so the
        hi-res principal point must be s·cx + (s-1)/2 (and likewise for rows); the OpenGL
        projection's third column shifts it (x_ndc = m0·x/(−z) − m8, y_ndc = m5·y/(−z) − m9,
        image rows growing downward)."""
        s, hi, rig = self.s, self._hi, self.rig
        du = s * rig.cx + 0.5 * (s - 1) - hi.cx
        dv = s * rig.cy + 0.5 * (s - 1) - hi.cy
        proj = list(hi.projection_matrix)
        proj[8] -= 2.0 * du / hi.width
        proj[9] += 2.0 * dv / hi.height
        return proj

    def _build(self) -> tuple[int, int]:
        c, sq, m = self.client, self.square, self.margin
        nx, ny = self.cols + 1, self.rows + 1  # squares per row / column
        verts: list[list[float]] = []
        idx: list[int] = []
        for j in range(ny):
            for i in range(nx):
                if (i + j) % 2:
                    continue
                # board frame: first inner corner at the origin, x along a row, y down
                x0, y0 = (i - 1) * sq, (j - 1) * sq
                k = len(verts)
                verts += [[x0, y0, 0.0], [x0 + sq, y0, 0.0], [x0 + sq, y0 + sq, 0.0],
                          [x0, y0 + sq, 0.0]]  # fmt: skip
                # wound to face -z (towards a camera looking along +z of the board)
                idx += [k, k + 2, k + 1, k, k + 3, k + 2]
        squares = p.createVisualShape(
            p.GEOM_MESH, vertices=verts, indices=idx, normals=[[0.0, 0.0, -1.0]] * len(verts),
            rgbaColor=[_BLACK, _BLACK, _BLACK, 1.0], physicsClientId=c,
        )  # fmt: skip
        lo_x, hi_x = -(1 + m) * sq, (nx - 1 + m) * sq
        lo_y, hi_y = -(1 + m) * sq, (ny - 1 + m) * sq
        plate = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[0.5 * (hi_x - lo_x), 0.5 * (hi_y - lo_y), 0.5 * _PLATE_DEPTH],
            visualFramePosition=[
                0.5 * (lo_x + hi_x),
                0.5 * (lo_y + hi_y),
                0.5 * _PLATE_DEPTH + _PLATE_GAP,
            ],
            rgbaColor=[_WHITE, _WHITE, _WHITE, 1.0],
            physicsClientId=c,
        )
        self._outline = np.array([[lo_x, lo_y, 0], [hi_x, lo_y, 0], [hi_x, hi_y, 0],
                                  [lo_x, hi_y, 0]], dtype=float)  # fmt: skip
        return (
            p.createMultiBody(0.0, -1, squares, physicsClientId=c),
            p.createMultiBody(0.0, -1, plate, physicsClientId=c),
        )

    # ----------------------------------------------------------------- poses
    def sample_pose(
        self,
        rng: np.random.Generator,
        *,
        fill: tuple[float, float] = (0.35, 0.75),
        max_tilt: float = math.radians(40.0),
        max_roll: float = math.radians(20.0),
        border: float = 4.0,
    ) -> np.ndarray:
        """A board pose ``T_left_board`` with the whole board inside both images.

        The board covers a fraction ``fill`` of the image width (which sets its distance), is
        tilted up to ``max_tilt`` [rad] about its x and y axes and rolled up to ``max_roll``
        [rad] in its plane, and keeps ``border`` [px] clear of the image edges in both images.
        """
        rig = self.rig
        cx_b = 0.5 * self.cols * self.square - 0.5 * self.square
        cy_b = 0.5 * self.rows * self.square - 0.5 * self.square
        width = float(np.ptp(self._outline[:, 0]))
        T_right_left = np.eye(4)
        T_right_left[0, 3] = -rig.baseline  # X_right = X_left - B along X
        for _ in range(_SAMPLE_TRIES):
            z = rig.fx * width / (rng.uniform(*fill) * rig.width)
            u, v = rng.uniform(0, rig.width), rng.uniform(0, rig.height)
            centre = np.array([(u - rig.cx) * z / rig.fx, (v - rig.cy) * z / rig.fy, z])
            a, b = rng.uniform(-max_tilt, max_tilt, 2)
            r = rng.uniform(-max_roll, max_roll)
            R = _rot_x(a) @ _rot_y(b) @ _rot_z(r)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = centre - R @ np.array([cx_b, cy_b, 0.0])
            ok = True
            for T_cam in (T, T_right_left @ T):
                pts = (T_cam[:3, :3] @ self._outline.T).T + T_cam[:3, 3]
                if np.any(pts[:, 2] <= rig.near):
                    ok = False
                    break
                uv = rig.project(pts)
                if not (np.all(uv >= border) and np.all(uv[:, 0] <= rig.width - 1 - border)
                        and np.all(uv[:, 1] <= rig.height - 1 - border)):  # fmt: skip
                    ok = False
                    break
            if ok:
                return T
        raise RuntimeError("no board pose fits both images; lower fill or max_tilt")

    # ----------------------------------------------------------------- rendering
    def render(self, T_left_board: np.ndarray, rng: np.random.Generator) -> BoardRender:
        """Render the board at ``T_left_board`` in both cameras; ``rng`` draws the background
        and the noise."""
        rig, hi, c = self.rig, self._hi, self.client
        T_world_left, T_world_right = rig.camera_poses([0.0, 0.0, 0.0], [0, 0, 0, 1], 0.0)
        T_world_board = T_world_left @ np.asarray(T_left_board, dtype=float)
        quat = _quaternion(T_world_board[:3, :3])
        for body in self._bodies:
            p.resetBasePositionAndOrientation(body, T_world_board[:3, 3], quat, physicsClientId=c)
        background = _background(rng, hi.height, hi.width)
        images = []
        for T_world_cam in (T_world_left, T_world_right):
            _, _, rgba, zbuf, _ = p.getCameraImage(
                hi.width, hi.height, viewMatrix=hi.view_matrix(T_world_cam),
                projectionMatrix=self._projection, renderer=p.ER_TINY_RENDERER,
                flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=c, **_LIGHT,
            )  # fmt: skip
            img = np.reshape(np.asarray(rgba, dtype=np.uint8), (hi.height, hi.width, 4))[..., :3]
            empty = np.reshape(np.asarray(zbuf, dtype=np.float32), (hi.height, hi.width)) >= 1.0
            img = np.where(empty[..., None], background, img).astype(np.float32)
            if self.s > 1:
                img = cv2.resize(img, (rig.width, rig.height), interpolation=cv2.INTER_AREA)
            if self.noise_sigma > 0:
                img = img + rng.normal(0.0, self.noise_sigma, img.shape)
            images.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        return BoardRender(images[0], images[1], np.array(T_left_board, dtype=float))

    def pairs(self, n: int, rng: np.random.Generator, **pose_kw) -> Iterator[BoardRender]:
        """``n`` pairs at poses from :meth:`sample_pose` (keywords passed on)."""
        for _ in range(int(n)):
            yield self.render(self.sample_pose(rng, **pose_kw), rng)

    def close(self) -> None:
        if getattr(self, "client", None) is not None:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = None

    def __enter__(self) -> ChessboardScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Random grey-brown blocks of several sizes (a cluttered, textured background)."""
    out = np.zeros((h, w), dtype=np.float32)
    for block, weight in ((h // 6, 0.5), (h // 24, 0.3), (h // 96, 0.2)):
        block = max(block, 1)
        small = rng.random((h // block + 1, w // block + 1)).astype(np.float32)
        out += weight * np.kron(small, np.ones((block, block), np.float32))[:h, :w]
    grey = 40.0 + 170.0 * out
    return np.stack([grey, grey * 0.95, grey * 0.85], axis=-1)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return x, y, z, w
