"""`make up` / `make down`: the whole service on this machine, without Docker.

up   starts what is not already running (Redis, the S3 server, N workers, beat, the API) and
     records the processes it started in .stack/state.json; a second `up` starts nothing new.
down stops exactly the processes `up` recorded, and nothing else.
Settings are the service's VPR_* variables (docs/SERVICE.md); three more are this script's own:
VPR_WORKERS (worker processes, default 1), VPR_STACK_DIR (state, logs and S3 data; default .stack)
and VPR_S3_BASE_PORT (moves SeaweedFS's internal ports off their defaults, for a second stack).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from services.processes import api_command, beat_command, s3_command, worker_command  # noqa: E402
from services.settings import get_settings  # noqa: E402

STATE_DIR = Path(os.environ.get("VPR_STACK_DIR") or REPO / ".stack")
STATE = STATE_DIR / "state.json"


def answering(host: str, port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(0.5)
        return sock.connect_ex((host, port)) == 0


def wait_answering(host: str, port: int, what: str, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if answering(host, port):
            return
        time.sleep(0.2)
    sys.exit(f"make up: {what} did not start on {host}:{port} within {seconds:.0f} s; see {STATE_DIR}/logs")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False


def load_state() -> dict:
    return json.loads(STATE.read_text()) if STATE.exists() else {}


def spawn(name: str, command: list[str], env: dict) -> int:
    logs = STATE_DIR / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    with open(logs / f"{name}.log", "ab") as log:
        process = subprocess.Popen(command, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL, start_new_session=True)
    return process.pid


def up() -> None:
    settings = get_settings()
    state = {name: pid for name, pid in load_state().items() if alive(pid)}
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    started = []

    redis = urlparse(settings.redis_url)
    redis_host, redis_port = redis.hostname or "127.0.0.1", redis.port or 6379
    if not answering(redis_host, redis_port) and "redis" not in state:
        server = shutil.which("redis-server")
        if server is None:
            sys.exit(f"make up: no Redis at {settings.redis_url} and no redis-server to start one")
        state["redis"] = spawn("redis", [server, "--port", str(redis_port), "--bind", redis_host,
                                         "--save", "", "--appendonly", "no"], env)
        wait_answering(redis_host, redis_port, "Redis")
        started.append("redis")

    s3_host, _, s3_port = settings.s3_endpoint.partition(":")
    s3_port = int(s3_port or 80)
    if not answering(s3_host, s3_port) and "s3" not in state:
        data = STATE_DIR / "s3-data"
        data.mkdir(parents=True, exist_ok=True)
        s3_env = {**env, "AWS_ACCESS_KEY_ID": settings.s3_access_key,
                  "AWS_SECRET_ACCESS_KEY": settings.s3_secret_key}
        base = os.environ.get("VPR_S3_BASE_PORT")
        state["s3"] = spawn("s3", s3_command(data, s3_port, int(base) if base else None), s3_env)
        wait_answering(s3_host, s3_port, "the S3 server")
        started.append("s3")

    for i in range(int(os.environ.get("VPR_WORKERS", "1"))):
        name = f"worker{i + 1}"
        if name not in state:
            state[name] = spawn(name, worker_command(settings.queue, name), env)
            started.append(name)
    if "beat" not in state:
        state["beat"] = spawn("beat", beat_command(STATE_DIR / "beat-schedule"), env)
        started.append("beat")
    if "api" not in state:
        if answering(settings.api_host, settings.api_port):
            sys.exit(f"make up: port {settings.api_port} is taken by another program; set VPR_API_PORT")
        state["api"] = spawn("api", api_command(settings.api_host, settings.api_port), env)
        wait_answering(settings.api_host, settings.api_port, "the API")
        started.append("api")

    STATE_DIR.mkdir(exist_ok=True)
    STATE.write_text(json.dumps(state, indent=2))
    print(f"started: {', '.join(started) or 'nothing (already running)'}")
    print(f"API:     http://{settings.api_host}:{settings.api_port}  (OpenAPI: /docs; logs: {STATE_DIR}/logs)")


def down() -> None:
    state = load_state()
    # The API and beat first, so nothing new is queued; the workers finish their current task on
    # SIGTERM (Celery's warm shutdown) before storage and Redis go.
    order = ["api", "beat"] + sorted(n for n in state if n.startswith("worker")) + ["s3", "redis"]
    for name in [n for n in order if n in state]:
        pid = state[name]
        if not alive(pid):
            continue
        try:
            os.killpg(pid, signal.SIGTERM)
        except ProcessLookupError:
            continue
        deadline = time.monotonic() + 60
        while alive(pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        if alive(pid):
            os.killpg(pid, signal.SIGKILL)
        print(f"stopped {name}")
    STATE.unlink(missing_ok=True)


if __name__ == "__main__":
    {"up": up, "down": down}[sys.argv[1]]()
