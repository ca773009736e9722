"""``video.mp4``: H.264 (yuv420p, ``+faststart``; plays in a browser) through the ffmpeg binary
that the ``imageio-ffmpeg`` wheel ships, with the left camera and the tracker overlay, the
right camera and the disparity side by side (:func:`panels`)."""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import imageio_ffmpeg
import numpy as np

__all__ = ["VideoWriter", "panels"]

# One encoder thread: x264's output then depends on nothing but the frames (same run, same
# bytes); these frames are small enough that one thread keeps up.
_OUTPUT_PARAMS = ["-threads", "1", "-movflags", "+faststart"]


def panels(*images: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 RGB images side by side (shorter ones padded black at the bottom)."""
    h = max(img.shape[0] for img in images)
    parts = []
    for img in images:
        img = np.asarray(img, dtype=np.uint8)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        if img.shape[0] < h:
            img = np.pad(img, ((0, h - img.shape[0]), (0, 0), (0, 0)))
        parts.append(img)
    return np.ascontiguousarray(np.hstack(parts))


class VideoWriter:
    """An H.264 video from RGB frames of one size.

    Args:
        path: output file (``.mp4``).
        fps: frames per second [1/s].
        size: (width, height) [px] of every frame; odd sizes are padded by one black row or
            column (yuv420p needs even sizes).
        quality: imageio-ffmpeg's 0–10 quality scale.

    Raises OSError if the ffmpeg process cannot be started or the file cannot be written.
    """

    def __init__(
        self, path: str | os.PathLike, fps: float, size: tuple[int, int], quality: float = 7
    ) -> None:
        self.path = Path(path)
        self.size = (int(size[0]), int(size[1]))
        if not (fps > 0 and self.size[0] > 0 and self.size[1] > 0):
            raise ValueError("video fps and size must be positive")
        if not self.path.parent.is_dir():
            raise OSError(f"{self.path}: cannot open for writing (no such folder)")
        w, h = self.size
        self._even = (w + w % 2, h + h % 2)
        self._gen = imageio_ffmpeg.write_frames(
            str(self.path), self._even, fps=float(fps), codec="libx264",
            pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=quality, macro_block_size=1,
            ffmpeg_log_level="error", output_params=_OUTPUT_PARAMS,
        )  # fmt: skip
        try:
            self._gen.send(None)
        except (OSError, RuntimeError) as exc:
            raise OSError(f"{self.path}: cannot start ffmpeg ({exc})") from None
        self.frames = 0
        self._closed = False

    def write(self, rgb: np.ndarray) -> None:
        """Append one H×W×3 uint8 RGB frame of the writer's size."""
        img = np.asarray(rgb)
        w, h = self.size
        if img.dtype != np.uint8 or img.shape != (h, w, 3):
            raise ValueError(
                f"{self.path.name}: expected a {h}×{w}×3 uint8 RGB frame, "
                f"got {img.dtype} {img.shape}"
            )
        ew, eh = self._even
        if (ew, eh) != (w, h):
            img = np.pad(img, ((0, eh - h), (0, ew - w), (0, 0)))
        try:
            self._gen.send(np.ascontiguousarray(img).tobytes())
        except (OSError, RuntimeError, StopIteration) as exc:
            raise OSError(f"{self.path}: ffmpeg stopped ({exc})") from None
        self.frames += 1

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if not self._closed:
            self._closed = True
            self._gen.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
