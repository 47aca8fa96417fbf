"""``autoseg``: the command line (thin over the Prefect flows and the library)."""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import threading
from datetime import datetime
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, NoReturn, get_args

import typer
import typer.core

# typer 0.2x carries its own click (typer._click); its usage errors are caught by these classes
from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError

from autoseg import classes, settings
from autoseg.refine.registry import AUTO, refiner_choices
from autoseg.synth import PRESETS
from autoseg_app.calibrate_cli import calibrate as calibrate_command
from autoseg_app.experiment_cli import experiment as experiment_command
from autoseg_app.import_cli import app as import_app
from autoseg_app.runs_cli import app as runs_app
from autoseg_app.train_cli import predict as predict_command
from autoseg_app.train_cli import train as train_command


def _type_name(param: typer.core._TyperParameter, ctx: Any) -> str | None:  # noqa: SLF001
    """A parameter's type in help, click's way: ``PATH``, ``INTEGER``, ``[auto|crf|...]``.

    Flags show no type (``--mlflow / --no-mlflow`` says it); a range shows its base type (the
    bounds follow as ``[x>=1]``); a repeatable option shows its item's type.
    """
    if getattr(param, "is_flag", False) or getattr(param, "count", False):
        return None
    desc = param.type_descriptor
    if desc.is_choice:
        label = _TYPER_DISPLAY_TYPE(param, ctx)[1:-1]  # typer's "<a|b>" or "<list[a|b]>"
        return "[" + label.removeprefix("list[").removesuffix("]") + "]"
    if desc.is_datetime and desc.parameter_info.formats:
        return "[" + "|".join(desc.parameter_info.formats) + "]"
    items = get_args(desc.annotation) if desc.is_list or desc.is_tuple else (desc.annotation,)
    return " ".join(_click_name(item, desc) for item in items)


def _click_name(annotation: object, desc: Any) -> str:  # desc: typer's TypeDescriptor
    """Click's name of one annotation: ``PATH``, ``INTEGER``, ``FLOAT``, ``TEXT``."""
    if isinstance(annotation, type) and issubclass(annotation, os.PathLike):
        return {"file": "FILE", "dir": "DIRECTORY"}.get(desc.path_type, "PATH")
    names = {bool: "BOOLEAN", int: "INTEGER", float: "FLOAT", str: "TEXT", datetime: "DATETIME"}
    if annotation in names:
        return names[annotation]
    return getattr(annotation, "__name__", str(annotation)).upper()


def _usage_name(param: typer.core.TyperArgument) -> str:
    """An argument in the usage line, click's way: ``CAMPAIGN``, ``[OUT]``, ``FILES...``."""
    name = (param.metavar or param.name or "").upper()
    name = name if param.required else f"[{name}]"
    return name + ("..." if param.nargs != 1 else "")


# Typer 0.29 writes types as ``<bool>``, ``<int range>``, ``<list[str]>`` and arguments as
# ``{campaign}``; every parameter of every autoseg command (the ``import`` group's included)
# uses click's names instead. These are typer's own hooks for the type column and usage line,
# set once here; tests/test_cli.py reads every command's help.
_TYPER_DISPLAY_TYPE = typer.core._TyperParameter.display_type  # noqa: SLF001
# (None for a flag where typer returns str: the help leaves the type column empty)
typer.core._TyperParameter.display_type = _type_name  # type: ignore[method-assign,assignment]  # noqa: SLF001
typer.core.TyperArgument._usage_display_name = lambda self: _usage_name(self)  # type: ignore[method-assign]  # noqa: SLF001

app = typer.Typer(
    help="Semantic segmentation labels for aerial thermal frames from satellite land cover, "
    "elevation and pose.",
    no_args_is_help=True,
    add_completion=False,
)


RefinerName = StrEnum("RefinerName", {name: name for name in refiner_choices()})  # type: ignore[misc]  # members from a registry
"""Refiners the CLI offers: ``auto`` and every registered refiner (read from the registry)."""

DEFAULT_REFINER = RefinerName(AUTO)


ClassSetName = StrEnum("ClassSetName", {name: name for name in classes.class_sets()})  # type: ignore[misc]  # members from a registry
"""Evaluation class sets (read from ``autoseg/data/classes.yaml``)."""

DEFAULT_CLASS_SET = ClassSetName("cm6")


def _quiet_prefect(verbose: bool) -> None:
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "INFO" if verbose else "WARNING")
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


def _fail(message: str) -> NoReturn:
    typer.secho(message, fg=typer.colors.RED, err=True)
    raise typer.Exit(2)


_DEBUG = {"on": False}


@app.callback()
def _global_options(
    debug: Annotated[
        bool, typer.Option("--debug", help="show the traceback of a user error (one line without)")
    ] = False,
) -> None:
    _DEBUG["on"] = debug or settings.debug()


def _user_error(exc: BaseException) -> NoReturn:
    """Exit 2 with ``exc`` as one line (``error: ...``), or re-raise it with ``--debug``."""
    from autoseg.errors import one_line

    if _DEBUG["on"]:
        raise exc
    _fail(f"error: {one_line(exc)}")


class _UserErrorRecords(logging.Filter):
    """Drops log records carrying a user error: the command prints it once, as one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        from autoseg.errors import AutosegError
        from autoseg.outputs import is_out_of_space

        if record.exc_info and isinstance(record.exc_info[1], AutosegError):
            return False
        if record.exc_info and record.exc_info[1] and is_out_of_space(record.exc_info[1]):
            return False  # a full disk is the user's: the flow raises it as OutputFullError
        if "encountered an exception " not in str(record.msg):  # a task's "Finished in state"
            return True
        names, todo = set(), [AutosegError]
        while todo:
            cls = todo.pop()
            names.add(cls.__name__)
            todo.extend(cls.__subclasses__())
        message = record.getMessage()
        if "OSError: [Errno 28]" in message or "OSError: [Errno 122]" in message:
            return False  # ENOSPC / EDQUOT
        return not any(f"encountered an exception {n}:" in message for n in names)


@contextlib.contextmanager
def _user_errors_logged_once():  # noqa: ANN202
    """While a flow runs: Prefect's tracebacks of a user error stay out (unless --debug)."""
    if _DEBUG["on"]:
        yield
        return
    names = [n for n in list(logging.Logger.manager.loggerDict) if n.startswith("prefect")]
    loggers = [logging.getLogger(), *(logging.getLogger(n) for n in names)]
    handlers = {h for lg in loggers for h in lg.handlers}
    only_one = _UserErrorRecords()
    for h in handlers:
        h.addFilter(only_one)
    try:
        yield
    finally:
        for h in handlers:
            h.removeFilter(only_one)


class _AboveTheBar:
    """A text stream that writes whole lines above a tqdm bar (cleared, written, redrawn)."""

    def __init__(self, bar, real) -> None:  # noqa: ANN001 (a tqdm bar, a text stream)
        self._bar, self._real, self._pending = bar, real, ""
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        """Keep ``text`` until its line ends; write each finished line above the bar."""
        with self._lock:
            lines = (self._pending + text).split("\n")
            self._pending = lines.pop()
            if lines:
                self._emit("".join(f"{line}\n" for line in lines))
        return len(text)

    def _emit(self, text: str) -> None:
        with self._bar.external_write_mode(file=self._bar.fp):  # clears the bar, redraws it
            self._real.write(text)
            self._real.flush()

    def flush(self) -> None:
        """Whole lines are already written; a partial line waits for its end."""

    def close_line(self) -> None:
        """Write what is left of an unfinished line."""
        with self._lock:
            if self._pending:
                self._emit(self._pending + "\n")
                self._pending = ""

    def __getattr__(self, name: str):  # noqa: ANN204 (isatty, encoding, fileno... of the stream)
        return getattr(self._real, name)


@contextlib.contextmanager
def _logs_above_the_bar(bar):  # noqa: ANN001, ANN202 (a tqdm bar)
    """While the bar runs, log lines (autoseg, Prefect, MLflow, warnings) print above it.

    ``sys.stdout``/``sys.stderr`` become line writers that clear and redraw the bar (MLflow's
    handler and :mod:`warnings` look them up at each write); logging handlers already holding
    the real streams (Prefect's console handler and its rich console) are pointed at them too.
    """
    real = {"stdout": sys.stdout, "stderr": sys.stderr}
    writers = {name: _AboveTheBar(bar, stream) for name, stream in real.items()}
    by_stream = {id(real[name]): writers[name] for name in real}
    moved = []
    names = list(logging.Logger.manager.loggerDict)
    for logger in [logging.getLogger(), *(logging.getLogger(n) for n in names)]:
        for h in getattr(logger, "handlers", []):
            writer = by_stream.get(id(getattr(h, "stream", None)))
            if isinstance(h, logging.StreamHandler) and writer is not None:
                console = getattr(h, "console", None)  # Prefect's rich console writes itself
                moved.append((h, h.stream, console, getattr(console, "file", None)))
                h.setStream(writer)
                if console is not None:
                    console.file = writer
    sys.stdout, sys.stderr = writers["stdout"], writers["stderr"]
    try:
        yield
    finally:
        sys.stdout, sys.stderr = real["stdout"], real["stderr"]
        for h, stream, console, file in moved:
            h.setStream(stream)
            if console is not None:
                console.file = file
        for writer in writers.values():
            writer.close_line()


def _user_errors(command):  # noqa: ANN001, ANN201 (a typer command)
    """Turn every :class:`~autoseg.errors.AutosegError` of ``command`` into one line, exit 2."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        from autoseg.errors import AutosegError

        try:
            return command(*args, **kwargs)
        except AutosegError as exc:
            _user_error(exc)

    return wrapper


#: ``--allow-partial-coverage`` of ``run`` and ``validate``
AllowPartialCoverage = Annotated[
    bool,
    typer.Option(
        "--allow-partial-coverage",
        help="run although land cover or elevation covers less than quality.min_coverage "
        "of a trajectory's footprint (a warning, recorded in run.json)",
    ),
]


@app.command()
@_user_errors
def run(
    campaign: Annotated[
        str,
        typer.Argument(
            help="campaign folder (campaign.yaml + trajectories/) or a store URL: az://, s3://, "
            "gs:// (docs/operations.md)",
        ),
    ],
    out: Annotated[
        str,
        typer.Option(
            "--out",
            "-o",
            metavar="PATH|URL",
            help="output folder or a store URL (az://, s3://, gs://)",
        ),
    ],
    refiner: Annotated[
        RefinerName,
        typer.Option(
            help="projected-label refinement; auto: sam with a checkpoint, else the best CPU refiner"
        ),
    ] = DEFAULT_REFINER,
    class_set: Annotated[
        ClassSetName, typer.Option(help="class set of labels and metrics")
    ] = DEFAULT_CLASS_SET,
    trajectory: Annotated[
        list[str] | None, typer.Option(help="only this trajectory (repeatable)")
    ] = None,
    batch_size: Annotated[int, typer.Option(min=1, help="frames per Prefect task")] = 8,
    workers: Annotated[int, typer.Option(min=1, help="concurrent frame batches")] = 2,
    dask: Annotated[
        str | None, typer.Option(help="Dask scheduler address (tcp://host:8786) for frame batches")
    ] = None,
    mlflow: Annotated[bool, typer.Option(help="log the run to MLflow")] = True,
    option: Annotated[
        list[str] | None, typer.Option("--option", help="refiner option KEY=VALUE (repeatable)")
    ] = None,
    ignore_below: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            max=1.0,
            help="write 255 (ignore) into labels where the confidence is below this probability",
        ),
    ] = None,
    allow_partial_coverage: AllowPartialCoverage = False,
    correct_map: Annotated[
        bool,
        typer.Option(
            help="write OUT/landcover_corrected.tif, the land cover corrected by the flight's labels"
        ),
    ] = False,
    two_pass: Annotated[
        bool,
        typer.Option(
            help="label twice: the second pass renders from the corrected land cover (the first "
            "pass's outputs go to OUT/first_pass)"
        ),
    ] = False,
    calibrate: Annotated[
        bool,
        typer.Option(
            help="estimate the clock offset and the mount rotation first (autoseg calibrate); "
            "a significant estimate is written into campaign.yaml, the old values kept in a comment"
        ),
    ] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="show Prefect's logs")] = False,
) -> None:
    """Label a campaign: project land cover into every frame, refine, evaluate, write outputs."""
    _quiet_prefect(verbose)
    refiner_options = _parse_options(option or [])
    from tqdm import tqdm

    from autoseg.campaign import load_campaign
    from autoseg.config import CampaignError
    from autoseg.errors import AutosegError
    from autoseg.refine.registry import resolve_refiner
    from autoseg.safety import check_output_location, input_paths
    from autoseg.settings import cache_dir
    from autoseg.storage import is_remote
    from autoseg.storage.campaigns import local_campaign

    try:  # a store's campaign is staged first (small files; frames are read when labelled)
        camp = load_campaign(local_campaign(campaign, cache_dir()), trajectory)
        if not is_remote(out):
            check_output_location(Path(out), input_paths(camp.root, camp.config))  # not an input
        choice = resolve_refiner(refiner.value, refiner_options)
    except (CampaignError, ValueError, RuntimeError) as exc:
        _user_error(exc)
    from autoseg.preflight import check_local_rasters, check_refiner

    coverage_warnings: list[str] = []
    check_local_rasters(  # a missing or unreadable raster fails now, not after retries
        camp, allow_partial_coverage=allow_partial_coverage, warnings=coverage_warnings
    )
    for warning in coverage_warnings:
        typer.echo(f"warning: {warning} (--allow-partial-coverage)", err=True)
    check_refiner(choice.name, refiner_options)  # a refiner that cannot start fails once, here
    typer.echo(f"refiner: {choice.name} ({choice.reason})", err=True)
    from autoseg_flows.campaign import campaign_flow
    from autoseg_flows.dead_runs import run_in_this_process
    from autoseg_tasks.runtime import Progress

    _embedded_prefect_dies_with_us()
    total = camp.frame_count + sum(len(t.skipped) for t in camp.trajectories)
    with (
        tqdm(total=total, unit="frame", desc=camp.config.name, file=sys.stderr) as bar,
        _logs_above_the_bar(bar),
        _user_errors_logged_once(),
    ):
        Progress.install(bar)
        try:
            result = run_in_this_process(  # its flow run names this process from the start
                campaign_flow,
                campaign=campaign,
                # the same OUT whatever a later run's working folder
                out=out if is_remote(out) else str(Path(out).resolve()),
                refiner=refiner.value,
                class_set=class_set.value,
                trajectories=trajectory,
                batch_size=batch_size,
                workers=workers,
                track=mlflow,
                refiner_options=refiner_options,
                dask_address=dask,
                ignore_below=ignore_below,
                allow_partial_coverage=allow_partial_coverage,
                correct_map=correct_map,
                two_pass=two_pass,
                calibrate=calibrate,
            )
        except AutosegError as exc:
            _user_error(exc)
        finally:
            Progress.install(None)
    _print_result(result, out)


def _embedded_prefect_dies_with_us() -> None:
    """Start Prefect's embedded server now, watched so that it stops when this process dies.

    Without ``PREFECT_API_URL`` Prefect starts a server subprocess on first use; a ``kill -9``
    of ``autoseg run`` used to leave it listening. Started here (the same singleton the flow
    then uses) it gets a watcher (:func:`autoseg_app.serve.stop_with_parent`).
    """
    from prefect.settings import PREFECT_API_URL, PREFECT_SERVER_EPHEMERAL_ENABLED

    if PREFECT_API_URL.value() or not PREFECT_SERVER_EPHEMERAL_ENABLED.value():
        return
    from prefect.server.api.server import SubprocessASGIServer

    from autoseg_app.serve import stop_with_parent

    server = SubprocessASGIServer()
    server.start()
    if server.server_process is not None:
        stop_with_parent(server.server_process.pid)


def _parse_options(items: list[str]) -> dict:
    """``["n_segments=200", "sigma=0.5"]`` -> ``{"n_segments": 200, "sigma": 0.5}`` (YAML scalars)."""
    import yaml

    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            _fail(f"--option {item!r}: write KEY=VALUE, e.g. --option n_segments=200")
        options[key.strip().replace("-", "_")] = yaml.safe_load(value)
    return options


def _export_formats() -> list[str]:
    from autoseg.exports import FORMATS

    return list(FORMATS)


def _or(value: float | None, default: float) -> float:
    return default if value is None else value


def _print_result(data: dict, out: str) -> None:  # noqa: C901 (one line per section of metrics.json, flat)
    from autoseg.results import CampaignMetrics

    result = CampaignMetrics.model_validate(data)  # the flow returns metrics.json's document
    nan = float("nan")
    from autoseg.storage import is_remote

    out = out if is_remote(out) else str(Path(out).resolve())
    f = result.frames
    reused, total = f.reused, f.done + f.failed + f.skipped
    typer.echo(
        f"\n{total} frames: {f.done - reused} labelled, {reused} reused, {f.failed} failed, "
        f"{f.skipped} skipped" + (f", {f.degraded} degraded" if f.degraded else "")
    )
    for tid, items in result.degraded.items():
        for item in items[:5]:
            typer.echo(f"  {tid}/{item.frame}: degraded, {item.unknown_fraction:.0%} unknown")
    for tid, failures in result.failures.items():
        for note in failures[:5]:
            typer.echo(f"  {tid}/{note.frame}: {note.reason}")
    cs = result.class_set
    if result.refiner_choice:
        c = result.refiner_choice
        typer.echo(f"refiner:  {c.name} ({c.reason})")
    for kind in ("projected", "refined"):
        if (r := result.score(kind)) is not None:
            typer.echo(
                f"{kind:>9} mIoU ({cs}): dataset {_or(r.dataset_miou, nan):.3f}, "
                f"trajectory-averaged {_or(r.trajectory_averaged_miou, nan):.3f}"
            )
    conf = result.confidence
    if conf:
        cells = ", ".join(
            f"{float(c):.0%} {a:.3f}" for c, a in conf.accuracy_at_coverage.items() if a
        )
        ece = conf.reliability.ece
        typer.echo(
            f"confidence: kept-pixel accuracy at coverage {cells}; calibration error (ECE) "
            f"{_or(ece, nan):.3f}"
        )
    typer.echo(
        f"\nlabels:   {out}/<trajectory>/labels/*.png (refined; ids in labels/classes.json), "
        "projected/*.png (raw projection), confidence/*.png (probability x 255 that the label is "
        "right)"
    )
    typer.echo(
        f"overlays: {out}/<trajectory>/overlays/*.png   samples: {out}/<trajectory>/samples.png"
    )
    typer.echo(
        f"metrics:  {out}/metrics.json, {out}/<trajectory>/metrics.json, legend {out}/legend.png"
    )
    if result.report:
        typer.echo(f"report:   {result.report}  (opens from disk)")
    if result.mlflow:
        typer.echo(f"MLflow:   {result.mlflow}")


@app.command()
@_user_errors
def validate(  # noqa: C901 (a command whose checks each print their own line)
    campaign: Annotated[
        str, typer.Argument(help="campaign folder or store URL (az://, s3://, gs://)")
    ],
    refiner: Annotated[
        RefinerName | None,
        typer.Option(
            help="also check that this refiner starts (SAM: checkpoint present, matching)"
        ),
    ] = None,
    option: Annotated[
        list[str] | None, typer.Option("--option", help="refiner option KEY=VALUE (repeatable)")
    ] = None,
    allow_partial_coverage: AllowPartialCoverage = False,
) -> None:
    """Check a campaign (configuration, pose logs, frames, rasters, refiner) without labelling it."""
    from autoseg.campaign import load_campaign
    from autoseg.config import CampaignError
    from autoseg.preflight import check_local_rasters, check_refiner
    from autoseg.settings import cache_dir
    from autoseg.site import area_of_interest, layer_grid, open_layer, read_layer
    from autoseg.storage.campaigns import local_campaign

    try:
        camp = load_campaign(local_campaign(campaign, cache_dir()))  # a store's: staged first
        coverage_warnings: list[str] = []
        rasters = check_local_rasters(
            camp, allow_partial_coverage=allow_partial_coverage, warnings=coverage_warnings
        )
        site = area_of_interest(camp)
        for kind in ("landcover", "elevation"):
            cfg = getattr(camp.config.sources, kind)
            layer_grid(site, kind, cfg, open_layer(camp, kind, cfg))
            if kind == "landcover" and cfg.provider == "local":
                read_layer(camp, site, kind)  # values outside the scheme are an error
    except (CampaignError, ValueError) as exc:
        _user_error(exc)
    choice = None
    if refiner is not None:
        from autoseg.refine.registry import resolve_refiner

        options = _parse_options(option or [])
        try:
            choice = resolve_refiner(refiner.value, options)
        except (ValueError, RuntimeError) as exc:
            _user_error(exc)
        check_refiner(choice.name, options)
    typer.echo(f"campaign {camp.config.name}: {site.crs}, {len(camp.trajectories)} trajectories")
    for r in rasters:
        under = "".join(f", {tid} {f:.0%} of footprint" for tid, f in r.coverage.items())
        typer.echo(
            f"  {r.kind}: {r.path} ({r.crs}, {r.size[0]}x{r.size[1]}, {r.bands} bands{under})"
        )
    for warning in coverage_warnings:
        typer.echo(f"  warning: {warning} (--allow-partial-coverage)")
    if choice is not None:
        typer.echo(f"  refiner {choice.name} starts ({choice.reason})")
    for t in camp.trajectories:
        labelled = sum(f.label_path is not None for f in t.frames)
        typer.echo(
            f"  {t.id}: {len(t.frames)} frames ({labelled} with ground truth), {len(t.poses.t)} poses, "
            f"{len(t.skipped)} skipped"
        )
        for s in t.skipped:
            typer.echo(f"    skip: {s.reason}")


SynthPreset = StrEnum("SynthPreset", {name: name for name in PRESETS})  # type: ignore[misc]  # members from a registry
"""Campaign sizes ``autoseg synth`` offers (read from :data:`autoseg.synth.PRESETS`)."""

DEFAULT_PRESET = SynthPreset("demo")


@app.command()
@_user_errors
def synth(
    out: Annotated[Path, typer.Argument(help="folder to write the campaign into")],
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    preset: Annotated[
        SynthPreset,
        typer.Option(
            help="campaign size: "
            + "; ".join(f"{name}: {p.describe()}" for name, p in PRESETS.items())
        ),
    ] = DEFAULT_PRESET,
) -> None:
    """Generate a synthetic field campaign (terrain, satellite rasters, flights, frames, truth)."""
    from autoseg.synth import generate_campaign

    path = generate_campaign(out, seed=seed, preset=preset.value)
    typer.echo(f"campaign written to {path}")


@app.command()
def demo(
    workdir: Annotated[Path, typer.Option(help="where the demo campaign and outputs go")] = Path(
        "demo"
    ),
    refiner: Annotated[
        RefinerName,
        typer.Option(
            help="projected-label refinement; auto: sam with a checkpoint, else the best CPU refiner"
        ),
    ] = DEFAULT_REFINER,
) -> None:
    """Generate the demo campaign (once) and label it."""
    from autoseg.synth import generate_campaign

    campaign = workdir / "campaign"
    if not (campaign / "campaign.yaml").exists():
        typer.echo(f"generating the demo campaign in {campaign} ...")
        generate_campaign(campaign, seed=0, preset="demo")
    run(
        str(campaign),
        str(workdir / "out"),
        refiner=refiner,
        class_set=DEFAULT_CLASS_SET,
        trajectory=None,
        batch_size=8,
        workers=2,
        dask=None,
        mlflow=True,
        option=None,
        ignore_below=None,
        verbose=False,
    )


@app.command()
def serve(
    home: Annotated[
        Path, typer.Option(help="state folder (databases, artifacts, logs, inbox, outputs)")
    ] = Path(settings.DEFAULT_HOME),
    host: Annotated[str, typer.Option(help="interface the servers bind")] = "127.0.0.1",
    prefect_port: Annotated[int, typer.Option(help="Prefect server port (UI + API)")] = 4200,
    mlflow_port: Annotated[int, typer.Option(help="MLflow server port")] = 5000,
    dashboard_port: Annotated[int, typer.Option(help="review dashboard port")] = 8765,
    inbox: Annotated[
        Path | None, typer.Option(help="folder the inbox flow scans (default HOME/inbox)")
    ] = None,
    outputs: Annotated[
        Path | None, typer.Option(help="outputs of inbox runs (default HOME/outputs)")
    ] = None,
    inbox_cron: Annotated[
        str, typer.Option(help="the inbox deployment's safety-scan cron schedule (UTC)")
    ] = settings.DEFAULT_INBOX_CRON,
    inbox_every: Annotated[
        float,
        typer.Option(min=0.0, help="seconds between inbox checks (a scan run only on change)"),
    ] = 120.0,
    worker: Annotated[bool, typer.Option(help="start a process worker")] = True,
) -> None:
    """Start Prefect (server, worker, deployments), MLflow and the dashboard; Ctrl-C stops all."""
    from autoseg_app.serve import StackConfig, StackError
    from autoseg_app.serve import serve as run_stack

    config = StackConfig(
        home=home,
        host=host,
        prefect_port=prefect_port,
        mlflow_port=mlflow_port,
        dashboard_port=dashboard_port,
        inbox=inbox,
        outputs=outputs,
        inbox_cron=inbox_cron,
        inbox_every_s=inbox_every,
        worker=worker,
    )
    try:
        run_stack(config, echo=typer.echo)
    except StackError as exc:
        _fail(str(exc))


@app.command()
@_user_errors
def report(
    out: Annotated[
        Path, typer.Argument(help="output folder of a campaign run (holds metrics.json)")
    ],
) -> None:
    """Write OUT/report.html (per-trajectory mIoU table, plots, samples, configuration)."""
    from autoseg.report import write_report

    try:
        path = write_report(out)
    except (FileNotFoundError, ValueError) as exc:
        _user_error(exc)
    typer.echo(f"report written to {path} (open it in a browser; no server needed)")


ExportFormat = StrEnum("ExportFormat", {name: name for name in _export_formats()})  # type: ignore[misc]  # members from a registry


@app.command()
@_user_errors
def export(
    out: Annotated[Path, typer.Argument(help="output folder of a campaign run (holds run.json)")],
    format: Annotated[ExportFormat, typer.Option("--format", "-f", help="export format")],  # noqa: A002
    dest: Annotated[Path, typer.Option("--dest", "-d", help="folder to create")],
    campaign: Annotated[
        Path | None, typer.Option(help="the campaign the run labelled (default: run.json's)")
    ] = None,
    ratios: Annotated[
        str | None, typer.Option(help="train,val,test shares of the trajectories (0.7,0.15,0.15)")
    ] = None,
    split_file: Annotated[
        list[str] | None,
        typer.Option("--split-file", help="SPLIT=FILE: the split from files (repeatable)"),
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="replace an existing --dest")] = False,
    option: Annotated[
        list[str] | None, typer.Option("--option", help="format option KEY=VALUE (repeatable)")
    ] = None,
) -> None:
    """Write a run's labels as COCO, Cityscapes, a split manifest, GeoJSON or Label Studio tasks."""
    from autoseg.exports import export as run_export

    options = _parse_options(option or [])
    if campaign is not None:
        options["campaign"] = campaign
    if ratios is not None:
        options["ratios"] = ratios
    for item in split_file or []:
        split, sep, split_path = item.partition("=")
        if not sep or not split or not split_path:
            _fail(f"--split-file {item!r}: write SPLIT=FILE, e.g. --split-file train=train.txt")
        options.setdefault("split_files", {})[split] = split_path
    path = run_export(format.value, out, dest, overwrite=overwrite, **options)
    typer.echo(f"{format.value} export written to {path}")


@app.command("import-annotations")
@_user_errors
def import_annotations(
    annotations: Annotated[Path, typer.Argument(help="Label Studio JSON export of the tasks")],
    campaign: Annotated[Path, typer.Option(help="campaign folder to write ground truth into")],
    class_set: Annotated[
        str | None, typer.Option(help="class set of the annotations (default: the tasks')")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="replace existing ground truth")] = False,
) -> None:
    """Write corrected Label Studio annotations as the campaign's ground truth labels."""
    from autoseg.exports.labelstudio import import_label_studio

    paths = import_label_studio(annotations, campaign, class_set=class_set, overwrite=overwrite)
    typer.echo(f"{len(paths)} ground truth label images written under {campaign}/trajectories")


app.add_typer(import_app, name="import")  # autoseg import <kind> ... (app/import_cli.py)
app.add_typer(runs_app, name="runs")  # autoseg runs close-dead (app/runs_cli.py)
app.command("calibrate")(calibrate_command)  # autoseg calibrate (app/calibrate_cli.py)
app.command("train")(train_command)  # autoseg train (app/train_cli.py)
app.command("predict")(predict_command)  # autoseg predict (app/train_cli.py)
app.command("experiment")(experiment_command)  # autoseg experiment (app/experiment_cli.py)


def _usage_error_line(exc: UsageError) -> str:
    """A usage error (unknown option, bad choice, missing argument) as one line naming the fix."""
    message = " ".join(exc.format_message().split()).replace("Value error, ", "")
    command = exc.ctx.command_path if exc.ctx is not None else "autoseg"
    return f"error: {message} (see `{command} --help`)"


def main() -> None:
    """Entry point of the ``autoseg`` console script.

    Usage errors print as one line with exit status 2, as every other user error does; help,
    ``typer.Exit`` and Ctrl-C behave as click's standalone mode.
    """
    try:
        code = app(standalone_mode=False)
    except NoArgsIsHelpError as exc:  # `autoseg` or `autoseg import` alone
        typer.echo(exc.ctx.get_help() if exc.ctx is not None else str(exc))
        raise SystemExit(2) from None
    except UsageError as exc:
        typer.echo(_usage_error_line(exc), err=True)
        raise SystemExit(2) from None
    except typer.Abort:
        typer.echo("Aborted!", err=True)
        raise SystemExit(1) from None
    except ClickException as exc:
        exc.show()
        raise SystemExit(exc.exit_code) from None
    raise SystemExit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
