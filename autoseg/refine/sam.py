"""Segment Anything as a mask generator (paper, Step 3).

:class:`SamGenerator` runs Meta's real ``SamAutomaticMaskGenerator`` on the preprocessed 8-bit
thermal frame (replicated to three channels) and returns its masks as an ordered stack,
**largest first** (ties: higher predicted IoU first), so that :func:`autoseg.refine.base.vote`
paints smaller, more specific masks over larger ones. Pixels no mask covers keep their
projected label (see :mod:`autoseg.refine.base`).

Defaults are the paper's: ``vit_h``, a 32 x 32 point grid, box NMS threshold 0.5, every other
threshold at SAM's own default; all are keyword arguments of :class:`SamGenerator`.

* **Checkpoint**: a path (argument ``checkpoint``), else ``$AUTOSEG_SAM_CHECKPOINT``, else the
  official file name under ``~/.cache/autoseg/sam/``. Nothing is downloaded. The model type is
  inferred from the state dict's shapes or stated (``vit_h`` / ``vit_l`` / ``vit_b``); other
  architectures (e.g. the tiny test model of :mod:`autoseg.refine.sam_tiny`) are given as an
  explicit :class:`SamArchitecture`. A missing, corrupt or mismatched checkpoint raises
  :class:`SamCheckpointError` when the generator is constructed, before any frame.
* **Device**: CUDA when present, else CPU (logged). On CUDA the image encoder runs under
  bfloat16 autocast (float16 where bfloat16 is unsupported) and the mask decoder in float32,
  so mask logits near SAM's thresholds are computed at full precision.
* **Once per process**: models are cached per (checkpoint, architecture, device), so a Dask or
  Prefect worker loads vit_h once however many frames or batches it serves; the generator
  pickles as its options and reloads through that cache on the worker.
* **Frame batching**: :meth:`SamGenerator.generate_batch` runs the image encoder on several
  frames at once, then the real automatic mask generator per frame on the precomputed
  embeddings.
* **Mask cache**: with ``cache_dir``, each frame's masks are stored as a compressed ``.npz``
  (bit-packed) keyed by the frame's content hash and the generator's settings, apart from the
  vote, so changing the land cover source or the class set never reruns SAM.

torch, torchvision and segment_anything are imported lazily (first use), so importing this
module never loads them; see docs/sam.md for the import-order rule with pyrender/OSMesa.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from autoseg.errors import AutosegError
from autoseg.refine.base import Segments
from autoseg.refine.registry import SAM_CHECKPOINT_ENV

if TYPE_CHECKING:  # pragma: no cover
    import torch
    from segment_anything.modeling import Sam

log = logging.getLogger(__name__)

CHECKPOINT_ENV = SAM_CHECKPOINT_ENV
"""Environment variable naming the SAM checkpoint file."""

DEFAULT_CHECKPOINT_DIR = Path("~/.cache/autoseg/sam")
"""Where the official checkpoint is looked for when neither a path nor the variable is given."""

OFFICIAL_CHECKPOINTS: dict[str, tuple[str, str]] = {
    "vit_h": ("sam_vit_h_4b8939.pth", "2.4 GB"),
    "vit_l": ("sam_vit_l_0b3195.pth", "1.2 GB"),
    "vit_b": ("sam_vit_b_01ec64.pth", "358 MB"),
}
"""Model type -> (official file name, size) of Meta's released checkpoints."""

DOWNLOAD_URL = "https://dl.fbaipublicfiles.com/segment_anything/"

_CACHE_FORMAT = 1


class SamCheckpointError(AutosegError, RuntimeError, ValueError):
    """A SAM checkpoint is missing, unreadable, or does not fit the requested model.

    A ``RuntimeError`` (what :mod:`autoseg.refine.registry` documents for a checkpoint that
    cannot be loaded) and a ``ValueError`` (bad configuration).
    """


def _where_to_put(model_type: str | None) -> str:
    sizes = ", ".join(f"{t}: {name} ({size})" for t, (name, size) in OFFICIAL_CHECKPOINTS.items())
    name = OFFICIAL_CHECKPOINTS.get(model_type or "vit_h", OFFICIAL_CHECKPOINTS["vit_h"])[0]
    return (
        f"Download a checkpoint from {DOWNLOAD_URL}<file> on a machine with network access "
        f"(sizes that exist: {sizes}; the paper uses vit_h) and either put it at "
        f"{DEFAULT_CHECKPOINT_DIR / name}, set {CHECKPOINT_ENV}=/path/to/{name}, or give "
        "its path as the refiner option 'checkpoint' (campaign.yaml / CLI)."
    )


@dataclass(frozen=True)
class SamArchitecture:
    """The shape of a SAM model (what ``segment_anything.build_sam`` hard-codes per size).

    The three official sizes are :data:`SAM_ARCHITECTURES`; any other (a distilled or tiny test
    model) is described by an instance of this class and built from
    ``segment_anything.modeling`` exactly as ``build_sam`` builds the official ones.
    """

    encoder_embed_dim: int
    encoder_depth: int
    encoder_num_heads: int
    encoder_global_attn_indexes: tuple[int, ...]
    image_size: int = 1024
    patch_size: int = 16
    window_size: int = 14
    mlp_ratio: float = 4.0
    prompt_embed_dim: int = 256
    mask_in_chans: int = 16
    decoder_depth: int = 2
    decoder_mlp_dim: int = 2048
    decoder_num_heads: int = 8
    num_multimask_outputs: int = 3
    iou_head_depth: int = 3
    iou_head_hidden_dim: int = 256

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | SamArchitecture) -> SamArchitecture:
        """Build from a mapping (e.g. a ``campaign.yaml`` block); unknown keys are an error."""
        if isinstance(values, SamArchitecture):
            return values
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown SAM architecture keys {unknown}; allowed: {sorted(known)}")
        kw = dict(values)
        if "encoder_global_attn_indexes" in kw:
            idx = kw["encoder_global_attn_indexes"]
            kw["encoder_global_attn_indexes"] = tuple(int(i) for i in idx)
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (used in cache keys)."""
        d = asdict(self)
        d["encoder_global_attn_indexes"] = list(self.encoder_global_attn_indexes)
        return d


SAM_ARCHITECTURES: dict[str, SamArchitecture] = {
    "vit_h": SamArchitecture(1280, 32, 16, (7, 15, 23, 31)),
    "vit_l": SamArchitecture(1024, 24, 16, (5, 11, 17, 23)),
    "vit_b": SamArchitecture(768, 12, 12, (2, 5, 8, 11)),
}
"""The official SAM sizes, as in ``segment_anything/build_sam.py``."""


def build_sam_model(architecture: SamArchitecture) -> Sam:
    """Build an (untrained) SAM of the given architecture from ``segment_anything.modeling``.

    Args:
        architecture: the model's shape.

    Returns:
        The model in eval mode, on the CPU, with random weights.
    """
    from functools import partial

    import torch
    from segment_anything.modeling import (
        ImageEncoderViT,
        MaskDecoder,
        PromptEncoder,
        Sam,
        TwoWayTransformer,
    )

    a = architecture
    if a.image_size % a.patch_size:
        raise ValueError(
            f"image_size {a.image_size} is not a multiple of patch_size {a.patch_size}"
        )
    emb = a.image_size // a.patch_size
    sam = Sam(
        image_encoder=ImageEncoderViT(
            depth=a.encoder_depth,
            embed_dim=a.encoder_embed_dim,
            img_size=a.image_size,
            mlp_ratio=a.mlp_ratio,
            norm_layer=partial(torch.nn.LayerNorm, eps=1e-6),
            num_heads=a.encoder_num_heads,
            patch_size=a.patch_size,
            qkv_bias=True,
            use_rel_pos=True,
            global_attn_indexes=a.encoder_global_attn_indexes,
            window_size=a.window_size,
            out_chans=a.prompt_embed_dim,
        ),
        prompt_encoder=PromptEncoder(
            embed_dim=a.prompt_embed_dim,
            image_embedding_size=(emb, emb),
            input_image_size=(a.image_size, a.image_size),
            mask_in_chans=a.mask_in_chans,
        ),
        mask_decoder=MaskDecoder(
            num_multimask_outputs=a.num_multimask_outputs,
            transformer=TwoWayTransformer(
                depth=a.decoder_depth,
                embedding_dim=a.prompt_embed_dim,
                mlp_dim=a.decoder_mlp_dim,
                num_heads=a.decoder_num_heads,
            ),
            transformer_dim=a.prompt_embed_dim,
            iou_head_depth=a.iou_head_depth,
            iou_head_hidden_dim=a.iou_head_hidden_dim,
        ),
        pixel_mean=[123.675, 116.28, 103.53],
        pixel_std=[58.395, 57.12, 57.375],
    )
    return sam.eval()


def resolve_checkpoint(checkpoint: str | os.PathLike[str] | None, model_type: str | None) -> Path:
    """Find the checkpoint file: the argument, else ``$AUTOSEG_SAM_CHECKPOINT``, else the default.

    Raises:
        SamCheckpointError: the file does not exist (the message says where to put it).
    """
    if checkpoint is not None and str(checkpoint) != "":
        path, origin = Path(checkpoint).expanduser(), "the 'checkpoint' option"
    elif os.environ.get(CHECKPOINT_ENV):
        path, origin = Path(os.environ[CHECKPOINT_ENV]).expanduser(), f"${CHECKPOINT_ENV}"
    else:
        name = OFFICIAL_CHECKPOINTS.get(model_type or "vit_h", OFFICIAL_CHECKPOINTS["vit_h"])[0]
        path = (DEFAULT_CHECKPOINT_DIR / name).expanduser()
        origin = f"the default location (no 'checkpoint' option, {CHECKPOINT_ENV} unset)"
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise SamCheckpointError(
            f"SAM checkpoint {path} (from {origin}) {what}. {_where_to_put(model_type)}"
        )
    return path.resolve()


def read_state_dict(path: Path) -> dict[str, torch.Tensor]:
    """Read a SAM state dict (``torch.load``, weights only, memory-mapped where possible).

    Accepts a bare state dict or one wrapped as ``{"model": ...}`` / ``{"state_dict": ...}``.

    Raises:
        SamCheckpointError: the file is not a readable PyTorch state dict.
    """
    import torch

    try:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        except RuntimeError as exc:  # legacy (non-zip) files cannot be memory-mapped
            if "mmap" not in str(exc):
                raise
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise SamCheckpointError(
            f"SAM checkpoint {path} could not be read as a PyTorch state dict "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); the file is "
            f"corrupt or truncated, or not a SAM checkpoint. {_where_to_put(None)}"
        ) from exc
    if isinstance(obj, Mapping):
        for key in ("model", "state_dict"):
            if key in obj and isinstance(obj[key], Mapping):
                obj = obj[key]
    if not isinstance(obj, Mapping) or not all(hasattr(v, "shape") for v in obj.values()):
        raise SamCheckpointError(
            f"SAM checkpoint {path} holds a {type(obj).__name__}, not a state dict of tensors. "
            f"{_where_to_put(None)}"
        )
    return dict(obj)


def encoder_shape(state_dict: Mapping[str, Any]) -> tuple[int, int]:
    """``(embed_dim, depth)`` of the image encoder in a SAM state dict."""
    key = "image_encoder.patch_embed.proj.weight"
    if key not in state_dict:
        raise SamCheckpointError(
            f"the state dict has no '{key}': it is not a Segment Anything checkpoint "
            f"(first keys: {list(state_dict)[:3]}). {_where_to_put(None)}"
        )
    width = int(state_dict[key].shape[0])
    blocks = {k.split(".")[2] for k in state_dict if k.startswith("image_encoder.blocks.")}
    return width, len(blocks)


def infer_model_type(state_dict: Mapping[str, Any]) -> str:
    """Which official SAM size (``vit_h`` / ``vit_l`` / ``vit_b``) a state dict is.

    Raises:
        SamCheckpointError: the encoder's width and depth match none of them.
    """
    width, depth = encoder_shape(state_dict)
    for name, arch in SAM_ARCHITECTURES.items():
        if (arch.encoder_embed_dim, arch.encoder_depth) == (width, depth):
            return name
    known = ", ".join(
        f"{n} ({a.encoder_embed_dim} wide, {a.encoder_depth} blocks)"
        for n, a in SAM_ARCHITECTURES.items()
    )
    raise SamCheckpointError(
        f"the checkpoint's image encoder is {width} wide with {depth} blocks, which is none of "
        f"SAM's sizes ({known}). For a custom model pass its shape as 'architecture' "
        "(autoseg.refine.sam.SamArchitecture)."
    )


def load_sam(
    checkpoint: str | os.PathLike[str] | None,
    *,
    model_type: str | None = None,
    architecture: SamArchitecture | Mapping[str, Any] | None = None,
) -> tuple[Sam, str, SamArchitecture, Path]:
    """Build a SAM and load a checkpoint into it (CPU), checking that the two fit.

    Args:
        checkpoint: the file (``None``: ``$AUTOSEG_SAM_CHECKPOINT`` / the default location).
        model_type: ``vit_h`` / ``vit_l`` / ``vit_b``, or ``None`` to infer it from the shapes.
        architecture: an explicit shape for a custom model (then ``model_type`` must be ``None``
            or ``"custom"``).

    Returns:
        ``(model, model_type, architecture, path)``; ``model_type`` is ``"custom"`` for an
        explicit architecture.

    Raises:
        SamCheckpointError: missing, unreadable or mismatched checkpoint, unknown model type.
    """
    if architecture is not None:
        if model_type not in (None, "custom"):
            raise ValueError(
                f"give either model_type ({model_type!r}) or an explicit architecture, not both"
            )
        arch, kind = SamArchitecture.from_mapping(architecture), "custom"
    elif model_type is not None:
        if model_type not in SAM_ARCHITECTURES:
            raise SamCheckpointError(
                f"unknown SAM model type {model_type!r}; sizes that exist: "
                f"{', '.join(SAM_ARCHITECTURES)} (or pass an explicit 'architecture')"
            )
        arch, kind = SAM_ARCHITECTURES[model_type], model_type
    else:
        arch, kind = None, None
    path = resolve_checkpoint(checkpoint, kind if kind != "custom" else None)
    state = read_state_dict(path)
    if arch is None:
        kind = infer_model_type(state)
        arch = SAM_ARCHITECTURES[kind]
    elif kind != "custom":
        width, depth = encoder_shape(state)
        if (width, depth) != (arch.encoder_embed_dim, arch.encoder_depth):
            try:
                actual = f"a {infer_model_type(state)} checkpoint"
            except SamCheckpointError:
                actual = "a checkpoint of no official size"
            raise SamCheckpointError(
                f"model_type={kind!r} was stated but {path} is {actual} (image encoder {width} "
                f"wide, {depth} blocks; {kind} is {arch.encoder_embed_dim} wide, "
                f"{arch.encoder_depth} blocks). State the right model_type or leave it out to "
                f"infer it. {_where_to_put(kind)}"
            )
    model = build_sam_model(arch)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()][1:4]
        raise SamCheckpointError(
            f"SAM checkpoint {path} does not fit the {kind} architecture: {' '.join(lines)}"
            f" ... Check model_type / architecture. {_where_to_put(kind)}"
        ) from exc
    return model, kind, arch, path


def resolve_device(device: str | None = "auto") -> str:
    """``"auto"`` -> ``"cuda"`` when a GPU is visible, else ``"cpu"``; others pass through."""
    import torch

    if device in (None, "auto"):
        return "cuda" if torch.cuda.is_available() else "cpu"
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} asked for, but torch sees no CUDA device; use 'cpu'")
    return str(device)


_DTYPES = {
    "fp32": None,
    "float32": None,
    "bf16": "bfloat16",
    "bfloat16": "bfloat16",
    "fp16": "float16",
    "float16": "float16",
}


def resolve_precision(precision: str, device: str) -> str:
    """Autocast precision name (``"fp32"``, ``"bf16"``, ``"fp16"``) for a module on ``device``.

    ``"auto"`` is ``bf16`` on CUDA (``fp16`` where bfloat16 is unsupported) and ``fp32`` on CPU.
    """
    if precision == "auto":
        if not device.startswith("cuda"):
            return "fp32"
        import torch

        return "bf16" if torch.cuda.is_bf16_supported() else "fp16"
    if precision not in _DTYPES:
        raise ValueError(f"precision {precision!r}: use one of auto, fp32, bf16, fp16")
    return {None: "fp32", "bfloat16": "bf16", "float16": "fp16"}[_DTYPES[precision]]


def _autocast(precision: str, device: str) -> Any:
    import contextlib

    import torch

    if precision == "fp32":
        return contextlib.nullcontext()
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device_type=torch.device(device).type, dtype=dtype)


@dataclass
class LoadedSam:
    """A model held by the per-process cache."""

    model: Sam
    model_type: str
    architecture: SamArchitecture
    path: Path
    device: str


_MODELS: dict[tuple[Any, ...], LoadedSam] = {}
_MODELS_LOCK = threading.Lock()


def cached_sam(
    checkpoint: str | os.PathLike[str] | None,
    *,
    model_type: str | None = None,
    architecture: SamArchitecture | Mapping[str, Any] | None = None,
    device: str = "cpu",
) -> LoadedSam:
    """Load a SAM once per process, keyed by (checkpoint file, model type, architecture, device).

    The file's size and modification time are part of the key, so a replaced file is reloaded.
    """
    arch = None if architecture is None else SamArchitecture.from_mapping(architecture)
    path = resolve_checkpoint(checkpoint, model_type)
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns, model_type, arch, device)
    with _MODELS_LOCK:
        hit = _MODELS.get(key)
        if hit is not None:
            return hit
        model, kind, arch_used, path = load_sam(path, model_type=model_type, architecture=arch)
        model.to(device)
        loaded = LoadedSam(model, kind, arch_used, path, device)
        _MODELS[key] = loaded
        log.info("SAM %s loaded from %s on %s", kind, path, device)
        return loaded


def clear_model_cache() -> None:
    """Forget every cached model (frees their memory once no generator holds them)."""
    with _MODELS_LOCK:
        _MODELS.clear()


def checkpoint_fingerprint(path: Path) -> str:
    """A cheap content fingerprint: size + SHA-256 of the first and last MiB."""
    h = hashlib.sha256()
    size = path.stat().st_size
    h.update(str(size).encode())
    with open(path, "rb") as f:
        h.update(f.read(1 << 20))
        if size > 2 << 20:
            f.seek(-(1 << 20), os.SEEK_END)
            h.update(f.read())
    return h.hexdigest()


def frame_hash(image: np.ndarray) -> str:
    """SHA-256 of a frame's content, shape and dtype."""
    arr = np.ascontiguousarray(image)
    h = hashlib.sha256(f"{arr.shape}|{arr.dtype.str}|".encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def save_masks(path: str | os.PathLike[str], masks: np.ndarray) -> Path:
    """Write a bool ``(N, H, W)`` mask stack as a compressed, bit-packed ``.npz`` (atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if masks.ndim != 3 or masks.dtype != bool:
        raise ValueError("masks must be a boolean (N, H, W) array")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(
            f, packed=np.packbits(masks, axis=-1), shape=np.asarray(masks.shape, dtype=np.int64)
        )
    os.replace(tmp, path)
    return path


def load_masks(path: str | os.PathLike[str]) -> Segments:
    """Read a mask stack written by :func:`save_masks` as :class:`Segments`."""
    with np.load(path) as z:
        n, h, w = (int(v) for v in z["shape"])
        masks = np.unpackbits(z["packed"], axis=-1, count=w).astype(bool).reshape(n, h, w)
    return Segments(masks=masks)


class MaskCache:
    """Per-frame SAM masks on disk: ``<directory>/<settings key>/<frame hash>.npz``.

    Args:
        directory: the cache root (shared by all generator settings).
        settings_key: the generator's :attr:`SamGenerator.settings_key`.
    """

    def __init__(self, directory: str | os.PathLike[str], settings_key: str) -> None:
        self.directory = Path(directory).expanduser()
        self.settings_key = settings_key

    def path(self, image: np.ndarray) -> Path:
        """Where the masks of ``image`` live (whether or not they exist yet)."""
        return self.directory / self.settings_key[:20] / f"{frame_hash(image)}.npz"

    def load(self, image: np.ndarray) -> Segments | None:
        """The cached masks of ``image``, or ``None`` on a miss (or an unreadable entry)."""
        p = self.path(image)
        if not p.is_file():
            return None
        try:
            seg = load_masks(p)
        except Exception as exc:  # a torn or foreign file is a miss, rewritten afterwards
            log.warning("ignoring unreadable SAM mask cache entry %s: %s", p, exc)
            return None
        return seg if seg.shape == image.shape[:2] else None

    def store(self, image: np.ndarray, segments: Segments) -> Path:
        """Write the masks of ``image``."""
        assert segments.masks is not None
        return save_masks(self.path(image), segments.masks)


@dataclass(frozen=True)
class AmgSettings:
    """``SamAutomaticMaskGenerator`` arguments; defaults are the paper's (box NMS 0.5) / SAM's."""

    points_per_side: int = 32
    pred_iou_thresh: float = 0.88
    stability_score_thresh: float = 0.95
    stability_score_offset: float = 1.0
    box_nms_thresh: float = 0.5
    crop_n_layers: int = 0
    crop_nms_thresh: float = 0.7
    crop_overlap_ratio: float = 512 / 1500
    crop_n_points_downscale_factor: int = 1
    min_mask_region_area: int = 0


def _rle_to_mask(rle: Mapping[str, Any]) -> np.ndarray:
    """Vectorised decoding of SAM's uncompressed (column-major) RLE."""
    h, w = rle["size"]
    counts = np.asarray(rle["counts"], dtype=np.int64)
    flat = np.repeat((np.arange(counts.size) % 2).astype(bool), counts)
    return flat.reshape(w, h).T


def records_to_segments(records: Sequence[Mapping[str, Any]], shape: tuple[int, int]) -> Segments:
    """SAM's mask records -> an ordered mask stack: largest area first, then higher IoU.

    Accepts ``binary_mask`` or ``uncompressed_rle`` records.
    """
    h, w = shape
    if not records:
        return Segments(masks=np.zeros((0, h, w), dtype=bool))
    area = np.array([r["area"] for r in records], dtype=np.int64)
    iou = np.array([r.get("predicted_iou", 0.0) for r in records], dtype=np.float64)
    order = np.lexsort((np.arange(len(records)), -iou, -area))
    masks = np.empty((len(records), h, w), dtype=bool)
    for j, i in enumerate(order):  # one vectorised decode per mask
        seg = records[i]["segmentation"]
        masks[j] = seg if isinstance(seg, np.ndarray) else _rle_to_mask(seg)
    return Segments(masks=masks)


class SamGenerator:
    """Segment Anything's automatic masks as a :class:`~autoseg.refine.base.MaskGenerator`.

    Args:
        checkpoint: SAM state-dict file (``None``: ``$AUTOSEG_SAM_CHECKPOINT``, else
            ``~/.cache/autoseg/sam/<official name>``).
        model_type: ``vit_h`` / ``vit_l`` / ``vit_b``; ``None`` infers it from the file.
        architecture: explicit shape of a custom model (mapping or :class:`SamArchitecture`).
        device: ``"auto"`` (CUDA if present, else CPU), ``"cpu"``, ``"cuda"``, ``"cuda:1"``...
        precision: image-encoder autocast: ``"auto"`` (bf16 on CUDA, fp32 on CPU), ``"fp32"``,
            ``"bf16"``, ``"fp16"``.
        decoder_precision: the same for the mask decoder; default ``"fp32"`` keeps mask logits
            near the thresholds exact.
        points_per_batch: prompts decoded together (``None``: 256 on CUDA, 64 on CPU). Does not
            change the masks, only speed and memory.
        batch_size: frames encoded together by :meth:`generate_batch` (``None``: 4 on CUDA, 1 on
            CPU).
        cache_dir: root of the on-disk mask cache (``None``: no cache).
        num_threads: if given, ``torch.set_num_threads`` for this process (CPU inference).
        points_per_side, pred_iou_thresh, stability_score_thresh, stability_score_offset,
            box_nms_thresh, crop_n_layers, crop_nms_thresh, crop_overlap_ratio,
            crop_n_points_downscale_factor, min_mask_region_area: ``SamAutomaticMaskGenerator``'s
            arguments (:class:`AmgSettings` holds the defaults).

    Raises:
        SamCheckpointError: missing / corrupt / mismatched checkpoint (at construction).
    """

    name = "sam"

    def __init__(
        self,
        checkpoint: str | os.PathLike[str] | None = None,
        *,
        model_type: str | None = None,
        architecture: SamArchitecture | Mapping[str, Any] | None = None,
        device: str = "auto",
        precision: str = "auto",
        decoder_precision: str = "fp32",
        points_per_batch: int | None = None,
        batch_size: int | None = None,
        cache_dir: str | os.PathLike[str] | None = None,
        num_threads: int | None = None,
        **amg: Any,
    ) -> None:
        known = {f.name for f in fields(AmgSettings)}
        unknown = sorted(set(amg) - known)
        if unknown:
            raise TypeError(
                f"unknown SAM option(s) {unknown}; mask-generator options are {sorted(known)}"
            )
        self.settings = AmgSettings(**amg)
        self._options: dict[str, Any] = dict(
            checkpoint=None if checkpoint is None else str(checkpoint),
            model_type=model_type,
            architecture=None
            if architecture is None
            else SamArchitecture.from_mapping(architecture).to_dict(),
            device=device,
            precision=precision,
            decoder_precision=decoder_precision,
            points_per_batch=points_per_batch,
            batch_size=batch_size,
            cache_dir=None if cache_dir is None else str(cache_dir),
            num_threads=num_threads,
            **amg,
        )
        import torch
        from segment_anything import SamAutomaticMaskGenerator

        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        self.device = resolve_device(device)
        self.precision = resolve_precision(precision, self.device)
        self.decoder_precision = resolve_precision(decoder_precision, self.device)
        cuda = self.device.startswith("cuda")
        self.points_per_batch = int(points_per_batch or (256 if cuda else 64))
        self.batch_size = int(batch_size or (4 if cuda else 1))
        self._loaded = cached_sam(
            checkpoint, model_type=model_type, architecture=architecture, device=self.device
        )
        self.model_type = self._loaded.model_type
        self.checkpoint = self._loaded.path
        self._predictor = _preset_predictor_class()(self._loaded.model, self._encode)
        self._amg = SamAutomaticMaskGenerator(
            self._loaded.model,
            points_per_batch=self.points_per_batch,
            output_mode="uncompressed_rle",
            **asdict(self.settings),
        )
        self._amg.predictor = self._predictor
        self.settings_key = self._settings_key()
        self.cache = None if cache_dir is None else MaskCache(cache_dir, self.settings_key)
        log.info(
            "SAM generator: %s on %s (encoder %s, decoder %s), %d x %d points, %d per batch%s",
            self.model_type,
            self.device,
            self.precision,
            self.decoder_precision,
            self.settings.points_per_side,
            self.settings.points_per_side,
            self.points_per_batch,
            f", mask cache {self.cache.directory}" if self.cache else "",
        )

    @classmethod
    def from_options(cls, **options: Any) -> SamGenerator:
        """Build from refiner options (``campaign.yaml`` / CLI); same keywords as the class."""
        return cls(**options)

    @property
    def options(self) -> dict[str, Any]:
        """The options this generator was built with (what it pickles as)."""
        return dict(self._options)

    def __getstate__(self) -> dict[str, Any]:
        return self.options

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]  # reloads through the process cache

    def _settings_key(self) -> str:
        payload = {
            "format": _CACHE_FORMAT,
            "checkpoint": checkpoint_fingerprint(self.checkpoint),
            "architecture": self._loaded.architecture.to_dict(),
            "amg": asdict(self.settings),
            "precision": [self.precision, self.decoder_precision],
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()

    def _encode(self, images: Sequence[np.ndarray]) -> tuple[torch.Tensor, list[tuple[int, int]]]:
        """Image embeddings of HWC uint8 frames, encoded as one batch."""
        import torch

        model = self._loaded.model
        inputs, sizes = [], []
        for im in images:
            x = self._predictor.transform.apply_image(im)
            t = torch.as_tensor(x, device=self.device).permute(2, 0, 1).contiguous()[None]
            sizes.append((int(t.shape[-2]), int(t.shape[-1])))
            inputs.append(model.preprocess(t.float()))
        with torch.inference_mode(), _autocast(self.precision, self.device):
            feats = model.image_encoder(torch.cat(inputs))
        return feats.float(), sizes

    def _check(self, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(
                f"SAM takes the preprocessed frame as uint8 (H, W); got {image.dtype} "
                f"{image.shape}. Run the thermal preprocessing (8-bit) first."
            )
        return image

    def _run(self, images: Sequence[np.ndarray]) -> list[Segments]:
        import torch

        out: list[Segments] = []
        for start in range(0, len(images), self.batch_size):
            chunk = [
                np.ascontiguousarray(np.repeat(im[..., None], 3, axis=2))
                for im in images[start : start + self.batch_size]
            ]
            feats, sizes = self._encode(chunk)
            for i, rgb in enumerate(chunk):
                self._predictor.preset(rgb, feats[i : i + 1], sizes[i])
                try:
                    with torch.inference_mode(), _autocast(self.decoder_precision, self.device):
                        records = self._amg.generate(rgb)
                finally:
                    self._predictor.preset(None)
                out.append(records_to_segments(records, rgb.shape[:2]))
        return out

    def generate(self, image: np.ndarray) -> Segments:
        """Masks of one preprocessed frame (uint8 ``(H, W)``), largest first."""
        return self.generate_batch([image])[0]

    def generate_batch(self, images: Sequence[np.ndarray]) -> list[Segments]:
        """Masks of several frames; cache hits are read, the misses encoded in batches."""
        images = [self._check(im) for im in images]
        out: list[Segments | None] = [None] * len(images)
        todo = []
        for i, im in enumerate(images):
            hit = self.cache.load(im) if self.cache is not None else None
            if hit is None:
                todo.append(i)
            else:
                out[i] = hit
        if self.cache is not None:
            log.debug("SAM mask cache: %d hits, %d misses", len(images) - len(todo), len(todo))
        done = self._run([images[i] for i in todo]) if todo else []
        for i, seg in zip(todo, done, strict=True):
            if self.cache is not None:
                self.cache.store(images[i], seg)
            out[i] = seg
        return out  # type: ignore[return-value]

    def cache_batch(self, images: Iterable[np.ndarray]) -> list[Path]:
        """Make sure the masks of ``images`` are in the cache; return their ``.npz`` paths."""
        if self.cache is None:
            raise ValueError("cache_batch needs a generator built with cache_dir")
        images = list(images)
        self.generate_batch(images)
        return [self.cache.path(np.asarray(im)) for im in images]


@functools.cache
def _preset_predictor_class() -> type:
    """Define ``PresetPredictor`` on first use, so segment_anything is imported lazily."""
    from segment_anything import SamPredictor

    class PresetPredictor(SamPredictor):
        """``SamPredictor`` whose ``set_image`` can use an embedding computed in a batch.

        ``SamAutomaticMaskGenerator`` calls ``set_image`` once per crop. For the array whose
        embedding was preset (same buffer, shape and strides: the full-frame crop) that embedding
        is used as is; any other crop is encoded on the spot, at the same precision.
        """

        def __init__(self, model: Any, encode: Any) -> None:
            super().__init__(model)
            self._encode = encode
            self._preset: tuple[Any, ...] | None = None

        def preset(
            self,
            image: np.ndarray | None,
            features: Any = None,
            input_size: tuple[int, int] | None = None,
        ) -> None:
            """Set (or clear, with ``None``) the embedding of the next ``set_image(image)``."""
            if image is None:
                self._preset = None
            else:
                ptr = image.__array_interface__["data"][0]
                self._preset = (image.shape, image.strides, ptr, features, input_size)

        def set_image(self, image: np.ndarray, image_format: str = "RGB") -> None:
            """Use the preset embedding for ``image`` if it is that array, else encode it."""
            if image_format != self.model.image_format:
                image = image[..., ::-1]
            p = self._preset
            ptr = image.__array_interface__["data"][0]
            if p is not None and (image.shape, image.strides, ptr) == p[:3]:
                features, input_size = p[3], p[4]
            else:
                feats, sizes = self._encode([np.ascontiguousarray(image)])
                features, input_size = feats, sizes[0]
            self.reset_image()
            self.original_size = tuple(image.shape[:2])
            self.input_size = input_size
            self.features = features
            self.is_image_set = True

    return PresetPredictor


def _register() -> None:
    from autoseg.refine.registry import register

    register("sam", SamGenerator)


_register()
