"""A campaign whose land cover comes from the STAC API (provider planetary-computer) end to end.

The generated campaign's 10 m Dynamic World-like land cover is re-encoded as an Impact Observatory
product, published as an `io-lulc-annual-v02` item on the local stac-fastapi-pgstac stack, and the
campaign's terrain is prepared from it through `sources:` overrides: the result must match the
terrain prepared from the local file, and so must the projected labels of a frame.
"""

from __future__ import annotations

import shutil

import numpy as np
import rasterio
import sources_fixtures  # noqa: E402  (tests/sources/conftest.py, registered under this name)

from autoseg import classes
from autoseg.campaign import load_campaign
from autoseg.config import with_source_overrides
from autoseg.pipeline import LabelSettings, campaign_labeler, frame_poses
from autoseg.site import load_prepared_terrain, prepare_terrain

# Dynamic World id -> Impact Observatory id (water, trees, grass->rangeland, flooded vegetation,
# crops, shrub->rangeland, built, bare, snow)
DW_TO_IO = np.array([1, 2, 11, 4, 5, 11, 7, 8, 9], dtype=np.uint8)


def _publish_io_lulc(stack, campaign) -> None:
    src = campaign / "rasters" / "landcover_dw_10m.tif"
    with rasterio.open(src) as ds:
        dw = ds.read(1)
        crs, transform = ds.crs, ds.transform
    io = np.where(dw == 255, 0, DW_TO_IO[np.minimum(dw, 8)]).astype(np.uint8)
    path = stack.stack.data_dir / "campaign" / "io_lulc_2024.tif"
    sources_fixtures.write_cog(path, io, crs.to_string(), transform, 0)
    href = f"{stack.stack.cog_url}/campaign/io_lulc_2024.tif"
    item = sources_fixtures.stac_server.cog_item(
        path,
        href,
        "io-lulc-annual-v02",
        "data",
        "campaign-io-2024",
        "2024-01-01T00:00:00Z",
        start_end=("2024-01-01T00:00:00Z", "2024-12-31T23:59:59Z"),
    )
    stack.stack.publish([sources_fixtures.stac_server.collection("io-lulc-annual-v02")], [item])


def test_campaign_terrain_and_projection_from_stac(stack, tiny_campaign, tmp_path):
    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    _publish_io_lulc(stack, campaign)
    camp = load_campaign(campaign)
    local_folder = prepare_terrain(camp, tmp_path / "cache")
    override = {
        "landcover": {
            "provider": "planetary-computer",
            "collection": "io-lulc-annual-v02",
            "url": stack.api_url,
            "cache_dir": str(tmp_path / "stac-cache"),
            "resolution_m": 10.0,
        }
    }
    stac_camp = type(camp)(
        camp.root, with_source_overrides(camp.config, override), camp.trajectories
    )
    stac_folder = prepare_terrain(stac_camp, tmp_path / "cache")
    assert stac_folder != local_folder
    local, local_meta = load_prepared_terrain(local_folder)
    remote, remote_meta = load_prepared_terrain(stac_folder)
    assert (
        remote_meta["landcover_scheme"] == "io-lulc"
        and local_meta["landcover_scheme"] == "dynamic-world"
    )

    # the same ground in CM-6, wherever both grids have data
    to6_local = classes.lookup_table("dynamic-world", "cm6")
    to6_remote = classes.lookup_table("io-lulc", "cm6")
    t = local.landcover_transform
    rows, cols = np.mgrid[
        5 : local.landcover.shape[0] - 5 : 7, 5 : local.landcover.shape[1] - 5 : 7
    ]
    e, n = t.c + (cols + 0.5) * t.a, t.f + (rows + 0.5) * t.e
    a = to6_local[local.sample_class(e, n)]
    b = to6_remote[remote.sample_class(e, n)]
    both = (a != 255) & (b != 255)
    assert both.mean() > 0.9
    assert (a[both] == b[both]).mean() > 0.99

    # and the same projected labels in a frame
    traj = camp.trajectories[0]
    pose = frame_poses(camp, traj, traj.frames[:1], local)[0]
    projected = {}
    for name, terrain, meta in (("local", local, local_meta), ("stac", remote, remote_meta)):
        with campaign_labeler(
            camp, terrain, meta["landcover_scheme"], LabelSettings(refiner="none")
        ) as lab:
            projected[name], _ = lab.project(pose)
    assert (projected["local"] == projected["stac"]).mean() > 0.99

    # a second preparation reads nothing from the API (terrain and acquisition caches)
    stack.proxy.reset()
    assert prepare_terrain(stac_camp, tmp_path / "cache") == stac_folder
    assert stack.proxy.requests() == []


def _publish_naip(stack, src):
    """Publish a campaign's NAIP-like imagery as a `naip` item (asset `image`); its profile, bounds."""
    with rasterio.open(src) as ds:
        data, profile, bounds = ds.read(), ds.profile, ds.bounds
    path = stack.stack.data_dir / "campaign" / "naip_2024.tif"
    path.parent.mkdir(parents=True, exist_ok=True)
    profile.update(driver="COG", blocksize=256, compress="deflate")
    profile.pop("blockxsize", None), profile.pop("blockysize", None), profile.pop("tiled", None)
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data)
    href = f"{stack.stack.cog_url}/campaign/naip_2024.tif"
    item = sources_fixtures.stac_server.cog_item(
        path,
        href,
        "naip",
        "image",
        "campaign-naip-2024",
        "2024-05-01T00:00:00Z",
        properties={"gsd": 1.0},
    )
    stack.stack.publish([sources_fixtures.stac_server.collection("naip")], [item])
    return profile, bounds


def test_naip_imagery_from_stac_matches_the_local_file(stack, tiny_campaign, tmp_path):
    """4-band RGB-NIR imagery (collection `naip`, asset `image`) read onto a UTM grid, bilinear."""
    from autoseg.sources.base import GridSpec, LayerRequest
    from autoseg.sources.local import LocalSource
    from autoseg.sources.registry import open_source

    src = tiny_campaign / "rasters" / "naip_1m.tif"
    profile, bounds = _publish_naip(stack, src)

    # a 300 m x 200 m window inside the imagery, on a grid offset by half a pixel from the source
    x0, y0 = bounds.left + 200.5, bounds.bottom + 150.5
    grid = GridSpec(str(profile["crs"]), (x0, y0, x0 + 300, y0 + 200), 1.0)
    request = LayerRequest("imagery", grid)
    remote = open_source(
        "planetary-computer",
        collection="naip",
        url=stack.api_url,
        cache_dir=str(tmp_path / "c"),
        dates=("2024-01-01", "2024-12-31"),
    ).read(request)
    local = LocalSource(src).read(request)
    assert remote.data.shape == local.data.shape == (4, 200, 300)
    # NAIP's nodata is 0 (Planetary Computer's convention): dark NIR pixels of water read as NaN
    valid = np.isfinite(remote.data)
    assert valid.mean() > 0.95 and (local.data[~valid] < 8).all()
    diff = np.abs(remote.data[valid].astype(np.float64) - local.data[valid].astype(np.float64))
    assert diff.mean() < 1.0 and np.percentile(diff, 99) < 4.0  # 8-bit digital numbers


def test_land_cover_crf_conditioned_on_naip_from_stac(stack, tiny_campaign, tmp_path):
    """`refinement: {method: crf}` with `sources.imagery` from the STAC API: acquired, cached, used."""
    import json

    campaign = tmp_path / "campaign"
    shutil.copytree(tiny_campaign, campaign)
    _publish_naip(stack, campaign / "rasters" / "naip_1m.tif")
    text = (campaign / "campaign.yaml").read_text()
    text = text.replace(
        "labels:\n",
        "refinement: {method: crf, preset: rgbnir, imagery_margin_m: 300}\nlabels:\n",
        1,
    )
    (campaign / "campaign.yaml").write_text(text)
    camp = load_campaign(campaign)
    override = {
        "imagery": {
            "provider": "planetary-computer",
            "collection": "naip",
            "url": stack.api_url,
            "cache_dir": str(tmp_path / "stac-cache"),
            "dates": ["2024-01-01", "2024-12-31"],
        }
    }
    camp = type(camp)(camp.root, with_source_overrides(camp.config, override), camp.trajectories)
    folder = prepare_terrain(camp, tmp_path / "cache")
    meta = json.loads((folder / "terrain.json").read_text())
    imagery = meta["detail"]["imagery"]
    assert (
        imagery.startswith(str(tmp_path / "cache" / "imagery"))
        and meta["detail"]["coverage"] > 0.05
    )
    with rasterio.open(imagery) as ds:
        assert ds.count == 4 and ds.res == (1.0, 1.0)
    terrain, tmeta = load_prepared_terrain(folder)
    assert tmeta["landcover_scheme"] == "crf7" and terrain.has_detail
    # reruns reuse the acquired imagery and the refined raster: no request reaches the API
    stack.proxy.reset()
    import shutil as _sh

    _sh.rmtree(folder)
    assert prepare_terrain(camp, tmp_path / "cache") == folder
    assert json.loads((folder / "terrain.json").read_text())["detail"]["reused"] is True
    assert stack.proxy.requests() == []
