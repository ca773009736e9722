"""Single-input single-output Mamdani fuzzy controllers — the paper's high-level loop.

The position controller of Pavlovic et al. (2017), section 3, is two independent SISO Mamdani
systems (eq. 17–18)::

    v = FLC_distance(e_d)      [m] -> [m/s]        (eq. 17, 9 rules, Table 1)
    ω = FLC_angle(e_φ)         [rad] -> [rad/s]    (eq. 18, 7 rules, Table 1)

with ``e_d = sqrt(x_h² + y_h²) − d_d`` (eq. 15) and ``e_φ = atan(y_h / x_h) − φ_d`` (eq. 16).
Both are stored as MATLAB ``.fis`` files (``data/fis/distance.fis``, ``data/fis/angle.fis``,
readable by MATLAB's ``readfis``) and loaded with :func:`load_fis`.

Sign convention of the angle controller: the Table 1 angle rules are kept verbatim
(e_φ NB → ω PB, …, e_φ PB → ω NB). They hold for a bearing measured positive to the robot's
RIGHT (the stereo camera's +X axis) and ω positive counter-clockwise. This module does no sign
conversion; the single conversion from a REP-103 bearing (positive left) to e_φ lives with the
caller that computes eq. 16.

Semantics (MATLAB's, for ``Type='mamdani'`` with min/max/min/max/centroid)
------------------------------------------------------------------------
* firing strength of rule k: ``w_k = weight_k · A_k(x)`` (the rule weight scales the firing
  strength), implication ``min(w_k, B_k(y))``, aggregation ``mu(y) = max_k min(w_k, B_k(y))``,
  defuzzification by the centroid ``∫ y·mu dy / ∫ mu dy`` over the output range (parts of output
  sets outside the range do not count).
* Inputs outside ``input_range`` are clipped to it (as skfuzzy's ``ControlSystemSimulation``
  does with its default ``clip_to_bounds=True``); ``±inf`` therefore gives the end values.
* Where no rule fires (``mu ≡ 0``) the output is the midpoint of ``output_range`` (MATLAB's
  documented convention). The output is always a finite float in ``output_range``.
* A NaN input raises :class:`ValueError` (a NaN error signal has no defined control action;
  silently returning a number would hide a perception fault). For arrays, any NaN raises.

Three evaluation paths
----------------------
``ctrl.exact(x)``
    The exact continuous centroid. All membership functions are piecewise linear, so mu(y) is
    piecewise linear in y with breakpoints among: the output-set breakpoints, the points where
    an output-set segment crosses a firing level ``w_k``, and pairwise intersections of output-set
    segments. These candidates are collected per input (vectorised over inputs), sorted, and
    ∫mu and ∫y·mu are integrated exactly on every linear piece with 2-point Gauss–Legendre
    quadrature (exact for polynomials of degree ≤ 3, so for the quadratic y·mu; unlike Simpson it
    never samples the candidate points themselves, so vertical set edges such as
    ``trimf [a a c]`` do not spoil it). Cost: ≈10–15 µs per input vectorised, ≈0.2 ms for a
    single scalar call.
``ctrl(x)``
    The fast path. At construction ``exact`` is tabulated on a uniform grid of
    ``table_points`` (4097) knots over the input range, united with every input-set breakpoint
    b inside the range and the two knots ``b ± 1e-9·span`` (so jumps — e.g. at the edge of a
    region where no rule fires — are resolved), then every interval whose midpoint deviates from
    the chord by more than ``1e-6 × output span`` is bisected (up to 12 rounds). Scalars are
    evaluated by ``bisect`` on a Python list plus a linear interpolation (≈0.45–0.65 µs per call
    on the development machine, versus ≈5–6 ms for one skfuzzy
    ``ControlSystemSimulation.compute()`` on a new input), arrays by ``np.interp`` (≈30 µs per
    1000 inputs; same formula, so scalar and array results agree — bit for bit here). Building
    the table takes ≈0.1–0.2 s per controller (≈4.5k knots).
``ctrl.to_skfuzzy()``
    An equivalent ``skfuzzy.control.ControlSystem`` — the independent reference the tests use.

Measured error bounds (shipped controllers; 10⁶ random inputs plus the midpoints and quarter
points of every table interval): ``max |ctrl(x) − ctrl.exact(x)| = 1.0e-6 × output span`` — the
refinement tolerance — against the required 1e-4 × span. Against skfuzzy
(``ControlSystemSimulation(to_skfuzzy(2001))``, 10⁴ random inputs incl. clipped ones):
``max |ctrl(x) − skfuzzy| ≈ 1.5e-6 × output span`` (required: 1e-3 × span); the residual is
skfuzzy's sampling of the output universe. ``tests/test_fuzzy.py`` checks both.

Membership functions of the shipped controllers
-----------------------------------------------
The paper's Fig. 4/5 (the sets) are lost; these were chosen for what the paper's two simulation
cases demand (d_d = 0: the robot must drive onto a point that walks at 1 m/s, circles and turns
90° corners) and checked in closed loop (``tests/test_cli.py``: capture within 15 s, RMS distance
error ≤ 0.1 m after capture, corners included, at 60–240 Hz control and with noisy perception).

Each input is a Ruspini partition of triangles (neighbouring sets cross at membership 0.5 and
sum to 1) with trapezoidal shoulders at the range ends, so at most two rules fire and the control
curve blends neighbouring output sets monotonically; large errors saturate on the end sets.

* distance (e_d [m] in [−1.5, 4] → v [m/s] in [−1, 2.5]): narrow sets at zero (ZE at 0, VPS at
  0.05 m) make the gain steep where it matters — e_d = 0.05 m already asks for 1.1 m/s, so the
  robot trails a 1 m/s target by only ≈4 cm — and flatten beyond (PS 0.2 m → 1.4 m/s, PM
  0.5 m → 1.7 m/s, PB 1.2 m → 2.0 m/s, VPB ≥ 2.5 m → 2.27 m/s = v_max, well above the target's
  1 m/s, so the robot catches up from metres away). The output is asymmetric: backing away from a
  person who comes too close (negative e_d, for d_d > 0) is capped at 0.8 m/s.
* angle (e_φ [rad] in [−π, π], positive right → ω [rad/s] in [−8, 8], CCW positive): odd
  symmetric, Table 1 verbatim. The gain near zero is ≈15 (rad/s)/rad (PS at 0.12 rad → −1.87
  rad/s) because a robot trailing a point 4 cm behind must correct lateral offsets of
  millimetres; PM at 0.5 rad → −4.2 rad/s and PB beyond 1.2 rad → −7 rad/s let it swing through
  a 90° corner of the rectangle while the target is still within 0.2 m (with 4 rad/s at most the
  robot overshoots each corner into a loop and the distance error peaks at ≈0.9 m).

skfuzzy 0.5 notes (observed, relied upon by the tests)
-------------------------------------------------------
* Scalar ``compute()`` with no rule firing silently omits the output: ``sim.output`` has no key
  for the consequent (``lenient=True`` default) — hence our explicit midpoint convention.
* Array ``compute()`` with any element where no rule fires raises
  ``skfuzzy.defuzzify.exceptions.EmptyMembershipError`` — an ``AssertionError`` subclass, not the
  ``skfuzzy.control`` exception of the same name that ``lenient`` would swallow.
* Array ``compute()`` raises ``TypeError`` if a consequent term is used by no rule (its cut is
  None); ``to_skfuzzy`` leaves such sets out.
* Array inputs are not faster per element: every element is defuzzified by a pure-Python loop
  over the (~2000-point) universe, ≈2 ms per element.
* Inputs are fuzzified by linear interpolation of the *sampled* input sets, so a set whose peak
  falls between universe samples is truncated (membership < 1 at its peak). On the steep part of
  the distance curve this alone moves skfuzzy's output by up to 5.8e-3 × span (angle: 1.3e-4 ×
  span) with a plain ``np.linspace(lo, hi, 2001)`` universe, beyond the 1e-3 × span agreement we
  want; :meth:`FuzzyController.to_skfuzzy` therefore adds every set breakpoint to the universes
  (``include_breakpoints=True``, the default).
* With numpy 2 every ``compute()`` emits a ``DeprecationWarning`` (``np.maximum`` called with a
  positional ``out``); it will break when numpy removes that form.
"""

from __future__ import annotations

import math
import os
import re
from bisect import bisect_right
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FisError",
    "FuzzyController",
    "MembershipFunction",
    "Rule",
    "load_fis",
    "parse_fis",
    "shipped_fis_path",
]

#: The only inference methods supported (MATLAB names).
SUPPORTED_METHODS: dict[str, str] = {
    "AndMethod": "min",
    "OrMethod": "max",
    "ImpMethod": "min",
    "AggMethod": "max",
    "DefuzzMethod": "centroid",
}
MF_KINDS = ("trimf", "trapmf")
_NPARAMS = {"trimf": 3, "trapmf": 4}
_ORDER_TEXT = {"trimf": "a <= b <= c", "trapmf": "a <= b <= c <= d"}

#: Uniform grid size of the fast-path table.
DEFAULT_TABLE_POINTS = 4097
#: Refinement tolerance of the fast-path table, as a fraction of the output span.
_TABLE_RTOL = 1e-6
_TABLE_MAX_ROUNDS = 12
#: Offset (fraction of the input span) of the knots placed on both sides of each breakpoint.
_SIDE_DELTA = 1e-9
_CHUNK = 512


class FisError(ValueError):
    """A .fis file (or a controller definition) is malformed; the message is one line naming
    the file, the section/field and what is wrong."""


# ---------------------------------------------------------------------------------------------
# formatting helpers
# ---------------------------------------------------------------------------------------------


def _fmt(v: float) -> str:
    """Shortest text that round-trips the float (``4.0`` → ``4``)."""
    s = repr(float(v))
    if s.endswith(".0"):
        s = s[:-2]
    return "0" if s == "-0" else s


def _fmt_list(values: Iterable[Any]) -> str:
    out = []
    for v in values:
        try:
            out.append(_fmt(float(v)))
        except (TypeError, ValueError):
            out.append(str(v))
    return "[" + " ".join(out) + "]"


# ---------------------------------------------------------------------------------------------
# membership functions and rules
# ---------------------------------------------------------------------------------------------


def _mf_problem(kind: str, params: Sequence[float]) -> str | None:
    """Describe what is wrong with an MF definition, or None if it is valid."""
    if kind not in _NPARAMS:
        return f"MF type {kind!r} is not supported (supported: trimf, trapmf)"
    n = _NPARAMS[kind]
    p = list(params)
    if len(p) != n or any(p[i] > p[i + 1] for i in range(n - 1)):
        return f"{kind} needs {n} parameters {_ORDER_TEXT[kind]}, got {_fmt_list(p)}"
    if not all(math.isfinite(v) for v in p):
        return f"{kind} parameters must be finite, got {_fmt_list(p)}"
    if not p[0] < p[-1]:
        return f"{kind} needs a non-zero support (first < last parameter), got {_fmt_list(p)}"
    return None


@dataclass(frozen=True)
class MembershipFunction:
    """One linguistic term: ``kind`` is ``'trimf'`` (params a <= b <= c) or ``'trapmf'``
    (a <= b <= c <= d), with MATLAB's definitions (a shoulder ``a == b`` has membership 1 at
    ``x == a``). Parameters are in the units of the variable (m, m/s, rad, rad/s)."""

    name: str
    kind: str
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        try:
            params = tuple(float(v) for v in self.params)
        except (TypeError, ValueError):
            raise FisError(
                f"MF {self.name!r}: parameters must be numbers, got {self.params!r}"
            ) from None
        object.__setattr__(self, "params", params)
        if (
            not isinstance(self.name, str)
            or not self.name.strip()
            or any(ch in self.name for ch in "'\":\n")
        ):
            raise FisError(
                f"MF {self.name!r}: name must be a non-empty string without quotes, "
                f"colons or newlines"
            )
        problem = _mf_problem(self.kind, params)
        if problem:
            raise FisError(f"MF {self.name!r}: {problem}")

    @property
    def points(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Polyline (xs, memberships) of the set: (a, b, c) → (0, 1, 0); (a, b, c, d) →
        (0, 1, 1, 0)."""
        if self.kind == "trimf":
            return self.params, (0.0, 1.0, 0.0)
        return self.params, (0.0, 1.0, 1.0, 0.0)

    def __call__(self, x: Any) -> Any:
        """Membership of ``x`` (float → float, array → array of the same shape), MATLAB's
        ``trimf``/``trapmf``."""
        xa = np.asarray(x, dtype=np.float64)
        y = _mf_eval(self.kind, self.params, xa)
        if xa.ndim == 0 and not isinstance(x, np.ndarray):
            return float(y)
        return y


def _mf_eval(kind: str, p: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    if kind == "trimf":
        a, b, c = p
        y = np.zeros(x.shape)
        if b > a:
            m = (a < x) & (x < b)
            y[m] = (x[m] - a) / (b - a)
        if c > b:
            m = (b < x) & (x < c)
            y[m] = (c - x[m]) / (c - b)
        y[x == b] = 1.0
        return y
    a, b, c, d = p
    y1 = np.where(x >= b, 1.0, 0.0)
    if b > a:
        m = (a <= x) & (x < b)
        y1[m] = (x[m] - a) / (b - a)
    y2 = np.where(x <= c, 1.0, 0.0)
    if d > c:
        m = (c < x) & (x <= d)
        y2[m] = (d - x[m]) / (d - c)
    return np.minimum(y1, y2)


@dataclass(frozen=True)
class Rule:
    """``IF input IS input_mfs[input_mf] THEN output IS output_mfs[output_mf]`` with ``weight``
    in [0, 1] scaling the firing strength. Indices are 0-based (the .fis file is 1-based)."""

    input_mf: int
    output_mf: int
    weight: float = 1.0


# ---------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------


def _check_range(rng: Any, where: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise FisError(f"{where}: Range must be two numbers [lo hi], got {rng!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise FisError(f"{where}: Range needs finite lo < hi, got {_fmt_list((lo, hi))}")
    return lo, hi


class FuzzyController:
    """A SISO Mamdani controller (min/max/min/max/centroid), e.g. ``v = FLC_distance(e_d)``
    (eq. 17) or ``ω = FLC_angle(e_φ)`` (eq. 18) with the rule bases of Table 1.

    ``ctrl(x)`` evaluates the fast table (float → float, array → array of the same shape),
    ``ctrl.exact(x)`` the exact continuous centroid. Units are those of the variables (for the
    shipped controllers: e_d in m → v in m/s; e_φ in rad, positive to the robot's right →
    ω in rad/s, counter-clockwise positive). Usually built by :func:`load_fis`.
    """

    def __init__(
        self,
        *,
        name: str,
        input_name: str,
        input_range: Sequence[float],
        input_mfs: Sequence[MembershipFunction],
        output_name: str,
        output_range: Sequence[float],
        output_mfs: Sequence[MembershipFunction],
        rules: Sequence[Rule],
        source: str | None = None,
        table_points: int = DEFAULT_TABLE_POINTS,
    ) -> None:
        where = source or (name if isinstance(name, str) and name else "FuzzyController")
        for label, val in (
            ("name", name),
            ("input_name", input_name),
            ("output_name", output_name),
        ):
            if not isinstance(val, str) or not val.strip() or any(c in val for c in "'\"\n"):
                raise FisError(
                    f"{where}: {label} must be a non-empty string without quotes or "
                    f"newlines, got {val!r}"
                )
        if input_name == output_name:
            raise FisError(f"{where}: input and output have the same name {input_name!r}")
        self.name: str = name
        self.input_name: str = input_name
        self.output_name: str = output_name
        self.input_range: tuple[float, float] = _check_range(input_range, f"{where}: input")
        self.output_range: tuple[float, float] = _check_range(output_range, f"{where}: output")
        self.input_mfs: tuple[MembershipFunction, ...] = self._check_mfs(input_mfs, where, "input")
        self.output_mfs: tuple[MembershipFunction, ...] = self._check_mfs(
            output_mfs, where, "output"
        )
        checked = []
        for k, r in enumerate(rules):
            if not isinstance(r, Rule):
                raise FisError(f"{where}: rule {k + 1} is not a Rule: {r!r}")
            for idx, mfs, side in (
                (r.input_mf, self.input_mfs, "input"),
                (r.output_mf, self.output_mfs, "output"),
            ):
                if not (isinstance(idx, int | np.integer) and 0 <= idx < len(mfs)):
                    raise FisError(
                        f"{where}: rule {k + 1}: {side} MF index {idx!r} outside 0..{len(mfs) - 1}"
                    )
            w = float(r.weight)
            if not 0.0 <= w <= 1.0:
                raise FisError(f"{where}: rule {k + 1}: weight must be in [0, 1], got {_fmt(w)}")
            checked.append(Rule(int(r.input_mf), int(r.output_mf), w))
        self.rules: tuple[Rule, ...] = tuple(checked)
        if int(table_points) < 2:
            raise FisError(f"{where}: table_points must be >= 2, got {table_points!r}")
        self._table_points = int(table_points)
        self._prepare_exact()
        self._build_table()
        self._scalar = self._make_scalar()

    @staticmethod
    def _check_mfs(
        mfs: Sequence[MembershipFunction], where: str, side: str
    ) -> tuple[MembershipFunction, ...]:
        mfs = tuple(mfs)
        if not mfs:
            raise FisError(f"{where}: {side} needs at least one membership function")
        seen: set[str] = set()
        for mf in mfs:
            if not isinstance(mf, MembershipFunction):
                raise FisError(f"{where}: {side} MF {mf!r} is not a MembershipFunction")
            if mf.name in seen:
                raise FisError(f"{where}: {side} MF name {mf.name!r} is used twice")
            seen.add(mf.name)
        return mfs

    # ------------------------------------------------------------------ exact centroid
    def _prepare_exact(self) -> None:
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
            mu_in[:, i] = _mf_eval(mf.kind, mf.params, x)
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

    def _exact_clipped(self, x: np.ndarray) -> np.ndarray:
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

    def _as_input(self, x: Any) -> tuple[np.ndarray, bool]:
        """(float array clipped to the input range, was_scalar); raises ValueError on NaN."""
        scalar = isinstance(x, int | float | np.generic)
        arr = np.asarray(x, dtype=np.float64)
        if np.isnan(arr).any():
            raise ValueError(
                f"{self.name}: input {self.input_name} is NaN; a NaN error signal "
                f"has no defined control output"
            )
        return np.clip(arr, *self.input_range), scalar

    def exact(self, x: Any) -> Any:
        """Exact continuous Mamdani centroid (the reference the fast path is tabulated from).

        ``x`` in input units (float or array of any shape); returns output units (float or an
        array of the same shape). Inputs are clipped to ``input_range``; NaN raises ValueError;
        where no rule fires, the midpoint of ``output_range`` is returned.
        """
        arr, scalar = self._as_input(x)
        res = self._exact_clipped(arr.reshape(-1)).reshape(arr.shape)
        return float(res) if scalar else res

    # ------------------------------------------------------------------ fast table
    def _build_table(self) -> None:
        lo, hi = self.input_range
        span_in = hi - lo
        span_out = self.output_range[1] - self.output_range[0]
        knots = [np.linspace(lo, hi, self._table_points)]
        delta = _SIDE_DELTA * span_in
        for mf in self.input_mfs:
            for b in mf.params:
                if lo < b < hi:
                    knots.append(np.array([b - delta, b, b + delta]))
        xs = np.unique(np.clip(np.concatenate(knots), lo, hi))
        ys = self._exact_clipped(xs)
        tol = _TABLE_RTOL * span_out
        min_width = 4.0 * delta
        for _ in range(_TABLE_MAX_ROUNDS):
            mids = 0.5 * (xs[:-1] + xs[1:])
            ym = self._exact_clipped(mids)
            bad = (np.abs(ym - 0.5 * (ys[:-1] + ys[1:])) > tol) & (np.diff(xs) > min_width)
            if not bad.any():
                break
            xs = np.concatenate([xs, mids[bad]])
            ys = np.concatenate([ys, ym[bad]])
            order = np.argsort(xs, kind="stable")
            xs, ys = xs[order], ys[order]
        self._kx = xs
        self._ky = ys
        self._kx_list = xs.tolist()
        self._ky_list = ys.tolist()
        with np.errstate(divide="ignore", invalid="ignore"):
            self._kslope_list = [*(np.diff(ys) / np.diff(xs)).tolist(), 0.0]
        self._kslope = np.array(self._kslope_list)

    def _make_scalar(self) -> Callable[[float], float]:
        xs = self._kx_list
        ys = self._ky_list
        slopes = self._kslope_list
        x0, xn = xs[0], xs[-1]
        y0, yn = ys[0], ys[-1]
        name, in_name = self.name, self.input_name

        def scalar(x: float) -> float:
            if x != x:
                raise ValueError(
                    f"{name}: input {in_name} is NaN; a NaN error signal has no "
                    f"defined control output"
                )
            if x <= x0:
                return y0
            if x >= xn:
                return yn
            j = bisect_right(xs, x) - 1
            xj = xs[j]
            if x == xj:
                return ys[j]
            return slopes[j] * (x - xj) + ys[j]

        return scalar

    def __call__(self, x: Any) -> Any:
        """Fast evaluation: float in → float out (≈1 µs), array → array of the same shape.

        ``x`` in input units, clipped to ``input_range``; NaN raises ValueError. Agrees with
        :meth:`exact` to ≤ 1e-4 × output span (measured ≤ 1e-6 × span for the shipped files).
        """
        tx = type(x)
        if tx is float or tx is int:
            return self._scalar(x)
        if isinstance(x, float | int | np.generic):
            return self._scalar(float(x))
        arr = np.asarray(x, dtype=np.float64)
        if np.isnan(arr).any():
            raise ValueError(
                f"{self.name}: input {self.input_name} is NaN; a NaN error signal "
                f"has no defined control output"
            )
        return np.asarray(np.interp(arr, self._kx, self._ky)).reshape(arr.shape)

    def lanes(self, x: np.ndarray) -> np.ndarray:
        """The scalar fast path, elementwise over a float array: ``out[i]`` is bit for bit
        ``self(float(x[i]))`` (the same knot search — ``searchsorted`` is ``bisect_right`` —
        and the same ``slope·(x − x_j) + y_j`` formula), which ``np.interp`` (the array path
        of ``__call__``) does not promise. For batched simulations (:mod:`stereotrack.sim.batch`)
        that must reproduce single runs exactly. NaN raises ValueError, like the scalar call.
        """
        x = np.asarray(x, dtype=np.float64)
        if np.isnan(x).any():
            raise ValueError(
                f"{self.name}: input {self.input_name} is NaN; a NaN error signal "
                f"has no defined control output"
            )
        return self._lanes_unchecked(x)

    def _lanes_unchecked(self, x: np.ndarray) -> np.ndarray:
        """:meth:`lanes` for a float64 array known to hold no NaN. Inputs are first clamped to
        the knot range: a clamped input lands on the first or last knot, where the
        ``x == x_j`` branch returns that knot's value — the scalar path's end values."""
        kx = self._kx
        xc = np.maximum(x, kx[0])
        np.minimum(xc, kx[-1], out=xc)
        j = np.searchsorted(kx, xc, side="right")
        j -= 1
        xj, yj = kx[j], self._ky[j]
        out = self._kslope[j] * (xc - xj)
        out += yj
        return np.where(xc == xj, yj, out)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_scalar", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._scalar = self._make_scalar()

    # ------------------------------------------------------------------ skfuzzy
    def to_skfuzzy(self, n_points: int = 2001, *, include_breakpoints: bool = True) -> Any:
        """An equivalent ``skfuzzy.control.ControlSystem`` (Mamdani, min/max, centroid).

        Universes are ``np.linspace(lo, hi, n_points)`` — united with every membership-function
        breakpoint inside the range when ``include_breakpoints`` (default), so that skfuzzy's
        sampled sets are exactly the piecewise-linear sets (otherwise set peaks between samples
        are truncated). Terms are named after the MFs; rule weights become ``term % weight``;
        output sets that no rule uses are omitted (skfuzzy 0.5 cannot evaluate arrays with them).
        skfuzzy interpolates linearly between universe samples, so a vertical set edge
        (``a == b`` inside the range) is smeared over one sample step there.
        Use ``skfuzzy.control.ControlSystemSimulation`` (``clip_to_bounds=True``) to evaluate.
        """
        import skfuzzy
        from skfuzzy import control as skctrl

        def universe(rng: tuple[float, float], mfs: Sequence[MembershipFunction]) -> np.ndarray:
            u = np.linspace(rng[0], rng[1], int(n_points))
            if include_breakpoints:
                extra = [p for mf in mfs for p in mf.params if rng[0] < p < rng[1]]
                u = np.union1d(u, extra)
            return u

        def add_terms(var: Any, mfs: Sequence[MembershipFunction]) -> None:
            for mf in mfs:
                fn = skfuzzy.trimf if mf.kind == "trimf" else skfuzzy.trapmf
                var[mf.name] = fn(var.universe, list(mf.params))

        ant = skctrl.Antecedent(universe(self.input_range, self.input_mfs), self.input_name)
        con = skctrl.Consequent(
            universe(self.output_range, self.output_mfs),
            self.output_name,
            defuzzify_method="centroid",
        )
        add_terms(ant, self.input_mfs)
        # skfuzzy 0.5's array compute() fails (TypeError on a None cut) for a consequent term
        # that no rule uses; such a set contributes nothing, so it is left out.
        used = {r.output_mf for r in self.rules}
        add_terms(con, [mf for k, mf in enumerate(self.output_mfs) if k in used])
        rules = []
        for k, r in enumerate(self.rules):
            term = con[self.output_mfs[r.output_mf].name]
            cons = term if r.weight == 1.0 else term % float(r.weight)
            rules.append(
                skctrl.Rule(ant[self.input_mfs[r.input_mf].name], cons, label=f"rule{k + 1}")
            )
        return skctrl.ControlSystem(rules)

    # ------------------------------------------------------------------ text forms
    def fis_text(self) -> str:
        """The controller as MATLAB .fis text (readable by ``readfis``, no comments)."""
        lines = [
            "[System]",
            f"Name='{self.name}'",
            "Type='mamdani'",
            "Version=2.0",
            "NumInputs=1",
            "NumOutputs=1",
            f"NumRules={len(self.rules)}",
            *(f"{k}='{v}'" for k, v in SUPPORTED_METHODS.items()),
        ]
        for section, vname, rng, mfs in (
            ("Input1", self.input_name, self.input_range, self.input_mfs),
            ("Output1", self.output_name, self.output_range, self.output_mfs),
        ):
            lines += [
                "",
                f"[{section}]",
                f"Name='{vname}'",
                f"Range={_fmt_list(rng)}",
                f"NumMFs={len(mfs)}",
            ]
            lines += [
                f"MF{k + 1}='{mf.name}':'{mf.kind}',{_fmt_list(mf.params)}"
                for k, mf in enumerate(mfs)
            ]
        lines += ["", "[Rules]"]
        lines += [f"{r.input_mf + 1}, {r.output_mf + 1} ({_fmt(r.weight)}) : 1" for r in self.rules]
        return "\n".join(lines) + "\n"

    def save_fis(self, path: str | os.PathLike[str]) -> Path:
        """Write the controller as a MATLAB .fis file; returns the path written."""
        p = Path(path)
        p.write_text(self.fis_text(), encoding="utf-8", newline="\n")
        return p

    def describe(self) -> str:
        """Human-readable summary: name, methods, variables with ranges and sets, and the rules
        as ``IF e_d IS NB THEN v IS NB`` (Table 1)."""
        methods = ", ".join(f"{k}={v}" for k, v in SUPPORTED_METHODS.items())
        lines = [f"Fuzzy system '{self.name}': Mamdani, single input / single output", methods]
        for label, vname, rng, mfs in (
            ("Input", self.input_name, self.input_range, self.input_mfs),
            ("Output", self.output_name, self.output_range, self.output_mfs),
        ):
            lines.append(f"{label} {vname}: range {_fmt_list(rng)}, {len(mfs)} sets")
            width = max(len(mf.name) for mf in mfs)
            lines += [f"  {mf.name:<{width}}  {mf.kind:<6} {_fmt_list(mf.params)}" for mf in mfs]
        lines.append(f"Rules ({len(self.rules)}):")
        for k, r in enumerate(self.rules):
            text = (
                f"IF {self.input_name} IS {self.input_mfs[r.input_mf].name} THEN "
                f"{self.output_name} IS {self.output_mfs[r.output_mf].name}"
            )
            if r.weight != 1.0:
                text += f" (weight {_fmt(r.weight)})"
            lines.append(f"  {k + 1}. {text}")
        return "\n".join(lines)

    def _definition(self) -> tuple[Any, ...]:
        return (
            self.name,
            self.input_name,
            self.input_range,
            self.input_mfs,
            self.output_name,
            self.output_range,
            self.output_mfs,
            self.rules,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FuzzyController):
            return NotImplemented
        return self._definition() == other._definition()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"FuzzyController(name={self.name!r}, {self.input_name}"
            f"{_fmt_list(self.input_range)} -> {self.output_name}"
            f"{_fmt_list(self.output_range)}, {len(self.input_mfs)}/{len(self.output_mfs)} "
            f"sets, {len(self.rules)} rules)"
        )


# ---------------------------------------------------------------------------------------------
# .fis parsing
# ---------------------------------------------------------------------------------------------

_SECTION_RE = re.compile(r"^\[\s*([^\]]*?)\s*\]$")
_KEY_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)\s*=\s*(.*)$")
_MF_RE = re.compile(
    r"""^(?P<q1>['"]?)(?P<name>[^'":]*)(?P=q1)\s*:\s*(?P<q2>['"]?)(?P<kind>[^'",]*)(?P=q2)"""
    r"""\s*,\s*(?P<params>\[.*\])$"""
)
_RULE_RE = re.compile(
    r"^(?P<ins>[^,(]*?)\s*,\s*(?P<outs>[^(]*?)\s*\(\s*(?P<w>[^)]*?)\s*\)"
    r"\s*:\s*(?P<conn>\S+)$"
)
_VAR_KEYS = ("Name", "Range", "NumMFs")
_SYSTEM_REQUIRED = ("Name", "Type", "NumInputs", "NumOutputs", "NumRules", *SUPPORTED_METHODS)
_SYSTEM_OPTIONAL = ("Version",)


class _Section:
    def __init__(self, name: str, lineno: int) -> None:
        self.name = name
        self.lineno = lineno
        self.keys: dict[str, tuple[int, str]] = {}
        self.lines: list[tuple[int, str]] = []


def _unquote(v: str) -> str:
    v = v.strip()
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
        return v[1:-1]
    return v


class _Parser:
    def __init__(self, text: str, source: str) -> None:
        self.src = source
        self.text = text

    def fail(self, section: str | None, field: str | None, msg: str) -> FisError:
        parts = [f"{self.src}:"]
        if section:
            parts.append(f"[{section}]")
        if field:
            parts.append(f"{field}:")
        return FisError(" ".join(parts) + " " + msg)

    # -- low level
    def split(self) -> dict[str, _Section]:
        sections: dict[str, _Section] = {}
        current: _Section | None = None
        for lineno, raw in enumerate(self.text.splitlines(), start=1):
            line = raw.strip()
            if not line:
                continue
            m = _SECTION_RE.match(line)
            if m:
                name = m.group(1)
                if name in sections:
                    raise self.fail(name, None, f"section appears twice (line {lineno})")
                current = sections[name] = _Section(name, lineno)
                continue
            if current is None:
                raise self.fail(
                    None,
                    f"line {lineno}",
                    f"expected a section header such as [System], got {line[:60]!r}",
                )
            if current.name == "Rules":
                current.lines.append((lineno, line))
                continue
            m = _KEY_RE.match(line)
            if not m:
                raise self.fail(
                    current.name, f"line {lineno}", f"expected Key=Value, got {line[:60]!r}"
                )
            key, value = m.group(1), m.group(2).strip()
            if key in current.keys:
                raise self.fail(
                    current.name, key, f"given twice (lines {current.keys[key][0]} and {lineno})"
                )
            current.keys[key] = (lineno, value)
        return sections

    def get(self, sec: _Section, key: str) -> str:
        if key not in sec.keys:
            raise self.fail(sec.name, key, "missing key")
        return sec.keys[key][1]

    def as_int(self, sec: _Section, key: str) -> int:
        v = self.get(sec, key)
        try:
            f = float(_unquote(v))
        except ValueError:
            f = math.nan
        if not (math.isfinite(f) and f == int(f) and f >= 0):
            raise self.fail(sec.name, key, f"expected a non-negative integer, got {v!r}")
        return int(f)

    def vector(self, sec: str, field: str, v: str) -> list[float]:
        v = v.strip()
        if not (v.startswith("[") and v.endswith("]")):
            raise self.fail(sec, field, f"expected a bracketed list like [0 1], got {v!r}")
        inner = v[1:-1].strip()
        items = [t for t in re.split(r"[\s,;]+", inner) if t]
        out = []
        for t in items:
            try:
                f = float(t)
            except ValueError:
                raise self.fail(sec, field, f"{t!r} in {v} is not a number") from None
            if not math.isfinite(f):
                raise self.fail(sec, field, f"{t!r} in {v} is not finite")
            out.append(f)
        return out

    # -- structure
    def parse(self) -> FuzzyController:
        sections = self.split()
        if "System" not in sections:
            raise self.fail(None, None, "missing section [System]")
        system = sections["System"]
        for key in system.keys:
            if key not in _SYSTEM_REQUIRED and key not in _SYSTEM_OPTIONAL:
                expected = ", ".join(_SYSTEM_REQUIRED)
                raise self.fail(
                    "System", key, f"unknown key (expected {expected}, optionally Version)"
                )
        name = _unquote(self.get(system, "Name"))
        if not name.strip() or any(ch in name for ch in "'\""):
            raise self.fail(
                "System",
                "Name",
                f"expected a non-empty quoted name, got {system.keys['Name'][1]!r}",
            )
        ftype = _unquote(self.get(system, "Type")).lower()
        if ftype != "mamdani":
            raise self.fail(
                "System",
                "Type",
                f"only 'mamdani' systems are supported, got {_unquote(system.keys['Type'][1])!r}",
            )
        if "Version" in system.keys:
            try:
                float(_unquote(system.keys["Version"][1]))
            except ValueError:
                raise self.fail(
                    "System", "Version", f"expected a number, got {system.keys['Version'][1]!r}"
                ) from None
        n_in = self.as_int(system, "NumInputs")
        n_out = self.as_int(system, "NumOutputs")
        if n_in != 1:
            raise self.fail(
                "System",
                "NumInputs",
                f"FuzzyController is single-input "
                f"single-output (SISO): NumInputs must be 1, got {n_in}",
            )
        if n_out != 1:
            raise self.fail(
                "System",
                "NumOutputs",
                f"FuzzyController is single-input "
                f"single-output (SISO): NumOutputs must be 1, got {n_out}",
            )
        for key, want in SUPPORTED_METHODS.items():
            got = _unquote(self.get(system, key))
            if got.lower() != want:
                supported = "/".join(SUPPORTED_METHODS.values())
                raise self.fail(
                    "System",
                    key,
                    f"{got!r} is not supported; only {want!r} "
                    f"(supported methods And/Or/Imp/Agg/Defuzz = {supported})",
                )
        n_rules = self.as_int(system, "NumRules")
        for sname in sections:
            if sname not in ("System", "Input1", "Output1", "Rules"):
                raise self.fail(
                    sname,
                    None,
                    "unexpected section (a SISO system has [System], [Input1], [Output1], [Rules])",
                )
        for sname in ("Input1", "Output1", "Rules"):
            if sname not in sections:
                raise self.fail(None, None, f"missing section [{sname}]")
        in_name, in_rng, in_mfs = self.variable(sections["Input1"])
        out_name, out_rng, out_mfs = self.variable(sections["Output1"])
        if in_name == out_name:
            raise self.fail("Output1", "Name", f"same name as the input: {in_name!r}")
        rules = self.rules(sections["Rules"], n_rules, len(in_mfs), len(out_mfs))
        return FuzzyController(
            name=name,
            input_name=in_name,
            input_range=in_rng,
            input_mfs=in_mfs,
            output_name=out_name,
            output_range=out_rng,
            output_mfs=out_mfs,
            rules=rules,
            source=self.src,
        )

    def variable(self, sec: _Section) -> tuple[str, tuple[float, float], list[MembershipFunction]]:
        s = sec.name
        for key in sec.keys:
            if key not in _VAR_KEYS and not re.fullmatch(r"MF[1-9][0-9]*", key):
                raise self.fail(s, key, "unknown key (expected Name, Range, NumMFs, MF1..MFn)")
        vname = _unquote(self.get(sec, "Name"))
        if not vname or any(ch in vname for ch in "'\""):
            raise self.fail(
                s, "Name", f"expected a non-empty quoted name, got {sec.keys['Name'][1]!r}"
            )
        rng = self.vector(s, "Range", self.get(sec, "Range"))
        if len(rng) != 2 or not rng[0] < rng[1]:
            raise self.fail(
                s, "Range", f"needs two numbers [lo hi] with lo < hi, got {_fmt_list(rng)}"
            )
        n = self.as_int(sec, "NumMFs")
        if n < 1:
            raise self.fail(s, "NumMFs", "must be at least 1")
        found = sorted(int(k[2:]) for k in sec.keys if k.startswith("MF") and k[2:].isdigit())
        if found != list(range(1, n + 1)):
            missing = [k for k in range(1, n + 1) if k not in found]
            extra = [k for k in found if k > n]
            what = []
            if missing:
                what.append("missing " + ", ".join(f"MF{k}" for k in missing))
            if extra:
                what.append("unexpected " + ", ".join(f"MF{k}" for k in extra))
            raise self.fail(
                s, "NumMFs", f"NumMFs={n} does not match the MF lines ({'; '.join(what)})"
            )
        mfs: list[MembershipFunction] = []
        names: set[str] = set()
        for k in range(1, n + 1):
            field = f"MF{k}"
            raw = sec.keys[field][1]
            m = _MF_RE.match(raw)
            if not m:
                raise self.fail(s, field, f"expected 'name':'type',[params], got {raw!r}")
            mf_name, kind = m.group("name").strip(), m.group("kind").strip()
            params = self.vector(s, field, m.group("params"))
            if not mf_name:
                raise self.fail(s, field, "empty MF name")
            if mf_name in names:
                raise self.fail(s, field, f"MF name {mf_name!r} is used twice")
            names.add(mf_name)
            problem = _mf_problem(kind, params)
            if problem:
                raise self.fail(s, field, problem)
            mfs.append(MembershipFunction(mf_name, kind, tuple(params)))
        return vname, (rng[0], rng[1]), mfs

    def rules(self, sec: _Section, n_rules: int, n_in_mfs: int, n_out_mfs: int) -> list[Rule]:
        if len(sec.lines) != n_rules:
            raise self.fail(
                "System",
                "NumRules",
                f"NumRules={n_rules} but [Rules] has {len(sec.lines)} rule lines",
            )
        rules = []
        for k, (lineno, line) in enumerate(sec.lines, start=1):
            field = f"rule {k} (line {lineno})"
            m = _RULE_RE.match(line)
            if not m:
                raise self.fail(
                    "Rules",
                    field,
                    f"expected 'in, out (weight) : connection' like '1, 1 (1) : 1', got {line!r}",
                )
            idx = []
            for part, n_mfs, side in (
                (m.group("ins"), n_in_mfs, "input"),
                (m.group("outs"), n_out_mfs, "output"),
            ):
                tokens = [t for t in re.split(r"[\s,]+", part.strip()) if t]
                if len(tokens) != 1:
                    raise self.fail(
                        "Rules",
                        field,
                        f"a SISO rule needs exactly 1 {side} index, got {part.strip()!r}",
                    )
                try:
                    f = float(tokens[0])
                except ValueError:
                    f = math.nan
                if not (math.isfinite(f) and f == int(f)):
                    raise self.fail("Rules", field, f"{side} index {tokens[0]!r} is not an integer")
                i = int(f)
                if i == 0:
                    raise self.fail(
                        "Rules",
                        field,
                        f"{side} index 0 (MATLAB's 'not used') "
                        f"is meaningless for a SISO system; use 1..{n_mfs}",
                    )
                if i < 0:
                    raise self.fail(
                        "Rules",
                        field,
                        f"negative {side} index {i} (NOT) is not supported; use 1..{n_mfs}",
                    )
                if i > n_mfs:
                    raise self.fail("Rules", field, f"{side} index {i} out of range 1..{n_mfs}")
                idx.append(i - 1)
            try:
                w = float(m.group("w"))
            except ValueError:
                w = math.nan
            if not 0.0 <= w <= 1.0:
                raise self.fail(
                    "Rules", field, f"weight must be a number in [0, 1], got {m.group('w')!r}"
                )
            if m.group("conn") not in ("1", "2"):
                raise self.fail(
                    "Rules", field, f"connection must be 1 (AND) or 2 (OR), got {m.group('conn')!r}"
                )
            rules.append(Rule(idx[0], idx[1], w))
        return rules


def parse_fis(text: str, source: str = "<fis text>") -> FuzzyController:
    """Parse MATLAB .fis text (see :func:`load_fis`); ``source`` names it in error messages."""
    return _Parser(text, source).parse()


def load_fis(path: str | os.PathLike[str]) -> FuzzyController:
    """Load a MATLAB .fis file (Mamdani, SISO, min/max/min/max/centroid, trimf/trapmf sets).

    Every problem raises :class:`FisError` with a one-line message naming the file, the
    section/field and what is wrong. Whitespace, quotes, commas or spaces in bracket lists,
    and CRLF line ends are accepted.
    """
    p = Path(path)
    src = str(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise FisError(f"{src}: cannot read file: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FisError(f"{src}: not UTF-8 text (byte {e.start})") from None
    return parse_fis(text, src)


def _shipped_dir() -> Path:
    return Path(str(resources.files("stereotrack.data") / "fis"))


def shipped_fis_path(name: str) -> Path:
    """Path of a shipped fuzzy system: ``'distance'`` or ``'distance.fis'`` (also ``'angle'``).

    Unknown names raise :class:`FisError` listing the shipped ones.
    """
    d = _shipped_dir()
    shipped = sorted(p.stem for p in d.glob("*.fis")) if d.is_dir() else []
    stem = name[:-4] if name.endswith(".fis") else name
    if stem not in shipped:
        raise FisError(f"unknown fuzzy system {name!r}; shipped: {', '.join(shipped) or 'none'}")
    return d / f"{stem}.fis"
