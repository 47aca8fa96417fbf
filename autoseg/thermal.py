"""Reading raw thermal frames and preprocessing them for display and refinement.

The preprocessing is the paper's (Sec. V, following Lee et al. 2023): the raw frame is rescaled so
that its 2nd percentile maps to 0 and its 98th percentile to 1 (values outside are clipped), then
contrast-limited adaptive histogram equalisation (CLAHE) with a clip limit of 0.02 is applied.

Implementation choice: CLAHE is scikit-image's :func:`skimage.exposure.equalize_adapthist`
(``clip_limit=0.02``, ``nbins=256``, default ``kernel_size`` = 1/8 of each image side, i.e. an
8 x 8 grid of contextual regions), the implementation whose convention the clip limit is stated
in. scikit-image's clip limit is a fraction of the pixels of a contextual region; OpenCV's
``clipLimit`` is in units of the mean bin height (pixels / 256), so the equivalent OpenCV call is
``cv2.createCLAHE(clipLimit=5.12, tileGridSize=(8, 8))`` (256 x 0.02). The two differ in
interpolation and in how clipped counts are redistributed: on a 640 x 512 thermal-like frame the
OpenCV result is within a mean absolute difference of about 6 grey levels (correlation > 0.99) of
the scikit-image one (checked in ``tests/test_thermal.py``). scikit-image costs about 20 ms per
640 x 512 frame here (``bench/bench_refiners.py``).

The output of :func:`preprocess` is uint8 ``(H, W)``: the input of every mask generator
(:mod:`autoseg.refine`) and the background of every overlay (:mod:`autoseg.outputs`).
"""

from __future__ import annotations

import io
from pathlib import Path, PurePosixPath

import numpy as np
from PIL import Image, UnidentifiedImageError

LOW_PERCENTILE = 2.0
HIGH_PERCENTILE = 98.0
CLIP_LIMIT = 0.02
"""CLAHE clip limit in scikit-image's convention (OpenCV: ``256 * CLIP_LIMIT`` = 5.12)."""
CLAHE_NBINS = 256

_TIFF_SUFFIXES = {".tif", ".tiff"}
_PNG_SUFFIXES = {".png"}
_ACCEPTED = (np.dtype(np.uint8), np.dtype(np.uint16))


def read_frame(path: str | Path, expected_shape: tuple[int, int] | None = None) -> np.ndarray:
    """Read one raw thermal frame: a single-channel 8-bit or 16-bit PNG or TIFF.

    Args:
        path: the frame file (``.png``, ``.tif`` or ``.tiff``), or its object URL in a store
            (``az://...``, ``s3://...``: read with :func:`autoseg.storage.read_url`).
        expected_shape: ``(height, width)`` the frame must have (the campaign's camera size), or
            ``None`` to accept any size.

    Returns:
        The frame as a uint8 or uint16 ``(H, W)`` array, values as stored.

    Raises:
        FileNotFoundError: the file does not exist.
        StorageError: the object cannot be read from its store (one line naming the URL).
        ValueError: the file cannot be decoded, is not single-channel, is not 8- or 16-bit
            unsigned, or does not have ``expected_shape``. The message names the file and the fix.
    """
    src, path = _source(path)
    suffix = PurePosixPath(str(path)).suffix.lower()
    if suffix in _TIFF_SUFFIXES:
        frame = _read_tiff(src, path)
    elif suffix in _PNG_SUFFIXES:
        frame = _read_png(src, path)
    else:
        raise ValueError(
            f"thermal frame {path}: unsupported file type {suffix!r}; store frames as "
            "single-channel 8- or 16-bit PNG or TIFF (.png, .tif, .tiff)"
        )
    if frame.ndim == 3 and frame.shape[-1] in (2, 3, 4):
        raise ValueError(
            f"thermal frame {path} has {frame.shape[-1]} channels (shape {frame.shape}); thermal "
            "frames must be single-channel raw intensities: export the radiometric / raw channel "
            "as a one-channel 8- or 16-bit image, not a colour-mapped rendering"
        )
    if frame.ndim != 2:
        raise ValueError(
            f"thermal frame {path} has shape {frame.shape}; expected a single 2-D image "
            "(height, width); multi-page TIFFs must be split into one file per frame"
        )
    if frame.dtype not in _ACCEPTED:
        raise ValueError(
            f"thermal frame {path} has pixel type {frame.dtype}; expected 8- or 16-bit unsigned "
            "integers (uint8 / uint16): convert the raw counts to uint16 before writing"
        )
    if expected_shape is not None and tuple(frame.shape) != tuple(expected_shape):
        h, w = expected_shape
        raise ValueError(
            f"thermal frame {path} is {frame.shape[1]} x {frame.shape[0]} (width x height) but the "
            f"camera in campaign.yaml is {w} x {h}; fix camera.width / camera.height or the frame"
        )
    return frame


def _source(path: str | Path) -> tuple[Path | io.BytesIO, str | Path]:
    """What to decode (a file, or an object's bytes) and the name messages give it."""
    if isinstance(path, str) and "://" in path:
        from autoseg.storage import is_remote, read_url

        if is_remote(path):
            return io.BytesIO(read_url(path)), path
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(
            f"thermal frame {file} does not exist; check the 'frame' column of frames.csv "
            "(paths are relative to the trajectory folder)"
        )
    return file, file


def _read_png(src: Path | io.BytesIO, path: str | Path) -> np.ndarray:
    try:
        with Image.open(src) as img:
            img.load()
            mode = img.mode
            if mode in ("P", "PA"):
                raise ValueError(
                    f"thermal frame {path} is a palette (colour-mapped) PNG; thermal frames "
                    "must be single-channel raw intensities (8- or 16-bit greyscale PNG)"
                )
            arr = np.asarray(img)
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise ValueError(
            f"thermal frame {path} could not be decoded as a PNG ({exc}); the file is damaged or "
            "not a PNG: re-export it as a single-channel 8- or 16-bit PNG"
        ) from exc
    if mode == "I" and arr.dtype != np.uint16:
        # Pillow opens some 16-bit greyscale PNGs as 32-bit "I"; values fit in 16 bits.
        if arr.size and (arr.min() < 0 or arr.max() > 65535):
            raise ValueError(f"thermal frame {path} holds values outside 0..65535")
        arr = arr.astype(np.uint16)
    if arr.dtype.byteorder == ">":
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


def _read_tiff(src: Path | io.BytesIO, path: str | Path) -> np.ndarray:
    import tifffile

    try:
        arr = tifffile.imread(src)
    except Exception as exc:  # tifffile raises several exception types for bad files
        raise ValueError(
            f"thermal frame {path} could not be decoded as a TIFF ({exc}); the file is damaged or "
            "not a TIFF: re-export it as a single-channel 8- or 16-bit TIFF"
        ) from exc
    arr = np.asarray(arr)
    if arr.size == 0:
        raise ValueError(
            f"thermal frame {path} could not be decoded as a TIFF (no image data); the file is "
            "damaged or not a TIFF: re-export it as a single-channel 8- or 16-bit TIFF"
        )
    if arr.ndim == 3 and arr.shape[0] in (2, 3, 4) and arr.shape[-1] not in (2, 3, 4):
        arr = np.moveaxis(arr, 0, -1)  # planar configuration: report it as channels
    if arr.dtype.byteorder == ">":
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


def percentile_rescale(
    frame: np.ndarray, low: float = LOW_PERCENTILE, high: float = HIGH_PERCENTILE
) -> np.ndarray:
    """Rescale a frame linearly so its ``low`` percentile is 0 and its ``high`` percentile 1.

    Values outside the percentile range are clipped to [0, 1]. Percentiles are NumPy's default
    (linear interpolation). When the two percentiles coincide (more than 96 % of the pixels share
    one value) the frame's minimum and maximum are used instead; a constant frame gives all zeros.

    Args:
        frame: a 2-D array of raw intensities (any real dtype).
        low: lower percentile (0-100).
        high: upper percentile (0-100), greater than ``low``.

    Returns:
        float32 ``(H, W)`` in [0, 1].
    """
    if not 0.0 <= low < high <= 100.0:
        raise ValueError(f"percentiles must satisfy 0 <= low < high <= 100, got {low}, {high}")
    if frame.ndim != 2 or frame.size == 0:
        raise ValueError(f"expected a non-empty 2-D frame, got shape {frame.shape}")
    data = frame.astype(np.float32, copy=False)
    lo, hi = (float(v) for v in np.percentile(data, (low, high)))
    if not hi > lo:
        lo, hi = float(data.min()), float(data.max())
    if not hi > lo:
        return np.zeros(frame.shape, dtype=np.float32)
    out = (data - np.float32(lo)) * np.float32(1.0 / (hi - lo))
    np.clip(out, 0.0, 1.0, out=out)
    return out


def clahe(image: np.ndarray, clip_limit: float = CLIP_LIMIT) -> np.ndarray:
    """CLAHE in scikit-image's convention (8 x 8 contextual regions, 256 bins).

    Args:
        image: float ``(H, W)`` in [0, 1].
        clip_limit: scikit-image's clip limit (fraction of a region's pixels per bin).

    Returns:
        float ``(H, W)`` in [0, 1]. A constant image is returned unchanged.
    """
    from skimage.exposure import equalize_adapthist

    if image.ndim != 2:
        raise ValueError(f"expected a 2-D image, got shape {image.shape}")
    if image.size == 0 or float(image.max()) <= float(image.min()):
        return image.astype(np.float64, copy=True)
    return equalize_adapthist(image, clip_limit=clip_limit, nbins=CLAHE_NBINS)


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Quantise a float image in [0, 1] to uint8 (round half up, clipped)."""
    return np.clip(np.asarray(image, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)


def preprocess(frame: np.ndarray) -> np.ndarray:
    """The paper's thermal preprocessing: 2nd-98th percentile rescale, then CLAHE (clip 0.02).

    Args:
        frame: a raw ``(H, W)`` frame (uint16, uint8 or float), e.g. from :func:`read_frame`.

    Returns:
        uint8 ``(H, W)``: the input of the mask generators and the background of the overlays.
        A constant frame gives all zeros.

    Raises:
        ValueError: the frame is not a non-empty 2-D array.
    """
    frame = np.asarray(frame)
    if frame.ndim != 2:
        raise ValueError(
            f"preprocess expects a single-channel (H, W) frame, got shape {frame.shape}; "
            "read frames with autoseg.thermal.read_frame"
        )
    if not np.issubdtype(frame.dtype, np.number) or np.issubdtype(frame.dtype, np.complexfloating):
        raise ValueError(f"preprocess expects real-valued pixels, got dtype {frame.dtype}")
    if np.issubdtype(frame.dtype, np.floating) and not np.isfinite(frame).all():
        raise ValueError("preprocess: the frame contains NaN or infinite values")
    return to_uint8(clahe(percentile_rescale(frame)))
