"""`run --mcap` and `export RUN_DIR --mcap`: a ROS 2 MCAP file that rosbags reads back, with
every topic, one message per frame (or per control step), and trajectory.csv's values."""

from __future__ import annotations

import csv
import math
from collections import defaultdict

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import load_calibration
from stereotrack.sim.cli import main
from stereotrack.sim.output.mcap import iter_topics
from stereotrack.sim.worlds.camera import StereoRig

pytestmark = pytest.mark.slow  # every test here runs the simulator

PER_FRAME = (
    "/stereo/left/image_raw/compressed", "/stereo/right/image_raw/compressed",
    "/stereo/left/camera_info", "/stereo/right/camera_info", "/stereo/disparity",
    "/people/target/truth", "/people/target/estimate", "/people/markers",
)  # fmt: skip
PER_STEP = ("/tf", "/odom", "/cmd_vel")


def read_csv(path):
    """The numeric columns of a CSV."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) for r in rows])
        except ValueError:
            continue
    return out


def read_mcap(path):
    topics = defaultdict(list)
    for topic, kind, ns, msg in iter_topics(path):
        topics[topic].append((kind, ns, msg))
    return topics


def yaw_of(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def matrix_of(tf) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    r = tf.transform.rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    tr = tf.transform.translation
    T[:3, 3] = [tr.x, tr.y, tr.z]
    return T


@pytest.fixture(scope="module")
def run(tmp_path_factory, proxy):
    out = tmp_path_factory.mktemp("mcap") / "run"
    mcap = out.parent / "run.mcap"
    assert main(["run", "follow_circle", *proxy, "--duration", "2", "--dump-images", "--mcap",
                 str(mcap), "--out", str(out), "--no-plots"]) == 0  # fmt: skip
    return out, mcap


def test_every_topic_once_per_frame_or_step_with_the_runs_values(run):
    out, mcap = run
    traj = read_csv(out / "trajectory.csv")
    n_steps, every = len(traj["t"]), 4  # 120 Hz control, 30 Hz camera
    rows = np.arange(0, n_steps, every)
    topics = read_mcap(mcap)
    for topic in PER_FRAME:
        assert len(topics[topic]) == len(rows) == 60, topic
    for topic in PER_STEP:
        assert len(topics[topic]) == n_steps == 240, topic
    assert len(topics["/tf_static"]) == 1
    # stamps (header and log time) are the simulation clock
    for topic in (*PER_FRAME, "/odom"):
        want = traj["t"][rows] if topic in PER_FRAME else traj["t"]
        got = [ns for _, ns, _ in topics[topic]]
        assert np.allclose(np.array(got) * 1e-9, want, atol=1e-9), topic
        if hasattr(topics[topic][0][2], "header"):
            stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                      for _, _, m in topics[topic]]  # fmt: skip
            assert np.allclose(stamps, want, atol=1e-9), topic
    est = [m.point for _, _, m in topics["/people/target/estimate"]]
    assert [p.x for p in est] == traj["est_x"][rows].tolist()  # exactly trajectory.csv's
    assert [p.y for p in est] == traj["est_y"][rows].tolist()
    assert {m.header.frame_id for _, _, m in topics["/people/target/estimate"]} == {
        "base_footprint"
    }
    truth = [m.point for _, _, m in topics["/people/target/truth"]]
    assert [p.x for p in truth] == traj["target_x"][rows].tolist()  # world frame
    odom = [m for _, _, m in topics["/odom"]]
    assert [o.pose.pose.position.x for o in odom] == traj["robot_x"].tolist()
    assert np.allclose([yaw_of(o.pose.pose.orientation) for o in odom], traj["robot_theta"],
                       atol=1e-12)  # fmt: skip
    assert [o.twist.twist.linear.x for o in odom] == traj["v"].tolist()
    cmd = [m for _, _, m in topics["/cmd_vel"]]
    assert [c.linear.x for c in cmd] == traj["v_ref"].tolist()
    assert [c.angular.z for c in cmd] == traj["omega_ref"].tolist()


def test_frames_transforms_and_images(run):
    out, mcap = run
    topics = read_mcap(mcap)
    (static,) = [m for _, _, m in topics["/tf_static"]]
    edges = {(tf.header.frame_id, tf.child_frame_id): matrix_of(tf) for tf in static.transforms}
    assert set(edges) == {("world", "odom"), ("base_link", "base_footprint"),
                          ("base_link", "left_camera_optical_frame"),
                          ("base_link", "right_camera_optical_frame")}  # fmt: skip
    rig = StereoRig()  # the scenario's camera is the default rig
    wheel = 0.05
    for side in ("left", "right"):
        want = rig.mount_pose_robot(wheel, side)
        assert np.allclose(edges[("base_link", f"{side}_camera_optical_frame")], want, atol=1e-12)
    tf0 = topics["/tf"][0][2].transforms[0]
    assert (tf0.header.frame_id, tf0.child_frame_id) == ("odom", "base_link")
    assert tf0.transform.translation.z == pytest.approx(wheel)
    calib = load_calibration(out / "frames")
    info = topics["/stereo/right/camera_info"][0][2]
    assert np.array_equal(np.reshape(info.k, (3, 3)), calib.M2)
    assert np.array_equal(np.reshape(info.p, (3, 4)), calib.P2)
    kind, _, left = topics["/stereo/left/image_raw/compressed"][7]
    assert kind == "sensor_msgs/msg/CompressedImage" and left.format == "png"
    img = cv2.imdecode(np.asarray(left.data, np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(img, cv2.imread(str(out / "frames" / "left" / "000007.png")))
    kind, _, disp = topics["/stereo/disparity"][7]
    assert (kind, disp.encoding, disp.header.frame_id) == (
        "sensor_msgs/msg/Image", "32FC1", "left_camera_optical_frame")  # fmt: skip
    d = np.frombuffer(np.asarray(disp.data, np.uint8).tobytes(), "<f4").reshape(240, 320)
    assert np.isnan(d).any() and np.nanmax(d) > 1  # px; NaN where nothing was matched
    markers = topics["/people/markers"][7][2].markers
    assert markers[0].action == 3  # DELETEALL, then the people of this frame
    assert {m.ns for m in markers[1:]} == {"truth", "tracks"}


def test_process_of_the_mcap_reproduces_the_live_estimates(run, tmp_path):
    out, mcap = run
    est = tmp_path / "est.csv"
    assert main(["process", str(mcap), "--out", str(est)]) == 0
    offline = read_csv(est)
    traj = read_csv(out / "trajectory.csv")
    rows = np.arange(0, len(traj["t"]), 4)
    assert np.abs(offline["est_x"] - traj["est_x"][rows]).max() <= 1e-9
    assert np.abs(offline["est_y"] - traj["est_y"][rows]).max() <= 1e-9


def test_export_is_the_same_file_and_run_without_frames_cleans_up(run, tmp_path, capsys, proxy):
    out, mcap = run
    again = tmp_path / "again.mcap"
    assert main(["export", str(out), "--mcap", str(again)]) == 0
    assert again.read_bytes() == mcap.read_bytes()  # same run, same bytes
    bare = tmp_path / "bare"
    assert main(["run", "follow_circle", *proxy, "--duration", "0.5", "--mcap",
                 str(tmp_path / "b.mcap"),
                 "--out", str(bare), "--no-plots"]) == 0  # fmt: skip
    assert sorted(p.name for p in bare.iterdir()) == ["config.toml", "summary.json",
                                                      "trajectory.csv"]  # fmt: skip
    topics = read_mcap(tmp_path / "b.mcap")
    assert len(topics["/stereo/left/image_raw/compressed"]) == 15
    capsys.readouterr()
    assert main(["export", str(tmp_path / "nothing"), "--mcap", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert "not a run folder" in err and err.count("\n") == 1
    assert main(["export", str(out)]) == 2
    assert "--mcap" in capsys.readouterr().err
    nowhere = tmp_path / "no" / "such.mcap"
    for args in (["export", str(out)], ["run", "paper_circle", "--out", str(tmp_path / "r")]):
        assert main([*args, "--mcap", str(nowhere)]) == 2
        err = capsys.readouterr().err
        assert "no such folder" in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()  # nothing ran


def test_model_world_mcap_has_no_images(tmp_path):
    out = tmp_path / "model"
    mcap = tmp_path / "m.mcap"
    assert main(["run", "paper_circle", "--duration", "1", "--mcap", str(mcap), "--out",
                 str(out), "--no-plots"]) == 0  # fmt: skip
    topics = read_mcap(mcap)
    assert "/stereo/left/image_raw/compressed" not in topics
    traj = read_csv(out / "trajectory.csv")
    assert len(topics["/odom"]) == len(traj["t"])
    assert len(topics["/people/target/estimate"]) > 0


def test_rerun_recording(run, tmp_path):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    out, _ = run
    rrd = tmp_path / "run.rrd"
    assert main(["export", str(out), "--rerun", str(rrd)]) == 0
    rows = defaultdict(int)
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] += chunk.num_rows
    assert rows["/world/robot"] == 240
    for entity in ("/world/robot/left_camera/image", "/world/robot/right_camera/image",
                   "/world/robot/left_camera/depth", "/world/people/truth",
                   "/world/people/estimates", "/plots/est_x"):  # fmt: skip
        assert rows[entity] == 60, entity


def test_people_run_has_everyone_and_the_tracks(tmp_path):
    """A multi-person run: every person's truth from people.csv, the tracker's people from
    tracks.csv, the followed one labelled as the target."""
    out, mcap = tmp_path / "crowd", tmp_path / "crowd.mcap"
    assert main(["run", "follow_crowd", "--world", "model", "--perception", "noisy",
                 "--duration", "2", "--mcap", str(mcap), "--out", str(out),
                 "--no-plots"]) == 0  # fmt: skip
    topics = read_mcap(mcap)
    with open(out / "people.csv", newline="") as f:
        people = list(csv.DictReader(f))
    ids = sorted({int(r["id"]) for r in people})
    assert ids == [0, 1, 2, 3]
    traj = read_csv(out / "trajectory.csv")
    n_frames = len(np.arange(0, len(traj["t"]), 4))
    for pid in ids:
        name = "target" if pid == 0 else f"person_{pid}"
        msgs = topics[f"/people/{name}/truth"]
        want = [(float(r["x"]), float(r["y"])) for r in people if int(r["id"]) == pid]
        assert len(msgs) == n_frames == len(want)
        assert [(m.point.x, m.point.y) for _, _, m in msgs] == want  # people.csv's values
    with open(out / "tracks.csv", newline="") as f:
        tracks = list(csv.DictReader(f))
    assert tracks and {r["is_target"] for r in tracks} == {"0", "1"}
    by_t = defaultdict(list)
    for r in tracks:
        by_t[round(float(r["t"]) * 1e9)].append(r)
    msgs = topics["/people/tracks"]
    assert len(msgs) == n_frames
    for _, ns, m in msgs:
        assert m.header.frame_id == "base_footprint"
        want = [(float(r["x"]), float(r["y"])) for r in by_t.get(ns, [])]
        assert [(p.position.x, p.position.y) for p in m.poses] == want
    labels = [mk.text for mk in topics["/people/markers"][-1][2].markers if mk.type == 9]
    target = [r["track_id"] for r in by_t[max(by_t)] if r["is_target"] == "1"]
    assert [f"target {target[0]}"] == [s for s in labels if s.startswith("target")]
    assert sum(s.startswith("truth") for s in labels) == 4
