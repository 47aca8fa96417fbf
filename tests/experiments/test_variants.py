"""Mode / mean resampling against independent computations, and the terrain variants' lists."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest
import rasterio
from affine import Affine

from autoseg.experiments.coarsen import (
    aligned_padding,
    average_to,
    block_mean,
    block_mode,
    coarsen,
    integer_factor,
)
from autoseg.experiments.grid import variant_cells
from autoseg.experiments.variants import (
    Variant,
    derive_raster,
    elevation_variants,
    resolution_variants,
    variant_config,
)
from autoseg.outputs.geotiff import write_geotiff


def _mode_by_counting(a: np.ndarray, k: int, nodata: int) -> np.ndarray:
    """An independent majority: count each block's values with a Counter, ties to the smallest."""
    rows, cols = -(-a.shape[0] // k), -(-a.shape[1] // k)
    out = np.full((rows, cols), nodata, dtype=a.dtype)
    for i in range(rows):
        for j in range(cols):
            votes = Counter(int(v) for v in a[i * k : (i + 1) * k, j * k : (j + 1) * k].ravel())
            votes.pop(nodata, None)
            if votes:
                top = max(votes.values())
                out[i, j] = min(v for v, c in votes.items() if c == top)
    return out


def test_block_mode_hand_built():
    """A 4x6 raster in 2x2 blocks: majorities, a tie, a nodata-only block, partial blocks."""
    a = np.array(
        [
            [1, 1, 2, 3, 255, 255],
            [1, 2, 3, 2, 255, 255],
            [4, 4, 5, 5, 7, 6],
            [4, 0, 6, 6, 7, 6],
        ],
        dtype=np.uint8,
    )
    got = block_mode(a, 2)
    # block (0,0): 1 x3; (0,1): 2 x2 vs 3 x2, tie to 2; (0,2): no data; (1,0): 4 x3;
    # (1,1): 5 x2 vs 6 x2, tie to 5; (1,2): 6 x2 vs 7 x2, tie to 6
    assert got.tolist() == [[1, 2, 255], [4, 5, 6]]
    # 3x3 blocks over a 4x6 raster: padded with no data, which does not vote; (0,0): 1 x3;
    # (0,1): 3, 2, 5, 7, 6 once each, tie to 2; (1,0): 4, 0, 6 once each, tie to 0; (1,1): 6 x2
    assert block_mode(a, 3).tolist() == [[1, 2], [0, 6]]
    assert np.array_equal(block_mode(a, 1), a)


def test_block_mode_matches_counting():
    rng = np.random.default_rng(4)
    a = rng.integers(0, 5, size=(37, 53)).astype(np.uint8)
    a[rng.random(a.shape) < 0.2] = 255
    for k in (2, 3, 5, 10):
        assert np.array_equal(block_mode(a, k), _mode_by_counting(a, k, 255)), k


def test_block_mean_and_nan():
    a = np.arange(24, dtype=float).reshape(4, 6)
    a[0, 0] = np.nan
    got = block_mean(a, 2)
    want = np.array([[np.nanmean(a[i : i + 2, j : j + 2]) for j in (0, 2, 4)] for i in (0, 2)])
    assert np.allclose(got, want)
    assert got[0, 0] == pytest.approx((1 + 6 + 7) / 3)
    assert np.isnan(block_mean(np.full((2, 2), np.nan), 2)).all()


def test_integer_factor():
    assert integer_factor(1.0, 10.0) == 10
    assert integer_factor(3.0, 30.0) == 10
    assert integer_factor(3.0, 10.0) is None
    assert integer_factor(10.0, 5.0) is None


def test_coarsen_aligns_blocks_on_the_coarse_grid():
    """An origin 3 m past a 10 m line: 3 padded columns, blocks start on the 10 m grid."""
    t = Affine(1.0, 0, 1003.0, 0, -1.0, 2000.0)
    pad_rows, pad_cols, coarse = aligned_padding(t, 10)
    assert (pad_rows, pad_cols) == (0, 3)
    assert (coarse.a, coarse.c, coarse.f) == (10.0, 1000.0, 2000.0)
    a = np.zeros((10, 17), dtype=np.uint8)
    a[:, :7] = 3  # x 1003..1010 is class 3: the first 10 m block holds 7 of them, 0 nodata
    a[:, 7:] = 4
    out, ct = coarsen(a, t, 10.0, "mode")
    assert ct == coarse and out.tolist() == [[3, 4]]
    with pytest.raises(ValueError, match="whole multiple"):
        coarsen(a, t, 2.5, "mode")


def test_average_to_keeps_the_mean():
    """3 m to 30 m is the exact block mean; 3 m to 10 m (GDAL average) keeps a plane's values."""
    t = Affine(3.0, 0, 0.0, 0, -3.0, 300.0)
    yy, xx = np.mgrid[0:100, 0:100]
    dem = 100.0 + 0.5 * xx + 0.25 * yy
    out, ot = average_to(dem, t, "EPSG:32616", 30.0)
    assert out.shape == (10, 10) and ot.a == 30.0
    assert out[2, 3] == pytest.approx(dem[20:30, 30:40].mean())
    out10, t10 = average_to(dem, t, "EPSG:32616", 10.0)
    assert t10.a == 10.0 and out10.shape == (30, 30)
    # a plane's area mean is its value at the pixel centre (inner pixels, away from the edge)
    cx = (np.arange(30) + 0.5) * 10 / 3 - 0.5  # centre in fine pixel coordinates
    plane = 100.0 + 0.5 * cx[None, :] + 0.25 * cx[:, None]
    assert np.allclose(out10[1:-1, 1:-1], plane[1:-1, 1:-1], atol=0.2)
    assert np.nanmean(out10) == pytest.approx(dem.mean(), abs=0.5)


def _campaign_without_truth(camp, tmp_path):
    """The campaign as a real one would be: no generator record, no imagery."""
    data = camp.config.model_dump(exclude_none=True)
    data.pop("synth")
    data["sources"].pop("imagery")
    config = type(camp.config).model_validate(data)
    return dataclasses.replace(camp, config=config)


def test_variants_of_a_generated_and_a_10m_campaign(tiny_campaign, tmp_path):
    from autoseg.campaign import load_campaign

    camp = load_campaign(tiny_campaign)
    meta = {"landcover_scheme": "dynamic-world", "landcover_resolution_m": 10.0,
            "elevation_resolution_m": 3.0}  # fmt: skip
    found, skipped = resolution_variants(camp, meta, tmp_path)
    assert [v.name for v in found] == [
        "10m", "10m+crf", "5m", "5m+crf", "2m", "2m+crf", "1m", "1m+crf",
    ]  # fmt: skip
    assert skipped == [] and found[0].source.endswith("truth_landcover_1m.tif")
    assert found[0].how == "mode" and found[1].crf and not found[0].crf

    # a campaign with only its 10 m land cover (as the terrain preparer cached it), no imagery
    lc = np.zeros((20, 20), dtype=np.uint8)
    write_geotiff(tmp_path / "landcover.tif", lc, crs="EPSG:32616",
                  transform=Affine(10, 0, 0, 0, -10, 200), nodata=255)  # fmt: skip
    real = _campaign_without_truth(camp, tmp_path)
    found, skipped = resolution_variants(real, meta, tmp_path)
    assert [v.name for v in found] == ["10m"]
    assert "no imagery" in skipped[0]
    assert [s.split(":")[0] for s in skipped[1:]] == ["5 m", "2 m", "1 m"]

    found, skipped = elevation_variants(camp, meta, tmp_path)
    assert [v.name for v in found] == ["dem", "dem-1m", "dsm-1m", "dem-10m", "dem-30m"]
    assert found[0].source == "" and found[2].source.endswith("truth_dsm_1m.tif")
    found, skipped = elevation_variants(real, meta, tmp_path, coarse=(3.0, 30.0))
    assert [v.name for v in found] == ["dem", "dem-30m"]
    assert len(skipped) == 3 and "no 1 m truth DSM" in skipped[1]
    assert [c.name for c in variant_cells("elevation", ["dem", "dem-30m"])] == [
        "elevation dem cm6", "elevation dem-30m cm6",
    ]  # fmt: skip


def test_derive_raster_and_config(tiny_campaign, tmp_path):
    from autoseg.campaign import load_campaign

    camp = load_campaign(tiny_campaign)
    fine = camp.resolve(camp.config.synth["truth"]["landcover_1m"])
    v = Variant("5m", "landcover", fine, 5.0, "mode", "dynamic-world", crf=True)
    path = derive_raster(v, tmp_path)
    with rasterio.open(fine) as src, rasterio.open(path) as out:
        want, wt = coarsen(src.read(1), src.transform, 5.0, "mode")
        assert np.array_equal(out.read(1), want) and out.transform == wt and out.res == (5, 5)
    stamp = path.stat().st_mtime_ns
    assert derive_raster(v, tmp_path) == path and path.stat().st_mtime_ns == stamp  # once
    config = variant_config(camp.config, v, path)
    assert config.sources.landcover.path == str(path) and config.refinement.method == "crf"
    assert config.sources.landcover.scheme == "dynamic-world"
    own = Variant("dem", "elevation", "", 3.0, "as-is")
    assert derive_raster(own, tmp_path) is None
    config = variant_config(camp.config, own, None)
    assert config.sources == camp.config.sources and config.refinement.method == "none"
