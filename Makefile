# The two commands of the README: `make run` and `make test`.  Both create .venv on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# Optional dependency groups to install: the tests' by default; none in the service image.
EXTRAS ?= test
SPEC := .$(if $(EXTRAS),[$(EXTRAS)])

.PHONY: install kernels run test bench figures clean

$(STAMP): pyproject.toml
	$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "Python 3.11 is required"'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '$(SPEC)'
	touch $(STAMP)

install: $(STAMP)

# Compile the numba kernels into their on-disk cache once (about 40 s on a new checkout; a second
# or so to load afterwards), so that the service's and the tests' processes start warm instead of
# each compiling at once.
kernels: install
	@echo "compiling the simulation kernels (about a minute on a new checkout, a second afterwards)..."
	@$(PY) -c 'from app.jobs.handlers.simulation import warm_up; warm_up()'
	@echo "kernels ready"

# The whole service for one local user: API on http://127.0.0.1:8000 without API keys (loopback
# only), worker processes, SQLite under var/ (migrated on start).  It prints the URL once the API
# and its workers are ready; Ctrl-C stops it (the service exits 0).
run: kernels
	@$(VENV)/bin/bench serve --no-auth --host 127.0.0.1 --port 8000

test: kernels
	$(PY) -m pytest -q

bench: install
	$(PY) benchmarks/engine_speed.py

figures: install
	$(PY) docs/make_figures.py

clean:
	rm -rf $(VENV) out .pytest_cache
