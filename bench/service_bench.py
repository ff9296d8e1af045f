"""The service's overhead over `vpr clean`, and its throughput with 1 and 2 workers.

    .venv/bin/python -m bench.service_bench [--millions 1] [--scans 6]

Overhead: one 1M-point street scan, (a) `vpr clean` as a whole process with --labels-out, against
(b) the running service: upload over HTTP -> job -> labels downloaded, measured from the client.
The worker has loaded its model before the timed job (as a running service has). Throughput: N
scans submitted at once, wall time until the last finishes, with 1 worker process (2 torch
threads) and with 2 worker processes (1 thread each) on the same 2 cores.
Prints a markdown table; docs/PERFORMANCE.md keeps the latest one.
"""
from __future__ import annotations

import argparse
import io
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.pipeline_bench import street_points
from tests.service_client import Api
from tests.stack import Stack


def timed_vpr_clean(scan: Path, tmp: Path) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cli.main", "clean", str(scan), "-o", str(tmp / "out.npy"),
                    "--labels-out", str(tmp / "labels.npy"), "-q"], check=True)
    return time.perf_counter() - started


def timed_in_process(scan: Path, tmp: Path) -> float:
    """The same work inside one warm process: read, clean, write the labels (no start-up)."""
    from model.checkpoint import load_bundle
    from model.clean import clean_scan, set_cpu_threads
    from model.scan_io import read_scan

    set_cpu_threads(2)
    bundle = load_bundle(None)
    clean_scan(read_scan(scan), bundle)  # warm-up
    started = time.perf_counter()
    result = clean_scan(read_scan(scan), bundle)
    np.save(tmp / "labels.npy", result.labels)
    return time.perf_counter() - started


def timed_service_job(api: Api, scan: Path) -> tuple[float, dict]:
    started = time.perf_counter()
    scan_id = api.upload(scan)["id"]
    job = api.wait(api.submit(scan_id)["id"], timeout=600, states=("succeeded", "failed"))
    labels = np.load(io.BytesIO(api.artifact(job["id"], "labels")))
    assert job["state"] == "succeeded" and len(labels), job
    return time.perf_counter() - started, job


def throughput(stack: Stack, api: Api, scan: Path, count: int) -> float:
    scan_id = api.upload(scan)["id"]
    started = time.perf_counter()
    jobs = [api.submit(scan_id)["id"] for _ in range(count)]
    for job_id in jobs:
        assert api.wait(job_id, timeout=1800)["state"] == "succeeded"
    return count / (time.perf_counter() - started) * 3600


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--millions", type=float, default=1.0)
    parser.add_argument("--scans", type=int, default=6, help="scans per throughput run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        scan = tmp / "street.npy"
        np.save(scan, street_points(args.millions).astype(np.float32))
        rows = []
        for workers, threads in ((1, 2), (2, 1)):
            stack = Stack(tmp / f"stack{workers}", VPR_WORKER_THREADS=str(threads), VPR_INBOX_ENABLED="false")
            try:
                stack.start_s3()
                for i in range(workers):
                    stack.start_worker(f"worker{i}")
                stack.start_api()
                api = Api(stack.url, "acme-key")
                timed_service_job(api, scan)  # warm-up: every worker process has its model loaded
                if workers == 1:
                    direct = min(timed_vpr_clean(scan, tmp) for _ in range(2))
                    warm = timed_in_process(scan, tmp)
                    service = min(timed_service_job(api, scan)[0] for _ in range(2))
                    rows.append(f"| {args.millions:g}M points, upload to downloaded labels | service {service:.2f} s | "
                                f"`vpr clean` process {direct:.2f} s | {100 * (service / direct - 1):+.0f} % |")
                    rows.append(f"| {args.millions:g}M points, same work in one warm process | {warm:.2f} s | "
                                f"service over it | {100 * (service / warm - 1):+.0f} % |")
                per_hour = throughput(stack, api, scan, args.scans)
                rows.append(f"| throughput, {workers} worker(s) x {threads} thread(s) | {args.scans} scans | "
                            f"{per_hour:.0f} scans/hour | |")
            finally:
                stack.close()
    print("| measure | figure | against | difference |\n|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
