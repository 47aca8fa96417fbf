"""The confidence models (lookup tables, the earlier logistic model), the model file, probability."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from autoseg.confidence.features import BASE_FEATURES, FEATURES, stack_features
from autoseg.confidence.geometry import UNKNOWN

_MODEL_FILE = "confidence.json"


@dataclass(frozen=True)
class ConfidenceModel:
    """Weights of the logistic model over :data:`FEATURES` plus one indicator per class id.

    Attributes:
        weights: the shared features' weights, in :data:`FEATURES` order.
        class_weights: ``class id -> weight`` (classes not listed weigh 0).
        source: how the weights were obtained (the fitting command and campaigns).
    """

    weights: tuple[float, ...]
    class_weights: dict[int, float]
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.weights) != len(FEATURES):
            raise ValueError(f"a confidence model needs {len(FEATURES)} weights ({FEATURES})")


#: A model for class sets without fitted weights: confident away from boundaries and on agreement.
PRIOR_MODEL = ConfidenceModel(
    weights=(-0.5, 1.0, 0.5, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0) + (0.0,) * 9,
    class_weights={},
    source="hand-set prior (no fitted weights for this class set)",
)


@dataclass(frozen=True)
class Axis:
    """Uniform bins of one feature: ``bins`` cells over ``[lo, hi]``, the end cells open-ended.

    Attributes:
        feature: a name of :data:`BASE_FEATURES`.
        lo: the lower edge of the first bin.
        hi: the upper edge of the last bin (> ``lo``).
        bins: the number of bins (>= 1).
    """

    feature: str
    lo: float
    hi: float
    bins: int

    def __post_init__(self) -> None:
        if self.feature not in BASE_FEATURES:
            raise ValueError(f"unknown confidence feature {self.feature!r} ({BASE_FEATURES})")
        if not (self.bins >= 1 and self.hi > self.lo):
            raise ValueError(f"axis {self.feature}: need bins >= 1 and hi > lo, got {self}")

    def index(self, x: np.ndarray) -> np.ndarray:
        """The bin (int32, same shape) of every value of ``x``."""
        scale = np.float32(self.bins / (self.hi - self.lo))
        b = (np.asarray(x, dtype=np.float32) - np.float32(self.lo)) * scale
        return np.clip(b, 0, self.bins - 1).astype(np.int32)


@dataclass(frozen=True)
class TableTerm:
    """One additive term of a :class:`TableModel`: a lookup table over one or two binned features.

    Attributes:
        axes: the binned features (one or two); cell index ``bin_0 * axes[1].bins + bin_1``.
        table: float32 ``(slots, cells)`` logit contributions; ``slots`` is the number of the
            model's class ids when ``by_class`` (row ``i``: ``class_ids[i]``, last row: any other
            class), else 1.
        by_class: one row per class of the label.
    """

    axes: tuple[Axis, ...]
    table: np.ndarray
    by_class: bool = True

    @property
    def cells(self) -> int:
        """Cells per row of :attr:`table`."""
        n = 1
        for a in self.axes:
            n *= a.bins
        return n

    def cell(self, feats: dict[str, np.ndarray]) -> np.ndarray:
        """The cell index (int32) of every pixel, without the class row."""
        idx = self.axes[0].index(feats[self.axes[0].feature])
        for a in self.axes[1:]:
            idx = idx * np.int32(a.bins) + a.index(feats[a.feature])
        return idx


@dataclass(frozen=True)
class TableModel:
    """An additive model of piecewise-constant lookup tables in the logit (see the module doc).

    Attributes:
        bias: the constant logit.
        class_ids: the class ids with their own row in by-class tables; any other label id uses
            the last row (fitted as 0: the bias and the shared tables alone).
        terms: the additive terms.
        source: how the tables were obtained (the fitting command and campaigns).
    """

    bias: float
    class_ids: tuple[int, ...]
    terms: tuple[TableTerm, ...]
    source: str = ""

    def __post_init__(self) -> None:
        for t in self.terms:
            if not 1 <= len(t.axes) <= 2:
                raise ValueError(f"a table term has one or two axes, got {len(t.axes)}")
            rows = len(self.class_ids) + 1 if t.by_class else 1
            if t.table.shape != (rows, t.cells):
                raise ValueError(
                    f"table of {[a.feature for a in t.axes]}: shape {t.table.shape}, expected "
                    f"{(rows, t.cells)}"
                )

    def slots(self, labels: np.ndarray) -> np.ndarray:
        """The table row (int32) of every label: its index in :attr:`class_ids`, else the last."""
        lut = np.full(256, len(self.class_ids), dtype=np.int32)
        lut[list(self.class_ids)] = np.arange(len(self.class_ids), dtype=np.int32)
        return lut[np.asarray(labels, dtype=np.uint8)]

    def logit(self, feats: dict[str, np.ndarray], labels: np.ndarray) -> np.ndarray:
        """float32 logit of every pixel from :func:`base_features` and the labels."""
        slot = self.slots(labels)
        out = np.full(np.shape(labels), np.float32(self.bias), dtype=np.float32)
        for t in self.terms:
            flat = t.table.astype(np.float32, copy=False).ravel()
            idx = t.cell(feats)
            if t.by_class:
                idx += slot * np.int32(t.cells)
            out += flat[idx]
        return out

    @classmethod
    def from_json(cls, entry: dict[str, Any], source: str = "") -> TableModel:
        """The model of one ``"kind": "tables"`` entry of the model file."""
        class_ids = tuple(int(c) for c in entry["class_ids"])
        terms = []
        for t in entry["terms"]:
            axes = tuple(
                Axis(str(a["feature"]), float(a["lo"]), float(a["hi"]), int(a["bins"]))
                for a in t["axes"]
            )
            table = np.asarray(t["table"], dtype=np.float32)
            by_class = bool(t.get("by_class", True))
            terms.append(TableTerm(axes, table.reshape(table.shape[0], -1), by_class))
        return cls(float(entry["bias"]), class_ids, tuple(terms), source)

    def to_json(self) -> dict[str, Any]:
        """The model as a ``"kind": "tables"`` entry (tables rounded to 1e-4)."""
        return {
            "kind": "tables",
            "bias": round(self.bias, 4),
            "class_ids": list(self.class_ids),
            "terms": [
                {
                    "axes": [
                        {"feature": a.feature, "lo": a.lo, "hi": a.hi, "bins": a.bins}
                        for a in t.axes
                    ],
                    "by_class": t.by_class,
                    "table": np.round(t.table.astype(np.float64), 4).tolist(),
                }
                for t in self.terms
            ],
        }


Model = ConfidenceModel | TableModel
"""Either confidence model: :class:`TableModel` (shipped) or the logistic :class:`ConfidenceModel`."""


@cache
def _fitted() -> dict[str, Any]:
    try:
        text = resources.files("autoseg.data").joinpath(_MODEL_FILE).read_text()
    except FileNotFoundError:
        return {}
    return json.loads(text)


def model_for(class_set: str) -> Model:
    """The fitted model of ``class_set`` (``autoseg/data/confidence.json``), else :data:`PRIOR_MODEL`.

    An entry with ``"kind": "tables"`` is a :class:`TableModel`; one without is the earlier
    logistic model. Logistic weights fitted over another feature list than :data:`FEATURES` (an
    older model file) are not used: the prior model stands in until ``bench/fit_confidence.py
    --write`` refits them.
    """
    entry = _fitted().get("models", {}).get(class_set)
    if entry is None:
        return PRIOR_MODEL
    return model_from_entry(entry, str(_fitted().get("source", "")))


def model_from_entry(entry: dict[str, Any], source: str = "") -> Model:
    """The model of one class set's entry of the model file (either format; see :func:`model_for`)."""
    if entry.get("kind") == "tables":
        return TableModel.from_json(entry, source)
    if set(entry["weights"]) != set(FEATURES):
        return PRIOR_MODEL
    return ConfidenceModel(
        weights=tuple(float(entry["weights"][k]) for k in FEATURES),
        class_weights={int(k): float(v) for k, v in entry.get("class_weights", {}).items()},
        source=source,
    )


def probability(
    phi: np.ndarray | dict[str, np.ndarray],
    refined: np.ndarray,
    model: Model,
    unknown: int = UNKNOWN,
) -> np.ndarray:
    """The model's probability (float32 ``(H, W)``); 0 where unknown.

    ``phi``: :func:`base_features` (either model) or its :func:`stack_features` (the logistic model only).
    """
    if isinstance(model, TableModel):
        if not isinstance(phi, dict):
            raise TypeError("a TableModel needs base_features(), not the stacked features()")
        logit = model.logit(phi, refined)
    else:
        stacked = stack_features(phi) if isinstance(phi, dict) else phi
        w = np.asarray(model.weights, dtype=np.float32)
        logit = np.tensordot(w, stacked, axes=1)
        lut = np.zeros(256, dtype=np.float32)
        for cid, cw in model.class_weights.items():
            lut[cid] = cw
        logit += lut[refined]
    p = 1.0 / (1.0 + np.exp(-np.clip(logit, -30.0, 30.0)))  # no overflow; same uint8 maps
    p[refined == unknown] = 0.0
    return p.astype(np.float32)
