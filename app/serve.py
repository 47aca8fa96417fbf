"""``autoseg serve``: the operations stack on one machine, as supervised child processes.

Started in this order, each waited for before the next:

1. the Prefect server (UI + REST API; SQLite database under ``PREFECT_HOME``; behind a Host
   check, :mod:`autoseg_app.prefect_server`);
2. the MLflow tracking server (SQLite backend ``HOME/mlflow.db``, artifacts proxied into
   ``HOME/mlartifacts``; ``--app-name autoseg``: MLflow's app with its assistant panel shut,
   :mod:`autoseg_app.mlflow_ui`; with ``AUTOSEG_SERVE_AUTH``, required off loopback,
   ``--app-name basic-auth``: MLflow's own basic auth, :meth:`Stack.mlflow_server`);
3. the review dashboard (``python -m autoseg_app.dashboard``: campaign runs and per-trajectory
   mIoU, read from the MLflow server);
4. the deployments of ``deployments/prefect.yaml`` (``python -m autoseg_deployments.deploy``: the
   process work pool, the campaign deployment, the scheduled inbox deployment);
5. a process worker for the pool (flow runs log to the MLflow server and link the dashboard);
6. the dead-run sweep (``python -m autoseg_flows.dead_runs``, process ``dead-runs``): at start,
   then every ``dead_runs_every_s``, campaign runs whose process on this host is gone are
   closed (Prefect CRASHED, MLflow FAILED), whatever their ``OUT``.

Every child runs in its own process group, with its output in ``HOME/logs/<name>.log``; stopping
(Ctrl-C, SIGTERM, or leaving the :class:`Stack` context) sends SIGINT to the worker's group
(Prefect workers ignore SIGTERM) and SIGTERM to the servers' groups, escalating to SIGKILL, so
no process outlives the stack. This module only starts programs; it imports neither Prefect nor
MLflow.
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

from autoseg import settings
from autoseg.errors import AutosegError
from autoseg_app import access


@dataclass
class StackConfig:
    """What :class:`Stack` starts.

    Attributes:
        home: state folder: MLflow database and artifacts, Prefect home, logs, inbox, outputs.
        host: interface every server binds (127.0.0.1: this machine only).
        prefect_port: Prefect server port (UI and ``/api``).
        mlflow_port: MLflow server port.
        dashboard_port: review dashboard port.
        pool: the work pool (as in prefect.yaml's ``AUTOSEG_POOL``).
        inbox: folder the scheduled inbox flow scans (default ``HOME/inbox``).
        outputs: where inbox-started campaign runs write (default ``HOME/outputs``).
        inbox_cron: the inbox deployment's schedule, a safety scan (daily by default); scans
            otherwise come from the ``inbox-watch`` process, only when the inbox changed.
        inbox_every_s: how often ``inbox-watch`` checks the inbox (0: no watcher).
        dead_runs_every_s: how often ``dead-runs`` closes killed runs (0: no sweep; default
            ``AUTOSEG_DEAD_RUNS_EVERY_S``, 60).
        worker: start a worker.
        deploy: apply the deployments.
        dashboard: start the review dashboard.
        env: extra environment for every child (e.g. ``PREFECT_WORKER_QUERY_SECONDS``).
        startup_timeout_s: how long a server may take to answer its health check.
    """

    home: Path = field(default_factory=settings.home)
    host: str = "127.0.0.1"
    prefect_port: int = 4200
    mlflow_port: int = 5000
    dashboard_port: int = 8765
    pool: str = settings.DEFAULT_POOL
    inbox: Path | None = None
    outputs: Path | None = None
    inbox_cron: str = settings.DEFAULT_INBOX_CRON
    inbox_every_s: float = 120.0
    dead_runs_every_s: float = field(default_factory=settings.dead_runs_every_s)
    worker: bool = True
    deploy: bool = True
    dashboard: bool = True
    env: dict[str, str] = field(default_factory=dict)
    startup_timeout_s: float = 120.0

    @property
    def prefect_url(self) -> str:
        """The Prefect UI."""
        return f"http://{self.host}:{self.prefect_port}"

    @property
    def ui_origins(self) -> list[str]:
        """Origins the Prefect API accepts cross-origin requests from: its own UI's."""
        origins = [self.prefect_url]
        if self.host in ("127.0.0.1", "localhost"):
            origins += [
                f"http://localhost:{self.prefect_port}",
                f"http://127.0.0.1:{self.prefect_port}",
            ]
        return list(dict.fromkeys(origins))

    @property
    def prefect_api_url(self) -> str:
        """The Prefect REST API (``PREFECT_API_URL``)."""
        return f"{self.prefect_url}/api"

    @property
    def mlflow_host(self) -> str:
        """MLflow's interface: ``host`` (off loopback behind basic auth, as every server)."""
        return self.host

    @property
    def mlflow_url(self) -> str:
        """The MLflow UI and tracking URI."""
        return f"http://{self.mlflow_host}:{self.mlflow_port}"

    @property
    def dashboard_url(self) -> str:
        """The review dashboard."""
        return f"http://{self.host}:{self.dashboard_port}"


def port_free(host: str, port: int) -> bool:
    """Whether nothing listens on ``host:port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex((host, port)) != 0


def free_port(host: str = "127.0.0.1") -> int:
    """A port the OS says is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _bin(name: str) -> str:
    """A console script of this interpreter's environment (``.venv/bin/prefect``)."""
    candidate = Path(sys.executable).parent / name
    return str(candidate) if candidate.exists() else name


class StackError(AutosegError, RuntimeError):
    """A part of the stack did not start; the message names the log to read."""


class Stack:
    """The running stack; use as a context manager (stops everything on exit)."""

    def __init__(self, config: StackConfig) -> None:
        self.config = config
        self.home = Path(config.home).resolve()
        self.logs = self.home / "logs"
        self.procs: dict[str, subprocess.Popen] = {}
        self._handles: list = []

    # -- access ----------------------------------------------------------------------------
    def credentials(self) -> str | None:
        """``$AUTOSEG_SERVE_AUTH`` (required off loopback); raises :class:`StackError`.

        A bind beyond this machine without it is refused before anything starts.
        """
        try:
            auth = access.credentials({**os.environ, **self.config.env})
            access.check_exposure(self.config.host, auth)
        except ValueError as exc:
            raise StackError(str(exc)) from None
        return auth

    # -- environment -----------------------------------------------------------------------
    def environment(self) -> dict[str, str]:
        """The environment every child gets."""
        c = self.config
        env = dict(os.environ)
        env.setdefault("PREFECT_HOME", str(self.home / "prefect"))
        env.update(
            {
                "AUTOSEG_HOME": str(self.home),
                "AUTOSEG_WORKDIR": str(self.home),
                "AUTOSEG_POOL": c.pool,
                "AUTOSEG_INBOX": str(Path(c.inbox or self.home / "inbox").resolve()),
                "AUTOSEG_OUTPUTS": str(Path(c.outputs or self.home / "outputs").resolve()),
                "AUTOSEG_INBOX_CRON": c.inbox_cron,
                "PREFECT_API_URL": c.prefect_api_url,
                "PREFECT_UI_API_URL": c.prefect_api_url,
                "PREFECT_SERVER_API_HOST": c.host,
                "PREFECT_SERVER_API_PORT": str(c.prefect_port),
                "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
                "PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT": "false",
                # the API answers its own UI only: no other site's page may start runs
                "PREFECT_SERVER_API_CORS_ALLOWED_ORIGINS": ",".join(c.ui_origins),
                "PREFECT_SERVER_API_CSRF_PROTECTION_ENABLED": "true",
                "AUTOSEG_PREFECT_UI_URL": c.prefect_url,
                "MLFLOW_TRACKING_URI": c.mlflow_url,
                **({"AUTOSEG_DASHBOARD_URL": c.dashboard_url} if c.dashboard else {}),
                "MLFLOW_DISABLE_TELEMETRY": "true",
                "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false",
                "PYOPENGL_PLATFORM": env.get("PYOPENGL_PLATFORM", "egl"),
                "PYTHONUNBUFFERED": "1",
            }
        )
        env.update(c.env)
        auth = self.credentials()
        if auth:  # basic auth on the Prefect API (server) and in every client of it
            env.update(PREFECT_SERVER_API_AUTH_STRING=auth, PREFECT_API_AUTH_STRING=auth)
            env[access.AUTH_ENV] = auth  # the dashboard's
            user, _, password = auth.partition(":")  # MLflow's clients (flow runs, dashboard)
            env.update(MLFLOW_TRACKING_USERNAME=user, MLFLOW_TRACKING_PASSWORD=password)
        return env

    def mlflow_server(self, env: dict[str, str]) -> tuple[list[str], dict[str, str]]:
        """The MLflow server's command line and environment, given :meth:`environment`'s.

        Without credentials (loopback only): ``--app-name autoseg``, open to this machine.
        With ``AUTOSEG_SERVE_AUTH=user:password``: ``--app-name basic-auth``, MLflow's own
        authentication, its admin ``user`` with ``password``; every request but ``/health``
        and static files wants them (401 otherwise). Its user store ``HOME/mlflow-auth.db`` is
        made afresh at each start (MLflow sets an admin's password only when it creates the
        user, so a changed password would otherwise be ignored). Off loopback, MLflow's Host
        check answers the names :func:`autoseg_app.access.allowed_hosts` lists.
        """
        c = self.config
        argv = [
            _bin("mlflow"), "server", "--host", c.mlflow_host, "--port", str(c.mlflow_port),
            "--workers", "1", "--backend-store-uri", f"sqlite:///{self.home / 'mlflow.db'}",
            "--artifacts-destination", (self.home / "mlartifacts").as_uri(),
        ]  # fmt: skip
        if not access.is_loopback(c.mlflow_host):
            names = access.allowed_hosts(c.mlflow_host, env)
            hosts = [h if ":" not in h else f"[{h}]" for h in names]
            argv += ["--allowed-hosts", ",".join([*hosts, *(f"{h}:*" for h in hosts)])]
        auth = env.get(access.AUTH_ENV)
        if not auth:
            return [*argv, "--app-name", "autoseg"], env
        user, _, password = auth.partition(":")
        store = self.home / "mlflow-auth.db"
        store.unlink(missing_ok=True)
        config = self.home / "mlflow-auth.ini"
        config.write_text(
            "[mlflow]\n"
            "default_permission = NO_PERMISSIONS\n"
            f"database_uri = sqlite:///{store}\n"
            "authorization_function = mlflow.server.auth:authenticate_request_basic_auth\n"
        )
        server_env = {
            **env,
            "MLFLOW_FLASK_SERVER_SECRET_KEY": secrets.token_hex(32),  # its CSRF key, per start
            "MLFLOW_AUTH_CONFIG_PATH": str(config),
            "MLFLOW_AUTH_ADMIN_USERNAME": user,
            "MLFLOW_AUTH_ADMIN_PASSWORD": password,
        }
        return [*argv, "--app-name", "basic-auth"], server_env

    # -- processes -------------------------------------------------------------------------
    def _spawn(self, name: str, argv: list[str], env: dict[str, str]) -> subprocess.Popen:
        self.logs.mkdir(parents=True, exist_ok=True)
        log = open(self.logs / f"{name}.log", "ab")  # noqa: SIM115 (closed in stop)
        self._handles.append(log)
        proc = subprocess.Popen(
            argv,
            env=env,
            cwd=self.home,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.procs[name] = proc
        return proc

    def _wait_http(self, name: str, url: str) -> None:
        deadline = time.monotonic() + self.config.startup_timeout_s
        proc = self.procs[name]
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise StackError(
                    f"{name} exited with {proc.returncode} while starting; see "
                    f"{self.logs / (name + '.log')}"
                )
            try:
                with urllib.request.urlopen(url, timeout=2) as r:  # noqa: S310 (local URL)
                    if r.status == 200:
                        return
            except (urllib.error.URLError, OSError):
                pass
            time.sleep(0.5)
        raise StackError(
            f"{name} did not answer {url} within {self.config.startup_timeout_s:.0f} s; "
            f"see {self.logs / (name + '.log')}"
        )

    def start(self) -> Stack:
        """Start everything (see the module docstring); raises :class:`StackError`."""
        c = self.config
        self.credentials()  # refuses a bind beyond this machine without credentials
        ports = [(c.prefect_port, "Prefect"), (c.mlflow_port, "MLflow")]
        if c.dashboard:
            ports.append((c.dashboard_port, "dashboard"))
        for port, what in ports:
            if not port_free(c.host, port):
                raise StackError(
                    f"port {c.host}:{port} for the {what} server is in use; stop what "
                    f"listens there or choose another port (autoseg serve --help)"
                )
        env = self.environment()
        (self.home / "mlartifacts").mkdir(parents=True, exist_ok=True)
        Path(env["AUTOSEG_INBOX"]).mkdir(parents=True, exist_ok=True)
        Path(env["AUTOSEG_OUTPUTS"]).mkdir(parents=True, exist_ok=True)
        try:
            self._spawn(
                "prefect-server",
                [  # `prefect server start`'s app behind a Host check
                    sys.executable,
                    "-m",
                    "autoseg_app.prefect_server",
                    "--host",
                    c.host,
                    "--port",
                    str(c.prefect_port),
                ],
                env,
            )
            self._spawn("mlflow-server", *self.mlflow_server(env))
            self._wait_http("prefect-server", f"{c.prefect_api_url}/health")
            self._wait_http("mlflow-server", f"{c.mlflow_url}/health")
            if c.dashboard:
                self._spawn(
                    "dashboard",
                    [
                        sys.executable,
                        "-m",
                        "autoseg_app.dashboard",
                        "--host",
                        c.host,
                        "--port",
                        str(c.dashboard_port),
                        "--tracking-uri",
                        c.mlflow_url,
                        "--prefect-url",
                        c.prefect_url,
                    ],
                    env,
                )
                self._wait_http("dashboard", f"{c.dashboard_url}/health")
            if c.deploy:
                done = subprocess.run(
                    [sys.executable, "-m", "autoseg_deployments.deploy"],
                    env=env,
                    cwd=self.home,
                    capture_output=True,
                    text=True,
                    timeout=300,
                )
                (self.logs / "deploy.log").write_text(done.stdout + done.stderr)
                if done.returncode != 0:
                    raise StackError(
                        f"deploying failed ({done.returncode}):\n{done.stderr[-3000:]}"
                    )
            self._spawn_watchers(env)
            if c.worker:
                self._spawn(
                    "worker",
                    [
                        _bin("prefect"),
                        "worker",
                        "start",
                        "--pool",
                        c.pool,
                        "--type",
                        "process",
                        "--name",
                        f"autoseg-{socket.gethostname()}",
                    ],
                    env,
                )
        except BaseException:
            self.stop()
            raise
        return self

    def _spawn_watchers(self, env: dict[str, str]) -> None:
        """The inbox watcher and the dead-run sweep (each off at an interval of 0)."""
        c = self.config
        if c.deploy and c.inbox_every_s > 0:  # scans only when the inbox changed
            watch = ["-m", "autoseg_flows.inbox", env["AUTOSEG_INBOX"], str(c.inbox_every_s)]
            self._spawn("inbox-watch", [sys.executable, *watch], env)
        if c.dead_runs_every_s > 0:  # sweeps at once, then every dead_runs_every_s
            sweep = ["-m", "autoseg_flows.dead_runs", str(c.dead_runs_every_s)]
            self._spawn("dead-runs", [sys.executable, *sweep], env)

    def stop(self, timeout_s: float = 20.0) -> None:
        """Stop every child (worker first) and wait for it; nothing is left running."""
        order: list[str] = [
            n
            for n in ("inbox-watch", "worker", "dashboard", "mlflow-server", "prefect-server")
            if n in self.procs
        ]
        order += [n for n in self.procs if n not in order]
        for name in order:
            proc = self.procs[name]
            first = signal.SIGINT if name == "worker" else signal.SIGTERM
            _stop_group(proc, first, timeout_s)
        self.procs.clear()
        for h in self._handles:
            h.close()
        self._handles.clear()

    def alive(self) -> dict[str, int | None]:
        """Each child's exit code (None while it runs)."""
        return {n: p.poll() for n, p in self.procs.items()}

    def urls(self) -> dict[str, str]:
        """Where to look."""
        c = self.config
        urls = {"Dashboard": c.dashboard_url} if c.dashboard else {}
        urls.update(
            {
                "Prefect UI": c.prefect_url,
                "Prefect API": c.prefect_api_url,
                "MLflow UI": c.mlflow_url,
            }
        )
        return urls

    def __enter__(self) -> Stack:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stop_group(proc: subprocess.Popen, first: int, timeout_s: float) -> None:
    """Signal a child's process group, then again, then SIGKILL; reap the child."""
    steps = [first, first, signal.SIGKILL] if first == signal.SIGINT else [first, signal.SIGKILL]
    for i, sig in enumerate(steps):
        _signal_group(proc, sig)
        deadline = time.monotonic() + (timeout_s if i == 0 else 5.0)
        while time.monotonic() < deadline:
            if proc.poll() is not None and not _group_alive(proc.pid):
                return
            time.sleep(0.2)
    proc.wait(timeout=5)


def serve(config: StackConfig, echo=print) -> None:  # noqa: ANN001 (a print-like callable)
    """Start the stack, print its URLs, run until Ctrl-C / SIGTERM or a child dies, stop it."""
    stop = threading.Event()

    def handler(signum, frame):  # noqa: ANN001, ARG001
        stop.set()

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    stack = Stack(config)
    stack.credentials()  # a refused bind is one error line, before anything starts
    try:
        echo(f"starting the autoseg stack in {stack.home} (logs: {stack.logs}) ...")
        stack.start()
        env = stack.environment()
        for name, url in stack.urls().items():
            echo(f"{name + ':':<13} {url}")
        every = f"checked every {config.inbox_every_s:g} s, scanned when changed"
        echo(f"{'inbox:':<13} {env['AUTOSEG_INBOX']}  ({every}; '{config.inbox_cron}' UTC)")
        echo(f"{'outputs:':<13} {env['AUTOSEG_OUTPUTS']}")
        if config.dead_runs_every_s > 0:
            echo(
                f"{'dead runs:':<13} closed at start and every {config.dead_runs_every_s:g} s"
                f" (this host's runs only; {stack.logs / 'dead-runs.log'})"
            )
        echo("Press Ctrl-C to stop.")
        while not stop.wait(1.0):
            dead = {n: rc for n, rc in stack.alive().items() if rc is not None}
            if dead:
                echo(
                    "stopping: "
                    + ", ".join(f"{n} exited with {rc}" for n, rc in dead.items())
                    + f"; see {stack.logs}"
                )
                break
    finally:
        echo("stopping ...")
        stack.stop()
        for s, h in previous.items():
            signal.signal(s, h)
        echo("stopped.")


_REAPER = """
import os, signal, sys, time
parent, child = int(sys.argv[1]), int(sys.argv[2])

def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

while alive(parent) and alive(child):
    time.sleep(0.5)
if alive(child):
    os.kill(child, signal.SIGTERM)
    for _ in range(20):
        time.sleep(0.25)
        if not alive(child):
            break
    else:
        os.kill(child, signal.SIGKILL)
"""


def stop_with_parent(child_pid: int, parent_pid: int | None = None) -> subprocess.Popen:
    """Stop ``child_pid`` (SIGTERM, then SIGKILL after 5 s) when ``parent_pid`` dies.

    For a server a process starts and must not outlive it even when it is killed with
    ``kill -9`` (no handler of the parent runs then): e.g. the embedded Prefect server of
    ``autoseg run``. A small watcher process (its own session, so a Ctrl-C to the parent's group
    does not stop it first) polls both every 0.5 s and exits with either.

    Returns:
        The watcher process.
    """
    parent = os.getpid() if parent_pid is None else parent_pid
    return subprocess.Popen(
        [sys.executable, "-c", _REAPER, str(parent), str(child_pid)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
