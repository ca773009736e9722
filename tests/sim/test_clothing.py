"""Clothing: drawn from the run's generator (same seed, same clothes and pixels), fixed fields
respected, realistic colours, and cloth that block matching finds disparity on."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np
import pydantic
import pytest

from stereotrack.sim.worlds.clothing import (
    SHIRT,
    ClothingParams,
    clothing_atlas,
    draw_clothing,
)
from stereotrack.sim.worlds.people import PersonParams
from stereotrack.sim.worlds.targets import PolylinePath


def plain_shirt(colour) -> ClothingParams:
    return ClothingParams(shirt=colour, pattern="plain", sleeves="long")


STANDING = PolylinePath(
    waypoints=[(1.8, 0.0), (2.8, 0.0)], speed=1.0, pauses=[60.0, 0.0], loop=False
)


def _region(img: np.ndarray, rect) -> np.ndarray:
    n = img.shape[0]
    u0, v0, u1, v1 = rect
    return img[round((1 - v1) * n) : round((1 - v0) * n), round(u0 * n) : round(u1 * n)]


def test_the_same_seed_gives_the_same_clothes_and_other_seeds_others():
    a = draw_clothing(ClothingParams(), np.random.default_rng(7))
    b = draw_clothing(ClothingParams(), np.random.default_rng(7))
    assert a == b
    assert np.array_equal(clothing_atlas(a), clothing_atlas(b))
    drawn = [draw_clothing(ClothingParams(), np.random.default_rng(s)) for s in range(30)]
    assert len({c.shirt for c in drawn}) == 30
    assert len({c.pattern for c in drawn}) == 4 and len({c.sleeves for c in drawn}) == 2
    assert not np.array_equal(clothing_atlas(drawn[0]), clothing_atlas(drawn[1]))


def test_fixed_fields_are_used_and_leave_the_others_as_drawn():
    free = draw_clothing(ClothingParams(), np.random.default_rng(3))
    fixed = draw_clothing(
        ClothingParams(shirt=(0.1, 0.6, 0.2), pattern="stripes", sleeves="short"),
        np.random.default_rng(3),
    )
    assert fixed.shirt == (0.1, 0.6, 0.2) and fixed.pattern == "stripes"
    assert fixed.sleeves == "short"
    assert (fixed.trousers, fixed.skin, fixed.hair, fixed.shoes) == (
        free.trousers, free.skin, free.hair, free.shoes,
    )  # fmt: skip
    plain = draw_clothing(ClothingParams(shirt=(0.1, 0.6, 0.2), pattern="plain"),
                          np.random.default_rng(3))  # fmt: skip
    shirt = _region(clothing_atlas(plain), SHIRT).reshape(-1, 3).mean(axis=0) / 255.0
    assert shirt == pytest.approx([0.1, 0.6, 0.2], abs=0.05)  # folds shade, not recolour


def test_bad_clothing_is_refused():
    with pytest.raises(pydantic.ValidationError):
        ClothingParams(shirt=(1.2, 0.0, 0.0))
    with pytest.raises(pydantic.ValidationError):
        ClothingParams(pattern="polka")
    with pytest.raises(pydantic.ValidationError):
        ClothingParams(hat=(0.0, 0.0, 0.0))
    with pytest.raises(pydantic.ValidationError):
        ClothingParams(shirt=(float("nan"), 0.0, 0.0))


def test_colours_are_everyday_and_no_hue_stands_out():
    shirts = [draw_clothing(ClothingParams(), np.random.default_rng(s)).shirt for s in range(400)]
    hsv = np.array([colorsys.rgb_to_hsv(*c) for c in shirts])
    neutral = (hsv[:, 1] < 0.2) | (hsv[:, 2] < 0.15)
    assert neutral.mean() > 0.35  # greys, blacks and whites are the commonest
    coloured = hsv[~neutral]
    hue = coloured[:, 0] * 360.0
    assert ((hue > 200) & (hue < 250)).mean() > 0.2  # blues
    assert ((hue < 12) | (hue > 340)).any()  # reds
    counts, _ = np.histogram(hue, bins=12, range=(0, 360))
    assert counts.max() < 0.45 * len(hue)
    # the old proxy's orange (hue 15°, saturated) is rare, but someone may wear it
    orange = (np.abs(hue - 20) < 12) & (coloured[:, 1] > 0.6)
    assert orange.mean() < 0.1


def test_a_look_alike_wears_the_same_clothes_with_its_own_folds():
    rng = np.random.default_rng(5)
    a = draw_clothing(ClothingParams(), rng)
    b = a.worn_by_another(rng)
    assert (b.shirt, b.trousers, b.pattern, b.pattern_color, b.pattern_seed) == (
        a.shirt, a.trousers, a.pattern, a.pattern_color, a.pattern_seed,
    )  # fmt: skip
    assert b.fold_seed != a.fold_seed
    sa, sb = _region(clothing_atlas(a), SHIRT), _region(clothing_atlas(b), SHIRT)
    assert not np.array_equal(sa, sb)
    assert np.abs(sa.reshape(-1, 3).mean(0) - sb.reshape(-1, 3).mean(0)).max() < 4.0


def test_the_same_seed_renders_the_same_pixels(people_world):
    def render(seed):
        w = people_world(STANDING, humanoid=PersonParams(height=1.7), seed=seed)
        try:
            return w.render_stereo().left
        finally:
            w.close()

    a, b, c = render(11), render(11), render(12)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("colour", [(0.06, 0.06, 0.07), (0.92, 0.92, 0.9), (0.48, 0.48, 0.5)],
                         ids=["black", "white", "grey"])  # fmt: skip
def test_block_matching_finds_disparity_on_a_plain_shirt(colour, people_world):
    """A plain shirt (the least textured garment) 1.8 m ahead: block matching (OpenCV StereoBM,
    whose texture threshold rejects flat windows) gives a disparity on most shirt pixels, and
    it agrees with the depth buffer's. Flat-coloured cloth fails this."""
    from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig

    clothes = PersonParams(height=1.7, clothing=plain_shirt(colour))
    w = people_world(STANDING, humanoid=clothes, start=(0.0, 0.0, 0.0))
    try:
        fr = w.render_stereo()
        rig = w.rig
    finally:
        w.close()
    disp = DisparityMatcher(MatcherConfig(kind="bm")).compute(fr.left, fr.right)
    h, wd = fr.depth.shape
    v, u = np.mgrid[0:h, 0:wd]
    z = np.where(np.isfinite(fr.depth), fr.depth, 0.0)
    pts = np.stack([(u - rig.cx) / rig.fx * z, (v - rig.cy) / rig.fy * z, z, np.ones_like(z)], -1)
    world_z = (pts @ fr.T_world_left.T)[..., 2]
    shirt = fr.person_mask(0) & (world_z > 1.05) & (world_z < 1.35) & (z > 0)
    assert shirt.sum() > 1500
    # a band inside the silhouette: its edges are occlusion boundaries, not cloth
    inner = cv2.erode(shirt.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    valid = inner & np.isfinite(disp)
    assert valid.sum() / inner.sum() > 0.85
    truth = rig.fx * rig.baseline / z[valid]
    assert np.median(np.abs(disp[valid] - truth)) < 0.25


def test_the_atlas_is_not_flat_colour():
    c = draw_clothing(plain_shirt((0.06, 0.06, 0.07)), np.random.default_rng(0))
    grey = _region(clothing_atlas(c), SHIRT).astype(float).mean(axis=2)
    blocks = grey[: grey.shape[0] // 8 * 8, : grey.shape[1] // 8 * 8]
    blocks = blocks.reshape(blocks.shape[0] // 8, 8, -1, 8).std(axis=(1, 3))
    assert np.median(blocks) > 2.0  # grey levels within 8-texel (2.5 cm) patches
