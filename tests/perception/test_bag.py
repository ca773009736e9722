"""`stereotrack process BAG`: ROS 1 bags, ROS 2 bags (sqlite3, mcap) and .mcap files, each
written by rosbags itself from a dumped frames folder, give the folder's estimates."""

from __future__ import annotations

import csv
import math
import shutil

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from stereotrack.perception.bag import BagError, decode_image, match_stamps, to_rgb8
from stereotrack.perception.calib import load_calibration
from stereotrack.sim.cli import main

ROS1 = get_typestore(Stores.ROS1_NOETIC)
# noetic's store lacks tf2_msgs (a ROS 1 /tf carries it all the same)
ROS1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                 "tf2_msgs/msg/TFMessage"))  # fmt: skip
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
LEFT_FRAME, RIGHT_FRAME = "left_camera_optical_frame", "right_camera_optical_frame"


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "run"
    assert main(["run", "follow_circle", "--duration", "1", "--dump-images", "--out", str(out),
                 "--no-plots"]) == 0  # fmt: skip
    est = out / "folder.csv"
    assert main(["process", str(out / "frames"), "--out", str(est)]) == 0
    return out / "frames", rows(est)


class Messages:
    """ROS messages of one typestore (ROS 1 spells CameraInfo's matrices in capitals)."""

    def __init__(self, ts, ros1: bool) -> None:
        self.ts, self.ros1 = ts, ros1
        T = ts.types
        self.Time, self.Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def header(self, ns: int, frame_id: str):
        stamp = self.Time(sec=ns // 10**9, nanosec=ns % 10**9)
        if self.ros1:
            return self.Header(seq=0, stamp=stamp, frame_id=frame_id)
        return self.Header(stamp=stamp, frame_id=frame_id)

    def image(self, ns, frame_id, rgb):
        h, w = rgb.shape[:2]
        return self.ts.types["sensor_msgs/msg/Image"](
            header=self.header(ns, frame_id), height=h, width=w, encoding="rgb8",
            is_bigendian=0, step=3 * w, data=np.ascontiguousarray(rgb).reshape(-1),
        )  # fmt: skip

    def compressed(self, ns, frame_id, rgb, fmt="png"):
        ok, buf = cv2.imencode(f".{fmt}", np.ascontiguousarray(rgb[:, :, ::-1]))
        assert ok
        return self.ts.types["sensor_msgs/msg/CompressedImage"](
            header=self.header(ns, frame_id), format=fmt, data=buf.reshape(-1)
        )

    def camera_info(self, ns, frame_id, calib, side):
        M, D, R, P = (
            (calib.M1, calib.D1, calib.R1, calib.P1) if side == "left"
            else (calib.M2, calib.D2, calib.R2, calib.P2)
        )  # fmt: skip
        T = self.ts.types
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        mats = {"D": np.asarray(D, float), "K": np.asarray(M, float).ravel(),
                "R": np.asarray(R, float).ravel(), "P": np.asarray(P, float).ravel()}  # fmt: skip
        if not self.ros1:
            mats = {k.lower(): v for k, v in mats.items()}
        w, h = calib.image_size
        return T["sensor_msgs/msg/CameraInfo"](
            header=self.header(ns, frame_id), height=h, width=w, distortion_model="plumb_bob",
            binning_x=0, binning_y=0, roi=roi, **mats,
        )  # fmt: skip

    def tf(self, ns, parent, child, T4):
        T = self.ts.types
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(T4[:3, :3]).as_quat()
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=T4[0, 3], y=T4[1, 3], z=T4[2, 3]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )  # fmt: skip
        return T["tf2_msgs/msg/TFMessage"](transforms=[tf])


def _frames_messages(frames_dir, m: Messages, compressed: bool, jitter_ns: int = 0,
                     drop_right: tuple[int, ...] = ()):  # fmt: skip
    """(topic, msgtype, ns, message) of the folder: images, camera_info, the static mount."""
    calib = load_calibration(frames_dir)
    stamps = {
        int(r["frame"]): round(float(r["t"]) * 1e9) for r in rows(frames_dir / "timestamps.csv")
    }
    kind = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    suffix = "/compressed" if compressed else ""
    out = [("/tf_static", "tf2_msgs/msg/TFMessage", 0,
            m.tf(0, "base_footprint", LEFT_FRAME, calib.T_robot_cam))]  # fmt: skip
    for frame, ns in sorted(stamps.items()):
        ns = ns + 10**9  # stamps start at 1 s (a ROS 1 bag cannot hold time 0)
        for side, fid in (("left", LEFT_FRAME), ("right", RIGHT_FRAME)):
            if side == "right" and frame in drop_right:
                continue
            t = ns + (jitter_ns * (1 if frame % 2 else -1) if side == "right" else 0)
            rgb = cv2.imread(str(frames_dir / side / f"{frame:06d}.png"))[:, :, ::-1]
            msg = m.compressed(t, fid, rgb) if compressed else m.image(t, fid, rgb)
            out.append((f"/stereo/{side}/image_raw{suffix}", kind, t, msg))
            out.append((f"/stereo/{side}/camera_info", "sensor_msgs/msg/CameraInfo", t,
                        m.camera_info(t, fid, calib, side)))  # fmt: skip
    return out


def write_ros1(path, messages):
    with Writer1(path) as w:
        conns = {}
        for topic, kind, ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, kind, typestore=ROS1)
            w.write(conns[topic], ns, ROS1.serialize_ros1(msg, kind))


def write_ros2(path, messages, storage):
    with Writer2(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, kind, ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, kind, typestore=ROS2)
            w.write(conns[topic], ns, ROS2.serialize_cdr(msg, kind))


def _same_estimates(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g["valid"] == w["valid"]
        for key in ("est_x", "est_y"):
            a, b = float(g[key]), float(w[key])
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9


@pytest.mark.slow
def test_ros1_bag_with_compressed_images_gives_the_folder_estimates(frames, tmp_path, capsys):
    frames_dir, folder = frames
    bag = tmp_path / "stereo.bag"
    write_ros1(bag, _frames_messages(frames_dir, Messages(ROS1, True), compressed=True,
                                     jitter_ns=2_000_000))  # fmt: skip
    out = tmp_path / "bag.csv"
    assert main(["process", str(bag), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "/stereo/left/image_raw/compressed" in text and "base_footprint" in text
    got = rows(out)
    _same_estimates(got, folder)
    t0 = [round(float(r["t"]) * 1e9) + 10**9 for r in rows(frames_dir / "timestamps.csv")]
    assert [int(r["stamp_ns"]) for r in got] == t0
    assert all(abs(int(r["right_stamp_ns"]) - int(r["stamp_ns"])) == 2_000_000 for r in got)
    assert [r["t"] for r in got][:2] == [f"{t0[0] // 10**9}.{t0[0] % 10**9:09d}",
                                         f"{t0[1] // 10**9}.{t0[1] % 10**9:09d}"]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_ros2_bag_with_raw_images_gives_the_folder_estimates(frames, tmp_path, storage, capsys):
    frames_dir, _ = frames
    bag = tmp_path / "bag2"
    write_ros2(bag, _frames_messages(frames_dir, Messages(ROS2, False), compressed=False,
                                     drop_right=(4,)), storage)  # fmt: skip
    out = tmp_path / "bag.csv"
    assert main(["process", str(bag), "--out", str(out)]) == 0
    assert "1 unmatched images" in capsys.readouterr().out
    # the folder without that right image: a bad frame there, an unmatched left image here
    gap = tmp_path / "gap"
    shutil.copytree(frames_dir, gap)
    (gap / "right" / "000004.png").unlink()
    assert main(["process", str(gap), "--out", str(tmp_path / "gap.csv")]) == 0
    want = rows(tmp_path / "gap.csv")
    got = rows(out)
    assert got[4]["valid"] == "0" and got[4]["right_stamp_ns"] == ""
    _same_estimates(got, want)
    if storage == StoragePlugin.MCAP:  # the bare .mcap file inside the folder reads too
        (mcap,) = bag.glob("*.mcap")
        assert main(["process", str(mcap), "--out", str(tmp_path / "m.csv")]) == 0
        _same_estimates(rows(tmp_path / "m.csv"), want)


@pytest.mark.slow
def test_bag_without_camera_info_needs_calib(frames, tmp_path, capsys):
    frames_dir, folder = frames
    msgs = [m for m in _frames_messages(frames_dir, Messages(ROS2, False), compressed=False)
            if "camera_info" not in m[0]]  # fmt: skip
    bag = tmp_path / "noinfo"
    write_ros2(bag, msgs, StoragePlugin.MCAP)
    assert main(["process", str(bag), "--out", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err
    assert "/stereo/left/camera_info" in err and "--calib" in err and err.count("\n") == 1
    assert main(["process", str(bag), "--calib", str(frames_dir / "calib.yaml"),
                 "--out", str(tmp_path / "e.csv")]) == 0  # fmt: skip
    _same_estimates(rows(tmp_path / "e.csv"), folder)


@pytest.mark.slow
def test_topic_choice_and_its_errors(frames, tmp_path, capsys):
    frames_dir, _ = frames
    msgs = _frames_messages(frames_dir, Messages(ROS2, False), compressed=False)[:9]
    extra = [(t.replace("/stereo/", "/other/"), k, ns, m) for t, k, ns, m in msgs if "image" in t]
    bag = tmp_path / "two"
    write_ros2(bag, msgs + extra, StoragePlugin.MCAP)
    assert main(["process", str(bag), "--out", str(tmp_path / "e.csv")]) == 2
    assert "several left/right image topic pairs" in capsys.readouterr().err
    assert main(["process", str(bag), "--left-topic", "/nope", "--right-topic", "/x",
                 "--out", str(tmp_path / "e.csv")]) == 2  # fmt: skip
    assert "/nope: no such image topic" in capsys.readouterr().err
    assert main(["process", str(bag), "--left-topic", "/stereo/left/image_raw",
                 "--out", str(tmp_path / "e.csv")]) == 0  # fmt: skip
    (tmp_path / "bad.bag").write_bytes(b"not a bag")
    assert main(["process", str(tmp_path / "bad.bag")]) == 2
    err = capsys.readouterr().err
    assert "bad.bag" in err and "not a readable bag" in err and err.count("\n") == 1


def test_decode_encodings():
    m = Messages(ROS2, False)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    Image = ROS2.types["sensor_msgs/msg/Image"]

    def image(enc, arr, step, big=0):
        h, w = arr.shape[:2]
        raw = np.ascontiguousarray(arr).view(np.uint8).reshape(h, -1)
        padded = np.zeros((h, step), np.uint8)
        padded[:, : raw.shape[1]] = raw
        return Image(header=m.header(0, ""), height=h, width=w, encoding=enc,
                     is_bigendian=big, step=step, data=padded.reshape(-1))  # fmt: skip

    kind = "sensor_msgs/msg/Image"
    assert np.array_equal(decode_image(image("rgb8", rgb, 24), kind), rgb)  # padded rows
    assert np.array_equal(decode_image(image("bgr8", rgb[:, :, ::-1], 21), kind), rgb)
    bgra = np.dstack([rgb[:, :, ::-1], np.full((5, 7), 9, np.uint8)])
    assert np.array_equal(decode_image(image("bgra8", bgra, 28), kind), rgb)
    gray = rgb[:, :, 0]
    assert np.array_equal(decode_image(image("mono8", gray, 8), kind), gray)
    g16 = (gray.astype(np.uint16) << 4) | 5  # a 12-bit camera
    assert np.array_equal(decode_image(image("mono16", g16.astype("<u2"), 14), kind), g16)
    assert np.array_equal(decode_image(image("mono16", g16.astype(">u2"), 16, big=1), kind), g16)
    l8, r8 = to_rgb8(g16, g16 >> 1)
    assert l8.shape == (5, 7, 3) and np.array_equal(l8[:, :, 0], gray)  # 12 → 8 bit: >> 4
    assert np.array_equal(r8[:, :, 1], gray >> 1)  # the same shift for both images
    with pytest.raises(BagError, match="bayer_rggb8"):
        decode_image(image("bayer_rggb8", gray, 7), kind)
    ckind = "sensor_msgs/msg/CompressedImage"
    assert np.array_equal(decode_image(m.compressed(0, "", rgb, "png"), ckind), rgb)
    smooth = np.dstack([np.tile(np.linspace(0, 250, 32, dtype=np.uint8), (24, 1))] * 3)
    jpeg = decode_image(m.compressed(0, "", smooth, "jpg"), ckind)
    assert jpeg.shape == smooth.shape and np.abs(jpeg.astype(int) - smooth).max() < 12


def test_match_stamps():
    left = [0, 100, 200, 300, 400]
    right = [5, 98, 260, 301, 302, 900]
    assert match_stamps(left, right, 10) == [(0, 0), (1, 1), (3, 3)]
    assert match_stamps(left, right, 0) == []
    assert match_stamps([0, 1], [1], 5) == [(1, 0)]  # the closer one wins


@pytest.mark.slow
def test_people_detector_offline_follows_the_walking_humanoid(frames, tmp_path, capsys):
    """``--detector people`` on a run's dumped frames of the walking humanoid (no colour to go
    by): everyone found from geometry, tracked, the person followed chosen as in the loop.
    Against the run's ground truth its estimates are centimetres off, where the colour
    detector's are metres; through an MCAP bag of the same frames the estimates are the
    folder's."""
    frames_dir, colour = frames
    out = tmp_path / "people.csv"
    assert main(["process", str(frames_dir), "--detector", "people", "--out", str(out)]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    got = rows(out)
    valid = [r for r in got if r["valid"] == "1"]
    assert len(valid) >= 0.8 * len(got) and {r["detector"] for r in got} == {"people"}
    assert {r["reason"] for r in valid} <= {"tracking", "coasting"}
    err = np.array([math.hypot(float(r["err_x"]), float(r["err_y"])) for r in valid])
    assert np.sqrt(np.mean(err**2)) < 0.1, line
    colour_err = [math.hypot(float(r["err_x"]), float(r["err_y"])) for r in colour
                  if r["valid"] == "1"]  # fmt: skip
    assert not colour_err or np.sqrt(np.mean(np.square(colour_err))) > 5 * np.sqrt(np.mean(err**2))
    bag = tmp_path / "bag2"
    write_ros2(bag, _frames_messages(frames_dir, Messages(ROS2, False), compressed=False),
               StoragePlugin.MCAP)  # fmt: skip
    assert (
        main(["process", str(bag), "--detector", "people", "--out", str(tmp_path / "b.csv")]) == 0
    )
    _same_estimates(rows(tmp_path / "b.csv"), got)
