"""Recorded datasets (the layout ``process`` reads) and overlays, written live.

A :class:`FrameDumper` writes::

    frames_dir/
      calib.yaml                 OpenCV FileStorage, T in metres (written at once)
      left/NNNNNN.png            left images
      right/NNNNNN.png           right images, same names
      disparity/NNNNNN.png       disparity [px] as KITTI 16-bit PNG: d × 256, 0 = invalid
      disparity_preview/NNNNNN.png  the same as a colour map with a colour bar (for humans)
      overlay/NNNNNN.png         annotated left image (when given)
      mask/NNNNNN.png            the target's ground-truth mask (0/255), when rendered
      timestamps.csv             frame,t
      ground_truth.csv           frame,t,true_x,true_y (the target in the robot frame, metres)

Images are written before their CSV rows and every row is flushed, so a run interrupted at any
point leaves a dataset whose CSVs name only frames that exist. Images are RGB in memory and
converted to OpenCV's BGR order on disk.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import IO

import cv2
import numpy as np

from stereotrack.perception.calib import StereoCalibration
from stereotrack.perception.dispio import colorize_disparity, kitti_uint16, preview_image
from stereotrack.sim.worlds.camera import StereoFrame, StereoRig

__all__ = [
    "FrameDumper",
    "colorize_disparity",
    "draw_overlay",
    "mask_box",
    "true_disparity",
]

_FLOAT = "%.12g"


def _imwrite(path: Path, rgb: np.ndarray) -> None:
    img = np.asarray(rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(
            f"{path.name}: expected an H×W×3 uint8 RGB image, got {img.dtype} {img.shape}"
        )
    if not cv2.imwrite(str(path), np.ascontiguousarray(img[:, :, ::-1])):
        raise OSError(f"{path}: OpenCV could not write the image")


def true_disparity(frame: StereoFrame, rig: StereoRig) -> np.ndarray:
    """Ground-truth disparity δ = f·B/Z [px] of the left image (H×W float32, nan where Z = inf)."""
    z = np.asarray(frame.depth, dtype=np.float64)
    with np.errstate(divide="ignore"):
        d = rig.fx * rig.baseline / z
    d[~np.isfinite(z) | ~(z > 0)] = np.nan
    return d.astype(np.float32)


def mask_box(mask: np.ndarray | None) -> tuple[int, int, int, int] | None:
    """Bounding box ``(x0, y0, x1, y1)`` [px, inclusive column/row indices] of a bool mask.

    None when the mask is None or empty.
    """
    if mask is None:
        return None
    m = np.asarray(mask, dtype=bool)
    cols = np.flatnonzero(m.any(axis=0))
    if cols.size == 0:
        return None
    rows = np.flatnonzero(m.any(axis=1))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


def draw_overlay(
    frame: StereoFrame,
    rig: StereoRig,
    *,
    box: tuple[float, float, float, float] | None = None,
    estimate_px: tuple[float, float] | None = None,
    text: str = "",
) -> np.ndarray:
    """The left image annotated for humans (H×W×3 uint8 RGB, a copy).

    Args:
        frame: the stereo frame; its left image is drawn on.
        rig: the rig that rendered it (sizes the marks to the image).
        box: detection box ``(x0, y0, x1, y1)`` [px, inclusive], drawn in green.
        estimate_px: the estimate's image position ``(u, v)`` [px], drawn as a red cross.
        text: drawn top-left, one line per ``\\n``, white on a dark band.
    """
    img = np.ascontiguousarray(np.array(frame.left, dtype=np.uint8, copy=True))
    scale = max(rig.width, rig.height) / 640.0
    thick = max(1, round(2 * scale))
    if box is not None:
        x0, y0, x1, y1 = (round(float(c)) for c in box)
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 255, 0), thick)
    if estimate_px is not None:
        u, v = (float(c) for c in estimate_px)
        if np.isfinite(u) and np.isfinite(v):
            size = max(5, round(14 * scale))
            cv2.drawMarker(img, (round(u), round(v)), (255, 0, 0), cv2.MARKER_CROSS, size, thick)
    if text:
        font, fs = cv2.FONT_HERSHEY_SIMPLEX, 0.45 * max(scale, 0.6)
        y = 0
        for line in text.splitlines():
            (tw, th), base = cv2.getTextSize(line, font, fs, 1)
            cv2.rectangle(img, (0, y), (tw + 6, y + th + base + 4), (0, 0, 0), -1)
            cv2.putText(img, line, (3, y + th + 2), font, fs, (255, 255, 255), 1, cv2.LINE_AA)
            y += th + base + 4
    return img


class _Closing:
    """``with`` support for writers that have ``close()``."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class FrameDumper(_Closing):
    """Writes a run's frames as a dataset in ``frames_dir`` (layout in the module docstring).

    ``calib.yaml`` is written at construction; each :meth:`add` writes one frame's images and
    appends (and flushes) its CSV rows. Use as a context manager or call :meth:`close`.
    ``max_disparity`` [px] fixes the colour scale of the disparity previews (default: each
    map's own maximum).
    """

    def __init__(
        self,
        frames_dir: str | os.PathLike,
        calib: StereoCalibration,
        *,
        max_disparity: float | None = None,
    ) -> None:
        self.frames_dir = Path(frames_dir)
        self.max_disparity = max_disparity
        self.dirs = {
            n: self.frames_dir / n
            for n in ("left", "right", "disparity", "disparity_preview", "overlay", "mask")
        }
        for d in self.dirs.values():
            d.mkdir(parents=True, exist_ok=True)
        calib.write_opencv_yaml(self.frames_dir / "calib.yaml")
        self._timestamps = self._open_csv("timestamps.csv", "frame,t")
        self._truth = self._open_csv("ground_truth.csv", "frame,t,true_x,true_y")

    def _open_csv(self, name: str, header: str) -> IO[str]:
        f = open(self.frames_dir / name, "w", newline="", encoding="utf-8")
        f.write(header + "\n")
        f.flush()
        return f

    def add(
        self,
        frame: StereoFrame,
        index: int,
        target_robot_xy: tuple[float, float],
        overlay: np.ndarray | None = None,
        disparity: np.ndarray | None = None,
    ) -> None:
        """Write frame ``index`` (file name ``NNNNNN.png``).

        Args:
            frame: the stereo pair (RGB images) and its time ``t`` [s].
            index: frame number, >= 0.
            target_robot_xy: the target's true position in the robot frame (x forward, y left)
                [m], for ``ground_truth.csv``.
            overlay: H×W×3 uint8 RGB image for ``overlay/`` (e.g. :func:`draw_overlay`).
            disparity: H×W disparity [px] (NaN invalid) for ``disparity/`` (KITTI 16-bit) and
                ``disparity_preview/`` (colour map and bar, scaled to ``max_disparity``).

        The frame's ground-truth mask, when it has one, goes to ``mask/`` (0/255 PNG): it lets
        ``process --detector oracle`` measure pure stereo error offline.
        """
        if self._timestamps.closed:
            raise ValueError("FrameDumper is closed")
        index = int(index)
        if index < 0:
            raise ValueError(f"frame index must be >= 0, got {index}")
        name = f"{index:06d}.png"
        _imwrite(self.dirs["left"] / name, frame.left)
        _imwrite(self.dirs["right"] / name, frame.right)
        if disparity is not None:
            path = self.dirs["disparity"] / name
            if not cv2.imwrite(str(path), kitti_uint16(disparity)):
                raise OSError(f"{path}: OpenCV could not write the image")
            _imwrite(
                self.dirs["disparity_preview"] / name,
                preview_image(disparity, self.max_disparity),
            )
        if overlay is not None:
            _imwrite(self.dirs["overlay"] / name, overlay)
        if frame.mask is not None:  # the human's ground-truth mask, for the oracle detector
            cv2.imwrite(str(self.dirs["mask"] / name), frame.mask.astype(np.uint8) * 255)
        t = _FLOAT % float(frame.t)
        x, y = (_FLOAT % float(c) for c in target_robot_xy)
        self._timestamps.write(f"{index},{t}\n")
        self._timestamps.flush()
        self._truth.write(f"{index},{t},{x},{y}\n")
        self._truth.flush()

    def close(self) -> None:
        """Close the CSV files (idempotent)."""
        self._timestamps.close()
        self._truth.close()
