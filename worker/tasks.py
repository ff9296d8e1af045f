"""The tasks: run a job, deliver its webhook, scan the inboxes, re-send jobs Redis lost."""
from __future__ import annotations

import logging
import os
from functools import lru_cache

from redis.exceptions import RedisError

from services.celery_config import DELIVER_WEBHOOK, RECOVER_JOBS, RUN_JOB, RUN_STATION, SCAN_INBOXES
from services.context import build_services
from services.storage import NotFound, StorageUnavailable
from worker.celery_app import app, settings
from worker.runner import JobRunner

log = logging.getLogger("vpr.worker")


@lru_cache(maxsize=1)
def services():
    return build_services(settings)


def tenants() -> list[str]:
    return list(settings.tenant_keys())


@app.task(name=RUN_JOB, bind=True, max_retries=settings.storage_retries)
def run_job(self, tenant: str, job_id: str, attempt: int, continuation: bool = False) -> str:
    try:
        outcome = JobRunner(services(), tenant, job_id, attempt, continuation).run()
    except (StorageUnavailable, RedisError) as error:
        # Storage or Redis away: the whole delivery runs again later (it is idempotent), after
        # 2, 4, 8, 15, 15 ... s. Once retries are spent the job is left to the recovery sweep.
        log.warning("job %s: %s; retry %d", job_id, error, self.request.retries + 1)
        raise self.retry(exc=error, countdown=min(15, 2 ** (self.request.retries + 1)))
    log.info("job %s attempt %d: %s", job_id, attempt, outcome)
    if outcome == "time_limit":
        # Torch or a reader interrupted mid-call is not trusted with the next job: this process
        # leaves (its temporary files and lease are already released) and the pool starts a fresh
        # one. The task comes back once, finds the job failed, and is dropped.
        log.warning("job %s hit its time limit: replacing this worker process", job_id)
        os._exit(1)
    return outcome


@app.task(name=RUN_STATION, bind=True, max_retries=settings.storage_retries)
def run_station(self, tenant: str, job_id: str, attempt: int, station: int) -> str:
    from worker.stations import run_station as run

    try:
        return run(services(), tenant, job_id, attempt, station, app)
    except (StorageUnavailable, RedisError) as error:
        raise self.retry(exc=error, countdown=min(15, 2 ** (self.request.retries + 1)))


@app.task(name=DELIVER_WEBHOOK)
def deliver_webhook(tenant: str, job_id: str, attempt: int) -> bool:
    from services.webhooks import deliver

    svc = services()
    try:
        job = svc.records.get_job(tenant, job_id)
    except NotFound:
        return False
    if job.attempt != attempt or not job.webhook_url:
        return False
    result = deliver(job.webhook_url, job.public(), settings,
                     delivery_id=f"{job.id}.{job.attempt}.{job.state}")
    job = svc.records.get_job(tenant, job_id)
    job.webhook = {"delivered": result.delivered, "attempts": result.attempts,
                   "status": result.status, "error": result.error}
    svc.records.put_job(job)
    return result.delivered


@app.task(name=SCAN_INBOXES)
def scan_inboxes() -> dict:
    from services.inbox import scan_inboxes as scan

    return scan(services(), tenants())


@app.task(name=RECOVER_JOBS)
def recover_jobs() -> list:
    return services().jobs.recover(tenants())
