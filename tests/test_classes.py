"""Class schemes and mappings (autoseg/classes.py + autoseg/data/classes.yaml)."""

import numpy as np
import pytest

from autoseg import classes
from autoseg.classes import SKY, UNKNOWN, lookup_table, map_labels, scheme

DW = np.arange(9, dtype=np.uint8)  # water trees grass flooded crops shrub built bare snow


def test_dynamic_world_to_cm6():
    # water, trees, low_vegetation x4 (grass, flooded, crops, shrub), built, ground x2
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm6"), [0, 1, 2, 2, 2, 2, 3, 4, 4]
    )


def test_dynamic_world_to_cm5():
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm5"), [0, 1, 1, 1, 1, 1, 2, 3, 3]
    )


def test_dynamic_world_to_cm3():
    np.testing.assert_array_equal(
        map_labels(DW, "dynamic-world", "cm3"), [0, 1, 1, 1, 1, 1, 1, 1, 1]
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
    np.testing.assert_array_equal(direct, [[0, 1, 1, 1, 1, 1, 1, 1, 1, 2, 255]])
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
