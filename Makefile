# Two commands from a fresh clone: `make serve` and `make test`. Both install first when needed.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# One stamp per install set, so that `make serve` never pulls the test tools.
SERVE_STAMP := $(VENV)/.installed-serve
TEST_STAMP := $(VENV)/.installed-test
HOST ?= 127.0.0.1
PORT ?= 8000
WORKERS ?= 2

.PHONY: install serve test lint openapi bench chromium clean

install: $(TEST_STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

# What serving needs: the package and the plot extra (SVG pictures).
$(SERVE_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[plot]'
	touch $@

# The test extras include plot, so they satisfy serving too.
$(TEST_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $@ $(SERVE_STAMP)

# Debian's Chromium for the browser tests (not on a fresh machine).
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  else \
	    sudo apt-get update -q && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  fi; }

serve: $(SERVE_STAMP)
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
