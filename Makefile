# Two entry points for a new user: `make demo` and `make test`.
# Both create .venv on first use: CPU torch from the pinned wheel first, then the package
# with every extra under constraints.txt, the versions that produced the published numbers
# (edit or drop a pin there to try newer releases).
#
# Property tests (hypothesis) run under the profile HYPOTHESIS_PROFILE names, registered in
# tests/conftest.py: "ci" by default (derandomized: the same examples on every run, each
# test's own number of them), "deep" for a randomized search with 20x the examples:
#   HYPOTHESIS_PROFILE=deep make test    (everything), or
#   make test-deep                       (the property tests only)
# (The two property runs nested inside tests/control/test_joint_box.py keep their own 60
# examples under "deep", randomized; only tests decorated with @given at top level scale.)
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: demo test test-deep lint bench teleop-figure clean

$(VENV)/.installed: pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e ".[viz,train,baselines,dev,ray]"
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/rcc-gym demo --out runs/demo

test: $(VENV)/.installed
	$(PY) -m ruff check .
	$(PY) -m pytest -n 2 -q

test-deep: $(VENV)/.installed
	HYPOTHESIS_PROFILE=deep $(PY) -m pytest -n 2 -q -m hypothesis

lint: $(VENV)/.installed
	$(PY) -m ruff check . && $(PY) -m ruff format --check .

bench: $(VENV)/.installed
	$(PY) -m benchmarks.speed --out runs/bench.json
	$(PY) -m benchmarks.wall_stop_tests --out runs/wall_stop_tests.json

# The GIF of docs/teleop.md: the scripted person of rcc_gym/teleop/scripts.py, rendered offscreen.
teleop-figure: $(VENV)/.installed
	MUJOCO_GL=egl $(PY) -m rcc_gym.teleop.figure --out docs/figures/teleop.gif

clean:
	rm -rf $(VENV) runs .pytest_cache
