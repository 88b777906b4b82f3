# flexride_ros: two commands on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.setup-stamp
DURATION ?= 30

.PHONY: setup run test test-fast test-solver bench bench-node soak clean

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

# Everything, what CI runs (solver, CLI, real rclpy processes over DDS, colcon, bench tools).
test: setup
	$(VPY) -m pytest -q tests bench

# Everything but the tests marked slow (soak, closed loop, colcon, clusters, bench tools).
test-fast: setup
	$(VPY) -m pytest -q tests bench -m "not slow"

test-solver: setup
	$(VPY) -m pytest -q tests -m "not ros"

# Solver benchmark (stepper us/step, batch steps/s against scipy lsim): bench/solver.py.
bench: setup
	$(VPY) -m bench.solver $(ARGS)

# Real-time node benchmark (on-time %, CPU %) and the long soak (1 h): measurement tools in
# bench/; options through ARGS, e.g. `make bench-node ARGS="--duration 30"`.
bench-node: setup
	$(VPY) -m bench.node $(ARGS)

soak: setup
	$(VPY) -m bench.soak $(ARGS)

# Convergence study of the modal model against a full FEM (docs/convergence.md; ~15 min).
convergence: setup
	$(VPY) -m bench.convergence $(ARGS)

clean:
	rm -rf $(VENV) build install log *.egg-info
