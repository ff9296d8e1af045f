"""The command lines of the service's processes, in one place for `make up` and the tests."""
from __future__ import annotations

import sys
from pathlib import Path

from services.celery_config import worker_queues

BIN = Path(sys.executable).parent


def s3_command(data_dir: Path, s3_port: int = 8333, base_port: int | None = None) -> list[str]:
    """SeaweedFS's all-in-one server with its S3 gateway on `s3_port`. Credentials come from
    AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY in its environment. `base_port` moves every other
    port SeaweedFS opens (master, volume, filer, admin; their gRPC ports are +10000) off the
    defaults, so a second instance (the tests') can run beside `make up`'s."""
    command = [str(BIN / "weed"), "mini", f"-dir={data_dir}", "-ip=127.0.0.1", "-ip.bind=127.0.0.1",
               f"-s3.port={s3_port}", "-webdav=false", "-admin.ui=false"]
    if base_port is not None:
        b = base_port
        command += [f"-master.port={b + 1}", f"-volume.port={b + 2}", f"-filer.port={b + 3}",
                    f"-admin.port={b + 4}", f"-webdav.port={b + 5}", f"-s3.port.iceberg={b + 6}"]
    return command


def worker_command(queue: str, name: str = "worker", concurrency: int = 1) -> list[str]:
    # Gossip and mingle only add start-up time and broadcast traffic; workers share nothing but
    # the queues (the job queue and its control queue: services.celery_config.control_queue).
    return [str(BIN / "celery"), "-A", "worker.celery_app", "worker", "-Q", worker_queues(queue),
            f"--concurrency={concurrency}", "--loglevel=INFO", "-n", f"{name}@%h",
            "--without-gossip", "--without-mingle"]


def beat_command(schedule_file: Path) -> list[str]:
    return [str(BIN / "celery"), "-A", "worker.celery_app", "beat", "--loglevel=INFO", "-s", str(schedule_file)]


def api_command(host: str, port: int) -> list[str]:
    return [str(BIN / "uvicorn"), "api.app:app", "--host", host, "--port", str(port), "--log-level", "warning"]
