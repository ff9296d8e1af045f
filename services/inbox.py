"""Scheduled bulk cleanup: every new object under a tenant's `inbox/` becomes a scan and a job,
once; the cleaned file is published under the same relative name in the tenant's `outbox/`.

"Once" rests on a marker object per inbox object (its key and ETag hashed), written before the job
is created and under a Redis lock, so two beats, or a beat and a batch request, cannot both take it.
A changed object (new ETag) is new work.
"""
from __future__ import annotations

import hashlib
import re
import tempfile
from pathlib import Path

from model.errors import ScanInputError
from services.intake import store_scan
from services.jobs import JobOptions
from services.records import BatchRecord, new_id, now
from services.storage import NotFound, keys

_PREFIX = re.compile(r"^[A-Za-z0-9._/ -]{0,512}$")


def check_prefix(prefix: str) -> str:
    if not _PREFIX.match(prefix) or ".." in prefix.split("/"):
        raise ValueError("inbox_prefix may hold letters, digits, '.', '_', '-', ' ' and '/', and no '..'")
    return prefix.lstrip("/")


def new_inbox_objects(svc, tenant: str, prefix: str = ""):
    """(key, etag, digest) of the inbox objects no job has taken yet."""
    root = keys.inbox(tenant)
    for item in svc.store.list(root + check_prefix(prefix), recursive=True):
        if item.is_dir or item.object_name.endswith("/"):
            continue
        digest = hashlib.sha256(f"{item.object_name}\0{item.etag}".encode()).hexdigest()
        if not svc.store.exists(keys.inbox_seen(tenant, digest)):
            yield item.object_name, item.etag, digest


def take(svc, tenant: str, key: str, digest: str, options: JobOptions, batch_id: str | None = None,
         webhook_url: str | None = None):
    """Turns one inbox object into a scan and a job (or a recorded refusal). Returns the job or None."""
    seen_key = keys.inbox_seen(tenant, digest)
    with svc.coordination.lock(f"inbox:{digest}", timeout=600):
        if svc.store.exists(seen_key):
            return None
        relative = key[len(keys.inbox(tenant)):]
        with tempfile.TemporaryDirectory(prefix="vpr-inbox-") as tmp:
            path = Path(tmp) / "scan"
            svc.store.get_file(key, path)
            try:
                scan = store_scan(path, relative, tenant, None, svc.settings, svc.store, svc.records,
                                  source="inbox", inbox_key=key)
            except ScanInputError as error:
                # A bad file is recorded as seen with its reason, not retried every interval.
                svc.store.put_json(seen_key, {"key": key, "at": now(), "refused": str(error)})
                return None
        outbox_key = keys.outbox(tenant) + relative
        job, _ = svc.jobs.create(tenant, scan.id, options, webhook_url, batch_id=batch_id,
                                 outbox_key=outbox_key)
        svc.store.put_json(seen_key, {"key": key, "at": now(), "scan_id": scan.id, "job_id": job.id})
        return job


def scan_inboxes(svc, tenants: list[str]) -> dict[str, list[str]]:
    """One scheduled pass over every tenant's inbox: tenant -> ids of the jobs it started."""
    started: dict[str, list[str]] = {}
    for tenant in tenants:
        for key, _etag, digest in list(new_inbox_objects(svc, tenant)):
            try:
                job = take(svc, tenant, key, digest, JobOptions())
            except NotFound:
                continue  # removed from the inbox while we looked
            if job is not None:
                started.setdefault(tenant, []).append(job.id)
    return started


def batch_from_inbox(svc, tenant: str, prefix: str, options: JobOptions, webhook_url: str | None):
    batch = BatchRecord(id=new_id(), tenant=tenant, job_ids=[], inbox_prefix=prefix)
    for key, _etag, digest in list(new_inbox_objects(svc, tenant, prefix)):
        job = take(svc, tenant, key, digest, options, batch_id=batch.id, webhook_url=webhook_url)
        if job is not None:
            batch.job_ids.append(job.id)
    svc.records.put_batch(batch)
    return batch
