"""What a run records about the people in it: ``people.csv`` (everyone's pose at the perception
rate, world frame) and, from the same ground truth, whether the robot followed the right
person (the summary's ``identity`` block)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TextIO

import numpy as np

from stereotrack.control.errors import to_robot_frame
from stereotrack.perception.people.track import identity_metrics
from stereotrack.sim.results import IdentitySummary

PEOPLE_COLUMNS = ("t", "id", "x", "y", "yaw")
"""people.csv: time [s], person id (0 the target, 1… the distractors), position [m] and facing
[rad, CCW from +x] in the world frame."""


def fully_visible(
    people: list[tuple[float, float]], radii: list[float], hfov: float, range_max: float
) -> bool:
    """Whether person 0 (robot-frame centres ``people``, body radii ``radii``) is wholly in
    the camera's horizontal field of view, within ``range_max``, and hidden by no one nearer
    (their angular extents, seen from the robot, do not overlap)."""
    (x0, y0), r0 = people[0], radii[0]
    d0 = math.hypot(x0, y0)
    if not (x0 > 0 and r0 < d0 <= range_max):
        return False
    b0, w0 = math.atan2(y0, x0), math.asin(min(1.0, r0 / d0))
    if abs(b0) + w0 > 0.5 * hfov:
        return False
    for (x, y), r in zip(people[1:], radii[1:], strict=True):
        d = math.hypot(x, y)
        if x > 0 and d < d0 and d > r:
            gap = abs(math.remainder(math.atan2(y, x) - b0, 2 * math.pi))
            if gap < w0 + math.asin(min(1.0, r / d)):
                return False
    return True


class PeopleLog:
    """Everyone's pose at each perception update (people.csv when given a folder) and the
    identity records behind :meth:`summary`.

    Args:
        out_dir: the run folder, or None. world: a world with ``people_states()``.
        radii: each person's body radius [m] by id. hfov: the camera's [rad].
        range_max: [m] beyond this the target does not count as visible.
    """

    def __init__(
        self,
        out_dir: Path | None,
        world,
        radii: list[float],
        hfov: float,
        range_max: float,
    ) -> None:
        self.world, self.radii, self.hfov, self.range_max = world, radii, hfov, range_max
        self._f: TextIO | None = None
        if out_dir is not None:
            self._f = open(out_dir / "people.csv", "w", newline="\n", encoding="ascii")
            self._f.write(",".join(PEOPLE_COLUMNS) + "\n")
        self._t: list[float] = []
        self._est: list[tuple[float, float, float]] = []
        self._rel: list[list[tuple[float, float]]] = []
        self._visible: list[bool] = []

    def record(
        self, t: float, pose: tuple[float, float, float], est: tuple[float, float, bool]
    ) -> None:
        """One perception update: the robot at ``pose`` (world), the followed estimate."""
        states = self.world.people_states()
        if self._f is not None:
            self._f.write("".join(f"{t:.12g},{s.id},{s.x:.12g},{s.y:.12g},{s.yaw:.12g}\n"
                                  for s in states))  # fmt: skip
        rel = [to_robot_frame(s.x, s.y, *pose) for s in states]
        self._t.append(t)
        self._est.append((est[0], est[1], 1.0 if est[2] else 0.0))
        self._rel.append(rel)
        self._visible.append(fully_visible(rel, self.radii[: len(rel)], self.hfov, self.range_max))

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()

    def summary(self, people_collisions: int, furniture_collisions: int | None) -> IdentitySummary:
        """The identity block from what was recorded."""
        n = len(self._t)
        k = max((len(r) for r in self._rel), default=1) - 1
        target = np.full((n, 2), np.nan)
        others = np.full((n, max(k, 1), 2), np.nan)
        for i, rel in enumerate(self._rel):
            target[i] = rel[0]
            for j, xy in enumerate(rel[1:]):
                others[i, j] = xy
        m = identity_metrics(
            np.asarray(self._t), np.asarray(self._est).reshape(-1, 3), target, others,
            np.asarray(self._visible, dtype=bool),
        )  # fmt: skip
        return IdentitySummary(
            wrong_follow_time=float(m["wrong_follow_time"]),
            identity_switches=int(m["identity_switches"]),
            reacquire_times=[float(v) for v in m["reacquire_times"]],
            not_reacquired=int(m["not_reacquired"]),
            acquire_time=None if m["acquire_time"] is None else float(m["acquire_time"]),
            followed_time=float(m["followed_time"]),
            visible_time=float(m["visible_time"]),
            people_collisions=people_collisions,
            furniture_collisions=furniture_collisions,
        )
