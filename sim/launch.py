"""The ``stereotrack`` console script: the command line, with a Ctrl-C during its start-up
(the imports of OpenCV, PyBullet, SciPy take a second or more) ending as quietly as one later."""

from __future__ import annotations

import signal
import sys

EXIT_INTERRUPTED = 130


def main() -> int:
    """Import the command line with SIGINT held, then run it."""
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(1))
    try:
        # here, not at the top: this import is what a Ctrl-C must not break
        from stereotrack.sim.cli import main as cli_main
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        print("stereotrack: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return cli_main()
