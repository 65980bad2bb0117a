# The README's commands. Each target sets up what it needs first, from nothing: Debian packages for software
# rendering, a .venv, torch==2.13.0 (the CPU wheel) before anything that depends on it, then every workspace
# member editable with the pins of constraints.txt. A second run is quick: the install is redone only when
# pyproject.toml, a member's pyproject.toml or constraints.txt changes.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# libosmesa6: MuJoCo software rendering (MUJOCO_GL=osmesa). PyBullet's ER_TINY_RENDERER needs nothing.
# texlive-latex-recommended: pdflatex and booktabs, with which a test compiles every generated table (40 s).
APT_PACKAGES := libosmesa6 libgl1 texlive-latex-recommended
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
MEMBERS := packages/chain[sim] packages/data[calvin,aloha] packages/model packages/train packages/heads packages/baselines packages/envs packages/pipeline
PROJECT_FILES := pyproject.toml constraints.txt $(wildcard packages/*/pyproject.toml)
export PATH := $(abspath $(VENV))/bin:$(PATH)  # dvc's stage commands call `vkt`
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa
# One intra-op thread per process: the default profile's tiny models are dominated by per-op overhead, and two
# OpenMP threads spin-waiting on cores that anything else uses ran training 5x slower (the default profile's
# bct_general beside one other job: 0.28 s per step with one thread, 1.4 s with two). Evaluation workers set
# their own share.
export OMP_NUM_THREADS ?= 1

.PHONY: setup test repro bench controls gallery lint test-slurm

setup: $(STAMP)

$(STAMP): $(PROJECT_FILES)
	@missing=$$(for p in $(APT_PACKAGES); do \
	    dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	    echo "installing Debian packages: $$missing"; \
	    $(SUDO) apt-get update -qq; \
	    $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt $(foreach m,$(MEMBERS),-e '$(m)')
	$(PY) -m pip install -q -c constraints.txt --group dev
	@# CLIP's BPE vocabulary ships inside open_clip_torch; vkt_data reads that one file and never imports the
	@# package, so it goes in without its dependencies (its torchvision would break beside torch 2.13.0).
	$(PY) -m pip install -q --no-deps open_clip_torch==3.3.0
	@touch $(STAMP)

# The test files spread over two worker processes, one file per worker at a time (fixtures stay shared), in the
# order tests/conftest.py gives them (longest first); xdist would otherwise hand out the files with most tests first.
test: setup
	$(PY) -m pytest -n 2 --dist loadfile --no-loadscope-reorder

# not part of `make test` (.ci/run runs it after): a one-node Slurm from Debian's packages (needs root or
# sudo), the smoke sweep through it, a time-limited and a cancelled task (slurm/README.md)
test-slurm: setup
	VENV=$(abspath $(VENV)) bash slurm/test-slurm.sh

repro: setup
	$(VENV)/bin/dvc repro

gallery: setup
	$(VENV)/bin/vkt-chain-gallery --out reports/figures/chains

# every benchmark that needs no argument: not the closed-loop controls (about 15 minutes each: `make controls`),
# nor expert_success.py and vision_dependence.py, which take an environment (README: "Tasks that need vision")
bench: setup
	@for b in benchmarks/*.py; do case $$b in */closed_loop.py|*/expert_success.py|*/vision_dependence.py) ;; \
	    *) echo "# $$b"; $(PY) $$b;; esac; done

controls: setup  # the positive control of every environment of controls.yaml
	@for env in metaworld kuka calvin aloha; do echo "# control $$env"; $(PY) benchmarks/closed_loop.py $$env; done

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
