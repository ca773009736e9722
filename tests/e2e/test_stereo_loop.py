"""Closed loop on what the stereo pair sees (PyBullet world, stereo perception): a follow
scenario with everyone detected from geometry and tracked, the single-target pipeline on the
orange proxy, and the search-and-reacquire behaviour when the person walks out of view."""

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def test_follow_the_walking_humanoid_by_stereo_geometry(tmp_path, run):
    """The humanoid in a furnished room, found without a colour prior and tracked: followed
    from the start, never lost, nobody touched; the followed track is one person. The person
    pauses twice in 15 s, and the paper's maps close in by up to 0.3 m each time, so within
    15 s the run does not stay in the 0.2 m capture band for the 1 s dwell: the distance error
    is checked over the run after the first 3 s instead."""
    s, c = run("follow_walker", tmp_path / "walker", "--duration", 15)
    assert s.perception_mode == "stereo" and s.world == "pybullet"
    e = c["e_d_true"][c["t"] >= 3.0]
    assert np.sqrt(np.mean(e**2)) <= 0.15 and np.max(np.abs(e)) <= 0.35
    assert s.valid_fraction > 0.97 and s.lost_events == 0 and s.collisions == 0
    assert abs(s.perception.range_bias) <= 0.08 and s.perception.bearing_rmse_deg <= 6.0
    ident = s.identity
    assert ident.wrong_follow_time == 0 and ident.people_collisions == 0
    followed = c["track_id"][c["est_valid"] > 0.5]
    assert len(set(followed.tolist())) == 1  # one track throughout


@pytest.mark.parametrize("name", ["follow_circle", "follow_rectangle"])
def test_follow_the_proxy_on_stereo(name, tmp_path, run, proxy):
    """The single-target pipeline (colour detector, silhouette range) on the orange proxy,
    for 30 s: more than a lap of the circle (19 s) and of the rectangle (14 s)."""
    s, _ = run(name, tmp_path / name, *proxy, "--duration", 30)
    assert s.perception_mode == "stereo" and s.world == "pybullet"
    assert s.capture_time is not None
    assert s.rms_distance_error <= 0.15
    assert s.rms_bearing_error_deg <= 3.0
    assert s.lost_events == 0 and s.collisions == 0
    assert s.perception.range_rmse is not None and s.identity is None


def test_out_of_view_search_and_reacquire(tmp_path, run, proxy):
    """The person walks behind a pillar, out of view: the robot holds, then turns toward
    where the person went (left, counter-clockwise), finds them again and follows."""
    s, c = run("follow_occluded", tmp_path / "occ", *proxy)
    assert s.lost_events >= 1
    search = c["mode"] == 2
    assert search.any()
    assert np.all(c["v_ref"][search] == 0.0) and np.all(c["omega_ref"][search] == 1.5)
    first_search = np.flatnonzero(search)[0]
    hold = c["mode"][:first_search] == 1
    assert hold.any()  # held before searching
    last_search = np.flatnonzero(search)[-1]
    after = slice(last_search + 1, None)
    assert np.mean(c["est_valid"][after]) > 0.95  # reacquired, and kept
    assert s.capture_time is not None and s.rms_distance_error < 0.15
    assert s.collisions == 0


def test_crossing_occluder_is_a_dropout_not_a_loss_of_track(tmp_path, run, proxy):
    """A box crossing between robot and person blanks a few frames (the scene fault does what
    it claims); hold bridges it and tracking continues. Without the clutter nothing drops."""
    start = ("--set", "target.waypoints=[[2.5,0.0],[14.0,0.0]]")  # the box passes between
    s, c = run("follow_crossing", tmp_path / "cross", *proxy, *start)
    frames = c["est_valid"][::4]
    # the dropped frames are bridged by the hold: no lost event
    assert s.lost_events == 0 and s.dropped_frames >= 1 and 0.9 < frames.mean() < 1.0
    assert s.capture_time is not None and s.rms_distance_error < 0.15
    assert s.collisions == 0
    clear, _ = run(
        "follow_crossing", tmp_path / "clear", *proxy, *start, "--set", "scene.obstacles=[]"
    )
    assert clear.lost_events == 0 and clear.dropped_frames == 0 and clear.valid_fraction == 1.0
