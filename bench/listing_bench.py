"""Seconds to list a tenant's jobs against a real S3 server (SeaweedFS), as the API's routes do.

    .venv/bin/python -m bench.listing_bench --jobs 1000

Writes `--jobs` job records of one tenant (a tenth of them failed), then times, best of three
(after one unmeasured call):
the first page of 50 (no filter), and a page filtered by state=failed, which reads records until
it has 50 failed ones or none are left. Each record is one GET (the bucket is the truth; there is
no index), so these are what a firm with years of jobs waits for.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from bench.head_cost import best_seconds
from services.records import JobRecord, Records, page
from services.storage import keys
from tests.stack import Stack


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=1000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        stack = Stack(Path(tmp))
        try:
            stack.start_s3()
            store = stack.store()
            store.ensure_bucket()
            records = Records(store)
            tenant = "acme"
            for n in range(args.jobs):
                state = "failed" if n % 10 == 0 else "succeeded"
                records.put_job(JobRecord(id=f"job{n:08d}", tenant=tenant, scan_id="scan", state=state))

            def listing(state=None):
                ids = records.ids(keys.job_prefix(tenant))
                return page(ids, lambda i: records.get_job(tenant, i), 50, None,
                            lambda job: state is None or job.state == state)

            assert len(listing()[0]) == 50 and len(listing("failed")[0]) == min(50, (args.jobs + 9) // 10)
            print(f"| jobs | first page of 50 | page of 50 failed (of {(args.jobs + 9) // 10}) |")
            print("|---|---|---|")
            print(f"| {args.jobs} | {best_seconds(listing, 3):.2f} s | {best_seconds(lambda: listing('failed'), 3):.2f} s |")
        finally:
            stack.close()


if __name__ == "__main__":
    main()
