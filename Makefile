# comanwalk — every target installs what it needs into .venv inside the checkout.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install test check learn bench lint reproduce beyond servos steady clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,cluster,baselines,view]'
	@# compile the numba kernels once, into the user's cache (~/.cache/comanwalk/numba/kernels-<digest of their sources>: shared by every clone)
	$(BIN)/python -c "from comanwalk.config import Config; from comanwalk.runs.trial import plan_for; from comanwalk.sim.world import warm_up; plan_for(0.05, 0.06, 0.05, Config()); print('comanwalk: step loop', warm_up())"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

check: $(STAMP)
	$(BIN)/python -m pytest -q -m check

learn: $(STAMP)
	$(BIN)/comanwalk learn --speed 0.05

bench: $(STAMP)
	$(BIN)/python -m comanwalk.tools.bench

reproduce: $(STAMP)
	$(BIN)/comanwalk campaign reproduce --resume

beyond: $(STAMP)
	$(BIN)/comanwalk campaign beyond --resume

servos: $(STAMP)
	$(BIN)/comanwalk campaign servos --resume

steady: $(STAMP)
	$(BIN)/comanwalk campaign steady --resume

lint: $(STAMP)
	$(BIN)/ruff check comanwalk tests
	$(BIN)/ruff format --check comanwalk tests

clean:
	rm -rf $(VENV) build *.egg-info
