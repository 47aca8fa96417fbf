"""Aggregating cells into a table: mean and 95 % t-interval over seeds, the tolerance rule, files.

A *record* is one evaluated cell as a plain dict: ``factor``, ``value``, ``seed``, ``class_set``,
``frames`` and ``scores`` (score name -> mIoU). :func:`aggregate` groups records by (factor,
value, class set, score) and gives the mean over seeds with the two-sided 95 % Student t
interval of the mean (``mean +- t_{0.975, n-1} * s / sqrt(n)``; a single seed has no band).
:func:`tolerance_sigma` is the rule of the pose-error experiment: the smallest sigma whose whole
band lies more than ``tol`` below the unperturbed value.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Row:
    """One line of an experiment's table.

    Attributes:
        factor: what varies (``horizontal``, ``altitude``, ``attitude``, ``time-offset``,
            ``refiner``).
        value: its value (sigma, offset, or refiner name).
        class_set: the class set.
        score: ``projected`` or the refiner's name.
        n: seeds aggregated.
        mean: mean mIoU over seeds.
        std: sample standard deviation (0 for one seed).
        low: lower end of the 95 % t-interval of the mean (the mean for one seed).
        high: upper end (the mean for one seed).
        frames: frames scored per seed.
    """

    factor: str
    value: float | str
    class_set: str
    score: str
    n: int
    mean: float
    std: float
    low: float
    high: float
    frames: int


def t_interval(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """``(mean, low, high)``: the two-sided Student t interval of the mean (NaNs dropped).

    One value gives ``(v, v, v)``; no finite value gives NaNs.
    """
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(v.mean())
    if v.size == 1:
        return mean, mean, mean
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return mean, mean - half, mean + half


def _sort_key(value: float | str) -> tuple[int, float, str]:
    return (0, float(value), "") if isinstance(value, int | float) else (1, 0.0, str(value))


def aggregate(records: Iterable[dict[str, Any]], confidence: float = 0.95) -> list[Row]:
    """Rows over seeds, ordered by factor, class set, value (names as first seen), score.

    A record with factor ``baseline`` (the unperturbed pose-error cell) becomes the value-0 row of
    every other factor of the records.
    """
    records = list(records)
    factors = list(dict.fromkeys(r["factor"] for r in records if r["factor"] != "baseline"))
    expanded: list[dict[str, Any]] = []
    for r in records:
        if r["factor"] == "baseline":
            expanded += [{**r, "factor": f, "value": 0.0} for f in factors or ["baseline"]]
        else:
            expanded.append(r)
    groups: dict[tuple[str, float | str, str, str], list[tuple[float, int]]] = {}
    order_cs = list(dict.fromkeys(r["class_set"] for r in expanded))
    order_score: dict[str, int] = {}
    for r in expanded:
        for score, miou in r["scores"].items():
            order_score.setdefault(score, len(order_score))
            key = (r["factor"], r["value"], r["class_set"], score)
            groups.setdefault(key, []).append((miou, int(r.get("frames", 0))))
    order_f = list(dict.fromkeys(r["factor"] for r in expanded))
    order_names = list(dict.fromkeys(r["value"] for r in expanded if isinstance(r["value"], str)))

    def value_key(value: float | str) -> tuple[int, float, str]:
        if isinstance(value, str):  # names (refiners) keep the order of the grid
            return (1, float(order_names.index(value)), value)
        return _sort_key(value)

    rows = []
    for (factor, value, cs, score), items in groups.items():
        vals = [m for m, _ in items]
        mean, low, high = t_interval(vals, confidence)
        finite = [x for x in vals if x is not None and math.isfinite(x)]
        std = float(np.std(finite, ddof=1)) if len(finite) > 1 else 0.0
        rows.append(
            Row(
                factor,
                value,
                cs,
                score,
                len(finite),
                mean,
                std,
                low,
                high,
                min(f for _, f in items),
            )
        )
    rows.sort(
        key=lambda r: (
            order_f.index(r.factor),
            order_cs.index(r.class_set),
            value_key(r.value),
            order_score[r.score],
        )
    )
    return rows


def tolerance_sigma(rows: Sequence[Row], factor: str, score: str, tol: float) -> float | None:
    """The smallest sigma whose 95 % band lies wholly below (unperturbed mean - ``tol``).

    The unperturbed value is the factor's value-0 row of ``score``; None if the band never leaves
    it by ``tol`` on the grid (or there is no value-0 row).
    """
    mine = [r for r in rows if r.factor == factor and r.score == score]
    base = [r for r in mine if not isinstance(r.value, str) and float(r.value) == 0.0]
    if not base:
        return None
    ref = base[0].mean
    for r in sorted(mine, key=lambda r: _sort_key(r.value)):
        if isinstance(r.value, str) or float(r.value) == 0.0:
            continue
        if math.isfinite(r.high) and r.high < ref - tol:
            return float(r.value)
    return None


def write_csv(rows: Sequence[Row], path: Path) -> Path:
    """``table.csv``: one line per :class:`Row`, the fields as columns."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in fields(Row)]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in rows:
            d = asdict(r)
            w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in d.items()})
    return path


def write_markdown(
    rows: Sequence[Row],
    path: Path,
    *,
    title: str,
    notes: Sequence[str] = (),
    units: dict[str, str] | None = None,
) -> Path:
    """``table.md``: a title, the table (mean and 95 % band in mIoU), then ``notes`` lines."""
    units = units or {}
    lines = [
        f"### {title}",
        "",
        "| factor | value | class set | score | seeds | mean mIoU | 95 % band | frames |",
        "|---|---:|---|---|---:|---:|---|---:|",
    ]
    for r in rows:
        unit = units.get(r.factor, "")
        value = f"{r.value:g} {unit}".strip() if isinstance(r.value, float) else str(r.value)
        band = "-" if r.n < 2 else f"{r.low:.3f} - {r.high:.3f}"
        lines.append(
            f"| {r.factor} | {value} | {r.class_set} | {r.score} | {r.n} | {r.mean:.3f} | "
            f"{band} | {r.frames} |"
        )
    if notes:
        lines += ["", *notes]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def plot_table(
    rows: Sequence[Row], path: Path, *, title: str, units: dict[str, str] | None = None
) -> Path:
    """A PNG: mIoU against the value per factor with the 95 % band, or bars for refiners."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = units or {}
    factors = list(dict.fromkeys(r.factor for r in rows))
    wide = max(len({r.value for r in rows if r.factor == f}) for f in factors) > 5
    fig, axes = plt.subplots(
        1, len(factors), figsize=((6.4 if wide else 4.2) * len(factors), 3.6), squeeze=False
    )
    for ax, factor in zip(axes[0], factors, strict=True):
        mine = [r for r in rows if r.factor == factor]
        numeric = all(not isinstance(r.value, str) for r in mine)
        series = list(dict.fromkeys((r.class_set, r.score) for r in mine))
        if numeric:
            for cs, score in series:
                s = [r for r in mine if (r.class_set, r.score) == (cs, score)]
                x = [float(r.value) for r in s]
                ax.plot(x, [r.mean for r in s], marker="o", label=f"{score} {cs}")
                ax.fill_between(x, [r.low for r in s], [r.high for r in s], alpha=0.25)
            ax.set_xlabel(f"{factor} ({units.get(factor, '')})")
        else:
            names = list(dict.fromkeys(str(r.value) for r in mine))
            scores = list(dict.fromkeys(r.score for r in mine))
            width = 0.8 / max(1, len(series))
            for j, (cs, score) in enumerate(series):  # one bar per class set (and score)
                by = {str(r.value): r.mean for r in mine if (r.class_set, r.score) == (cs, score)}
                ax.bar(
                    np.arange(len(names)) + j * width,
                    [by.get(n, math.nan) for n in names],
                    width,
                    label=cs if len(scores) == 1 else f"{score} {cs}",
                )
            ax.set_xticks(
                np.arange(len(names)) + width * (len(series) - 1) / 2,
                names,
                rotation=45 if len(names) > 4 else 0,
                ha="right" if len(names) > 4 else "center",
            )
        ax.set_ylabel("mIoU")
        ax.set_title(factor)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
