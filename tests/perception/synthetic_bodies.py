"""Disparity maps with known answers for the people detector: a pinhole camera ray-cast
against simple solids (spheres, vertical cylinders, boxes), every pixel's nearest hit turned
into its disparity — what a perfect stereo matcher would give, optionally with Gaussian
disparity noise from a seeded generator.

A synthetic person is a head (sphere), a torso (elliptic cylinder approximated by a circle),
two arms and two legs (cylinders), standing at (x, y) on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereotrack.perception.people.detect import StereoGeometry


@dataclass(frozen=True)
class Sphere:
    x: float
    y: float
    z: float
    r: float


@dataclass(frozen=True)
class Cylinder:
    """Vertical: axis at (x, y), from z0 to z1."""

    x: float
    y: float
    r: float
    z0: float
    z1: float


@dataclass(frozen=True)
class Box:
    """Axis-aligned: centre (x, y), half sizes hx, hy, from z0 to z1."""

    x: float
    y: float
    hx: float
    hy: float
    z0: float
    z1: float


def person(x: float, y: float, height: float = 1.7, facing_side: bool = False) -> list:
    """A standing person (facing along x, or side on when ``facing_side``): solids in the
    floor frame."""
    s = height / 1.7
    shoulder = 0.2 * s
    ax, ay = (0.0, shoulder) if not facing_side else (shoulder, 0.0)
    lx, ly = (0.0, 0.09 * s) if not facing_side else (0.09 * s, 0.0)
    return [
        Sphere(x, y, 1.59 * s, 0.11 * s),
        Cylinder(x, y, 0.15 * s, 0.85 * s, 1.45 * s),
        Cylinder(x + ax, y + ay, 0.045 * s, 0.8 * s, 1.42 * s),
        Cylinder(x - ax, y - ay, 0.045 * s, 0.8 * s, 1.42 * s),
        Cylinder(x + lx, y + ly, 0.06 * s, 0.0, 0.86 * s),
        Cylinder(x - lx, y - ly, 0.06 * s, 0.0, 0.86 * s),
    ]


def table(x: float, y: float) -> list:
    """A 1.2 × 0.8 m table, 0.75 m high."""
    legs = [
        Box(x + sx * 0.55, y + sy * 0.35, 0.025, 0.025, 0.0, 0.71)
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    return [Box(x, y, 0.6, 0.4, 0.71, 0.75), *legs]


def wall(x: float, y0: float, y1: float, height: float = 2.5) -> list:
    """A wall across the view at distance x, from y0 to y1."""
    return [Box(x, 0.5 * (y0 + y1), 0.05, 0.5 * abs(y1 - y0), 0.0, height)]


def _hit_sphere(o, dirs, s: Sphere) -> np.ndarray:
    oc = o - np.array([s.x, s.y, s.z])
    b = dirs @ oc
    c = oc @ oc - s.r * s.r
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _hit_cylinder(o, dirs, cyl: Cylinder) -> np.ndarray:
    ox, oy = o[0] - cyl.x, o[1] - cyl.y
    dx, dy = dirs[:, 0], dirs[:, 1]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - cyl.r * cyl.r
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    z = o[2] + t * dirs[:, 2]
    ok = (disc >= 0) & (t > 0) & (z >= cyl.z0) & (z <= cyl.z1)
    return np.where(ok, t, np.inf)


def _hit_box(o, dirs, box: Box) -> np.ndarray:
    lo = np.array([box.x - box.hx, box.y - box.hy, box.z0])
    hi = np.array([box.x + box.hx, box.y + box.hy, box.z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - o) * inv
        t1 = (hi - o) * inv
    tmin = np.nanmax(np.minimum(t0, t1), axis=1)
    tmax = np.nanmin(np.maximum(t0, t1), axis=1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def floor(extent: float = 30.0) -> list:
    """The floor, z = 0 (a thin slab)."""
    return [Box(0.0, 0.0, extent, extent, -0.02, 0.0)]


def render_disparity(
    solids: list,
    geometry: StereoGeometry,
    shape: tuple[int, int] = (240, 320),
    sigma_d: float = 0.0,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(disparity [px], solid index) of every pixel: the nearest hit among ``solids`` seen
    by ``geometry``'s left camera, NaN / −1 where nothing is hit; Gaussian noise of
    ``sigma_d`` px on the disparities (``rng`` needed then)."""
    h, w = shape
    K, T = geometry.K, geometry.T_robot_cam
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    rays = rays_cam.reshape(-1, 3) @ T[:3, :3].T
    norm = np.linalg.norm(rays, axis=1)
    dirs = rays / norm[:, None]
    o = T[:3, 3]
    hits = {Sphere: _hit_sphere, Cylinder: _hit_cylinder, Box: _hit_box}
    ts = np.stack([hits[type(s)](o, dirs, s) for s in solids])
    which = np.argmin(ts, axis=0)
    t = ts[which, np.arange(h * w)]
    seen = np.isfinite(t)
    z_cam = np.where(seen, t / norm, 1.0)  # depth along the optical axis
    d = np.where(seen, geometry.fb / z_cam - geometry.doffs, np.nan)
    if sigma_d > 0:
        if rng is None:
            raise ValueError("rng: needed for disparity noise")
        d = d + sigma_d * rng.standard_normal(d.shape)
    return d.reshape(h, w).astype(np.float32), np.where(seen, which, -1).reshape(h, w)


def bearing_of(x: float, y: float, geometry: StereoGeometry) -> float:
    o = geometry.origin
    return math.atan2(y - o[1], x - o[0])
