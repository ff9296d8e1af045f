"""Object storage over the MinIO SDK (7.2.x) against any S3 server (MinIO, SeaweedFS, AWS).

Every key is built here from server-made ids (`keys`), never from a user's string. Connection
problems become `StorageUnavailable`, which the API answers with 503 and the worker retries.
"""
from __future__ import annotations

import io
import json
import re
from datetime import timedelta
from pathlib import Path
from typing import Iterator

import urllib3
from minio import Minio
from minio.commonconfig import CopySource
from minio.error import MinioException, S3Error

from services.settings import Settings

# Server-made ids only: lowercase letters, digits, dashes. A user's id that is not one cannot name
# an object (and cannot climb out of a prefix with "../").
_ID = re.compile(r"^[a-z0-9][a-z0-9-]{0,63}$")
_TENANT = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class StorageUnavailable(RuntimeError):
    """The S3 server cannot be reached or answered with a server error: try again later."""


class NotFound(KeyError):
    """No object under that key."""


def is_valid_id(value: str) -> bool:
    return bool(_ID.match(value or ""))


class keys:
    """The layout of the bucket (DESIGN.md, "Object keys"): {tenant}/scans/..., {tenant}/jobs/..."""

    @staticmethod
    def _check(tenant: str, *ids: str) -> None:
        if not _TENANT.match(tenant):
            raise ValueError(f"not a tenant name: {tenant!r}")
        for value in ids:
            if not is_valid_id(value):
                raise ValueError(f"not a server-made id: {value!r}")

    @classmethod
    def scan_prefix(cls, tenant: str, scan_id: str = "") -> str:
        cls._check(tenant, *([scan_id] if scan_id else []))
        return f"{tenant}/scans/{scan_id + '/' if scan_id else ''}"

    @classmethod
    def scan_original(cls, tenant: str, scan_id: str) -> str:
        return cls.scan_prefix(tenant, scan_id) + "original"

    @classmethod
    def scan_record(cls, tenant: str, scan_id: str) -> str:
        return cls.scan_prefix(tenant, scan_id) + "scan.json"

    @classmethod
    def upload_staging(cls, tenant: str, scan_id: str) -> str:
        """Where a presigned upload lands before its content is checked."""
        cls._check(tenant, scan_id)
        return f"{tenant}/uploads/{scan_id}"

    @classmethod
    def job_prefix(cls, tenant: str, job_id: str = "") -> str:
        cls._check(tenant, *([job_id] if job_id else []))
        return f"{tenant}/jobs/{job_id + '/' if job_id else ''}"

    @classmethod
    def job_record(cls, tenant: str, job_id: str) -> str:
        return cls.job_prefix(tenant, job_id) + "job.json"

    @classmethod
    def job_cancel_marker(cls, tenant: str, job_id: str) -> str:
        return cls.job_prefix(tenant, job_id) + "cancel-requested"

    @classmethod
    def job_artifact(cls, tenant: str, job_id: str, name: str) -> str:
        if not is_valid_id(name):
            raise ValueError(f"not an artifact name: {name!r}")
        return cls.job_prefix(tenant, job_id) + f"artifacts/{name}"

    @classmethod
    def job_station_part(cls, tenant: str, job_id: str, attempt: int, station: int, suffix: str = "npz") -> str:
        """One station's scores and labels (or its error), written by that station's task."""
        return cls.job_prefix(tenant, job_id) + f"stations/a{int(attempt)}/{int(station)}.{suffix}"

    @classmethod
    def batch_record(cls, tenant: str, batch_id: str = "") -> str:
        cls._check(tenant, *([batch_id] if batch_id else []))
        return f"{tenant}/batches/{batch_id + '.json' if batch_id else ''}"

    @classmethod
    def idempotency(cls, tenant: str, digest: str) -> str:
        cls._check(tenant, digest[:64])
        return f"{tenant}/idempotency/{digest[:64]}"

    @classmethod
    def inbox(cls, tenant: str) -> str:
        cls._check(tenant)
        return f"{tenant}/inbox/"

    @classmethod
    def outbox(cls, tenant: str) -> str:
        cls._check(tenant)
        return f"{tenant}/outbox/"

    @classmethod
    def inbox_seen(cls, tenant: str, digest: str) -> str:
        cls._check(tenant, digest[:64])
        return f"{tenant}/inbox-seen/{digest[:64]}"


class ObjectStore:
    def __init__(self, settings: Settings):
        # Few, short retries: an outage must become a clear 503 in the API within seconds (the
        # worker retries whole stages with its own backoff), not a request hanging for a minute.
        http = urllib3.PoolManager(
            timeout=urllib3.Timeout(connect=3.0, read=60.0), maxsize=16,
            retries=urllib3.Retry(total=2, backoff_factor=0.2, status_forcelist=[500, 502, 503, 504]))
        self.client = Minio(settings.s3_endpoint, access_key=settings.s3_access_key,
                            secret_key=settings.s3_secret_key, secure=settings.s3_secure,
                            region=settings.s3_region, http_client=http)
        self.bucket = settings.bucket
        self.presign_seconds = settings.presign_seconds
        self._bucket_checked = False

    def _call(self, function, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except S3Error as error:
            if error.code in ("NoSuchKey", "NoSuchObject", "NotFound", "NoSuchBucket"):
                raise NotFound(args[1] if len(args) > 1 else "") from error
            if error.code in ("InternalError", "ServiceUnavailable", "SlowDown", "RequestTimeout"):
                raise StorageUnavailable(f"object storage error {error.code}") from error
            raise
        except (urllib3.exceptions.HTTPError, MinioException, OSError) as error:
            raise StorageUnavailable(f"object storage at {self.client._base_url.host} unreachable "
                                     f"({type(error).__name__})") from error

    def ensure_bucket(self) -> None:
        if self._bucket_checked:
            return
        if not self._call(self.client.bucket_exists, self.bucket):
            try:
                self._call(self.client.make_bucket, self.bucket)
            except S3Error as error:  # two processes creating it at once
                if error.code not in ("BucketAlreadyOwnedByYou", "BucketAlreadyExists"):
                    raise
        self._bucket_checked = True

    def ping(self) -> bool:
        try:
            self._call(self.client.bucket_exists, self.bucket)
            return True
        except StorageUnavailable:
            return False

    # -- bytes and files -------------------------------------------------------------------
    def put_bytes(self, key: str, data: bytes, content_type: str = "application/octet-stream") -> None:
        self.ensure_bucket()
        self._call(self.client.put_object, self.bucket, key, io.BytesIO(data), len(data),
                   content_type=content_type)

    def put_json(self, key: str, value) -> None:
        self.put_bytes(key, json.dumps(value, separators=(",", ":")).encode(), "application/json")

    def put_file(self, key: str, path: Path, content_type: str = "application/octet-stream") -> None:
        # fput_object streams in parts: a multi-GB scan never sits in memory.
        self.ensure_bucket()
        self._call(self.client.fput_object, self.bucket, key, str(path), content_type=content_type)

    def get_bytes(self, key: str) -> bytes:
        response = self._call(self.client.get_object, self.bucket, key)
        try:
            return response.read()
        finally:
            response.close()
            response.release_conn()

    def get_json(self, key: str):
        return json.loads(self.get_bytes(key))

    def get_file(self, key: str, path: Path) -> None:
        self._call(self.client.fget_object, self.bucket, key, str(path))

    def stream(self, key: str, chunk: int = 1 << 20) -> Iterator[bytes]:
        response = self._call(self.client.get_object, self.bucket, key)
        try:
            yield from response.stream(chunk)
        finally:
            response.close()
            response.release_conn()

    def size(self, key: str) -> int:
        return int(self._call(self.client.stat_object, self.bucket, key).size)

    def exists(self, key: str) -> bool:
        try:
            self._call(self.client.stat_object, self.bucket, key)
            return True
        except NotFound:
            return False

    def copy(self, source_key: str, key: str) -> None:
        self._call(self.client.copy_object, self.bucket, key, CopySource(self.bucket, source_key))

    def delete(self, key: str) -> None:
        self._call(self.client.remove_object, self.bucket, key)

    def delete_prefix(self, prefix: str) -> int:
        names = [o.object_name for o in self.list(prefix, recursive=True)]
        for name in names:
            self.delete(name)
        return len(names)

    def list(self, prefix: str, recursive: bool = False, start_after: str | None = None):
        try:
            yield from self.client.list_objects(self.bucket, prefix=prefix, recursive=recursive,
                                                start_after=start_after)
        except S3Error as error:
            if error.code == "NoSuchBucket":
                return
            raise
        except (urllib3.exceptions.HTTPError, MinioException, OSError) as error:
            raise StorageUnavailable(f"object storage unreachable ({type(error).__name__})") from error

    def child_names(self, prefix: str) -> list[str]:
        """The names one level below `prefix` ("{tenant}/jobs/" -> job ids), sorted."""
        names = []
        for item in self.list(prefix):
            name = item.object_name[len(prefix):].strip("/")
            if name:
                names.append(name)
        return sorted(names)

    # -- presigned URLs (short-lived: settings.presign_seconds) ------------------------------
    def presigned_get(self, key: str, filename: str | None = None) -> str:
        headers = {"response-content-disposition": f'attachment; filename="{filename}"'} if filename else None
        return self._call(self.client.presigned_get_object, self.bucket, key,
                          expires=timedelta(seconds=self.presign_seconds), response_headers=headers)

    def presigned_put(self, key: str) -> str:
        return self._call(self.client.presigned_put_object, self.bucket, key,
                          expires=timedelta(seconds=self.presign_seconds))
