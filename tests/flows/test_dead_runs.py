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
