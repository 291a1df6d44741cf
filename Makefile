# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: run test lint bench bench-quick openapi train clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/gnpn serve --host $(HOST) --port $(PORT)

test: $(STAMP)
	$(BIN)/ruff check .
	# pytest exits 5 when it collected nothing: that must fail, never pass.
	$(BIN)/python -m pytest -q; status=$$?; \
	if [ $$status -eq 5 ]; then echo "no tests collected" >&2; exit 1; fi; exit $$status

lint: $(STAMP)
	$(BIN)/ruff check .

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
