"""``stereotrack bench``: the project's performance figures, each against a baseline measured
in the same run."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from stereotrack.sim.bench import HEADER, format_details, run_bench
from stereotrack.sim.commands.common import check_output_file


def main_bench(args: argparse.Namespace) -> int:
    """``stereotrack bench [--json FILE] [--quick]``; a --json that cannot be written is
    refused before the measurements (minutes), not after them."""
    if args.json:
        check_output_file(args.json, "--json")
    print(HEADER, flush=True)
    t0 = time.perf_counter()
    figures = run_bench(quick=args.quick, log=lambda line: print(line, flush=True))
    print()
    print(format_details(figures))
    print(f"\nbench took {time.perf_counter() - t0:.1f} s ({'quick' if args.quick else 'full'})")
    if args.json:
        doc = {f.name: f.record() for f in figures}
        tmp = Path(str(args.json) + ".tmp")
        tmp.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        tmp.replace(args.json)
        print(f"wrote {args.json}")
    return 0
