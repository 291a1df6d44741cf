# gnPN allocation service: CPU-only image serving POST /allocate on port 8000.
#   docker build -t gnpn .
#   docker run --rm -p 8000:8000 gnpn
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    # One intra-op thread per process; scale with replicas or --workers (README, "Scaling out").
    GNPN_TORCH_THREADS=1

WORKDIR /app

# torch first, from the CPU index: the pin in pyproject.toml (torch==2.13.0) is then already
# satisfied by 2.13.0+cpu, and pip does not pull the much larger CUDA build from PyPI.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

# The same install as the Makefile's tested path (`pip install -e .`), without the dev extras.
COPY pyproject.toml README.md ./
COPY service/ service/
RUN pip install -e .

# The shipped checkpoint (service.factory.DEFAULT_MODEL_PATH = /app/model_store/gnpn).
COPY model_store/ model_store/

RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin gnpn
USER gnpn

EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status != 200)"]

# Exec form: gnpn is PID 1 and gets SIGTERM itself (graceful drain, exit status 0).
CMD ["gnpn", "serve", "--host", "0.0.0.0", "--port", "8000"]
