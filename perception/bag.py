"""Stereo pairs from ROS bags: ROS 1 ``.bag``, ROS 2 bag folders (sqlite3 or mcap storage) and
bare ``.mcap`` files, read with ``rosbags`` (pure Python, no ROS install).

- **Topics**: ``sensor_msgs/Image`` (mono8, mono16, rgb8, bgr8, rgba8, bgra8 and the
  8UC1/8UC3/16UC1 aliases) or ``sensor_msgs/CompressedImage`` (jpeg, png; OpenCV decodes it,
  colour in OpenCV's BGR order as image_transport writes it). By default the one pair of image
  topics whose names differ only by ``left`` ↔ ``right``.
- **Calibration**: the first ``sensor_msgs/CameraInfo`` on the ``camera_info`` topic beside each
  image topic (same namespace), unless one is given. Images on a topic whose name says
  ``rect`` are taken as already rectified (only the info's P matrices are used).
- **Mount pose**: from ``/tf_static`` (and ``/tf``'s first messages) when it links
  ``base_footprint`` (or ``base_link``) to the left image's ``frame_id``; else the camera is
  assumed at the robot's origin (:data:`~stereotrack.perception.dataset.CAMERA_AT_ORIGIN`).
- **Pairs**: left and right messages matched one to one by header stamp, nearest first, within
  ``slop`` (default: half the median left frame period); the unmatched are counted.

mono16 images become 8 bit by one right shift per pair (the shift that fits the pair's largest
value in 8 bits), so both images of a pair keep the same scale. The bag is read twice (stamps,
then images), so a long bag never sits in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.perception.calib import CalibrationError, StereoCalibration, check_image_size
from stereotrack.perception.dataset import (
    DatasetError,
    FrameJob,
    process_frames,
)
from stereotrack.perception.params import PARAMS
from stereotrack.perception.people.pipeline import PeoplePipelineParams
from stereotrack.perception.stereo.pipeline import PipelineConfig

__all__ = [
    "BagError",
    "BagParams",
    "ImageKind",
    "StereoBag",
    "decode_image",
    "is_bag",
    "match_stamps",
    "process_bag",
]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TF_TYPE = "tf2_msgs/msg/TFMessage"
ROBOT_FRAMES = ("base_footprint", "base_link")
_TF_SCAN_MESSAGES = 50  # /tf messages looked at for a static camera mount


ImageKind = Literal["auto", "raw", "rectified"]


@params_dataclass(frozen=True, config=PARAMS)
class BagParams:
    """How ``process BAG`` reads a bag's stereo stream (the module doc)."""

    left_topic: str | None = Field(
        None, description="[-] left image topic; default: the one pair differing by left/right"
    )
    right_topic: str | None = Field(None, description="[-] right image topic")
    slop: StrictFloat | None = Field(
        None, ge=0, description="[s] largest stamp difference of a pair; default: half the "
        "median left frame period",
    )  # fmt: skip
    images: ImageKind = Field(
        "auto", description="[-] raw or rectified images; auto: the topic name says 'rect'"
    )


class BagError(DatasetError):
    """A bag that cannot be processed: one line naming the file or topic and the problem."""


def is_bag(path: str | Path) -> bool:
    """True for a ``.bag`` or ``.mcap`` file, or a folder holding a ROS 2 ``metadata.yaml``."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in (".bag", ".mcap", ".db3")


# --------------------------------------------------------------------- decoding
_RAW = {
    # encoding: (channels, dtype, colour order)
    "mono8": (1, np.uint8, "gray"),
    "8UC1": (1, np.uint8, "gray"),
    "mono16": (1, np.uint16, "gray"),
    "16UC1": (1, np.uint16, "gray"),
    "rgb8": (3, np.uint8, "rgb"),
    "bgr8": (3, np.uint8, "bgr"),
    "8UC3": (3, np.uint8, "bgr"),
    "rgba8": (4, np.uint8, "rgb"),
    "bgra8": (4, np.uint8, "bgr"),
}


def decode_image(msg: object, msgtype: str) -> np.ndarray:
    """An Image or CompressedImage message → H×W (grey) or H×W×3 RGB array, uint8 or uint16.

    Raises BagError naming the encoding or format it cannot decode.
    """
    if msgtype.endswith("CompressedImage"):
        data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if img is None:
            raise BagError(f"CompressedImage format {msg.format!r}: OpenCV cannot decode it")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        return img
    enc = str(msg.encoding)
    if enc not in _RAW:
        raise BagError(
            f"Image encoding {enc!r} is not supported (supported: {', '.join(_RAW)}; debayer first)"
        )
    ch, dtype, order = _RAW[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    raw = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * ch * itemsize or raw.size < h * step:
        raise BagError(
            f"Image {w}x{h} {enc}: {raw.size} data bytes do not fit step {step} x height {h}"
        )
    rows = raw[: h * step].reshape(h, step)[:, : w * ch * itemsize]
    big = bool(msg.is_bigendian) and itemsize > 1
    img = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(">" if big else "<"))
    img = img.astype(dtype).reshape((h, w, ch) if ch > 1 else (h, w))
    if ch == 4:
        img = img[:, :, :3]
    if order == "bgr":
        img = img[:, :, ::-1]
    return np.ascontiguousarray(img)


def to_rgb8(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A decoded pair as H×W×3 uint8 RGB; 16-bit images are shifted right by the bits that
    fit the pair's largest value in 8 bits (the same shift for both)."""
    out = []
    shift = 0
    if left.dtype == np.uint16 or right.dtype == np.uint16:
        top = int(max(left.max(initial=0), right.max(initial=0)))
        shift = max(0, top.bit_length() - 8)
    for img in (left, right):
        if img.dtype == np.uint16:
            img = (img >> shift).astype(np.uint8)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        out.append(np.ascontiguousarray(img))
    return out[0], out[1]


# --------------------------------------------------------------------- matching
def match_stamps(left: list[int], right: list[int], slop_ns: int) -> list[tuple[int, int]]:
    """Pairs of indices (into ``left``, ``right``) of stamps [ns] at most ``slop_ns`` apart,
    each stamp used once, the closest pairs first; returned in left order."""
    li = np.argsort(np.asarray(left, dtype=np.int64), kind="stable")
    ri = np.argsort(np.asarray(right, dtype=np.int64), kind="stable")
    ls = np.asarray(left, dtype=np.int64)[li]
    rs = np.asarray(right, dtype=np.int64)[ri]
    candidates = []
    for k, t in enumerate(ls):
        j = int(np.searchsorted(rs, t))
        for m in (j - 1, j):
            if 0 <= m < len(rs) and abs(int(rs[m]) - int(t)) <= slop_ns:
                candidates.append((abs(int(rs[m]) - int(t)), int(li[k]), int(ri[m])))
    candidates.sort()
    used_l, used_r, pairs = set(), set(), []
    for _, a, b in candidates:
        if a not in used_l and b not in used_r:
            used_l.add(a)
            used_r.add(b)
            pairs.append((a, b))
    return sorted(pairs)


# --------------------------------------------------------------------- the bag
def _stamp_ns(msg: object) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _frame_id(msg: object) -> str:
    return str(msg.header.frame_id).lstrip("/")


def _pair_topics(images: dict[str, str], left: str | None, right: str | None, path: Path):
    names = sorted(images)
    if left and right:
        for t in (left, right):
            if t not in images:
                raise BagError(
                    f"{path}: topic {t}: no such image topic (image topics: "
                    f"{', '.join(names) or 'none'})"
                )
        return left, right
    pairs = []
    for a in names:
        for old, new in (("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT")):
            if old in a:
                b = a.replace(old, new)
                if b in images and (left in (None, a)) and (right in (None, b)):
                    pairs.append((a, b))
    pairs = sorted(set(pairs))
    if len(pairs) == 1:
        return pairs[0]
    if not pairs:
        raise BagError(
            f"{path}: no pair of image topics differing by left/right (image topics: "
            f"{', '.join(names) or 'none'}); name them with --left-topic and --right-topic"
        )
    listed = "; ".join(f"{a} + {b}" for a, b in pairs)
    raise BagError(f"{path}: several left/right image topic pairs ({listed}); choose one with "
                   "--left-topic and --right-topic")  # fmt: skip


_TRANSPORTS = ("compressed", "compressedDepth", "theora", "zstd")


def _info_topic(image_topic: str) -> str:
    """``/cam/left/image_raw`` and ``/cam/left/image_raw/compressed`` → ``/cam/left/camera_info``
    (image_transport's layout)."""
    parts = image_topic.split("/")
    if len(parts) > 2 and parts[-1] in _TRANSPORTS:
        parts = parts[:-1]
    return "/".join(parts[:-1]) + "/camera_info"


def _info_fields(msg: object) -> dict:
    upper = hasattr(msg, "K")
    return {
        "width": msg.width,
        "height": msg.height,
        "distortion_model": msg.distortion_model,
        **{k: getattr(msg, k if upper else k.lower()) for k in "KDRP"},
    }


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])  # fmt: skip


def _chain(edges: dict[tuple[str, str], np.ndarray], src: str, dst: str) -> np.ndarray | None:
    """``T_src_dst`` (points of dst into src) through the transform tree, or None."""
    adj: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (parent, child), T in edges.items():
        adj.setdefault(parent, []).append((child, T))
        adj.setdefault(child, []).append((parent, np.linalg.inv(T)))
    seen, stack = {src}, [(src, np.eye(4))]
    while stack:
        frame, T = stack.pop()
        if frame == dst:
            return T
        for nxt, step in adj.get(frame, []):
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, T @ step))
    return None


@dataclass
class StereoBag:
    """A bag's stereo stream: topics, calibration, mount pose and the matched pairs
    (:meth:`open` reads them)."""

    path: Path
    left_topic: str
    right_topic: str
    calib: StereoCalibration
    rows: list[tuple[int, int | None]]  # every left stamp [ns] and its right one (or None)
    unmatched_left: int
    unmatched_right: int
    slop_ns: int
    period_ns: int
    mount_source: str  # how T_robot_cam was found

    @classmethod
    def open(
        cls,
        path: str | Path,
        params: BagParams | None = None,
        calib: StereoCalibration | None = None,
    ) -> StereoBag:
        """Read the stamps, the calibration (``calib``, else the bag's camera_info) and the
        mount pose of ``path`` (``.bag``, ``.mcap`` or a ROS 2 bag folder)."""
        path = Path(path)
        params = params or BagParams()
        left_topic, right_topic, slop = params.left_topic, params.right_topic, params.slop
        rectified = {"auto": None, "raw": False, "rectified": True}[params.images]
        with _open_reader(path) as reader:
            images = {c.topic: c.msgtype for c in reader.connections if c.msgtype in IMAGE_TYPES}
            lt, rt = _pair_topics(images, left_topic, right_topic, path)
            stamps: dict[str, list[int]] = {lt: [], rt: []}
            frame_ids: dict[str, str] = {}
            conns = [c for c in reader.connections if c.topic in (lt, rt)]
            for conn, _, raw in reader.messages(connections=conns):
                msg = _deserialize(reader, raw, conn, path)
                stamps[conn.topic].append(_stamp_ns(msg))
                frame_ids.setdefault(conn.topic, _frame_id(msg))
            if not stamps[lt] or not stamps[rt]:
                empty = lt if not stamps[lt] else rt
                raise BagError(f"{path}: topic {empty}: no messages")
            rect = ("rect" in lt) if rectified is None else rectified
            if calib is None:
                calib = _bag_calibration(reader, path, lt, rt, rect)
            mount, source = _mount_pose(reader, path, frame_ids.get(lt, ""))
        if calib.T_robot_cam is None and mount is not None:
            calib = _with_mount(calib, mount)
        elif calib.T_robot_cam is not None:
            source = "the calibration file"
        left_sorted = sorted(set(stamps[lt]))
        period = int(np.median(np.diff(left_sorted))) if len(left_sorted) > 1 else 0
        slop_ns = round(slop * 1e9) if slop is not None else period // 2
        partner = {a: stamps[rt][b] for a, b in match_stamps(stamps[lt], stamps[rt], slop_ns)}
        order = sorted(range(len(stamps[lt])), key=lambda a: (stamps[lt][a], a))
        rows = [(stamps[lt][a], partner.get(a)) for a in order]
        return cls(
            path=path, left_topic=lt, right_topic=rt, calib=calib, rows=rows,
            unmatched_left=len(rows) - len(partner),
            unmatched_right=len(stamps[rt]) - len(partner),
            slop_ns=slop_ns, period_ns=period, mount_source=source,
        )  # fmt: skip

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """The matched (left, right) stamps [ns]."""
        return [(lst, rst) for lst, rst in self.rows if rst is not None]

    def frames(self) -> Iterator[tuple[int, int | None, object, object]]:
        """(left stamp, right stamp [ns] or None, left, right) for every left image, in stamp
        order: the decoded images of a matched pair, else (or where decoding failed) a
        BagError in place of ``left`` and None for ``right``."""
        want_l: dict[int, int] = {}
        want_r: dict[int, int] = {}
        for k, (lst, rst) in enumerate(self.rows):
            if rst is not None:
                want_l[lst], want_r[rst] = k, k
        pending: dict[int, dict[str, object]] = {}
        nxt = 0

        def ready() -> Iterator[tuple[int, int | None, object, object]]:
            nonlocal nxt
            while nxt < len(self.rows):
                lst, rst = self.rows[nxt]
                if rst is None:
                    yield lst, None, BagError(f"no right image within the slop of {lst} ns"), None
                elif nxt in pending and len(pending[nxt]) == 2:
                    got = pending.pop(nxt)
                    yield lst, rst, got["left"], got["right"]
                else:
                    return
                nxt += 1

        topics = (self.left_topic, self.right_topic)
        with _open_reader(self.path) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            yield from ready()
            for conn, _, raw in reader.messages(connections=conns):
                msg = _deserialize(reader, raw, conn, self.path)
                stamp = _stamp_ns(msg)
                side = "left" if conn.topic == self.left_topic else "right"
                k = (want_l if side == "left" else want_r).get(stamp)
                if k is None or side in pending.get(k, {}) or k < nxt:
                    continue
                try:
                    item: object = decode_image(msg, conn.msgtype)
                except BagError as exc:
                    item = BagError(f"{conn.topic} at {stamp} ns: {exc}")
                pending.setdefault(k, {})[side] = item
                yield from ready()
        for k in range(nxt, len(self.rows)):  # rows the second pass could not complete
            lst, rst = self.rows[k]
            yield lst, rst, BagError(f"pair at {lst} ns: a message is missing"), None

    def describe(self) -> str:
        period = f"{self.period_ns / 1e6:.1f} ms" if self.period_ns else "-"
        return (
            f"{self.path}: {self.left_topic} + {self.right_topic}, {len(self.pairs)} pairs "
            f"(unmatched: {self.unmatched_left} left, {self.unmatched_right} right; slop "
            f"{self.slop_ns / 1e6:.3g} ms, frame period {period}); mount pose from "
            f"{self.mount_source}"
        )


def _open_reader(path: Path):
    # rosbags is slow to import (~0.15 s): only when a bag is read
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        return _Opened(reader, path)
    except Exception as exc:  # rosbags raises several types for unreadable files
        raise BagError(f"{path}: not a readable bag ({' '.join(str(exc).split())})") from None


class _Opened:
    """AnyReader as a context manager whose open errors are BagErrors."""

    def __init__(self, reader, path: Path) -> None:
        self.reader, self.path = reader, path

    def __enter__(self):
        try:
            self.reader.open()
        except Exception as exc:
            raise BagError(
                f"{self.path}: not a readable bag ({' '.join(str(exc).split())})"
            ) from None
        return self.reader

    def __exit__(self, *exc) -> None:
        self.reader.close()


def _deserialize(reader, raw: bytes, conn, path: Path):
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as exc:
        raise BagError(f"{path}: topic {conn.topic}: cannot deserialize a {conn.msgtype} "
                       f"({' '.join(str(exc).split())})") from None  # fmt: skip


def _first(reader, path: Path, topic: str, msgtype: str):
    conns = [c for c in reader.connections if c.topic == topic and c.msgtype == msgtype]
    if not conns:  # (an empty filter reads every message)
        return None
    for conn, _, raw in reader.messages(connections=conns):
        return _deserialize(reader, raw, conn, path)
    return None


def _bag_calibration(reader, path: Path, lt: str, rt: str, rectified: bool) -> StereoCalibration:
    infos = []
    for topic in (lt, rt):
        info_topic = _info_topic(topic)
        msg = _first(reader, path, info_topic, INFO_TYPE)
        if msg is None:
            raise BagError(
                f"{path}: no {INFO_TYPE.replace('/msg/', '/')} on {info_topic} beside {topic}; "
                "pass --calib"
            )
        infos.append((info_topic, _info_fields(msg)))
    (l_topic, left), (r_topic, right) = infos
    try:
        calib = StereoCalibration.from_camera_info(
            left, right, (f"{path}: {l_topic}", f"{path}: {r_topic}")
        )
        if rectified:  # the images are the rectified ones: keep only P1, P2
            P1, P2 = calib.P1, calib.P2
            B = float(np.linalg.solve(P1[:, :3], P1[:, 3])[0]
                      - np.linalg.solve(P2[:, :3], P2[:, 3])[0])  # fmt: skip
            calib = StereoCalibration(
                M1=P1[:, :3], D1=np.zeros(5), M2=P2[:, :3], D2=np.zeros(5), R=np.eye(3),
                T=np.array([-B, 0.0, 0.0]), image_size=calib.image_size, R1=np.eye(3),
                R2=np.eye(3), P1=P1, P2=P2, Q=calib.Q,
            )  # fmt: skip
    except CalibrationError as exc:
        raise BagError(str(exc)) from None
    return calib


def _mount_pose(reader, path: Path, camera_frame: str) -> tuple[np.ndarray | None, str]:
    """``T_robot_cam`` from the bag's static transforms, and where it came from."""
    if not camera_frame:
        return None, "nowhere (the images have no frame_id): camera at the robot's origin"
    edges: dict[tuple[str, str], np.ndarray] = {}
    for topic, limit in (("/tf_static", None), ("/tf", _TF_SCAN_MESSAGES)):
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype == TF_TYPE]
        if not conns:  # (an empty filter reads every message)
            continue
        for n, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            if limit is not None and n >= limit:
                break
            msg = _deserialize(reader, raw, conn, path)
            for tf in msg.transforms:
                T = np.eye(4)
                T[:3, :3] = _quat_matrix(tf.transform.rotation)
                tr = tf.transform.translation
                T[:3, 3] = [float(tr.x), float(tr.y), float(tr.z)]
                edges.setdefault((_frame_id(tf), str(tf.child_frame_id).lstrip("/")), T)
    for robot in ROBOT_FRAMES:
        T = _chain(edges, robot, camera_frame)
        if T is not None:
            return T, f"/tf ({robot} → {camera_frame})"
    return None, f"nowhere (no transform to {camera_frame}): camera at the robot's origin"


def _with_mount(calib: StereoCalibration, T: np.ndarray) -> StereoCalibration:
    try:
        return replace(calib, T_robot_cam=T)
    except CalibrationError:  # a transform that is not rigid: ignore it
        return calib


# --------------------------------------------------------------------- processing
BAG_COLUMNS = ("stamp_ns", "right_stamp_ns")
"""Extra estimates.csv columns of a bag: the pair's header stamps [ns] (right empty when the
left image has no partner); ``t`` is the left stamp in seconds (exact decimal)."""


def process_bag(
    bag: StereoBag,
    cfg: PipelineConfig,
    out_csv: Path,
    *,
    strict: bool = False,
    progress: Callable[[Iterator], Iterator] | None = None,
    people: PeoplePipelineParams | None = None,
) -> dict[str, int]:
    """Estimate the target (with ``people``: the person followed among everyone) in every
    matched pair of ``bag``; one row per pair (the module
    doc; columns as :func:`~stereotrack.perception.dataset.process_frames` plus
    :data:`BAG_COLUMNS`): every left image is a row, one without a right partner within the
    slop a bad row (valid 0, as a dataset frame without its right image). Counts as
    ``process_frames`` plus ``unmatched`` (left and right images without a partner)."""
    if cfg.detector == "oracle":
        raise BagError(f"{bag.path}: detector 'oracle' needs ground-truth masks; a bag has none")
    frames = bag.frames()
    first = next(frames, None)
    if first is not None and not isinstance(first[2], Exception):
        img = first[2]
        check_image_size(bag.calib, (img.shape[1], img.shape[0]), f"{bag.path}: {bag.left_topic}")

    def stream():
        if first is not None:
            yield first
        yield from frames

    items = stream() if progress is None else progress(stream())

    def jobs() -> Iterator[FrameJob]:
        for k, (lst, rst, left, right) in enumerate(items):
            yield FrameJob(
                frame=k,
                t=f"{lst // 1_000_000_000}.{lst % 1_000_000_000:09d}",
                load=lambda left=left, right=right: _loaded(bag, left, right),
                extra=(str(lst), "" if rst is None else str(rst)),
            )

    counts = process_frames(
        jobs(), bag.calib, cfg, out_csv, has_gt=False, extra_columns=BAG_COLUMNS, strict=strict,
        people=people,
    )  # fmt: skip
    counts["unmatched"] = bag.unmatched_left + bag.unmatched_right
    return counts


def _loaded(bag: StereoBag, left, right) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(left, Exception):
        raise left
    if isinstance(right, Exception):
        raise right
    if left.shape[:2] != right.shape[:2]:
        raise DatasetError(
            f"size mismatch (left {left.shape[1]}x{left.shape[0]}; right "
            f"{right.shape[1]}x{right.shape[0]})"
        )
    w, h = bag.calib.image_size
    if (left.shape[1], left.shape[0]) != (w, h):
        raise DatasetError(
            f"image size {left.shape[1]}x{left.shape[0]} contradicts the calibration's {w}x{h}"
        )
    return to_rgb8(left, right)
