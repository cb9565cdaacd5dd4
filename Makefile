# rlpilot: `make demo` runs the main job, `make test` runs the tests. Both set up .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo demo-6dof test test-all test-timing bench docs clean

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: venv
	$(BIN)/rlpilot demo --rerun-save demo.rrd

demo-6dof: venv  # roll, pitch and airspeed steps on JSBSim: demo_6dof.png, demo_6dof.rrd (its Rerun 3-D view)
	$(BIN)/rlpilot demo --model 6dof --check

test: venv
	$(BIN)/python -m pytest -m "not slow" -q

test-all: venv
	$(BIN)/python -m pytest -q

# the timing-marked end-to-end tests, 3 times in a row, beside two CPU-bound processes
test-timing: venv
	@set -e; $(BIN)/python -c "while True: pass" & b1=$$!; $(BIN)/python -c "while True: pass" & b2=$$!; \
	trap 'kill $$b1 $$b2' EXIT; for i in 1 2 3; do $(BIN)/python -m pytest -m timing -q; done

# the documentation site into site/, strictly (every link and anchor must resolve)
docs: venv
	$(BIN)/python tools/render_docs.py --check
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

bench: venv
	$(BIN)/python tools/bench_sim.py
	$(BIN)/python tools/bench_link.py
	$(BIN)/python tools/bench_train.py

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache
