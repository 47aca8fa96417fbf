"""Result files on disk: reading ``metrics.json`` / ``run.json`` and their shipped JSON schemas.

The models are :mod:`autoseg.results`; this module reads them back from files of any version up
to the current one (files written before versions existed read as version 0; a newer file is
refused with "upgrade autoseg"), and generates the JSON schema of each file from its model
(``python -m autoseg.result_files`` rewrites ``autoseg/data/*.schema.json``; a test fails when they
are stale). See ``docs/metrics.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from autoseg.results import (
    RUN_SCHEMA_VERSION,
    SCHEMA_FILES,
    SCHEMA_VERSION,
    CampaignMetrics,
    RunRecord,
    TrajectorySummary,
)

_M = TypeVar("_M", bound=BaseModel)


class MetricsError(ValueError):
    """A ``metrics.json`` or ``run.json`` that cannot be read (the message says which, and why)."""


def _load(path: Path, newest: int = SCHEMA_VERSION) -> dict[str, Any]:
    try:
        data = json.loads(Path(path).read_text())
    except ValueError as exc:
        raise MetricsError(
            f"{path} is not valid JSON ({exc}); rerun the campaign to rewrite it"
        ) from exc
    if not isinstance(data, dict):
        raise MetricsError(f"{path} holds {type(data).__name__}, not an object; rerun the campaign")
    version = data.setdefault("schema_version", 0)  # files written before versions: 0
    if not isinstance(version, int) or version > newest:
        raise MetricsError(
            f"{path} has schema_version {version!r}, this autoseg reads up to {newest}: "
            "upgrade autoseg to read it"
        )
    return data


def _validate(model: type[_M], data: dict[str, Any], path: Path | str) -> _M:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise MetricsError(
            f"{path} does not match the {model.__name__} schema of docs/metrics.md: {exc}"
        ) from exc


def read_metrics(path: str | Path) -> CampaignMetrics:
    """Read ``OUT/metrics.json`` (any version up to :data:`SCHEMA_VERSION`).

    Raises:
        MetricsError: not JSON, written by a newer autoseg, or not a campaign's metrics.
    """
    return _validate(CampaignMetrics, _load(Path(path)), path)


def read_trajectory_metrics(path: str | Path) -> TrajectorySummary:
    """Read ``OUT/<trajectory>/metrics.json`` (any version up to :data:`SCHEMA_VERSION`).

    Raises:
        MetricsError: not JSON, written by a newer autoseg, or not a trajectory's metrics.
    """
    return _validate(TrajectorySummary, _load(Path(path)), path)


def read_run_record(path: str | Path) -> RunRecord:
    """Read ``OUT/run.json`` (any version up to :data:`RUN_SCHEMA_VERSION`).

    Raises:
        MetricsError: not JSON, written by a newer autoseg, or not a run record.
    """
    return _validate(RunRecord, _load(Path(path), RUN_SCHEMA_VERSION), path)


def parse_trajectory_metrics(text: str | bytes, source: str = "metrics.json") -> TrajectorySummary:
    """A trajectory's ``metrics.json`` from its text (e.g. an MLflow artifact)."""
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise MetricsError(f"{source} is not valid JSON ({exc})") from exc
    if isinstance(data, dict):
        data.setdefault("schema_version", 0)
    return _validate(TrajectorySummary, data, source)


def json_schemas() -> dict[str, dict[str, Any]]:
    """The JSON schema of each ``metrics.json`` and of ``run.json`` (keys of :data:`SCHEMA_FILES`)."""
    out = {}
    models: tuple[tuple[str, type[BaseModel], int], ...] = (
        ("campaign", CampaignMetrics, SCHEMA_VERSION),
        ("trajectory", TrajectorySummary, SCHEMA_VERSION),
        ("run", RunRecord, RUN_SCHEMA_VERSION),
    )
    for key, model, version in models:
        schema = model.model_json_schema(mode="serialization")
        out[key] = {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": f"https://autoseg.invalid/schemas/v{version}/{SCHEMA_FILES[key]}",
            **schema,
        }
    return out


def schema_path(key: str) -> Path:
    """The shipped schema file of ``key`` (``campaign``, ``trajectory`` or ``run``)."""
    return Path(__file__).parent / "data" / SCHEMA_FILES[key]


def write_schemas() -> list[Path]:
    """Rewrite the shipped schema files from the models; returns their paths."""
    paths = []
    for key, schema in json_schemas().items():
        path = schema_path(key)
        path.write_text(json.dumps(schema, indent=2, sort_keys=True) + "\n")
        paths.append(path)
    return paths


if __name__ == "__main__":  # python -m autoseg.result_files: regenerate the shipped schemas
    for written in write_schemas():
        sys.stdout.write(f"wrote {written}\n")
