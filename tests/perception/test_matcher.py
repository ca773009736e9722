"""Dense stereo matching and region-level sub-pixel refinement (perception/stereo.py).

Synthetic pairs are built from a periodic, band-limited random texture (white noise low-passed
by a Gaussian of 1 px in the Fourier domain), shifted exactly by a Fourier phase ramp, so the
true disparity is known to far better than 0.001 px. Run with ``pytest -s`` to see the numbers.
"""

from __future__ import annotations

import itertools
import math
import time

import cv2
import numpy as np
import pydantic
import pytest

from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig, to_gray
from stereotrack.perception.stereo.refine import REFINE_FAILED_SIGMA, refine_disparity

H, W = 240, 320
MARGIN = 100  # texture columns either side of the crop


def _texture(h: int, w: int, seed: int, sigma: float = 1.0) -> np.ndarray:
    """Periodic band-limited Gaussian texture, zero mean, unit standard deviation."""
    rng = np.random.default_rng(seed)
    ky = np.fft.fftfreq(h)[:, None]
    kx = np.fft.fftfreq(w)[None, :]
    spec = np.fft.fft2(rng.normal(size=(h, w)))
    spec *= np.exp(-2.0 * math.pi**2 * sigma**2 * (kx**2 + ky**2))
    spec[:, np.abs(kx[0]) >= 0.5] = 0.0  # no Nyquist column: the shift below is then exact
    t = np.fft.ifft2(spec).real
    return (t - t.mean()) / t.std()


def _shift(t: np.ndarray, d: float) -> np.ndarray:
    """Rows of the periodic texture ``t`` resampled at x + d (exact for band-limited rows)."""
    k = np.fft.fftfreq(t.shape[1])
    return np.fft.ifft(np.fft.fft(t, axis=1) * np.exp(2j * math.pi * k * d), axis=1).real


def _u8(a: np.ndarray, noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    v = 128.0 + 40.0 * a
    if noise > 0:
        assert rng is not None
        v = v + rng.normal(0.0, noise, a.shape)
    return np.clip(np.round(v), 0, 255).astype(np.uint8)


def _crop(t: np.ndarray) -> np.ndarray:
    return t[:, MARGIN : MARGIN + W]


def constant_pair(d: float, *, seed: int = 0, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Left/right uint8 pair of one fronto-parallel plane at disparity ``d`` [px].

    The scene continues beyond the image: the left image's first ``d`` columns have their
    match left of the right image (off-image), as for a real camera.
    """
    t = _texture(H, W + 2 * MARGIN, seed)
    rng = np.random.default_rng(seed + 1)
    return _u8(_crop(t), noise, rng), _u8(_crop(_shift(t, d)), noise, rng)


def slanted_pair(
    a: float, b: float, c: float, *, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A slanted plane, disparity ``a + b·x + c·y`` [px] at left pixel (x, y)."""
    t = _texture(H, W + 2 * MARGIN, seed).astype(np.float32)
    u, y = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    # right pixel u shows the left point x with u = x - (a + b·x + c·y)
    x = (u + a + c * y) / (1.0 - b)
    right = cv2.remap(t, (x + MARGIN).astype(np.float32), y.astype(np.float32), cv2.INTER_CUBIC)
    xl, yl = np.meshgrid(np.arange(W), np.arange(H))
    truth = (a + b * xl + c * yl).astype(np.float32)
    return _u8(_crop(t)), _u8(right), truth


def _stock(left: np.ndarray, right: np.ndarray, cfg: MatcherConfig) -> np.ndarray:
    """Plain OpenCV SGBM with the same parameters, float px with NaN (no padding)."""
    ch = 1 if left.ndim == 2 else 3
    b2 = cfg.block_size**2
    m = cv2.StereoSGBM_create(
        minDisparity=cfg.min_disparity,
        numDisparities=cfg.num_disparities,
        blockSize=cfg.block_size,
        P1=8 * ch * b2,
        P2=32 * ch * b2,
        disp12MaxDiff=cfg.lr_check,
        uniquenessRatio=cfg.uniqueness,
        speckleWindowSize=cfg.speckle_window,
        speckleRange=cfg.speckle_range,
        preFilterCap=cfg.pre_filter_cap,
        mode={"sgbm": 0, "hh": 1, "3way": 2}[cfg.mode],
    )
    d = m.compute(left, right).astype(np.float32) / 16.0
    d[d < cfg.min_disparity] = np.nan
    return d


def _same(a: np.ndarray, b: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Per pixel: both NaN, or both finite and within ``tol``."""
    both = np.isfinite(a) & np.isfinite(b)
    close = np.zeros(a.shape, bool)
    close[both] = np.abs(a[both] - b[both]) <= tol + 1e-6
    return (np.isnan(a) & np.isnan(b)) | close


def _motorcycle():
    skdata = pytest.importorskip("skimage.data")
    left, right, gt = skdata.stereo_motorcycle()
    return to_gray(left), to_gray(right), gt


def _median_ms(fn, n: int = 20) -> float:
    fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "census"}, "kind"),
        ({"num_disparities": 40}, "num_disparities"),
        ({"num_disparities": 0}, "num_disparities"),
        ({"block_size": 4}, "block_size"),
        ({"block_size": 3, "kind": "bm"}, "block_size"),
        ({"p1": 100, "p2": 50}, "p2"),
        ({"p1": -1}, "p1"),
        ({"uniqueness": 101}, "uniqueness"),
        ({"speckle_window": -5}, "speckle_window"),
        ({"pre_filter_cap": 64}, "pre_filter_cap"),
        ({"lr_check": -2}, "lr_check"),
        ({"mode": "hh4"}, "mode"),
        ({"block_size": 5.0}, "block_size"),
        ({"roi_margin": -1}, "roi_margin"),
    ],
)
def test_config_errors_name_the_field(kwargs, field):
    with pytest.raises(pydantic.ValidationError) as info:
        MatcherConfig(**kwargs)
    first = info.value.errors()[0]
    assert first["loc"] == (field,) or first["msg"].startswith(f"Value error, {field}: ")


def test_input_validation_and_to_gray():
    m = DisparityMatcher(MatcherConfig())
    left, right = constant_pair(10.0)
    with pytest.raises(ValueError, match="right: shape"):
        m.compute(left, right[:, :-1])
    with pytest.raises(ValueError, match="left: expected a uint8"):
        m.compute(left.astype(np.float32), right)
    with pytest.raises(ValueError, match="roi"):
        m.compute(left, right, roi=(0, 0, 10))
    rgb = np.dstack([left, left, left])
    assert np.array_equal(to_gray(rgb), left)
    assert np.array_equal(to_gray(np.dstack([rgb, np.full_like(left, 255)])), left)
    assert to_gray(left) is left
    # colour input is matched in colour by SGBM (P1/P2 default to 3 channels then)
    d = m.compute(rgb, np.dstack([right] * 3))
    assert d.dtype == np.float32 and d.shape == left.shape
    assert np.all(np.isnan(m.compute(left, right, roi=(400, 0, 500, 10))))  # outside the image


# --------------------------------------------------------------------------- matcher


@pytest.mark.parametrize("kind", ["sgbm", "bm"])
def test_constant_and_slanted_disparity(kind):
    """Median error, density and bad-1.0 rate on known disparities.

    SGBM's sub-pixel step (a parabola through aggregated costs) is pixel-locked: on this texture
    its values sit up to ~0.3 px from the truth depending on the fractional part of d (23.37
    → 23.125), so the median error bound here is 0.3 px; ``refine_disparity`` removes it.
    """
    cfg = MatcherConfig(kind=kind, block_size=5 if kind == "sgbm" else 15)
    m = DisparityMatcher(cfg)
    d = 23.37
    left, right = constant_pair(d, seed=1)
    disp = m.compute(left, right)
    assert disp.dtype == np.float32 and disp.shape == (H, W)
    exists = np.arange(W) - d >= 2  # columns whose match is inside the right image
    sub = disp[:, exists]
    err = np.abs(sub - d)
    density = np.isfinite(sub).mean()
    med = float(np.nanmedian(err))
    bad1 = float(np.nanmean(err > 1.0))
    left_t, right_t, truth = slanted_pair(12.0, 0.05, 0.02, seed=2)
    sd = m.compute(left_t, right_t)
    ok = (np.arange(W)[None, :] - truth) >= 2
    serr = np.abs(sd - truth)[ok]
    s_density = float(np.isfinite(sd[ok]).mean())
    s_med = float(np.nanmedian(serr))
    s_bad1 = float(np.nanmean(serr > 1.0))
    print(
        f"\n[{kind}] constant d={d}: median|err| {med:.3f} px, density {density:.3f}, "
        f"bad-1.0 {bad1:.4f}; slanted 12+0.05x+0.02y: median|err| {s_med:.3f} px, "
        f"density {s_density:.3f}, bad-1.0 {s_bad1:.4f}"
    )
    assert med <= 0.3 and s_med <= 0.3
    assert bad1 <= 0.01 and s_bad1 <= 0.02
    assert density >= (0.97 if kind == "sgbm" else 0.90)
    assert s_density >= (0.95 if kind == "sgbm" else 0.85)


@pytest.mark.parametrize("d", [5.3, 23.37, 40.6])
def test_left_border_is_matched_and_nothing_is_invented(d):
    """Full field of view: the leftmost num_disparities columns get (correct) disparities.

    Plain ``cv2.StereoSGBM`` with the same parameters leaves columns < 64 invalid. Ours must
    give ≥ 97 % density there wherever the match exists (x − d ≥ 2), with ≤ 1 % bad-1.0, and
    NaN wherever the match falls left of the right image: the geometric check rejects an
    *estimated* d > x + ½, so with SGBM's ≤ 0.3 px sub-pixel error every column with
    x − d < −1 must be NaN; in the column between (x − d in [−1, −½)) a value may survive and
    must then be within 0.5 px.
    """
    cfg = MatcherConfig()
    left, right = constant_pair(d, seed=3)
    ours = DisparityMatcher(cfg).compute(left, right)
    stock = _stock(left, right, cfg)
    x = np.arange(W)
    border = (x - d >= 2) & (x < cfg.num_disparities)
    off = x - d < -1.0
    edge = (x - d >= -1.0) & (x - d < -0.5)
    assert np.all(np.isnan(stock[:, : cfg.num_disparities]))
    dens = float(np.isfinite(ours[:, border]).mean())
    bad = float(np.nanmean(np.abs(ours[:, border] - d) > 1.0))
    print(f"\nd={d}: left-border density ours {dens:.3f} (stock 0.000), bad-1.0 {bad:.4f}")
    assert dens >= 0.97 and bad <= 0.01
    assert np.all(np.isnan(ours[:, off]))
    assert not np.any(np.abs(ours[:, edge] - d) > 0.5)


def test_padding_choice_replicate_vs_black():
    """Why the padding replicates the border column instead of using black.

    Without our geometric check, OpenCV on padded images returns values for some pixels whose
    true match is off the right image. With replicated columns those values are (almost all)
    the true disparity, carried in by SGBM's smoothness term; black padding puts an artificial
    edge at column 0 that SGBM matches, so black gives more *wrong* values there. Both give the
    same valid, accurate disparities where the match exists.
    """
    cfg = MatcherConfig()
    pad = cfg.num_disparities
    rows = []
    for d in (5.3, 23.37, 40.6):
        left, right = constant_pair(d, seed=4)
        x = np.arange(W)
        off = x - d < -0.5
        border = (x - d >= 2) & (x < pad)
        res = {}
        for name, mode, value in (
            ("replicate", cv2.BORDER_REPLICATE, 0),
            ("black", cv2.BORDER_CONSTANT, 0),
        ):
            lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, mode, value=value)
            rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, mode, value=value)
            disp = _stock(lp, rp, cfg)[:, pad:]
            wrong = float(np.mean(np.abs(disp[:, off] - d) > 1.0))  # NaN counts as not wrong
            good = float(np.mean(np.abs(disp[:, border] - d) <= 1.0))
            res[name] = (wrong, good)
        rows.append((d, res))
        print(
            f"\nd={d}: off-image wrong values: replicate {res['replicate'][0]:.3f}, black "
            f"{res['black'][0]:.3f}; border correct: replicate {res['replicate'][1]:.3f}, "
            f"black {res['black'][1]:.3f}"
        )
        assert res["replicate"][0] <= 0.03
        assert res["replicate"][1] >= 0.97 and res["black"][1] >= 0.97
    assert sum(r["replicate"][0] for _, r in rows) < 0.5 * sum(r["black"][0] for _, r in rows)


def test_near_target_at_left_border_gets_no_invented_match():
    """A near target (d = 50 px) at the left border in front of a background at d = 10 px.

    Its first 50 columns have no match in the right image: they must stay NaN (apart from the
    usual foreground fattening on the target's top and bottom rows, where the block straddles
    the background), while the rest of the target, at columns 53…99 (< num_disparities, so
    invalid for plain OpenCV), is matched.
    """
    tb = _texture(H, W + 2 * MARGIN, 11)
    tf = _texture(H, W + 2 * MARGIN, 12)
    left, right = _crop(tb).copy(), _crop(_shift(tb, 10.0)).copy()
    fg = np.zeros((H, W), bool)
    fg[60:180, 0:100] = True
    left[fg] = _crop(tf)[fg]
    fg_right = np.zeros((H, W), bool)
    fg_right[60:180, 0:50] = True
    right[fg_right] = _crop(_shift(tf, 50.0))[fg_right]
    left, right = _u8(left), _u8(right)
    for cfg in (MatcherConfig(), MatcherConfig(kind="bm", block_size=15)):
        disp = DisparityMatcher(cfg).compute(left, right)
        off = np.zeros_like(fg)
        off[60:180, 0:50] = True
        inner = np.zeros_like(fg)
        inner[63:177, 0:50] = True
        visible = np.zeros_like(fg)
        visible[60:180, 53:100] = True
        valid_off = float(np.isfinite(disp[off]).mean())
        dens = float(np.isfinite(disp[visible]).mean())
        good = float(np.mean(np.abs(disp[visible] - 50.0) <= 1.0))
        print(
            f"\n[{cfg.kind}] near target: off-image pixels with a value {valid_off:.4f} (inner "
            f"rows {int(np.isfinite(disp[inner]).sum())}), visible part density {dens:.3f}, "
            f"correct {good:.3f}"
        )
        assert np.all(np.isnan(disp[inner]))
        assert valid_off <= 0.02
        assert dens >= 0.95 and good >= 0.95


def _roi_agreement(m: DisparityMatcher, left, right, boxes):
    full = m.compute(left, right)
    exact, close = [], []
    for box in boxes:
        x0, y0, x1, y1 = box
        part = m.compute(left, right, roi=box)
        outside = np.ones(part.shape, bool)
        outside[y0 : y1 + 1, x0 : x1 + 1] = False
        assert np.all(np.isnan(part[outside]))
        f, p = full[y0 : y1 + 1, x0 : x1 + 1], part[y0 : y1 + 1, x0 : x1 + 1]
        exact.append(float(_same(f, p).mean()))
        close.append(float(_same(f, p, 1.0 / 16.0).mean()))
    return exact, close


def _boxes(seed: int = 5, n: int = 6) -> list[tuple[int, int, int, int]]:
    rng = np.random.default_rng(seed)
    out = [(0, 0, 79, 149), (W - 80, H - 150, W - 1, H - 1)]  # touching the image borders
    for _ in range(n):
        x0, y0 = int(rng.integers(0, W - 80)), int(rng.integers(0, H - 150))
        out.append((x0, y0, x0 + 79, y0 + 149))
    return out


@pytest.mark.parametrize(
    "cfg",
    [
        MatcherConfig(kind="bm", block_size=15),
        MatcherConfig(),
        MatcherConfig(mode="hh"),
        MatcherConfig(mode="3way"),
    ],
    ids=["bm", "sgbm", "sgbm-hh", "sgbm-3way"],
)
def test_roi_equals_full_frame(cfg):
    """ROI results vs the full frame inside 80×150 boxes at 320×240.

    BM is local (window + prefilter + left-right check), so it must agree bit for bit. SGBM
    aggregates costs along paths through the whole image; a band can only approximate that,
    so ≥ 99 % of ROI pixels must agree within 1/16 px (NaN vs value counts as disagreement).
    """
    lm, rm, _ = _motorcycle()
    scenes = [
        slanted_pair(12.0, 0.05, 0.02, seed=6)[:2],
        (
            cv2.resize(lm, (W, H), interpolation=cv2.INTER_AREA),
            cv2.resize(rm, (W, H), interpolation=cv2.INTER_AREA),
        ),
    ]
    m = DisparityMatcher(cfg)
    for name, (left, right) in zip(("synthetic", "motorcycle"), scenes, strict=True):
        exact, close = _roi_agreement(m, left, right, _boxes())
        box = (120, 45, 199, 194)
        t_full = _median_ms(lambda left=left, right=right: m.compute(left, right), 10)
        t_roi = _median_ms(
            lambda left=left, right=right, box=box: m.compute(left, right, roi=box), 10
        )
        print(
            f"\n[{cfg.kind}/{cfg.mode}] {name}: ROI == full bit-exact on min {min(exact):.4f} / "
            f"mean {np.mean(exact):.4f} of pixels, within 1/16 px min {min(close):.4f}; "
            f"full {t_full:.1f} ms, ROI {t_roi:.1f} ms (x{t_full / t_roi:.1f})"
        )
        if cfg.kind == "bm":
            assert min(exact) == 1.0
        else:
            assert min(close) >= 0.99


# --------------------------------------------------------------------------- refinement


def _refine_trials(shifts, noise: float, mask_box, seed0: int = 100):
    """For each shift: (true d, SGBM median d0, refined d, sigma)."""
    m = DisparityMatcher(MatcherConfig())
    x0, y0, x1, y1 = mask_box
    mask = np.zeros((H, W), bool)
    mask[y0 : y1 + 1, x0 : x1 + 1] = True
    out = []
    for k, d in enumerate(shifts):
        left, right = constant_pair(float(d), seed=seed0 + k, noise=noise)
        d0 = float(np.nanmedian(m.compute(left, right, roi=mask_box)[mask]))
        dr, sig = refine_disparity(left, right, mask, d0)
        out.append((float(d), d0, dr, sig))
    return np.array(out)


def test_refine_beats_the_quantised_median():
    """Region refinement: |error| ≤ 0.02 px for 24 non-integer shifts, far below the median.

    Target-sized mask (80×60 px), image noise σ = 2 grey levels. The median of SGBM's
    1/16-px values is not merely quantised (≤ 1/32 px): SGBM is pixel-locked and the median
    inherits errors of up to ~0.3 px.
    """
    shifts = np.random.default_rng(21).uniform(5.0, 45.0, 24)
    r = _refine_trials(shifts, 2.0, (120, 80, 199, 139))
    err_med = r[:, 1] - r[:, 0]
    err_ref = r[:, 2] - r[:, 0]
    rms_med, rms_ref = np.sqrt(np.mean(err_med**2)), np.sqrt(np.mean(err_ref**2))
    print(
        f"\nrefine: max|err| {np.abs(err_ref).max():.4f} px, rms {rms_ref:.4f} px; "
        f"SGBM median: max|err| {np.abs(err_med).max():.3f} px, rms {rms_med:.3f} px; "
        f"median sigma {np.median(r[:, 3]):.4f} px"
    )
    assert np.all(np.abs(err_ref) <= 0.02)
    assert np.abs(err_med).max() >= 0.1  # the quantised/pixel-locked median is far off
    assert rms_ref <= rms_med / 10.0
    assert np.all(r[:, 3] < 0.02)


def test_refine_linear_interpolation_also_within_spec():
    """The brief's linear interpolation also meets ≤ 0.02 px (its bias is ≤ ~0.012 px)."""
    rng = np.random.default_rng(22)
    mask = np.zeros((H, W), bool)
    mask[80:140, 120:200] = True
    errs = []
    for k, d in enumerate(rng.uniform(5.0, 45.0, 10)):
        left, right = constant_pair(float(d), seed=300 + k, noise=2.0)
        dr, _ = refine_disparity(
            left, right, mask, float(np.round(d * 16) / 16 + 0.1), interpolation="linear"
        )
        errs.append(dr - d)
    print(f"\nrefine (linear interpolation): max|err| {np.max(np.abs(errs)):.4f} px")
    assert np.max(np.abs(errs)) <= 0.02


def test_refine_sigma_is_a_sane_standard_error():
    """True error within 3σ in ≥ 95 % of 40 trials, and RMS(error/σ) near 1 (0.6 … 1.6).

    Noise σ = 4 grey levels, 40×30 px mask (a distant target), so noise dominates.
    """
    shifts = np.random.default_rng(23).uniform(5.0, 45.0, 40)
    r = _refine_trials(shifts, 4.0, (150, 100, 179, 139), seed0=500)
    err, sig = r[:, 2] - r[:, 0], r[:, 3]
    z = err / sig
    cover = float(np.mean(np.abs(z) <= 3.0))
    zrms = float(np.sqrt(np.mean(z**2)))
    print(
        f"\nsigma: median {np.median(sig):.4f} px, rms error {np.sqrt(np.mean(err**2)):.4f} "
        f"px, |err| <= 3 sigma in {cover:.2f} of trials, rms(err/sigma) {zrms:.2f}"
    )
    assert np.all(sig < REFINE_FAILED_SIGMA)
    assert cover >= 0.95
    assert 0.6 <= zrms <= 1.6


def test_refine_robust_to_background_in_the_mask():
    """A mask that spills 20 % onto a background at another disparity still lands on the
    target (Huber loss)."""
    tb = _texture(H, W + 2 * MARGIN, 31)
    tf = _texture(H, W + 2 * MARGIN, 32)
    d_fg, d_bg = 30.43, 12.0
    left, right = _crop(tb).copy(), _crop(_shift(tb, d_bg)).copy()
    fg = np.zeros((H, W), bool)
    fg[60:180, 150:230] = True
    left[fg] = _crop(tf)[fg]
    fg_r = np.roll(fg, -30, axis=1)
    right[fg_r] = _crop(_shift(tf, d_fg))[fg_r]
    rng = np.random.default_rng(33)
    left, right = _u8(left, 2.0, rng), _u8(right, 2.0, rng)
    mask = np.zeros((H, W), bool)
    mask[60:180, 150:250] = True  # 20 columns of background on the right
    dr, sig = refine_disparity(left, right, mask, 30.25)
    print(f"\nrobust: d {dr:.4f} (true {d_fg}), sigma {sig:.4f}")
    assert abs(dr - d_fg) <= 0.05


def test_refine_failures_return_d0_with_large_sigma():
    left, right = constant_pair(20.3, seed=40)
    mask = np.zeros((H, W), bool)
    mask[50:100, 100:160] = True
    flat = np.full((H, W), 128, np.uint8)
    assert refine_disparity(flat, flat, mask, 20.0) == (20.0, REFINE_FAILED_SIGMA)
    assert refine_disparity(left, right, np.zeros_like(mask), 20.0) == (20.0, REFINE_FAILED_SIGMA)
    d, s = refine_disparity(left, right, mask, float("nan"))
    assert math.isnan(d) and s == REFINE_FAILED_SIGMA
    edge = np.zeros_like(mask)
    edge[50:100, 0:15] = True  # every match would be off the right image
    assert refine_disparity(left, right, edge, 20.0) == (20.0, REFINE_FAILED_SIGMA)
    with pytest.raises(ValueError, match="mask"):
        refine_disparity(left, right, mask.astype(np.float32), 20.0)
    with pytest.raises(ValueError, match="mask"):
        refine_disparity(left, right, mask[:-1], 20.0)
    # an OpenCV-style 0/255 mask is the same region as the bool one
    m8 = mask.astype(np.uint8) * 255
    assert refine_disparity(left, right, m8, 20.2) == refine_disparity(left, right, mask, 20.2)


# --------------------------------------------------------------------------- Middlebury


def _score(disp: np.ndarray, gt: np.ndarray, thresh: float = 2.0) -> tuple[float, float]:
    """(bad-thresh rate over pixels with finite GT and a value, density over finite GT)."""
    gtv = np.isfinite(gt)
    v = gtv & np.isfinite(disp)
    return float(np.mean(np.abs(disp[v] - gt[v]) > thresh)), float(v.sum() / gtv.sum())


def _at_density(points: list[tuple[float, float]], target: float) -> float:
    """Bad rate at ``target`` density, interpolated along an operating curve.

    ``points`` are (bad, density) pairs with density decreasing; the curve must reach below
    ``target``.
    """
    for (b0, d0), (b1, d1) in itertools.pairwise(points):
        if d0 >= target >= d1:
            return b0 + (b1 - b0) * (d0 - target) / (d0 - d1) if d0 > d1 else b1
    raise AssertionError(f"operating curve never reaches density {target:.4f}: {points}")


def test_middlebury_motorcycle_vs_stock_sgbm():
    """Middlebury 2014 Motorcycle (quarter size, 741×500, grey) against stock OpenCV SGBM.

    Disparity range: 64 (0…63). The quarter-size ground truth spans 7.2…59.9 px; the full-size
    calib.txt says ndisp = 270, i.e. 67.5 at quarter size, but 64 already covers the whole GT
    and a smaller range means fewer ambiguous candidates.

    Metric: bad-2.0 — the fraction of pixels with |d − gt| > 2 px among those where the GT is
    finite and the method gives a value (quarter-size px; 2 px here = 8 px at full size;
    bad-1.0 is printed too) — and density, the fraction of finite-GT pixels with a value.

    Stock: ``cv2.StereoSGBM_create`` on the same grey images with the OpenCV sample's settings
    (uniquenessRatio 10, speckleWindowSize 100, disp12MaxDiff 1) over a grid: mode
    SGBM/HH/3WAY × blockSize 3/5 × P1, P2 = 8, 32·c·blockSize² with c = 1 (OpenCV's formula
    for one channel) or 3 (the sample's) × speckleRange 2/32. The best stock configuration is
    the one with the lowest bad-2.0.

    Protocol ("at equal density"): a matcher can buy a lower bad rate with a lower density
    (a stricter uniqueness ratio), so bad rates are compared at the stock's density: our
    operating curve is traced by raising the uniqueness ratio (OpenCV's confidence margin) from
    10 in steps of 5, and its bad-2.0 is interpolated at the best stock density. Asserted:

    * our default config and our Motorcycle-tuned config (3-way, block 3) have, at the best
      stock's density, a bad-2.0 rate ≤ the best stock's;
    * at uniqueness 10, our density exceeds the best stock's by ≥ 3 points — the left border
      columns the stock leaves empty — and our bad-2.0 there (x < 64) is no worse than the
      stock's overall rate;
    * with parameters identical to the best stock configuration, the same holds.
    """
    left, right, gt = _motorcycle()
    nd = 64
    grid = []
    t_stock = {}
    for mode_name, mode in (("sgbm", 0), ("hh", 1), ("3way", 2)):
        for bs in (3, 5):
            for c in (1, 3):
                for sr in (2, 32):
                    m = cv2.StereoSGBM_create(
                        0, nd, bs, P1=8 * c * bs * bs, P2=32 * c * bs * bs, disp12MaxDiff=1,
                        uniquenessRatio=10, speckleWindowSize=100, speckleRange=sr, mode=mode,
                    )  # fmt: skip
                    t0 = time.perf_counter()
                    raw = m.compute(left, right)
                    t_stock[(mode_name, bs, c, sr)] = time.perf_counter() - t0
                    d = raw.astype(np.float32) / 16.0
                    d[d < 0] = np.nan
                    grid.append((*_score(d, gt), _score(d, gt, 1.0)[0], (mode_name, bs, c, sr)))
    grid.sort()
    best_bad, best_dens, best_bad1, best_key = grid[0]
    print(
        f"\nMotorcycle, ndisp {nd}, grey. Best stock SGBM {best_key} (mode, block, c, "
        f"speckleRange): bad-2.0 {best_bad:.4f}, bad-1.0 {best_bad1:.4f}, density "
        f"{best_dens:.4f}, {1e3 * t_stock[best_key]:.0f} ms"
    )
    for bad, dens, bad1, key in grid[1:4]:
        print(f"  next stock {key}: bad-2.0 {bad:.4f}, bad-1.0 {bad1:.4f}, density {dens:.4f}")
    mode_name, bs, c, sr = best_key
    configs = {
        "default": MatcherConfig(num_disparities=nd),
        "tuned (3way, block 3)": MatcherConfig(num_disparities=nd, mode="3way", block_size=3),
        "stock-identical": MatcherConfig(
            num_disparities=nd,
            mode=mode_name,
            block_size=bs,
            p1=8 * c * bs * bs,
            p2=32 * c * bs * bs,
            speckle_range=sr,
        ),
    }
    gt_left = gt.copy()
    gt_left[:, nd:] = np.inf
    for name, cfg in configs.items():
        m = DisparityMatcher(cfg)
        t0 = time.perf_counter()
        d10 = m.compute(left, right)
        t_ours = time.perf_counter() - t0
        bad10, dens10 = _score(d10, gt)
        bad1_10 = _score(d10, gt, 1.0)[0]
        bad_left, dens_left = _score(d10, gt_left)
        curve = [(bad10, dens10)]
        u = cfg.uniqueness
        while curve[-1][1] > best_dens:
            u += 5
            assert u <= 100, "uniqueness sweep never reached the stock density"
            curve.append(
                _score(DisparityMatcher(_with(cfg, uniqueness=u)).compute(left, right), gt)
            )
        bad_eq = _at_density(curve, best_dens)
        print(
            f"  ours {name}: uniqueness 10: bad-2.0 {bad10:.4f}, bad-1.0 {bad1_10:.4f}, "
            f"density {dens10:.4f}, {1e3 * t_ours:.0f} ms; left 64 columns: density "
            f"{dens_left:.3f} (stock 0), bad-2.0 {bad_left:.4f}; at the stock density "
            f"{best_dens:.4f}: bad-2.0 {bad_eq:.4f} (uniqueness up to {u})"
        )
        assert bad_eq <= best_bad
        assert dens10 >= best_dens + 0.03
        assert bad_left <= best_bad


def _with(cfg: MatcherConfig, **changes) -> MatcherConfig:
    from dataclasses import replace

    return replace(cfg, **changes)


# --------------------------------------------------------------------------- timing (report)


def test_matcher_timing_report():
    """Median of 20 runs at 320×240 (64 disparities) and 640×480 (128), BM and SGBM.

    Printed only (machines differ); asserted: SGBM's ROI matching is faster than the full frame.
    """
    lm, rm, _ = _motorcycle()
    lines = []
    for (w, h), nd in (((320, 240), 64), ((640, 480), 128)):
        left = cv2.resize(lm, (w, h), interpolation=cv2.INTER_AREA)
        right = cv2.resize(rm, (w, h), interpolation=cv2.INTER_AREA)
        for cfg in (
            MatcherConfig(kind="bm", block_size=15, num_disparities=nd),
            MatcherConfig(num_disparities=nd),
        ):
            m = DisparityMatcher(cfg)
            t = _median_ms(lambda m=m, left=left, right=right: m.compute(left, right))
            lines.append(f"{w}x{h} ndisp {nd} {cfg.kind}: {t:.1f} ms")
            if w == 320:
                box = (120, 45, 199, 194)
                t_roi = _median_ms(
                    lambda m=m, left=left, right=right, box=box: m.compute(left, right, roi=box)
                )
                lines.append(f"  ROI 80x150: {t_roi:.1f} ms (x{t / t_roi:.1f})")
                if cfg.kind == "sgbm":  # BM's exact band is nearly full width at 320 px
                    assert t_roi < t
    print("\n" + "\n".join(lines))
