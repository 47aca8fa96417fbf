import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import Transformer

from autoseg.sources.base import GridSpec, LayerRequest
from autoseg.sources.local import LocalSource, RasterReadError

UTM = "EPSG:32616"  # Kentucky


def _write(path, data, crs, transform, nodata=None, descriptions=None):
    count = data.shape[0]
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=data.shape[2],
        height=data.shape[1],
        count=count,
        dtype=data.dtype,
        crs=crs,
        transform=transform,
        nodata=nodata,
    ) as ds:
        ds.write(data)
        for i, d in enumerate(descriptions or []):
            ds.set_band_description(i + 1, d)


@pytest.fixture
def grid():
    return GridSpec(UTM, (700_000.0, 4_200_000.0, 701_000.0, 4_201_000.0), 10.0)


def test_landcover_in_geographic_crs_is_warped_with_nearest(tmp_path, grid):
    # classes in 4326: class = column band index of 0.001 degree stripes
    to_geo = Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    lon0, lat0 = to_geo.transform(699_500.0, 4_201_500.0)
    step = 0.0001
    cols = np.arange(300)
    data = np.broadcast_to(((cols // 20) % 5).astype(np.uint8), (300, 300))[None].copy()
    transform = Affine(step, 0, lon0, 0, -step, lat0)
    _write(tmp_path / "lc.tif", data, "EPSG:4326", transform, nodata=0)
    out = LocalSource(tmp_path / "lc.tif", scheme="dynamic-world").read(
        LayerRequest("landcover", grid)
    )
    assert out.data.shape == (1, 100, 100) and out.data.dtype == np.uint8
    assert out.crs == UTM and out.scheme == "dynamic-world" and out.nodata == 255
    # every output pixel is one of the source classes or nodata (never a blend)
    assert set(np.unique(out.data)) <= {1, 2, 3, 4, 255}
    # check a few pixel centres against the source directly
    from_utm = Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    rng = np.random.default_rng(0)
    for r, c in rng.integers(5, 95, size=(30, 2)):
        x, y = grid.transform @ (c + 0.5, r + 0.5)
        lon, lat = from_utm.transform(x, y)
        src_col = int((lon - lon0) / step)
        expect = (src_col // 20) % 5
        assert out.data[0, r, c] == (255 if expect == 0 else expect)


def test_elevation_cubic_reproduces_a_plane_and_nan_outside(tmp_path, grid):
    # a plane in UTM metres on a 3 m grid that covers only the west half of the request
    transform = Affine(3.0, 0, 699_000.0, 0, -3.0, 4_201_500.0)
    rows, cols = np.mgrid[0:800, 0:500]
    x = 699_000.0 + (cols + 0.5) * 3.0
    y = 4_201_500.0 - (rows + 0.5) * 3.0
    z = (100 + 0.01 * (x - 699_000) - 0.02 * (y - 4_200_000)).astype(np.float32)[None]
    _write(tmp_path / "dem.tif", z, UTM, transform, nodata=-9999.0)
    out = LocalSource(tmp_path / "dem.tif").read(LayerRequest("elevation", grid))
    e = out.data[0]
    assert np.isnan(e[:, 60:]).all()  # east of 700 500 m: no data
    gx = 700_000 + (np.arange(100) + 0.5) * 10
    gy = 4_201_000 - (np.arange(100) + 0.5) * 10
    expect = 100 + 0.01 * (gx[None, :] - 699_000) - 0.02 * (gy[:, None] - 4_200_000)
    inner = np.s_[2:-2, 2:45]
    np.testing.assert_allclose(e[inner], expect[inner], atol=1e-3)


def test_dynamic_world_bands_are_split_into_label_and_probabilities(tmp_path, grid):
    transform = Affine(10.0, 0, 699_900.0, 0, -10.0, 4_201_100.0)
    probs = np.random.default_rng(1).dirichlet(np.ones(9), size=(120, 120)).transpose(2, 0, 1)
    label = probs.argmax(0)[None].astype(np.float32)
    data = np.concatenate([probs.astype(np.float32), label])
    names = [
        "water",
        "trees",
        "grass",
        "flooded_vegetation",
        "crops",
        "shrub_and_scrub",
        "built",
        "bare",
        "snow_and_ice",
        "label",
    ]
    _write(tmp_path / "dw.tif", data, UTM, transform, descriptions=names)
    out = LocalSource(tmp_path / "dw.tif", scheme="dynamic-world").read(
        LayerRequest("landcover", grid)
    )
    assert out.data.shape == (1, 100, 100) and out.probabilities.shape == (9, 100, 100)
    assert out.band_names == tuple(names[:9])
    np.testing.assert_array_equal(out.data[0], probs.argmax(0)[10:110, 10:110])
    np.testing.assert_allclose(out.probabilities[:, 5, 5], probs[:, 15, 15], atol=1e-6)


def test_clear_errors(tmp_path, grid):
    with pytest.raises(RasterReadError, match="does not exist; fix the path"):
        LocalSource(tmp_path / "missing.tif").read(LayerRequest("elevation", grid))
    (tmp_path / "bad.tif").write_bytes(b"not a tiff")
    with pytest.raises(RasterReadError, match="cannot be read"):
        LocalSource(tmp_path / "bad.tif").read(LayerRequest("elevation", grid))
    data = np.zeros((2, 10, 10), np.uint8)
    _write(tmp_path / "two.tif", data, UTM, Affine(10, 0, 700_000, 0, -10, 4_201_000))
    with pytest.raises(RasterReadError, match="none is described as 'label'"):
        LocalSource(tmp_path / "two.tif").read(LayerRequest("landcover", grid))
