"""Multi-station scans in the service: one task per scan position, joined into one output.

No Celery chord (it would need a result backend that a Redis restart empties): each station task
writes its part (scores and labels, or its error) to the bucket under a fixed key, then sends the
job's own task again. That task (`JobRunner`) sees which parts exist: it sends the missing ones,
or, when all are there, joins them and writes the artifacts. Every step is safe to repeat.
"""
from __future__ import annotations

import io
import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from services.celery_config import RUN_JOB, RUN_STATION
from services.context import Services
from services.storage import NotFound, keys
from worker import stall_report
from worker.model_cache import bundle_for_job

log = logging.getLogger("vpr.worker")


class StationParts:
    """The parts of one job attempt in the bucket."""

    def __init__(self, svc: Services, tenant: str, job_id: str, attempt: int, count: int):
        self.svc, self.tenant, self.job_id, self.attempt, self.count = svc, tenant, job_id, attempt, count

    def key(self, station: int, suffix: str = "npz") -> str:
        return keys.job_station_part(self.tenant, self.job_id, self.attempt, station, suffix)

    def present(self) -> tuple[set[int], dict[int, str]]:
        """(stations with a result, station -> error message)."""
        prefix = keys.job_prefix(self.tenant, self.job_id) + f"stations/a{self.attempt}/"
        done, errors = set(), {}
        for item in self.svc.store.list(prefix):
            name = item.object_name[len(prefix):]
            number, _, suffix = name.partition(".")
            if suffix == "npz":
                done.add(int(number))
            elif suffix == "error.json":
                errors[int(number)] = self.svc.store.get_json(item.object_name)["message"]
        return done, errors

    def dispatch_missing(self, done: set[int], celery) -> int:
        missing = [k for k in range(self.count) if k not in done]
        for station in missing:
            if self.svc.coordination.once("station", self.job_id, str(self.attempt), str(station),
                                          ttl=self.svc.settings.visibility_timeout):
                celery.send_task(RUN_STATION, args=[self.tenant, self.job_id, self.attempt, station])
        return len(missing)

    def load(self):
        """The CleanResult of every station, in station order."""
        from model.clean import CleanResult

        results = []
        for station in range(self.count):
            part = np.load(io.BytesIO(self.svc.store.get_bytes(self.key(station))), allow_pickle=False)
            meta = json.loads(str(part["meta"]))
            results.append(CleanResult(scores=part["scores"], labels=part["labels"], threshold=meta["threshold"],
                                       dropped_zero_range=meta["dropped"], seconds=meta["seconds"],
                                       stations=meta["stations"], warnings=meta["warnings"],
                                       intensity_used=any(s.get("intensity_used", False) for s in meta["stations"]),
                                       outside_band=sum(s.get("outside_band", 0) for s in meta["stations"]),
                                       region_gate_kept=sum(s.get("region_gate_kept", 0) for s in meta["stations"])))
        return results


def run_station(svc: Services, tenant: str, job_id: str, attempt: int, station: int, celery) -> str:
    """Cleans one station of a job's scan and stores its part; then hands back to the job's task."""
    from model.clean import clean_station, file_intensity
    from model.scan_io import read_scan

    try:
        job = svc.records.get_job(tenant, job_id)
    except NotFound:
        return "skipped"
    if job.final or job.attempt != attempt:
        return "skipped"
    scan_record = svc.records.get_scan(tenant, job.scan_id)
    parts = StationParts(svc, tenant, job_id, attempt, scan_record.stations)
    lease = svc.coordination.acquire_lease(f"{job_id}:s{station}", ttl=svc.settings.lease_seconds)
    if lease is None:
        return "busy"  # the same station runs elsewhere; it hands back when done
    stall_report.watch(svc.settings.stall_report_seconds, f"job {job_id} attempt {attempt}: station {station}")
    try:
        if not svc.store.exists(parts.key(station)) and not svc.records.cancel_requested(job):
            with tempfile.TemporaryDirectory(prefix=f"vpr-job-{job_id}-s{station}-") as tmp:
                path = Path(tmp) / "input"
                svc.store.get_file(keys.scan_original(tenant, job.scan_id), path)
                try:
                    scan = read_scan(path, max_points=svc.settings.max_points)
                    origin = job.options.get("origin") or scan_record.origin
                    bundle = bundle_for_job(svc.settings, job.options)
                    result = clean_station(scan, station, bundle, origin, job.options.get("threshold"),
                                           intensity=file_intensity(scan, bundle)
                                           if job.options.get("intensity", True) else None,
                                           region_gate=job.options.get("region_gate", True))
                except ScanInputError as error:
                    svc.store.put_json(parts.key(station, "error.json"), {"message": str(error)})
                else:
                    _store_part(svc, parts.key(station), result)
    finally:
        stall_report.stop()
        lease.release()
    celery.send_task(RUN_JOB, args=[tenant, job_id, attempt, True])
    return "stored"


def _store_part(svc: Services, key: str, result) -> None:
    meta = {"threshold": result.threshold, "dropped": result.dropped_zero_range, "seconds": result.seconds,
            "stations": result.stations, "warnings": result.warnings, "at": time.time()}
    buffer = io.BytesIO()
    np.savez(buffer, scores=result.scores.astype(np.float32), labels=result.labels.astype(np.uint8),
             meta=np.array(json.dumps(meta)))
    svc.store.put_bytes(key, buffer.getvalue())
