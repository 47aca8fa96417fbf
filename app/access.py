"""Who may talk to the servers of ``autoseg serve``: Host names and credentials.

On 127.0.0.1 (the default) only this machine reaches the servers, and the Host check keeps
web pages of other sites out even through DNS rebinding (a name of theirs resolving to
127.0.0.1 arrives with their ``Host``). Bound to any other interface, every server wants
credentials: ``AUTOSEG_SERVE_AUTH=user:password`` (HTTP basic auth) is required, and
``autoseg serve`` refuses to start without it. The same string becomes Prefect's
``PREFECT_SERVER_API_AUTH_STRING`` (server) and ``PREFECT_API_AUTH_STRING`` (its clients: the
worker, the deployments, the inbox watcher, flow runs), the dashboard's basic auth, and the admin
of MLflow's basic auth (``mlflow server --app-name basic-auth``; its clients get
``MLFLOW_TRACKING_USERNAME`` / ``MLFLOW_TRACKING_PASSWORD``). The password has at least 12
characters (MLflow's rule).
``AUTOSEG_SERVE_HOSTS`` (comma-separated) adds the names clients use to reach a non-local
bind (e.g. ``labels.example.org``); this machine's host name and FQDN are allowed by default.
"""

from __future__ import annotations

import base64
import hmac
import ipaddress
import os
import socket
from collections.abc import Mapping

from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

AUTH_ENV = "AUTOSEG_SERVE_AUTH"
HOSTS_ENV = "AUTOSEG_SERVE_HOSTS"
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
#: the shortest password MLflow's basic auth accepts (``mlflow.utils.validation``)
MIN_PASSWORD = 12
#: paths answered without credentials (health probes of supervisors and load balancers)
OPEN_PATHS = frozenset({"/health"})


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` keeps a server on this machine (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def credentials(env: dict[str, str] | None = None) -> str | None:
    """``user:password`` from :data:`AUTH_ENV` (``None`` when unset or empty).

    Raises:
        ValueError: a value without ``:`` (not a user and a password).
    """
    value = (os.environ if env is None else env).get(AUTH_ENV) or None
    if value is not None and ":" not in value:
        raise ValueError(f"{AUTH_ENV} must be user:password (HTTP basic auth), got no ':'")
    if value is not None and len(value.partition(":")[2]) < MIN_PASSWORD:
        raise ValueError(
            f"{AUTH_ENV}'s password must have at least {MIN_PASSWORD} characters (MLflow's "
            "basic auth refuses shorter ones)"
        )
    return value


def check_exposure(host: str, auth: str | None) -> None:
    """Refuse a bind beyond this machine without credentials.

    Raises:
        ValueError: one line naming the variable to set.
    """
    if not is_loopback(host) and not auth:
        raise ValueError(
            f"--host {host} makes the Prefect API, MLflow and the dashboard reachable from "
            f"other machines, and anyone reaching the Prefect API can start runs: set "
            f"{AUTH_ENV}=user:password (HTTP basic auth on every server) or bind 127.0.0.1"
        )


def allowed_hosts(bind: str, env: Mapping[str, str] | None = None) -> list[str]:
    """The ``Host`` names a server bound to ``bind`` answers (without port)."""
    environ = os.environ if env is None else env
    names = [*LOOPBACK_NAMES, bind]  # the bind address itself (clients on this machine)
    if not is_loopback(bind):
        names += [socket.gethostname(), socket.getfqdn()]
        names += [h.strip() for h in environ.get(HOSTS_ENV, "").split(",") if h.strip()]
    return list(dict.fromkeys(names))


class BasicAuth:
    """ASGI middleware: HTTP basic auth against ``user:password`` (constant-time compare).

    Requests without the right ``Authorization`` get 401 with a ``WWW-Authenticate``
    challenge (browsers then ask for the credentials); :data:`OPEN_PATHS` stay open.
    """

    def __init__(self, app: ASGIApp, auth: str, realm: str = "autoseg") -> None:
        self.app = app
        self.expected = ("Basic " + base64.b64encode(auth.encode()).decode()).encode()
        self.realm = realm

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, or answer 401."""
        if scope["type"] != "http" or scope.get("path") in OPEN_PATHS:
            await self.app(scope, receive, send)
            return
        given = dict(scope.get("headers") or []).get(b"authorization", b"")
        if hmac.compare_digest(given, self.expected):
            await self.app(scope, receive, send)
            return
        body = b"credentials required (HTTP basic auth)"
        await send(
            {
                "type": "http.response.start",
                "status": 401,
                "headers": [
                    (b"content-type", b"text/plain; charset=utf-8"),
                    (b"content-length", str(len(body)).encode()),
                    (b"www-authenticate", f'Basic realm="{self.realm}"'.encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})


def middleware(bind: str, env: dict[str, str] | None = None) -> list[Middleware]:
    """Starlette middleware for a server bound to ``bind``.

    The Host check, then basic auth when :data:`AUTH_ENV` is set (required off loopback:
    :func:`check_exposure` raises otherwise).
    """
    auth = credentials(env)
    check_exposure(bind, auth)
    stack = [Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts(bind, env))]
    if auth:
        stack.append(Middleware(BasicAuth, auth=auth))
    return stack
