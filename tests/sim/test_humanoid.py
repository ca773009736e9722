"""The walking humanoid against PyBullet's own forward kinematics: stance feet stay put, the body
follows and faces its path, it stands still when the path pauses, and it is as tall as asked."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from stereotrack.sim.worlds.humanoid import (
    BLEND_TIME,
    LINKS,
    MOTION,
    _clip,
    skeleton,
    walk_cycle,
)
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

STRAIGHT = PolylinePath(waypoints=[(0.0, 0.0), (40.0, 0.0)], speed=1.0, loop=False)


def _angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Rotation angles [rad] between unit quaternions (…, 4)."""
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0.0, 1.0))


def test_the_motion_file_is_what_the_module_says():
    frames = np.asarray(
        json.loads((Path(pybullet_data.getDataPath()) / MOTION).read_text())["Frames"]
    )
    assert frames.shape == (39, 44)
    assert np.allclose(frames[:38, 0], 1.0 / 30.0, atol=1e-4)  # 30 Hz
    # frames 19–37 are frames 0–18 mirrored (z lateral) and 0.619 m further on
    assert np.allclose(frames[19:38, 1] - frames[:19, 1], frames[19, 1] - frames[0, 1])
    assert np.allclose(frames[19:38, 3], -frames[:19, 3])
    pos, _, _, length, period = _clip()
    assert length == pytest.approx(1.238, abs=0.002)
    assert period == pytest.approx(38 / 30, abs=1e-3)
    assert np.allclose(pos[-1], pos[0] + [length, 0, 0])


def test_the_closed_cycle_has_no_jump_at_its_seams():
    """Frame-to-frame joint rotations where the half cycle meets its mirror image are no larger
    than the clip's own steps elsewhere (the raw clip jumps 29° at a shoulder there)."""
    _, root, joints, _, _ = _clip()
    q = np.concatenate([root[:, None, :], joints], axis=1)
    steps = _angle(q[1:], q[:-1])  # (38, 13)
    seams = steps[[18, 37]]
    inner = np.delete(steps, [18, 37], axis=0)
    assert (seams <= inner.max(axis=0) + np.radians(0.5)).all()
    assert np.degrees(steps.max()) < 13.0


@pytest.mark.parametrize(
    "path",
    [STRAIGHT, CirclePath((0.0, 3.0), 3.0, 1.0 / 3.0, -math.pi / 2)],
    ids=["straight", "circle_r3"],
)
def test_stance_feet_stay_put(path, walker, stance_intervals):
    """Over each flat-foot stance phase the ankle (the foot link's frame, from PyBullet) moves
    ≤ 3 cm horizontally, and between stances the foot steps a whole cycle forward."""
    w = walker(path)
    try:
        rec = w.walk(6.0)
    finally:
        w.close()
    length = walk_cycle(w.body.scale).length
    for side in ("right", "left"):
        ankle = rec[side]
        runs = [r for r in stance_intervals(ankle) if r.start > 0]
        assert len(runs) >= 3, side
        for r in runs:
            xy = ankle[r, :2]
            assert np.hypot(*(xy - xy[0]).T).max() <= 0.03, (side, r)
            assert r.stop - r.start >= 0.25 * 240  # a real stance: a quarter second or more
        starts = np.array([ankle[r.start, :2] for r in runs])
        stride = np.hypot(*np.diff(starts, axis=0).T)
        assert stride == pytest.approx(np.full(len(stride), length), rel=0.06)


def test_the_body_follows_its_path_and_faces_along_it(walker):
    """The pelvis stays within 3 cm of the path point (the clip's own sway) and faces the
    path's heading within 8° (the pelvis's own rotation in the stride), 1° on average."""
    circle = CirclePath((1.0, 1.0), 3.0, 1.0 / 3.0)
    w = walker(circle)
    try:
        rec = w.walk(5.0)
    finally:
        w.close()
    offset = np.hypot(*(rec["pelvis"][:, :2] - rec["path"]).T)
    assert offset.max() < 0.03
    err = (rec["facing"] - rec["heading"] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(err).max() < math.radians(8.0)
    assert abs(err.mean()) < math.radians(1.0)
    assert np.unwrap(rec["facing"])[-1] - rec["facing"][0] == pytest.approx(5.0 / 3.0, abs=0.1)


def test_it_turns_a_corner_at_its_turn_rate(walker):
    """At a polyline's 90° corner the body turns at ≤ turn_rate and ends facing the new leg."""
    corner = PolylinePath(waypoints=[(0.0, 0.0), (2.0, 0.0), (2.0, 5.0)], speed=1.0, loop=False)
    w = walker(corner, turn_rate=3.0)
    try:
        rec = w.walk(4.0)
    finally:
        w.close()
    body = np.unwrap(rec["facing"])
    assert body[0] == pytest.approx(0.0, abs=math.radians(8))
    assert body[-1] == pytest.approx(math.pi / 2, abs=math.radians(8))
    turning = (rec["t"] > 2.0) & (rec["t"] < 2.4)
    rate = np.diff(body[turning]) * 240.0
    assert rate.max() < 3.0 + 1.5  # the turn rate plus the pelvis's own sway
    assert rate.mean() > 2.0  # and it does turn at about that rate


def test_it_stands_still_while_its_path_pauses_and_walks_on(walker):
    path = PolylinePath(
        waypoints=[(0.0, 0.0), (2.0, 0.0), (6.0, 0.0)],
        speed=1.0,
        pauses=[0.0, 2.5, 0.0],
        loop=False,
    )
    w = walker(path)
    try:
        rec = w.walk(6.0)
        idle = w.body.cycle.idle
    finally:
        w.close()
    t = rec["t"]
    paused = (t > 2.0 + BLEND_TIME + 0.05) & (t < 4.5)
    assert not rec["moving"][paused].any()
    joints = rec["joints"][paused]
    assert np.abs(np.diff(joints, axis=0)).max() < 1e-9  # nothing moves: velocities are 0
    assert np.abs(np.diff(rec["right"][paused], axis=0)).max() < 1e-9
    assert _angle(joints[0], idle.joints).max() < 1e-6  # the idle standing pose
    assert (rec["right"][paused, 2] < 0.12).all() and (rec["left"][paused, 2] < 0.12).all()
    after = t > 5.0
    assert rec["moving"][after].all()
    assert np.ptp(rec["right"][after, 0]) > 0.3 or np.ptp(rec["left"][after, 0]) > 0.3


@pytest.mark.parametrize("height", [1.5, 1.7, 1.9])
def test_it_is_as_tall_as_asked_and_stands_on_the_floor(height, walker):
    """Rendered from the side, the standing body's highest and lowest visible points (back
    projected from TinyRenderer's depth buffer) are ``height`` and 0, within 1.5 cm."""
    path = PolylinePath(
        waypoints=[(0.0, 0.0), (1.0, 0.0)], speed=1.0, pauses=[30.0, 0.0], loop=False
    )  # standing
    w = walker(path, height=height)
    try:
        w.body.walking = 0.0
        w.step()
        size, fov, dist, cz = 600, 30.0, 6.0, 0.95
        view = p.computeViewMatrix([0.0, -dist, cz], [0.0, 0.0, cz], [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(fov, 1.0, 0.5, 20.0)
        _, _, _, zbuf, seg = p.getCameraImage(size, size, view, proj,
                                              renderer=p.ER_TINY_RENDERER,
                                              physicsClientId=w.client)  # fmt: skip
    finally:
        w.close()
    seg, zbuf = np.reshape(seg, (size, size)), np.reshape(zbuf, (size, size))
    rows = np.nonzero((seg == w.body.body).any(axis=1))[0]
    f = 0.5 * size / math.tan(math.radians(fov / 2))
    near, far = 0.5, 20.0

    def world_z(r: int) -> float:
        cols = np.nonzero(seg[r] == w.body.body)[0]
        z = far * near / (far - (far - near) * zbuf[r, cols])  # depth along the axis
        return cz + (size / 2 - 1 - r) / f * float(z.min())

    assert world_z(rows[0]) == pytest.approx(height, abs=0.015)
    assert world_z(rows[-1]) == pytest.approx(0.0, abs=0.015)


def test_the_skeleton_is_the_urdfs():
    sk = skeleton()
    # the URDF's own numbers for two joints, and the tree
    assert sk.offsets[LINKS.index("right_knee")] == pytest.approx([0.0, -1.686184, 0.0])
    assert sk.offsets[LINKS.index("left_shoulder")] == pytest.approx([-0.0962, 0.974, -0.73244])
    assert LINKS[sk.parents[LINKS.index("right_ankle")]] == "right_knee"
    assert sk.parents[LINKS.index("chest")] == -1
