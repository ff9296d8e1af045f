"""200 small jobs across 2 workers: every one succeeds, none is lost, none runs twice."""
import numpy as np
import pytest

from services.storage import keys
from tests.service_client import Api
from tests.stack import Stack

JOBS = 200


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory):
    # A stage past 60 s is a hang here (a job takes well under a second): its stacks then reach
    # the failure message.
    stack = Stack(tmp_path_factory.mktemp("load"), VPR_INBOX_ENABLED="false", VPR_STALL_REPORT_SECONDS="60")
    try:
        stack.start_s3()
        stack.start_worker("worker-a")
        stack.start_worker("worker-b")
        stack.start_beat()
        stack.start_api()
        yield stack
    finally:
        stack.close()


def test_two_hundred_jobs_all_succeed_once(two_workers, tmp_path):
    api = Api(two_workers.url, "acme-key")
    path = tmp_path / "small.npy"
    rng = np.random.default_rng(7)
    np.save(path, rng.normal(scale=5.0, size=(3000, 3)).astype(np.float32))
    scan = api.upload(path)
    submitted = [api.submit(scan["id"])["id"] for _ in range(JOBS)]
    assert len(set(submitted)) == JOBS
    try:
        finished = [api.wait(job_id, timeout=600) for job_id in submitted]
    except TimeoutError as error:
        pytest.fail(f"{error}\n{two_workers.stall_reports()}")
    assert all(job["state"] == "succeeded" for job in finished), [j["error"] for j in finished if j["error"]]
    assert all(job["deliveries"] == 1 for job in finished)
    assert len({job["worker"] for job in finished}) >= 2  # both workers took jobs
    listed, cursor = [], None
    while True:
        body = api.http.get("/v1/jobs", params={"limit": 200, **({"cursor": cursor} if cursor else {})}).json()
        listed += [job["id"] for job in body["items"]]
        cursor = body["next_cursor"]
        if not cursor:
            break
    assert sorted(listed) == sorted(submitted)
    store = two_workers.store()
    for job in finished[:20]:
        prefix = keys.job_prefix("acme", job["id"]) + "artifacts/"
        assert sorted(o.object_name[len(prefix):] for o in store.list(prefix)) == sorted(job["artifacts"])
    # No job is left marked unfinished (SeaweedFS lists an emptied folder as a prefix: not an object).
    assert not [o for o in store.list("acme/active/") if not o.is_dir]
