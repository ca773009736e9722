"""``stereotrack step``: the PD speed loop's step response (the paper's Fig. 6)."""

from __future__ import annotations

import argparse
import csv

import numpy as np

from stereotrack.control.pd import SpeedLoopParams
from stereotrack.control.robot import RobotParams
from stereotrack.sim.commands.common import refuse_existing_run
from stereotrack.sim.errors import UsageError
from stereotrack.sim.step import (
    STEP_COLUMNS,
    analytic_metrics,
    continuous_response,
    step_metrics,
    step_response,
)


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def main_step(args: argparse.Namespace) -> int:
    """Write step.csv and step.png, print rise, overshoot and settling of v and ω."""
    from stereotrack.sim.output.plots import plot_step  # matplotlib is slow to import

    if args.v_ref == 0 and args.omega_ref == 0:
        raise UsageError("step: --v-ref and --omega-ref are both 0; nothing to step")
    refuse_existing_run(args.out)
    robot, gains = RobotParams(), SpeedLoopParams()
    rows = step_response(args.v_ref, args.omega_ref, args.duration, robot, gains)
    t = rows[:, 0]
    v_c, w_c = continuous_response(t, args.v_ref, args.omega_ref, robot, gains)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "step.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(STEP_COLUMNS)
        w.writerows([repr(float(x)) for x in row] for row in rows)
    plot_step(rows, (v_c, w_c), args.out / "step.png")
    analytic = analytic_metrics(robot, gains)
    print("PD speed loop step response (model world, 120 Hz control, 240 Hz physics)")
    print(f"{'':8s}{'rise 10-90% [s]':>18s}{'overshoot [%]':>16s}{'settling 2% [s]':>18s}")
    after = t > 0.02
    for name, col, ref, cont in (
        ("v", 2, args.v_ref, v_c),
        ("omega", 4, args.omega_ref, w_c),
    ):
        if ref == 0:
            continue
        m = step_metrics(t, rows[:, col], ref)
        a = analytic[name]
        dev = float(np.max(np.abs(rows[after, col] - cont[after]) / np.abs(cont[after])))
        print(f"{name:8s}{_fmt(m.rise_time):>18s}{m.overshoot:16.2f}{_fmt(m.settling_time):>18s}")
        print(f"{'  analytic':8s}{a.rise_time:16.4f}{a.overshoot:16.2f}{a.settling_time:18.4f}")
        print(f"  max relative deviation from the continuous loop after 20 ms: {dev:.2e}")
    print(f"wrote {args.out / 'step.csv'} and {args.out / 'step.png'}")
    return 0
