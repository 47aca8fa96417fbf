"""Who may talk to ``autoseg serve``'s servers (issue 12 item 4): real servers, real requests.

A bind beyond this machine is refused without ``AUTOSEG_SERVE_AUTH``; with it the Prefect API
and the dashboard answer 401 without the credentials and 200 with them (health probes stay
open), Prefect's clients (here the ``prefect`` CLI with the stack's environment) authenticate,
and both answer only the Host names they are reached by (400 for ``Host: evil.example``).
"""

from __future__ import annotations

import base64
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from autoseg_app import access
from autoseg_app.serve import Stack, StackConfig, StackError, _bin, free_port

AUTH = "reviewer:s3cret-Pa55-w0rd"  # MLflow wants 12 characters or more


def _get(url: str, headers: dict[str, str] | None = None) -> int:
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def _basic(auth: str) -> dict[str, str]:
    return {"Authorization": "Basic " + base64.b64encode(auth.encode()).decode()}


def _wait(url: str, proc: subprocess.Popen, log: Path, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"exited {proc.returncode}: {log.read_text()[-2000:]}")
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.3)
    proc.kill()
    pytest.fail(f"{url} did not answer: {log.read_text()[-2000:]}")


@pytest.mark.parametrize(
    ("host", "local"),
    [("127.0.0.1", True), ("127.0.0.2", True), ("::1", True), ("localhost", True),
     ("0.0.0.0", False), ("::", False), ("10.0.0.5", False), ("labels.example.org", False)],
)  # fmt: skip
def test_only_loopback_binds_count_as_local(host, local):
    assert access.is_loopback(host) is local


def test_a_bind_beyond_this_machine_is_refused_without_credentials(tmp_path, monkeypatch):
    monkeypatch.delenv(access.AUTH_ENV, raising=False)
    stack = Stack(StackConfig(home=tmp_path, host="0.0.0.0"))
    with pytest.raises(StackError, match=f"set {access.AUTH_ENV}=user:password"):
        stack.start()
    assert stack.procs == {} and not (tmp_path / "logs").exists()  # nothing started
    monkeypatch.setenv(access.AUTH_ENV, "no-colon")
    with pytest.raises(StackError, match="must be user:password"):
        stack.start()
    monkeypatch.setenv(access.AUTH_ENV, "reviewer:short-pw")  # MLflow would refuse it
    with pytest.raises(StackError, match="at least 12 characters"):
        stack.start()
    monkeypatch.setenv(access.AUTH_ENV, AUTH)  # the control: with credentials it would start
    env = stack.environment()
    assert env["PREFECT_SERVER_API_AUTH_STRING"] == env["PREFECT_API_AUTH_STRING"] == AUTH
    assert (env["MLFLOW_TRACKING_USERNAME"], env["MLFLOW_TRACKING_PASSWORD"]) == tuple(
        AUTH.split(":")
    )
    argv, server_env = stack.mlflow_server(env)  # MLflow on the bind too, behind its basic auth
    assert argv[argv.index("--host") + 1] == "0.0.0.0"
    assert argv[argv.index("--app-name") + 1] == "basic-auth"
    assert f"{socket.gethostname()}:*" in argv[argv.index("--allowed-hosts") + 1].split(",")
    assert server_env["MLFLOW_AUTH_ADMIN_PASSWORD"] == AUTH.split(":")[1]
    assert "MLFLOW_AUTH_ADMIN_PASSWORD" not in env  # the server's alone


def test_mlflow_on_loopback_without_credentials_stays_open_with_the_panel_shut(
    tmp_path, monkeypatch
):
    monkeypatch.delenv(access.AUTH_ENV, raising=False)
    stack = Stack(StackConfig(home=tmp_path))
    argv, server_env = stack.mlflow_server(stack.environment())
    assert argv[argv.index("--app-name") + 1] == "autoseg" and "--allowed-hosts" not in argv
    assert not any(k.startswith("MLFLOW_AUTH") for k in server_env)


def test_autoseg_serve_on_0_0_0_0_without_credentials_says_which_variable_to_set(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != access.AUTH_ENV}
    res = subprocess.run(
        [str(Path(sys.executable).with_name("autoseg")), "serve", "--host", "0.0.0.0",
         "--home", str(tmp_path)],
        env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    lines = (res.stdout + res.stderr).strip().splitlines()
    assert res.returncode != 0 and len(lines) == 1, lines
    assert f"set {access.AUTH_ENV}=user:password" in lines[0]


@pytest.mark.slow
def test_prefect_api_checks_host_and_credentials_and_its_clients_send_them(tmp_path, monkeypatch):
    monkeypatch.setenv(access.AUTH_ENV, AUTH)
    config = StackConfig(home=tmp_path, prefect_port=free_port())
    env = Stack(config).environment()
    env["PREFECT_HOME"] = str(tmp_path / "prefect")
    log = tmp_path / "prefect.log"
    with log.open("wb") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "autoseg_app.prefect_server", "--host", "127.0.0.1",
             "--port", str(config.prefect_port)],
            env=env, stdout=fh, stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            api = config.prefect_api_url
            _wait(f"{api}/health", proc, log)
            assert _get(f"{api}/health") == 200  # probes stay open
            assert _get(f"{api}/health", {"Host": "evil.example"}) == 400  # DNS rebinding
            assert _get(f"{api}/health", {"Host": f"localhost:{config.prefect_port}"}) == 200
            assert _get(f"{api}/admin/version") == 401
            assert _get(f"{api}/admin/version", _basic("reviewer:wrong")) == 401
            assert _get(f"{api}/admin/version", _basic(AUTH)) == 200
            ls = [_bin("prefect"), "work-pool", "ls"]
            ok = subprocess.run(ls, env=env, capture_output=True, text=True, timeout=120)
            assert ok.returncode == 0, ok.stdout + ok.stderr  # the CLI sends the env's string
            bare = {k: v for k, v in env.items() if k != "PREFECT_API_AUTH_STRING"}
            refused = subprocess.run(ls, env=bare, capture_output=True, text=True, timeout=120)
            assert refused.returncode != 0 and "401" in refused.stdout + refused.stderr
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def _post(url: str, body: dict, headers: dict[str, str] | None = None) -> int:
    data = json.dumps(body).encode()
    req = urllib.request.Request(
        url, data=data, headers={"Content-Type": "application/json", **(headers or {})}
    )
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


#: what a flow run does with MLflow: an experiment, a run, a metric, read back
_LOG_A_RUN = """
import mlflow
client = mlflow.MlflowClient()
exp = client.create_experiment("auth-check")
run = client.create_run(exp)
client.log_metric(run.info.run_id, "miou", 0.5)
client.set_terminated(run.info.run_id)
print("logged", client.get_run(run.info.run_id).data.metrics["miou"])
"""


@pytest.mark.slow
def test_mlflow_server_wants_credentials_and_its_clients_send_them(tmp_path, monkeypatch):
    """With ``AUTOSEG_SERVE_AUTH`` the stack's MLflow runs MLflow's basic-auth app: every API
    call and the UI without the right credentials get 401 (``/health`` stays open), with them
    200; a client with the stack's environment logs a run, the same client without fails."""
    monkeypatch.setenv(access.AUTH_ENV, AUTH)
    config = StackConfig(home=tmp_path, mlflow_port=free_port())
    stack = Stack(config)
    env = stack.environment()
    argv, server_env = stack.mlflow_server(env)
    (tmp_path / "mlartifacts").mkdir()
    log = tmp_path / "mlflow.log"
    with log.open("wb") as fh:
        proc = subprocess.Popen(
            argv, env=server_env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True
        )
        try:
            url = config.mlflow_url
            _wait(f"{url}/health", proc, log, timeout=240)
            api = f"{url}/api/2.0/mlflow"
            search = f"{api}/experiments/search?max_results=5"
            assert _get(f"{url}/health") == 200  # probes stay open
            assert _get(search) == 401
            assert _get(search, _basic("reviewer:wrong-password")) == 401
            assert _get(search, _basic(AUTH)) == 200
            assert _get(f"{url}/") == 401  # the UI asks too
            assert _post(f"{api}/experiments/create", {"name": "intruder"}) == 401
            new_user = {"username": "intruder", "password": "intruder-pass-1"}
            assert _post(f"{api}/users/create", new_user) == 401  # no sign-up
            assert _post(f"{api}/experiments/create", {"name": "ok"}, _basic(AUTH)) == 200
            run = [sys.executable, "-c", _LOG_A_RUN]
            ok = subprocess.run(run, env=env, capture_output=True, text=True, timeout=180)
            assert ok.returncode == 0 and "logged 0.5" in ok.stdout, ok.stdout + ok.stderr
            bare = {k: v for k, v in env.items() if not k.startswith("MLFLOW_TRACKING_")}
            bare["MLFLOW_TRACKING_URI"] = url
            refused = subprocess.run(run, env=bare, capture_output=True, text=True, timeout=180)
            assert refused.returncode != 0 and "401" in refused.stdout + refused.stderr
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=30)


@pytest.mark.slow
def test_dashboard_checks_host_and_credentials(tmp_path):
    db = f"sqlite:///{tmp_path / 'mlflow.db'}"
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    base = {k: v for k, v in os.environ.items() if k != access.AUTH_ENV}
    cmd = [sys.executable, "-m", "autoseg_app.dashboard", "--host", "127.0.0.1",
           "--port", str(port), "--tracking-uri", db]  # fmt: skip
    log = tmp_path / "dashboard.log"
    for auth in (None, AUTH):  # the control first: on loopback without credentials, no 401
        env = dict(base, **({access.AUTH_ENV: auth} if auth else {}))
        with log.open("wb") as fh:
            proc = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
            try:
                _wait(f"{url}/health", proc, log)
                assert _get(f"{url}/health") == 200
                assert _get(f"{url}/", {"Host": "evil.example"}) == 400  # DNS rebinding
                assert _get(f"{url}/", {"Host": f"localhost:{port}", **_basic(AUTH)}) == 200
                assert _get(f"{url}/") == (401 if auth else 200)
                assert _get(f"{url}/", _basic("reviewer:wrong")) == (401 if auth else 200)
            finally:
                proc.terminate()
                proc.wait(timeout=30)
    exposed = subprocess.run(
        [*cmd[:4], "0.0.0.0", *cmd[5:]], env=base, capture_output=True, text=True, timeout=60
    )
    assert exposed.returncode != 0 and f"set {access.AUTH_ENV}" in exposed.stderr
