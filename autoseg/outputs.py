"""Writing results: label PNGs, overlays, legends, sample strips and JSON, all atomically.

Every writer goes through :func:`atomic_write`: the bytes go to a temporary file in the target's
folder, which is renamed over the target with :func:`os.replace` only once it is complete, so a
reader (or a rerun that skips finished frames) never sees a half-written file.

Label PNGs are 8-bit palette PNGs whose *pixel values are class ids* of the class set (255 =
unknown / ignore, painted black); the palette only makes them viewable. Read them back with
:func:`read_label_png` (or any reader that returns palette indices, not colours).
"""

from __future__ import annotations

import errno
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from autoseg.classes import UNKNOWN, ClassScheme
from autoseg.errors import AutosegError

OVERLAY_ALPHA = 0.45


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()  # what open() would have given the file


@contextmanager
def atomic_write(path: str | Path, mode: str = "wb", *, fsync: bool = False) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    If the ``with`` body raises, the temporary file is removed and ``path`` is left as it was
    (absent, or the previous complete version). Parent folders are created.

    Args:
        path: the final file.
        mode: ``"wb"`` (bytes) or ``"w"`` (UTF-8 text).
        fsync: flush the file to disk before the rename (durability across power loss).

    Yields:
        The open temporary file.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


#: the name :func:`atomic_write` gives its temporary files (``tempfile.mkstemp``'s 8 characters)
_TEMPORARY = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporaries :func:`atomic_write` left under ``folder`` (a killed writer's).

    Call it only while no writer can be working in ``folder`` (a run holding the output folder's
    lock, :class:`autoseg.safety.OutputLock`): every such file is then stale. Other files,
    hidden or not, are left alone.

    Returns:
        The files removed.
    """
    removed = []
    for root, _dirs, files in os.walk(folder):
        for name in files:
            if _TEMPORARY.match(name):
                path = Path(root) / name
                try:
                    path.unlink()
                except FileNotFoundError:
                    continue
                removed.append(path)
    return sorted(removed)


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path) as fh:
        fh.write(data)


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

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not an 8-bit palette or greyscale PNG (e.g. an RGB rendering).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"label image {path} does not exist")
    try:
        with Image.open(path) as img:
            img.load()
            if img.mode not in ("P", "L"):
                raise ValueError(
                    f"label image {path} has mode {img.mode!r}; labels must be 8-bit palette or "
                    "greyscale PNGs whose pixel values are class ids (255 = ignore), not colours"
                )
            return np.array(img, dtype=np.uint8)
    except (OSError, SyntaxError) as exc:
        raise ValueError(f"label image {path} could not be decoded ({exc})") from exc


def _gray_rgb(thermal8: np.ndarray) -> np.ndarray:
    thermal8 = np.asarray(thermal8)
    if thermal8.ndim != 2 or thermal8.dtype != np.uint8:
        raise ValueError(
            f"expected the preprocessed uint8 (H, W) frame, got {thermal8.dtype} {thermal8.shape}"
        )
    return np.repeat(thermal8[:, :, None], 3, axis=2)


def colorize(labels: np.ndarray, scheme: ClassScheme) -> np.ndarray:
    """RGB uint8 ``(H, W, 3)`` colouring of ``labels`` (255 black)."""
    return scheme.color_table()[_check_labels(labels, scheme)]


def overlay(
    thermal8: np.ndarray, labels: np.ndarray, scheme: ClassScheme, alpha: float = OVERLAY_ALPHA
) -> np.ndarray:
    """Blend class colours over the preprocessed frame: ``(1 - alpha) * grey + alpha * colour``.

    Unknown (255) pixels are left unblended (plain thermal).

    Returns:
        RGB uint8 ``(H, W, 3)``.
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    gray = _gray_rgb(thermal8)
    labels = _check_labels(labels, scheme)
    if labels.shape != gray.shape[:2]:
        raise ValueError(f"labels {labels.shape} and frame {gray.shape[:2]} differ in shape")
    color = scheme.color_table()[labels].astype(np.float32)
    blended = (1.0 - alpha) * gray.astype(np.float32) + alpha * color
    out = np.clip(blended + 0.5, 0, 255).astype(np.uint8)
    unknown = labels == UNKNOWN
    out[unknown] = gray[unknown]
    return out


def write_png_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 ``(H, W, 3)`` (or grey ``(H, W)``) image as PNG, atomically."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or not (rgb.ndim == 2 or (rgb.ndim == 3 and rgb.shape[2] == 3)):
        raise ValueError(f"expected uint8 (H, W, 3) or (H, W), got {rgb.dtype} {rgb.shape}")
    with atomic_write(path) as fh:
        Image.fromarray(rgb).save(fh, format="PNG")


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


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` for strict JSON: NaN/inf -> None, numpy -> Python, paths -> str."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically; NaN and infinities become ``null``."""
    text = json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"
    with atomic_write(path, "w") as fh:
        fh.write(text)


def _font() -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default()


def _text_size(draw: ImageDraw.ImageDraw, text: str, font: Any) -> tuple[int, int]:
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    return int(right - left), int(bottom - top)


def legend_image(scheme: ClassScheme, *, include_unknown: bool = True) -> np.ndarray:
    """A legend: one row per class (colour swatch, id and name), plus ``255 unknown``.

    Returns:
        RGB uint8 ``(H, W, 3)`` on white.
    """
    font = _font()
    rows: list[tuple[tuple[int, int, int], str]] = [
        (color, f"{cid}  {name}")
        for cid, name, color in zip(scheme.ids, scheme.names, scheme.colors, strict=True)
    ]
    if include_unknown:
        rows.append(((0, 0, 0), f"{UNKNOWN}  unknown / ignore"))
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    title = f"{scheme.name}"
    widths = [_text_size(probe, text, font)[0] for _, text in rows] + [
        _text_size(probe, title, font)[0]
    ]
    sw, pad, row_h = 16, 6, 20
    width = pad + sw + pad + max(widths) + pad
    height = pad + row_h + len(rows) * row_h + pad
    img = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    draw.text((pad, pad + 3), title, fill=(0, 0, 0), font=font)
    for i, (color, text) in enumerate(rows):
        y = pad + row_h * (i + 1)
        draw.rectangle([pad, y + 2, pad + sw - 1, y + 2 + sw - 1], fill=color, outline=(0, 0, 0))
        draw.text((pad + sw + pad, y + 4), text, fill=(0, 0, 0), font=font)
    return np.asarray(img)


def write_legend(path: str | Path, scheme: ClassScheme) -> None:
    """Write :func:`legend_image` of ``scheme`` as a PNG, atomically."""
    write_png_rgb(path, legend_image(scheme))


def _captioned(panel: np.ndarray, caption: str, bar: int = 16) -> np.ndarray:
    h, w = panel.shape[:2]
    img = Image.new("RGB", (w, h + bar), (255, 255, 255))
    img.paste(Image.fromarray(panel), (0, bar))
    ImageDraw.Draw(img).text((3, 2), caption, fill=(0, 0, 0), font=_font())
    return np.asarray(img)


def sample_strip(
    thermal8: np.ndarray,
    projected: np.ndarray,
    refined: np.ndarray,
    truth: np.ndarray | None,
    scheme: ClassScheme,
    *,
    alpha: float = OVERLAY_ALPHA,
    captions: Sequence[str] = ("thermal", "projected", "refined", "ground truth"),
    gap: int = 4,
) -> np.ndarray:
    """Thermal | projected | refined | ground truth side by side, each with a small caption.

    The label panels are :func:`overlay` s on the thermal frame; the ground-truth panel is left
    out when ``truth`` is None.

    Returns:
        RGB uint8 ``(H + 16, n * W + (n - 1) * gap, 3)`` on white, ``n`` = 3 or 4 panels.
    """
    panels = [_gray_rgb(thermal8)]
    labels = [projected, refined] + ([truth] if truth is not None else [])
    panels += [overlay(thermal8, lab, scheme, alpha) for lab in labels]
    texts = list(captions)[: len(panels)]
    if len(texts) != len(panels):
        raise ValueError(f"need {len(panels)} captions, got {len(captions)}")
    boxed = [_captioned(p, t) for p, t in zip(panels, texts, strict=True)]
    h = boxed[0].shape[0]
    spacer = np.full((h, gap, 3), 255, dtype=np.uint8)
    parts: list[np.ndarray] = []
    for i, b in enumerate(boxed):
        if i:
            parts.append(spacer)
        parts.append(b)
    return np.concatenate(parts, axis=1)


def png_bytes(rgb: np.ndarray) -> bytes:
    """Encode an RGB uint8 image as PNG bytes (for MLflow artifacts and tests)."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


#: errno values of a full output folder: no space left, disk quota exceeded
_FULL = (errno.ENOSPC, errno.EDQUOT)


def is_out_of_space(exc: BaseException) -> bool:
    """Whether ``exc`` (or an exception it was raised from) is a full filesystem or quota."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in _FULL:
            return True
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def files_bytes(paths: Sequence[str | Path]) -> int:
    """Total size of the files of ``paths`` that exist."""
    total = 0
    for p in paths:
        try:
            total += os.stat(p).st_size
        except OSError:
            continue
    return total


def _mb(n: float) -> str:
    return f"{n / 1e6:.2f} MB"


class OutputFullError(AutosegError):
    """The output folder's filesystem is full; the frames finished so far are kept.

    Attributes:
        out: the output folder.
        bytes_per_frame: mean bytes one finished frame's outputs take (0 if none finished).
        frames_left: frames not written yet (in the batch, or the run once the flow knows).
        finished: frames finished (in the batch, or the run).
    """

    def __init__(
        self, out: str | Path, bytes_per_frame: float, frames_left: int, finished: int
    ) -> None:
        """Build the one-line message from the figures."""
        self.out = str(out)
        self.bytes_per_frame = float(bytes_per_frame)
        self.frames_left = int(frames_left)
        self.finished = int(finished)
        if self.bytes_per_frame > 0:
            need = (
                f"about {_mb(self.bytes_per_frame * self.frames_left)} more are needed for the "
                f"{self.frames_left} frames left ({_mb(self.bytes_per_frame)} per frame so far), "
                "plus room for the metrics and the report"
            )
        else:
            need = f"not even one frame fitted; {self.frames_left} frames are left"
        super().__init__(
            f"the output folder {self.out} is full (no space left on its filesystem): {need}; "
            f"the {self.finished} finished frames are kept and a rerun with the same settings "
            "reuses them: free space there or give another --out"
        )

    def __reduce__(self) -> tuple:  # picklable across Dask workers
        return (
            OutputFullError,
            (self.out, self.bytes_per_frame, self.frames_left, self.finished),
        )
