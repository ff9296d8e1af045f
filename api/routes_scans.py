"""/v1/scans: uploads (streamed, or presigned for multi-GB files), one scan, the list."""
from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

from fastapi import APIRouter, Depends, File, Form, HTTPException, Query, Request, UploadFile

from api.auth import current_tenant
from api.dependencies import services
from api.schemas import PresignedUpload, ScanList, parse_origin_field
from services.context import Services
from services.intake import display_name, store_scan
from services.records import ScanRecord, new_id, page
from services.storage import NotFound, keys

router = APIRouter(prefix="/v1/scans", tags=["scans"])


def _too_large(size: int, limit: int) -> HTTPException:
    return HTTPException(413, f"the upload is {size:,} bytes, over this service's limit of {limit:,} "
                              "(VPR_MAX_UPLOAD_BYTES)")


@router.post("", status_code=201, response_model=ScanRecord, response_model_exclude={"tenant"})
def upload_scan(request: Request, file: UploadFile = File(..., description="the scan file"),
                origin: str | None = Form(None, description="sensor position 'x,y,z' in the file's frame"),
                tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> ScanRecord:
    limit = svc.settings.max_upload_bytes
    declared = int(request.headers.get("content-length") or 0)
    if declared > limit + 64 * 1024:  # the multipart envelope adds a few hundred bytes
        raise _too_large(declared, limit)
    origin_values = parse_origin_field(origin)
    # The upload was spooled to disk by the multipart parser; copy it to a named file in chunks
    # (the readers need a path), hashing and counting as we go: never whole in memory.
    with tempfile.TemporaryDirectory(prefix="vpr-upload-") as tmp:
        path = Path(tmp) / "scan"
        digest, size = hashlib.sha256(), 0
        with open(path, "wb") as out:
            for block in iter(lambda: file.file.read(1 << 20), b""):
                size += len(block)
                if size > limit:
                    raise _too_large(size, limit)
                digest.update(block)
                out.write(block)
        return store_scan(path, file.filename, tenant, origin_values, svc.settings, svc.store,
                          svc.records, digest=digest.hexdigest())


@router.post("/uploads", status_code=201, response_model=PresignedUpload)
def presigned_upload(filename: str = Query("scan", max_length=255),
                     tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> PresignedUpload:
    """For multi-GB scans: PUT the file to `url`, then POST `/v1/scans/uploads/{scan_id}/complete`."""
    scan_id = new_id()
    key = keys.upload_staging(tenant, scan_id)
    svc.store.put_json(key + ".meta", {"filename": display_name(filename)})
    return PresignedUpload(scan_id=scan_id, url=svc.store.presigned_put(key), method="PUT",
                           expires_in=svc.settings.presign_seconds,
                           complete=f"/v1/scans/uploads/{scan_id}/complete")


@router.post("/uploads/{scan_id}/complete", status_code=201, response_model=ScanRecord,
             response_model_exclude={"tenant"})
def complete_presigned_upload(scan_id: str, origin: str | None = Form(None),
                              tenant: str = Depends(current_tenant),
                              svc: Services = Depends(services)) -> ScanRecord:
    try:
        key = keys.upload_staging(tenant, scan_id)
        meta = svc.store.get_json(key + ".meta")
    except (ValueError, NotFound):
        raise HTTPException(404, "no such upload") from None
    try:
        size = svc.store.size(key)
    except NotFound:
        raise HTTPException(409, "nothing was uploaded to this URL yet") from None
    if size > svc.settings.max_upload_bytes:
        raise _too_large(size, svc.settings.max_upload_bytes)
    with tempfile.TemporaryDirectory(prefix="vpr-upload-") as tmp:
        path = Path(tmp) / "scan"
        svc.store.get_file(key, path)
        scan = store_scan(path, meta["filename"], tenant, parse_origin_field(origin), svc.settings,
                          svc.store, svc.records, source="presigned")
    svc.store.delete(key)
    svc.store.delete(key + ".meta")
    return scan


@router.get("/{scan_id}", response_model=ScanRecord, response_model_exclude={"tenant"})
def get_scan(scan_id: str, tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> ScanRecord:
    return load_scan(svc, tenant, scan_id)


@router.get("", response_model=ScanList)
def list_scans(limit: int = Query(50, ge=1, le=200), cursor: str | None = Query(None, max_length=64),
               tenant: str = Depends(current_tenant), svc: Services = Depends(services)) -> ScanList:
    ids = svc.records.ids(keys.scan_prefix(tenant))
    items, next_cursor = page(ids, lambda i: svc.records.get_scan(tenant, i), limit, cursor)
    return ScanList(items=[s.model_dump(exclude={"tenant"}) for s in items], next_cursor=next_cursor)


def load_scan(svc: Services, tenant: str, scan_id: str) -> ScanRecord:
    try:
        return svc.records.get_scan(tenant, scan_id)
    except (ValueError, NotFound):  # a malformed id is as absent as another tenant's
        raise HTTPException(404, "no such scan") from None

