"""Reading and preprocessing thermal frames (autoseg/thermal.py)."""

import warnings

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image
from scipy import ndimage
from skimage.exposure import equalize_adapthist

from autoseg.thermal import clahe, percentile_rescale, preprocess, read_frame


def thermal_like(shape=(512, 640), seed=0) -> np.ndarray:
    """A 16-bit frame: smooth background, warm and cold regions, sensor noise, a little blur."""
    rng = np.random.default_rng(seed)
    h, w = shape
    img = 22000 + 1500 * ndimage.gaussian_filter(rng.normal(size=shape), 25) * 25
    yy, xx = np.mgrid[:h, :w]
    img[(yy - h * 0.4) ** 2 + (xx - w * 0.3) ** 2 < (h * 0.15) ** 2] += 1800  # warm roof
    img[yy > 0.75 * h] -= 1200  # cold water
    img = ndimage.gaussian_filter(img, 1.0) + rng.normal(scale=40, size=shape)
    return np.clip(img, 0, 65535).astype(np.uint16)


def test_percentile_rescale_hand_computed():
    frame = np.arange(10_000, dtype=np.uint16).reshape(100, 100)
    out = percentile_rescale(frame)
    assert out.dtype == np.float32
    # numpy's linear percentiles: p2 = 199.98, p98 = 9799.02
    assert (out == 0).sum() == 200 and (out == 1).sum() == 200
    assert out.flat[5000] == pytest.approx((5000 - 199.98) / (9799.02 - 199.98), abs=1e-6)
    assert np.all(np.diff(out.ravel()) >= 0)


def test_constant_frame_gives_zeros_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for dtype in (np.uint8, np.uint16):
            out = preprocess(np.full((64, 80), 1234 % 256 if dtype == np.uint8 else 1234, dtype))
            assert out.dtype == np.uint8 and out.shape == (64, 80)
            assert not out.any()


def test_nearly_constant_frame_falls_back_to_min_max():
    frame = np.full((50, 50), 1000, dtype=np.uint16)
    frame[0, :20] = 1100  # 0.8 % of the pixels: p2 == p98 == 1000
    out = percentile_rescale(frame)
    assert out[0, 0] == 1.0 and out[1, 1] == 0.0


def test_clahe_uses_scikit_image_convention_with_clip_002():
    frame = thermal_like()
    out = preprocess(frame)
    assert out.dtype == np.uint8 and out.shape == frame.shape
    ref = equalize_adapthist(percentile_rescale(frame), clip_limit=0.02, nbins=256)
    np.testing.assert_array_equal(out, np.clip(ref * 255 + 0.5, 0, 255).astype(np.uint8))
    # the clip limit matters: scikit-image's default 0.01 gives a visibly different image
    other = equalize_adapthist(percentile_rescale(frame), clip_limit=0.01) * 255
    assert np.abs(out - other).mean() > 2.0
    assert out.min() <= 5 and out.max() >= 250


def test_opencv_equivalent_is_clip_5_12_within_tolerance():
    frame = thermal_like(seed=3)
    ours = preprocess(frame).astype(np.float64)
    rescaled8 = np.clip(percentile_rescale(frame) * 255 + 0.5, 0, 255).astype(np.uint8)
    diffs = {}
    for clip in (0.02, 2.0, 5.12, 12.0, 40.0):
        cv = cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8)).apply(rescaled8)
        diffs[clip] = np.abs(ours - cv).mean()
    cv = cv2.createCLAHE(clipLimit=5.12, tileGridSize=(8, 8)).apply(rescaled8)
    # stated tolerance: mean |difference| under 10 grey levels, correlation above 0.99
    assert diffs[5.12] < 10.0
    assert np.corrcoef(ours.ravel(), cv.ravel())[0, 1] > 0.99
    # and 5.12 (= 256 x 0.02) is the closest of the candidates: 0.02 would be the unit mix-up
    assert min(diffs, key=diffs.get) == 5.12
    assert diffs[0.02] > 3 * diffs[5.12]


def test_8_bit_and_16_bit_inputs_agree():
    f16 = thermal_like(seed=1)
    f8 = (f16 // 256).astype(np.uint8)
    out8 = preprocess(f8)
    out16 = preprocess(f8.astype(np.uint16) * 257)  # an affine copy in 16 bits
    d = np.abs(out8.astype(int) - out16)
    assert d.max() <= 1 and d.mean() < 0.01
    assert preprocess(f16).std() > 40  # full contrast from the 16-bit original


def test_preprocess_rejects_bad_frames():
    with pytest.raises(ValueError, match="single-channel"):
        preprocess(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="NaN"):
        preprocess(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="2-D"):
        clahe(np.zeros((2, 2, 2)))


@pytest.mark.parametrize("suffix", [".png", ".tif", ".tiff"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_read_frame_round_trip(tmp_path, suffix, dtype):
    frame = (thermal_like((48, 64)) // (257 if dtype == np.uint8 else 1)).astype(dtype)
    path = tmp_path / f"f{suffix}"
    if suffix == ".png":
        Image.fromarray(frame).save(path)
    else:
        tifffile.imwrite(path, frame)
    out = read_frame(path, expected_shape=(48, 64))
    assert out.dtype == dtype
    np.testing.assert_array_equal(out, frame)


def test_read_frame_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="frames.csv"):
        read_frame(tmp_path / "missing.png")
    rgb = tmp_path / "rgb.png"
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(rgb)
    with pytest.raises(ValueError, match=r"rgb.png has 3 channels.*single-channel"):
        read_frame(rgb)
    pal = tmp_path / "pal.png"
    Image.fromarray(np.zeros((8, 8), np.uint8)).convert("P").save(pal)
    with pytest.raises(ValueError, match="palette"):
        read_frame(pal)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ValueError, match="bad.png could not be decoded"):
        read_frame(bad)
    badtif = tmp_path / "bad.tif"
    badtif.write_bytes(b"II*\x00garbage")
    with pytest.raises(ValueError, match="bad.tif could not be decoded"):
        read_frame(badtif)
    jpg = tmp_path / "f.jpg"
    jpg.write_bytes(b"")
    with pytest.raises(ValueError, match="unsupported file type"):
        read_frame(jpg)
    flt = tmp_path / "float.tif"
    tifffile.imwrite(flt, np.zeros((8, 8), np.float32))
    with pytest.raises(ValueError, match="float32.*uint16"):
        read_frame(flt)
    pages = tmp_path / "pages.tif"
    tifffile.imwrite(pages, np.zeros((5, 8, 8), np.uint16))
    with pytest.raises(ValueError, match="multi-page"):
        read_frame(pages)
    ok = tmp_path / "ok.png"
    Image.fromarray(np.zeros((8, 10), np.uint8)).save(ok)
    with pytest.raises(ValueError, match=r"10 x 8 .* camera in campaign.yaml is 12 x 8"):
        read_frame(ok, expected_shape=(8, 12))
