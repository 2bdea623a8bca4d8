# decoynet: `make run` (install if needed, run the paper scenario), `make test`.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: install native run table test lint typecheck pytest bench figures clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,dask,pettingzoo]'
	$(BIN)/python -m experiments.scenarios.honeypot.learner_kernels  # compile the learner's kernels once, not in every process
	$(BIN)/python -m experiments.scenarios.honeypot.world_kernels  # and the world's step
	touch $(STAMP)

# The runtime's hot modules compiled by mypyc, again whenever a source changed (a no-op
# otherwise): see experiments/native.py.
native: $(STAMP)
	$(BIN)/python experiments/native.py

# The paper scenario as world + 4 decoy processes over Zenoh on loopback, then Table 1.
run: native
	$(BIN)/decoynet run --seed 0 --out runs/paper --json runs/paper/result.json
	$(BIN)/decoynet table --seeds 100 --json runs/table1.json

table: native
	$(BIN)/decoynet table --seeds 100 --json runs/table1.json

figures: native
	$(BIN)/decoynet figures --set world.scenario=behind --animate --out docs/figures/behind
	$(BIN)/decoynet figures --set world.scenario=front --out docs/figures/front
	$(BIN)/decoynet figures --set world.scenario=curved --out docs/figures/curved

bench: native
	$(BIN)/decoynet bench --json runs/bench.json

lint: $(STAMP)
	$(BIN)/ruff check .

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: native
	$(BIN)/pytest

test: lint typecheck pytest

clean:
	-$(BIN)/python experiments/native.py --clean
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache runs
