"""Tracking several people and keeping the identity of the one being followed.

:class:`PeopleTracker` is what a loop calls once per camera frame with that frame's person
detections (:class:`Observation`, robot frame) and the robot's odometry pose. It returns a
:class:`PeopleFrame`: the followed person's estimate (robot frame, valid, track id) and every
confirmed track.

Two layers:

* **Tracks** (:class:`MultiTracker`): one constant-velocity Kalman filter per person in the
  odometry frame, fixed to the ground, so the robot's own turning does not look like people
  moving. Each frame the tracks are predicted, detections are gated by squared Mahalanobis
  distance and assigned with :func:`scipy.optimize.linear_sum_assignment` on a cost
  ``d²/gate + appearance_weight·(appearance distance)``, confirmed tracks before tentative ones.
  A detection that looks wrong for a track (appearance distance above ``appearance_gate``) is
  refused, unless motion alone is sure: the track was seen a moment ago, the detection is the
  only one in its gate and no other track's gate holds it. So a person whose clothes look
  different (turned around, other light, a jacket taken off) keeps their track, while a
  passer-by who steps into the gate of a track hidden behind them does not take it over.
  Unmatched detections start tentative tracks, confirmed after ``min_hits`` hits; a track
  unseen for longer than its coast time is deleted.
* **Identity** (:class:`PeopleTracker`): at start the target is the confirmed person most
  nearly on the optical axis within ``select_range``. It is followed through its track. Once
  the track has not been seen for ``coast_valid`` the target is lost: only tracks born after
  the target was last seen can be it (anyone seen at the same time as the target is someone
  else), and only if they were never outside the region the target could have reached since
  (a gate growing with the time since the loss) and their appearance matches the target's
  model. One such candidate is taken; two that cannot be told apart are both marked
  contested and never taken, and the target is reported as not seen, so the follower holds
  and searches instead of following someone else. Nobody is ever taken for being near.

Where this fails: a look-alike who appears where the target could be while the target stays
away is taken for it (nothing in the data can tell them apart); a person whose clothes change
while out of view is not recognised; a detector that misses the target for longer than
``max_coast`` while another person stands where it was hands the decision to appearance.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass as std_dataclass
from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass
from scipy.optimize import linear_sum_assignment

from stereotrack.perception.people.appearance import (
    AppearanceModel,
    AppearanceParams,
    Descriptor,
    distance,
)

_PARAMS = ConfigDict(extra="forbid", allow_inf_nan=False)

TargetState = Literal["acquiring", "tracking", "coasting", "lost"]
"""What the identity layer knows: no target chosen yet; its track was seen this frame; its
track is predicted through a short gap (still reported); it is not known where it is."""


@dataclass(frozen=True, config=_PARAMS)
class TrackerParams:
    """The multi-person tracker (section ``[tracker]``): motion model, gates, track ages and
    the weights of the association cost. A person accelerates at up to ~2 m/s² when starting,
    stopping or turning; the gate is χ²(2) at 99 %."""

    accel_sigma: StrictFloat = Field(
        2.0, gt=0, description="[m/s²] white-acceleration process noise of a person"
    )
    meas_sigma: StrictFloat = Field(
        0.05, ge=0, description="[m] added to every detection's σ (footprint jitter)"
    )
    init_speed_sigma: StrictFloat = Field(
        1.0, gt=0, description="[m/s] σ of a new track's unknown velocity"
    )
    gate: StrictFloat = Field(9.21, gt=0, description="[-] squared Mahalanobis gate (χ², 2 dof)")
    min_hits: StrictInt = Field(3, ge=1, description="[-] detections before a track is confirmed")
    tentative_coast: StrictFloat = Field(
        0.1, ge=0, description="[s] a tentative track lives this long unseen"
    )
    max_coast: StrictFloat = Field(
        1.0, ge=0, description="[s] a confirmed track lives this long unseen"
    )
    appearance_weight: StrictFloat = Field(
        1.0, ge=0, description="[-] weight of the appearance distance (0…1) in the cost"
    )
    appearance_gate: StrictFloat = Field(
        0.5, gt=0, le=1, description="[-] appearance distance above which a match is refused"
    )
    appearance_unknown: StrictFloat = Field(
        0.3, ge=0, le=1, description="[-] the appearance cost when a descriptor is missing"
    )
    appearance_min_samples: StrictInt = Field(
        5, ge=1, description="[-] views of a track before its appearance can refuse a match"
    )
    motion_trust_time: StrictFloat = Field(
        0.2, ge=0, description="[s] a track seen this recently may match by motion alone"
    )


@dataclass(frozen=True, config=_PARAMS)
class IdentityParams:
    """Choosing the target and re-identifying it (section ``[identity]``). The lost target can
    only be where it could have walked since it was last seen: within ``reid_speed``·τ of its
    last position (τ the time since), widened by √``reid_gate`` standard deviations of the
    position uncertainties."""

    select_range: StrictFloat = Field(
        2.5, gt=0, description="[m] the first target is chosen within this range"
    )
    select_margin: StrictFloat = Field(
        0.05, ge=0, description="[rad] bearing margin by which the first target must win"
    )
    coast_valid: StrictFloat = Field(
        0.5, ge=0, description="[s] the target's prediction is reported this long unseen"
    )
    reid_speed: StrictFloat = Field(
        1.5, gt=0, description="[m/s] the fastest the lost target is taken to walk"
    )
    reid_gate: StrictFloat = Field(
        9.21, gt=0, description="[-] χ² (2 dof) slack of the re-acquisition region"
    )
    reid_appearance: StrictFloat = Field(
        0.35, gt=0, le=1, description="[-] appearance distance at most to re-identify"
    )
    reid_margin: StrictFloat = Field(
        0.1, ge=0, le=1, description="[-] appearance margin over the next candidate to decide"
    )
    reid_min_samples: StrictInt = Field(
        3, ge=1, description="[-] views of a candidate before its appearance is judged"
    )
    reid_dwell: StrictFloat = Field(
        0.3, ge=0, description="[s] a candidate must match this long, uncontested, to be taken"
    )


# --------------------------------------------------------------------------- input, output
@std_dataclass(frozen=True)
class Observation:
    """One person detection: footprint (x, y) [m] in the robot frame (REP-103), its
    covariance ``cov`` = (σ_xx, σ_xy, σ_yy) [m²] and its appearance (None if unknown)."""

    x: float
    y: float
    cov: tuple[float, float, float]
    appearance: Descriptor | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ValueError(f"observation: position must be finite, got ({self.x}, {self.y})")
        xx, xy, yy = self.cov
        if not (all(map(math.isfinite, self.cov)) and xx >= 0 and yy >= 0 and xx * yy >= xy * xy):
            raise ValueError(f"observation: cov {self.cov} is not a covariance")

    @classmethod
    def isotropic(
        cls, x: float, y: float, sigma: float, appearance: Descriptor | None = None
    ) -> Observation:
        """A detection with σ [m] in every direction."""
        return cls(x, y, (sigma * sigma, 0.0, sigma * sigma), appearance)

    @classmethod
    def along_ray(
        cls,
        x: float,
        y: float,
        sigma_range: float,
        sigma_lateral: float,
        appearance: Descriptor | None = None,
    ) -> Observation:
        """A detection with σ [m] along the camera ray through it and across it (stereo: the
        range is far less certain than the bearing)."""
        r = math.hypot(x, y)
        c, s = (x / r, y / r) if r > 0 else (1.0, 0.0)
        a, b = sigma_range**2, sigma_lateral**2
        cov = (a * c * c + b * s * s, (a - b) * c * s, a * s * s + b * c * c)
        return cls(x, y, cov, appearance)


@std_dataclass(frozen=True)
class TrackReport:
    """A confirmed track at the frame's time: position (x, y) [m] and ground velocity
    (vx, vy) [m/s] in the robot frame's axes, ``age`` [s] since it was last seen."""

    id: int
    x: float
    y: float
    vx: float
    vy: float
    age: float
    is_target: bool


@std_dataclass(frozen=True)
class TargetEstimate:
    """The followed person: (x, y) [m] robot frame, valid, track id (−1 when not valid)."""

    x: float
    y: float
    valid: bool
    track_id: int

    def est(self) -> tuple[float, float, bool]:
        """As the follower takes it: (x, y, valid)."""
        return self.x, self.y, self.valid


NOT_SEEN = TargetEstimate(math.nan, math.nan, False, -1)


@std_dataclass(frozen=True)
class PeopleFrame:
    """One frame's result: time t [s], the target, every confirmed track, the identity state
    and whether a re-acquisition is stuck between look-alikes (``ambiguous``)."""

    t: float
    target: TargetEstimate
    tracks: tuple[TrackReport, ...]
    state: TargetState
    ambiguous: bool = False


# --------------------------------------------------------------------------- tracks
def mahalanobis2(mean: np.ndarray, cov: np.ndarray, z: np.ndarray) -> float:
    """(z − mean)ᵀ cov⁻¹ (z − mean) for 2-vectors and a 2×2 covariance (∞ if singular)."""
    dx, dy = float(z[0] - mean[0]), float(z[1] - mean[1])
    a, b, c, d = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 0]), float(cov[1, 1])
    det = a * d - b * c
    if not det > 0:
        return math.inf
    return (d * dx * dx - (b + c) * dx * dy + a * dy * dy) / det


def associate(cost: np.ndarray) -> list[tuple[int, int]]:
    """Rows to columns by least total cost, ``inf`` marking pairs not allowed: as many allowed
    pairs as possible, then the least total cost (an optimal assignment, not a greedy one)."""
    cost = np.asarray(cost, dtype=float)
    if cost.size == 0:
        return []
    allowed = np.isfinite(cost)
    if not allowed.any():
        return []
    big = 1.0 + cost.shape[0] * cost.shape[1] * (float(np.max(np.abs(cost[allowed]))) + 1.0)
    rows, cols = linear_sum_assignment(np.where(allowed, cost, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if allowed[r, c]]


class Track:
    """One person: state [x, y, ẋ, ẏ] (odometry frame) and covariance, its appearance model,
    and its history (``born``: time of the first detection, ``last_seen``: of the latest)."""

    def __init__(
        self,
        track_id: int,
        t: float,
        z: np.ndarray,
        R: np.ndarray,
        descriptor: Descriptor | None,
        params: TrackerParams,
        appearance: AppearanceParams,
    ) -> None:
        self.id = track_id
        self.x = np.array([z[0], z[1], 0.0, 0.0])
        self.P = np.zeros((4, 4))
        self.P[:2, :2] = R
        self.P[2, 2] = self.P[3, 3] = params.init_speed_sigma**2
        self.t = self.born = self.last_seen = t
        self.hits = 1
        self.confirmed = params.min_hits <= 1
        self.appearance = AppearanceModel(appearance)
        self.appearance.update(t, descriptor)
        self.x_seen, self.P_seen = self.x.copy(), self.P.copy()

    def predict(self, t: float, q: float) -> None:
        """Move the state to time t [s] (white acceleration of variance q [m²/s⁴])."""
        dt = t - self.t
        if dt <= 0:
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        g2, g3, g4 = dt * dt * q, 0.5 * dt**3 * q, 0.25 * dt**4 * q
        Q = np.array([[g4, 0, g3, 0], [0, g4, 0, g3], [g3, 0, g2, 0], [0, g3, 0, g2]])
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q
        self.t = t

    def correct(self, t: float, z: np.ndarray, R: np.ndarray, d: Descriptor | None) -> None:
        """Fold in a detection (z, R) at the state's time t [s]."""
        S = self.P[:2, :2] + R
        K = self.P[:, :2] @ np.linalg.inv(S)
        self.x = self.x + K @ (z - self.x[:2])
        P = self.P - K @ self.P[:2, :]
        self.P = 0.5 * (P + P.T)
        self.last_seen = t
        self.hits += 1
        self.appearance.update(t, d)
        self.x_seen, self.P_seen = self.x.copy(), self.P.copy()


class MultiTracker:
    """The tracks of everyone in view, in the odometry frame (see the module docstring)."""

    def __init__(self, params: TrackerParams, appearance: AppearanceParams) -> None:
        self.params, self.appearance_params = params, appearance
        self.tracks: list[Track] = []
        self._next_id = 0
        self._q = params.accel_sigma**2

    def get(self, track_id: int) -> Track | None:
        for tr in self.tracks:
            if tr.id == track_id:
                return tr
        return None

    def remove(self, track_id: int) -> None:
        self.tracks = [tr for tr in self.tracks if tr.id != track_id]

    def step(
        self, t: float, detections: Sequence[tuple[np.ndarray, np.ndarray, Descriptor | None]]
    ) -> dict[int, int]:
        """Advance to time t [s] with this frame's detections (z, R, descriptor) in the
        odometry frame; returns {track id: detection index} of the matches made."""
        p = self.params
        for tr in self.tracks:
            tr.predict(t, self._q)
        n, m = len(self.tracks), len(detections)
        d2 = np.full((n, m), math.inf)
        app = np.full((n, m), math.nan)
        for i, tr in enumerate(self.tracks):
            mean, Pxy = tr.x[:2], tr.P[:2, :2]
            for j, (z, R, desc) in enumerate(detections):
                d2[i, j] = mahalanobis2(mean, Pxy + R, z)
                app[i, j] = tr.appearance.distance(desc)
        in_gate = d2 <= p.gate
        cost = np.where(in_gate, d2 / p.gate, math.inf)
        known = np.isfinite(app)
        cost = cost + p.appearance_weight * np.where(known, app, p.appearance_unknown)
        for i, tr in enumerate(self.tracks):
            if not tr.confirmed or tr.appearance.samples < p.appearance_min_samples:
                continue
            recent = t - tr.last_seen <= p.motion_trust_time
            for j in range(m):
                if in_gate[i, j] and known[i, j] and app[i, j] > p.appearance_gate:
                    sure = recent and in_gate[i].sum() == 1 and in_gate[:, j].sum() == 1
                    if not sure:
                        cost[i, j] = math.inf
        matches: dict[int, int] = {}
        free = list(range(m))
        for stage in (True, False):  # confirmed tracks first, then tentative ones
            rows = [i for i, tr in enumerate(self.tracks) if tr.confirmed is stage]
            if not rows or not free:
                continue
            for r, c in associate(cost[np.ix_(rows, free)]):
                i, j = rows[r], free[c]
                matches[i] = j
            free = [j for j in free if j not in matches.values()]
        for i, j in matches.items():
            tr = self.tracks[i]
            z, R, desc = detections[j]
            tr.correct(t, z, R, desc)
            if tr.hits >= p.min_hits:
                tr.confirmed = True
        out = {self.tracks[i].id: j for i, j in matches.items()}
        self.tracks = [
            tr
            for tr in self.tracks
            if t - tr.last_seen <= (p.max_coast if tr.confirmed else p.tentative_coast)
        ]
        for j in free:
            z, R, desc = detections[j]
            self.tracks.append(
                Track(self._next_id, t, z, R, desc, self.params, self.appearance_params)
            )
            out[self._next_id] = j
            self._next_id += 1
        return out


# --------------------------------------------------------------------------- identity
class _Lost:
    """What is remembered of a lost target: its state when last seen and its appearance."""

    def __init__(self, tr: Track) -> None:
        self.t0 = tr.last_seen
        self.p0 = tr.x_seen[:2].copy()
        self.P0 = tr.P_seen[:2, :2].copy()
        self.appearance = tr.appearance.copy()
        self.excluded: set[int] = set()  # seen where the target could not have been
        self.contested: set[int] = set()  # could not be told from another candidate
        self.since: dict[int, float] = {}  # when each candidate began to match


class PeopleTracker:
    """Tracks everyone and follows one person (see the module docstring).

    Call :meth:`update` once per camera frame, with time non-decreasing.
    """

    def __init__(
        self,
        tracker: TrackerParams | None = None,
        identity: IdentityParams | None = None,
        appearance: AppearanceParams | None = None,
    ) -> None:
        self.tracker_params = tracker or TrackerParams()
        self.identity = identity or IdentityParams()
        self.appearance_params = appearance or AppearanceParams()
        if self.identity.coast_valid > self.tracker_params.max_coast:
            raise ValueError("identity.coast_valid: must not exceed tracker.max_coast")
        self.tracker = MultiTracker(self.tracker_params, self.appearance_params)
        self._target: Track | None = None  # the target's track (kept after its deletion)
        self._lost: _Lost | None = None
        self._ambiguous = False
        self._t = -math.inf

    @property
    def target_id(self) -> int | None:
        """The id of the target's (current or last) track; None before one is chosen."""
        return None if self._target is None else self._target.id

    def select(self, track_id: int) -> None:
        """Follow the person of this confirmed track from now on (a user's choice)."""
        tr = self.tracker.get(track_id)
        if tr is None or not tr.confirmed:
            raise ValueError(f"select: no confirmed track {track_id}")
        self._target, self._lost, self._ambiguous = tr, None, False

    def reset(self) -> None:
        """Forget the target: the next frames choose one as at the start."""
        self._target, self._lost, self._ambiguous = None, None, False

    def update(
        self,
        t: float,
        observations: Iterable[Observation],
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> PeopleFrame:
        """One camera frame at time t [s]: the detections (robot frame) and the robot's
        odometry pose (x, y, θ) [m, m, rad] at that time."""
        if not t >= self._t:
            raise ValueError(f"update: time {t} is before the previous frame's {self._t}")
        self._t = t
        px, py, th = pose
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(th)):
            raise ValueError(f"update: pose must be finite, got {pose}")
        c, s = math.cos(th), math.sin(th)
        rot = np.array([[c, -s], [s, c]])
        floor = self.tracker_params.meas_sigma**2 * np.eye(2)
        dets = []
        for ob in observations:
            z = np.array([px + c * ob.x - s * ob.y, py + s * ob.x + c * ob.y])
            xx, xy, yy = ob.cov
            R = rot @ np.array([[xx, xy], [xy, yy]]) @ rot.T + floor
            dets.append((z, R, ob.appearance))
        self.tracker.step(t, dets)
        state = self._identify(t, (px, py, c, s))
        target = NOT_SEEN
        if state in ("tracking", "coasting"):
            tr = self._target
            x, y = _to_robot(tr.x[0], tr.x[1], px, py, c, s)
            target = TargetEstimate(x, y, True, tr.id)
        reports = []
        for k in self.tracker.tracks:
            if not k.confirmed:
                continue
            x, y = _to_robot(k.x[0], k.x[1], px, py, c, s)
            vx, vy = c * k.x[2] + s * k.x[3], -s * k.x[2] + c * k.x[3]
            age = t - k.last_seen
            reports.append(
                TrackReport(k.id, x, y, float(vx), float(vy), age, k.id == target.track_id)
            )
        return PeopleFrame(t, target, tuple(reports), state, self._ambiguous)

    # ----------------------------------------------------------------- the state machine
    def _identify(self, t: float, frame: tuple[float, float, float, float]) -> TargetState:
        tr = self._target
        if tr is None:
            self._choose_first(t, frame)
            return "tracking" if self._target is not None else "acquiring"
        alive = any(k is tr for k in self.tracker.tracks)
        if alive and tr.last_seen == t:
            self._lost, self._ambiguous = None, False
            return "tracking"
        if self._lost is None:  # first frame unseen: remember the target as last seen
            self._lost = _Lost(tr)
        if alive and t - tr.last_seen <= self.identity.coast_valid:
            return "coasting"
        return "tracking" if self._reidentify(t) else "lost"

    def _choose_first(self, t: float, frame: tuple[float, float, float, float]) -> None:
        ranked = []
        for tr in self.tracker.tracks:
            if not (tr.confirmed and tr.last_seen == t):
                continue
            x, y = _to_robot(tr.x[0], tr.x[1], *frame)
            if x > 0 and math.hypot(x, y) <= self.identity.select_range:
                ranked.append((abs(math.atan2(y, x)), tr.id, tr))
        ranked.sort(key=lambda r: (r[0], r[1]))
        margin = self.identity.select_margin
        if ranked and (len(ranked) == 1 or ranked[1][0] - ranked[0][0] >= margin):
            self._target = ranked[0][2]

    def _reidentify(self, t: float) -> bool:
        """Look for the lost target among the tracks born since it was last seen."""
        lost, ip, old = self._lost, self.identity, self._target
        assert lost is not None and old is not None
        reach = ip.reid_speed * (t - lost.t0)
        plausible: list[tuple[float, int, Track]] = []
        pending = False
        for tr in self.tracker.tracks:
            if tr is old or tr.born <= lost.t0 or tr.id in lost.excluded:
                continue
            sigma2 = float(np.linalg.eigvalsh(lost.P0 + tr.P[:2, :2])[-1])
            gap = math.hypot(tr.x[0] - lost.p0[0], tr.x[1] - lost.p0[1])
            if gap > reach + math.sqrt(ip.reid_gate * sigma2):
                lost.excluded.add(tr.id)  # seen where the target could not have been
                continue
            if not tr.confirmed or tr.appearance.samples < ip.reid_min_samples:
                pending = True
                continue
            a = distance(lost.appearance.descriptor, tr.appearance.descriptor, tr.appearance.params)
            if math.isfinite(a) and a <= ip.reid_appearance:
                plausible.append((a, tr.id, tr))
        plausible.sort(key=lambda p: (p[0], p[1]))
        if len(plausible) >= 2:
            best = plausible[0][0]
            close = [tid for a, tid, _ in plausible if a - best < ip.reid_margin]
            if len(close) >= 2:
                lost.contested.update(close)
        matching = {tid for _, tid, _ in plausible}
        lost.since = {tid: lost.since.get(tid, t) for tid in matching}
        self._ambiguous = bool(plausible) and plausible[0][1] in lost.contested
        if not plausible or pending or self._ambiguous:
            return False
        if t - lost.since[plausible[0][1]] < ip.reid_dwell:
            return False
        new = plausible[0][2]
        model = lost.appearance  # the longer memory, refreshed by the new track's view
        model.update(t, new.appearance.descriptor)
        new.appearance = model
        self.tracker.remove(old.id)
        self._target, self._lost, self._ambiguous = new, None, False
        return True


def _to_robot(x: float, y: float, px: float, py: float, c: float, s: float) -> tuple[float, float]:
    dx, dy = float(x) - px, float(y) - py
    return c * dx + s * dy, -s * dx + c * dy


# --------------------------------------------------------------------------- evaluation
def identity_metrics(
    t: np.ndarray,
    estimate: np.ndarray,
    target: np.ndarray,
    distractors: np.ndarray,
    target_visible: np.ndarray,
    radius: float = 0.5,
) -> dict[str, float | int | list[float] | None]:
    """How well the followed estimate stayed on the right person, from ground truth.

    Args:
        t: (n,) frame times [s], increasing. estimate: (n, 3) followed (x, y, valid) per frame.
        target: (n, 2) the target's true position; distractors: (n, k, 2) everyone else's
            (NaN where a person is absent), all in one frame (the robot's) [m].
        target_visible: (n,) whether the target could be seen (in view, not hidden).
        radius: [m] how near the estimate must be to a person to be following them.

    A frame follows the person nearest the valid estimate if within ``radius``. Returns
    ``wrong_follow_time`` [s] (following a distractor: within ``radius`` of it and nearer to it
    than to the target), ``identity_switches`` (changes of the followed person, across gaps),
    ``reacquire_times`` [s] (for each time the target becomes visible again, until it is
    followed; none if it is hidden again first, counted in ``not_reacquired``),
    ``acquire_time`` [s] (from the first visible frame to the first followed one, None if
    never), ``followed_time`` [s] and ``visible_time`` [s]. Each frame lasts until the next
    (the last one as long as the median frame).
    """
    t = np.asarray(t, dtype=float)
    est = np.asarray(estimate, dtype=float).reshape(-1, 3)
    tgt = np.asarray(target, dtype=float).reshape(-1, 2)
    n = len(t)
    dis = np.asarray(distractors, dtype=float).reshape(n, -1, 2)
    vis = np.asarray(target_visible, dtype=bool)
    if not (len(est) == len(tgt) == len(vis) == n):
        raise ValueError("identity_metrics: t, estimate, target, target_visible differ in length")
    if n == 0:
        return {
            "wrong_follow_time": 0.0, "identity_switches": 0, "reacquire_times": [],
            "not_reacquired": 0, "acquire_time": None, "followed_time": 0.0, "visible_time": 0.0,
        }  # fmt: skip
    dt = np.diff(t, append=t[-1] + (np.median(np.diff(t)) if n > 1 else 0.0))
    valid = est[:, 2] > 0.5
    d_t = np.hypot(*(est[:, :2] - tgt).T)
    d_o = np.hypot(est[:, None, 0] - dis[..., 0], est[:, None, 1] - dis[..., 1])
    d_o = np.where(np.isnan(d_o), np.inf, d_o)
    nearest = np.argmin(d_o, axis=1) if dis.shape[1] else np.zeros(n, dtype=int)
    d_near = d_o[np.arange(n), nearest] if dis.shape[1] else np.full(n, np.inf)
    on_target = valid & (d_t <= radius) & (d_t <= d_near)
    on_other = valid & (d_near <= radius) & (d_near < d_t)
    who = np.where(on_target, 0, np.where(on_other, nearest + 1, -1))
    seq = who[who >= 0]
    switches = int(np.count_nonzero(seq[1:] != seq[:-1]))
    reacquire, missed = [], 0
    first_visible = int(np.argmax(vis)) if vis.any() else None
    acquire = None
    if first_visible is not None:
        hits = np.flatnonzero(on_target[first_visible:])
        acquire = float(t[first_visible + hits[0]] - t[first_visible]) if hits.size else None
    rises = [i for i in range(1, n) if vis[i] and not vis[i - 1]]
    for i in rises:
        end = i + int(np.argmin(vis[i:])) if not vis[i:].all() else n
        hits = np.flatnonzero(on_target[i:end])
        if hits.size:
            reacquire.append(float(t[i + hits[0]] - t[i]))
        else:
            missed += 1
    return {
        "wrong_follow_time": float(np.sum(dt[on_other])),
        "identity_switches": switches,
        "reacquire_times": reacquire,
        "not_reacquired": missed,
        "acquire_time": acquire,
        "followed_time": float(np.sum(dt[on_target])),
        "visible_time": float(np.sum(dt[vis])),
    }
