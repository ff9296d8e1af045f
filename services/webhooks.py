"""Webhook delivery for finished jobs: signed, retried with backoff, never redirected.

What a receiver gets (one POST per delivery, body = the job's JSON, UTF-8):

    Content-Type:     application/json
    X-VPR-Delivery:   "{job id}.{final state}", the same on every retry of one delivery, so a
                      receiver that saw it already can ignore the repeat
    X-VPR-Timestamp:  Unix seconds when this attempt was signed (decimal digits)
    X-VPR-Signature:  "sha256=" + hex HMAC-SHA256(secret, SIGNED MESSAGE)

    SIGNED MESSAGE = the X-VPR-Timestamp value, then one ".", then the raw body bytes
                     e.g. b"1760000000." + b'{"id":"...","state":"succeeded",...}'

Receivers recompute the HMAC over exactly those bytes, compare in constant time, and reject a
timestamp far from their clock (`verify` does all three; 5 minutes of tolerance by default), so a
captured request cannot be replayed later.

Rules (issue 6): only http(s) targets; when VPR_WEBHOOK_ALLOWED_HOSTS is set, only those hosts;
redirects are never followed: a 3xx answer is a failed delivery (following one would let an
allowed host bounce us to any host, the internal network included) and it is not retried.
Connection errors, timeouts, 408, 429 and 5xx are retried with exponential backoff; any other 4xx
means the receiver rejected the request and a retry would get the same answer.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import time
from dataclasses import asdict, dataclass
from typing import Callable, Mapping

import httpx

from services.settings import Settings

SIGNATURE_HEADER = "X-VPR-Signature"
TIMESTAMP_HEADER = "X-VPR-Timestamp"
DELIVERY_HEADER = "X-VPR-Delivery"
MAX_BACKOFF_SECONDS = 300.0         # one wait is never longer, whatever the retries and Retry-After
RETRIED_STATUSES = {408, 429}       # besides every 5xx


class WebhookRejected(ValueError):
    """The webhook URL is not one we may call; the message says why (shown to the API's user)."""


@dataclass
class DeliveryResult:
    delivered: bool
    attempts: int                   # HTTP attempts made (0: the URL was refused before any)
    status: int | None              # the last HTTP status received, None if none came back
    error: str | None               # why it failed, None when delivered
    delivery_id: str

    def to_dict(self) -> dict:
        return asdict(self)


def signed_message(body: bytes, timestamp: str) -> bytes:
    return timestamp.encode("ascii") + b"." + body


def sign(body: bytes, secret: str, timestamp: str) -> str:
    """Hex HMAC-SHA256 of `timestamp + "." + body`: the value after "sha256=" in X-VPR-Signature."""
    return hmac.new(secret.encode("utf-8"), signed_message(body, timestamp), hashlib.sha256).hexdigest()


def verify(body: bytes, secret: str, headers: Mapping[str, str], tolerance_seconds: float = 300.0,
           now: Callable[[], float] = time.time) -> bool:
    """What a receiver does: True only for an untampered body signed within the tolerance."""
    lowered = {k.lower(): v for k, v in headers.items()}
    timestamp = lowered.get(TIMESTAMP_HEADER.lower(), "")
    signature = lowered.get(SIGNATURE_HEADER.lower(), "")
    if not timestamp.isdigit() or not signature.startswith("sha256="):
        return False
    if abs(now() - int(timestamp)) > tolerance_seconds:
        return False
    return hmac.compare_digest(signature.removeprefix("sha256="), sign(body, secret, timestamp))


def check_webhook_url(url: str, settings: Settings) -> None:
    """Raise WebhookRejected unless `url` is http(s) with a host that the allow-list admits.

    Called when a job is submitted (a 422 for the user) and again before every delivery, since the
    allow-list may have changed in between.
    """
    # Parsed by httpx, the parser that sends: a URL two parsers read differently cannot slip by.
    try:
        parts = httpx.URL(url)
    except (httpx.InvalidURL, TypeError) as error:
        raise WebhookRejected(f"webhook_url is not a valid URL: {error}") from None
    if parts.scheme not in ("http", "https"):
        raise WebhookRejected(f"webhook_url must use http or https, got {parts.scheme or 'no scheme'!r}")
    host = parts.host.lower().rstrip(".")
    if not host:
        raise WebhookRejected("webhook_url has no host")
    allowed = settings.allowed_webhook_hosts()
    if allowed and host not in {h.rstrip(".") for h in allowed}:
        raise WebhookRejected(f"webhook host {host!r} is not in the allowed hosts "
                              f"(VPR_WEBHOOK_ALLOWED_HOSTS: {', '.join(sorted(allowed))})")


def delivery_id_of(payload: Mapping) -> str:
    """Stable per job and outcome: every retry of one delivery carries the same id."""
    return f"{payload.get('id', '')}.{payload.get('state', '')}"


def _backoff(settings: Settings, retry: int, retry_after: str | None) -> float:
    wait = settings.webhook_backoff_seconds * 2 ** retry
    if retry_after and retry_after.strip().isdigit():      # the receiver asked for a pause (429/503)
        wait = max(wait, float(retry_after))
    return min(wait, MAX_BACKOFF_SECONDS)


def deliver(url: str, payload: dict, settings: Settings, sleep: Callable[[float], None] = time.sleep,
            delivery_id: str | None = None, now: Callable[[], float] = time.time) -> DeliveryResult:
    """POST `payload` as signed JSON to `url`, retrying transient failures. Never raises for the
    receiver's behaviour: the result says what happened (the worker records it on the job)."""
    delivery_id = delivery_id or delivery_id_of(payload)
    try:
        check_webhook_url(url, settings)
    except WebhookRejected as error:
        return DeliveryResult(False, 0, None, str(error), delivery_id)

    body = json.dumps(payload, separators=(",", ":"), sort_keys=True, default=str).encode("utf-8")
    status: int | None = None
    error = ""
    attempts = 0
    retry_after: str | None = None
    # trust_env=False: no proxy from the environment, so the URL checked above is the one called.
    with httpx.Client(timeout=settings.webhook_timeout_seconds, follow_redirects=False,
                      trust_env=False) as client:
        for retry in range(settings.webhook_retries + 1):
            if retry:
                sleep(_backoff(settings, retry - 1, retry_after))
            attempts += 1
            retry_after = None
            timestamp = str(int(now()))
            headers = {"Content-Type": "application/json", "User-Agent": "vpr-webhook/1",
                       DELIVERY_HEADER: delivery_id, TIMESTAMP_HEADER: timestamp,
                       SIGNATURE_HEADER: "sha256=" + sign(body, settings.webhook_secret, timestamp)}
            try:
                response = client.post(url, content=body, headers=headers)
            except httpx.HTTPError as exc:      # refused, reset, timed out, bad TLS: worth a retry
                status, error = None, f"{type(exc).__name__}: {exc}"
                continue
            status = response.status_code
            if response.is_success:
                return DeliveryResult(True, attempts, status, None, delivery_id)
            if response.is_redirect:
                location = response.headers.get("location", "")
                return DeliveryResult(False, attempts, status, f"receiver answered {status} (redirect to "
                                      f"{location!r}); redirects are not followed", delivery_id)
            error = f"receiver answered {status}"
            if status not in RETRIED_STATUSES and status < 500:
                return DeliveryResult(False, attempts, status, error + " (not retried)", delivery_id)
            retry_after = response.headers.get("retry-after")
    return DeliveryResult(False, attempts, status, f"{error}; gave up after {attempts} attempts", delivery_id)
