"""A run as a ROS 2 MCAP file (``run --mcap``, ``export RUN_DIR --mcap``): Foxglove plays it,
``rosbags`` reads it.

Messages are standard ROS 2 (Humble) definitions, serialised as CDR by rosbags, each channel
with its ``ros2msg`` schema; stamps (header and log time) are the simulation clock. Frames are
REP-103/REP-105: ``world`` (the simulator's) → ``odom`` (identity: odometry here is the
simulator's true pose) → ``base_link`` (the axle midpoint, wheel radius above the floor) →
``base_footprint`` (its projection on the floor: the robot frame of the estimates) and the
cameras' optical frames (X right, Y down, Z forward).

========================================  ==============================  ===================
topic                                     type                            rate
========================================  ==============================  ===================
/stereo/left/image_raw/compressed         sensor_msgs/CompressedImage     per frame (png)
/stereo/right/image_raw/compressed        sensor_msgs/CompressedImage     per frame (png)
/stereo/left/camera_info, right/…         sensor_msgs/CameraInfo          per frame
/stereo/disparity                         sensor_msgs/Image (32FC1, px;   per frame
                                          NaN = invalid)
/people/<id>/truth                        geometry_msgs/PointStamped      per frame (world)
/people/<id>/estimate                     geometry_msgs/PointStamped      per frame
                                                                          (base_footprint)
/people/markers                           visualization_msgs/MarkerArray  per frame
/tf                                       tf2_msgs/TFMessage              per control step
/tf_static                                tf2_msgs/TFMessage              once
/odom                                     nav_msgs/Odometry               per control step
/cmd_vel                                  geometry_msgs/Twist             per control step
========================================  ==============================  ===================

The people are what the caller gives (:class:`Person`: the true people in the world frame;
:class:`Track`: the tracker's people in the robot frame): today the target and the single
estimate of it.
"""

from __future__ import annotations

import csv
import math
import os
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from stereotrack.perception.calib import StereoCalibration, load_calibration
from stereotrack.perception.dispio import read_disparity
from stereotrack.sim.worlds.camera import StereoRig

__all__ = ["McapRecorder", "Person", "RunRecord", "Track", "export_mcap"]

LEFT_OPTICAL, RIGHT_OPTICAL = "left_camera_optical_frame", "right_camera_optical_frame"
TOPICS = {
    "left": "/stereo/left/image_raw/compressed",
    "right": "/stereo/right/image_raw/compressed",
    "left_info": "/stereo/left/camera_info",
    "right_info": "/stereo/right/camera_info",
    "disparity": "/stereo/disparity",
    "markers": "/people/markers",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "odom": "/odom",
    "cmd_vel": "/cmd_vel",
}
_TYPES = {
    "left": "sensor_msgs/msg/CompressedImage",
    "right": "sensor_msgs/msg/CompressedImage",
    "left_info": "sensor_msgs/msg/CameraInfo",
    "right_info": "sensor_msgs/msg/CameraInfo",
    "disparity": "sensor_msgs/msg/Image",
    "markers": "visualization_msgs/msg/MarkerArray",
    "tf": "tf2_msgs/msg/TFMessage",
    "tf_static": "tf2_msgs/msg/TFMessage",
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": "geometry_msgs/msg/Twist",
}
POINT = "geometry_msgs/msg/PointStamped"
_PERSON_HEIGHT = 1.7  # [m] marker size of a person
_PERSON_RADIUS = 0.25


@dataclass(frozen=True)
class Person:
    """A true person: ``id``, position (x, y) [m] and heading ``yaw`` [rad, CCW from world x;
    NaN if unknown] in the world frame."""

    id: str
    x: float
    y: float
    yaw: float = math.nan


@dataclass(frozen=True)
class Track:
    """A person as the robot's perception or tracker has it: ``id`` and position (x, y) [m]
    in the robot frame (base_footprint, REP-103: x forward, y left)."""

    id: str
    x: float
    y: float


@cache
def _typestore():
    from rosbags.typesys import Stores, get_typestore  # slow to import: only when recording

    return get_typestore(Stores.ROS2_HUMBLE)


_NUMPY = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _default(node) -> object:
    from rosbags.interfaces import Nodetype  # slow to import (rosbags): only when recording

    kind, spec = node
    if kind == Nodetype.BASE:
        name = spec[0]
        if name == "string":
            return ""
        return False if name == "bool" else (0.0 if name.startswith("float") else 0)
    if kind == Nodetype.NAME:
        return make(spec)
    inner, n = spec
    if inner[0] == Nodetype.BASE and inner[1][0] != "string":
        return np.zeros(n if kind == Nodetype.ARRAY else 0, dtype=_NUMPY[inner[1][0]])
    return [_default(inner) for _ in range(n)] if kind == Nodetype.ARRAY else []


def make(msgtype: str, **fields_: object):
    """A ROS 2 message of ``msgtype`` with ``fields_`` set and every other field at its zero
    value (rosbags' message classes want all of them)."""
    ts = _typestore()
    _, defs = ts.fielddefs[msgtype]
    kwargs = {name: fields_[name] if name in fields_ else _default(node) for name, node in defs}
    unknown = set(fields_) - {name for name, _ in defs}
    if unknown:
        raise TypeError(f"{msgtype}: no field(s) {', '.join(sorted(unknown))}")
    return ts.types[msgtype](**kwargs)


def _stamp(ns: int):
    return make("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame_id: str):
    return make("std_msgs/msg/Header", stamp=_stamp(ns), frame_id=frame_id)


def _quat(yaw: float = 0.0, R: np.ndarray | None = None):
    if R is None:
        return make("geometry_msgs/msg/Quaternion", z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))
    m = np.asarray(R, dtype=float)
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0
    y = math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0
    z = math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0
    x = math.copysign(x, m[2, 1] - m[1, 2])
    y = math.copysign(y, m[0, 2] - m[2, 0])
    z = math.copysign(z, m[1, 0] - m[0, 1])
    return make("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def _transform(
    ns: int,
    parent: str,
    child: str,
    T: np.ndarray | None = None,
    yaw: float = 0.0,
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
):
    if T is not None:
        xyz = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
    return make(
        "geometry_msgs/msg/TransformStamped",
        header=_header(ns, parent),
        child_frame_id=child,
        transform=make(
            "geometry_msgs/msg/Transform",
            translation=make("geometry_msgs/msg/Vector3", x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=_quat(yaw, None if T is None else T[:3, :3]),
        ),
    )


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


class McapRecorder:
    """Writes the messages of a run, in time order, to a ROS 2 MCAP file.

    Args:
        path: the ``.mcap`` file (created; its folder must exist).
        calib: the stereo calibration of the images (camera_info), or None without images.
        T_base_left, T_base_right: 4×4 base_link-from-optical-frame mounts of the cameras.
        base_height: base_link's height over the floor [m] (the wheel radius).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        calib: StereoCalibration | None,
        T_base_left: np.ndarray,
        T_base_right: np.ndarray,
        base_height: float,
    ) -> None:
        from mcap.writer import CompressionType, Writer  # slow to import: only when recording

        self.path = Path(path)
        self.calib = calib
        self.base_height = float(base_height)
        self._file = open(self.path, "wb")  # closed by close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="stereotrack")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._static = (np.asarray(T_base_left, float), np.asarray(T_base_right, float))
        self._static_written = False
        self._closed = False

    # ----------------------------------------------------------------- plumbing
    def _channel(self, topic: str, msgtype: str) -> int:
        if topic not in self._channels:
            if msgtype not in self._schemas:
                text, _ = _typestore().generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=text.encode()
                )
            cid = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype]
            )
            self._channels[topic] = (cid, msgtype)
        return self._channels[topic][0]

    def _write(self, topic: str, msgtype: str, ns: int, msg: object) -> None:
        cid = self._channel(topic, msgtype)
        data = _typestore().serialize_cdr(msg, msgtype)
        seq = self._seq.get(topic, 0)
        self._writer.add_message(cid, log_time=ns, data=bytes(data), publish_time=ns, sequence=seq)
        self._seq[topic] = seq + 1
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _write_static(self, ns: int) -> None:
        T_left, T_right = self._static
        footprint = np.eye(4)
        footprint[2, 3] = -self.base_height
        msg = make(
            "tf2_msgs/msg/TFMessage",
            transforms=[
                _transform(ns, "world", "odom"),
                _transform(ns, "base_link", "base_footprint", footprint),
                _transform(ns, "base_link", LEFT_OPTICAL, T_left),
                _transform(ns, "base_link", RIGHT_OPTICAL, T_right),
            ],
        )
        self._write(TOPICS["tf_static"], _TYPES["tf_static"], ns, msg)
        self._static_written = True

    # ----------------------------------------------------------------- per control step
    def control(
        self,
        t: float,
        pose: tuple[float, float, float],
        v: float,
        omega: float,
        v_ref: float,
        omega_ref: float,
    ) -> None:
        """One control step: the robot's pose (x, y [m], θ [rad], world frame), its speeds
        v [m/s], ω [rad/s] and the commanded v_ref, ω_ref."""
        ns = _ns(t)
        if not self._static_written:
            self._write_static(ns)
        x, y, th = (float(c) for c in pose)
        tf = _transform(ns, "odom", "base_link", yaw=th, xyz=(x, y, self.base_height))
        self._write(TOPICS["tf"], _TYPES["tf"], ns, make(_TYPES["tf"], transforms=[tf]))
        V3 = "geometry_msgs/msg/Vector3"
        odom = make(
            _TYPES["odom"],
            header=_header(ns, "odom"),
            child_frame_id="base_link",
            pose=make(
                "geometry_msgs/msg/PoseWithCovariance",
                pose=make(
                    "geometry_msgs/msg/Pose",
                    position=make("geometry_msgs/msg/Point", x=x, y=y, z=self.base_height),
                    orientation=_quat(th),
                ),
            ),
            twist=make(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=make(
                    "geometry_msgs/msg/Twist",
                    linear=make(V3, x=float(v)),
                    angular=make(V3, z=float(omega)),
                ),
            ),
        )
        self._write(TOPICS["odom"], _TYPES["odom"], ns, odom)
        cmd = make(
            _TYPES["cmd_vel"], linear=make(V3, x=float(v_ref)), angular=make(V3, z=float(omega_ref))
        )
        self._write(TOPICS["cmd_vel"], _TYPES["cmd_vel"], ns, cmd)

    # ----------------------------------------------------------------- per camera frame
    def frame(
        self,
        t: float,
        *,
        left_png: bytes | None = None,
        right_png: bytes | None = None,
        disparity: np.ndarray | None = None,
        people: Sequence[Person] = (),
        tracks: Sequence[Track] = (),
    ) -> None:
        """One camera frame: the PNG-encoded images, the disparity [px] (NaN invalid), the
        true people and the tracks (see the module doc for the topics)."""
        ns = _ns(t)
        if not self._static_written:
            self._write_static(ns)
        if left_png is not None or right_png is not None:
            for side, png, fid in (
                ("left", left_png, LEFT_OPTICAL),
                ("right", right_png, RIGHT_OPTICAL),
            ):
                if png is None:
                    continue
                msg = make(
                    _TYPES[side],
                    header=_header(ns, fid),
                    format="png",
                    data=np.frombuffer(png, dtype=np.uint8),
                )
                self._write(TOPICS[side], _TYPES[side], ns, msg)
                if self.calib is not None:
                    info = self._camera_info(ns, side, fid)
                    self._write(TOPICS[f"{side}_info"], _TYPES[f"{side}_info"], ns, info)
        if disparity is not None:
            d = np.ascontiguousarray(disparity, dtype="<f4")
            h, w = d.shape
            msg = make(
                _TYPES["disparity"],
                header=_header(ns, LEFT_OPTICAL),
                height=h,
                width=w,
                encoding="32FC1",
                is_bigendian=0,
                step=4 * w,
                data=d.view(np.uint8).reshape(-1),
            )
            self._write(TOPICS["disparity"], _TYPES["disparity"], ns, msg)
        P = "geometry_msgs/msg/Point"
        for person in people:
            msg = make(
                POINT,
                header=_header(ns, "world"),
                point=make(P, x=float(person.x), y=float(person.y)),
            )
            self._write(f"/people/{person.id}/truth", POINT, ns, msg)
        for track in tracks:
            msg = make(
                POINT,
                header=_header(ns, "base_footprint"),
                point=make(P, x=float(track.x), y=float(track.y)),
            )
            self._write(f"/people/{track.id}/estimate", POINT, ns, msg)
        self._write(TOPICS["markers"], _TYPES["markers"], ns, self._markers(ns, people, tracks))

    def _camera_info(self, ns: int, side: str, frame_id: str):
        c = self.calib
        M, D, R, P = (c.M1, c.D1, c.R1, c.P1) if side == "left" else (c.M2, c.D2, c.R2, c.P2)
        w, h = c.image_size
        return make(
            "sensor_msgs/msg/CameraInfo",
            header=_header(ns, frame_id),
            width=w,
            height=h,
            distortion_model="rational_polynomial" if len(D) == 8 else "plumb_bob",
            d=np.asarray(D, np.float64),
            k=np.asarray(M, np.float64).ravel(),
            r=np.asarray(R, np.float64).ravel(),
            p=np.asarray(P, np.float64).ravel(),
        )

    def _markers(self, ns: int, people: Sequence[Person], tracks: Sequence[Track]):
        """A cylinder and a label per person: the true ones (world frame, translucent green)
        and the tracked ones (robot frame, orange); a DELETEALL first, so that a person who
        is gone from this frame is gone from the display."""
        markers = [make(_MARKER, header=_header(ns, "world"), action=3)]
        for frame_id, items, rgba, group in (
            ("world", people, (0.2, 0.8, 0.2, 0.35), "truth"),
            ("base_footprint", tracks, (0.9, 0.3, 0.1, 0.8), "tracks"),
        ):
            for item in items:
                if math.isfinite(item.x) and math.isfinite(item.y):
                    header = _header(ns, frame_id)
                    markers += _person_markers(header, group, len(markers), item, rgba)
        return make(_TYPES["markers"], markers=markers)

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------- a run folder
class RunFolderError(ValueError):
    """A run folder that cannot be exported: one line naming the file and the problem."""


@dataclass
class RunRecord:
    """What a run folder holds, read by column name: trajectory.csv (every control step),
    config.toml (rates, wheel radius, camera mount) and frames/ when the run dumped it."""

    root: Path
    columns: dict[str, np.ndarray]
    perception_rows: np.ndarray  # trajectory rows at which perception ran
    wheel_radius: float
    calib: StereoCalibration | None = None  # frames/calib.yaml
    frames: list[tuple[int, float]] = field(default_factory=list)  # (frame, t) of frames/
    frames_dir: Path | None = None

    @classmethod
    def read(
        cls, root: str | os.PathLike, frames_dir: str | os.PathLike | None = None
    ) -> RunRecord:
        """Read ``root`` (and its frames from ``frames_dir``, default ``root/frames``)."""
        root = Path(root)
        traj = root / "trajectory.csv"
        if not traj.is_file():
            raise RunFolderError(f"{root}: not a run folder (no trajectory.csv)")
        with open(traj, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            try:
                data = np.array([[float(v) for v in row] for row in reader], dtype=float)
            except ValueError:
                raise RunFolderError(f"{traj}: not a number in a row") from None
        need = (
            "t",
            "robot_x",
            "robot_y",
            "robot_theta",
            "v",
            "omega",
            "v_ref",
            "omega_ref",
            "target_x",
            "target_y",
            "est_x",
            "est_y",
            "est_valid",
        )
        missing = [c for c in need if c not in header]
        if missing:
            raise RunFolderError(f"{traj}: missing column(s) {', '.join(missing)}")
        data = data.reshape(-1, len(header))
        columns = {name: data[:, i] for i, name in enumerate(header)}
        cfg: dict = {}
        cfg_path = root / "config.toml"
        if cfg_path.is_file():
            try:
                cfg = tomllib.loads(cfg_path.read_text(encoding="utf-8"))
            except tomllib.TOMLDecodeError as exc:
                raise RunFolderError(f"{cfg_path}: not TOML ({exc})") from None
        rates = cfg.get("rates", {})
        every = max(
            1, round(float(rates.get("control", 120.0)) / float(rates.get("perception", 30.0)))
        )
        wheel = float(cfg.get("robot", {}).get("wheel_radius", 0.05))
        rec = cls(root, columns, np.arange(0, len(data), every), wheel)
        fdir = Path(frames_dir) if frames_dir is not None else root / "frames"
        rec.frames_dir = fdir
        if (fdir / "timestamps.csv").is_file():
            rec.calib = load_calibration(fdir / "calib.yaml")
            with open(fdir / "timestamps.csv", newline="") as f:
                rec.frames = [(int(r["frame"]), float(r["t"])) for r in csv.DictReader(f)]
            t = columns["t"]
            rows = np.searchsorted(t, [ft for _, ft in rec.frames])
            rows = np.clip(rows, 0, max(len(t) - 1, 0))
            if len(t) and not np.allclose(t[rows], [ft for _, ft in rec.frames], atol=1e-9):
                raise RunFolderError(
                    f"{fdir / 'timestamps.csv'}: frame times are not control "
                    "steps of trajectory.csv"
                )
            rec.perception_rows = rows
        return rec

    def mounts(self) -> tuple[np.ndarray, np.ndarray]:
        """base_link-from-optical transforms of the left and right cameras: frames/calib.yaml's
        footprint mount lowered by the wheel radius, the right camera B along the left's X."""
        if self.calib is not None and self.calib.T_robot_cam is not None:
            T_left = np.array(self.calib.T_robot_cam, dtype=float)
            baseline = self.calib.baseline
        else:
            T_left, baseline = self._mount_from_config()
        T_left[2, 3] -= self.wheel_radius
        T_right = T_left.copy()
        T_right[:3, 3] = T_left[:3, 3] + T_left[:3, :3] @ np.array([baseline, 0.0, 0.0])
        return T_left, T_right

    def _mount_from_config(self) -> tuple[np.ndarray, float]:
        cam = {}
        cfg_path = self.root / "config.toml"
        if cfg_path.is_file():
            cam = tomllib.loads(cfg_path.read_text(encoding="utf-8")).get("camera", {})
        keys = ("baseline", "mount_forward", "mount_height", "pitch")
        rig = StereoRig(**{k: float(cam[k]) for k in keys if k in cam})
        return rig.mount_pose_robot(0.0), rig.baseline

    def people(self, row: int) -> list[Person]:
        """The true people at a trajectory row: today the target (heading from its motion)."""
        c = self.columns
        x, y = c["target_x"], c["target_y"]
        j = min(row + 1, len(x) - 1)
        i = j - 1 if j > 0 else 0
        yaw = math.atan2(y[j] - y[i], x[j] - x[i]) if (x[j], y[j]) != (x[i], y[i]) else math.nan
        return [Person("target", float(x[row]), float(y[row]), yaw)]

    def tracks(self, row: int) -> list[Track]:
        """Perception's people at a trajectory row: today the estimate of the target."""
        c = self.columns
        return [Track("target", float(c["est_x"][row]), float(c["est_y"][row]))]


_MARKER = "visualization_msgs/msg/Marker"
_CYLINDER, _TEXT = 3, 9  # Marker types


def _person_markers(header, group: str, first_id: int, item, rgba) -> list:
    """A cylinder (turned to the person's heading, when known) and a text label."""
    yaw = getattr(item, "yaw", math.nan)
    point, vec, colour = (
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Vector3",
        "std_msgs/msg/ColorRGBA",
    )
    body = make(
        "geometry_msgs/msg/Pose",
        position=make(point, x=float(item.x), y=float(item.y), z=0.5 * _PERSON_HEIGHT),
        orientation=_quat(yaw if math.isfinite(yaw) else 0.0),
    )
    label = make(
        "geometry_msgs/msg/Pose",
        position=make(point, x=float(item.x), y=float(item.y), z=_PERSON_HEIGHT + 0.2),
        orientation=_quat(0.0),
    )
    r, g, b, a = rgba
    return [
        make(
            _MARKER,
            header=header,
            ns=group,
            id=first_id,
            type=_CYLINDER,
            pose=body,
            scale=make(vec, x=2 * _PERSON_RADIUS, y=2 * _PERSON_RADIUS, z=_PERSON_HEIGHT),
            color=make(colour, r=r, g=g, b=b, a=a),
        ),
        make(
            _MARKER,
            header=header,
            ns=group,
            id=first_id + 1,
            type=_TEXT,
            pose=label,
            scale=make(vec, z=0.2),
            color=make(colour, r=1.0, g=1.0, b=1.0, a=1.0),
            text=f"{group}: {item.id}",
        ),
    ]


def _png_bytes(path: Path) -> bytes | None:
    return path.read_bytes() if path.is_file() else None


def export_mcap(
    run_dir: str | os.PathLike,
    out: str | os.PathLike,
    frames_dir: str | os.PathLike | None = None,
) -> dict[str, int]:
    """Write a run folder (:class:`RunRecord`) as an MCAP file; returns messages per topic.

    Every control step gives /tf, /odom and /cmd_vel; every perception update (frames/'s
    frames when the run dumped them) the images, camera_info, disparity, people and markers
    (images only when frames/ exists). Estimates are trajectory.csv's est_x, est_y at those
    steps, as they are (NaN included)."""
    rec = RunRecord.read(run_dir, frames_dir)
    T_left, T_right = rec.mounts()
    c = rec.columns
    frame_at = dict(zip(rec.perception_rows.tolist(), [f for f, _ in rec.frames], strict=False))
    fdir = rec.frames_dir
    perception = set(rec.perception_rows.tolist())
    with McapRecorder(out, rec.calib, T_left, T_right, rec.wheel_radius) as mc:
        for k in range(len(c["t"])):
            t = float(c["t"][k])
            mc.control(
                t,
                (c["robot_x"][k], c["robot_y"][k], c["robot_theta"][k]),
                c["v"][k],
                c["omega"][k],
                c["v_ref"][k],
                c["omega_ref"][k],
            )
            if k not in perception:
                continue
            images: dict[str, object] = {}
            frame = frame_at.get(k)
            if frame is not None:
                name = f"{frame:06d}.png"
                images = {
                    "left_png": _png_bytes(fdir / "left" / name),
                    "right_png": _png_bytes(fdir / "right" / name),
                }
                dpath = fdir / "disparity" / name
                if dpath.is_file():
                    images["disparity"] = _disparity(dpath)
            mc.frame(t, people=rec.people(k), tracks=rec.tracks(k), **images)
        return dict(mc.counts)


def _disparity(path: Path) -> np.ndarray:
    try:
        return read_disparity(path)
    except ValueError:  # a frames folder from before the KITTI format: a colour preview
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        return np.full(img.shape if img is not None else (1, 1), np.nan, np.float32)


def iter_topics(path: str | os.PathLike) -> Iterator[tuple[str, str, int, object]]:
    """(topic, msgtype, log time [ns], message) of an MCAP file, read back with rosbags."""
    from rosbags.highlevel import AnyReader  # slow to import: only when reading back

    with AnyReader([Path(path)]) as reader:
        for conn, ns, raw in reader.messages():
            yield conn.topic, conn.msgtype, ns, reader.deserialize(raw, conn.msgtype)
