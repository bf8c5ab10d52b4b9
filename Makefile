# Quick start: `make demo` and `make test` work on a fresh machine (Python 3.11).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= runs/demo

.PHONY: demo test bench reproduce mutation clean

$(STAMP): requirements.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# The main job: the four nodes as processes (lockstep, Case I, RFNN_WDFO, 5 s) recorded
# to MCAP, the report from that bag alone, then the paper's reproduction in-process.
# Starts from an empty $(OUT) (nothing stale from an earlier run); ends with the pages to open.
demo: $(STAMP)
	rm -rf -- "$(OUT)"
	$(VENV)/bin/rfnn sim --duration 5 --out $(OUT)/sim
	$(VENV)/bin/rfnn analyze $(OUT)/sim --out $(OUT)/report
	$(VENV)/bin/rfnn export $(OUT)/sim --out $(OUT)/foxglove
	$(VENV)/bin/rfnn animate $(OUT)/sim --out $(OUT)/arm.gif --speed 1 --fps 12
	$(VENV)/bin/rfnn reproduce --out $(OUT)/reproduce
	@echo
	@echo "demo: recording  $(OUT)/sim  (rosbag2 / MCAP)"
	@echo "      report     $(OUT)/report/report.md"
	@echo "      arm        $(OUT)/arm.gif; Foxglove/RViz bag $(OUT)/foxglove"
	@echo "      paper      $(OUT)/reproduce/report.md, table3.md and figures"
	@echo
	@echo "open in a browser (one file each, figures inside):"
	@echo "      $(abspath $(OUT))/report/report.html"
	@echo "      $(abspath $(OUT))/reproduce/report.html"

test: $(STAMP)
	$(PY) -m pytest -q -rs --timeout=300 test   # -rs: print why a test skipped

# Mutation testing of the pure-Python paths (docs/testing.md); not part of `make test`.
# MUTATION_ARGS="--only rfnn_control/core/deadzone.py" runs one module.
MUTATION_STAMP := $(VENV)/.mutation-installed
MUTATION_JOBS  ?= 2
$(MUTATION_STAMP): requirements-mutation.txt $(STAMP)
	$(PY) -m pip install --quiet -r requirements-mutation.txt
	touch $(MUTATION_STAMP)

mutation: $(MUTATION_STAMP)
	$(PY) mutation/run.py --jobs $(MUTATION_JOBS) $(MUTATION_ARGS)

reproduce: $(STAMP)
	$(VENV)/bin/rfnn reproduce --out runs/reproduce

bench: $(STAMP)
	$(VENV)/bin/rfnn bench

clean:
	rm -rf $(VENV) build install log runs *.egg-info
