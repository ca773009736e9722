"""The stereo rig against real TinyRenderer images (PyBullet DIRECT, no GPU, no display).

What is exactly measurable: a flat square plate *parallel to the image plane* images as an exact
square (a plane parallel to the image plane is only scaled by perspective), so the centroid of
its segmentation mask is the projection of the plate's centre up to pixel quantisation (~0.05 px
for a ~30 px square turned off the pixel grid). A sphere's outline is an ellipse whose centre is
not the projection of the sphere's centre off-axis, so spheres are not used. The plates are
visual-only bodies 20 µm thick, so their side faces add nothing measurable.
"""

from __future__ import annotations

import math
import os
from glob import glob

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from stereotrack.sim.worlds.camera import StereoRig, pose_matrix
from stereotrack.sim.worlds.render import render_stereo, select_renderer

RIG = StereoRig()  # 320×240, the project's default
BASE_HEIGHT = 0.08  # wheel radius [m]
BASE_POS = np.array([0.4, -0.3, BASE_HEIGHT + 0.004])
BASE_QUAT = p.getQuaternionFromEuler([-0.03, 0.04, 0.6])  # roll, pitch (nose down), yaw
HALF_THICK = 1e-5  # plate half thickness [m]
# plate centres in the left camera's optical frame [m]: X right, Y down, Z forward, 1–6 m,
# spread over the field of view (the image spans |X/Z| < 0.55, |Y/Z| < 0.41)
PLATES_CAM = [
    (-0.40, -0.25, 1.2),
    (0.55, 0.30, 2.0),
    (0.05, -0.10, 3.1),
    (-1.45, 0.55, 4.0),
    (1.60, -1.00, 5.0),
    (-0.80, 0.60, 6.0),
]


def _quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet (x, y, z, w) quaternion of a rotation matrix (R is proper; trace branch safe)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    x = math.copysign(
        math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2.0, R[2, 1] - R[1, 2]
    )
    y = math.copysign(
        math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2.0, R[0, 2] - R[2, 0]
    )
    z = math.copysign(
        math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2.0, R[1, 0] - R[0, 1]
    )
    return x, y, z, w


def _add_plate(client: int, T_world_cam: np.ndarray, X_cam, half: float, spin: float) -> int:
    """A thin square plate centred at X_cam (camera frame), facing the camera, turned by spin."""
    c, s = math.cos(spin), math.sin(spin)
    R = T_world_cam[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pos = (T_world_cam @ np.r_[X_cam, 1.0])[:3]
    vis = p.createVisualShape(
        p.GEOM_BOX,
        halfExtents=[half, half, HALF_THICK],
        rgbaColor=[1.0, 0.1, 0.1, 1.0],
        physicsClientId=client,
    )
    return p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=vis,
        basePosition=pos.tolist(),
        baseOrientation=_quat_from_matrix(R),
        physicsClientId=client,
    )


@pytest.fixture(scope="module")
def scene():
    client = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    p.loadURDF("plane.urdf", physicsClientId=client)
    T_left, _ = RIG.camera_poses(BASE_POS, BASE_QUAT, BASE_HEIGHT)
    plates = []  # (body id, world position of the plate's front-face centre)
    for i, X in enumerate(PLATES_CAM):
        body = _add_plate(client, T_left, X, half=0.05 * X[2], spin=0.3 + 0.2 * i)
        face_world = (T_left @ np.array([X[0], X[1], X[2] - HALF_THICK, 1.0]))[:3]
        plates.append((body, face_world))
    yield client, plates
    p.disconnect(client)


def _centroid(mask: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    assert u.size > 200, "plate too small or not visible"
    assert u.min() > 0 and v.min() > 0, "plate touches the image border"
    assert u.max() < mask.shape[1] - 1 and v.max() < mask.shape[0] - 1
    return np.array([u.mean(), v.mean()])


def _right_camera_base_pos() -> np.ndarray:
    """The base position that puts the *left* camera where the right one is (B along -y_robot)."""
    R_world_base = pose_matrix(BASE_POS, BASE_QUAT)[:3, :3]
    return BASE_POS - RIG.baseline * R_world_base[:, 1]


# ------------------------------------------------------------------ pure geometry


def test_intrinsics():
    f = 120.0 / math.tan(math.radians(22.5))
    assert RIG.fx == pytest.approx(f) and RIG.fy == RIG.fx
    # TinyRenderer samples pixel (i, j) at integer window coordinates: cx = W/2, cy = H/2 - 1
    assert (RIG.cx, RIG.cy) == (160.0, 119.0)
    egl = StereoRig(renderer="egl")
    assert (egl.cx, egl.cy) == (159.5, 119.5)
    assert np.array_equal(RIG.K, [[f, 0, 160.0], [0, f, 119.0], [0, 0, 1]])
    assert RIG.projection_matrix == list(p.computeProjectionMatrixFOV(45.0, 320 / 240, 0.05, 30.0))
    assert RIG.projection_matrix is RIG.projection_matrix  # computed once
    with pytest.raises(ValueError):
        StereoRig(renderer="vulkan")


def test_camera_poses_follow_the_base():
    rig = StereoRig(pitch=-0.15)
    # robot at (1, 2) on flat floor, heading +y (yaw 90°)
    T_l, T_r = rig.camera_poses(
        [1.0, 2.0, BASE_HEIGHT], p.getQuaternionFromEuler([0, 0, math.pi / 2]), BASE_HEIGHT
    )
    # robot x = world +y, robot y (left) = world -x
    assert np.allclose(T_l[:3, 3], [1.0 - 0.06, 2.0 + 0.10, 0.60])
    assert np.allclose(T_r[:3, 3], [1.0 + 0.06, 2.0 + 0.10, 0.60])
    assert np.allclose(T_r[:3, :3], T_l[:3, :3])
    # optical axis: ahead and 0.15 rad up (negative pitch looks up); X right = world +x
    assert np.allclose(T_l[:3, 2], [0.0, math.cos(0.15), math.sin(0.15)])
    assert np.allclose(T_l[:3, 0], [1.0, 0.0, 0.0])
    assert np.linalg.det(T_l[:3, :3]) == pytest.approx(1.0)
    # right camera = left camera moved by +B along camera X
    assert np.allclose(np.linalg.inv(T_l) @ T_r[:, 3], [0.12, 0, 0, 1])
    # chassis pitched 0.1 rad nose-down: the cameras tilt with it
    T_l2, _ = rig.camera_poses(
        [0, 0, BASE_HEIGHT], p.getQuaternionFromEuler([0, 0.1, 0]), BASE_HEIGHT
    )
    assert math.asin(T_l2[2, 2]) == pytest.approx(0.05)
    # robot base from left camera
    M = rig.mount_pose_robot(BASE_HEIGHT)
    assert np.allclose(M[:3, 3], [0.10, 0.06, 0.60 - BASE_HEIGHT])
    assert np.allclose(M[:3, 2], [math.cos(0.15), 0.0, math.sin(0.15)])


def test_view_matrix_matches_pybullet_lookat():
    eye, target, up = np.array([1.0, -2.0, 0.7]), np.array([4.0, 1.0, 1.5]), np.array([0, 0, 1.0])
    z = (target - eye) / np.linalg.norm(target - eye)  # optical axis
    x = np.cross(z, up)
    x /= np.linalg.norm(x)  # right
    y = np.cross(z, x)  # down
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    ours = RIG.view_matrix(T)
    theirs = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
    assert np.allclose(ours, theirs, atol=1e-6)


def test_depth_to_metric_and_project():
    n, f = RIG.near, RIG.far
    z = RIG.depth_to_metric(np.array([[0.0, 1.0, (f / (f - n)) * (1 - n / 3.0)]]))
    assert z.dtype == np.float32
    assert z[0, 0] == pytest.approx(n) and np.isinf(z[0, 1]) and z[0, 2] == pytest.approx(3.0)
    uv = RIG.project([[0.0, 0.0, 2.0], [1.0, -0.5, 2.0]])
    assert np.allclose(uv, [[RIG.cx, RIG.cy], [RIG.cx + RIG.fx / 2, RIG.cy - RIG.fy / 4]])


def test_select_renderer_tiny_and_auto():
    client = p.connect(p.DIRECT)
    try:
        assert select_renderer(client, "tiny") == (p.ER_TINY_RENDERER, "tiny", None)
        if not (os.path.exists("/dev/nvidia0") or glob("/dev/dri/renderD*")):
            assert select_renderer(client, "auto") == (p.ER_TINY_RENDERER, "tiny", None)
        with pytest.raises(ValueError, match="renderer"):
            select_renderer(client, "fast")
    finally:
        p.disconnect(client)


# ------------------------------------------------------------------ rendered images


def test_plates_land_where_K_projects_them(scene):
    client, plates = scene
    errs, disp_errs = [], []
    base_right = _right_camera_base_pos()
    depth_errs = []
    for body, face_world in plates:
        fl = render_stereo(client, RIG, BASE_POS, BASE_QUAT, BASE_HEIGHT, t=0.0, mask_body=body)
        fr = render_stereo(client, RIG, base_right, BASE_QUAT, BASE_HEIGHT, t=0.0, mask_body=body)
        assert np.allclose(fr.T_world_left, RIG.camera_poses(BASE_POS, BASE_QUAT, BASE_HEIGHT)[1])
        # the stand-in right view is the rendered right image
        assert np.mean(fr.left != fl.right) < 1e-3
        # the plate's known centre through T_world_left and K
        face = (np.linalg.inv(fl.T_world_left) @ np.r_[face_world, 1.0])[:3]
        uv = RIG.project(face[None])[0]
        c_left = _centroid(fl.mask)
        c_right = _centroid(fr.mask)
        errs.append(np.abs(c_left - uv).max())
        # rectified: same row; shifted left by exactly f·B/Z in the right image
        assert abs(c_right[1] - c_left[1]) < 0.2
        disp_errs.append(abs((c_left[0] - c_right[0]) - RIG.fx * RIG.baseline / face[2]))
        # metric depth over the whole face (constant Z: the face is parallel to the image)
        inner = fl.mask & np.roll(fl.mask, 2, 0) & np.roll(fl.mask, -2, 0)
        inner &= np.roll(fl.mask, 2, 1) & np.roll(fl.mask, -2, 1)
        depth_errs.append(np.max(np.abs(fl.depth[inner] - face[2])))
    # the half-pixel convention error would show as 0.5 px here
    print(
        f"max errors: projection {max(errs):.3f} px, disparity {max(disp_errs):.3f} px, "
        f"depth {1e3 * max(depth_errs):.3f} mm"
    )
    assert max(depth_errs) < 1e-3, depth_errs
    assert max(errs) < 0.2, errs
    assert max(disp_errs) < 0.2, disp_errs


def test_image_orientation(scene):
    client, plates = scene
    fr = render_stereo(client, RIG, BASE_POS, BASE_QUAT, BASE_HEIGHT, t=1.5, mask_body=plates[0][0])
    assert fr.left.shape == fr.right.shape == (240, 320, 3) and fr.left.dtype == np.uint8
    assert fr.depth.shape == (240, 320) and fr.depth.dtype == np.float32
    assert fr.mask.dtype == bool and fr.t == 1.5
    # plate 0 is above-left of the optical axis (X < 0, Y < 0): up-left in the image
    u, v = _centroid(fr.mask)
    assert u < RIG.cx and v < RIG.cy
    # the camera looks slightly up: the top row sees sky (inf), the bottom row the floor
    assert np.isinf(fr.depth[0]).mean() > 0.9
    assert np.isfinite(fr.depth[-1]).all()
    # the floor: Z along the optical axis of the bottom-centre pixel, from the camera height
    T = fr.T_world_left
    ray = T[:3, :3] @ np.array([(160 - RIG.cx) / RIG.fx, (239 - RIG.cy) / RIG.fy, 1.0])
    z_floor = -T[2, 3] / ray[2]  # ray = world direction per unit Z, reaching z = 0
    assert fr.depth[239, 160] == pytest.approx(z_floor, abs=1e-3)


def test_world_up_is_image_up(scene):
    """A plate placed in world coordinates above the robot's line of sight appears at v < cy."""
    client, _ = scene
    T_base = pose_matrix(BASE_POS, BASE_QUAT)
    cam = RIG.camera_poses(BASE_POS, BASE_QUAT, BASE_HEIGHT)[0]
    ahead = T_base[:3, 0] * 3.0 + cam[:3, 3]
    high = ahead + np.array([0.0, 0.0, 0.9])
    left = ahead + T_base[:3, 1] * 0.8  # robot's left
    body_high = _add_plate(client, cam, (np.linalg.inv(cam) @ np.r_[high, 1])[:3], 0.1, 0.3)
    body_left = _add_plate(client, cam, (np.linalg.inv(cam) @ np.r_[left, 1])[:3], 0.1, 0.3)
    try:
        fr = render_stereo(
            client, RIG, BASE_POS, BASE_QUAT, BASE_HEIGHT, t=0.0, mask_body=body_high
        )
        assert _centroid(fr.mask)[1] < RIG.cy - 30
        fr = render_stereo(
            client, RIG, BASE_POS, BASE_QUAT, BASE_HEIGHT, t=0.0, mask_body=body_left
        )
        assert _centroid(fr.mask)[0] < RIG.cx - 30
    finally:
        p.removeBody(body_high, physicsClientId=client)
        p.removeBody(body_left, physicsClientId=client)


def test_no_mask_requested(scene):
    client, _ = scene
    fr = render_stereo(client, RIG, BASE_POS, BASE_QUAT, BASE_HEIGHT, t=0.0, mask_body=None)
    assert fr.mask is None
    assert np.array_equal(fr.T_world_left, RIG.camera_poses(BASE_POS, BASE_QUAT, BASE_HEIGHT)[0])
    assert not np.array_equal(fr.left, fr.right)
