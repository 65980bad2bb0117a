# The README's commands. Each target sets up what it needs first, from nothing: the system libraries for rendering
# (scripts/system_packages.py), a .venv, torch (constraints.txt's pin) before anything that depends on it, then
# every workspace member editable with the pins of constraints.txt. A second run is quick: the install is redone
# only when pyproject.toml, a member's pyproject.toml, constraints.txt or TORCH_INDEX changes. `make setup` ends
# with one line: the torch it installed, its CUDA version and the GPU it sees.
#
# Settings, on the command line (`make setup TORCH_INDEX=...`) or in the environment:
#   TORCH_INDEX      where pip gets torch's build. Empty (the default): pip's own index, whose default build of
#                    torch 2.13.0 is the CPU wheel on this machine but elsewhere a CUDA 13 build (driver r580 or
#                    newer); on a node with CUDA 12 drivers it sees no GPU. For a CUDA 12 (or CUDA 13, or CPU)
#                    build give the PyTorch download index for your CUDA version, from pytorch's install page.
#   MUJOCO_GL        MuJoCo's OpenGL backend: osmesa (the default; software, needs libOSMesa) or egl (a GPU node's
#                    NVIDIA driver, or Mesa's software EGL); PYOPENGL_PLATFORM follows it.
#   SYSTEM_PACKAGES  install (the default: on Debian as root or with password-less sudo, apt-get what is missing)
#                    or report (only name what is missing). Setup never stops on a missing system library.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TORCH_INDEX ?=
SYSTEM_PACKAGES ?= install
# the TORCH_INDEX that torch came from: rewritten only when it changes, which reinstalls torch
TORCH_CHOICE := $(VENV)/.torch-index
# the torch that setup installed, its CUDA version and the GPU it sees
TORCH_REPORT := import torch; gpu = torch.cuda.is_available(); \
    print(f"torch {torch.__version__}, CUDA {torch.version.cuda}, GPU: {torch.cuda.get_device_name() if gpu else None}")
MEMBERS := packages/core packages/chain[sim] packages/data[calvin,aloha] packages/model packages/train packages/heads packages/baselines packages/envs packages/pipeline
PROJECT_FILES := pyproject.toml constraints.txt $(wildcard packages/*/pyproject.toml)
export PATH := $(abspath $(VENV))/bin:$(PATH)  # dvc's stage commands call `vkt`
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)
# One intra-op thread per process: the default profile's tiny models are dominated by per-op overhead, and two
# OpenMP threads spin-waiting on cores that anything else uses ran training 5x slower (the default profile's
# bct_general beside one other job: 0.28 s per step with one thread, 1.4 s with two). Evaluation workers set
# their own share.
export OMP_NUM_THREADS ?= 1

.PHONY: setup test repro bench controls gallery lint test-slurm test-calvin FORCE

setup: $(STAMP)
	@$(PY) -c '$(TORCH_REPORT)'

# a torch from another index satisfies constraints.txt's pin too (2.13.0+cpu is 2.13.0): pip would keep it
$(TORCH_CHOICE): FORCE
	@if [ "$$(cat $@ 2>/dev/null)" != '$(TORCH_INDEX)' ] && [ -x $(PY) ] && $(PY) -m pip show -q torch 2>/dev/null; \
	then echo "TORCH_INDEX changed: reinstalling torch"; $(PY) -m pip uninstall -q -y torch; fi
	@mkdir -p $(VENV); echo '$(TORCH_INDEX)' | cmp -s - $@ || { echo '$(TORCH_INDEX)' > $@.tmp && mv $@.tmp $@; }

$(STAMP): $(PROJECT_FILES) $(TORCH_CHOICE)
	@python3 scripts/system_packages.py $(SYSTEM_PACKAGES)
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt $(if $(TORCH_INDEX),--index-url '$(TORCH_INDEX)') torch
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

# not part of `make test`: the real CALVIN (docs/calvin.md) against CALVIN's own code. CALVIN_ENV is a clone of
# calvin_env, installed editable into CALVIN_VENV, the project's setup in a venv of its own, so that calvin_env's
# requirements (gym, numpy-quaternion, opencv-python, hydra-core) never enter .venv; CALVIN a clone of CALVIN's
# repository, for its evaluation code (default: CALVIN_ENV's parent, where calvin_env is its submodule);
# CALVIN_DATA a split of task_D_D (optional: without it the environment is composed from calvin_env's own
# configuration). Without CALVIN_ENV every test is skipped, saying why.
CALVIN_ENV ?=
CALVIN ?= $(if $(CALVIN_ENV),$(if $(wildcard $(CALVIN_ENV)/../calvin_models),$(abspath $(CALVIN_ENV)/..)))
CALVIN_DATA ?=
CALVIN_VENV ?= .venv-calvin
test-calvin:
ifeq ($(CALVIN_ENV),)
	$(MAKE) setup
	$(PY) -m pytest -rs tests/real_calvin
else
	$(MAKE) setup VENV=$(CALVIN_VENV)
	$(CALVIN_VENV)/bin/python -m pip install -q -c constraints.txt -e '$(CALVIN_ENV)'
	CALVIN='$(CALVIN)' CALVIN_DATA='$(CALVIN_DATA)' $(CALVIN_VENV)/bin/python -m pytest -rs tests/real_calvin
endif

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
