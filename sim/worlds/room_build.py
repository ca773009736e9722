"""Building a planned room (:mod:`.room`) in a PyBullet client: walls, floor, doors, posters
and furniture as textured meshes, and their collision boxes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereotrack.sim.worlds.bullet import p
from stereotrack.sim.worlds.meshes import MeshBuilder
from stereotrack.sim.worlds.room import (
    DOOR_HEIGHT,
    DOOR_WIDTH,
    FLOOR_REPEAT,
    NICHE_DEPTH,
    PANEL,
    TEX,
    WALL_REPEAT,
    WALL_THICKNESS,
    RoomPlan,
    _material_rect,
    _write,
    floor_texture,
    furniture_atlas,
    poster_atlas,
    wall_texture,
)


@dataclass
class BuiltRoom:
    """The bodies of a built room: ``visual`` (all), ``solid`` (what the robot can hit)."""

    plan: RoomPlan
    visual: list[int]
    solid: list[int]
    triangles: int


def _mesh_body(client: int, mb: MeshBuilder, texture: int) -> int:
    vis = p.createVisualShape(p.GEOM_MESH, physicsClientId=client, **mb.arrays())
    body = p.createMultiBody(0.0, -1, vis, [0, 0, 0], physicsClientId=client)
    p.changeVisualShape(
        body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client
    )
    return body


def vertical_quad(mb: MeshBuilder, a, b, z0: float, z1: float, front, rect=None) -> None:
    """A vertical quad between floor points ``a`` and ``b`` from ``z0`` to ``z1`` [m] whose
    front faces the horizontal direction ``front``; texture u runs left to right as seen from
    the front (so posters read the right way), v up. ``rect`` = (u0, v0, u1, v1) or None for
    tiling coordinates in :data:`WALL_REPEAT` repeats along the wall from ``a``."""
    a, b, front = (np.asarray(x, float) for x in (a, b, front))
    right = np.array([-front[1], front[0]])  # the viewer's right, facing the quad
    if np.dot(b - a, right) < 0:
        a, b = b, a
    length = float(np.linalg.norm(b - a))
    if rect is None:
        u0, u1, v0, v1 = 0.0, length / WALL_REPEAT, z0 / WALL_REPEAT, z1 / WALL_REPEAT
    else:
        u0, v0, u1, v1 = rect
    # panels no larger than PANEL: TinyRenderer scans each triangle's screen bounding box, so
    # a wall in two triangles costs up to two full screens even where it is hidden
    nu, nv = max(1, math.ceil(length / PANEL)), max(1, math.ceil((z1 - z0) / PANEL))
    for i in range(nu):
        for j in range(nv):
            s0, s1, t0, t1 = i / nu, (i + 1) / nu, j / nv, (j + 1) / nv
            pa, pb = a + (b - a) * s0, a + (b - a) * s1
            za, zb = z0 + (z1 - z0) * t0, z0 + (z1 - z0) * t1
            ua, ub = u0 + (u1 - u0) * s0, u0 + (u1 - u0) * s1
            va, vb = v0 + (v1 - v0) * t0, v0 + (v1 - v0) * t1
            mb.quad(
                [[*pa, za], [*pb, za], [*pb, zb], [*pa, zb]],
                uv=[[ua, va], [ub, va], [ub, vb], [ua, vb]],
            )


def horizontal_tiles(
    mb: MeshBuilder, plan: RoomPlan, rect_local, z: float, up: bool, repeat: float
) -> None:
    """The room-frame rectangle ``rect_local`` = (x0, y0, x1, y1) [m] at height ``z`` in
    tiles of at most PANEL × PANEL, facing up or down, texture in ``repeat`` m repeats of
    world coordinates."""
    x0, y0, x1, y1 = rect_local
    nx, ny = max(1, math.ceil((x1 - x0) / PANEL)), max(1, math.ceil((y1 - y0) / PANEL))
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    for i in range(nx):
        for j in range(ny):
            corners = [
                (xs[i], ys[j]),
                (xs[i + 1], ys[j]),
                (xs[i + 1], ys[j + 1]),
                (xs[i], ys[j + 1]),
            ]
            if not up:
                corners = corners[::-1]
            pts = [plan.to_world(*q) for q in corners]
            mb.quad([[*q, z] for q in pts], uv=[[q[0] / repeat, q[1] / repeat] for q in pts])


@dataclass(frozen=True)
class _Box:
    """A collision box: centre (x, y, z), half extents, yaw."""

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float


def build_room(client: int, plan: RoomPlan, floor_body: int, tmp: Path) -> BuiltRoom:
    """Add ``plan`` to a PyBullet client: retexture ``floor_body`` (plane.urdf) with the floor,
    build walls, doors, posters, ceiling and furniture; textures go to ``tmp``."""
    c = client
    rng = np.random.default_rng(plan.seed)

    def load(img: np.ndarray, name: str) -> int:
        return p.loadTexture(str(_write(img, tmp / name)), physicsClientId=c)

    floor_tex = load(floor_texture(plan.floor, plan.colours, rng), "room_floor.png")
    # the endless plane is hidden (TinyRenderer skips transparent shapes); the room's own
    # floor, in tiles, is drawn last, so that what stands on it is drawn before it
    p.changeVisualShape(floor_body, -1, rgbaColor=[1, 1, 1, 0], physicsClientId=c)
    floor = MeshBuilder()
    hl, hw = 0.5 * plan.size[0], 0.5 * plan.size[1]
    horizontal_tiles(floor, plan, (-hl, -hw, hl, hw), 0.0, True, FLOOR_REPEAT)
    wall_tex = load(wall_texture(plan.walls, plan.colours, rng), "room_wall.png")
    atlas_tex = load(furniture_atlas(plan.colours, rng), "room_furniture.png")
    H = plan.height
    walls, extras, boxes = MeshBuilder(), MeshBuilder(), []

    def solid(centre_xy, half_xy, yaw, z0, z1):
        boxes.append(
            _Box(
                (float(centre_xy[0]), float(centre_xy[1]), 0.5 * (z0 + z1)),
                (float(half_xy[0]), float(half_xy[1]), 0.5 * (z1 - z0)),
                float(yaw),
            )
        )

    for k in range(4):
        a, b = plan.wall_ends(k)
        length = plan.wall_length(k)
        t = (b - a) / length
        normal = np.array([-t[1], t[0]])  # into the room
        along = math.atan2(t[1], t[0])
        s0 = 0.0
        for door in sorted((d for d in plan.doors if d.wall == k), key=lambda d: d.offset):
            lo, hi = door.offset - DOOR_WIDTH / 2, door.offset + DOOR_WIDTH / 2
            spans = [(s0, lo, 0.0, H), (lo, hi, DOOR_HEIGHT, H)]
            for s_a, s_b, z0, z1 in spans:
                if s_b - s_a > 1e-6:
                    vertical_quad(walls, a + t * s_a, a + t * s_b, z0, z1, normal)
            if lo - s0 > 1e-6:
                solid(
                    a + t * 0.5 * (s0 + lo) - normal * WALL_THICKNESS / 2,
                    (0.5 * (lo - s0), WALL_THICKNESS / 2),
                    along,
                    0.0,
                    H,
                )
            centre = a + t * door.offset
            if door.open:  # a dark niche beyond the opening, its faces looking into it
                back = centre - normal * NICHE_DEPTH
                _niche_floor(floor, plan, centre, back, t)
                side = t * (DOOR_WIDTH / 2 + 0.3)
                top = DOOR_HEIGHT + 0.3
                dark = _material_rect("dark")
                vertical_quad(extras, back - side, back + side, 0.0, top, normal, dark)
                vertical_quad(extras, centre + side, back + side, 0.0, top, -t, dark)
                vertical_quad(extras, centre - side, back - side, 0.0, top, t, dark)
                for sgn in (-1.0, 1.0):
                    solid(
                        0.5 * (centre + back) + sgn * side,
                        (0.05, NICHE_DEPTH / 2),
                        along + 0.5 * math.pi,
                        0.0,
                        top,
                    )
                solid(back - normal * 0.05, (DOOR_WIDTH / 2 + 0.3, 0.05), along, 0.0, top)
            else:  # a closed door leaf, 2 cm proud of the wall, solid
                vertical_quad(
                    extras,
                    centre - t * DOOR_WIDTH / 2 + normal * 0.02,
                    centre + t * DOOR_WIDTH / 2 + normal * 0.02,
                    0.0,
                    DOOR_HEIGHT,
                    normal,
                    _material_rect("door"),
                )
                vertical_quad(walls, a + t * lo, a + t * hi, 0.0, DOOR_HEIGHT, normal)
                solid(
                    centre - normal * WALL_THICKNESS / 2,
                    (DOOR_WIDTH / 2, WALL_THICKNESS / 2),
                    along,
                    0.0,
                    H,
                )
            s0 = hi
        vertical_quad(walls, a + t * s0, b, 0.0, H, normal)
        solid(
            a + t * 0.5 * (s0 + length) - normal * WALL_THICKNESS / 2,
            (0.5 * (length - s0) + WALL_THICKNESS, WALL_THICKNESS / 2),
            along,
            0.0,
            H,
        )
    for piece in plan.furniture:
        cy, sy = math.cos(piece.yaw), math.sin(piece.yaw)
        R = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        for part in piece.parts:
            local = MeshBuilder()
            local.box(part.centre, part.half, _material_rect(part.material), faces="xXyYZ")
            arr = local.arrays()
            extras.add(
                np.asarray(arr["vertices"]) @ R.T + [piece.x, piece.y, 0.0],
                np.asarray(arr["normals"]) @ R.T,
                np.asarray(arr["uvs"]),
                np.asarray(arr["indices"]),
            )
            z0 = part.centre[2] - part.half[2]
            if z0 < 0.3:  # what the robot (its chassis, casters and wheels) can reach
                xy = np.array([piece.x, piece.y]) + R[:2, :2] @ np.asarray(part.centre[:2])
                solid(xy, part.half[:2], piece.yaw, z0, part.centre[2] + part.half[2])
    posters = MeshBuilder()
    for i, po in enumerate(plan.posters[:8]):
        a, b = plan.wall_ends(po.wall)
        t = (b - a) / plan.wall_length(po.wall)
        normal = np.array([-t[1], t[0]])
        centre = a + t * po.offset + normal * 0.01
        w, h = po.size
        r, k = divmod(i, 4)
        e = 0.5 / (2 * TEX)
        rect = (k / 4 + e, 1 - (r + 1) / 2 + e, (k + 1) / 4 - e, 1 - r / 2 - e)
        vertical_quad(
            posters,
            centre - t * w / 2,
            centre + t * w / 2,
            po.z - h / 2,
            po.z + h / 2,
            normal,
            rect,
        )
    ceiling = MeshBuilder()
    if plan.ceiling:
        horizontal_tiles(
            ceiling, plan, (-hl - 0.2, -hw - 0.2, hl + 0.2, hw + 0.2), H, False, WALL_REPEAT
        )
    # drawn in this order: nearer things first, so the z-test spares shading what they hide
    # (TinyRenderer shades a pixel only when it passes the z-test)
    white = {**plan.colours, "plaster": (0.93, 0.93, 0.92)}
    layers = [
        (extras, lambda: atlas_tex),
        (posters, lambda: load(poster_atlas(plan.posters, rng), "room_posters.png")),
        (walls, lambda: wall_tex),
        (ceiling, lambda: load(wall_texture("plaster", white, rng), "room_ceiling.png")),
        (floor, lambda: floor_tex),
    ]
    visual, tris = [], 0
    for mb, texture in layers:
        if mb.triangles:
            visual.append(_mesh_body(c, mb, texture()))
            tris += mb.triangles
    return BuiltRoom(plan, visual, [_collision_body(c, boxes)], tris)


def _niche_floor(mb: MeshBuilder, plan: RoomPlan, centre, back, t) -> None:
    """The floor of a door niche (between the door and the niche's back, 0.3 m either side)."""
    side = t * (DOOR_WIDTH / 2 + 0.3)
    a, b, c2, d = centre - side, centre + side, back + side, back - side
    quad = [a, b, c2, d]
    n = np.cross(np.r_[b - a, 0.0], np.r_[d - a, 0.0])
    if n[2] < 0:
        quad = quad[::-1]
    mb.quad(
        [[*q, 0.0] for q in quad], uv=[[q[0] / FLOOR_REPEAT, q[1] / FLOOR_REPEAT] for q in quad]
    )


def _collision_body(client: int, boxes: Sequence[_Box]) -> int:
    """One static body holding every collision box."""
    col = p.createCollisionShapeArray(
        [p.GEOM_BOX] * len(boxes),
        halfExtents=[list(b.half) for b in boxes],
        collisionFramePositions=[list(b.centre) for b in boxes],
        collisionFrameOrientations=[p.getQuaternionFromEuler([0, 0, b.yaw]) for b in boxes],
        physicsClientId=client,
    )
    body = p.createMultiBody(0.0, col, -1, [0, 0, 0], physicsClientId=client)
    # a body without a visual shape is drawn from its collision shapes: hide it
    p.changeVisualShape(body, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=client)
    return body
