"""People and rooms inside the PyBullet world: states, per-person segmentation, who yields,
and robot–person contacts counted apart from robot–furniture ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereotrack.sim.worlds.people import Person, PersonParams
from stereotrack.sim.worlds.room import RoomParams
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

FAR = CirclePath((30.0, 30.0), 1.0)  # a target out of the way


def standing(x, y):
    return PolylinePath(
        waypoints=[(x, y), (x + 1.0, y)], speed=1.0, pauses=[600.0, 0.0], loop=False
    )


def test_people_states_follow_their_paths(people_world):
    target = CirclePath((1.0, 1.0), 3.0, 1.0 / 3.0)
    walker = PolylinePath(waypoints=[(0.0, 4.0), (6.0, 4.0)], speed=0.8, loop=True)
    w = people_world(target, humanoid=PersonParams(height=1.7), people=[Person(walker)])
    try:
        w.step(240)
        states = w.people_states()
    finally:
        w.close()
    assert [s.id for s in states] == [0, 1]
    assert (states[0].x, states[0].y) == pytest.approx(target.position(1.0))
    assert (states[1].x, states[1].y) == pytest.approx(walker.position(1.0))
    assert states[0].yaw == pytest.approx(target.heading(1.0), abs=1e-9)
    assert states[0].moving and states[1].moving
    assert w.target_position() == pytest.approx(target.position(1.0))


def test_each_person_is_segmented_under_their_own_id(people_world):
    """Two people ahead of the robot, left and right: the frame's people image labels each
    with their id where the rig projects them; the target's mask is id 0's."""
    w = people_world(standing(3.0, 0.6), humanoid=PersonParams(height=1.7),
                     people=[Person(standing(4.0, -0.9))])  # fmt: skip
    try:
        fr = w.render_stereo()
        rig = w.rig
    finally:
        w.close()
    assert np.array_equal(fr.mask, fr.people == 0)
    T_cam_world = np.linalg.inv(fr.T_world_left)
    for pid, (x, y) in ((0, (3.0, 0.6)), (1, (4.0, -0.9))):
        mask = fr.person_mask(pid)
        assert mask.sum() > 300
        u_expected = rig.project((T_cam_world @ [x, y, 1.2, 1.0])[:3])[0, 0]
        cols = np.nonzero(mask)[1]
        assert np.median(cols) == pytest.approx(u_expected, abs=6.0)  # the body's own sway
    assert set(np.unique(fr.people)) == {-1, 0, 1}


def test_a_distractor_waits_for_the_robot_but_the_target_walks_into_it(people_world):
    through = PolylinePath(waypoints=[(-3.0, 0.0), (3.0, 0.0)], speed=1.0, loop=False)
    # the distractor's path runs through the parked robot; the target's does not
    w = people_world(FAR, humanoid=PersonParams(height=1.7), people=[Person(through)],
                     start=(0.0, 0.0, 0.4))  # fmt: skip
    try:
        for _ in range(120 * 6):
            w.step(2)
        hits = w.people_collisions()
        waited = w._motions[1].delay
    finally:
        w.close()
    assert hits == {0: 0, 1: 0}
    assert waited > 2.0  # it stood and waited: the robot never moved
    # now the target walks that path: it does not yield, and the contact is counted
    w = people_world(through, humanoid=PersonParams(height=1.7), start=(0.0, 0.0, 0.4))
    try:
        for _ in range(120 * 6):  # contacts are counted per step() call: a control step
            w.step(2)
        hits, collisions = w.people_collisions(), w.collisions()
    finally:
        w.close()
    assert hits[0] >= 1 and collisions == hits[0]


def test_robot_furniture_contacts_are_counted_apart_from_people(people_world):
    room = RoomParams(layout="room", center=(0.0, 0.0), size=(4.0, 4.0), furniture=0, doors=0)
    w = people_world(FAR, humanoid=PersonParams(height=1.7), room=room,
                     people=[Person(standing(-1.5, 1.5))])  # fmt: skip
    try:
        assert w.furniture_collisions() == 0
        for _ in range(240 * 8):  # full ahead into the +x wall, 2 m away
            w.apply_torques(0.3, 0.3)
            w.step()
        x, _, _ = w.robot_pose()
        furniture, people = w.furniture_collisions(), w.people_collisions()
    finally:
        w.close()
    assert furniture >= 1
    assert people == {0: 0, 1: 0}
    assert x < 2.0 - 0.15  # the wall stopped it (its front is 0.18 m ahead of the axle)


def test_the_world_needs_a_generator_and_real_look_alikes(people_world):
    with pytest.raises(ValueError, match="rng"):
        from stereotrack.control.robot import RobotParams
        from stereotrack.sim.worlds.pybullet import PyBulletWorld

        PyBulletWorld(RobotParams(), FAR, (0.0, 0.0, 0.0), 240.0, humanoid=PersonParams())
    with pytest.raises(ValueError, match="same_clothes_as"):
        people_world(FAR, people=[Person(standing(1, 1), PersonParams(same_clothes_as=0))])


def test_a_look_alike_wears_the_targets_clothes(people_world):
    w = people_world(standing(3.0, 0.0), humanoid=PersonParams(height=1.7),
                     people=[Person(standing(5.0, 1.0), PersonParams(same_clothes_as=0)),
                             Person(standing(5.0, -1.0))])  # fmt: skip
    try:
        target, twin, other = (b.clothing for b in w._bodies)
    finally:
        w.close()
    assert (twin.shirt, twin.trousers, twin.pattern) == (target.shirt, target.trousers,
                                                         target.pattern)  # fmt: skip
    assert other.shirt != target.shirt


def test_the_proxy_target_can_have_distractors_and_a_room(people_world):
    w = people_world(standing(2.0, 0.0), people=[Person(standing(4.0, 1.0))],
                     room=RoomParams(layout="corridor", ceiling=True))  # fmt: skip
    try:
        fr = w.render_stereo()
        states = w.people_states()
    finally:
        w.close()
    assert states[0].x == pytest.approx(2.0) and states[1].x == pytest.approx(4.0)
    assert fr.person_mask(0).sum() > 300 and fr.person_mask(1).sum() > 100
    assert np.isfinite(fr.depth).all()  # a corridor all round: no void
    assert math.isfinite(float(fr.left.mean()))


def test_the_same_seed_builds_the_same_scene(people_world):
    def frame(seed):
        w = people_world(standing(2.5, 0.0), humanoid=PersonParams(),
                         people=[Person(standing(4.0, 1.0))], room=RoomParams(layout="room"),
                         seed=seed)  # fmt: skip
        try:
            w.step(24)
            return w.render_stereo().left
        finally:
            w.close()

    a, b, c = frame(3), frame(3), frame(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize(
    ("path", "near"),
    [([(1.2, 0.0), (3.2, 0.0)], 1.2),  # walking away: the back
     ([(3.2, 0.2), (1.4, 0.2)], 1.4),  # towards the camera: the front
     ([(2.2, -0.9), (2.2, 0.9)], 2.2),  # across: the side
     ([(1.3, -0.5), (2.9, 0.7)], 1.3)],  # away and across
)  # fmt: skip
def test_the_walking_direction_gives_the_body_offset(people_world, path, near):
    """The clothed walking humanoid in the PyBullet world, walking away from, towards and
    across the camera at 1 m/s: told its walking direction (as a tracker's prediction does),
    the people pipeline puts the body's centre within 3 cm of the path's point on average
    and within 8 cm in every frame."""
    from stereotrack.perception.people.pipeline import PeoplePipeline, PeoplePipelineParams

    target = PolylinePath(waypoints=path, speed=1.0, loop=False)
    w = people_world(target, humanoid=PersonParams(height=1.7), seed=3)
    errors = []
    try:
        rig = w.rig
        pipe = PeoplePipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0),
                              PeoplePipelineParams())  # fmt: skip
        (x0, y0), (x1, y1) = path
        length = math.hypot(x1 - x0, y1 - y0)
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        for _ in range(50):
            w.step(8)
            frame = w.render_stereo()
            tx, ty = w.target_position()
            found = pipe.process(frame.left, frame.right, [(tx, ty, ux, uy)])
            est = min(found, key=lambda e: math.hypot(e.x - tx, e.y - ty), default=None)
            if w.time < 0.5 or est is None or math.hypot(est.x - tx, est.y - ty) > 0.5:
                continue  # setting off from standing; out of view
            o = pipe.geometry.origin
            errors.append(math.hypot(est.x - o[0], est.y - o[1]) - math.hypot(tx - o[0], ty - o[1]))
    finally:
        w.close()
    errors = np.array(errors)
    assert errors.size >= 20
    assert abs(errors.mean()) <= 0.03, (near, errors.mean())
    assert np.abs(errors).max() <= 0.08, (near, np.abs(errors).max())
