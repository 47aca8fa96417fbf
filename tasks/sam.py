"""Prefect task: Segment Anything masks for batches of frames, written to the mask cache.

The masks are computed apart from projection and vote: this task reads the raw frames,
preprocesses them (:func:`autoseg.thermal.preprocess`), runs
:class:`autoseg.refine.sam.SamGenerator` on them in encoder batches and leaves one ``.npz`` per
frame in the mask cache; it returns the paths. The labelling step then builds the same
generator (same options, same ``cache_dir``), whose ``generate`` reads those files instead of
running SAM, so the vote can run on CPU workers and a change of land cover source or class set
never reruns SAM.

Placement on a GPU:

* **Dask** (``DaskTaskRunner``): start GPU workers with ``--resources GPU=1`` (or
  ``cluster_kwargs={"resources": {"GPU": 1}}``) and submit through :func:`submit_sam_masks`,
  which wraps each submission in ``dask.annotate(resources={"GPU": 1})`` so these tasks only run
  there, one at a time per GPU, while projection runs on the other workers.
* **Prefect work pool**: deploy the flow that calls this task to a GPU work pool; the task is
  tagged ``gpu`` so a tag concurrency limit (``prefect concurrency-limit create gpu 1``) keeps one
  per GPU.

The model is loaded once per worker process (the process cache of :mod:`autoseg.refine.sam`),
not per task run.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE

from autoseg.refine.sam import SamGenerator
from autoseg.thermal import preprocess, read_frame

GPU_RESOURCES = {"GPU": 1}
"""Dask worker resources a SAM task asks for."""


def _frame8(frame: str | np.ndarray) -> np.ndarray:
    if isinstance(frame, np.ndarray):
        return frame if frame.dtype == np.uint8 and frame.ndim == 2 else preprocess(frame)
    return preprocess(read_frame(frame))


@task(name="sam-masks", tags=["gpu"], cache_policy=NO_CACHE, retries=0)
def sam_masks_task(
    frames: Sequence[str | np.ndarray], options: Mapping[str, Any], cache_dir: str
) -> list[str]:
    """Compute (or find) the SAM masks of a batch of frames; return their cache files.

    Args:
        frames: raw frame paths (read and preprocessed here) or arrays; a uint8 ``(H, W)`` array
            is taken as already preprocessed.
        options: :class:`SamGenerator` keyword arguments (``refiner_options`` of the campaign),
            e.g. ``checkpoint``, ``model_type``, ``points_per_side``, ``batch_size``.
        cache_dir: the mask cache root shared with the labelling step.

    Returns:
        One ``.npz`` path per frame, in order (:func:`autoseg.refine.sam.load_masks` reads it).
    """
    logger = get_run_logger()
    gen = SamGenerator.from_options(**{**dict(options), "cache_dir": cache_dir})
    images = [_frame8(f) for f in frames]
    misses = sum(not gen.cache.path(im).is_file() for im in images)  # type: ignore[union-attr]
    paths = gen.cache_batch(images)
    logger.info(
        "SAM %s on %s: %d frames (%d computed, %d from the mask cache)",
        gen.model_type,
        gen.device,
        len(images),
        misses,
        len(images) - misses,
    )
    return [str(p) for p in paths]


def frame_batches(frames: Sequence[Any], frames_per_task: int) -> list[list[Any]]:
    """Split ``frames`` into consecutive task batches of at most ``frames_per_task``."""
    if frames_per_task < 1:
        raise ValueError(f"frames_per_task must be >= 1, got {frames_per_task}")
    return [list(frames[i : i + frames_per_task]) for i in range(0, len(frames), frames_per_task)]


def submit_sam_masks(
    frames: Sequence[str | np.ndarray],
    options: Mapping[str, Any],
    cache_dir: str,
    *,
    frames_per_task: int = 32,
    resources: Mapping[str, float] | None = GPU_RESOURCES,
) -> list[Any]:
    """Submit :func:`sam_masks_task` over ``frames`` in batches (inside a flow).

    Each submission carries Dask resource annotations (``resources``; ``None`` for none), which a
    ``DaskTaskRunner`` uses to place the task on a GPU worker; other task runners ignore them.

    Returns:
        The Prefect futures, one per batch, each resolving to that batch's ``.npz`` paths.
    """
    futures = []
    for batch in frame_batches(frames, frames_per_task):
        ctx: Any = contextlib.nullcontext()
        if resources:
            import dask

            ctx = dask.annotate(resources=dict(resources))
        with ctx:
            futures.append(sam_masks_task.submit(batch, dict(options), cache_dir))
    return futures
