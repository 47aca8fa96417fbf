"""The cells of each experiment kind: what varies, at which value, with which seed.

A :class:`Cell` is one evaluation of the campaign's (subsampled) frames; the table aggregates the
cells of one factor and value over their seeds. The unperturbed cell (sigma 0, offset 0) is
deterministic and evaluated once (seed 0) whatever the number of seeds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from autoseg.experiments.perturb import FACTORS

#: the experiment kinds ``autoseg experiment`` runs
KINDS = ("pose-error", "time-offset", "refiner", "resolution", "elevation")

#: the default sigma grid per pose factor (metres, metres, degrees), as in the issue
DEFAULT_SIGMAS: dict[str, tuple[float, ...]] = {
    "horizontal": (0.0, 1.0, 2.0, 4.0, 8.0),
    "altitude": (0.0, 1.0, 2.0, 4.0, 8.0),
    "attitude": (0.0, 0.5, 1.0, 2.0, 3.5, 5.0),
}
#: the default clock offsets (seconds added to the frame times)
DEFAULT_OFFSETS: tuple[float, ...] = (-1.0, -0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5, 1.0)
#: the unit of each factor's value, for tables and plots
UNITS = {
    "horizontal": "m",
    "altitude": "m",
    "attitude": "deg",
    "time-offset": "s",
    "refiner": "",
    "resolution": "",
    "elevation": "",
}


@dataclass(frozen=True)
class Cell:
    """One evaluation: ``factor`` at ``value`` (a sigma, an offset, or a refiner name), one seed.

    Attributes:
        kind: the experiment kind (:data:`KINDS`).
        factor: ``horizontal`` / ``altitude`` / ``attitude``, ``time-offset`` or ``refiner``.
        value: the sigma (m or deg), the offset (s), or the refiner's name.
        seed: the noise seed (0 where nothing is random).
        class_set: the class set of labels and metrics.
    """

    kind: str
    factor: str
    value: float | str
    seed: int
    class_set: str

    @property
    def name(self) -> str:
        """A short readable name (the MLflow run name)."""
        unit = UNITS.get(self.factor, "")
        value = f"{self.value:g}{unit}" if isinstance(self.value, float) else str(self.value)
        seed = f" seed {self.seed}" if self.kind == "pose-error" and self.value != 0 else ""
        return f"{self.factor} {value}{seed} {self.class_set}"


def pose_error_cells(
    sigmas: Mapping[str, Sequence[float]] | None = None,
    seeds: int = 3,
    class_set: str = "cm6",
) -> list[Cell]:
    """The pose-error grid: every factor x sigma x seed; one shared unperturbed cell first.

    ``sigmas`` maps a factor of :data:`~autoseg.experiments.perturb.FACTORS` to its sigmas
    (default :data:`DEFAULT_SIGMAS`); a zero sigma is the baseline, evaluated once.
    """
    if seeds < 1:
        raise ValueError("seeds must be at least 1")
    grid = DEFAULT_SIGMAS if sigmas is None else sigmas
    unknown = sorted(set(grid) - set(FACTORS))
    if unknown:
        raise ValueError(f"unknown pose factors {unknown}; choose from {FACTORS}")
    cells = [Cell("pose-error", "baseline", 0.0, 0, class_set)]
    for factor, values in grid.items():
        for sigma in values:
            if float(sigma) < 0:
                raise ValueError(f"{factor}: sigma {sigma} is negative")
            if float(sigma) == 0:
                continue
            cells += [Cell("pose-error", factor, float(sigma), s, class_set) for s in range(seeds)]
    return cells


def time_offset_cells(
    offsets: Sequence[float] = DEFAULT_OFFSETS, class_set: str = "cm6"
) -> list[Cell]:
    """The time-offset grid: one deterministic cell per clock offset (seconds)."""
    return [Cell("time-offset", "time-offset", float(o), 0, class_set) for o in offsets]


def refiner_cells(
    refiners: Sequence[str], class_sets: Sequence[str] = ("cm6", "cm5", "cm3")
) -> list[Cell]:
    """The refiner grid: every refiner x class set (``none`` is the projection itself)."""
    return [Cell("refiner", "refiner", r, 0, cs) for cs in class_sets for r in refiners]


def variant_cells(kind: str, names: Sequence[str], class_set: str = "cm6") -> list[Cell]:
    """The ``resolution`` / ``elevation`` grid: one cell per terrain variant (its name)."""
    if kind not in ("resolution", "elevation"):
        raise ValueError(f"variant cells are of the resolution or elevation kind, not {kind!r}")
    return [Cell(kind, kind, str(n), 0, class_set) for n in names]
