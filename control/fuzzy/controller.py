"""The SISO Mamdani controller of eq. 17–18, and loading it from a MATLAB ``.fis`` file.

Sign convention of the angle controller: the Table 1 angle rules are kept verbatim
(e_φ NB → ω PB, …, e_φ PB → ω NB). They hold for a bearing measured positive to the robot's
RIGHT (the stereo camera's +X axis) and ω positive counter-clockwise. This package does no sign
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

Three evaluation paths: ``ctrl.exact(x)`` the exact continuous centroid (:mod:`.inference`),
``ctrl(x)`` the fast table built from it at construction (:mod:`.table`), and
``ctrl.to_skfuzzy()`` an equivalent scikit-fuzzy system (:mod:`.skfuzzy_export`), the
independent reference of the tests. The tests check ``|ctrl(x) − ctrl.exact(x)| ≤ 1e-4 ×
output span`` and ``|ctrl(x) − skfuzzy| ≤ 1e-3 × output span`` on the shipped controllers.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stereotrack.control.fuzzy.fis_io import format_fis, parse_definition, read_fis_text
from stereotrack.control.fuzzy.inference import MamdaniCentroid
from stereotrack.control.fuzzy.model import (
    SUPPORTED_METHODS,
    FisError,
    MembershipFunction,
    Rule,
    check_label,
    check_mfs,
    check_range,
    check_rules,
    fmt,
    fmt_list,
)
from stereotrack.control.fuzzy.skfuzzy_export import to_skfuzzy
from stereotrack.control.fuzzy.table import DEFAULT_TABLE_POINTS, LookupTable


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
            check_label(label, val, where)
        if input_name == output_name:
            raise FisError(f"{where}: input and output have the same name {input_name!r}")
        self.name: str = name
        self.input_name: str = input_name
        self.output_name: str = output_name
        self.input_range: tuple[float, float] = check_range(input_range, f"{where}: input")
        self.output_range: tuple[float, float] = check_range(output_range, f"{where}: output")
        self.input_mfs: tuple[MembershipFunction, ...] = check_mfs(input_mfs, where, "input")
        self.output_mfs: tuple[MembershipFunction, ...] = check_mfs(output_mfs, where, "output")
        self.rules: tuple[Rule, ...] = check_rules(rules, self.input_mfs, self.output_mfs, where)
        if int(table_points) < 2:
            raise FisError(f"{where}: table_points must be >= 2, got {table_points!r}")
        self._centroid = MamdaniCentroid(self)
        self._table = LookupTable(
            self._centroid,
            self.input_range,
            (b for mf in self.input_mfs for b in mf.params),
            self.output_range,
            int(table_points),
        )
        self._scalar = self._table.scalar_function(self._nan_message())

    def _nan_message(self) -> str:
        return (
            f"{self.name}: input {self.input_name} is NaN; a NaN error signal "
            f"has no defined control output"
        )

    # ------------------------------------------------------------------ evaluation
    def exact(self, x: Any) -> Any:
        """Exact continuous Mamdani centroid (the reference the fast path is tabulated from).

        ``x`` in input units (float or array of any shape); returns output units (float or an
        array of the same shape). Inputs are clipped to ``input_range``; NaN raises ValueError;
        where no rule fires, the midpoint of ``output_range`` is returned.
        """
        scalar = isinstance(x, int | float | np.generic)
        arr = np.asarray(x, dtype=np.float64)
        if np.isnan(arr).any():
            raise ValueError(self._nan_message())
        arr = np.clip(arr, *self.input_range)
        res = self._centroid(arr.reshape(-1)).reshape(arr.shape)
        return float(res) if scalar else res

    def __call__(self, x: Any) -> Any:
        """Fast evaluation: float in → float out, array → array of the same shape.

        ``x`` in input units, clipped to ``input_range``; NaN raises ValueError. Agrees with
        :meth:`exact` to ≤ 1e-4 × output span (the tests check it on the shipped files).
        """
        tx = type(x)
        if tx is float or tx is int:
            return self._scalar(x)
        if isinstance(x, float | int | np.generic):
            return self._scalar(float(x))
        arr = np.asarray(x, dtype=np.float64)
        if np.isnan(arr).any():
            raise ValueError(self._nan_message())
        return self._table.interp(arr)

    @property
    def table(self) -> LookupTable:
        """The fast path's table: knots ``x``, values ``y`` and interval ``slope`` (what the
        scalar call evaluates; compiled copies of the call take these arrays)."""
        return self._table

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_scalar", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._scalar = self._table.scalar_function(self._nan_message())

    # ------------------------------------------------------------------ other forms
    def to_skfuzzy(self, n_points: int = 2001, *, include_breakpoints: bool = True) -> Any:
        """An equivalent ``skfuzzy.control.ControlSystem``: see
        :func:`.skfuzzy_export.to_skfuzzy`."""
        return to_skfuzzy(self, n_points, include_breakpoints=include_breakpoints)

    def fis_text(self) -> str:
        """The controller as MATLAB .fis text (readable by ``readfis``, no comments)."""
        return format_fis(self)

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
            lines.append(f"{label} {vname}: range {fmt_list(rng)}, {len(mfs)} sets")
            width = max(len(mf.name) for mf in mfs)
            lines += [f"  {mf.name:<{width}}  {mf.kind:<6} {fmt_list(mf.params)}" for mf in mfs]
        lines.append(f"Rules ({len(self.rules)}):")
        for k, r in enumerate(self.rules):
            text = (
                f"IF {self.input_name} IS {self.input_mfs[r.input_mf].name} THEN "
                f"{self.output_name} IS {self.output_mfs[r.output_mf].name}"
            )
            if r.weight != 1.0:
                text += f" (weight {fmt(r.weight)})"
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
            f"{fmt_list(self.input_range)} -> {self.output_name}"
            f"{fmt_list(self.output_range)}, {len(self.input_mfs)}/{len(self.output_mfs)} "
            f"sets, {len(self.rules)} rules)"
        )


def parse_fis(text: str, source: str = "<fis text>") -> FuzzyController:
    """Parse MATLAB .fis text (see :func:`load_fis`); ``source`` names it in error messages."""
    return FuzzyController(**parse_definition(text, source))


def load_fis(path: str | os.PathLike[str]) -> FuzzyController:
    """Load a MATLAB .fis file (Mamdani, SISO, min/max/min/max/centroid, trimf/trapmf sets).

    Every problem raises :class:`FisError` with a one-line message naming the file, the
    section/field and what is wrong. Whitespace, quotes, commas or spaces in bracket lists,
    and CRLF line ends are accepted.
    """
    return parse_fis(read_fis_text(path), str(path))
