"""The fast path of a controller: its exact curve tabulated once, then interpolated linearly.

The exact centroid is tabulated on a uniform grid of ``points`` (default 4097) knots over the
input range, united with every input-set breakpoint b inside the range and the two knots
``b ± 1e-9·span`` (so that jumps — e.g. at the edge of a region where no rule fires — are
resolved); then every interval whose midpoint deviates from the chord by more than
``1e-6 × output span`` is bisected (up to 12 rounds). Scalars are evaluated by ``bisect`` on a
Python list plus one linear interpolation, arrays by ``np.interp`` (the same formula, so scalar
and array results agree); compiled copies of the scalar formula take the table's arrays
(``x``, ``y``, ``slope``).
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Callable, Iterable

import numpy as np

#: Uniform grid size of the fast-path table.
DEFAULT_TABLE_POINTS = 4097
#: Refinement tolerance of the fast-path table, as a fraction of the output span.
_TABLE_RTOL = 1e-6
_TABLE_MAX_ROUNDS = 12
#: Offset (fraction of the input span) of the knots placed on both sides of each breakpoint.
_SIDE_DELTA = 1e-9


class LookupTable:
    """Knots ``x``, values ``y`` and interval slopes of ``exact`` over ``input_range``.

    ``exact`` maps a 1-d float array inside the range to the outputs; ``breakpoints`` are the
    input sets' parameters; ``output_range`` scales the refinement tolerance.
    """

    def __init__(
        self,
        exact: Callable[[np.ndarray], np.ndarray],
        input_range: tuple[float, float],
        breakpoints: Iterable[float],
        output_range: tuple[float, float],
        points: int = DEFAULT_TABLE_POINTS,
    ) -> None:
        lo, hi = input_range
        span_in = hi - lo
        span_out = output_range[1] - output_range[0]
        knots = [np.linspace(lo, hi, points)]
        delta = _SIDE_DELTA * span_in
        for b in breakpoints:
            if lo < b < hi:
                knots.append(np.array([b - delta, b, b + delta]))
        xs = np.unique(np.clip(np.concatenate(knots), lo, hi))
        ys = exact(xs)
        tol = _TABLE_RTOL * span_out
        min_width = 4.0 * delta
        for _ in range(_TABLE_MAX_ROUNDS):
            mids = 0.5 * (xs[:-1] + xs[1:])
            ym = exact(mids)
            bad = (np.abs(ym - 0.5 * (ys[:-1] + ys[1:])) > tol) & (np.diff(xs) > min_width)
            if not bad.any():
                break
            xs = np.concatenate([xs, mids[bad]])
            ys = np.concatenate([ys, ym[bad]])
            order = np.argsort(xs, kind="stable")
            xs, ys = xs[order], ys[order]
        self.x = xs
        self.y = ys
        self._x_list = xs.tolist()
        self._y_list = ys.tolist()
        with np.errstate(divide="ignore", invalid="ignore"):
            self._slope_list = [*(np.diff(ys) / np.diff(xs)).tolist(), 0.0]
        self.slope = np.array(self._slope_list)

    def scalar_function(self, nan_message: str) -> Callable[[float], float]:
        """The scalar evaluation (a closure over Python lists, no numpy): float in, float out,
        the end values outside the knots; a NaN input raises ``ValueError(nan_message)``."""
        xs = self._x_list
        ys = self._y_list
        slopes = self._slope_list
        x0, xn = xs[0], xs[-1]
        y0, yn = ys[0], ys[-1]

        def scalar(x: float) -> float:
            if x != x:
                raise ValueError(nan_message)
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

    def interp(self, x: np.ndarray) -> np.ndarray:
        """The array evaluation: ``np.interp`` over the knots, in the shape of ``x``."""
        return np.asarray(np.interp(x, self.x, self.y)).reshape(x.shape)
