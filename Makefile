# Quick start: `make run` then `make test`. Both create .venv and install on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs

.PHONY: install run test bench lint figures clean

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

test: $(STAMP) $(XVFB_RUN)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

bench: $(STAMP)
	@for f in bench/*_bench.py; do echo "== $$f"; MPLBACKEND=Agg $(BIN)/python $$f || exit 1; done

# The README's experiment tables and docs/ figures.
figures: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m scenarios msa-table --scenario all --samples 1000 --execute 10 --jobs 2 --out $(OUT)/msa_table
	MPLBACKEND=Agg $(BIN)/python -m scenarios reps --scenario feeding --out $(OUT)/reps/feeding
	cp $(OUT)/reps/feeding/reps_curves.png docs/reps_curves_feeding.png

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
