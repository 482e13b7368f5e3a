# granpost: `make demo` and `make test` are the two commands a new user needs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo test test-all bench clean

$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,lammps]'
	touch $(STAMP)

install: $(STAMP)  ## create .venv with granpost and everything it needs

demo: $(STAMP)  ## the workflow's default target: every thesis figure, then the report
	$(BIN)/snakemake --cores 2 --quiet rules
	$(BIN)/snakemake --cores 2 --quiet rules --report results/report.html
	@echo
	@echo "figures (PNG + the data behind each, netCDF): results/figures/"
	@echo "report with every figure and its caption:      results/report.html"

test: $(STAMP)  ## lint, then the test suite (without the tests marked slow)
	$(BIN)/ruff check .
	$(BIN)/python .ci/warm.py
	$(BIN)/python -m pytest -q

test-all: $(STAMP)  ## lint, then every test, slow ones included
	$(BIN)/ruff check .
	$(BIN)/python .ci/warm.py
	$(BIN)/python -m pytest -q -m ''

bench: $(STAMP)  ## benchmarks (tables printed, JSON under benchmarks/results/)
	$(BIN)/python benchmarks/generator.py
	$(BIN)/python benchmarks/geometry.py
	$(BIN)/python benchmarks/coarse_grain.py
	$(BIN)/python benchmarks/pressure.py
	$(BIN)/python benchmarks/readers.py

clean:
	rm -rf $(VENV) results .pytest_cache
