"""The model world: the paper's robot as equations (eq. 4 and eq. 13–14), the human a point
moving along its path. It implements :class:`stereotrack.sim.worlds.protocol.World`."""

from __future__ import annotations

import math
from collections.abc import Sequence

from stereotrack.control.robot import RobotParams
from stereotrack.sim.worlds.people import (
    Person,
    PersonState,
    footprint_distance,
    person_motions,
)
from stereotrack.sim.worlds.protocol import TargetPath


class ModelWorld:
    """The paper's robot as equations: eq. 4 (pose) and eq. 13–14 (reduced dynamics).

    The state (x, y, θ, v, ω) is integrated with classical 4th-order Runge–Kutta at the physics
    rate, the wheel torques held constant over each physics step (as a motor driver holds its
    command). The wheels roll without slipping by construction (eq. 5–7 hold exactly), so the
    encoders' wheel rates follow from (v, ω) through eq. 1–2. The human is a point moving along
    its path, with no body: the model world has no contacts (``collisions()`` is None).

    Args:
        robot: physical parameters. target: the human's path. start: initial pose (x, y, θ).
        physics_rate: integration rate [Hz].
    """

    renderer = None

    def __init__(
        self,
        robot: RobotParams,
        target: TargetPath,
        start: tuple[float, float, float],
        physics_rate: float,
    ) -> None:
        self.robot, self.target = robot, target
        self.physics_dt = 1.0 / physics_rate
        self._steps = 0
        self._x, self._y, self._th = (float(s) for s in start)
        self._v = self._w = 0.0
        self._force = self._moment = 0.0
        self._inv_m, self._inv_i = 1.0 / robot.mass, 1.0 / robot.inertia
        self._md = robot.mass * robot.com_offset

    @property
    def time(self) -> float:
        """Simulated time [s] (an integer step count times the physics period, no drift)."""
        return self._steps * self.physics_dt

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, θ) of the axle midpoint [m, m, rad]; θ is not wrapped."""
        return self._x, self._y, self._th

    def body_velocity(self) -> tuple[float, float]:
        """(v [m/s], ω [rad/s]), the true body velocity."""
        return self._v, self._w

    def wheel_rates(self) -> tuple[float, float]:
        """(φ̇_R, φ̇_L) [rad/s], what the wheel encoders report (inverse of eq. 1–2)."""
        r, rc = self.robot.wheel_radius, self.robot.half_axle
        return (self._v + rc * self._w) / r, (self._v - rc * self._w) / r

    def lateral_slip(self) -> float:
        """The eq. 5 residual [m/s]: exactly 0, the model's wheels never slip."""
        return 0.0

    def target_position(self) -> tuple[float, float]:
        """The human's position in the world frame [m]."""
        return self.target.position(self.time)

    def apply_torques(self, tau_r: float, tau_l: float) -> None:
        """Set the wheel torques [N·m] held from now on (B̄τ of eq. 13–14)."""
        if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
            raise ValueError(f"non-finite wheel torque ({tau_r}, {tau_l})")
        r, rc = self.robot.wheel_radius, self.robot.half_axle
        self._force = (tau_r + tau_l) / r
        self._moment = rc * (tau_r - tau_l) / r

    def step(self, n: int = 1) -> None:
        """Advance n physics steps (RK4 on eq. 4 and eq. 13, torques held)."""
        h = self.physics_dt
        h2 = 0.5 * h
        f_m, moment_i = self._force * self._inv_m, self._moment * self._inv_i
        cv, cw = self._md * self._inv_m, self._md * self._inv_i
        cos, sin = math.cos, math.sin
        x, y, th, v, w = self._x, self._y, self._th, self._v, self._w
        for _ in range(n):
            # k1..k4 for (x, y, θ, v, ω): ẋ = v cosθ, ẏ = v sinθ, θ̇ = ω,
            # v̇ = F/m + d·ω², ω̇ = M/I − (m·d/I)·ω·v.
            c1, s1 = cos(th), sin(th)
            a1, b1 = f_m + cv * w * w, moment_i - cw * w * v
            v2, w2, th2 = v + h2 * a1, w + h2 * b1, th + h2 * w
            c2, s2 = cos(th2), sin(th2)
            a2, b2 = f_m + cv * w2 * w2, moment_i - cw * w2 * v2
            v3, w3, th3 = v + h2 * a2, w + h2 * b2, th + h2 * w2
            c3, s3 = cos(th3), sin(th3)
            a3, b3 = f_m + cv * w3 * w3, moment_i - cw * w3 * v3
            v4, w4, th4 = v + h * a3, w + h * b3, th + h * w3
            c4, s4 = cos(th4), sin(th4)
            a4, b4 = f_m + cv * w4 * w4, moment_i - cw * w4 * v4
            x += h / 6.0 * (v * c1 + 2.0 * (v2 * c2 + v3 * c3) + v4 * c4)
            y += h / 6.0 * (v * s1 + 2.0 * (v2 * s2 + v3 * s3) + v4 * s4)
            th += h / 6.0 * (w + 2.0 * (w2 + w3) + w4)
            v += h / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
            w += h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
        self._x, self._y, self._th, self._v, self._w = x, y, th, v, w
        self._steps += n

    def collisions(self) -> int | None:
        """Robot–human contacts: not modelled here (the human is a point), so None."""
        return None

    def people_states(self) -> list[PersonState]:
        """The target alone (id 0): its position and walking direction."""
        x, y = self.target.position(self.time)
        return [PersonState(0, x, y, self.target.heading(self.time), True)]

    def people_collisions(self) -> dict[int, int]:
        """No people besides the point target: no contacts."""
        return {}

    def furniture_collisions(self) -> int | None:
        """The model world has no furniture: None."""
        return None

    def close(self) -> None:
        """Nothing to release."""


class PeopleModelWorld(ModelWorld):
    """The model world with people: the target and distractors as points walking their paths
    (:class:`~stereotrack.sim.worlds.people.PersonMotion`: distractors wait rather than walk
    into the robot, the target does not), advanced every physics step. Robot–person contacts
    are counted geometrically: a person whose body circle reaches the robot's footprint
    touches it (each new contact once).

    Args:
        people: person 0 the target (its path is ``target``), then the distractors.
    """

    def __init__(
        self,
        robot: RobotParams,
        target: TargetPath,
        start: tuple[float, float, float],
        physics_rate: float,
        people: Sequence[Person],
    ) -> None:
        super().__init__(robot, target, start, physics_rate)
        self.people = list(people)
        self._motions = person_motions(self.people)
        self._touching = [False] * len(self.people)
        self._contacts = [0] * len(self.people)

    def step(self, n: int = 1) -> None:
        """Advance n physics steps, the people after each."""
        for _ in range(n):
            super().step(1)
            t, pose = self.time, (self._x, self._y, self._th)
            for i, (motion, person) in enumerate(zip(self._motions, self.people, strict=True)):
                motion.update(t, pose)
                touching = footprint_distance(motion.x, motion.y, pose) < person.params.radius
                if touching and not self._touching[i]:
                    self._contacts[i] += 1
                self._touching[i] = touching

    def people_states(self) -> list[PersonState]:
        """Every person's (id, x, y, yaw, moving) now; the target is id 0."""
        return [m.state(i) for i, m in enumerate(self._motions)]

    def people_collisions(self) -> dict[int, int]:
        """Robot–person contacts so far by person id."""
        return dict(enumerate(self._contacts))
