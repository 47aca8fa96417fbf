"""The earth-engine provider with the real ``ee`` library, initialised offline.

Earth Engine cannot be reached from here: ``ee`` is initialised with the algorithm table its wheel
ships (ee.apitestcase), and the Cloud API resource under ``ee.data.computePixels`` answers locally
from the request's grid. Everything above the HTTP call (expression building and serialisation,
request parameters, NPY decoding) is the real library.
"""

from __future__ import annotations

import http.server
import io
import json
import logging
import socket
import threading
import time
from datetime import date

import ee
import ee.apitestcase
import googleapiclient.errors
import httplib2
import numpy as np
import pytest

from autoseg.sources.base import GridSpec, LayerRequest
from autoseg.sources.cache import RasterCache
from autoseg.sources.earthengine import (
    PROB_BANDS,
    EarthEngineAuthError,
    EarthEngineSource,
    plan_tiles,
    resolve_credentials,
    stored_credentials_path,
)
from autoseg.sources.retry import RetryPolicy, TransientAcquisitionError

GRID = GridSpec("EPSG:32633", (360000.0, 5330000.0, 362500.0, 5331500.0), 10.0)  # 150 x 250 px
WINDOW = (date(2023, 6, 1), date(2023, 8, 31))


def truth_label(x, y):
    return ((np.floor(x / 70.0) + np.floor(y / 90.0)) % 9).astype(np.uint8)


class LocalEE:
    """Answers computePixels from the request grid; can fail with quota errors."""

    def __init__(self):
        self.bodies: list[dict] = []
        self.quota_failures = 0
        self.lock = threading.Lock()
        self.in_flight = 0
        self.max_in_flight = 0

    def projects(self):
        return self

    def image(self):
        return self

    def computePixels(self, project, body):  # noqa: N802 - the Cloud API's name
        return _Call(self, project, body)


class _Call:
    def __init__(self, svc, project, body):
        self.svc, self.project, self.body = svc, project, body

    def execute(self, num_retries=0):
        svc = self.svc
        with svc.lock:
            svc.bodies.append(self.body)
            svc.in_flight += 1
            svc.max_in_flight = max(svc.max_in_flight, svc.in_flight)
            fail = svc.quota_failures > 0
            if fail:
                svc.quota_failures -= 1
        try:
            if fail:
                resp = httplib2.Response({"status": 429})
                content = json.dumps(
                    {
                        "error": {
                            "code": 429,
                            "message": "Quota exceeded: Too many concurrent requests.",
                            "status": "RESOURCE_EXHAUSTED",
                        }
                    }
                ).encode()
                raise googleapiclient.errors.HttpError(resp, content)
            g = self.body["grid"]
            w, h = g["dimensions"]["width"], g["dimensions"]["height"]
            a = g["affineTransform"]
            xs = a["translateX"] + (np.arange(w) + 0.5) * a["scaleX"]
            ys = a["translateY"] + (np.arange(h) + 0.5) * a["scaleY"]
            X, Y = np.meshgrid(xs, ys)
            dt = [("label", "u1")] + [(b, "<f4") for b in PROB_BANDS]
            out = np.zeros((h, w), dtype=dt)
            out["label"] = truth_label(X, Y)
            for k, b in enumerate(PROB_BANDS):
                out[b] = (out["label"] == k) * 0.6 + 0.05
            out["label"][Y < 5330200] = 255  # no image there (unmasked to 255 / -1)
            for b in PROB_BANDS:
                out[b][Y < 5330200] = -1.0
            buf = io.BytesIO()
            np.save(buf, out)
            return buf.getvalue()
        finally:
            with svc.lock:
                svc.in_flight -= 1


@pytest.fixture()
def local_ee(monkeypatch):
    monkeypatch.setattr(ee.data, "_install_cloud_api_resource", lambda: None)
    monkeypatch.setattr(ee.data, "getAlgorithms", ee.apitestcase.GetAlgorithms)
    ee.Reset()
    ee.Initialize(None, "", project="test-project")
    svc = LocalEE()
    ee.data._get_state().cloud_api_resource_raw = svc
    yield svc
    ee.Reset()


def test_plan_tiles_respects_the_request_cap():
    big = GridSpec("EPSG:32633", (0, 0, 100000, 50000), 10.0)  # 5000 x 10000 px
    tiles = plan_tiles(big, 37)
    assert all(h * w * 37 <= 48 * 1024 * 1024 for _, _, h, w in tiles)
    covered = np.zeros(big.shape, int)
    for r, c, h, w in tiles:
        covered[r : r + h, c : c + w] += 1
    assert (covered == 1).all()
    assert len(plan_tiles(GRID, 37, tile_size=64)) == 3 * 4


def test_dynamic_world_composite_on_the_grid_in_tiles(local_ee):
    src = EarthEngineSource(tile_size=64, max_concurrent=3, retry=RetryPolicy(base_delay_s=0.0))
    r = src.read(LayerRequest("landcover", GRID, WINDOW))
    rows, cols = GRID.shape
    assert r.data.shape == (1, rows, cols) and r.probabilities.shape == (9, rows, cols)
    assert r.scheme == "dynamic-world" and r.band_names == PROB_BANDS and r.nodata == 255
    xs = GRID.bounds[0] + (np.arange(cols) + 0.5) * 10
    ys = GRID.bounds[3] - (np.arange(rows) + 0.5) * 10
    X, Y = np.meshgrid(xs, ys)
    want = truth_label(X, Y)
    want[Y < 5330200] = 255
    assert np.array_equal(r.data[0], want)  # every tile landed where it belongs
    assert np.isnan(r.probabilities[:, Y < 5330200]).all()
    assert r.coverage == pytest.approx((Y >= 5330200).mean())
    # the requests: 12 tiles of <= 64 px, the real grid, all bands, <= 3 in flight
    assert len(local_ee.bodies) == 12 and local_ee.max_in_flight <= 3
    b = local_ee.bodies[0]
    assert b["fileFormat"] == "NPY" and b["bandIds"] == ["label", *PROB_BANDS]
    assert b["grid"]["crsCode"] == "EPSG:32633" and b["grid"]["affineTransform"]["scaleY"] == -10.0
    origins = {
        (g["grid"]["affineTransform"]["translateX"], g["grid"]["affineTransform"]["translateY"])
        for g in local_ee.bodies
    }
    assert (360000.0, 5331500.0) in origins and (360000.0 + 64 * 10, 5331500.0 - 64 * 10) in origins
    expr = json.dumps(b["expression"])
    for needle in (
        "GOOGLE/DYNAMICWORLD/V1",
        "Reducer.mode",
        "ImageCollection.reduce",
        "reduce.mean",
        "Collection.filter",
        "Filter.intersects",
        "Filter.dateRangeContains",
        "label",
        "snow_and_ice",
    ):
        assert needle in expr, needle
    assert '"start": {"constantValue": "2023-06-01"}' in expr
    assert '"end": {"constantValue": "2023-09-01"}' in expr  # the window's last day included


def test_without_dates_the_window_is_half_a_year_around_the_flight(local_ee):
    """Dynamic World is per scene: no `dates:` -> +-182 days around the flight date; a
    configured `dates:` wins (issue 9: it was overridden by the pipeline's default window)."""
    src = EarthEngineSource(tile_size=256, retry=RetryPolicy(base_delay_s=0.0))
    src.read(LayerRequest("landcover", GRID, flight_date=date(2024, 6, 2)))
    expr = json.dumps(local_ee.bodies[-1]["expression"])
    assert '"start": {"constantValue": "2023-12-03"}' in expr
    assert '"end": {"constantValue": "2024-12-02"}' in expr  # 2024-12-01 included
    fixed = EarthEngineSource(tile_size=256, dates=WINDOW, retry=RetryPolicy(base_delay_s=0.0))
    fixed.read(LayerRequest("landcover", GRID, flight_date=date(2024, 6, 2)))
    assert '"start": {"constantValue": "2023-06-01"}' in json.dumps(
        local_ee.bodies[-1]["expression"]
    )


def test_quota_error_is_retried(local_ee):
    local_ee.quota_failures = 2
    src = EarthEngineSource(tile_size=4096, max_concurrent=1, retry=RetryPolicy(base_delay_s=0.01))
    r = src.read(LayerRequest("landcover", GRID, WINDOW))
    assert len(local_ee.bodies) == 3 and r.coverage > 0.8


def test_cached_second_read_makes_no_request(local_ee, tmp_path):
    cache = RasterCache(tmp_path)
    a = EarthEngineSource(tile_size=128, cache=cache).read(LayerRequest("landcover", GRID, WINDOW))
    n = len(local_ee.bodies)
    b = EarthEngineSource(tile_size=128, cache=cache).read(LayerRequest("landcover", GRID, WINDOW))
    assert len(local_ee.bodies) == n
    assert np.array_equal(a.data, b.data) and np.allclose(
        a.probabilities, b.probabilities, equal_nan=True
    )
    assert b.band_names == PROB_BANDS and b.scheme == "dynamic-world"


# -- credentials: ee's own resolution order, real files, no network ------------------------------


class _Local(http.server.ThreadingHTTPServer):
    """A 127.0.0.1 server standing in for Google's token endpoint and the metadata server."""

    def __init__(self):
        super().__init__(("127.0.0.1", 0), _LocalHandler)
        self.hits: list[str] = []
        self.thread = threading.Thread(target=self.serve_forever, daemon=True)
        self.thread.start()

    @property
    def host(self) -> str:
        return f"127.0.0.1:{self.server_address[1]}"


class _LocalHandler(http.server.BaseHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def _send(self, status, body, content_type="application/json"):
        data = body.encode()
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Metadata-Flavor", "Google")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self):  # noqa: N802 - http.server's name
        self.server.hits.append(self.path)
        if self.path.startswith("/computeMetadata/v1/project/project-id"):
            self._send(200, "metadata-project", "application/text")
        else:  # the metadata server's ping
            self._send(200, "", "application/text")

    def do_POST(self):  # noqa: N802 - the token endpoint refuses every grant
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        self.server.hits.append(self.path)
        self._send(
            400,
            json.dumps({"error": "invalid_grant", "error_description": "Invalid JWT Signature."}),
        )


@pytest.fixture()
def local_server():
    srv = _Local()
    yield srv
    srv.shutdown()
    srv.server_close()


@pytest.fixture()
def auth_env(monkeypatch, tmp_path):
    """No credentials anywhere: HOME and gcloud's config in tmp_path, the metadata server on a
    closed local port (refused at once, so ADC never waits on 169.254.169.254)."""
    from google.auth.compute_engine import _metadata

    for v in (
        "EE_SERVICE_ACCOUNT_KEY",
        "GOOGLE_APPLICATION_CREDENTIALS",
        "EE_PROJECT",
        "GOOGLE_CLOUD_PROJECT",
        "GCLOUD_PROJECT",
        "EE_CREDENTIALS_PATH",
    ):
        monkeypatch.delenv(v, raising=False)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("CLOUDSDK_CONFIG", str(tmp_path / "gcloud"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed = f"127.0.0.1:{s.getsockname()[1]}"
    monkeypatch.setenv("GCE_METADATA_IP", closed)  # read by google.auth at each ping
    # google.auth reads these two at import time; point them here too (a GCE-hosted CI machine
    # would otherwise be detected by its DMI product name)
    monkeypatch.setattr(_metadata, "_GCE_METADATA_HOST", closed)
    monkeypatch.setattr(_metadata, "_GCE_PRODUCT_NAME_FILE", str(tmp_path / "no_dmi"))
    ee.Reset()
    yield home
    ee.Reset()


@pytest.fixture()
def ee_offline(monkeypatch, auth_env):
    """``ee.Initialize`` runs for real but builds no Cloud API resource and loads the wheel's
    algorithm table: what it was handed stays in ``ee.data._get_state()``."""
    monkeypatch.setattr(ee.data, "_install_cloud_api_resource", lambda: None)
    monkeypatch.setattr(ee.data, "getAlgorithms", ee.apitestcase.GetAlgorithms)
    return auth_env


def _pem() -> str:
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import rsa

    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    ).decode()


def _service_account_key(path, email="sa@proj-a.iam.gserviceaccount.com", token_uri=None):
    pem = _pem()
    path.write_text(
        json.dumps(
            {
                "type": "service_account",
                "project_id": "proj-a",
                "private_key_id": "0123456789abcdef0123456789abcdef01234567",
                "private_key": pem,
                "client_email": email,
                "client_id": "1234567890",
                "token_uri": token_uri or "https://oauth2.googleapis.com/token",
            }
        )
    )
    return pem


def _authorized_user(path, quota_project=None, token_uri=None):
    info = {
        "type": "authorized_user",
        "client_id": "764086051850-abc.apps.googleusercontent.com",
        "client_secret": "CLIENT-SECRET-abcdef",
        "refresh_token": "1//REFRESH-TOKEN-xyz",
    }
    if quota_project:
        info["quota_project_id"] = quota_project
    if token_uri:
        info["token_uri"] = token_uri
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(info))
    return info


def _received():
    state = ee.data._get_state()
    return state.credentials, state.cloud_api_user_project


def test_explicit_service_account_key_comes_first(ee_offline, tmp_path, monkeypatch):
    from google.oauth2 import service_account

    opt, env = tmp_path / "opt.json", tmp_path / "env.json"
    _service_account_key(opt, "opt@proj-a.iam.gserviceaccount.com")
    _service_account_key(env, "env@proj-a.iam.gserviceaccount.com")
    monkeypatch.setenv("EE_SERVICE_ACCOUNT_KEY", str(env))
    _authorized_user(tmp_path / "gac.json")
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(tmp_path / "gac.json"))
    EarthEngineSource(service_account_key=opt).initialize()
    creds, project = _received()
    assert isinstance(creds, service_account.Credentials)
    assert creds.service_account_email == "opt@proj-a.iam.gserviceaccount.com"
    assert list(creds.scopes) == ee.oauth.SCOPES and project == "proj-a"
    ee.Reset()
    EarthEngineSource(project="billing").initialize()  # the option unset: the env var
    creds, project = _received()
    assert creds.service_account_email == "env@proj-a.iam.gserviceaccount.com"
    assert project == "billing"  # the explicit project wins over the key's


def test_authorized_user_json_works_where_client_email_was_required(
    ee_offline, tmp_path, monkeypatch
):
    from google.oauth2 import credentials as user_credentials

    info = _authorized_user(tmp_path / "user.json", quota_project="quota-p")
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(tmp_path / "user.json"))
    found = resolve_credentials()
    assert found.kind == "authorized_user" and "GOOGLE_APPLICATION_CREDENTIALS" in found.source
    EarthEngineSource().initialize()
    creds, project = _received()
    assert isinstance(creds, user_credentials.Credentials)
    assert creds.refresh_token == info["refresh_token"] and creds.client_id == info["client_id"]
    assert project == "quota-p"  # ee takes the quota project of user credentials
    ee.Reset()
    monkeypatch.delenv("GOOGLE_APPLICATION_CREDENTIALS")
    EarthEngineSource(service_account_key=tmp_path / "user.json", project="p").initialize()
    assert isinstance(_received()[0], user_credentials.Credentials)


def test_stored_credentials_at_ee_path_before_adc(ee_offline, tmp_path, monkeypatch):
    from google.oauth2 import credentials as user_credentials

    stored = ee_offline / ".config" / "earthengine" / "credentials"
    assert stored_credentials_path() == stored  # ee's own path, under $HOME
    stored.parent.mkdir(parents=True)
    stored.write_text(json.dumps({"refresh_token": "1//STORED-TOKEN", "project": "stored-p"}))
    _service_account_key(tmp_path / "gac.json")
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(tmp_path / "gac.json"))
    EarthEngineSource().initialize()
    creds, project = _received()
    assert isinstance(creds, user_credentials.Credentials)
    assert creds.refresh_token == "1//STORED-TOKEN" and creds.client_id == ee.oauth.CLIENT_ID
    assert project == "stored-p"
    # a stored file without a refresh token is passed over, as ee does: ADC next
    ee.Reset()
    stored.write_text(json.dumps({"project": "stored-p"}))
    found = resolve_credentials()
    assert found.kind == "service_account" and "GOOGLE_APPLICATION_CREDENTIALS" in found.source
    assert any("no refresh_token" in p for p in found.looked)


def test_gcloud_adc_file_and_its_quota_project(ee_offline, tmp_path):
    adc = tmp_path / "gcloud" / "application_default_credentials.json"
    _authorized_user(adc, quota_project="adc-quota")
    EarthEngineSource().initialize()
    creds, project = _received()
    assert type(creds).__module__ == "google.oauth2.credentials" and project == "adc-quota"
    assert resolve_credentials().path == adc


def test_metadata_server_credentials(ee_offline, local_server, monkeypatch):
    from google.auth import compute_engine
    from google.auth.compute_engine import _metadata

    monkeypatch.setenv("GCE_METADATA_IP", local_server.host)
    monkeypatch.setattr(_metadata, "_GCE_METADATA_HOST", local_server.host)
    found = resolve_credentials()
    assert found.kind == "compute_engine" and "metadata server" in found.source
    assert isinstance(found.credentials, compute_engine.Credentials)
    EarthEngineSource(project="p").initialize()
    assert isinstance(_received()[0], compute_engine.Credentials)
    assert "/" in local_server.hits  # google.auth really pinged it


def test_nothing_found_lists_every_place_in_order(auth_env, caplog):
    caplog.set_level(logging.DEBUG)
    with pytest.raises(EarthEngineAuthError) as e:
        EarthEngineSource().read(LayerRequest("landcover", GRID, WINDOW))
    msg = str(e.value)
    places = [
        "`service_account_key:` option: not set",
        "$EE_SERVICE_ACCOUNT_KEY: not set",
        f"{auth_env}/.config/earthengine/credentials (`earthengine authenticate`): none",
        "$GOOGLE_APPLICATION_CREDENTIALS: not set",
        "application_default_credentials.json (`gcloud auth application-default login`): none",
        "App Engine",
        "metadata server: no answer",
    ]
    at = [msg.index(p) for p in places]
    assert at == sorted(at), msg
    assert msg.startswith("no Earth Engine credentials found; looked, in order: (1) ")
    assert "(7) the Compute Engine" in msg and "EE_PROJECT" in msg


def test_broken_key_files_name_the_file_never_the_key(auth_env, tmp_path, monkeypatch, caplog):
    caplog.set_level(logging.DEBUG)
    with pytest.raises(EarthEngineAuthError, match="missing.json .*does not exist"):
        EarthEngineSource(service_account_key=tmp_path / "missing.json").initialize()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"private_key": "-----BEGIN PRIVATE KEY-----SECRETSECRET"}))
    with pytest.raises(EarthEngineAuthError, match="bad.json .*cannot be loaded") as e:
        EarthEngineSource(service_account_key=bad).initialize()
    assert "SECRET" not in str(e.value)
    garbled = tmp_path / "garbled.json"
    pem = _service_account_key(garbled)
    info = json.loads(garbled.read_text())
    info["private_key"] = pem[:200] + "SECRETSECRET" + pem[260:]
    garbled.write_text(json.dumps(info))
    with pytest.raises(EarthEngineAuthError, match="garbled.json .*type 'service_account'") as e:
        EarthEngineSource(service_account_key=garbled).initialize()
    assert "SECRET" not in str(e.value) and pem[40:80] not in str(e.value)
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(tmp_path / "gone.json"))
    with pytest.raises(EarthEngineAuthError, match=r"\$GOOGLE_APPLICATION_CREDENTIALS .*gone.json"):
        EarthEngineSource().initialize()
    assert "SECRET" not in caplog.text and pem[40:80] not in caplog.text


def test_rejected_credentials_never_show_the_key(auth_env, tmp_path, local_server, caplog):
    """The real ``ee.Initialize``: its first request refreshes the token at a local endpoint
    that refuses the grant, as Google does for a revoked key."""
    caplog.set_level(logging.DEBUG)
    key = tmp_path / "key.json"
    pem = _service_account_key(key, token_uri=f"http://{local_server.host}/token")
    with pytest.raises(EarthEngineAuthError) as e:
        EarthEngineSource(service_account_key=key, project="p").initialize()
    msg = str(e.value)
    assert "did not accept the service_account credentials" in msg and "invalid_grant" in msg
    assert "key.json" in msg and "/token" in local_server.hits
    body = pem.split("\n")[5]
    assert body not in msg and body not in caplog.text
    assert "0123456789abcdef0123456789abcdef01234567" not in msg  # private_key_id


def test_unreachable_token_endpoint_is_transient_and_retried_once_per_attempt(auth_env, tmp_path):
    """A network failure inside ``ee.Initialize`` is the retry layer's (ee's own retries off)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed = s.getsockname()[1]
    key = tmp_path / "key.json"
    _service_account_key(key, token_uri=f"http://127.0.0.1:{closed}/token")
    src = EarthEngineSource(
        service_account_key=key, project="p", retry=RetryPolicy(attempts=3, base_delay_s=0.0)
    )
    t0 = time.monotonic()
    with pytest.raises(TransientAcquisitionError, match="ee.Initialize .*after 3 attempts"):
        src.initialize()
    assert time.monotonic() - t0 < 10  # ee's own 5 discovery retries (~37 s) are off


def test_authorized_user_errors_never_show_its_secrets(auth_env, tmp_path, monkeypatch, caplog):
    caplog.set_level(logging.DEBUG)
    user = tmp_path / "user.json"
    info = _authorized_user(user)
    del info["refresh_token"]
    user.write_text(json.dumps(info))
    with pytest.raises(
        EarthEngineAuthError, match="user.json .*authorized_user.*refresh_token"
    ) as e:
        EarthEngineSource(service_account_key=user).initialize()
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(user))
    with pytest.raises(
        EarthEngineAuthError,
        match=r"\$GOOGLE_APPLICATION_CREDENTIALS \(.*user.json\) .*missing fields refresh_token",
    ) as e2:
        EarthEngineSource().initialize()
    for msg in (str(e.value), str(e2.value), caplog.text):
        assert info["client_secret"] not in msg


def test_dynamic_world_table_matches_the_published_catalog():
    """The scheme and the bands the provider asks for agree with Earth Engine's own catalog
    entry (tests/data/earthengine, google/earthengine-catalog)."""
    import re
    from pathlib import Path

    from autoseg import classes

    text = (
        Path(__file__).resolve().parents[1] / "data/earthengine/GOOGLE_DYNAMICWORLD_V1.jsonnet"
    ).read_text()
    assert "local id = 'GOOGLE/DYNAMICWORLD/V1';" in text
    published = [
        (int(v), c.lower(), d)
        for v, c, d in re.findall(
            r"\{value: (\d+), color: '([0-9a-fA-F]{6})', description: '(\w+)'\}", text
        )
    ]
    dw = classes.scheme("dynamic-world")
    ours = [
        (i, "".join(f"{v:02x}" for v in c), n)
        for i, c, n in zip(dw.ids, dw.colors, dw.names, strict=True)
    ]
    assert published == ours and len(ours) == 9
    bands = re.findall(r"name: '(\w+)',\n\s+description: ?\n?\s*'Estimated probability", text)
    assert tuple(bands) == PROB_BANDS
    assert "extent: ee.extent_global('2015-06-27T00:00:00Z', null)" in text
