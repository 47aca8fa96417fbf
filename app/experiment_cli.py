"""``autoseg experiment KIND CAMPAIGN --out DIR``: the paper's ablations on a campaign (issue 17).

Runs the Prefect flow :func:`autoseg_flows.experiment.experiment_flow` (MLflow logging unless
``--no-mlflow``) and prints where the table and plot are, and the table itself.
"""

from __future__ import annotations

import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer


class ExperimentKind(StrEnum):
    """The experiment kinds (:data:`autoseg.experiments.grid.KINDS`)."""

    pose_error = "pose-error"
    time_offset = "time-offset"
    refiner = "refiner"
    resolution = "resolution"
    elevation = "elevation"


FACTOR_OPTIONS = ("horizontal", "altitude", "attitude")


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise typer.BadParameter(f"{what} {text!r}: write comma-separated numbers") from None


def _sigmas(items: list[str]) -> dict[str, list[float]]:
    """``--sigmas 0,1,2,4`` (every factor) or ``--sigmas attitude=0,1,2`` (repeatable)."""
    out: dict[str, list[float]] = {}
    for item in items:
        factor, sep, values = item.partition("=")
        names = [factor] if sep else list(FACTOR_OPTIONS)
        if sep and factor not in FACTOR_OPTIONS:
            raise typer.BadParameter(
                f"--sigmas {item!r}: factor must be one of {', '.join(FACTOR_OPTIONS)}"
            )
        for name in names:
            out[name] = _floats(values if sep else factor, "--sigmas")
    return out


def experiment(
    kind: Annotated[
        ExperimentKind,
        typer.Argument(help="pose-error | time-offset | refiner | resolution | elevation"),
    ],
    campaign: Annotated[Path, typer.Argument(help="campaign folder with ground truth")],
    out: Annotated[Path, typer.Option("--out", "-o", help="output folder (OUT/KIND/table.*)")],
    sigmas: Annotated[
        list[str] | None,
        typer.Option(
            help="pose-error sigmas: 0,1,2,4,8 for every factor, or FACTOR=0,1,2 (repeatable; "
            "factors horizontal, altitude [m], attitude [deg])"
        ),
    ] = None,
    seeds: Annotated[int, typer.Option(min=1, help="noise seeds per non-zero sigma")] = 3,
    offsets: Annotated[
        str | None, typer.Option(help="time-offset grid in seconds, e.g. -1,-0.5,0,0.5,1")
    ] = None,
    refiners: Annotated[
        str | None,
        typer.Option(
            help="refiner kind: comma-separated refiners (default none,slic,felzenszwalb,crf[,sam])"
        ),
    ] = None,
    frames_every: Annotated[
        int, typer.Option(min=1, help="score every K-th frame with ground truth")
    ] = 1,
    refiner: Annotated[
        str, typer.Option(help="refiner of the pose-error / time-offset cells")
    ] = "auto",
    class_set: Annotated[str, typer.Option(help="class set of pose-error / time-offset")] = "cm6",
    tolerance: Annotated[
        float, typer.Option(min=0.0, help="pose-error: mIoU drop the 95 % band must exceed")
    ] = 0.05,
    resolutions: Annotated[
        str | None,
        typer.Option(help="resolution kind: land cover resolutions in m (default 10,5,2,1)"),
    ] = None,
    landcover_crf: Annotated[
        bool, typer.Option(help="resolution kind: also each resolution with the land cover CRF")
    ] = True,
    coarse_dem: Annotated[
        str | None,
        typer.Option(help="elevation kind: resolutions the DEM is averaged to (default 10,30)"),
    ] = None,
    workers: Annotated[int, typer.Option(min=1, help="cells evaluated concurrently")] = 2,
    option: Annotated[
        list[str] | None, typer.Option(help="refiner option KEY=VALUE (repeatable)")
    ] = None,
    mlflow: Annotated[bool, typer.Option(help="log a run per cell to MLflow")] = True,
    experiment_name: Annotated[
        str | None,
        typer.Option("--experiment", help="MLflow experiment (default autoseg-experiments)"),
    ] = None,
) -> None:
    """Run one of the paper's experiments on a campaign; write OUT/KIND/table.csv, table.md, plot.png."""
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    from autoseg.errors import AutosegError, one_line

    options: dict[str, object] = {}
    for item in option or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise typer.BadParameter(f"--option {item!r}: write KEY=VALUE")
        options[key] = value
    from autoseg_flows.experiment import experiment_flow

    try:
        result = experiment_flow(
            kind.value,
            str(campaign),
            str(out),
            sigmas=_sigmas(sigmas) if sigmas else None,
            seeds=seeds,
            offsets=_floats(offsets, "--offsets") if offsets else None,
            refiners=[r.strip() for r in refiners.split(",") if r.strip()] if refiners else None,
            frames_every=frames_every,
            refiner=refiner,
            class_set=class_set,
            refiner_options=options or None,
            tolerance=tolerance,
            resolutions=_floats(resolutions, "--resolutions") if resolutions else None,
            landcover_crf=landcover_crf,
            coarse_dem=_floats(coarse_dem, "--coarse-dem") if coarse_dem else None,
            workers=workers,
            experiment=experiment_name,
            track=mlflow,
        )
    except (AutosegError, ValueError, FileNotFoundError) as exc:
        typer.secho(f"error: {one_line(exc)}", fg=typer.colors.RED, err=True)
        raise typer.Exit(2) from None
    typer.echo(Path(result["table_md"]).read_text())
    typer.echo(f"table: {result['table_csv']}, plot: {result['plot']}")
    if result.get("mlflow_run_id"):
        name = experiment_name or "autoseg-experiments"
        typer.echo(f"MLflow run {result['mlflow_run_id']} (experiment {name})")
