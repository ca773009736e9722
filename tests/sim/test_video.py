"""video.mp4: H.264 yuv420p (browser-playable) through imageio-ffmpeg's ffmpeg binary."""

from __future__ import annotations

import subprocess

import imageio_ffmpeg
import numpy as np
import pytest

from stereotrack.sim.cli import main
from stereotrack.sim.output.video import VideoWriter, panels


def ffprobe(path) -> str:
    """What ffmpeg (the binary imageio-ffmpeg ships; it has no ffprobe) says of the file."""
    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    return proc.stderr


def read_frames(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def test_writer_round_trip_and_codec(tmp_path):
    path = tmp_path / "v.mp4"
    with VideoWriter(path, 10.0, (65, 48)) as video:  # odd width: padded to even
        for k in range(7):
            img = np.zeros((48, 65, 3), np.uint8)
            img[:, : 8 * (k + 1)] = (200, 30, 30)
            video.write(img)
        with pytest.raises(ValueError, match="48×65×3"):
            video.write(np.zeros((10, 10, 3), np.uint8))
    info = ffprobe(path)
    assert "Video: h264" in info and "yuv420p" in info, info
    meta, frames = read_frames(path)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert len(frames) == 7 and meta["size"] == (66, 48)
    # lossy, but the content is there: the red band grows frame by frame
    for k, f in enumerate(frames):
        red = f[24, :65, 0] > 100
        assert abs(int(red.sum()) - 8 * (k + 1)) <= 2


def test_writer_reports_unopenable_path(tmp_path):
    with pytest.raises(OSError, match="cannot open"):
        VideoWriter(tmp_path / "missing-dir" / "v.mp4", 10.0, (64, 48))


def test_panels():
    a = np.full((4, 3, 3), 10, np.uint8)
    b = np.full((2, 2), 20, np.uint8)
    p = panels(a, b)
    assert p.shape == (4, 5, 3)
    assert (p[:2, 3:] == 20).all() and (p[2:, 3:] == 0).all() and (p[:, :3] == 10).all()


@pytest.mark.slow
def test_run_video_is_h264_with_three_panels(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "follow_circle", "--duration", "1", "--video", "--out", str(out),
                 "--no-plots"]) == 0  # fmt: skip
    assert "Video: h264" in ffprobe(out / "video.mp4")
    meta, frames = read_frames(out / "video.mp4")
    assert meta["codec"] == "h264" and len(frames) == 30
    w, h = meta["size"]
    assert h == 240 and w > 2 * 320  # left+overlay | right | disparity and its colour bar
