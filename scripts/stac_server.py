"""A local STAC stack on 127.0.0.1, the one Planetary Computer runs, for tests, benchmarks and demos.

Independent of autoseg (standard library + psycopg/pypgstac/uvicorn from the virtual environment):

* :class:`Postgres` - a throw-away PostgreSQL cluster (Debian's ``postgresql-15`` +
  ``postgresql-15-postgis-3``) in a temporary folder, on a free TCP port, trust auth; the pgstac
  schema is installed with ``pypgstac migrate`` (a migrated template cluster is kept under
  ``~/.cache/autoseg/pgstac-template-*`` so later starts only copy it).
* :class:`StacApi` - ``stac-fastapi-pgstac`` under uvicorn in a subprocess.
* :class:`LocalHTTPServer` - a threaded HTTP server that serves a folder with byte ranges (what
  GDAL needs for COGs), or proxies to an upstream (to put faults in front of the STAC API), or
  answers Planetary Computer's SAS token route; each can be told to fail the next N requests
  with a status (503, 429, 404...) and counts what it answered.
* :class:`StacStack` - all of the above together, with :meth:`StacStack.publish` to load
  collections and items through pypgstac.

Command line (for ``make demo-stac`` and manual poking)::

    python scripts/stac_server.py --data DIR [--collections FILE.json --items FILE.ndjson]

prints the API, COG and token URLs and serves until interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import json
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlparse

PG_BIN = Path(os.environ.get("PG_BIN", "/usr/lib/postgresql/15/bin"))


class ServerError(RuntimeError):
    """A local server could not start; the message says why and what to install or check."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(
    port: int, timeout: float, proc: subprocess.Popen | None = None, what: str = ""
) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise ServerError(
                f"{what} exited with code {proc.returncode} before listening on {port}"
            )
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise ServerError(f"{what} did not listen on 127.0.0.1:{port} within {timeout:.0f} s")


# --------------------------------------------------------------------------------------------
# PostgreSQL + PostGIS + pgstac


def _pypgstac_version() -> str:
    from pypgstac.version import __version__

    return __version__


class Postgres:
    """A temporary PostgreSQL cluster with PostGIS and the pgstac schema.

    As root the cluster runs as the ``postgres`` system user (PostgreSQL refuses root).
    """

    def __init__(self, root: Path | None = None, port: int | None = None):
        self._own_root = root is None
        self.root = Path(root or tempfile.mkdtemp(prefix="autoseg-pg-"))
        self.data = self.root / "data"
        self.port = port or free_port()
        self.user = "postgres"
        self.database = "postgis"

    @property
    def dsn(self) -> str:
        """Libpq connection string."""
        return f"postgresql://{self.user}:any@127.0.0.1:{self.port}/{self.database}"

    @property
    def env(self) -> dict[str, str]:
        """The ``PG*`` variables stac-fastapi-pgstac reads."""
        return {
            "PGUSER": self.user,
            "PGPASSWORD": "any",
            "PGHOST": "127.0.0.1",
            "PGPORT": str(self.port),
            "PGDATABASE": self.database,
        }

    def _as_pg(self, args: list[str]) -> list[str]:
        if os.geteuid() == 0:
            return ["runuser", "-u", "postgres", "--", *args]
        return args

    def _chown(self, path: Path) -> None:
        if os.geteuid() == 0:
            pw = pwd.getpwnam("postgres")
            for p in [path, *path.rglob("*")]:
                os.lchown(p, pw.pw_uid, pw.pw_gid)

    def _run(self, args: list[str], what: str) -> None:
        res = subprocess.run(self._as_pg(args), capture_output=True, text=True)
        if res.returncode != 0:
            raise ServerError(
                f"{what} failed ({res.returncode}): {res.stderr.strip() or res.stdout.strip()}"
            )

    def _template(self) -> Path:
        cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "autoseg"
        return cache / f"pgstac-template-pg15-pypgstac{_pypgstac_version()}"

    def start(self, timeout: float = 30.0) -> Postgres:
        """Create (or copy from the template) the cluster, start it, and install pgstac."""
        if not (PG_BIN / "initdb").exists():
            raise ServerError(
                f"PostgreSQL not found at {PG_BIN}: apt-get install postgresql-15 postgresql-15-postgis-3 "
                "(or set PG_BIN to the folder holding initdb and pg_ctl)"
            )
        if os.geteuid() == 0:
            try:
                pwd.getpwnam("postgres")
            except KeyError:
                raise ServerError(
                    "no 'postgres' system user: apt-get install postgresql-15"
                ) from None
        template = self._template()
        self.root.mkdir(parents=True, exist_ok=True)
        fresh = not (template / "PG_VERSION").exists()
        if fresh:
            self.data.mkdir()
            self._chown(self.root)
            self._run(
                [
                    str(PG_BIN / "initdb"),
                    "-D",
                    str(self.data),
                    "-U",
                    "postgres",
                    "-A",
                    "trust",
                    "-E",
                    "UTF8",
                    "--no-sync",
                ],
                "initdb",
            )
        else:
            shutil.copytree(template, self.data, symlinks=True)
            self._chown(self.root)
        os.chmod(self.data, 0o700)
        sockdir = self.root / "sock"
        sockdir.mkdir(exist_ok=True)
        self._chown(sockdir)
        opts = (
            f"-p {self.port} -c listen_addresses=127.0.0.1 -c unix_socket_directories={sockdir} "
            "-c fsync=off -c synchronous_commit=off -c full_page_writes=off"
        )
        self._run(
            [
                str(PG_BIN / "pg_ctl"),
                "-D",
                str(self.data),
                "-l",
                str(self.root / "log"),
                "-w",
                "-t",
                str(int(timeout)),
                "-o",
                opts,
                "start",
            ],
            "pg_ctl start",
        )
        if fresh:
            self._install_pgstac()
            self._save_template(template)
        return self

    def _install_pgstac(self) -> None:
        import psycopg
        from pypgstac.db import PgstacDB
        from pypgstac.migrate import Migrate

        with psycopg.connect(
            self.dsn.replace(f"/{self.database}", "/postgres"), autocommit=True
        ) as c:
            c.execute(f"CREATE DATABASE {self.database}")
        db = PgstacDB(dsn=self.dsn)
        try:
            Migrate(db).run_migration()
        finally:
            db.close()
        with psycopg.connect(self.dsn, autocommit=True) as c:
            # numberMatched in search responses
            c.execute(
                "INSERT INTO pgstac.pgstac_settings (name, value) VALUES ('context', 'on') "
                "ON CONFLICT (name) DO UPDATE SET value = EXCLUDED.value"
            )

    def _save_template(self, template: Path) -> None:
        # a clean copy: stop, copy, start again
        self._run(
            [str(PG_BIN / "pg_ctl"), "-D", str(self.data), "-m", "fast", "-w", "stop"],
            "pg_ctl stop",
        )
        tmp = template.with_name(template.name + f".tmp{os.getpid()}")
        with contextlib.suppress(OSError):
            shutil.rmtree(tmp)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(
            self.data, tmp, symlinks=True, ignore=shutil.ignore_patterns("postmaster.*")
        )
        with contextlib.suppress(OSError):
            tmp.rename(template)
        sockdir = self.root / "sock"
        opts = (
            f"-p {self.port} -c listen_addresses=127.0.0.1 -c unix_socket_directories={sockdir} "
            "-c fsync=off -c synchronous_commit=off -c full_page_writes=off"
        )
        self._run(
            [
                str(PG_BIN / "pg_ctl"),
                "-D",
                str(self.data),
                "-l",
                str(self.root / "log"),
                "-w",
                "-o",
                opts,
                "start",
            ],
            "pg_ctl start",
        )

    def stop(self) -> None:
        """Stop the cluster and remove its folder."""
        if (self.data / "postmaster.pid").exists():
            subprocess.run(
                self._as_pg(
                    [str(PG_BIN / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w", "stop"]
                ),
                capture_output=True,
            )
        if self._own_root:
            shutil.rmtree(self.root, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# stac-fastapi-pgstac


class StacApi:
    """stac-fastapi-pgstac under uvicorn (subprocess), reading the database from ``PG*``."""

    def __init__(self, pg: Postgres, port: int | None = None):
        self.pg = pg
        self.port = port or free_port()
        self.proc: subprocess.Popen | None = None
        self._log = tempfile.TemporaryFile()

    @property
    def url(self) -> str:
        """Root URL of the API."""
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 60.0) -> StacApi:
        """Start uvicorn and wait until the API answers."""
        env = {
            **os.environ,
            **self.pg.env,
            "ENABLE_TRANSACTIONS_EXTENSIONS": "false",
            "DB_MIN_CONN_SIZE": "1",
            "DB_MAX_CONN_SIZE": "4",
            "WEB_CONCURRENCY": "1",
        }
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "uvicorn",
                "--factory",
                "stac_fastapi.pgstac.app:create_app",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )
        try:
            _wait_port(self.port, timeout, self.proc, "stac-fastapi-pgstac (uvicorn)")
            deadline = time.monotonic() + timeout
            while True:
                try:
                    conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=5)
                    conn.request("GET", "/_mgmt/ping")
                    if conn.getresponse().status == 200:
                        break
                except OSError:
                    pass
                if time.monotonic() > deadline:
                    raise ServerError("stac-fastapi-pgstac does not answer /_mgmt/ping")
                time.sleep(0.05)
        except ServerError as e:
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace")[-2000:]
            self.stop()
            raise ServerError(f"{e}\n--- uvicorn output ---\n{tail}") from None
        return self

    def stop(self) -> None:
        """Stop uvicorn."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None


# --------------------------------------------------------------------------------------------
# HTTP: files with byte ranges, a faulty proxy, a SAS token endpoint


class _Faults:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.remaining = 0
        self.status = 503
        self.pattern: re.Pattern | None = None
        self.hang_s = 0.0
        self.log: list[tuple[str, str, int]] = []

    def take(self, path: str) -> int | None:
        with self.lock:
            if self.remaining > 0 and (self.pattern is None or self.pattern.search(path)):
                self.remaining -= 1
                return self.status
        return None


class _Handler(BaseHTTPRequestHandler):
    server: LocalHTTPServer  # type: ignore[assignment]
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 - quiet
        pass

    def _record(self, status: int) -> None:
        with self.server.faults.lock:
            self.server.faults.log.append((self.command, self.path, status))

    def _plain(self, status: int, body: bytes = b"", ctype: str = "text/plain") -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        if status == 429:
            self.send_header("Retry-After", "0")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)
        self._record(status)

    def _dispatch(self) -> None:
        fault = self.server.faults.take(self.path)
        if fault is not None:
            if self.server.faults.hang_s:
                time.sleep(self.server.faults.hang_s)
            # drain a request body so the connection stays usable
            n = int(self.headers.get("Content-Length") or 0)
            if n:
                self.rfile.read(n)
            self._plain(fault, f"injected fault {fault}".encode())
            return
        mode = self.server.mode
        if mode == "files":
            self._files()
        elif mode == "proxy":
            self._proxy()
        else:
            self._token()

    do_GET = do_HEAD = do_POST = _dispatch  # noqa: N815

    # -- files with ranges
    def _files(self) -> None:
        u = urlparse(self.path)
        rel = unquote(u.path).lstrip("/")
        prefix = self.server.require_sig
        if prefix and rel.startswith(prefix) and "sig=" not in u.query:
            self._plain(403, b"AuthenticationFailed: this container needs a SAS token")
            return
        path = (self.server.root / rel).resolve()
        if self.server.root not in path.parents and path != self.server.root or not path.is_file():
            self._plain(404, b"not found")
            return
        size = path.stat().st_size
        rng = self.headers.get("Range")
        start, end = 0, size - 1
        status = 200
        if rng:
            m = re.fullmatch(r"bytes=(\d*)-(\d*)", rng.strip())
            if not m or (not m.group(1) and not m.group(2)):
                self._plain(416, b"only single byte ranges are served")
                return
            if m.group(1):
                start = int(m.group(1))
                end = min(int(m.group(2)), size - 1) if m.group(2) else size - 1
            else:
                start = max(0, size - int(m.group(2)))
            if start >= size:
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{size}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                self._record(416)
                return
            status = 206
        self.send_response(status)
        self.send_header(
            "Content-Type",
            "image/tiff" if path.suffix in (".tif", ".tiff") else "application/octet-stream",
        )
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Content-Length", str(end - start + 1))
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.end_headers()
        if self.command != "HEAD":
            with path.open("rb") as f:
                f.seek(start)
                self.wfile.write(f.read(end - start + 1))
        self.server.bytes_sent += end - start + 1 if self.command != "HEAD" else 0
        self._record(status)

    # -- reverse proxy
    def _proxy(self) -> None:
        up = urlparse(self.server.upstream)
        n = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(n) if n else None
        headers = {
            k: v for k, v in self.headers.items() if k.lower() not in ("connection", "keep-alive")
        }
        try:
            conn = http.client.HTTPConnection(up.hostname, up.port, timeout=30)
            conn.request(self.command, self.path, body=body, headers=headers)
            resp = conn.getresponse()
            data = resp.read()
        except OSError as e:
            self._plain(502, f"upstream error: {e}".encode())
            return
        self.send_response(resp.status)
        for k, v in resp.getheaders():
            if k.lower() not in ("transfer-encoding", "connection", "content-length", "keep-alive"):
                self.send_header(k, v)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)
        self._record(resp.status)

    # -- SAS tokens, as Planetary Computer's /api/sas/v1/token/{account}/{container}
    def _token(self) -> None:
        parts = urlparse(self.path).path.strip("/").split("/")
        if len(parts) < 2:
            self._plain(404, b"use /<account>/<container>")
            return
        account, container = parts[-2], parts[-1]
        self.server.tokens_issued += 1
        body = json.dumps(
            {
                "msft:expiry": "2099-01-01T00:00:00Z",
                "token": f"st=2024-01-01&se=2099-01-01&sp=rl&sv=2021&sr=c&skoid={account}"
                f"&sktid={container}&sig=local{self.server.tokens_issued}",
            }
        )
        self._plain(200, body.encode(), "application/json")


class LocalHTTPServer(ThreadingHTTPServer):
    """A threaded HTTP server on 127.0.0.1 in a background thread.

    Args:
        mode: ``"files"`` (serve ``root`` with byte ranges), ``"proxy"`` (forward to
            ``upstream``) or ``"token"`` (answer SAS token requests).
    """

    daemon_threads = True
    allow_reuse_address = True

    def __init__(
        self, mode: str, root: Path | None = None, upstream: str | None = None, port: int = 0
    ):
        super().__init__(("127.0.0.1", port), _Handler)
        self.mode = mode
        self.root = Path(root).resolve() if root else Path("/nonexistent")
        self.upstream = upstream or ""
        #: paths under this prefix need a ``sig=`` query (a SAS-signed URL), else 403
        self.require_sig: str | None = None
        self.faults = _Faults()
        self.bytes_sent = 0
        self.tokens_issued = 0
        self._thread = threading.Thread(
            target=self.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )

    @property
    def url(self) -> str:
        """Root URL."""
        return f"http://127.0.0.1:{self.server_address[1]}"

    def start(self) -> LocalHTTPServer:
        """Serve in a background thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self.shutdown()
        self.server_close()

    def fail_next(
        self, n: int, status: int = 503, match: str | None = None, hang_s: float = 0.0
    ) -> None:
        """Answer the next ``n`` requests (whose path matches regex ``match``) with ``status``."""
        with self.faults.lock:
            self.faults.remaining = n
            self.faults.status = status
            self.faults.pattern = re.compile(match) if match else None
            self.faults.hang_s = hang_s

    def requests(self) -> list[tuple[str, str, int]]:
        """``(method, path, status)`` of every request answered so far."""
        with self.faults.lock:
            return list(self.faults.log)

    def reset(self) -> None:
        """Forget faults and the request log."""
        with self.faults.lock:
            self.faults.remaining = 0
            self.faults.log.clear()
            self.faults.hang_s = 0.0
        self.bytes_sent = 0


# --------------------------------------------------------------------------------------------
# the whole stack


class StacStack:
    """PostgreSQL/pgstac + stac-fastapi-pgstac + a faulty proxy in front + a COG server + a token endpoint.

    ``api_url`` is the proxy (use it: faults can be injected there); ``cog_url`` serves
    ``data_dir`` with byte ranges; ``sas_url`` is a Planetary Computer-style token endpoint.
    """

    def __init__(self, data_dir: Path | str):
        self.data_dir = Path(data_dir)
        self.pg = Postgres()
        self.api: StacApi | None = None
        self.proxy: LocalHTTPServer | None = None
        self.cogs = LocalHTTPServer("files", root=self.data_dir)
        self.tokens = LocalHTTPServer("token")
        self.timings: dict[str, float] = {}

    @property
    def api_url(self) -> str:
        """The STAC API root, through the fault-injecting proxy."""
        assert self.proxy is not None
        return self.proxy.url

    @property
    def cog_url(self) -> str:
        """Root URL serving ``data_dir``."""
        return self.cogs.url

    @property
    def sas_url(self) -> str:
        """SAS token endpoint (set ``PC_SDK_SAS_URL`` to it)."""
        return self.tokens.url + "/api/sas/v1/token"

    def start(self) -> StacStack:
        """Start everything; on failure stop what started and raise :class:`ServerError`."""
        t0 = time.perf_counter()
        try:
            self.cogs.start()
            self.tokens.start()
            self.pg.start()
            self.timings["postgres"] = time.perf_counter() - t0
            self.api = StacApi(self.pg).start()
            self.timings["api"] = time.perf_counter() - t0 - self.timings["postgres"]
            self.proxy = LocalHTTPServer("proxy", upstream=self.api.url).start()
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop everything that runs."""
        for s in (self.proxy, self.cogs, self.tokens):
            if s is not None:
                with contextlib.suppress(Exception):
                    s.stop()
        if self.api is not None:
            self.api.stop()
        self.pg.stop()

    def __enter__(self) -> StacStack:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def publish(self, collections: Iterable[dict], items: Iterable[dict]) -> None:
        """Upsert STAC collections and items into pgstac (pypgstac's loader)."""
        from pypgstac.db import PgstacDB
        from pypgstac.load import Loader, Methods

        db = PgstacDB(dsn=self.pg.dsn)
        try:
            loader = Loader(db)
            loader.load_collections(iter(list(collections)), Methods.upsert)
            items = list(items)
            if items:
                loader.load_items(iter(items), Methods.upsert)
        finally:
            db.close()


# --------------------------------------------------------------------------------------------
# COGs for the stack to serve


def write_cog(path: Path, arr, crs: str, transform, nodata, blocksize: int = 256) -> Path:
    """Write a single-band array as a deflated Cloud-Optimized GeoTIFF (parents created)."""
    import rasterio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with rasterio.open(
        path, "w", driver="COG", width=arr.shape[1], height=arr.shape[0], count=1,
        dtype=arr.dtype, crs=crs, transform=transform, nodata=nodata, blocksize=blocksize,
        compress="deflate",
    ) as ds:  # fmt: skip
        ds.write(arr, 1)
    return path


# --------------------------------------------------------------------------------------------
# STAC metadata for a COG, shaped as Planetary Computer shapes it


def cog_item(
    path: Path | str,
    href: str,
    collection: str,
    asset: str,
    item_id: str,
    datetime_: str,
    properties: dict | None = None,
    start_end: tuple[str, str] | None = None,
    roles: tuple[str, ...] = ("data",),
) -> dict:
    """A STAC item for one COG: WGS84 footprint, ``proj:*`` and ``raster:bands`` from the file.

    Args:
        path: the local file (read for its grid, CRS, dtype and nodata).
        href: the absolute URL the item's asset points to.
        collection: the collection id (Planetary Computer's, e.g. ``io-lulc-annual-v02``).
        asset: the asset key (Planetary Computer's, e.g. ``data``, ``map``).
        item_id: the item id.
        datetime_: ISO timestamp of the item.
        properties: extra properties (``gsd``...).
        start_end: adds ``start_datetime`` / ``end_datetime``.
        roles: the asset's roles.
    """
    import rasterio
    from rasterio.warp import transform_geom

    with rasterio.open(path) as ds:
        b = ds.bounds
        ring = [
            [b.left, b.bottom],
            [b.right, b.bottom],
            [b.right, b.top],
            [b.left, b.top],
            [b.left, b.bottom],
        ]
        # densify so the WGS84 footprint follows the projected edges
        geom = transform_geom(
            ds.crs,
            "EPSG:4326",
            {"type": "Polygon", "coordinates": [ring]},
            antimeridian_cutting=True,
            precision=7,
        )
        xs = [p[0] for p in geom["coordinates"][0]]
        ys = [p[1] for p in geom["coordinates"][0]]
        epsg = ds.crs.to_epsg()
        t = ds.transform
        bands = [
            {"data_type": str(ds.dtypes[i]), "nodata": ds.nodata, "spatial_resolution": abs(t.a)}
            for i in range(ds.count)
        ]
        shape = [ds.height, ds.width]
    props = {
        "datetime": datetime_,
        "proj:epsg": epsg,
        "proj:shape": shape,
        "proj:transform": [t.a, t.b, t.c, t.d, t.e, t.f],
        **(properties or {}),
    }
    if start_end:
        props["start_datetime"], props["end_datetime"] = start_end
    return {
        "type": "Feature",
        "stac_version": "1.0.0",
        "stac_extensions": [
            "https://stac-extensions.github.io/projection/v1.1.0/schema.json",
            "https://stac-extensions.github.io/raster/v1.1.0/schema.json",
        ],
        "id": item_id,
        "collection": collection,
        "geometry": geom,
        "bbox": [min(xs), min(ys), max(xs), max(ys)],
        "properties": props,
        "links": [],
        "assets": {
            asset: {
                "href": href,
                "type": "image/tiff; application=geotiff; profile=cloud-optimized",
                "roles": list(roles),
                "proj:epsg": epsg,
                "proj:shape": shape,
                "proj:transform": props["proj:transform"],
                "raster:bands": bands,
            }
        },
    }


def collection(
    collection_id: str,
    description: str = "",
    bbox: list[float] | None = None,
    interval: tuple[str | None, str | None] = (None, None),
    summaries: dict | None = None,
) -> dict:
    """A STAC collection document (Planetary Computer's ids, e.g. ``io-lulc-annual-v02``)."""
    return {
        "type": "Collection",
        "stac_version": "1.0.0",
        "id": collection_id,
        "description": description or collection_id,
        "license": "proprietary",
        "links": [],
        "extent": {
            "spatial": {"bbox": [bbox or [-180, -90, 180, 90]]},
            "temporal": {"interval": [list(interval)]},
        },
        "summaries": summaries or {},
    }


def _main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="folder served over HTTP with byte ranges")
    ap.add_argument("--collections", help="JSON file: a list of STAC collections")
    ap.add_argument("--items", help="newline-delimited JSON file of STAC items")
    args = ap.parse_args()
    with StacStack(args.data) as stack:
        if args.collections:
            cols = json.loads(Path(args.collections).read_text())
            items = []
            if args.items:
                items = [
                    json.loads(line)
                    for line in Path(args.items).read_text().splitlines()
                    if line.strip()
                ]
            stack.publish(cols, items)
        print(
            json.dumps(
                {"api_url": stack.api_url, "cog_url": stack.cog_url, "sas_url": stack.sas_url}
            ),
            flush=True,
        )
        with contextlib.suppress(KeyboardInterrupt):
            while True:
                time.sleep(3600)


if __name__ == "__main__":
    _main()
