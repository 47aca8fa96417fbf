"""What ``autoseg serve``'s dead-run sweep (process ``dead-runs``) costs, one run.

    .venv/bin/python bench/bench_dead_run_sweep.py            # --every 5 --dead 20

Starts the serve stack's Prefect and MLflow servers and the sweeper (no worker, deployments or
dashboard) in a temporary home, sweeping every ``--every`` seconds; prints the sweeper's CPU
seconds and RSS after its start-up and first sweep, its CPU per sweep with nothing to close,
then plants ``--dead`` RUNNING campaign flow runs of a killed process (each with an MLflow run
and a nested one) and prints how long until all are CRASHED / FAILED and the CPU that took.
Prints the load average (the machine is shared: judge noise).
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from autoseg_app.serve import Stack, StackConfig, free_port


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _dead_pid() -> int:
    victim = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    return victim.pid


def _plant(stack: Stack, n: int) -> tuple[list[str], list[str]]:
    from mlflow.tracking import MlflowClient
    from prefect.client.orchestration import get_client
    from prefect.settings import PREFECT_API_URL, temporary_settings
    from prefect.states import Running

    from autoseg_flows.campaign import campaign_flow
    from autoseg_flows.dead_runs import FLOW_RUN_TAG, PROCESS_TAG

    tracking = MlflowClient(stack.config.mlflow_url)
    exp = tracking.create_experiment("bench-dead-runs")
    process = f"{socket.gethostname()}:{_dead_pid()}"
    flow_runs, mlflow_runs = [], []
    with temporary_settings(updates={PREFECT_API_URL: stack.config.prefect_api_url}):
        with get_client(sync_client=True) as client:
            for i in range(n):
                run = client.create_flow_run(
                    campaign_flow,
                    parameters={"campaign": "c", "out": f"/nowhere/out{i}"},
                    state=Running(),
                    tags=[PROCESS_TAG + process],
                )
                parent = tracking.create_run(exp, tags={FLOW_RUN_TAG: str(run.id)}).info.run_id
                child = tracking.create_run(exp, tags={"mlflow.parentRunId": parent})
                flow_runs.append(str(run.id))
                mlflow_runs += [parent, child.info.run_id]
    return flow_runs, mlflow_runs


def _all_closed(stack: Stack, mlflow_runs: list[str]) -> bool:
    from mlflow.tracking import MlflowClient

    tracking = MlflowClient(stack.config.mlflow_url)
    return all(tracking.get_run(r).info.status == "FAILED" for r in mlflow_runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--every", type=float, default=5.0, help="seconds between sweeps")
    parser.add_argument("--dead", type=int, default=20, help="dead runs to plant")
    args = parser.parse_args()
    os.environ["MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT"] = "true"
    with tempfile.TemporaryDirectory(prefix="bench-dead-runs-") as tmp:
        _bench(Path(tmp), args.every, args.dead)


def _bench(home: Path, every: float, dead: int) -> None:
    config = StackConfig(
        home=home,
        prefect_port=free_port(),
        mlflow_port=free_port(),
        worker=False,
        deploy=False,
        dashboard=False,
        dead_runs_every_s=every,
        env={"PREFECT_HOME": str(home / "prefect")},
    )
    with Stack(config) as stack:
        pid = stack.procs["dead-runs"].pid
        time.sleep(max(20.0, 2 * every))
        c0, t0 = _cpu_s(pid), time.monotonic()
        print(f"sweeper after start-up and first sweep: {c0:.2f} s CPU, {_rss_mb(pid):.0f} MB RSS")
        time.sleep(6 * every)
        c1, t1 = _cpu_s(pid), time.monotonic()
        sweeps = (t1 - t0) / every
        print(f"idle: {(c1 - c0) / sweeps * 1000:.0f} ms CPU per sweep ({sweeps:.0f} sweeps)")
        _, mlflow_runs = _plant(stack, dead)
        planted, c2 = time.monotonic(), _cpu_s(pid)
        while not _all_closed(stack, mlflow_runs) and time.monotonic() - planted < 300:
            time.sleep(0.5)
        took, cpu = time.monotonic() - planted, _cpu_s(pid) - c2
        closed = _all_closed(stack, mlflow_runs)
        print(
            f"{dead} dead runs ({len(mlflow_runs)} MLflow runs): "
            f"{'all closed' if closed else 'NOT all closed'} {took:.1f} s after planting "
            f"(interval {every:g} s), {cpu:.2f} s CPU, {_rss_mb(pid):.0f} MB RSS"
        )
        print(f"load average: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
