"""The ``campaign.yaml`` schema, validated with messages that name the file, the line and the fix.

See docs/campaign-format.md for the format; docs/conventions.md for the meaning of every frame,
quaternion and datum named here.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from autoseg import classes
from autoseg.errors import AutosegError

CONFIG_NAME = "campaign.yaml"
#: Longest interval between pose samples interpolated across (s): a 1 Hz GNSS log that drops
#: one sample passes; see ``poses.max_gap_s``.
DEFAULT_MAX_POSE_GAP_S = 2.0


class CampaignError(AutosegError, ValueError):
    """A campaign cannot be used as it is; the message says where and how to fix it."""


def _allows_bool(annotation: Any) -> bool:
    if annotation is bool or annotation is Any:
        return True
    return any(_allows_bool(a) for a in get_args(annotation))


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    return isinstance(value, list | tuple) and any(_has_bool(v) for v in value)


class _Checked(BaseModel):
    """Numbers are finite (``.inf``/``.nan`` refused) and never booleans (``width: true``)."""

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is not None and _has_bool(value) and not _allows_bool(field.annotation):
            raise ValueError(
                f"{value!r} is a boolean (YAML reads true/false/yes/no/on/off as booleans); "
                "give a number"
            )
        return value


class _Strict(_Checked):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class MountConfig(_Strict):
    """Camera mount: ``q_body_cam`` (camera OpenCV -> body FRD) and the camera centre in body."""

    quaternion_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("quaternion_wxyz")
    @classmethod
    def _unit(cls, q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        norm = float(np.linalg.norm(q))
        if not np.isfinite(norm) or abs(norm - 1.0) > 1e-3:
            raise ValueError(
                f"mount quaternion {list(q)} has norm {norm:.6f}; give a unit quaternion "
                "(w, x, y, z), Hamilton convention, rotating camera vectors into body vectors"
            )
        return tuple(float(v) / norm for v in q)  # type: ignore[return-value]


class CameraConfig(_Strict):
    """Calibrated intrinsics (OpenCV conventions: pixel centres at integer coordinates)."""

    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    mount: MountConfig = MountConfig()

    @model_validator(mode="after")
    def _principal_point_inside(self) -> CameraConfig:
        if not (0 <= self.cx < self.width and 0 <= self.cy < self.height):
            raise ValueError(
                f"principal point ({self.cx}, {self.cy}) lies outside the {self.width}x"
                f"{self.height} image; cx, cy are in pixels from the top-left pixel centre"
            )
        return self


class PosesConfig(_Strict):
    """How to read ``poses.csv``.

    With ``altitude: ellipsoid`` the geoid undulation N (orthometric = ellipsoid - N) is either
    ``geoid_height_m`` (one value for the site) or computed per pose from ``geoid_grid`` (a grid
    file name or a path relative to the campaign; default EGM96 ``egm96_15.gtx``), see
    autoseg/geo/datum.py.
    """

    attitude: Literal["body_to_ned"] = "body_to_ned"
    altitude: Literal["orthometric", "ellipsoid", "above_takeoff"] = "orthometric"
    geoid_height_m: float | None = None
    geoid_grid: str | None = None
    time_offset_s: float = 0.0
    max_gap_s: float = Field(default=DEFAULT_MAX_POSE_GAP_S, gt=0)
    """Longest interval between two pose samples that a frame time may be interpolated in (s)."""
    sigma_position_m: float | None = Field(default=None, gt=0)
    """1-sigma horizontal position error of the pose log, metres (per-pixel confidence)."""
    sigma_attitude_deg: float | None = Field(default=None, gt=0)
    """1-sigma attitude error of the pose log, degrees (per-pixel confidence)."""

    @model_validator(mode="after")
    def _one_geoid(self) -> PosesConfig:
        if self.geoid_grid is not None and self.geoid_height_m is not None:
            raise ValueError(
                "give either geoid_height_m (a constant N for the site) or geoid_grid (N per "
                "pose from a geoid grid), not both"
            )
        if self.geoid_grid is not None and self.altitude != "ellipsoid":
            raise ValueError(
                f"geoid_grid is used only with altitude 'ellipsoid' (altitude is "
                f"{self.altitude!r}); remove it or set `altitude: ellipsoid`"
            )
        if self.geoid_grid is not None and not self.geoid_grid.strip():
            raise ValueError("geoid_grid is empty; name a grid file (e.g. egm96_15.gtx) or a path")
        return self


class SourceConfig(_Checked):
    """One raster layer: a provider plus that provider's own options (validated by it).

    Keys the provider does not take are errors here, at validation, with the closest known key.
    """

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    provider: str = "local"
    path: str | None = None
    scheme: str | None = None
    resolution_m: float | None = Field(default=None, gt=0)

    @property
    def options(self) -> dict[str, Any]:
        """Provider-specific options (everything except ``provider``)."""
        data = self.model_dump(exclude_none=True)
        data.pop("provider")
        return data

    @model_validator(mode="after")
    def _known_keys(self) -> SourceConfig:
        from autoseg.sources.registry import OPTION_MODELS

        model = OPTION_MODELS.get(self.provider)
        if model is None:
            return self  # an unknown provider is reported where the layer is opened
        known = set(model.model_fields) | set(SourceConfig.model_fields)
        for key in self.model_extra or {}:
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f"did you mean `{close[0]}`? " if close else ""
                raise PydanticCustomError(
                    "unknown_source_key",
                    "unknown key `{key}` for provider {provider}; {hint}it takes {known}",
                    {
                        "key": key,
                        "provider": repr(self.provider),
                        "hint": hint,
                        "known": sorted(known),
                    },
                )
        return self

    @model_validator(mode="after")
    def _local_needs_path(self) -> SourceConfig:
        if self.provider == "local" and not self.path:
            raise ValueError(
                "provider 'local' needs `path:` (a GeoTIFF/COG, relative to the campaign)"
            )
        return self


class LandcoverSource(SourceConfig):
    """The land cover layer; ``scheme`` names its classes (see autoseg/data/classes.yaml).

    For ``provider: local`` the scheme defaults to ``dynamic-world``; service providers know the
    scheme of the collection they read and reject a contradicting one.
    """

    @model_validator(mode="after")
    def _local_default_scheme(self) -> LandcoverSource:
        if self.provider == "local" and self.scheme is None:
            object.__setattr__(self, "scheme", "dynamic-world")
        return self

    @field_validator("scheme")
    @classmethod
    def _known_scheme(cls, value: str | None) -> str | None:
        if value is not None and value not in classes.scheme_names():
            raise ValueError(
                f"unknown land cover scheme {value!r}; known: {classes.scheme_names()}"
            )
        return value


class GimbalConfig(_Strict):
    """How to read the optional per-frame camera attitude ``trajectories/<id>/gimbal.csv``.

    Attributes:
        frame: what the quaternions of ``gimbal.csv`` rotate camera (OpenCV) vectors into:
            ``body`` (the vehicle's FRD body frame, the convention of
            ``camera.mount.quaternion_wxyz``) or ``ned`` (the camera attitude directly, camera ->
            NED). See docs/conventions.md.
    """

    frame: Literal["body", "ned"] = "body"


class SourcesConfig(_Strict):
    """The rasters a campaign is labelled from."""

    landcover: LandcoverSource
    elevation: SourceConfig
    imagery: SourceConfig | None = None


class LabelsConfig(_Strict):
    """The ground truth's class scheme: ``cm6``/``cm5``/``cm3`` or a dataset scheme with a mapping."""

    scheme: str = "cm6"
    mapping: dict[int, str] | None = Field(
        default=None, description="dataset id -> CM-6 class name (or 'ignore')"
    )

    @model_validator(mode="after")
    def _scheme_or_mapping(self) -> LabelsConfig:
        cm6 = classes.scheme("cm6")
        if self.mapping is None:
            if self.scheme not in classes.class_sets():
                raise ValueError(
                    f"labels scheme {self.scheme!r} is not one of {classes.class_sets()}; for a "
                    "dataset scheme add `mapping: {<id>: <cm6 class or ignore>}`"
                )
        else:
            for cid, name in self.mapping.items():
                if not 0 <= cid < 255:
                    raise ValueError(f"label id {cid} must lie in 0..254 (255 is ignore)")
                if name != "ignore" and name not in cm6.names:
                    raise ValueError(
                        f"mapping {cid}: {name!r} is not a CM-6 class {list(cm6.names)}"
                    )
        return self

    def lookup_table(self, class_set: str) -> np.ndarray:
        """256-entry table from ground-truth ids to ids of ``class_set``."""
        if self.mapping is None:
            if classes.class_sets().index(self.scheme) > classes.class_sets().index(class_set):
                raise CampaignError(
                    f"ground truth is in {self.scheme}, which cannot be evaluated as the finer "
                    f"{class_set}; choose --class-set {self.scheme} or coarser"
                )
            lut = classes.lookup_table(self.scheme, class_set).copy()
            return lut
        cm6 = classes.scheme("cm6")
        to_cm6 = np.full(256, classes.IGNORE, dtype=np.uint8)
        for cid, name in self.mapping.items():
            if name != "ignore":
                to_cm6[cid] = cm6.id_of(name)
        step = classes.lookup_table("cm6", class_set)
        return np.where(to_cm6 == classes.IGNORE, classes.IGNORE, step[to_cm6]).astype(np.uint8)


class TerrainConfig(_Strict):
    """The camera-facing terrain window and its sampling (paper: 250 x 200 points, 10 x 8 km)."""

    forward_m: float = Field(default=10_000.0, gt=0)
    lateral_m: float = Field(default=8_000.0, gt=0)
    n_range: int = Field(default=250, ge=8)
    n_lateral: int = Field(default=200, ge=8)
    near_spacing_m: float | None = Field(default=None, gt=0)


class RefinementConfig(_Strict):
    """Optional land cover refinement before projection (``method: crf``; see docs/crf.md).

    With ``method: crf`` the land cover is sharpened by a dense CRF on high-resolution imagery
    (:func:`autoseg.crf.tiles.refine_raster`) and the refined raster becomes a fine detail layer of
    the terrain over the imagery's footprint; the base land cover still covers the far field.

    Attributes:
        method: ``none`` (default) or ``crf``.
        imagery: conditioning imagery (a local GeoTIFF/COG, relative to the campaign) overriding
            ``sources.imagery``; one of the two is required for ``crf``. A ``sources.imagery``
            from a service (``planetary-computer``: ``naip``) is acquired over the flights'
            footprint grown by ``imagery_margin_m`` and cached as a GeoTIFF.
        imagery_margin_m: margin around the flights' footprint for service imagery, metres.
        preset: CRF preset name (``rgbnir``, ``rgb``, ``rgb-wce``) or path of a preset ``.yaml``
            (as written by ``flows/crf_tuning.py``); default ``rgbnir`` for 4 bands, ``rgb`` for 3.
        bands: 1-based imagery band indexes, in the preset's band order (NAIP: R, G, B, NIR).
        confidence: probability given to the stated class of a label-only land cover.
        tile: core tile side of the Dask-tiled refinement, pixels (a multiple of 16).
        halo: tile halo in pixels (default: the preset's largest positional bandwidth).
        image_scale: factor applied to imagery values (presets assume 8-bit digital numbers; e.g.
            255 for reflectance in 0-1).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``); default: a local
            cluster.
    """

    method: Literal["none", "crf"] = "none"
    imagery: str | None = None
    imagery_margin_m: float = Field(default=1000.0, gt=0)
    preset: str | None = None
    bands: tuple[int, ...] = (1, 2, 3, 4)
    confidence: float = Field(default=0.8, gt=0.0, lt=1.0)
    tile: int = Field(default=1024, ge=16)
    halo: int | None = Field(default=None, ge=0)
    image_scale: float = Field(default=1.0, gt=0.0)
    scheduler: str | None = None

    @field_validator("bands")
    @classmethod
    def _bands_positive(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if not value or any(b < 1 for b in value):
            raise ValueError(f"bands {list(value)} must be 1-based imagery band indexes (>= 1)")
        return value

    @field_validator("tile")
    @classmethod
    def _tile_multiple(cls, value: int) -> int:
        if value % 16:
            raise ValueError(f"tile {value} must be a multiple of 16 (COG block alignment)")
        return value

    @model_validator(mode="after")
    def _preset_or_default(self) -> RefinementConfig:
        if self.method == "crf" and self.preset is None:
            defaults = {4: "rgbnir", 3: "rgb"}
            if len(self.bands) not in defaults:
                raise ValueError(
                    f"no default CRF preset for {len(self.bands)} imagery bands; give `preset:` "
                    "(a name or the path of a tuned preset .yaml)"
                )
            object.__setattr__(self, "preset", defaults[len(self.bands)])
        if self.preset is not None and not self.preset.endswith((".yaml", ".yml")):
            from autoseg.crf.dense import preset_names

            if self.preset not in preset_names():
                raise ValueError(
                    f"unknown CRF preset {self.preset!r}; give one of {preset_names()} or the "
                    "path of a preset .yaml file (relative to the campaign)"
                )
        return self


class QualityConfig(_Strict):
    """When rasters too thin under the flights refuse a run, and when a frame counts as degraded.

    Attributes:
        min_coverage: the least fraction of each trajectory's ground footprint (poses +-
            ``footprint_m``) with valid land cover and elevation; below it ``validate`` and the
            run refuse (``--allow-partial-coverage``: a warning recorded in ``run.json``).
        footprint_m: half-side of the square around each pose sampled for that coverage.
        max_unknown_fraction: a frame whose projected label is unknown (255) on more than this
            fraction of its ground (non-sky) pixels is reported as degraded.
    """

    min_coverage: float = Field(default=0.9, ge=0.0, le=1.0)
    footprint_m: float = Field(default=500.0, gt=0)
    max_unknown_fraction: float = Field(default=0.3, ge=0.0, le=1.0)


class CampaignConfig(_Strict):
    """The whole ``campaign.yaml``."""

    name: str = Field(min_length=1)
    camera: CameraConfig
    poses: PosesConfig = PosesConfig()
    gimbal: GimbalConfig = GimbalConfig()
    sources: SourcesConfig
    labels: LabelsConfig | None = None
    terrain: TerrainConfig = TerrainConfig()
    refinement: RefinementConfig = RefinementConfig()
    quality: QualityConfig = QualityConfig()
    synth: dict[str, Any] | None = Field(default=None, description="generator provenance")


#: Largest ``campaign.yaml`` read (bytes): real ones are a few kB; a 52 MB file took 87 s.
MAX_CONFIG_BYTES = 1_000_000
#: Most YAML nodes after expanding aliases (a 1.7 kB alias bomb expands to ~10^8).
MAX_CONFIG_NODES = 100_000


class _LineLoader(yaml.SafeLoader):
    """A YAML loader that remembers the line of every mapping key."""


def _expanded_size(root: yaml.Node) -> int:
    """Nodes of the document with every alias expanded, counted without expanding (memoised)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, ready = stack.pop()
        if id(node) in sizes:
            continue
        children: list[yaml.Node] = []
        if isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        elif isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        if ready:
            sizes[id(node)] = 1 + sum(sizes.get(id(c), 0) for c in children)
        else:
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in sizes)
    return sizes[id(root)]


def _yaml_with_lines(text: str, source: str = CONFIG_NAME) -> tuple[Any, dict[tuple, int]]:
    lines: dict[tuple, int] = {}
    loader = _LineLoader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None, lines
        size = _expanded_size(root)
        if size > MAX_CONFIG_NODES:
            raise CampaignError(
                f"{source}: the YAML expands to {size:,} nodes (more than {MAX_CONFIG_NODES:,}): "
                "aliases (*name) nest too deeply; write the values out instead of aliasing them"
            )

        def walk(node: yaml.Node, path: tuple) -> None:
            if isinstance(node, yaml.MappingNode):
                first: dict[Any, int] = {}
                for key, value in node.value:
                    k = key.value
                    try:
                        k = int(k)
                    except (TypeError, ValueError):
                        pass
                    line = key.start_mark.line + 1
                    if k != "<<" and k in first and key.tag != "tag:yaml.org,2002:merge":
                        where = ".".join(str(p) for p in (*path, k))
                        raise CampaignError(
                            f"{source}:{line}: key `{where}` is given twice (lines {first[k]} "
                            f"and {line}); keep one"
                        )
                    first.setdefault(k, line)
                    lines[path + (k,)] = line
                    walk(value, path + (k,))
            elif isinstance(node, yaml.SequenceNode):
                for i, item in enumerate(node.value):
                    lines[path + (i,)] = item.start_mark.line + 1
                    walk(item, path + (i,))

        walk(root, ())
        return loader.construct_document(root), lines
    finally:
        loader.dispose()


def _line_for(loc: tuple, lines: dict[tuple, int]) -> int | None:
    loc = tuple(p for p in loc if not (isinstance(p, str) and p.startswith("function-after")))
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return None


def parse_config(text: str, source: str = CONFIG_NAME) -> CampaignConfig:
    """Validate campaign YAML text; raise :class:`CampaignError` listing every problem."""
    if len(text) > MAX_CONFIG_BYTES:
        raise CampaignError(
            f"{source}: {len(text):,} characters, more than the {MAX_CONFIG_BYTES:,} a campaign "
            "configuration may have; is this the right file?"
        )
    try:
        data, lines = _yaml_with_lines(text, source)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}" if mark else source
        raise CampaignError(f"{where}: not valid YAML ({exc}); fix the syntax") from exc
    if not isinstance(data, dict):
        raise CampaignError(
            f"{source}: expected a mapping of keys (name, camera, poses, sources, ...)"
        )
    try:
        return CampaignConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = tuple(err["loc"])
            if err["type"] == "unknown_source_key":  # point at the misspelt key itself
                loc = (*loc, err["ctx"]["key"])
            line = _line_for(loc, lines)
            key = ".".join(str(p) for p in loc) or "(top level)"
            where = f"{source}:{line}" if line else source
            msg = err["msg"].removeprefix("Value error, ")
            if err["type"] == "missing":
                msg = f"required key `{loc[-1]}` is missing"
            elif err["type"] == "extra_forbidden":
                msg = f"unknown key `{loc[-1]}`; check its spelling against docs/campaign-format.md"
            problems.append(f"{where}: {key}: {msg}")
        raise CampaignError("invalid campaign configuration:\n  " + "\n  ".join(problems)) from None


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate ``campaign.yaml`` (``path`` may be the file or the campaign folder)."""
    path = Path(path)
    if path.is_dir():
        path = path / CONFIG_NAME
    if not path.exists():
        raise CampaignError(
            f"{path} does not exist; a campaign folder holds campaign.yaml and trajectories/ "
            "(see docs/campaign-format.md, or generate one with `autoseg synth`)"
        )
    size = path.stat().st_size
    if size > MAX_CONFIG_BYTES:
        raise CampaignError(
            f"{path}: {size:,} bytes, more than the {MAX_CONFIG_BYTES:,} a campaign configuration "
            "may have; is this the right file?"
        )
    return parse_config(read_text(path, "utf-8"), source=str(path))


def read_text(path: Path, encoding: str = "utf-8-sig") -> str:
    """A campaign text file's content, decoded as UTF-8 (``utf-8-sig`` also drops a BOM).

    Bytes that are not UTF-8 are a :class:`CampaignError` naming the file, the line and the byte.
    """
    raw = path.read_bytes()
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise CampaignError(
            f"{path}:{line}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start}); "
            "save the file as UTF-8"
        ) from None


def with_source_overrides(
    config: CampaignConfig, overrides: dict[str, Any] | None
) -> CampaignConfig:
    """``config`` with ``sources`` layers replaced or amended by ``overrides`` (validated).

    ``overrides`` maps a layer (``landcover``, ``elevation``, ``imagery``) to a mapping; a mapping
    with a ``provider`` replaces the layer, one without amends it (e.g. ``{"landcover":
    {"resolution_m": 5}}``). Used by the flow's ``sources`` parameter (UI / API runs).
    """
    if not overrides:
        return config
    current = config.sources.model_dump(exclude_none=True)
    for layer, value in overrides.items():
        if layer not in ("landcover", "elevation", "imagery"):
            raise CampaignError(
                f"sources override: unknown layer {layer!r}; use landcover, elevation or imagery"
            )
        if not isinstance(value, dict):
            raise CampaignError(
                f"sources override {layer}: give a mapping such as {{provider: local, path: ...}}"
            )
        current[layer] = dict(value) if "provider" in value else {**current.get(layer, {}), **value}
    data = config.model_dump(exclude_none=True)
    data["sources"] = current
    try:
        return CampaignConfig.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'])}: {e['msg'].removeprefix('Value error, ')}"
            for e in exc.errors()
        )
        raise CampaignError(f"sources override is invalid: {problems}") from None
