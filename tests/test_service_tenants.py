"""Keys and tenants: every route but health needs a key, and no tenant reaches another's data."""
import httpx
import pytest

from tests.service_client import Api


@pytest.fixture(scope="module")
def acme_job(service, room_scan):
    acme = Api(service.url, "acme-key")
    scan = acme.upload(room_scan)
    job = acme.wait(acme.submit(scan["id"])["id"])
    assert job["state"] == "succeeded"
    batch = acme.http.post("/v1/batches", json={"scan_ids": [scan["id"]]}).json()
    return scan["id"], job["id"], batch["id"]


def routes(scan_id, job_id, batch_id):
    return [
        ("GET", f"/v1/scans/{scan_id}"), ("GET", f"/v1/jobs/{job_id}"),
        ("GET", f"/v1/jobs/{job_id}/artifacts/labels"),
        ("GET", f"/v1/jobs/{job_id}/artifacts/cleaned?redirect=true"),
        ("POST", f"/v1/jobs/{job_id}/cancel"), ("POST", f"/v1/jobs/{job_id}/retry"),
        ("DELETE", f"/v1/jobs/{job_id}"), ("GET", f"/v1/batches/{batch_id}"),
        ("POST", f"/v1/scans/uploads/{scan_id}/complete"),
    ]


def test_no_key_and_wrong_key_get_401_everywhere(service, acme_job):
    for key in (None, "not-a-key", "acme-key-but-longer"):
        client = Api(service.url, key).http
        for method, path in routes(*acme_job) + [("GET", "/v1/scans"), ("GET", "/v1/jobs"),
                                                 ("POST", "/v1/jobs"), ("POST", "/v1/batches"),
                                                 ("GET", "/v1/info")]:
            assert client.request(method, path).status_code == 401, (key, method, path)
    assert httpx.get(service.url + "/healthz").status_code == 200


def test_another_tenant_gets_404_on_every_route(service, acme_job):
    globex = Api(service.url, "globex-key").http
    for method, path in routes(*acme_job):
        assert globex.request(method, path).status_code == 404, (method, path)
    scan_id, job_id, _ = acme_job
    assert globex.post("/v1/jobs", json={"scan_id": scan_id}).status_code == 404
    assert globex.post("/v1/batches", json={"scan_ids": [scan_id]}).status_code == 422
    listed_scans = globex.get("/v1/scans", params={"limit": 200}).json()["items"]
    listed_jobs = globex.get("/v1/jobs", params={"limit": 200, "scan_id": scan_id}).json()["items"]
    assert scan_id not in {s["id"] for s in listed_scans} and listed_jobs == []
    # The job is still there for its owner, untouched by the other tenant's attempts.
    acme = Api(service.url, "acme-key")
    assert acme.job(job_id)["state"] == "succeeded"


def test_ids_that_are_not_ids_are_404_not_a_key(service):
    acme = Api(service.url, "acme-key").http
    for bad in ("..%2F..%2Fglobex%2Fjobs%2Fx", "UPPER", "a" * 80, "x%00y"):
        assert acme.get(f"/v1/jobs/{bad}").status_code == 404
        assert acme.get(f"/v1/scans/{bad}").status_code == 404


def test_presigned_download_is_short_lived_and_works(service, acme_job):
    _, job_id, _ = acme_job
    acme = Api(service.url, "acme-key").http
    response = acme.get(f"/v1/jobs/{job_id}/artifacts/report", params={"redirect": "true"})
    assert response.status_code == 307
    url = response.headers["location"]
    assert f"X-Amz-Expires={service.settings().presign_seconds}" in url
    assert httpx.get(url).status_code == 200
