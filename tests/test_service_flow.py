"""The service end to end, over HTTP, with real Redis, S3 server, Celery worker and uvicorn."""
import json
import subprocess
import sys

import numpy as np
from PIL import Image
import io


def test_upload_job_artifacts_match_vpr_clean(acme, room_scan, tmp_path):
    scan = acme.upload(room_scan)
    assert scan["format"] == "npy" and scan["points"] == len(np.load(room_scan))
    job = acme.wait(acme.submit(scan["id"])["id"])
    assert job["state"] == "succeeded", job
    assert job["progress"] == 100 and job["started_at"] and job["finished_at"]
    assert {"cleaned", "labels", "scores", "report", "preview"} <= set(job["artifacts"])

    labels = np.load(io.BytesIO(acme.artifact(job["id"], "labels")))
    scores = np.load(io.BytesIO(acme.artifact(job["id"], "scores")))
    cleaned = np.load(io.BytesIO(acme.artifact(job["id"], "cleaned")))
    report = json.loads(acme.artifact(job["id"], "report"))
    preview = Image.open(io.BytesIO(acme.artifact(job["id"], "preview")))
    original = np.load(room_scan)
    assert labels.dtype == np.uint8 and labels.shape == (len(original),)
    assert scores.dtype == np.float32 and scores.shape == (len(original),)
    np.testing.assert_array_equal(cleaned, original[labels == 0])
    assert report["points_in"] == len(original) and report["points_removed"] == int(labels.sum())
    assert report["model"]["sha256"] and report["threshold"] == job["metrics"]["threshold"]
    assert preview.format == "PNG" and preview.size[0] == 1024

    # The same file through `vpr clean` on this machine gives the same labels.
    out = tmp_path / "clean.npy"
    cli_labels = tmp_path / "labels.npy"
    result = subprocess.run([sys.executable, "-m", "cli.main", "clean", str(room_scan), "-o", str(out),
                             "--labels-out", str(cli_labels), "-q"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    np.testing.assert_array_equal(np.load(cli_labels), labels)


def test_a_job_may_choose_the_unprojection_rule(acme, room_scan):
    from model.checkpoint import load_bundle

    scan = acme.upload(room_scan)
    job = acme.wait(acme.submit(scan["id"], options={"rule": "eq5"})["id"])
    assert job["state"] == "succeeded", job
    # The threshold follows the rule: the one validation chose for Eq. 5, not the model's own.
    calibrated = load_bundle().calibrated_threshold("eq5")
    assert job["metrics"]["rule"] == "eq5" and job["metrics"]["threshold"] == calibrated
    assert calibrated != load_bundle().pipeline.threshold
    default = acme.wait(acme.submit(scan["id"])["id"])
    assert default["metrics"]["rule"] == load_bundle().pipeline.unprojection
    unknown = acme.http.post("/v1/jobs", json={"scan_id": scan["id"], "options": {"rule": "closest"}})
    assert unknown.status_code == 422 and "rule" in unknown.text


def test_the_original_upload_is_kept_unmodified(acme, service, room_scan):
    scan = acme.upload(room_scan)
    acme.wait(acme.submit(scan["id"])["id"])
    from services.storage import keys

    stored = service.store().get_bytes(keys.scan_original("acme", scan["id"]))
    assert stored == room_scan.read_bytes()


def test_idempotent_submission(acme, room_scan):
    scan = acme.upload(room_scan)
    first = acme.submit(scan["id"], key="order-17")
    second = acme.submit(scan["id"], key="order-17")
    assert first["id"] == second["id"]
    other = acme.http.post("/v1/jobs", json={"scan_id": scan["id"], "options": {"threshold": 0.3}},
                           headers={"Idempotency-Key": "order-17"})
    assert other.status_code == 409
    assert acme.submit(scan["id"], key="order-18")["id"] != first["id"]


def test_cancel_a_queued_and_a_running_job(acme, service, tmp_path):
    from tests.conftest import mirror_room

    points, _ = mirror_room(seed=5, n_box=400_000, n_wall=600_000)
    big = tmp_path / "big.npy"
    np.save(big, points.astype(np.float32))
    scan = acme.upload(big)
    running = acme.submit(scan["id"])
    queued = acme.submit(scan["id"])  # one worker: this one waits behind the first
    acme.wait(running["id"], states=("running",), timeout=60)
    response = acme.http.post(f"/v1/jobs/{queued['id']}/cancel")
    assert response.status_code == 202 and response.json()["state"] == "canceled"
    acme.http.post(f"/v1/jobs/{running['id']}/cancel")
    assert acme.wait(running["id"])["state"] == "canceled"
    assert acme.job(queued["id"])["state"] == "canceled"
    assert acme.job(running["id"])["artifacts"] == []


def test_retry_of_a_failed_job(acme, service, room_scan):
    from services.storage import keys

    scan = acme.upload(room_scan)
    store = service.store()
    original = keys.scan_original("acme", scan["id"])
    saved = store.get_bytes(original)
    store.delete(original)  # the stored scan goes missing: the job must fail, saying so
    before = acme.job_counts()
    failed = acme.wait(acme.submit(scan["id"])["id"])
    assert failed["state"] == "failed" and failed["error"]["code"] == "scan_missing"
    # The outcome is counted once, though the worker and the job service both record it.
    assert acme.job_counts()["failed"] == before["failed"] + 1
    store.put_bytes(original, saved)
    retried = acme.http.post(f"/v1/jobs/{failed['id']}/retry")
    assert retried.status_code == 202 and retried.json()["attempt"] == 2
    done = acme.wait(failed["id"])
    assert done["state"] == "succeeded" and done["error"] is None
    after = acme.job_counts()
    assert after["failed"] == before["failed"] + 1 and after["succeeded"] == before["succeeded"] + 1
    assert acme.http.post(f"/v1/jobs/{failed['id']}/retry").status_code == 409  # succeeded: no retry


def test_pagination_walks_every_job_once(acme, room_scan):
    scan = acme.upload(room_scan)
    made = {acme.submit(scan["id"])["id"] for _ in range(5)}
    seen, cursor = [], None
    while True:
        params = {"limit": 2, "scan_id": scan["id"], **({"cursor": cursor} if cursor else {})}
        body = acme.http.get("/v1/jobs", params=params).json()
        assert len(body["items"]) <= 2
        seen += [job["id"] for job in body["items"]]
        cursor = body["next_cursor"]
        if not cursor:
            break
    assert sorted(seen) == sorted(made) and len(seen) == len(set(seen))
    assert seen == sorted(seen, reverse=True)  # newest first
    for job_id in made:
        acme.wait(job_id)
    assert all(j["state"] == "succeeded" for j in acme.http.get(
        "/v1/jobs", params={"state": "succeeded", "limit": 200}).json()["items"])


def test_batch_of_scans(acme, room_scan):
    ids = [acme.upload(room_scan)["id"] for _ in range(2)]
    batch = acme.http.post("/v1/batches", json={"scan_ids": ids}).json()
    assert batch["jobs"] == 2
    for job_id in batch["job_ids"]:
        acme.wait(job_id)
    summary = acme.http.get(f"/v1/batches/{batch['id']}").json()
    assert summary["counts"]["succeeded"] == 2
    assert summary["metrics"]["points_in"] == 2 * len(np.load(room_scan))
    assert acme.http.post("/v1/batches", json={"scan_ids": ["nope"]}).status_code == 422


def test_delete_removes_the_job_and_its_artifacts_never_the_scan(acme, service, room_scan):
    from services.storage import keys

    scan = acme.upload(room_scan)
    job = acme.wait(acme.submit(scan["id"])["id"])
    assert acme.http.delete(f"/v1/jobs/{job['id']}").status_code == 204
    assert acme.http.get(f"/v1/jobs/{job['id']}").status_code == 404
    store = service.store()
    assert not [o for o in store.list(keys.job_prefix("acme", job["id"]), recursive=True) if not o.is_dir]
    assert store.exists(keys.scan_original("acme", scan["id"]))
    assert acme.http.get(f"/v1/scans/{scan['id']}").status_code == 200


def test_deleting_a_running_job_leaves_nothing_behind(acme, service, tmp_path):
    import time

    from services.storage import keys
    from tests.conftest import mirror_room

    points, _ = mirror_room(seed=8, n_box=400_000, n_wall=600_000)
    big = tmp_path / "big.npy"
    np.save(big, points.astype(np.float32))
    job = acme.submit(acme.upload(big)["id"])
    acme.wait(job["id"], states=("running",), timeout=60)
    assert acme.http.delete(f"/v1/jobs/{job['id']}").status_code == 204
    time.sleep(8)  # the worker reaches its next stage and stops
    store = service.store()
    assert acme.http.get(f"/v1/jobs/{job['id']}").status_code == 404
    assert not [o for o in store.list(keys.job_prefix("acme", job["id"]), recursive=True) if not o.is_dir]


def test_a_job_reads_the_scans_intensity_unless_told_not_to(acme, tmp_path):
    from model.synth import ScannerParams, generate_scan

    synth = generate_scan("street", 7005, ScannerParams(step_deg=0.6), randomize_scanner=False)
    pts = tmp_path / "street.pts"      # Leica's PTS: x y z intensity, which carries the intensity
    rows = np.column_stack([synth.points, np.round(synth.intensity * 2000)])
    pts.write_text(f"{len(rows)}\n" + "\n".join(f"{x:.4f} {y:.4f} {z:.4f} {int(i)}" for x, y, z, i in rows) + "\n")
    scan = acme.upload(pts)
    read = acme.wait(acme.submit(scan["id"])["id"])
    ignored = acme.wait(acme.submit(scan["id"], options={"intensity": False})["id"])
    assert read["state"] == ignored["state"] == "succeeded", (read, ignored)
    assert json.loads(acme.artifact(read["id"], "report"))["intensity_used"]
    assert not json.loads(acme.artifact(ignored["id"], "report"))["intensity_used"]
    scores_read = np.load(io.BytesIO(acme.artifact(read["id"], "scores")))
    scores_ignored = np.load(io.BytesIO(acme.artifact(ignored["id"], "scores")))
    assert not np.array_equal(scores_read, scores_ignored)
    # The cleaned scan and the virtual points, both written from one read of the PTS's lines
    # (formats.one_read_for_writes), are the upload's point lines split by the labels.
    labels = np.load(io.BytesIO(acme.artifact(read["id"], "labels")))
    assert labels.any(), "the street's ghosts were to give a virtual artifact"
    point_lines = pts.read_text().splitlines()[1:]
    cleaned, virtual = (acme.artifact(read["id"], name).decode().splitlines() for name in ("cleaned", "virtual"))
    assert [int(cleaned[0]), int(virtual[0])] == [int((labels == 0).sum()), int(labels.sum())]
    assert cleaned[1:] == [line for line, label in zip(point_lines, labels) if label == 0]
    assert virtual[1:] == [line for line, label in zip(point_lines, labels) if label == 1]


def test_a_job_removes_points_only_as_part_of_a_ghost_region_unless_told_not_to(acme, tmp_path):
    from model.synth import ScannerParams, generate_scan

    synth = generate_scan("symmetric", 7010, ScannerParams(step_deg=0.4), randomize_scanner=False)
    street = tmp_path / "street.npy"       # a street without glass: its flagged points are specks
    np.save(street, synth.points.astype(np.float32))
    scan = acme.upload(street)
    gated = acme.wait(acme.submit(scan["id"])["id"])
    ungated = acme.wait(acme.submit(scan["id"], options={"region_gate": False})["id"])
    assert gated["state"] == ungated["state"] == "succeeded", (gated, ungated)
    kept, removed = (json.loads(acme.artifact(j["id"], "report")) for j in (gated, ungated))
    assert removed["points_removed"] > 0 and removed["points_kept_by_region_gate"] == 0
    assert kept["points_removed"] == 0 and kept["points_kept_by_region_gate"] == removed["points_removed"]


def test_a_job_keeps_the_points_outside_the_models_elevations_and_says_so(acme, tmp_path):
    from bench.empty_room import bare_room
    from model.checkpoint import load_bundle

    corridor = tmp_path / "corridor.npy"
    np.save(corridor, bare_room(30_000, low_deg=-85.0).astype(np.float32))
    job = acme.wait(acme.submit(acme.upload(corridor)["id"])["id"])
    assert job["state"] == "succeeded", job
    report = json.loads(acme.artifact(job["id"], "report"))
    labels = np.load(io.BytesIO(acme.artifact(job["id"], "labels")))
    points = np.load(corridor).astype(np.float64)
    elevation = np.degrees(np.arcsin(points[:, 2] / np.linalg.norm(points, axis=1)))
    low, high = load_bundle().pipeline.elevation_band_deg
    outside = (elevation < low) | (elevation > high)
    assert report["points_outside_band_kept"] == int(outside.sum()) > 0
    assert np.all(labels[outside] == 0)
    assert any("outside the elevations" in warning for warning in report["warnings"])
