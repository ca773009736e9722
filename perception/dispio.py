"""Disparity maps on disk: Middlebury PFM, NumPy ``.npy`` and colour-mapped PNG.

In memory a disparity map is an H×W float32 array in **pixels** (left image, ``x_right =
x_left - d``), with NaN marking invalid pixels. On disk:

- ``.pfm`` — Middlebury's PFM: ``Pf`` (one channel), little-endian (scale ``-1.0``), rows stored
  from the BOTTOM image row to the top one; invalid pixels are ``+inf`` (Middlebury's convention).
- ``.npy`` — float32, invalid = NaN, rows top to bottom.
- ``.png`` — an 8-bit RGB colour map for humans (:func:`colorize_disparity`), invalid = black.
  Not a measurement: it cannot be read back as disparities.
"""

from __future__ import annotations

import io
import os
import re
import tempfile
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["SUPPORTED_SUFFIXES", "colorize_disparity", "read_pfm", "write_disparity"]

SUPPORTED_SUFFIXES = (".pfm", ".npy", ".png")

# "Pf"/"PF", width, height, scale, then exactly one whitespace byte before the raster.
_PFM_HEADER = re.compile(rb"(P[Ff])\s+(\d+)\s+(\d+)\s+(\S+)\s")
_PFM_HEADER_MAX = 256  # bytes: a longer header is not a PFM file


def colorize_disparity(disparity: np.ndarray, max_disparity: float | None = None) -> np.ndarray:
    """H×W×3 uint8 RGB colour map (turbo) of a disparity map [px]; invalid pixels are black.

    Invalid = nan, inf or <= 0. Disparities are scaled linearly from 0 to ``max_disparity``
    [px] (default: the largest valid value of this map) onto 0..255.
    """
    d = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    top = max_disparity
    if top is None:
        top = float(d[valid].max()) if valid.any() else 1.0
    if not top > 0:
        raise ValueError("max_disparity must be positive")
    scaled = np.zeros(d.shape, dtype=np.uint8)
    scaled[valid] = np.clip(np.rint(d[valid] * (255.0 / top)), 0, 255).astype(np.uint8)
    bgr = cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO)
    bgr[~valid] = 0
    return np.ascontiguousarray(bgr[:, :, ::-1])


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A failure at any point leaves ``path`` as it was (absent or its previous content).
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _pfm_bytes(d: np.ndarray) -> bytes:
    h, w = d.shape
    raster = np.where(np.isnan(d), np.float32(np.inf), d)
    header = f"Pf\n{w} {h}\n-1.0\n".encode("ascii")
    return header + np.ascontiguousarray(raster[::-1], dtype="<f4").tobytes()


def _npy_bytes(d: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.where(np.isinf(d), np.float32(np.nan), d), allow_pickle=False)
    return buf.getvalue()


def _png_bytes(d: np.ndarray, max_disparity: float | None, path: Path) -> bytes:
    rgb = colorize_disparity(d, max_disparity)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the PNG")
    return buf.tobytes()


def write_disparity(
    path: str | os.PathLike,
    disparity: ArrayLike,
    *,
    max_disparity: float | None = None,
) -> None:
    """Write an H×W disparity map [px] (NaN or ±inf = invalid) in the format of ``path``'s suffix.

    ``.pfm``: Middlebury PFM (float32, bottom row first, invalid = +inf); ``.npy``: float32,
    invalid = NaN; ``.png``: RGB colour map (:func:`colorize_disparity`, scaled 0..
    ``max_disparity`` [px], default the map's maximum), invalid (also <= 0) black.
    The write is atomic (temporary file + rename): it never leaves a partial file.

    Raises ValueError for an unsupported suffix or a map that is not 2-D; OSError from the disk.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise ValueError(
            f"{path}: unsupported disparity file suffix {path.suffix or '(none)'!r}; "
            f"supported: {', '.join(SUPPORTED_SUFFIXES)}"
        )
    try:
        d = np.asarray(disparity, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: disparity is not a numeric array ({exc})") from None
    if d.ndim != 2 or d.size == 0:
        raise ValueError(f"{path}: disparity must be a non-empty H×W array, got shape {d.shape}")
    if suffix == ".pfm":
        data = _pfm_bytes(d)
    elif suffix == ".npy":
        data = _npy_bytes(d)
    else:
        data = _png_bytes(d, max_disparity, path)
    _atomic_write(path, data)


def read_pfm(path: str | os.PathLike, *, inf_to_nan: bool = True) -> np.ndarray:
    """Read a PFM file into a float32 array with the top image row first.

    ``Pf`` gives H×W, ``PF`` H×W×3. The header's scale gives the byte order (negative = little
    endian); its magnitude is ignored (Middlebury writes 1). Values are returned as stored —
    pixels for a disparity map — except that with ``inf_to_nan`` (default) infinite values
    (Middlebury's invalid disparities) become NaN, this package's invalid marker.

    Raises ValueError naming the file for a malformed header or a raster of the wrong length;
    OSError when the file cannot be read.
    """
    path = Path(path)
    blob = path.read_bytes()
    m = _PFM_HEADER.match(blob[:_PFM_HEADER_MAX])
    if m is None:
        what = "empty file" if not blob else "expected 'Pf' or 'PF', width, height and scale"
        raise ValueError(f"{path}: not a PFM file ({what})")
    kind, w, h = m.group(1), int(m.group(2)), int(m.group(3))
    try:
        scale = float(m.group(4))
    except ValueError:
        scale = float("nan")
    if not (np.isfinite(scale) and scale != 0):
        raise ValueError(f"{path}: PFM scale must be a non-zero number, got {m.group(4)!r}")
    if w <= 0 or h <= 0:
        raise ValueError(f"{path}: PFM size must be positive, got {w}x{h}")
    channels = 3 if kind == b"PF" else 1
    want = w * h * channels * 4
    got = len(blob) - m.end()
    if got != want:
        raise ValueError(
            f"{path}: PFM raster of {w}x{h}x{channels} float32 needs {want} bytes, "
            f"file has {got} after the header"
        )
    dtype = "<f4" if scale < 0 else ">f4"
    a = np.frombuffer(blob, dtype=dtype, offset=m.end()).astype(np.float32)
    a = a.reshape((h, w, 3) if channels == 3 else (h, w))[::-1].copy()
    if inf_to_nan:
        a[np.isinf(a)] = np.nan
    return a
