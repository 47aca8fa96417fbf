"""Label PNGs, overlays and greyscale maps.

Label PNGs are 8-bit palette PNGs whose *pixel values are class ids* of the class set (255 =
unknown / ignore, painted black); the palette only makes them viewable. Read them back with
:func:`read_label_png` (or any reader that returns palette indices, not colours).
"""

from __future__ import annotations

import io
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from autoseg.classes import UNKNOWN, ClassScheme
from autoseg.outputs.atomic import atomic_write

OVERLAY_ALPHA = 0.45

PNG_COMPRESS_LEVEL = 1
"""zlib level of the RGB / grey PNGs (overlays, confidence maps, strips, legends).

Level 1 encodes a 640 x 512 overlay about 5x faster than PIL's default 6 for files about 15 %
larger (bench/bench_overhead.py, docs/results.md "Campaign throughput"); PNG is lossless at
every level, so the pixels are the same. Label PNGs keep PIL's default (they are small and
cheap to encode).
"""


def _check_labels(labels: np.ndarray, scheme: ClassScheme) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"label images are 2-D (H, W), got shape {labels.shape}")
    if labels.dtype != np.uint8:
        if not np.issubdtype(labels.dtype, np.integer):
            raise ValueError(f"label ids must be integers, got dtype {labels.dtype}")
        if labels.size and (labels.min() < 0 or labels.max() > 255):
            raise ValueError("label ids must lie in 0..255")
        labels = labels.astype(np.uint8)
    allowed = np.zeros(256, dtype=bool)
    allowed[list(scheme.ids)] = True
    allowed[UNKNOWN] = True
    present = np.flatnonzero(np.bincount(labels.ravel(), minlength=256))
    bad = [int(v) for v in present if not allowed[v]]
    if bad:
        raise ValueError(
            f"labels hold ids {bad} that are not classes of scheme {scheme.name!r} "
            f"(ids {list(scheme.ids)}, 255 = unknown); map them to the class set with "
            "autoseg.classes.map_labels first"
        )
    return labels


def label_image(labels: np.ndarray, scheme: ClassScheme) -> Image.Image:
    """A PIL palette image of ``labels`` (pixel values = class ids, scheme colours, 255 black)."""
    labels = _check_labels(labels, scheme)
    img = Image.fromarray(labels)  # mode "L"
    img.putpalette(scheme.palette())  # -> mode "P", indices unchanged
    return img


def write_label_png(path: str | Path, labels: np.ndarray, scheme: ClassScheme) -> None:
    """Write uint8 ``(H, W)`` class ids of ``scheme`` as a palette PNG, atomically.

    Raises:
        ValueError: not 2-D, or ids that are neither classes of ``scheme`` nor 255.
    """
    img = label_image(labels, scheme)
    with atomic_write(path) as fh:
        img.save(fh, format="PNG", optimize=False)


def read_label_png(path: str | Path) -> np.ndarray:
    """Read a label PNG (palette or greyscale) as uint8 ``(H, W)`` class ids.

    ``path`` may be an object URL in a store (``az://...``, :func:`autoseg.storage.read_url`).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not an 8-bit palette or greyscale PNG (e.g. an RGB rendering).
    """
    src: Path | io.BytesIO
    if isinstance(path, str) and "://" in path:
        from autoseg.storage import read_url

        src = io.BytesIO(read_url(path))
    else:
        path = src = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"label image {path} does not exist")
    try:
        with Image.open(src) as img:
            img.load()
            if img.mode not in ("P", "L"):
                raise ValueError(
                    f"label image {path} has mode {img.mode!r}; labels must be 8-bit palette or "
                    "greyscale PNGs whose pixel values are class ids (255 = ignore), not colours"
                )
            return np.array(img, dtype=np.uint8)
    except (OSError, SyntaxError) as exc:
        raise ValueError(f"label image {path} could not be decoded ({exc})") from exc


def _check_thermal8(thermal8: np.ndarray) -> np.ndarray:
    thermal8 = np.asarray(thermal8)
    if thermal8.ndim != 2 or thermal8.dtype != np.uint8:
        raise ValueError(
            f"expected the preprocessed uint8 (H, W) frame, got {thermal8.dtype} {thermal8.shape}"
        )
    return thermal8


def _gray_rgb(thermal8: np.ndarray) -> np.ndarray:
    thermal8 = _check_thermal8(thermal8)
    return np.repeat(thermal8[:, :, None], 3, axis=2)


def colorize(labels: np.ndarray, scheme: ClassScheme) -> np.ndarray:
    """RGB uint8 ``(H, W, 3)`` colouring of ``labels`` (255 black)."""
    return scheme.color_table()[_check_labels(labels, scheme)]


@lru_cache(maxsize=16)
def _overlay_table(colors: bytes, alpha: float) -> np.ndarray:
    """``(256 * 256, 3)`` uint8: the blend of every (label, grey) pair, row ``label * 256 + grey``.

    Computed with the same float32 operations as a per-pixel blend, so a lookup gives the same
    bytes; row block 255 (unknown) is the plain grey.
    """
    color = np.frombuffer(colors, dtype=np.uint8).reshape(256, 1, 3).astype(np.float32)
    gray = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)  # (256 grey, 3)
    blended = (1.0 - alpha) * gray[None].astype(np.float32) + alpha * color
    table = np.clip(blended + 0.5, 0, 255).astype(np.uint8)  # (256 label, 256 grey, 3)
    table[UNKNOWN] = gray
    table.setflags(write=False)
    return table.reshape(256 * 256, 3)


def overlay(
    thermal8: np.ndarray, labels: np.ndarray, scheme: ClassScheme, alpha: float = OVERLAY_ALPHA
) -> np.ndarray:
    """Blend class colours over the preprocessed frame: ``(1 - alpha) * grey + alpha * colour``.

    Unknown (255) pixels are left unblended (plain thermal). The blend (float32, rounded) is
    looked up in a table of all 256 x 256 (label, grey) pairs, built once per palette and alpha.

    Returns:
        RGB uint8 ``(H, W, 3)``.
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    thermal8 = _check_thermal8(thermal8)
    labels = _check_labels(labels, scheme)
    if labels.shape != thermal8.shape:
        raise ValueError(f"labels {labels.shape} and frame {thermal8.shape} differ in shape")
    table = _overlay_table(scheme.color_table().tobytes(), float(alpha))
    index = labels.astype(np.intp) << 8
    index |= thermal8
    return table[index]


def write_png_rgb(
    path: str | Path, rgb: np.ndarray, *, compress_level: int = PNG_COMPRESS_LEVEL
) -> None:
    """Write an RGB uint8 ``(H, W, 3)`` (or grey ``(H, W)``) image as PNG, atomically.

    ``compress_level`` is zlib's 0-9 (see :data:`PNG_COMPRESS_LEVEL`); the pixels do not depend
    on it.
    """
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or not (rgb.ndim == 2 or (rgb.ndim == 3 and rgb.shape[2] == 3)):
        raise ValueError(f"expected uint8 (H, W, 3) or (H, W), got {rgb.dtype} {rgb.shape}")
    with atomic_write(path) as fh:
        Image.fromarray(rgb).save(fh, format="PNG", compress_level=compress_level)


def write_png_gray(path: str | Path, values: np.ndarray) -> None:
    """Write a uint8 ``(H, W)`` map (e.g. a confidence map, 0-255) as a greyscale PNG, atomically."""
    values = np.asarray(values)
    if values.dtype != np.uint8 or values.ndim != 2:
        raise ValueError(f"expected a uint8 (H, W) map, got {values.dtype} {values.shape}")
    write_png_rgb(path, values)


def read_png_gray(path: str | Path) -> np.ndarray:
    """Read a greyscale PNG written by :func:`write_png_gray` as uint8 ``(H, W)``."""
    with Image.open(path) as im:
        if im.mode != "L":
            raise ValueError(f"{path} is a {im.mode} PNG, not a greyscale (L) one")
        return np.asarray(im, dtype=np.uint8)


def png_bytes(rgb: np.ndarray) -> bytes:
    """Encode an RGB uint8 image as PNG bytes (for MLflow artifacts and tests)."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()
