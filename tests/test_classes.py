"""Class schemes and mappings (autoseg/classes.py + autoseg/data/classes.yaml)."""

import numpy as np
import pytest

from autoseg import classes
from autoseg.classes import SKY, UNKNOWN, lookup_table, map_labels, scheme

DW = np.arange(9, dtype=np.uint8)  # water trees grass flooded crops shrub built bare snow
# snow and ice is don't-care (255) everywhere, as in the paper's code (classes.yaml, mappings)


def test_dynamic_world_to_cm6():
    # water, trees, low_vegetation x4 (grass, flooded, crops, shrub), built, ground, ignore
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm6"), [0, 1, 2, 2, 2, 2, 3, 4, 255]
    )


def test_dynamic_world_to_cm5():
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm5"), [0, 1, 1, 1, 1, 1, 2, 3, 255]
    )


def test_dynamic_world_to_cm3():
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm3"), [0, 1, 1, 1, 1, 1, 1, 1, 255]
    )


@pytest.mark.parametrize(("dst", "sky_id"), [("cm6", 5), ("cm5", 4), ("cm3", 2)])
def test_render_codes(dst, sky_id):
    out = map_labels(np.array([[SKY, UNKNOWN]], dtype=np.uint8), "dynamic-world", dst)
    np.testing.assert_array_equal(out, [[sky_id, UNKNOWN]])
    assert scheme(dst).name_of(sky_id) == "sky"


def test_ids_outside_scheme_become_ignore():
    out = map_labels(np.array([9, 100, 253], dtype=np.uint8), "dynamic-world", "cm6")
    np.testing.assert_array_equal(out, [UNKNOWN] * 3)


def test_composition_equals_direct_mapping():
    labels = np.array([[0, 1, 2, 3, 4, 5, 6, 7, 8, SKY, UNKNOWN]], dtype=np.uint8)
    via_cm6 = map_labels(map_labels(labels, "dynamic-world", "cm6"), "cm6", "cm3")
    direct = map_labels(labels, "dynamic-world", "cm3")
    np.testing.assert_array_equal(via_cm6, direct)
    np.testing.assert_array_equal(direct, [[0, 1, 1, 1, 1, 1, 1, 1, 255, 2, 255]])
    # the same over every id, and for cm6 -> cm5 -> cm3 vs cm6 -> cm3
    all_ids = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(
        lookup_table("cm5", "cm3")[lookup_table("cm6", "cm5")[all_ids]], lookup_table("cm6", "cm3")
    )


def test_other_products_ignore_their_nodata():
    io = map_labels(np.array([0, 1, 2, 7, 10, 11], dtype=np.uint8), "io-lulc", "cm6")
    np.testing.assert_array_equal(io, [UNKNOWN, 0, 1, 3, UNKNOWN, 2])
    wc = map_labels(np.array([0, 10, 50, 80, 95], dtype=np.uint8), "esa-worldcover", "cm6")
    np.testing.assert_array_equal(wc, [UNKNOWN, 1, 3, 0, 1])


def test_identity_mapping():
    ids = np.array([0, 1, 2, 3, 4, 5, 9, SKY, UNKNOWN], dtype=np.uint8)
    np.testing.assert_array_equal(map_labels(ids, "cm6", "cm6"), [0, 1, 2, 3, 4, 5, 255, 5, 255])


def test_scheme_contents():
    cm6 = scheme("cm6")
    assert cm6.names == ("water", "trees", "low_vegetation", "built", "ground", "sky")
    assert cm6.ids == (0, 1, 2, 3, 4, 5)
    assert scheme("cm5").names == ("water", "vegetation", "built", "ground", "sky")
    assert scheme("cm3").names == ("water", "land", "sky")
    assert classes.class_sets() == ["cm6", "cm5", "cm3"]
    table = cm6.color_table()
    assert table.shape == (256, 3) and table.dtype == np.uint8
    assert tuple(table[0]) == (0x2F, 0x6F, 0xD6) and tuple(table[255]) == (0, 0, 0)


def test_unknown_scheme_and_missing_mapping_errors():
    with pytest.raises(KeyError, match="known schemes.*cm6"):
        scheme("cm7")
    with pytest.raises(KeyError, match="known schemes"):
        lookup_table("dynamic-world", "nope")
    with pytest.raises(KeyError, match="no class mapping from 'cm3' to 'cm6'"):
        lookup_table("cm3", "cm6")
    with pytest.raises(KeyError, match="classes are"):
        scheme("cm6").id_of("road")
    with pytest.raises(KeyError, match="ids are"):
        scheme("cm6").name_of(9)


def test_map_labels_rejects_out_of_range():
    with pytest.raises(ValueError, match="0..255"):
        map_labels(np.array([300]), "dynamic-world", "cm6")
    np.testing.assert_array_equal(map_labels(np.array([6]), "dynamic-world", "cm6"), [3])


def test_lookup_tables_are_read_only():
    lut = lookup_table("dynamic-world", "cm6")
    with pytest.raises(ValueError):
        lut[0] = 3
    assert lookup_table("dynamic-world", "cm6")[0] == 0


def _name(scheme_name: str, class_id: int) -> str:
    s = scheme(scheme_name)
    return s.name_of(class_id) if class_id in s.ids else f"id {class_id}"


def _products_with_both() -> list[str]:
    pairs = classes.direct_mappings()
    return sorted(a for a, b in pairs if b == "cm6" and (a, "crf7") in pairs and a != "crf7")


def test_every_product_has_both_mappings():
    # the pipeline maps the base land cover to crf7 whenever it refines: a product mapped only to
    # cm6 would fail there; and no product may be left out of the agreement test below
    pairs = classes.direct_mappings()
    to_cm6 = {a for a, b in pairs if b == "cm6" and a != "crf7"}
    to_crf7 = {a for a, b in pairs if b == "crf7"}
    assert to_cm6 == to_crf7 == set(_products_with_both())
    assert {
        "dynamic-world",
        "io-lulc",
        "esa-worldcover",
        "chesapeake-7",
        "chesapeake-13",
        "openearthmap",
    } <= to_cm6


@pytest.mark.parametrize("product", _products_with_both())
def test_refined_and_unrefined_paths_agree(product):
    """product -> cm6 equals product -> crf7 -> cm6 for every id (and so for cm5 / cm3).

    A refined run writes crf7 ids and is evaluated through crf7 -> cm6; an unrefined run maps the
    product to cm6 directly: the two must give every class of the product the same CM class.
    """
    ids = np.array([i for i in range(256) if i != SKY], dtype=np.uint8)
    to_crf7 = lookup_table(product, "crf7")
    for cs in classes.class_sets():
        direct = lookup_table(product, cs)
        via_crf7 = lookup_table("crf7", cs)[to_crf7[ids]]
        bad = [
            f"{_name(product, i)}: {direct[i]} direct, {v} via crf7"
            for i, v in zip(ids, via_crf7, strict=True)
            if direct[i] != v
        ]
        assert not bad, f"{product} -> {cs} disagrees with {product} -> crf7 -> {cs}: {bad}"
        # the coarser sets follow cm6, render codes included
        via_cm6 = lookup_table("cm6", cs)[lookup_table(product, "cm6")]
        np.testing.assert_array_equal(via_cm6, direct)
    assert set(np.unique(to_crf7[np.asarray(scheme(product).ids)])) - {UNKNOWN} <= set(
        scheme("crf7").ids
    )


SNOW = {"dynamic-world": "snow_and_ice", "io-lulc": "snow_ice", "esa-worldcover": "snow_and_ice"}


@pytest.mark.parametrize("product", sorted(SNOW))
@pytest.mark.parametrize("dst", ["cm6", "cm5", "cm3", "crf7"])
def test_snow_and_ice_is_dont_care_everywhere(product, dst):
    # the paper's code treats snow / ice as don't-care (255); so does every path here
    snow = scheme(product).id_of(SNOW[product])
    assert lookup_table(product, dst)[snow] == UNKNOWN


def test_mangroves_are_trees_on_both_paths():
    mangroves = np.array([scheme("esa-worldcover").id_of("mangroves")], dtype=np.uint8)
    np.testing.assert_array_equal(map_labels(mangroves, "esa-worldcover", "cm6"), [1])
    crf = map_labels(mangroves, "esa-worldcover", "crf7")
    assert scheme("crf7").name_of(crf[0]) == "trees"
    np.testing.assert_array_equal(map_labels(crf, "crf7", "cm6"), [1])


def test_chesapeake_13():
    ches = scheme("chesapeake-13")
    assert ches.ids == tuple(range(1, 14))
    # colours: the color-hint of Planetary Computer's chesapeake-lc-13 collection template
    hints = "00C5FF 00A884 267300 4CE600 A3FF73 FFAA00 FF0000 9C9C9C 000000 737300 E6E600 FFFF73"
    hints += " C500FF"
    assert ches.colors == tuple(
        (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)) for h in hints.split()
    )
    assert ches.name_of(10) == "tree_canopy_over_structures"
    ids = np.arange(0, 15, dtype=np.uint8)  # 0 (nodata) and 14 are no classes of the product
    # water, wetland, tree, shrub, low veg -> low_vegetation/trees; barren ground; built x3;
    # tree canopy over structures / impervious surfaces / roads -> trees; Aberdeen ignore
    np.testing.assert_array_equal(
        map_labels(ids, "chesapeake-13", "cm6"),
        [255, 0, 2, 1, 2, 2, 4, 3, 3, 3, 1, 1, 1, 255, 255],
    )
    crf7 = [scheme("crf7").name_of(i) for i in map_labels(ids[1:13], "chesapeake-13", "crf7")]
    assert crf7 == [
        "water", "wetland", "trees", "shrub", "low_vegetation", "bare", "built", "built",
        "built", "trees", "trees", "trees",
    ]  # fmt: skip


def test_chesapeake_7_follows_its_template():
    ches = scheme("chesapeake-7")
    hints = "00C5FF 267300 A3FF73 FFAA00 9C9C9C 000000 C500FF".split()
    assert ches.colors == tuple((int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)) for h in hints)
    assert "value 15 is the product's nodata" in ches.description
    np.testing.assert_array_equal(
        map_labels(np.arange(0, 8, dtype=np.uint8), "chesapeake-7", "cm6"),
        [255, 0, 1, 2, 4, 3, 3, 255],
    )


def test_openearthmap():
    oem = scheme("openearthmap")
    assert oem.names == (
        "unknown", "bareland", "rangeland", "developed_space", "road", "tree", "water",
        "agriculture_land", "building",
    )  # fmt: skip
    assert oem.colors[1] == (128, 0, 0) and oem.colors[8] == (222, 31, 7)
    ids = np.arange(0, 10, dtype=np.uint8)
    # unknown ignore; bareland ground; rangeland low_veg; developed space, road built; tree;
    # water; agriculture low_veg; building built; 9 is no class
    np.testing.assert_array_equal(
        map_labels(ids, "openearthmap", "cm6"), [255, 4, 2, 3, 3, 1, 0, 2, 3, 255]
    )
    np.testing.assert_array_equal(
        map_labels(ids, "openearthmap", "cm3"), [255, 1, 1, 1, 1, 1, 0, 1, 1, 255]
    )
    crf7 = [scheme("crf7").name_of(i) for i in map_labels(ids[1:9], "openearthmap", "crf7")]
    assert crf7 == [
        "bare", "low_vegetation", "built", "built", "trees", "water", "low_vegetation", "built",
    ]  # fmt: skip
