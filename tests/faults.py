"""Fault injection for real runs: a faulty proxy, a small real filesystem, kill -9, and what
"byte-identical" means. Used by tests/e2e/test_fault_injection.py and bench/bench_hostile.py.

* :class:`FaultProxy`: an HTTP reverse proxy on 127.0.0.1 in front of a real server (the suite's
  stac-fastapi-pgstac), which answers bursts of 503 / 429 and goes down for a while (listening
  socket closed, open connections cut: clients see refused connections, as when the API dies);
  it counts what it forwarded and what it injected.
* :func:`tmpfs`: a real tmpfs of a given size (root only), unmounted on exit.
* :func:`output_digest`: the comparison of two output folders: every file's bytes, except the
  fields that measure the run rather than its result (see its docstring).
* :func:`autoseg_command`, :func:`kill_and_rerun`: ``autoseg run`` in a subprocess, killed with
  SIGKILL at a chosen moment of its work, then rerun to completion.
"""

from __future__ import annotations

import contextlib
import hashlib
import http.client
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlparse

# -- a faulty proxy ----------------------------------------------------------------------------


class _ProxyHandler(BaseHTTPRequestHandler):
    server: _ProxyServer  # type: ignore[assignment]
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 - quiet
        pass

    def setup(self) -> None:
        super().setup()
        self.server.proxy._connections.add(self.connection)

    def finish(self) -> None:
        self.server.proxy._connections.discard(self.connection)
        with contextlib.suppress(OSError):
            super().finish()

    def _answer(self, status: int, body: bytes, headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _dispatch(self) -> None:
        proxy = self.server.proxy
        n = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(n) if n else None
        action = proxy._next_action(self.command, self.path)
        if action == "die":  # the API dies under this request: no answer, the socket closes
            self.close_connection = True
            with contextlib.suppress(OSError):
                self.connection.shutdown(socket.SHUT_RDWR)
            return
        if isinstance(action, tuple):
            status, retry_after = action
            headers = {"Content-Type": "text/plain"}
            if retry_after is not None:
                headers["Retry-After"] = str(retry_after)
            self._answer(status, f"injected fault {status}".encode(), headers)
            return
        up = urlparse(proxy.upstream)
        # Host is kept: the API writes its links (search, next page) from it, so they name us
        headers = {
            k: v for k, v in self.headers.items() if k.lower() not in ("connection", "keep-alive")
        }
        try:
            conn = http.client.HTTPConnection(up.hostname, up.port, timeout=60)
            conn.request(self.command, self.path, body=body, headers=headers)
            resp = conn.getresponse()
            data = resp.read()
            conn.close()
        except OSError as e:
            self._answer(502, f"upstream error: {e}".encode())
            return
        proxy._record(self.command, self.path, resp.status)
        skip = ("transfer-encoding", "connection", "content-length", "keep-alive")
        self._answer(
            resp.status, data, {k: v for k, v in resp.getheaders() if k.lower() not in skip}
        )

    do_GET = do_HEAD = do_POST = _dispatch  # noqa: N815


class _ProxyServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, port: int, proxy: FaultProxy) -> None:
        self.proxy = proxy
        super().__init__(("127.0.0.1", port), _ProxyHandler)


@dataclass
class ProxyStats:
    """What a :class:`FaultProxy` did: requests forwarded, faults injected, outages."""

    forwarded: int = 0
    injected: dict[int, int] = field(default_factory=dict)
    died_under_request: int = 0
    outages: list[float] = field(default_factory=list)
    log: list[tuple[float, str, str, int | str]] = field(default_factory=list)


class FaultProxy:
    """A reverse proxy on 127.0.0.1 that injects faults in front of ``upstream``.

    Faults (armed from the test, or from the request count):

    * :meth:`burst`: the next ``n`` requests (whose path contains ``match``) are answered with
      ``status`` (``Retry-After`` added when given), not forwarded;
    * :meth:`outage`: the proxy stops listening for ``seconds`` and cuts every open connection
      (clients get *connection refused*, keep-alive connections break), then listens again on
      the same port; :meth:`outage_at` starts one when the ``k``-th request arrives, which dies
      unanswered.

    Args:
        upstream: the real server's root URL.
    """

    def __init__(self, upstream: str) -> None:
        self.upstream = upstream.rstrip("/")
        self.stats = ProxyStats()
        self._lock = threading.Lock()
        self._connections: set[socket.socket] = set()
        self._bursts: list[list] = []  # [remaining, status, retry_after, match]
        self._outage_at: list | None = None  # [requests left, seconds, match]
        self._seen = 0
        self._server: _ProxyServer | None = None
        self._up = threading.Event()
        self._back: threading.Thread | None = None
        self._thread: threading.Thread | None = None
        self.port = 0
        self._t0 = time.monotonic()

    @property
    def url(self) -> str:
        """The proxy's root URL (point the client here)."""
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> FaultProxy:
        """Listen (on a free port the first time, the same port after an outage)."""
        self._server = _ProxyServer(self.port, self)
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop listening and cut open connections."""
        server, self._server = self._server, None
        if server is not None:
            server.shutdown()
            server.server_close()
        for conn in list(self._connections):
            with contextlib.suppress(OSError):
                conn.shutdown(socket.SHUT_RDWR)

    def burst(
        self, n: int, status: int = 503, retry_after: float | None = None, match: str = ""
    ) -> None:
        """Answer the next ``n`` requests whose path contains ``match`` with ``status``."""
        with self._lock:
            self._bursts.append([n, status, retry_after, match])

    def outage(self, seconds: float) -> None:
        """Go down now for ``seconds`` (or until :meth:`end_outage`), then listen again."""
        with self._lock:
            self.stats.outages.append(round(time.monotonic() - self._t0, 2))
            self._up = threading.Event()
        self.stop()
        up = self._up

        def back() -> None:
            up.wait(seconds)
            for _ in range(100):  # the port may linger a moment
                try:
                    self.start()
                    return
                except OSError:
                    time.sleep(0.05)

        self._back = threading.Thread(target=back, daemon=True)
        self._back.start()

    def end_outage(self) -> None:
        """Listen again now (returns once the proxy listens)."""
        self._up.set()
        if self._back is not None:
            self._back.join()

    def outage_at(self, k: int, seconds: float, match: str = "") -> None:
        """Go down for ``seconds`` when the ``k``-th request (1-based, from now) whose path
        contains ``match`` arrives (that request dies unanswered)."""
        with self._lock:
            self._outage_at = [k, seconds, match]

    def _next_action(self, method: str, path: str):
        with self._lock:
            self._seen += 1
            now = round(time.monotonic() - self._t0, 3)
            armed = self._outage_at
            if armed is not None and armed[2] in path:
                armed[0] -= 1
            if armed is not None and armed[0] <= 0:
                seconds = armed[1]
                self._outage_at = None
                self.stats.died_under_request += 1
                self.stats.log.append((now, method, path, "died"))
                threading.Thread(target=self.outage, args=(seconds,), daemon=True).start()
                return "die"
            for b in self._bursts:
                if b[0] > 0 and b[3] in path:
                    b[0] -= 1
                    self.stats.injected[b[1]] = self.stats.injected.get(b[1], 0) + 1
                    self.stats.log.append((now, method, path, b[1]))
                    return (b[1], b[2])
        return None

    def _record(self, method: str, path: str, status: int) -> None:
        with self._lock:
            self.stats.forwarded += 1
            self.stats.log.append((round(time.monotonic() - self._t0, 3), method, path, status))


# -- a small real filesystem --------------------------------------------------------------------


@contextlib.contextmanager
def tmpfs(size: str) -> Iterator[Path]:
    """A real tmpfs of ``size`` (``"4m"``) mounted on a new folder; unmounted and removed after.

    Raises:
        PermissionError: when it cannot be mounted (not root): the caller says so, or skips.
    """
    d = Path(tempfile.mkdtemp(prefix="autoseg-tmpfs-"))
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        d.rmdir()
        raise PermissionError(f"cannot mount a tmpfs ({r.stderr.strip()}): run as root")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)
        with contextlib.suppress(OSError):
            d.rmdir()


def fill(mount: Path, leave: int) -> Path:
    """Fill the filesystem at ``mount`` so that about ``leave`` bytes stay free; the filler file."""
    st = os.statvfs(mount)
    filler = mount / "filler"
    filler.write_bytes(b"\0" * max(0, st.f_bavail * st.f_frsize - leave))
    return filler


# -- what byte-identical means ------------------------------------------------------------------

#: JSON keys that measure the run, not its result: ``timings`` (wall-clock seconds per frame
#: and step, in each frame's record), ``reused`` (how many frames this run found finished,
#: in ``frames`` of ``metrics.json``: it depends on where the previous run was killed) and
#: ``acquired`` (when a remote layer was fetched, in the terrain's provenance)
RUN_MEASURES = ("timings", "reused", "acquired")
#: files that belong to a run, not to its output: the lock file (empty) and its holder record
NOT_OUTPUT = (".autoseg.lock", ".autoseg.lock.json")
#: the report's one timestamp ("report written 2026-12-15 11:56 UTC"): when, not what
REPORT_STAMP = re.compile(rb"report written \d{4}-\d\d-\d\d \d\d:\d\d UTC")


def _without(obj, keys: tuple[str, ...]):
    if isinstance(obj, dict):
        return {k: _without(v, keys) for k, v in obj.items() if k not in keys}
    if isinstance(obj, list):
        return [_without(v, keys) for v in obj]
    return obj


def output_digest(root: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file under ``root``, as the comparison sees it.

    Outputs written to different folders compare equal: in JSON and HTML files the path of
    ``root`` itself (``run.json``'s ``out``, the report's "outputs") is written as ``OUT``.

    Compared byte for byte: every PNG (labels, projected, confidence, overlays, plots, samples),
    GeoTIFF, HTML report, and JSON file, except that in JSON files the keys of
    :data:`RUN_MEASURES` are dropped first (at any depth; the rest is re-serialised with sorted
    keys) and in HTML files the report's time stamp (:data:`REPORT_STAMP`) is blanked. Left
    out: :data:`NOT_OUTPUT`. Anything else, a stale ``.tmp`` included, is a file of
    the output and must match, so a leftover or a missing file is a difference.
    """
    digest = {}
    for p in sorted(root.rglob("*")):
        if not p.is_file() or p.name in NOT_OUTPUT:
            continue
        data = p.read_bytes()
        if p.suffix in (".json", ".html"):
            data = data.replace(str(root.resolve()).encode(), b"OUT")
        if p.suffix == ".json":
            try:
                data = json.dumps(_without(json.loads(data), RUN_MEASURES), sort_keys=True)
                data = data.encode()
            except ValueError:
                pass  # a damaged JSON file: its raw bytes differ from the reference's
        elif p.suffix == ".html":
            data = REPORT_STAMP.sub(b"report written (time)", data)
        digest[str(p.relative_to(root))] = hashlib.sha256(data).hexdigest()
    return digest


def differences(ref: dict[str, str], got: dict[str, str]) -> dict[str, list[str]]:
    """Files missing, extra and different between two :func:`output_digest` results."""
    return {
        "missing": sorted(set(ref) - set(got)),
        "extra": sorted(set(got) - set(ref)),
        "different": sorted(k for k in set(ref) & set(got) if ref[k] != got[k]),
    }


# -- autoseg run, killed ------------------------------------------------------------------------


def autoseg_command(campaign: Path, out: Path | str, *extra: str) -> list[str]:
    """``autoseg run CAMPAIGN -o OUT --no-mlflow --batch-size 1 --workers 1 EXTRA...``."""
    return [
        str(Path(sys.executable).with_name("autoseg")), "run", str(campaign), "-o", str(out),
        "--no-mlflow", "--batch-size", "1", "--workers", "1", *extra,
    ]  # fmt: skip


#: ``autoseg run ARGS...`` whose flow hangs in its first line (the one that records its process):
#: the window between Prefect creating the flow run and the flow's body, held open for a kill.
#: It touches MARKER (argv[1]) once inside.
_HUNG_RUN = """
import pathlib, sys, time
import autoseg_flows.dead_runs as dead_runs
marker, args = sys.argv[1], sys.argv[2:]
def hang(*_, **__):
    pathlib.Path(marker).touch()
    time.sleep(600)
dead_runs.record_process = hang  # before autoseg_flows.campaign imports it
from autoseg_app.cli import main
sys.argv = ["autoseg", *args]
main()
"""


def hung_autoseg_command(marker: Path, campaign: Path, out: Path | str, *extra: str) -> list[str]:
    """:func:`autoseg_command`, its flow hung in its first line (touching ``marker`` there)."""
    return [
        sys.executable,
        "-c",
        _HUNG_RUN,
        str(marker),
        *autoseg_command(campaign, out, *extra)[1:],
    ]


def holds_lock(out: Path, pid: int) -> bool:
    """Whether process ``pid`` holds ``out``'s lock (its holder record names it)."""
    try:
        return json.loads((out / ".autoseg.lock.json").read_text()).get("pid") == pid
    except (OSError, ValueError):
        return False


def output_files(out: Path) -> int:
    """Files of ``out`` written so far: outputs only (not the lock, not temporaries)."""
    if not out.exists():
        return 0
    return sum(
        1
        for p in out.rglob("*")
        if p.is_file() and p.name not in NOT_OUTPUT and not p.name.endswith(".tmp")
    )


@dataclass(frozen=True)
class KillPoint:
    """When to kill: ``delay_s`` after the ``after_files``-th output file appeared under ``OUT``
    (0: after the run took ``OUT``'s lock), or, with ``before_lock``, ``delay_s`` after the
    process started (interpreter start-up, campaign loading and checks, before the lock)."""

    after_files: int
    delay_s: float
    before_lock: bool = False


@dataclass
class Timeline:
    """An uninterrupted run, timed: start to lock, lock to exit, and when its files appeared."""

    to_lock_s: float
    work_s: float
    files: list[tuple[float, int]]  # (seconds after the lock, output files then), as they grew

    @property
    def total_files(self) -> int:
        return self.files[-1][1] if self.files else 0


def timed_run(command: list[str], out: Path, env: dict[str, str], timeout: float = 300) -> Timeline:
    """Run ``command`` to the end (exit 0 asserted), polling how its output files grow."""
    start = time.monotonic()
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    log: list[bytes] = []
    reader = threading.Thread(target=lambda: log.append(proc.stdout.read()), daemon=True)
    reader.start()
    while not holds_lock(out, proc.pid) and proc.poll() is None:
        time.sleep(0.005)
    locked = time.monotonic()
    files: list[tuple[float, int]] = [(0.0, 0)]
    while proc.poll() is None and time.monotonic() - start < timeout:
        n = output_files(out)
        if n != files[-1][1]:
            files.append((round(time.monotonic() - locked, 2), n))
        time.sleep(0.01)
    rc = proc.wait(timeout=timeout)
    end = time.monotonic()
    reader.join()
    assert rc == 0, b"".join(log).decode(errors="replace")
    n = output_files(out)
    if n != files[-1][1]:
        files.append((round(end - locked, 2), n))
    return Timeline(locked - start, end - locked, files)


def kill_points(rng, n: int, timeline: Timeline, every_startup: int = 4) -> list[KillPoint]:
    """``n`` kill points spread uniformly over an uninterrupted run's work, anchored on its
    progress.

    A clock window measured on one run is wrong on a loaded machine (a run twice as slow as
    the reference leaves half of it unkilled, one twice as fast lets kills miss). Each point is
    a uniform moment ``t`` of the reference's work, re-expressed as "``t - t_c`` seconds after
    the ``c``-th output file appeared" (``c`` the count at ``t``): a slower or faster rerun is
    killed at the same stage of its work, off by at most the drift since that file. Every
    ``every_startup``-th point falls at a uniform moment of the start-up instead (before the
    lock).
    """
    points = []
    for i in range(n):
        if every_startup and i % every_startup == every_startup - 1:
            points.append(KillPoint(0, rng.uniform(0.0, timeline.to_lock_s), before_lock=True))
            continue
        t = rng.uniform(0.0, timeline.work_s)
        t_c, c = max((e for e in timeline.files if e[0] <= t), key=lambda e: e[0])
        points.append(KillPoint(c, t - t_c))
    return points


@dataclass
class Kill:
    """One kill: where in the run it fell, and whether it landed."""

    delay_s: float
    landed: bool  # False: the run had already exited
    killed_rc: int | None
    rerun_rc: int
    rerun_seconds: float
    rerun_output: str
    files_at_kill: int = 0  # output files under OUT when the kill was sent
    locked_at_kill: bool = True  # whether the run held OUT's lock then


def kill_and_rerun(
    command: list[str],
    out: Path,
    delay_s: float,
    env: dict[str, str],
    timeout: float = 300,
    point: KillPoint | None = None,
) -> Kill:
    """Start ``command``, SIGKILL it at a point of its work, then rerun it to the end.

    Without ``point`` the kill falls ``delay_s`` after the run took ``out``'s lock (its holder
    record naming its PID), so that it falls in the run's work (terrain, frames, records,
    report) rather than in interpreter start-up; with a :class:`KillPoint`, where that says.
    """
    point = point or KillPoint(0, delay_s)
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout

    def wait_for(ready) -> None:
        while not ready() and proc.poll() is None:
            if time.monotonic() > deadline:
                proc.kill()
                raise TimeoutError(f"{command} did not reach {point} in {timeout} s")
            time.sleep(0.005)

    if not point.before_lock:
        wait_for(lambda: holds_lock(out, proc.pid))
        if point.after_files:
            wait_for(lambda: output_files(out) >= point.after_files)
    time.sleep(point.delay_s)
    landed = proc.poll() is None
    files, locked = output_files(out), holds_lock(out, proc.pid)
    if landed:
        os.kill(proc.pid, signal.SIGKILL)  # kill -9 of the run's process, as a user would
    rc = proc.wait()
    t0 = time.monotonic()
    res = subprocess.run(
        command, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    return Kill(
        point.delay_s, landed, rc, res.returncode, time.monotonic() - t0,
        res.stdout + res.stderr, files, locked,
    )  # fmt: skip
