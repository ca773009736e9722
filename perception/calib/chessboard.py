"""Stereo calibration from chessboard pictures (``stereotrack calibrate``).

The recipe:

1. **Pairs**: left and right images matched by the number in their file names (``left07.png`` ↔
   ``right07.png``), or by sorted order when the names carry no numbers.
2. **Corners** in every image with both of OpenCV's detectors, ``findChessboardCornersSB``
   (the sector-based detector, ``CALIB_CB_ACCURACY``) and the classic
   ``findChessboardCorners``, each refined by ``cornerSubPix`` with a window scaled to the
   squares (a fixed 11 px half-window, the OpenCV sample's, reaches the next corner on small
   squares and biases every corner). Where both found the board, the one nearer a flat grid
   (homography residual) is kept. Corners are put in one canonical order (the square outside
   the first corner is the dark one), so a board seen rotated by 180° in one image cannot
   pair mismatched corners.
3. **Per camera**: ``calibrateCamera`` over every image showing the board (paired or not),
   for the initial intrinsics. ``k_coefficients`` radial terms are estimated (default 2, as
   ROS camera_calibration does: a free k3 on a narrow lens fits noise and blows up the
   image corners, which the rectification's crop then magnifies).
4. **Stereo**: ``stereoCalibrate`` over the pairs with the board in both images, intrinsics
   refined from the per-camera ones. A pair whose reprojection error is an outlier (above
   ``median + outlier_k·spread``, spread the MAD-based sigma but at least half the median,
   so that only a pair worse than 2.5 × the median can go) is dropped and the rest calibrated
   again, worst first, while more than ``min_pairs`` remain.
5. **Rectification**: ``stereoRectify`` (alpha 0, zero disparity at infinity), through
   :class:`~stereotrack.perception.calib.StereoCalibration`.

Object points are in metres (``square``), so T comes out in metres as the rest of the package
expects. Where it fails on real pictures: motion blur and rolling shutter (corners that move
between the two exposures: unsynchronised webcams), boards that are not flat, a square board
(``cols == rows``: its corner order is ambiguous by 90°), and boards whose two outer corners have
the same colour (cols + rows even; the 180° order then falls back on image position). Too few
tilted views leave the focal length and the principal point poorly determined however low the
RMS is.
"""

from __future__ import annotations

import glob
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.perception.calib import CalibrationError, StereoCalibration
from stereotrack.perception.params import PARAMS

__all__ = [
    "CalibrationResult",
    "ChessboardParams",
    "DetectorName",
    "DistortionModel",
    "ImagePair",
    "PairResult",
    "best_corners",
    "calibrate_stereo",
    "detect_corners",
    "pair_images",
    "parse_board",
    "write_calibration",
    "write_camera_info",
]

DetectorName = Literal["auto", "sb", "classic"]
DistortionModel = Literal["plumb_bob", "rational_polynomial"]
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 0.01)
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-7)
_MAD_TO_SIGMA = 1.4826
_MIN_VIEWS_PER_CAMERA = 3


@params_dataclass(frozen=True, config=PARAMS)
class ChessboardParams:
    """How ``stereotrack calibrate`` calibrates a stereo pair from chessboard pictures.

    The board is counted in **inner corners** (OpenCV's pattern size: a board of 10 × 7
    squares has 9 × 6 inner corners).
    """

    cols: StrictInt = Field(9, ge=2, description="[-] inner corners along a row of the board")
    rows: StrictInt = Field(6, ge=2, description="[-] inner corners along a column")
    square: StrictFloat = Field(0.025, gt=0, le=1.0, description="[m] side of one square")
    detector: DetectorName = Field(
        "auto", description="[-] corner detector: auto (both, the better per image), sb, classic"
    )
    distortion: DistortionModel = Field(
        "plumb_bob", description="[-] lens model: plumb_bob (k1 k2 p1 p2 k3) or rational (8)"
    )
    k_coefficients: StrictInt = Field(
        2,
        ge=0,
        le=6,
        description="[-] radial coefficients estimated (the rest fixed at 0): 2 (k1 k2, ROS "
        "camera_calibration's default) suits most lenses; more only for wide angles",
    )
    outlier_k: StrictFloat = Field(
        3.0, gt=0, description="[-] a pair above median + k·spread of the pair errors is dropped"
    )
    min_pairs: StrictInt = Field(5, ge=3, description="[-] fewer usable pairs is an error")

    @model_validator(mode="after")
    def _radial_terms(self) -> ChessboardParams:
        if self.distortion == "plumb_bob" and self.k_coefficients > 3:
            raise ValueError(
                "k_coefficients: plumb_bob has at most 3 radial terms; use rational_polynomial"
            )
        return self


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` → (9, 6): inner corners per row and per column; ValueError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", str(text))
    if m is None:
        raise ValueError(f"--board {text!r}: expected COLSxROWS inner corners, e.g. 9x6")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2:
        raise ValueError(f"--board {text!r}: a board needs at least 2x2 inner corners")
    return cols, rows


# --------------------------------------------------------------------- pairing files
@dataclass(frozen=True)
class ImagePair:
    """A left and a right image file that show the board at one pose."""

    name: str
    left: Path
    right: Path


def _list_images(spec: str | os.PathLike, side: str) -> list[Path]:
    path = Path(spec)
    if path.is_dir():
        files = [f for f in sorted(path.iterdir()) if f.suffix.lower() in IMAGE_SUFFIXES]
    else:
        files = [Path(f) for f in sorted(glob.glob(str(spec)))]
        files = [f for f in files if f.is_file()]
        if not files and path.is_file():
            files = [path]
    if not files:
        raise CalibrationError(f"{spec}: {side}: no images (a folder of images or a glob)")
    return files


_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def _number(path: Path) -> int | None:
    m = _NUMBER.search(path.stem)
    return None if m is None else int(m.group(1))


def pair_images(left: str | os.PathLike, right: str | os.PathLike) -> tuple[list[ImagePair], int]:
    """Match left and right images: by the last number in the file name when every file on
    both sides has a distinct one, else by sorted order (then both sides must have as many).

    Returns (pairs, unmatched): files without a partner are counted, not paired.
    """
    lefts, rights = _list_images(left, "left"), _list_images(right, "right")
    ln, rn = [_number(f) for f in lefts], [_number(f) for f in rights]
    numbered = all(n is not None for n in ln + rn)
    if numbered and len(set(ln)) == len(ln) and len(set(rn)) == len(rn):
        by_l, by_r = dict(zip(ln, lefts, strict=True)), dict(zip(rn, rights, strict=True))
        common = sorted(set(by_l) & set(by_r))
        if common:
            pairs = [ImagePair(f"{n:04d}", by_l[n], by_r[n]) for n in common]
            return pairs, len(lefts) + len(rights) - 2 * len(common)
    if len(lefts) != len(rights):
        raise CalibrationError(
            f"{left} / {right}: {len(lefts)} left and {len(rights)} right images and no file-name "
            "numbers to match them by"
        )
    ordered = zip(lefts, rights, strict=True)
    return [ImagePair(f"{k:04d}", a, b) for k, (a, b) in enumerate(ordered)], 0


# --------------------------------------------------------------------- corners
def _subpix_window(corners: np.ndarray, cols: int, rows: int) -> int:
    """Half-size of the cornerSubPix window [px]: up to 11 (OpenCV's sample), and no more
    than ~40 % of the smallest square so that it never reaches the next corner."""
    g = corners.reshape(rows, cols, 2)
    step = min(
        float(np.min(np.linalg.norm(np.diff(g, axis=1), axis=2))),
        float(np.min(np.linalg.norm(np.diff(g, axis=0), axis=2))),
    )
    return int(max(2, min(11, math.floor(0.4 * step))))


def _classic(gray: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    for scale in (1, 2):
        img = gray if scale == 1 else cv2.resize(gray, None, fx=scale, fy=scale)
        found, corners = cv2.findChessboardCorners(img, (cols, rows), flags=flags)
        if found:
            corners = corners.astype(np.float32)
            if scale != 1:  # pixel-centre mapping of the upscaled image
                corners = (corners - 0.5 * (scale - 1)) / scale
            return corners
    return None


def _sb(gray: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    base = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
    for flags in (base, base | cv2.CALIB_CB_EXHAUSTIVE):
        found, corners = cv2.findChessboardCornersSB(gray, (cols, rows), flags=flags)
        if found:
            return corners.astype(np.float32)
    return None


def _refine(gray: np.ndarray, corners: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """``cornerSubPix`` with a window scaled to the squares (:func:`_subpix_window`)."""
    win = _subpix_window(corners, cols, rows)
    return cv2.cornerSubPix(gray, corners.copy(), (win, win), (-1, -1), _SUBPIX_CRITERIA)


def _mean_at(gray: np.ndarray, pt: np.ndarray, size: int) -> float | None:
    x, y = float(pt[0]), float(pt[1])
    h, w = gray.shape
    if not (size <= x < w - size and size <= y < h - size):
        return None
    patch = cv2.getRectSubPix(gray, (2 * size + 1, 2 * size + 1), (x, y))
    return float(patch.mean())


def _canonical(gray: np.ndarray, corners: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """The corners in one order whatever way the board lies: the square diagonally outside
    the first corner is dark (boards with cols + rows odd have their two end squares of
    different colours, so this fixes the 180° ambiguity); otherwise the first corner is the
    one nearer the image's top-left."""
    g = corners.reshape(rows, cols, 2).astype(np.float64)

    def outer_is_dark(grid: np.ndarray) -> bool | None:
        c00, c01, c10, c11 = grid[0, 0], grid[0, 1], grid[1, 0], grid[1, 1]
        size = max(1, int(0.15 * min(np.linalg.norm(c01 - c00), np.linalg.norm(c10 - c00))))
        corner_sq = _mean_at(gray, c00 + 0.5 * (c00 - c11), size)
        side_sq = _mean_at(gray, 0.5 * (c00 + c01) + 0.5 * (c00 - c10), size)
        if corner_sq is None or side_sq is None:
            return None
        return corner_sq < side_sq

    if (cols + rows) % 2:
        dark = outer_is_dark(g)
        if dark is None:
            dark = outer_is_dark(g[::-1, ::-1])
            dark = None if dark is None else not dark
        if dark is not None:
            return (g if dark else g[::-1, ::-1]).reshape(-1, 1, 2).astype(np.float32)
    first, last = g[0, 0], g[-1, -1]
    flip = first.sum() > last.sum()
    return (g[::-1, ::-1] if flip else g).reshape(-1, 1, 2).astype(np.float32)


def detect_corners(
    gray: np.ndarray, cols: int, rows: int, detector: DetectorName = "auto"
) -> dict[str, np.ndarray]:
    """The board's inner corners (N×1×2 float32 [px], canonical order) by each detector that
    found it, each refined by ``cornerSubPix``: ``{"sb": …, "classic": …}`` (``auto`` runs
    both); empty if none did.

    The refinement converges to the same saddle point from either detector's estimate, which
    makes the two interchangeable (the SB detector's own sub-pixel estimate carries
    view-dependent biases of ~0.1 px on tilted boards that the refinement removes)."""
    found: dict[str, np.ndarray] = {}
    for name, fn in (("sb", _sb), ("classic", _classic)):
        if detector in ("auto", name):
            c = fn(gray, cols, rows)
            if c is not None:
                found[name] = _canonical(gray, _refine(gray, c, cols, rows), cols, rows)
    return found


def _homography_residual(corners: np.ndarray, cols: int, rows: int) -> float:
    """RMS distance [px] of the corners from the best homography of the flat grid: a
    mis-detected corner stands out, lens distortion adds the same to every candidate."""
    j, i = np.mgrid[0:rows, 0:cols]
    grid = np.stack([i.ravel(), j.ravel()], axis=1).astype(np.float64)
    pts = corners.reshape(-1, 2).astype(np.float64)
    H, _ = cv2.findHomography(grid, pts, 0)
    if H is None:
        return math.inf
    proj = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((proj - pts) ** 2, axis=1))))


def best_corners(
    found: dict[str, np.ndarray], cols: int, rows: int
) -> tuple[str, np.ndarray] | None:
    """The better of the detections of one image: the one nearer a flat grid (the lower
    homography residual); None when there is none."""
    if not found:
        return None
    name = min(found, key=lambda n: (_homography_residual(found[n], cols, rows), n))
    return name, found[name]


# --------------------------------------------------------------------- calibration
@dataclass
class PairResult:
    """What happened to one pair: ``status`` is ``used``, ``dropped`` (an outlier),
    ``no board`` (in neither image), ``no board left`` or ``no board right``."""

    name: str
    left: Path
    right: Path
    status: str
    error: float = math.nan  # [px] RMS reprojection error of the pair (both images)
    error_left: float = math.nan
    error_right: float = math.nan
    detector_left: str = ""
    detector_right: str = ""


@dataclass
class CalibrationResult:
    """The calibration and how it was obtained."""

    calibration: StereoCalibration
    params: ChessboardParams
    rms: float  # [px] stereoCalibrate's RMS reprojection error over the pairs used
    epipolar_error: float  # [px] mean |y_left - y_right| of the corners after rectification
    rms_left: float  # [px] per-camera calibration RMS
    rms_right: float
    pairs: list[PairResult] = field(default_factory=list)
    unmatched: int = 0  # image files without a partner

    @property
    def used(self) -> list[PairResult]:
        return [p for p in self.pairs if p.status == "used"]

    @property
    def dropped(self) -> list[PairResult]:
        return [p for p in self.pairs if p.status == "dropped"]

    @property
    def skipped(self) -> list[PairResult]:
        return [p for p in self.pairs if p.status.startswith("no board")]

    def report(self) -> str:
        """A one-screen summary."""
        c, prm = self.calibration, self.params
        w, h = c.image_size
        det: dict[str, int] = {}
        for p in self.pairs:
            for d in (p.detector_left, p.detector_right):
                if d:
                    det[d] = det.get(d, 0) + 1
        lines = [
            f"calibrate: {len(self.pairs)} pairs of {w}x{h} images, board {prm.cols}x{prm.rows} "
            f"inner corners, {prm.square:g} m squares",
            "  corners by detector: " + (", ".join(f"{k} {v}" for k, v in sorted(det.items()))
                                         or "none"),
            f"  skipped (no board in both images): {len(self.skipped)}"
            + "".join(f"  {p.name} ({p.status})" for p in self.skipped[:6]),
            f"  dropped (outlier error): {len(self.dropped)}"
            + "".join(f"  {p.name} ({p.error:.3f} px)" for p in self.dropped[:6]),
        ]  # fmt: skip
        if self.unmatched:
            lines.append(f"  image files without a partner: {self.unmatched}")
        lines += [
            f"  pairs used: {len(self.used)}",
            f"  RMS reprojection error: {self.rms:.4f} px (per camera: left {self.rms_left:.4f}, "
            f"right {self.rms_right:.4f})",
            f"  epipolar error after rectification: {self.epipolar_error:.4f} px (mean |dy|)",
        ]
        for side, M, D in (("left ", c.M1, c.D1), ("right", c.M2, c.D2)):
            lines.append(
                f"  {side}: fx {M[0, 0]:.2f}  fy {M[1, 1]:.2f}  cx {M[0, 2]:.2f}  cy {M[1, 2]:.2f}"
                f"  D [{' '.join(f'{d:.4g}' for d in D)}]"
            )
        angle = math.degrees(np.linalg.norm(cv2.Rodrigues(np.asarray(c.R))[0]))
        lines.append(
            f"  baseline {c.baseline:.5f} m, T [{' '.join(f'{t:.5f}' for t in c.T)}] m, "
            f"rotation {angle:.3f} deg"
        )
        lines.append(
            f"  rectified: f {c.focal_px:.2f} px, cx {c.P1[0, 2]:.2f}, cy {c.P1[1, 2]:.2f}"
        )
        if self.used:
            worst = max(self.used, key=lambda p: p.error)
            lines.append(f"  worst pair used: {worst.name} ({worst.error:.3f} px)")
        return "\n".join(lines)


def _read_gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError(f"{path}: unreadable or truncated image")
    return img


_FIX_K = (cv2.CALIB_FIX_K1, cv2.CALIB_FIX_K2, cv2.CALIB_FIX_K3, cv2.CALIB_FIX_K4,
          cv2.CALIB_FIX_K5, cv2.CALIB_FIX_K6)  # fmt: skip


def _flags(params: ChessboardParams) -> int:
    """OpenCV calibration flags: the lens model and the radial terms held at 0."""
    rational = params.distortion == "rational_polynomial"
    flags = cv2.CALIB_RATIONAL_MODEL if rational else 0
    for k in range(params.k_coefficients, 6 if rational else 3):
        flags |= _FIX_K[k]
    return flags


def _calibrate_camera(
    obj: np.ndarray, points: Sequence[np.ndarray], size: tuple[int, int], flags: int
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    rms, M, D, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        [obj] * len(points), list(points), size, None, None, flags=flags, criteria=_CALIB_CRITERIA
    )
    return float(rms), M, D, np.asarray(per_view, dtype=float).reshape(-1)


def _stereo(
    obj: np.ndarray,
    left: list[np.ndarray],
    right: list[np.ndarray],
    cams: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    size: tuple[int, int],
    flags: int,
):
    M1, D1, M2, D2 = (a.copy() for a in cams)
    rms, M1, D1, M2, D2, R, T, _, _, _, _, per_view = cv2.stereoCalibrateExtended(
        [obj] * len(left), left, right, M1, D1, M2, D2, size, None, None,
        flags=cv2.CALIB_USE_INTRINSIC_GUESS | flags, criteria=_CALIB_CRITERIA,
    )  # fmt: skip
    return float(rms), (M1, D1, M2, D2, R, T), np.asarray(per_view, dtype=float).reshape(-1, 2)


def _epipolar_error(calib: StereoCalibration, left: list, right: list) -> float:
    dys = []
    for pl, pr in zip(left, right, strict=True):
        ul = cv2.undistortPoints(pl, calib.M1, calib.D1, R=calib.R1, P=calib.P1).reshape(-1, 2)
        ur = cv2.undistortPoints(pr, calib.M2, calib.D2, R=calib.R2, P=calib.P2).reshape(-1, 2)
        dys.append(np.abs(ul[:, 1] - ur[:, 1]))
    return float(np.mean(np.concatenate(dys)))


def calibrate_stereo(
    pairs: Sequence[ImagePair],
    params: ChessboardParams,
    *,
    unmatched: int = 0,
    progress: Callable[[Iterable], Iterator] | None = None,
) -> CalibrationResult:
    """Calibrate a stereo pair from chessboard image pairs (the module docstring's recipe).

    Raises CalibrationError (one line) for an unreadable image, images of different sizes, a
    board found in no image, or fewer than ``params.min_pairs`` usable pairs.
    """
    obj = _object_points(params)
    flags = _flags(params)
    size: tuple[int, int] | None = None
    first: Path | None = None
    det_l: list[dict[str, np.ndarray]] = []
    det_r: list[dict[str, np.ndarray]] = []
    items = pairs if progress is None else progress(pairs)
    for pair in items:
        for path, out in ((pair.left, det_l), (pair.right, det_r)):
            gray = _read_gray(path)
            s = (gray.shape[1], gray.shape[0])
            if size is None:
                size, first = s, path
            elif s != size:
                raise CalibrationError(
                    f"{path}: image size {s[0]}x{s[1]} differs from {first}'s {size[0]}x{size[1]}"
                )
            out.append(detect_corners(gray, params.cols, params.rows, params.detector))
    assert size is not None
    board = f"{params.cols}x{params.rows}"
    if not any(det_l) and not any(det_r):
        raise CalibrationError(
            f"--board {board}: no image shows a chessboard of {board} inner corners (count the "
            "corners where four squares meet, not the squares)"
        )
    result = _calibrate_with(
        pairs,
        [best_corners(d, params.cols, params.rows) for d in det_l],
        [best_corners(d, params.cols, params.rows) for d in det_r],
        obj, size, flags, params,
    )  # fmt: skip
    result.unmatched = unmatched
    return result


def _calibrate_with(
    pairs: Sequence[ImagePair],
    chosen_l: list[tuple[str, np.ndarray] | None],
    chosen_r: list[tuple[str, np.ndarray] | None],
    obj: np.ndarray,
    size: tuple[int, int],
    flags: int,
    params: ChessboardParams,
) -> CalibrationResult:
    """Steps 3–5 of the recipe on one choice of corners per image."""
    board = f"{params.cols}x{params.rows}"
    cams = []
    for side, chosen in (("left", chosen_l), ("right", chosen_r)):
        pts = [c[1] for c in chosen if c is not None]
        if len(pts) < _MIN_VIEWS_PER_CAMERA:
            raise CalibrationError(
                f"--board {board}: a {board} board was found in only {len(pts)} of the "
                f"{len(chosen)} {side} images; need at least {params.min_pairs} (is {board} "
                "the count of inner corners?)"
            )
        rms_cam, M, D, _ = _calibrate_camera(obj, pts, size, flags)
        cams.append((rms_cam, M, D))
    results = []
    both = []
    for i, pair in enumerate(pairs):
        cl, cr = chosen_l[i], chosen_r[i]
        if cl is None or cr is None:
            status = "no board" if cl is None and cr is None else (
                "no board left" if cl is None else "no board right")  # fmt: skip
        else:
            status = "used"
            both.append(i)
        results.append(PairResult(
            pair.name, pair.left, pair.right, status,
            detector_left=cl[0] if cl else "", detector_right=cr[0] if cr else "",
        ))  # fmt: skip
    if len(both) < params.min_pairs:
        raise CalibrationError(
            f"only {len(both)} of {len(pairs)} pairs show the {board} board in both images; "
            f"need at least {params.min_pairs}"
        )
    guess = (cams[0][1], cams[0][2], cams[1][1], cams[1][2])
    used = list(both)
    while True:
        left = [chosen_l[i][1] for i in used]  # type: ignore[index]
        right = [chosen_r[i][1] for i in used]  # type: ignore[index]
        rms, (M1, D1, M2, D2, R, T), per_view = _stereo(obj, left, right, guess, size, flags)
        errors = np.sqrt(0.5 * (per_view[:, 0] ** 2 + per_view[:, 1] ** 2))
        for k, i in enumerate(used):
            r = results[i]
            r.error, r.error_left, r.error_right = (
                float(errors[k]),
                float(per_view[k, 0]),
                float(per_view[k, 1]),
            )
        if len(used) <= params.min_pairs:
            break
        med = float(np.median(errors))
        spread = max(_MAD_TO_SIGMA * float(np.median(np.abs(errors - med))), 0.5 * med)
        worst = int(np.argmax(errors))
        if errors[worst] <= med + params.outlier_k * spread:
            break
        results[used[worst]].status = "dropped"
        del used[worst]
    try:
        calib = StereoCalibration(
            M1=M1, D1=D1.reshape(-1), M2=M2, D2=D2.reshape(-1), R=R, T=T.reshape(-1),
            image_size=size,
        )  # fmt: skip
    except CalibrationError as exc:
        raise CalibrationError(f"stereoCalibrate gave an unusable calibration: {exc}") from None
    return CalibrationResult(
        calibration=calib,
        params=params,
        rms=rms,
        epipolar_error=_epipolar_error(calib, left, right),
        rms_left=cams[0][0],
        rms_right=cams[1][0],
        pairs=results,
    )


def _object_points(params: ChessboardParams) -> np.ndarray:
    j, i = np.mgrid[0 : params.rows, 0 : params.cols]
    pts = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * params.square
    return pts.astype(np.float32).reshape(-1, 1, 3)


# --------------------------------------------------------------------- files
def write_calibration(result: CalibrationResult, out: str | os.PathLike) -> list[Path]:
    """Write ``out`` (OpenCV FileStorage YAML, the package's calibration format, with ``rms``
    and ``epipolar_error`` [px], ``pairs_used``) and ROS ``left.yaml``, ``right.yaml``
    (camera_calibration's camera_info format) beside it; returns the paths written."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    result.calibration.write_opencv_yaml(
        out,
        {
            "rms": float(result.rms),
            "epipolar_error": float(result.epipolar_error),
            "pairs_used": len(result.used),
            "pairs_total": len(result.pairs),
            "board_cols": int(result.params.cols),
            "board_rows": int(result.params.rows),
            "square_size": float(result.params.square),
        },
    )
    left, right = out.with_name("left.yaml"), out.with_name("right.yaml")
    write_camera_info(result.calibration, left, right)
    return [out, left, right]


def _ros_matrix(name: str, a: np.ndarray) -> str:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    data = ", ".join(repr(float(v)) for v in a.ravel())
    return f"{name}:\n  rows: {a.shape[0]}\n  cols: {a.shape[1]}\n  data: [{data}]\n"


def write_camera_info(
    calib: StereoCalibration,
    left: str | os.PathLike,
    right: str | os.PathLike,
    names: tuple[str, str] = ("left", "right"),
) -> None:
    """Both cameras as ROS ``camera_info`` YAML (the ``camera_calibration`` package's format):
    K, D, R (each camera's rectifying rotation, R1/R2), P (rectified projection, the right
    one's ``P[0,3] = -fx·B`` with B in metres)."""
    w, h = calib.image_size
    for path, name, (M, D, Rr, P) in (
        (left, names[0], (calib.M1, calib.D1, calib.R1, calib.P1)),
        (right, names[1], (calib.M2, calib.D2, calib.R2, calib.P2)),
    ):
        model = "rational_polynomial" if len(D) == 8 else "plumb_bob"
        text = (
            f"image_width: {w}\nimage_height: {h}\ncamera_name: {name}\n"
            + _ros_matrix("camera_matrix", M)
            + f"distortion_model: {model}\n"
            + _ros_matrix("distortion_coefficients", np.asarray(D).reshape(1, -1))
            + _ros_matrix("rectification_matrix", Rr)
            + _ros_matrix("projection_matrix", P)
        )
        Path(path).write_text(text, encoding="utf-8")
