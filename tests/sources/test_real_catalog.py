"""Acquisition on the metadata Planetary Computer actually publishes (tests/data/stac/).

The vendored collection templates and items are loaded unchanged into the local pgstac +
stac-fastapi stack (only asset hrefs point at the local COG server, see tests/data/stac/README.md).
Each test names the defect of issue 9 it would have caught. The flight dates used lie outside
every item's own date: 3DEP 2020, ESA WorldCover 2020/2021, Chesapeake 2013-2014, NAIP 2019.
"""

from __future__ import annotations

import copy
import json
import re
import shutil
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import numpy as np
import pytest
import rasterio
import sources_fixtures  # noqa: E402  (tests/sources/conftest.py)
from rasterio.transform import from_origin
from rasterio.warp import Resampling, reproject

from autoseg import classes
from autoseg.sources.base import GridSpec, LayerRequest
from autoseg.sources.retry import NoCoverageError, PermanentAcquisitionError, RetryPolicy
from autoseg.sources.stac import COLLECTIONS, PlanetaryComputerSource

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "stac"
FAST = RetryPolicy(attempts=2, base_delay_s=0.01, max_delay_s=0.05)
FLIGHT = date(2024, 6, 2)  # after every vendored item's date
TEMPLATES = (
    "io-lulc-annual-v02",
    "esa-worldcover",
    "chesapeake-lc-7",
    "chesapeake-lc-13",
    "3dep-lidar-dsm",
    "3dep-lidar-dtm",
    "naip",
)


def template(cid: str) -> dict:
    """A published collection template, its description filled in (as pctasks publishes it)."""
    text = (DATA / "collections" / f"{cid}.template.json").read_text()
    desc = (DATA / "collections" / f"{cid}.description.md").read_text().strip()
    return json.loads(text.replace("{{ collection.description }}", json.dumps(desc)[1:-1]))


def vendored_item(name: str) -> dict:
    return json.loads((DATA / "items" / name).read_text())


def dem_value(lon, lat):
    """The generated 3DEP surface (metres): a plane in lon/lat, what cubic resampling keeps."""
    return 1500.0 + 800.0 * (np.asarray(lon) + 106.0) + 600.0 * (np.asarray(lat) - 40.0)


def naip_value(band: int, x, y):
    """The generated NAIP pixels: one level per band (R 40, G 80, B 120, NIR 160) + a pattern."""
    return 40 * (band + 1) + ((np.asarray(x) // 300 + np.asarray(y) // 300) % 3) * 5


@dataclass
class RealCatalog:
    url: str
    data: Path
    items: dict


def _naip_raster(path: Path, item: dict) -> None:
    """A 4-band uint8 COG over the item's own footprint and CRS, at 6 m (the real one is 0.6 m)."""
    x0, y0, x1, y1 = item["properties"]["proj:bbox"]
    res = 6.0
    cols, rows = int((x1 - x0) / res), int((y1 - y0) / res)
    xx = x0 + (np.arange(cols) + 0.5) * res
    yy = y1 - (np.arange(rows) + 0.5) * res
    bands = np.stack([naip_value(b, xx[None, :], yy[:, None]) for b in range(4)]).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    crs = f"EPSG:{item['properties']['proj:epsg']}"
    with rasterio.open(
        path, "w", driver="COG", width=cols, height=rows, count=4, dtype="uint8", crs=crs,
        transform=from_origin(x0, y1, res, res), compress="deflate", blocksize=256,
    ) as ds:  # fmt: skip
        ds.write(bands)


def _dem_raster(path: Path, item: dict, offset: float) -> None:
    """A float32 COG over the item's lon/lat footprint (NAD83), nodata -999999 in the NE corner."""
    w, s, e, n = item["bbox"]
    step = 0.002
    cols, rows = int(round((e - w) / step)), int(round((n - s) / step))
    lon = w + (np.arange(cols) + 0.5) * step
    lat = n - (np.arange(rows) + 0.5) * step
    z = (dem_value(lon[None, :], lat[:, None]) + offset).astype(np.float32)
    nodata = item["assets"]["data"]["raster:bands"][0]["nodata"]
    z[:40, -40:] = nodata
    sources_fixtures.write_cog(path, z, "EPSG:4269", from_origin(w, n, step, step), nodata)


@pytest.fixture(scope="session")
def real_catalog(stac_stack) -> RealCatalog:
    """The vendored collections and items published on the session's stack."""
    root = stac_stack.stack.data_dir / "real"
    cog = f"{stac_stack.stack.cog_url}/real"
    collections = [template(c) for c in ("esa-worldcover", "chesapeake-lc-7", "chesapeake-lc-13")]
    collections.append(template("naip"))
    dem = json.loads((DATA / "collections" / "usgs-3dep-13.json").read_text())
    dem["id"] = "3dep-seamless"
    collections.append(dem)
    items: dict[str, dict] = {}

    def put(item: dict, asset: str, rel: str, source: Path | None = None) -> None:
        if source is not None:
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(source, root / rel)
        item["assets"][asset]["href"] = f"{cog}/{rel}"
        items[item["id"]] = item

    for name in (
        "Baywide_7Class_20132014_E1300000_N1770000",
        "Baywide_13Class_20132014_E1300000_N1770000",
    ):
        it = vendored_item(f"{name}.json")
        tif = "Baywide_7class" if "7Class" in name else "Baywide_13Class"
        put(
            it,
            "data",
            f"chesapeake/{name}.tif",
            DATA / "rasters" / f"{tif}_20132014_E1300000_N1770000.tif",
        )
    for year, version in ((2020, "v100"), (2021, "v200")):
        it = vendored_item(f"ESA_WorldCover_10m_{year}_{version}_N00E006.json")
        it["assets"]["input_quality"]["href"] = f"{cog}/esa/absent_input_quality.tif"
        stem = f"ESA_WorldCover_10m_{year}_{version}_N00E006_Map"
        put(it, "map", f"esa/{stem}.tif", DATA / "rasters" / f"{stem}_crop.tif")
    for name in ("naip1.json", "naip2.json"):
        it = vendored_item(name)
        rel = "naip/" + it["assets"]["image"]["href"].split(".net/naip/", 1)[1]
        _naip_raster(root / rel, it)
        put(it, "image", rel)
    for name, offset in (("n41w106-13.json", 0.0), ("n41w106-1.json", 5000.0)):
        it = vendored_item(name)
        it["collection"] = "3dep-seamless"
        rel = "3dep/" + it["assets"]["data"]["href"].split("/Elevation/", 1)[1]
        _dem_raster(root / rel, it, offset)
        put(it, "data", rel)
    stac_stack.stack.publish(collections, list(items.values()))
    return RealCatalog(stac_stack.api_url, root, items)


def source(cat: RealCatalog, collection: str, **kw) -> PlanetaryComputerSource:
    kw.setdefault("retry", FAST)
    kw.setdefault("timeout_s", 10)
    return PlanetaryComputerSource(collection, url=cat.url, **kw)


def utm_grid(epsg: int, lon: float, lat: float, half_m: float, res: float) -> GridSpec:
    from pyproj import Transformer

    x, y = Transformer.from_crs(4326, epsg, always_xy=True).transform(lon, lat)
    x, y = round(x / res) * res, round(y / res) * res
    return GridSpec(f"EPSG:{epsg}", (x - half_m, y - half_m, x + half_m, y + half_m), res)


def warp_to(grid: GridSpec, path: Path, resampling=Resampling.nearest, nodata=0) -> np.ndarray:
    """An independent reference: the file warped onto the grid by rasterio alone."""
    rows, cols = grid.shape
    out = np.full((rows, cols), nodata, np.float64)
    with rasterio.open(path) as ds:
        reproject(
            rasterio.band(ds, 1), out, dst_transform=grid.transform, dst_crs=grid.crs,
            resampling=resampling, dst_nodata=nodata,
        )  # fmt: skip
    return out


# -- 1. date windows ---------------------------------------------------------------------------


def test_elevation_is_found_for_a_flight_years_after_its_survey(real_catalog):
    """Defect 1: a +-182 day window around a 2024 flight found no 3DEP item (they are 2020)."""
    grid = utm_grid(32613, -105.5, 40.5, 1500.0, 10.0)
    req = LayerRequest("elevation", grid, flight_date=FLIGHT)
    r = source(real_catalog, "3dep-seamless").read(req)
    # gsd 10 picked from the items' raster:bands spatial_resolution (they carry no `gsd`)
    assert r.provenance["items"] == ["n41w106-13"]
    assert r.provenance["dates"] == [] and "any date" in r.provenance["date_rule"]
    from pyproj import Transformer

    rows, cols = grid.shape
    xx = grid.bounds[0] + (np.arange(cols) + 0.5) * 10.0
    yy = grid.bounds[3] - (np.arange(rows) + 0.5) * 10.0
    X, Y = np.meshgrid(xx, yy)
    lon, lat = Transformer.from_crs(32613, 4269, always_xy=True).transform(X, Y)
    assert np.nanmax(np.abs(r.data[0] - dem_value(lon, lat))) < 0.5  # metres
    # a 30 m grid takes the 1 arc-second item (offset +5000 m in the generated pixels)
    coarse = utm_grid(32613, -105.5, 40.5, 1500.0, 30.0)
    r30 = source(real_catalog, "3dep-seamless").read(LayerRequest("elevation", coarse))
    assert r30.provenance["items"] == ["n41w106-1"] and np.nanmin(r30.data) > 5000


def test_configured_dates_are_honoured_and_the_error_names_what_was_searched(real_catalog):
    """Defect 1: `dates:` was overridden by the request's default window; the error then told
    the user to widen the `dates:` it ignored."""
    grid = utm_grid(32613, -105.5, 40.5, 600.0, 10.0)
    req = LayerRequest("elevation", grid, flight_date=FLIGHT)
    ok = source(real_catalog, "3dep-seamless", dates=(date(2020, 1, 1), date(2020, 12, 31)))
    assert ok.read(req).provenance["dates"] == ["2020-01-01", "2020-12-31"]
    with pytest.raises(NoCoverageError) as e:
        source(real_catalog, "3dep-seamless", dates=(date(2011, 1, 1), date(2011, 12, 31))).read(
            req
        )
    msg = str(e.value)
    assert "'3dep-seamless'" in msg and "asset 'data'" in msg and "area [" in msg
    assert "dates 2011-01-01..2011-12-31" in msg and "widen `dates:`" in msg and "\n" not in msg


def test_annual_land_cover_takes_the_product_year_nearest_the_flight(real_catalog):
    """Defect 1: annual products are dated by product year; the year nearest the flight wins."""
    grid = utm_grid(32632, 6.71, 0.32, 1500.0, 10.0)
    ref = {
        y: warp_to(grid, real_catalog.data / "esa" / f"ESA_WorldCover_10m_{y}_{v}_N00E006_Map.tif")
        for y, v in ((2020, "v100"), (2021, "v200"))
    }
    assert (ref[2020] != ref[2021]).mean() > 0.02  # the two real years differ: the test can tell
    for flight, year in ((FLIGHT, 2021), (date(2019, 3, 1), 2020), (None, 2021)):
        r = source(real_catalog, "esa-worldcover").read(
            LayerRequest("landcover", grid, flight_date=flight)
        )
        assert r.provenance["product_year"] == year
        assert r.provenance["items"] == [
            f"ESA_WorldCover_10m_{year}_{'v100' if year == 2020 else 'v200'}_N00E006"
        ]
        assert (r.data[0] == ref[year]).mean() > 0.999
        assert set(np.unique(r.data)) <= set(classes.scheme("esa-worldcover").ids) - {0}


# -- 2. NAIP bands -----------------------------------------------------------------------------


def test_naip_real_items_load_all_four_bands_from_eo_bands(real_catalog):
    """Defect 2: real NAIP items carry eo:bands, no raster:bands; `image` loaded as red alone."""
    it = real_catalog.items["fl_m_2808060_sw_17_060_20191215_20200114"]
    assert (
        "raster:bands" not in it["assets"]["image"] and len(it["assets"]["image"]["eo:bands"]) == 4
    )
    x0, y0, x1, y1 = it["properties"]["proj:bbox"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2  # the item's own CRS is UTM 17N (NAD83)
    grid = GridSpec("EPSG:32617", (cx - 600, cy - 600, cx + 600, cy + 600), 6.0)
    r = source(real_catalog, "naip").read(LayerRequest("imagery", grid, flight_date=FLIGHT))
    assert r.data.shape[0] == 4 and r.band_names == ("red", "green", "blue", "nir")
    assert r.provenance["bands"] == 4 and r.coverage == pytest.approx(1.0)
    # each band is its own: level 40 (b + 1) plus a 0/5/10 pattern; NAD83 -> WGS84 is ~1 m here
    for b in range(4):
        assert 40 * (b + 1) - 1 <= np.median(r.data[b]) <= 40 * (b + 1) + 11


# -- 3. nodata ---------------------------------------------------------------------------------


def test_chesapeake_7_nodata_is_15_never_a_class(real_catalog):
    """Defect 3: chesapeake-lc-7 declares nodata 15 (the docs and the fallback said 0)."""
    grid = utm_grid(32617, -80.877, 38.08, 1200.0, 2.0)  # over the tile's edge of valid data
    r = source(real_catalog, "chesapeake-lc-7").read(
        LayerRequest("landcover", grid, flight_date=FLIGHT)
    )
    ref = warp_to(
        grid, DATA / "rasters" / "Baywide_7class_20132014_E1300000_N1770000.tif", nodata=15
    )
    valid = ref != 15
    assert 0.2 < valid.mean() < 0.95  # both data and nodata in the window
    assert (r.data[0][~valid] == 255).mean() > 0.99
    assert (r.data[0][valid] == ref[valid]).mean() > 0.99
    assert set(np.unique(r.data)) <= {1, 2, 3, 4, 5, 6, 7, 255} and 15 not in r.data
    assert r.coverage == pytest.approx(valid.mean(), abs=0.01)
    assert r.provenance["nodata"] == 15 and r.provenance["product_year"] == 2013
    # an item without raster:bands falls back to the collection's item_assets (15), not 0
    import pystac

    bare = copy.deepcopy(real_catalog.items["Baywide_7Class_20132014_E1300000_N1770000"])
    del bare["assets"]["data"]["raster:bands"]
    src = source(real_catalog, "chesapeake-lc-7")
    assert src._src_nodata([pystac.Item.from_dict(bare)]) == 15
    assert COLLECTIONS["chesapeake-lc-7"].nodata == 15


def test_chesapeake_13_reads_in_its_own_scheme(real_catalog):
    """Defect 7 (with the classes table): chesapeake-lc-13 is a collection autoseg knows."""
    grid = utm_grid(32617, -80.877, 38.08, 1200.0, 2.0)
    r = source(real_catalog, "chesapeake-lc-13").read(
        LayerRequest("landcover", grid, flight_date=FLIGHT)
    )
    assert r.scheme == "chesapeake-13"
    ids = set(classes.scheme("chesapeake-13").ids)
    assert set(np.unique(r.data)) - {255} <= ids and 0 not in r.data
    ref = warp_to(grid, DATA / "rasters" / "Baywide_13Class_20132014_E1300000_N1770000.tif")
    assert r.coverage == pytest.approx((ref != 0).mean(), abs=0.01)
    lut = classes.lookup_table("chesapeake-13", "cm6")
    assert set(np.unique(lut[r.data[0]])) - {255} <= {0, 1, 2, 3, 4}


# -- bad input: one-line errors naming collection, asset, bbox and dates ----------------------


def test_a_collection_that_does_not_exist(real_catalog):
    grid = utm_grid(32632, 6.71, 0.32, 500.0, 10.0)
    src = source(
        real_catalog, "esa-worldcover-v9", asset="map", kind="landcover", scheme="esa-worldcover"
    )
    with pytest.raises(PermanentAcquisitionError) as e:
        src.read(LayerRequest("landcover", grid, flight_date=FLIGHT))
    msg = str(e.value)
    assert "'esa-worldcover-v9'" in msg and "HTTP 404" in msg and "'esa-worldcover'" in msg
    assert "fix `collection:`" in msg and "\n" not in msg


def test_an_asset_that_does_not_exist(real_catalog):
    grid = utm_grid(32632, 6.71, 0.32, 500.0, 10.0)
    with pytest.raises(PermanentAcquisitionError) as e:
        source(real_catalog, "esa-worldcover", asset="classification").read(
            LayerRequest("landcover", grid, flight_date=FLIGHT)
        )
    msg = str(e.value)
    assert "asset 'classification'" in msg and "['input_quality', 'map']" in msg
    assert "area [" in msg and "product year nearest 2024-06-02" in msg and "\n" not in msg


def test_an_item_without_crs(real_catalog, stac_stack, tmp_path):
    broken = template("esa-worldcover")
    broken["id"] = "esa-worldcover-no-crs"
    item = copy.deepcopy(real_catalog.items["ESA_WorldCover_10m_2021_v200_N00E006"])
    item["id"], item["collection"] = "no-crs-2021", broken["id"]
    del item["properties"]["proj:epsg"]
    rel = "esa/no_crs.tif"
    with rasterio.open(
        real_catalog.data / rel, "w", driver="GTiff", width=64, height=64, count=1, dtype="uint8"
    ) as ds:
        ds.write(np.full((1, 64, 64), 10, np.uint8))
    item["assets"]["map"]["href"] = f"{stac_stack.stack.cog_url}/real/{rel}"
    stac_stack.stack.publish([broken], [item])
    grid = utm_grid(32632, 6.71, 0.32, 500.0, 10.0)
    src = source(real_catalog, broken["id"], asset="map", kind="landcover", scheme="esa-worldcover")
    with pytest.raises(PermanentAcquisitionError) as e:
        src.read(LayerRequest("landcover", grid, flight_date=FLIGHT))
    msg = str(e.value)
    assert "'no-crs-2021'" in msg and "has no CRS" in msg and "asset 'map'" in msg
    assert "area [" in msg and "\n" not in msg


def test_items_that_miss_the_flight_path_fail_before_any_read(real_catalog, stac_stack):
    # a grid over the ESA tile's south edge (the equator), the flight just south of it
    grid = utm_grid(32632, 6.70, 0.0, 2000.0, 10.0)
    path = tuple((6.69 + 0.004 * k, -0.012) for k in range(5))
    stac_stack.cogs.reset()
    with pytest.raises(NoCoverageError) as e:
        source(real_catalog, "esa-worldcover").read(
            LayerRequest("landcover", grid, flight_date=FLIGHT, must_cover=path)
        )
    msg = str(e.value)
    assert "none covers the flight path" in msg and "ESA_WorldCover_10m_2021" in msg
    assert "'esa-worldcover'" in msg and "asset 'map'" in msg and "\n" not in msg
    assert not [p for _, p, _ in stac_stack.cogs.requests() if p.endswith(".tif")]  # nothing read


# -- the table in docs/acquisition.md and COLLECTIONS agree with the published templates -------


def _docs_table() -> dict[str, dict[str, str]]:
    text = (ROOT / "docs" / "acquisition.md").read_text()
    block = text.split("## Collections", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in block.splitlines() if r.startswith("| `")]
    head = [
        h.strip()
        for h in next(r for r in block.splitlines() if r.startswith("| collection"))
        .strip("|")
        .split("|")
    ]
    out = {}
    for r in rows:
        cells = [c.strip() for c in r.strip().strip("|").split("|")]
        out[cells[0].strip("`")] = dict(zip(head, cells, strict=True))
    return out


@pytest.mark.parametrize("cid", TEMPLATES)
def test_collections_table_matches_the_published_template(cid):
    t = template(cid)
    info = COLLECTIONS[cid]
    assets = t["item_assets"]
    assert info.asset in assets, f"{cid}: asset {info.asset!r} not in {sorted(assets)}"
    declared = (
        assets[info.asset].get("raster:bands")
        or (t.get("summaries") or {}).get("raster:bands")
        or []
    )
    nodata = declared[0].get("nodata") if declared else None
    if nodata is not None:
        assert info.nodata == nodata, f"{cid}: table nodata {info.nodata}, template {nodata}"
    eo = assets[info.asset].get("eo:bands")
    if eo:
        assert info.bands == tuple(b["common_name"] for b in eo)
    if info.scheme and "classification:classes" in assets[info.asset]:
        ids = {c["value"] for c in assets[info.asset]["classification:classes"]}
        assert ids <= set(classes.scheme(info.scheme).ids)
    row = _docs_table()[cid]
    assert row["asset"] == f"`{info.asset}`"
    assert row["nodata"] == ("none" if info.nodata is None else str(info.nodata))
    start, end = t["extent"]["temporal"]["interval"][0]
    assert row["catalog dates"] == f"{start[:10]}..{(end or 'open')[:10]}"
    assert row["date rule"] == f"`{info.dates}`"
    assert re.search(r"\d", row["bands"]) or row["bands"] == "1"


# -- a campaign's terrain on the real items -----------------------------------------------------


def _relocate(src: Path, dst: Path, lat: float, lon: float) -> None:
    """Copy a generated campaign and move its flights to (lat, lon); pose times are kept."""
    import pandas as pd

    shutil.copytree(src, dst)
    for poses in dst.glob("trajectories/*/poses.csv"):
        df = pd.read_csv(poses)
        df["lat"] += lat - 38.2262  # the generator's Kentucky site
        df["lon"] += lon - -84.8912
        df.to_csv(poses, index=False, float_format="%.9f")


def test_campaign_terrain_from_the_real_chesapeake_item(real_catalog, tiny_campaign, tmp_path):
    """The tiny campaign moved over the real Chesapeake tile, flown in 2024 (the product is
    2013-2014): terrain preparation finds the item, keeps nodata 15 as nodata, records the
    product year and the rule in terrain.json (-> run.json), and a frame projects its classes."""
    from autoseg.campaign import load_campaign
    from autoseg.config import with_source_overrides
    from autoseg.pipeline import LabelSettings, campaign_labeler, frame_poses
    from autoseg.site import load_prepared_terrain, prepare_terrain

    campaign = tmp_path / "campaign"
    _relocate(tiny_campaign, campaign, 38.08, -80.876)
    w, s, e, n, step = -81.05, 37.94, -80.70, 38.22, 0.0005
    lon = w + (np.arange(int((e - w) / step)) + 0.5) * step
    lat = n - (np.arange(int((n - s) / step)) + 0.5) * step
    z = (156.0 + 200.0 * (lon[None, :] - w) + 0.0 * lat[:, None]).astype(np.float32)
    sources_fixtures.write_cog(campaign / "rasters" / "dem_nad83.tif", z, "EPSG:4269",
                               from_origin(w, n, step, step), -9999.0)  # fmt: skip
    camp = load_campaign(campaign)
    override = {
        "landcover": {
            "provider": "planetary-computer",
            "collection": "chesapeake-lc-7",
            "url": real_catalog.url,
            "cache_dir": str(tmp_path / "stac-cache"),
        },
        "elevation": {"provider": "local", "path": "rasters/dem_nad83.tif"},
    }
    camp = type(camp)(camp.root, with_source_overrides(camp.config, override), camp.trajectories)
    folder = prepare_terrain(camp, tmp_path / "cache")
    terrain, meta = load_prepared_terrain(folder)
    lc = meta["sources"]["landcover"]
    assert meta["landcover_scheme"] == "chesapeake-7"
    assert lc["collection"] == "chesapeake-lc-7" and lc["flight_date"] == "2024-06-02"
    assert lc["items"] == ["Baywide_7Class_20132014_E1300000_N1770000"]
    assert lc["product_year"] == 2013 and "product year nearest 2024-06-02" in lc["date_rule"]
    assert lc["nodata"] == 15 and lc["dates"] == [] and lc["path_coverage"] == 1.0
    assert meta["sources"]["elevation"]["provider"] == "local"
    # the prepared land cover: Chesapeake classes where the tile has data, 255 elsewhere
    with rasterio.open(folder / "landcover.tif") as ds:
        got = ds.read(1)
        grid = GridSpec(meta["crs"], tuple(ds.bounds), ds.res[0])
    ref = warp_to(
        grid, DATA / "rasters" / "Baywide_7class_20132014_E1300000_N1770000.tif", nodata=15
    )
    valid = ref != 15
    assert set(np.unique(got)) <= {1, 2, 3, 4, 5, 6, 7, 255}
    # 1 m -> 10 m nearest: odc-stac samples the COG's overviews, rasterio the full resolution,
    # so mixed 10 x 10 m blocks may take another of their pixels (measured 98.3 % equal)
    assert (got[valid] == ref[valid]).mean() > 0.97 and (got[~valid] == 255).mean() > 0.99
    assert meta["landcover_coverage"] == pytest.approx(valid.mean(), abs=0.005)
    # a frame sees the real classes in CM-6 (labels.scheme): mostly trees under the flight
    traj = camp.trajectories[0]
    pose = frame_poses(camp, traj, traj.frames[:1], terrain)[0]
    with campaign_labeler(camp, terrain, "chesapeake-7", LabelSettings(refiner="none")) as lab:
        projected, _ = lab.project(pose)
    ids, counts = np.unique(projected, return_counts=True)
    seen = dict(zip(ids.tolist(), (counts / projected.size).tolist(), strict=True))
    lut = classes.lookup_table("chesapeake-7", "cm6")
    assert set(seen) - {5, 255} <= set(np.unique(lut[got[valid]]).tolist())  # 5: sky
    assert seen.get(1, 0) > 0.2  # trees (tree canopy and shrubs)
