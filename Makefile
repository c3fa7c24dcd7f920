# Set-up is idempotent: each step runs only when its product is missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
APT_PACKAGES := liggghts libliggghts3 openfoam openmpi-bin
DEMO_CASE ?= runs/demo-FM-r10
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup demo test bench clean-venv

# Debian solvers: installed only if one of them is missing.
.stamp-apt:
	@if ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
		$(SUDO) apt-get update && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y $(APT_PACKAGES); \
	else echo "solvers already installed: $(APT_PACKAGES)"; fi
	@touch $@

$(VENV)/.installed: pyproject.toml
	[ -x $(VENV)/bin/python ] || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q -e '.[dev]'
	@touch $@

setup: .stamp-apt $(VENV)/.installed

# The main job on the embedded default: a dry collapse (FM preset, h_i = 10 d_p) with its figures.
demo: setup
	@if grep -qs '"status": "finished"' $(DEMO_CASE)/manifest.json; then echo "$(DEMO_CASE) already ran"; \
	else $(VENV)/bin/collapse run --regime free-fall --size M --resolution 10 --out $(DEMO_CASE) $(if $(wildcard $(DEMO_CASE)/manifest.json),--resume); fi
	$(VENV)/bin/collapse analyze $(DEMO_CASE)

test: setup
	$(VENV)/bin/python -m pytest -q

bench: setup
	$(VENV)/bin/python benchmarks/bench_dump_reader.py
	$(VENV)/bin/python benchmarks/bench_orchestration.py
