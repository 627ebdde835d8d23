# Set-up is part of every target: a fresh machine needs nothing but this repo.
PY ?= python3
STAMP := .setup.stamp

.PHONY: setup demo test bench lint

$(STAMP): setup.cfg pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m tetpipe demo --out out

test: $(STAMP)
	$(PY) -m pytest -q

PEERS ?= --quick --merge
bench: $(STAMP)
	$(PY) -m pytest benchmarks -q --benchmark-only
	$(PY) benchmarks/peers.py $(PEERS)   # writes BENCHMARKS.md, keeping recorded rows it does not redo; PEERS=--merge for every size (hours here)

lint: $(STAMP)
	$(PY) -m ruff check tetpipe tests benchmarks
