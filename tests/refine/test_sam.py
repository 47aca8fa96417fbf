"""SAM generator: the tiny model through the real loader and SamAutomaticMaskGenerator, the error
paths, the mask cache, and the vote on SAM-shaped (overlapping, holed, partial) masks."""

from __future__ import annotations

import pickle
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("segment_anything")

from autoseg.refine.base import Segments, vote  # noqa: E402
from autoseg.refine.registry import make_generator, make_refiner  # noqa: E402
from autoseg.refine.sam import (  # noqa: E402
    CHECKPOINT_ENV,
    SamCheckpointError,
    SamGenerator,
    _rle_to_mask,
    load_masks,
    records_to_segments,
    save_masks,
)
from autoseg.refine.sam_tiny import (  # noqa: E402
    TINY_POINTS_PER_SIDE,
    TINY_SAM,
    write_tiny_sam_checkpoint,
)

H, W = 96, 128  # small frames: the tiny model's cost is per mask pixel


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    return write_tiny_sam_checkpoint(tmp_path_factory.mktemp("sam") / "tiny_sam.pth", seed=0)


@pytest.fixture(scope="module")
def first_run(tiny_ckpt, tmp_path_factory):
    """``(generator, segments, cache dir)``: SAM once on :func:`_frame` with a mask cache."""
    cache = tmp_path_factory.mktemp("sam-cache")
    gen = _gen(tiny_ckpt, cache_dir=cache)
    return gen, gen.generate(_frame()), cache


def _frame(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    base = ((xx // 32 + yy // 24) % 2) * 120 + 60
    return (base + rng.normal(0, 6, (H, W))).clip(0, 255).astype(np.uint8)


def _gen(ckpt, **kw) -> SamGenerator:
    return SamGenerator(
        ckpt, architecture=TINY_SAM, points_per_side=TINY_POINTS_PER_SIDE, device="cpu", **kw
    )


# --- the real model through the real generator --------------------------------------------------


def test_tiny_sam_masks_come_back_and_vote_runs(first_run):
    gen, seg, _ = first_run
    assert gen.model_type == "custom" and gen.device == "cpu" and gen.precision == "fp32"
    assert seg.masks is not None and seg.masks.dtype == bool
    assert seg.masks.shape[1:] == (H, W) and seg.count >= 1
    areas = seg.masks.sum(axis=(1, 2))
    assert np.all(areas > 0) and np.all(np.diff(areas) <= 0)  # large first

    projected = np.zeros((H, W), np.uint8)
    projected[:, W // 2 :] = 3
    projected[:8] = 255
    out = vote(projected, seg)
    # expected by hand: paint each mask's majority (ties -> smaller id) in stack order
    expect = projected.copy()
    for m in seg.masks:
        v = projected[m & (projected != 255)]
        if v.size:
            expect[m] = np.bincount(v, minlength=256).argmax()
    np.testing.assert_array_equal(out, expect)
    uncovered = ~seg.masks.any(axis=0)
    np.testing.assert_array_equal(out[uncovered], projected[uncovered])


@pytest.mark.slow  # a SAM model through the registry (27 s on the shared 2-core machine)
def test_registry_builds_sam_and_refines(tiny_ckpt):
    opts = dict(
        checkpoint=str(tiny_ckpt),
        architecture=TINY_SAM.to_dict(),
        points_per_side=TINY_POINTS_PER_SIDE,
        device="cpu",
    )
    gen = make_generator("sam", **opts)
    assert isinstance(gen, SamGenerator) and gen.name == "sam"
    img = _frame(1)
    projected = np.where(np.arange(W)[None, :] < 40, 1, 2).astype(np.uint8).repeat(H, 0)
    refined = make_refiner("sam", **opts).refine(img, projected)
    np.testing.assert_array_equal(refined, vote(projected, gen.generate(img)))


@pytest.mark.slow  # batched and single SAM encodings (76 s on the shared 2-core machine)
def test_batched_encoding_matches_single_frames(tiny_ckpt):
    frames = [_frame(s) for s in range(3)]
    single = [_gen(tiny_ckpt, batch_size=1).generate(f) for f in frames]
    gen = _gen(tiny_ckpt, batch_size=2)
    calls = []
    hook = gen._loaded.model.image_encoder.register_forward_hook(
        lambda mod, inp, out: calls.append(inp[0].shape[0])
    )
    try:
        batched = gen.generate_batch(frames)
    finally:
        hook.remove()
    assert calls == [2, 1]  # two encoder passes for three frames; the AMG reused them
    for a, b in zip(single, batched, strict=True):
        np.testing.assert_array_equal(a.masks, b.masks)


def test_model_loaded_once_per_process_and_pickles_as_options(tiny_ckpt):
    a, b = _gen(tiny_ckpt), _gen(tiny_ckpt, box_nms_thresh=0.7)
    assert a._loaded.model is b._loaded.model
    assert a.settings_key != b.settings_key
    c = pickle.loads(pickle.dumps(a))
    assert c._loaded.model is a._loaded.model and c.settings_key == a.settings_key
    assert len(pickle.dumps(a)) < 2000  # options only, no weights


@pytest.mark.slow  # two full SAM generator runs (21 s on the shared 2-core machine)
def test_points_per_batch_does_not_change_masks(tiny_ckpt):
    img = _frame(2)
    a = _gen(tiny_ckpt, points_per_batch=64).generate(img)
    b = _gen(tiny_ckpt, points_per_batch=7).generate(img)
    np.testing.assert_array_equal(a.masks, b.masks)
    assert (
        _gen(tiny_ckpt, points_per_batch=64).settings_key
        == _gen(tiny_ckpt, points_per_batch=7).settings_key
    )


def test_bad_frame_is_a_clear_error(tiny_ckpt):
    with pytest.raises(ValueError, match=r"uint8 \(H, W\)"):
        _gen(tiny_ckpt).generate(np.zeros((H, W, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        _gen(tiny_ckpt).generate(np.zeros((H, W), np.float32))


def test_unknown_option_is_a_clear_error(tiny_ckpt):
    with pytest.raises(TypeError, match="box_nms_thresh"):
        _gen(tiny_ckpt, box_nms=0.5)


# --- checkpoint errors, at construction --------------------------------------------------------


def test_missing_checkpoint_says_where_and_which_sizes(tmp_path):
    with pytest.raises(SamCheckpointError) as e:
        SamGenerator(tmp_path / "nope.pth")
    msg = str(e.value)
    for needle in (
        "nope.pth",
        "does not exist",
        "vit_h",
        "vit_l",
        "vit_b",
        "358 MB",
        CHECKPOINT_ENV,
        "sam_vit_h_4b8939.pth",
    ):
        assert needle in msg
    assert isinstance(e.value, RuntimeError) and isinstance(e.value, ValueError)


def test_no_checkpoint_configured_points_to_default_location(tmp_path, monkeypatch):
    monkeypatch.delenv(CHECKPOINT_ENV, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    with pytest.raises(SamCheckpointError, match=r"\.cache/autoseg/sam/sam_vit_b_01ec64\.pth"):
        SamGenerator(model_type="vit_b")


def test_checkpoint_from_environment(tiny_ckpt, monkeypatch, tmp_path):
    monkeypatch.setenv(CHECKPOINT_ENV, str(tiny_ckpt))
    gen = SamGenerator(architecture=TINY_SAM, points_per_side=4, device="cpu")
    assert gen.checkpoint == tiny_ckpt.resolve()
    monkeypatch.setenv(CHECKPOINT_ENV, str(tmp_path / "gone.pth"))
    with pytest.raises(SamCheckpointError, match=rf"gone\.pth \(from \${CHECKPOINT_ENV}\)"):
        SamGenerator(architecture=TINY_SAM)


def test_wrong_model_type_is_named(tiny_ckpt, tmp_path):
    with pytest.raises(SamCheckpointError, match="'vit_b' was stated.*64 wide, 2 blocks"):
        SamGenerator(tiny_ckpt, model_type="vit_b")
    with pytest.raises(SamCheckpointError, match="none of SAM's sizes"):
        SamGenerator(tiny_ckpt)  # inferred: not an official size
    # a vit_b-shaped state dict stated as vit_h (shapes only: no model is built)
    fake = {"image_encoder.patch_embed.proj.weight": torch.zeros(768, 3, 16, 16)}
    fake |= {f"image_encoder.blocks.{i}.norm1.weight": torch.zeros(1) for i in range(12)}
    torch.save(fake, tmp_path / "vitb_like.pth")
    with pytest.raises(SamCheckpointError, match="'vit_h' was stated .* is a vit_b checkpoint"):
        SamGenerator(tmp_path / "vitb_like.pth", model_type="vit_h")
    with pytest.raises(SamCheckpointError, match="unknown SAM model type 'vit_x'"):
        SamGenerator(tiny_ckpt, model_type="vit_x")


def test_custom_architecture_mismatch(tiny_ckpt):
    other = TINY_SAM.to_dict() | {"decoder_mlp_dim": 128}
    with pytest.raises(SamCheckpointError, match="not fit the custom architecture.*size mismatch"):
        SamGenerator(tiny_ckpt, architecture=other)
    with pytest.raises(ValueError, match="unknown SAM architecture keys"):
        SamGenerator(tiny_ckpt, architecture={"width": 3})


def test_corrupt_and_truncated_checkpoints(tiny_ckpt, tmp_path):
    junk = tmp_path / "junk.pth"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(SamCheckpointError, match="junk.pth could not be read"):
        SamGenerator(junk, architecture=TINY_SAM)
    cut = tmp_path / "cut.pth"
    data = tiny_ckpt.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(SamCheckpointError, match="corrupt or truncated"):
        SamGenerator(cut, architecture=TINY_SAM)
    notdict = tmp_path / "list.pth"
    torch.save([1, 2, 3], notdict)
    with pytest.raises(SamCheckpointError, match="not a state dict"):
        SamGenerator(notdict, architecture=TINY_SAM)


# --- mask cache ---------------------------------------------------------------------------------


@pytest.mark.slow  # SAM runs around the mask cache (30 s on the shared 2-core machine)
def test_mask_cache_hit_and_miss(tiny_ckpt, tmp_path, monkeypatch):
    img = _frame(3)
    gen = _gen(tiny_ckpt, cache_dir=tmp_path)
    first = gen.generate(img)
    files = list(tmp_path.rglob("*.npz"))
    assert len(files) == 1 and files[0] == gen.cache.path(img)

    again = _gen(tiny_ckpt, cache_dir=tmp_path)  # a new generator, same settings: a hit

    def boom(images):
        raise AssertionError("SAM ran on a cached frame")

    monkeypatch.setattr(again, "_run", boom)
    np.testing.assert_array_equal(again.generate(img).masks, first.masks)

    other = img.copy()
    other[0, 0] ^= 1  # one grey level on one pixel: another frame
    with pytest.raises(AssertionError, match="SAM ran"):
        again.generate(other)
    changed = _gen(tiny_ckpt, cache_dir=tmp_path, box_nms_thresh=0.6)  # settings: a miss
    assert changed.cache.path(img) != gen.cache.path(img)
    changed.generate(img)
    assert len(list(tmp_path.rglob("*.npz"))) == 2

    paths = gen.cache_batch([img, _frame(4)])
    assert paths[0] == files[0] and paths[1].is_file()
    np.testing.assert_array_equal(load_masks(paths[0]).masks, first.masks)


def test_torn_cache_entry_is_a_miss(tiny_ckpt, first_run, tmp_path):
    img = _frame()
    gen = _gen(tiny_ckpt, cache_dir=tmp_path)
    gen.cache.path(img).parent.mkdir(parents=True)
    gen.cache.path(img).write_bytes(b"not an npz")
    seg = gen.generate(img)
    np.testing.assert_array_equal(seg.masks, first_run[1].masks)  # computed again
    np.testing.assert_array_equal(load_masks(gen.cache.path(img)).masks, seg.masks)


def test_a_corrupted_mask_cache_entry_is_removed_and_computed_again(
    tiny_ckpt, first_run, tmp_path, caplog
):
    """Bytes flipped in a cached ``.npz``: its SHA-256 fails, SAM runs again, the entry is rewritten."""
    from autoseg.outputs.checksum import sealed_damage, sidecar

    img = _frame()
    _, first, written = first_run
    shutil.copytree(written, tmp_path / "cache")  # the entry (and sidecar) the first run wrote
    gen = _gen(tiny_ckpt, cache_dir=tmp_path / "cache")
    path = gen.cache.path(img)
    assert sidecar(path).is_file() and sealed_damage(path) is None
    good = path.read_bytes()
    data = bytearray(good)
    for offset in range(len(data) // 2, len(data) // 2 + 3):
        data[offset] ^= 0x55
    path.write_bytes(bytes(data))
    assert "does not match its SHA-256" in sealed_damage(path)
    runs = []
    real_run = gen._run

    def counted(images):  # the real SAM run, counted
        runs.append(len(images))
        return real_run(images)

    gen._run = counted
    with caplog.at_level("WARNING", logger="autoseg.outputs.checksum"):
        again = gen.generate(img)
    assert runs == [1]  # computed again, not read from the damaged file
    assert f"SAM mask cache entry {path} is damaged" in caplog.text
    np.testing.assert_array_equal(again.masks, first.masks)
    assert sealed_damage(path) is None  # rewritten with its checksum (the zip's time stamps vary)
    gen.generate(img)
    assert runs == [1]  # whole again: a hit


def test_save_load_masks_roundtrip_odd_width(tmp_path):
    rng = np.random.default_rng(0)
    masks = rng.random((5, 7, 13)) > 0.5
    p = save_masks(tmp_path / "m.npz", masks)
    np.testing.assert_array_equal(load_masks(p).masks, masks)
    empty = save_masks(tmp_path / "e.npz", np.zeros((0, 7, 13), bool))
    assert load_masks(empty).masks.shape == (0, 7, 13)


# --- records -> ordered stack ------------------------------------------------------------------


def test_rle_decoding_matches_segment_anything():
    from segment_anything.utils.amg import mask_to_rle_pytorch, rle_to_mask

    rng = np.random.default_rng(1)
    masks = rng.random((4, 9, 11)) > 0.6
    masks[0] = True
    masks[1] = False
    for m, rle in zip(masks, mask_to_rle_pytorch(torch.as_tensor(masks)), strict=True):
        np.testing.assert_array_equal(_rle_to_mask(rle), rle_to_mask(rle))
        np.testing.assert_array_equal(_rle_to_mask(rle), m)


def test_records_ordered_large_first_then_iou():
    def rec(area_rows, iou):
        m = np.zeros((4, 5), bool)
        m[:area_rows] = True
        return {"segmentation": m, "area": int(m.sum()), "predicted_iou": iou}

    recs = [rec(1, 0.9), rec(3, 0.9), rec(1, 0.99), rec(2, 0.5)]
    seg = records_to_segments(recs, (4, 5))
    assert seg.masks.sum(axis=(1, 2)).tolist() == [15, 10, 5, 5]
    assert seg.masks[2].sum() == 5  # the 0.99 one of the two 5-pixel masks comes first
    assert records_to_segments([], (4, 5)).masks.shape == (0, 4, 5)


# --- the vote with SAM-shaped inputs, hand-made ------------------------------------------------


def test_vote_sam_shaped_overlaps_holes_uncovered():
    U = 255
    projected = np.array(
        [
            [1, 1, 1, 2, 2, 2, 4, 4],
            [1, 1, 1, 2, 2, 2, 4, 4],
            [1, 1, 3, 3, 2, 2, 4, 4],
            [1, 1, 3, 3, 2, 2, U, U],
            [1, 1, 1, U, 2, 2, U, U],
            [5, 5, 5, 5, 5, 5, 5, 5],
        ],
        np.uint8,
    )
    big = np.zeros((6, 8), bool)
    big[0:5, 0:6] = True  # 1 x12, 2 x12, 3 x4, U x1 -> tie -> smaller id 1
    big[1, 1] = False  # a hole: keeps its projected label (1) unless another mask covers it
    mid = np.zeros((6, 8), bool)
    mid[0:4, 3:6] = True  # 2 x10, 3 x2 -> 2; overlaps big, painted over it
    small = np.zeros((6, 8), bool)
    small[2:4, 2:4] = True  # 3 x4 -> 3; painted last
    only_unknown = np.zeros((6, 8), bool)
    only_unknown[3:5, 6:8] = True  # no voter: keeps projected (U)
    seg = Segments(masks=np.stack([big, mid, small, only_unknown]))
    expect = np.array(
        [
            [1, 1, 1, 2, 2, 2, 4, 4],
            [1, 1, 1, 2, 2, 2, 4, 4],
            [1, 1, 3, 3, 2, 2, 4, 4],
            [1, 1, 3, 3, 2, 2, U, U],
            [1, 1, 1, 1, 1, 1, U, U],
            [5, 5, 5, 5, 5, 5, 5, 5],
        ],
        np.uint8,
    )
    np.testing.assert_array_equal(vote(projected, seg), expect)
    # the big mask votes with all its pixels, also those mid and small take over: with three
    # of its 1s made unknown it has 1 x9, 2 x12 -> 2, although the pixels it ends up owning
    # alone hold 1 x9, 2 x2
    projected2 = projected.copy()
    projected2[0:2, 0:2] = U
    out2 = vote(projected2, seg)
    assert out2[4, 0] == 2 and out2[1, 1] == U and out2[0, 0] == 2
