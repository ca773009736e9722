"""Single-input single-output Mamdani fuzzy controllers — the paper's high-level loop.

The position controller of Pavlovic et al. (2017), section 3, is two independent SISO Mamdani
systems (eq. 17–18)::

    v = FLC_distance(e_d)      [m] -> [m/s]        (eq. 17, 9 rules, Table 1)
    ω = FLC_angle(e_φ)         [rad] -> [rad/s]    (eq. 18, 7 rules, Table 1)

with ``e_d = sqrt(x_h² + y_h²) − d_d`` (eq. 15) and ``e_φ = atan(y_h / x_h) − φ_d`` (eq. 16),
stored as MATLAB ``.fis`` files (``data/fis/distance.fis``, ``data/fis/angle.fis``) and loaded
with :func:`load_fis`. The modules: :mod:`.model` (sets, rules, checks), :mod:`.inference` (the
exact centroid), :mod:`.table` (the fast tabulated evaluation), :mod:`.controller`
(:class:`FuzzyController`, its semantics and sign convention), :mod:`.fis_io` (the ``.fis``
reader and writer, the shipped controllers), :mod:`.skfuzzy_export` (the scikit-fuzzy reference).
"""

from stereotrack.control.fuzzy.controller import FuzzyController, load_fis, parse_fis
from stereotrack.control.fuzzy.fis_io import shipped_fis_path
from stereotrack.control.fuzzy.model import (
    MF_KINDS,
    SUPPORTED_METHODS,
    FisError,
    MembershipFunction,
    Rule,
)
from stereotrack.control.fuzzy.table import DEFAULT_TABLE_POINTS

__all__ = [
    "DEFAULT_TABLE_POINTS",
    "MF_KINDS",
    "SUPPORTED_METHODS",
    "FisError",
    "FuzzyController",
    "MembershipFunction",
    "Rule",
    "load_fis",
    "parse_fis",
    "shipped_fis_path",
]
