# Two entry points for a new user: `make demo` and `make test`.
# Both create .venv on first use (CPU torch from the pinned wheel first).
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: demo test lint bench clean

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[viz,train,baselines,dev]"
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/rcc-gym demo --out runs/demo

test: $(VENV)/.installed
	$(PY) -m ruff check .
	$(PY) -m pytest -n 2 -q

lint: $(VENV)/.installed
	$(PY) -m ruff check . && $(PY) -m ruff format --check .

bench: $(VENV)/.installed
	$(PY) -m benchmarks.speed --out runs/bench.json
	$(PY) -m benchmarks.wall_stop_tests --out runs/wall_stop_tests.json

clean:
	rm -rf $(VENV) runs .pytest_cache
