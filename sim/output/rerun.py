"""A run as a Rerun recording (``--rerun FILE.rrd``; the optional extra
``pip install 'stereotrack[rerun]'``): the same content as the MCAP file
(:mod:`.mcap`), in Rerun's terms.

Entities (world frame z up, on the ``sim_time`` timeline [s]):

- ``world/robot`` — the base_link pose (Transform3D, every control step); under it
  ``world/robot/left_camera`` and ``right_camera`` (their mounts, Pinhole intrinsics, the PNG
  images) and ``world/robot/left_camera/depth`` (Z = f·B/d from the disparity [m]).
- ``world/people/truth`` and ``world/people/estimates`` — the true people and perception's
  (Points3D with labels; the estimates put into the world through the robot's pose).
- ``plots/…`` — time series: distance and bearing errors, speeds and commands.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from stereotrack.sim.output.mcap import RunRecord, _disparity, _png_bytes

__all__ = ["export_rerun"]


def _rerun():
    try:
        import rerun as rr  # the optional extra [rerun]
    except ImportError:
        raise ValueError(
            "--rerun needs the optional rerun-sdk: pip install 'stereotrack[rerun]'"
        ) from None
    return rr


def export_rerun(
    run_dir: str | os.PathLike,
    out: str | os.PathLike,
    frames_dir: str | os.PathLike | None = None,
) -> None:
    """Write a run folder (:class:`~.mcap.RunRecord`) as a Rerun ``.rrd`` file."""
    rr = _rerun()
    rec = RunRecord.read(run_dir, frames_dir)
    stream = rr.RecordingStream("stereotrack", recording_id=str(Path(run_dir).resolve()))
    stream.save(str(out))
    c = rec.columns
    T_left, T_right = rec.mounts()
    stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name, T in (("left_camera", T_left), ("right_camera", T_right)):
        stream.log(
            f"world/robot/{name}",
            rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]),
            static=True,
        )
        if rec.calib is not None:
            M = rec.calib.M1 if name == "left_camera" else rec.calib.M2
            stream.log(
                f"world/robot/{name}",
                rr.Pinhole(
                    image_from_camera=M,
                    resolution=list(rec.calib.image_size),
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
                static=True,
            )
    frame_at = dict(zip(rec.perception_rows.tolist(), [f for f, _ in rec.frames], strict=False))
    perception = set(rec.perception_rows.tolist())
    fB = rec.calib.focal_px * rec.calib.baseline if rec.calib is not None else None
    for k in range(len(c["t"])):
        t = float(c["t"][k])
        stream.set_time("sim_time", duration=t)
        th = float(c["robot_theta"][k])
        stream.log(
            "world/robot",
            rr.Transform3D(
                translation=[c["robot_x"][k], c["robot_y"][k], rec.wheel_radius],
                rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=th),
            ),
        )
        for name in ("v", "omega", "v_ref", "omega_ref", "e_d_true", "e_phi_true"):
            if name in c and math.isfinite(c[name][k]):
                stream.log(f"plots/{name}", rr.Scalars(float(c[name][k])))
        if k not in perception:
            continue
        people = rec.people(k)
        stream.log(
            "world/people/truth",
            rr.Points3D(
                [[p.x, p.y, 0.0] for p in people],
                labels=[p.id for p in people],
                colors=[[60, 200, 60]],
                radii=0.15,
            ),
        )
        ct, st = math.cos(th), math.sin(th)
        rx, ry = float(c["robot_x"][k]), float(c["robot_y"][k])
        tracks = [tr for tr in rec.tracks(k) if math.isfinite(tr.x) and math.isfinite(tr.y)]
        stream.log(
            "world/people/estimates",
            rr.Points3D(
                [[rx + ct * tr.x - st * tr.y, ry + st * tr.x + ct * tr.y, 0.0] for tr in tracks],
                labels=[tr.id for tr in tracks],
                colors=[[230, 80, 30]],
                radii=0.12,
            ),
        )
        for name in ("est_x", "est_y", "true_x", "true_y"):
            if name in c and math.isfinite(c[name][k]):
                stream.log(f"plots/{name}", rr.Scalars(float(c[name][k])))
        frame = frame_at.get(k)
        if frame is None or rec.frames_dir is None:
            continue
        png = f"{frame:06d}.png"
        for side in ("left", "right"):
            data = _png_bytes(rec.frames_dir / side / png)
            if data is not None:
                stream.log(
                    f"world/robot/{side}_camera/image",
                    rr.EncodedImage(contents=data, media_type="image/png"),
                )
        dpath = rec.frames_dir / "disparity" / png
        if fB is not None and dpath.is_file():
            d = _disparity(dpath)
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(d > 0, fB / d, 0.0).astype(np.float32)  # 0 = no depth in Rerun
            stream.log("world/robot/left_camera/depth", rr.DepthImage(z, meter=1.0))
    stream.flush()
    stream.disconnect()
