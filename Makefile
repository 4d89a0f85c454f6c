# One entry point for set-up, the demo and the tests. `make demo` and `make test` create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The CPU build of torch on the CI machines' disk; an unpinned torch pulls a multi-GB CUDA build.
TORCH_PIN ?= torch==2.13.0

.PHONY: install demo test lint bench mutation clean

$(BIN)/terrain-rl: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install "$(TORCH_PIN)"
	$(BIN)/python -m pip install -e ".[rl,dev,scale,geo,ros,deploy]"
	touch $@

install: $(BIN)/terrain-rl

demo: install
	$(BIN)/terrain-rl demo --out demo_output

test: install
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

lint: install
	$(BIN)/ruff check .

bench: install
	$(BIN)/python benchmarks/costmap.py

# Mutation testing of the core modules (not part of `make test`: it takes about an hour on 2 cores).
# The planted bugs of issue 10 first, then cosmic-ray per module; scores and survivors in mutation/report.md.
mutation: install
	$(BIN)/python -m pip install -q -e ".[mutation]"
	$(BIN)/python mutation/planted.py
	$(BIN)/python mutation/run.py

clean:
	rm -rf $(VENV) demo_output .pytest_cache
