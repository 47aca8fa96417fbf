"""A campaign run killed before its output folder's lock named it: the next run on that OUT
marks its Prefect flow run CRASHED (flows/dead_runs.py); live or foreign runs are left alone."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def harness():
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=60):
        yield


def _dead_pid() -> int:
    victim = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    return victim.pid


def test_a_run_killed_before_the_lock_is_marked_crashed_by_the_next_run(
    harness, tiny_campaign, tmp_path, monkeypatch
):
    from prefect.client.orchestration import get_client
    from prefect.states import Running

    from autoseg_flows.campaign import campaign_flow
    from autoseg_flows.dead_runs import PROCESS_TAG, process_id

    monkeypatch.setenv("AUTOSEG_HOME", str(tmp_path / "home"))
    out, other = tmp_path / "out", tmp_path / "other"
    host, dead = socket.gethostname(), _dead_pid()
    runs = {  # what a kill -9 before the lock leaves: a RUNNING run naming a gone process
        "killed": (out, f"{host}:{dead}"),
        "alive": (out, f"{host}:{os.getpid()}"),  # still loading its campaign: left alone
        "other out": (other, f"{host}:{dead}"),
        "other host": (out, f"elsewhere.invalid:{dead}"),
        "no pid": (out, None),  # an older version's, or killed before it recorded its process
        # autoseg run's own flow run, killed before the flow's first line: only its tag names it
        "tagged": (out, f"tag {host}:{dead}"),
        "tagged alive": (out, f"tag {host}:{os.getpid()}"),
    }
    ids = {}
    with get_client(sync_client=True) as client:
        for name, (where, pid) in runs.items():
            params = {"campaign": str(tiny_campaign), "out": str(where)}
            tags = [PROCESS_TAG + pid.removeprefix("tag ")] if pid and pid[:4] == "tag " else []
            run = client.create_flow_run(
                campaign_flow, parameters=params, state=Running(), tags=tags
            )
            if pid and not tags:
                client.update_flow_run(run.id, infrastructure_pid=pid)
            ids[name] = run.id

    monkeypatch.chdir(tmp_path)  # OUT given relative, as a deployment run may: recorded resolved
    result = campaign_flow(str(tiny_campaign), "out", refiner="none", batch_size=4, track=False)
    assert result["frames"]["done"] == 4

    with get_client(sync_client=True) as client:
        states = {name: client.read_flow_run(i).state for name, i in ids.items()}
        this = [
            r
            for r in client.read_flow_runs(limit=50)
            if r.id not in ids.values() and r.parameters.get("out") == str(out)
        ]
    for name in ("killed", "tagged"):
        assert states[name].type.value == "CRASHED", name
        assert states[name].message == (
            f"killed (pid {dead}) before it took its output folder's lock"
        )
    assert {
        n: s.type.value for n, s in states.items() if n not in ("killed", "tagged")
    } == dict.fromkeys(("alive", "other out", "other host", "no pid", "tagged alive"), "RUNNING")
    # the run itself recorded its process and its OUT resolved, so the next run (from any
    # working folder) could close it in turn
    assert [(r.state.type.value, r.infrastructure_pid) for r in this] == [
        ("COMPLETED", process_id())
    ]


def test_run_in_this_process_names_the_process_before_the_flow_starts(harness, tmp_path):
    """The flow run :func:`run_in_this_process` runs carries this process's tag before the flow's
    first line (no window where it names none), the flow's parameters resolve as in a call,
    and its result and exceptions are those of calling the flow."""
    from prefect import flow
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowFilter, FlowFilterName
    from prefect.runtime import flow_run

    from autoseg_flows.dead_runs import PROCESS_TAG, process_id, run_in_this_process

    @flow(name="dead-runs-probe")
    def probe(out: str, n: int = 2, fail: bool = False) -> dict:
        with get_client(sync_client=True) as client:
            seen = client.read_flow_run(flow_run.id)  # the flow's first line
        if fail:
            raise ValueError("refused: bad input")
        return {"tags": seen.tags, "pid": seen.infrastructure_pid, "n": n, "out": out}

    result = run_in_this_process(probe, out=str(tmp_path))
    assert result == {
        "tags": [PROCESS_TAG + process_id()],
        "pid": None,
        "n": 2,
        "out": str(tmp_path),
    }
    with pytest.raises(ValueError, match="refused: bad input"):
        run_in_this_process(probe, out=str(tmp_path), fail=True)
    with get_client(sync_client=True) as client:
        runs = client.read_flow_runs(
            flow_filter=FlowFilter(name=FlowFilterName(any_=["dead-runs-probe"]))
        )
    assert sorted(r.state.type.value for r in runs) == ["COMPLETED", "FAILED"]  # one run each


def _plant(client, flow, out, process, trajectory_flow=None):
    """A RUNNING campaign flow run on ``out`` naming ``process`` (``host:pid`` or None), with
    a RUNNING trajectory subflow when ``trajectory_flow`` is given; returns (run id, sub id)."""
    from prefect import task
    from prefect.states import Running

    from autoseg_flows.dead_runs import PROCESS_TAG

    tags = [PROCESS_TAG + process] if process else []
    run = client.create_flow_run(
        flow, parameters={"campaign": "c", "out": str(out)}, state=Running(), tags=tags
    )
    if trajectory_flow is None:
        return str(run.id), None

    @task(name="trajectory-call")
    def call() -> None:
        pass

    task_run = client.create_task_run(call, flow_run_id=run.id, dynamic_key="0")
    sub = client.create_flow_run(
        trajectory_flow, parameters={}, state=Running(), parent_task_run_id=task_run.id
    )
    return str(run.id), str(sub.id)


def test_the_sweep_closes_dead_runs_whatever_their_out_and_only_those(harness, tmp_path):
    """A dead run on an OUT nobody reruns is closed (flow run, subflow, MLflow parent and nested
    run); a live run, another host's, one naming no process and a finished one are not."""
    import logging

    from mlflow.tracking import MlflowClient
    from prefect import flow
    from prefect.client.orchestration import get_client
    from prefect.states import Completed

    from autoseg_flows.dead_runs import FLOW_RUN_TAG, close_dead_runs, describe

    @flow(name="label-campaign")
    def campaign() -> None:
        pass

    @flow(name="label-trajectory")
    def trajectory() -> None:
        pass

    host, dead = socket.gethostname(), _dead_pid()
    before = close_dead_runs(logging.getLogger("test"))  # what other tests of the module left
    tracking = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = tracking.create_experiment("sweep", artifact_location=str(tmp_path / "art"))
    with get_client(sync_client=True) as client:
        killed, sub = _plant(
            client, campaign, tmp_path / "never-again", f"{host}:{dead}", trajectory
        )
        alive, _ = _plant(client, campaign, tmp_path / "a", f"{host}:{os.getpid()}")
        foreign, _ = _plant(client, campaign, tmp_path / "b", f"elsewhere.invalid:{dead}")
        unnamed, _ = _plant(client, campaign, tmp_path / "c", None)
        done, _ = _plant(client, campaign, tmp_path / "d", f"{host}:{dead}")
        client.set_flow_run_state(done, Completed(), force=True)
        mlflow = {}
        for name, flow_run in (("killed", killed), ("alive", alive), ("foreign", foreign)):
            parent = tracking.create_run(exp, tags={FLOW_RUN_TAG: flow_run}).info.run_id
            tags = {"mlflow.parentRunId": parent, FLOW_RUN_TAG: sub if name == "killed" else ""}
            mlflow[name] = (parent, tracking.create_run(exp, tags=tags).info.run_id)

        sweep = close_dead_runs(logging.getLogger("test"), tracking_client=tracking)
        again = close_dead_runs(logging.getLogger("test"), tracking_client=tracking)
        states = {
            name: client.read_flow_run(i).state
            for name, i in [
                ("killed", killed), ("sub", sub), ("alive", alive), ("foreign", foreign),
                ("unnamed", unnamed), ("done", done),
            ]
        }  # fmt: skip
    assert [(c.flow_run_id, c.pid, c.out, c.subflows) for c in sweep.closed] == [
        (killed, dead, str(tmp_path / "never-again"), [sub])
    ]
    assert sorted(sweep.closed[0].mlflow_runs) == sorted(mlflow["killed"])
    counts = (sweep.alive, sweep.other_hosts, sweep.unnamed)
    assert counts == (before.alive + 1, before.other_hosts + 1, before.unnamed + 1)
    assert {n: s.type.value for n, s in states.items()} == {
        "killed": "CRASHED", "sub": "CRASHED", "alive": "RUNNING", "foreign": "RUNNING",
        "unnamed": "RUNNING", "done": "COMPLETED",
    }  # fmt: skip
    assert states["killed"].message == f"killed (pid {dead}); closed by the dead-run sweep"
    statuses = {n: [tracking.get_run(r).info.status for r in ids] for n, ids in mlflow.items()}
    assert statuses == {
        "killed": ["FAILED", "FAILED"], "alive": ["RUNNING", "RUNNING"],
        "foreign": ["RUNNING", "RUNNING"],
    }  # fmt: skip
    assert again.closed == [] and (again.alive, again.other_hosts, again.unnamed) == counts
    lines = describe(sweep)
    assert lines[0].startswith(f"closed flow run {killed} (") and f"pid {dead} gone" in lines[0]
    assert lines[-1] == (
        f"1 dead run(s) of {host} closed; left alone: {counts[0]} alive, {counts[2]} naming no "
        f"process, {counts[1]} of other hosts (never touched from here)"
    )
