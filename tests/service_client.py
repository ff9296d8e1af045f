"""A small HTTP client over the real API for the integration tests."""
from __future__ import annotations

import re
import time
from pathlib import Path

import httpx

FINAL = ("succeeded", "failed", "canceled")


class Api:
    def __init__(self, url: str, key: str | None):
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.http = httpx.Client(base_url=url, headers=headers, timeout=30)

    def upload(self, path: Path, origin: str | None = None) -> dict:
        with open(path, "rb") as handle:
            response = self.http.post("/v1/scans", files={"file": (path.name, handle)},
                                      data={"origin": origin} if origin else None)
        assert response.status_code == 201, response.text
        return response.json()

    def submit(self, scan_id: str, key: str | None = None, **body) -> dict:
        headers = {"Idempotency-Key": key} if key else {}
        response = self.http.post("/v1/jobs", json={"scan_id": scan_id, **body}, headers=headers)
        assert response.status_code == 202, response.text
        return response.json()

    def job(self, job_id: str) -> dict:
        response = self.http.get(f"/v1/jobs/{job_id}")
        assert response.status_code == 200, response.text
        return response.json()

    def wait(self, job_id: str, timeout: float = 120, states=FINAL) -> dict:
        """Polls until the job is in one of `states`. A 503 ("retry later": storage or Redis away)
        is retried, as the API asks of its clients; any other error fails at once."""
        deadline = time.monotonic() + timeout
        job = {"state": "unknown", "stage": "the API answered 503 throughout"}
        while time.monotonic() < deadline:
            response = self.http.get(f"/v1/jobs/{job_id}")
            if response.status_code != 503:
                assert response.status_code == 200, response.text
                job = response.json()
                if job["state"] in states:
                    return job
            time.sleep(0.25)
        raise TimeoutError(f"job {job_id} still {job['state']} ({job['stage']}) after {timeout} s")

    def job_counts(self) -> dict[str, float]:
        """`vpr_jobs{state}` of /metrics (unfinished jobs now; finished attempts by outcome)."""
        response = self.http.get("/metrics")
        assert response.status_code == 200, response.text
        return {match[0]: float(match[1]) for match in re.findall(r'^vpr_jobs\{state="(\w+)"\} (\S+)$',
                                                                   response.text, flags=re.M)}

    def artifact(self, job_id: str, name: str) -> bytes:
        response = self.http.get(f"/v1/jobs/{job_id}/artifacts/{name}")
        assert response.status_code == 200, response.text
        return response.content
