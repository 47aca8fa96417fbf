"""SLIC and Felzenszwalb mask generators (autoseg/refine/superpixels.py)."""

import numpy as np
import pytest
from scipy import ndimage

from autoseg.refine.base import MaskGenerator, vote
from autoseg.refine.superpixels import FelzenszwalbGenerator, SlicGenerator
from autoseg.thermal import preprocess


def thermal8(seed=0, shape=(256, 320)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h, w = shape
    img = 22000 + 1500 * ndimage.gaussian_filter(rng.normal(size=shape), 12) * 12
    yy, xx = np.mgrid[:h, :w]
    img[(yy - h * 0.4) ** 2 + (xx - w * 0.3) ** 2 < (h * 0.15) ** 2] += 1800
    img[yy > 0.75 * h] -= 1200
    img = ndimage.gaussian_filter(img, 1.0) + rng.normal(scale=40, size=shape)
    return preprocess(np.clip(img, 0, 65535).astype(np.uint16))


def two_regions(edge=59, shape=(120, 160), seed=0):
    rng = np.random.default_rng(seed)
    img = np.full(shape, 60.0)
    img[:, edge:] = 190.0
    img += rng.normal(0, 8, shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def straddling_pixels(label_map: np.ndarray, side: np.ndarray) -> int:
    """Pixels on the minority side of their segment, summed over segments."""
    ids = label_map.ravel()
    n = ids.max() + 1
    right = np.bincount(ids, weights=side.ravel(), minlength=n)
    total = np.bincount(ids, minlength=n)
    return int(np.minimum(right, total - right).sum())


@pytest.mark.parametrize("gen", [SlicGenerator(), FelzenszwalbGenerator()])
def test_generators_follow_the_protocol_and_partition_the_frame(gen):
    assert isinstance(gen, MaskGenerator)
    image = thermal8()
    segs = gen.generate(image)
    assert segs.masks is None and segs.label_map.dtype == np.int32
    assert segs.label_map.shape == image.shape
    assert segs.label_map.min() == 0  # every pixel in a segment
    ids = np.unique(segs.label_map)
    np.testing.assert_array_equal(ids, np.arange(ids.size))
    np.testing.assert_array_equal(gen.generate(image).label_map, segs.label_map)  # deterministic


def test_slic_segment_count_near_request():
    counts = [SlicGenerator().generate(thermal8(seed)).count for seed in range(3)]
    assert all(40 <= c <= 150 for c in counts), counts
    assert SlicGenerator(n_segments=400).generate(thermal8()).count > 2 * max(counts)


def test_felzenszwalb_segment_count_and_min_size():
    segs = FelzenszwalbGenerator().generate(thermal8())
    assert 5 <= segs.count <= 400
    assert np.bincount(segs.label_map.ravel()).min() >= 50  # min_size
    coarser = FelzenszwalbGenerator(scale=1e5).generate(thermal8())
    assert coarser.count < segs.count


def test_slic_does_not_straddle_a_strong_edge():
    image = two_regions(edge=59)  # off SLIC's ~14 px grid
    side = np.zeros(image.shape, dtype=bool)
    side[:, 59:] = True
    segs = SlicGenerator().generate(image)
    assert straddling_pixels(segs.label_map, side) < 0.005 * image.size


def test_felzenszwalb_does_not_straddle_a_strong_edge():
    image = two_regions(edge=59)
    side = np.zeros(image.shape, dtype=bool)
    side[:, 59:] = True
    segs = FelzenszwalbGenerator().generate(image)
    assert straddling_pixels(segs.label_map, side) < 0.01 * image.size


def test_vote_on_slic_snaps_a_shifted_projection_to_the_edge():
    image = two_regions(edge=59)
    truth = np.zeros(image.shape, dtype=np.uint8)
    truth[:, 59:] = 1
    projected = np.zeros(image.shape, dtype=np.uint8)
    projected[:, 64:] = 1  # the projection is 5 px off
    projected[:10, :] = 255  # and unknown along the top
    refined = vote(projected, SlicGenerator().generate(image))
    before = (projected == truth).mean()
    after = (refined == truth).mean()
    assert before < 0.90 and after > 0.99


def test_generators_reject_raw_frames():
    with pytest.raises(ValueError, match="preprocess"):
        SlicGenerator().generate(np.zeros((10, 10), np.uint16))
    with pytest.raises(ValueError, match="preprocess"):
        FelzenszwalbGenerator().generate(np.zeros((10, 10, 3), np.uint8))


def test_bad_parameters():
    with pytest.raises(ValueError, match="n_segments"):
        SlicGenerator(n_segments=0)
    with pytest.raises(ValueError, match="compactness"):
        SlicGenerator(compactness=0)
    with pytest.raises(ValueError, match="scale"):
        FelzenszwalbGenerator(scale=-1)
