"""Uploads: limits, refused content, presigned uploads for big files, and the `vpr submit` client
against the real server."""
import json
import os
import subprocess
import sys

import httpx
import numpy as np

from tests.conftest import real_fixtures_dir


def post_file(api, name, data: bytes):
    return api.http.post("/v1/scans", files={"file": (name, data)})


def test_over_the_point_limit_is_422_naming_the_limit(acme, tmp_path):
    path = tmp_path / "many.npy"
    np.save(path, np.ones((2_600_000, 3), np.float32))
    with open(path, "rb") as handle:
        response = acme.http.post("/v1/scans", files={"file": ("many.npy", handle)})
    assert response.status_code == 422
    assert "2,500,000" in response.json()["detail"] and "VPR_MAX_POINTS" in response.json()["detail"]


def test_over_the_size_limit_is_413(acme):
    response = post_file(acme, "huge.xyz", b"1 2 3\n" * 7_000_000)  # 42 MB, over the test's 40 MB
    assert response.status_code == 413 and "VPR_MAX_UPLOAD_BYTES" in response.json()["detail"]


def test_files_that_are_not_scans_are_refused_before_any_job(acme):
    cases = {
        "empty.las": b"",
        "notes.las": b"these are my notes, not a point cloud\n",
        "cut.las": (real_fixtures_dir() / "simple.las").read_bytes()[:5000],
    }
    for name, data in cases.items():
        response = post_file(acme, name, data)
        assert response.status_code == 422, (name, response.text)
        assert response.json()["detail"], name
    corrupt = post_file(acme, "corrupt.e57", (real_fixtures_dir() / "corrupt_crc.e57").read_bytes())
    assert corrupt.status_code == 422
    listed = acme.http.get("/v1/scans", params={"limit": 200}).json()["items"]
    assert not {s["filename"] for s in listed} & {"empty.las", "notes.las", "cut.las", "corrupt.e57"}


def test_bad_values_found_only_by_reading_fail_the_job_with_the_reason(acme):
    # The upload check reads headers, not every coordinate: a NaN deep in a text file is found by
    # the worker, and the job fails saying so.
    response = post_file(acme, "nan.xyz", b"1 2 3\n4 5 6\nnan 1 1\n")
    assert response.status_code == 201
    job = acme.wait(acme.submit(response.json()["id"])["id"])
    assert job["state"] == "failed" and job["error"]["code"] == "bad_input"
    assert "NaN" in job["error"]["message"] or "finite" in job["error"]["message"], job["error"]


def test_a_hostile_file_name_never_reaches_a_key(acme, service, room_scan):
    with open(room_scan, "rb") as handle:
        response = acme.http.post("/v1/scans", files={"file": ("../../globex/scans/x/original", handle)})
    assert response.status_code == 201
    scan = response.json()
    assert "/" not in scan["filename"] and ".." not in scan["filename"]
    names = [o.object_name for o in service.store().list("", recursive=True)]
    assert not [n for n in names if n.startswith("globex/scans/x")]


def test_presigned_upload_then_complete(acme, room_scan):
    grant = acme.http.post("/v1/scans/uploads", params={"filename": "site 4.npy"}).json()
    assert grant["method"] == "PUT" and grant["expires_in"] > 0
    incomplete = acme.http.post(f"/v1/scans/uploads/{grant['scan_id']}/complete")
    assert incomplete.status_code == 409  # nothing uploaded yet
    put = httpx.put(grant["url"], content=room_scan.read_bytes())
    assert put.status_code == 200, put.text
    done = acme.http.post(f"/v1/scans/uploads/{grant['scan_id']}/complete")
    assert done.status_code == 201, done.text
    scan = done.json()
    assert scan["source"] == "presigned" and scan["points"] == len(np.load(room_scan))
    assert acme.wait(acme.submit(scan["id"])["id"])["state"] == "succeeded"


def test_vpr_submit_against_the_real_service(service, room_scan, tmp_path):
    env = {**os.environ, "VPR_URL": service.url, "VPR_KEY": "acme-key"}
    out = tmp_path / "results"
    result = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(room_scan), "--wait", "--out", str(out)],
                            capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "room_clean.npy" in names and "room_report.json" in names and "room_preview.png" in names
    labels = np.load(out / "room_labels.npy")
    report = json.loads((out / "room_report.json").read_text())
    assert report["points_removed"] == int(labels.sum())
    refused = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(room_scan)],
                             capture_output=True, text=True, timeout=120, env={**env, "VPR_KEY": "wrong"})
    assert refused.returncode == 2 and "Traceback" not in refused.stderr and "401" in refused.stderr
