"""Load: N small jobs across 2 workers, while a second process polls the status route.

    .venv/bin/python -m bench.load_bench [--jobs 200] [--clients 4] [--rate 40]

The poller (`--poll-only`, started as its own process) keeps `--clients` connections asking
`GET /v1/jobs/{id}` at most `--rate` requests per second in all, for as long as jobs run, and
prints its latencies. Reports p50/p99/max of the status route, requests answered, non-200s, and
the wall time for all jobs. Prints a markdown table; docs/RELIABILITY.md keeps the latest one.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np


def poll(url: str, key: str, job_ids: list[str], clients: int, rate: float, stop_file: Path) -> None:
    latencies, errors = [], 0
    lock = threading.Lock()
    interval = clients / rate

    def client(offset: int) -> None:
        nonlocal errors
        http = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        i = offset
        while not stop_file.exists():
            started = time.perf_counter()
            response = http.get(f"/v1/jobs/{job_ids[i % len(job_ids)]}")
            elapsed = time.perf_counter() - started
            with lock:
                latencies.append(elapsed)
                errors += response.status_code != 200
            i += clients
            time.sleep(max(0.0, interval - elapsed))

    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    print(json.dumps({"latencies": latencies, "errors": errors}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--rate", type=float, default=40.0)
    parser.add_argument("--poll-only", nargs=4, metavar=("URL", "KEY", "IDS_FILE", "STOP_FILE"))
    args = parser.parse_args()
    if args.poll_only:
        url, key, ids_file, stop_file = args.poll_only
        poll(url, key, json.loads(Path(ids_file).read_text()), args.clients, args.rate, Path(stop_file))
        return

    from tests.service_client import Api
    from tests.stack import Stack

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        stack = Stack(tmp / "stack", VPR_INBOX_ENABLED="false")
        try:
            stack.start_s3()
            stack.start_worker("worker-a")
            stack.start_worker("worker-b")
            stack.start_api()
            api = Api(stack.url, "acme-key")
            scan_path = tmp / "small.npy"
            np.save(scan_path, np.random.default_rng(7).normal(scale=5.0, size=(3000, 3)).astype(np.float32))
            scan = api.upload(scan_path)
            started = time.perf_counter()
            ids = [api.submit(scan["id"])["id"] for _ in range(args.jobs)]
            (tmp / "ids.json").write_text(json.dumps(ids))
            stop = tmp / "stop"
            poller = subprocess.Popen([sys.executable, "-m", "bench.load_bench", "--clients", str(args.clients),
                                       "--rate", str(args.rate), "--poll-only", stack.url, "acme-key",
                                       str(tmp / "ids.json"), str(stop)], stdout=subprocess.PIPE, text=True)
            jobs = [api.wait(job_id, timeout=1800) for job_id in ids]
            wall = time.perf_counter() - started
            stop.touch()
            polled = json.loads(poller.communicate(timeout=120)[0])
        finally:
            stack.close()
    succeeded = sum(job["state"] == "succeeded" for job in jobs)
    redelivered = sum(job["deliveries"] != 1 for job in jobs)
    latencies = np.array(polled["latencies"]) * 1000
    print("| measure | value |\n|---|---|")
    print(f"| jobs submitted / succeeded / delivered more than once | {args.jobs} / {succeeded} / {redelivered} |")
    print(f"| wall time, all jobs, 2 workers | {wall:.1f} s ({args.jobs / wall * 3600:.0f} small jobs/hour) |")
    print(f"| status route under load ({args.clients} clients, <= {args.rate:g} req/s) | "
          f"p50 {np.percentile(latencies, 50):.1f} ms, p99 {np.percentile(latencies, 99):.1f} ms, "
          f"max {latencies.max():.1f} ms |")
    print(f"| status requests answered / non-200 | {len(latencies)} / {polled['errors']} |")


if __name__ == "__main__":
    main()
