"""open_source: each provider's options validated with clear messages."""

from __future__ import annotations

from datetime import date

import pytest

from autoseg.sources.earthengine import EarthEngineSource
from autoseg.sources.local import LocalSource
from autoseg.sources.registry import SourceOptionsError, open_source, validate_options
from autoseg.sources.stac import PlanetaryComputerSource


def test_planetary_computer_options(tmp_path):
    src = open_source(
        "planetary-computer",
        collection="io-lulc-annual-v02",
        dates=["2023-01-01", "2023-12-31"],
        cache_dir=str(tmp_path),
        retries={"attempts": 2, "base_delay_s": 0.1},
    )
    assert isinstance(src, PlanetaryComputerSource)
    assert src.asset == "data" and src.scheme == "io-lulc" and src.kind == "landcover"
    assert src.dates == (date(2023, 1, 1), date(2023, 12, 31)) and src.retry.attempts == 2
    assert src.cache.root == tmp_path
    assert open_source("planetary-computer", collection="esa-worldcover", cache=False).cache is None
    assert open_source("planetary-computer", collection="esa-worldcover").asset == "map"


@pytest.mark.parametrize(
    "provider, options, match",
    [
        (
            "planetary-computer",
            {"collection": "io-lulc-annual-v02", "colection": "x"},
            r"unknown option 'colection'",
        ),
        ("planetary-computer", {}, r"missing option 'collection'"),
        ("planetary-computer", {"collection": "my-col"}, r"give `asset:` and `kind:`"),
        (
            "planetary-computer",
            {"collection": "io-lulc-annual-v02", "scheme": "dynamic-world"},
            r"holds 'io-lulc' classes",
        ),
        ("planetary-computer", {"collection": "3dep-seamless", "gsd": 5}, r"gsd \[10.0, 30.0\]"),
        ("planetary-computer", {"collection": "naip", "url": "ftp://x"}, r"http\(s\) URL"),
        (
            "planetary-computer",
            {"collection": "naip", "dates": ["2023-05-01", "2023-01-01"]},
            r"start <= end",
        ),
        ("planetary-computer", {"collection": "naip", "min_coverage": 2}, r"min_coverage"),
        ("planetary-computer", {"collection": "naip", "sign": "maybe"}, r"sign"),
        ("earth-engine", {"service_account_key": "/nonexistent/key.json"}, r"does not exist"),
        ("earth-engine", {"tile_size": 4}, r"tile_size"),
        ("local", {}, r"missing option 'path'"),
        ("sentinel-hub", {}, r"unknown provider 'sentinel-hub'"),
    ],
)
def test_bad_options_are_named(provider, options, match):
    with pytest.raises(SourceOptionsError, match=match) as e:
        open_source(provider, **options)
    assert str(e.value).startswith("sources:")


def test_other_providers():
    assert isinstance(open_source("local", path="/x.tif", scheme="dynamic-world"), LocalSource)
    ee_src = open_source(
        "earth-engine", project="p", dates=["2023-06-01", "2023-08-31"], max_concurrent=2
    )
    assert (
        isinstance(ee_src, EarthEngineSource)
        and ee_src.max_concurrent == 2
        and ee_src.project == "p"
    )
    assert (
        validate_options(
            "planetary-computer", collection="custom", asset="dem", kind="elevation"
        ).kind
        == "elevation"
    )
