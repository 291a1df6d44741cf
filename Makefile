# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: run test lint lock bench bench-quick openapi train clean browser postgres docker-image \
	docker-test stress-ng stress-test

# Every package at the version of the lock (requirements/, written by `make lock`), then the
# project itself, editable, with --no-deps: nothing is resolved afresh, so this venv holds
# exactly what CI tests with and `pip check` proves the lock consistent. The build backend of
# the editable install is pinned too (--build-constraint). --no-compile: bytecode is written on
# first import instead; compiling all of torch & co. up front more than doubles the install's
# CPU time (docs/development.md, "Dependency lock").
LOCK := requirements/build.txt requirements/runtime.txt requirements/dev.txt
PIP_INSTALL := $(BIN)/pip install --quiet --no-compile

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PIP_INSTALL) -r requirements/build.txt
	$(PIP_INSTALL) -r requirements/dev.txt
	$(PIP_INSTALL) --no-deps --build-constraint requirements/build.txt -e .
	$(BIN)/pip check
	touch $(STAMP)

# Refresh the lock from pyproject.toml in a throwaway venv with the newest pip: pip's own
# resolution with this machine's pip configuration (requirements/lock.py). Review the diff.
lock:
	@tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	$(PYTHON) -m venv "$$tmp/venv" && \
	"$$tmp/venv/bin/pip" install --quiet --upgrade pip && \
	"$$tmp/venv/bin/python" requirements/lock.py

run: $(STAMP)
	$(BIN)/gnpn serve --host $(HOST) --port $(PORT)

test: $(STAMP) browser postgres
	$(BIN)/ruff check .
	$(BIN)/ruff format --check service tests benchmarks deploy
	$(BIN)/mypy
	# pytest exits 5 when it collected nothing: that must fail, never pass.
	$(BIN)/python -m pytest -q; status=$$?; \
	if [ $$status -eq 5 ]; then echo "no tests collected" >&2; exit 1; fi; exit $$status
	$(MAKE) docker-test

# Headless Chromium + chromedriver for tests/api/test_ui_browser.py (Debian packages; nothing is
# downloaded at test time). Installed only as root with apt-get; otherwise says why not.
browser:
	@if [ -x /usr/bin/chromedriver ] && [ -x /usr/bin/chromium ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing chromium and chromium-driver (apt-get)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
			chromium chromium-driver >/dev/null; \
	else \
		echo "browser: /usr/bin/chromedriver missing and not root with apt-get:" \
			"the browser test will skip (install chromium and chromium-driver)" >&2; \
	fi

# Debian's PostgreSQL server binaries (initdb, pg_ctl) for the job store tests, which start a
# throwaway cluster of their own (tests/jobs/postgres.py). Installed only as root with apt-get;
# otherwise says why not.
postgres:
	@if ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing postgresql (apt-get)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
			postgresql >/dev/null; \
	else \
		echo "postgres: no PostgreSQL server binaries and not root with apt-get:" \
			"the PostgreSQL job store tests will skip (install postgresql)" >&2; \
	fi

# stress-ng for `make stress-test` (the Debian package). Installed only as root with apt-get;
# otherwise says why not and fails: the target means nothing without its load.
stress-ng:
	@if command -v stress-ng >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing stress-ng (apt-get)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
			stress-ng >/dev/null; \
	else \
		echo "stress-ng: not installed and not root with apt-get (install Debian's" \
			"stress-ng)" >&2; exit 1; \
	fi

# The whole suite while `stress-ng --cpu $(STRESS_CPUS)` keeps that many cores busy: no
# test's verdict may depend on the machine's speed (docs/development.md, "Testing under
# load"). Random order by default (pytest-randomly; the header prints the seed); PYTEST_ARGS adds
# options, e.g. PYTEST_ARGS="-p no:randomly" or a test path. The hog stops with the run.
STRESS_CPUS ?= 2
PYTEST_ARGS ?=
stress-test: $(STAMP) browser postgres stress-ng
	@stress-ng --cpu $(STRESS_CPUS) --quiet & hog=$$!; \
	trap 'kill $$hog 2>/dev/null; wait $$hog 2>/dev/null' EXIT INT TERM; \
	echo "stress-ng --cpu $(STRESS_CPUS) running (pid $$hog)"; \
	$(BIN)/python -m pytest -p no:cacheprovider $(PYTEST_ARGS); status=$$?; \
	if [ $$status -eq 5 ]; then echo "no tests collected" >&2; status=1; fi; \
	exit $$status

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check service tests benchmarks deploy
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/gnpn bench

bench-quick: $(STAMP)
	$(BIN)/gnpn bench --quick

openapi: $(STAMP)
	$(BIN)/gnpn openapi > openapi/openapi.json

train: $(STAMP)
	$(BIN)/gnpn train

clean:
	rm -rf $(VENV) build *.egg-info

# The image on this machine: a normal build when a registry is reachable, else offline from a
# debootstrap'ed base and a pip-downloaded wheelhouse (deploy/docker/build-image.sh).
docker-image:
	PYTHON=$(PYTHON) bash deploy/docker/build-image.sh

# Builds the image and checks real containers of it (deploy/docker/test-image.sh); says
# "SKIPPED: ..." and passes where no Docker engine can be had (not root, no apt-get).
docker-test:
	PYTHON=$(PYTHON) bash deploy/docker/test-image.sh
