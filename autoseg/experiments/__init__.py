"""The paper's experiments (Sec. V) as a pure library: grids, pose perturbation, evaluation, tables.

- :mod:`~autoseg.experiments.perturb`: Gaussian noise on a campaign's frame poses (horizontal
  position, altitude, attitude), seeded, applied in memory (no file is touched), and clock offsets;
- :mod:`~autoseg.experiments.grid`: the cells of each experiment kind (``pose-error``,
  ``time-offset``, ``refiner``, ``resolution``, ``elevation``);
- :mod:`~autoseg.experiments.coarsen`: land cover by mode (majority) and elevation by mean onto a
  coarser grid aligned with the terrain preparer's;
- :mod:`~autoseg.experiments.variants`: the terrain variants of ``resolution`` / ``elevation``
  (what a campaign can give, and why the rest is skipped), their rasters and campaign configs;
- :mod:`~autoseg.experiments.evaluate`: frames loaded once (thermal, truth), projections cached
  where a factor leaves them unchanged, confusion matrices per cell;
- :mod:`~autoseg.experiments.table`: mean and 95 % t-interval over seeds, the tolerance rule,
  ``table.csv`` / ``table.md`` writers and matplotlib plots.

The Prefect flow is ``autoseg_flows.experiment``; the command ``autoseg experiment``
(docs/experiments.md).
"""

from autoseg.experiments.evaluate import CellScore, FrameData, evaluate_cell, load_frames
from autoseg.experiments.grid import (
    DEFAULT_SIGMAS,
    KINDS,
    Cell,
    pose_error_cells,
    refiner_cells,
    time_offset_cells,
    variant_cells,
)
from autoseg.experiments.perturb import (
    FACTORS,
    frames_within,
    offset_trajectory,
    perturb_poses,
)
from autoseg.experiments.table import (
    Row,
    aggregate,
    plot_table,
    t_interval,
    tolerance_sigma,
    write_csv,
    write_markdown,
)
from autoseg.experiments.variants import Variant, elevation_variants, resolution_variants

__all__ = [
    "DEFAULT_SIGMAS",
    "FACTORS",
    "KINDS",
    "Cell",
    "CellScore",
    "FrameData",
    "Row",
    "Variant",
    "aggregate",
    "elevation_variants",
    "evaluate_cell",
    "load_frames",
    "frames_within",
    "offset_trajectory",
    "perturb_poses",
    "plot_table",
    "pose_error_cells",
    "refiner_cells",
    "resolution_variants",
    "t_interval",
    "time_offset_cells",
    "tolerance_sigma",
    "variant_cells",
    "write_csv",
    "write_markdown",
]
