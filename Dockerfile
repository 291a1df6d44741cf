# gnPN allocation service: CPU-only image serving POST /allocate on port 8000.
#   docker build -t gnpn .                       # anywhere with internet: python:3.11-slim + PyPI
#   docker run --rm -p 127.0.0.1:8000:8000 gnpn
# Offline (what `make docker-image` does without a registry, see deploy/docker/build-image.sh):
#   --build-arg BASE_IMAGE=gnpn-base:bookworm    a local Debian bookworm image with python3-venv
#   --build-arg WHEELHOUSE=deploy/docker/wheelhouse   wheels in the build context; no index used
ARG BASE_IMAGE=python:3.11-slim

# ---- build stage: a virtual environment with the locked packages and the project -----------
FROM ${BASE_IMAGE} AS build
ARG WHEELHOUSE=
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
# python3 -m venv works on both bases: python:3.11-slim and Debian's python3 + python3-venv.
RUN python3 -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
# Offline: the wheelhouse's wheels go to /wheels. Online there is none (.dockerignore keeps it
# out) and COPY, which needs a source, puts only pyproject.toml there, which pip ignores.
COPY ${WHEELHOUSE:-pyproject.toml} /wheels/
# The lock (requirements/, written by `make lock`): the exact versions CI tests with. pip itself
# first, at its locked version (older ones lack --build-constraint), then every runtime package.
COPY requirements/runtime.txt requirements/build.txt /src/requirements/
# Online, torch comes alone (--no-deps: its dependencies come from the lock) from PyTorch's CPU
# index: the lock's torch==2.13.0 is then already satisfied by 2.13.0+cpu, and pip does not pull
# the much larger CUDA build from PyPI. Offline, the wheelhouse holds exactly the locked wheels.
RUN if [ -n "$WHEELHOUSE" ]; then \
        pip install --no-index --find-links /wheels -r /src/requirements/build.txt \
        && pip install --no-index --find-links /wheels -r /src/requirements/runtime.txt; \
    else \
        pip install -r /src/requirements/build.txt \
        && pip install --no-deps --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
        && pip install -r /src/requirements/runtime.txt; \
    fi \
    # What serving never uses (about 200 MB): torch's C++ test binaries and the headers and
    # tools for building C++ extensions.
    && torch=$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/torch \
    && rm -rf "$torch/test" "$torch/include" "$torch"/bin/*Test "$torch"/bin/test_* \
        "$torch"/bin/protoc*
# The project itself, not editable (the Makefile's dev install is editable), with --no-deps:
# nothing beyond the lock, whose consistency `pip check` proves; its build backend is the locked
# one (--build-constraint). Then pip and setuptools go: the runtime image installs nothing.
COPY pyproject.toml README.md /src/
COPY service/ /src/service/
RUN if [ -n "$WHEELHOUSE" ]; then \
        pip install --no-deps --no-index --find-links /wheels \
            --build-constraint /src/requirements/build.txt /src; \
    else \
        pip install --no-deps --build-constraint /src/requirements/build.txt /src; \
    fi \
    && pip check \
    && pip uninstall --yes pip setuptools wheel

# ---- runtime stage: the base, the venv, the checkpoint; no wheels, caches or build tools ----
FROM ${BASE_IMAGE}

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    # The shipped checkpoint, independent of where the package is installed.
    GNPN_MODEL_PATH=/app/model_store/gnpn \
    # One intra-op thread per process; scale with replicas or --workers (docs/deploy.md, "Scaling out").
    GNPN_TORCH_THREADS=1 \
    # The job store's SQLite file (POST /jobs): a volume, writable under --read-only.
    GNPN_DATA_DIR=/var/lib/gnpn

RUN groupadd --gid 10001 gnpn \
    && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /tmp \
        --shell /usr/sbin/nologin gnpn

# Owned by the service user: a named volume mounted here starts with this owner.
RUN mkdir -p /var/lib/gnpn && chown 10001:10001 /var/lib/gnpn
VOLUME ["/var/lib/gnpn"]

COPY --from=build /opt/venv /opt/venv
COPY model_store/ /app/model_store/
WORKDIR /app

# Numeric, so that Kubernetes' runAsNonRoot can verify it without reading /etc/passwd.
USER 10001:10001

EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status != 200)"]

# Exec form: gnpn is PID 1 and gets SIGTERM itself (graceful drain, exit status 0).
CMD ["gnpn", "serve", "--host", "0.0.0.0", "--port", "8000"]
