# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: run test lint bench bench-quick openapi train clean browser postgres docker-image docker-test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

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
