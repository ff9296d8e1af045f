"""/v1/batches: many scans at once (by id, or everything new under an inbox prefix)."""
from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException

from api.auth import current_tenant
from api.dependencies import services
from api.schemas import BatchRequest, BatchSummary
from services.context import Services
from services.inbox import batch_from_inbox, check_prefix
from services.records import BatchRecord
from services.storage import NotFound
from services.webhooks import WebhookRejected, check_webhook_url

router = APIRouter(prefix="/v1/batches", tags=["batches"])


@router.post("", status_code=202, response_model=BatchSummary)
def create_batch(body: BatchRequest, tenant: str = Depends(current_tenant),
                 svc: Services = Depends(services)) -> BatchSummary:
    if (body.scan_ids is None) == (body.inbox_prefix is None):
        raise HTTPException(422, "give exactly one of scan_ids or inbox_prefix")
    if body.webhook_url:
        try:
            check_webhook_url(body.webhook_url, svc.settings)
        except WebhookRejected as error:
            raise HTTPException(422, str(error)) from None
    if body.scan_ids is not None:
        try:
            batch = svc.jobs.create_batch(tenant, body.scan_ids, body.options, body.webhook_url)
        except (ValueError, NotFound):
            raise HTTPException(422, "every scan_id must name one of your scans") from None
    else:
        try:
            prefix = check_prefix(body.inbox_prefix)
        except ValueError as error:
            raise HTTPException(422, str(error)) from None
        batch = batch_from_inbox(svc, tenant, prefix, body.options, body.webhook_url)
    return summarise(svc, batch)


@router.get("/{batch_id}", response_model=BatchSummary)
def get_batch(batch_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> BatchSummary:
    try:
        batch = svc.records.get_batch(tenant, batch_id)
    except (ValueError, NotFound):
        raise HTTPException(404, "no such batch") from None
    return summarise(svc, batch)


def summarise(svc: Services, batch: BatchRecord) -> BatchSummary:
    counts = {state: 0 for state in ("queued", "running", "succeeded", "failed", "canceled")}
    pooled = {"points_in": 0, "points_removed": 0, "seconds": 0.0}
    for job_id in batch.job_ids:
        try:
            job = svc.records.get_job(batch.tenant, job_id)
        except NotFound:
            counts["deleted"] = counts.get("deleted", 0) + 1
            continue
        counts[job.state] += 1
        if job.state == "succeeded" and job.metrics:
            pooled["points_in"] += job.metrics.get("points_in", 0)
            pooled["points_removed"] += job.metrics.get("points_removed", 0)
            pooled["seconds"] += job.metrics.get("seconds", {}).get("total", 0.0)
    pooled["removed_share"] = pooled["points_removed"] / pooled["points_in"] if pooled["points_in"] else 0.0
    return BatchSummary(id=batch.id, created_at=batch.created_at, jobs=len(batch.job_ids),
                        job_ids=batch.job_ids, counts=counts, metrics=pooled, inbox_prefix=batch.inbox_prefix)
