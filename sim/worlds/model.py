"""The model world: the paper's robot as equations (eq. 4 and eq. 13–14), the human a point
moving along its path. It implements :class:`stereotrack.sim.worlds.protocol.World`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stereotrack.control.robot import RobotParams
from stereotrack.sim.engine import laws
from stereotrack.sim.engine.pack import pack_robot
from stereotrack.sim.worlds.people import (
    Person,
    PersonState,
    advance_people,
    footprint_distance,
    person_motions,
)
from stereotrack.sim.worlds.protocol import TargetPath


class ModelWorld:
    """The paper's robot as equations: eq. 4 (pose) and eq. 13–14 (reduced dynamics).

    The state (x, y, θ, v, ω) is integrated with classical 4th-order Runge–Kutta at the physics
    rate (the compiled law of :mod:`stereotrack.sim.engine.laws`: one lane of the kernel's), the
    wheel torques held constant over each physics step (as a motor driver holds its command).
    The wheels roll without slipping by construction (eq. 5–7 hold exactly), so the encoders'
    wheel rates follow from (v, ω) through eq. 1–2. The human is a point moving along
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
        # one lane of the compiled model world (the kernel's RK4 and torque hold)
        self._p, self._s = np.zeros(laws.N_P), laws.new_state(1)[0]
        pack_robot(self._p, robot, physics_rate, 1.0)
        self._s[laws.S_X], self._s[laws.S_Y], self._s[laws.S_TH] = (float(v) for v in start)

    @property
    def time(self) -> float:
        """Simulated time [s] (an integer step count times the physics period, no drift)."""
        return self._steps * self.physics_dt

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, θ) of the axle midpoint [m, m, rad]; θ is not wrapped."""
        s = self._s
        return float(s[laws.S_X]), float(s[laws.S_Y]), float(s[laws.S_TH])

    def body_velocity(self) -> tuple[float, float]:
        """(v [m/s], ω [rad/s]), the true body velocity."""
        return float(self._s[laws.S_V]), float(self._s[laws.S_W])

    def wheel_rates(self) -> tuple[float, float]:
        """(φ̇_R, φ̇_L) [rad/s], what the wheel encoders report (inverse of eq. 1–2)."""
        r, rc = self.robot.wheel_radius, self.robot.half_axle
        v, w = self.body_velocity()
        return (v + rc * w) / r, (v - rc * w) / r

    def set_body_velocity(self, v: float, omega: float) -> None:
        """Start from a body velocity (v [m/s], ω [rad/s]) other than rest."""
        self._s[laws.S_V], self._s[laws.S_W] = float(v), float(omega)

    def lateral_slip(self) -> float:
        """The eq. 5 residual [m/s]: exactly 0, the model's wheels never slip."""
        return 0.0

    def target_position(self) -> tuple[float, float]:
        """The human's position in the world frame [m]."""
        return self.target.position(self.time)

    def apply_torques(self, tau_r: float, tau_l: float) -> None:
        """Set the wheel torques [N·m] held from now on (B̄τ of eq. 13–14)."""
        if not laws.apply_torques(self._p, self._s, tau_r, tau_l):
            raise ValueError(f"non-finite wheel torque ({tau_r}, {tau_l})")

    def step(self, n: int = 1) -> None:
        """Advance n physics steps (RK4 on eq. 4 and eq. 13, torques held)."""
        laws.rk4_steps(self._p, self._s, n)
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
            t, pose = self.time, self.robot_pose()
            advance_people(self._motions, t, pose)
            for i, (motion, person) in enumerate(zip(self._motions, self.people, strict=True)):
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
