"""What a run produces, defined once: the trajectory's columns (name, unit, frame, meaning; one
index map), the streamed ``trajectory.csv`` writer, and the typed run summary that serialises
to ``summary.json`` and that the sweep, the command line and the tests read by attribute."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from stereotrack.sim.output.files import write_text_atomic


@dataclass(frozen=True)
class Column:
    """One trajectory column: its name, unit, frame and meaning."""

    name: str
    unit: str
    frame: str
    meaning: str
    integer: bool = False


_TRAJECTORY_TABLE = """
t           | s     |       | simulated time of the control step
robot_x     | m     | world | axle midpoint
robot_y     | m     | world | axle midpoint
robot_theta | rad   | world | heading, CCW from +x, not wrapped (model world)
v           | m/s   | robot | measured forward speed (wheel encoders, eq. 1)
omega       | rad/s | robot | measured yaw rate (wheel encoders, eq. 2), CCW
v_ref       | m/s   | robot | FLC_distance output (eq. 17)
omega_ref   | rad/s | robot | FLC_angle output (eq. 18), CCW
tau_r       | N·m   |       | right wheel torque (eq. 19–20)
tau_l       | N·m   |       | left wheel torque (eq. 19–20)
target_x    | m     | world | the person's centre
target_y    | m     | world | the person's centre
est_x       | m     | robot | the perceived person's centre (nan if none yet)
est_y       | m     | robot | the perceived person's centre (nan if none yet)
est_valid   | -     |       | 1 if this step's estimate is valid, else 0 (integer)
e_d         | m     |       | distance error the controller saw (eq. 15)
e_phi       | rad   |       | bearing error the controller saw (eq. 16), positive right
true_x      | m     | robot | the person's true centre
true_y      | m     | robot | the person's true centre
e_d_true    | m     |       | true distance error: |axle midpoint − centre| − d_d
e_phi_true  | rad   |       | true bearing error, positive right
slip        | m/s   | robot | lateral velocity of the axle midpoint (eq. 5 residual)
mode        | -     |       | 0 track, 1 hold the last estimate, 2 search (integer)
track_id    | -     |       | the tracker's track the controllers followed, −1 none (integer)
"""


def _parse(table: str) -> tuple[Column, ...]:
    cols = []
    for line in table.strip().splitlines():
        name, unit, frame, meaning = (part.strip() for part in line.split("|", 3))
        cols.append(Column(name, unit, frame, meaning, integer=meaning.endswith("(integer)")))
    return tuple(cols)


TRAJECTORY: tuple[Column, ...] = _parse(_TRAJECTORY_TABLE)
"""trajectory.csv's columns, in order. est_* hold the last perception update's values between
updates (perception runs every few control steps)."""


def markdown_table(columns: tuple[Column, ...] = TRAJECTORY) -> str:
    """The columns as the Markdown table docs/formats.md shows (a test keeps the two equal)."""
    rows = ["| column | unit | frame | meaning |", "|---|---|---|---|"]
    rows += [
        f"| `{c.name}` | {c.unit} | {c.frame or '–'} | {c.meaning.replace('|', chr(92) + '|')} |"
        for c in columns
    ]
    return "\n".join(rows)


COLUMNS: tuple[str, ...] = tuple(c.name for c in TRAJECTORY)
COL: dict[str, int] = {name: i for i, name in enumerate(COLUMNS)}
"""Column name → index in a trajectory row / array."""

MODE_CODES = {"track": 0, "hold": 1, "search": 2}
"""The ``mode`` column's codes for the follower's modes."""


class CsvStream:
    """trajectory.csv written in blocks as the run goes: a prefix is always a valid CSV.

    Floats are written with 12 significant digits (sub-nanometre for positions of metres;
    ``repr``'s shortest round-trip form would dominate a model-world run's cost); integer
    columns as integers. The same run gives the same bytes.
    """

    def __init__(self, path: Path) -> None:
        self._f: TextIO = open(path, "w", newline="\n", encoding="ascii")
        self._f.write(",".join(COLUMNS) + "\n")
        self._row = ",".join("%d" if c.integer else "%.12g" for c in TRAJECTORY) + "\n"

    def write(self, rows: list[tuple]) -> None:
        """Rows of numbers in :data:`COLUMNS` order."""
        row = self._row
        self._f.write("".join([row % r for r in rows]))
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclass(frozen=True)
class PerceptionSummary:
    """Valid estimates against ground truth (at the perception updates)."""

    range_bias: float | None  # [m] mean of estimated − true range
    range_rmse: float | None  # [m]
    bearing_rmse_deg: float | None  # [deg]


@dataclass(frozen=True)
class IdentitySummary:
    """Did the robot follow the right person (runs with people; at the perception updates)."""

    wrong_follow_time: float  # [s] the followed estimate within 0.5 m of a distractor, nearer it
    identity_switches: int  # changes of the person followed
    reacquire_times: list[float]  # [s] from the target visible again to it being followed
    not_reacquired: int  # times the target became visible again and was not followed
    acquire_time: float | None  # [s] from the target first visible to first followed
    followed_time: float  # [s] the target followed
    visible_time: float  # [s] the target fully visible
    people_collisions: int  # robot–distractor contacts
    furniture_collisions: int | None  # robot–room contacts (None without a room)


@dataclass(frozen=True)
class RunSummary:
    """summary.json. Tracking figures are taken after ``capture_time`` (None if never)."""

    rms_distance_error: float | None  # [m] after capture
    rms_bearing_error_deg: float | None  # [deg] after capture
    max_distance_error: float | None  # [m] max |e_d_true| after its first entry into the band
    capture_time: float | None  # [s] first time after which |e_d_true| stays ≤ 0.2 m
    mean_distance_error: float | None  # [m] after capture, signed (> 0: lagging)
    std_distance_error: float | None  # [m] after capture: RMS² = mean² + std²
    valid_fraction: float | None  # [-] of perception updates with a valid estimate
    lost_events: int  # times the target, once seen, was unseen for longer than the hold time
    torque_rms: float | None  # [N·m] over both wheels, whole run
    lateral_slip_max: float | None  # [m/s]
    collisions: int | None  # robot–human contacts (None: the model world has none)
    duration: float  # [s] simulated
    interrupted: bool
    world: str
    perception_mode: str
    renderer: str | None  # "tiny", "egl" or None (no rendering)
    perception: PerceptionSummary | None  # None for ideal perception
    identity: IdentitySummary | None  # None without people
    seed: int
    wall_time: float  # [s]
    d_d: float  # [m]
    torque_sign_changes_per_s: float | None = None  # [1/s] after capture, the busier wheel's
    torque_rate_rms: float | None = None  # [N·m/s] RMS of dτ/dt over both wheels after capture
    dropped_frames: int | None = None  # perception frames without the target once it was seen

    def to_json(self) -> dict[str, Any]:
        """The summary as summary.json's object (keys sorted when written)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunSummary:
        """Parse summary.json's object; KeyError/TypeError if it is not one."""
        values = {
            f.name: data[f.name]
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING or f.name in data  # later keys: defaulted
        }
        if values["perception"] is not None:
            values["perception"] = PerceptionSummary(**values["perception"])
        if values["identity"] is not None:
            values["identity"] = IdentitySummary(**values["identity"])
        return cls(**values)

    @classmethod
    def read(cls, path: Path) -> RunSummary:
        """Read a summary.json file (OSError, ValueError, KeyError or TypeError if unusable)."""
        return cls.from_json(json.loads(path.read_text(encoding="utf-8")))

    def write(self, out_dir: Path) -> None:
        """summary.json (written last, atomically: a complete summary marks a finished run)."""
        text = json.dumps(self.to_json(), indent=2, sort_keys=True, allow_nan=False) + "\n"
        write_text_atomic(out_dir / "summary.json", text)

    def flat(self) -> dict[str, Any]:
        """Every figure under a dotted key (``perception.range_rmse``), for tables."""
        out = {k: v for k, v in self.to_json().items() if k not in ("perception", "identity")}
        for f in dataclasses.fields(PerceptionSummary):
            out[f"perception.{f.name}"] = getattr(self.perception, f.name, None)
        for f in dataclasses.fields(IdentitySummary):
            if f.name != "reacquire_times":
                out[f"identity.{f.name}"] = getattr(self.identity, f.name, None)
        times = self.identity.reacquire_times if self.identity is not None else []
        out["identity.reacquire_time_max"] = max(times) if times else None
        return out


@dataclass
class RunResult:
    """A finished (or interrupted) run: its configuration, summary, and its trajectory — in
    memory (``data``, rows in :data:`COLUMNS` order) when the run was asked to keep it, else
    read back from its ``trajectory.csv`` when a column is asked for."""

    config: Any  # the ScenarioConfig
    data: np.ndarray | None
    summary: RunSummary
    trajectory: Path | None = None  # the trajectory.csv written, if any

    def column(self, name: str) -> np.ndarray:
        """One trajectory column by name (see :data:`COLUMNS`)."""
        if self.data is None:
            if self.trajectory is None:
                raise ValueError("the run kept no trajectory (keep it, or give it a folder)")
            self.data = np.loadtxt(self.trajectory, delimiter=",", skiprows=1, ndmin=2)
        return self.data[:, COL[name]]
