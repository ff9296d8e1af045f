"""worker/stall_report.py: a stage past its time writes every thread's stack to the process's
stderr, again each time as long again passes, and nothing once stopped or when set to 0."""
import subprocess
import sys

from tests.stack import REPO

SCRIPT = """
import sys, time
from worker import stall_report
def a_stage_that_hangs():
    time.sleep(1.6)
stall_report.watch({seconds}, "job j attempt 1: inference")
a_stage_that_hangs()
stall_report.stop()
sys.stderr.write("STOPPED\\n"); sys.stderr.flush()
time.sleep(1.5)
"""


def run(seconds: float) -> str:
    done = subprocess.run([sys.executable, "-c", SCRIPT.format(seconds=seconds)], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stderr


def test_a_stage_past_its_time_dumps_its_stack_until_stopped():
    during, after = run(1).split("STOPPED")
    assert during.count("Timeout (0:00:01)!") >= 1
    assert "a_stage_that_hangs" in during and "most recent call first" in during
    assert "Timeout" not in after


def test_zero_seconds_reports_nothing():
    assert "Timeout" not in run(0)
