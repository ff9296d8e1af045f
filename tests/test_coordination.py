"""Job-state accounting in the real Redis of the machine: what /metrics reports stays bounded by
the unfinished jobs, and an outcome recorded twice (worker and job service both record it) counts
once."""
import uuid

import pytest
import redis

from services.coordination import Coordination
from services.settings import Settings


@pytest.fixture
def coordination():
    settings = Settings(queue=f"test-coordination-{uuid.uuid4().hex[:8]}")
    coordination = Coordination(settings)
    if not coordination.ping():
        pytest.fail("Redis at 127.0.0.1:6379 is not reachable (the test suite needs it)")
    yield coordination
    keys = list(coordination.redis.scan_iter(match=coordination.prefix + "*"))
    if keys:
        coordination.redis.delete(*keys)


def test_finished_jobs_leave_the_state_hash_and_count_once_per_attempt(coordination):
    for n in range(50):
        job = f"job-{n}"
        for state in ("queued", "running", "succeeded", "succeeded"):   # the outcome recorded twice
            coordination.record_state(job, state, attempt=1)
    coordination.record_state("slow", "queued", attempt=1)
    coordination.record_state("busy", "running", attempt=1)
    assert coordination.redis.hlen(coordination.key("job-states")) == 2
    assert coordination.state_counts() == {"queued": 1, "running": 1, "succeeded": 50}

    # A failed attempt retried: the failure stays counted, the retry is unfinished, then succeeds.
    coordination.record_state("flaky", "failed", attempt=1)
    coordination.record_state("flaky", "queued", attempt=2)
    assert coordination.state_counts() == {"queued": 2, "running": 1, "succeeded": 50, "failed": 1}
    coordination.record_state("flaky", "succeeded", attempt=2)
    coordination.record_state("slow", "canceled", attempt=1)
    assert coordination.state_counts() == {"running": 1, "succeeded": 51, "failed": 1, "canceled": 1}

    coordination.forget_job("busy")        # a deleted job
    assert coordination.state_counts() == {"succeeded": 51, "failed": 1, "canceled": 1}
    guard_ttl = coordination.redis.ttl(coordination.key("once", "outcome", "job-0", "1"))
    assert 0 < guard_ttl <= Coordination.OUTCOME_GUARD_SECONDS   # the once-guards expire


def test_an_unreachable_redis_is_an_error_the_callers_can_catch():
    coordination = Coordination(Settings(redis_url="redis://127.0.0.1:1/0"))
    assert not coordination.ping()
    with pytest.raises(redis.RedisError):
        coordination.record_state("job", "succeeded", attempt=1)
