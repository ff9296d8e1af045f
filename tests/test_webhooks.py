"""Webhook delivery against a real HTTP receiver on 127.0.0.1: signature, retries, refusals."""
import hashlib
import hmac
import json
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from services.settings import Settings
from services.webhooks import (DELIVERY_HEADER, SIGNATURE_HEADER, TIMESTAMP_HEADER, WebhookRejected,
                               check_webhook_url, deliver, sign, verify)

SECRET = "test-secret"
JOB = {"id": "job-123", "state": "succeeded", "scan_id": "scan-9", "progress": 100}


class Receiver:
    """An HTTP server that answers POSTs from a script of (status, headers) and records requests."""

    def __init__(self, script=()):
        self.script = list(script)
        self.requests: list[dict] = []
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                receiver.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
                status, headers = receiver.script.pop(0) if receiver.script else (200, {})
                self.send_response(status)
                for name, value in headers.items():
                    self.send_header(name, value)
                self.send_header("Content-Length", "0")
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/hook"
        self.thread = threading.Thread(target=self.server.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def make_receiver():
    receivers = []

    def make(*script):
        receivers.append(Receiver(script))
        return receivers[-1]
    yield make
    for receiver in receivers:
        receiver.close()


@pytest.fixture
def settings():
    return Settings(webhook_secret=SECRET, webhook_retries=3, webhook_backoff_seconds=0.5,
                    webhook_timeout_seconds=5.0, webhook_allowed_hosts="")


class RecordingSleep:
    def __init__(self):
        self.waits: list[float] = []

    def __call__(self, seconds: float) -> None:
        self.waits.append(seconds)


def test_delivery_arrives_signed_and_verifiable(make_receiver, settings):
    receiver = make_receiver()
    result = deliver(receiver.url, JOB, settings, sleep=RecordingSleep())
    assert result.delivered and result.attempts == 1 and result.status == 200 and result.error is None
    (request,) = receiver.requests
    assert json.loads(request["body"]) == JOB
    headers = request["headers"]
    assert headers["Content-Type"] == "application/json"
    assert headers[DELIVERY_HEADER] == "job-123.succeeded" == result.delivery_id
    # The documented signed string, recomputed here from the raw bytes the receiver got.
    expected = hmac.new(SECRET.encode(), headers[TIMESTAMP_HEADER].encode() + b"." + request["body"],
                        hashlib.sha256).hexdigest()
    assert headers[SIGNATURE_HEADER] == f"sha256={expected}"
    assert verify(request["body"], SECRET, headers)
    assert not verify(request["body"] + b" ", SECRET, headers)          # tampered body
    assert not verify(request["body"], "other-secret", headers)          # wrong secret
    stale = int(headers[TIMESTAMP_HEADER]) + 3600                        # replayed an hour later
    assert not verify(request["body"], SECRET, headers, now=lambda: stale)


def test_sign_covers_the_timestamp():
    assert sign(b"{}", SECRET, "100") != sign(b"{}", SECRET, "101")


def test_receiver_failing_once_gets_the_retry(make_receiver, settings):
    receiver = make_receiver((500, {}))
    sleep = RecordingSleep()
    result = deliver(receiver.url, JOB, settings, sleep=sleep)
    assert result.delivered and result.attempts == 2 and result.status == 200
    assert sleep.waits == [0.5]
    first, second = receiver.requests
    assert first["headers"][DELIVERY_HEADER] == second["headers"][DELIVERY_HEADER]   # receivers dedupe
    assert first["body"] == second["body"]


def test_5xx_and_429_retried_with_exponential_backoff_then_given_up(make_receiver, settings):
    receiver = make_receiver((503, {}), (429, {"Retry-After": "7"}), (500, {}), (502, {}))
    sleep = RecordingSleep()
    result = deliver(receiver.url, JOB, settings, sleep=sleep)
    assert not result.delivered and result.attempts == 4 == len(receiver.requests)
    assert result.status == 502 and "gave up after 4 attempts" in result.error
    assert sleep.waits == [0.5, 7.0, 2.0]       # 0.5 * 2**k, raised to the receiver's Retry-After


def test_connection_refused_is_retried(settings):
    with socket.socket() as probe:              # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    sleep = RecordingSleep()
    result = deliver(f"http://127.0.0.1:{port}/hook", JOB, settings, sleep=sleep)
    assert not result.delivered and result.attempts == 4 and result.status is None
    assert "ConnectError" in result.error
    assert sleep.waits == [0.5, 1.0, 2.0]


def test_4xx_is_not_retried(make_receiver, settings):
    receiver = make_receiver((400, {}))
    sleep = RecordingSleep()
    result = deliver(receiver.url, JOB, settings, sleep=sleep)
    assert not result.delivered and result.attempts == 1 and result.status == 400
    assert "not retried" in result.error and sleep.waits == []


def test_redirect_to_another_host_is_not_followed(make_receiver, settings):
    elsewhere = make_receiver()
    receiver = make_receiver((302, {"Location": elsewhere.url.replace("127.0.0.1", "localhost")}))
    result = deliver(receiver.url, JOB, settings, sleep=RecordingSleep())
    assert not result.delivered and result.attempts == 1 and result.status == 302
    assert "redirects are not followed" in result.error
    assert elsewhere.requests == []


@pytest.mark.parametrize("url, fragment", [
    ("ftp://127.0.0.1/hook", "http or https"),
    ("file:///etc/passwd", "http or https"),
    ("javascript:alert(1)", "http or https"),
    ("127.0.0.1:8000/hook", "http or https"),
    ("http:///hook", "no host"),
    ("http://host:port/", "not a valid URL"),
])
def test_bad_urls_are_refused(url, fragment, settings):
    with pytest.raises(WebhookRejected, match=fragment):
        check_webhook_url(url, settings)


def test_allow_list(make_receiver):
    settings = Settings(webhook_secret=SECRET, webhook_allowed_hosts="hooks.example.com, 127.0.0.1")
    check_webhook_url("https://HOOKS.example.com./x", settings)        # case and trailing dot
    check_webhook_url("http://127.0.0.1:9/x", settings)
    for url in ("https://evil.example.com/x", "http://localhost/x", "http://hooks.example.com.evil.net/"):
        with pytest.raises(WebhookRejected, match="not in the allowed hosts"):
            check_webhook_url(url, settings)
    # deliver() checks again and makes no request to a refused host.
    receiver = make_receiver()
    result = deliver(receiver.url.replace("127.0.0.1", "localhost"), JOB, settings, sleep=RecordingSleep())
    assert not result.delivered and result.attempts == 0 and receiver.requests == []
    assert "not in the allowed hosts" in result.error
