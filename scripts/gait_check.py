"""How much the humanoid's stance feet slide and how far its pelvis strays from the path, on
straight and curved paths at several speeds (PyBullet's forward kinematics, 240 Hz, 8 s).

Usage: ``.venv/bin/python scripts/gait_check.py``. "Stance" is each flat-foot phase (the
ankle within 5 mm of its lowest height), as in tests/sim/test_humanoid.py.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))
from people_worlds import Walker, stance_intervals

from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

CASES = [
    ("straight 1.0 m/s", PolylinePath([(0, 0), (40, 0)], 1.0, loop=False)),
    ("straight 0.5 m/s", PolylinePath([(0, 0), (40, 0)], 0.5, loop=False)),
    ("straight 1.5 m/s", PolylinePath([(0, 0), (40, 0)], 1.5, loop=False)),
    ("circle r 3 m", CirclePath((0, 3), 3.0, 1 / 3, -math.pi / 2)),
    ("circle r 1.5 m", CirclePath((0, 1.5), 1.5, 1 / 1.5, -math.pi / 2)),
]


def main() -> None:
    for name, path in CASES:
        w = Walker(path)
        try:
            rec = w.walk(8.0)
        finally:
            w.close()
        slide = max(
            np.hypot(*(rec[side][r, :2] - rec[side][r.start, :2]).T).max()
            for side in ("right", "left")
            for r in stance_intervals(rec[side])
            if r.start > 0
        )
        off = np.hypot(*(rec["pelvis"][:, :2] - rec["path"]).T).max()
        print(
            f"{name:18s} stance slide ≤ {100 * slide:.1f} cm, pelvis off path ≤ {100 * off:.1f} cm"
        )


if __name__ == "__main__":
    main()
