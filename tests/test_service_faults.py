"""Faults the service must survive, shown with real processes (issue 6): a worker SIGKILLed mid-job,
Redis restarted, the S3 server away for 20 s, the API restarted, a task delivered twice, a job past
its time limit, a stage that runs on and on (its stacks reach the log). This stack has its own Redis
(so it can be restarted), two workers, short leases and a stall report after 1 s.
"""
import glob
import os
import signal
import time

import httpx
import numpy as np
import pytest

from services.celery_config import RUN_JOB
from services.storage import keys
from tests.conftest import mirror_room
from tests.service_client import Api
from tests.stack import Stack, wait_for
from tests.test_service_schedule import Receiver


@pytest.fixture(scope="module")
def faults(tmp_path_factory):
    stack = Stack(tmp_path_factory.mktemp("faults"), VPR_LEASE_SECONDS="4", VPR_RECOVER_INTERVAL_SECONDS="2",
                  VPR_INBOX_ENABLED="false", VPR_STORAGE_RETRIES="8",
                  VPR_STALL_REPORT_SECONDS="1")
    try:
        stack.start_redis()
        stack.start_s3()
        stack.start_worker("worker-a")
        stack.start_worker("worker-b")
        stack.start_beat()
        stack.start_api()
        yield stack
    finally:
        stack.close()


@pytest.fixture(scope="module")
def api(faults):
    return Api(faults.url, "acme-key")


@pytest.fixture(scope="module")
def big_scan(tmp_path_factory):
    """About 2M points: a job long enough (seconds) to be hit while it runs."""
    points, _ = mirror_room(seed=11, n_box=800_000, n_wall=400_000)
    path = tmp_path_factory.mktemp("big") / "big.npy"
    np.save(path, points.astype(np.float32))
    return path


def artifact_objects(stack, job_id):
    prefix = keys.job_prefix("acme", job_id) + "artifacts/"
    return sorted(o.object_name[len(prefix):] for o in stack.store().list(prefix, recursive=True))


def running(api, job_id):
    return api.wait(job_id, states=("running", "succeeded", "failed"), timeout=60)


def test_worker_sigkilled_mid_job_is_redelivered_and_succeeds(faults, api, big_scan):
    scan = api.upload(big_scan)
    job = api.submit(scan["id"])
    now = running(api, job["id"])
    assert now["state"] == "running" and now["worker"]
    os.kill(int(now["worker"].rsplit(":", 1)[1]), signal.SIGKILL)
    done = api.wait(job["id"], timeout=180)
    assert done["state"] == "succeeded", done
    assert done["deliveries"] == 2 and done["worker"] != now["worker"]
    assert artifact_objects(faults, job["id"]) == sorted(done["artifacts"])


def test_redis_restart_loses_no_queued_or_running_job(faults, api, big_scan):
    scan = api.upload(big_scan)
    jobs = [api.submit(scan["id"])["id"] for _ in range(3)]  # two run, one waits in the queue
    running(api, jobs[0])
    faults.restart("redis", down_seconds=2)
    for job_id in jobs:
        assert api.wait(job_id, timeout=240)["state"] == "succeeded"


def test_storage_outage_retries_the_job_and_uploads_get_503(faults, api, big_scan, tmp_path):
    scan = api.upload(big_scan)
    job = api.submit(scan["id"])
    running(api, job["id"])
    faults.stop("s3")
    started = time.monotonic()
    small = tmp_path / "small.npy"
    np.save(small, np.random.default_rng(0).normal(size=(1000, 3)))
    with open(small, "rb") as handle:
        response = api.http.post("/v1/scans", files={"file": ("small.npy", handle)})
    assert response.status_code == 503 and "retry later" in response.json()["detail"]
    assert time.monotonic() - started < 15  # a clear answer, not a hang
    assert httpx.get(faults.url + "/readyz").status_code == 503
    time.sleep(max(0.0, 20 - (time.monotonic() - started)))
    faults.start_s3()
    # The restarted S3 server (SeaweedFS) can refuse connections again after it first answers:
    # two clean-clone runs got a 503 on a job poll after /readyz was 200 again. api.wait retries
    # 503s, as the API asks clients to; the job itself must still succeed.
    wait_for(lambda: httpx.get(faults.url + "/readyz").status_code == 200, 60, "the API's readiness")
    assert api.wait(job["id"], timeout=240)["state"] == "succeeded"


def test_api_restart_leaves_running_jobs_alone(faults, api, big_scan):
    scan = api.upload(big_scan)
    job = api.submit(scan["id"])
    running(api, job["id"])
    faults.restart("api")
    assert api.wait(job["id"], timeout=180)["state"] == "succeeded"


def test_a_task_delivered_twice_has_one_outcome_and_one_webhook(faults, api, room_scan):
    receiver = Receiver()
    try:
        scan = api.upload(room_scan)
        job = api.submit(scan["id"], webhook_url=receiver.url)
        from services.celery_config import make_celery

        make_celery(faults.settings()).send_task(RUN_JOB, args=["acme", job["id"], job["attempt"]])
        done = api.wait(job["id"], timeout=120)
        time.sleep(3)  # the second delivery waits for the first's lease, then finds the job done
        assert done["state"] == "succeeded" and api.job(job["id"])["deliveries"] == 1
        assert len(receiver.requests) == 1
        assert artifact_objects(faults, job["id"]) == sorted(done["artifacts"])
    finally:
        receiver.close()


def worker_log_sizes(stack) -> dict:
    return {path: path.stat().st_size for path in stack.logs.glob("worker*.log")}


def written_since(sizes: dict) -> str:
    """What each worker's log gained since `sizes` (worker_log_sizes)."""
    out = []
    for path, size in sizes.items():
        with open(path, "rb") as log:
            log.seek(size)
            out.append(log.read().decode(errors="replace"))
    return "".join(out)


def test_a_long_stage_writes_every_threads_stack_to_the_worker_log(faults, api, big_scan):
    """A hung job and a slow one both read "running"; the stall report (after 1 s in this stack)
    shows where each thread is. The job is not disturbed, and the timer ends with the job."""
    before = worker_log_sizes(faults)
    job = api.wait(api.submit(api.upload(big_scan)["id"])["id"], timeout=180)
    assert job["state"] == "succeeded", job
    written = written_since(before)
    assert f"job {job['id']} attempt 1: inference (its stack goes to this log if it lasts over 1 s)" in written
    dump = written[written.index("Timeout (0:00:01)!"):]
    assert "most recent call first" in dump and "worker/runner.py" in dump, dump[:3000]
    # Idle workers write nothing more: the timer stopped when the job ended.
    settled = worker_log_sizes(faults)
    time.sleep(3)
    assert "Timeout (" not in written_since(settled)


def test_a_job_past_its_time_limit_fails_and_its_process_is_replaced(tmp_path, big_scan):
    stack = Stack(tmp_path, VPR_JOB_SOFT_TIME_LIMIT="1", VPR_JOB_HARD_TIME_LIMIT="30",
                  VPR_INBOX_ENABLED="false", VPR_LEASE_SECONDS="4")
    try:
        stack.start_s3()
        stack.start_worker()
        stack.start_api()
        api = Api(stack.url, "acme-key")
        scan = api.upload(big_scan)
        job = api.wait(api.submit(scan["id"])["id"], timeout=120)
        assert job["state"] == "failed" and job["error"]["code"] == "time_limit", job
        assert "time limit of 1 s" in job["error"]["message"]
        first_pid = int(job["worker"].rsplit(":", 1)[1])
        # The pool notices the exit and starts a fresh process in its place.
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (first_pid in stack.worker_pids() or not stack.worker_pids()):
            time.sleep(0.5)
        assert first_pid not in stack.worker_pids() and stack.worker_pids()
        assert not glob.glob(f"/tmp/vpr-job-{job['id']}-*")  # nothing left on disk
        assert artifact_objects(stack, job["id"]) == []
    finally:
        stack.close()
