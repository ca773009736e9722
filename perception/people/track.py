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
  ``d²/gate + appearance_weight·(appearance distance)`` (plus ``tentative_penalty`` for a track
  not yet confirmed, so it wins only what it predicts clearly better).
  A detection that looks wrong for a track (appearance distance above ``appearance_gate``) is
  refused, unless motion alone is sure: the track was seen a moment ago, the detection is the
  only one in its gate and no other track seen lately holds it in its gate (one coasting
  through an occlusion, its gate grown while unseen, does not count). So a person whose clothes
  look different (turned around, other light, a jacket taken off) keeps their track, while a
  passer-by who steps into the gate of a track hidden behind them does not take it over.
  A detection nearer the camera than a track's prediction by more than ``front_gap`` plus
  2 σ along the line of sight is someone stepping in front of that person (who is hidden
  behind them: no one walks that far towards the camera in a frame) and is never theirs.
  Unmatched detections start tentative tracks, confirmed after ``min_hits`` hits; a track
  unseen for longer than its coast time is deleted. Two tracks that stay within
  ``merge_gap`` of each other, both seen lately, are one person seen twice (a body split into
  two detections grows a second track) and are merged into the older. A track born beside a
  confirmed one at its range (within ``split_reach``) may be a part of that person that the
  detector split off (black trousers part a near body in two); with its wider gate it can
  take the person's detections while the older track coasts and starves, so for that pair
  the older may be unseen for up to ``split_coast`` if the part was born shortly before the
  older began to starve, and a detection the part takes where the older predicts it (in its
  gate, within ``merge_gap``) counts as near, unless their appearances tell them apart.
* **Identity** (:class:`PeopleTracker`): at start the target is the confirmed person most
  nearly on the optical axis within ``select_range``. It is followed through its track. Once
  the track has not been seen for ``coast_valid`` the target is lost and its track ended
  (its gate, grown with the time unseen, would take whoever steps out where it was): only
  tracks born after the target was last seen can be it (anyone seen at the same time as the
  target is someone else), only if they were never outside the region the target could have
  reached since (a disk about its last position growing at walking speed) and only if their
  appearance matches the target's model. A candidate that has matched, alone, for ``reid_dwell`` is
  taken and inherits the target's appearance model; two that cannot be told apart are both
  marked contested and never taken, and the target is reported as not seen, so the follower
  holds and searches instead of following someone else. Someone who looks like the target
  and was seen at the same time as it (within ``lookalike_memory``) may come back as a new
  track too: a candidate is then taken only once, for each such look-alike person, it has
  been seen at the same time as them or was born where they could not have walked to since
  they were last seen, or if the target's own motion, carried on for a short while, explains
  it (born within ``lookalike_window`` of the loss, inside the prediction's gate). Two new
  tracks seen at the same time, both looking like the target, are the target and a look-alike
  (one each): where their motions tell which is which, they are told apart (the likelihood of
  where each was first seen, under the target's and the look-alike's walks carried on from where
  they were last seen with white acceleration ``motion_accel_sigma``, favours one pairing over
  the other by ``motion_margin``); and one born where the target's walk carried on explains it
  better by ``motion_margin`` than the look-alike's does, or their being anywhere within
  walking reach of where they were last seen, is not them. Look-alike tracks that can be one
  person coming back (one ended before the next began, within walking reach) count as one
  person. Nobody is taken for being near.

Where this fails: a look-alike never seen next to the target who appears where the target
could be while the target stays away is taken for it (nothing in the data tells them apart);
with look-alikes about, a target away for longer than ``lookalike_window`` is found again only
once it has been seen at the same time as every one of them (or beside one whom their motions
tell from it) or far from where they were last seen, which may never happen for one that left
the view a while ago (it could be anywhere): the robot holds and searches. Two look-alikes who
take turns in view, never seen together, are counted as one: a target seen beside one of them
is taken though the other could be it. Two people who both turned while hidden, each onto the
other's way, are told apart wrongly by their motions; and a look-alike long out of view is
taken to be anywhere within walking reach, so one who stayed near (in a room smaller than that
reach) and comes back where the target's walk leads is taken for it. A person whose clothes
change while out of view is not recognised. A detector that misses the target for longer
than ``coast_valid`` while another person stands where it was hands the decision to
appearance.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass as std_dataclass
from fractions import Fraction
from typing import Any, Literal

import numpy as np
from pydantic import Field, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS
from stereotrack.perception.people.appearance import (
    AppearanceModel,
    AppearanceParams,
    Descriptor,
    distance,
)

TargetState = Literal["acquiring", "tracking", "coasting", "lost"]
"""What the identity layer knows: no target chosen yet; its track was seen this frame; its
track is predicted through a short gap (still reported); it is not known where it is."""


@dataclass(frozen=True, config=PARAMS)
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
    tentative_penalty: StrictFloat = Field(
        0.2, ge=0, description="[-] added to the cost of a match with a tentative track"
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
    body_gap: StrictFloat = Field(
        0.45, ge=0,
        description="[m] two people's centres are never nearer: a detection this near a "
        "confirmed track left without one is its (the gate missed), and no new track is born",
    )  # fmt: skip

    front_gap: StrictFloat = Field(
        0.15, ge=0,
        description="[m] a detection nearer the camera than a track's prediction by this plus "
        "2 σ of both along the line of sight is someone in front of that person (who is hidden "
        "behind them), not that person",
    )  # fmt: skip
    merge_gap: StrictFloat = Field(
        0.3, ge=0,
        description="[m] two tracks both seen lately whose centres stay this near are one "
        "person seen twice (a split detection grew a second track): the younger is merged "
        "into the older",
    )  # fmt: skip
    merge_time: StrictFloat = Field(
        0.1, ge=0, description="[s] how long two tracks must stay that near to be merged"
    )
    split_reach: StrictFloat = Field(
        0.6, ge=0,
        description="[m] a track born this near a confirmed track seen in the same frame, at "
        "the same range (within front_gap), may be a part of that person split off (a "
        "textureless stretch of clothing parts a near body in two); someone who steps in at "
        "the person's shoulder just before the person is hidden is told from a part only by "
        "their look",
    )  # fmt: skip
    split_coast: StrictFloat = Field(
        0.5, ge=0,
        description="[s] such a part is merged into the track it split off from while that "
        "one has gone unseen up to this long (the part takes the person's detections, and the "
        "track it left starves); beyond max_coast there is no such track",
    )  # fmt: skip

    @model_validator(mode="after")
    def _ages(self) -> TrackerParams:
        if self.tentative_coast > self.max_coast:
            raise ValueError("tentative_coast: must not exceed max_coast")
        return self


@dataclass(frozen=True, config=PARAMS)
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
    occlusion_window: StrictFloat = Field(
        1.0, ge=0, description="[s] after a loss, whoever appears in front of the target is not it"
    )
    body_radius: StrictFloat = Field(
        0.25, gt=0, description="[m] half the width of a person, for who hides whom"
    )
    lookalike_memory: StrictFloat = Field(
        30.0, ge=0, description="[s] how long a look-alike seen with the target is remembered"
    )
    lookalike_window: StrictFloat = Field(
        1.0, ge=0, description="[s] a candidate born this soon may be the target moving on"
    )
    motion_accel_sigma: StrictFloat = Field(
        0.7, gt=0,
        description="[m/s²] how far a person's walk strays from straight on, for telling "
        "the target from a look-alike by where each walked",
    )  # fmt: skip
    motion_margin: StrictFloat = Field(
        4.6, gt=0,
        description="[-] log-likelihood by which the motions must favour the target over a "
        "look-alike (two seen together paired one way rather than the other, or one new track "
        "against the look-alike anywhere within reach; 4.6: 100 to 1)",
    )  # fmt: skip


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
Cov2 = tuple[float, float, float]
"""A 2×2 covariance as (σ_xx, σ_xy, σ_yy) [m²]."""
_Det = tuple[tuple[float, float], Cov2, "Descriptor | None"]
"""A detection in the odometry frame: (x, y) [m], its covariance, its appearance."""


def _maha(dx: float, dy: float, a: float, b: float, d: float) -> float:
    det = a * d - b * b
    if not det > 0:
        return math.inf
    return (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det


def mahalanobis2(mean: np.ndarray, cov: np.ndarray, z: np.ndarray) -> float:
    """(z − mean)ᵀ cov⁻¹ (z − mean) for 2-vectors and a symmetric 2×2 covariance (∞ if it
    is singular)."""
    return _maha(
        float(z[0] - mean[0]), float(z[1] - mean[1]),
        float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1]),
    )  # fmt: skip


def associate(cost: np.ndarray) -> list[tuple[int, int]]:
    """Rows to columns by least total cost, ``inf`` marking pairs not allowed: as many allowed
    pairs as possible, then the least total cost (an optimal assignment, not a greedy one)."""
    cost = np.asarray(cost, dtype=float)
    if cost.size == 0:
        return []
    allowed = np.isfinite(cost)
    if not allowed.any():
        return []
    if 1 in cost.shape:  # one row or one column: the least allowed entry
        k = int(np.argmin(np.where(allowed, cost, np.inf).ravel()))
        return [(k, 0)] if cost.shape[1] == 1 else [(0, k)]
    big = 1.0 + cost.shape[0] * cost.shape[1] * (float(np.max(np.abs(cost[allowed]))) + 1.0)
    from scipy.optimize import linear_sum_assignment  # slow to import: on first use

    rows, cols = linear_sum_assignment(np.where(allowed, cost, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if allowed[r, c]]


class Track:
    """One person: state [x, y, ẋ, ẏ] (odometry frame) and its covariance (:attr:`x`,
    :attr:`P`), its appearance model, and its history (``born``: time of the first detection,
    ``last_seen``: of the latest). The filter runs on Python floats: its matrices are 4×4 and
    it runs for every person in every frame."""

    def __init__(
        self,
        track_id: int,
        t: float,
        z: Sequence[float],
        R: Any,
        descriptor: Descriptor | None,
        params: TrackerParams,
        appearance: AppearanceParams,
    ) -> None:
        self.id = track_id
        self._x = [*_xy(z), 0.0, 0.0]
        v = params.init_speed_sigma**2
        a, b, c = _cov2(R)
        self._P = [[a, b, 0.0, 0.0], [b, c, 0.0, 0.0], [0.0, 0.0, v, 0.0], [0.0, 0.0, 0.0, v]]
        self.t = self.born = self.last_seen = t
        self.hits = 1
        self.confirmed = params.min_hits <= 1
        self.appearance = AppearanceModel(appearance)
        self.appearance.update(t, descriptor)
        self.seen_state = (self.t, self._x[:], [row[:] for row in self._P])  # last corrected
        self.first_seen = (self.pos, self.pos_cov)  # where it was born
        self.beside: int | None = None  # the track it was born beside, maybe split off from

    @property
    def x(self) -> np.ndarray:
        """The state [x, y, ẋ, ẏ] [m, m, m/s, m/s] at time :attr:`t` (a copy)."""
        return np.array(self._x)

    @property
    def P(self) -> np.ndarray:
        """The state's covariance (a copy)."""
        return np.array(self._P)

    @property
    def pos(self) -> tuple[float, float]:
        return self._x[0], self._x[1]

    @property
    def vel(self) -> tuple[float, float]:
        return self._x[2], self._x[3]

    @property
    def pos_cov(self) -> Cov2:
        P = self._P
        return P[0][0], P[0][1], P[1][1]

    def predict(self, t: float, q: float) -> None:
        """Move the state to time t [s] (white acceleration of variance q [m²/s⁴])."""
        if t > self.t:
            self._P = _cv_predict(self._x, self._P, t - self.t, q)
            self.t = t

    def correct(self, t: float, z: Sequence[float], R: Any, d: Descriptor | None) -> None:
        """Fold in a detection (z, R) at the state's time t [s] (Kalman update, H = [I 0]);
        R a 2×2 array or (σ_xx, σ_xy, σ_yy)."""
        x, P, z, R = self._x, self._P, _xy(z), _cov2(R)
        a, b, c = P[0][0] + R[0], P[0][1] + R[1], P[1][1] + R[2]
        det = a * c - b * b
        i00, i01, i11 = c / det, -b / det, a / det  # S⁻¹
        K = [(P[k][0] * i00 + P[k][1] * i01, P[k][0] * i01 + P[k][1] * i11) for k in range(4)]
        ex, ey = z[0] - x[0], z[1] - x[1]
        for k in range(4):
            x[k] += K[k][0] * ex + K[k][1] * ey
        new = [
            [P[i][j] - (K[i][0] * P[0][j] + K[i][1] * P[1][j]) for j in range(4)] for i in range(4)
        ]
        for i in range(4):
            for j in range(i):
                new[i][j] = new[j][i] = 0.5 * (new[i][j] + new[j][i])
        self._P = new
        self.last_seen = t
        self.hits += 1
        self.appearance.update(t, d)
        self.seen_state = (t, x[:], [row[:] for row in new])


class MultiTracker:
    """The tracks of everyone in view, in the odometry frame (see the module docstring)."""

    def __init__(self, params: TrackerParams, appearance: AppearanceParams) -> None:
        self.params, self.appearance_params = params, appearance
        self.tracks: list[Track] = []
        self._next_id = 0
        self._q = params.accel_sigma**2
        self._near: dict[tuple[int, int], float] = {}  # (older, younger) id → near since [s]
        self.merged: dict[int, int] = {}  # the last step's {merged track id: kept track id}

    def get(self, track_id: int) -> Track | None:
        for tr in self.tracks:
            if tr.id == track_id:
                return tr
        return None

    def remove(self, track_id: int) -> None:
        self.tracks = [tr for tr in self.tracks if tr.id != track_id]

    def step(
        self,
        t: float,
        detections: Sequence[tuple[Sequence[float], Any, Descriptor | None]],
        viewpoint: tuple[float, float] | None = None,
    ) -> dict[int, int]:
        """Advance to time t [s] with this frame's detections (z, R, descriptor) in the
        odometry frame (z = (x, y) [m]; R a 2×2 array or (σ_xx, σ_xy, σ_yy) [m²]) seen from
        ``viewpoint`` (the camera's (x, y) in that frame; None: no occlusion reasoning);
        returns {track id: detection index} of the matches made, new tracks included."""
        p = self.params
        dets = [(_xy(z), _cov2(R), desc) for z, R, desc in detections]
        tracks = self.tracks
        for tr in tracks:
            tr.predict(t, self._q)
        n, m = len(tracks), len(dets)
        front = [[False] * m for _ in range(n)]  # detection j stands before track i's person
        if viewpoint is not None:
            for i, tr in enumerate(tracks):
                for j, det in enumerate(dets):
                    front[i][j] = _in_front(tr, det, viewpoint, p.front_gap)
        cost = [[math.inf] * m for _ in range(n)]
        app = [[math.nan] * m for _ in range(n)]
        gated: list[list[int]] = [[] for _ in range(n)]
        holders = [0] * m  # how many tracks seen lately gate each detection
        for i, tr in enumerate(tracks):
            (mx, my), (a, b, c) = tr.pos, tr.pos_cov
            for j, ((zx, zy), (ra, rb, rc), desc) in enumerate(dets):
                if front[i][j]:
                    continue
                g = _maha(zx - mx, zy - my, a + ra, b + rb, c + rc)
                if g <= p.gate:
                    gated[i].append(j)
                    holders[j] += t - tr.last_seen <= p.motion_trust_time
                    app[i][j] = d = tr.appearance.distance(desc)
                    unknown = d != d  # NaN
                    cost[i][j] = (
                        g / p.gate
                        + p.appearance_weight * (p.appearance_unknown if unknown else d)
                        + (0.0 if tr.confirmed else p.tentative_penalty)
                    )
        for i, tr in enumerate(tracks):
            if not tr.confirmed or tr.appearance.samples < p.appearance_min_samples:
                continue
            recent = t - tr.last_seen <= p.motion_trust_time
            for j in gated[i]:
                if app[i][j] > p.appearance_gate:  # False for NaN: unknown never refuses
                    sure = recent and len(gated[i]) == 1 and holders[j] <= 1
                    if not sure:
                        cost[i][j] = math.inf
        matches: dict[int, int] = {}
        rows = [i for i in range(n) if gated[i]]
        if len(rows) == 1 or m == 1:  # the least allowed entry, without numpy
            best = min(((cost[i][j], i, j) for i in rows for j in range(m)), default=None)
            if best is not None and best[0] < math.inf:
                matches[best[1]] = best[2]
        elif rows:
            for r, j in associate(np.array([cost[i] for i in rows])):
                matches[rows[r]] = j
        taken = set(matches.values())
        # the gate missed (a body's detected centre jumps when it turns or is cut by the image
        # border): a confirmed track left without a detection takes the nearest one within
        # body_gap that its appearance does not refuse, its error widened by the distance
        inflate: dict[int, float] = {}
        near = sorted(
            (math.hypot(dets[j][0][0] - tracks[i].pos[0], dets[j][0][1] - tracks[i].pos[1]), i, j)
            for i in range(n) if i not in matches and tracks[i].confirmed
            for j in range(m) if j not in taken
        )  # fmt: skip
        for d, i, j in near:
            if d > p.body_gap or i in matches or j in taken or front[i][j]:
                continue
            a = app[i][j] if app[i][j] == app[i][j] else tracks[i].appearance.distance(dets[j][2])
            if tracks[i].appearance.samples >= p.appearance_min_samples and a > p.appearance_gate:
                continue
            matches[i], inflate[i] = j, d * d
            taken.add(j)
        free = [j for j in range(m) if j not in taken]
        seen: dict[int, _Det] = {}  # track id → its detection of this frame
        for i, j in matches.items():
            tr = tracks[i]
            z, R, desc = dets[j]
            if i in inflate:
                ra, rb, rc = dets[j][1]
                R = (ra + inflate[i], rb, rc + inflate[i])
            tr.correct(t, z, R, desc)
            seen[tr.id] = (z, R, desc)
            if tr.hits >= p.min_hits:
                tr.confirmed = True
        out = {tracks[i].id: j for i, j in matches.items()}
        index = {tr.id: i for i, tr in enumerate(tracks)}
        # (older, part born beside it): the part took a detection that the older one, left
        # without, gates and predicts within merge_gap (where no one else can stand)
        shared = set()
        for i, j in matches.items():
            parent = tracks[i].beside
            k = -1 if parent is None else index.get(parent, -1)
            if k < 0 or k in matches or not tracks[k].confirmed or j not in gated[k]:
                continue
            if math.dist(tracks[k].pos, dets[j][0]) < p.merge_gap:
                shared.add((tracks[k].id, tracks[i].id))
        self.merged = self._merge(t, seen, shared)
        for gone, kept in self.merged.items():
            j = out.pop(gone, None)
            if j is not None and kept not in out:
                out[kept] = j
        self.tracks = [
            tr
            for tr in self.tracks
            if t - tr.last_seen <= (p.max_coast if tr.confirmed else p.tentative_coast)
        ]
        confirmed = [tr for tr in self.tracks if tr.confirmed]
        for j in free:
            z, R, desc = dets[j]
            if any(
                math.hypot(z[0] - tr.pos[0], z[1] - tr.pos[1]) < p.body_gap
                and not (viewpoint is not None and _in_front(tr, dets[j], viewpoint, p.front_gap))
                for tr in confirmed
            ):
                continue  # someone's second detection: no new person there (unless in front)
            born = Track(self._next_id, t, z, R, desc, self.params, self.appearance_params)
            born.beside = _beside(t, z, confirmed, viewpoint, p)
            self.tracks.append(born)
            out[self._next_id] = j
            self._next_id += 1
        return out

    def _merge(
        self, t: float, seen: dict[int, _Det], shared: set[tuple[int, int]]
    ) -> dict[int, int]:
        """Merge each track that has stayed within ``merge_gap`` of an older confirmed one,
        both seen lately, for ``merge_time``: two people's centres are never that near, so it
        is one person seen twice (a body split into two detections grows a second track,
        which then takes the person's detections in turn with the first and starves it).
        The older track keeps its id, history and appearance and takes the younger one's
        detection of this frame if it had none. A track born beside an older one at the same
        range (:func:`_beside`) may be a part of that person split off, which then takes the
        person's detections while the older coasts (its gate is the wider): for that pair the
        older may have gone unseen up to ``split_coast`` if the part was born no earlier
        than that before the older was last seen (it split off as the older began to starve:
        someone who has walked at the person's shoulder for a while is not a part of them),
        and a detection that the part took where the older one predicts it (``shared``: in
        its gate and within ``merge_gap``) counts as near; neither holds when their
        appearances tell them apart. Returns {merged id: kept id}."""
        p = self.params
        recent = [tr for tr in self.tracks if t - tr.last_seen <= p.motion_trust_time]
        parents = {tr.beside for tr in recent if tr.beside is not None}
        recent += [
            tr
            for tr in self.tracks
            if tr.id in parents and p.motion_trust_time < t - tr.last_seen <= p.split_coast
        ]
        recent.sort(key=lambda tr: (tr.born, tr.id))
        near: dict[tuple[int, int], float] = {}
        merged: dict[int, int] = {}
        for k, old in enumerate(recent):
            if not old.confirmed or old.id in merged:
                continue
            stale = t - old.last_seen > p.motion_trust_time  # coasting: its split-off parts only
            for young in recent[k + 1 :]:
                if young.id in merged:
                    continue
                if stale and not (
                    young.beside == old.id
                    and young.born >= old.last_seen - p.split_coast  # split off as it starved
                ):
                    continue
                apart = math.dist(old.pos, young.pos) >= p.merge_gap
                if apart and (old.id, young.id) not in shared:
                    continue
                if (stale or apart) and _unlike(old, young, p):  # the split-part rule's pairs
                    continue
                key = (old.id, young.id)
                near[key] = since = self._near.get(key, t)
                if t - since < p.merge_time:
                    continue
                merged[young.id] = old.id
                if young.id in seen and old.id not in seen:
                    z, R, desc = seen[young.id]
                    old.correct(t, z, R, desc)
                    seen[old.id] = seen[young.id]
        self._near = near
        if merged:
            self.tracks = [tr for tr in self.tracks if tr.id not in merged]
        return merged


def _unlike(a: Track, b: Track, p: TrackerParams) -> bool:
    """Whether two tracks' appearances, both known from enough views, tell them apart."""
    if min(a.appearance.samples, b.appearance.samples) < p.appearance_min_samples:
        return False
    return bool(a.appearance.distance(b.appearance.descriptor) > p.appearance_gate)


def _beside(
    t: float,
    z: tuple[float, float],
    confirmed: Sequence[Track],
    viewpoint: tuple[float, float] | None,
    p: TrackerParams,
) -> int | None:
    """The id of the nearest confirmed track seen at time t [s] within ``split_reach`` of a
    new track's first position ``z`` and at the same range from ``viewpoint`` (within
    ``front_gap``; None: no range test), or None: the new track may be a part of that
    person (a body the detector split in two side by side), or someone at their shoulder."""
    best, best_d = None, p.split_reach
    for tr in confirmed:
        if tr.last_seen != t:
            continue
        d = math.hypot(z[0] - tr.pos[0], z[1] - tr.pos[1])
        if d > best_d:
            continue
        if viewpoint is not None:
            rz = math.hypot(z[0] - viewpoint[0], z[1] - viewpoint[1])
            rt = math.hypot(tr.pos[0] - viewpoint[0], tr.pos[1] - viewpoint[1])
            if abs(rz - rt) > p.front_gap:
                continue
        best, best_d = tr.id, d
    return best


def _in_front(tr: Track, det: _Det, o: tuple[float, float], front_gap: float) -> bool:
    """Whether detection ``det`` stands before track ``tr``'s predicted person, seen from
    ``o``: nearer along the prediction's line of sight by more than ``front_gap`` plus 2 σ of
    the prediction and of the detection along it. A person does not jump that far towards
    the camera between two frames; someone stepping between the camera and them does (a
    passer-by, a look-alike crossing close in front), and hides them."""
    (px, py), (zx, zy) = tr.pos, det[0]
    dx, dy = px - o[0], py - o[1]
    r = math.hypot(dx, dy)
    if r < 1e-9:
        return False
    ux, uy = dx / r, dy / r
    gap = r - ((zx - o[0]) * ux + (zy - o[1]) * uy)  # along the line of sight
    if gap <= front_gap:
        return False
    a, b, c = tr.pos_cov
    ra, rb, rc = det[1]
    var = (a + ra) * ux * ux + 2.0 * (b + rb) * ux * uy + (c + rc) * uy * uy
    return gap > front_gap + 2.0 * math.sqrt(max(var, 0.0))


def _cv_predict(x: list[float], P: list[list[float]], dt: float, q: float) -> list[list[float]]:
    """The constant-velocity prediction over dt [s]: x ← F·x (in place) and the returned
    F·P·Fᵀ + Q, F = [[I, dt·I], [0, I]], Q white acceleration of variance q [m²/s⁴]."""
    x[0] += dt * x[2]
    x[1] += dt * x[3]
    FP = [[P[i][k] + dt * P[i + 2][k] for k in range(4)] for i in (0, 1)] + [P[2][:], P[3][:]]
    for row in FP:
        row[0] += dt * row[2]
        row[1] += dt * row[3]
    g2, g3, g4 = dt * dt * q, 0.5 * dt**3 * q, 0.25 * dt**4 * q
    for i, j, g in ((0, 0, g4), (1, 1, g4), (0, 2, g3), (1, 3, g3), (2, 0, g3), (3, 1, g3),
                    (2, 2, g2), (3, 3, g2)):  # fmt: skip
        FP[i][j] += g
    return FP


def _xy(z: Sequence[float]) -> tuple[float, float]:
    return float(z[0]), float(z[1])


def _cov2(R: Any) -> Cov2:
    if isinstance(R, tuple) and len(R) == 3:
        return float(R[0]), float(R[1]), float(R[2])
    R = np.asarray(R, dtype=float)
    return float(R[0, 0]), float(0.5 * (R[0, 1] + R[1, 0])), float(R[1, 1])


def _max_eig(a: float, b: float, c: float) -> float:
    """The larger eigenvalue of [[a, b], [b, c]]."""
    return 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)


# --------------------------------------------------------------------------- identity
class _Lost:
    """What is remembered of a lost target: its state when last seen and its appearance."""

    def __init__(
        self, tr: Track, lookalikes: list[Track], q: float, identity: IdentityParams
    ) -> None:
        self.t0 = tr.last_seen
        self.lookalikes = lookalikes  # seen with the target lately, looking like it
        self.chains = _chains(lookalikes, identity)  # the fewest look-alike people they can be
        self.distinct: dict[int, set[int]] = {}  # candidate → look-alikes seen at the same time
        self.together: dict[int, set[int]] = {}  # candidate → new tracks seen beside it
        self.seen = tr.seen_state
        t, x, P = tr.seen_state
        self.p0, self.P0 = (x[0], x[1]), (P[0][0], P[0][1], P[1][1])
        self.t, self.x, self.P, self.q = t, x[:], [row[:] for row in P], q  # its motion, carried on
        self.appearance = tr.appearance.copy()
        self.excluded: set[int] = set()  # seen where the target could not have been
        self.contested: set[int] = set()  # could not be told from another candidate
        self.since: dict[int, float] = {}  # when each candidate began to match

    def forget(self, live: set[int]) -> None:
        """Drop what is known of tracks that are gone (ids are never reused), so that a
        target lost for good among passers-by keeps no record of each of them."""
        self.excluded &= live
        self.contested &= live
        for tid in [tid for tid in self.distinct if tid not in live]:
            del self.distinct[tid]
        for tid in [tid for tid in self.together if tid not in live]:
            del self.together[tid]

    def predict(self, t: float) -> None:
        """Carry the target's last motion on to time t [s]."""
        if t > self.t:
            self.P = _cv_predict(self.x, self.P, t - self.t, self.q)
            self.t = t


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
        self._lookalikes: dict[int, tuple[Track, float]] = {}  # seen with the target, when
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
        self._lookalikes = {}

    def reset(self) -> None:
        """Forget the target: the next frames choose one as at the start."""
        self._target, self._lost, self._ambiguous = None, None, False
        self._lookalikes = {}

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
        floor = self.tracker_params.meas_sigma**2
        dets = []
        for ob in observations:  # into the odometry frame: z ← p + Rot·z, C ← Rot·C·Rotᵀ
            z = (px + c * ob.x - s * ob.y, py + s * ob.x + c * ob.y)
            xx, xy, yy = ob.cov
            R = (
                c * c * xx - 2 * c * s * xy + s * s * yy + floor,
                c * s * (xx - yy) + (c * c - s * s) * xy,
                s * s * xx + 2 * c * s * xy + c * c * yy + floor,
            )
            dets.append((z, R, ob.appearance))
        # seen from the robot's position: the camera, a few centimetres ahead of it, sees
        # everyone along nearly the same lines
        self.tracker.step(t, dets, (px, py))
        self._merged(self.tracker.merged)
        state = self._identify(t, (px, py, c, s))
        target = NOT_SEEN
        if state in ("tracking", "coasting"):
            tr = self._target
            x, y = _to_robot(*tr.pos, px, py, c, s)
            target = TargetEstimate(x, y, True, tr.id)
        reports = []
        for k in self.tracker.tracks:
            if not k.confirmed:
                continue
            x, y = _to_robot(*k.pos, px, py, c, s)
            (ux, uy) = k.vel
            vx, vy = c * ux + s * uy, -s * ux + c * uy
            age = t - k.last_seen
            reports.append(
                TrackReport(k.id, x, y, float(vx), float(vy), age, k.id == target.track_id)
            )
        return PeopleFrame(t, target, tuple(reports), state, self._ambiguous)

    def _merged(self, merged: dict[int, int]) -> None:
        """Tracks merged as one person seen twice: the target goes on in the kept track, and
        neither is a look-alike of the target (it was the target itself)."""
        if not merged:
            return
        tr = self._target
        if tr is not None and tr.id in merged:
            self._target = self.tracker.get(merged[tr.id])
        for gone, kept in merged.items():
            self._lookalikes.pop(gone, None)
            if self._target is not None and kept == self._target.id:
                self._lookalikes.pop(kept, None)

    # ----------------------------------------------------------------- the state machine
    def _identify(self, t: float, frame: tuple[float, float, float, float]) -> TargetState:
        tr = self._target
        if tr is None:
            self._choose_first(t, frame)
            return "tracking" if self._target is not None else "acquiring"
        alive = any(k is tr for k in self.tracker.tracks)
        if alive and tr.last_seen == t:
            self._lost, self._ambiguous = None, False
            self._watch_lookalikes(t, tr)
            return "tracking"
        if self._lost is None:  # first frame unseen: remember the target as last seen
            memory = self.identity.lookalike_memory
            recent = [k for k, seen in self._lookalikes.values() if tr.last_seen - seen <= memory]
            self._lost = _Lost(tr, recent, self.tracker_params.accel_sigma**2, self.identity)
        if alive and t - tr.last_seen <= self.identity.coast_valid:
            return "coasting"
        if alive:  # lost: its track is no more, so that nothing its gate, grown with the
            self.tracker.remove(tr.id)  # time unseen, catches can take the target's place
        return "tracking" if self._reidentify(t, frame[:2]) else "lost"

    def _watch_lookalikes(self, t: float, target: Track) -> None:
        """Remember who, seen together with the target, looks like it: the target's
        appearance cannot tell it from them."""
        ip, model = self.identity, target.appearance
        for tr in self.tracker.tracks:
            if tr is target or not tr.confirmed or tr.last_seen != t:
                continue
            if tr.appearance.samples < ip.reid_min_samples:
                continue
            if model.distance(tr.appearance.descriptor) <= ip.reid_appearance:
                self._lookalikes[tr.id] = (tr, t)
        if len(self._lookalikes) > 16:  # keep the most recent
            recent = sorted(self._lookalikes.items(), key=lambda kv: kv[1][1])[-16:]
            self._lookalikes = dict(recent)

    def _choose_first(self, t: float, frame: tuple[float, float, float, float]) -> None:
        ranked = []
        for tr in self.tracker.tracks:
            if not (tr.confirmed and tr.last_seen == t):
                continue
            x, y = _to_robot(*tr.pos, *frame)
            if x > 0 and math.hypot(x, y) <= self.identity.select_range:
                ranked.append((abs(math.atan2(y, x)), tr.id, tr))
        ranked.sort(key=lambda r: (r[0], r[1]))
        margin = self.identity.select_margin
        if ranked and (len(ranked) == 1 or ranked[1][0] - ranked[0][0] >= margin):
            self._target = ranked[0][2]

    def _maybe_lookalike(self, t: float, tr: Track) -> bool:
        """Whether a candidate could be one of the look-alike people seen with the target: for
        one of them it was never seen at the same time as any of their tracks (nor beside
        someone whom their motions tell to be them, :meth:`_pairing`), it was born after their
        last track was last seen, within walking reach of it, and the target's walk does not
        explain it far better (:meth:`_walked_on`); and it is not explained by the target's
        own motion carried on for a short while (born within ``lookalike_window`` of the loss,
        inside the gate of the target's prediction)."""
        lost, ip = self._lost, self.identity
        assert lost is not None
        distinct = lost.distinct.setdefault(tr.id, set())
        if tr.last_seen == t:
            distinct.update(k.id for k in lost.lookalikes if k.last_seen == t)
        beside = [k for k in map(self.tracker.get, lost.together.get(tr.id, ())) if k is not None]
        for ids, last in lost.chains:  # two seen together are the target and a look-alike:
            if ids & distinct or not _could_become(last, tr, ip):  # their motions may say
                continue  # which is which
            for k in beside:
                if self._pairing(tr, k, last):  # tr the target, k the look-alike
                    distinct.update(ids)
                    lost.excluded.add(k.id)
                    break
                if self._pairing(k, tr, last):  # k the target, tr the look-alike
                    lost.excluded.add(tr.id)
                    return True
            if not ids & distinct and self._walked_on(tr, last):
                distinct.update(ids)  # where the target walked to, not where they could be
        if all(ids & distinct or not _could_become(last, tr, ip) for ids, last in lost.chains):
            return False
        (mx, my, *_), P = lost.x, lost.P
        (zx, zy), (ta, tb, tc) = tr.pos, tr.pos_cov
        ma, mb, mc = P[0][0], P[0][1], P[1][1]
        late = tr.born > lost.t0 + ip.lookalike_window
        return late or _maha(zx - mx, zy - my, ma + ta, mb + tb, mc + tc) > ip.reid_gate

    def _walked_on(self, cand: Track, lookalike: Track) -> bool:
        """Whether the target's walk, carried on from where it was last seen, explains where
        ``cand`` was born far better than the look-alike last seen as ``lookalike`` does:
        by ``motion_margin`` over the larger of two densities for the look-alike, its own
        walk carried on and anywhere within walking reach (uniform over the disk of
        :func:`_within_reach`: after a while unseen, they could be anywhere in it)."""
        lost, ip = self._lost, self.identity
        assert lost is not None
        q = ip.motion_accel_sigma**2
        P = lookalike.seen_state[2]
        dt = cand.born - lookalike.last_seen
        reach = _reach((P[0][0], P[0][1], P[1][1]), cand.first_seen[1], dt, ip)
        anywhere = -math.log(math.pi * reach * reach)
        theirs = max(_walk_loglik(lookalike.seen_state, cand, q), anywhere)
        return _walk_loglik(lost.seen, cand, q) - theirs >= ip.motion_margin

    def _pairing(self, cand: Track, other: Track, lookalike: Track) -> bool:
        """Whether two people seen together, both looking like the target, are by their
        motions the target (``cand``) and the look-alike last seen as ``lookalike``
        (``other``), rather than the other way round: the likelihood of where each was
        first seen, under the target's and the look-alike's walks carried on from where they
        were last seen, favours this pairing by ``motion_margin``."""
        lost, ip = self._lost, self.identity
        assert lost is not None
        if not _could_become(lookalike, other, ip) or other.id in lost.excluded:
            return False
        if other.appearance.samples < ip.reid_min_samples:
            return False
        a = distance(
            lost.appearance.descriptor, other.appearance.descriptor, other.appearance.params
        )
        if not a <= ip.reid_appearance:  # someone else: the pair is not the two of them
            return False
        q = ip.motion_accel_sigma**2
        mine, theirs = lost.seen, lookalike.seen_state
        so = _walk_loglik(mine, cand, q) + _walk_loglik(theirs, other, q)
        swapped = _walk_loglik(theirs, cand, q) + _walk_loglik(mine, other, q)
        return so - swapped >= ip.motion_margin

    def _reidentify(self, t: float, camera: tuple[float, float]) -> bool:
        """Look for the lost target among the tracks born since it was last seen; ``camera``
        is the robot's position (odometry frame)."""
        lost, ip, old = self._lost, self.identity, self._target
        assert lost is not None and old is not None
        lost.forget({tr.id for tr in self.tracker.tracks})
        lost.predict(t)
        soon = t - lost.t0 <= ip.occlusion_window
        now = [  # confirmed people seen now, born since the loss: each is not the other
            tr
            for tr in self.tracker.tracks
            if tr is not old and tr.born > lost.t0 and tr.last_seen == t and tr.confirmed
        ]
        for tr in now:
            lost.together.setdefault(tr.id, set()).update(k.id for k in now if k is not tr)
        plausible: list[tuple[float, int, Track]] = []
        pending = False
        for tr in self.tracker.tracks:
            if tr is old or tr.born <= lost.t0 or tr.id in lost.excluded:
                continue
            if self._maybe_lookalike(t, tr):
                pending = True  # it may be the target, or a look-alike seen before
                continue
            if soon and _hides(tr.pos, (lost.x[0], lost.x[1]), camera, ip.body_radius):
                lost.excluded.add(tr.id)  # stands in front of where the target went on
                continue
            if not _within_reach(lost.p0, lost.P0, tr.pos, tr.pos_cov, t - lost.t0, ip):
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


def _could_become(earlier: Track, later: Track, identity: IdentityParams) -> bool:
    """Whether the person of ``earlier`` could have come back as ``later``: it was born after
    ``earlier`` was last seen (tracks seen at the same time are two people), within walking
    reach (``reid_speed``, with ``reid_gate`` slack) of where ``earlier`` was last seen."""
    if earlier.last_seen >= later.born:
        return False
    _, x, P = earlier.seen_state
    return _within_reach(
        (x[0], x[1]), (P[0][0], P[0][1], P[1][1]), *later.first_seen,
        later.born - earlier.last_seen, identity,
    )  # fmt: skip


def _walk_loglik(seen: tuple[float, list[float], list[list[float]]], tr: Track, q: float) -> float:
    """The log-density [1/m²] that a person last seen in state ``seen`` (t, x, P) walked on,
    with white acceleration of variance q [m²/s⁴], to where ``tr`` was born."""
    t0, x, P = seen
    x = x[:]
    P = _cv_predict(x, [row[:] for row in P], max(tr.born - t0, 0.0), q)
    (zx, zy), (a, b, c) = tr.first_seen
    a, b, c = a + P[0][0], b + P[0][1], c + P[1][1]
    det = a * c - b * b
    if not det > 0:
        return -math.inf
    return -0.5 * (_maha(zx - x[0], zy - x[1], a, b, c) + math.log(det)) - math.log(2 * math.pi)


def _within_reach(
    p0: tuple[float, float],
    cov0: Cov2,
    p1: tuple[float, float],
    cov1: Cov2,
    dt: float,
    identity: IdentityParams,
) -> bool:
    """Whether someone seen at ``p0`` can be seen at ``p1`` ``dt`` seconds later [m, s],
    walking at ``reid_speed`` at most, with √``reid_gate`` standard deviations of the two
    positions' covariances (the larger eigenvalue of their sum) as slack."""
    return math.dist(p0, p1) <= _reach(cov0, cov1, dt, identity)


def _reach(cov0: Cov2, cov1: Cov2, dt: float, identity: IdentityParams) -> float:
    """[m] how far someone walks in ``dt`` [s] at ``reid_speed``, with √``reid_gate``
    standard deviations of two positions' covariances (the larger eigenvalue of their sum)
    as slack."""
    sigma2 = _max_eig(cov0[0] + cov1[0], cov0[1] + cov1[1], cov0[2] + cov1[2])
    return identity.reid_speed * dt + math.sqrt(identity.reid_gate * sigma2)


def _chains(tracks: Sequence[Track], identity: IdentityParams) -> list[tuple[set[int], Track]]:
    """The look-alike tracks grouped into as few people as can explain them: a track may be
    the same person as an earlier one that was last seen before it was born, if that person
    could have walked (at ``reid_speed``, with ``reid_gate`` slack) from where the earlier
    was last seen to where it was born. A look-alike who crosses again and again comes back as
    a new track each time: these are one person, not one more to tell the target from each
    time. Grouped greedily (each track continues the latest-ended group it can), which never
    gives fewer groups than the truth allows, so no look-alike is forgotten. Returns each
    group's track ids and its latest track."""
    chains: list[tuple[set[int], Track]] = []  # the ids of a group, its latest track
    for tr in sorted(tracks, key=lambda k: (k.born, k.id)):
        best = None
        for k, (_, last) in enumerate(chains):
            if _could_become(last, tr, identity) and (
                best is None or last.last_seen > chains[best][1].last_seen
            ):
                best = k
        if best is None:
            chains.append(({tr.id}, tr))
        else:
            chains[best][0].add(tr.id)
            chains[best] = (chains[best][0], tr)
    return chains


def _hides(
    front: tuple[float, float],
    back: tuple[float, float],
    camera: tuple[float, float],
    body_radius: float,
) -> bool:
    """Whether a person at ``front`` stands before one at ``back`` (nearer the camera by more
    than ``body_radius``: one at about the same range stands beside them, or is them) and
    their bodies (half width ``body_radius``) overlap in the image."""
    fx, fy, bx, by = (
        front[0] - camera[0],
        front[1] - camera[1],
        back[0] - camera[0],
        back[1] - camera[1],
    )
    rf, rb = math.hypot(fx, fy), math.hypot(bx, by)
    if not (0 < rf < rb - body_radius):
        return False
    gap = abs(math.remainder(math.atan2(fy, fx) - math.atan2(by, bx), math.tau))
    return gap < math.atan(body_radius / rf) + math.atan(body_radius / rb)


def _to_robot(x: float, y: float, px: float, py: float, c: float, s: float) -> tuple[float, float]:
    dx, dy = float(x) - px, float(y) - py
    return c * dx + s * dy, -s * dx + c * dy


# --------------------------------------------------------------------------- evaluation
class IdentityMetrics:
    """The identity figures of :func:`identity_metrics`, folded one frame at a time
    (:meth:`add`), so that a run of any length is summarised without keeping its frames.

    What it keeps does not grow with the number of frames: a few running figures, a count of
    frames per distinct frame interval (a handful of values at a fixed frame rate; the last
    frame lasts their median, as in :func:`identity_metrics`) and one entry per
    re-acquisition. Times are summed exactly from those counts and rounded once.

    Args:
        radius: [m] how near the estimate must be to a person to be following them.
    """

    def __init__(self, radius: float = 0.5) -> None:
        self.radius = float(radius)
        self.frames = 0
        self.identity_switches = 0
        self.reacquire_times: list[float] = []
        self.not_reacquired = 0
        self.acquire_time: float | None = None
        self._intervals: dict[float, int] = {}  # frame interval [s] → frames
        # frame interval → frames, of the frames on a distractor / on the target / visible
        self._times: tuple[dict[float, int], ...] = ({}, {}, {})
        self._last: tuple[float, bool, bool, bool] | None = None  # t, its three flags
        self._who = -1  # the person followed last (0 the target, j + 1 distractor j)
        self._first_visible: float | None = None  # [s]
        self._rise: float | None = None  # [s] the target visible again, not yet followed

    def add(
        self,
        t: float,
        estimate: tuple[float, float, float],
        target: tuple[float, float],
        others: Sequence[tuple[float, float]],
        target_visible: bool,
    ) -> None:
        """One frame at time t [s] (increasing): the followed (x, y, valid), the target's true
        position and everyone else's (NaN for someone absent; always in the same order), in
        one frame [m]; whether the target could be seen (in view, not hidden)."""
        t = float(t)
        ex, ey, ev = (float(v) for v in estimate)
        dx = [ex - float(target[0])] + [ex - float(p[0]) for p in others]
        dy = [ey - float(target[1])] + [ey - float(p[1]) for p in others]
        d_t, *d_o = np.hypot(dx, dy).tolist()  # numpy's hypot, as the whole-history form
        d_o = [math.inf if d != d else d for d in d_o]
        nearest = min(range(len(d_o)), key=d_o.__getitem__) if d_o else 0
        d_near = d_o[nearest] if d_o else math.inf
        valid = ev > 0.5
        on_target = valid and d_t <= self.radius and d_t <= d_near
        on_other = valid and d_near <= self.radius and d_near < d_t
        visible = bool(target_visible)
        who = 0 if on_target else nearest + 1 if on_other else -1
        if who >= 0:
            if self._who >= 0 and who != self._who:
                self.identity_switches += 1
            self._who = who
        if visible and self._first_visible is None:
            self._first_visible = t
        if on_target and self.acquire_time is None and self._first_visible is not None:
            self.acquire_time = t - self._first_visible
        last = self._last
        if last is not None:
            dt = t - last[0]
            self._intervals[dt] = self._intervals.get(dt, 0) + 1
            _count(self._times, dt, last[1:])
            if visible and not last[3]:  # visible again: until followed or hidden again
                self._rise = t
            elif not visible and self._rise is not None:
                self.not_reacquired += 1
                self._rise = None
        if on_target and self._rise is not None:
            self.reacquire_times.append(t - self._rise)
            self._rise = None
        self._last = (t, on_other, on_target, visible)
        self.frames += 1

    def _median_interval(self) -> float:
        """The median frame interval (numpy's: the mean of the middle two of an even count)."""
        n = sum(self._intervals.values())
        if n == 0:
            return 0.0
        ranks = (n // 2,) if n % 2 else (n // 2 - 1, n // 2)
        values, seen = [], 0
        for dt in sorted(self._intervals):
            seen += self._intervals[dt]
            while len(values) < len(ranks) and ranks[len(values)] < seen:
                values.append(dt)
        return values[0] if n % 2 else (values[0] + values[1]) / 2

    def result(self) -> dict[str, float | int | list[float] | None]:
        """The figures so far, as :func:`identity_metrics` returns them."""
        if self._last is None:
            return {
                "wrong_follow_time": 0.0, "identity_switches": 0, "reacquire_times": [],
                "not_reacquired": 0, "acquire_time": None, "followed_time": 0.0,
                "visible_time": 0.0,
            }  # fmt: skip
        t, *flags = self._last
        times = tuple(dict(c) for c in self._times)
        _count(times, (t + self._median_interval()) - t, flags)  # the last frame
        wrong, followed, visible = (
            float(sum((Fraction(dt) * n for dt, n in c.items()), Fraction(0))) for c in times
        )
        return {
            "wrong_follow_time": wrong,
            "identity_switches": self.identity_switches,
            "reacquire_times": list(self.reacquire_times),
            "not_reacquired": self.not_reacquired + (self._rise is not None),
            "acquire_time": self.acquire_time,
            "followed_time": followed,
            "visible_time": visible,
        }


def _count(times: tuple[dict[float, int], ...], dt: float, flags: Sequence[bool]) -> None:
    """One frame of length dt [s] in the counts of the flags it has."""
    for flag, counts in zip(flags, times, strict=True):
        if flag:
            counts[dt] = counts.get(dt, 0) + 1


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
    (the last one as long as the median frame). A run folds its frames into
    :class:`IdentityMetrics` instead, as this does.
    """
    t = np.asarray(t, dtype=float)
    est = np.asarray(estimate, dtype=float).reshape(-1, 3)
    tgt = np.asarray(target, dtype=float).reshape(-1, 2)
    n = len(t)
    dis = np.asarray(distractors, dtype=float)
    dis = dis.reshape(n, -1, 2) if dis.size else np.zeros((n, 0, 2))
    vis = np.asarray(target_visible, dtype=bool)
    if not (len(est) == len(tgt) == len(vis) == n):
        raise ValueError("identity_metrics: t, estimate, target, target_visible differ in length")
    acc = IdentityMetrics(radius)
    for i in range(n):
        acc.add(float(t[i]), est[i].tolist(), tgt[i].tolist(), dis[i].tolist(), bool(vis[i]))
    return acc.result()
