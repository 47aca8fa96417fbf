import textwrap

import numpy as np
import pytest

from autoseg.config import CampaignError, load_config, parse_config

GOOD = textwrap.dedent(
    """\
    name: test
    camera:
      width: 640
      height: 512
      fx: 600.0
      fy: 600.0
      cx: 319.5
      cy: 255.5
      distortion: [-0.2, 0.05, 0.0, 0.0, 0.0]
      mount:
        quaternion_wxyz: [1, 0, 0, 0]
        translation_m: [0.1, 0, 0.05]
    poses:
      attitude: body_to_ned
      altitude: orthometric
    sources:
      landcover: {provider: local, path: rasters/lc.tif, scheme: dynamic-world}
      elevation: {provider: local, path: rasters/dem.tif}
    labels: {scheme: cm6}
    """
)


def test_good_config_parses_with_defaults():
    cfg = parse_config(GOOD)
    assert cfg.camera.distortion == (-0.2, 0.05, 0.0, 0.0, 0.0)
    assert cfg.terrain.forward_m == 10_000 and cfg.terrain.n_range == 250
    assert cfg.sources.landcover.options == {"path": "rasters/lc.tif", "scheme": "dynamic-world"}
    assert cfg.poses.time_offset_s == 0.0


def _error(text: str) -> str:
    with pytest.raises(CampaignError) as info:
        parse_config(text, source="c.yaml")
    return str(info.value)


def test_missing_key_names_line_and_key():
    msg = _error(GOOD.replace("  fx: 600.0\n", ""))
    assert "c.yaml:2: camera.fx: required key `fx` is missing" in msg


def test_unknown_key_is_reported_with_its_line():
    msg = _error(GOOD.replace("  fy: 600.0", "  fy: 600.0\n  fz: 1.0"))
    assert "c.yaml:7: camera.fz: unknown key `fz`" in msg


def test_non_unit_mount_quaternion():
    msg = _error(GOOD.replace("[1, 0, 0, 0]", "[1, 0, 0, 0.5]"))
    assert "c.yaml:11" in msg and "norm 1.118034" in msg and "unit quaternion" in msg


def test_ellipsoid_takes_a_constant_n_or_a_geoid_grid():
    grid = parse_config(GOOD.replace("altitude: orthometric", "altitude: ellipsoid"))
    assert grid.poses.geoid_height_m is None and grid.poses.geoid_grid is None  # EGM96 then
    ok = parse_config(
        GOOD.replace("altitude: orthometric", "altitude: ellipsoid\n  geoid_height_m: -33.1")
    )
    assert ok.poses.geoid_height_m == -33.1
    named = parse_config(
        GOOD.replace(
            "altitude: orthometric", "altitude: ellipsoid\n  geoid_grid: us_noaa_g2018u0.tif"
        )
    )
    assert named.poses.geoid_grid == "us_noaa_g2018u0.tif"
    both = _error(
        GOOD.replace(
            "altitude: orthometric",
            "altitude: ellipsoid\n  geoid_height_m: -33.1\n  geoid_grid: egm96_15.gtx",
        )
    )
    assert (
        "c.yaml:13: poses: give" in both and "either geoid_height_m" in both and "not both" in both
    )
    unused = _error(
        GOOD.replace("altitude: orthometric", "altitude: orthometric\n  geoid_grid: g.gtx")
    )
    assert "geoid_grid is used only with altitude 'ellipsoid'" in unused


def test_bad_altitude_mode_and_scheme():
    msg = _error(
        GOOD.replace("altitude: orthometric", "altitude: agl").replace("dynamic-world}", "dw}")
    )
    assert (
        "poses.altitude" in msg
        and "sources.landcover.scheme" in msg
        and "unknown land cover scheme 'dw'" in msg
    )


def test_principal_point_outside_image():
    msg = _error(GOOD.replace("cy: 255.5", "cy: 900"))
    assert "principal point" in msg


def test_yaml_syntax_error_has_line():
    msg = _error(GOOD.replace("  fy: 600.0", "  fy: [600.0"))
    assert msg.startswith("c.yaml:") and "not valid YAML" in msg


def test_local_source_needs_path():
    msg = _error(GOOD.replace("{provider: local, path: rasters/dem.tif}", "{provider: local}"))
    assert "sources.elevation" in msg and "needs `path:`" in msg


def test_dataset_label_scheme_with_mapping():
    text = GOOD.replace(
        "labels: {scheme: cm6}",
        "labels:\n  scheme: river-set\n  mapping: {0: water, 1: trees, 2: ignore, 3: sky}",
    )
    cfg = parse_config(text)
    lut = cfg.labels.lookup_table("cm3")
    assert lut[0] == 0 and lut[1] == 1 and lut[2] == 255 and lut[3] == 2 and lut[9] == 255
    msg = _error(GOOD.replace("labels: {scheme: cm6}", "labels: {scheme: river-set}"))
    assert "mapping" in msg


def test_truth_cannot_be_evaluated_finer_than_it_is():
    cfg = parse_config(GOOD.replace("labels: {scheme: cm6}", "labels: {scheme: cm3}"))
    with pytest.raises(CampaignError, match="cannot be evaluated"):
        cfg.labels.lookup_table("cm6")
    np.testing.assert_array_equal(cfg.labels.lookup_table("cm3")[:3], [0, 1, 2])


def test_load_config_missing_file(tmp_path):
    with pytest.raises(CampaignError, match="does not exist"):
        load_config(tmp_path)


def test_source_overrides_replace_or_amend_layers():
    from autoseg.config import with_source_overrides

    cfg = parse_config(GOOD)
    assert with_source_overrides(cfg, None) is cfg
    new = with_source_overrides(
        cfg,
        {
            "landcover": {"provider": "planetary-computer", "collection": "io-lulc-annual-v02"},
            "elevation": {"resolution_m": 5},
        },
    )
    assert (
        new.sources.landcover.provider == "planetary-computer"
        and new.sources.landcover.scheme is None
    )
    assert (
        new.sources.elevation.path == "rasters/dem.tif" and new.sources.elevation.resolution_m == 5
    )
    assert cfg.sources.landcover.provider == "local"  # the original is untouched
    with pytest.raises(CampaignError, match="unknown layer 'dem'"):
        with_source_overrides(cfg, {"dem": {"provider": "local", "path": "x.tif"}})
    with pytest.raises(CampaignError, match="sources override is invalid: sources.elevation"):
        with_source_overrides(cfg, {"elevation": {"provider": "local"}})
