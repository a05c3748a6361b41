# Two commands on a fresh machine: `make sitl` flies the paper mission, `make test` runs the tests.
# Both create .venv and install the project (and its test extras) into it the first time.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -e '.[test]'
	touch $@

# MAVProxy, headless (its GUI dependencies are ~850 MB and never imported), for the interop tests
$(BIN)/.interop: $(BIN)/.installed scripts/install-interop.sh
	scripts/install-interop.sh $(VENV)
	touch $@

.PHONY: sitl test offline bench
sitl: $(BIN)/.installed
	$(BIN)/quav-sitl run --scenario S1 --profile paper

offline: $(BIN)/.installed
	for s in S1 S2 S3 S4 S5; do $(BIN)/quav-sitl offline --scenario $$s --profile paper || exit 1; done

# Two passes: everything in simulated time on two workers (lockstep is deterministic whatever the load),
# then, alone, the few tests that fly at wall-clock speed or bind fixed ports (marked `serial`).
JOBS ?= 2
test: $(BIN)/.interop
	$(BIN)/python -m pytest -q -n $(JOBS) --dist worksteal -m "not serial"
	$(BIN)/python -m pytest -q -m serial

bench: $(BIN)/.installed
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done
