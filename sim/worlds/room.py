"""Rooms for the PyBullet world (``scene.room``): a textured floor, walls with doors and
posters, a ceiling, furniture, and the light's direction.

Two layouts: ``room`` (a furnished room: shelves, sofas, cabinets, plants against the walls,
a table with chairs where there is space) and ``corridor`` (a long narrow room with doors
along its walls, benches, plants and cabinets). By default the room is fitted round the
people's paths and the robot's start (their bounding box plus ``margin``), so any scenario
can be put in a room; ``center``/``size``/``yaw`` place it explicitly.

:func:`plan_room` decides everything from the parameters and a generator (no simulator):
materials, door and poster places, furniture kinds, sizes and places (furniture keeps
``path_clearance`` from every path point and from the robot's start, and from doors and other
pieces). :func:`build_room` turns a plan into PyBullet bodies with procedural textures written
into the world's temp folder. Walls and furniture collide with the robot (walls as boxes
behind their faces, furniture as its boxes); posters, ceiling and door niches are visual.

Render cost: TinyRenderer's time goes into shading covered pixels, and a room covers every
pixel that the open floor left empty. Every surface is a few quads with tiling textures
(TinyRenderer culls back faces and wraps texture coordinates), all furniture is one mesh and
one atlas, all posters another, no shadows; the room is drawn after the people and nearer
layers before farther ones (the z-test then spares shading hidden pixels); the ceiling is off
by default (what the camera sees above the walls is then a white void: to a stereo matcher
the same as a plain white ceiling).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal

import cv2
import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.sim.output.files import write_image
from stereotrack.sim.params import PARAMS

RoomLayout = Literal["none", "room", "corridor"]
FloorKind = Literal["wood", "tiles", "carpet", "concrete"]
WallKind = Literal["plaster", "brick", "panelling"]
Pair = Annotated[tuple[StrictFloat, StrictFloat], Field()]
Vec3 = tuple[StrictFloat, StrictFloat, StrictFloat]

DOOR_WIDTH, DOOR_HEIGHT = 0.9, 2.05  # m
WALL_THICKNESS = 0.12  # m, of the collision boxes behind the wall faces
NICHE_DEPTH = 1.2  # m, the dark space seen through an open door
FLOOR_REPEAT = 2.0  # m per texture repeat on plane.urdf (its mesh maps 200 m to 100 repeats)
WALL_REPEAT = 1.0  # m per wall-texture repeat
TEX = 256  # px, room textures (square)
PANEL = 1.4  # m: walls, floor and ceiling are tiled into quads no larger than this


@params_dataclass(frozen=True, config=PARAMS)
class RoomParams:
    """The room around the scene (``[scene.room]``); ``layout = "none"`` (default) is today's
    open floor. Unset materials and counts are drawn from the run's generator."""

    layout: RoomLayout = Field("none", description="[-] none, a furnished room, a corridor")
    center: Pair | None = Field(None, description="[m] room centre; unset: fitted to the paths")
    size: Pair | None = Field(
        None, description="[m] inner length along the room's x and width; unset: fitted"
    )
    yaw: StrictFloat = Field(0.0, ge=-math.pi, le=math.pi, description="[rad] room x axis")
    margin: StrictFloat | None = Field(
        None,
        ge=0.3,
        le=20.0,
        description="[m] walls beyond the paths when fitted; unset: 2.0 (room), 1.5 (corridor)",
    )
    wall_height: StrictFloat = Field(2.7, ge=2.0, le=6.0, description="[m]")
    floor: FloorKind | None = Field(None, description="[-] floor material")
    walls: WallKind | None = Field(None, description="[-] wall material")
    doors: StrictInt | None = Field(None, ge=0, le=12, description="[-] door count")
    open_doors: StrictFloat = Field(
        0.5, ge=0.0, le=1.0, description="[-] fraction of doors that are openings"
    )
    posters: StrictInt | None = Field(None, ge=0, le=12, description="[-] poster count")
    furniture: StrictInt | None = Field(None, ge=0, le=30, description="[-] furniture pieces")
    path_clearance: StrictFloat = Field(
        0.9, ge=0.0, le=5.0, description="[m] furniture keeps this far from paths and the start"
    )
    ceiling: StrictBool = Field(
        False,
        description="[-] close the room with a ceiling (off: a white, textureless void above "
        "the walls, at a good part less render time)",
    )
    light: Vec3 | None = Field(
        None, description="[-] direction towards the light (world); unset: drawn from above"
    )

    @model_validator(mode="after")
    def _check(self) -> RoomParams:
        if self.size is not None and min(self.size) < 1.5:
            raise ValueError("size: the room needs at least 1.5 m each way")
        if self.light is not None and math.hypot(*self.light) < 1e-6:
            raise ValueError("light: the direction must not be zero")
        return self


# ---------------------------------------------------------------------- the plan (pure)
@dataclass(frozen=True)
class Part:
    """A box of a piece of furniture in the piece's frame: centre, half extents [m] and the
    atlas material it is covered in."""

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    material: str


@dataclass(frozen=True)
class Piece:
    """A piece of furniture: kind, floor position (x, y) [m] and yaw [rad] in the world, and
    its parts; ``footprint`` = its half extents (x, y) in its own frame [m]."""

    kind: str
    x: float
    y: float
    yaw: float
    parts: tuple[Part, ...]
    footprint: tuple[float, float]


@dataclass(frozen=True)
class Door:
    """A door in wall ``wall`` (0–3: −y, +x, +y, −x side), centred ``offset`` [m] along it
    from its start, an opening (``open``) or a closed door leaf."""

    wall: int
    offset: float
    open: bool


@dataclass(frozen=True)
class Poster:
    """A poster on wall ``wall`` centred ``offset`` along it at height ``z``, ``size`` (w, h)."""

    wall: int
    offset: float
    z: float
    size: tuple[float, float]


@dataclass(frozen=True)
class RoomPlan:
    """Everything :func:`build_room` needs: the room's frame (centre, yaw), inner size
    (length, width), wall height, materials, doors, posters, furniture, light direction (unit,
    world frame, towards the light), colours drawn for the materials, and a texture seed."""

    layout: RoomLayout
    center: tuple[float, float]
    yaw: float
    size: tuple[float, float]
    height: float
    floor: FloorKind
    walls: WallKind
    doors: tuple[Door, ...]
    posters: tuple[Poster, ...]
    furniture: tuple[Piece, ...]
    light: tuple[float, float, float]
    ceiling: bool
    colours: dict = field(default_factory=dict)
    seed: int = 0

    def wall_ends(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of wall k's start and end, running counter-clockwise round the room
        (so the room is on the wall's left)."""
        hl, hw = 0.5 * self.size[0], 0.5 * self.size[1]
        corners = [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]
        a, b = corners[k], corners[(k + 1) % 4]
        return self.to_world(*a), self.to_world(*b)

    def to_world(self, x: float, y: float) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([self.center[0] + c * x - s * y, self.center[1] + s * x + c * y])

    def wall_length(self, k: int) -> float:
        return self.size[0] if k % 2 == 0 else self.size[1]


FURNITURE_KINDS = {
    "room": (
        ("shelf", 3),
        ("sofa", 2),
        ("cabinet", 2),
        ("plant", 2),
        ("table", 2),
        ("armchair", 1),
    ),
    "corridor": (("bench", 3), ("plant", 2), ("cabinet", 2), ("shelf", 1)),
}


def _parts(kind: str, rng: np.random.Generator) -> tuple[tuple[Part, ...], tuple[float, float]]:
    """A piece's parts in its frame (x along its width, y its depth with +y its front, z up)
    and its half footprint; sizes drawn from ``rng`` (always the same number of draws)."""
    u = rng.random(4)
    P = Part
    if kind == "shelf":
        w, d, h = 0.8 + 0.5 * u[0], 0.34, 1.8 + 0.3 * u[1]
        parts = [P((0, -d / 2 + 0.01, h / 2), (w / 2, 0.01, h / 2), "books")]
        parts += [P((s * (w / 2 - 0.01), 0, h / 2), (0.01, d / 2, h / 2), "wood") for s in (-1, 1)]
        shelves = 5
        parts += [
            P((0, 0, h * k / shelves + 0.01), (w / 2 - 0.02, d / 2, 0.012), "wood")
            for k in range(shelves + 1)
        ]
        return tuple(parts), (w / 2, d / 2)
    if kind == "sofa":
        w, d = 1.6 + 0.6 * u[0], 0.85 + 0.1 * u[1]
        parts = (
            P((0, 0.05, 0.22), (w / 2 - 0.18, d / 2 - 0.05, 0.22), "fabric"),
            P((0, -d / 2 + 0.1, 0.42), (w / 2, 0.1, 0.42), "fabric"),
            *(P((s * (w / 2 - 0.09), 0, 0.3), (0.09, d / 2, 0.3), "fabric") for s in (-1, 1)),
        )
        return parts, (w / 2, d / 2)
    if kind == "armchair":
        w, d = 0.8 + 0.15 * u[0], 0.8
        parts = (
            P((0, 0.05, 0.22), (w / 2 - 0.15, d / 2 - 0.05, 0.22), "fabric"),
            P((0, -d / 2 + 0.1, 0.45), (w / 2, 0.1, 0.45), "fabric"),
            *(P((s * (w / 2 - 0.075), 0, 0.3), (0.075, d / 2, 0.3), "fabric") for s in (-1, 1)),
        )
        return parts, (w / 2, d / 2)
    if kind == "cabinet":
        w, d, h = 0.9 + 0.8 * u[0], 0.45, 0.75 + 0.3 * u[1]
        return (
            P((0, 0, h / 2), (w / 2, d / 2, h / 2), "cabinet"),
            P((0, 0, h + 0.015), (w / 2 + 0.02, d / 2 + 0.02, 0.015), "wood"),
        ), (w / 2, d / 2)
    if kind == "plant":
        r, h = 0.16 + 0.06 * u[0], 0.3 + 0.1 * u[1]
        top = 0.5 + 0.6 * u[2]
        return (
            P((0, 0, h / 2), (r, r, h / 2), "pot"),
            P((0, 0, h + top / 2), (r + 0.12, r + 0.12, top / 2), "leaves"),
        ), (r + 0.12, r + 0.12)
    if kind == "bench":
        w, d = 1.2 + 0.6 * u[0], 0.4
        parts = [P((0, 0, 0.44), (w / 2, d / 2, 0.03), "wood")]
        parts += [
            P((s * (w / 2 - 0.06), 0, 0.205), (0.03, d / 2 - 0.02, 0.205), "metal") for s in (-1, 1)
        ]
        return tuple(parts), (w / 2, d / 2)
    if kind == "table":  # a table with chairs round it; its frame is its centre
        w, d = 1.2 + 0.6 * u[0], 0.75 + 0.15 * u[1]
        parts = [P((0, 0, 0.74), (w / 2, d / 2, 0.02), "wood")]
        parts += [
            P((sx * (w / 2 - 0.05), sy * (d / 2 - 0.05), 0.36), (0.025, 0.025, 0.36), "wood")
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
        n_side = 1 if w < 1.5 else 2
        for sy in (-1, 1):
            for k in range(n_side):
                cx = (k - (n_side - 1) / 2) * 0.6
                cy = sy * (d / 2 + 0.2)
                parts.append(P((cx, cy, 0.44), (0.22, 0.22, 0.025), "metal"))
                parts += [
                    P((cx + lx * 0.19, cy + ly * 0.19, 0.21), (0.015, 0.015, 0.21), "metal")
                    for lx in (-1, 1)
                    for ly in (-1, 1)
                ]
                parts.append(P((cx, cy + sy * 0.2, 0.7), (0.22, 0.02, 0.24), "metal"))
        return tuple(parts), (w / 2, d / 2 + 0.45)
    raise ValueError(f"furniture kind {kind!r}")


def _fit(points: np.ndarray, yaw: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre (world) and size (room frame) of the box round ``points`` in a frame turned by
    ``yaw``, grown by ``margin`` on every side."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = points @ np.array([[c, -s], [s, c]])
    lo, hi = local.min(axis=0) - margin, local.max(axis=0) + margin
    mid = 0.5 * (lo + hi)
    return np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1]]), hi - lo


def _rect_distance(px: np.ndarray, centre, half, yaw: float) -> np.ndarray:
    """Distances of points (N, 2) to a rectangle (centre, half extents, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = px - np.asarray(centre)
    lx, ly = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
    ex = np.maximum(np.abs(lx) - half[0], 0.0)
    ey = np.maximum(np.abs(ly) - half[1], 0.0)
    return np.hypot(ex, ey)


def plan_room(
    params: RoomParams,
    rng: np.random.Generator,
    keep_out: Sequence[Sequence[float]],
) -> RoomPlan | None:
    """The room of ``params`` (None for layout "none") round the points ``keep_out`` [m]
    (path samples and the robot's start: what it is fitted to, and what furniture keeps
    ``params.path_clearance`` from). Draws from ``rng`` in a fixed order, whatever is fixed."""
    if params.layout == "none":
        return None
    corridor = params.layout == "corridor"
    pts = np.asarray(keep_out, float).reshape(-1, 2)
    u = rng.random(12)
    seed = int(rng.integers(2**62))
    yaw = params.yaw
    margin = params.margin if params.margin is not None else (1.5 if corridor else 2.0)
    if params.center is None or params.size is None:
        centre, size = _fit(pts, yaw, margin)
        if corridor:  # long along the room's x
            size = np.maximum(size, [4.0, 1.8])
        else:
            size = np.maximum(size, [3.0, 3.0])
    if params.center is not None:
        centre = np.asarray(params.center, float)
    if params.size is not None:
        size = np.asarray(params.size, float)
    if corridor and size[1] > size[0]:  # a corridor runs along its own x axis
        yaw, size = _wrap(yaw + 0.5 * math.pi), size[::-1].copy()
    floors, walls = ("wood", "tiles", "carpet", "concrete"), ("plaster", "brick", "panelling")
    floor = params.floor or (
        floors[int(u[0] * 4)]
        if not corridor
        else ("tiles", "concrete", "wood", "carpet")[int(u[0] * 4)]
    )
    wall = params.walls or walls[int(u[1] * 3)]
    if params.light is not None:
        light = np.asarray(params.light, float)
    else:
        elevation = math.radians(40 + 35 * u[2])
        azimuth = 2 * math.pi * u[3]
        light = np.array(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ]
        )
    light = tuple(float(x) for x in light / np.linalg.norm(light))
    plan = RoomPlan(
        params.layout,
        (float(centre[0]), float(centre[1])),
        float(yaw),
        (float(size[0]), float(size[1])),
        params.wall_height,
        floor,
        wall,
        (),
        (),
        (),
        light,
        params.ceiling,
        _colours(rng),
        seed,
    )
    n_doors = (
        params.doors
        if params.doors is not None
        else (int(rng.integers(2, 6)) if corridor else int(rng.integers(1, 4)))
    )
    n_posters = params.posters if params.posters is not None else int(rng.integers(2, 6))
    n_furniture = (
        params.furniture
        if params.furniture is not None
        else (int(rng.integers(2, 6)) if corridor else int(rng.integers(5, 10)))
    )
    doors = _place_on_walls(plan, rng, n_doors, DOOR_WIDTH + 0.4, corridor, [])
    door_objs = tuple(Door(k, off, bool(rng.random() < params.open_doors)) for k, off, _ in doors)
    taken = [(k, off, DOOR_WIDTH + 0.4) for k, off, _ in doors]
    posters = []
    for k, off, w in _place_on_walls(plan, rng, n_posters, 1.1, corridor, taken):
        size_p = (0.5 + 0.4 * rng.random(), 0.7 + 0.4 * rng.random())
        posters.append(Poster(k, off, 1.45 + 0.15 * rng.random(), size_p))
        taken.append((k, off, w))
    plan = replace(plan, doors=door_objs, posters=tuple(posters))
    pieces = _place_furniture(plan, rng, n_furniture, pts, params.path_clearance)
    return replace(plan, furniture=tuple(pieces))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _place_on_walls(plan: RoomPlan, rng, n: int, width: float, corridor: bool, taken):
    """``n`` non-overlapping spans of ``width`` on the walls (long walls only in a corridor):
    (wall, centre offset, width) each; fewer if they do not fit."""
    out = []
    walls = [0, 2] if corridor else [0, 1, 2, 3]
    for _ in range(n):
        for _try in range(30):
            k = walls[int(rng.random() * len(walls))]
            length = plan.wall_length(k)
            if length < width + 0.6:
                continue
            off = 0.3 + 0.5 * width + rng.random() * (length - width - 0.6)
            if all(k2 != k or abs(off - o2) > 0.5 * (width + w2) for k2, o2, w2 in taken + out):
                out.append((k, float(off), width))
                break
    return out


def _place_furniture(plan: RoomPlan, rng, n: int, keep: np.ndarray, clearance: float):
    """Up to ``n`` pieces: against the walls with their backs to them (tables inside the
    room), each at least ``clearance`` from every ``keep`` point, clear of doors and of the
    pieces placed before it."""
    kinds, weights = zip(*FURNITURE_KINDS[plan.layout], strict=True)
    cum = np.cumsum(weights) / sum(weights)
    placed: list[Piece] = []
    doors = []
    for d in plan.doors:
        a, b = plan.wall_ends(d.wall)
        t = (b - a) / np.linalg.norm(b - a)
        doors.append(a + t * d.offset)
    for _ in range(n):
        kind = kinds[int(np.searchsorted(cum, rng.random(), side="right"))]
        parts, half = _parts(kind, rng)
        for _try in range(40):
            r = rng.random(3)
            if kind == "table":
                hl, hw = 0.5 * plan.size[0] - half[0] - 0.3, 0.5 * plan.size[1] - half[1] - 0.3
                if hl <= 0 or hw <= 0:
                    break
                x, y = plan.to_world((2 * r[0] - 1) * hl, (2 * r[1] - 1) * hw)
                yaw = plan.yaw + (0.5 * math.pi if r[2] < 0.5 else 0.0)
            else:
                k = int(r[0] * 4) if plan.layout == "room" else (0, 2)[int(r[0] * 2)]
                a, b = plan.wall_ends(k)
                length = plan.wall_length(k)
                if length < 2 * half[0] + 0.2:
                    continue
                t = (b - a) / length
                normal = np.array([-t[1], t[0]])  # into the room
                along = half[0] + 0.05 + r[1] * (length - 2 * half[0] - 0.1)
                x, y = a + t * along + normal * (half[1] + 0.03)
                yaw = math.atan2(normal[1], normal[0]) - 0.5 * math.pi  # its +y faces the room
            centre = np.array([x, y])
            if keep.size and _rect_distance(keep, centre, half, yaw).min() < clearance:
                continue
            if doors and _rect_distance(np.array(doors), centre, half, yaw).min() < 0.9:
                continue
            piece = Piece(kind, float(x), float(y), float(yaw), parts, half)
            if any(_overlap(piece, q, 0.15) for q in placed):
                continue
            placed.append(piece)
            break
    return placed


def _overlap(a: Piece, b: Piece, gap: float) -> bool:
    """Whether two footprints come closer than ``gap`` (tested at corners, edge midpoints
    and centres, enough for pieces of comparable size)."""
    return bool(
        _rect_distance(_corners(a), (b.x, b.y), b.footprint, b.yaw).min() < gap
        or _rect_distance(_corners(b), (a.x, a.y), a.footprint, a.yaw).min() < gap
    )


def _corners(q: Piece) -> np.ndarray:
    c, s = math.cos(q.yaw), math.sin(q.yaw)
    hx, hy = q.footprint
    local = np.array([[sx * hx, sy * hy] for sx in (-1, 0, 1) for sy in (-1, 0, 1)])
    return np.array([q.x, q.y]) + local @ np.array([[c, s], [-s, c]])


WOODS = ((0.55, 0.38, 0.22), (0.72, 0.55, 0.36), (0.36, 0.23, 0.14), (0.80, 0.68, 0.50))
FABRICS = (
    (0.35, 0.37, 0.42),
    (0.55, 0.20, 0.18),
    (0.20, 0.30, 0.45),
    (0.62, 0.58, 0.50),
    (0.25, 0.40, 0.30),
    (0.15, 0.15, 0.16),
)
PLASTERS = (
    (0.90, 0.89, 0.86),
    (0.86, 0.84, 0.78),
    (0.80, 0.84, 0.86),
    (0.88, 0.82, 0.74),
    (0.75, 0.78, 0.70),
)


def _colours(rng: np.random.Generator) -> dict:
    u = rng.random(6)
    return {
        "wood": WOODS[int(u[0] * len(WOODS))],
        "floorwood": WOODS[int(u[1] * len(WOODS))],
        "fabric": FABRICS[int(u[2] * len(FABRICS))],
        "plaster": PLASTERS[int(u[3] * len(PLASTERS))],
        "tile": PLASTERS[int(u[4] * len(PLASTERS))],
        "carpet": FABRICS[int(u[5] * len(FABRICS))],
    }


# ---------------------------------------------------------------------- textures (procedural)
def _noise(rng, shape, sigma) -> np.ndarray:
    """Zero-mean unit-std noise low-passed by a Gaussian of ``sigma`` px, tiling (it wraps
    round both edges, so a repeated texture shows no seams)."""
    n = rng.standard_normal(shape).astype(np.float32)
    pad = int(3 * sigma) + 1
    n = cv2.GaussianBlur(np.pad(n, pad, mode="wrap"), (0, 0), sigma)[pad:-pad, pad:-pad]
    return (n - n.mean()) / (n.std() + 1e-9)


def _soften(img: np.ndarray, sigma: float = 0.8) -> np.ndarray:
    """Blur a tiling texture a little (wrapping): TinyRenderer samples the nearest texel without
    mipmaps, so sharp regular lines (mortar, board joints) alias into moiré at a distance."""
    pad = 3
    big = np.pad(img, ((pad, pad), (pad, pad), (0, 0)), mode="wrap")
    return cv2.GaussianBlur(big, (0, 0), sigma)[pad:-pad, pad:-pad]


def _rgb(base, shade) -> np.ndarray:
    return np.clip(np.asarray(base, np.float32)[None, None, :] * shade[..., None], 0, 1)


def floor_texture(kind: FloorKind, colours: dict, rng: np.random.Generator) -> np.ndarray:
    """(TEX, TEX, 3) float RGB of one :data:`FLOOR_REPEAT` square of floor."""
    n = TEX
    per_m = n / FLOOR_REPEAT
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    if kind == "wood":  # planks 0.125 m wide (a whole number per repeat), staggered ends
        w = int(0.125 * per_m)
        rows = n // w
        shade = np.ones((n, n), np.float32)
        for r in range(rows + 1):
            tone = 0.85 + 0.3 * rng.random()
            ends = int(rng.random() * n)
            sl = slice(r * w, min((r + 1) * w, n))
            shade[sl] = tone
            shade[sl, ends : ends + 1] = 0.55
        grain = cv2.resize(_noise(rng, (n, n // 8), 1.0), (n, n))
        shade *= 1.0 + 0.08 * grain + 0.04 * _noise(rng, (n, n), 1.0)
        shade[::w] = 0.6
        return _soften(_rgb(colours["floorwood"], shade))
    if kind == "tiles":  # 0.5 m tiles (a whole number per repeat), grout lines
        t = int(0.5 * per_m)
        shade = 1.0 + 0.05 * _noise(rng, (n, n), 2.0)
        tone = 0.9 + 0.15 * rng.random((n // t + 1, n // t + 1))
        shade *= tone[(yy // t).astype(int), (xx // t).astype(int)]
        grout = ((yy % t) < 2) | ((xx % t) < 2)
        shade[grout] = 0.65
        return _soften(_rgb(colours["tile"], shade))
    if kind == "carpet":
        shade = 1.0 + 0.12 * _noise(rng, (n, n), 1.0) + 0.08 * _noise(rng, (n, n), 6.0)
        return _rgb(colours["carpet"], shade)
    shade = 1.0 + 0.1 * _noise(rng, (n, n), 1.2) + 0.12 * _noise(rng, (n, n), 10.0)
    return _rgb((0.55, 0.55, 0.54), shade)


def wall_texture(kind: WallKind, colours: dict, rng: np.random.Generator) -> np.ndarray:
    """(TEX, TEX, 3) float RGB of one :data:`WALL_REPEAT` square of wall (row 0 on top)."""
    n = TEX
    per_m = n / WALL_REPEAT
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    if kind == "brick":  # 0.25 × 0.0625 m bricks in running bond, mortar joints
        bh, bw = int(0.0625 * per_m), int(0.25 * per_m)
        row = (yy // bh).astype(int)
        col = ((xx + (row % 2) * bw / 2) // bw).astype(int)
        tone = 0.8 + 0.35 * rng.random((row.max() + 1, col.max() + 2))
        shade = tone[row, col] * (1 + 0.08 * _noise(rng, (n, n), 1.0))
        mortar = ((yy % bh) < 3) | (((xx + (row % 2) * bw / 2) % bw) < 3)
        base = np.array((0.62, 0.30, 0.22)) * (0.8 + 0.4 * rng.random())
        out = _rgb(base, shade)
        out[mortar] = 0.5 * out[mortar] + 0.5 * np.array((0.62, 0.58, 0.52))
        return _soften(out)
    if kind == "panelling":  # vertical boards 0.125 m wide below a plaster band
        bw = int(0.125 * per_m)
        shade = 1.0 + 0.06 * cv2.resize(_noise(rng, (n // 8, n), 1.0), (n, n))
        shade *= 0.9 + 0.2 * rng.random(n // bw + 1)[(xx // bw).astype(int)]
        shade[:, ::bw] = 0.6
        return _soften(_rgb(colours["wood"], shade))
    shade = 1.0 + 0.03 * _noise(rng, (n, n), 1.5) + 0.04 * _noise(rng, (n, n), 12.0)
    return _rgb(colours["plaster"], shade)


MATERIALS = ("wood", "fabric", "metal", "books", "cabinet", "pot", "leaves", "door", "dark")


def furniture_atlas(colours: dict, rng: np.random.Generator) -> np.ndarray:
    """(TEX, TEX, 3) float RGB: one 64 px cell per :data:`MATERIALS` entry (4 × 4 grid)."""
    n, c = TEX, TEX // 4
    out = np.zeros((n, n, 3), np.float32)
    for i, m in enumerate(MATERIALS):
        r, k = divmod(i, 4)
        sl = (slice(r * c, (r + 1) * c), slice(k * c, (k + 1) * c))
        if m == "books":  # spines of random widths and colours on shelves
            cell = np.zeros((c, c, 3), np.float32)
            x = 0
            while x < c:
                w = int(2 + rng.random() * 4)
                cell[:, x : x + w] = np.asarray(FABRICS[int(rng.random() * len(FABRICS))]) * (
                    0.7 + 0.6 * rng.random()
                )
                top = int(rng.random() * c * 0.3)
                cell[:top, x : x + w] = 0.12
                x += w
            out[sl] = np.clip(cell, 0, 1)
            continue
        base = {
            "wood": colours["wood"],
            "fabric": colours["fabric"],
            "metal": (0.35, 0.36, 0.38),
            "cabinet": (0.85, 0.84, 0.80),
            "pot": (0.55, 0.30, 0.20),
            "leaves": (0.18, 0.38, 0.14),
            "door": colours["wood"],
            "dark": (0.12, 0.12, 0.13),
        }[m]
        amount = {"leaves": 0.35, "fabric": 0.12, "dark": 0.2}.get(m, 0.08)
        shade = 1.0 + amount * _noise(rng, (c, c), 1.0) + 0.05 * _noise(rng, (c, c), 6.0)
        if m == "cabinet":  # door seams and handles
            shade[:, c // 2 - 1 : c // 2 + 1] = 0.5
            shade[c // 3 : c // 3 + 6, c // 2 - 6 : c // 2 - 3] = 0.3
            shade[c // 3 : c // 3 + 6, c // 2 + 3 : c // 2 + 6] = 0.3
        out[sl] = _rgb(base, shade)
    return out


def _material_rect(m: str) -> tuple[float, float, float, float]:
    i = MATERIALS.index(m)
    r, k = divmod(i, 4)
    e = 1.0 / TEX
    return (k / 4 + e, 1 - (r + 1) / 4 + e, (k + 1) / 4 - e, 1 - r / 4 - e)


def poster_atlas(posters: Sequence[Poster], rng: np.random.Generator) -> np.ndarray:
    """(2·TEX, 2·TEX, 3) float RGB: poster i in cell i of a 4 × 2 grid (each 128 × 256 px):
    a gradient, a few shapes and blocks of "text"."""
    n = 2 * TEX
    out = np.ones((n, n, 3), np.float32)
    cw, ch = n // 4, n // 2
    for i in range(min(len(posters), 8)):
        r, k = divmod(i, 4)
        a, b = rng.random(3), rng.random(3)
        g = np.linspace(0, 1, ch, dtype=np.float32)[:, None, None]
        cell = np.broadcast_to(a * (1 - g) + b * g, (ch, cw, 3)).copy()
        img = (cell * 255).astype(np.uint8)
        for _ in range(int(rng.integers(2, 6))):
            colour = tuple(int(x) for x in rng.integers(0, 256, 3))
            cx, cy = int(rng.random() * cw), int(rng.random() * ch * 0.6)
            rad = int(8 + rng.random() * 40)
            if rng.random() < 0.5:
                cv2.circle(img, (cx, cy), rad, colour, -1)
            else:
                cv2.rectangle(img, (cx - rad, cy - rad // 2), (cx + rad, cy + rad), colour, -1)
        ink = (20, 20, 20) if img.mean() > 110 else (235, 235, 235)
        for line in range(int(rng.integers(2, 6))):
            y = int(ch * 0.68) + line * 14
            x = 10
            while x < cw - 20:
                w = int(6 + rng.random() * 20)
                cv2.rectangle(img, (x, y), (x + w, y + 6), ink, -1)
                x += w + 5
        out[r * ch : (r + 1) * ch, k * cw : (k + 1) * cw] = img.astype(np.float32) / 255.0
    return out


def _write(img: np.ndarray, path: Path) -> Path:
    write_image(path, cv2.cvtColor((img * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR))
    return path
