"""Tracking people and keeping the followed one's identity (perception.people).

Scripted scenes on the analytic multi-person perception with known ground truth: people walk
between keyframes (world frame), the robot's pose is scripted, and the identity metrics are
computed from the true positions (identity_metrics). Unit truths are written out by hand: the
Mahalanobis distance of a 2×2 case, the Kalman gain of equal variances, an assignment where the
greedy choice is not the optimal one, brute-force enumeration of assignments, the stereo error
model's σ_Z = Z²σ_d/(f·B), OpenCV's own histogram comparison.
"""

from __future__ import annotations

import itertools
import math
import pickle
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from stereotrack.perception.model import StereoErrorModel
from stereotrack.perception.people.analytic import (
    AnalyticPeople,
    AnalyticPeopleParams,
    Clothing,
)
from stereotrack.perception.people.appearance import (
    AppearanceModel,
    AppearanceParams,
    Descriptor,
    bhattacharyya,
    describe,
    distance,
)
from stereotrack.perception.people.track import (
    IdentityMetrics,
    IdentityParams,
    MultiTracker,
    Observation,
    PeopleFrame,
    PeopleTracker,
    Track,
    TrackerParams,
    associate,
    identity_metrics,
    mahalanobis2,
)

RATE = 30.0  # [Hz] camera frames
# the simulator's default camera: 320×240, vertical field of view 45°, baseline 0.12 m
FOCAL = 0.5 * 240 / math.tan(math.radians(22.5))
CAMERA = StereoErrorModel(focal_px=FOCAL, baseline=0.12)
HFOV = 2.0 * math.atan(160 / FOCAL)
RED = Clothing(upper=(0.0, 0.8, 0.7), lower=(0.62, 0.6, 0.3))
GREEN = Clothing(upper=(0.33, 0.7, 0.6), lower=(0.08, 0.5, 0.5))
BLUE = Clothing(upper=(0.6, 0.8, 0.7), lower=(0.0, 0.05, 0.2))


# --------------------------------------------------------------------------- scripted scenes
@dataclass
class Walk:
    """A person moving linearly between keyframes (t [s], x [m], y [m]) in the world frame;
    present from the first keyframe to the last."""

    keys: list[tuple[float, float, float]]

    def at(self, t: float) -> tuple[float, float] | None:
        ts = [k[0] for k in self.keys]
        if t < ts[0] - 1e-9 or t > ts[-1] + 1e-9:
            return None
        return (
            float(np.interp(t, ts, [k[1] for k in self.keys])),
            float(np.interp(t, ts, [k[2] for k in self.keys])),
        )


def still(x: float, y: float, t_end: float = 1e3) -> Walk:
    return Walk([(0.0, x, y), (t_end, x, y)])


@dataclass
class Scene:
    t: np.ndarray
    est: np.ndarray  # (n, 3) followed x, y, valid (robot frame)
    target: np.ndarray  # (n, 2) true target, robot frame
    others: np.ndarray  # (n, k, 2) true distractors, robot frame (NaN when absent)
    visible: np.ndarray  # (n,) the target could be seen
    frames: list[PeopleFrame]
    truth: list[dict[int, tuple[float, float]]]  # per frame: id -> robot-frame position

    def metrics(self) -> dict:
        return identity_metrics(self.t, self.est, self.target, self.others, self.visible)

    def after(self, t0: float) -> np.ndarray:
        return self.t >= t0 - 1e-9


def to_robot(p: tuple[float, float], pose: tuple[float, float, float]) -> tuple[float, float]:
    dx, dy = p[0] - pose[0], p[1] - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return c * dx + s * dy, -s * dx + c * dy


def simulate(
    walks: dict[int, Walk],
    duration: float,
    *,
    seed: int = 0,
    robot=None,
    people: AnalyticPeopleParams | None = None,
    clothes: dict[int, Clothing] | None = None,
    events: tuple = (),
    tracker: TrackerParams | None = None,
    identity: IdentityParams | None = None,
) -> Scene:
    """Run the analytic perception and the tracker on a scripted scene; person 0 is the
    target. ``events``: (t [s], callable(perception)) applied before that frame."""
    perceive = AnalyticPeople(
        people or AnalyticPeopleParams(), CAMERA, HFOV, np.random.default_rng(seed), target_id=0
    )
    for pid, c in (clothes or {}).items():
        perceive.dress(pid, c)
    pt = PeopleTracker(tracker, identity)
    others = sorted(p for p in walks if p != 0)
    n = round(duration * RATE)
    out = {
        "t": np.arange(n) / RATE,
        "est": np.zeros((n, 3)),
        "target": np.full((n, 2), np.nan),
        "others": np.full((n, len(others), 2), np.nan),
        "visible": np.zeros(n, dtype=bool),
    }
    frames, truth = [], []
    for k in range(n):
        t = k / RATE
        for te, apply in events:
            if k == round(te * RATE):
                apply(perceive)
        pose = robot(t) if robot else (0.0, 0.0, 0.0)
        here = {}
        for pid, w in walks.items():
            p = w.at(t)
            if p is not None:
                here[pid] = to_robot(p, pose)
        frame = pt.update(t, perceive([(pid, *xy) for pid, xy in here.items()]), pose)
        frames.append(frame)
        truth.append(here)
        out["est"][k] = frame.target.est()
        if 0 in here:
            out["target"][k] = here[0]
        for i, pid in enumerate(others):
            if pid in here:
                out["others"][k, i] = here[pid]
        out["visible"][k] = 0 in perceive.last_visible
    return Scene(frames=frames, truth=truth, **out)


def assert_kept(scene: Scene, max_reacquire: float = 1.0) -> dict:
    m = scene.metrics()
    assert m["acquire_time"] is not None and m["acquire_time"] <= 0.5, m
    assert m["wrong_follow_time"] == 0.0, m
    assert m["identity_switches"] == 0, m
    assert m["not_reacquired"] == 0, m
    assert all(r <= max_reacquire for r in m["reacquire_times"]), m
    return m


def test_two_people_crossing_between_robot_and_target():
    walks = {
        0: Walk([(0, 2.4, 0.2), (12, 2.4, -0.2)]),
        1: Walk([(2, 1.4, -2.0), (6, 1.4, 2.0)]),  # hides the target near t = 4
        2: Walk([(4, 1.9, 2.0), (8, 1.9, -2.0)]),  # and near t = 6
    }
    s = simulate(walks, 12.0, seed=1)
    assert (~s.visible[s.after(1)]).sum() >= 10  # the target was hidden, twice
    m = assert_kept(s)
    assert m["followed_time"] >= 0.95 * m["visible_time"]


def test_walking_alongside_the_target_for_ten_seconds_with_the_robot_moving():
    def robot(t):  # drives on behind the pair, yawing: its motion is not the people's
        return (0.3 * t, 0.0, 0.25 * math.sin(0.5 * t))

    walks = {
        0: Walk([(0, 2.3, 0.3), (16, 2.3 + 0.3 * 16, 0.3)]),
        1: Walk(
            [(0, 3.5, -2.2), (2, 3.1, -0.4), (12, 6.1, -0.4), (14, 7.5, -2.5)]
        ),  # alongside, 0.7 m to the right, from t = 2 to 12
    }
    s = simulate(walks, 16.0, seed=2, robot=robot)
    together = s.after(2) & ~s.after(12)
    assert np.nanmax(np.hypot(*(s.target - s.others[:, 0]).T)[together]) < 0.75
    m = assert_kept(s)
    assert m["followed_time"] >= 0.95 * m["visible_time"]
    # everyone's velocity is the ground's, not the robot's: both walk at 0.3 m/s along the
    # world's x while alongside, which the robot's yaw θ rotates into its own frame
    err = []
    for k in range(round(4 * RATE), round(11 * RATE)):
        th = 0.25 * math.sin(0.5 * s.t[k])
        err += [
            (tr.vx - 0.3 * math.cos(th), tr.vy + 0.3 * math.sin(th)) for tr in s.frames[k].tracks
        ]
    assert len(err) > 2 * 6 * RATE
    assert np.mean(err, axis=0) == pytest.approx([0.0, 0.0], abs=0.05)


def test_look_alike_crossing_is_not_followed():
    walks = {
        0: Walk([(0, 2.4, 0.2), (12, 2.4, -0.2)]),
        1: Walk([(2, 1.4, -2.0), (6, 1.4, 2.0)]),
        2: Walk([(4, 1.9, 2.0), (8, 1.9, -2.0)]),
    }
    people = AnalyticPeopleParams(appearance_confusion=1.0)
    s = simulate(walks, 12.0, seed=3, people=people)
    m = assert_kept(s)
    assert m["followed_time"] >= 0.9 * m["visible_time"]


def test_a_look_alike_crossing_again_and_again_is_one_person_not_one_more_each_time():
    # a look-alike crosses in front of the standing target three times, out of view between
    # (a new track each time); the third time it stops in front of it for 2 s, while the
    # target steps 0.8 m to the left, and comes back into view beside the look-alike. Seen at
    # the same time as the one look-alike there has ever been, the target is the target
    x = 1.3
    walks = {
        0: Walk([(0, 2.3, 0.0), (13.5, 2.3, 0.0), (14.5, 2.3, 0.8), (20, 2.3, 0.8)]),
        1: Walk(
            [
                (1, x, -2.0),
                (5, x, 2.0),
                (6, x, 2.0),
                (10, x, -2.0),
                (11, x, -2.0),
                (13, x, 0.0),
                (15, x, 0.0),
                (17, x, -2.0),
            ]
        ),
    }
    people = AnalyticPeopleParams(appearance_confusion=1.0)
    s = simulate(walks, 20.0, seed=16, people=people)
    lookalike_tracks = {
        tr.id
        for f, here in zip(s.frames, s.truth, strict=True)
        for tr in f.tracks
        if 1 in here and math.dist((tr.x, tr.y), here[1]) < 0.3
    }
    assert len(lookalike_tracks) >= 3  # a new track at each crossing
    assert (~s.visible & s.after(13.0) & ~s.after(14.0)).sum() >= 0.9 * RATE  # lost
    m = assert_kept(s)
    assert len(m["reacquire_times"]) >= 3
    assert s.est[s.after(16), 2].all()


def test_a_target_back_where_the_look_alike_could_not_have_walked_is_taken():
    # a look-alike stands beside the target, then leaves the view on the left (last seen at
    # t ≈ 7.0 s, y ≈ 1.1 m); meanwhile someone else walks in front of the target and hides
    # it while it steps 0.9 m to the right, where it is seen again at t ≈ 7.4 s: 2 m from
    # where the look-alike was last seen 0.4 s before, farther than anyone walks, so it is
    # the target (without that, held for good: the look-alike is never seen with it again)
    walks = {
        0: Walk([(0, 2.3, 0.0), (6, 2.3, 0.0), (7, 2.3, -0.9), (14, 2.3, -0.9)]),
        1: Walk([(0, 2.0, 1.6), (1.5, 2.0, 0.6), (6.5, 2.0, 0.6), (7.3, 2.0, 1.6), (14, 2.0, 1.6)]),
        2: Walk([(5.0, 1.3, 0.9), (5.5, 1.3, 0.3), (7.0, 1.3, -0.55), (9.0, 1.3, -2.5)]),
    }
    s = simulate(walks, 14.0, seed=21, clothes={0: RED, 1: RED, 2: GREEN})
    assert (~s.visible & s.after(5.6) & ~s.after(7.3)).sum() >= 1.5 * RATE  # lost a while
    m = assert_kept(s, max_reacquire=0.5)
    assert len(m["reacquire_times"]) == 1
    assert s.est[s.after(8), 2].all()


def _hidden_pair(target: Walk, margin: float | None = None) -> Scene:
    """The target (RED) and a look-alike standing at (2.2, 0.55) are both hidden for about a
    second by someone (GREEN) who stops 0.8 m in front of the robot, then walks on; the
    look-alike's track ends while hidden, so both come back as new tracks, seen together."""
    walks = {
        0: target,
        1: still(2.2, 0.55),
        2: Walk([(1.0, 0.8, -1.2), (2.0, 0.8, 0.15), (2.8, 0.8, 0.15), (3.8, 0.8, 1.8)]),
    }
    ident = IdentityParams() if margin is None else IdentityParams(motion_margin=margin)
    return simulate(walks, 6.0, seed=3, clothes={0: RED, 1: RED, 2: GREEN}, identity=ident)


def test_two_look_alikes_seen_again_together_are_told_apart_by_their_motions():
    # the target walks away at 1 m/s and is seen again 1.1 s after it was lost (later than
    # the look-alike window), 1.1 m on, while the look-alike reappears where it stood: the
    # two pairings' motion likelihoods differ by far more than the margin, so the target is
    # taken; without the pairing (margin ∞) it is held for good (either could be the target)
    target = Walk([(0, 1.2, 0.0), (8, 9.2, 0.0)])
    s = _hidden_pair(target)
    assert (~s.visible & s.after(1.8) & ~s.after(2.8)).sum() >= 0.9 * RATE
    m = assert_kept(s)
    assert len(m["reacquire_times"]) == 1
    assert s.est[s.after(3.6) & ~s.after(4.7), 2].all()  # until it walks out of range
    held = _hidden_pair(target, margin=1e9).metrics()
    assert held["not_reacquired"] == 1 and held["wrong_follow_time"] == 0.0, held


def test_two_look_alikes_whose_motions_cannot_tell_them_apart_are_held():
    # the same, but the target stands still 0.55 m from the look-alike: after a second
    # unseen either could have walked to where the other is seen, so nobody is taken
    s = _hidden_pair(still(2.2, 0.0))
    m = s.metrics()
    assert m["wrong_follow_time"] == 0.0 and m["identity_switches"] == 0, m
    assert not s.est[s.after(3.2), 2].any()


def _lookalike_gone(hidden_at: float, margin: float | None = None) -> Scene:
    """A look-alike (RED, like the target) stands beside the target, then walks out of view
    on the left (last seen at t ≈ 2 s) and stays away; from ``hidden_at`` someone (GREEN)
    stops 0.8 m in front of the robot and hides the target, who walks on away from the robot
    at 0.3 m/s, for about 1.2 s."""
    walks = {
        0: Walk([(0, 1.2, 0.0), (14, 5.4, 0.0)]),
        1: Walk([(0, 2.2, 0.55), (1.5, 2.2, 0.55), (3.0, 2.2, 3.0), (14, 2.2, 3.0)]),
        2: Walk([(hidden_at - 0.8, 0.8, -1.2), (hidden_at + 0.2, 0.8, 0.05),
                 (hidden_at + 1.1, 0.8, 0.05), (hidden_at + 1.9, 0.8, 1.6)]),
    }  # fmt: skip
    ident = IdentityParams() if margin is None else IdentityParams(motion_margin=margin)
    return simulate(walks, 13.0, seed=8, clothes={0: RED, 1: RED, 2: GREEN}, identity=ident)


def test_a_target_seen_where_it_walked_to_is_taken_when_the_look_alike_is_long_gone():
    # hidden 1.2 s, seen again where its walk carried on (later than the look-alike window);
    # the look-alike, unseen for 8 s, could be anywhere within 12 m: the target's walk
    # explains the new track far better (more than 100 to 1), so it is taken; without that
    # rule (margin ∞) it is held for good (the look-alike could have walked there)
    s = _lookalike_gone(9.8)
    assert (~s.visible & s.after(9.8) & ~s.after(10.9)).sum() >= RATE
    m = assert_kept(s)
    assert len(m["reacquire_times"]) == 1
    held = _lookalike_gone(9.8, margin=1e9).metrics()
    assert held["not_reacquired"] == 1 and held["wrong_follow_time"] == 0.0, held


def test_a_target_seen_again_soon_after_the_look_alike_left_is_held():
    # the same 1.2 s hiding 2 s after the look-alike left the view: it could be within 4 m,
    # where the target reappears, and nothing tells them apart: held, nobody followed
    s = _lookalike_gone(3.8)
    m = s.metrics()
    assert m["wrong_follow_time"] == 0.0 and m["identity_switches"] == 0, m
    assert not s.est[s.after(5.5), 2].any()


def test_who_hides_whom_by_hand():
    from stereotrack.perception.people.track import _hides

    cam, r = (0.0, 0.0), 0.25
    # 1 m in front, on the same line of sight: hides; 0.1 m nearer (beside, or the same
    # person measured a little nearer): does not; behind: does not
    assert _hides((1.5, 0.0), (2.5, 0.0), cam, r)
    assert not _hides((2.4, 0.0), (2.5, 0.0), cam, r)
    assert not _hides((3.0, 0.0), (2.5, 0.0), cam, r)
    # bodies overlap in the image while the bearings differ by less than
    # atan(r/1.5) + atan(r/2.5) = 0.264 rad
    assert _hides((1.5 * math.cos(0.25), 1.5 * math.sin(0.25)), (2.5, 0.0), cam, r)
    assert not _hides((1.5 * math.cos(0.28), 1.5 * math.sin(0.28)), (2.5, 0.0), cam, r)


def test_look_alike_tracks_are_grouped_into_the_fewest_people_who_can_explain_them():
    from stereotrack.perception.people.track import _chains

    p, ap = TrackerParams(), AppearanceParams()
    R = (0.01, 0.0, 0.01)

    def seen(tid, born, end, start, stop):  # a track from `start` [m] at `born` to `stop`
        tr = Track(tid, born, start, R, None, p, ap)
        tr.predict(end, 0.0)
        tr.correct(end, stop, R, None)
        return tr

    ident = IdentityParams(reid_speed=1.5, reid_gate=9.21)
    a = seen(1, 0.0, 2.0, (1.0, -1.0), (1.0, 1.0))
    b = seen(2, 4.0, 6.0, (1.0, 1.2), (1.0, -1.0))  # 0.2 m from a's end, 2 s later: a again
    c = seen(3, 5.0, 7.0, (3.0, 0.0), (3.0, 0.5))  # in view with b: someone else
    far = seen(4, 6.5, 8.0, (9.0, 0.0), (9.0, 1.0))  # 6 m from b's end 0.5 s later: not b
    assert [ids for ids, _ in _chains([a, b], ident)] == [{1, 2}]
    assert sorted(sorted(ids) for ids, _ in _chains([a, b, c], ident)) == [[1, 2], [3]]
    assert sorted(sorted(ids) for ids, _ in _chains([b, far], ident)) == [[2], [4]]


def test_look_alike_where_the_target_could_not_be_is_never_taken():
    # the target leaves on the left; a look-alike walks in on the right while it is away
    walks = {
        0: Walk([(0, 2.3, 0.0), (2, 2.3, 2.4), (6, 2.3, 2.4), (8, 2.3, 0.0), (12, 2.3, 0.0)]),
        1: Walk([(1.5, 2.0, -1.6), (3, 2.0, -0.5), (12, 2.0, -0.5)]),
    }  # in view from t ≈ 2.2, 2.5 m from where the target left the view 1 s before
    people = AnalyticPeopleParams(appearance_confusion=1.0)
    s = simulate(walks, 12.0, seed=4, people=people)
    away = s.after(2.0) & ~s.after(6.5)
    assert not s.visible[away].any()
    assert not s.est[away, 2].any()  # held, not following the look-alike
    assert_kept(s)


def test_look_alikes_that_cannot_be_told_apart_are_held_not_followed():
    # the target leaves on the left; 5 s later, as it comes back, a look-alike comes into
    # view on the right (both at t ≈ 6): either could be the target, so nobody is followed
    walks = {
        0: Walk([(0, 2.3, 0.0), (2, 2.3, 2.4), (5, 2.3, 2.4), (7, 2.3, 0.3), (12, 2.3, 0.3)]),
        1: Walk([(5, 2.0, -1.8), (7, 2.0, -0.4), (12, 2.0, -0.4)]),
    }
    people = AnalyticPeopleParams(appearance_confusion=1.0)
    s = simulate(walks, 12.0, seed=5, people=people)
    m = s.metrics()
    assert m["wrong_follow_time"] == 0.0 and m["identity_switches"] == 0, m
    late = s.after(8)
    assert not s.est[late, 2].any()
    assert all(f.ambiguous for f in np.array(s.frames)[late])


def test_look_alike_stopping_in_front_of_the_target_is_not_taken():
    # the target stands near the right edge of the view; a look-alike walks in from the right
    # already hiding it (its track is born just after the target was last seen) and stands in
    # front of it for 3 s: it stands where the target is hidden, so it is not the target
    walks = {
        0: still(2.3, -0.9),
        1: Walk(
            [(0, 1.5, -1.6), (1.2, 1.5, -0.59), (4.5, 1.5, -0.59), (6.5, 1.5, 1.0), (8, 1.5, 1.0)]
        ),
    }
    people = AnalyticPeopleParams(appearance_confusion=1.0)
    s = simulate(walks, 8.0, seed=14, people=people)
    assert (~s.visible & s.after(1.0) & ~s.after(4.5)).sum() >= 3 * RATE
    assert_kept(s)


def test_a_fresh_track_keeps_the_detection_it_predicts_best():
    # a confirmed track at the origin (position variance 0.01 m² after two detections of
    # 0.02 m²) and a tentative one at x = 0.3 m (0.02 m²), both gating a detection at
    # x = 0.3 m: d² = 0.09/0.03 = 3 to the first, 0 to the second; with the tentative penalty
    # 0.2 the second costs 0.2 against 3/9.21 = 0.326: it wins (confirmed-first would not)
    R = 0.02 * np.eye(2)
    mt = _tracker(min_hits=2, appearance_weight=0.0)
    mt.step(0.0, [(np.zeros(2), R, None), (np.array([0.3, 0.0]), R, None)])
    a, b = mt.tracks
    mt.step(0.0, [(np.zeros(2), R, None)])  # a's second hit: confirmed
    assert a.confirmed and not b.confirmed
    assert a.P[0, 0] == pytest.approx(0.01) and b.P[0, 0] == pytest.approx(0.02)
    got = mt.step(0.0, [(np.array([0.3, 0.0]), R, None)])
    assert got == {b.id: 0}


def _split_body(merge_gap: float) -> tuple[list[str], list[int], float]:
    """One person walking at 0.5 m/s, 2 m ahead; at 1 s the detector splits the body for four
    frames (an arm 0.5 m aside, drawn back in), which grows a second track; from then on each
    detection lies 0.2 m to the side, where the second track predicts it better. Returns each
    frame's state, target id, and the largest error of the target's estimate [m]."""
    pt = PeopleTracker(TrackerParams(merge_gap=merge_gap))
    rng = np.random.default_rng(3)
    states, ids, worst = [], [], 0.0
    for k in range(150):
        t = k / RATE
        x, y = 2.0, -0.5 + 0.5 * t
        obs = [Observation.isotropic(x + rng.normal(0, 0.03), y + rng.normal(0, 0.03), 0.05)]
        if 30 <= k < 34:
            obs.append(Observation.isotropic(x, y + (0.5, 0.35, 0.25, 0.2)[k - 30], 0.05))
        elif k >= 34:
            obs = [Observation.isotropic(x, y + 0.2, 0.05)]
        f = pt.update(t, obs)
        states.append(f.state)
        ids.append(f.target.track_id)
        if f.target.valid:
            worst = max(worst, math.hypot(f.target.x - x, f.target.y - y))
    return states, ids, worst


def _passer_in_front(front_gap: float) -> tuple[float, float, set[int]]:
    """The target walks away 1.1–1.4 m ahead of a robot standing still; someone crosses 0.32 m
    in front of them, right to left at 1 m/s, hiding them while less than 0.25 m from the
    line of sight, and so near the camera that they come into view already hiding them, within
    body_gap of the target's track; nothing tells the two apart by appearance (no descriptors).
    Returns the target estimate's nearest approach to the passer-by and largest error [m],
    and the ids the target had."""
    pt = PeopleTracker(TrackerParams(front_gap=front_gap))
    rng = np.random.default_rng(5)
    nearest, worst, ids = math.inf, 0.0, set()
    for k in range(60):
        t = k / RATE
        tx, ty = 1.1 + 0.3 * t, 0.0
        py = -0.6 + 1.0 * t  # the passer-by
        px = tx - 0.32
        obs = []
        if abs(py) < 0.25:  # in view, hiding the target
            obs.append(Observation.isotropic(px + rng.normal(0, 0.02), py, 0.03))
        else:
            obs.append(Observation.isotropic(tx + rng.normal(0, 0.02), ty, 0.03))
        f = pt.update(t, obs)
        if f.target.valid:
            ids.add(f.target.track_id)
            worst = max(worst, math.hypot(f.target.x - tx, f.target.y - ty))
            if abs(py) < 0.25:
                nearest = min(nearest, math.hypot(f.target.x - px, f.target.y - py))
    return nearest, worst, ids


def test_someone_stepping_in_front_of_the_target_does_not_take_its_track():
    # nearer the camera than the target's prediction by 0.32 m, the passer-by is someone in
    # front of the target (front_gap 0.15 m + 2 σ ≈ 0.29 m here), not the target: the
    # target's track coasts behind them and takes the target back when it shows again.
    # Without the rule (a front_gap no one exceeds) the track takes the passer-by, who is
    # within body_gap of it, and is dragged off with them
    nearest, worst, ids = _passer_in_front(front_gap=0.15)
    assert ids == {0} and worst < 0.15 and nearest > 0.25
    nearest, worst, _ = _passer_in_front(front_gap=10.0)
    assert nearest < 0.1 and worst > 0.3


def test_a_person_seen_twice_is_merged_and_stays_the_target():
    # without merging, the second track takes every detection, the target's track starves
    # and is lost, and the second cannot be it (seen at the same time): the person is lost
    states, ids, _ = _split_body(merge_gap=0.0)
    assert states[-1] == "lost" and ids[-1] == -1
    states, ids, worst = _split_body(merge_gap=TrackerParams().merge_gap)
    assert "lost" not in states and set(ids[3:]) == {0}
    assert worst < 0.3  # the detections themselves lie 0.2 m aside


def _parted_body(seed: int, **kw: float) -> tuple[list[str], set[int]]:
    """Rendered follow_circle seed 4 at 29.1–29.7 s, as detections: a person followed 1 m
    ahead by a robot at their speed; black trousers part the near body in two halves 0.5 m
    apart for three frames (the target's track follows the left one), then the right half
    alone, then the whole body 0.25 m right of where the track was (the person turning away).
    The part's track, born beside the target's with the wider gate, takes those detections;
    the target's track coasts and is lost. Returns the states and the target's ids."""
    pt = PeopleTracker(TrackerParams(**kw))
    rng = np.random.default_rng(seed)
    states, ids = [], set()
    for k in range(90):
        t = k / RATE

        def seen(y: float) -> Observation:
            x = 1.0 + rng.normal(0, 0.02)
            return Observation.along_ray(x, y + rng.normal(0, 0.005), 0.045, 0.01)

        if k < 30:
            obs = [seen(0.0)]
        elif k < 33:
            obs = [seen(0.06), seen(-0.44)]
        elif k < 34:
            obs = [seen(-0.45)]
        else:
            obs = [seen(-0.25)]
        f = pt.update(t, obs, (1.0 * t, 0.0, 0.0))
        states.append(f.state)
        ids.add(f.target.track_id)
    return states, ids


def test_a_part_split_off_a_near_body_is_merged_back_into_the_target():
    # the part was born beside the target at its range and takes the detections that the
    # target's track, left without, gates and predicts within merge_gap: it is merged into
    # the target, which goes on; without the rule (split_reach 0) the target is lost
    for seed in range(10):
        states, ids = _parted_body(seed)
        assert "lost" not in states and ids - {-1} == {0}
        states, _ = _parted_body(seed, split_reach=0.0)
        assert states[-1] == "lost"


def _shoulder(seed: int, arrives: int, dressed: bool) -> tuple[bool, bool]:
    """Someone walks at the target's shoulder, 0.55 m aside at the same range, from frame
    ``arrives`` on; from frame 35 the target drifts towards them at 0.5 m/s and at frame 45
    is hidden for 0.5 s, the track's prediction drifting on to within 0.15 m of them.
    ``dressed``: the two look different (else no appearance is known). Returns whether any
    track was merged, and whether the target's estimate went over to them."""
    ap = AppearanceParams()

    def desc(i: int) -> Descriptor | None:
        h = np.full(ap.size, 0.1 / (ap.size - 1))
        h[i] = 0.9
        return Descriptor(h, h) if dressed else None

    pt = PeopleTracker()
    rng = np.random.default_rng(seed)
    merged = taken = False
    for k in range(120):
        t = k / RATE
        x = 1.5 + 0.8 * t
        ty = 0.0 if k < 35 else -0.5 * (min(k, 45) - 35) / RATE
        obs = []
        if not 45 <= k < 60:
            y = ty + rng.normal(0, 0.005)
            obs.append(Observation.along_ray(x + rng.normal(0, 0.02), y, 0.045, 0.01, desc(0)))
        if k >= arrives:
            y = -0.55 + rng.normal(0, 0.005)
            obs.append(Observation.along_ray(x + rng.normal(0, 0.02), y, 0.045, 0.01, desc(5)))
        f = pt.update(t, obs)
        merged |= bool(pt.tracker.merged)
        taken |= f.target.valid and abs(f.target.y + 0.55) < 0.15
    return merged, taken


def test_someone_at_the_targets_shoulder_is_not_merged_while_the_target_is_hidden():
    # born beside the target at its range, as a split-off part would be, but long before the
    # target went unseen: not a part of them, however they look
    for seed in range(6):
        assert _shoulder(seed, arrives=10, dressed=True) == (False, False)
        assert _shoulder(seed, arrives=10, dressed=False) == (False, False)
    # stepping in at the shoulder just before the target is hidden, they could be a part:
    # only their look tells them apart (with none known they are taken for the target, the
    # rule's limit, said in the description of tracker.split_reach)
    for seed in range(6):
        assert _shoulder(seed, arrives=40, dressed=True) == (False, False)
    assert _shoulder(0, arrives=40, dressed=False) == (True, True)


def test_people_side_by_side_are_never_merged():
    # two people walking abreast, centres 0.45 m apart (shoulder to shoulder), with 3 cm of
    # detection noise: two tracks, the same two ids, all along
    mt = _tracker()
    rng = np.random.default_rng(4)
    ids = set()
    for k in range(300):
        t = k / RATE
        dets = [
            (
                (2.0 + 0.8 * t + rng.normal(0, 0.03), y + rng.normal(0, 0.03)),
                (0.0025, 0.0, 0.0025),
                None,
            )
            for y in (0.0, 0.45)
        ]
        mt.step(t, dets)
        assert not mt.merged
        ids |= {tr.id for tr in mt.tracks}
    assert ids == {0, 1} and len(mt.tracks) == 2


def test_without_appearance_motion_bridges_occlusions_but_nobody_is_taken_after_a_loss():
    walks = {
        0: Walk([(0, 2.3, 0.0), (2, 2.3, 2.4), (5, 2.3, 2.4), (7, 2.3, 0.2), (12, 2.3, 0.2)]),
        1: Walk([(0, 1.4, -2.0), (3, 1.4, 2.0)]),  # crosses in front at t ≈ 1.5
        2: still(2.0, -0.6),
    }
    s = simulate(walks, 12.0, seed=15, people=AnalyticPeopleParams(pixels=1))  # no descriptor
    m = s.metrics()
    assert m["wrong_follow_time"] == 0.0 and m["identity_switches"] == 0, m
    assert not s.est[s.after(3), 2].any()  # out of view from t ≈ 1.1, never taken back


def test_select_and_reset():
    walks = {0: still(2.0, 0.0), 1: still(2.2, -0.8)}
    perceive = AnalyticPeople(AnalyticPeopleParams(), CAMERA, HFOV, np.random.default_rng(0), 0)
    pt = PeopleTracker()
    for k in range(5):
        frame = pt.update(k / RATE, perceive([(p, *w.at(0)) for p, w in walks.items()]))
    chosen = frame.target.track_id
    (other,) = [tr.id for tr in frame.tracks if tr.id != chosen]
    assert frame.target.y == pytest.approx(0.0, abs=0.1)
    pt.select(other)
    frame = pt.update(5 / RATE, perceive([(p, *w.at(0)) for p, w in walks.items()]))
    assert frame.target.track_id == other and frame.target.y == pytest.approx(-0.8, abs=0.1)
    with pytest.raises(ValueError, match="no confirmed track"):
        pt.select(99)
    pt.reset()
    frame = pt.update(6 / RATE, perceive([(p, *w.at(0)) for p, w in walks.items()]))
    assert frame.target.track_id == chosen  # chosen again as at the start


def test_target_leaves_the_view_and_comes_back_nearest_person_is_not_taken():
    walks = {
        0: Walk([(0, 2.3, 0.0), (2, 2.3, 2.4), (5, 2.3, 2.4), (7, 2.3, 0.2), (12, 2.3, 0.2)]),
        1: still(2.0, -0.6),  # another person, nearer the axis once the target has gone
        2: still(3.0, -1.2),  # a doorpost-like static detection
        3: Walk([(3, 2.2, 2.4), (4, 2.2, 1.5), (9, 2.2, -2.5)]),  # in where the target left
    }
    clothes = {1: GREEN, 2: BLUE, 3: GREEN}
    s = simulate(walks, 12.0, seed=6, clothes={0: RED, **clothes})
    assert (~s.visible[s.after(2) & ~s.after(5)]).all()
    m = assert_kept(s)
    assert len(m["reacquire_times"]) >= 1


def test_target_stops_while_the_distractor_walks_on():
    walks = {
        0: Walk([(0, 2.0, 0.15), (4, 4.4, 0.15), (12, 4.4, 0.15)]),
        1: Walk([(0, 2.0, -0.45), (9, 7.4, -0.45)]),
    }
    s = simulate(walks, 12.0, seed=7)
    assert_kept(s)

    def mean_velocity(t0, t1, target):
        v = [(tr.vx, tr.vy) for f in s.frames[round(t0 * RATE) : round(t1 * RATE)]
             for tr in f.tracks if tr.is_target is target]  # fmt: skip
        return np.mean(v, axis=0)

    assert mean_velocity(2, 4, False) == pytest.approx([0.6, 0.0], abs=0.1)  # walking on
    assert mean_velocity(2, 4, True) == pytest.approx([0.6, 0.0], abs=0.1)
    assert mean_velocity(6, 12, True) == pytest.approx([0.0, 0.0], abs=0.1)  # stopped


def test_changed_clothes_are_still_followed_by_motion():
    # at t = 5 the target's shirt and trousers take the hues of the person 1 m to its right
    walks = {
        0: Walk([(0, 2.3, 0.3), (10, 2.3, -0.2)]),
        1: Walk([(0, 2.6, -0.7), (10, 2.6, -1.2)]),
    }
    changed = Clothing(upper=GREEN.upper, lower=GREEN.lower)
    s = simulate(
        walks,
        10.0,
        seed=8,
        clothes={0: RED, 1: GREEN},
        events=((5.0, lambda p: p.dress(0, changed)),),
    )
    m = assert_kept(s)
    on = s.after(1)
    assert s.est[on, 2].all()
    ids = {f.target.track_id for f in np.array(s.frames)[on]}
    assert len(ids) == 1  # one track throughout
    assert m["followed_time"] >= 0.98 * m["visible_time"] - 1.0


def test_static_people_stay_static_while_the_robot_turns():
    def robot(t):
        return (0.1 * t, 0.05 * t, 0.35 * math.sin(1.2 * t))

    walks = {0: still(2.3, 0.2), 1: still(3.5, -0.9)}
    s = simulate(walks, 8.0, seed=9, robot=robot)
    v, apparent = [], []
    for k in range(60, len(s.t)):
        for tr in s.frames[k].tracks:
            v.append((tr.vx, tr.vy))
            nearest = min(s.truth[k], key=lambda p: math.dist(s.truth[k][p], (tr.x, tr.y)))
            assert tr.age > 0 or math.dist(s.truth[k][nearest], (tr.x, tr.y)) < 0.2
            # how fast that person moves across the robot's own frame
            apparent.append(np.subtract(s.truth[k][nearest], s.truth[k - 1][nearest]) * RATE)
    v = np.array(v)
    assert np.sqrt(np.mean(np.sum(np.square(apparent), axis=1))) > 0.6
    assert np.sqrt(np.mean(np.sum(v**2, axis=1))) < 0.2  # the stereo noise's, at 3.5 m
    assert np.abs(np.mean(v, axis=0)).max() < 0.05
    assert_kept(s)


def test_first_target_is_the_one_nearest_the_optical_axis_within_range():
    walks = {
        0: still(2.2, 0.1),  # 2.6° off the axis
        1: still(1.2, -0.3),  # nearer, but 14° off
        2: still(4.0, 0.0),  # on the axis, beyond 2.5 m
    }
    s = simulate(walks, 1.0, seed=10)
    assert s.metrics()["acquire_time"] <= 0.2


def test_same_seed_same_output():
    walks = {
        0: Walk([(0, 2.4, 0.2), (6, 2.4, -0.2)]),
        1: Walk([(1, 1.4, -2.0), (5, 1.4, 2.0)]),
    }
    people = AnalyticPeopleParams(appearance_confusion=0.5, miss_p=0.1)
    a = simulate(walks, 6.0, seed=11, people=people)
    b = simulate(walks, 6.0, seed=11, people=people)
    c = simulate(walks, 6.0, seed=12, people=people)
    assert repr(a.frames) == repr(b.frames)
    assert repr(a.frames) != repr(c.frames)


# --------------------------------------------------------------------------- unit truths
def test_mahalanobis_by_hand():
    assert mahalanobis2(np.zeros(2), np.diag([4.0, 1.0]), np.array([2.0, 1.0])) == pytest.approx(
        2.0
    )
    # [[2, 1], [1, 2]]⁻¹ = [[2, −1], [−1, 2]]/3, so (1, 1) gives (2 − 2 + 2)/3
    cov = np.array([[2.0, 1.0], [1.0, 2.0]])
    assert mahalanobis2(np.zeros(2), cov, np.array([1.0, 1.0])) == pytest.approx(2 / 3)
    assert mahalanobis2(np.zeros(2), np.zeros((2, 2)), np.ones(2)) == math.inf


def _tracker(**kw) -> MultiTracker:
    return MultiTracker(TrackerParams(**kw), AppearanceParams())


def test_gate_and_kalman_correction_by_hand():
    # a track at the origin with position variance 0.01 m²; a detection with 0.01 m² at
    # the same time: S = 0.02·I, so the gate d² ≤ 9.21 is |x| ≤ √(0.1842) = 0.4292 m,
    # and the gain is P·S⁻¹ = ½
    R = 0.01 * np.eye(2)
    for x, inside in ((0.42, True), (0.44, False)):
        mt = _tracker()
        mt.step(0.0, [(np.zeros(2), R, None)])
        (tr,) = mt.tracks
        matched = mt.step(0.0, [(np.array([x, 0.0]), R, None)])
        assert (matched.get(tr.id) == 0) is inside
        assert len(mt.tracks) == (1 if inside else 2)
        if inside:
            assert tr.x[:2] == pytest.approx([x / 2, 0.0])
            assert tr.P[0, 0] == pytest.approx(0.005)


def test_prediction_covariance_by_hand():
    p = TrackerParams(accel_sigma=2.0, init_speed_sigma=1.0)
    tr = Track(0, 0.0, np.zeros(2), 0.01 * np.eye(2), None, p, AppearanceParams())
    tr.predict(0.5, p.accel_sigma**2)
    dt, q = 0.5, 4.0
    # P_xx = σ_p² + σ_v²·dt² + q·dt⁴/4, P_xv = σ_v²·dt + q·dt³/2, P_vv = σ_v² + q·dt²
    assert tr.P[0, 0] == pytest.approx(0.01 + dt**2 + q * dt**4 / 4)
    assert tr.P[0, 2] == pytest.approx(dt + q * dt**3 / 2)
    assert tr.P[2, 2] == pytest.approx(1.0 + q * dt**2)


def test_assignment_is_optimal_not_greedy():
    # tracks at x = 0 and x = 1, detections at 0.6 and 1.7, unit covariance: the greedy
    # nearest pair (1 ↔ 0.6, d² = 0.16) would leave 0 ↔ 1.7 (2.89); the optimum is
    # 0 ↔ 0.6 (0.36) and 1 ↔ 1.7 (0.49)
    cost = np.array([[0.36, 2.89], [0.16, 0.49]])
    assert sorted(associate(cost)) == [(0, 0), (1, 1)]
    mt = _tracker(gate=100.0, appearance_weight=0.0)
    R = 0.5 * np.eye(2)  # at the same time, S = P + R = 0.5·I + 0.5·I
    mt.step(0.0, [(np.array([0.0, 0.0]), R, None), (np.array([1.0, 0.0]), R, None)])
    a, b = mt.tracks
    got = mt.step(0.0, [(np.array([1.7, 0.0]), R, None), (np.array([0.6, 0.0]), R, None)])
    assert got[a.id] == 1 and got[b.id] == 0


def test_assignment_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n, m = (int(v) for v in rng.integers(1, 5, size=2))
        cost = rng.random((n, m))
        cost[rng.random((n, m)) < 0.3] = math.inf
        got = associate(cost)
        best = None
        for perm in itertools.permutations(range(max(n, m)), max(n, m)):
            pairs = [
                (i, perm[i]) for i in range(n) if perm[i] < m and math.isfinite(cost[i, perm[i]])
            ]
            key = (-len(pairs), sum(cost[i, j] for i, j in pairs))
            if best is None or key < best:
                best = key
        assert (-len(got), sum(cost[i, j] for i, j in got)) == pytest.approx(best)
        assert len({j for _, j in got}) == len(got)
    assert associate(np.full((2, 2), math.inf)) == []
    assert associate(np.zeros((0, 3))) == []


def _solid(clothing: Clothing, params: AppearanceParams, n: int = 200) -> Descriptor:
    rng = np.random.default_rng(1)
    people = AnalyticPeople(AnalyticPeopleParams(pixels=n), CAMERA, HFOV, rng, 0, params)
    people.dress(0, clothing)
    (ob,) = people([(0, 2.0, 0.0)])
    return ob.appearance


def test_appearance_veto_unless_motion_is_sure():
    params = AppearanceParams()
    red, blue = _solid(RED, params), _solid(BLUE, params)
    R = 0.01 * np.eye(2)
    for gap, matched in ((1 / RATE, True), (0.5, False)):
        mt = _tracker()
        for k in range(10):
            mt.step(k / RATE, [(np.zeros(2), R, red)])
        (tr,) = mt.tracks
        t = 9 / RATE + gap
        got = mt.step(t, [(np.array([0.05, 0.0]), R, blue)])
        assert (tr.id in got and got[tr.id] == 0) is matched
    # seen a moment ago, but a second detection shares its gate: appearance decides
    mt = _tracker()
    for k in range(10):
        mt.step(k / RATE, [(np.zeros(2), R, red)])
    (tr,) = mt.tracks
    got = mt.step(10 / RATE, [(np.array([0.05, 0.0]), R, blue), (np.array([-0.05, 0.0]), R, red)])
    assert got[tr.id] == 1


def test_observation_checks_and_ray_covariance():
    with pytest.raises(ValueError, match="finite"):
        Observation(math.nan, 0.0, (1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="covariance"):
        Observation(1.0, 0.0, (1.0, 2.0, 1.0))
    ob = Observation.along_ray(3.0, 4.0, sigma_range=0.5, sigma_lateral=0.1)
    cov = np.array([[ob.cov[0], ob.cov[1]], [ob.cov[1], ob.cov[2]]])
    ray = np.array([0.6, 0.8])
    assert ray @ cov @ ray == pytest.approx(0.25)
    assert np.array([-0.8, 0.6]) @ cov @ np.array([-0.8, 0.6]) == pytest.approx(0.01)
    pt = PeopleTracker()
    pt.update(1.0, [])
    with pytest.raises(ValueError, match="before"):
        pt.update(0.5, [])
    with pytest.raises(ValueError, match="coast_valid"):
        PeopleTracker(TrackerParams(max_coast=0.2), IdentityParams(coast_valid=0.5))


def test_parameters_are_strict():
    with pytest.raises(ValueError):
        TrackerParams(gate=math.nan)
    with pytest.raises(ValueError):
        TrackerParams(min_hits=2.0)
    with pytest.raises(ValueError):
        IdentityParams(reid_bogus=1.0)
    with pytest.raises(ValueError):
        AnalyticPeopleParams(appearance_confusion=1.5)
    with pytest.raises(ValueError, match="tentative_coast"):
        TrackerParams(tentative_coast=2.0)
    with pytest.raises(ValueError, match=r"clothing\.lower"):
        Clothing(upper=(0.0, 0.5, 0.5), lower=(0.0, 1.5, 0.5))


# --------------------------------------------------------------------------- metrics
def test_identity_metrics_by_hand():
    t = np.arange(10) * 0.1
    target = np.zeros((10, 2))
    other = np.full((10, 1, 2), 1.0)
    est = np.zeros((10, 3))
    est[:, 2] = 1
    est[3:5, :2] = 0.9  # frames 3, 4 follow the distractor: 0.2 s, two switches
    est[6:8, 2] = 0  # frames 6, 7 nothing
    vis = np.ones(10, dtype=bool)
    vis[5:7] = False  # visible again at frame 7, followed at frame 8: 0.1 s
    m = identity_metrics(t, est, target, other, vis)
    assert m["wrong_follow_time"] == pytest.approx(0.2)
    assert m["identity_switches"] == 2
    assert m["reacquire_times"] == pytest.approx([0.1])
    assert m["acquire_time"] == 0.0 and m["not_reacquired"] == 0
    assert m["followed_time"] == pytest.approx(0.6)


def test_a_target_lost_for_good_keeps_no_record_of_each_passer_by():
    """The target seen for 1 s, then gone for 2 minutes while someone new passes every 2 s
    (each seen for 0.5 s, then deleted): what the lost target's record holds about candidates
    stays within the tracks alive, however many went by."""
    pt = PeopleTracker()
    for k in range(30):
        pt.update(k / RATE, [Observation.isotropic(2.0, 0.0, 0.05)])
    assert pt.target_id is not None
    for k in range(30, 30 * 121):
        seen = k % 60 < 15  # far from the target, on either side by turns
        side = 1.0 if k % 120 < 60 else -1.0
        pt.update(k / RATE, [Observation.isotropic(3.0, 2.5 * side, 0.05)] if seen else [])
    lost, live = pt._lost, {tr.id for tr in pt.tracker.tracks}
    assert pt.tracker._next_id > 50  # that many came and went
    assert set(lost.distinct) | lost.excluded | lost.contested <= live


def _hand_sequence():
    """12 frames 0.25 s apart: the target at (2, 0), distractor A at (2, 1.5), distractor B
    at (3, −1) from frame 6 on (absent, NaN, before)."""
    t = np.arange(12) * 0.25
    target = np.tile([2.0, 0.0], (12, 1))
    others = np.full((12, 2, 2), np.nan)
    others[:, 0] = (2.0, 1.5)
    others[6:, 1] = (3.0, -1.0)
    nan = (math.nan, math.nan, 0.0)
    on_t, on_a, on_b = (2.0, 0.1, 1.0), (2.0, 1.4, 1.0), (3.0, -0.9, 1.0)
    est = np.array([nan, nan, on_t, on_a, on_a, nan, on_b, on_t, on_t, nan, nan, nan])
    vis = np.array([0, 1, 1, 1, 0, 0, 1, 1, 0, 1, 0, 1], dtype=bool)
    return t, est, target, others, vis


def test_identity_metrics_folded_frame_by_frame_by_hand():
    """Counted by hand: first visible at 0.25 s, followed at 0.5 s (acquired in 0.25 s); on A
    at frames 3, 4 and on B at 6 (0.75 s wrong; switches target→A→B→target: 3); visible
    again at frame 1 (after frame 0) and 6, followed 0.25 s later each time; visible again at 9
    and hidden at 10 before being followed, and again at 11 till the end (2 not re-acquired);
    followed at 2, 7, 8 (hidden at 8: following needs no view), 0.75 s; visible at 7 frames,
    1.75 s. Every frame lasts 0.25 s, the last one the median interval."""
    t, est, target, others, vis = _hand_sequence()
    acc = IdentityMetrics()
    for row in zip(t, est, target, others, vis, strict=True):
        acc.add(*row)
    expected = {
        "wrong_follow_time": 0.75, "identity_switches": 3, "reacquire_times": [0.25, 0.25],
        "not_reacquired": 2, "acquire_time": 0.25, "followed_time": 0.75, "visible_time": 1.75,
    }  # fmt: skip
    assert acc.result() == expected
    assert identity_metrics(t, est, target, others, vis) == expected
    assert whole_history_identity_metrics(t, est, target, others, vis) == expected
    assert acc.result() == expected  # asking twice changes nothing


def test_the_last_frame_lasts_the_median_interval():
    """Intervals 0.5, 0.25, 0.25, 1.0: the median of an even count is the mean of the middle
    two, 0.375 s; without the last one (0.5, 0.25, 0.25) it is 0.25 s; one frame lasts 0."""
    t = np.array([0.0, 0.5, 0.75, 1.0, 2.0])
    follow = np.tile([1.0, 0.0, 1.0], (5, 1))
    target, none, vis = np.tile([1.0, 0.0], (5, 1)), np.zeros((5, 0, 2)), np.ones(5, bool)
    assert identity_metrics(t, follow, target, none, vis)["followed_time"] == 2.375
    assert (
        identity_metrics(t[:4], follow[:4], target[:4], none[:4], vis[:4])["visible_time"] == 1.25
    )
    one = identity_metrics(t[:1], follow[:1], target[:1], none[:1], vis[:1])
    assert one["followed_time"] == 0.0 and one["acquire_time"] == 0.0
    assert IdentityMetrics().result() == identity_metrics([], [], [], np.zeros((0, 0, 2)), [])


@pytest.mark.parametrize("seed", range(6))
def test_identity_metrics_folded_equal_the_whole_history_form(seed):
    """Random followers among three people (one sometimes absent) at a camera's fixed rate
    and at jittered times: the integers and event times are the same bits, the summed
    times the same to rounding (exact sums against numpy's pairwise ones)."""
    rng = np.random.default_rng(seed)
    n = 900
    t = np.arange(n) / 30.0 if seed % 2 else np.cumsum(rng.uniform(0.02, 0.05, n))
    target = rng.normal(0.0, 0.3, (n, 2)) + np.array([2.0, 0.0])
    others = rng.normal(0.0, 0.3, (n, 3, 2)) + np.array([(2.0, 0.6), (2.4, -0.5), (1.6, 0.2)])
    others[rng.random(n) < 0.3, 2] = np.nan
    who = np.repeat(rng.integers(-1, 4, n // 30), 30)  # a person held for 1 s at a time
    est = np.zeros((n, 3))
    for i, w in enumerate(who):
        near = target[i] if w <= 0 else others[i, w - 1]
        est[i] = (*(near + rng.normal(0.0, 0.2, 2)), w >= 0)
    est[np.isnan(est[:, 0]), 2] = 0.0
    vis = np.repeat(rng.random(n // 10) < 0.7, 10)
    got = identity_metrics(t, est, target, others, vis)
    ref = whole_history_identity_metrics(t, est, target, others, vis)
    assert got["identity_switches"] > 5 and got["reacquire_times"] and got["not_reacquired"]
    assert got["wrong_follow_time"] > 0.0
    for key, value in ref.items():
        if key.endswith("_time") and key != "acquire_time":
            assert got[key] == pytest.approx(value, rel=1e-13, abs=0.0), key
        else:
            assert got[key] == value, key


def test_identity_metrics_keep_no_history():
    """What the fold keeps does not grow with the frames: 3,000 and 12,000 frames of a camera
    at 30 Hz (the target followed, hidden and followed again once) pickle to the same size
    within a few distinct frame intervals, where a kept history would add ≥ 8 bytes a frame."""

    def fold(n: int) -> IdentityMetrics:
        acc = IdentityMetrics()
        for i in range(n):
            hidden = 100 <= i < 130
            acc.add(i / 30.0, (2.0, 0.0, 1.0), (2.0, 0.05), [(3.0, 1.0)], not hidden)
        return acc

    small, big = fold(3000), fold(12000)
    assert big.result()["reacquire_times"] == small.result()["reacquire_times"]
    assert len(pickle.dumps(big)) - len(pickle.dumps(small)) < 600


def whole_history_identity_metrics(
    t: np.ndarray,
    estimate: np.ndarray,
    target: np.ndarray,
    distractors: np.ndarray,
    target_visible: np.ndarray,
    radius: float = 0.5,
) -> dict[str, float | int | list[float] | None]:
    """The identity figures computed from the whole history at once, as runs did before they
    were folded frame by frame: the reference of :class:`IdentityMetrics`."""
    t = np.asarray(t, dtype=float)
    est = np.asarray(estimate, dtype=float).reshape(-1, 3)
    tgt = np.asarray(target, dtype=float).reshape(-1, 2)
    n = len(t)
    dis = np.asarray(distractors, dtype=float).reshape(n, -1, 2)
    vis = np.asarray(target_visible, dtype=bool)
    if not (len(est) == len(tgt) == len(vis) == n):
        raise ValueError("reference: t, estimate, target, target_visible differ in length")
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


# --------------------------------------------------------------------------- analytic perception
def test_field_of_view_range_and_occlusion():
    people = AnalyticPeople(
        AnalyticPeopleParams(range_max=5.0), CAMERA, HFOV, np.random.default_rng(0), 0
    )
    half = 0.5 * HFOV
    truth = [
        (0, 3.0, 0.0),  # behind 1: 1's half width at 1.5 m is atan(0.25/1.5) = 9.5°
        (1, 1.5, 0.1),  # 3.8° off 0's bearing
        (2, 2.0, 2.0 * math.tan(half) - 0.01),  # just inside the field of view
        (3, 2.0, 2.0 * math.tan(half) + 0.01),  # just outside
        (4, 5.5, 0.0),  # too far
        (5, -1.0, 0.0),  # behind the camera
        (6, 3.0, -0.8),  # 15° right of the axis: 1 does not cover it
    ]
    assert people.visible(truth) == {
        0: False,
        1: True,
        2: True,
        3: False,
        4: False,
        5: False,
        6: True,
    }
    obs = people(truth)
    assert people.last_visible == {1, 2, 6}
    assert [round(o.y, 0) for o in obs] == [1.0, 0.0, -1.0]  # left to right in the image
    blind = AnalyticPeople(
        AnalyticPeopleParams(occlusion=False), CAMERA, HFOV, np.random.default_rng(0), 0
    )
    assert blind.visible(truth)[0]


def test_detection_noise_is_the_stereo_error_model():
    people = AnalyticPeople(
        AnalyticPeopleParams(footprint_sigma=0.0), CAMERA, HFOV, np.random.default_rng(0), 0
    )
    obs = [o for _ in range(4000) for o in people([(0, 4.0, 0.5)])]
    z = np.array([[o.x, o.y] for o in obs])
    sigma_z = 4.0**2 * CAMERA.sigma_d / (CAMERA.focal_px * CAMERA.baseline)
    assert np.std(z[:, 0]) == pytest.approx(sigma_z, rel=0.08)
    c = np.mean([o.cov for o in obs], axis=0)  # each evaluated where it was measured
    predicted = np.array([[c[0], c[1]], [c[1], c[2]]])
    empirical = np.cov(z.T)
    assert predicted == pytest.approx(empirical, rel=0.15, abs=2e-6)


def test_appearance_confusion_is_the_probability_of_dressing_as_the_target():
    ap = AppearanceParams()
    for p in (0.0, 1.0):
        people = AnalyticPeople(
            AnalyticPeopleParams(appearance_confusion=p),
            CAMERA,
            HFOV,
            np.random.default_rng(1),
            0,
            ap,
        )
        target = people.expected(people.clothing(0))
        for pid in range(1, 30):
            d = distance(people.expected(people.clothing(pid)), target, ap)
            assert (d < 1e-6) if p == 1.0 else (d >= 0.6)
    people = AnalyticPeople(
        AnalyticPeopleParams(appearance_confusion=0.3),
        CAMERA,
        HFOV,
        np.random.default_rng(2),
        0,
        ap,
    )
    same = [people.clothing(pid) == people.clothing(0) for pid in range(1, 401)]
    # binomial(400, 0.3): mean 120, σ 9.2
    assert abs(sum(same) - 120) < 4 * 9.2


def test_a_hidden_person_does_not_change_what_others_look_like():
    def run(person_2):
        people = AnalyticPeople(AnalyticPeopleParams(), CAMERA, HFOV, np.random.default_rng(5), 0)
        frames = [people([(0, 3.0, 0.0), (1, 2.0, -0.5), (2, *person_2)]) for _ in range(5)]
        return [[o for o in obs if o.y > -0.8] for obs in frames]  # persons 0 and 1

    assert repr(run((2.5, -1.2))) == repr(run((-1.0, 0.0)))  # in view, behind the robot


# --------------------------------------------------------------------------- descriptors
def _person_image(shirt_rgb, trousers_rgb, background_rgb, print_rgb=None, gain=1.0):
    """A 120×80 image: background, a shirt (rows 20–60, cols 25–55) with an optional print
    on it, trousers (rows 60–110); the masks of the shirt and the trousers."""
    img = np.empty((120, 80, 3), dtype=np.float64)
    img[:] = background_rgb
    img[20:60, 25:55] = shirt_rgb
    if print_rgb is not None:
        img[28:44, 32:48] = print_rgb  # a logo on the front
        img[48:52, 25:55] = print_rgb  # and a stripe
    img[60:110, 25:55] = trousers_rgb
    rng = np.random.default_rng(0)
    img = np.clip(img * gain + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    upper = np.zeros((120, 80), dtype=bool)
    upper[20:60, 25:55] = True
    lower = np.zeros((120, 80), dtype=bool)
    lower[60:110, 25:55] = True
    return img, upper, lower


def test_descriptors_from_images():
    ap = AppearanceParams()
    red, navy = (200, 30, 30), (30, 30, 90)
    back = describe(*_person_image(red, navy, (40, 160, 40)), ap)
    front = describe(*_person_image(red, navy, (40, 160, 40), print_rgb=(240, 240, 240)), ap)
    dim = describe(*_person_image(red, navy, (40, 160, 40), gain=0.55), ap)
    elsewhere = describe(*_person_image(red, navy, (200, 200, 30)), ap)
    green = describe(*_person_image((30, 170, 40), navy, (40, 160, 40)), ap)
    assert distance(back, elsewhere, ap) < 0.05  # the background is masked out
    assert distance(back, dim, ap) < 0.2  # half the light
    assert distance(back, front, ap) < 0.35  # the front's print
    assert bhattacharyya(back.upper, green.upper) > 0.9  # another shirt
    assert distance(back, green, ap) > 0.45  # the same trousers
    assert distance(back, green, ap) > 2 * distance(back, front, ap)
    for part in (back.upper, back.lower):
        assert part.sum() == pytest.approx(1.0)
    none = describe(back_img := _person_image(red, navy, (0, 0, 0))[0], None, None, ap)
    assert none.empty and math.isnan(distance(none, back, ap))
    with pytest.raises(ValueError, match="upper_mask"):
        describe(back_img, np.zeros((3, 3), dtype=bool), None, ap)


def test_bhattacharyya_is_opencvs():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p, q = rng.random(68), rng.random(68)
        p, q = p / p.sum(), q / q.sum()
        ref = cv2.compareHist(p.astype(np.float32), q.astype(np.float32), cv2.HISTCMP_BHATTACHARYYA)
        assert bhattacharyya(p, q) == pytest.approx(ref, abs=1e-5)
    h = np.array([0.5, 0.5, 0.0])
    assert bhattacharyya(h, np.array([0.0, 0.5, 0.5])) == pytest.approx(math.sqrt(0.5))


def test_appearance_model_averages_then_forgets():
    ap = AppearanceParams(memory=2.0)
    a = Descriptor(np.array([1.0] + [0.0] * (ap.size - 1)), None)
    b = Descriptor(np.array([0.0, 1.0] + [0.0] * (ap.size - 2)), None)
    model = AppearanceModel(ap)
    model.update(0.0, a)
    model.update(0.01, b)  # 1/(n + 1) = ½ beats 1 − exp(−0.005)
    assert model.upper[:2] == pytest.approx([0.5, 0.5])
    model.update(0.02, b)  # ⅓
    assert model.upper[:2] == pytest.approx([1 / 3, 2 / 3])
    model.update(10.0, a)  # a gap of 5 time constants counts as one: α = 1 − e⁻¹
    w = math.exp(-1.0)
    assert model.upper[:2] == pytest.approx([w / 3 + (1 - w), w * 2 / 3])
