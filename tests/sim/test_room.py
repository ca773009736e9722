"""Rooms: plans drawn from the generator (furniture clear of the paths, doors and each other,
inside the walls), and what TinyRenderer makes of them (walls where planned, facing in; doors
open onto a niche; the light direction shades the walls)."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pydantic
import pytest

from stereotrack.sim.worlds.room import (
    DOOR_WIDTH,
    NICHE_DEPTH,
    RoomParams,
    _corners,
    _overlap,
    _rect_distance,
    plan_room,
)
from stereotrack.sim.worlds.room_build import build_room

CIRCLE = np.array([(1 + 3 * math.cos(a), 1 + 3 * math.sin(a)) for a in np.linspace(0, 6.3, 200)])


def test_the_same_generator_state_gives_the_same_room_and_others_differ():
    a = plan_room(RoomParams(layout="room"), np.random.default_rng(4), CIRCLE)
    b = plan_room(RoomParams(layout="room"), np.random.default_rng(4), CIRCLE)
    c = plan_room(RoomParams(layout="room"), np.random.default_rng(5), CIRCLE)
    assert a == b
    assert a != c
    assert plan_room(RoomParams(), np.random.default_rng(4), CIRCLE) is None  # layout "none"


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("layout", ["room", "corridor"])
def test_furniture_keeps_clear_of_paths_doors_walls_and_itself(layout, seed):
    keep = CIRCLE if layout == "room" else np.array([(x, 0.5) for x in np.linspace(-2, 9, 60)])
    params = RoomParams(layout=layout, furniture=12)
    plan = plan_room(params, np.random.default_rng(seed), keep)
    assert plan.furniture, "something was placed"
    hl, hw = 0.5 * plan.size[0], 0.5 * plan.size[1]
    c, s = math.cos(plan.yaw), math.sin(plan.yaw)
    for i, piece in enumerate(plan.furniture):
        d = _rect_distance(keep, (piece.x, piece.y), piece.footprint, piece.yaw)
        assert d.min() >= params.path_clearance
        corners = _corners(piece) - plan.center
        local = corners @ np.array([[c, -s], [s, c]])
        assert (np.abs(local[:, 0]) <= hl + 1e-9).all() and (np.abs(local[:, 1]) <= hw + 1e-9).all()
        for other in plan.furniture[i + 1 :]:
            assert not _overlap(piece, other, 0.1)
        for door in plan.doors:
            a, b = plan.wall_ends(door.wall)
            centre = a + (b - a) / np.linalg.norm(b - a) * door.offset
            assert _rect_distance(centre[None], (piece.x, piece.y), piece.footprint,
                                  piece.yaw).min() >= 0.9  # fmt: skip
    # the room is fitted round the paths, with the margin
    local = (keep - plan.center) @ np.array([[c, -s], [s, c]])
    assert (np.abs(local[:, 0]) < hl - 0.5).all() and (np.abs(local[:, 1]) < hw - 0.5).all()
    if layout == "corridor":
        assert plan.size[0] > 3 * plan.size[1]


def test_room_parameters_are_checked():
    with pytest.raises(pydantic.ValidationError):
        RoomParams(layout="hall")
    with pytest.raises(pydantic.ValidationError):
        RoomParams(size=(1.0, 5.0))
    with pytest.raises(pydantic.ValidationError):
        RoomParams(light=(0.0, 0.0, 0.0))
    with pytest.raises(pydantic.ValidationError):
        RoomParams(floor="lava")


class Scene:
    """A bare client with plane.urdf and one room built from ``params`` (fixed centre and
    size: 8 m along x, 5 m along y round the origin)."""

    def __init__(self, **params):
        self.client = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        floor = p.loadURDF("plane.urdf", physicsClientId=self.client)
        self.tmp = Path(tempfile.mkdtemp(prefix="stereotrack-test-"))
        room = RoomParams(layout="room", center=(0.0, 0.0), size=(8.0, 5.0), **params)
        self.plan = plan_room(room, np.random.default_rng(0), [(0.0, 0.0)])
        self.built = build_room(self.client, self.plan, floor, self.tmp)

    def look(self, direction, height=1.5, light=None, size=65):
        """(rgb, metric depth) looking horizontally from (0, 0, height) along ``direction``."""
        eye = [0.0, 0.0, height]
        at = [direction[0], direction[1], height]
        view = p.computeViewMatrix(eye, at, [0, 0, 1])
        near, far = 0.05, 30.0
        proj = p.computeProjectionMatrixFOV(40.0, 1.0, near, far)
        kw = {} if light is None else {"lightDirection": list(light)}
        _, _, rgba, zbuf, _ = p.getCameraImage(size, size, view, proj,
                                               renderer=p.ER_TINY_RENDERER,
                                               physicsClientId=self.client, **kw)  # fmt: skip
        z = np.reshape(zbuf, (size, size))
        depth = np.where(z >= 1.0, np.inf, far * near / (far - (far - near) * z))
        return np.reshape(rgba, (size, size, 4))[:, :, :3], depth

    def close(self):
        p.disconnect(physicsClientId=self.client)
        shutil.rmtree(self.tmp, ignore_errors=True)


def test_walls_stand_where_planned_and_face_into_the_room():
    scene = Scene(furniture=0, posters=0, doors=0, ceiling=True)
    try:
        for direction, expected in (((1, 0), 4.0), ((-1, 0), 4.0), ((0, 1), 2.5), ((0, -1), 2.5)):
            _, depth = scene.look(direction)
            assert depth[32, 32] == pytest.approx(expected, abs=0.01), direction
        # looking down at the floor and up at the ceiling
        _, depth = scene.look((1, 0), height=0.6)
        assert np.isfinite(depth).all()  # walls, floor and ceiling: no void anywhere
    finally:
        scene.close()


def test_an_open_door_shows_its_niche():
    scene = Scene(furniture=0, posters=0, doors=1, open_doors=1.0)
    try:
        (door,) = scene.plan.doors
        a, b = scene.plan.wall_ends(door.wall)
        centre = a + (b - a) / np.linalg.norm(b - a) * door.offset
        _, depth = scene.look(centre / np.linalg.norm(centre), height=1.0)
        wall = 4.0 if door.wall % 2 else 2.5  # the door's wall's distance from the centre
        expected = np.linalg.norm(centre) * (wall + NICHE_DEPTH) / wall  # along the slant ray
        assert depth[32, 32] == pytest.approx(expected, abs=0.02)
        assert DOOR_WIDTH > 0.5
    finally:
        scene.close()


def test_the_light_direction_shades_the_walls():
    """The +x wall faces −x: lit from −x it is brighter than lit from +x (TinyRenderer's
    diffuse term follows getCameraImage's lightDirection)."""
    scene = Scene(furniture=0, posters=0, doors=0)
    try:
        towards, _ = scene.look((1, 0), light=(-1.0, 0.0, 0.3))
        away, _ = scene.look((1, 0), light=(1.0, 0.0, 0.3))
    finally:
        scene.close()
    assert towards[20:45, 20:45].mean() > away[20:45, 20:45].mean() + 20
