"""Prefect flow runs whose process was killed (kill -9) before its output folder's lock named it.

A run killed while it holds ``OUT``'s lock is named by the lock's holder record, and the next
run on that ``OUT`` closes its records (``_close_dead_run`` in :mod:`autoseg_flows.campaign`).
A run killed earlier (while it loads and checks the campaign, before the lock) left nothing on
disk; Prefect shows it RUNNING forever. So every campaign run's flow run names its process:

- ``autoseg run`` creates the flow run itself before the engine runs it
  (:func:`run_in_this_process`), tagged ``autoseg.process:host:pid`` in the create request, so
  no moment exists where the flow run is there and its process unnamed;
- the flow's first line also records it as Prefect's own ``infrastructure_pid`` (``host:pid``,
  the form Prefect's process workers write; a worker's value is kept), and the resolved
  absolute ``out`` in the flow run's parameters (a relative or symlinked ``--out`` names the
  same folder from any working folder).

A run that takes ``OUT``'s lock marks CRASHED every unfinished run of the same flow on the same
``OUT`` (compared as resolved absolute paths) whose process is gone from this host (with its
subflows). A live process, another host's, or a PID a new process reused is never touched
(the worst case is a run left RUNNING, as before).

A run whose ``OUT`` is never used again is closed by the sweep, :func:`close_dead_runs`:
every unfinished campaign run, whatever its ``OUT``, whose recorded process is on this host
and gone is marked CRASHED (with its subflows) and the RUNNING MLflow runs those flow runs
started (tag ``autoseg.prefect_flow_run_id``, and their nested runs) FAILED, as the rerun's
close does. ``autoseg serve`` runs it at start and every ``AUTOSEG_DEAD_RUNS_EVERY_S`` seconds
(process ``dead-runs``, ``python -m autoseg_flows.dead_runs EVERY_S``);
``autoseg runs close-dead`` runs it once. Runs of other hosts are never touched.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autoseg.safety import pid_alive

#: the tag naming the process of a flow run :func:`run_in_this_process` created
PROCESS_TAG = "autoseg.process:"
#: the campaign flow's name (:func:`autoseg_flows.campaign.campaign_flow`)
CAMPAIGN_FLOW = "label-campaign"
#: the MLflow tag naming the Prefect flow run that started a run (``autoseg_tasks.tracking``)
FLOW_RUN_TAG = "autoseg.prefect_flow_run_id"


def process_id() -> str:
    """The current process as Prefect's ``infrastructure_pid`` names it: ``host:pid``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def run_in_this_process(flow: Any, **parameters: Any) -> Any:
    """Run ``flow(**parameters)`` here, its flow run created first, tagged with this process.

    Calling a flow lets Prefect's engine create the flow run, and a kill -9 between that and the
    flow's first line left a RUNNING run that named no process. Created here (Prefect's
    ``create_flow_run`` then ``run_flow(flow, flow_run=...)``, as a worker runs a deployment's
    run), the create request itself carries the :data:`PROCESS_TAG`; the result and the
    exceptions are those of calling the flow.
    """
    from prefect.client.orchestration import get_client
    from prefect.flow_engine import run_flow
    from prefect.states import Pending
    from prefect.utilities.callables import get_call_parameters

    call = get_call_parameters(flow.fn, (), parameters)
    with get_client(sync_client=True) as client:
        flow_run = client.create_flow_run(
            flow,
            parameters=flow.serialize_parameters(call),
            state=Pending(),
            tags=[PROCESS_TAG + process_id()],
        )
    return run_flow(flow, flow_run=flow_run, parameters=call, return_type="result")


def record_process(flow_run_id: Any, logger: Any, out: Path | None = None) -> None:
    """Record this process as the flow run's ``infrastructure_pid`` unless one is recorded.

    Also ``out`` (resolved, absolute) as its ``out`` parameter where that was another spelling.
    """
    if not flow_run_id:
        return
    try:
        from prefect.client.orchestration import get_client

        with get_client(sync_client=True) as client:
            run = client.read_flow_run(flow_run_id)
            if not run.infrastructure_pid:
                client.update_flow_run(flow_run_id, infrastructure_pid=process_id())
            if out is not None and run.parameters.get("out") not in (None, str(out)):
                client.update_flow_run(flow_run_id, parameters={**run.parameters, "out": str(out)})
    except Exception as exc:  # another Prefect API: a later run cannot close this one, go on
        logger.warning("could not record the process of flow run %s: %s", flow_run_id, exc)


def _process(run: Any) -> str | None:
    """The ``host:pid`` a flow run names: its ``infrastructure_pid``, else its process tag."""
    if run.infrastructure_pid:
        return str(run.infrastructure_pid)
    tags = [t for t in run.tags or [] if t.startswith(PROCESS_TAG)]
    return tags[0].removeprefix(PROCESS_TAG) if tags else None


def _gone(infrastructure_pid: str | None) -> int | None:
    """The PID of a process of this host that no longer exists, else ``None``."""
    host, _, pid = (infrastructure_pid or "").rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return None
    return None if pid_alive(int(pid)) else int(pid)


def close_runs_killed_before_the_lock(
    out_dir: Path, flow_name: str, current_id: str, logger: Any
) -> list[str]:
    """Mark CRASHED the unfinished ``flow_name`` runs on ``out_dir`` whose process is gone.

    Call it holding ``out_dir``'s lock. Returns the ids of the flow runs marked (subflows
    included).
    """
    marked: list[str] = []
    try:
        from prefect.client.orchestration import get_client
        from prefect.client.schemas.filters import (
            FlowFilter,
            FlowFilterName,
            FlowRunFilter,
            FlowRunFilterParentFlowRunId,
            FlowRunFilterState,
            FlowRunFilterStateType,
        )
        from prefect.client.schemas.objects import StateType
        from prefect.states import Crashed

        unfinished = FlowRunFilterState(
            type=FlowRunFilterStateType(any_=[StateType.RUNNING, StateType.PENDING])
        )
        with get_client(sync_client=True) as client:
            runs = client.read_flow_runs(
                flow_filter=FlowFilter(name=FlowFilterName(any_=[flow_name])),
                flow_run_filter=FlowRunFilter(state=unfinished),
                limit=200,
            )
            for run in runs:
                out = run.parameters.get("out")
                if str(run.id) == current_id or not out:
                    continue
                # recorded resolved; an older version's relative one: from this folder
                if Path(str(out)).resolve() != out_dir:
                    continue
                pid = _gone(_process(run))
                if pid is None:
                    continue
                subflows = client.read_flow_runs(
                    flow_run_filter=FlowRunFilter(
                        parent_flow_run_id=FlowRunFilterParentFlowRunId(any_=[run.id]),
                        state=unfinished,
                    )
                )
                why = f"killed (pid {pid}) before it took its output folder's lock"
                for dead in [run, *subflows]:
                    client.set_flow_run_state(dead.id, Crashed(message=why), force=True)
                    marked.append(str(dead.id))
                    logger.warning("marked Prefect flow run %s (%s) crashed", dead.id, dead.name)
    except Exception as exc:  # another Prefect API: say so, go on
        logger.warning("could not look for killed flow runs on %s: %s", out_dir, exc)
    return marked


@dataclass
class ClosedRun:
    """A flow run the sweep closed: its process, ``OUT``, subflows and MLflow runs ended."""

    flow_run_id: str
    name: str
    pid: int
    out: str | None
    subflows: list[str] = field(default_factory=list)
    mlflow_runs: list[str] = field(default_factory=list)


@dataclass
class Sweep:
    """What one :func:`close_dead_runs` found among the unfinished campaign runs."""

    closed: list[ClosedRun] = field(default_factory=list)
    alive: int = 0
    """Runs whose process on this host still runs (left alone)."""
    other_hosts: int = 0
    """Runs of another host (never touched: its processes cannot be seen from here)."""
    unnamed: int = 0
    """Runs naming no process (an older version's, or a worker's not yet started)."""


def _classify(run: Any, host: str) -> str | int:
    """``"alive"``, ``"other_hosts"``, ``"unnamed"``, or the PID of a gone process of ``host``."""
    proc = _process(run)
    if not proc or not proc.rpartition(":")[2].isdigit():
        return "unnamed"
    if proc.rpartition(":")[0] != host:
        return "other_hosts"
    pid = _gone(proc)
    return "alive" if pid is None else pid


def _end_mlflow_runs(flow_run_ids: list[str], tracking_client: Any) -> list[str]:
    """End FAILED the RUNNING MLflow runs these flow runs started, nested runs first."""
    experiments = [e.experiment_id for e in tracking_client.search_experiments()]
    if not experiments:
        return []
    roots = [  # MLflow's filters take no IN for tags: one search per flow run
        run
        for flow_run_id in flow_run_ids
        for run in tracking_client.search_runs(
            experiments,
            filter_string=f"tags.`{FLOW_RUN_TAG}` = '{flow_run_id}' and "
            "attributes.status = 'RUNNING'",
        )
    ]
    ended: list[str] = []
    for root in roots:
        children = tracking_client.search_runs(
            [root.info.experiment_id],
            filter_string=f"tags.mlflow.parentRunId = '{root.info.run_id}' and "
            "attributes.status = 'RUNNING'",
        )
        for run in [*children, root]:
            if run.info.run_id not in ended:
                tracking_client.set_terminated(run.info.run_id, "FAILED")
                ended.append(run.info.run_id)
    return ended


def close_dead_runs(
    logger: Any, tracking_client: Any = None, flow_name: str = CAMPAIGN_FLOW
) -> Sweep:
    """Close every unfinished ``flow_name`` run whose process is on this host and gone.

    Whatever its ``OUT``: the flow run and its unfinished subflows are marked CRASHED, the
    RUNNING MLflow runs they started FAILED (``tracking_client``: an ``MlflowClient``, default
    ``autoseg_tasks.tracking.client()``; an MLflow error is logged and the Prefect close kept).
    Runs of a live process, of another host, or naming no process are counted, not touched.
    Prefect errors propagate (the caller says the sweep failed and tries again later).
    """
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import (
        FlowFilter,
        FlowFilterName,
        FlowRunFilter,
        FlowRunFilterParentFlowRunId,
        FlowRunFilterState,
        FlowRunFilterStateType,
    )
    from prefect.client.schemas.objects import StateType
    from prefect.states import Crashed

    unfinished = FlowRunFilterState(
        type=FlowRunFilterStateType(any_=[StateType.RUNNING, StateType.PENDING])
    )
    sweep, host = Sweep(), socket.gethostname()
    with get_client(sync_client=True) as client:
        runs = client.read_flow_runs(
            flow_filter=FlowFilter(name=FlowFilterName(any_=[flow_name])),
            flow_run_filter=FlowRunFilter(state=unfinished),
            limit=200,
        )
        for run in runs:
            found = _classify(run, host)
            if isinstance(found, str):
                setattr(sweep, found, getattr(sweep, found) + 1)
                continue
            subflows = client.read_flow_runs(
                flow_run_filter=FlowRunFilter(
                    parent_flow_run_id=FlowRunFilterParentFlowRunId(any_=[run.id]),
                    state=unfinished,
                )
            )
            why = f"killed (pid {found}); closed by the dead-run sweep"
            for dead in [run, *subflows]:
                client.set_flow_run_state(dead.id, Crashed(message=why), force=True)
                logger.warning("marked Prefect flow run %s (%s) crashed", dead.id, dead.name)
            out = run.parameters.get("out")
            closed = ClosedRun(str(run.id), run.name, found, str(out) if out else None)
            closed.subflows = [str(s.id) for s in subflows]
            sweep.closed.append(closed)
    for closed in sweep.closed:
        try:
            if tracking_client is None:
                from autoseg_tasks import tracking

                tracking_client = tracking.client()
            ids = [closed.flow_run_id, *closed.subflows]
            closed.mlflow_runs = _end_mlflow_runs(ids, tracking_client)
            for run_id in closed.mlflow_runs:
                logger.warning("marked MLflow run %s of dead pid %s failed", run_id, closed.pid)
        except Exception as exc:  # another tracking server, a deleted experiment: say so, go on
            logger.warning("could not close the MLflow runs of %s: %s", closed.flow_run_id, exc)
    return sweep


def describe(sweep: Sweep) -> list[str]:
    """The lines ``autoseg runs close-dead`` and the ``dead-runs`` log print for a sweep."""
    lines = [
        f"closed flow run {c.flow_run_id} ({c.name}, pid {c.pid} gone, out {c.out}): "
        f"{len(c.subflows)} subflow(s) crashed, MLflow run(s) failed: "
        + (", ".join(c.mlflow_runs) or "none")
        for c in sweep.closed
    ]
    lines.append(
        f"{len(sweep.closed)} dead run(s) of {socket.gethostname()} closed; left alone: "
        f"{sweep.alive} alive, {sweep.unnamed} naming no process, {sweep.other_hosts} of other "
        "hosts (never touched from here)"
    )
    return lines


def sweep_every(every_s: float) -> None:
    """Sweep now, then every ``every_s`` seconds; a sweep that fails is printed and retried.

    What ``autoseg serve`` runs (process ``dead-runs``, log ``HOME/logs/dead-runs.log``).
    """
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    logger = logging.getLogger("autoseg.dead_runs")
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")  # describe() says
    while True:
        try:
            sweep = close_dead_runs(logger)
        except Exception as exc:  # noqa: BLE001 (a sweeper keeps sweeping; the log says why)
            print(f"dead-run sweep failed: {type(exc).__name__}: {exc}", flush=True)
        else:
            if sweep.closed:
                print("\n".join(describe(sweep)), flush=True)
        time.sleep(every_s)


if __name__ == "__main__":  # python -m autoseg_flows.dead_runs [EVERY_S]
    import sys

    from autoseg import settings

    sweep_every(float(sys.argv[1]) if len(sys.argv) > 1 else settings.dead_runs_every_s())
