"""MATLAB ``.fis`` files: the reader, the writer, and the shipped controllers.

The format is MATLAB's (``readfis``/``writefis``), restricted to what a
:class:`~.controller.FuzzyController` is: ``Type='mamdani'``, one input, one output,
min/max/min/max/centroid, ``trimf``/``trapmf`` sets, rules ``in, out (weight) : connection``
with 1-based indices. Every problem raises :class:`~.model.FisError` with one line naming the
file, the section/field and what is wrong.

Membership functions of the shipped controllers (``data/fis/``)
--------------------------------------------------------------
The paper's Fig. 4/5 (the sets) are lost; these were chosen for what the paper's two simulation
cases demand (d_d = 0: the robot must drive onto a point that walks at 1 m/s, circles and turns
90° corners). The tests check them in closed loop: capture within 15 s and an RMS distance
error ≤ 0.1 m after capture, corners included, at 60–240 Hz control and with noisy perception.

Each input is a Ruspini partition of triangles (neighbouring sets cross at membership 0.5 and
sum to 1) with trapezoidal shoulders at the range ends, so at most two rules fire and the control
curve blends neighbouring output sets monotonically; large errors saturate on the end sets.

* distance (e_d [m] in [−1.5, 4] → v [m/s] in [−1, 2.5]): narrow sets at zero (ZE at 0, VPS at
  0.05 m) make the gain steep where it matters — e_d = 0.05 m already asks for 1.1 m/s, so the
  robot trails a 1 m/s target by a few centimetres only — and flatten beyond (PS 0.2 m →
  1.4 m/s, PM 0.5 m → 1.7 m/s, PB 1.2 m → 2.0 m/s, VPB ≥ 2.5 m → 2.27 m/s = v_max, well above
  the target's 1 m/s, so the robot catches up from metres away). The output is asymmetric:
  backing away from a person who comes too close (negative e_d, for d_d > 0) is capped at
  0.8 m/s.
* angle (e_φ [rad] in [−π, π], positive right → ω [rad/s] in [−8, 8], CCW positive): odd
  symmetric, Table 1 verbatim. The gain near zero is ≈15 (rad/s)/rad (PS at 0.12 rad → −1.87
  rad/s) because a robot trailing a point a few centimetres behind must correct lateral offsets
  of millimetres; PM at 0.5 rad → −4.2 rad/s and PB beyond 1.2 rad → −7 rad/s let it swing
  through a 90° corner of the rectangle while the target is still close (with 4 rad/s at most
  the robot overshoots each corner into a loop).
"""

from __future__ import annotations

import math
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

from stereotrack.control.fuzzy.model import (
    SUPPORTED_METHODS,
    FisError,
    FuzzyDefinition,
    MembershipFunction,
    Rule,
    fmt,
    fmt_list,
    mf_problem,
)

# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------


def format_fis(defn: FuzzyDefinition) -> str:
    """The controller as MATLAB .fis text (readable by ``readfis``, no comments)."""
    lines = [
        "[System]",
        f"Name='{defn.name}'",
        "Type='mamdani'",
        "Version=2.0",
        "NumInputs=1",
        "NumOutputs=1",
        f"NumRules={len(defn.rules)}",
        *(f"{k}='{v}'" for k, v in SUPPORTED_METHODS.items()),
    ]
    for section, vname, rng, mfs in (
        ("Input1", defn.input_name, defn.input_range, defn.input_mfs),
        ("Output1", defn.output_name, defn.output_range, defn.output_mfs),
    ):
        lines += [
            "",
            f"[{section}]",
            f"Name='{vname}'",
            f"Range={fmt_list(rng)}",
            f"NumMFs={len(mfs)}",
        ]
        lines += [
            f"MF{k + 1}='{mf.name}':'{mf.kind}',{fmt_list(mf.params)}" for k, mf in enumerate(mfs)
        ]
    lines += ["", "[Rules]"]
    lines += [f"{r.input_mf + 1}, {r.output_mf + 1} ({fmt(r.weight)}) : 1" for r in defn.rules]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# parsing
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
            if not line or line.startswith(("%", "#")):  # blank, or a comment line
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
    def parse(self) -> dict[str, Any]:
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
        return {
            "name": name,
            "input_name": in_name,
            "input_range": in_rng,
            "input_mfs": in_mfs,
            "output_name": out_name,
            "output_range": out_rng,
            "output_mfs": out_mfs,
            "rules": rules,
            "source": self.src,
        }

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
                s, "Range", f"needs two numbers [lo hi] with lo < hi, got {fmt_list(rng)}"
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
            problem = mf_problem(kind, params)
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


def parse_definition(text: str, source: str) -> dict[str, Any]:
    """Parse MATLAB .fis text into the keyword arguments of a controller (those of
    :class:`~.controller.FuzzyController`, ``source`` included); ``source`` names the text in
    error messages."""
    return _Parser(text, source).parse()


def read_fis_text(path: str | os.PathLike[str]) -> str:
    """The text of a .fis file (UTF-8, an optional BOM dropped); FisError naming the file when
    it cannot be read or is not UTF-8."""
    p = Path(path)
    src = str(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise FisError(f"{src}: cannot read file: {e.strerror or e}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FisError(f"{src}: not UTF-8 text (byte {e.start})") from None


# ---------------------------------------------------------------------------------------------
# the shipped controllers
# ---------------------------------------------------------------------------------------------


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
        names = ", ".join(shipped) or "none"
        if Path(name).is_dir():
            raise FisError(f"{name}: a folder, not a .fis file")
        if name.endswith(".fis") or len(Path(name).parts) > 1:  # meant as a file
            raise FisError(f"{name}: no such .fis file (nor a shipped system: {names})")
        raise FisError(f"unknown fuzzy system {name!r}; shipped: {names}")
    return d / f"{stem}.fis"
