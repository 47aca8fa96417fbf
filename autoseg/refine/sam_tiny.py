"""A deliberately tiny Segment Anything, for tests and CPU benchmarks (no weights to download).

The architecture is SAM's own (built by :func:`autoseg.refine.sam.build_sam_model` from
``segment_anything.modeling``), shrunk: 256-pixel input, a 64-wide 2-block image encoder, a
32-wide one-layer mask decoder. Use it with ``points_per_side=TINY_POINTS_PER_SIDE``. The weights
are random (seeded); :func:`write_tiny_sam_checkpoint` saves them as an ordinary state dict, so
tests run the real loading path (``SamGenerator(path, architecture=TINY_SAM)``) and the real
``SamAutomaticMaskGenerator``.

Random weights predict IoUs near 0 and low-contrast logits, so SAM's default filters (predicted
IoU 0.88, stability 0.95) would drop every mask. ``confident=True`` (the default) sets the IoU
head's output bias to 1 and scales the decoder's hypernetwork output layers, so that the tiny
model produces masks that pass SAM's default thresholds: the whole filtering, NMS and RLE path
then runs as it does with real weights. The masks mean nothing; their count, shapes and order do.
"""

from __future__ import annotations

import os
from pathlib import Path

from autoseg.refine.sam import SamArchitecture, build_sam_model

TINY_SAM = SamArchitecture(
    encoder_embed_dim=64,
    encoder_depth=2,
    encoder_num_heads=2,
    encoder_global_attn_indexes=(1,),
    image_size=256,
    patch_size=16,
    window_size=8,
    prompt_embed_dim=32,
    mask_in_chans=4,
    decoder_depth=1,
    decoder_mlp_dim=64,
    decoder_num_heads=2,
    iou_head_depth=3,
    iou_head_hidden_dim=32,
)
"""The tiny architecture (pass as ``architecture=`` to :class:`autoseg.refine.sam.SamGenerator`)."""

TINY_POINTS_PER_SIDE = 8

LOGIT_GAIN = 5000.0
"""Factor on the hypernetwork output layers when ``confident`` (random logits have std ~0.02)."""
"""Point grid for the tiny model (8 x 8 prompts)."""


def write_tiny_sam_checkpoint(
    path: str | os.PathLike[str], *, seed: int = 0, confident: bool = True
) -> Path:
    """Build the tiny SAM with seeded random weights and save its state dict.

    Args:
        path: the ``.pth`` file to write (parents are created).
        seed: ``torch.manual_seed`` for the weights (same seed, same file content).
        confident: make masks pass SAM's default IoU / stability filters (see module doc).

    Returns:
        The written path.
    """
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = torch.random.get_rng_state()
    try:
        torch.manual_seed(seed)
        model = build_sam_model(TINY_SAM)
    finally:
        torch.random.set_rng_state(state)
    if confident:
        dec = model.mask_decoder
        with torch.no_grad():
            dec.iou_prediction_head.layers[-1].bias.fill_(1.0)
            for mlp in dec.output_hypernetworks_mlps:
                mlp.layers[-1].weight.mul_(LOGIT_GAIN)
    torch.save(model.state_dict(), path)
    return path
