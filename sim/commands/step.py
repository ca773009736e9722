"""``stereotrack step``: the PD speed loop's step response (the paper's Fig. 6), both as the
paper has it (no torque limit) and with the torque limit the runs use."""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np

from stereotrack.sim.commands.common import refuse_existing_run
from stereotrack.sim.config import load_scenario
from stereotrack.sim.errors import UsageError
from stereotrack.sim.step import (
    STEP_COLUMNS,
    StepCase,
    analytic_metrics,
    continuous_response,
    step_metrics,
    step_response,
    view_end,
)


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def _write_csv(path: Path, rows: np.ndarray) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(STEP_COLUMNS)
        w.writerows([repr(float(x)) for x in row] for row in rows)


def main_step(args: argparse.Namespace) -> int:
    """Write step.csv (the paper's unlimited loop) and, when there is a torque limit,
    step_limited.csv, and step.png with both; print rise, overshoot and settling of v and ω.
    Robot, gains, rates and torque limit come from ``--scenario``; ``--torque-limit`` overrides
    the limit."""
    from stereotrack.sim.output.plots import plot_step  # matplotlib is slow to import

    if args.v_ref == 0 and args.omega_ref == 0:
        raise UsageError("step: --v-ref and --omega-ref are both 0; nothing to step")
    cfg = load_scenario(args.scenario)
    refuse_existing_run(args.out)
    robot, rates = cfg.robot, cfg.rates
    limit = args.torque_limit if args.torque_limit is not None else cfg.controller.torque_limit
    gains = dataclasses.replace(cfg.controller, torque_limit=None)
    steps = [
        (ref, name, col)
        for ref, name, col in ((args.v_ref, "v", 2), (args.omega_ref, "omega", 4))
        if ref != 0
    ]

    def case(label: str, torque_limit: float | None) -> StepCase:
        g = dataclasses.replace(gains, torque_limit=torque_limit)
        rows = step_response(
            args.v_ref, args.omega_ref, args.duration, robot, g, rates.control, rates.physics
        )
        metrics = {name: step_metrics(rows[:, 0], rows[:, col], ref) for ref, name, col in steps}
        return StepCase(label, torque_limit, rows, metrics)

    cases = [case("no torque limit (paper)", None)]
    if limit is not None:
        cases.append(case(f"torque limit {limit:g} N·m", limit))
    t = cases[0].rows[:, 0]
    v_c, w_c = continuous_response(t, args.v_ref, args.omega_ref, robot, gains)
    args.out.mkdir(parents=True, exist_ok=True)
    written = [args.out / "step.csv"]
    _write_csv(written[0], cases[0].rows)
    if limit is not None:
        written.append(args.out / "step_limited.csv")
        _write_csv(written[1], cases[1].rows)
    t_end = view_end([m.settling_time for c in cases for m in c.metrics.values()], args.duration)
    title = (
        f"PD speed loop step response, {cfg.name}'s robot (eq. 19–20, K_pv={gains.kpv:g}, "
        f"K_dv={gains.kdv:g}, K_pω={gains.kpw:g}, K_dω={gains.kdw:g})"
    )
    written.append(args.out / "step.png")
    plot_step(cases, (v_c, w_c), written[-1], t_end=t_end, title=title)

    analytic = analytic_metrics(robot, gains)
    print(
        f"PD speed loop step response (model world, {rates.control:g} Hz control, "
        f"{rates.physics:g} Hz physics; robot and gains of {cfg.name})"
    )
    after = t > 0.02
    for c in cases:
        peak = float(np.max(np.abs(c.rows[:, 5:7])))
        print(f"{c.label} (max |tau| {peak:.4g} N·m):")
        print(f"{'':8s}{'rise 10-90% [s]':>18s}{'overshoot [%]':>16s}{'settling 2% [s]':>18s}")
        for _ref, name, col in steps:
            m = c.metrics[name]
            print(
                f"{name:8s}{_fmt(m.rise_time):>18s}{m.overshoot:16.2f}{_fmt(m.settling_time):>18s}"
            )
            if c.torque_limit is None:
                a = analytic[name]
                cont = v_c if name == "v" else w_c
                dev = float(np.max(np.abs(c.rows[after, col] - cont[after]) / np.abs(cont[after])))
                print(
                    f"{'  analytic':8s}{a.rise_time:16.4f}{a.overshoot:16.2f}"
                    f"{a.settling_time:18.4f}"
                )
                print(f"  max relative deviation from the continuous loop after 20 ms: {dev:.2e}")
    if limit is None:
        print(f"{cfg.name} has no torque limit: only the unlimited loop (give --torque-limit)")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
