# flexride_ros: two commands on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.setup-stamp
DURATION ?= 30

.PHONY: setup run test test-fast test-solver lint format bench bench-node soak clean

# Idempotent: re-runs pip only when the requirement files or setup.py change.
setup: $(STAMP)

$(STAMP): requirements.txt requirements-ros.txt setup.py setup.cfg package.xml
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -r requirements.txt
	$(VPY) -m pip install -q -r requirements-ros.txt
	$(VPY) -m pip install -q --no-deps -e .
	touch $(STAMP)

run: setup
	mkdir -p runs
	$(VPY) -m flexride_ros.cli run --duration $(DURATION)

# Tests run in two phases: every test not marked serial on TEST_WORKERS pytest-xdist workers
# (--dist loadfile: a module's tests, and so its module-scoped node runs, stay on one worker),
# then the tests marked serial alone (their assertions depend on timing or free CPU: rates,
# lateness, overruns, drift, on-time figures; or they load every core).  Both phases always
# run; the target fails if either failed.  Exit code 5 (no test selected) is accepted only for
# a serial phase whose selection may be empty (test-fast, test-solver).
TEST_WORKERS ?= 2
PYTEST := $(VPY) -m pytest -q
# $(call two_phase,MARKER EXPRESSION OR EMPTY,PATHS,ALLOW EMPTY SERIAL PHASE)
define two_phase
	$(PYTEST) -n $(TEST_WORKERS) --dist loadfile --durations=30 -m "$(if $(1),($(1)) and )not serial" $(2); a=$$?; \
	$(PYTEST) -m "$(if $(1),($(1)) and )serial" $(2); b=$$?; \
	if [ -n "$(3)" ] && [ $$b -eq 5 ]; then b=0; fi; \
	[ $$a -eq 0 ] && [ $$b -eq 0 ]
endef

# Everything, what CI runs (solver, CLI, real rclpy processes over DDS, colcon, bench tools).
test: setup
	$(call two_phase,,tests bench,)

# Everything but the tests marked slow (soak, closed loop, colcon, clusters, bench tools).
test-fast: setup
	$(call two_phase,not slow,tests bench,yes)

# The tests without DDS.
test-solver: setup
	$(call two_phase,not ros,tests,yes)

# The linter and the formatter (ruff; settings in ruff.toml). .ci/run runs lint before the tests.
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# Solver benchmark (stepper us/step, batch steps/s against scipy lsim): bench/solver.py.
bench: setup
	$(VPY) -m bench.solver $(ARGS)

# Real-time node benchmark (on-time %, CPU %) and the long soak (1 h): measurement tools in
# bench/; options through ARGS, e.g. `make bench-node ARGS="--duration 30"`.
bench-node: setup
	$(VPY) -m bench.node $(ARGS)

soak: setup
	$(VPY) -m bench.soak $(ARGS)

# Convergence study of the modal model against a full FEM (docs/convergence.md; ~2 min here).
convergence: setup
	$(VPY) -m bench.convergence $(ARGS)

clean:
	rm -rf $(VENV) build install log *.egg-info
