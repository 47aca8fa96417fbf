"""The terrain variants of the ``resolution`` and ``elevation`` experiments.

A :class:`Variant` names one cell's land cover or elevation: which raster it is derived from, at
which resolution, by which resampling, with or without the land cover CRF. :func:`resolution_variants`
and :func:`elevation_variants` list what a campaign can give (and why the rest is skipped);
:func:`derive_raster` writes the variant's raster (once, keyed by its inputs) and
:func:`variant_config` points a copy of ``campaign.yaml``'s sources at it, so the terrain
preparer rebuilds the terrain per cell from files already on disk (nothing is downloaded again).

Sources: a generated campaign (``synth.truth`` in campaign.yaml) has a 1 m truth land cover, a 1 m
truth DEM and DSM; any campaign has its own land cover and elevation as the terrain preparer
cached them (``landcover.tif`` / ``elevation.tif`` of its terrain folder, on UTM).
"""

from __future__ import annotations

import hashlib
import os
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rasterio

from autoseg.campaign import Campaign
from autoseg.config import CampaignConfig, with_source_overrides
from autoseg.experiments.coarsen import average_to, coarsen, integer_factor
from autoseg.outputs.geotiff import write_geotiff

#: the default land cover resolutions (metres) of the ``resolution`` kind
DEFAULT_RESOLUTIONS: tuple[float, ...] = (10.0, 5.0, 2.0, 1.0)
#: the default coarser DEM resolutions (metres) of the ``elevation`` kind
DEFAULT_COARSE_DEM: tuple[float, ...] = (10.0, 30.0)


@dataclass(frozen=True)
class Variant:
    """One cell's land cover or elevation.

    Attributes:
        name: the cell's value (``10m``, ``1m+crf``, ``dem``, ``dsm-1m``, ``dem-30m``).
        layer: ``landcover`` or ``elevation``.
        source: the raster it is derived from (``""``: the campaign's own layer, unchanged).
        resolution_m: its resolution.
        how: ``mode``, ``mean`` or ``as-is``.
        scheme: the land cover scheme (``None`` for elevation).
        crf: refine the land cover with the dense CRF on the campaign's imagery.
        label: what the cell used, for the table.
    """

    name: str
    layer: str
    source: str
    resolution_m: float
    how: str
    scheme: str | None = None
    crf: bool = False
    label: str = ""


def _truth(campaign: Campaign, key: str) -> str | None:
    """A generated campaign's truth raster ``synth.truth.<key>``, absolute, if it exists."""
    truth = (campaign.config.synth or {}).get("truth") or {}
    path = truth.get(key)
    if not path:
        return None
    full = campaign.resolve(str(path))
    return full if Path(full).exists() else None


def has_imagery(campaign: Campaign) -> bool:
    """Whether the campaign names imagery the land cover CRF can use."""
    return bool(campaign.config.refinement.imagery or campaign.config.sources.imagery)


def resolution_variants(
    campaign: Campaign,
    terrain_meta: Mapping[str, Any],
    terrain_dir: str | Path,
    resolutions: Sequence[float] = DEFAULT_RESOLUTIONS,
    crf: bool = True,
) -> tuple[list[Variant], list[str]]:
    """The land cover at each resolution (mode of the finest one), with and without the CRF.

    The finest land cover is the generated campaign's 1 m truth, else the campaign's own as the
    terrain preparer cached it. Returns ``(variants, skipped)``, ``skipped`` one reason a line.
    """
    fine = _truth(campaign, "landcover_1m")
    if fine is not None:
        scheme = str((campaign.config.synth or {})["truth"].get("landcover_1m_scheme"))
        what = "1 m truth land cover"
    else:
        fine = str(Path(terrain_dir) / "landcover.tif")
        scheme = str(terrain_meta["landcover_scheme"])
        what = f"the campaign's land cover ({terrain_meta['landcover_resolution_m']:g} m)"
    with rasterio.open(fine) as ds:
        native = abs(ds.transform.a)
    variants: list[Variant] = []
    skipped: list[str] = []
    crf_ok = crf and has_imagery(campaign)
    if crf and not crf_ok:
        skipped.append("with CRF: skipped, the campaign names no imagery (sources.imagery)")
    for res in sorted(resolutions, reverse=True):
        if integer_factor(native, float(res)) is None:
            skipped.append(
                f"{res:g} m: skipped, not a whole multiple of the finest land cover "
                f"({what}, {native:g} m)"
            )
            continue
        label = f"mode of the {what} to {res:g} m" if res != native else f"the {what}"
        for use_crf in (False, True) if crf_ok else (False,):
            name = f"{res:g}m" + ("+crf" if use_crf else "")
            variants.append(
                Variant(name, "landcover", fine, float(res), "mode", scheme, use_crf,
                        label + (", refined by the CRF on the imagery" if use_crf else ""))
            )  # fmt: skip
    return variants, skipped


def elevation_variants(
    campaign: Campaign,
    terrain_meta: Mapping[str, Any],
    terrain_dir: str | Path,
    coarse: Sequence[float] = DEFAULT_COARSE_DEM,
) -> tuple[list[Variant], list[str]]:
    """DEM (the campaign's), DEM / DSM at 1 m (a generated campaign's truth), coarser DEMs.

    The coarser DEMs are the campaign's DEM (as cached on UTM) averaged to each of ``coarse``.
    """
    own = float(terrain_meta["elevation_resolution_m"])
    variants = [Variant("dem", "elevation", "", own, "as-is",
                        label=f"the campaign's elevation source ({own:g} m)")]  # fmt: skip
    skipped: list[str] = []
    for key, name, what in (("dem_1m", "dem-1m", "1 m truth DEM"),
                            ("dsm_1m", "dsm-1m", "1 m truth DSM")):  # fmt: skip
        path = _truth(campaign, key)
        if path is None:
            skipped.append(f"{name}: skipped, the campaign has no {what} (synth.truth.{key})")
        else:
            variants.append(Variant(name, "elevation", path, 1.0, "as-is", label=f"the {what}"))
    cached = str(Path(terrain_dir) / "elevation.tif")
    for res in sorted(coarse):
        if res <= own:
            skipped.append(f"dem-{res:g}m: skipped, not coarser than the campaign's {own:g} m DEM")
            continue
        variants.append(Variant(f"dem-{res:g}m", "elevation", cached, float(res), "mean",
                                label=f"the campaign's DEM averaged to {res:g} m"))  # fmt: skip
    return variants, skipped


def derive_raster(variant: Variant, dest_dir: str | Path) -> Path | None:
    """Write the variant's raster under ``dest_dir`` (once: the name keys its inputs).

    Returns ``None`` for a variant that is the campaign's own layer (``source == ""``) and the
    source itself for an ``as-is`` variant.
    """
    if not variant.source:
        return None
    if variant.how == "as-is":
        return Path(variant.source)
    src = Path(variant.source)
    stat = src.stat()
    key = f"{src.resolve()}|{stat.st_size}|{stat.st_mtime_ns}|{variant.how}|{variant.resolution_m}"
    out = Path(dest_dir) / f"{variant.layer}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.tif"
    if out.exists():
        return out
    with rasterio.open(src) as ds:
        data, transform, crs, nodata = ds.read(1), ds.transform, ds.crs, ds.nodata
    if variant.how == "mode":
        coarse, t = coarsen(data, transform, variant.resolution_m, "mode", 255)
        arr, fill = coarse.astype(np.uint8), 255.0
    else:
        values = data.astype(np.float64)
        if nodata is not None and np.isfinite(nodata):
            values[data == nodata] = np.nan
        mean, t = average_to(values, transform, str(crs), variant.resolution_m)
        arr, fill = np.where(np.isfinite(mean), mean, -9999.0).astype(np.float32), -9999.0
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}-{threading.get_ident()}.tmp.tif")  # then renamed
    write_geotiff(tmp, arr, crs=crs, transform=t, nodata=fill)
    tmp.replace(out)
    return out


def variant_config(config: CampaignConfig, variant: Variant, path: Path | None) -> CampaignConfig:
    """``config`` with the variant's layer read from ``path`` and the CRF on or off."""
    if path is not None:
        layer: dict[str, Any] = {"provider": "local", "path": str(path)}
        if variant.scheme:
            layer["scheme"] = variant.scheme
        config = with_source_overrides(config, {variant.layer: layer})
    data = config.model_dump(exclude_none=True)
    data["refinement"] = {**data.get("refinement", {}), "method": "crf" if variant.crf else "none"}
    return CampaignConfig.model_validate(data)
