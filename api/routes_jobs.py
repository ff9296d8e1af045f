"""/v1/jobs: submit (idempotent), inspect, list, cancel, retry, delete, download artifacts."""
from __future__ import annotations

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Response
from fastapi.responses import RedirectResponse, StreamingResponse

from api.auth import current_tenant
from api.dependencies import services
from api.routes_scans import load_scan
from api.schemas import JobList, JobRequest
from services.context import Services
from services.records import ARTIFACT_NAMES, JobRecord, page
from services.storage import NotFound, keys
from services.webhooks import WebhookRejected, check_webhook_url

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

CONTENT_TYPES = {"labels": "application/x-npy", "scores": "application/x-npy",
                 "report": "application/json", "preview": "image/png"}


def load_job(svc: Services, tenant: str, job_id: str) -> JobRecord:
    try:
        return svc.records.get_job(tenant, job_id)
    except (ValueError, NotFound):
        raise HTTPException(404, "no such job") from None


@router.post("", status_code=202)
def submit_job(body: JobRequest, response: Response,
               idempotency_key: str | None = Header(None, max_length=255),
               tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> dict:
    load_scan(svc, tenant, body.scan_id)
    if body.webhook_url:
        try:
            check_webhook_url(body.webhook_url, svc.settings)
        except WebhookRejected as error:
            raise HTTPException(422, str(error)) from None
    job, created = svc.jobs.create(tenant, body.scan_id, body.options, body.webhook_url,
                                   idempotency_key=idempotency_key)
    if not created:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return job.public()


@router.get("/{job_id}")
def get_job(job_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> dict:
    return load_job(svc, tenant, job_id).public()


@router.get("", response_model=JobList)
def list_jobs(state: str | None = Query(None, pattern="^(queued|running|succeeded|failed|canceled)$"),
              scan_id: str | None = Query(None, max_length=64),
              limit: int = Query(50, ge=1, le=200), cursor: str | None = Query(None, max_length=64),
              tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> JobList:
    ids = svc.records.ids(keys.job_prefix(tenant))

    def wanted(job: JobRecord) -> bool:
        return (state is None or job.state == state) and (scan_id is None or job.scan_id == scan_id)

    items, next_cursor = page(ids, lambda i: svc.records.get_job(tenant, i), limit, cursor, wanted)
    return JobList(items=[j.public() for j in items], next_cursor=next_cursor)


@router.post("/{job_id}/cancel", status_code=202)
def cancel_job(job_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> dict:
    return svc.jobs.cancel(load_job(svc, tenant, job_id)).public()


@router.post("/{job_id}/retry", status_code=202)
def retry_job(job_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> dict:
    job = load_job(svc, tenant, job_id)
    try:
        return svc.jobs.retry(job).public()
    except ValueError as error:
        raise HTTPException(409, str(error)) from None


@router.delete("/{job_id}", status_code=204)
def delete_job(job_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> Response:
    svc.jobs.delete(load_job(svc, tenant, job_id))
    return Response(status_code=204)


@router.get("/{job_id}/artifacts/{name}")
def download_artifact(job_id: str, name: str, redirect: bool = Query(False, description="answer with a "
                      "short-lived presigned URL instead of the bytes"),
                      tenant: str = Depends(current_tenant), svc: Services = Depends(services)):
    job = load_job(svc, tenant, job_id)
    if name not in ARTIFACT_NAMES:
        raise HTTPException(404, f"no artifact {name[:40]!r}; names: {', '.join(ARTIFACT_NAMES)}")
    if name not in job.artifacts:
        raise HTTPException(404 if job.final else 409,
                            f"artifact {name!r} does not exist for this job (state {job.state})")
    key = keys.job_artifact(tenant, job.id, name)
    filename = job.files.get(name, name)
    if redirect:
        return RedirectResponse(svc.store.presigned_get(key, filename), status_code=307)
    size = svc.store.size(key)
    return StreamingResponse(svc.store.stream(key), media_type=CONTENT_TYPES.get(name, "application/octet-stream"),
                             headers={"Content-Disposition": f'attachment; filename="{filename}"',
                                      "Content-Length": str(size)})
