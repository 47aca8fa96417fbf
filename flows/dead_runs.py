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
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

#: the tag naming the process of a flow run :func:`run_in_this_process` created
PROCESS_TAG = "autoseg.process:"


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
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return int(pid)
    except PermissionError:  # alive, another user's
        return None
    return None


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
