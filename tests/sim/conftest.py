"""Fixtures of the people and rooms tests: PyBullet worlds with humanoids built straight from
the world's parameter classes, and a humanoid walking alone in its own client."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.sim.worlds.clothing import ClothingParams, draw_clothing
from stereotrack.sim.worlds.humanoid import LINKS, HumanoidBody
from stereotrack.sim.worlds.people import PersonMotion
from stereotrack.sim.worlds.pybullet import PyBulletWorld


def make_people_world(target, *, people=(), humanoid=None, room=None, start=(0.0, 0.0, 0.0),
                 seed=0, **kwargs) -> PyBulletWorld:  # fmt: skip
    """A PyBulletWorld with the humanoid target (``humanoid``: its PersonParams, None for the
    proxy), distractors and a room, all drawn from ``default_rng(seed)``."""
    return PyBulletWorld(
        RobotParams(), target, start, 240.0, humanoid=humanoid, people=list(people), room=room,
        rng=np.random.default_rng(seed), **kwargs,
    )  # fmt: skip


class Walker:
    """One humanoid in its own DIRECT client (no robot, no floor), moved along ``path`` by a
    :class:`PersonMotion` at 240 Hz and posed every step; :meth:`walk` records what PyBullet
    reports."""

    def __init__(self, path, height=1.7, seed=0, turn_rate=4.0, clothing=None):
        self.client = p.connect(p.DIRECT)
        self.tmp = Path(tempfile.mkdtemp(prefix="stereotrack-test-"))
        cl = clothing or draw_clothing(ClothingParams(), np.random.default_rng(seed))
        self.body = HumanoidBody(self.client, height, 1.0, cl, self.tmp, "walker")
        self.motion = PersonMotion(
            path, yields=False, radius=0.22, clearance=0.15, turn_rate=turn_rate
        )
        self.path, self.dt, self.t = path, 1.0 / 240.0, 0.0
        self.body.place(self.motion.x, self.motion.y, self.motion.yaw, 0.0, True, self.dt)

    def step(self) -> None:
        self.t += self.dt
        m = self.motion
        m.update(self.t)
        self.body.place(m.x, m.y, m.yaw, m.walked, m.moving, self.dt)

    def link(self, name: str) -> np.ndarray:
        """World position of a link's frame (joint) [m], from PyBullet."""
        state = p.getLinkState(self.body.body, LINKS.index(name), computeForwardKinematics=True,
                               physicsClientId=self.client)  # fmt: skip
        return np.array(state[4])

    def base(self) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = p.getBasePositionAndOrientation(self.body.body, physicsClientId=self.client)
        return np.array(pos), np.array(quat)

    def walk(self, seconds: float) -> dict[str, np.ndarray]:
        """Step for ``seconds``; per step: time, path point, path heading, both ankles, the
        pelvis position and its facing (the base's forward axis, mocap x, in the floor plane),
        the joint rotations and the motion's moving flag."""
        rec = {k: [] for k in ("t", "path", "heading", "right", "left", "pelvis", "facing",
                                "joints", "moving")}  # fmt: skip
        for _ in range(round(seconds / self.dt)):
            self.step()
            pos, quat = self.base()
            fwd = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 0]
            joints = p.getJointStatesMultiDof(self.body.body, list(range(len(LINKS))),
                                              physicsClientId=self.client)  # fmt: skip
            rec["t"].append(self.t)
            rec["path"].append(self.path.position(self.motion.clock))
            rec["heading"].append(self.path.heading(self.motion.clock))
            rec["right"].append(self.link("right_ankle"))
            rec["left"].append(self.link("left_ankle"))
            rec["pelvis"].append(pos)
            rec["facing"].append(math.atan2(fwd[1], fwd[0]))
            rec["joints"].append([j[0] for j in joints])
            rec["moving"].append(self.motion.moving)
        return {k: np.array(v) for k, v in rec.items()}

    def close(self) -> None:
        """Idempotent."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
        shutil.rmtree(self.tmp, ignore_errors=True)


def stance_intervals(ankle: np.ndarray, tol: float = 0.005) -> list[slice]:
    """The flat-foot stance phases of an ankle track (N, 3): maximal runs of steps where the
    ankle is within ``tol`` [m] of its lowest height (heel strike and push-off, when the foot
    rolls over its heel or toes and the ankle moves with it, are outside)."""
    low = ankle[:, 2] < ankle[:, 2].min() + tol
    runs, start = [], None
    for i, flag in enumerate(low):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            runs.append(slice(start, i))
            start = None
    return runs  # a run still open at the end is incomplete: left out


@pytest.fixture
def people_world():
    """``people_world(target, people=…, humanoid=…, room=…, start=…, seed=…)``: a world,
    closed after the test."""
    made = []

    def make(*args, **kwargs):
        w = make_people_world(*args, **kwargs)
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()


@pytest.fixture
def walker():
    """``walker(path, height=…, seed=…, turn_rate=…, clothing=…)``: a :class:`Walker`, closed
    after the test."""
    made = []

    def make(*args, **kwargs):
        w = Walker(*args, **kwargs)
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()


@pytest.fixture(name="stance_intervals")
def stance_intervals_fixture():
    """:func:`stance_intervals`."""
    return stance_intervals
