"""Kinematics (eq. 1–7) and reduced dynamics (eq. 13–14) against closed-form facts."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stereotrack.control.robot import (
    RobotParams,
    body_acceleration,
    body_velocity,
    constraint_residuals,
    kinetic_energy,
    pose_rates,
    wheel_rates,
)
from stereotrack.sim.worlds.model import ModelWorld
from stereotrack.sim.worlds.targets import CirclePath

P = RobotParams()
finite = st.floats(-50, 50, allow_nan=False)


def test_paper_values():
    assert (P.mass, P.inertia, P.com_offset, P.wheel_radius, P.half_axle) == (
        3.6, 0.1, 0.05, 0.05, 0.2025,
    )  # fmt: skip


@pytest.mark.parametrize("field", ["mass", "inertia", "wheel_radius", "half_axle"])
def test_params_reject_non_positive(field):
    with pytest.raises(ValueError, match=field):
        RobotParams(**{field: 0.0})


@given(finite, finite)
def test_wheel_rates_invert_eq_1_2(v, omega):
    pr, pl = wheel_rates(v, omega, P)
    v2, w2 = body_velocity(pr, pl, P)
    assert v2 == pytest.approx(v, abs=1e-9) and w2 == pytest.approx(omega, abs=1e-9)
    # eq. 1–2 as printed
    assert v2 == pytest.approx(P.wheel_radius * (pr + pl) / 2, abs=1e-9)
    assert w2 == pytest.approx(P.wheel_radius / (2 * P.half_axle) * (pr - pl), abs=1e-9)


@given(st.floats(-10, 10), finite, finite)
def test_rolling_without_slip_satisfies_eq_5_7(theta, v, omega):
    q_dot = pose_rates(theta, v, omega)
    res = constraint_residuals(q_dot, theta, *wheel_rates(v, omega, P), P)
    assert np.max(np.abs(res)) < 1e-9 * (1 + abs(v) + abs(omega))


def test_sideways_motion_violates_eq_5():
    theta = 0.3
    q_dot = np.array([-math.sin(theta), math.cos(theta), 0.0])  # 1 m/s to the robot's left
    assert constraint_residuals(q_dot, theta, 0.0, 0.0, P)[0] == pytest.approx(1.0)


@given(finite, finite)
def test_coriolis_does_no_work(v, omega):
    a_v, a_w = body_acceleration(v, omega, 0.0, 0.0, P)
    power = P.mass * v * a_v + P.inertia * omega * a_w
    assert abs(power) < 1e-9 * (1 + (v * omega) ** 2 + abs(v * omega * omega))


def test_energy_conserved_at_zero_torque():
    world = ModelWorld(P, CirclePath(), (0.0, 0.0, 0.0), 240.0)
    world.set_body_velocity(1.3, 2.1)  # spin and drive, then coast for 10 s
    e0 = kinetic_energy(1.3, 2.1, P)
    energies = []
    for _ in range(10 * 240):
        world.apply_torques(0.0, 0.0)
        world.step()
        energies.append(kinetic_energy(*world.body_velocity(), P))
    assert np.max(np.abs(np.array(energies) / e0 - 1.0)) < 1e-6
    # the exchange between v and ω really happened (C̄ couples them)
    assert abs(world.body_velocity()[0] - 1.3) > 1e-2


def test_equal_torques_from_rest_accelerate_linearly():
    tau = 0.07
    world = ModelWorld(P, CirclePath(), (0.0, 0.0, 0.0), 240.0)
    world.apply_torques(tau, tau)
    world.step(240 * 3)
    v, omega = world.body_velocity()
    assert v == pytest.approx(2 * tau * 3.0 / (P.wheel_radius * P.mass), rel=1e-12)
    assert omega == 0.0
    x, y, th = world.robot_pose()
    assert x == pytest.approx(tau * 9.0 / (P.wheel_radius * P.mass), rel=1e-9)  # ½·a·t²
    assert y == 0.0 and th == 0.0


def test_model_world_trajectory_satisfies_eq_5():
    """Finite differences of an integrated trajectory under varying torques obey eq. 5."""
    world = ModelWorld(P, CirclePath(), (0.0, 0.0, 0.0), 1000.0)
    poses = []
    for k in range(3000):
        t = k / 1000
        world.apply_torques(0.05 + 0.04 * math.sin(3 * t), 0.02 * math.cos(5 * t))
        world.step()
        poses.append(world.robot_pose())
    q = np.array(poses)
    q_dot = (q[2:] - q[:-2]) / (2 / 1000)
    res = constraint_residuals(q_dot.T, q[1:-1, 2], 0.0, 0.0, P)[0]
    speed = np.hypot(q_dot[:, 0], q_dot[:, 1])
    assert speed.max() > 0.5  # it really moved and turned
    assert np.max(np.abs(res)) < 1e-5
