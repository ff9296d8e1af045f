"""`make up` starts the service without Docker, a second `up` starts nothing, `make down` stops
exactly what `up` started (here on ports of its own, beside the session's stack)."""
import os
import subprocess
import sys

import httpx

from tests.stack import REPO, free_port_block, wait_for


def test_up_twice_then_down(tmp_path, room_scan):
    base = free_port_block()
    env = {**os.environ, "VPR_STACK_DIR": str(tmp_path / "stack"), "VPR_API_PORT": str(base + 7),
           "VPR_S3_ENDPOINT": f"127.0.0.1:{base}", "VPR_S3_BASE_PORT": str(base),
           "VPR_QUEUE": f"vpr-up-{base}", "VPR_BUCKET": f"vpr-up-{base}", "VPR_API_KEYS": "demo:demo-key"}
    script = [sys.executable, str(REPO / "scripts" / "local_stack.py")]
    try:
        first = subprocess.run(script + ["up"], env=env, capture_output=True, text=True, timeout=180)
        assert first.returncode == 0, first.stdout + first.stderr
        assert "s3" in first.stdout and "api" in first.stdout and "worker1" in first.stdout
        assert f"http://127.0.0.1:{base + 7}" in first.stdout
        url = f"http://127.0.0.1:{base + 7}"
        wait_for(lambda: httpx.get(url + "/readyz").status_code == 200, 30, "readyz")
        second = subprocess.run(script + ["up"], env=env, capture_output=True, text=True, timeout=60)
        assert second.returncode == 0 and "nothing (already running)" in second.stdout

        headers = {"Authorization": "Bearer demo-key"}
        with open(room_scan, "rb") as handle:
            scan = httpx.post(url + "/v1/scans", files={"file": ("room.npy", handle)}, headers=headers).json()
        job = httpx.post(url + "/v1/jobs", json={"scan_id": scan["id"]}, headers=headers).json()
        wait_for(lambda: httpx.get(f"{url}/v1/jobs/{job['id']}", headers=headers).json()["state"] == "succeeded",
                 120, "the job")
    finally:
        down = subprocess.run(script + ["down"], env=env, capture_output=True, text=True, timeout=180)
    assert down.returncode == 0, down.stderr
    assert {"stopped api", "stopped beat", "stopped worker1", "stopped s3"} <= set(down.stdout.splitlines())
    assert "stopped redis" not in down.stdout  # the machine's Redis was running: not ours to stop
    try:
        httpx.get(f"http://127.0.0.1:{base + 7}/healthz", timeout=2)
        raise AssertionError("the API still answers after down")
    except httpx.TransportError:
        pass
