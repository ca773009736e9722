"""``stereotrack fis``: print a fuzzy system and plot it."""

from __future__ import annotations

import argparse
from pathlib import Path

from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.sim.commands.common import check_output_file
from stereotrack.sim.errors import UsageError

PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")
"""What --plot writes (matplotlib picks the format by the suffix)."""

FIS_UNITS = {"e_d": "m", "v": "m/s", "e_phi": "rad", "omega": "rad/s"}
"""Units of the shipped systems' variables (eq. 15–18), for the plot's axes."""


def main_fis(args: argparse.Namespace) -> int:
    """Print the sets and rules of a .fis file (or a shipped system); optionally plot them."""
    path = Path(args.file)
    if args.plot:
        check_output_file(args.plot, "--plot")
        if args.plot.suffix.lower() not in PLOT_SUFFIXES:
            raise UsageError(f"--plot {args.plot}: use one of {', '.join(PLOT_SUFFIXES)}")
    ctrl = load_fis(path if path.is_file() else shipped_fis_path(args.file))
    print(ctrl.describe())
    if args.plot:
        from stereotrack.sim.output.plots import plot_fis  # matplotlib is slow to import

        plot_fis(ctrl, args.plot, FIS_UNITS)
        print(f"wrote {args.plot}")
    return 0
