"""The PyBullet world against the paper's model, and its own invariants (headless, short)."""

import math

import numpy as np
import pybullet as p
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.sim.worlds.camera import CalibrationError
from stereotrack.sim.worlds.model import ModelWorld
from stereotrack.sim.worlds.pybullet import WHEEL_MASS, PyBulletWorld
from stereotrack.sim.worlds.scene import HumanParams, ObstacleParams, SceneParams
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

P = RobotParams()
FAR = CirclePath(center=(50.0, 50.0), radius=1.0)  # a human well out of the way


def torques(t):
    """An asymmetric torque sequence from rest [N·m], well inside the wheels' traction."""
    return 0.04 + 0.03 * math.sin(1.5 * t), 0.02 + 0.01 * math.cos(2.3 * t)


def drive(world, seconds, rate=240):
    poses = []
    for k in range(round(seconds * rate)):
        world.apply_torques(*torques(k / rate))
        world.step()
        poses.append(world.robot_pose())
    return np.array(poses)


@pytest.fixture
def pyb():
    worlds = []

    def make(robot, target, start=(0.0, 0.0, 0.0), physics_rate=240.0, **kwargs):
        w = PyBulletWorld(robot, target, start, physics_rate, **kwargs)
        worlds.append(w)
        return w

    yield make
    for w in worlds:
        w.close()


def test_agrees_with_the_model_world(pyb):
    model = drive(ModelWorld(P, FAR, (0.0, 0.0, 0.3), 240.0), 4.0)
    bullet = drive(pyb(P, FAR, (0.0, 0.0, 0.3)), 4.0)
    dist = np.hypot(*(model[:, :2] - bullet[:, :2]).T)
    dtheta = np.degrees(np.abs(np.unwrap(model[:, 2]) - np.unwrap(bullet[:, 2])))
    assert np.hypot(*model[-1, :2]) > 1.5  # it went somewhere, turning
    assert abs(model[-1, 2] - 0.3) > 1.0
    assert dist.max() < 0.05 and dtheta.max() < 3.0


def test_effective_mass_and_inertia_are_the_papers(pyb):
    w = pyb(P, FAR)
    c = w.client
    masses = [p.getDynamicsInfo(w.body, j, physicsClientId=c)[0] for j in range(-1, 4)]
    spin = p.getDynamicsInfo(w.body, w.wheels[0], physicsClientId=c)[2][1]
    assert spin == pytest.approx(0.5 * WHEEL_MASS * P.wheel_radius**2)
    assert sum(masses) + 2 * spin / P.wheel_radius**2 == pytest.approx(P.mass)
    # equal torques from rest: v = 2τt/(r·m), as in the model (eq. 13 with ω = 0)
    tau = 0.05
    for _ in range(240):
        w.apply_torques(tau, tau)
        w.step()
    v, omega = w.body_velocity()
    assert v == pytest.approx(2 * tau * 1.0 / (P.wheel_radius * P.mass), rel=0.01)
    assert abs(omega) < 1e-3 and abs(w.lateral_slip()) < 1e-3


def test_encoders_agree_with_the_body_motion(pyb):
    w = pyb(P, FAR)
    drive(w, 2.0)
    v_true, w_true = w.body_velocity()
    pr, pl = w.wheel_rates()
    v_enc = P.wheel_radius * (pr + pl) / 2
    w_enc = P.wheel_radius / (2 * P.half_axle) * (pr - pl)
    assert v_enc == pytest.approx(v_true, rel=0.01) and w_enc == pytest.approx(w_true, rel=0.02)


def test_deterministic_and_independent_worlds(pyb):
    alone = drive(pyb(P, FAR), 1.0)
    a, b = pyb(P, FAR), pyb(P, FAR, (1.0, 2.0, 0.5))
    pa, pb = [], []
    for k in range(240):  # interleaved: two clients in one process
        for w, out in ((a, pa), (b, pb)):
            w.apply_torques(*torques(k / 240))
            w.step()
            out.append(w.robot_pose())
    assert np.array_equal(np.array(pa), alone)
    assert not np.allclose(np.array(pb)[-1], alone[-1])


def test_zero_torque_robot_stays(pyb):
    w = pyb(P, FAR, (0.5, -0.5, 1.0))
    for _ in range(240):
        w.apply_torques(0.0, 0.0)
        w.step()
    x, y, th = w.robot_pose()
    assert (x, y, th) == pytest.approx((0.5, -0.5, 1.0), abs=1e-3)


def standing_human(x, y):
    return PolylinePath(waypoints=[(x, y), (x, y + 1e-6)], speed=1e-7, loop=False)


@pytest.mark.parametrize("collide", [True, False])
def test_robot_cannot_push_the_human_and_contacts_count(pyb, collide):
    scene = SceneParams(human=HumanParams(collide=collide))
    w = pyb(P, standing_human(1.0, 0.0), (0.0, 0.0, 0.0), scene=scene)
    for _ in range(3 * 240):  # drive straight at it
        w.apply_torques(0.1, 0.1)
        w.step()
    assert w.target_position() == pytest.approx((1.0, 0.0), abs=1e-5)
    x, _, _ = w.robot_pose()
    if collide:
        assert w.collisions() >= 1 and x < 1.0  # blocked
    else:
        assert w.collisions() == 0 and x > 1.5  # drove through a visual-only proxy


def test_human_walks_its_path_facing_forward(pyb):
    path = CirclePath()
    w = pyb(P, path)
    w.step(240)
    assert w.target_position() == pytest.approx(path.position(1.0))
    _, quat = p.getBasePositionAndOrientation(w.human, physicsClientId=w.client)
    yaw = p.getEulerFromQuaternion(quat)[2]
    assert math.cos(yaw - path.heading(1.0)) == pytest.approx(1.0)
    # the legs swing (gait)
    assert abs(p.getJointState(w.human, 0, physicsClientId=w.client)[0]) > 0.05


def test_obstacles_are_placed(pyb):
    scene = SceneParams(
        obstacles=[
            ObstacleParams(shape="box", position=(2.0, 1.0), size=(0.4, 0.4, 1.2)),
            ObstacleParams(shape="cylinder", position=(-2.0, 0.0), radius=0.2),
        ]
    )
    w = pyb(P, FAR, scene=scene)
    assert len(w.obstacles) == 2
    pos, _ = p.getBasePositionAndOrientation(w.obstacles[0], physicsClientId=w.client)
    assert pos == pytest.approx((2.0, 1.0, 0.6))


@pytest.mark.parametrize(
    ("error", "expected_shift"),
    [
        ({"cx_offset": 5.0}, lambda f, z: 5.0),  # the principal point moves the content
        ({"yaw": 0.01}, lambda f, z: -f * math.tan(0.01)),  # turned right: content moves left
        ({"baseline_scale": 1.25}, lambda f, z: -f * 0.25 * 0.12 / z),  # more disparity
    ],
)
def test_calibration_error_moves_the_right_image_as_geometry_says(error, expected_shift, pyb):
    """The right camera rendered with a calibration error that perception does not know:
    the human's image in the right camera shifts by what the error's geometry predicts."""
    facing_robot = PolylinePath(waypoints=[(3.0, 0.2), (3.0 - 1e-6, 0.2)], speed=1e-7, loop=False)

    def right_centroid(**err):
        w = pyb(
            P,
            facing_robot,
            (0.0, 0.0, 0.0),
            right_error=CalibrationError(**{f"calib_{k}": v for k, v in err.items()}),
        )
        frame = w.render_stereo()
        img = frame.right.astype(int)
        human = (img[..., 0] > 110) & (img[..., 2] < 90) & (img[..., 0] - img[..., 2] > 60)
        return np.nonzero(human)[1].mean(), w.rig.fx, float(np.median(frame.depth[frame.mask]))

    u0, f, z = right_centroid()
    u1, _, _ = right_centroid(**error)
    assert u1 - u0 == pytest.approx(expected_shift(f, z), abs=0.25)


def test_moving_occluder_follows_its_path(pyb):
    crossing = ObstacleParams(
        position=(2.0, -1.0), waypoints=[(2.0, 1.0)], speed=0.5, loop=False, size=(0.3, 0.3, 2.0)
    )
    scene = SceneParams(obstacles=[crossing])
    w = pyb(P, FAR, scene=scene)
    w.step(2 * 240)  # 2 s at 0.5 m/s: 1 m along +y
    pos, _ = p.getBasePositionAndOrientation(w.obstacles[0], physicsClientId=w.client)
    assert pos == pytest.approx((2.0, 0.0, 1.0), abs=1e-6)
