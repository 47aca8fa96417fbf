"""``autoseg runs ...``: the campaign runs Prefect and MLflow record (docs/operations.md)."""

from __future__ import annotations

import logging
import os

import typer

app = typer.Typer(
    help="Campaign runs as Prefect and MLflow record them (docs/operations.md).",
    no_args_is_help=True,
)


CLOSE_DEAD_HELP = (
    "Close the campaign runs whose process on this host was killed, whatever their OUT.\n\n"
    "Every unfinished campaign flow run (RUNNING or PENDING) naming a process of this host that "
    "no longer exists is marked CRASHED in Prefect (with its trajectory subflows), and the "
    "RUNNING MLflow runs it started FAILED. Runs of a live process, runs naming no process and "
    "runs of other hosts are never touched (another host's processes cannot be seen from here: "
    "run this there). Talks to PREFECT_API_URL and MLFLOW_TRACKING_URI as `autoseg run` does. "
    "`autoseg serve` does the same at start and every AUTOSEG_DEAD_RUNS_EVERY_S seconds (60)."
)


@app.command("close-dead", help=CLOSE_DEAD_HELP)
def close_dead() -> None:
    """Close the campaign runs of killed processes of this host (:data:`CLOSE_DEAD_HELP`)."""
    from autoseg_flows.dead_runs import close_dead_runs, describe

    logger = logging.getLogger("autoseg.dead_runs")
    logger.addHandler(logging.NullHandler())  # the lines below say what was closed
    logger.propagate = False
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")  # ids printed below
    for line in describe(close_dead_runs(logger)):
        typer.echo(line)
