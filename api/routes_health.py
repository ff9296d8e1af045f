"""Health, readiness, Prometheus metrics and the service's facts (like NodeODM's /info)."""
from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, PlainTextResponse
from prometheus_client import CollectorRegistry, Gauge, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from api.auth import current_tenant
from api.dependencies import services
from services.context import Services

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz() -> dict:
    """The API process is alive (it answers); says nothing about Redis or storage."""
    return {"status": "ok"}


@router.get("/readyz")
def readyz(svc: Services = Depends(services)) -> JSONResponse:
    checks = {"redis": svc.coordination.ping(), "storage": svc.store.ping()}
    ready = all(checks.values())
    return JSONResponse({"ready": ready, **checks}, status_code=200 if ready else 503)


@router.get("/metrics", response_class=PlainTextResponse)
def metrics(svc: Services = Depends(services)) -> PlainTextResponse:
    # A fresh registry per scrape: the figures live in Redis, shared by every API and worker
    # process, so this process holds no counters of its own that could disagree.
    registry = CollectorRegistry()
    jobs = Gauge("vpr_jobs", "unfinished jobs by state now (queued, running); finished attempts by outcome "
                 "since Redis started (succeeded, failed, canceled)", ["state"], registry=registry)
    stage_sum = Gauge("vpr_stage_seconds_sum", "seconds spent per stage, all jobs", ["stage"], registry=registry)
    stage_count = Gauge("vpr_stage_seconds_count", "stage runs", ["stage"], registry=registry)
    queue = Gauge("vpr_queue_length", "tasks waiting in the queue", registry=registry)
    up = Gauge("vpr_dependency_up", "1 when reachable", ["dependency"], registry=registry)
    redis_up = svc.coordination.ping()
    up.labels("redis").set(int(redis_up))
    up.labels("storage").set(int(svc.store.ping()))
    if redis_up:
        for state in ("queued", "running", "succeeded", "failed", "canceled"):
            jobs.labels(state).set(0)
        for state, count in svc.coordination.state_counts().items():
            jobs.labels(state).set(count)
        for stage, (seconds, count) in svc.coordination.stage_seconds().items():
            stage_sum.labels(stage).set(seconds)
            stage_count.labels(stage).set(count)
        queue.set(svc.coordination.queue_length())
    return PlainTextResponse(generate_latest(registry), media_type=CONTENT_TYPE_LATEST)


@router.get("/v1/info", tags=["info"])
def info(request: Request, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> dict:
    return {"version": request.app.version, "tenant": tenant,
            "queue_length": svc.coordination.queue_length(),
            "max_upload_bytes": svc.settings.max_upload_bytes, "max_points": svc.settings.max_points,
            "artifacts": ["cleaned", "labels", "scores", "virtual", "report", "preview"]}
