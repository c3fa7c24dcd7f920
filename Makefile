# Set-up is idempotent: each step runs only when its product is missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
# libegl1, libegl-mesa0: pyvista's VTK renders figures off screen through EGL (no X server needed);
# slurm-wlm, munge: the single-node cluster of the study tests.
APT_PACKAGES := liggghts libliggghts3 openfoam openmpi-bin libegl1 libegl-mesa0 slurm-wlm munge
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# `make cfdem` builds CFDEMcoupling-PUBLIC's cfdemSolverPiso against the packaged OpenFOAM and
# LIGGGHTS (solvers/cfdem/build.sh): LIGGGHTS' headers, MPI's compiler wrappers and a C++ toolchain.
CFDEM_APT_PACKAGES := libliggghts-dev libopenmpi-dev g++ make patch bzip2
CFDEM_PREFIX ?= $(CURDIR)/.cfdem

.PHONY: setup demo check test test-fast bench cfdem docs docs-reference

# Debian solvers (and Slurm + munge for the study tests): installed only if one of them is missing;
# checked again when this Makefile changes.
.stamp-apt: Makefile
	@if ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
		$(SUDO) apt-get update && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y $(APT_PACKAGES); \
	else echo "solvers already installed: $(APT_PACKAGES)"; fi
	@touch $@

# Build dependencies of cfdemSolverPiso, installed the same way.
.stamp-apt-cfdem: Makefile
	@if ! dpkg -s $(CFDEM_APT_PACKAGES) >/dev/null 2>&1; then \
		$(SUDO) apt-get update && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y $(CFDEM_APT_PACKAGES); \
	else echo "cfdem build dependencies already installed: $(CFDEM_APT_PACKAGES)"; fi
	@touch $@

$(VENV)/.installed: pyproject.toml
	[ -x $(VENV)/bin/python ] || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q -e '.[dev]'
	@touch $@

# The built-in coupler's numba kernels, compiled into numba's cache (a coupled run then loads them in
# under a second instead of compiling them for about a minute); again whenever the coupler changes.
$(VENV)/.compiled: $(VENV)/.installed $(wildcard cfdem_collapse/coupler/*.py cfdem_collapse/coupler/fluid/*.py)
	$(VENV)/bin/python -m cfdem_collapse.coupler.precompile
	@touch $@

setup: .stamp-apt $(VENV)/.installed $(VENV)/.compiled

# CFDEMcoupling-PUBLIC's coupling library and cfdemSolverPiso, built from shared/third_party's tarball
# (or from the tree named by CFDEM_SRC) and the project's port patch into $(CFDEM_PREFIX): bin/cfdemSolverPiso, env.sh.
# Each step is skipped when its product exists: a second run takes seconds.
cfdem: setup .stamp-apt-cfdem
	solvers/cfdem/build.sh $(CFDEM_PREFIX)

# The main job on the embedded default: a dry collapse (FM) on LIGGGHTS and an inertial one (IM) on the
# built-in CFD-DEM coupler (cfdemSolverPiso where `make cfdem` has built it: engine auto), both at h_i = 10 d_p,
# with their figures. A finished case is not run again;
# an interrupted one is resumed.
DEMO_RUNS := runs/demo-FM-r10:free-fall runs/demo-IM-r10:inertial

demo: setup
	@set -e; for spec in $(DEMO_RUNS); do case=$${spec%%:*}; regime=$${spec##*:}; \
		if grep -qs '"status": "finished"' $$case/manifest.json; then echo "$$case already ran"; \
		else $(VENV)/bin/collapse run --regime $$regime --size M --resolution 10 --out $$case \
			$$( [ -f $$case/manifest.json ] && echo --resume ); fi; \
		$(VENV)/bin/collapse analyze $$case; done

# Lint, format, spelling and types: what CI checks before the tests (configuration in pyproject.toml); the
# same hooks run on commit after `.venv/bin/pre-commit install` (.pre-commit-config.yaml).
check: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/typos .
	$(VENV)/bin/mypy

# Two sessions: tests that host libliggghts in-process (it links Debian's VTK 9.1) never share a
# process with pyvista (PyPI's VTK 9.7). The cfdem tests run the real cfdemSolverPiso: built first.
test: setup cfdem
	CFDEM_PREFIX=$(CFDEM_PREFIX) $(VENV)/bin/python -m pytest -q -m "not liggghts_library"
	CFDEM_PREFIX=$(CFDEM_PREFIX) $(VENV)/bin/python -m pytest -q -m liggghts_library

# The pure-Python tier (scaling, scenes, rendering, readers, analysis of committed data, CLI errors): no solver
# runs, no wheel is built (markers `solver`, `build`, `liggghts_library` in pyproject.toml).
test-fast: $(VENV)/.installed
	$(VENV)/bin/python -m pytest -q -m "not solver and not build and not liggghts_library"

bench: setup
	$(VENV)/bin/python benchmarks/bench_dump_reader.py
	$(VENV)/bin/python benchmarks/bench_orchestration.py
	OPENBLAS_NUM_THREADS=1 $(VENV)/bin/python benchmarks/bench_coupler.py

# The documentation site (mkdocs.yml, docs/) into site/; --strict: a broken link, image or anchor fails it.
$(VENV)/.docs: $(VENV)/.installed pyproject.toml
	$(VENV)/bin/pip install -q -e '.[docs]'
	@touch $@

docs: $(VENV)/.docs
	$(VENV)/bin/mkdocs build --strict

# The generated reference pages (scene fields from the Scene definition, the CLI from the typer app);
# tests/scene/test_reference.py fails when the committed ones differ.
docs-reference: $(VENV)/.installed
	$(VENV)/bin/python -m cfdem_collapse.scene.reference docs/reference/scene-fields.md
	$(VENV)/bin/typer cfdem_collapse.cli utils docs --name collapse --title "Command line" --output docs/reference/cli.md
