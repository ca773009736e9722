"""Vision-noise stages (perception/noise.py): image noise, latency, frame drops, jitter.

The image tests are render-free: a seeded band-limited random texture shifted by an exact
Fourier phase ramp gives a rectified pair of known constant disparity (as in test_stereo.py).
Run with ``pytest -s`` to see the numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereotrack.perception.noise import (
    NO_ESTIMATE,
    Chain,
    FrameDrops,
    ImageNoise,
    Jitter,
    Latency,
    NoiseStages,
    jpeg_roundtrip,
)
from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig, to_gray
from stereotrack.perception.stereo.refine import refine_disparity

H, W, MARGIN = 240, 320, 100
D_TRUE = 20.37  # [px]
EDGE = 70  # left columns left out: their match is off the right image (> D_TRUE + margin)


def _texture(h: int, w: int, seed: int) -> np.ndarray:
    """Periodic band-limited Gaussian texture (σ = 1 px low-pass), zero mean, unit std."""
    rng = np.random.default_rng(seed)
    ky, kx = np.fft.fftfreq(h)[:, None], np.fft.fftfreq(w)[None, :]
    spec = np.fft.fft2(rng.normal(size=(h, w)))
    spec *= np.exp(-2.0 * math.pi**2 * (kx**2 + ky**2))
    spec[:, np.abs(kx[0]) >= 0.5] = 0.0
    t = np.fft.ifft2(spec).real
    return (t - t.mean()) / t.std()


def _shift(t: np.ndarray, d: float) -> np.ndarray:
    k = np.fft.fftfreq(t.shape[1])
    return np.fft.ifft(np.fft.fft(t, axis=1) * np.exp(2j * math.pi * k * d), axis=1).real


def _rgb(a: np.ndarray) -> np.ndarray:
    g = np.clip(np.round(128.0 + 40.0 * a), 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


@pytest.fixture(scope="module")
def pair() -> tuple[np.ndarray, np.ndarray]:
    """An RGB pair of a fronto-parallel textured plane at disparity D_TRUE."""
    t = _texture(H, W + 2 * MARGIN, 0)
    return _rgb(t[:, MARGIN : MARGIN + W]), _rgb(_shift(t, D_TRUE)[:, MARGIN : MARGIN + W])


def _state(rng: np.random.Generator) -> dict:
    return rng.bit_generator.state


# --------------------------------------------------------------------------- identity
def test_all_off_is_identity_and_draws_nothing(pair):
    cfg = NoiseStages()
    assert not cfg.image_enabled
    rng = np.random.default_rng(5)
    image, out = cfg.build(rng)
    assert image is None and out == []
    # the stage itself, built directly while off: same objects, no draws
    stage_rng = np.random.default_rng(6)
    before = _state(stage_rng)
    left, right = pair
    l2, r2 = ImageNoise(cfg, stage_rng)(left, right)
    assert l2 is left and r2 is right
    assert _state(stage_rng) == before
    drops_rng = np.random.default_rng(7)
    before = _state(drops_rng)
    est = (1.0, 2.0, True)
    for stage in (Latency(0), FrameDrops(0.0, 0.0, drops_rng), Chain([])):
        assert stage(0.0, est) is est
    assert _state(drops_rng) == before


def test_build_spawns_in_fixed_order():
    """Switching latency on does not change the drop stream; the parent's stream is unused."""
    a = NoiseStages(drop_p=0.3).build(np.random.default_rng(1))[1][0]
    b = NoiseStages(drop_p=0.3, latency_frames=2, image_sigma=3.0).build(np.random.default_rng(1))
    drops_b = b[1][0]
    assert isinstance(drops_b, FrameDrops) and isinstance(b[1][1], Latency)
    est = (1.0, 0.0, True)
    assert [a(0.0, est)[2] for _ in range(200)] == [drops_b(0.0, est)[2] for _ in range(200)]
    parent = np.random.default_rng(1)
    before = _state(parent)
    NoiseStages(image_sigma=1.0, drop_p=0.1).build(parent)
    assert _state(parent) == before


# --------------------------------------------------------------------------- image noise
def test_image_sigma_raises_disparity_error(pair):
    """Per-pixel disparity error, invalid fraction and the refined region error all grow."""
    matcher = DisparityMatcher(MatcherConfig())
    rows = []
    for sigma in (0.0, 4.0, 8.0, 16.0):
        image, _ = NoiseStages(image_sigma=sigma).build(np.random.default_rng(3))
        left, right = pair if image is None else image(*pair)
        gl, gr = to_gray(left), to_gray(right)
        d = matcher.compute(gl, gr)
        mask = np.isfinite(d)
        mask[:, :EDGE] = False
        inner = d[:, EDGE:]
        valid = np.isfinite(inner)
        err = inner[valid] - D_TRUE
        d0 = float(np.median(d[mask]))
        d_ref, se = refine_disparity(gl, gr, mask, d0)
        rows.append(
            (sigma, 1.0 - valid.mean(), float(np.sqrt(np.mean(err**2))), d0 - D_TRUE, se, d_ref)
        )
    print("\nσ [grey]  invalid   rms err [px]  median err [px]  refined se [px]  refined err")
    for s, inv, rms, med, se, dr in rows:
        print(f"{s:7.1f}  {inv:8.4f}  {rms:12.4f}  {med:15.4f}  {se:15.5f}  {dr - D_TRUE:+.4f}")
    inv, rms, se = (np.array([r[i] for r in rows]) for i in (1, 2, 4))
    assert np.all(np.diff(rms) > 0), rms
    assert np.all(np.diff(inv) >= 0) and inv[-1] > inv[0], inv
    assert np.all(np.diff(se) > 0), se
    assert rms[-1] > 1.05 * rms[0]
    assert se[-1] > 10 * se[0]
    assert all(abs(r[3]) < 0.5 for r in rows)  # still the right match


def _gradient_energy(img: np.ndarray) -> float:
    g = to_gray(img).astype(float)
    return float(np.mean(np.diff(g, axis=0) ** 2) + np.mean(np.diff(g, axis=1) ** 2))


def test_blur_reduces_texture(pair):
    left, right = pair
    e0 = _gradient_energy(left)
    energies = []
    for sigma in (0.5, 1.0, 2.0):
        image, _ = NoiseStages(blur_sigma=sigma).build(np.random.default_rng(0))
        bl, br = image(left, right)
        energies.append(_gradient_energy(bl))
        assert _gradient_energy(br) < _gradient_energy(right)
        assert bl.shape == left.shape and bl.dtype == np.uint8
        assert abs(float(bl.mean()) - float(left.mean())) < 1.0  # blur keeps the mean
    assert e0 > energies[0] > energies[1] > energies[2]
    assert energies[2] < 0.5 * e0


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return 10.0 * math.log10(255.0**2 / mse)


def test_jpeg_changes_image_with_plausible_psnr(pair):
    left, right = pair
    image, _ = NoiseStages(jpeg_quality=10).build(np.random.default_rng(0))
    jl, jr = image(left, right)
    assert jl.shape == left.shape and jl.dtype == np.uint8
    assert not np.array_equal(jl, left) and not np.array_equal(jr, right)
    p10 = _psnr(jl, left)
    p90 = _psnr(jpeg_roundtrip(left, 90), left)
    print(f"\nJPEG PSNR: q10 {p10:.1f} dB, q90 {p90:.1f} dB")
    assert 20.0 < p10 < 35.0
    assert p90 > p10 + 5.0
    # grey images too
    g = to_gray(left)
    assert jpeg_roundtrip(g, 10).shape == g.shape


def test_photometric_response_exact():
    """c·255·(I/255)^γ + b, rounded and clipped, per camera."""
    values = np.array([0, 10, 64, 128, 200, 255], dtype=np.uint8)
    img = np.repeat(np.tile(values, (4, 1))[..., None], 3, axis=2)
    cfg = NoiseStages(brightness=(10.0, -5.0), contrast=(1.2, 0.8), gamma=(0.5, 2.2))
    rng = np.random.default_rng(0)
    before = _state(rng)
    left, right = ImageNoise(cfg, rng)(img, img)
    assert _state(rng) == before  # no noise stage: nothing drawn
    for out, c, g, b in ((left, 1.2, 0.5, 10.0), (right, 0.8, 2.2, -5.0)):
        expect = np.clip(np.rint(c * 255.0 * (values / 255.0) ** g + b), 0, 255)
        np.testing.assert_array_equal(out[0, :, 0], expect.astype(np.uint8))
        np.testing.assert_array_equal(out[..., 1], out[..., 0])
    # 128 through the left response: 1.2·255·√(128/255) + 10 = 226.8 → 227
    assert left[0, 3, 0] == 227
    # a scalar applies to both cameras; only the right camera changed → the left is a copy
    one = NoiseStages(contrast=(1.0, 0.5))
    l2, r2 = ImageNoise(one, rng)(img, img)
    np.testing.assert_array_equal(l2, img)
    assert r2[0, 3, 0] == 64
    assert NoiseStages(gamma=2.0).gamma == (2.0, 2.0)


def test_shot_noise_variance_scales_with_intensity():
    """σ² = g·I: at g = 2, I = 50 → σ² 100, I = 200 → σ² 400 (± 5 %)."""
    g = 2.0
    image, _ = NoiseStages(shot_gain=g).build(np.random.default_rng(9))
    for level in (50, 200):
        flat = np.full((200, 200, 3), level, np.uint8)
        out, _ = image(flat, flat)
        var = float(np.var(out.astype(float)))
        assert abs(var - g * level) < 0.05 * g * level + 1.0 / 12, (level, var)


def test_image_sigma_is_the_grey_level_sigma():
    image, _ = NoiseStages(image_sigma=8.0).build(np.random.default_rng(2))
    flat = np.full((200, 200, 3), 128, np.uint8)
    left, right = image(flat, flat)
    for out in (left, right):
        assert abs(float(np.std(out.astype(float))) - 8.0) < 0.2
    assert not np.array_equal(left, right)  # independent per camera


def test_image_noise_deterministic_per_seed(pair):
    cfg = NoiseStages(
        image_sigma=4.0, shot_gain=0.5, blur_sigma=0.7, gamma=(1.1, 0.9), jpeg_quality=50
    )
    a = cfg.build(np.random.default_rng(11))[0](*pair)
    b = cfg.build(np.random.default_rng(11))[0](*pair)
    c = cfg.build(np.random.default_rng(12))[0](*pair)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not any(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


# --------------------------------------------------------------------------- timing faults
def test_latency_delays_by_exactly_n_frames():
    for n in (1, 3):
        lat = Latency(n)
        stream = [(float(k), -float(k), k % 4 != 2) for k in range(20)]
        out = [lat(k / 10.0, est) for k, est in enumerate(stream)]
        assert all(o is NO_ESTIMATE for o in out[:n])
        assert out[n:] == stream[: len(stream) - n]
        lat.reset()
        assert lat(0.0, stream[0]) is NO_ESTIMATE


def _runs(dropped: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True."""
    x = np.concatenate([[0], dropped.astype(int), [0]])
    starts, ends = np.flatnonzero(np.diff(x) == 1), np.flatnonzero(np.diff(x) == -1)
    return ends - starts


def _drop_pattern(p: float, stay: float, seed: int, n: int = 10_000) -> np.ndarray:
    drops = FrameDrops(p, stay, np.random.default_rng(seed))
    est = (1.0, 0.0, True)
    pattern = np.array([not drops(k / 10.0, est)[2] for k in range(n)])
    assert drops.frames == n and drops.dropped == int(pattern.sum())
    return pattern


@pytest.mark.parametrize("p", [0.05, 0.2, 0.5])
def test_independent_drops_rate(p):
    n = 10_000
    dropped = _drop_pattern(p, 0.0, seed=4, n=n)
    valid_fraction = 1.0 - dropped.mean()
    assert abs(valid_fraction - (1.0 - p)) < 4.0 * math.sqrt(p * (1 - p) / n)
    # independent: mean run length 1/(1 − p)
    assert abs(_runs(dropped).mean() - 1.0 / (1.0 - p)) < 0.15 / (1.0 - p)


def test_burst_drops_keep_rate_lengthen_runs():
    p, n = 0.2, 10_000
    iid = _drop_pattern(p, 0.0, seed=8, n=n)
    for stay in (0.5, 0.8):
        burst = _drop_pattern(p, stay, seed=8, n=n)
        runs = _runs(burst)
        # Markov-correlated: the rate's standard error grows by √((1+ρ)/(1−ρ)), ρ = lag-1
        # correlation = (stay − p)/(1 − p)
        rho = (stay - p) / (1 - p)
        se = math.sqrt(p * (1 - p) / n * (1 + rho) / (1 - rho))
        print(f"\nstay {stay}: drop rate {burst.mean():.4f}, mean run {runs.mean():.3f}")
        assert abs(burst.mean() - p) < 4.0 * se
        assert abs(runs.mean() - 1.0 / (1.0 - stay)) < 0.15 / (1.0 - stay)
        assert runs.mean() > 1.5 * _runs(iid).mean()


def test_drops_deterministic_per_seed():
    a, b = _drop_pattern(0.3, 0.6, 21, 500), _drop_pattern(0.3, 0.6, 21, 500)
    c = _drop_pattern(0.3, 0.6, 22, 500)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_chain_order_and_validation():
    drops = FrameDrops(0.5, 0.0, np.random.default_rng(0))
    chain = Chain([drops, Latency(2)])
    stream = [(float(k), 0.0, True) for k in range(50)]
    out = [chain(0.0, e) for e in stream]
    ref = FrameDrops(0.5, 0.0, np.random.default_rng(0))
    expect = [NO_ESTIMATE, NO_ESTIMATE] + [ref(0.0, e) for e in stream[:-2]]
    assert out == expect  # NO_ESTIMATE is one object, so its NaNs compare equal in tuples
    with pytest.raises(ValueError):
        FrameDrops(1.0)
    with pytest.raises(ValueError):
        FrameDrops(0.9, 0.1, np.random.default_rng(0))  # rate unreachable with short bursts
    with pytest.raises(ValueError):
        NoiseStages(image_sigma=-1.0)
    with pytest.raises(ValueError):
        NoiseStages(jpeg_quality=101)
    with pytest.raises(ValueError):
        NoiseStages(latency_frames=-1)


# --------------------------------------------------------------------------- jitter
def _jitter_mean_age(j: float) -> float:
    """E[A] = Σ_a P(A ≥ a), P(A ≥ a) = ∏_{i=1..a} max(0, 1 − i/J) (the Jitter docstring)."""
    total, p, a = 0.0, 1.0, 1
    while True:
        p *= max(0.0, 1.0 - a / j)
        if p == 0.0:
            return total
        total += p
        a += 1


@pytest.mark.parametrize("j", [0.5, 1.0, 2.0, 3.0, 6.5])
def test_jitter_age_distribution(j):
    """The age of what is delivered has the closed-form mean, never exceeds ⌊J⌋, frames come
    out in capture order, and a stale delivery repeats the previous one exactly."""
    n = 20_000
    stage = Jitter(j, np.random.default_rng(5))
    ages, last_index = [], -1
    for k in range(n):
        out = stage(k / 30.0, (float(k), 0.0, True))
        if out is NO_ESTIMATE:
            assert last_index == -1
            continue
        index = int(out[0])
        assert index >= last_index  # capture order, never backwards
        last_index = index
        ages.append(k - index)
    assert stage.deliveries == len(ages) and stage.age_sum == sum(ages)
    ages = np.array(ages[50:])  # away from the start
    assert ages.max() <= math.floor(j)
    expected = _jitter_mean_age(j)
    sd = ages.std() / math.sqrt(len(ages))  # successive ages are correlated: 8 σ
    print(f"\nJ={j}: mean age {ages.mean():.4f}, closed form {expected:.4f}")
    assert abs(ages.mean() - expected) <= 8 * sd + 1e-12


def test_jitter_off_is_identity_and_deterministic():
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    est = (1.0, 2.0, True)
    assert Jitter(0.0, rng)(0.0, est) is est
    assert rng.bit_generator.state == before
    with pytest.raises(ValueError, match="jitter_frames"):
        Jitter(-1.0, rng)
    stage_a, stage_b = Jitter(2.5, np.random.default_rng(9)), Jitter(2.5, np.random.default_rng(9))
    seq_a = [stage_a(0.0, (float(k), 0.0, True)) for k in range(300)]
    seq_b = [stage_b(0.0, (float(k), 0.0, True)) for k in range(300)]
    assert seq_a == seq_b
    stage_c = Jitter(2.5, np.random.default_rng(10))
    assert [stage_c(0.0, (float(k), 0.0, True)) for k in range(300)] != seq_a


def test_jitter_stream_independent_of_other_stages():
    """Switching drops on does not change the jitter stream (fixed spawn order)."""
    only = NoiseStages(jitter_frames=2.0).build(np.random.default_rng(4))[1]
    both = NoiseStages(jitter_frames=2.0, drop_p=0.2).build(np.random.default_rng(4))[1]
    assert isinstance(only[0], Jitter) and isinstance(both[-1], Jitter)
    est = [(float(k), 0.0, True) for k in range(400)]
    assert [only[0](0.0, e) for e in est] == [both[-1](0.0, e) for e in est]
