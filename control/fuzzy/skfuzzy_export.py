"""An equivalent scikit-fuzzy system: the independent reference the tests compare against.

skfuzzy 0.5 notes (observed, relied upon by the tests)
------------------------------------------------------
* Scalar ``compute()`` with no rule firing silently omits the output: ``sim.output`` has no key
  for the consequent (``lenient=True`` default) — hence the controller's explicit midpoint
  convention.
* Array ``compute()`` with any element where no rule fires raises
  ``skfuzzy.defuzzify.exceptions.EmptyMembershipError`` — an ``AssertionError`` subclass, not the
  ``skfuzzy.control`` exception of the same name that ``lenient`` would swallow.
* Array ``compute()`` raises ``TypeError`` if a consequent term is used by no rule (its cut is
  None); :func:`to_skfuzzy` leaves such sets out.
* Array inputs are not faster per element: every element is defuzzified by a pure-Python loop
  over the universe.
* Inputs are fuzzified by linear interpolation of the *sampled* input sets, so a set whose peak
  falls between universe samples is truncated (membership < 1 at its peak). On the steep part of
  the distance curve a plain ``np.linspace(lo, hi, 2001)`` universe moves skfuzzy's output
  beyond the 1e-3 × span agreement the tests check; :func:`to_skfuzzy` therefore adds every set
  breakpoint to the universes (``include_breakpoints=True``, the default).
* With numpy 2 every ``compute()`` emits a ``DeprecationWarning`` (``np.maximum`` called with a
  positional ``out``); it will break when numpy removes that form.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from stereotrack.control.fuzzy.model import FuzzyDefinition, MembershipFunction


def to_skfuzzy(
    defn: FuzzyDefinition, n_points: int = 2001, *, include_breakpoints: bool = True
) -> Any:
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
    # imported here, not at the top: skfuzzy is slow to import and only the export needs it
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

    ant = skctrl.Antecedent(universe(defn.input_range, defn.input_mfs), defn.input_name)
    con = skctrl.Consequent(
        universe(defn.output_range, defn.output_mfs),
        defn.output_name,
        defuzzify_method="centroid",
    )
    add_terms(ant, defn.input_mfs)
    # skfuzzy 0.5's array compute() fails (TypeError on a None cut) for a consequent term
    # that no rule uses; such a set contributes nothing, so it is left out.
    used = {r.output_mf for r in defn.rules}
    add_terms(con, [mf for k, mf in enumerate(defn.output_mfs) if k in used])
    rules = []
    for k, r in enumerate(defn.rules):
        term = con[defn.output_mfs[r.output_mf].name]
        cons = term if r.weight == 1.0 else term % float(r.weight)
        rules.append(skctrl.Rule(ant[defn.input_mfs[r.input_mf].name], cons, label=f"rule{k + 1}"))
    return skctrl.ControlSystem(rules)
