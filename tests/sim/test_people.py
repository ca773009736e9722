"""People on paths (no simulator): the target keeps its scripted path, distractors wait for the
robot and never walk into it, bodies turn at a bounded rate, pauses are standing."""

from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

from stereotrack.sim.worlds.people import (
    DETOUR_SPEED,
    PATIENCE,
    PERSON_GAP,
    ROBOT_FOOTPRINT,
    STILL_MARGIN,
    Person,
    PersonMotion,
    PersonParams,
    advance_people,
    footprint_distance,
    person_motions,
)
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

DT = 1.0 / 240.0
LINE = PolylinePath(waypoints=[(-4.0, 0.0), (4.0, 0.0)], speed=1.0, loop=False)


def run(motion: PersonMotion, seconds: float, robot=lambda t: None):
    """Advance ``motion`` at 240 Hz; the robot's pose as a function of time. Returns per step
    (t, x, y, yaw, clock, moving, waiting)."""
    rows = []
    for k in range(1, round(seconds / DT) + 1):
        t = k * DT
        pose = robot(t)
        motion.update(t, pose)
        rows.append((t, motion.x, motion.y, motion.yaw, motion.clock, motion.moving,
                     motion.waiting))  # fmt: skip
    return np.array(rows, float)


def test_footprint_distance():
    ahead, behind, side = ROBOT_FOOTPRINT
    pose = (1.0, 2.0, math.pi / 2)  # facing +y
    assert footprint_distance(1.0, 2.0, pose) == 0.0
    assert footprint_distance(1.0, 2.0 + ahead + 0.5, pose) == pytest.approx(0.5)
    assert footprint_distance(1.0, 2.0 - behind - 0.3, pose) == pytest.approx(0.3)
    assert footprint_distance(1.0 - side - 0.2, 2.0, pose) == pytest.approx(0.2)
    corner = footprint_distance(1.0 + side + 0.3, 2.0 + ahead + 0.4, pose)
    assert corner == pytest.approx(0.5)


def test_the_target_keeps_its_scripted_path_whatever_the_robot_does():
    """The target does not yield: even with the robot parked on its path it walks on, at
    exactly its path's position for the world's time."""
    target = person_motions([Person(LINE)])[0]
    assert not target.yields
    rows = run(target, 6.0, robot=lambda t: (0.0, 0.0, 0.0))
    for t, x, y, *_ in rows[::97]:
        assert (x, y) == LINE.position(t)
    assert rows[:, 4] == pytest.approx(rows[:, 0])  # its clock is the world's


def test_a_distractor_waits_for_a_robot_in_its_way_and_walks_on():
    """A robot stopped on the path: the person walks up to it, never touching it (their body
    radius and a margin from its footprint), waits while it is there and walks on once it has
    gone."""
    params = PersonParams()
    who = person_motions([Person(LINE), Person(LINE, params)])[1]
    assert who.yields
    parked = (0.0, 0.0, 0.3)

    def robot(t):  # parked across the path for 1.5 s after they reach it, then gone
        return parked if t < 4.5 else (0.0, 10.0, 0.0)

    rows = run(who, 14.0, robot)
    t, x, y, clock, waiting = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 4], rows[:, 6]
    gap = np.array([footprint_distance(a, b, parked) for a, b in zip(x, y, strict=True)])
    blocked = t < 4.5
    near = params.radius + STILL_MARGIN
    assert gap[blocked].min() >= near - 1.0 * DT  # never touching it
    assert gap[blocked].min() < near + 0.01  # it did walk up to it
    assert waiting[blocked].sum() * DT > 0.5  # and waited
    assert (np.diff(clock[blocked & (waiting > 0)]) == 0).all()  # its clock stopped
    waited = t[-1] - clock[-1]
    first = t[waiting > 0][0]
    assert waited == pytest.approx(4.5 - first, abs=2 * DT)  # from walking up until it left
    assert waited < PATIENCE
    assert (x[-1], y[-1]) == pytest.approx(LINE.position(clock[-1]))
    assert x[-1] == pytest.approx(4.0)  # it got to the end of its path, late


def test_a_distractor_walks_round_a_robot_that_stays_in_the_way():
    """A robot parked on the path for good: after PATIENCE the person walks round it, never
    touching it and clear of the circle its corners sweep, and gets to the end of the path."""
    who = person_motions([Person(LINE), Person(LINE, PersonParams())])[1]
    parked = (0.0, 0.0, 0.3)
    rows = run(who, 14.0, robot=lambda t: parked)
    x, y, waiting = rows[:, 1], rows[:, 2], rows[:, 6]
    gap = np.array([footprint_distance(a, b, parked) for a, b in zip(x, y, strict=True)])
    assert gap.min() >= who.radius  # never touching
    assert waiting.sum() * DT == pytest.approx(PATIENCE, abs=2 * DT)
    assert np.hypot(np.diff(x), np.diff(y)).max() <= 2 * DETOUR_SPEED * DT + 1e-12  # no jumps
    assert (x[-1], y[-1]) == pytest.approx((4.0, 0.0), abs=1e-6)  # and back on its path


def test_a_distractor_keeps_its_clearance_from_a_moving_robot():
    """A robot driving across the path: the person stops at radius + clearance from it (the
    robot may come nearer while they stand; they do not step nearer)."""
    params = PersonParams()
    who = person_motions([Person(LINE), Person(LINE, params)])[1]

    def robot(t):  # crosses the path at x = −1, at y = 0 when the person would be there
        return (-1.0, -3.0 + t, math.pi / 2)

    rows = run(who, 12.0, robot)
    gap = [footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]]
    waiting = rows[:, 6] > 0
    assert waiting.any()
    start = int(np.flatnonzero(waiting)[0])
    assert who.keep - 0.02 <= gap[start] < who.keep  # stopped at its clearance
    stepped = ~waiting[1:]
    closer = np.diff(gap) < 0
    assert not (stepped & closer & (np.array(gap[1:]) < who.keep - 0.02)).any()


def test_a_robot_braking_for_a_person_does_not_hold_them_up():
    """A robot beside the path, its front 0.35 m from it (more than STILL_MARGIN, less than
    the clearance from a moving robot), edging to and fro at 0.1 m/s (braking, below
    ROBOT_STILL = 0.2 m/s): the person walks on past it without waiting; at 0.5 m/s it counts as
    moving and they wait for it."""
    waits = {}
    for speed in (0.1, 0.5):
        who = person_motions([Person(LINE), Person(LINE, PersonParams())])[1]
        w = speed / 0.01  # 1 cm to and fro at `speed`

        def robot(t, w=w):
            return (0.0, -0.53 + 0.01 * math.sin(w * t), math.pi / 2)

        rows = run(who, 8.0, robot)
        gap = [footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]]
        assert min(gap) >= who.radius + STILL_MARGIN - 0.02  # never nearer than that
        waits[speed] = rows[:, 6].sum() * DT
    assert waits[0.1] == 0.0 and waits[0.5] > 0.1


def test_a_person_steps_out_of_the_way_of_a_robot_that_drives_at_them():
    """A robot driving at 0.6 m/s straight at someone standing on its line (a robot that
    does not see them, beside the camera's view): they step back and aside, never touched."""
    stand = PolylinePath(
        waypoints=[(0.0, 0.0), (0.0, 1e-3)], speed=1.0, loop=False, pauses=[20.0, 0.0]
    )
    who = person_motions([Person(LINE), Person(stand)])[1]

    def robot(t):  # from 2 m away along x, through where they stand
        return (-2.0 + 0.6 * t, 0.0, 0.0)

    rows = run(who, 6.0, robot)
    gap = [footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]]
    assert min(gap) >= who.radius  # never touched
    assert np.abs(rows[:, 2]).max() > 0.4  # they got out of its way, to a side


def test_a_waiting_distractor_may_step_away_from_an_approaching_robot():
    """A yielding person only refuses steps that bring them closer than the clearance: a
    robot driving at them does not freeze them."""
    who = PersonMotion(LINE, yields=True, radius=0.22, clearance=0.15, turn_rate=4.0)

    def robot(t):  # comes from behind along the path, faster than the person walks
        return (-5.0 + 1.5 * t, 0.0, 0.0)

    rows = run(who, 1.5, robot)
    gap = [footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]]
    assert min(gap) < who.keep  # the robot came closer than the clearance
    assert not rows[:, 6].any()  # but every step increased the gap: it never waited


def test_a_distractor_whose_path_keeps_clear_never_waits():
    who = PersonMotion(
        CirclePath((0.0, 0.0), 3.0, 0.3), yields=True, radius=0.22, clearance=0.15, turn_rate=4.0
    )
    rows = run(who, 10.0, robot=lambda t: (0.0, 0.0, t))
    assert not rows[:, 6].any()
    assert rows[:, 4] == pytest.approx(rows[:, 0])


def test_the_body_turns_at_most_at_its_turn_rate_and_follows_smooth_paths():
    corner = PolylinePath(waypoints=[(0.0, 0.0), (2.0, 0.0), (2.0, 3.0)], speed=1.0, loop=False)
    rows = run(PersonMotion(corner, yields=False, radius=0.22, clearance=0.15, turn_rate=2.0), 4.0)
    yaw = np.unwrap(rows[:, 3])
    assert np.abs(np.diff(yaw)).max() <= 2.0 * DT + 1e-12
    assert yaw[-1] == pytest.approx(math.pi / 2)
    circle = CirclePath((1.0, 1.0), 3.0, 1.0 / 3.0)
    rows = run(PersonMotion(circle, yields=False, radius=0.22, clearance=0.15, turn_rate=4.0), 5.0)
    heading = np.array([circle.heading(t) for t in rows[:, 0]])
    err = (rows[:, 3] - heading + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(err).max() < 1e-9


def test_pauses_are_standing():
    path = PolylinePath(
        waypoints=[(0.0, 0.0), (1.0, 0.0), (3.0, 0.0)],
        speed=1.0,
        pauses=[0.0, 2.0, 0.0],
        loop=False,
    )
    rows = run(PersonMotion(path, yields=False, radius=0.22, clearance=0.15, turn_rate=4.0), 5.0)
    t, moving = rows[:, 0], rows[:, 5]
    assert moving[(t > 0.1) & (t < 0.95)].all()
    assert not moving[(t > 1.05) & (t < 2.95)].any()
    assert moving[(t > 3.05) & (t < 4.9)].all()


def test_person_params_are_checked():
    with pytest.raises(pydantic.ValidationError):
        PersonParams(height=3.0)
    with pytest.raises(pydantic.ValidationError):
        PersonParams(collide="yes")
    with pytest.raises(pydantic.ValidationError):
        PersonParams(radius=float("inf"))
    assert PersonParams(height=1).height == 1.0


def test_a_person_steps_out_of_the_circle_a_turning_robot_sweeps():
    """A robot spinning on the spot beside a standing person: its corners would reach them;
    they step back out of the swept circle, never touch it, and drift back once it has gone."""
    stand = PolylinePath(waypoints=[(0.45, 0.0), (0.45, 0.01)], speed=0.01, loop=False)
    who = PersonMotion(stand, yields=True, radius=0.22, clearance=0.15, turn_rate=4.0)
    ahead, behind, side = ROBOT_FOOTPRINT
    reach = math.hypot(max(ahead, behind), side)
    assert 0.45 - reach < 0.22  # the corners would hit them

    def robot(t):  # spins at 1 rad/s for 5 s, then drives away
        return (-0.5 * max(0.0, t - 5.0), 0.0, min(t, 5.0))

    rows = run(who, 12.0, robot)
    for t, x, y in rows[:, :3]:
        assert footprint_distance(x, y, robot(t)) >= 0.22  # never touched
    spinning = rows[:, 0] < 5.0
    assert math.hypot(*rows[spinning][-1, 1:3]) >= reach + 0.22 + STILL_MARGIN - 1e-9
    assert math.hypot(rows[-1, 1] - 0.45, rows[-1, 2] - 0.01) < 1e-6  # back on their path


def test_crowd_routes_are_drawn_from_the_seed_inside_the_area():
    from stereotrack.sim.build import scene_people
    from stereotrack.sim.config import load_scenario

    def crowd(seed, count):
        cfg = load_scenario(
            "follow_crowd",
            ['world="model"', 'perception="noisy"', f"seed={seed}", f"scene.crowd.count={count}"],
        )
        return cfg, scene_people(cfg)[len(cfg.scene.people) :]

    cfg, a = crowd(3, 6)
    _, b = crowd(3, 6)
    _, c = crowd(4, 6)
    assert len(a) == 6 and [p.path for p in a] == [p.path for p in b]  # same seed, same crowd
    assert [p.path for p in a] != [p.path for p in c]
    target = cfg.target
    xs, ys = zip(*(target.position(t) for t in np.linspace(0, 120, 241)), strict=True)
    m = cfg.scene.crowd.margin
    for p in a:
        for wx, wy in p.path.waypoints:
            assert min(xs) - m <= wx <= max(xs) + m and min(ys) - m <= wy <= max(ys) + m
        lo, hi = cfg.scene.crowd.speed
        assert lo <= p.path.speed <= hi and p.path.loop
        x0, y0 = p.path.position(0.0)
        assert math.dist((x0, y0), target.position(0.0)) >= cfg.scene.crowd.keep_out
        assert math.dist((x0, y0), (cfg.start.x, cfg.start.y)) >= cfg.scene.crowd.keep_out
    # the crowd leaves the other people, and the run's other random streams, as they were
    _, none = crowd(3, 0)
    assert none == []


# --------------------------------------------------------------------------- people and people
def _walk_all(motions, seconds: float, robot=lambda t: None):
    """Advance everyone at 240 Hz (advance_people); per step the (x, y) of each."""
    out = []
    for k in range(1, round(seconds / DT) + 1):
        t = k * DT
        advance_people(motions, t, robot(t))
        out.append([(m.x, m.y) for m in motions])
    return np.array(out)


def test_a_distractor_waits_for_the_target_where_their_paths_cross():
    # the target walks along y = 0, a distractor along x = 0 to reach the crossing at the
    # same time: the distractor waits, the target walks on exactly on its path, and the two
    # bodies (0.22 m each) never come within PERSON_GAP of each other
    cross = PolylinePath(waypoints=[(0.0, -4.0), (0.0, 4.0)], speed=1.0, loop=False)
    motions = person_motions([Person(LINE), Person(cross)])
    xy = _walk_all(motions, 8.0)
    gap = np.hypot(*(xy[:, 0] - xy[:, 1]).T)
    assert gap.min() >= 0.44 + PERSON_GAP - 0.01
    for k in range(0, len(xy), 101):
        assert tuple(xy[k, 0]) == LINE.position((k + 1) * DT)
    assert motions[1].delay > 0.2 and xy[-1, 1, 1] > 3.0  # waited, then walked on


def test_someone_walked_into_steps_out_of_the_way():
    # a distractor stands on the target's line: the target walks on (it yields to nobody)
    # and the distractor steps out of its way rather than being walked through
    stand = PolylinePath(
        waypoints=[(0.0, 0.1), (0.0, 0.1 + 1e-3)], speed=1.0, loop=False, pauses=[20.0, 0.0]
    )
    motions = person_motions([Person(LINE), Person(stand)])
    xy = _walk_all(motions, 8.0)
    gap = np.hypot(*(xy[:, 0] - xy[:, 1]).T)
    assert gap.min() >= 0.44 + PERSON_GAP - 0.01  # out of the way as it comes
    assert np.abs(xy[:, 1, 1]).max() > 0.4  # it moved off the line


def test_a_person_who_stands_in_the_way_is_walked_round():
    # distractor 1 stands for 20 s on distractor 2's line: 2 waits PATIENCE, then walks round
    # it (STILL_MARGIN clear) and on to the end of its line
    far = PolylinePath(waypoints=[(-9.0, 9.0), (-9.0, 9.5)], speed=1.0, loop=False)
    stand = PolylinePath(
        waypoints=[(0.0, 0.0), (0.0, 1e-3)], speed=1.0, loop=False, pauses=[20.0, 0.0]
    )
    line = PolylinePath(waypoints=[(-3.0, 0.0), (3.0, 0.0)], speed=1.0, loop=False)
    motions = person_motions([Person(far), Person(stand), Person(line)])
    xy = _walk_all(motions, 14.0)
    gap = np.hypot(*(xy[:, 1] - xy[:, 2]).T)
    assert gap.min() >= 0.44 + min(PERSON_GAP, STILL_MARGIN) - 0.01
    assert motions[2].delay >= PATIENCE
    assert xy[-1, 2, 0] == pytest.approx(3.0)  # got past and on to the end


def test_a_person_beside_a_robot_searching_on_the_spot_is_not_touched():
    """The follower searches by turning on the spot at its search rate (0.5 rad/s): a person
    standing inside the circle its corners sweep steps out of it and is never touched (a
    robot turning that slowly once counted as not turning, and its corner walked into them)."""
    stand = PolylinePath(waypoints=[(0.45, 0.0), (0.45, 0.01)], speed=0.01, loop=False)
    who = PersonMotion(stand, yields=True, radius=0.22, clearance=0.15, turn_rate=4.0)

    def robot(t):
        return (0.0, 0.0, 0.5 * t)

    rows = run(who, 12.0, robot)
    assert min(footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]) >= 0.22


@pytest.mark.parametrize("robot_y", [0.6, 0.75, 0.9])
def test_walking_round_a_person_never_walks_into_the_robot(robot_y):
    # distractor 2 walks round distractor 1, who stands on its line, while the robot turns
    # on the spot beside them, on the side the detour takes: 2 waits rather than touch it
    far = PolylinePath(waypoints=[(-9.0, 9.0), (-9.0, 9.5)], speed=1.0, loop=False)
    stand = PolylinePath(
        waypoints=[(0.0, 0.0), (0.0, 1e-3)], speed=1.0, loop=False, pauses=[20.0, 0.0]
    )
    line = PolylinePath(waypoints=[(-3.0, 0.0), (3.0, 0.0)], speed=1.0, loop=False)
    motions = person_motions([Person(far), Person(stand), Person(line)])

    def robot(t):
        return (0.0, robot_y, 0.5 * t)

    xy = _walk_all(motions, 14.0, robot)
    gaps = [footprint_distance(*xy[k, 2], robot((k + 1) * DT)) for k in range(len(xy))]
    assert min(gaps) >= 0.22
    assert motions[2].delay >= PATIENCE  # it did try to walk round


def test_a_robot_edging_forward_into_someone_waiting_is_walked_round():
    """A robot held back by the safety stop creeps at 5 cm/s towards someone who waits for it
    on their path: they step back from it rather than be touched, and after PATIENCE walk round
    it to the end of their path (they had backed away in front of it for good)."""
    who = PersonMotion(LINE, yields=True, radius=0.22, clearance=0.15, turn_rate=4.0)

    def robot(t):
        return (max(-0.05 * t, -1.0), 0.0, math.pi)

    rows = run(who, 12.0, robot)
    assert min(footprint_distance(x, y, robot(t)) for t, x, y in rows[:, :3]) >= 0.22
    assert rows[-1, 1] == pytest.approx(4.0)
