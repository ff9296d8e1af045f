"""A job's life outside the worker: creation (idempotent), dispatch, cancel, retry, delete, and the
sweep that re-dispatches jobs whose task Redis lost.

The API and beat call these; the worker owns the states running -> succeeded/failed/canceled.
"""
from __future__ import annotations

import hashlib
import json
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from services.celery_config import DELIVER_WEBHOOK, RUN_JOB
from services.coordination import Coordination
from services.records import BatchRecord, JobRecord, Records, new_id, now
from services.storage import NotFound, ObjectStore, keys

OUTPUT_FORMATS = ("same", "npy", "ply", "text", "las", "laz", "pcd", "e57", "ptx", "pts")


class JobOptions(BaseModel):
    """What a job may change about the cleaning: the same choices `vpr clean` offers."""
    model_config = ConfigDict(extra="forbid")

    threshold: float | None = Field(None, ge=0.0, le=1.0)
    rule: Literal["eq5", "nearest_sampled", "refined", "voted"] | None = Field(
        None, description="unprojection rule (default: the model's own); the threshold follows it")
    origin: list[float] | None = None
    output_format: str = "same"
    mark: bool = False
    intensity: bool = Field(True, description="read the scan's intensity where the model has an intensity vote "
                                              "(false: geometry alone, as `vpr clean --no-intensity`)")
    region_gate: bool = Field(True, description="remove a point only as part of a ghost region, where the model has "
                                                "a region gate (false: every point at or above the threshold, as "
                                                "`vpr clean --no-region-gate`)")

    @field_validator("origin")
    @classmethod
    def _three_finite(cls, value):
        if value is not None and (len(value) != 3 or not all(abs(v) < 1e12 for v in value)):
            raise ValueError("origin must be three finite numbers [x, y, z]")
        return value

    @field_validator("output_format")
    @classmethod
    def _known_format(cls, value):
        if value not in OUTPUT_FORMATS:
            raise ValueError(f"output_format must be one of {', '.join(OUTPUT_FORMATS)}")
        return value


class IdempotencyConflict(ValueError):
    """The same Idempotency-Key was used before with a different request."""


class Jobs:
    def __init__(self, store: ObjectStore, records: Records, coordination: Coordination, celery):
        self.store, self.records, self.coordination, self.celery = store, records, coordination, celery

    # -- creation ------------------------------------------------------------------------
    def create(self, tenant: str, scan_id: str, options: JobOptions, webhook_url: str | None = None,
               idempotency_key: str | None = None, batch_id: str | None = None,
               outbox_key: str | None = None) -> tuple[JobRecord, bool]:
        """(job, created): with an idempotency key seen before, the job it made (created False)."""
        self.records.get_scan(tenant, scan_id)  # NotFound for a scan that is not this tenant's
        request = json.dumps({"scan_id": scan_id, "options": options.model_dump(),
                              "webhook_url": webhook_url}, sort_keys=True)
        if idempotency_key is None:
            return self._create(tenant, scan_id, options, webhook_url, batch_id, outbox_key), True
        digest = hashlib.sha256(f"{tenant}\0{idempotency_key}".encode()).hexdigest()
        marker = keys.idempotency(tenant, digest)
        # The lock makes two simultaneous requests with one key create one job, not two.
        with self.coordination.lock(f"idem:{digest}"):
            try:
                seen = self.store.get_json(marker)
            except NotFound:
                seen = None
            if seen is not None:
                if seen["request"] != hashlib.sha256(request.encode()).hexdigest():
                    raise IdempotencyConflict("this Idempotency-Key was used for a different request")
                try:
                    return self.records.get_job(tenant, seen["job_id"]), False
                except NotFound:
                    pass  # the job was deleted since: the key makes a new one
            job = self._create(tenant, scan_id, options, webhook_url, batch_id, outbox_key)
            self.store.put_json(marker, {"job_id": job.id,
                                         "request": hashlib.sha256(request.encode()).hexdigest()})
            return job, True

    def _create(self, tenant, scan_id, options, webhook_url, batch_id, outbox_key) -> JobRecord:
        job = JobRecord(id=new_id(), tenant=tenant, scan_id=scan_id, options=options.model_dump(),
                        webhook_url=webhook_url, batch_id=batch_id, outbox_key=outbox_key)
        self.records.put_job(job)
        self.store.put_bytes(self.active_key(job), b"")
        self.dispatch(job)
        return job

    @staticmethod
    def active_key(job: JobRecord) -> str:
        """One empty object per unfinished job: the recovery sweep lists these, not every job."""
        return f"{job.tenant}/active/{job.id}"

    def dispatch(self, job: JobRecord) -> None:
        """Sends the job's task. Redis being down is not an error here: the job stays queued in
        its record, and the recovery sweep sends it once Redis is back."""
        try:
            self.celery.send_task(RUN_JOB, args=[job.tenant, job.id, job.attempt])
            self.coordination.redis.set(self.coordination.key("dispatched", job.id, str(job.attempt)), "1",
                                        ex=self._dispatch_ttl())
            self.coordination.record_state(job.id, job.state, job.attempt)
        except Exception:  # noqa: BLE001 - kombu raises many types for a broker that is away
            pass

    def _dispatch_ttl(self) -> int:
        return int(self.celery.conf.broker_transport_options.get("visibility_timeout", 7200)) + 600

    # -- control -------------------------------------------------------------------------
    def cancel(self, job: JobRecord) -> JobRecord:
        """A queued job is canceled at once; a running one at its worker's next stage boundary."""
        if job.final:
            return job
        self.store.put_bytes(keys.job_cancel_marker(job.tenant, job.id), b"")
        if job.state == "queued":
            job.state, job.stage, job.finished_at = "canceled", "canceled", now()
            self.records.put_job(job)
            self._finished(job)
            self.notify(job)
        return job

    def notify(self, job: JobRecord) -> None:
        """One webhook per job outcome, sent by its own task (the worker does the same for the
        outcomes it reaches)."""
        if job.webhook_url and self.coordination.once("webhook", job.id, str(job.attempt)):
            self.celery.send_task(DELIVER_WEBHOOK, args=[job.tenant, job.id, job.attempt])

    def retry(self, job: JobRecord) -> JobRecord:
        """A failed or canceled job runs again, as a new attempt (its old artifacts are replaced)."""
        if job.state not in ("failed", "canceled"):
            raise ValueError(f"only failed or canceled jobs can be retried; this one is {job.state}")
        try:
            self.store.delete(keys.job_cancel_marker(job.tenant, job.id))
        except NotFound:
            pass
        job = job.model_copy(update=dict(state="queued", stage="queued", progress=0, error=None,
                                         started_at=None, finished_at=None, metrics=None, artifacts=[],
                                         webhook=None, attempt=job.attempt + 1))
        self.records.put_job(job)
        self.store.put_bytes(self.active_key(job), b"")
        self.dispatch(job)
        return job

    def delete(self, job: JobRecord) -> None:
        """Removes the job and its artifacts; never the scan."""
        if not job.final:
            self.cancel(job)
        self.store.delete_prefix(keys.job_prefix(job.tenant, job.id))
        try:
            self.store.delete(self.active_key(job))
        except NotFound:
            pass
        self.coordination.forget_job(job.id)

    def _finished(self, job: JobRecord) -> None:
        try:
            self.store.delete(self.active_key(job))
        except NotFound:
            pass
        try:
            self.coordination.record_state(job.id, job.state, job.attempt)
        except Exception:  # noqa: BLE001 - metrics must not fail a state change
            pass

    # -- batches ---------------------------------------------------------------------------
    def create_batch(self, tenant: str, scan_ids: list[str], options: JobOptions,
                     webhook_url: str | None = None, inbox_prefix: str | None = None) -> BatchRecord:
        for scan_id in scan_ids:
            self.records.get_scan(tenant, scan_id)  # every scan must exist before any job starts
        batch = BatchRecord(id=new_id(), tenant=tenant, job_ids=[], inbox_prefix=inbox_prefix)
        for scan_id in scan_ids:
            job, _ = self.create(tenant, scan_id, options, webhook_url, batch_id=batch.id)
            batch.job_ids.append(job.id)
        self.records.put_batch(batch)
        return batch

    # -- recovery ------------------------------------------------------------------------
    def recover(self, tenants: list[str]) -> list[str]:
        """Re-sends every unfinished job that no worker holds and whose task Redis no longer knows
        (a Redis restart empties the queue: the records in the bucket still name the jobs)."""
        sent = []
        for tenant in tenants:
            for item in self.store.list(f"{tenant}/active/"):
                if item.is_dir:
                    continue
                job_id = item.object_name.rsplit("/", 1)[-1]
                try:
                    job = self.records.get_job(tenant, job_id)
                except (NotFound, ValueError):
                    continue
                if job.final:
                    self._finished(job)
                    continue
                redis = self.coordination.redis
                if redis.exists(self.coordination.key("lease", job.id)):
                    continue
                if redis.exists(self.coordination.key("dispatched", job.id, str(job.attempt))):
                    continue
                self.dispatch(job)
                sent.append(job.id)
        return sent
