"""Refiners may not cross the horizon nor erase a class (autoseg/refine/regions.py)."""

import numpy as np
import pytest

from autoseg.refine.base import Segments, vote
from autoseg.refine.regions import (
    GROUND,
    SKY,
    Protection,
    frame_regions,
    protect,
    split_segments,
)
from autoseg.refine.registry import VoteRefiner

U = 255
S = 5  # the sky class of CM-6
T, W = 1, 0  # trees, water


def _horizon_frame():
    """8 x 10 frame: 3 sky rows, 1 unknown-band row, 4 terrain rows (trees, water on the right)."""
    render = np.full((8, 10), 1, dtype=np.uint8)
    render[:3] = 254  # sky
    render[3] = 255  # the unknown band under the horizon
    render[4:, 7:] = 0
    projected = np.where(render == 254, S, render).astype(np.uint8)  # what the LUT makes of it
    return render, projected


def test_frame_regions_sky_only_where_the_render_says_sky():
    render, _ = _horizon_frame()
    regions = frame_regions(render)
    assert regions.dtype == np.uint8
    assert (regions[:3] == SKY).all() and (regions[3:] == GROUND).all()


def test_a_segment_straddling_the_horizon_neither_paints_terrain_sky_nor_erases_sky():
    render, projected = _horizon_frame()
    # one SLIC-like segment over rows 0..5 (30 sky, 10 band, 20 terrain votes), another below
    seg = np.zeros((8, 10), dtype=np.int32)
    seg[6:] = 1
    segments = Segments(label_map=seg)
    plain = vote(projected, segments)
    assert (plain[:6] == S).all()  # the plain vote turns the terrain rows 4-5 into sky
    regions = frame_regions(render)
    out = vote(projected, split_segments(segments, regions))
    np.testing.assert_array_equal(out[:3], S)  # sky kept
    assert (out[3:] != S).all()  # no sky under the horizon
    assert (out[3:6] == T).all()  # the band and the terrain part vote among terrain: 14 to 6
    np.testing.assert_array_equal(out[6:], T)  # rows 6-7: 14 trees, 6 water


def test_terrain_majority_segment_does_not_erase_the_sky():
    render, projected = _horizon_frame()
    seg = np.zeros((8, 10), dtype=np.int32)
    seg[:2] = 1  # sky rows 0-1 on their own; row 2 of sky joins the terrain segment
    plain = vote(projected, Segments(label_map=seg))
    assert (plain[2] == T).all()  # the plain vote paints a row of sky as trees
    out = vote(projected, split_segments(Segments(label_map=seg), frame_regions(render)))
    np.testing.assert_array_equal(out[:3], S)


def test_mask_stacks_split_by_region_keep_order():
    render, projected = _horizon_frame()
    big = np.zeros((8, 10), dtype=bool)
    big[:6] = True  # straddles the horizon
    small = np.zeros((8, 10), dtype=bool)
    small[5:, 7:] = True  # water, painted last
    split = split_segments(Segments(masks=np.stack([big, small])), frame_regions(render))
    assert split.count == 3  # big/ground, big/sky, small/ground (small has no sky part)
    out = vote(projected, split)
    np.testing.assert_array_equal(out[:3], S)
    assert (out[3:5, :7] == T).all() and (out[5:, 7:] == W).all()


def test_vote_refiner_takes_regions():
    render, projected = _horizon_frame()

    class OneSegment:
        name = "one"

        def generate(self, image):
            return Segments(label_map=np.zeros(image.shape, dtype=np.int32))

    refiner = VoteRefiner(OneSegment())
    image = np.zeros((8, 10), dtype=np.uint8)
    assert (refiner.refine(image, projected) == S).all()  # 30 sky votes beat 28 trees: all sky
    out, purity = refiner.refine_with_purity(image, projected, frame_regions(render))
    np.testing.assert_array_equal(out[:3], S)
    np.testing.assert_allclose(purity[:3], 1.0)  # the sky part is pure
    np.testing.assert_array_equal(out[3:], T)
    np.testing.assert_allclose(purity[3:], 28 / 40)  # the ground part: 28 trees of 40 votes


def test_protect_undoes_horizon_crossings_of_any_refiner():
    render, projected = _horizon_frame()
    refined = projected.copy()
    refined[2] = T  # a refiner painted a sky row as trees
    refined[5, :3] = S  # and some terrain as sky
    p = protect(projected, refined, frame_regions(render))
    np.testing.assert_array_equal(p.labels, projected)
    assert p.crossed == 13 and p.restored == ()


def test_protect_restores_a_large_class_no_segment_carries():
    projected = np.full((20, 20), T, dtype=np.uint8)
    projected[:, :2] = W  # water: 40 px = 10 % of the frame
    seg = np.repeat(np.arange(4), 5)[None].repeat(20, axis=0)  # 5-wide strips: water loses 2:3
    refined = vote(projected, Segments(label_map=seg.astype(np.int32)))
    assert not (refined == W).any()
    regions = np.zeros((20, 20), dtype=np.uint8)
    p = protect(projected, refined, regions)
    assert p.restored == (W,)
    np.testing.assert_array_equal(p.labels, projected)
    # a class shrunk but kept above the keep fraction is the refiner's business
    shrunk = projected.copy()
    shrunk[:, 1] = T  # water keeps 50 % of its pixels
    np.testing.assert_array_equal(protect(projected, shrunk, regions).labels, shrunk)
    # a small class (below min_class_fraction) is not protected
    rule = Protection(min_class_fraction=0.5)
    np.testing.assert_array_equal(protect(projected, refined, regions, rule).labels, refined)


def test_protect_never_restores_unknown_and_checks_inputs():
    projected = np.full((4, 4), U, dtype=np.uint8)
    refined = np.full((4, 4), T, dtype=np.uint8)  # a refiner filled unknown ground
    regions = np.zeros((4, 4), dtype=np.uint8)
    np.testing.assert_array_equal(protect(projected, refined, regions).labels, projected)
    with pytest.raises(ValueError, match="differ in shape"):
        protect(projected, refined, regions[:2])
    with pytest.raises(ValueError, match="frame_regions"):
        protect(projected, refined, np.full((4, 4), 3, dtype=np.uint8))
    with pytest.raises(ValueError, match="keep_fraction"):
        Protection(keep_fraction=2.0)


def test_horizon_band_lets_a_refiner_move_the_horizon_a_little_but_not_far():
    from autoseg.refine.regions import horizon_band

    render, projected = _horizon_frame()
    regions = frame_regions(render)
    band = horizon_band(regions, 1.0)
    np.testing.assert_array_equal(np.flatnonzero(band.any(axis=1)), [1, 2, 3, 4])
    assert not horizon_band(regions, 0.0).any()
    assert not horizon_band(np.zeros((4, 4), np.uint8), 5.0).any()  # no horizon in view
    refined = projected.copy()
    refined[2] = T  # the thermal edge says the horizon is a row higher: inside the band
    refined[3] = S  # ... or a row lower
    refined[6, :3] = S  # far under the horizon: outside the band
    p = protect(projected, refined, regions, band=band)
    np.testing.assert_array_equal(p.labels[2], T)
    np.testing.assert_array_equal(p.labels[3], S)
    np.testing.assert_array_equal(p.labels[6, :3], T)
    assert p.crossed == 3
