"""Particle-swarm tuning (``stereotrack tune``): nevergrad's PSO over dotted scenario keys, each
generation's candidates evaluated as one batch, resumable and deterministic for a seed.

Two problems: ``pd`` (the gains of eq. 19–20 on the step response of the paper's Fig. 6, one
lane per candidate of :func:`stereotrack.sim.engine.laws.step_lanes`) and ``follow`` (any
numeric keys of a scenario on its tracking figures, averaged over seeds, the runs through
:func:`stereotrack.sim.batch.run_batch`). The costs are defined here and in the README.

Resume by replay: nevergrad's asks are a function of the seed and of the losses told, so the
recorded candidates (``evaluations.csv``) are asked again, checked, and told their recorded
costs without being evaluated. Unlike a pickled optimiser this needs no file that depends on
nevergrad's internals, and the final files depend only on the records: an interrupted run
finished later writes the same bytes as one that never stopped.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shlex
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from stereotrack.control.pd import SpeedLoopParams
from stereotrack.sim.batch import run_batch
from stereotrack.sim.commands.common import refuse_existing_run
from stereotrack.sim.config.load import apply_overrides, load_scenario, validate
from stereotrack.sim.engine import laws
from stereotrack.sim.engine.pack import pack_robot, pack_speed_loop
from stereotrack.sim.errors import ConfigError, UsageError
from stereotrack.sim.output.files import write_text_atomic

PD_KEYS = ("controller.kpv", "controller.kdv", "controller.kpw", "controller.kdw")
"""The gains ``tune pd`` searches (K_pv, K_dv, K_pω, K_dω)."""
PD_SPAN = 10.0
"""``tune pd`` searches each gain log-uniformly over [paper/10, paper·10]."""
PD_SET_PREFIXES = ("robot.", "rates.")
PD_SET_KEYS = ("controller.torque_limit",)
"""What ``tune pd --set`` may change: the robot, the loop rates, the torque limit."""

W_TORQUE = 3e-3
"""[s/(N·m)²] weight of the torque effort ∫(τ_R² + τ_L²) dt in the step cost."""
W_SAT = 1.0
"""[s] weight of the time spent at the torque limit [s] in the step cost."""

E_D = 0.1
"""[m] the distance error that costs 1 in the follow cost."""
E_PHI = 10.0
"""[deg] the bearing error that costs 1 in the follow cost."""
W_LOST = 2.0
"""Weight of the fraction of the run without a valid estimate."""
W_WRONG = 2.0
"""Weight of the fraction of the run spent following someone else."""
NEVER = 25.0
"""A run that never captured: more than any captured run's error terms can add up to (the
distance term ≤ 2 inside the 0.2 m band, the bearing term ≤ 18, the capture term ≤ 1)."""
FAILED = 100.0
"""The cost of a candidate whose run failed or whose response went non-finite."""

FOLLOW_DEFAULTS = ('world="model"', 'perception="noisy"')
"""``tune follow`` runs in the model world with the analytic stereo error model unless --set
says otherwise (it comes after these)."""
DEFAULT_SPAN = 4.0
"""Default bounds of a positive key: [value/4, value·4]."""


@dataclass(frozen=True)
class Param:
    """One searched key: its bounds, and how a coordinate u ∈ [0, 1] maps onto them
    (log-uniformly when lo > 0, linearly otherwise; rounded for an integer key)."""

    key: str
    lo: float
    hi: float
    integer: bool = False

    @property
    def log(self) -> bool:
        return self.lo > 0

    def value(self, u: float) -> float | int:
        u = min(1.0, max(0.0, float(u)))
        if u in (0.0, 1.0):  # the bounds exactly (lo·(hi/lo)¹ need not be hi)
            x = self.hi if u == 1.0 else self.lo
        elif self.log:
            x = self.lo * (self.hi / self.lo) ** u
        else:
            x = self.lo + u * (self.hi - self.lo)
        x = min(self.hi, max(self.lo, x))
        return round(x) if self.integer else float(x)

    def as_json(self) -> dict[str, Any]:
        return {"key": self.key, "lo": self.lo, "hi": self.hi, "integer": self.integer}


def text(x: float | int | None) -> str:
    """A value as written in the CSVs and as a --set value (repr: it round-trips)."""
    if x is None:
        return ""
    return str(x) if isinstance(x, int) else repr(float(x))


@dataclass
class Problem:
    """What the optimiser searches: the keys, a generation's evaluation (candidates as
    key → value mappings → costs), the baseline (the values a user has now) and the settings
    that a resumed run must share."""

    command: str
    params: tuple[Param, ...]
    evaluate: Callable[[list[dict[str, float | int]]], list[float]]
    baseline: dict[str, float | int | None]
    baseline_name: str
    baseline_cost: Callable[[], float]
    settings: dict[str, Any]
    run_hint: str


# ---------------------------------------------------------------- the step cost (tune pd)
def itae(t: np.ndarray, e: np.ndarray) -> float:
    """∫ t·|e(t)| dt by the trapezoidal rule over the samples."""
    y = t * np.abs(e)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def step_cost_terms(
    rows: np.ndarray, v_ref: float, w_ref: float, rate: float, limit: float | None
) -> dict[str, float]:
    """The step cost of one response (rows of (v, ω, τ_R, τ_L) at the control rate, the first
    at t = 0): ITAE of each normalised error (v_ref − v)/v_ref, (ω_ref − ω)/ω_ref (a zero step
    left out), the torque effort ∫(τ_R² + τ_L²) dt (the torques are held over each period),
    the time at the limit, and their weighted sum ``J``; ``J`` = :data:`FAILED` if any number
    is not finite."""
    t = np.arange(len(rows)) / rate
    terms = {"itae_v": 0.0, "itae_w": 0.0}
    if v_ref != 0:
        terms["itae_v"] = itae(t, (v_ref - rows[:, laws.STEP_V]) / v_ref)
    if w_ref != 0:
        terms["itae_w"] = itae(t, (w_ref - rows[:, laws.STEP_W]) / w_ref)
    tau = rows[:, [laws.STEP_TAU_R, laws.STEP_TAU_L]]
    terms["effort"] = float(np.sum(tau * tau)) / rate
    at_limit = 0
    if limit is not None:
        at_limit = int(np.count_nonzero(np.max(np.abs(tau), axis=1) >= limit * (1 - 1e-9)))
    terms["saturated"] = at_limit / rate
    j = terms["itae_v"] + terms["itae_w"] + W_TORQUE * terms["effort"] + W_SAT * terms["saturated"]
    terms["J"] = j if math.isfinite(j) and np.all(np.isfinite(rows)) else FAILED
    return terms


def step_batch(cfg, gains: Sequence[SpeedLoopParams], v_ref, w_ref, duration) -> np.ndarray:
    """The step responses of ``gains`` (one lane each) for the robot, rates of ``cfg``: an
    array (lanes, steps, 4) of :func:`~stereotrack.sim.engine.laws.step_lanes`."""
    rates = cfg.rates
    n = round(duration * rates.control) + 1
    p = np.zeros((len(gains), laws.N_P))
    for i, g in enumerate(gains):
        pack_robot(p[i], cfg.robot, rates.physics, rates.control)
        pack_speed_loop(p[i], cfg.robot, g, 1.0 / rates.control)
    s = laws.new_state(len(gains))
    out = np.empty((len(gains), n, 4))
    laws.step_lanes(p, s, float(v_ref), float(w_ref), n, rates.substeps, out)
    return out


def pd_problem(overrides: list[str], v_ref: float, w_ref: float, duration: float) -> Problem:
    """``tune pd``: the four gains on the step cost, for the robot, rates and torque limit
    that ``overrides`` (``--set`` items) give the scenario defaults."""
    if v_ref == 0 and w_ref == 0:
        raise UsageError("tune pd: --v-ref and --omega-ref are both 0; nothing to step")
    for item in overrides:
        key = item.partition("=")[0].strip()
        if not (key.startswith(PD_SET_PREFIXES) or key in PD_SET_KEYS):
            raise UsageError(
                f"tune pd: --set {item!r}: only robot.*, rates.* and controller.torque_limit "
                "shape the step response"
            )
    cfg = validate(apply_overrides({}, overrides), "tune pd", overrides)
    limit = cfg.controller.torque_limit
    paper = SpeedLoopParams()
    values = [getattr(paper, k.split(".")[1]) for k in PD_KEYS]
    params = tuple(Param(k, v / PD_SPAN, v * PD_SPAN) for k, v in zip(PD_KEYS, values, strict=True))

    def evaluate(cands: list[dict[str, float | int]]) -> list[float]:
        gains = [
            SpeedLoopParams(**{k.split(".")[1]: float(c[k]) for k in PD_KEYS}, torque_limit=limit)
            for c in cands
        ]
        out = step_batch(cfg, gains, v_ref, w_ref, duration)
        rate = cfg.rates.control
        return [step_cost_terms(r, v_ref, w_ref, rate, limit)["J"] for r in out]

    settings = {
        "overrides": list(overrides),
        "v_ref": v_ref,
        "omega_ref": w_ref,
        "duration": duration,
    }
    baseline = {k: getattr(paper, k.split(".")[1]) for k in PD_KEYS}
    return Problem(
        "pd", params, evaluate, baseline, "the paper's gains",
        lambda: evaluate([dict(baseline)])[0], settings, "stereotrack run SCENARIO",
    )  # fmt: skip


# ---------------------------------------------------------------- the tracking cost (tune follow)
def follow_cost(summary) -> float:
    """The tracking cost of one run's :class:`~stereotrack.sim.results.RunSummary`: after
    capture, rms e_d/E_D + rms e_φ/E_PHI + capture time/T; never captured, NEVER; plus
    W_LOST·(time without a valid estimate)/T and W_WRONG·(wrong-follow time)/T (T the run's
    duration)."""
    duration = summary.duration
    if not duration > 0:
        return FAILED
    valid = summary.valid_fraction if summary.valid_fraction is not None else 0.0
    wrong = summary.identity.wrong_follow_time if summary.identity is not None else 0.0
    if summary.capture_time is None:
        c = NEVER
    else:
        c = (
            (summary.rms_distance_error or 0.0) / E_D
            + (summary.rms_bearing_error_deg or 0.0) / E_PHI
            + summary.capture_time / duration
        )
    c += W_LOST * (1.0 - valid) + W_WRONG * wrong / duration
    return c if math.isfinite(c) else FAILED


_MISSING = object()


def _lookup(tree: dict[str, Any], key: str) -> Any:
    node: Any = tree
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _bounds(spec: str, key: str, text_: str) -> tuple[float, float]:
    lo_s, sep, hi_s = text_.partition(":")
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        lo = hi = math.nan
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)):
        raise UsageError(f"--params {spec!r}: bounds must be LO:HI, two finite numbers")
    if lo >= hi:
        raise UsageError(f"--params {spec!r}: {key}: the lower bound must be below the upper")
    return lo, hi


def _load_for(spec: str, scenario: str, overrides: list[str], item: str) -> None:
    """Load the scenario with ``item`` set: the config loader's one-line error, said of
    ``--params`` (the user gave the key there, not in --set)."""
    try:
        load_scenario(scenario, [*overrides, item])
    except ConfigError as exc:
        said = str(exc)
        prefix = f"--set {item!r}: "
        raise ConfigError(f"--params {spec!r}: {said.removeprefix(prefix)}") from None


def parse_params(scenario: str, specs: Sequence[str], overrides: list[str]) -> tuple[Param, ...]:
    """``KEY`` or ``KEY=LO:HI`` items → the searched keys, each checked against the scenario:
    an unknown key is the config loader's error; a key whose value is not a number, is 0 or
    negative needs bounds; the bounds' corners must load."""
    cfg = load_scenario(scenario, overrides)
    tree = cfg.model_dump(mode="python")
    params: list[Param] = []
    for spec in specs:
        key, sep, rest = spec.partition("=")
        key = key.strip()
        if not key:
            raise UsageError(f"--params {spec!r}: expected KEY or KEY=LO:HI")
        if key in [p.key for p in params]:
            raise UsageError(f"--params: {key} is given twice")
        value = _lookup(tree, key)
        if value is _MISSING:
            _load_for(spec, scenario, overrides, f"{key}=1.0")  # the loader names the key
            raise UsageError(f"--params {key}: not a key of {scenario}")
        if isinstance(value, dict):
            raise UsageError(f"--params {key}: is a section, not a number")
        numeric = isinstance(value, int | float) and not isinstance(value, bool)
        if sep:
            lo, hi = _bounds(spec, key, rest)
        elif not numeric:
            raise UsageError(
                f"--params {key}: its value {value!r} is not a number; give bounds: {key}=LO:HI"
            )
        elif not value > 0:
            raise UsageError(
                f"--params {key}: its value is {value!r}, so there are no default bounds "
                f"[value/{DEFAULT_SPAN:g}, value*{DEFAULT_SPAN:g}]; give them: {key}=LO:HI"
            )
        else:
            lo, hi = value / DEFAULT_SPAN, value * DEFAULT_SPAN
        integer = isinstance(value, int) and not isinstance(value, bool)
        if integer:
            lo, hi = math.ceil(lo), math.floor(hi)
            if lo >= hi:
                raise UsageError(f"--params {spec!r}: {key} is a whole number: no two in bounds")
        p = Param(key, float(lo), float(hi), integer)
        for corner in (p.value(0.0), p.value(1.0)):  # the loader's one-line error if it fails
            _load_for(spec, scenario, overrides, f"{key}={text(corner)}")
        params.append(p)
    if not params:
        raise UsageError("--params: give at least one key")
    return tuple(params)


def follow_problem(
    scenario: str, specs: Sequence[str], overrides: list[str], seeds: int
) -> Problem:
    """``tune follow``: the keys ``specs`` of ``scenario`` on the tracking cost averaged over
    seeds 0 … seeds−1, in the model world with noisy perception unless ``overrides`` say
    otherwise."""
    if seeds < 1:
        raise UsageError(f"--seeds: must be >= 1, got {seeds}")
    over = [*FOLLOW_DEFAULTS, *overrides]
    params = parse_params(scenario, specs, over)
    base = load_scenario(scenario, over)
    tree = base.model_dump(mode="python")
    baseline = {p.key: _lookup(tree, p.key) for p in params}

    def configs(cand: dict[str, float | int] | None) -> list:
        sets = [] if cand is None else [f"{k}={text(v)}" for k, v in cand.items()]
        out = []
        for seed in range(seeds):
            try:
                out.append(load_scenario(scenario, [*over, *sets, f"seed={seed}"]))
            except ValueError as exc:  # a rule across keys that this candidate breaks
                out.append(exc)
        return out

    def costs_of(cfgs: list) -> list[float]:
        """One run_batch call over the configs (a config that did not load: FAILED)."""
        ok = [c for c in cfgs if not isinstance(c, Exception)]
        got = iter(run_batch(ok, return_exceptions=True))
        costs = []
        for c in cfgs:
            r = c if isinstance(c, Exception) else next(got)
            if isinstance(r, Exception):
                costs.append(FAILED)
            elif r.summary.interrupted:  # Ctrl-C stopped the batch: record nothing of it
                raise KeyboardInterrupt("a run was interrupted")
            else:
                costs.append(follow_cost(r.summary))
        return costs

    def evaluate(cands: list[dict[str, float | int]]) -> list[float]:
        costs = costs_of([c for cand in cands for c in configs(cand)])
        return [float(np.mean(costs[i * seeds : (i + 1) * seeds])) for i in range(len(cands))]

    settings = {"scenario": scenario, "overrides": list(overrides), "seeds": seeds}
    return Problem(
        "follow", params, evaluate, baseline, "the scenario's values",
        lambda: float(np.mean(costs_of(configs(None)))), settings,
        " ".join(["stereotrack run", shlex.quote(scenario),
                  *(f"--set {shlex.quote(o)}" for o in overrides)]),  # what was tuned with
    )  # fmt: skip


# ---------------------------------------------------------------- the swarm, its records, its files
@dataclass
class Record:
    generation: int
    particle: int
    cost: float
    values: dict[str, float | int]


@dataclass
class Outcome:
    """What a tuning run ended with (the files hold the same)."""

    records: list[Record]
    generations: int
    ran: int  # generations evaluated by this call (the others replayed)
    baseline_cost: float
    summary: dict[str, Any]


EVAL_FILE, HISTORY_FILE, BEST_FILE = "evaluations.csv", "history.csv", "best.toml"
SUMMARY_FILE, SETTINGS_FILE, PLOT_FILE = "summary.json", "tune.json", "convergence.png"


def _settings(problem: Problem, seed: int, population: int) -> dict[str, Any]:
    return {
        "command": problem.command,
        **problem.settings,
        "params": [p.as_json() for p in problem.params],
        "seed": seed,
        "population": population,
    }


def _read_records(out: Path, params: tuple[Param, ...]) -> list[Record]:
    path = out / EVAL_FILE
    if not path.exists():
        return []
    keys = [p.key for p in params]
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0] != ["generation", "particle", "cost", *keys]:
        raise UsageError(f"--out {out}: {EVAL_FILE} is not this tuning run's; use another folder")
    records = []
    for row in rows[1:]:
        values: dict[str, float | int] = {}
        for p, cell in zip(params, row[3:], strict=True):
            values[p.key] = int(cell) if p.integer else float(cell)
        records.append(Record(int(row[0]), int(row[1]), float(row[2]), values))
    return records


def _csv(header: list[str], rows: list[list[str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _write_records(out: Path, params: tuple[Param, ...], records: list[Record]) -> None:
    keys = [p.key for p in params]
    rows = [
        [str(r.generation), str(r.particle), repr(r.cost), *(text(r.values[k]) for k in keys)]
        for r in records
    ]
    write_text_atomic(out / EVAL_FILE, _csv(["generation", "particle", "cost", *keys], rows))


def history(records: list[Record], generations: int) -> list[tuple[int, float, float, Record]]:
    """Per generation: (generation, best cost so far, the generation's mean cost, the best
    record so far; the first of equal costs)."""
    out, best = [], None
    for g in range(generations):
        gen = [r for r in records if r.generation == g]
        for r in gen:
            if best is None or r.cost < best.cost:
                best = r
        assert best is not None
        out.append((g, best.cost, float(np.mean([r.cost for r in gen])), best))
    return out


def write_outputs(
    out: Path, problem: Problem, records: list[Record], generations: int, base_cost: float,
    settings: dict[str, Any], plot: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """history.csv, best.toml, summary.json and convergence.png from the records (only)."""
    keys = [p.key for p in problem.params]
    hist = history(records, generations)
    rows = [[str(g), repr(b), repr(m), *(text(r.values[k]) for k in keys)] for g, b, m, r in hist]
    header = ["generation", "best_cost", "mean_cost", *keys]
    write_text_atomic(out / HISTORY_FILE, _csv(header, rows))
    best = hist[-1][3]
    head = (
        f"# stereotrack tune {problem.command}: the best of {len(records)} candidates "
        f"(cost {best.cost!r}); the dotted keys `run --set` and sweep grids take\n"
    )
    write_text_atomic(out / BEST_FILE, head + tomli_w.dumps(dict(best.values)))
    below = sum(r.cost < base_cost for r in records)
    summary = {
        "settings": settings,
        "generations": generations,
        "evaluations": len(records),
        "best_cost": best.cost,
        "best": dict(best.values),
        "best_generation": best.generation,
        "baseline": {"what": problem.baseline_name, "values": problem.baseline,
                     "cost": base_cost, "rank": below + 1, "candidates_better": below},
        "cost_weights": _weights(problem.command),
    }  # fmt: skip
    write_text_atomic(
        out / SUMMARY_FILE, json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"
    )
    if plot:
        plot_convergence(hist, base_cost, problem, out / PLOT_FILE)
    return summary


def _weights(command: str) -> dict[str, float]:
    if command == "pd":
        return {"w_torque": W_TORQUE, "w_sat": W_SAT, "failed": FAILED}
    return {"e_d": E_D, "e_phi_deg": E_PHI, "w_lost": W_LOST, "w_wrong": W_WRONG,
            "never": NEVER, "failed": FAILED}  # fmt: skip


def plot_convergence(hist, base_cost: float, problem: Problem, path: Path) -> None:
    """Best-so-far and mean cost per generation, and the baseline's cost."""
    import matplotlib  # slow to import

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import (with matplotlib)

    g = [h[0] for h in hist]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(g, [h[1] for h in hist], "b-", lw=1.5, label="best so far")
    ax.plot(g, [h[2] for h in hist], "c.-", lw=0.8, label="generation mean")
    ax.axhline(base_cost, color="r", ls="--", lw=1.0, label=problem.baseline_name)
    ax.set_yscale("log")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost J [-]" if problem.command == "follow" else "cost J [s²]")
    ax.set_title(f"stereotrack tune {problem.command}: PSO convergence")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


def check_out(out: Path, settings: dict[str, Any]) -> bool:
    """Whether ``out`` holds this tuning run to resume (True), or nothing (False); anything
    else there is refused."""
    path = out / SETTINGS_FILE
    if not path.exists():
        refuse_existing_run(out)
        for name in (EVAL_FILE, HISTORY_FILE):
            if (out / name).exists():
                raise UsageError(f"--out {out}: holds {name} but no {SETTINGS_FILE}; remove it")
        return False
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UsageError(f"--out {out}: {SETTINGS_FILE} is unreadable ({exc})") from None
    for k in sorted(set(old) | set(settings)):
        if old.get(k) != settings.get(k):
            raise UsageError(
                f"--out {out}: holds a tuning run with {k} = {old.get(k)!r}, not "
                f"{settings.get(k)!r}; use the same options to resume, or another folder"
            )
    return True


def optimise(
    problem: Problem, out: Path, *, seed: int, population: int, generations: int,
    progress: Callable | None = None, plot: bool = True,
) -> Outcome:  # fmt: skip
    """Run (or resume) the swarm into ``out``: ``population`` candidates a generation, one
    :attr:`Problem.evaluate` call each, for ``generations`` generations in all. The records are
    written after every generation; the other files at the end."""
    import nevergrad as ng  # slow to import (seconds); only tuning needs it

    if population < 2:
        raise UsageError(f"--population: must be >= 2, got {population}")
    if generations < 1:
        raise UsageError(f"--generations: must be >= 1, got {generations}")
    settings = _settings(problem, seed, population)
    resume = check_out(out, settings)
    records = _read_records(out, problem.params) if resume else []
    done = 1 + max((r.generation for r in records), default=-1)
    if done > generations:
        raise UsageError(
            f"--out {out}: already holds {done} generations, more than --generations "
            f"{generations}; give --generations {done} or more"
        )
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        text_ = json.dumps(settings, indent=2, sort_keys=True) + "\n"
        write_text_atomic(out / SETTINGS_FILE, text_)
    base_cost = problem.baseline_cost()

    # coordinates u ∈ [0, 1]^d, uniform at first, clipped at the bounds (nevergrad's Array
    # built with lower/upper bounces candidates onto the walls, which stalls the swarm)
    d = len(problem.params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # nevergrad's advice on bounds of 1 σ
        param = ng.p.Array(init=np.full(d, 0.5)).set_bounds(0.0, 1.0, method="clipping")
    param.random_state = np.random.RandomState(seed)
    opt = ng.optimizers.ConfPSO(transform="arctan", popsize=population)(
        param, budget=None, num_workers=population
    )
    ran = 0
    gens = range(generations)
    for g in progress(gens) if progress is not None else gens:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # nevergrad's advice on small budgets
            cands = [opt.ask() for _ in range(population)]
        values = [
            {p.key: p.value(u) for p, u in zip(problem.params, c.value, strict=True)} for c in cands
        ]
        if g < done:
            old = [r for r in records if r.generation == g]
            if [r.values for r in old] != values:
                raise UsageError(
                    f"--out {out}: generation {g} of {EVAL_FILE} is not what this seed asks "
                    "(another nevergrad version?); use another folder"
                )
            costs = [r.cost for r in old]
        else:
            costs = problem.evaluate(values)
            pairs = enumerate(zip(costs, values, strict=True))
            records += [Record(g, i, float(c), v) for i, (c, v) in pairs]
            _write_records(out, problem.params, records)
            ran += 1
        for c, cost in zip(cands, costs, strict=True):
            opt.tell(c, cost)
    summary = write_outputs(out, problem, records, generations, base_cost, settings, plot)
    return Outcome(records, generations, ran, base_cost, summary)
