"""Scheduled bulk cleanup (beat over the inboxes) and webhooks, through the running service."""
import json
import threading
import time
from datetime import datetime, timezone
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from services.storage import keys
from services.webhooks import verify


class Receiver:
    """A webhook receiver on 127.0.0.1 that answers 500 to the first `fail_first` requests."""

    def __init__(self, fail_first: int = 0):
        self.requests: list[tuple[dict, bytes]] = []
        self.received_at: list[datetime] = []
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802
                body = self.rfile.read(int(self.headers["Content-Length"]))
                receiver.received_at.append(datetime.now(timezone.utc))
                receiver.requests.append((dict(self.headers), body))
                self.send_response(500 if len(receiver.requests) <= fail_first else 200)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()
        self.url = f"http://127.0.0.1:{self.server.server_port}/hook"

    def close(self):
        self.server.shutdown()


@pytest.fixture
def receiver():
    server = Receiver(fail_first=1)
    yield server
    server.close()


def wait_until(check, timeout=60):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.25)
    raise TimeoutError("condition not met")


def test_webhook_is_signed_and_retried_after_a_failure(acme, service, room_scan, receiver):
    scan = acme.upload(room_scan)
    job = acme.wait(acme.submit(scan["id"], webhook_url=receiver.url)["id"])
    wait_until(lambda: len(receiver.requests) >= 2)
    time.sleep(1.0)  # a third delivery would show up here
    assert len(receiver.requests) == 2
    (first_headers, first_body), (headers, body) = receiver.requests
    assert json.loads(body)["id"] == job["id"] and json.loads(body)["state"] == "succeeded"
    assert first_headers["X-VPR-Delivery"] == headers["X-VPR-Delivery"]
    assert verify(body, service.env["VPR_WEBHOOK_SECRET"], headers)
    assert not verify(body + b" ", service.env["VPR_WEBHOOK_SECRET"], headers)
    outcome = wait_until(lambda: acme.job(job["id"])["webhook"])
    assert outcome["delivered"] and outcome["attempts"] == 2


def test_a_finished_jobs_webhook_does_not_wait_behind_queued_jobs(acme, room_scan):
    # One worker, five jobs queued at once: the first one's webhook goes to the control queue,
    # which the worker always looks at first, so it is sent before any of the other four jobs
    # starts (on the job queue it would come after all of them; with the two queues taken in
    # turn, after one more job for each periodic task queued ahead of it on the control queue).
    receiver = Receiver()
    try:
        scan = acme.upload(room_scan)
        first = acme.submit(scan["id"], webhook_url=receiver.url)
        behind = [acme.submit(scan["id"]) for _ in range(4)]
        wait_until(lambda: receiver.requests)
        assert json.loads(receiver.requests[0][1])["id"] == first["id"]
        done = [acme.wait(job["id"]) for job in behind]
        assert all(job["state"] == "succeeded" for job in done)
        started = [datetime.fromisoformat(job["started_at"]) for job in done]
        assert all(start > receiver.received_at[0] for start in started), \
            (receiver.received_at[0].isoformat(), [job["started_at"] for job in done])
    finally:
        receiver.close()


def test_webhook_url_must_be_http(acme, room_scan):
    scan = acme.upload(room_scan)
    response = acme.http.post("/v1/jobs", json={"scan_id": scan["id"], "webhook_url": "file:///etc/passwd"})
    assert response.status_code == 422


def test_beat_processes_an_inbox_scan_exactly_once(acme, service, room_scan):
    store = service.store()
    inbox_key = keys.inbox("acme") + "site-7/level 2.npy"
    store.put_bytes(inbox_key, room_scan.read_bytes())
    outbox_key = keys.outbox("acme") + "site-7/level 2.npy"
    wait_until(lambda: store.exists(outbox_key), timeout=90)
    cleaned = np.load(__import__("io").BytesIO(store.get_bytes(outbox_key)))
    assert 0 < len(cleaned) <= len(np.load(room_scan))
    interval = float(service.env["VPR_INBOX_INTERVAL_SECONDS"])
    time.sleep(3 * interval)  # several more beats pass over the same inbox
    scans = acme.http.get("/v1/scans", params={"limit": 200}).json()["items"]
    taken = [s for s in scans if s["source"] == "inbox" and s["inbox_key"] == inbox_key]
    assert len(taken) == 1
    jobs = acme.http.get("/v1/jobs", params={"scan_id": taken[0]["id"]}).json()["items"]
    assert len(jobs) == 1 and jobs[0]["state"] == "succeeded"


def test_a_bad_inbox_file_is_refused_once_and_not_retried(acme, service):
    store = service.store()
    bad_key = keys.inbox("acme") + "broken.las"
    store.put_bytes(bad_key, b"LASF" + b"\0" * 40)
    interval = float(service.env["VPR_INBOX_INTERVAL_SECONDS"])
    time.sleep(3 * interval)
    scans = acme.http.get("/v1/scans", params={"limit": 200}).json()["items"]
    assert not [s for s in scans if s.get("inbox_key") == bad_key]
    seen = [o.object_name for o in store.list("acme/inbox-seen/")]
    refusals = [store.get_json(name) for name in seen]
    assert [r for r in refusals if r["key"] == bad_key and "refused" in r]


def test_canceling_a_queued_job_sends_its_webhook(acme, room_scan, tmp_path):
    from tests.conftest import mirror_room

    points, _ = mirror_room(seed=9, n_box=400_000, n_wall=600_000)
    big = tmp_path / "big.npy"
    np.save(big, points.astype(np.float32))
    receiver = Receiver()
    try:
        running = acme.submit(acme.upload(big)["id"])
        waiting = acme.submit(acme.upload(room_scan)["id"], webhook_url=receiver.url)
        acme.wait(running["id"], states=("running",), timeout=60)
        assert acme.http.post(f"/v1/jobs/{waiting['id']}/cancel").json()["state"] == "canceled"
        wait_until(lambda: receiver.requests)
        body = json.loads(receiver.requests[0][1])
        assert body["id"] == waiting["id"] and body["state"] == "canceled"
        acme.wait(running["id"])
        time.sleep(1.0)
        assert len(receiver.requests) == 1
    finally:
        receiver.close()
