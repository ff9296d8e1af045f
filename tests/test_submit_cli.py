"""`vpr submit` against a small real HTTP server that speaks the v1 contract (the full service has
its own end-to-end test): upload, job, wait, downloads, and the errors a user meets."""
import json
import re
import socket
import subprocess
import sys
import threading
from email import policy
from email.parser import BytesParser
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from cli.main import main
from cli.submit_command import ApiClient, ApiError

KEY = "good-key"
REPORT = {"points_in": 100, "points_removed": 40, "points_out": 60, "threshold": 0.7}


class Server:
    """ThreadingHTTPServer on 127.0.0.1 whose handler calls `route(handler, method)`."""

    def __init__(self, route):
        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):
                route(self, "GET")

            def do_POST(self):
                route(self, "POST")

            def log_message(self, *args):
                pass

        self.http = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.http.server_address[1]}"
        threading.Thread(target=self.http.serve_forever, args=(0.05,), daemon=True).start()

    def close(self):
        self.http.shutdown()
        self.http.server_close()


def reply(handler, status, body=b"", headers=None):
    if isinstance(body, (dict, list)):
        body, headers = json.dumps(body).encode(), {"Content-Type": "application/json", **(headers or {})}
    handler.send_response(status)
    for name, value in (headers or {}).items():
        handler.send_header(name, value)
    handler.send_header("Content-Length", str(len(body)))
    handler.end_headers()
    handler.wfile.write(body)


class FakeApi:
    """Just enough of the v1 API. A scan whose file name contains "fail" gives a failed job; one whose
    bytes start with b"not a scan" is refused with 422. The cleaned artifact is a redirect to a
    second server (another origin, as a presigned S3 URL is)."""

    def __init__(self):
        self.scans, self.jobs, self.uploads, self.job_requests = {}, {}, [], []
        self.blob_auth: list[str | None] = []
        self.unavailable = {"uploads": False, "polls": 0}      # 503s to give: every upload / the next N polls
        self.blobs = Server(self.route_blob)
        self.api = Server(self.route)
        self.url = self.api.url

    def route_blob(self, handler, method):
        self.blob_auth.append(handler.headers.get("Authorization"))
        reply(handler, 200, b"ply cleaned bytes",
              {"Content-Disposition": 'attachment; filename="../../evil/room_cleaned.ply"'})

    def route(self, h, method):
        if h.headers.get("Authorization") != f"Bearer {KEY}":
            return reply(h, 401, {"detail": "invalid or missing API key"})
        body = h.rfile.read(int(h.headers.get("Content-Length", 0))) if method == "POST" else b""
        if (method, h.path) == ("POST", "/v1/scans"):
            if self.unavailable["uploads"]:
                return reply(h, 503, {"detail": "storage is unavailable"})
            return self.upload(h, body)
        if (method, h.path) == ("POST", "/v1/jobs"):
            return self.create_job(h, json.loads(body))
        if match := re.fullmatch(r"/v1/jobs/([\w-]+)", h.path):
            return self.poll(h, match[1])
        if match := re.fullmatch(r"/v1/jobs/([\w-]+)/artifacts/(\w+)", h.path):
            return self.artifact(h, match[2])
        reply(h, 404, {"detail": "Not Found"})

    def upload(self, h, body):
        form = BytesParser(policy=policy.HTTP).parsebytes(
            f"Content-Type: {h.headers['Content-Type']}\r\n\r\n".encode() + body)
        fields = {part.get_param("name", header="content-disposition"): part for part in form.iter_parts()}
        upload = {"filename": fields["file"].get_filename(), "bytes": fields["file"].get_payload(decode=True),
                  "origin": fields["origin"].get_content() if "origin" in fields else None,
                  "chunked": "Transfer-Encoding" in h.headers}
        self.uploads.append(upload)
        if upload["bytes"].startswith(b"not a scan"):
            return reply(h, 422, {"detail": "the file is not a scan: no PLY, NPY or XYZ content found"})
        scan_id = f"scan-{len(self.scans)}"
        self.scans[scan_id] = upload
        reply(h, 201, {"id": scan_id})

    def create_job(self, h, request):
        self.job_requests.append({"body": request, "idempotency_key": h.headers.get("Idempotency-Key")})
        if str(request.get("webhook_url", "")).startswith("ftp:"):
            return reply(h, 422, {"detail": [{"loc": ["body", "webhook_url"], "msg": "must use http or https",
                                              "type": "value_error"}]})
        if request["scan_id"] not in self.scans:
            return reply(h, 404, {"detail": "no such scan"})
        job_id = f"job-{len(self.jobs)}"
        fails = "fail" in self.scans[request["scan_id"]]["filename"]
        self.jobs[job_id] = {"id": job_id, "scan_id": request["scan_id"], "polls": 0, "fails": fails}
        reply(h, 202, {"id": job_id, "state": "queued"})

    def poll(self, h, job_id):
        if self.unavailable["polls"]:
            self.unavailable["polls"] -= 1
            return reply(h, 503, {"detail": "redis is unavailable"})
        if job_id not in self.jobs:
            return reply(h, 404, {"detail": "no such job"})
        job = self.jobs[job_id]
        job["polls"] += 1
        state = {1: "queued", 2: "running"}.get(job["polls"], "failed" if job["fails"] else "succeeded")
        reply(h, 200, {
            "id": job_id, "scan_id": job["scan_id"], "state": state,
            "stage": {"queued": None, "running": "infer"}.get(state, "done"),
            "progress": {"queued": 0, "running": 50}.get(state, 100),
            "error": {"code": "model_error", "message": "the network ran out of memory"} if state == "failed" else None,
            "artifacts": ["cleaned", "labels", "scores", "report", "preview"] if state == "succeeded" else []})

    def artifact(self, h, name):
        if name == "cleaned":
            return reply(h, 302, headers={"Location": f"{self.blobs.url}/presigned/cleaned?sig=abc"})
        if name == "report":
            return reply(h, 200, json.dumps(REPORT).encode(),
                         {"Content-Disposition": 'attachment; filename="room_report.json"'})
        headers = {"labels": {"Content-Disposition": 'attachment; filename="room_labels.npy"'},
                   "scores": {"Content-Disposition": "attachment; filename*=UTF-8''..%2F.hidden_scores.npy"}}
        reply(h, 200, f"{name} bytes".encode(), headers.get(name, {}))

    def close(self):
        self.api.close()
        self.blobs.close()


@pytest.fixture
def api(monkeypatch):
    for proxy in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(proxy, raising=False)
    server = FakeApi()
    yield server
    server.close()


@pytest.fixture
def scan(tmp_path):
    path = tmp_path / "room.npy"
    np.save(path, np.arange(300, dtype=np.float64).reshape(100, 3))
    return path


def submit(*args, url, key=KEY):
    return main(["submit", *map(str, args), "--url", url, "--key", key, "--poll", "0.01"])


def test_upload_job_wait_and_downloads(api, scan, tmp_path, capsys):
    out = tmp_path / "results"
    code = submit(scan, "--wait", "--out", out, "--origin", "1,2,3", "--threshold", "0.7",
                  "--webhook", "https://hooks.example.com/done", url=api.url)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    (upload,) = api.uploads
    assert upload["filename"] == "room.npy" and upload["bytes"] == scan.read_bytes()
    assert not upload["chunked"]                        # a file object with a known length, streamed
    assert upload["origin"] == "1.0,2.0,3.0"
    (job_request,) = api.job_requests
    assert job_request["body"] == {"scan_id": "scan-0", "options": {"threshold": 0.7},
                                   "webhook_url": "https://hooks.example.com/done"}
    assert job_request["idempotency_key"]
    # Files under the server's names, sanitised; the redirect was followed without the API key.
    assert sorted(p.name for p in out.iterdir()) == [
        "hidden_scores.npy", "room_cleaned.ply", "room_labels.npy", "room_preview.png", "room_report.json"]
    assert (out / "room_cleaned.ply").read_bytes() == b"ply cleaned bytes"
    assert api.blob_auth == [None]
    assert json.loads((out / "room_report.json").read_text()) == REPORT
    assert "removed 40 of 100 points (60 kept), threshold 0.7" in captured.out
    assert "running infer 50%" in captured.err and "succeeded" in captured.err


def test_the_sensor_position_beside_the_file_is_uploaded_with_it(api, scan, capsys):
    (scan.parent / "room.npy.origin").write_text("4 5 6\n")
    assert submit(scan, url=api.url) == 0, capsys.readouterr().err
    assert submit(scan, "--origin", "1,2,3", url=api.url) == 0     # the command line wins
    assert [upload["origin"] for upload in api.uploads] == ["4.0,5.0,6.0", "1.0,2.0,3.0"]
    (scan.parent / "room.npy.origin").write_text("somewhere\n")
    assert submit(scan, url=api.url) != 0
    assert "room.npy.origin: expected the sensor position" in capsys.readouterr().err
    assert len(api.uploads) == 2                                   # nothing sent


def test_no_intensity_asks_the_job_for_geometry_alone(api, scan):
    assert submit(scan, "--no-intensity", url=api.url) == 0
    (job_request,) = api.job_requests
    assert job_request["body"]["options"] == {"intensity": False}


def test_no_region_gate_asks_the_job_to_remove_every_flagged_point(api, scan):
    assert submit(scan, "--no-region-gate", url=api.url) == 0
    (job_request,) = api.job_requests
    assert job_request["body"]["options"] == {"region_gate": False}


def test_without_wait_prints_the_job_id(api, scan, capsys):
    assert submit(scan, url=api.url) == 0
    assert capsys.readouterr().out.strip() == "job-0"


def test_wait_without_out_still_prints_the_counts(api, scan, capsys):
    assert submit(scan, "--wait", url=api.url) == 0
    assert "removed 40 of 100 points" in capsys.readouterr().out


def assert_one_line_error(stderr, *fragments):
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpr submit: error:"), stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_wrong_key_is_401(api, scan, capsys):
    assert submit(scan, "--wait", url=api.url, key="wrong") == 2
    assert_one_line_error(capsys.readouterr().err, "401", "invalid or missing API key", "--key")
    assert api.jobs == {}


def test_422_detail_is_shown(api, tmp_path, capsys):
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a scan at all")
    assert submit(junk, "--wait", url=api.url) == 2
    assert_one_line_error(capsys.readouterr().err, "422", "the file is not a scan")


def test_422_validation_list_is_shown(api, scan, capsys):
    assert submit(scan, "--webhook", "ftp://example.com/x", url=api.url) == 2
    assert_one_line_error(capsys.readouterr().err, "422", "webhook_url: must use http or https")


def test_503_on_upload_is_one_line(api, scan, capsys):
    api.unavailable["uploads"] = True
    assert submit(scan, "--wait", url=api.url) == 2
    assert_one_line_error(capsys.readouterr().err, "503", "storage is unavailable", "try again shortly")


def test_wait_rides_out_a_short_outage(api, scan, capsys):
    api.unavailable["polls"] = 2
    assert submit(scan, "--wait", url=api.url) == 0
    captured = capsys.readouterr()
    assert "waiting for the API" in captured.err and "removed 40 of 100 points" in captured.out


def test_unknown_job_is_404(api):
    with ApiClient(api.url, KEY) as client, pytest.raises(ApiError, match="404 Not Found: no such job") as error:
        client.job("job-absent")
    assert not error.value.transient            # --wait stops at once instead of riding it out


def test_failed_job_exits_1_with_its_error(api, tmp_path, scan, capsys):
    failing = scan.rename(tmp_path / "will_fail.npy")
    assert submit(failing, "--wait", "--out", tmp_path / "out", url=api.url) == 1
    err = capsys.readouterr().err
    assert "job job-0 failed: model_error: the network ran out of memory" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_connection_refused_is_one_clear_line(scan, capsys):
    url = f"http://127.0.0.1:{free_port()}"
    assert submit(scan, "--wait", url=url) == 2
    assert_one_line_error(capsys.readouterr().err, f"cannot reach the API at {url}: is it running? (make up)")


def test_connection_refused_in_a_real_process_has_no_traceback(scan):
    url = f"http://127.0.0.1:{free_port()}"
    result = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(scan)], capture_output=True,
                            text=True, timeout=60, env={"PATH": "/usr/bin:/bin", "VPR_URL": url})
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert_one_line_error(result.stderr, "cannot reach the API")


def test_missing_file(tmp_path, capsys):
    assert submit(tmp_path / "absent.ply", url="http://127.0.0.1:9") == 2
    assert_one_line_error(capsys.readouterr().err, "no such file")
