"""CRF parameters (:class:`CRFParams`) and the presets shipped as data in ``autoseg/crf/presets``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
import yaml

from autoseg.outputs.atomic import atomic_write

CRF_SCHEME = "crf7"
"""The class scheme of the land cover CRF (water, trees, low vegetation, shrub, wetland, built,
bare)."""


_PRESET_KEYS = {
    "name",
    "description",
    "source",
    "objective",
    "bands",
    "band_units",
    "w1",
    "w2",
    "theta_alpha",
    "theta_gamma",
    "theta_beta",
    "theta_height",
    "iterations",
    "downsample",
    "upsample",
    "refiner",
}

#: How :mod:`autoseg.crf.dense.multiscale` brings coarse marginals back to full resolution.
UPSAMPLE_MODES = ("bilinear", "unary")


@dataclass(frozen=True)
class CRFParams:
    """Parameters of the dense CRF.

    Attributes:
        w1: weight of the bilateral (appearance) kernel.
        w2: weight of the Gaussian (smoothness) kernel.
        theta_alpha: positional bandwidth of the bilateral kernel, pixels.
        theta_gamma: positional bandwidth of the Gaussian kernel, pixels.
        theta_beta: one bandwidth per imagery band, in the band's units.
        theta_height: bandwidth of the optional height feature (metres); ``None`` = not used.
        iterations: mean-field iterations.
        downsample: mean field on a grid this many times coarser in each direction (1 = full
            resolution; :mod:`autoseg.crf.dense.multiscale`); labels stay at full resolution.
        upsample: how coarse marginals return to full resolution: ``bilinear`` (alone) or
            ``unary`` (bilinear, then the full-resolution prior put back). Unused when
            ``downsample`` is 1.
        name: preset name (informative).
        bands: band names the ``theta_beta`` entries refer to (informative, checked by callers).
        extra: the preset's remaining descriptive keys (description, source, units).
    """

    w1: float
    w2: float
    theta_alpha: float
    theta_gamma: float
    theta_beta: tuple[float, ...]
    theta_height: float | None = None
    iterations: int = 5
    downsample: int = 1
    upsample: str = "bilinear"
    name: str = "custom"
    bands: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta_beta", tuple(float(t) for t in self.theta_beta))
        object.__setattr__(self, "bands", tuple(self.bands))
        for key in ("w1", "w2"):
            if not np.isfinite(getattr(self, key)) or getattr(self, key) < 0:
                raise ValueError(f"CRF parameter {key} must be a finite number >= 0")
        bws = [self.theta_alpha, self.theta_gamma, *self.theta_beta]
        if self.theta_height is not None:
            bws.append(self.theta_height)
        if not all(np.isfinite(b) and b > 0 for b in bws):
            raise ValueError(
                "CRF bandwidths (theta_alpha, theta_gamma, theta_beta, theta_height) must be > 0; "
                f"got {bws}"
            )
        if self.iterations < 1:
            raise ValueError("CRF iterations must be >= 1")
        f = self.downsample
        if isinstance(f, bool) or not isinstance(f, int) or not 1 <= f <= 8:
            raise ValueError(
                f"CRF downsample must be a whole number from 1 (full resolution) to 8; got "
                f"{self.downsample!r}"
            )
        if self.upsample not in UPSAMPLE_MODES:
            raise ValueError(
                f"CRF upsample must be one of {list(UPSAMPLE_MODES)}; got {self.upsample!r}"
            )
        if self.bands and len(self.bands) != len(self.theta_beta):
            raise ValueError(
                f"preset {self.name!r} names {len(self.bands)} bands {list(self.bands)} but gives "
                f"{len(self.theta_beta)} theta_beta values; give one bandwidth per band"
            )

    @property
    def num_bands(self) -> int:
        """Number of imagery bands the bilateral kernel expects."""
        return len(self.theta_beta)

    @property
    def reach(self) -> float:
        """The larger positional bandwidth (pixels): what a tile halo must be measured against."""
        return float(max(self.theta_alpha, self.theta_gamma))

    def with_values(self, **values: Unpack[CRFValues]) -> CRFParams:
        """A copy with some values replaced."""
        return replace(self, **values)

    def to_dict(self) -> dict[str, Any]:
        """The preset-file form (what :func:`save_preset` writes)."""
        d = asdict(self)
        extra = d.pop("extra")
        d["theta_beta"] = list(self.theta_beta)
        d["bands"] = list(self.bands)
        out = {k: v for k, v in extra.items() if k in _PRESET_KEYS}
        out.update(d)
        return out


class CRFValues(TypedDict, total=False):
    """Fields of :class:`CRFParams` to replace (:meth:`CRFParams.with_values`)."""

    w1: float
    w2: float
    theta_alpha: float
    theta_gamma: float
    theta_beta: tuple[float, ...]
    theta_height: float | None
    iterations: int
    downsample: int
    upsample: str
    name: str
    bands: tuple[str, ...]
    extra: dict[str, Any]


def preset_names() -> list[str]:
    """Names of the presets shipped in ``autoseg/crf/presets``."""
    folder = resources.files("autoseg.crf").joinpath("presets")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _whole(value: object, key: str) -> int:
    """``value`` as an int when it is a whole number (``2``, ``2.0``), else a clear error."""
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise ValueError(f"CRF {key} must be a whole number; got {value!r}")
    return int(value)


def params_from_dict(data: Mapping[str, Any], *, origin: str = "<dict>") -> CRFParams:
    """Build :class:`CRFParams` from a preset mapping, with errors that name ``origin``."""
    unknown = set(data) - _PRESET_KEYS
    if unknown:
        raise ValueError(
            f"{origin}: unknown CRF preset keys {sorted(unknown)}; known: {sorted(_PRESET_KEYS)}"
        )
    missing = {"w1", "w2", "theta_alpha", "theta_gamma", "theta_beta"} - set(data)
    if missing:
        raise ValueError(f"{origin}: CRF preset lacks {sorted(missing)}")
    tb = data["theta_beta"]
    if isinstance(tb, int | float):
        tb = [tb]
    extra = {
        k: data[k]
        for k in ("description", "source", "objective", "band_units", "refiner")
        if k in data
    }
    try:
        return CRFParams(
            w1=float(data["w1"]),
            w2=float(data["w2"]),
            theta_alpha=float(data["theta_alpha"]),
            theta_gamma=float(data["theta_gamma"]),
            theta_beta=tuple(float(t) for t in tb),
            theta_height=None if data.get("theta_height") is None else float(data["theta_height"]),
            iterations=int(data.get("iterations", 5)),
            downsample=_whole(data.get("downsample", 1), "downsample"),
            upsample=str(data.get("upsample", "bilinear")),
            name=str(data.get("name", Path(origin).stem)),
            bands=tuple(data.get("bands") or ()),
            extra=extra,
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{origin}: {exc}") from exc


def load_preset(name_or_path: str | Path) -> CRFParams:
    """Load a preset by name (``rgb``, ``rgbnir``, ``rgb-wce``, ``thermal-frame``) or file path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.exists():
        text, origin = path.read_text(), str(path)
    else:
        names = preset_names()
        if str(name_or_path) not in names:
            raise KeyError(
                f"unknown CRF preset {str(name_or_path)!r}: give one of {names} or the path of a "
                "preset .yaml file (as written by the tuning flow)"
            )
        res = resources.files("autoseg.crf").joinpath(f"presets/{name_or_path}.yaml")
        text, origin = res.read_text(), f"autoseg/crf/presets/{name_or_path}.yaml"
    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise ValueError(f"{origin}: a CRF preset must be a YAML mapping")
    return params_from_dict(data, origin=origin)


def save_preset(params: CRFParams, path: str | Path, **meta: object) -> Path:
    """Write ``params`` (plus descriptive ``meta`` such as ``description``) as a preset file.

    Written atomically (:func:`autoseg.outputs.atomic.atomic_write`): a campaign reading the
    preset never sees half of it.
    """
    path = Path(path)
    data = params.to_dict()
    data.update({k: v for k, v in meta.items() if k in _PRESET_KEYS})
    with atomic_write(path, "w") as fh:
        fh.write(yaml.safe_dump(data, sort_keys=False))
    return path
