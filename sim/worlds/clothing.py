"""What a simulated person wears: shirt, trousers, skin, hair and shoe colours and a shirt
pattern, drawn from a run's generator or fixed by the scenario, and the texture atlas that
dresses a :mod:`.humanoid` body.

Colours are drawn from palettes of everyday clothing (many greys, blacks, whites, blues and
denims, fewer reds, greens, browns, pinks…) with a jitter in hue, saturation and value, so no
fixed hue identifies anyone: a colour detector tuned on one person finds others in the same
colours, and the target may wear grey on a grey floor. Skin tones span light to dark.

The cloth is not flat colour: the atlas has low-frequency fold shading and a finer weave, both
a few texels (millimetres to centimetres) wide, so that block matching finds disparity on a
plain shirt at close range, as it does on real cloth; the pattern (stripes, checks, a print
on the chest) adds stronger texture. The features are a centimetre or more wide because
TinyRenderer samples textures at the nearest texel without mipmaps: finer detail would alias
into per-pixel noise that differs between the left and right images.

Randomness: :func:`draw_clothing` draws every field from the generator in a fixed order and
then substitutes the fixed ones, so fixing one field leaves the draws of the others unchanged.
The drawn ``pattern_seed`` (stripe phase, print graphic) belongs to the garment and is copied
to a look-alike; ``fold_seed`` (the fold shading) is the wearer's own.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, replace
from typing import Annotated, Literal

import cv2
import numpy as np
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.sim.output.files import write_image
from stereotrack.sim.params import PARAMS

Pattern = Literal["plain", "stripes", "checks", "print"]
Sleeves = Literal["long", "short"]
Unit = Annotated[StrictFloat, Field(ge=0.0, le=1.0)]
RGB = tuple[Unit, Unit, Unit]


ATLAS_SIZE = 256  # px, square
# Atlas rectangles (u0, v0, u1, v1); v = 1 is the image's top row (see meshes). The shirt gets
# the most texels: it is the largest, most textured and most seen garment.
SHIRT = (0.0, 0.5625, 1.0, 1.0)
TROUSERS = (0.0, 0.1875, 1.0, 0.5625)
SKIN = (0.0, 0.0, 0.25, 0.1875)
FACE = (0.25, 0.0, 0.5, 0.1875)
HAIR = (0.5, 0.0, 0.75, 0.1875)
SHOES = (0.75, 0.0, 1.0, 0.1875)
# what the shirt region spans on a body (the humanoid's uv layout keeps to it): metres of
# torso circumference along u and of torso height along v, so patterns come out to scale
SHIRT_ROUND = 0.85  # m
SHIRT_HEIGHT = 0.6  # m

# (name, weight, rgb): weights are how common the colour is among everyday clothes
SHIRT_PALETTE = (
    ("white", 10, (0.92, 0.92, 0.90)),
    ("light grey", 8, (0.72, 0.72, 0.72)),
    ("grey", 8, (0.48, 0.48, 0.50)),
    ("charcoal", 7, (0.22, 0.22, 0.24)),
    ("black", 10, (0.06, 0.06, 0.07)),
    ("navy", 8, (0.10, 0.14, 0.32)),
    ("blue", 6, (0.18, 0.32, 0.65)),
    ("light blue", 6, (0.58, 0.70, 0.86)),
    ("red", 4, (0.72, 0.10, 0.12)),
    ("burgundy", 3, (0.42, 0.08, 0.14)),
    ("dark green", 3, (0.10, 0.30, 0.18)),
    ("olive", 3, (0.38, 0.38, 0.18)),
    ("beige", 4, (0.80, 0.72, 0.58)),
    ("brown", 3, (0.40, 0.26, 0.16)),
    ("mustard", 2, (0.78, 0.62, 0.16)),
    ("pink", 2, (0.90, 0.60, 0.68)),
    ("purple", 2, (0.36, 0.20, 0.48)),
    ("teal", 2, (0.08, 0.42, 0.44)),
    ("orange", 1, (0.90, 0.45, 0.12)),
)
TROUSER_PALETTE = (
    ("indigo denim", 12, (0.13, 0.18, 0.33)),
    ("light denim", 6, (0.40, 0.50, 0.66)),
    ("black", 10, (0.07, 0.07, 0.08)),
    ("charcoal", 6, (0.22, 0.22, 0.24)),
    ("grey", 5, (0.45, 0.45, 0.47)),
    ("khaki", 5, (0.66, 0.58, 0.42)),
    ("navy", 5, (0.11, 0.13, 0.25)),
    ("brown", 3, (0.35, 0.24, 0.15)),
    ("olive", 2, (0.32, 0.32, 0.20)),
    ("beige", 2, (0.82, 0.76, 0.64)),
    ("white", 1, (0.88, 0.88, 0.86)),
)
SHOE_PALETTE = (
    ("black", 10, (0.06, 0.06, 0.06)),
    ("white", 7, (0.90, 0.90, 0.90)),
    ("brown", 5, (0.30, 0.18, 0.10)),
    ("grey", 4, (0.45, 0.45, 0.47)),
    ("navy", 2, (0.12, 0.14, 0.28)),
    ("red", 1, (0.70, 0.12, 0.12)),
)
HAIR_PALETTE = (
    ("black", 10, (0.05, 0.04, 0.04)),
    ("dark brown", 10, (0.18, 0.11, 0.07)),
    ("brown", 6, (0.33, 0.21, 0.12)),
    ("light brown", 3, (0.52, 0.38, 0.24)),
    ("blond", 3, (0.78, 0.64, 0.42)),
    ("red", 1, (0.55, 0.24, 0.11)),
    ("grey", 3, (0.55, 0.55, 0.55)),
    ("white", 1, (0.86, 0.86, 0.84)),
)
# light to dark; a tone is drawn uniformly along this scale and interpolated
SKIN_TONES = (
    (0.96, 0.82, 0.71),
    (0.92, 0.73, 0.60),
    (0.83, 0.62, 0.47),
    (0.70, 0.50, 0.35),
    (0.52, 0.35, 0.23),
    (0.35, 0.23, 0.15),
)
PATTERNS: tuple[tuple[Pattern, float], ...] = (
    ("plain", 0.45),
    ("stripes", 0.2),
    ("checks", 0.15),
    ("print", 0.2),
)


@params_dataclass(frozen=True, config=PARAMS)
class ClothingParams:
    """What a person wears (``[scene.human.clothing]``, ``[scene.people.clothing]``): any field
    left unset is drawn from the run's generator (everyday palettes, see the module); a set one
    is used as given. Colours are sRGB [r, g, b] in [0, 1]."""

    shirt: RGB | None = Field(None, description="[sRGB 0–1] shirt (and sleeve) colour")
    trousers: RGB | None = Field(None, description="[sRGB 0–1] trouser colour")
    skin: RGB | None = Field(None, description="[sRGB 0–1] skin tone")
    hair: RGB | None = Field(None, description="[sRGB 0–1] hair colour")
    shoes: RGB | None = Field(None, description="[sRGB 0–1] shoe colour")
    pattern: Pattern | None = Field(None, description="[-] shirt pattern")
    pattern_color: RGB | None = Field(
        None, description="[sRGB 0–1] the pattern's second colour (stripes, checks, print)"
    )
    sleeves: Sleeves | None = Field(None, description="[-] long or short shirt sleeves")


@dataclass(frozen=True)
class Clothing:
    """One person's clothing, every field resolved: colours (sRGB, 0–1), the shirt pattern
    and its second colour, sleeves, the pattern's scale [m] (stripe period or check size),
    ``pattern_seed`` (the pattern's phase and print graphic: the garment's) and ``fold_seed``
    (the fold shading: the wearer's)."""

    shirt: tuple[float, float, float]
    trousers: tuple[float, float, float]
    skin: tuple[float, float, float]
    hair: tuple[float, float, float]
    shoes: tuple[float, float, float]
    pattern: Pattern
    pattern_color: tuple[float, float, float]
    sleeves: Sleeves
    pattern_scale: float
    pattern_seed: int
    fold_seed: int

    def worn_by_another(self, rng: np.random.Generator) -> Clothing:
        """The same garments on someone else (a look-alike): colours, pattern and print
        copied, the fold shading drawn afresh from ``rng``."""
        return replace(self, fold_seed=int(rng.integers(2**62)))


def _pick(palette, u: float) -> tuple[float, float, float]:
    weights = np.array([w for _, w, _ in palette], float)
    k = int(np.searchsorted(np.cumsum(weights) / weights.sum(), u, side="right"))
    return palette[min(k, len(palette) - 1)][2]


def _jitter(rgb, du: np.ndarray, amount: float = 1.0) -> tuple[float, float, float]:
    """Vary a palette colour: hue ±0.02 turns, saturation ±15 %, value ±12 % (× amount)."""
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    h = (h + amount * 0.04 * (du[0] - 0.5)) % 1.0
    s = float(np.clip(s * (1.0 + amount * 0.3 * (du[1] - 0.5)), 0.0, 1.0))
    v = float(np.clip(v * (1.0 + amount * 0.24 * (du[2] - 0.5)), 0.0, 1.0))
    return tuple(round(float(c), 4) for c in colorsys.hsv_to_rgb(h, s, v))


def draw_clothing(params: ClothingParams, rng: np.random.Generator) -> Clothing:
    """Draw a person's clothing: every field from ``rng`` (one fixed sequence of draws), then
    the fields ``params`` fixes replace the drawn ones."""
    u = rng.random(20)
    seeds = rng.integers(2**62, size=2)
    shirt = _jitter(_pick(SHIRT_PALETTE, u[0]), u[1:4])
    trousers = _jitter(_pick(TROUSER_PALETTE, u[4]), u[5:8])
    tone = u[8] * (len(SKIN_TONES) - 1)
    k = min(int(tone), len(SKIN_TONES) - 2)
    a = tone - k
    skin = tuple(
        round(float((1 - a) * c0 + a * c1), 4)
        for c0, c1 in zip(SKIN_TONES[k], SKIN_TONES[k + 1], strict=True)
    )
    hair = _jitter(_pick(HAIR_PALETTE, u[9]), u[10:13], 0.5)
    shoes = _jitter(_pick(SHOE_PALETTE, u[13]), u[14:17], 0.5)
    names = [n for n, _ in PATTERNS]
    cum = np.cumsum([w for _, w in PATTERNS])
    pattern = names[min(int(np.searchsorted(cum / cum[-1], u[17], side="right")), 3)]
    # the second colour: another palette colour, far enough from the shirt's to be seen
    second = shirt
    for j in range(8):
        cand = _pick(SHIRT_PALETTE, (u[18] + 0.37 * j) % 1.0)
        if sum(abs(x - y) for x, y in zip(cand, shirt, strict=True)) > 0.45:
            second = cand
            break
    sleeves: Sleeves = "long" if u[19] < 0.6 else "short"
    scale = float(0.02 + 0.06 * ((u[18] * 7.31) % 1.0))  # stripe period / check size 2–8 cm
    drawn = Clothing(
        shirt,
        trousers,
        skin,
        hair,
        shoes,
        pattern,
        second,
        sleeves,
        round(scale, 4),
        int(seeds[0]),
        int(seeds[1]),
    )
    fixed = {k: v for k, v in vars(params).items() if v is not None}
    return replace(drawn, **{k: tuple(v) if isinstance(v, tuple) else v for k, v in fixed.items()})


# ---------------------------------------------------------------------- the texture atlas
def _smooth_noise(rng: np.random.Generator, shape, sigma: float) -> np.ndarray:
    """Zero-mean, unit-std noise low-passed with a Gaussian of ``sigma`` texels, wrapping
    horizontally (the atlas's u runs round the body)."""
    h, w = shape
    pad = int(3 * sigma) + 1
    n = rng.standard_normal((h + 2 * pad, w + 2 * pad)).astype(np.float32)
    n[:, :pad] = n[:, w : w + pad]
    n[:, -pad:] = n[:, pad : 2 * pad]
    n = cv2.GaussianBlur(n, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)[pad:-pad, pad:-pad]
    return (n - n.mean()) / (n.std() + 1e-9)


def _cloth(rgb, h: int, w: int, rng: np.random.Generator, folds: float, weave: float):
    """A cloth panel: colour × (1 + fold shading + weave), (h, w, 3) float in [0, 1]."""
    shade = 1.0 + folds * _smooth_noise(rng, (h, w), 6.0) + weave * _smooth_noise(rng, (h, w), 1.2)
    # dark cloth needs a lift for its texture to survive 8-bit rendering: add, not only scale
    base = np.asarray(rgb, np.float32)
    lift = 0.05 * (_smooth_noise(rng, (h, w), 3.0))[..., None]
    return np.clip(base[None, None, :] * shade[..., None] + lift, 0.0, 1.0)


def _shirt_panel(c: Clothing, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """The shirt region: pattern of the garment (pattern_seed) under the wearer's folds."""
    prng = np.random.default_rng(c.pattern_seed)
    base = np.asarray(c.shirt, np.float32)
    second = np.asarray(c.pattern_color, np.float32)
    per_m_u, per_m_v = w / SHIRT_ROUND, h / SHIRT_HEIGHT  # texels per metre round, up
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    mix = np.zeros((h, w), np.float32)
    if c.pattern == "stripes":
        period = c.pattern_scale * per_m_v
        phase = prng.random() * period
        duty = 0.3 + 0.4 * prng.random()
        mix = (((yy + phase) % period) < duty * period).astype(np.float32)
    elif c.pattern == "checks":
        period_u, period_v = c.pattern_scale * per_m_u * 2, c.pattern_scale * per_m_v * 2
        pu, pv = prng.random(2)
        a = (((xx / period_u + pu) % 1.0) < 0.5).astype(np.float32)
        b = (((yy / period_v + pv) % 1.0) < 0.5).astype(np.float32)
        thin = ((((xx / period_u + pu) * 4) % 1.0) < 0.12) | (
            (((yy / period_v + pv) * 4) % 1.0) < 0.12
        )
        mix = np.clip(0.5 * a + 0.5 * b + 0.3 * thin, 0.0, 1.0)
    elif c.pattern == "print":
        # a graphic on the chest: a few shapes at the front (u = 0.5), 12–20 cm across
        cx, cy = 0.5 * w, h * (0.55 + 0.15 * prng.random())
        size = (0.12 + 0.08 * prng.random()) * per_m_u
        img = np.zeros((h, w), np.uint8)
        for _ in range(int(prng.integers(3, 7))):
            x = int(cx + (prng.random() - 0.5) * size)
            y = int(cy + (prng.random() - 0.5) * size * per_m_v / per_m_u)
            r = int(max(2, size * (0.1 + 0.25 * prng.random())))
            if prng.random() < 0.5:
                cv2.circle(img, (x, y), r, 255, -1)
            else:
                cv2.rectangle(img, (x - r, y - r // 2), (x + r, y + r // 2), 255, -1)
        if prng.random() < 0.6:  # a line of "lettering" under it
            y = int(cy + 0.7 * size * per_m_v / per_m_u)
            for k in range(int(prng.integers(3, 8))):
                x = int(cx - 0.5 * size + k * size / 6)
                cv2.rectangle(img, (x, y), (x + int(size / 9), y + max(2, int(size / 8))), 255, -1)
        mix = img.astype(np.float32) / 255.0
    colour = base[None, None, :] * (1 - mix[..., None]) + second[None, None, :] * mix[..., None]
    shade = 1.0 + 0.12 * _smooth_noise(rng, (h, w), 6.0) + 0.06 * _smooth_noise(rng, (h, w), 1.2)
    lift = 0.05 * _smooth_noise(rng, (h, w), 3.0)[..., None]
    return np.clip(colour * shade[..., None] + lift, 0.0, 1.0)


def _face_panel(c: Clothing, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """The head's skin unwrapped (u round from the back, v up from the chin pole) with eyes,
    brows and a mouth at the front (u = 0.5)."""
    panel = _cloth(c.skin, h, w, rng, 0.04, 0.02)
    dark = np.asarray(c.skin, np.float32) * 0.35
    img = np.zeros((h, w), np.uint8)
    row = lambda v: round((1.0 - v) * (h - 1))  # noqa: E731
    col = lambda u: round(u * (w - 1))  # noqa: E731
    for side in (-1, 1):
        cv2.circle(img, (col(0.5 + side * 0.055), row(0.60)), 1, 255, -1)  # eyes
        cv2.line(
            img, (col(0.5 + side * 0.03), row(0.66)), (col(0.5 + side * 0.09), row(0.66)), 160, 1
        )
    cv2.line(img, (col(0.47), row(0.36)), (col(0.53), row(0.36)), 200, 1)  # mouth
    m = img.astype(np.float32)[..., None] / 255.0
    hair = np.asarray(c.hair, np.float32)
    brows = (img == 160)[..., None]
    return panel * (1 - m) + np.where(brows, hair[None, None, :], dark[None, None, :]) * m


def clothing_atlas(c: Clothing) -> np.ndarray:
    """The (ATLAS_SIZE, ATLAS_SIZE, 3) uint8 RGB texture atlas of ``c``: regions
    :data:`SHIRT`, :data:`TROUSERS`, :data:`SKIN`, :data:`FACE`, :data:`HAIR`, :data:`SHOES`."""
    n = ATLAS_SIZE
    rng = np.random.default_rng(c.fold_seed)
    out = np.zeros((n, n, 3), np.float32)

    def region(rect):
        u0, v0, u1, v1 = rect
        return slice(round((1 - v1) * n), round((1 - v0) * n)), slice(round(u0 * n), round(u1 * n))

    def size(rect):
        r, cc = region(rect)
        return r.stop - r.start, cc.stop - cc.start

    out[region(SHIRT)] = _shirt_panel(c, *size(SHIRT), rng)
    denim = 0.10 if sum(c.trousers) < 1.4 and c.trousers[2] > c.trousers[0] else 0.06
    out[region(TROUSERS)] = _cloth(c.trousers, *size(TROUSERS), rng, 0.12, denim)
    out[region(SKIN)] = _cloth(c.skin, *size(SKIN), rng, 0.04, 0.02)
    out[region(FACE)] = _face_panel(c, *size(FACE), rng)
    out[region(HAIR)] = _cloth(c.hair, *size(HAIR), rng, 0.15, 0.12)
    out[region(SHOES)] = _cloth(c.shoes, *size(SHOES), rng, 0.06, 0.04)
    return (out * 255.0 + 0.5).astype(np.uint8)


def write_atlas(c: Clothing, path) -> None:
    """Write :func:`clothing_atlas` of ``c`` as a PNG (for ``p.loadTexture``)."""
    write_image(path, cv2.cvtColor(clothing_atlas(c), cv2.COLOR_RGB2BGR))
