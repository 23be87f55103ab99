# Two commands do all the set-up on a fresh machine:
#   make run    -> creates .venv, installs, runs the default scenario
#   make test   -> creates .venv, installs, runs lint, types and the test suite
#   (make test-fast: the tests not marked slow, for the edit-test loop)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

LEARN_STAMP := $(VENV)/.installed-learn

.PHONY: run test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# the learning extra (torch, torchrl, pettingzoo) for the tests of MADL / QMIX and the llm
# extra (the openai client) for the tests of the llm row; `make run` needs neither. torch is installed first, on its own, so nothing can pull another build.
# It also builds the radio medium's compiled loop (about 50 s of CPU, once per installation
# and loop source; a later edit of the loop rebuilds it at its first use), so that the
# tests time the tests, not the build.
$(LEARN_STAMP): $(STAMP)
	$(BIN)/pip install --quiet 'torch==2.13.0'
	$(BIN)/pip install --quiet -e '.[dev,learn,llm]'
	$(BIN)/python -c "from swarm.radio.channel import compiled; compiled.kernel()"
	touch $(LEARN_STAMP)

run: $(STAMP)
	$(BIN)/swarm run --out runs/default

lint: $(LEARN_STAMP)
	$(BIN)/ruff check swarm transport scenarios tools tests bench
	$(BIN)/mypy

# every test: those not marked slow spread over two processes (pytest-xdist, a module at a
# time), then the slow ones (multi-process runs, timing, whole-machine checks) over two
# processes too, those of one xdist_group (the network-namespace tests) in one process,
# one after another; both parts run whatever the first gives, and the target fails if
# either did. Each part ends with its slowest tests and their times (where the suite's
# time goes, in every CI log)
test: $(LEARN_STAMP) lint
	@fast=0; $(BIN)/pytest -n 2 --dist loadscope -m "not slow" --durations=15 || fast=$$?; \
	slow=0; $(BIN)/pytest -n 2 --dist loadgroup -m slow --durations=40 || slow=$$?; \
	if [ $$fast -ne 0 ] || [ $$slow -ne 0 ]; then \
	    echo "make test: not-slow tests exit $$fast, slow tests exit $$slow"; exit 1; fi

# the edit-test loop: every test not marked slow (no multi-process runs, no long grids),
# spread over the cores (pytest-xdist) a module at a time (--dist loadscope: a module's
# fixtures, some of which run the emulator, are made once, not once per worker); `make
# test` (the README's test command, and CI's) runs these and then the slow ones
test-fast: $(LEARN_STAMP)
	$(BIN)/pytest -q -n auto --dist loadscope -m "not slow"

bench: $(STAMP)
	$(BIN)/python -m bench.runtimes
	$(BIN)/python -m bench.bench_memory
	$(BIN)/python -m bench.zenoh_bench

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
