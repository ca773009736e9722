"""What a run records about the people in it: ``people.csv`` (everyone's pose at the perception
rate, world frame), ``tracks.csv`` (the tracker's people, robot frame) and, from the ground
truth, whether the robot followed the right person (the summary's ``identity`` block). The
files are streamed and the identity figures folded frame by frame: nothing grows with the
run's length."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from stereotrack.control.errors import to_robot_frame
from stereotrack.perception.people.track import IdentityMetrics, TrackReport
from stereotrack.sim.results import IdentitySummary

PEOPLE_COLUMNS = ("t", "id", "x", "y", "yaw")
"""people.csv: time [s], person id (0 the target, 1… the distractors), position [m] and facing
[rad, CCW from +x] in the world frame."""

TRACK_COLUMNS = ("t", "track_id", "x", "y", "vx", "vy", "is_target")
"""tracks.csv: time [s], the tracker's track id, its position [m] and velocity [m/s] in the
robot frame (x forward, y left) at that frame, and 1 for the track followed (else 0)."""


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
    running identity figures behind :meth:`summary`
    (:class:`~stereotrack.perception.people.track.IdentityMetrics`).

    Args:
        out_dir: the run folder, or None. world: a world with ``people_states()``.
        tracks: also write ``tracks.csv`` (a run whose perception tracks people).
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
        tracks: bool = False,
    ) -> None:
        self.world, self.radii, self.hfov, self.range_max = world, radii, hfov, range_max
        self._f: TextIO | None = None
        self._tracks: TextIO | None = None
        if out_dir is not None:
            self._f = open(out_dir / "people.csv", "w", newline="\n", encoding="ascii")
            self._f.write(",".join(PEOPLE_COLUMNS) + "\n")
            if tracks:
                self._tracks = open(out_dir / "tracks.csv", "w", newline="\n", encoding="ascii")
                self._tracks.write(",".join(TRACK_COLUMNS) + "\n")
        self.identity = IdentityMetrics()

    def record(
        self, t: float, pose: tuple[float, float, float], est: tuple[float, float, bool]
    ) -> None:
        """One perception update: the robot at ``pose`` (world), the followed estimate."""
        states = self.world.people_states()
        if self._f is not None:
            self._f.write("".join(f"{t:.12g},{s.id},{s.x:.12g},{s.y:.12g},{s.yaw:.12g}\n"
                                  for s in states))  # fmt: skip
        rel = [to_robot_frame(s.x, s.y, *pose) for s in states]
        visible = fully_visible(rel, self.radii[: len(rel)], self.hfov, self.range_max)
        self.identity.add(t, (est[0], est[1], 1.0 if est[2] else 0.0), rel[0], rel[1:], visible)

    def record_tracks(self, t: float, tracks: Sequence[TrackReport]) -> None:
        """The tracker's people at a perception update (tracks.csv)."""
        if self._tracks is not None:
            self._tracks.write("".join(
                f"{t:.12g},{r.id},{r.x:.12g},{r.y:.12g},{r.vx:.12g},{r.vy:.12g},{int(r.is_target)}\n"
                for r in tracks
            ))  # fmt: skip

    def flush(self) -> None:
        for f in (self._f, self._tracks):
            if f is not None:
                f.flush()

    def close(self) -> None:
        for f in (self._f, self._tracks):
            if f is not None:
                f.close()

    def summary(self, people_collisions: int, furniture_collisions: int | None) -> IdentitySummary:
        """The identity block from the frames recorded."""
        m = self.identity.result()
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
