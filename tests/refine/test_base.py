"""The majority vote of Alg. 1 on hand-computed cases (autoseg/refine/base.py)."""

import numpy as np
import pytest

from autoseg.refine.base import NoRefinement, Segments, vote

U = 255


def test_partition_vote_hand_computed():
    projected = np.array([[0, 0, 1, U], [1, 1, 1, 2]], dtype=np.uint8)
    label_map = np.array([[0, 0, 0, 1], [0, 2, 2, 1]], dtype=np.int32)
    # seg 0: {0, 0, 1, 1} -> tie, smallest id 0; seg 1: {255, 2} -> 2 (unknown does not vote,
    # and the unknown pixel takes the segment's class); seg 2: {1, 1} -> 1
    out = vote(projected, Segments(label_map=label_map))
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, [[0, 0, 0, 2], [0, 1, 1, 2]])


def test_partition_holes_keep_projected_and_unknown_only_segment_stays_unknown():
    projected = np.array([[3, 3, U, U], [4, 3, U, 2]], dtype=np.uint8)
    label_map = np.array([[0, -1, 1, 1], [0, 0, 1, -1]], dtype=np.int32)
    # seg 0: {3, 4, 3} -> 3; (0,1) and (1,3) are holes; seg 1 has only unknown pixels
    out = vote(projected, Segments(label_map=label_map))
    np.testing.assert_array_equal(out, [[3, 3, U, U], [3, 3, U, 2]])


def test_partition_with_noncontiguous_ids_and_majority():
    projected = np.array([[1, 1, 1, 2, 2, 0]], dtype=np.uint8)
    label_map = np.array([[70, 70, 70, 70, 70, 5]], dtype=np.int64)
    out = vote(projected, Segments(label_map=label_map))
    np.testing.assert_array_equal(out, [[1, 1, 1, 1, 1, 0]])


def test_partition_matches_reference_loop_on_random_case():
    rng = np.random.default_rng(7)
    projected = rng.integers(0, 6, size=(40, 50)).astype(np.uint8)
    projected[rng.random((40, 50)) < 0.2] = U
    label_map = rng.integers(-1, 30, size=(40, 50)).astype(np.int32)
    out = vote(projected, Segments(label_map=label_map))
    expected = projected.copy()
    for s in range(30):  # reference implementation, one segment at a time
        inside = label_map == s
        votes = projected[inside & (projected != U)]
        if votes.size:
            counts = np.bincount(votes, minlength=256)
            expected[inside] = int(np.argmax(counts))
    np.testing.assert_array_equal(out, expected)


def test_mask_stack_paint_order_overlap_holes_and_votes_on_projection():
    projected = np.array([[0, 0, 1], [0, 1, 1], [2, 2, U]], dtype=np.uint8)
    big = np.ones((3, 3), dtype=bool)  # {0:3, 1:3, 2:2} -> tie -> 0
    right = np.zeros((3, 3), dtype=bool)
    right[:, 2] = True  # projected {1, 1, 255} -> 1 (votes on L, not on what `big` painted)
    corner = np.zeros((3, 3), dtype=bool)
    corner[2, 2] = True  # only unknown: does not vote, paints nothing
    out = vote(projected, Segments(masks=np.stack([big, right, corner])))
    np.testing.assert_array_equal(out, [[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    # reversed order: the big mask is painted last and wins everywhere
    out = vote(projected, Segments(masks=np.stack([corner, right, big])))
    np.testing.assert_array_equal(out, np.zeros((3, 3)))


def test_mask_stack_uncovered_pixels_keep_projected():
    projected = np.array([[5, 5, 4], [4, 4, U]], dtype=np.uint8)
    m = np.array([[True, True, True], [False, False, False]])
    out = vote(projected, Segments(masks=m[None]))
    np.testing.assert_array_equal(out, [[5, 5, 5], [4, 4, U]])


def test_mask_stack_empty_and_all_unknown():
    projected = np.array([[1, U], [U, 2]], dtype=np.uint8)
    empty = Segments(masks=np.zeros((0, 2, 2), dtype=bool))
    np.testing.assert_array_equal(vote(projected, empty), projected)
    unknown = np.full((2, 2), U, dtype=np.uint8)
    masks = Segments(masks=np.ones((1, 2, 2), dtype=bool))
    np.testing.assert_array_equal(vote(unknown, masks), unknown)


def test_none_refiner_is_identity():
    projected = np.array([[1, 2], [U, 0]], dtype=np.uint8)
    segs = NoRefinement().generate(np.zeros((2, 2), dtype=np.uint8))
    assert segs.count == 0
    np.testing.assert_array_equal(vote(projected, segs), projected)


def test_int_projected_is_accepted_and_out_of_range_rejected():
    projected = np.array([[1, 1], [2, 255]], dtype=np.int64)
    out = vote(projected, Segments(label_map=np.zeros((2, 2), dtype=np.int32)))
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, [[1, 1], [1, 1]])
    with pytest.raises(ValueError, match="0..255"):
        vote(np.array([[300]]), Segments(label_map=np.zeros((1, 1), dtype=np.int32)))


def test_bad_segments_and_shapes():
    with pytest.raises(ValueError, match="exactly one"):
        Segments()
    with pytest.raises(ValueError, match="boolean"):
        Segments(masks=np.zeros((2, 2, 2), dtype=np.uint8))
    with pytest.raises(ValueError, match="2-D"):
        Segments(label_map=np.zeros((2, 2, 2), dtype=np.int32))
    with pytest.raises(ValueError, match="differ in shape"):
        vote(np.zeros((2, 3), np.uint8), Segments(label_map=np.zeros((3, 2), np.int32)))


def test_segments_count():
    assert Segments(label_map=np.array([[0, 0, 4], [-1, 4, 9]])).count == 3
    assert Segments(masks=np.zeros((5, 2, 2), dtype=bool)).count == 5


def test_vote_purity_is_the_winners_share_of_the_votes():
    from autoseg.refine.base import vote_with_purity

    projected = np.array([[0, 0, 1, U], [1, 1, 1, 2]], dtype=np.uint8)
    label_map = np.array([[0, 0, 0, 1], [0, 2, 2, -1]], dtype=np.int32)
    out, purity = vote_with_purity(projected, Segments(label_map=label_map))
    np.testing.assert_array_equal(out, vote(projected, Segments(label_map=label_map)))
    # seg 0: {0, 0, 1, 1} -> 2 of 4; seg 1: only unknown -> no vote (NaN); seg 2: {1, 1}; hole NaN
    np.testing.assert_allclose(purity, [[0.5, 0.5, 0.5, np.nan], [0.5, 1.0, 1.0, np.nan]])
    masks = np.zeros((2, 2, 4), dtype=bool)
    masks[0] = True  # {0: 2, 1: 4, 2: 1} -> 1, purity 4 / 7
    masks[1, 0, :2] = True  # {0, 0} -> 0, purity 1, painted last
    _, purity = vote_with_purity(projected, Segments(masks=masks))
    np.testing.assert_allclose(purity, [[1, 1, 4 / 7, 4 / 7], [4 / 7] * 4], rtol=1e-6)
