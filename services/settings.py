"""Every setting of the service, read from `VPR_*` environment variables (README, "Service settings").

One object for the API, the workers and beat, so that the three can never disagree on where the
broker, the bucket or the limits are.
"""
from __future__ import annotations

from functools import lru_cache

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="VPR_", extra="ignore")

    # Who may call the API: comma-separated tenant:key pairs. A stored key is only its hash.
    api_keys: str = "demo:demo-key"
    api_host: str = "127.0.0.1"
    api_port: int = 8000

    redis_url: str = "redis://127.0.0.1:6379/0"
    # Queue name prefix so several stacks (tests, the demo) can share one Redis without meeting.
    queue: str = "vpr"

    s3_endpoint: str = "127.0.0.1:8333"
    s3_access_key: str = "vpr-access"
    s3_secret_key: str = "vpr-secret-key"
    s3_secure: bool = False
    s3_region: str = "us-east-1"
    bucket: str = "vpr"
    presign_seconds: int = Field(300, ge=10, le=7 * 24 * 3600)

    # Upload limits: checked while streaming (bytes) and from the file's content (points).
    max_upload_bytes: int = 8 * 1024**3
    max_points: int = 100_000_000

    # Worker behaviour for long CPU jobs (DESIGN.md, "Celery for long CPU jobs").
    job_soft_time_limit: int = 1800
    job_hard_time_limit: int = 1900
    visibility_timeout: int = 7200      # above the hard limit: Redis must not redeliver a live job
    storage_retries: int = 8
    # A running job's lease in Redis, renewed every third of this: a worker that dies without a
    # word (SIGKILL, power) frees its job for a redelivery within this many seconds.
    lease_seconds: int = Field(30, ge=3, le=600)
    # A job stage running longer than this writes every thread's stack to the worker's log (and
    # again each time as long again passes): tells a hung job from a slow one. 0 = never.
    stall_report_seconds: int = Field(600, ge=0)
    worker_threads: int = 0             # torch threads per worker process; 0 = the cores it owns
    model_path: str = ""                # empty = the installed default model
    # A file with several scan positions (E57, PTX) runs one task per station, in parallel on
    # as many workers as are free, and one joins the results.
    fan_out_stations: bool = True

    # Scheduled bulk cleanup: every interval, each tenant's inbox prefix is scanned.
    inbox_interval_seconds: float = 60.0
    inbox_enabled: bool = True
    # How often unfinished jobs whose task Redis lost (a restart) are sent again.
    recover_interval_seconds: float = 30.0

    # Webhooks: http(s) only; hosts allowed (comma-separated, empty = any host); retries with backoff.
    webhook_allowed_hosts: str = ""
    webhook_secret: str = "change-me"
    webhook_retries: int = 5
    webhook_backoff_seconds: float = 1.0
    webhook_timeout_seconds: float = 10.0

    @field_validator("api_keys")
    @classmethod
    def _keys_are_pairs(cls, value: str) -> str:
        for pair in filter(None, (p.strip() for p in value.split(","))):
            tenant, sep, key = pair.partition(":")
            if not sep or not tenant or not key:
                raise ValueError(f"VPR_API_KEYS entries must be tenant:key, got {pair!r}")
        return value

    def tenant_keys(self) -> dict[str, str]:
        """tenant -> key, from VPR_API_KEYS."""
        pairs = (p.strip().partition(":") for p in self.api_keys.split(",") if p.strip())
        return {tenant: key for tenant, _, key in pairs}

    def allowed_webhook_hosts(self) -> set[str]:
        return {h.strip().lower() for h in self.webhook_allowed_hosts.split(",") if h.strip()}


@lru_cache
def get_settings() -> Settings:
    return Settings()
