# Two commands for a fresh machine:  `make pipeline`  and  `make test`.
VENV   := .venv
BIN    := $(CURDIR)/$(VENV)/bin
export PATH := $(BIN):$(PATH)

.PHONY: setup pipeline test test-fast lint bench clean-venv

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints/cpu.txt scripts/setup.sh
	bash scripts/setup.sh
	touch $@

# The default pipeline (profile `laptop`): dvc repro on params.yaml.
pipeline: setup
	dvc repro

# The lint gate (ruff: pyflakes, pycodestyle, import order, formatting), then every test,
# including a real `dvc repro` in a temporary copy (a few minutes on 2 cores).
test: setup lint
	pytest -q -n 2

lint: setup
	ruff check .
	ruff format --check .

test-fast: setup
	pytest -q -n 2 -m "not slow"

bench: setup
	python benchmarks/bench_data.py

clean-venv:
	rm -rf $(VENV)
