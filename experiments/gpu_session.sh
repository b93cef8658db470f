#!/usr/bin/env bash
# One lent-GPU session in a few `run` calls: benchmark, then train the planner and both experts at once on
# the one card (background processes in their own sessions, so they outlive a call), and bring their
# newest weights back at the end of every call: a lent machine can be taken back mid-call, and then only
# what earlier calls returned survives. Needs carried: .whl .devcarry/{data,planner,expert} data/cache/coacd
# (+ .devcarry/resume/<run> to resume one; first call only, a warm machine keeps them). All of .devcarry
# is too big now: the CPU expert's resume point (.devcarry/resume/expert_full_cpu) is 29 MiB.
#
#   bash experiments/gpu_session.sh bench [ENV_SECS PLAN_SECS]  # the benchmarks alone; ENV_SECS per variant
#   [VARIANTS=... BATCHES=... PRECISIONS=... IMPLS=...] bash experiments/gpu_session.sh bench-env SECS  # env benchmark
#   bash experiments/gpu_session.sh warp-part              # keep the carried pieces of MuJoCo Warp (make gpu-warp),
#                                                          # compile caches, wheels and resume points until all have
#                                                          # come. With the checkpoints set aside (checkpoints_aside.sh
#                                                          # out) the tree is 1.4 MB and two calls carry them all
#                                                          # (carry_plan.py prints each call's carry list); put the
#                                                          # checkpoints back before `start`. (With them in, the tree
#                                                          # is 55 MB: one piece a call, sixteen calls.)
#   bash experiments/gpu_session.sh caches-out             # the compile caches (JAX's, Warp's kernels) into $OUT
#   bash experiments/gpu_session.sh caches-in DIR          # on the dev machine: DIR's cache pieces -> .devcarry/cache_part1
#   [RUNS=...] bash experiments/gpu_session.sh start SECS  # install, launch trainers, pack at SECS
#   [RUNS=...] bash experiments/gpu_session.sh plan        # print the trainer commands `start` would launch
#   [RUNS=...] bash experiments/gpu_session.sh all SECS    # start, then stop + pack everything at SECS
#   bash experiments/gpu_session.sh wait SECS              # keep the machine busy SECS, progress, pack
#   bash experiments/gpu_session.sh stop SECS RUN...       # after SECS touch RUN/STOP, wait for exit, pack
#   CACHES=1 bash experiments/gpu_session.sh stop ...      # the same, and the compile caches into $OUT too (the
#                                                          # session's last call: a later one carries them)
#   KEPT=N bash experiments/gpu_session.sh stop ...        # the same, and each run's N newest kept snapshots
#                                                          # (FULL_ARGS="--keep-every U"); about 7 MB each
#   bash experiments/gpu_session.sh halt RUN...            # stop RUN (it saves) without packing
#
# FULL_ARGS adds (or, given later, overrides) train_expert.py options of the full-body run; FULL_CLIPS picks its
# corpus clips (name parts). The run starts from the shipped expert_full_body: since session 47 a composite, whose
# composer then trains on (with COMPOSER_ARGS, below). A new primitive (PHC's progressive step) starts from another with
# FULL_ARGS="--init-from data/checkpoints/expert_full_body_primitive1" and FULL_CLIPS the clips the composite fails.
# FULL_PRIMITIVES (comma-separated shipped checkpoints, e.g. "data/checkpoints/expert_full_body_primitive0,
# data/checkpoints/expert_full_body_primitive1") makes it a new PHC+ composite instead: those primitives frozen, PPO
# on a [512, 256] composer (COMPOSER_ARGS, default "--lr 2e-5 --kl-threshold 0.01"); with the shipped composite's
# primitives first and one more, it grows that composite (the new primitive at weight 0, train.expert.init_composite).
# Its snapshots hold the primitives (11 MB each: KEPT=3 packs 44 MB with the weights). HOI_ARGS adds options to the HOI run as FULL_ARGS does (e.g. HOI_ARGS="--time-sampling 0.5": start times
# drawn by failure within each clip, docs/EXPERTS.md, session 35; session 36 trained the shipped smallbox expert so).
# PLANNER_ARGS adds train_planner.py options to a new planner run (e.g. the constraint arm of docs/PLANNING.md:
# "--init-from data/checkpoints/planner --constraint-prob 0.5", with no .devcarry/resume/planner carried).
# RUNS (default "hoi_largetable expert_full"; also hoi_smallbox, and planner) picks the trainers; BENCH=1 runs the benchmarks
# before training, BENCH=env the env benchmark (VARIANTS, BATCHES, ENV_SECS each) while the experts set up.
# A run resumes from .devcarry/resume/<run>/ (a `weights.*` checkpoint brought back by an
# earlier session) when the device holds none of its own. Runs live in /tmp/hoijax_runs on the device
# (outside the synced tree). Packing takes a consistent snapshot of each run's newest `weights` checkpoint
# (its index and the shards that index names); the planner comes back as its exported float16 EMA
# checkpoint (7 MB; with PLANNER_WEIGHTS=1 also its 28 MB resumable weights). Everything packed goes to
# $OUT as tar pieces of 15 MiB (a call returns at most 8 files of 16 MiB and about 64 MB in all: an HOI run's
# weights are 35 MB, so two HOI runs need two calls; `pack` keeps to PACK_MAX_MB and names what it left):
# `cat weights.tar.* | tar x` unpacks them.
set -u
R=${HOIJAX_RUNS:-/tmp/hoijax_runs}
T0=$(date +%s)
SITE=${HOIJAX_SITE:-/tmp/site}  # where the carried wheels and MuJoCo Warp are installed
export PYTHONPATH=$SITE:$PWD PYTHONUNBUFFERED=1 HOIJAX_DATA=$PWD/.devcarry/data XLA_PYTHON_CLIENT_PREALLOCATE=false
mkdir -p "$R" "${OUT:-/tmp/out}"
OUT=${OUT:-/tmp/out}
# Warp builds its kernels into WARP_CACHE_PATH; kept outside the synced tree. PIECES: where carried pieces wait
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache}
PIECES=${HOIJAX_PIECES:-/tmp}
mkdir -p "$PIECES"
JAX_CACHE=${HOIJAX_JAX_CACHE:-data/cache/jax}
CACHE_PIECE=${CACHE_PIECE:-7000000}  # bytes per compile-cache piece: 7 MB beside the 55-MB tree (session 47)

elapsed() { echo $(( $(date +%s) - T0 )); }

progress() {
  nvidia-smi --query-gpu=name,utilization.gpu,memory.used --format=csv,noheader 2>/dev/null
  # the compile caches a later session could carry to skip the setup's compiles (session 36: setup 239 s of a 550-s call)
  du -sh "$JAX_CACHE" "$WARP_CACHE_PATH" 2>/dev/null | tr '\n' ' '; echo
  # a trainer that exited early says so here (session 27: one ended silently after its setup, unseen for 18 min)
  for f in "$R"/*.log; do [ -e "$f" ] || continue; local n; n=$(basename "$f" .log)
    pgrep -f -- "--run-dir $R/$n " >/dev/null && echo "== $f (running)" || echo "== $f (NOT RUNNING)"
    grep -v '^\s*$' "$f" | tail -n 2 | cut -c1-400; done
}

# A `run` call is cut at 600 s and then returns nothing: SECS must leave the packing time inside it (session 45:
# `stop 735` ran into the limit and came back empty). CALL_LIMIT is that limit, PACK_SECS what packing needs.
CALL_LIMIT=${CALL_LIMIT:-600}
PACK_SECS=${PACK_SECS:-30}
check_secs() {  # SECS: refuse one that leaves no time to pack before the call's limit
  case "$1" in ''|*[!0-9]*) echo "SECS must be a whole number of seconds, got '$1'"; exit 2 ;; esac
  if [ "$1" -gt $(( CALL_LIMIT - PACK_SECS )) ]; then
    echo "SECS=$1 leaves no time to pack within a ${CALL_LIMIT}-s call: use at most $(( CALL_LIMIT - PACK_SECS ))"
    exit 2
  fi
}

sleep_until() {  # seconds since the call began
  while [ "$(elapsed)" -lt "$1" ]; do sleep 15; done
}

pack_logs() {
  tar czf "$OUT/logs.tgz" -C "$R" $(cd "$R" && ls -d *.log */log.jsonl */config.json 2>/dev/null) 2>/dev/null
}

launch() {  # name, then the command
  local name=$1; shift
  setsid nohup "$@" >"$R/$name.log" 2>&1 </dev/null &
  echo "launched $name (pid $!)"
}

snapshot() {  # RUN -> $R/snap/RUN: its newest checkpoint (the index and the shards it names; retried when a
  # newer save removed a shard mid-copy: train/checkpoint never overwrites a shard an index names)
  local src=$R/$1 dst=$R/snap/$1 shards
  for i in $(seq 1 "${SNAP_TRIES:-30}"); do
    rm -rf "$dst"; mkdir -p "$dst"
    [ -e "$src/weights.index.json" ] || { echo "$1: no checkpoint yet"; rm -rf "$dst"; return 1; }
    cp -p "$src/weights.index.json" "$dst"/ &&
      shards=$(python3 -c 'import json, sys; print(" ".join(json.load(open(sys.argv[1]))["shards"]))' \
        "$dst/weights.index.json") &&
      (cd "$src" && cp -p $shards "$dst"/) 2>/dev/null &&
      { cp -p "$src"/config.json "$src"/log.jsonl "$src"/clip_sampling.json "$dst"/ 2>/dev/null; kept_too "$1"
        return 0; }
    sleep 4
  done
  rm -rf "$dst"; echo "$1: no consistent checkpoint after ${SNAP_TRIES:-30} tries"; return 1
}

kept_too() {  # RUN: with KEPT=N, its N newest kept snapshots too (train_expert.py --keep-every; each one finished:
  # keep_weights renames a complete folder into place), so the dev machine can evaluate each and ship the best
  # (sessions 43-45: each new full-body checkpoint also lost a clip the last one completed; the held-out run swings)
  local n=${KEPT:-0} d
  [ "$n" -gt 0 ] && [ -d "$R/$1/kept" ] || return 0
  mkdir -p "$R/snap/$1/kept"
  for d in $(cd "$R/$1/kept" && ls -d update_* 2>/dev/null | grep -v '\.tmp$' | sort | tail -n "$n"); do
    cp -rp "$R/$1/kept/$d" "$R/snap/$1/kept/"
  done
}

pack() {  # RUN...: newest weights of each into $OUT/weights.tar.*, logs into $OUT/logs.tgz
  progress; pack_logs
  local names=""
  for run in "$@"; do
    snapshot "$run" || continue
    if [ "$run" = planner ]; then
      rm -rf "$R/snap/planner_export"
      python3 experiments/train_planner.py export --run-dir "$R/snap/planner" --out "$R/snap/planner_export" \
        --card "$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)" && names="$names planner_export"
      [ "${PLANNER_WEIGHTS:-0}" = 1 ] && names="$names planner"
    else
      names="$names $run"
    fi
  done
  # a call brings back at most ~64 MB in all (session 34: three runs' 75 MB lost the last piece, so the third run came
  # back truncated): runs are packed in the order given while they fit PACK_MAX_MB; the rest wait for the next call
  local kept="" total=0 size
  for n in $names; do
    size=$(( $(du -sb "$R/snap/$n" | cut -f1) / 1048576 + 1 ))
    if [ $(( total + size )) -le "${PACK_MAX_MB:-60}" ]; then kept="$kept $n"; total=$(( total + size ))
    else echo "$n: not packed ($size MiB more than PACK_MAX_MB=${PACK_MAX_MB:-60} leaves; name it first in the next call)"; fi
  done
  names=$kept
  rm -f "$OUT"/weights.tar.*
  [ -n "$names" ] && tar cf - -C "$R/snap" $names | split -b 15M - "$OUT/weights.tar."
  ls -la "$OUT"
}

stop_and_pack() {  # SECS RUN...
  secs=$1; shift; check_secs "$secs"
  sleep_until "$secs"
  for run in "$@"; do touch "$R/$run/STOP"; done
  for i in $(seq 1 "${STOP_TRIES:-40}"); do  # each trainer saves and exits at its next step
    alive=0; for run in "$@"; do pgrep -f -- "--run-dir $R/$run " >/dev/null && alive=1; done
    [ $alive = 0 ] && break; sleep 3
  done
  for run in "$@"; do pkill -f -- "--run-dir $R/$run " && echo "$run: still busy (compiling?), killed"; done
  pack "$@"
}

checkpoints_here() {  # a run that does not resume starts from shipped checkpoints: refuse a tree whose checkpoints
  # are still set aside (checkpoints_aside.sh) rather than launch a trainer that dies after the call
  [ -d data/checkpoints ] && return 0
  for run in $RUNS; do [ -e "$R/$run/weights.index.json" ] || [ "$run" = planner ] || {
    echo "$run: no data/checkpoints in this call's tree to start from (bash experiments/checkpoints_aside.sh back)"
    exit 1; }; done
}

seed() {  # RUN: start from .devcarry/resume/RUN (carried now, or by a setup call: warp_part keeps it) when the
  # device holds no checkpoint of its own
  local src
  for src in ".devcarry/resume/$1" "$PIECES/resume/$1"; do
    if [ -e "$src/weights.index.json" ] && [ ! -e "$R/$1/weights.index.json" ]; then
      mkdir -p "$R/$1" && cp -p "$src"/* "$R/$1"/ && echo "$1: resumes from $src"
    fi
  done
}

RUNS=${RUNS:-hoi_largetable expert_full}

FULL_CLIPS=${FULL_CLIPS:-deepmimic_run,deepmimic_jump,kick,dance,jump,dataset-1_run,largetable}

full_init() {  # a new full-body run goes on from the shipped MJX-trained expert (policy, value net, normaliser,
  # hazards), else from the CPU one (MuJoCo C-trained; session 28: it completes 8 / 20 run + jump starts in MJX)
  for d in expert_full_body expert_full_body_cpu; do
    [ -e "data/checkpoints/$d/manifest.json" ] && { echo "--init-from data/checkpoints/$d"; return 0; }
  done
}

composite() {  # FULL_PRIMITIVES: the composer's options (docs/EXPERTS.md, session 46)
  local composer=${COMPOSER_ARGS:---lr 2e-5 --kl-threshold 0.01}
  if [ -n "${FULL_PRIMITIVES:-}" ]; then echo "--primitives $FULL_PRIMITIVES --hidden 512,256 $composer"; return 0; fi
  # a run that goes on from a shipped composite (expert_full_body since session 47) trains its composer: the
  # composer's learning rate and KL threshold, not the plain expert's; a FULL_ARGS --init-from picks its own
  case " ${FULL_ARGS:-} " in *" --init-from "*) return 0 ;; esac
  local init; init=$(full_init); init=${init#--init-from }
  [ -n "$init" ] && grep -q '"num_primitives"' "$init/manifest.json" 2>/dev/null && echo "$composer"
  return 0
}

warp_physics() {  # MuJoCo Warp where its pieces were carried (session 29: full body 157k env steps/s on an H100, 3x MJX);
  # both experts train in it (session 30: the HOI run in Warp steps and learns on the CPU, and the shipped HOI
  # expert scores alike in Warp and MuJoCo C)
  [ -d "$SITE/warp" ] && echo "--physics warp"
}

hoi_init() {  # OBJECT: a new HOI run goes on from the shipped expert of that object (float16, with its value net);
  # an object without one starts from the largetable expert (same observation and action layout: the object enters
  # through 256 surface points), its value net refitting for 50 updates while the policy waits
  if [ -e "data/checkpoints/expert_hoi_$1/manifest.json" ]; then echo "--init-from data/checkpoints/expert_hoi_$1"
  elif [ -e data/checkpoints/expert_hoi_largetable/manifest.json ]; then
    echo "--init-from data/checkpoints/expert_hoi_largetable --refit-value --value-warmup 50"; fi
}

start() {
  [ "${BENCH:-0}" = 1 ] && bench 200 75 || install
  for run in $RUNS; do seed "$run"; done
  checkpoints_here
  # full body: goes on from the CPU expert (its widths) on the paper's styles plus OMOMO largetable body motion, at
  # the CPU run's rate and a KL threshold between the CPU's per-update 0.009 and the HOI run's 0.2 (session 27:
  # 81 updates on an H200, 53k env steps/s, docs/EXPERTS.md); a carried .devcarry/resume/expert_full resumes it.
  # Session 27 drew clips uniformly and the two DeepMimic runs (2 of 88 clips) lost ground: --balance-clips gives
  # each FULL_CLIPS part an equal share
  # The shipped full-body value net was refit to rl_games' V(s_t) truncation rule in session 32 (--refit-value
  # --value-warmup 100, then 823 updates under it; mean value 32 -> 30), so a new run trains policy and value at once
  # (session 30's V(s') bootstrap had inflated it: V 234 where the DeepMimic jump ends, above the bound of 100)
  # FULL_CORPUS: a smaller corpus of the full-body run's clips alone (98 of 378 clips, 5.9 MiB against 17; `make
  # gpu-carry` builds it as .devcarry/planner_full/corpus.npz): the whole corpus, the packs and the tree pass the
  # 64 MiB carry of the `start` call
  [[ " $RUNS " == *" expert_full "* ]] && launch expert_full python3 experiments/train_expert.py --corpus "${FULL_CORPUS:-.devcarry/planner/corpus.npz}" \
    --run-dir "$R/expert_full" --envs 4096 --minutes 60 --ckpt-every 10 --lr 3e-6 --kl-threshold 0.03 --action residual --failure-sampling 0.5 \
    --hidden 512,512,256 --value-hidden 512,256 --clips "$FULL_CLIPS" --balance-clips $(full_init) $(warp_physics) $(composite) ${FULL_ARGS:-}
  # HOI: the per-minibatch rule holds each update's KL near its threshold. At 0.016 the reward stayed flat for 27
  # updates; at 0.2 it rose 0.17 -> 0.21 in 80 (session 26, docs/EXPERTS.md)
  # RUNS names one HOI run per object as hoi_<object> (hoi_largetable, hoi_smallbox), its pack .devcarry/expert/hoi_<object>.npz
  # An A/B arm is hoi_<object>.<tag>: the same pack and init, plus the options in HOI_ARGS_<tag> (e.g. RUNS="hoi_smallbox
  # hoi_smallbox.ts" HOI_ARGS_ts="--time-sampling 0.5": two arms of one object side by side on the card)
  for run in $RUNS; do
    [[ $run == hoi_* ]] || continue
    local base=${run%%.*} tag="" arm_args=""
    if [[ $run == *.* ]]; then
      tag=${run#*.}
      [[ $tag =~ ^[A-Za-z0-9_]+$ ]] || { echo "$run: arm tag '$tag' must be letters, digits or _ (it names HOI_ARGS_<tag>)"; continue; }
      local v="HOI_ARGS_$tag"; arm_args=${!v:-}
    fi
    local obj=${base#hoi_}
    [ -e ".devcarry/expert/$base.npz" ] || { echo "$run: no .devcarry/expert/$base.npz carried (make gpu-carry builds it)"; continue; }
    launch "$run" python3 experiments/train_expert.py --expert hoi --object "$obj" \
      --pack ".devcarry/expert/$base.npz" --run-dir "$R/$run" --envs 4096 --minutes 60 --ckpt-every 10 --lr 1e-6 --kl-threshold 0.2 --action residual --failure-sampling 0.5 \
      $(hoi_init "$obj") $(warp_physics) ${HOI_ARGS:-} $arm_args
  done
  # BENCH=env: the env benchmark runs while the experts build on the CPU (their first GPU update starts about
  # 270 s in), and the planner, which uses the card at once, starts after it. Beside a building expert a variant
  # needs more than 140 s (session 26: no row in 140 s each), hence 240
  [ "${BENCH:-0}" = env ] && bench_env "${ENV_SECS:-240}"
  [[ " $RUNS " == *" planner "* ]] && launch planner python3 experiments/train_planner.py train --corpus .devcarry/planner/corpus.npz \
    --run-dir "$R/planner" --minutes 60 --ckpt-every 1000 ${PLANNER_ARGS:-}
  return 0
}

stash_wheels() {  # keep the carried wheels (.whl, .whl_mujoco: two calls, make gpu-wheels) until both have come
  mkdir -p "$PIECES/wheels"
  for w in .whl/*.whl .whl_mujoco/*.whl; do [ -e "$w" ] && cp -p "$w" "$PIECES/wheels"/; done
  ls "$PIECES"/wheels/mujoco-[0-9]*.whl "$PIECES"/wheels/brax-*.whl >/dev/null 2>&1  # both calls' wheels here
}

install() {
  install_caches
  [ -d "$SITE/mujoco" ] && { [ -d "$PIECES/warp_parts" ] && install_warp; return 0; }
  # the planner alone needs no wheels (JAX and Flax are on the image): a planner call whose carry is full
  # (resume weights 27 MiB + corpus 18 MiB + the tree) may leave .whl behind
  if ! stash_wheels; then
    [ "$RUNS" = planner ] && { echo "no wheels carried: the planner runs without them"; return 0; }
    echo "the wheels are not all here (carry .whl_mujoco and .whl, one call each), and $RUNS needs mujoco"; exit 1
  fi
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" \
    "$PIECES"/wheels/*.whl || exit 1
  # MuJoCo Warp too, where its pieces came (install_warp says so if some are still missing); the full-body run
  # then trains in it (warp_physics)
  { [ -d "$PIECES/warp_parts" ] || ls -d .devcarry/warp_part* >/dev/null 2>&1; } && install_warp
  return 0
}

warp_part() {  # keep a carried piece of MuJoCo Warp (make gpu-warp) outside the synced tree until the others come;
  # a resume point carried in a setup call (carry_plan.py puts it there) is kept too, for `seed` at `start`
  mkdir -p "$PIECES/warp_parts"
  for d in .devcarry/warp_part*; do [ -d "$d" ] && cp -p "$d"/* "$PIECES/warp_parts"/; done
  for d in .devcarry/resume/*/; do [ -e "$d/weights.index.json" ] || continue
    rm -rf "$PIECES/resume/$(basename "$d")"; mkdir -p "$PIECES/resume" && cp -rp "$d" "$PIECES/resume/"
    echo "kept $d for start"; done
  ls -la "$PIECES/warp_parts"
}

# The compile caches. The first trainer on a fresh machine spends most of its setup building Warp's kernels
# (session 37: first reset 191 s of a 206-s setup on an H200; a second process loads them in 9-22 s,
# docs/BENCHMARKS.md). `caches-out` brings both caches back as xz pieces; `caches-in` files them in
# .devcarry/cache_part1, and a later session carries that like the Warp pieces (`warp-part` keeps either
# kind) and `install` unpacks them before any trainer starts. Warp's cache is keyed by kernel source and
# GPU architecture (H100 and H200 are both sm_90); JAX's by program, backend and flags, so after a code change
# its entries just miss.
cache_part() {  # keep carried cache pieces (.devcarry/cache_partN) until the others come
  ls -d .devcarry/cache_part* >/dev/null 2>&1 || return 0
  mkdir -p "$PIECES/cache_parts"
  for d in .devcarry/cache_part*; do [ -d "$d" ] && cp -p "$d"/* "$PIECES/cache_parts/"; done
  ls -la "$PIECES/cache_parts"
}

install_caches() {  # [quiet]: all cache pieces present: unpack jax/ into $JAX_CACHE and warp/ into $WARP_CACHE_PATH, once
  cache_part >/dev/null
  local P="$PIECES/cache_parts"
  [ -d "$P" ] && [ ! -e "$P/installed" ] || return 0
  (cd "$P" && cat caches.part.a* > caches.tar.xz && sha256sum -c --quiet caches.sha256 >/dev/null 2>&1) || {
    rm -f "$P/caches.tar.xz"
    [ "${1:-}" = quiet ] || echo "compile caches: pieces missing or corrupt (carry .devcarry/cache_part1, 2, ... in turn); compiling anew"
    return 0; }
  local tmp; tmp=$(mktemp -d "$PIECES/caches.XXXX") || return 0
  xz -dc "$P/caches.tar.xz" | tar x -C "$tmp" || { echo "compile caches: unpack failed; compiling anew"; rm -rf "$tmp"; return 0; }
  mkdir -p "$JAX_CACHE" "$WARP_CACHE_PATH"
  [ -d "$tmp/jax" ] && cp -rp "$tmp/jax/." "$JAX_CACHE/"
  [ -d "$tmp/warp" ] && cp -rp "$tmp/warp/." "$WARP_CACHE_PATH/"
  rm -rf "$tmp" "$P/caches.tar.xz"; touch "$P/installed"
  echo "compile caches installed ($(cat "$P/caches.txt" 2>/dev/null | tr '\n' ' '))"
}

caches_out() {  # both caches as $OUT/caches.part.* (CACHE_PIECE bytes each), caches.sha256, caches.txt (where from)
  local names="" tmp; tmp=$(mktemp -d "$PIECES/caches.XXXX") || return 1
  [ -n "$(ls -A "$JAX_CACHE" 2>/dev/null)" ] && { cp -rp "$JAX_CACHE" "$tmp/jax"; names="jax"; }
  [ -n "$(ls -A "$WARP_CACHE_PATH" 2>/dev/null)" ] && { cp -rp "$WARP_CACHE_PATH" "$tmp/warp"; names="$names warp"; }
  [ -n "$names" ] || { echo "no compile cache at $JAX_CACHE or $WARP_CACHE_PATH: nothing to bring back"; rm -rf "$tmp"; return 1; }
  (cd "$tmp" && tar cf - $names | xz -T0 -6 > caches.tar.xz && split -b "$CACHE_PIECE" caches.tar.xz caches.part. \
    && sha256sum caches.tar.xz > caches.sha256) || { rm -rf "$tmp"; return 1; }
  { nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -n 1
    python3 -c "import jax; print('jax', jax.__version__)" 2>/dev/null
    python3 -c "import warp; print('warp', warp.config.version)" 2>/dev/null; date -u +%F; } > "$tmp/caches.txt"
  mv "$tmp"/caches.part.* "$tmp/caches.sha256" "$tmp/caches.txt" "$OUT/" && rm -rf "$tmp"
  ls -la "$OUT"
}

caches_too() {  # CACHES=1: after packing, the compile caches too (session 43: no caches carried, the first reset took
  # 84 s of a 104-s setup; weights 7 MB + caches about 12 MB + logs fit one call's return)
  [ "${CACHES:-0}" = 1 ] || return 0
  caches_out || echo "compile caches not brought back"
}

caches_in() {  # DIR (a call's files_at): its cache pieces -> .devcarry/cache_part1, replacing old ones; one folder,
  # since a call names at most 8 paths and the pieces (about 10 MB) fit one call beside the set-aside tree
  local src=$1 i=1
  ls "$src"/caches.part.a* >/dev/null 2>&1 && [ -e "$src/caches.sha256" ] \
    || { echo "caches-in: no caches.part.* and caches.sha256 in '$src'"; return 1; }
  (cat "$src"/caches.part.a* | sha256sum | cut -d' ' -f1 | grep -qx "$(cut -d' ' -f1 "$src/caches.sha256")") \
    || { echo "caches-in: the pieces in '$src' do not match caches.sha256"; return 1; }
  rm -rf .devcarry/cache_part*
  mkdir -p .devcarry/cache_part1 && cp "$src/caches.sha256" .devcarry/cache_part1/
  [ -e "$src/caches.txt" ] && cp "$src/caches.txt" .devcarry/cache_part1/
  for f in "$src"/caches.part.a*; do cp "$f" .devcarry/cache_part1/; i=$((i + 1)); done
  echo "caches-in: $((i - 1)) piece(s) in .devcarry/cache_part1"
}

install_warp() {  # all pieces present (this call's and earlier calls' on the same machine): unpack into $SITE
  [ -d "$SITE/warp" ] && return 0
  warp_part >/dev/null
  (cd "$PIECES/warp_parts" && cat part.a* > warp_slim.tar.xz && sha256sum -c warp_slim.sha256) \
    || { echo "MuJoCo Warp: pieces missing or corrupt (carry .devcarry/warp_part1, 2, 3 in turn)"; return 1; }
  mkdir -p "$SITE" && xz -dc "$PIECES/warp_parts"/warp_slim.tar.xz | tar x -C "$SITE" && echo "MuJoCo Warp installed"
}

bench_env() {  # SECS per variant, each in its own process (one slow compile loses only its row); BATCHES
  install
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  [[ " ${IMPLS:-jax} " == *" warp "* ]] && { install_warp || return 1; }
  for impl in ${IMPLS:-jax}; do  # IMPLS="warp": MuJoCo Warp (sparse-Jacobian variants only)
  for v in ${VARIANTS:-capped rigid_hands_capped capped_60hz_arm10 rigid_hands_capped_60hz_arm10}; do
    for mp in ${PRECISIONS:-default}; do  # PRECISIONS="default highest": what true float32 costs
      timeout "$1" python3 experiments/bench_env.py --platform gpu --batch ${BATCHES:-4096} --variant "$v" \
        --impl "$impl" --matmul-precision "$mp" --out "$OUT/bench_env.jsonl" \
        || echo "bench_env $v ($impl, $mp): not every row within $1 s"
    done
  done
  done
}

bench() {  # ENV_SECS PLAN_SECS
  bench_env "$1"
  timeout "$2" python3 experiments/bench_plan.py --n 64 --respace 50 0 \
    --prior .devcarry/planner/prior_largetable_carry.npz --out "$OUT/bench_plan.jsonl"
}

case "$1" in
warp-part)  # a call that carries one piece of MuJoCo Warp (.devcarry/warp_partN) or of the compile caches
  # (.devcarry/cache_partN), or the wheels (.whl_mujoco, .whl): once all have come, they are installed
  warp_part; install_caches quiet; if stash_wheels; then install; fi ;;
caches-out)  # after training: the compile caches into $OUT, for a later session to carry
  caches_out ;;
caches-in)  # on the dev machine: DIR's pieces (a caches-out call's files) -> .devcarry/cache_part1
  caches_in "${2:?caches-in DIR}" ;;
bench-env)  # the env benchmark alone: SECS per variant
  bench_env "${2:-200}" ;;
bench)  # the benchmarks alone (a call with little device time left)
  bench "${2:-200}" "${3:-75}" ;;
start)
  check_secs "${2:-}"; start; sleep_until "$2"; pack $RUNS ;;
plan)  # the trainer commands `start` would launch for these RUNS and *_ARGS; nothing is installed or launched
  install() { :; }; bench() { :; }; bench_env() { :; }; seed() { :; }; checkpoints_here() { :; }
  launch() { local name=$1; shift; echo "$name: $*"; }
  start ;;
all)  # one call: train, and stop + pack everything at SECS
  check_secs "${2:-}"; start; STOP_TRIES=15 stop_and_pack "$2" $RUNS; caches_too ;;
wait)
  check_secs "${2:-}"; sleep_until "$2"; pack $RUNS; caches_too ;;
stop)
  shift; stop_and_pack "$@"; caches_too ;;
halt)  # RUN...: stop trainers (they save first) without packing, e.g. before a benchmark on the same card.
  # Never `pkill -f <name>` in the call's own command line: the pattern matches that shell and kills the call.
  shift; for run in "$@"; do touch "$R/$run/STOP"; done
  for i in $(seq 1 "${STOP_TRIES:-40}"); do
    alive=0; for run in "$@"; do pgrep -f -- "--run-dir $R/$run " >/dev/null && alive=1; done
    [ $alive = 0 ] && break; sleep 3
  done
  for run in "$@"; do rm -f "$R/$run/STOP"; done; echo "halted: $*" ;;
*)
  echo "usage: $0 bench|bench-env|warp-part|caches-out|caches-in|start|plan|all|wait|stop|halt ..."; exit 2 ;;
esac
