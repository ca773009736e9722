"""Disparity files: Middlebury PFM, .npy and colour PNG; atomic writes."""

from __future__ import annotations

import os
import struct

import cv2
import numpy as np
import pytest

from stereotrack.perception import dispio
from stereotrack.perception.dispio import colorize_disparity, read_pfm, write_disparity
from stereotrack.sim.output import frames


def _disparity(h=7, w=11, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = (rng.random((h, w)) * 64).astype(np.float32)
    d[0, 0] = d[3, 5] = d[h - 1, w - 1] = np.nan
    return d


def test_colorize_disparity_is_shared_with_sim_frames():
    assert frames.colorize_disparity is colorize_disparity
    assert "colorize_disparity" in frames.__all__


def test_pfm_row_order_against_a_hand_written_file(tmp_path):
    # Image rows top to bottom: [4, 5, inf], [1, 2, 3]; PFM stores the bottom row first.
    raw = b"Pf\n3 2\n-1.0\n" + struct.pack("<6f", 1, 2, 3, 4, 5, np.inf)
    (tmp_path / "hand.pfm").write_bytes(raw)
    d = read_pfm(tmp_path / "hand.pfm")
    assert d.dtype == np.float32 and d.shape == (2, 3)
    assert np.array_equal(d, [[4, 5, np.nan], [1, 2, 3]], equal_nan=True)
    kept = read_pfm(tmp_path / "hand.pfm", inf_to_nan=False)
    assert kept[0, 2] == np.inf
    # ... and we write exactly that file back
    write_disparity(tmp_path / "ours.pfm", d)
    assert (tmp_path / "ours.pfm").read_bytes() == raw
    # big-endian (positive scale), any scale magnitude, other header whitespace
    big = b"Pf 3 2 1\n" + struct.pack(">6f", 1, 2, 3, 4, 5, np.inf)
    (tmp_path / "big.pfm").write_bytes(big)
    assert np.array_equal(read_pfm(tmp_path / "big.pfm"), d, equal_nan=True)


def test_pfm_colour_file(tmp_path):
    raw = b"PF\n1 2\n-1\n" + struct.pack("<6f", 1, 2, 3, 4, 5, 6)
    (tmp_path / "c.pfm").write_bytes(raw)
    assert np.array_equal(read_pfm(tmp_path / "c.pfm"), [[[4, 5, 6]], [[1, 2, 3]]])


def test_pfm_round_trip_exact(tmp_path):
    d = _disparity()
    d[2, 2] = np.inf  # also invalid
    d[4, 1] = -3.25  # negative values are data
    path = tmp_path / "d.pfm"
    write_disparity(path, d)
    back = read_pfm(path)
    want = d.copy()
    want[2, 2] = np.nan
    assert back.dtype == np.float32 and np.array_equal(back, want, equal_nan=True)
    raw = path.read_bytes()
    assert raw.startswith(b"Pf\n11 7\n-1.0\n")
    stored = np.frombuffer(raw[len(b"Pf\n11 7\n-1.0\n") :], "<f4").reshape(7, 11)
    assert np.isinf(stored[0, -1]) and np.isinf(stored[-1, 0])  # NaN -> +inf, bottom row first
    assert np.array_equal(stored[::-1][1], d[1])


@pytest.mark.parametrize(
    ("blob", "what"),
    [
        (b"", "empty"),
        (b"P6\n3 2\n255\n" + bytes(18), "not a PFM"),
        (b"Pf\n3 2\n-1.0\n" + bytes(20), "needs 24 bytes"),
        (b"Pf\n3 2\n-1.0\n" + bytes(28), "needs 24 bytes"),
        (b"Pf\n3 2\n0\n" + bytes(24), "scale"),
        (b"Pf\n3 2\nabc\n" + bytes(24), "scale"),
        (b"Pf\n0 2\n-1\n", "positive"),
    ],
)
def test_bad_pfm(tmp_path, blob, what):
    path = tmp_path / "bad.pfm"
    path.write_bytes(blob)
    with pytest.raises(ValueError, match=what) as info:
        read_pfm(path)
    assert str(info.value).startswith(f"{path}: ")


def test_npy_round_trip(tmp_path):
    d = _disparity()
    d[1, 1] = np.inf
    write_disparity(tmp_path / "d.npy", d.astype(np.float64))
    raw = np.load(tmp_path / "d.npy")
    assert raw.dtype == np.float32 and raw.shape == d.shape
    assert np.isposinf(raw[~np.isfinite(d)]).all()  # one invalid marker: +inf, as in .pfm
    back = dispio.read_disparity(tmp_path / "d.npy")
    want = d.copy()
    want[1, 1] = np.nan
    assert np.array_equal(back, want, equal_nan=True)


def test_png_is_kitti_16_bit(tmp_path):
    d = _disparity()
    d[6, 0] = 0.0  # <= 0 is invalid
    d[5, 0] = 300.0  # beyond the format's 255.996 px: invalid, not clipped
    d[4, 0] = 1e-4  # a tiny valid disparity stays valid (1/256 px)
    write_disparity(tmp_path / "d.png", d)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == (7, 11)
    invalid = ~np.isfinite(d) | (d <= 0) | (d > 255.996)
    assert (raw[invalid] == 0).all() and (raw[~invalid] > 0).all()
    ok = ~invalid
    assert np.array_equal(raw[ok], np.clip(np.rint(d[ok] * 256), 1, None).astype(np.uint16))
    back = dispio.read_disparity(tmp_path / "d.png")
    assert np.isnan(back[invalid]).all()
    ok[4, 0] = False  # (stored as 1/256 px)
    assert np.abs(back[ok] - d[ok]).max() <= 0.5 / 256 + 1e-6  # KITTI's quantisation


def test_preview_has_a_colour_bar(tmp_path):
    d = np.tile(np.linspace(1, 40, 64, dtype=np.float32), (48, 1))
    d[:5, :5] = np.nan
    dispio.write_preview(tmp_path / "p.png", d, max_disparity=64.0)
    img = cv2.imread(str(tmp_path / "p.png"))[:, :, ::-1]
    assert img.shape[0] == 48 and img.shape[1] > 64
    assert np.array_equal(img[:, :64], colorize_disparity(d, 64.0))
    column = img[:, 64 + 6]  # through the colour bar
    rows = np.flatnonzero((column != 255).any(axis=1))
    n = len(rows)
    assert n >= 20 and np.array_equal(rows, np.arange(rows[0], rows[0] + n))
    ramp = np.linspace(64.0, 64.0 / n, n)[:, None]  # top = max_disparity, down to ~0
    assert np.array_equal(column[rows], colorize_disparity(ramp, 64.0)[:, 0])


def test_written_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        for name in ("d.pfm", "d.npy", "d.png"):
            write_disparity(tmp_path / name, _disparity())
            assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name
        os.umask(0o077)
        write_disparity(tmp_path / "private.pfm", _disparity())
        assert (tmp_path / "private.pfm").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


def test_unsupported_suffix_and_bad_input(tmp_path):
    for name in ("d.tiff", "d"):
        with pytest.raises(ValueError) as info:
            write_disparity(tmp_path / name, np.zeros((2, 2)))
        msg = str(info.value)
        assert ("'.tiff'" in msg or "(none)" in msg) and ".pfm, .npy, .png" in msg, msg
    write_disparity(tmp_path / "UPPER.PFM", np.ones((2, 2)))  # suffix case does not matter
    assert read_pfm(tmp_path / "UPPER.PFM").shape == (2, 2)
    for bad in (np.zeros(4), np.zeros((2, 2, 2)), np.zeros((0, 3)), [["a", "b"]]):
        with pytest.raises(ValueError, match=r"d\.npy: disparity"):
            write_disparity(tmp_path / "d.npy", bad)
    assert sorted(os.listdir(tmp_path)) == ["UPPER.PFM"]


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    path = tmp_path / "d.pfm"
    write_disparity(path, np.ones((3, 4)))
    before = path.read_bytes()

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(dispio.os, "fsync", broken_fsync)
    for target in (path, tmp_path / "new.npy"):
        with pytest.raises(OSError, match="No space"):
            write_disparity(target, _disparity())
    assert path.read_bytes() == before  # the old file is untouched
    assert sorted(os.listdir(tmp_path)) == ["d.pfm"]  # no new file, no temp files left
