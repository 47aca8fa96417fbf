"""Where autoseg keeps its state, and the environment variables that move it: defined once.

Every layer reads these names and defaults from here (the tasks' MLflow store and cache, ``autoseg
serve``, the deployments' placeholders, the CLI's defaults). Functions take an optional
``environ`` mapping (default :data:`os.environ`) so they can be tested without touching the
process environment.

========================  ==========================================  =========================
variable                  what                                        default
========================  ==========================================  =========================
``AUTOSEG_HOME``          state folder: MLflow store, Prefect data     ``./.autoseg``
``AUTOSEG_CACHE_DIR``     acquired and prepared rasters (tasks)        ``$AUTOSEG_HOME/cache``
``AUTOSEG_WORKDIR``       where deployment runs start                  ``$AUTOSEG_HOME``
``AUTOSEG_INBOX``         the folder the inbox flow scans              ``$AUTOSEG_HOME/inbox``
``AUTOSEG_OUTPUTS``       outputs of inbox runs                        ``$AUTOSEG_HOME/outputs``
``AUTOSEG_POOL``          the Prefect work pool                        ``autoseg``
``AUTOSEG_INBOX_CRON``    the inbox deployment's safety scan (UTC)     ``0 3 * * *``
``AUTOSEG_SAM_CHECKPOINT``  SAM checkpoint (:mod:`autoseg.refine`)     none
``AUTOSEG_DASHBOARD_URL``   review dashboard, for links                none
``AUTOSEG_PREFECT_UI_URL``  Prefect UI, for the dashboard's links      none
``AUTOSEG_DEBUG``         CLI: show tracebacks                         off
``AUTOSEG_DEAD_RUNS_EVERY_S``  ``autoseg serve``'s dead-run sweep (s; 0: off)  ``60``
========================  ==========================================  =========================
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

HOME_ENV = "AUTOSEG_HOME"
DEFAULT_HOME = ".autoseg"
CACHE_ENV = "AUTOSEG_CACHE_DIR"
WORKDIR_ENV = "AUTOSEG_WORKDIR"
INBOX_ENV = "AUTOSEG_INBOX"
OUTPUTS_ENV = "AUTOSEG_OUTPUTS"
POOL_ENV = "AUTOSEG_POOL"
DEFAULT_POOL = "autoseg"
INBOX_CRON_ENV = "AUTOSEG_INBOX_CRON"
DEFAULT_INBOX_CRON = "0 3 * * *"
"""The inbox deployment's daily safety scan; ``autoseg serve``'s watcher starts scans between."""
SAM_CHECKPOINT_ENV = "AUTOSEG_SAM_CHECKPOINT"
DASHBOARD_URL_ENV = "AUTOSEG_DASHBOARD_URL"
PREFECT_UI_URL_ENV = "AUTOSEG_PREFECT_UI_URL"
DEBUG_ENV = "AUTOSEG_DEBUG"
DEAD_RUNS_EVERY_ENV = "AUTOSEG_DEAD_RUNS_EVERY_S"
DEFAULT_DEAD_RUNS_EVERY_S = 60.0
"""How often ``autoseg serve`` closes the runs of killed processes (``autoseg runs close-dead``)."""


def _env(environ: Mapping[str, str] | None) -> Mapping[str, str]:
    return os.environ if environ is None else environ


def home(environ: Mapping[str, str] | None = None) -> Path:
    """``$AUTOSEG_HOME`` (default ``./.autoseg``), absolute."""
    return Path(_env(environ).get(HOME_ENV) or DEFAULT_HOME).resolve()


def cache_dir(environ: Mapping[str, str] | None = None) -> Path:
    """``$AUTOSEG_CACHE_DIR`` (default ``$AUTOSEG_HOME/cache``), absolute."""
    value = _env(environ).get(CACHE_ENV)
    return Path(value).resolve() if value else home(environ) / "cache"


def deployment_values(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The deployments' placeholders (``{{ $AUTOSEG_... }}``): defaults, then ``environ``'s.

    Set (non-empty) variables of ``environ`` win; every other variable of ``environ`` is passed
    through too, so placeholders can name any variable.
    """
    env = _env(environ)
    root = home(env)
    values = {
        WORKDIR_ENV: str(root),
        INBOX_ENV: str(root / "inbox"),
        OUTPUTS_ENV: str(root / "outputs"),
        POOL_ENV: DEFAULT_POOL,
        INBOX_CRON_ENV: DEFAULT_INBOX_CRON,
    }
    values.update({k: v for k, v in env.items() if v != ""})
    return values


def debug(environ: Mapping[str, str] | None = None) -> bool:
    """``$AUTOSEG_DEBUG`` set to anything but empty or ``0``."""
    return _env(environ).get(DEBUG_ENV, "") not in ("", "0")


def dead_runs_every_s(environ: Mapping[str, str] | None = None) -> float:
    """``$AUTOSEG_DEAD_RUNS_EVERY_S`` (default 60; 0: no sweep), seconds."""
    value = _env(environ).get(DEAD_RUNS_EVERY_ENV, "")
    try:
        every = float(value) if value else DEFAULT_DEAD_RUNS_EVERY_S
    except ValueError:
        raise ValueError(
            f"{DEAD_RUNS_EVERY_ENV}={value!r}: give seconds, e.g. 60 (0: off)"
        ) from None
    if every < 0 or every != every:
        raise ValueError(f"{DEAD_RUNS_EVERY_ENV}={value!r}: give seconds >= 0 (0: off)")
    return every
