# Two commands from a fresh clone: `make serve` and `make test`. Both install first when needed.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
HOST ?= 127.0.0.1
PORT ?= 8000
WORKERS ?= 2

.PHONY: install serve test lint openapi bench chromium clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

# Debian's Chromium for the browser tests (not on a fresh machine).
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  else \
	    sudo apt-get update -q && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  fi; }

serve: install
	$(VENV)/bin/stance-region serve --host $(HOST) --port $(PORT) --workers $(WORKERS)

test: install chromium lint
	$(PY) -m pytest -q

lint: install
	$(VENV)/bin/ruff check solver app tests bench
	$(VENV)/bin/mypy --strict solver app

openapi: install
	$(PY) -m app.openapi_dump openapi/openapi.json

bench: install
	$(PY) bench/region.py

clean:
	rm -rf $(VENV) .pytest_cache test-artifacts
