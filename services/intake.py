"""Taking a scan in: its content is checked before anything is stored or queued, and the original
bytes are stored once, unmodified, under a key the server made.
"""
from __future__ import annotations

import re
from pathlib import Path

from model.errors import ScanInputError
from model.file_hash import file_sha256
from services.records import Records, ScanRecord, new_id
from services.settings import Settings
from services.storage import ObjectStore, keys

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def display_name(filename: str | None) -> str:
    """A file name fit for a Content-Disposition header: the last path part, safe characters only.
    It is never used in a key or a path on disk."""
    base = re.split(r"[\\/]", filename or "")[-1]
    base = _UNSAFE.sub("_", base).strip("._") or "scan"
    return base[-100:]


def check_scan_file(path: Path, settings: Settings) -> dict:
    """format, points, stations of a file, or ScanInputError saying why it cannot be a scan."""
    from model.scan_io import probe_scan  # the readers; imported on first use

    summary = probe_scan(path)
    if summary["points"] > settings.max_points:
        raise ScanInputError(f"the scan holds {summary['points']:,} points, over this service's limit of "
                             f"{settings.max_points:,} (VPR_MAX_POINTS)")
    return summary


def store_scan(path: Path, filename: str | None, tenant: str, origin: list[float] | None,
               settings: Settings, store: ObjectStore, records: Records, source: str = "upload",
               inbox_key: str | None = None, digest: str | None = None) -> ScanRecord:
    """Checks a local file and stores it as a new scan of `tenant`."""
    summary = check_scan_file(path, settings)
    scan = ScanRecord(id=new_id(), tenant=tenant, filename=display_name(filename),
                      size_bytes=path.stat().st_size, sha256=digest or file_sha256(path),
                      format=summary["format"], points=int(summary["points"]),
                      stations=int(summary.get("stations", 1)), origin=origin, source=source,
                      inbox_key=inbox_key)
    store.put_file(keys.scan_original(tenant, scan.id), path)
    records.put_scan(scan)  # written last: a scan record always has its bytes
    return scan
