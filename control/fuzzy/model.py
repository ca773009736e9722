"""The data of a SISO Mamdani controller: membership functions, rules, and their checks.

Everything a :class:`~.controller.FuzzyController` is defined by, with MATLAB's meaning (the
``.fis`` files are MATLAB's format), and the checks that turn a bad definition into a one-line
:class:`FisError`. :class:`FuzzyDefinition` names the attributes that the evaluators and the
exporters read, so that they need not import the controller.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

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


class FisError(ValueError):
    """A .fis file (or a controller definition) is malformed; the message is one line naming
    the file, the section/field and what is wrong."""


# ---------------------------------------------------------------------------------------------
# formatting helpers
# ---------------------------------------------------------------------------------------------


def fmt(v: float) -> str:
    """Shortest text that round-trips the float (``4.0`` → ``4``)."""
    s = repr(float(v))
    if s.endswith(".0"):
        s = s[:-2]
    return "0" if s == "-0" else s


def fmt_list(values: Iterable[Any]) -> str:
    """``[a b c]`` with :func:`fmt` numbers (anything that is not a number as its ``str``)."""
    out = []
    for v in values:
        try:
            out.append(fmt(float(v)))
        except (TypeError, ValueError):
            out.append(str(v))
    return "[" + " ".join(out) + "]"


# ---------------------------------------------------------------------------------------------
# membership functions and rules
# ---------------------------------------------------------------------------------------------


def mf_problem(kind: str, params: Sequence[float]) -> str | None:
    """Describe what is wrong with an MF definition, or None if it is valid."""
    if kind not in _NPARAMS:
        return f"MF type {kind!r} is not supported (supported: trimf, trapmf)"
    n = _NPARAMS[kind]
    p = list(params)
    if len(p) != n or any(p[i] > p[i + 1] for i in range(n - 1)):
        return f"{kind} needs {n} parameters {_ORDER_TEXT[kind]}, got {fmt_list(p)}"
    if not all(math.isfinite(v) for v in p):
        return f"{kind} parameters must be finite, got {fmt_list(p)}"
    if not p[0] < p[-1]:
        return f"{kind} needs a non-zero support (first < last parameter), got {fmt_list(p)}"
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
        problem = mf_problem(self.kind, params)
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
        y = mf_eval(self.kind, self.params, xa)
        if xa.ndim == 0 and not isinstance(x, np.ndarray):
            return float(y)
        return y


def mf_eval(kind: str, p: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    """Membership of the float array ``x`` in the set ``kind(p)`` (MATLAB's definitions)."""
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


class FuzzyDefinition(Protocol):
    """What defines a SISO controller: the attributes of a :class:`~.controller.FuzzyController`."""

    name: str
    input_name: str
    input_range: tuple[float, float]
    input_mfs: tuple[MembershipFunction, ...]
    output_name: str
    output_range: tuple[float, float]
    output_mfs: tuple[MembershipFunction, ...]
    rules: tuple[Rule, ...]


# ---------------------------------------------------------------------------------------------
# checks of a definition (``where`` names the file or the controller in the message)
# ---------------------------------------------------------------------------------------------


def check_label(label: str, val: Any, where: str) -> None:
    """A system or variable name: a non-empty string without quotes or newlines."""
    if not isinstance(val, str) or not val.strip() or any(c in val for c in "'\"\n"):
        raise FisError(
            f"{where}: {label} must be a non-empty string without quotes or newlines, got {val!r}"
        )


def check_range(rng: Any, where: str) -> tuple[float, float]:
    """A variable's ``[lo hi]``: two finite numbers, lo < hi."""
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError):
        raise FisError(f"{where}: Range must be two numbers [lo hi], got {rng!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise FisError(f"{where}: Range needs finite lo < hi, got {fmt_list((lo, hi))}")
    return lo, hi


def check_mfs(
    mfs: Sequence[MembershipFunction], where: str, side: str
) -> tuple[MembershipFunction, ...]:
    """A variable's sets: at least one, all :class:`MembershipFunction`, names unique."""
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


def check_rules(
    rules: Iterable[Any],
    input_mfs: Sequence[MembershipFunction],
    output_mfs: Sequence[MembershipFunction],
    where: str,
) -> tuple[Rule, ...]:
    """The rules as :class:`Rule` with int indices into the sets and a float weight in [0, 1]."""
    checked = []
    for k, r in enumerate(rules):
        if not isinstance(r, Rule):
            raise FisError(f"{where}: rule {k + 1} is not a Rule: {r!r}")
        for idx, mfs, side in (
            (r.input_mf, input_mfs, "input"),
            (r.output_mf, output_mfs, "output"),
        ):
            if not (isinstance(idx, int | np.integer) and 0 <= idx < len(mfs)):
                raise FisError(
                    f"{where}: rule {k + 1}: {side} MF index {idx!r} outside 0..{len(mfs) - 1}"
                )
        w = float(r.weight)
        if not 0.0 <= w <= 1.0:
            raise FisError(f"{where}: rule {k + 1}: weight must be in [0, 1], got {fmt(w)}")
        checked.append(Rule(int(r.input_mf), int(r.output_mf), w))
    return tuple(checked)
