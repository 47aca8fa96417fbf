"""The retry layer: classification, backoff with jitter, immediate permanent failures."""

from __future__ import annotations

import random

import pytest
import requests

from autoseg.sources.retry import (
    PermanentAcquisitionError,
    RetryPolicy,
    TransientAcquisitionError,
    Where,
    call_with_retry,
    http_status,
    is_transient,
)

W = Where(
    "planetary-computer",
    "esa-worldcover",
    (1.0, 2.0, 3.0, 4.0),
    "WGS84",
    ("2021-01-01", "2021-12-31"),
)


class Http(Exception):
    def __init__(self, status):
        super().__init__(f"server said {status}")
        self.status_code = status


@pytest.mark.parametrize(
    "exc, transient",
    [
        (Http(503), True),
        (Http(429), True),
        (Http(500), True),
        (Http(404), False),
        (Http(403), False),
        (Http(401), False),
        (RuntimeError("HTTP response code: 502"), True),
        (RuntimeError("HTTP response code: 404"), False),
        (requests.ConnectionError("refused"), True),
        (TimeoutError(), True),
        (ConnectionResetError(), True),
        (RuntimeError("Quota exceeded: Too many concurrent aggregations."), True),
        (ValueError("bad"), False),
    ],
)
def test_classification(exc, transient):
    assert is_transient(exc) is transient


def test_backoff_grows_with_jitter_and_cap():
    p = RetryPolicy(attempts=6, base_delay_s=1.0, max_delay_s=5.0, jitter=0.5)
    rng = random.Random(1)
    d = [p.delay(k, rng) for k in range(6)]
    assert all(0.5 * min(5, 2**k) <= d[k] <= min(5, 2**k) for k in range(6))
    assert len({round(x, 6) for x in d}) == 6  # jittered


def test_transient_then_success_and_exhaustion():
    calls, waits = [], []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise Http(503)
        return "ok"

    assert (
        call_with_retry(flaky, W, RetryPolicy(attempts=4, base_delay_s=1.0), sleep=waits.append)
        == "ok"
    )
    assert len(calls) == 3 and len(waits) == 2 and waits[1] > waits[0] * 0.9
    with pytest.raises(TransientAcquisitionError, match=r"still failing after 3 attempts") as e:
        call_with_retry(
            lambda: (_ for _ in ()).throw(Http(503)),
            W,
            RetryPolicy(attempts=3),
            sleep=lambda s: None,
        )
    assert "esa-worldcover" in str(e.value) and "2021-01-01..2021-12-31" in str(e.value)


def test_permanent_fails_at_once_naming_the_request():
    calls = []

    def forbidden():
        calls.append(1)
        raise Http(403)

    with pytest.raises(PermanentAcquisitionError) as e:
        call_with_retry(forbidden, W, RetryPolicy(attempts=5), sleep=lambda s: None)
    assert calls == [1]
    msg = str(e.value)
    assert (
        "HTTP 403" in msg
        and "esa-worldcover" in msg
        and "area [1, 2, 3, 4]" in msg
        and "2021-01-01" in msg
    )
    assert http_status(e.value.__cause__) == 403


def test_policy_rejects_nonsense():
    with pytest.raises(ValueError, match="attempts"):
        RetryPolicy(attempts=0)
