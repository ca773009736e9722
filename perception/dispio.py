"""Disparity maps on disk: Middlebury PFM, NumPy ``.npy``, KITTI 16-bit PNG, colour previews.

In memory a disparity map is an H×W float32 array in **pixels** (left image, ``x_right =
x_left - d``), with NaN marking invalid pixels. On disk:

- ``.pfm`` — Middlebury's PFM: ``Pf`` (one channel), little-endian (scale ``-1.0``), rows stored
  from the BOTTOM image row to the top one.
- ``.npy`` — float32, rows top to bottom.
- ``.png`` — KITTI's 16-bit convention: ``uint16 = round(d × 256)``, **0 = invalid** (so
  disparities are kept to 1/256 px, up to 255.996 px; a valid disparity under 1/512 px is
  stored as 1/256 px rather than becoming invalid). Measurable: :func:`read_disparity` reads
  it back.
- a **preview** (:func:`write_preview`): an 8-bit RGB colour map for humans with a colour bar
  (:func:`colorize_disparity`, invalid black). Not a measurement.

**One invalid marker in the float files**: ``+inf`` in both ``.pfm`` (Middlebury's convention)
and ``.npy``; :func:`read_disparity` and :func:`read_pfm` turn it back into NaN. Files are
written atomically with the user's usual permissions (``0666`` less the umask).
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

__all__ = [
    "KITTI_SCALE",
    "SUPPORTED_SUFFIXES",
    "colorize_disparity",
    "preview_image",
    "read_disparity",
    "read_pfm",
    "write_disparity",
    "write_preview",
]

SUPPORTED_SUFFIXES = (".pfm", ".npy", ".png")
KITTI_SCALE = 256.0  # KITTI 16-bit PNG: uint16 = disparity [px] × 256, 0 = invalid
_KITTI_MAX = 65535 / KITTI_SCALE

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


def _umask() -> int:
    """The process umask (read from /proc where it can be, else set and restored)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A failure at any point leaves ``path`` as it was (absent or its previous content). The
    file gets the mode a plain ``open`` would give it (``0666 & ~umask``), not the private
    ``0600`` of a temporary file.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and exc.filename is None:  # a full disk: name the file
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def _pfm_bytes(d: np.ndarray) -> bytes:
    h, w = d.shape
    raster = np.where(np.isnan(d), np.float32(np.inf), d)
    header = f"Pf\n{w} {h}\n-1.0\n".encode("ascii")
    return header + np.ascontiguousarray(raster[::-1], dtype="<f4").tobytes()


def _npy_bytes(d: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.where(np.isnan(d), np.float32(np.inf), d), allow_pickle=False)
    return buf.getvalue()


def kitti_uint16(disparity: ArrayLike) -> np.ndarray:
    """H×W uint16 in KITTI's convention (d × 256, 0 = invalid) of a disparity map [px];
    NaN, ±inf, d <= 0 and d > 255.996 px (beyond the format) are invalid."""
    d = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0) & (d <= _KITTI_MAX)
    out = np.zeros(d.shape, dtype=np.uint16)
    out[valid] = np.clip(np.rint(d[valid] * KITTI_SCALE), 1, 65535).astype(np.uint16)
    return out


def _encode_png(img: np.ndarray, path: Path) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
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
    invalid = +inf; ``.png``: KITTI 16-bit (d × 256, invalid = 0). ``max_disparity`` is
    accepted for callers of the former colour ``.png`` and ignored (see :func:`write_preview`).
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
        data = _encode_png(kitti_uint16(d), path)
    _atomic_write(path, data)


def read_disparity(path: str | os.PathLike) -> np.ndarray:
    """A disparity file written by :func:`write_disparity` (or Middlebury / KITTI) as H×W
    float32 [px] with NaN for invalid pixels: ``.pfm`` (+inf invalid), ``.npy`` (non-finite
    invalid), ``.png`` (KITTI 16-bit, 0 invalid). ValueError naming the file otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        d = read_pfm(path)
        if d.ndim != 2:
            raise ValueError(f"{path}: a 3-channel PFM is not a disparity map")
        return d
    if suffix == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a NumPy array file ({exc})") from None
        if d.ndim != 2 or d.dtype.kind != "f":
            raise ValueError(f"{path}: expected an H×W float array, got {d.dtype} {d.shape}")
        d = d.astype(np.float32)
        d[~np.isfinite(d)] = np.nan
        return d
    if suffix == ".png":
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.dtype != np.uint16 or img.ndim != 2:
            what = "unreadable" if img is None else f"{img.dtype} with shape {img.shape}"
            raise ValueError(f"{path}: not a KITTI 16-bit disparity PNG ({what})")
        d = img.astype(np.float32) / np.float32(KITTI_SCALE)
        d[img == 0] = np.nan
        return d
    raise ValueError(f"{path}: unsupported disparity file suffix {path.suffix or '(none)'!r}")


_BAR_WIDTH = 14  # [px] the colour bar's own width in a preview
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def preview_image(disparity: ArrayLike, max_disparity: float | None = None) -> np.ndarray:
    """The colour map of :func:`colorize_disparity` with a colour bar on its right: 0 at the
    bottom, ``max_disparity`` [px] (default: the map's maximum) at the top, both labelled in
    px. H×(W + bar)×3 uint8 RGB."""
    d = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    top = max_disparity if max_disparity is not None else (
        float(d[valid].max()) if valid.any() else 1.0)  # fmt: skip
    rgb = colorize_disparity(d, top)
    h = rgb.shape[0]
    scale = max(0.3, min(0.5, h / 480.0))
    label = f"{top:.0f}px"
    (tw, th), _ = cv2.getTextSize(label, _FONT, scale, 1)
    strip = np.full((h, _BAR_WIDTH + tw + 8, 3), 255, dtype=np.uint8)
    margin = th + 4 if h > 3 * (th + 4) else 0
    n = max(h - 2 * margin, 1)
    ramp = np.linspace(top, top / n, n)[:, None].repeat(_BAR_WIDTH, axis=1)  # all > 0
    bar = colorize_disparity(ramp, top)
    strip[margin : margin + n, 2 : 2 + _BAR_WIDTH] = bar
    if margin:
        bgr = np.ascontiguousarray(strip[:, :, ::-1])
        x = 4 + _BAR_WIDTH  # labels beside the bar, at its two ends
        cv2.putText(bgr, label, (x, margin + th), _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(bgr, "0", (x, margin + n - 1), _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
        strip = bgr[:, :, ::-1]
    return np.ascontiguousarray(np.hstack([rgb, strip]))


def write_preview(
    path: str | os.PathLike, disparity: ArrayLike, max_disparity: float | None = None
) -> None:
    """Write :func:`preview_image` as an 8-bit PNG (atomically, usual permissions)."""
    path = Path(path)
    img = preview_image(disparity, max_disparity)
    _atomic_write(path, _encode_png(np.ascontiguousarray(img[:, :, ::-1]), path))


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
