"""Issue 12: a run killed on an OUT nobody reruns stayed RUNNING forever in Prefect and MLflow.

On the real stack of ``autoseg serve`` (Prefect and MLflow servers), its ``dead-runs`` process
closes such a run within its interval, and ``autoseg runs close-dead`` does so on demand and
prints what it closed; a live run and another host's are left RUNNING throughout.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autoseg_app.serve import Stack, StackConfig, _stop_group, free_port

pytestmark = pytest.mark.slow


def _dead_pid() -> int:
    victim = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    return victim.pid


def _plant(client, tracking, exp, out, process):
    """A RUNNING campaign flow run on ``out`` tagged with ``process``, and the RUNNING MLflow
    run (with a nested one) it started; returns (flow run id, [mlflow run ids])."""
    from prefect.states import Running

    from autoseg_flows.campaign import campaign_flow
    from autoseg_flows.dead_runs import FLOW_RUN_TAG, PROCESS_TAG

    run = client.create_flow_run(
        campaign_flow,
        parameters={"campaign": "c", "out": str(out)},
        state=Running(),
        tags=[PROCESS_TAG + process],
    )
    parent = tracking.create_run(exp, tags={FLOW_RUN_TAG: str(run.id)}).info.run_id
    child = tracking.create_run(exp, tags={"mlflow.parentRunId": parent}).info.run_id
    return str(run.id), [parent, child]


def _wait_state(client, flow_run_id, want, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        state = client.read_flow_run(flow_run_id).state
        if state.type.value == want:
            return state
        time.sleep(0.5)
    return client.read_flow_run(flow_run_id).state


def test_serve_sweeps_dead_runs_and_the_cli_closes_them_on_demand(tmp_path):
    from mlflow.tracking import MlflowClient
    from prefect.client.orchestration import get_client
    from prefect.settings import PREFECT_API_URL, temporary_settings

    config = StackConfig(
        home=tmp_path,
        prefect_port=free_port(),
        mlflow_port=free_port(),
        worker=False,
        deploy=False,
        dashboard=False,
        dead_runs_every_s=1.0,
        env={"PREFECT_HOME": str(tmp_path / "prefect")},
    )
    host, dead = socket.gethostname(), _dead_pid()
    stack = Stack(config).start()
    try:
        assert "dead-runs" in stack.procs
        tracking = MlflowClient(config.mlflow_url)
        exp = tracking.create_experiment("sweep")
        with temporary_settings(updates={PREFECT_API_URL: config.prefect_api_url}):
            with get_client(sync_client=True) as client:
                alive, alive_ml = _plant(
                    client, tracking, exp, tmp_path / "a", f"{host}:{os.getpid()}"
                )
                foreign, foreign_ml = _plant(
                    client, tracking, exp, tmp_path / "b", f"elsewhere.invalid:{dead}"
                )
                # serve's sweep: an OUT nobody reruns
                swept, swept_ml = _plant(
                    client, tracking, exp, tmp_path / "gone1", f"{host}:{dead}"
                )
                state = _wait_state(client, swept, "CRASHED")
                assert state.type.value == "CRASHED"
                assert state.message == f"killed (pid {dead}); closed by the dead-run sweep"
                deadline = time.monotonic() + 30  # MLflow is closed right after Prefect
                while time.monotonic() < deadline and (
                    tracking.get_run(swept_ml[0]).info.status == "RUNNING"
                ):
                    time.sleep(0.5)
                assert [tracking.get_run(r).info.status for r in swept_ml] == ["FAILED"] * 2
                log = (stack.logs / "dead-runs.log").read_text()
                assert f"closed flow run {swept} " in log, log

                # on demand: the sweeper stopped, so only the command can close this one
                _stop_group(stack.procs.pop("dead-runs"), signal.SIGTERM, 20.0)
                later, later_ml = _plant(
                    client, tracking, exp, tmp_path / "gone2", f"{host}:{dead}"
                )
                env = stack.environment()
                res = subprocess.run(
                    [str(Path(sys.executable).with_name("autoseg")), "runs", "close-dead"],
                    env=env, capture_output=True, text=True, timeout=300, check=False,
                )  # fmt: skip
                assert res.returncode == 0, res.stderr
                lines = res.stdout.strip().splitlines()
                assert len(lines) == 2, res.stdout
                assert lines[0].startswith(f"closed flow run {later} (")
                assert f"pid {dead} gone, out {tmp_path / 'gone2'}" in lines[0]
                assert all(r in lines[0] for r in later_ml)
                assert lines[1] == (
                    f"1 dead run(s) of {host} closed; left alone: 1 alive, 0 naming no "
                    "process, 1 of other hosts (never touched from here)"
                )
                states = {
                    n: client.read_flow_run(i).state.type.value
                    for n, i in (("later", later), ("alive", alive), ("foreign", foreign))
                }
        assert states == {"later": "CRASHED", "alive": "RUNNING", "foreign": "RUNNING"}
        statuses = {
            n: [tracking.get_run(r).info.status for r in ids]
            for n, ids in (("later", later_ml), ("alive", alive_ml), ("foreign", foreign_ml))
        }
        assert statuses == {
            "later": ["FAILED", "FAILED"], "alive": ["RUNNING"] * 2, "foreign": ["RUNNING"] * 2,
        }  # fmt: skip
    finally:
        stack.stop()
