# Quick start: `make run` then `make test`. Both create .venv and install on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs

.PHONY: install run test bench lint figures experiments clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,bench,viewer]"
	touch $(STAMP)

run: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m executor run feeding --out $(OUT)/feeding

# The GUI test draws PyBullet's GUI on a virtual X display: Debian's xvfb (Mesa software GL),
# installed when missing (a file target, so that it is a no-op once there).
XVFB_RUN := /usr/bin/xvfb-run

$(XVFB_RUN):
	if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq xvfb; else sudo apt-get update -qq && sudo apt-get install -y -qq xvfb; fi

# One test worker process per core (pytest-xdist); tests marked with one xdist_group run in one
# worker, one after the other (tests/conftest.py, docs/design.md "The test suite's run time").
TEST_JOBS ?= auto
test: $(STAMP) $(XVFB_RUN)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup

bench: $(STAMP)
	@for f in bench/*_bench.py; do echo "== $$f"; MPLBACKEND=Agg $(BIN)/python $$f || exit 1; done

# The README's planned experiments and their docs/ figures (the targeting with calibration is the
# longest part).
figures: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m scenarios targeting --seeds 0 1 2 3 4 --calibrate --samples 100 --jobs $(JOBS) --out $(OUT)/targeting
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --scenario feeding --out $(OUT)/reps/feeding
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --scenario feeding --mapping mean --modes baseline writhe-space context-space pca-space --out $(OUT)/reps/feeding_mean
	cp $(OUT)/targeting/targeting.png docs/targeting.png
	cp $(OUT)/reps/feeding/reps_curves.png docs/reps_curves_feeding.png
	cp $(OUT)/reps/feeding_mean/reps_curves.png docs/reps_curves_feeding_mean.png

# The README's executed columns and curves: every plan on the simulated Panda (the realistic
# plant). Rerun after a change of the plant or the executor; each table names the plant and code
# it came from. On this project's 2-core machines one execution costs 2-5 s of CPU: the MSA
# table's 440 executions take about 30 min, the executed REPS (6160 executions) about 2.7 hours
# with JOBS=2.
JOBS ?= 2
# Executed REPS: weight space against writhe space, the paper's 10 repetitions x 11 batches x
# 20 rollouts (4400 executions). Every learner of the planned tables
# (REPS_EXECUTED_MODES="baseline shrunk writhe-mean tempered writhe-space context-space
# pca-space") would be 15400 executions, most of a day here; the planned tables carry the 10
# repetitions of every learner.
REPS_EXECUTED_REPETITIONS ?= 10
REPS_EXECUTED_MODES ?= baseline writhe-space
# Its no-writhe controls, executed at 4 repetitions (1760 executions, about 75 min on one core),
# then one table and figure of all four (reps --merge: each learner draws from its own streams,
# so separate runs of one setup are the rows of a joint one).
REPS_CONTROL_REPETITIONS ?= 4
REPS_CONTROL_MODES ?= context-space pca-space
experiments: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m scenarios msa-table --scenario all --samples 1000 --execute 10 --jobs $(JOBS) --out $(OUT)/msa_table
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --scenario feeding --execute --modes $(REPS_EXECUTED_MODES) --repetitions $(REPS_EXECUTED_REPETITIONS) --jobs $(JOBS) --out $(OUT)/reps/feeding_executed
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --scenario feeding --execute --modes $(REPS_CONTROL_MODES) --repetitions $(REPS_CONTROL_REPETITIONS) --jobs $(JOBS) --out $(OUT)/reps/feeding_executed_controls
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --merge $(OUT)/reps/feeding_executed/reps.json $(OUT)/reps/feeding_executed_controls/reps.json --out $(OUT)/reps/feeding_executed_all
	cp $(OUT)/reps/feeding_executed_all/reps_curves.png docs/reps_curves_feeding_executed.png

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
