# Set-up is part of every target: a fresh machine needs nothing but this repo.
# Everything runs in the checkout's own environment, .venv, built from requirements.lock.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.setup.stamp
# The lock holds the newest releases up to this date (uv's --exclude-newer), so that making
# it again gives the same file; `make lock LOCK_DATE=$$(date -u +%F)` moves it forward.
LOCK_DATE ?= 2026-12-01
EXTRAS := --extra all --extra test --extra blender --extra dev

.PHONY: setup demo test bench lint lock test-latest

$(STAMP): requirements.lock setup.cfg pyproject.toml scripts/setup.sh
	PY=$(PY) bash scripts/setup.sh
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VPY) -m tetpipe demo --out out

test: $(STAMP)
	$(VPY) -m pytest -q

PEERS ?= --quick --merge
bench: $(STAMP)
	$(VPY) -m pytest benchmarks -q --benchmark-only
	$(VPY) benchmarks/peers.py $(PEERS)   # writes BENCHMARKS.md, keeping recorded rows it does not redo; PEERS=--merge for every size (hours here)

lint: $(STAMP)
	$(VPY) -m ruff check tetpipe tests benchmarks

# requirements.lock: every package the README's commands install, for Python 3.11-3.13 on any
# platform (markers), with hashes. Needs uv (the one in .venv after set-up, or any).
UV ?= $(shell [ -x $(VENV)/bin/uv ] && echo $(VENV)/bin/uv || echo uv)
lock:
	$(UV) pip compile setup.cfg $(EXTRAS) --universal --python-version 3.11 \
	  --override scripts/lock-overrides.txt --exclude-newer $(LOCK_DATE) \
	  --generate-hashes --quiet --output-file requirements.lock

# The suite on the newest release of every dependency, upper bounds lifted: what the next
# releases will break, before a user meets it. A scratch environment; the lock is untouched.
test-latest: $(STAMP)
	bash scripts/test-latest.sh
