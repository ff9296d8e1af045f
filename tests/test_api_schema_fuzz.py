"""schemathesis against the running API's own OpenAPI schema: no input, however odd, gets a 5xx.

Run as its command-line tool (its pytest plugin does not load beside this pytest). Requests carry
a valid key: the fuzzing is of what a logged-in client can send; the no-key paths are covered by
test_service_tenants.py. Each operation gets a bounded number of generated cases.
"""
import subprocess
import sys
from pathlib import Path

SCHEMATHESIS = Path(sys.executable).parent / "schemathesis"


def test_no_route_answers_5xx_to_generated_requests(service, tmp_path):
    result = subprocess.run(
        [str(SCHEMATHESIS), "run", service.url + "/openapi.json", "--checks", "not_a_server_error",
         "-H", "Authorization: Bearer acme-key", "--max-examples", "30", "--request-timeout", "30",
         "--phases", "examples,coverage,fuzzing", "--seed", "1"],
        capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
    # It must have generated and sent cases, not passed by testing nothing.
    summary = [line for line in result.stdout.splitlines() if "generated" in line]
    assert summary and int(summary[-1].split("generated")[0].split()[-1]) > 100, result.stdout[-3000:]
