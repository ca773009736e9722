"""Rendering the stereo pair with PyBullet (TinyRenderer on the CPU, or the EGL plugin): the
one place besides the PyBullet world that calls the simulator for images. The rig's geometry
and the pixel conventions are :mod:`.camera`'s."""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Mapping, Sequence
from glob import glob

import numpy as np
from numpy.typing import ArrayLike

from stereotrack.sim.worlds.bullet import p
from stereotrack.sim.worlds.camera import CalibrationError, StereoFrame, StereoRig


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
    right_error: CalibrationError | None = None,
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
