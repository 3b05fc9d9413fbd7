# gpcbench — the single entry point. Needs only python3 (and node/npm for the MCAP reader test).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: install test test-fast lint demo bench golden clean js fuzz mutate

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,bench,live,cloud]"
	# The numba kernels (Riccati recursion, model stages, constrained solve) into their on-disk cache, so that no run compiles them.
	$(PY) -c "from gpcbench.control.riccati import compile_kernel; compile_kernel()"
	$(PY) -c "from gpcbench.control.sample_model import compile_kernel; compile_kernel()"
	$(PY) -c "from gpcbench.control.qp_compiled import compile_kernel; compile_kernel()"
	touch $(STAMP)

# The independent MCAP reader (TypeScript @mcap/*) used by the node-marked tests.
js: tests/js/node_modules/.package-lock.json

tests/js/node_modules/.package-lock.json: tests/js/package.json tests/js/package-lock.json
	cd tests/js && npm ci --no-audit --no-fund --loglevel=error

test: install
	$(PY) -m pytest -q

test-fast: install
	$(PY) -m pytest -q -m "not slow"

# The long hardening campaign (README "Hardening"): 4 x 2500 fuzzed configs, sweep files, YAML and CSV
# mutations, and 200 seeded signal / full-disk trials of run, report, plan and sweep.
fuzz: install
	GPCBENCH_FUZZ_EXAMPLES=2500 $(PY) -m pytest -q -p no:cacheprovider tests/test_fuzz.py tests/test_hardening.py tests/test_resource_bounds.py
	GPCBENCH_FUZZ_TRIALS=200 $(PY) -m pytest -q -p no:cacheprovider tests/test_signals.py

# Mutation testing of the core (README "Hardening"): mutmut ([tool.mutmut] in pyproject.toml) copies
# the tree into mutants/, mutates every function of the modules below and runs the tests that call
# it; then the score per module and every mutant not killed. One child, niced: the machine is shared.
# A subset: make mutate MODULES="gpcbench/safety.py gpcbench/sweep/gates.py". Results are kept in
# mutants/ and reused (only changed functions and tests are run again); rm -rf mutants to start over.
CORE := gpcbench/safety.py gpcbench/sweep/gates.py gpcbench/metrics.py gpcbench/sweep/spec.py \
        $(sort $(wildcard gpcbench/robot/*.py)) gpcbench/plant.py $(sort $(wildcard gpcbench/control/*.py))
MODULES ?= $(CORE)
mutate: install
	nice -n 19 $(VENV)/bin/mutmut run --max-children 1 $(foreach m,$(MODULES),"$(subst /,.,$(m:.py=)).*")
	PYTHONPATH=tests $(PY) -m support.mutation_score $(MODULES)

lint: install
	$(VENV)/bin/ruff check gpcbench tests
	$(VENV)/bin/mypy gpcbench
	$(VENV)/bin/mypy --strict --follow-imports=silent gpcbench/robot gpcbench/control gpcbench/plant.py gpcbench/simulate.py

demo: install
	$(VENV)/bin/gpcbench validate $$(find configs -name '*.yaml' -not -path 'configs/sweeps/*' | sort)
	$(VENV)/bin/gpcbench run --out runs

bench: install
	$(PY) benchmarks/run.py --out bench.json

golden: install
	PYTHONPATH=tests $(PY) -m support.golden --write tests/data/golden

clean:
	rm -rf $(VENV) mutants .pytest_cache .ruff_cache .mypy_cache .hypothesis build dist *.egg-info bench.json
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
