# Quick start: `make demo` and `make test` work on a fresh machine (Python 3.11).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= runs/demo

.PHONY: demo test bench reproduce clean

$(STAMP): requirements.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/rfnn reproduce --out $(OUT)/reproduce
	rm -rf $(OUT)/sim && $(VENV)/bin/rfnn sim --duration 5 --out $(OUT)/sim

test: $(STAMP)
	$(PY) -m pytest -q test

reproduce: $(STAMP)
	$(VENV)/bin/rfnn reproduce --out runs/reproduce

bench: $(STAMP)
	$(VENV)/bin/rfnn bench

clean:
	rm -rf $(VENV) build install log runs *.egg-info
