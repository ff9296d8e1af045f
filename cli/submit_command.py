"""`vpr submit SCAN`: send a scan to the batch service's API (as PyODM does for NodeODM) and, with
--wait, follow the job and fetch its results.

stdout carries the results (the job id; with --wait the files written and the report's counts),
stderr the progress and errors. Exit codes: 0 done, 1 the job failed or was canceled, 2 the request
was refused or the API could not be reached (one line, never a traceback).
"""
from __future__ import annotations

import argparse
import email.message
import json
import os
import re
import sys
import time
import uuid
from pathlib import Path

import httpx

from cli.clean_command import parse_origin, parse_threshold

DEFAULT_URL = "http://127.0.0.1:8000"
DEFAULT_KEY = "demo-key"
FINAL_STATES = ("succeeded", "failed", "canceled")
TRANSIENT_STATUSES = (502, 503, 504)
OUTAGE_SECONDS = 120.0      # how long --wait rides out an unreachable API (a restart) before giving up
# Name of an artifact on disk when the server sends no Content-Disposition ({stem}/{suffix}: the input's).
FALLBACK_NAMES = {"cleaned": "{stem}_cleaned{suffix}", "virtual": "{stem}_virtual{suffix}",
                  "labels": "{stem}_labels.npy", "scores": "{stem}_scores.npy",
                  "report": "{stem}_report.json", "preview": "{stem}_preview.png"}
HINTS = {401: "check --key or VPR_KEY", 404: "no such resource for this key",
         413: "the file is over the service's upload limit",
         503: "the service cannot reach its broker or storage; try again shortly"}


class ApiError(Exception):
    """One line for the user. `transient`: worth waiting out (unreachable, 502-504)."""

    def __init__(self, message: str, transient: bool = False):
        super().__init__(message)
        self.transient = transient


def register(subparsers) -> None:
    parser = subparsers.add_parser("submit", help="send a scan to the batch service and fetch the results",
                                   description="Upload a scan to the vpr API, start a cleaning job and, with "
                                               "--wait, follow it and download its artifacts.")
    parser.add_argument("scan", type=Path, help="the scan file (any format `vpr clean` reads)")
    parser.add_argument("--wait", action="store_true", help="follow the job until it ends")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="download every artifact into this directory (implies --wait)")
    parser.add_argument("--url", metavar="URL", default=os.environ.get("VPR_URL", DEFAULT_URL),
                        help=f"the API (default: $VPR_URL or {DEFAULT_URL})")
    parser.add_argument("--key", metavar="KEY", default=os.environ.get("VPR_KEY", DEFAULT_KEY),
                        help="API key (default: $VPR_KEY or the demo key)")
    parser.add_argument("--origin", type=parse_origin, metavar="X,Y,Z",
                        help="sensor position in the file's frame (default: the position in SCAN.origin beside "
                             "the file, as vpr clean reads it; else the service's, 0,0,0)")
    parser.add_argument("--threshold", type=parse_threshold, metavar="T",
                        help="probability at or above which a point is removed (default: the model's)")
    parser.add_argument("--no-intensity", action="store_true",
                        help="the job judges by geometry alone, ignoring the scan's intensity (job option intensity: false)")
    parser.add_argument("--no-region-gate", action="store_true",
                        help="the job removes every point at or above the threshold, in a ghost region or not "
                             "(job option region_gate: false)")
    parser.add_argument("--webhook", metavar="URL", help="URL the service POSTs the finished job to")
    parser.add_argument("--poll", type=float, default=1.0, metavar="SECONDS",
                        help="seconds between status checks (default 1)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not args.scan.is_file():
        return fail(f"{args.scan}: no such file")
    origin = args.origin
    if origin is None:
        from model.errors import ScanInputError
        from model.scan_io.origin import sidecar_origin

        try:
            origin = sidecar_origin(args.scan)
        except ScanInputError as error:
            return fail(str(error))
    job_id = None
    try:
        with ApiClient(args.url, args.key) as api:
            scan = api.upload(args.scan, origin)
            options = {"threshold": args.threshold} if args.threshold is not None else {}
            if args.no_intensity:
                options["intensity"] = False
            if args.no_region_gate:
                options["region_gate"] = False
            job = api.create_job(scan["id"], options, args.webhook)
            job_id = job["id"]
            if not (args.wait or args.out):
                print(job_id)
                return 0
            print(f"job {job_id} for scan {scan['id']}", file=sys.stderr)
            job = wait_for(api, job_id, args.poll)
            return report_outcome(api, job, args.scan, args.out)
    except ApiError as error:
        return fail(str(error))
    except OSError as error:             # reading the scan, writing into --out
        return fail(f"{error.filename or ''}: {error.strerror or error}".lstrip(": "))
    except KeyboardInterrupt:
        if job_id:
            print(f"\nstopped waiting; job {job_id} goes on on the server", file=sys.stderr)
        return 130


def fail(message: str) -> int:
    print(f"vpr submit: error: {message}", file=sys.stderr)
    return 2


class ApiClient:
    """The v1 API over one httpx connection pool; every failure becomes an ApiError."""

    def __init__(self, url: str, key: str):
        self.url = url.rstrip("/")
        self.http = httpx.Client(base_url=self.url, timeout=httpx.Timeout(60.0, connect=10.0),
                                 headers={"Authorization": f"Bearer {key}", "User-Agent": "vpr-submit/1"})

    def __enter__(self) -> "ApiClient":
        return self

    def __exit__(self, *exc) -> None:
        self.http.close()

    def request(self, method: str, path: str, **kwargs) -> httpx.Response:
        try:
            response = self.http.request(method, path, **kwargs)
        except httpx.ConnectError:
            raise ApiError(f"cannot reach the API at {self.url}: is it running? (make up)", transient=True) from None
        except httpx.HTTPError as error:     # timeouts, a dropped connection
            raise ApiError(f"the API at {self.url} did not answer: {error or type(error).__name__}",
                           transient=True) from None
        if not response.is_success:
            raise ApiError(describe(response), transient=response.status_code in TRANSIENT_STATUSES)
        return response

    def request_json(self, method: str, path: str, **kwargs) -> dict:
        response = self.request(method, path, **kwargs)
        try:
            return response.json()
        except ValueError:
            raise ApiError(f"the API answered {method} {path} with something that is not JSON") from None

    def upload(self, path: Path, origin) -> dict:
        # httpx reads a file object in chunks while sending: a multi-GB scan is never held in memory.
        data = {"origin": ",".join(map(repr, origin))} if origin else {}
        with path.open("rb") as stream:
            files = {"file": (path.name, stream, "application/octet-stream")}
            # The read timeout covers the server's content check after the last byte.
            return self.request_json("POST", "/v1/scans", files=files, data=data,
                                     timeout=httpx.Timeout(60.0, connect=10.0, read=600.0))

    def create_job(self, scan_id: str, options: dict, webhook: str | None) -> dict:
        body = {"scan_id": scan_id, "options": options}
        if webhook:
            body["webhook_url"] = webhook
        # One key for every try: if an answer is lost on the way, the retry gets the same job back.
        headers = {"Idempotency-Key": uuid.uuid4().hex}
        for attempt in range(3):
            try:
                return self.request_json("POST", "/v1/jobs", json=body, headers=headers)
            except ApiError as error:
                if not error.transient or attempt == 2:
                    raise
                time.sleep(2 ** attempt)

    def job(self, job_id: str) -> dict:
        return self.request_json("GET", f"/v1/jobs/{job_id}")

    def artifact(self, job_id: str, name: str) -> bytes:
        return self.request("GET", f"/v1/jobs/{job_id}/artifacts/{name}", follow_redirects=True).content

    def download(self, job_id: str, name: str, out_dir: Path, fallback: str, taken: set[str]) -> Path:
        """Streams one artifact to out_dir, under the server's file name (sanitised) or `fallback`,
        prefixed with the artifact's name if an earlier one of this job took that file name.
        Redirects (presigned URLs) are followed; httpx drops the API key when the host changes."""
        partial = None
        try:
            with self.http.stream("GET", f"/v1/jobs/{job_id}/artifacts/{name}", follow_redirects=True) as response:
                if not response.is_success:
                    response.read()
                    raise ApiError(f"{name}: {describe(response)}")
                filename = safe_filename(server_filename(response)) or fallback
                target = out_dir / (f"{name}_{filename}" if filename in taken else filename)
                partial = target.with_name(f".{target.name}.part")    # never a half file under the real name
                with partial.open("wb") as sink:
                    for chunk in response.iter_bytes():
                        sink.write(chunk)
            partial.replace(target)
        except httpx.HTTPError as error:
            raise ApiError(f"downloading {name} failed: {error or type(error).__name__}") from None
        finally:
            if partial is not None:
                partial.unlink(missing_ok=True)
        taken.add(target.name)
        return target


def describe(response: httpx.Response) -> str:
    """`the API answered 422 Unprocessable Entity: <detail> (hint)`, from FastAPI's error shapes."""
    try:
        detail = response.json().get("detail", "")
    except (ValueError, AttributeError):
        detail = response.text.strip()[:200]
    if isinstance(detail, list):        # request validation: [{"loc": [...], "msg": ...}, ...]
        detail = "; ".join(f"{'.'.join(map(str, item.get('loc', [])[1:])) or 'request'}: {item.get('msg', item)}"
                           if isinstance(item, dict) else str(item) for item in detail)
    elif isinstance(detail, dict):
        detail = detail.get("message") or json.dumps(detail)
    status = response.status_code
    text = f"the API answered {status} {response.reason_phrase}"
    text += f": {' '.join(str(detail).split())}" if detail else ""
    return text + (f" ({HINTS[status]})" if status in HINTS else "")


def server_filename(response: httpx.Response) -> str | None:
    """The filename of the Content-Disposition header (RFC 6266, filename* included), if any."""
    for answer in (response, *reversed(response.history)):
        if "content-disposition" in answer.headers:
            message = email.message.Message()
            message["content-disposition"] = answer.headers["content-disposition"]
            if name := message.get_filename():
                return name
    return None


def safe_filename(name: str | None) -> str | None:
    """A server-chosen name made harmless: no directories, no hidden or dot-dot names, no odd bytes."""
    if not name:
        return None
    name = name.replace("\\", "/").rsplit("/", 1)[-1]
    name = re.sub(r"[^\w.\- ]", "_", name).strip(" .")
    return name[-200:] or None


def wait_for(api: ApiClient, job_id: str, poll: float) -> dict:
    """Polls until a final state, a progress line on stderr; rides out a short API outage."""
    line = ProgressLine()
    reachable_at = time.monotonic()
    while True:
        try:
            job = api.job(job_id)
            reachable_at = time.monotonic()
        except ApiError as error:
            if not error.transient or time.monotonic() - reachable_at > OUTAGE_SECONDS:
                line.done()
                raise
            line.show(f"job {job_id}: waiting for the API ({error})")
            time.sleep(poll)
            continue
        line.show(f"job {job_id}: {job.get('state')} {job.get('stage') or ''} {job.get('progress') or 0:.0f}%")
        if job.get("state") in FINAL_STATES:
            line.done()
            return job
        time.sleep(poll)


class ProgressLine:
    """One line rewritten in place on a terminal; in a log, a new line only when it changes."""

    def __init__(self):
        self.last = ""
        self.tty = sys.stderr.isatty()

    def show(self, text: str) -> None:
        text = " ".join(text.split())
        if text == self.last:
            return
        if self.tty:
            print(f"\r{text:<{len(self.last)}}", end="", file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)
        self.last = text

    def done(self) -> None:
        if self.tty and self.last:
            print(file=sys.stderr)


def report_outcome(api: ApiClient, job: dict, scan: Path, out_dir: Path | None) -> int:
    if job["state"] != "succeeded":
        error = job.get("error") or {}
        reason = f"{error.get('code', 'error')}: {error.get('message', '')}" if error else "no reason given"
        print(f"vpr submit: job {job['id']} {job['state']}: {reason}", file=sys.stderr)
        return 1
    names = [a["name"] if isinstance(a, dict) else a for a in job.get("artifacts") or []]
    report = None
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
        taken: set[str] = set()
        for name in names:
            fallback = FALLBACK_NAMES.get(name, "{stem}_" + name).format(stem=scan.stem, suffix=scan.suffix)
            path = api.download(job["id"], name, out_dir, fallback, taken)
            print(f"{name}: {path}")
            if name == "report":
                report = parse_report(path.read_bytes())
    elif "report" in names:
        report = parse_report(api.artifact(job["id"], "report"))
    print(summary(report) if report else f"job {job['id']} succeeded")
    return 0


def parse_report(data: bytes) -> dict | None:
    try:
        report = json.loads(data)
    except ValueError:
        return None
    return report if isinstance(report, dict) else None


def summary(report: dict) -> str:
    counts = report.get("counts") or report
    points_in, removed = counts.get("points_in"), counts.get("points_removed")
    if points_in is None or removed is None:
        return json.dumps(counts)
    text = f"removed {removed:,} of {points_in:,} points ({points_in - removed:,} kept)"
    return text + (f", threshold {report['threshold']:g}" if isinstance(report.get("threshold"), (int, float)) else "")
