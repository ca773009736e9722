"""Tests of stereotrack.control.fuzzy — the SISO Mamdani controllers of eq. 17–18 / Table 1.

The membership-function numbers of the shipped controllers are being retuned, so nothing here
hard-codes them: outputs are checked against independent references (skfuzzy's
ControlSystemSimulation and a brute-force numeric centroid written in this file) and against
properties (finite, in range, monotone, Table 1 rule pairs).
"""

from __future__ import annotations

import math
import pickle
import re

import numpy as np
import pytest
import skfuzzy
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from skfuzzy import control as skc

from stereotrack.control.fuzzy import (
    FisError,
    FuzzyController,
    MembershipFunction,
    Rule,
    load_fis,
    shipped_fis_path,
)

# skfuzzy 0.5 calls np.maximum(a, b, out) positionally, deprecated in numpy 2.
pytestmark = pytest.mark.filterwarnings(
    "ignore:Passing more than 2 positional arguments:DeprecationWarning"
)

SHIPPED = ("distance", "angle")

# Table 1 of the paper (rule bases, by set name).
TABLE1 = {
    "distance": [(s, s) for s in ("NB", "NS", "VNS", "ZE", "VPS", "PS", "PM", "PB", "VPB")],
    "angle": [
        ("NB", "PB"),
        ("NM", "PM"),
        ("NS", "PS"),
        ("ZE", "ZE"),
        ("PS", "NS"),
        ("PM", "NM"),
        ("PB", "NB"),
    ],
}
NAMES = {"distance": ("e_d", "v"), "angle": ("e_phi", "omega")}

# 10^4 random inputs per controller, as the foundation issue asks. skfuzzy 0.5 defuzzifies every
# array element with a pure-Python loop over the ~2000-point universe (about 2 ms per input), so
# this comparison is the slowest unit test (~20 s per controller).
N_SKFUZZY = 10_000

_CACHE: dict[str, FuzzyController] = {}


def shipped(name: str) -> FuzzyController:
    if name not in _CACHE:
        _CACHE[name] = load_fis(shipped_fis_path(name))
    return _CACHE[name]


def span(rng: tuple[float, float]) -> float:
    return rng[1] - rng[0]


def input_breakpoints(ctrl: FuzzyController) -> np.ndarray:
    lo, hi = ctrl.input_range
    pts = {p for mf in ctrl.input_mfs for p in mf.params if lo <= p <= hi}
    return np.array(sorted(pts | {lo, hi}))


def skfuzzy_array(ctrl: FuzzyController, x: np.ndarray) -> np.ndarray:
    sim = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001))
    sim.input[ctrl.input_name] = x
    sim.compute()
    return np.asarray(sim.output[ctrl.output_name])


def brute_force_centroid(ctrl: FuzzyController, xs: np.ndarray, n: int = 200_001) -> np.ndarray:
    """Independent reference: memberships from skfuzzy's trimf/trapmf, mu sampled on a very
    fine output grid, centroid by the trapezoidal rule."""

    def mf(m: MembershipFunction, x: np.ndarray) -> np.ndarray:
        fn = skfuzzy.trimf if m.kind == "trimf" else skfuzzy.trapmf
        return fn(x, np.array(m.params))

    ylo, yhi = ctrl.output_range
    y = np.linspace(ylo, yhi, n)
    out_sets = [mf(m, y) for m in ctrl.output_mfs]
    res = []
    for x in np.clip(xs, *ctrl.input_range):
        mu = np.zeros_like(y)
        for r in ctrl.rules:
            w = r.weight * mf(ctrl.input_mfs[r.input_mf], np.array([x]))[0]
            mu = np.maximum(mu, np.minimum(w, out_sets[r.output_mf]))
        area = np.trapezoid(mu, y)
        res.append(np.trapezoid(y * mu, y) / area if area > 0 else 0.5 * (ylo + yhi))
    return np.array(res)


# ------------------------------------------------------------------------------ small FIS texts

BASE = """[System]
Name='tiny'
Type='mamdani'
Version=2.0
NumInputs=1
NumOutputs=1
NumRules=3
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='x'
Range=[-1 1]
NumMFs=3
MF1='N':'trapmf',[-1 -1 -0.5 0]
MF2='Z':'trimf',[-0.5 0 0.5]
MF3='P':'trapmf',[0 0.5 1 1]

[Output1]
Name='y'
Range=[-2 2]
NumMFs=3
MF1='N':'trimf',[-2 -1.5 -0.5]
MF2='Z':'trimf',[-1 0 1]
MF3='P':'trimf',[0.2 1.5 2]

[Rules]
1, 1 (1) : 1
2, 2 (0.5) : 1
3, 3 (0.25) : 1
"""

# Input sets leave a gap (3, 6) where no rule fires.
GAP = """[System]
Name='gap'
Type='mamdani'
Version=2.0
NumInputs=1
NumOutputs=1
NumRules=2
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='x'
Range=[0 10]
NumMFs=2
MF1='LO':'trimf',[0 0 3]
MF2='HI':'trimf',[6 10 10]

[Output1]
Name='y'
Range=[0 4]
NumMFs=2
MF1='A':'trimf',[0 1 2]
MF2='B':'trimf',[2 3 4]

[Rules]
1, 1 (1) : 1
2, 2 (1) : 1
"""


def write(tmp_path, name: str, text: str):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ------------------------------------------------------------------------------ shipped files


def test_shipped_fis_path():
    for name in SHIPPED:
        p = shipped_fis_path(name)
        assert p.is_file() and p.name == f"{name}.fis"
        assert shipped_fis_path(f"{name}.fis") == p
    with pytest.raises(FisError) as e:
        shipped_fis_path("nope")
    msg = str(e.value)
    assert "nope" in msg and "distance" in msg and "angle" in msg


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_structure_is_table1(name):
    ctrl = shipped(name)
    assert ctrl.name == name
    assert (ctrl.input_name, ctrl.output_name) == NAMES[name]
    pairs = [
        (ctrl.input_mfs[r.input_mf].name, ctrl.output_mfs[r.output_mf].name) for r in ctrl.rules
    ]
    assert pairs == TABLE1[name]
    assert all(r.weight == 1.0 for r in ctrl.rules)
    assert [m.name for m in ctrl.input_mfs] == [p[0] for p in TABLE1[name]]
    assert all(m.kind in ("trimf", "trapmf") for m in ctrl.input_mfs + ctrl.output_mfs)
    # plain MATLAB .fis text: no comment lines, starts with [System]
    text = shipped_fis_path(name).read_text()
    assert text.startswith("[System]")
    assert not any(line.lstrip().startswith(("%", "#", "//")) for line in text.splitlines())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_rules_cover_the_whole_input_range(name):
    """Some rule fires for every input of the shipped controllers (no midpoint fallback)."""
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    x = np.union1d(np.linspace(lo, hi, 20001), input_breakpoints(ctrl))
    total = sum(mf(x) for mf in ctrl.input_mfs)
    assert np.all(total > 0)


def test_shipped_signs():
    """Table 1 semantics: far target → forward, too close → back off; bearing error to the
    right (e_phi > 0) → clockwise turn (omega < 0)."""
    d, a = shipped("distance"), shipped("angle")
    assert d(d.input_range[1]) > 0 > d(d.input_range[0])
    assert a(a.input_range[1]) < 0 < a(a.input_range[0])


# ------------------------------------------------------------------------------ vs skfuzzy


@pytest.mark.parametrize("name", SHIPPED)
def test_fast_matches_skfuzzy_arrays(name):
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    margin = 0.1 * (hi - lo)
    rng = np.random.default_rng(17)
    bp = input_breakpoints(ctrl)
    eps = 1e-4 * (hi - lo)
    x = np.concatenate(
        [
            rng.uniform(lo - margin, hi + margin, N_SKFUZZY),
            bp,
            bp - eps,
            bp + eps,
            [lo - 1e3, hi + 1e3],
        ]
    )
    ref = skfuzzy_array(ctrl, x)
    assert ref.shape == x.shape
    got = ctrl(x)
    err = np.max(np.abs(got - ref))
    assert err <= 1e-3 * span(ctrl.output_range), (name, err, x[np.argmax(np.abs(got - ref))])


@pytest.mark.parametrize("name", SHIPPED)
def test_fast_matches_skfuzzy_scalar_calls(name):
    ctrl = shipped(name)
    sim = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001))
    lo, hi = ctrl.input_range
    for x in (lo - 1.0, lo, 0.3 * lo + 0.7 * hi, 0.0137, -0.0421, hi, hi + 5.0):
        sim.input[ctrl.input_name] = x
        sim.compute()
        got = ctrl(x)
        assert type(got) is float
        assert abs(got - sim.output[ctrl.output_name]) <= 1e-3 * span(ctrl.output_range), x


def test_rule_weights_match_skfuzzy(tmp_path):
    ctrl = load_fis(write(tmp_path, "tiny.fis", BASE))
    assert [r.weight for r in ctrl.rules] == [1.0, 0.5, 0.25]
    x = np.random.default_rng(3).uniform(-1.2, 1.2, 100)
    ref = skfuzzy_array(ctrl, x)
    assert np.max(np.abs(ctrl(x) - ref)) <= 1e-3 * span(ctrl.output_range)
    np.testing.assert_allclose(
        ctrl.exact(x), brute_force_centroid(ctrl, x), rtol=0, atol=1e-6 * span(ctrl.output_range)
    )


def test_output_set_used_by_no_rule(tmp_path):
    """An output set no rule uses changes nothing (to_skfuzzy leaves it out: skfuzzy 0.5's
    array compute() raises TypeError on such a term)."""
    text = BASE.replace("Range=[-2 2]\nNumMFs=3", "Range=[-2 2]\nNumMFs=4").replace(
        "MF3='P':'trimf',[0.2 1.5 2]", "MF3='P':'trimf',[0.2 1.5 2]\nMF4='X':'trimf',[-2 0 2]"
    )
    assert text.count("NumMFs=4") == 1 and "MF4='X'" in text
    extra = load_fis(write(tmp_path, "unused.fis", text))
    base = load_fis(write(tmp_path, "base.fis", BASE))
    x = np.linspace(-1.1, 1.1, 41)
    assert len(extra.output_mfs) == 4
    np.testing.assert_allclose(extra(x), base(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        skfuzzy_array(extra, x), extra(x), rtol=0, atol=1e-3 * span(extra.output_range)
    )


# ------------------------------------------------------------------------------ exact / fast


@pytest.mark.parametrize("name", SHIPPED)
def test_exact_matches_brute_force_centroid(name):
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    rng = np.random.default_rng(5)
    bp = input_breakpoints(ctrl)
    x = np.concatenate([rng.uniform(lo, hi, 40), bp, bp + 1e-3 * (hi - lo), [lo - 1, hi + 1]])
    np.testing.assert_allclose(
        ctrl.exact(x), brute_force_centroid(ctrl, x), rtol=0, atol=1e-6 * span(ctrl.output_range)
    )


@pytest.mark.parametrize("name", SHIPPED)
def test_fast_matches_exact(name):
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    x = np.random.default_rng(11).uniform(lo, hi, 10_000)
    knots = ctrl._table.x  # the table knots: midpoints are where interpolation error peaks
    x = np.concatenate([x, 0.5 * (knots[:-1] + knots[1:]), 0.25 * knots[:-1] + 0.75 * knots[1:]])
    err = np.max(np.abs(ctrl(x) - ctrl.exact(x)))
    assert err <= 1e-4 * span(ctrl.output_range), err


# ------------------------------------------------------------------------------ properties

finite_or_inf = st.floats(allow_nan=False, allow_infinity=True)


@pytest.mark.parametrize("name", SHIPPED)
@given(x=finite_or_inf)
@settings(max_examples=150, deadline=None)
def test_output_finite_and_in_range(name, x):
    ctrl = shipped(name)
    lo, hi = ctrl.output_range
    for y in (ctrl(x), ctrl.exact(x)):
        assert type(y) is float
        assert math.isfinite(y) and lo <= y <= hi


@pytest.mark.parametrize("name", SHIPPED)
def test_nan_raises_and_inf_clips(name):
    ctrl = shipped(name)
    for bad in (math.nan, np.float64("nan"), np.array([0.0, np.nan])):
        with pytest.raises(ValueError, match="NaN"):
            ctrl(bad)
        with pytest.raises(ValueError, match="NaN"):
            ctrl.exact(bad)
    lo, hi = ctrl.input_range
    assert ctrl(math.inf) == ctrl(hi) and ctrl(-math.inf) == ctrl(lo)
    assert ctrl(1e300) == ctrl(hi) and ctrl(-1e300) == ctrl(lo)
    assert ctrl.exact(math.inf) == ctrl.exact(hi)
    np.testing.assert_array_equal(ctrl(np.array([-np.inf, np.inf])), [ctrl(lo), ctrl(hi)])


def _monotone_sign(name: str) -> int:
    return 1 if name == "distance" else -1  # distance increasing, angle decreasing (Table 1)


@pytest.mark.parametrize("name", SHIPPED)
@given(data=st.data())
@settings(max_examples=200, deadline=None)
def test_monotone_pairs(name, data):
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    pad = 0.2 * (hi - lo)
    xs = st.floats(lo - pad, hi + pad, allow_nan=False)
    x1, x2 = sorted((data.draw(xs), data.draw(xs)))
    s = _monotone_sign(name)
    tol = 1e-12 * span(ctrl.output_range)
    assert s * (ctrl(x2) - ctrl(x1)) >= -tol
    assert s * (ctrl.exact(x2) - ctrl.exact(x1)) >= -1e3 * tol


@pytest.mark.parametrize("name", SHIPPED)
def test_monotone_dense_grid(name):
    ctrl = shipped(name)
    lo, hi = ctrl.input_range
    x = np.union1d(np.linspace(lo, hi, 200_001), input_breakpoints(ctrl))
    s = _monotone_sign(name)
    assert np.all(s * np.diff(ctrl(x)) >= -1e-12 * span(ctrl.output_range))
    xe = np.union1d(np.linspace(lo, hi, 5001), input_breakpoints(ctrl))
    assert np.all(s * np.diff(ctrl.exact(xe)) >= -1e-9 * span(ctrl.output_range))
    # and it really moves: from one end of the output range towards the other
    assert s * (ctrl(hi) - ctrl(lo)) > 0.5 * span(ctrl.output_range)


@pytest.mark.parametrize("name", SHIPPED)
@given(
    arr=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=0, max_dims=3, max_side=5),
        elements=st.floats(-10, 10, allow_nan=False),
    )
)
@settings(max_examples=60, deadline=None)
def test_array_call_equals_scalar_calls(name, arr):
    ctrl = shipped(name)
    out = ctrl(arr)
    assert isinstance(out, np.ndarray) and out.shape == arr.shape and out.dtype == np.float64
    expected = np.array([ctrl(float(v)) for v in arr.ravel()]).reshape(arr.shape)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12 * span(ctrl.output_range))
    ex = ctrl.exact(arr)
    assert isinstance(ex, np.ndarray) and ex.shape == arr.shape


def test_scalar_types():
    ctrl = shipped("distance")
    assert type(ctrl(1)) is float
    assert type(ctrl(np.float32(0.25))) is float
    assert type(ctrl(np.float64(0.25))) is float
    assert ctrl(np.float64(0.25)) == ctrl(0.25)
    zero_d = ctrl(np.array(0.25))
    assert isinstance(zero_d, np.ndarray) and zero_d.shape == ()
    assert ctrl([0.25, 0.5]).shape == (2,)


def test_membership_functions_match_skfuzzy():
    rng = np.random.default_rng(2)
    mfs = [
        MembershipFunction("a", "trimf", (-1, 0.2, 1)),
        MembershipFunction("b", "trimf", (-1, -1, 1)),
        MembershipFunction("c", "trimf", (-1, 1, 1)),
        MembershipFunction("d", "trapmf", (-1, -0.2, 0.3, 1)),
        MembershipFunction("e", "trapmf", (-1, -1, 0.3, 1)),
        MembershipFunction("f", "trapmf", (-1, 0.3, 1, 1)),
    ]
    x = np.concatenate([rng.uniform(-1.5, 1.5, 2000), [-1, -0.2, 0.2, 0.3, 1]])
    for m in mfs:
        fn = skfuzzy.trimf if m.kind == "trimf" else skfuzzy.trapmf
        np.testing.assert_allclose(m(x), fn(x, np.array(m.params)), atol=1e-12)
        assert type(m(0.1)) is float
    with pytest.raises(FisError, match="a <= b <= c"):
        MembershipFunction("bad", "trimf", (0.5, 0.1, 0.7))


def test_pickle_round_trip():
    ctrl = shipped("angle")
    clone = pickle.loads(pickle.dumps(ctrl))
    assert clone == ctrl and clone(0.3) == ctrl(0.3)


# ------------------------------------------------------------------------------ no rule fires


def test_no_rule_fires_gives_output_midpoint(tmp_path):
    ctrl = load_fis(write(tmp_path, "gap.fis", GAP))
    mid = 0.5 * sum(ctrl.output_range)
    inside = np.linspace(3.0, 6.0, 301)[1:-1]
    assert all(ctrl(float(x)) == mid for x in inside)
    assert np.all(ctrl(inside) == mid) and np.all(ctrl.exact(inside) == mid)
    # next to the gap the controller is the ordinary centroid again (A and B are symmetric
    # triangles, so a single firing rule gives their peaks), with the jump resolved
    assert ctrl(2.999) == pytest.approx(1.0, abs=1e-9)
    assert ctrl(6.001) == pytest.approx(3.0, abs=1e-9)
    # skfuzzy 0.5: a scalar compute() with no firing rule silently leaves no output ...
    sim = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001))
    sim.input["x"] = 4.5
    sim.compute()
    assert "y" not in sim.output
    # ... where it does fire, it agrees with us
    sim.input["x"] = 2.0
    sim.compute()
    assert sim.output["y"] == pytest.approx(ctrl(2.0), abs=1e-3 * span(ctrl.output_range))
    # ... and an array compute() containing such an input raises
    # skfuzzy.defuzzify.exceptions.EmptyMembershipError (an AssertionError subclass).
    sim = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001))
    sim.input["x"] = np.array([2.0, 4.5])
    with pytest.raises(AssertionError):
        sim.compute()


# ------------------------------------------------------------------------------ text forms


@pytest.mark.parametrize("name", SHIPPED)
def test_save_load_round_trip(name, tmp_path):
    ctrl = shipped(name)
    path = ctrl.save_fis(tmp_path / f"copy_{name}.fis")
    back = load_fis(path)
    assert back == ctrl
    assert back.input_mfs == ctrl.input_mfs and back.output_mfs == ctrl.output_mfs
    assert back.rules == ctrl.rules
    assert back.input_range == ctrl.input_range and back.output_range == ctrl.output_range
    assert (back.name, back.input_name, back.output_name) == (
        ctrl.name,
        ctrl.input_name,
        ctrl.output_name,
    )
    assert back(0.1) == ctrl(0.1)


def test_round_trip_keeps_weights_and_programmatic_construction(tmp_path):
    ctrl = FuzzyController(
        name="prog",
        input_name="u",
        input_range=(0.0, 1.0),
        input_mfs=[
            MembershipFunction("L", "trapmf", (0, 0, 0.2, 0.7)),
            MembershipFunction("H", "trimf", (0.2, 1, 1)),
        ],
        output_name="w",
        output_range=(-1.0, 1.0),
        output_mfs=[
            MembershipFunction("L", "trimf", (-1, -0.5, 0)),
            MembershipFunction("H", "trimf", (0, 1 / 3, 1)),
        ],
        rules=[Rule(0, 0, 0.7), Rule(1, 1, 1.0), Rule(1, 0, 0.1)],
    )
    back = load_fis(ctrl.save_fis(tmp_path / "prog.fis"))
    assert back == ctrl and back.output_mfs[1].params[1] == 1 / 3
    assert [r.weight for r in back.rules] == [0.7, 1.0, 0.1]


@pytest.mark.parametrize("name", SHIPPED)
def test_describe_lists_table1_rules(name):
    ctrl = shipped(name)
    text = ctrl.describe()
    assert name in text and "centroid" in text and "min" in text and "max" in text
    i, o = NAMES[name]
    rules = re.findall(rf"IF {i} IS (\w+) THEN {o} IS (\w+)", text)
    assert rules == TABLE1[name]
    assert len(rules) == {"distance": 9, "angle": 7}[name]
    for mf in ctrl.input_mfs + ctrl.output_mfs:
        assert mf.name in text and mf.kind in text


# ------------------------------------------------------------------------------ parsing


def test_robust_parsing_matches_base(tmp_path):
    base = load_fis(write(tmp_path, "base.fis", BASE))
    messy = BASE.replace("Range=[-1 1]", "Range = [ -1 , 1 ]")
    messy = messy.replace("MF2='Z':'trimf',[-0.5 0 0.5]", 'MF2 = "Z" : "trimf" , [-0.5,0,\t0.5]')
    messy = messy.replace("1, 1 (1) : 1", "  1 ,  1   ( 1 )  :  1  ")
    messy = messy.replace("[Rules]", "\n\n[Rules]")
    assert messy != BASE
    p = tmp_path / "messy.fis"
    p.write_bytes(b"\xef\xbb\xbf" + messy.replace("\n", "\r\n").encode())
    assert load_fis(p) == base


BAD_CASES = [
    # (file name, (old, new) substitution in BASE, substrings the message must contain)
    ("type.fis", ("Type='mamdani'", "Type='sugeno'"), ["[System]", "Type", "mamdani"]),
    ("two_inputs.fis", ("NumInputs=1", "NumInputs=2"), ["NumInputs", "SISO"]),
    ("two_outputs.fis", ("NumOutputs=1", "NumOutputs=2"), ["NumOutputs", "SISO"]),
    ("kind.fis", ("MF2='Z':'trimf'", "MF2='Z':'gaussmf'"), ["[Input1]", "MF2", "gaussmf"]),
    ("unsorted.fis", ("[-0.5 0 0.5]", "[0.5 0 -0.5]"), ["[Input1]", "MF2", "a <= b <= c"]),
    ("nparams.fis", ("[-0.5 0 0.5]", "[-0.5 0]"), ["[Input1]", "MF2", "3"]),
    ("rule_index.fis", ("2, 2 (0.5) : 1", "2, 4 (0.5) : 1"), ["[Rules]", "rule 2", "1..3"]),
    ("rule_zero.fis", ("2, 2 (0.5) : 1", "0, 2 (0.5) : 1"), ["[Rules]", "rule 2", "0"]),
    ("weight.fis", ("2, 2 (0.5) : 1", "2, 2 (1.5) : 1"), ["[Rules]", "rule 2", "weight"]),
    ("conn.fis", ("2, 2 (0.5) : 1", "2, 2 (0.5) : 3"), ["[Rules]", "rule 2", "connection"]),
    (
        "nummfs.fis",
        ("NumMFs=3\nMF1='N':'trapmf'", "NumMFs=4\nMF1='N':'trapmf'"),
        ["[Input1]", "NumMFs", "MF4"],
    ),
    ("numrules.fis", ("NumRules=3", "NumRules=4"), ["NumRules", "4"]),
    ("range.fis", ("Range=[-2 2]", "Range=[2 -2]"), ["[Output1]", "Range", "lo < hi"]),
    (
        "method.fis",
        ("DefuzzMethod='centroid'", "DefuzzMethod='mom'"),
        ["[System]", "DefuzzMethod", "centroid"],
    ),
    ("imp.fis", ("ImpMethod='min'", "ImpMethod='prod'"), ["ImpMethod", "prod", "min"]),
    (
        "missing_output.fis",
        (BASE[BASE.index("[Output1]") : BASE.index("[Rules]")], ""),
        ["[Output1]", "missing"],
    ),
    ("missing_key.fis", ("Name='y'\n", ""), ["[Output1]", "Name", "missing"]),
    ("unknown_key.fis", ("Version=2.0", "Version=2.0\nColour='red'"), ["Colour", "unknown"]),
    ("number.fis", ("[-2 -1.5 -0.5]", "[-2 -1.5 abc]"), ["[Output1]", "MF1", "abc"]),
    ("garbage.fis", ("[Rules]", "this is not a key\n[Rules]"), ["[Output1]", "line", "Key=Value"]),
]


@pytest.mark.parametrize(("fname", "sub", "needles"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_files_give_one_line_fis_error(tmp_path, fname, sub, needles):
    old, new = sub
    assert old in BASE
    path = write(tmp_path, fname, BASE.replace(old, new, 1))
    with pytest.raises(FisError) as e:
        load_fis(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert fname in msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert isinstance(e.value, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(FisError, match=r"absent\.fis"):
        load_fis(tmp_path / "absent.fis")
