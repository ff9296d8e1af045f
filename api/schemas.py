"""Request and response bodies of the API (OpenAPI at /docs)."""
from __future__ import annotations

import math

from fastapi import HTTPException
from pydantic import BaseModel, ConfigDict, Field

from services.jobs import JobOptions


def parse_origin_field(text: str | None) -> list[float] | None:
    if text is None or not text.strip():
        return None
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise HTTPException(422, f"origin must be three numbers 'x,y,z', got {text[:60]!r}")
    return values


class PresignedUpload(BaseModel):
    scan_id: str
    url: str
    method: str
    expires_in: int
    complete: str


class ScanList(BaseModel):
    items: list[dict]
    next_cursor: str | None


class JobRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scan_id: str = Field(..., max_length=64)
    options: JobOptions = Field(default_factory=JobOptions)
    webhook_url: str | None = Field(None, max_length=2048)


class JobList(BaseModel):
    items: list[dict]
    next_cursor: str | None


class BatchRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scan_ids: list[str] | None = Field(None, max_length=10_000)
    inbox_prefix: str | None = Field(None, max_length=512,
                                     description="take every scan under your inbox/ with this prefix")
    options: JobOptions = Field(default_factory=JobOptions)
    webhook_url: str | None = Field(None, max_length=2048)


class BatchSummary(BaseModel):
    id: str
    created_at: str
    jobs: int
    job_ids: list[str]
    counts: dict[str, int]
    metrics: dict
    inbox_prefix: str | None = None
