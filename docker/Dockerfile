# One image for api, worker and beat (docker-compose.yml picks the command).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

# Open3D's shared libraries need OpenMP and libusb.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 libusb-1.0-0 \
 && rm -rf /var/lib/apt/lists/*

# torch first, from the CPU index: from PyPI it would pull several GB of CUDA libraries. Same pin
# as pyproject.toml, so the `pip install .` below finds it satisfied and leaves it.
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

WORKDIR /app
COPY pyproject.toml ./
COPY model ./model
COPY api ./api
COPY worker ./worker
COPY services ./services
COPY cli ./cli
RUN pip install . && rm -rf build *.egg-info

RUN useradd --create-home --uid 10001 vpr
USER vpr

EXPOSE 8000
CMD ["uvicorn", "api.app:app", "--host", "0.0.0.0", "--port", "8000"]
