"""Scan, job and batch records, kept as JSON objects in the bucket beside the data they describe.

The bucket is the one store that outlives a Redis restart and a worker crash, so a job's state is
never only in Redis or a Celery result. Ids sort by creation time (a millisecond clock in hex,
then randomness), which gives listings their order without an index.
"""
from __future__ import annotations

import secrets
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timezone
from typing import Literal

from pydantic import BaseModel, Field

from services.storage import NotFound, ObjectStore, keys

JobState = Literal["queued", "running", "succeeded", "failed", "canceled"]
FINAL_STATES = ("succeeded", "failed", "canceled")
ARTIFACT_NAMES = ("cleaned", "labels", "scores", "virtual", "report", "preview")


def new_id() -> str:
    return f"{int(time.time() * 1000):012x}-{secrets.token_hex(5)}"


def now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


class JobError(BaseModel):
    code: str
    message: str


class ScanRecord(BaseModel):
    id: str
    tenant: str
    filename: str                 # for display and download names only; never part of a key
    size_bytes: int
    sha256: str
    format: str
    points: int
    stations: int = 1
    origin: list[float] | None = None
    created_at: str = Field(default_factory=now)
    source: str = "upload"        # upload | presigned | inbox
    inbox_key: str | None = None  # the inbox object a scheduled cleanup took it from


class JobRecord(BaseModel):
    id: str
    tenant: str
    scan_id: str
    batch_id: str | None = None
    state: JobState = "queued"
    stage: str = "queued"
    progress: int = 0
    created_at: str = Field(default_factory=now)
    started_at: str | None = None
    finished_at: str | None = None
    options: dict = Field(default_factory=dict)
    webhook_url: str | None = None
    metrics: dict | None = None
    error: JobError | None = None
    artifacts: list[str] = Field(default_factory=list)
    files: dict[str, str] = Field(default_factory=dict)  # artifact -> download file name
    attempt: int = 1              # incremented by retry; artifact writes of older attempts are ignored
    deliveries: int = 0           # how many times a worker picked it up (redeliveries show here)
    worker: str | None = None     # host:pid of the process that ran (or runs) the last delivery
    webhook: dict | None = None   # outcome of the last webhook delivery
    outbox_key: str | None = None  # scheduled cleanup: where the cleaned file is published

    @property
    def final(self) -> bool:
        return self.state in FINAL_STATES

    def public(self) -> dict:
        return self.model_dump(exclude={"tenant", "outbox_key"})


class BatchRecord(BaseModel):
    id: str
    tenant: str
    job_ids: list[str]
    created_at: str = Field(default_factory=now)
    inbox_prefix: str | None = None


class Records:
    """Typed reads and writes of the records in one bucket."""

    def __init__(self, store: ObjectStore):
        self.store = store

    # scans
    def put_scan(self, scan: ScanRecord) -> None:
        self.store.put_json(keys.scan_record(scan.tenant, scan.id), scan.model_dump())

    def get_scan(self, tenant: str, scan_id: str) -> ScanRecord:
        return ScanRecord(**self.store.get_json(keys.scan_record(tenant, scan_id)))

    # jobs
    def put_job(self, job: JobRecord) -> None:
        self.store.put_json(keys.job_record(job.tenant, job.id), job.model_dump())

    def get_job(self, tenant: str, job_id: str) -> JobRecord:
        return JobRecord(**self.store.get_json(keys.job_record(tenant, job_id)))

    def cancel_requested(self, job: JobRecord) -> bool:
        return self.store.exists(keys.job_cancel_marker(job.tenant, job.id))

    # batches
    def put_batch(self, batch: BatchRecord) -> None:
        self.store.put_json(keys.batch_record(batch.tenant, batch.id), batch.model_dump())

    def get_batch(self, tenant: str, batch_id: str) -> BatchRecord:
        return BatchRecord(**self.store.get_json(keys.batch_record(tenant, batch_id)))

    def ids(self, prefix: str) -> list[str]:
        """Ids one level below a prefix, newest first."""
        return sorted(self.store.child_names(prefix), reverse=True)


# Records read side by side for a listing (the S3 client's pool holds 16 connections per host,
# shared with the rest of the process). Each record is one GET, so a filtered page that has to
# read hundreds of them took a second per 500 records one at a time (bench/listing_bench.py).
PAGE_READERS = 8
# Ids read per round: the first round reads as many as the page holds (an unfiltered page needs
# no more); a filter that keeps few records doubles the round, up to this.
PAGE_MAX_ROUND = 512


def page(ids: list[str], load, limit: int, cursor: str | None, keep=lambda record: True):
    """One page of records, newest first, after `cursor` (the last id of the previous page).
    Returns (records, next_cursor or None). Records are read PAGE_READERS at a time, in rounds;
    the page keeps the ids' order whatever order the reads finish in."""
    if cursor:
        ids = [i for i in ids if i < cursor]

    def load_or_none(record_id: str):
        try:
            return load(record_id)
        except NotFound:  # deleted between the listing and the read
            return None

    found = []
    start, size = 0, max(1, limit)
    with ThreadPoolExecutor(PAGE_READERS, thread_name_prefix="vpr-page") as readers:
        while start < len(ids) and len(found) < limit:
            chunk = ids[start:start + size]
            start += len(chunk)
            for record in readers.map(load_or_none, chunk):   # in the ids' order
                if record is not None and keep(record):
                    found.append(record)
                    if len(found) == limit:
                        break
            size = min(size * 2, PAGE_MAX_ROUND)
    more = len(found) == limit and found and any(i < found[-1].id for i in ids)
    return found, (found[-1].id if more else None)
