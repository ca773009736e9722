"""Region-level sub-pixel disparity: one shift for a whole target, by Gauss–Newton.

:func:`refine_disparity` fits a single horizontal shift (with an optional gain and offset
between the cameras, and a Huber loss) to all pixels of a region, starting from the matcher's
median over it. It removes the 1/16-px quantisation and the pixel-locking of OpenCV's matchers
that a median inherits, and reports a standard error that accounts for the correlation the
pre-smoothing puts into the residuals. Conventions as in :mod:`.matcher`: rectified grey
images, ``x_right = x_left - d``, d in pixels.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np

from stereotrack.perception.stereo.matcher import _band, _is_int

__all__ = ["REFINE_FAILED_SIGMA", "refine_disparity"]

# refine_disparity: returned sigma [px] when the Gauss–Newton refinement fails, and the fewest
# usable pixels it accepts.
REFINE_FAILED_SIGMA = 1.0
_MIN_PIXELS = 20


def _smooth(img: np.ndarray, sigma: float) -> np.ndarray:
    a = img.astype(np.float32)
    if sigma > 0:
        a = cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return a


def _ndimage():
    """scipy.ndimage, imported on first use: its import is slow, and a CLI command that never
    refines should not pay for it. :class:`.pipeline.StereoPipeline` imports it when it is built,
    so that a control loop's first frame does not stall on it."""
    from scipy import ndimage  # slow to import: only when refining (see above)

    return ndimage


def _bspline_coeffs(a: np.ndarray) -> np.ndarray:
    """Cubic B-spline coefficients of each row of ``a`` (interpolating prefilter along x)."""
    return _ndimage().spline_filter1d(a.astype(np.float64), 3, axis=1, mode="mirror")


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D float64 array, bit for bit (NaN if it holds one), without its
    generic-axis overhead, which the Gauss–Newton loop below would pay twice a step."""
    n = a.size
    half = n // 2
    kth = [half - 1, half, n - 1] if n % 2 == 0 else [half, n - 1]
    part = np.partition(a, kth)
    if math.isnan(part[-1]):
        return math.nan
    if n % 2:
        return float(part[half])
    return float((part[half - 1] + part[half]) / 2.0)


def _sample_x(
    flat: np.ndarray, row_start: np.ndarray, cols: np.ndarray, spline: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Value and x-derivative of an image at integer rows and real ``cols``.

    ``flat`` is the image raveled (C order) and ``row_start`` the flat index of each sample's
    row start (row × image width): one flat gather per neighbour is cheaper than 2-D fancy
    indexing. ``spline``: the image holds cubic B-spline coefficients
    (:func:`_bspline_coeffs`) and the interpolant is the cubic spline; otherwise linear
    interpolation, whose derivative is the (piecewise constant) slope between the two
    neighbours.
    """
    i0 = np.floor(cols).astype(np.intp)
    t = cols - i0
    idx = row_start + i0
    if not spline:
        p1, p2 = flat.take(idx), flat.take(idx + 1)
        return p1 + t * (p2 - p1), p2 - p1
    t2 = t * t
    t3 = t2 * t
    u = 1.0 - t
    w0, w3 = u * u * u / 6.0, t3 / 6.0
    w1 = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0
    w2 = 1.0 - w0 - w1 - w3
    g0, g3 = -0.5 * u * u, 0.5 * t2
    g1 = 1.5 * t2 - 2.0 * t
    g2 = -g0 - g1 - g3
    p0, p1, p2, p3 = flat.take(idx - 1), flat.take(idx), flat.take(idx + 1), flat.take(idx + 2)
    value = w0 * p0 + w1 * p1 + w2 * p2 + w3 * p3
    slope = g0 * p0 + g1 * p1 + g2 * p2 + g3 * p3
    return value, slope


def refine_disparity(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    mask: np.ndarray,
    d0: float,
    *,
    iterations: int = 10,
    smooth_sigma: float = 1.0,
    min_gradient: float = 2.0,
    interpolation: Literal["spline", "linear"] = "spline",
    photometric: bool = True,
    robust: bool = True,
    max_pixels: int | None = None,
    tolerance: float = 1e-4,
    scale_iterations: int | None = None,
    bounds: tuple[int, int, int, int] | None = None,
    standard_error: bool = True,
) -> tuple[float, float]:
    """One sub-pixel disparity [px] for a whole region, and its standard error [px].

    OpenCV's disparities are quantised to 1/16 px and SGBM's are pixel-locked (biased towards
    particular fractions), so a median over a target inherits that error. This
    estimates ONE horizontal shift ``d`` for all pixels of ``mask`` by Gauss–Newton on

        Σ_mask ρ( I_L(x, y) − (a·I_R(x − d, y) + b) )

    starting from ``d0`` (e.g. the median of the matcher's disparities over the mask). Both images
    are converted to float and smoothed with a Gaussian of ``smooth_sigma`` px; ``I_R`` is sampled
    off-grid along x.

    Args:
        left_gray, right_gray: rectified H×W images (uint8 or float), grey levels.
        mask: bool H×W, the region in the left image (an integer mask counts non-zero).
        d0: starting disparity [px]; the result must stay within 1 px of it.
        iterations: largest number of Gauss–Newton steps (converged: step < 1e-4 px).
        smooth_sigma: Gaussian pre-smoothing [px] of both images (0 = none).
        min_gradient: pixels with |∂I_L/∂x| below this [grey levels/px] carry no horizontal
            information and are left out.
        interpolation: ``"spline"`` (default): cubic B-spline along x. ``"linear"``: linear
            interpolation; its phase error biases ``d`` periodically in the fractional part
            of the disparity, much more than the B-spline's.
        photometric: also fit a gain ``a`` and offset ``b`` between the cameras.
        robust: Huber loss (k = 1.345·σ̂, σ̂ from the MAD of the residuals) instead of squares,
            so that a few background pixels inside the mask do not drag ``d``.
        max_pixels: with more usable pixels than this, fit only those on a regular grid of
            stride k = ⌈√(n / max_pixels)⌉ (rows and columns ≡ 0 mod k, counted from the
            region's corner): the cost drops by k² while ``sigma_d`` rises by less than k,
            since neighbours within the pre-smoothing are correlated anyway (the standard error
            is computed for the pixels actually used). None: all pixels.
        tolerance: converged when a Gauss–Newton step in ``d`` is smaller than this [px].
        scale_iterations: re-estimate the Huber scale σ̂ only in the first this many steps,
            then keep it (None: every step). Re-estimating it every step changes the weights
            every step, and on a near, slanted target the iteration then creeps instead of
            converging (such fits "fail" within 10 steps and converge with more).
        bounds: ``(x0, y0, x1, y1)``, an inclusive pixel box that holds every pixel of
            ``mask`` (e.g. the detection's box): only that part of the mask is searched. A
            speed hint; pixels of ``mask`` outside it are ignored.
        standard_error: False skips the sandwich covariance and returns NaN as ``sigma_d``
            for a converged fit — for callers that use ``d`` alone.

    Returns:
        ``(d, sigma_d)`` [px]. ``sigma_d`` is the Gauss–Newton (sandwich) standard error from
        the residuals, with the spatial correlation that the Gaussian pre-smoothing puts into
        the residuals (exp(−Δ²/4σ²)) accounted for; it covers noise, not model error (a region
        that is not one fronto-parallel disparity, mask errors). On failure — fewer than 20
        usable pixels, a singular system, no convergence within ``iterations``, a step more than
        1 px away from ``d0``, a non-finite ``d0`` — the result is ``(d0,``
        :data:`REFINE_FAILED_SIGMA` ``)``: ``d0`` unchanged with a sigma of 1 px.
    """
    L = np.asarray(left_gray)
    R = np.asarray(right_gray)
    M = np.asarray(mask)
    if L.ndim != 2 or R.shape != L.shape:
        raise ValueError(
            f"right_gray: expected the shape of left_gray {L.shape} (H×W), got {R.shape}"
        )
    if M.shape != L.shape or not (M.dtype == np.bool_ or np.issubdtype(M.dtype, np.integer)):
        raise ValueError(f"mask: expected a bool array of shape {L.shape}, got {M.dtype} {M.shape}")
    if interpolation not in ("spline", "linear"):
        raise ValueError(f"interpolation: expected 'spline' or 'linear', got {interpolation!r}")
    if not (_is_int(iterations) and iterations >= 1):
        raise ValueError(f"iterations: expected an integer >= 1, got {iterations!r}")
    if not smooth_sigma >= 0:
        raise ValueError(f"smooth_sigma: expected >= 0 px, got {smooth_sigma!r}")
    d0 = float(d0)
    fail = (d0, REFINE_FAILED_SIGMA)
    if not math.isfinite(d0):
        return fail
    w = L.shape[1]
    spline = interpolation == "spline"
    if bounds is None:
        ys, xs = np.nonzero(M)
    else:  # the same pixels in the same (row-major) order, from the box alone
        bx0, by0 = max(int(bounds[0]), 0), max(int(bounds[1]), 0)
        ys, xs = np.nonzero(M[by0 : int(bounds[3]) + 1, bx0 : int(bounds[2]) + 1])
        ys, xs = ys + by0, xs + bx0
    # a fixed pixel set: the interpolation support stays inside the right image for |d-d0| <= 1
    lo, hi = (2.0, w - 3.0) if spline else (0.0, w - 2.0)
    inside = (xs - d0 - 1.0 >= lo) & (xs - d0 + 1.0 <= hi)
    ys, xs = ys[inside], xs[inside]
    if ys.size < _MIN_PIXELS:
        return fail
    pad = math.ceil(3.0 * smooth_sigma) + 8
    y_lo, y_hi = int(ys.min()) - pad, int(ys.max()) + pad + 1
    lx_lo, lx_hi = int(xs.min()) - pad, int(xs.max()) + pad + 1
    rx_lo = math.floor(xs.min() - d0) - 1 - pad
    rx_hi = math.ceil(xs.max() - d0) + 2 + pad
    left_s = _smooth(_band(L, lx_lo, lx_hi, y_lo, y_hi), smooth_sigma)
    right_s = _smooth(_band(R, rx_lo, rx_hi, y_lo, y_hi), smooth_sigma)
    right_c = _bspline_coeffs(right_s) if spline else right_s.astype(np.float64)
    rows = ys - y_lo
    lcols = xs - lx_lo
    k = 1
    if max_pixels is not None and ys.size > max_pixels:
        k = math.ceil(math.sqrt(ys.size / max(int(max_pixels), 1)))
        on_grid = (rows % k == 0) & (lcols % k == 0)
        rows, lcols, xs = rows[on_grid], lcols[on_grid], xs[on_grid]
    # |∂I_L/∂x| by central differences, at the candidate pixels only (they lie ``pad`` px
    # inside the band, so never on its edge)
    grad = 0.5 * (left_s[rows, lcols + 1] - left_s[rows, lcols - 1])
    keep = np.abs(grad) >= min_gradient
    rows, lcols = rows[keep], lcols[keep]
    rcols = (xs[keep] - rx_lo).astype(np.float64)
    lv = left_s[rows, lcols].astype(np.float64)
    n = rows.size
    npar = 3 if photometric else 1
    if n < max(_MIN_PIXELS, 4 * npar):
        return fail
    flat_c = right_c.ravel()
    row_start = rows * right_c.shape[1]
    jac = np.empty((n, npar))  # filled column by column: the layout np.stack would give
    if photometric:
        jac[:, 2] = -1.0

    def linearise(d: float, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """Residuals [grey levels] and their Jacobian w.r.t. (d, a, b) (``jac``, overwritten)."""
        rv, rg = _sample_x(flat_c, row_start, rcols - d, spline)
        res = lv - (a * rv + b)
        np.multiply(a, rg, out=jac[:, 0])
        if photometric:
            np.negative(rv, out=jac[:, 1])
        return res, jac

    kept_k: list[float] = []

    def huber_scale(res: np.ndarray, keep: bool = False) -> float:
        """The Huber threshold k = 1.345·σ̂ [grey levels]; ``keep``: the last one."""
        if keep and kept_k:
            return kept_k[-1]
        scale = 1.4826 * _median(np.abs(res - _median(res)))
        k = 1.345 * max(scale, 1e-3)
        kept_k.append(k)
        return k

    d, a, b = d0, 1.0, 0.0
    converged = False
    for it in range(iterations):
        res, jac = linearise(d, a, b)
        if robust:
            # IRLS weights ψ(r)/r of the Huber loss: 1 inside ±k, k/|r| outside (and 1 at r = 0;
            # equal, bit for bit, to clip(r, −k, k)/r)
            hk = huber_scale(res, keep=scale_iterations is not None and it >= scale_iterations)
            with np.errstate(divide="ignore"):
                wts = np.minimum(hk / np.abs(res), 1.0)
        else:
            wts = np.where(res != 0.0, res / np.where(res != 0.0, res, 1.0), 1.0)
        try:
            step = -np.linalg.solve(jac.T @ (jac * wts[:, None]), jac.T @ (wts * res))
        except np.linalg.LinAlgError:
            return fail
        if not np.all(np.isfinite(step)):
            return fail
        d += float(step[0])
        if photometric:
            a += float(step[1])
            b += float(step[2])
        if abs(d - d0) > 1.0:
            return fail
        if abs(step[0]) < tolerance:
            converged = True
            break
    if not converged:
        return fail
    if not standard_error:
        return d, math.nan
    # sandwich covariance A⁻¹·B·A⁻¹ with A = Σ ψ'·J·Jᵀ and B = s²·Σ_ij J_i·J_jᵀ·ρ(Δ_ij), where
    # ρ(Δ) = exp(−|Δ|²/(4σ²)) is the correlation of white noise after Gaussian smoothing σ
    res, jac = linearise(d, a, b)
    if robust:
        hk = huber_scale(res)
        psi, dpsi = np.clip(res, -hk, hk), (np.abs(res) <= hk).astype(np.float64)
    else:
        psi, dpsi = res, np.ones(n)
    A = jac.T @ (jac * dpsi[:, None])
    s2 = float(psi @ psi) / (n - npar)
    # the residuals' correlation, on the grid of the pixels used (stride k)
    grid = (-(-left_s.shape[0] // k), -(-left_s.shape[1] // k))
    planes = np.zeros((npar, *grid), np.float64)
    planes[:, rows // k, lcols // k] = jac.T
    if smooth_sigma > 0:
        sg = math.sqrt(2.0) * smooth_sigma
        reach = math.ceil(4.0 * sg / k)
        u = k * np.arange(-reach, reach + 1, dtype=np.float64)
        k1 = np.exp(-(u**2) / (2.0 * sg * sg))
        filt = np.stack(
            [cv2.sepFilter2D(p, -1, k1, k1, borderType=cv2.BORDER_CONSTANT) for p in planes]
        )
    else:
        filt = planes
    B = s2 * np.einsum("pij,qij->pq", planes, filt)
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return fail
    var = float((Ai @ B @ Ai)[0, 0])
    if not (math.isfinite(var) and var >= 0.0):
        return fail
    return d, math.sqrt(var)
