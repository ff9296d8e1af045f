"""The real service, started as processes for the integration tests: SeaweedFS's S3 server, Celery
workers, beat and uvicorn, on the machine's Redis. Each test session gets its own ports, queue,
key prefix and bucket, so it meets neither `make up` nor another session.
"""
from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx

from services.processes import api_command, beat_command, s3_command, worker_command

REPO = Path(__file__).resolve().parents[1]


def free_port_block(size: int = 10) -> int:
    """A base port such that base .. base+size and the gRPC ports (+10000) are all free."""
    for _ in range(200):
        base = random.randrange(20000, 40000, 10)
        ports = [base + i for i in range(size)] + [base + 10000 + i for i in range(size)]
        if all(_is_free(p) for p in ports):
            return base
    raise RuntimeError("no free port block found")


def _is_free(port: int) -> bool:
    with socket.socket() as sock:
        try:
            sock.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the test process dies, even by abort or SIGKILL,
    when no fixture teardown runs (Linux's PR_SET_PDEATHSIG)."""
    import ctypes

    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)


def wait_for(check, timeout: float, what: str, interval: float = 0.2):
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        try:
            value = check()
            if value:
                return value
        except Exception as error:  # noqa: BLE001 - still starting
            last = error
        time.sleep(interval)
    raise TimeoutError(f"{what} not ready after {timeout} s (last error: {last})")


class Stack:
    def __init__(self, workdir: Path, **overrides: str):
        self.workdir = workdir
        self.base = free_port_block()
        tag = f"t{os.getpid()}x{random.randrange(1 << 30):x}"
        self.s3_port = self.base
        self.api_port = self.base + 7
        self.env = {
            **os.environ,
            "VPR_S3_ENDPOINT": f"127.0.0.1:{self.s3_port}",
            "VPR_S3_ACCESS_KEY": "test-access", "VPR_S3_SECRET_KEY": "test-secret-key",
            "VPR_BUCKET": f"vpr-{tag}".lower(), "VPR_QUEUE": f"vpr-{tag}",
            "VPR_REDIS_URL": "redis://127.0.0.1:6379/0",
            "VPR_API_KEYS": "acme:acme-key,globex:globex-key",
            "VPR_API_PORT": str(self.api_port),
            "VPR_WORKER_THREADS": "1",
            "VPR_WEBHOOK_SECRET": "test-webhook-secret",
            "VPR_WEBHOOK_BACKOFF_SECONDS": "0.2",
            "VPR_INBOX_INTERVAL_SECONDS": "2",
            "VPR_RECOVER_INTERVAL_SECONDS": "3",
            "PYTHONUNBUFFERED": "1",
            **overrides,
        }
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs = workdir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.api_port}"

    def settings(self):
        from services.settings import Settings

        values = {k[4:].lower(): v for k, v in self.env.items() if k.startswith("VPR_")}
        return Settings(**values)

    def _spawn(self, name: str, command: list[str], env: dict | None = None) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "ab")
        process = subprocess.Popen(command, cwd=REPO, env=env or self.env, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True, preexec_fn=_die_with_parent)
        self.processes[name] = process
        return process

    # -- the parts ---------------------------------------------------------------------------
    def start_s3(self) -> None:
        data = self.workdir / "s3"
        data.mkdir(exist_ok=True)
        env = {**self.env, "AWS_ACCESS_KEY_ID": self.env["VPR_S3_ACCESS_KEY"],
               "AWS_SECRET_ACCESS_KEY": self.env["VPR_S3_SECRET_KEY"]}
        self._spawn("s3", s3_command(data, self.s3_port, base_port=self.base), env)
        store = self.store()
        wait_for(lambda: store.client.bucket_exists("probe-bucket") is not None, 60, "S3 server")

    def start_redis(self) -> None:
        """A Redis of this stack's own (no persistence, like the machine's), so a test may restart
        it; the processes started after this use it."""
        self.redis_port = self.base + 8
        self.env["VPR_REDIS_URL"] = f"redis://127.0.0.1:{self.redis_port}/0"
        self._spawn("redis", ["redis-server", "--port", str(self.redis_port), "--bind", "127.0.0.1",
                              "--save", "", "--appendonly", "no"])
        import redis

        client = redis.Redis(port=self.redis_port)
        wait_for(client.ping, 20, "Redis")

    def restart(self, name: str, down_seconds: float = 0.0) -> None:
        """Stops a part, waits, and starts it again with the same ports and data."""
        self.stop(name)
        time.sleep(down_seconds)
        {"redis": self.start_redis, "s3": self.start_s3, "api": self.start_api, "beat": self.start_beat}[name]()

    def store(self):
        from services.storage import ObjectStore

        return ObjectStore(self.settings())

    def start_worker(self, name: str = "worker", concurrency: int = 1, extra_env: dict | None = None) -> None:
        self._spawn(name, worker_command(self.env["VPR_QUEUE"], name, concurrency), {**self.env, **(extra_env or {})})

    def start_beat(self) -> None:
        schedule = self.workdir / "beat-schedule"
        self._spawn("beat", beat_command(schedule))

    def start_api(self) -> None:
        self._spawn("api", api_command("127.0.0.1", self.api_port))
        wait_for(lambda: httpx.get(self.url + "/healthz", timeout=1).status_code == 200, 60, "API")

    def worker_pids(self, name: str = "worker") -> list[int]:
        """The pool processes (children) of a worker's main process."""
        main = self.processes[name].pid
        out = subprocess.run(["pgrep", "-P", str(main)], capture_output=True, text=True).stdout
        return [int(p) for p in out.split()]

    def stop(self, name: str, sig: int = signal.SIGTERM, timeout: float = 20) -> None:
        process = self.processes.pop(name, None)
        if process is None or process.poll() is not None:
            return
        try:
            os.killpg(process.pid, sig)
            process.wait(timeout)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait(5)

    def close(self) -> None:
        for name in list(self.processes):
            self.stop(name)
        try:
            import redis

            client = redis.Redis.from_url(self.env["VPR_REDIS_URL"])
            queue = self.env["VPR_QUEUE"]
            for key in client.scan_iter(f"{queue}*"):
                client.delete(key)
        except Exception:  # noqa: BLE001 - cleanup only
            pass

    def log(self, name: str) -> str:
        path = self.logs / f"{name}.log"
        return path.read_text(errors="replace")[-5000:] if path.exists() else ""

    def stall_reports(self, limit: int = 20000) -> str:
        """What the workers' stall reports (worker/stall_report.py) wrote: each worker log from its
        first stack dump on, for a failure message that shows where a job hung."""
        found = []
        for path in sorted(self.logs.glob("worker*.log")):
            text = path.read_text(errors="replace")
            start = text.find("Timeout (")
            if start >= 0:
                found.append(f"--- {path.name} ---\n{text[start:start + limit]}")
        return "\n".join(found) or "(no worker wrote a stall report)"
