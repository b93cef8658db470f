# hoijax: every step a newcomer needs. `make setup` is idempotent.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STYLE ?= jump
OBJ ?= largetable
export HOIJAX_DATA ?= $(if $(wildcard data/external),$(CURDIR)/data/external,$(if $(wildcard ../shared/data),$(abspath ../shared/data),$(CURDIR)/data/external))
export MUJOCO_GL ?= egl

.PHONY: setup test lint bench gpu-wheels gpu-warp gpu-carry describe fit-skeleton render data plan planner-pack expert-cpu
# XLA:CPU's multi-threaded Eigen pool deadlocks on vmapped MJX steps on 2-core machines (jax 0.10.2)
export XLA_FLAGS ?= --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1
CLIP ?= deepmimic_jump

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	@# headless rendering (MuJoCo via EGL) needs libEGL/libGL; install them if missing and we are root
	@if ! ldconfig -p | grep -q libEGL.so.1 && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  apt-get update -qq && apt-get install -y -qq libegl1 libgl1; fi
	$(BIN)/pip install -q -e ".[dev,test,warp]"
	@touch $@

setup: $(VENV)/.installed

# Two pytest workers (one per core; XLA runs one thread each), whole files per worker so a file's
# module-scoped compiled envs are built once.  TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= 2
test: setup
	$(BIN)/python -m pytest tests $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile)

lint: setup
	$(BIN)/ruff check hoijax tests experiments

bench: setup
	$(BIN)/python experiments/bench_env.py --platform cpu --batch 1 4 16

describe: setup
	$(BIN)/hoijax describe --object $(OBJ)

data: setup
	$(BIN)/hoijax data list

render: setup
	$(BIN)/hoijax render $(CLIP)

N ?= 8
# Sample N plans (Sec. 3.1) for STYLE x OBJ with the shipped planner: runs/plans/<style>_<category>/
plan: setup
	$(BIN)/hoijax plan --style $(STYLE) --obj $(OBJ) -n $(N) $(if $(CKPT),--checkpoint $(CKPT))

# Build the planner's training corpus (all sources under HOIJAX_DATA) and its pack for a GPU run
planner-pack: setup
	$(BIN)/python experiments/train_planner.py pack --out .devcarry/planner/corpus.npz

# Train (or resume) the full-body expert on this machine's CPUs: MuJoCo C physics behind a callback
# (envs/host.py), the rest jitted JAX (multi-threaded XLA: no MJX step to deadlock). docs/EXPERTS.md.
EXPERT_RUN ?= runs/expert_full_cpu
EXPERT_CLIPS ?= deepmimic_run,deepmimic_jump
EXPERT_UPDATES ?= 1000000  # a ceiling; MINUTES or a STOP file ends a CPU segment
EXPERT_FLAGS ?=  # more train_expert.py flags, e.g. --failure-sampling 0.5
MINUTES ?= 60
# a run dir with no checkpoint (and no resume point) starts from the shipped expert: policy, normaliser,
# counters, hazards, and its value net where it holds one (else 50 value-only updates first)
EXPERT_INIT ?= data/checkpoints/expert_full_body_cpu
# 1e-5 until update 24,880; from there 1e-5 lost ground within 1,700 updates and 3e-6 held it (session 17)
EXPERT_LR ?= 3e-6
# keep numbered weights every this many updates (~13 min on 2 cores): checkpoints of one run differ by
# several clips, so the best is picked by evaluation afterwards (runs/<run>/kept/update_<n>/)
EXPERT_KEEP ?= 500
.devcarry/planner/corpus.npz:
	$(MAKE) planner-pack
expert-cpu: setup .devcarry/planner/corpus.npz
	@# a fresh run dir resumes from the weights an earlier session kept in .devcarry/resume/
	@if [ ! -e $(EXPERT_RUN)/weights.index.json ] && [ -e .devcarry/resume/$(notdir $(EXPERT_RUN))/weights.index.json ]; \
	  then mkdir -p $(EXPERT_RUN) && cp .devcarry/resume/$(notdir $(EXPERT_RUN))/* $(EXPERT_RUN)/; fi
	XLA_FLAGS= $(BIN)/python experiments/train_expert.py --corpus .devcarry/planner/corpus.npz \
	  --run-dir $(EXPERT_RUN) --physics host --envs 64 --reset-pool 64 --clips $(EXPERT_CLIPS) \
	  --action residual --hidden 512,512,256 --value-hidden 512,256 --lr $(EXPERT_LR) --minutes $(MINUTES) \
	  --keep-every $(EXPERT_KEEP) --updates $(EXPERT_UPDATES) $(if $(wildcard $(EXPERT_INIT)/policy.msgpack),--init-from $(EXPERT_INIT)) \
	  $(EXPERT_FLAGS)

fit-skeleton: setup
	$(BIN)/python experiments/fit_skeleton.py

# Python 3.12 manylinux wheels that a bare CUDA image with JAX and Flax lacks, for offline installs.
# (MuJoCo Warp is not among them: its 149 MB wheel is over the device tool's 64 MiB carry; `make gpu-warp`.)
GPU_WHEELS := mujoco==3.17.0 mujoco-mjx==3.17.0 brax==0.14.2 \
	trimesh==5.2.5 mcap==1.6.0 mannequin-x==0.3.0 nanomanifold==0.8.0 glfw==2.11.1 pyopengl==4.0.0 \
	ml-collections==1.1.0 jaxopt==0.8.5 tensorboardx==2.6.5
gpu-wheels:
	mkdir -p .whl
	$(PY) -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
	  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
	  --platform manylinux_2_34_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
	  -d .whl $(GPU_WHEELS)
	$(PY) experiments/slim_wheels.py .whl
	# MuJoCo's wheel (8 MB) in a call of its own: the tracked tree (55 MB since session 47) and all the
	# wheels (15 MB) pass the 64 MiB a call may carry
	mkdir -p .whl_mujoco && mv .whl/mujoco-[0-9]*.whl .whl_mujoco/

# MuJoCo Warp for the GPU (EnvConfig.impl = "warp"): warp-lang without its CPU compiler, examples and tests,
# xz-packed (83 MB) and split in pieces of WARP_PIECE bytes: a call carries at most 64 MiB, the tracked tree included
# (47 MiB since session 34 shipped a second HOI expert; 55 MB since session 47's composite, hence 12 pieces of
# 7 MB, room for a few more MB of checkpoints). With the checkpoints set aside (experiments/checkpoints_aside.sh,
# session 48) two `gpu_session.sh warp-part` calls carry all twelve pieces, the compile caches and the wheels (README).
WARP_VERSION = 1.18.0
WARP_PIECE ?= 7000000
gpu-warp:
	rm -rf .devcarry/warp_build .devcarry/warp_part*
	mkdir -p .devcarry/warp_build
	$(PY) -m pip download --no-deps --only-binary=:all: --python-version 3.12 --platform manylinux_2_28_x86_64 \
	  -d .devcarry/warp_build warp-lang==$(WARP_VERSION)
	cd .devcarry/warp_build && unzip -q warp_lang-*.whl && rm -rf warp/examples warp/tests warp/bin/warp-clang.so \
	  && tar cf - warp warp_lang-*.dist-info | xz -T0 -6 > warp_slim.tar.xz && split -b $(WARP_PIECE) warp_slim.tar.xz part. \
	  && sha256sum warp_slim.tar.xz > warp_slim.sha256
	i=1; for f in .devcarry/warp_build/part.a*; do mkdir -p .devcarry/warp_part$$i; mv $$f .devcarry/warp_part$$i/; \
	  cp .devcarry/warp_build/warp_slim.sha256 .devcarry/warp_part$$i/; i=$$((i + 1)); done
	rm -rf .devcarry/warp_build

# Everything a GPU call carries (all git-ignored; a fresh clone rebuilds it, ~4 min on 2 cores): wheels, the
# planner's corpus pack and prior, the HOI experts' clip packs (and largetable's held-out one), two object folders and their convex hulls.
# FULL_CLIPS: the full-body run's clips (gpu_session.sh's default); their pack is its FULL_CORPUS (5.9 MiB)
FULL_CLIPS ?= deepmimic_run,deepmimic_jump,kick,dance,jump,dataset-1_run,largetable
gpu-carry: gpu-wheels planner-pack
	mkdir -p .devcarry/data/objects .devcarry/expert
	cp -r $(HOIJAX_DATA)/objects/largetable $(HOIJAX_DATA)/objects/smallbox .devcarry/data/objects/
	$(BIN)/python -c "from hoijax.assets.objects import load_object as f; f('largetable'); f('smallbox')"
	$(BIN)/python experiments/bench_plan.py --save-prior .devcarry/planner/prior_largetable_carry.npz
	$(BIN)/python experiments/train_expert.py pack-hoi --object largetable --out .devcarry/expert/hoi_largetable.npz
	$(BIN)/python experiments/train_expert.py pack-hoi --object smallbox --out .devcarry/expert/hoi_smallbox.npz
	$(BIN)/python experiments/train_expert.py pack-hoi --object largetable --split holdout \
	  --out .devcarry/expert/hoi_largetable_holdout.npz
	$(BIN)/python experiments/train_planner.py pack --corpus .devcarry/planner/corpus.npz --clips $(FULL_CLIPS) \
	  --out .devcarry/planner_full/corpus.npz
