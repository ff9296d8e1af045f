"""docker-compose.yml and docker/Dockerfile checked against the code, since no Docker engine runs here:
the services and healthchecks are there, MinIO is pinned, every VPR_* variable is a setting the code
reads (and parses), the worker scales, and the commands name modules that exist."""
import os
import re
import shlex
import tomllib
from pathlib import Path

import pytest
import yaml

from services.celery_config import worker_queues
from services.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
SERVICE_IMAGES = ("api", "worker", "beat")
WORKER_NEEDS = ("redis_url", "s3_endpoint", "s3_access_key", "s3_secret_key")


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


@pytest.fixture(scope="module")
def dockerfile() -> str:
    return (ROOT / "docker" / "Dockerfile").read_text()


def interpolate(value: str) -> str:
    """Compose's ${VAR:-default} / ${VAR-default} / ${VAR} with an empty environment: the file's defaults."""
    def default(match: re.Match) -> str:
        return match.group(2) or ""
    return re.sub(r"\$\{(\w+)(?::?-([^}]*))?\}", default, str(value)).replace("$$", "$")


def environment(service: dict) -> dict[str, str]:
    env = service.get("environment", {})
    if isinstance(env, list):       # the "KEY=value" form
        env = dict(item.partition("=")[::2] for item in env)
    return {key: interpolate(value) for key, value in env.items()}


def command(service: dict) -> list[str]:
    cmd = service["command"]
    return shlex.split(cmd) if isinstance(cmd, str) else [str(part) for part in cmd]


def test_the_five_services(compose):
    assert set(compose["services"]) == {"redis", "minio", "api", "worker", "beat"}


@pytest.mark.parametrize("name", ["redis", "minio", "api"])
def test_healthchecks(compose, name):
    test = compose["services"][name]["healthcheck"]["test"]
    assert test and test[0] in ("CMD", "CMD-SHELL")
    text = " ".join(test)
    assert {"redis": "redis-cli ping", "minio": "/minio/health/live", "api": "/healthz"}[name] in text


def test_minio_pinned_release_with_a_data_volume(compose):
    minio = compose["services"]["minio"]
    assert re.fullmatch(r"quay\.io/minio/minio:RELEASE\.\d{4}-\d\d-\d\dT\d\d-\d\d-\d\dZ", minio["image"])
    volume = next(v for v in minio["volumes"] if v.split(":")[1] == "/data")
    assert volume.split(":")[0] in compose["volumes"]
    assert "/data" in command(minio)


def test_redis_image_is_7_and_persistent(compose):
    redis = compose["services"]["redis"]
    assert redis["image"].split(":")[1].split(".")[0] == "7"
    assert any(v.endswith(":/data") for v in redis["volumes"])


def test_every_vpr_variable_is_a_setting(compose):
    fields = {f"VPR_{name.upper()}" for name in Settings.model_fields}
    for name in SERVICE_IMAGES:
        env = environment(compose["services"][name])
        unknown = {key for key in env if key.startswith("VPR_")} - fields
        assert not unknown, f"{name}: {sorted(unknown)} are not fields of services.settings.Settings"
        missing = {f"VPR_{field.upper()}" for field in WORKER_NEEDS} - set(env)
        assert not missing, f"{name}: {sorted(missing)} must be set"


def test_the_three_share_one_environment_that_parses(compose, monkeypatch):
    envs = [environment(compose["services"][name]) for name in SERVICE_IMAGES]
    assert envs[0] == envs[1] == envs[2]
    for key in list(os.environ):
        if key.startswith("VPR_"):
            monkeypatch.delenv(key)
    for key, value in envs[0].items():
        monkeypatch.setenv(key, value)
    settings = Settings()               # what the containers' code will read, validated by pydantic
    assert settings.redis_url.startswith("redis://redis:")
    assert settings.s3_endpoint == "minio:9000" and not settings.s3_secure
    assert settings.tenant_keys()


def test_s3_credentials_are_minio_root_credentials(compose):
    env = environment(compose["services"]["worker"])
    minio = environment(compose["services"]["minio"])
    assert env["VPR_S3_ACCESS_KEY"] == minio["MINIO_ROOT_USER"]
    assert env["VPR_S3_SECRET_KEY"] == minio["MINIO_ROOT_PASSWORD"]
    assert len(minio["MINIO_ROOT_PASSWORD"]) >= 8      # MinIO refuses to start with less


def test_worker_scales(compose):
    worker = compose["services"]["worker"]
    assert "container_name" not in worker and "ports" not in worker and "hostname" not in worker
    cmd = command(worker)
    assert cmd[:3] == ["celery", "-A", "worker.celery_app"] and "worker" in cmd
    assert "--concurrency=1" in cmd
    queue = environment(worker).get("VPR_QUEUE", Settings.model_fields["queue"].default)
    assert cmd[cmd.index("-Q") + 1] == worker_queues(queue)      # the control queue and the job queue


def test_api_and_worker_wait_for_healthy_backends(compose):
    for name in ("api", "worker"):
        depends = compose["services"][name]["depends_on"]
        for backend in ("redis", "minio"):
            assert depends[backend]["condition"] == "service_healthy", (name, backend)
    assert compose["services"]["beat"]["depends_on"]["redis"]["condition"] == "service_healthy"


def test_one_image_built_from_the_dockerfile(compose):
    services = [compose["services"][name] for name in SERVICE_IMAGES]
    assert all(s["build"]["dockerfile"] == "docker/Dockerfile" for s in services)
    assert all((ROOT / s["build"]["context"] / s["build"]["dockerfile"]).is_file() for s in services)
    assert len({s["image"] for s in services}) == 1


def test_commands_name_modules_that_exist(compose):
    api = command(compose["services"]["api"])
    assert api[:2] == ["uvicorn", "api.app:app"] and "0.0.0.0" in api and "8000" in api
    beat = command(compose["services"]["beat"])
    assert beat[:4] == ["celery", "-A", "worker.celery_app", "beat"]
    for module in ("api.app", "worker.celery_app"):
        path = ROOT / (module.replace(".", "/") + ".py")
        assert path.is_file(), f"docker-compose.yml runs {module}, but {path.relative_to(ROOT)} does not exist"


def test_dockerfile_pins_cpu_torch_and_installs_open3d_libraries(dockerfile):
    assert re.search(r"^FROM python:3\.11-slim\b", dockerfile, re.M)
    torch_line = next(line for line in dockerfile.splitlines() if "pip install torch" in line)
    assert "torch==2.13.0" in torch_line
    assert "--index-url https://download.pytorch.org/whl/cpu" in torch_line
    pinned = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert "torch==2.13.0" in pinned, "the image's torch must be the project's torch"
    apt_line = next(line for line in dockerfile.splitlines() if "apt-get install" in line)
    assert "libgomp1" in apt_line and "libusb-1.0-0" in apt_line
    assert re.search(r"^RUN pip install \.", dockerfile, re.M)


def test_dockerfile_runs_as_a_non_root_user(dockerfile):
    users = re.findall(r"^USER\s+(\S+)", dockerfile, re.M)
    assert users and users[-1] not in ("root", "0")


def test_dockerignore_keeps_the_venv_and_git_out():
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and ".git" in ignored
