# The batch service on Docker: redis, minio, api, worker (scalable), beat.
#   docker compose up -d --build
#   docker compose up -d --scale worker=4
# Settings are the VPR_* variables of services/settings.py (docs/SERVICE.md); the
# values below can be overridden from the shell or an .env file beside this file.
# tests/test_compose.py checks this file against the code (there is no Docker engine on CI).

# One environment for api, worker and beat: the three must agree on broker, bucket and keys.
x-vpr-env: &vpr-env
  VPR_API_KEYS: ${VPR_API_KEYS:-demo:demo-key}
  VPR_REDIS_URL: redis://redis:6379/0
  VPR_QUEUE: vpr
  VPR_S3_ENDPOINT: minio:9000
  VPR_S3_SECURE: "false"
  # The same variables feed MINIO_ROOT_USER / MINIO_ROOT_PASSWORD below.
  VPR_S3_ACCESS_KEY: ${VPR_S3_ACCESS_KEY:-vpr-access}
  VPR_S3_SECRET_KEY: ${VPR_S3_SECRET_KEY:-vpr-secret-key}
  VPR_BUCKET: ${VPR_BUCKET:-vpr}
  VPR_WEBHOOK_SECRET: ${VPR_WEBHOOK_SECRET:-change-me}
  VPR_WEBHOOK_ALLOWED_HOSTS: ${VPR_WEBHOOK_ALLOWED_HOSTS:-}

x-vpr-build: &vpr-build
  context: .
  dockerfile: docker/Dockerfile

services:
  redis:
    image: redis:7.4
    # Append-only file on a volume: the queue survives a Redis restart (job records live in the
    # bucket; the service also re-sends jobs whose task a Redis without persistence lost).
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  minio:
    # MinIO's images left Docker Hub; a pinned release from quay.io (never :latest).
    image: quay.io/minio/minio:RELEASE.2025-09-07T16-13-09Z
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${VPR_S3_ACCESS_KEY:-vpr-access}
      MINIO_ROOT_PASSWORD: ${VPR_S3_SECRET_KEY:-vpr-secret-key}
    volumes:
      - minio-data:/data
    healthcheck:
      # The image has no curl or wget: bash's /dev/tcp speaks HTTP to the liveness endpoint.
      test: ["CMD", "bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/9000 && printf 'GET /minio/health/live HTTP/1.1\\r\\nHost: localhost\\r\\nConnection: close\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
      interval: 5s
      timeout: 5s
      retries: 10
    restart: unless-stopped

  api:
    build: *vpr-build
    image: vpr-service:local
    command: ["uvicorn", "api.app:app", "--host", "0.0.0.0", "--port", "8000"]
    environment: *vpr-env
    ports:
      - "${VPR_API_PORT:-8000}:8000"
    depends_on:
      redis:
        condition: service_healthy
      minio:
        condition: service_healthy
    healthcheck:
      # python:3.11-slim has no curl either; the interpreter is there.
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s
    restart: unless-stopped

  worker:
    # No container_name and no host port, so `--scale worker=N` can start N of them. One job at a
    # time per container: torch uses the container's cores (VPR_WORKER_THREADS=0).
    build: *vpr-build
    image: vpr-service:local
    # -Q: the control queue (webhooks, sweeps) and the job queue (services/celery_config.py).
    command: ["celery", "-A", "worker.celery_app", "worker", "--loglevel=INFO", "--concurrency=1", "-Q", "vpr.control,vpr"]
    environment: *vpr-env
    depends_on:
      redis:
        condition: service_healthy
      minio:
        condition: service_healthy
    # Celery's warm shutdown lets the running job finish; past this a killed job is redelivered
    # (late acks), so the grace period bounds the wait, not correctness.
    stop_grace_period: 2m
    restart: unless-stopped

  beat:
    # Exactly one beat: two would schedule every inbox scan twice. Its schedule file goes to /tmp
    # because the image's user cannot write the code directory.
    build: *vpr-build
    image: vpr-service:local
    command: ["celery", "-A", "worker.celery_app", "beat", "--loglevel=INFO", "--schedule=/tmp/celerybeat-schedule"]
    environment: *vpr-env
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped

volumes:
  redis-data:
  minio-data:
