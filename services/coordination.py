"""What processes coordinate through Redis: job leases, once-only guards, and the counters that
/metrics shows.

Nothing here is the truth about a job (the records in the bucket are): after a Redis restart the
leases and guards are gone, and every user of them falls back to the record's state.
"""
from __future__ import annotations

import threading
import uuid

import redis

from services.records import FINAL_STATES
from services.settings import Settings


class Coordination:
    def __init__(self, settings: Settings):
        self.redis = redis.Redis.from_url(settings.redis_url, socket_timeout=5, socket_connect_timeout=3)
        self.prefix = f"{settings.queue}:"
        self.queue = settings.queue

    def key(self, *parts: str) -> str:
        return self.prefix + ":".join(parts)

    def ping(self) -> bool:
        try:
            return bool(self.redis.ping())
        except redis.RedisError:
            return False

    # -- leases: one worker runs a job at a time, even when Redis delivers its task twice --------
    def acquire_lease(self, job_id: str, ttl: int = 30) -> "Lease | None":
        token = uuid.uuid4().hex
        if self.redis.set(self.key("lease", job_id), token, nx=True, ex=ttl):
            return Lease(self, job_id, token, ttl)
        return None

    # -- once-only guards (a webhook per job outcome, an inbox object per scheduled scan) ------
    def once(self, *parts: str, ttl: int = 7 * 24 * 3600) -> bool:
        """True for the first caller only (until the key expires or Redis restarts)."""
        return bool(self.redis.set(self.key("once", *parts), "1", nx=True, ex=ttl))

    def lock(self, name: str, timeout: int = 30):
        return self.redis.lock(self.key("lock", name), timeout=timeout, blocking_timeout=timeout)

    # -- counters for /metrics -------------------------------------------------------------
    # Unfinished jobs are kept by id (a job moves between queued and running, and its entry is
    # replaced); a job that finishes leaves that hash and adds one to its outcome's counter. So
    # Redis holds one entry per unfinished job and one counter per outcome, not an entry for
    # every job ever run: a service that runs for years would otherwise grow the hash forever.
    # How long the guard that counts an outcome once is kept: longer than any job's retries.
    OUTCOME_GUARD_SECONDS = 7 * 24 * 3600

    def record_state(self, job_id: str, state: str, attempt: int = 0) -> None:
        """The job's state as the API and workers see it change. The outcome of an attempt is
        counted once, however often it is recorded (the worker and the job service both do)."""
        if state not in FINAL_STATES:
            self.redis.hset(self.key("job-states"), job_id, state)
            return
        self.redis.hdel(self.key("job-states"), job_id)
        if self.once("outcome", job_id, str(attempt), ttl=self.OUTCOME_GUARD_SECONDS):
            self.redis.hincrby(self.key("job-outcomes"), state, 1)

    def forget_job(self, job_id: str) -> None:
        self.redis.hdel(self.key("job-states"), job_id)

    def state_counts(self) -> dict[str, int]:
        """Unfinished jobs by state now, and finished attempts by outcome since Redis started."""
        counts: dict[str, int] = {}
        for value in self.redis.hvals(self.key("job-states")):
            state = value.decode()
            counts[state] = counts.get(state, 0) + 1
        for state, count in self.redis.hgetall(self.key("job-outcomes")).items():
            counts[state.decode()] = int(count)
        return counts

    def add_stage_seconds(self, stage: str, seconds: float) -> None:
        pipe = self.redis.pipeline()
        pipe.hincrbyfloat(self.key("stage-seconds-sum"), stage, seconds)
        pipe.hincrby(self.key("stage-seconds-count"), stage, 1)
        pipe.execute()

    def stage_seconds(self) -> dict[str, tuple[float, int]]:
        sums = self.redis.hgetall(self.key("stage-seconds-sum"))
        counts = self.redis.hgetall(self.key("stage-seconds-count"))
        return {k.decode(): (float(v), int(counts.get(k, 0))) for k, v in sums.items()}

    def queue_length(self) -> int:
        return int(self.redis.llen(self.queue))


class Lease:
    """Held while a worker runs a job; renewed by a background thread, so a worker that dies loses
    it within `ttl` seconds and a redelivery can take the job over."""

    def __init__(self, coordination: Coordination, job_id: str, token: str, ttl: int):
        self.coordination, self.job_id, self.token, self.ttl = coordination, job_id, token, ttl
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._renew, daemon=True)
        self._thread.start()

    def _renew(self) -> None:
        key = self.coordination.key("lease", self.job_id)
        while not self._stop.wait(self.ttl / 3):
            try:
                if self.coordination.redis.get(key) in (None, self.token.encode()):
                    # Also re-creates the lease after a Redis restart.
                    self.coordination.redis.set(key, self.token, ex=self.ttl)
            except redis.RedisError:
                pass  # Redis away: the job goes on; its record in the bucket is what counts

    def release(self) -> None:
        self._stop.set()
        try:
            key = self.coordination.key("lease", self.job_id)
            if self.coordination.redis.get(key) == self.token.encode():
                self.coordination.redis.delete(key)
        except redis.RedisError:
            pass
