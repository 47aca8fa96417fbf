"""The Prefect API started by ``autoseg serve`` answers its own UI only (real HTTP requests)."""

from __future__ import annotations

import json
import subprocess
import time
import urllib.error
import urllib.request

import pytest

from autoseg.serve import Stack, StackConfig, _bin, free_port

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """A Prefect server started with the environment ``autoseg serve`` gives it."""
    home = tmp_path_factory.mktemp("serve-home")
    config = StackConfig(home=home, prefect_port=free_port())
    env = Stack(config).environment()
    env["PREFECT_HOME"] = str(home / "prefect")
    log = open(home / "prefect.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [
            _bin("prefect"),
            "server",
            "start",
            "--host",
            "127.0.0.1",
            "--port",
            str(config.prefect_port),
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"{config.prefect_api_url}/health", timeout=2):
                break
        except OSError:
            time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail(f"Prefect server did not start: {(home / 'prefect.log').read_text()[-2000:]}")
    yield config
    proc.terminate()
    proc.wait(timeout=30)
    log.close()


def _request(url, method="GET", headers=None, data=None):
    req = urllib.request.Request(url, method=method, headers=headers or {}, data=data)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, {k.lower(): v for k, v in r.headers.items()}, r.read()
    except urllib.error.HTTPError as e:
        return e.code, {k.lower(): v for k, v in e.headers.items()}, e.read()


def _preflight(config, origin):
    return _request(
        f"{config.prefect_api_url}/deployments/filter",
        method="OPTIONS",
        headers={
            "Origin": origin,
            "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "content-type",
        },
    )


def test_cors_preflight_from_another_site_is_not_allowed(api):
    status, headers, _ = _preflight(api, "http://evil.example")
    assert headers.get("access-control-allow-origin") not in ("*", "http://evil.example")
    assert status == 400  # Starlette's CORS middleware: "Disallowed CORS origin"


def test_cors_preflight_from_the_ui_is_allowed(api):
    status, headers, _ = _preflight(api, api.prefect_url)
    assert status == 200 and headers["access-control-allow-origin"] == api.prefect_url


def test_post_without_a_csrf_token_is_refused(api):
    url = f"{api.prefect_api_url}/flows/filter"
    body = json.dumps({}).encode()
    status, _, text = _request(url, "POST", {"Content-Type": "application/json"}, body)
    assert status == 403 and b"CSRF" in text
    _, _, token = _request(f"{api.prefect_api_url}/csrf-token?client=test-client")
    token = json.loads(token)["token"]
    headers = {
        "Content-Type": "application/json",
        "Prefect-Csrf-Token": token,
        "Prefect-Csrf-Client": "test-client",
    }
    status, _, _ = _request(url, "POST", headers, body)
    assert status == 200
