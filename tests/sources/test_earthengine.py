"""The earth-engine provider with the real ``ee`` library, initialised offline.

Earth Engine cannot be reached from here: ``ee`` is initialised with the algorithm table its wheel
ships (ee.apitestcase), and the Cloud API resource under ``ee.data.computePixels`` answers locally
from the request's grid. Everything above the HTTP call (expression building and serialisation,
request parameters, NPY decoding) is the real library.
"""

from __future__ import annotations

import io
import json
import threading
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
)
from autoseg.sources.retry import RetryPolicy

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


@pytest.fixture()
def no_ee(monkeypatch, tmp_path):
    ee.Reset()
    for v in ("EE_SERVICE_ACCOUNT_KEY", "GOOGLE_APPLICATION_CREDENTIALS"):
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("EE_CREDENTIALS_PATH", str(tmp_path / "nope"))
    yield
    ee.Reset()


def test_missing_credentials_say_how_to_authenticate(no_ee):
    with pytest.raises(EarthEngineAuthError, match="earthengine authenticate"):
        EarthEngineSource().read(LayerRequest("landcover", GRID, WINDOW))


def test_bad_key_file_errors_never_show_the_key(no_ee, tmp_path):
    with pytest.raises(EarthEngineAuthError, match="does not exist"):
        EarthEngineSource(service_account_key=tmp_path / "missing.json").initialize()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"private_key": "-----BEGIN PRIVATE KEY-----SECRETSECRET"}))
    with pytest.raises(EarthEngineAuthError) as e:
        EarthEngineSource(service_account_key=bad).initialize()
    assert "client_email" in str(e.value) and "SECRET" not in str(e.value)
    key = tmp_path / "key.json"
    key.write_text(
        json.dumps(
            {
                "type": "service_account",
                "client_email": "sa@p.iam.gserviceaccount.com",
                "private_key": "-----BEGIN PRIVATE KEY-----\nSECRETSECRET\n-----END PRIVATE KEY-----\n",
                "private_key_id": "x",
                "token_uri": "http://127.0.0.1:9/token",
            }
        )
    )
    with pytest.raises(EarthEngineAuthError) as e:
        EarthEngineSource(service_account_key=key, project="p").initialize()
    assert "sa@p.iam.gserviceaccount.com" in str(e.value) and "SECRET" not in str(e.value)
