"""Small triangle meshes for PyBullet's ``createVisualShape(GEOM_MESH, vertices=…)``: lofted
tubes, ellipsoids and boxes with per-vertex normals and texture coordinates.

Conventions that TinyRenderer imposes (checked by rendering): it culls back faces, and a face
is a front face when its vertices run counter-clockwise seen from outside, so every builder
here winds outward; texture coordinate v = 1 is the *top* row of the image file (row 0) and
coordinates outside [0, 1] wrap, so a tiling texture repeats.

Texture coordinates are given per part as a rectangle ``(u0, v0, u1, v1)`` of a texture atlas
(several materials in one image, one texture per body) or, for tiling surfaces, in texture
repeats. Pure numpy; the PyBullet calls are the caller's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

UVRect = tuple[float, float, float, float]
WHOLE: UVRect = (0.0, 0.0, 1.0, 1.0)


class MeshBuilder:
    """Accumulates triangles (vertices, normals, uvs, indices) in one local frame."""

    def __init__(self) -> None:
        self._v: list[np.ndarray] = []
        self._n: list[np.ndarray] = []
        self._uv: list[np.ndarray] = []
        self._i: list[np.ndarray] = []
        self._count = 0

    @property
    def triangles(self) -> int:
        return sum(len(i) for i in self._i) // 3

    def add(self, v: np.ndarray, n: np.ndarray, uv: np.ndarray, idx: np.ndarray) -> None:
        """Append vertices (k, 3), normals (k, 3), uvs (k, 2) and triangle indices into them."""
        self._v.append(np.asarray(v, float).reshape(-1, 3))
        self._n.append(np.asarray(n, float).reshape(-1, 3))
        self._uv.append(np.asarray(uv, float).reshape(-1, 2))
        self._i.append(np.asarray(idx, int).reshape(-1) + self._count)
        self._count += len(self._v[-1])

    def grid(
        self,
        points: np.ndarray,
        uv: np.ndarray,
        normals: np.ndarray | None = None,
        region: Callable[[int, int], UVRect] | None = None,
        uv_rect: UVRect = WHOLE,
    ) -> None:
        """A quad grid ``points[i, j]`` (rows i, columns j) as triangles, front side where
        (∂/∂j × ∂/∂i) points. ``uv[i, j]`` in [0, 1]² is mapped into ``uv_rect`` or, cell by
        cell, into ``region(i, j)`` (the cell's vertices are then its own, so neighbouring
        cells may sit in different atlas rectangles). Normals default to the grid's."""
        P = np.asarray(points, float)
        UV = np.asarray(uv, float)
        N = _grid_normals(P) if normals is None else np.asarray(normals, float)
        rows, cols = P.shape[0] - 1, P.shape[1] - 1
        if region is None:
            v = P.reshape(-1, 3)
            k = np.arange((rows + 1) * (cols + 1)).reshape(rows + 1, cols + 1)
            a, b, c, d = k[:-1, :-1], k[:-1, 1:], k[1:, 1:], k[1:, :-1]
            idx = np.stack([a, b, c, a, c, d], axis=-1).reshape(-1)
            self.add(v, N.reshape(-1, 3), _into(UV.reshape(-1, 2), uv_rect), idx)
            return
        for i in range(rows):
            for j in range(cols):
                corners = [(i, j), (i, j + 1), (i + 1, j + 1), (i + 1, j)]
                v = np.array([P[c] for c in corners])
                n = np.array([N[c] for c in corners])
                t = _into(np.array([UV[c] for c in corners]), region(i, j))
                self.add(v, n, t, np.array([0, 1, 2, 0, 2, 3]))

    def box(
        self,
        centre: Sequence[float],
        half: Sequence[float],
        uv_rect: UVRect = WHOLE,
        tile: float | None = None,
        faces: str = "xXyYzZ",
    ) -> None:
        """An axis-aligned box, outward faces ``faces`` (x/X = −x/+x side, …). Each face maps
        its extent onto ``uv_rect`` or, with ``tile`` [m per texture repeat], onto repeats."""
        c, h = np.asarray(centre, float), np.asarray(half, float)
        for f in faces:
            axis = "xyz".index(f.lower())
            sign = 1.0 if f.isupper() else -1.0
            a1, a2 = [(1, 2), (2, 0), (0, 1)][axis]  # a1 × a2 = +axis
            if sign < 0:
                a1, a2 = a2, a1
            normal = np.zeros(3)
            normal[axis] = sign
            corners = []
            for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = c.copy()
                p[axis] += sign * h[axis]
                p[a1] += s1 * h[a1]
                p[a2] += s2 * h[a2]
                corners.append(p)
            if tile:
                e1, e2 = 2 * h[a1] / tile, 2 * h[a2] / tile
                uv = np.array([[0, 0], [e1, 0], [e1, e2], [0, e2]])
            else:
                uv = _into(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float), uv_rect)
            self.add(np.array(corners), np.tile(normal, (4, 1)), uv, [0, 1, 2, 0, 2, 3])

    def quad(
        self,
        corners: Sequence[Sequence[float]],
        uv: Sequence[Sequence[float]] = ((0, 0), (1, 0), (1, 1), (0, 1)),
    ) -> None:
        """One flat quad, corners counter-clockwise seen from its front, with its uvs."""
        P = np.asarray(corners, float)
        n = np.cross(P[1] - P[0], P[2] - P[0])
        n /= np.linalg.norm(n)
        self.add(P, np.tile(n, (4, 1)), np.asarray(uv, float), [0, 1, 2, 0, 2, 3])

    def arrays(self) -> dict[str, list]:
        """Keyword arguments for ``p.createVisualShape(p.GEOM_MESH, **arrays)``."""
        return {
            "vertices": np.concatenate(self._v).tolist(),
            "normals": np.concatenate(self._n).tolist(),
            "uvs": np.concatenate(self._uv).tolist(),
            "indices": np.concatenate(self._i).tolist(),
        }


def _into(uv: np.ndarray, rect: UVRect) -> np.ndarray:
    u0, v0, u1, v1 = rect
    return np.stack([u0 + (u1 - u0) * uv[:, 0], v0 + (v1 - v0) * uv[:, 1]], axis=1)


def _grid_normals(P: np.ndarray) -> np.ndarray:
    """Unit normals of a grid surface from central differences (one-sided at the edges)."""
    di = np.gradient(P, axis=0)
    dj = np.gradient(P, axis=1)
    n = np.cross(dj, di)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.where(norm > 1e-12, norm, 1.0)


def loft(
    rings: Sequence[tuple[float, float, float]],
    sides: int,
    axis_offset: Sequence[tuple[float, float]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A tube along +y through elliptic rings ``(y, half_x, half_z)``, bottom ring first,
    ``sides`` facets round; optional ring centres ``(x, z)``. Returns the grid (rings, sides+1,
    3) and its uv (u round the tube from the back, v up it), for :meth:`MeshBuilder.grid`:
    seen from outside its facets run counter-clockwise. Use :func:`cap` to close an end."""
    ys = np.array([r[0] for r in rings], float)
    ax = np.array([r[1] for r in rings], float)
    az = np.array([r[2] for r in rings], float)
    off = np.zeros((len(rings), 2)) if axis_offset is None else np.asarray(axis_offset, float)
    t = np.linspace(0.0, 2.0 * math.pi, sides + 1)
    # start at the back (−x) and go round through +z (the body's right in the mocap frame)
    x = off[:, :1] - ax[:, None] * np.cos(t)[None, :]
    z = off[:, 1:] + az[:, None] * np.sin(t)[None, :]
    y = np.repeat(ys[:, None], sides + 1, axis=1)
    P = np.stack([x, y, z], axis=-1)
    span = ys[-1] - ys[0]
    v = (ys - ys[0]) / span if span else np.zeros_like(ys)
    uv = np.stack(np.broadcast_arrays(t[None, :] / (2.0 * math.pi), v[:, None]), axis=-1)
    return P, uv


def cap(builder: MeshBuilder, ring: np.ndarray, up: bool, uv_rect: UVRect) -> None:
    """Close a loft's end ring (sides+1, 3) with a fan, facing +y (``up``) or −y."""
    centre = ring[:-1].mean(axis=0)
    n = len(ring) - 1
    v = np.vstack([centre, ring[:-1]])
    normal = np.array([0.0, 1.0 if up else -1.0, 0.0])
    uv = np.full((n + 1, 2), 0.5)
    idx = []
    for k in range(n):
        a, b = 1 + k, 1 + (k + 1) % n
        idx += [0, a, b] if up else [0, b, a]
    builder.add(v, np.tile(normal, (n + 1, 1)), _into(uv, uv_rect), idx)


def ellipsoid(
    centre: Sequence[float], radii: Sequence[float], sides: int, stacks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An ellipsoid grid (stacks+1, sides+1, 3) from the bottom pole up, its outward normals
    and uv (u round from the back, v up), for :meth:`MeshBuilder.grid`."""
    c, r = np.asarray(centre, float), np.asarray(radii, float)
    lat = np.linspace(-0.5 * math.pi, 0.5 * math.pi, stacks + 1)
    t = np.linspace(0.0, 2.0 * math.pi, sides + 1)
    cl, sl = np.cos(lat)[:, None], np.sin(lat)[:, None]
    unit = np.stack(
        np.broadcast_arrays(-cl * np.cos(t)[None, :], sl, cl * np.sin(t)[None, :]), axis=-1
    )
    P = c + unit * r
    n = unit / r
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    uv = np.stack(
        np.broadcast_arrays(t[None, :] / (2 * math.pi), (lat[:, None] / math.pi + 0.5)), axis=-1
    )
    return P, n, uv
