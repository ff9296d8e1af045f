"""One delivery of one job: download -> read -> clean (project, infer, unproject) -> write
artifacts -> upload -> record the outcome.

Safe to run twice (Redis may deliver a task twice; a retry runs it again): artifact keys are fixed
per job, they become visible only when the record lists them, and the outcome is recorded once.
"""
from __future__ import annotations

import logging
import os
import socket
import tempfile
import time
from pathlib import Path

from celery.exceptions import SoftTimeLimitExceeded

from model.errors import ScanInputError
from services.context import Services
from services.records import JobError, JobRecord, now
from services.storage import NotFound, StorageUnavailable, keys
from worker.artifacts import ArtifactWriter
from worker import stall_report
from worker.model_cache import bundle_for_job
from worker.stations import StationParts

log = logging.getLogger("vpr.worker")

# Progress (0-100) when each stage starts; the clean_* stages follow the pipeline's own messages.
STAGE_PROGRESS = {"downloading": 5, "reading": 15, "projecting": 25, "inference": 45,
                  "unprojection": 70, "writing": 80, "uploading": 90}
# A job delivered this often without finishing keeps killing its worker (memory, a crash in a
# library): it fails with that reason instead of taking workers down forever.
MAX_DELIVERIES = 4


class JobCanceled(Exception):
    pass


class ScanMissing(Exception):
    pass


class JobDeleted(Exception):
    """The job was deleted while it ran: stop, and leave nothing behind."""


class WaitingForStations(Exception):
    """A multi-station job whose station tasks are still running: this delivery ends here."""

    def __init__(self, done: int, total: int):
        super().__init__(f"{done} of {total} stations done")
        self.done, self.total = done, total


class JobRunner:
    def __init__(self, svc: Services, tenant: str, job_id: str, attempt: int, continuation: bool = False):
        self.svc, self.tenant, self.job_id, self.attempt = svc, tenant, job_id, attempt
        # A station task handing back is not a new delivery of the job (see worker/stations.py).
        self.continuation = continuation
        self.seconds: dict[str, float] = {}
        self._stage_started = time.perf_counter()
        self.job: JobRecord | None = None

    # -- the record ------------------------------------------------------------------------
    def _load(self) -> JobRecord | None:
        try:
            return self.svc.records.get_job(self.tenant, self.job_id)
        except NotFound:
            return None  # deleted: nothing to do

    def _save(self) -> None:
        self.svc.records.put_job(self.job)
        try:
            self.svc.coordination.record_state(self.job.id, self.job.state, self.job.attempt)
        except Exception:  # noqa: BLE001 - metrics never fail a job
            pass

    def stage(self, name: str) -> None:
        """Enters a stage: checks for a cancel request, times the last stage, records progress."""
        if self.svc.records.cancel_requested(self.job):
            raise JobCanceled()
        if not self.svc.store.exists(keys.job_record(self.tenant, self.job_id)):
            raise JobDeleted()  # writing the record now would bring a deleted job back
        now_t = time.perf_counter()
        if self.job.stage in STAGE_PROGRESS:
            self.seconds[self.job.stage] = self.seconds.get(self.job.stage, 0.0) + now_t - self._stage_started
        self._stage_started = now_t
        self.job.stage, self.job.progress = name, STAGE_PROGRESS.get(name, self.job.progress)
        self._save()
        stall_report.watch(self.svc.settings.stall_report_seconds, f"job {self.job_id} attempt {self.attempt}: {name}")

    def pipeline_message(self, message: str) -> None:
        for prefix, stage in (("projecting", "projecting"), ("running the network", "inference"),
                              ("unprojecting", "unprojection")):
            if message.startswith(prefix):
                self.stage(stage)

    # -- one delivery ----------------------------------------------------------------------
    def run(self) -> str:
        """Returns what happened: succeeded, failed, time_limit (failed, and this process should be
        replaced), canceled, skipped (final or stale), busy."""
        self.job = self._load()
        if self.job is None or self.job.final or self.job.attempt != self.attempt:
            return "skipped"
        lease = self._take_lease()
        if lease is None:
            return "busy"  # another worker is running it right now
        try:
            return self._run_leased()
        finally:
            stall_report.stop()
            lease.release()

    def _take_lease(self):
        """The job's lease; if another worker holds it, wait until that worker's lease would have
        expired (a SIGKILLed worker stops renewing it): then the job is ours."""
        coordination = self.svc.coordination
        ttl = self.svc.settings.lease_seconds
        deadline = time.monotonic() + ttl + 5
        while True:
            lease = coordination.acquire_lease(self.job_id, ttl=ttl)
            if lease is not None or time.monotonic() > deadline:
                return lease
            time.sleep(1.0)

    def _run_leased(self) -> str:
        self.job = self._load()  # fresh after waiting for the lease
        if self.job is None or self.job.final or self.job.attempt != self.attempt:
            return "skipped"
        self.job.deliveries += 0 if self.continuation else 1
        self.job.worker = f"{socket.gethostname()}:{os.getpid()}"
        if self.job.deliveries > MAX_DELIVERIES:
            return self._fail("worker_lost", f"the job stopped its worker {MAX_DELIVERIES} times "
                                             "(out of memory or killed); not tried again")
        self._job_started = time.perf_counter()
        self.job.state = "running"
        self.job.started_at = self.job.started_at or now()
        try:
            self.stage("downloading")
            with tempfile.TemporaryDirectory(prefix=f"vpr-job-{self.job_id}-") as tmp:
                metrics = self._process(Path(tmp))
        except JobCanceled:
            return self._finish("canceled", stage="canceled")
        except JobDeleted:
            self.svc.store.delete_prefix(keys.job_prefix(self.tenant, self.job_id))
            return "deleted"
        except WaitingForStations as waiting:
            self.job.stage = f"stations {waiting.done}/{waiting.total}"
            self.job.progress = 10 + int(60 * waiting.done / max(1, waiting.total))
            self._save()
            return "waiting"
        except ScanInputError as error:
            return self._fail("bad_input", str(error))
        except ScanMissing:
            return self._fail("scan_missing", "the scan's stored file is missing from object storage; "
                                              "upload the scan again")
        except SoftTimeLimitExceeded:
            limit = self.svc.settings.job_soft_time_limit
            self._fail("time_limit", f"the job ran past its time limit of {limit} s (VPR_JOB_SOFT_TIME_LIMIT)")
            return "time_limit"
        except StorageUnavailable:
            raise  # the task retries the whole delivery with backoff
        except MemoryError:
            return self._fail("out_of_memory", "the scan needs more memory than this worker has")
        except Exception as error:  # noqa: BLE001 - any other failure is recorded, never lost
            log.exception("job %s failed", self.job_id)
            return self._fail("internal", f"{type(error).__name__}: {error}")
        self.job.metrics = metrics
        return self._finish("succeeded", stage="done")

    def _station_parts(self, scan_record):
        """For a multi-station scan: the stored parts once all stations are done; until then the
        missing station tasks are sent and this delivery ends (WaitingForStations)."""
        if scan_record.stations <= 1 or not self.svc.settings.fan_out_stations:
            return None
        from worker.celery_app import app

        parts = StationParts(self.svc, self.tenant, self.job.id, self.job.attempt, scan_record.stations)
        done, errors = parts.present()
        if errors:
            station, message = min(errors.items())
            raise ScanInputError(f"station {station}: {message}")
        if len(done) < parts.count:
            parts.dispatch_missing(done, app)
            raise WaitingForStations(len(done), parts.count)
        return parts

    def _process(self, tmp: Path) -> dict:
        from model.clean import clean_scan, join_station_results
        from model.scan_io import read_scan

        svc, job = self.svc, self.job
        source = tmp / "input"
        try:
            scan_record = svc.records.get_scan(self.tenant, job.scan_id)
        except NotFound:
            raise ScanMissing() from None
        station_parts = self._station_parts(scan_record)
        try:
            svc.store.get_file(keys.scan_original(self.tenant, job.scan_id), source)
        except NotFound:
            raise ScanMissing() from None
        self.stage("reading")
        started = time.perf_counter()
        scan = read_scan(source, max_points=svc.settings.max_points)
        read_seconds = time.perf_counter() - started
        bundle = bundle_for_job(svc.settings, job.options)
        if station_parts is not None:
            result = join_station_results(scan, station_parts.load())
            known = scan.info.setdefault("warnings", [])
            known += [w for w in result.warnings if w not in known]
        else:
            origin = job.options.get("origin") or scan_record.origin
            result = clean_scan(scan, bundle, origin=origin, threshold=job.options.get("threshold"),
                                progress=self.pipeline_message, use_intensity=job.options.get("intensity", True),
                                region_gate=job.options.get("region_gate", True))
        self.stage("writing")
        writer = ArtifactWriter(tmp / "out", scan, result, scan_record, job.options, bundle)
        files = writer.write_all(read_seconds)
        self.stage("uploading")
        for name, (path, filename) in files.items():
            svc.store.put_file(keys.job_artifact(self.tenant, job.id, name), path)
        self.job.artifacts = list(files)
        self.job.files = {name: filename for name, (_, filename) in files.items()}
        if job.outbox_key:
            svc.store.copy(keys.job_artifact(self.tenant, job.id, "cleaned"), job.outbox_key)
        self.stage("finishing")
        metrics = writer.report(read_seconds, self.seconds)
        metrics["seconds"]["total"] = time.perf_counter() - self._job_started
        return metrics

    # -- outcomes --------------------------------------------------------------------------
    def _fail(self, code: str, message: str) -> str:
        self.job.error = JobError(code=code, message=message[:2000])
        return self._finish("failed", stage="failed")

    def _finish(self, state: str, stage: str) -> str:
        latest = self._load()
        if latest is None or latest.final or latest.attempt != self.attempt:
            return "skipped"  # deleted, or finished by someone else meanwhile: record nothing
        if state == "succeeded" and self.svc.records.cancel_requested(self.job):
            state, stage = "canceled", "canceled"
        self.job.state, self.job.stage, self.job.finished_at = state, stage, now()
        self.job.progress = 100 if state == "succeeded" else self.job.progress
        if state != "succeeded":
            self.job.artifacts, self.job.files = [], {}
        self._save()
        for stage_name, seconds in self.seconds.items():
            try:
                self.svc.coordination.add_stage_seconds(stage_name, seconds)
            except Exception:  # noqa: BLE001
                pass
        try:
            self.svc.store.delete(f"{self.tenant}/active/{self.job.id}")
        except NotFound:
            pass
        self._notify()
        return state

    def _notify(self) -> None:
        """One webhook per outcome: sent as its own task, so retries do not hold this worker."""
        self.svc.jobs.notify(self.job)
