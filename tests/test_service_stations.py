"""A file with several scan positions fans out one task per station in the service, and the
joined result equals `vpr clean`'s on the same file (real E57 and PTX files from other tools)."""
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from services.storage import keys
from tests.conftest import real_fixtures_dir


@pytest.mark.parametrize("name", ["pdal_A_B.e57", "pdal_multiple-and-transform.ptx"])
def test_multi_station_scan_fans_out_and_joins(acme, service, tmp_path, name):
    path = real_fixtures_dir() / name
    scan = acme.upload(path)
    assert scan["stations"] >= 2
    job = acme.wait(acme.submit(scan["id"])["id"], timeout=180)
    assert job["state"] == "succeeded", job
    report = json.loads(acme.artifact(job["id"], "report"))
    assert len(report["stations"]) == scan["stations"]
    assert sum(s["points"] for s in report["stations"]) <= report["points_in"]
    # One part per station was written by the station tasks.
    prefix = keys.job_prefix("acme", job["id"]) + "stations/a1/"
    parts = sorted(o.object_name[len(prefix):] for o in service.store().list(prefix))
    assert parts == sorted(f"{k}.npz" for k in range(scan["stations"]))

    labels = np.load(io.BytesIO(acme.artifact(job["id"], "labels")))
    cli_labels = tmp_path / "labels.npy"
    result = subprocess.run([sys.executable, "-m", "cli.main", "clean", str(path), "-o",
                             str(tmp_path / f"out{path.suffix}"), "--labels-out", str(cli_labels), "-q"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    np.testing.assert_array_equal(np.load(cli_labels), labels)
    cleaned = acme.http.get(f"/v1/jobs/{job['id']}/artifacts/cleaned")
    assert cleaned.status_code == 200 and path.suffix in cleaned.headers["content-disposition"]
