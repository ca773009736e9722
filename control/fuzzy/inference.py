"""The exact Mamdani centroid of a SISO controller (min/max/min/max/centroid).

All membership functions are piecewise linear, so the aggregated output membership mu(y) is
piecewise linear in y, with breakpoints among: the output-set breakpoints, the points where an
output-set segment crosses a firing level ``w_k``, and the pairwise intersections of output-set
segments. These candidates are collected per input (vectorised over inputs), sorted, and ∫mu and
∫y·mu are integrated exactly on every linear piece with 2-point Gauss–Legendre quadrature (exact
for polynomials of degree ≤ 3, so for the quadratic y·mu; unlike Simpson it never samples the
candidate points themselves, so vertical set edges such as ``trimf [a a c]`` do not spoil it).
This is the reference the fast table (:mod:`.table`) is built from.
"""

from __future__ import annotations

import math

import numpy as np

from stereotrack.control.fuzzy.model import FuzzyDefinition, mf_eval

_CHUNK = 512


class MamdaniCentroid:
    """``centroid(x)``: the exact centroid for a 1-d float array of inputs already clipped to the
    input range; the midpoint of the output range where no rule fires."""

    def __init__(self, defn: FuzzyDefinition) -> None:
        self.input_mfs = defn.input_mfs
        self.output_mfs = defn.output_mfs
        self.rules = defn.rules
        self.output_range = defn.output_range
        ylo, yhi = self.output_range
        self._r_in = np.array([r.input_mf for r in self.rules], dtype=np.intp)
        self._r_out = np.array([r.output_mf for r in self.rules], dtype=np.intp)
        self._r_w = np.array([r.weight for r in self.rules], dtype=np.float64)
        # polylines of the output sets (for np.interp at interior points) and their segments
        self._out_poly = [
            (np.array(mf.points[0]), np.array(mf.points[1])) for mf in self.output_mfs
        ]
        segs = []
        fixed = [ylo, yhi]
        for j, (xs, ms) in enumerate(self._out_poly):
            fixed.extend(xs.tolist())
            for i in range(len(xs) - 1):
                if xs[i + 1] > xs[i]:
                    segs.append((float(xs[i]), float(xs[i + 1]), float(ms[i]), float(ms[i + 1]), j))
        seg = np.array([t[:4] for t in segs], dtype=np.float64).reshape(-1, 4)
        # pairwise intersections of non-parallel segments, inside both segments
        for i in range(len(seg)):
            y0, y1, m0, m1 = seg[i]
            k1 = (m1 - m0) / (y1 - y0)
            for j in range(i + 1, len(seg)):
                z0, z1, n0, n1 = seg[j]
                k2 = (n1 - n0) / (z1 - z0)
                if k1 == k2:
                    continue
                # m0 + k1 (y - y0) = n0 + k2 (y - z0)
                y = (n0 - m0 + k1 * y0 - k2 * z0) / (k1 - k2)
                if max(y0, z0) <= y <= min(y1, z1):
                    fixed.append(y)
        self._fixed = np.unique(np.clip(np.array(fixed), ylo, yhi))
        # level crossings: sloped segment s (of set j) against the level of set k. A crossing
        # can only be a kink of mu if k == j or the segment overlaps the support of set k.
        pairs = []
        for s_y0, s_y1, m0, m1, j in segs:
            if m0 == m1:
                continue
            for k, mf in enumerate(self.output_mfs):
                if k == j or (s_y0 < mf.params[-1] and mf.params[0] < s_y1):
                    pairs.append((s_y0, (m1 - m0) / (s_y1 - s_y0), m0, min(m0, m1), max(m0, m1), k))
        pr = np.array(pairs, dtype=np.float64).reshape(-1, 6)
        self._pair_y0, self._pair_k, self._pair_m0 = pr[:, 0], pr[:, 1], pr[:, 2]
        self._pair_mlo, self._pair_mhi = pr[:, 3], pr[:, 4]
        self._pair_level = pr[:, 5].astype(np.intp)

    def _levels(self, x: np.ndarray) -> np.ndarray:
        """Clipping level of every output set, shape (n, n_out_mfs): max over its rules of
        weight · membership(x)."""
        n = x.shape[0]
        levels = np.zeros((n, len(self.output_mfs)))
        if not self.rules:
            return levels
        mu_in = np.empty((n, len(self.input_mfs)))
        for i, mf in enumerate(self.input_mfs):
            mu_in[:, i] = mf_eval(mf.kind, mf.params, x)
        for r_in, r_out, w in zip(self._r_in, self._r_out, self._r_w, strict=True):
            np.maximum(levels[:, r_out], w * mu_in[:, r_in], out=levels[:, r_out])
        return levels

    def _mu(self, y: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """Aggregated output membership at points y (n, m) (interior points of linear pieces)."""
        mu = np.zeros(y.shape)
        for j, (xs, ms) in enumerate(self._out_poly):
            lev = levels[:, j : j + 1]
            if not lev.any():
                continue
            np.maximum(mu, np.minimum(lev, np.interp(y, xs, ms)), out=mu)
        return mu

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Exact centroid for a 1-d array of inputs already clipped to the input range."""
        out = np.empty(x.shape[0])
        ylo, yhi = self.output_range
        mid = 0.5 * (ylo + yhi)
        g = 0.5 / math.sqrt(3.0)
        for s in range(0, x.shape[0], _CHUNK):
            xc = x[s : s + _CHUNK]
            n = xc.shape[0]
            levels = self._levels(xc)
            # level crossings of the (segment, level) pairs: (n, n_pairs)
            lv = levels[:, self._pair_level]
            cross = self._pair_y0 + (lv - self._pair_m0) / self._pair_k
            ok = (lv >= self._pair_mlo) & (lv <= self._pair_mhi)
            cross = np.where(ok, cross, ylo)
            cand = np.concatenate(
                [np.broadcast_to(self._fixed, (n, self._fixed.size)), cross], axis=1
            )
            cand = np.sort(np.clip(cand, ylo, yhi), axis=1)
            lo, hi = cand[:, :-1], cand[:, 1:]
            h = hi - lo
            c = 0.5 * (lo + hi)
            y1 = c - g * h
            y2 = c + g * h
            m1 = self._mu(y1, levels)
            m2 = self._mu(y2, levels)
            area = 0.5 * np.sum(h * (m1 + m2), axis=1)
            moment = 0.5 * np.sum(h * (y1 * m1 + y2 * m2), axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                res = np.where(area > 0.0, moment / np.where(area > 0.0, area, 1.0), mid)
            out[s : s + n] = np.clip(res, ylo, yhi)
        return out
