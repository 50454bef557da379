#!/usr/bin/env bash
# GPU visit helper: a list of phases runs in the background on the warm machine while short calls follow it.
#   bash tools/gpu_visit.sh start PHASE...   run the phases one after another in the background (setsid)
#   bash tools/gpu_visit.sh watch SECONDS    follow them for up to SECONDS, then pack what exists into $OUT
#   bash tools/gpu_visit.sh pack             pack only
# Phases (each writes $ROOT/out/<phase>.txt):
#   info      card, driver, package versions
#   check     eager vs eager (default and deterministic solver: the floor), graph vs no graph (1024, 4096;
#             compiled 4096), compiled vs eager, all from construction; writes out/graph_bad when a graph
#             check fails (then ttj and exp train without the post-physics graph)
#   profile   CUDA-event phase split + kernel table at 4096 and 16384 envs (compiled; graph + eager torch)
#   bench     benchmark_env (1024 4096 16384; its per-size graph check writes out/graph_bad on a
#             mismatch; BENCH_ARGS="--effects plant_hidden_effects.toml" adds the plant's effects); with
#             BENCH_ALL=1 also benchmark_kernels and benchmark_replay
#             (default sizes, and 2000 samples x 256 candidates for the windowed replay against the CPU)
#   replay    the windowed replay alone: 2000 samples x 256 candidates against the CPU (benchmark_replay)
#   ttj       time to a jumping policy (4096 envs), every 10th checkpoint evaluated
#   ttj_train the same training alone; it then starts ttj_eval (the untimed evaluation) in the background,
#             beside the next phase
#   exp       experiments: 3 tasks x 5 seeds, 4096 envs, close the loop unless EXP_CL=0 (EXP_ARGS adds/overrides arguments)
# Variables: ROOT (default /root/lt), BENCH_ARGS (e.g. --no_graph), REPLAY_ARGS (e.g. --log FILE: replay a log
#   recorded beforehand instead of recording one there), TTJ_S, EXP_ITERS, EXP_JOBS, EXP_CL_ITERS,
#   BENCH_SKIP (stages of benchmark_env to leave out: check eager ppo effects), REPLAY_DEFAULT=0 (bench: only
#   the 2000 x 256 replay), BENCH_KERNELS=0 (bench: no kernel table), EXP_CL=0 (no close loop),
#   EXP_PARTS (a folder of finished units' parts from an earlier visit's exp.tgz: exp resumes from them).
# Time: on an H100 one size of benchmark_env with every stage took over 4 min from a cold kernel cache
# (each stage builds and compiles its own env); the headline row comes first and is kept in
# bench_env.json as it grows, and BENCH_SKIP="check eager ppo" leaves the other stages out.
# tomli_w: the offline bundle (../shared/tools/gpu-bundle.sh) leaves out a package whose pip-freeze name has
# an underscore (tomli_w); copy it beside the bundle (mkdir -p .gpu/extra && cp -r .venv/lib/python3*/site-packages/tomli_w
# .gpu/extra/) and carry .gpu/extra: this script puts it on PYTHONPATH.
# The machine is returned ~30 s after a call ends, and the background phases end with it: follow a
# 'start' with 'watch' calls back to back, and do the local work after the visit.
set -u
here=$(cd "$(dirname "$0")/.." && pwd)
[ -d "$here/.gpu/extra" ] && export PYTHONPATH="$here/.gpu/extra${PYTHONPATH:+:$PYTHONPATH}"
ROOT=${ROOT:-/root/lt}; mkdir -p "$ROOT/out"
export PYTHONUNBUFFERED=1
phase=${1:?phase}; shift || true
t0=$(date +%s)
el() { echo $(( $(date +%s) - t0 )); }

p_info() {
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python - <<'PY'
import importlib.metadata as md, platform, torch
print("python", platform.python_version(), "torch", torch.__version__, "cuda", torch.version.cuda)
for p in ("warp-lang", "newton", "mujoco", "mujoco-warp", "rsl-rl-lib", "tensordict", "triton"):
    try: print(p, md.version(p))
    except Exception as e: print(p, "missing")
PY
  git log -1 --format="commit %H %s" 2>/dev/null || true
}
p_check() {  # each line: what is compared, then OK/MISMATCH; graph_bad is written when a capture disagrees
  python legged_tendon/scripts/check_step.py --device cuda:0 --envs 1024 --pair eager --nondeterministic
  echo "eager vs eager, default solver rc=$?"
  python legged_tendon/scripts/check_step.py --device cuda:0 --envs 1024 --pair eager; echo "eager vs eager rc=$?"
  python legged_tendon/scripts/check_step.py --device cuda:0 --envs 1024 4096; g1=$?; echo "graph rc=$g1"
  python legged_tendon/scripts/check_step.py --device cuda:0 --envs 4096 --compile; g2=$?; echo "graph + compile rc=$g2"
  [ $g1 = 0 ] && [ $g2 = 0 ] || touch "$ROOT/out/graph_bad"
  python legged_tendon/scripts/check_step.py --device cuda:0 --envs 4096 --compile --no_graph; echo "compile rc=$?"
  [ $g1 = 0 ] || { python legged_tendon/scripts/check_step.py --device cuda:0 --envs 256 --state 3; echo "state rc=$?"; }
}
graph_set() { [ -f "$ROOT/out/graph_bad" ] && echo "--set env.sim.graph_post_physics=False"; }
p_profile() {
  python legged_tendon/scripts/profile_step.py --device cuda:0 --envs 4096 16384 --json "$ROOT/out/profile.json"
  python legged_tendon/scripts/profile_step.py --device cuda:0 --envs 4096 16384 --compile off \
    --json "$ROOT/out/profile_eager_torch.json"
}
p_bench() {
  timeout ${BENCH_S:-420} python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs ${BENCH_ENVS:-4096 16384 1024} \
    --steps ${BENCH_STEPS:-50} --ppo_iters ${BENCH_PPO:-2} ${BENCH_SKIP:+--skip $BENCH_SKIP} ${BENCH_ARGS:-} \
    --json "$ROOT/out/bench_env.json"; b=$?
  echo "bench_env rc=$b"  # its per-size check is the graph check (deterministic solver) when no check phase ran
  grep -q "^\[bench\] FAILED" "$ROOT/out/bench.txt" && touch "$ROOT/out/graph_bad"
  [ "${BENCH_ALL:-0}" = 1 ] || return 0
  [ "${BENCH_KERNELS:-1}" = 1 ] && { timeout 60 python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384; echo "kernels rc=$?"; }
  [ "${REPLAY_DEFAULT:-1}" = 1 ] && { timeout 120 python legged_tendon/scripts/benchmark_replay.py --device cuda:0; echo "replay rc=$?"; }
  p_replay
}
p_replay() {
  timeout ${REPLAY_S:-240} python legged_tendon/scripts/benchmark_replay.py --device cuda:0 --samples 2000 \
    --candidates 256 --skip newton ${REPLAY_ARGS:-}; echo "replay (2000 x 256) rc=$?"
}
p_ttj() {
  python legged_tendon/scripts/benchmark_time_to_jump.py --device cuda:0 --num_envs 4096 --max_time_s ${TTJ_S:-100} \
    --save_interval 10 --log_root "$ROOT/ttj" --eval_envs 32 --eval_seconds 6 ${TTJ_ARGS:-$(graph_set)} \
    --json "$ROOT/out/time_to_jump.json"; echo "ttj rc=$?"
}
p_ttj_train() {  # the timed training alone; its checkpoint evaluation (untimed) starts in the background
  python legged_tendon/scripts/benchmark_time_to_jump.py --device cuda:0 --num_envs 4096 --max_time_s ${TTJ_S:-100} \
    --save_interval 10 --log_root "$ROOT/ttj" --no_eval ${TTJ_ARGS:-$(graph_set)}; echo "ttj_train rc=$?"
  setsid nohup bash "$0" _run ttj_eval > "$ROOT/visit_ttj_eval.log" 2>&1 < /dev/null &
  echo $! > "$ROOT/bg_ttj_eval.pid"
}
p_ttj_eval() {
  run=$(ls -d "$ROOT"/ttj/*/*_ttj | tail -n 1)
  python legged_tendon/scripts/benchmark_time_to_jump.py --evaluate "$run" --device cuda:0 --eval_envs 32 \
    --eval_seconds 6 --json "$ROOT/out/time_to_jump.json"; echo "ttj_eval rc=$?"
}
p_exp() {
  if [ -n "${EXP_PARTS:-}" ]; then mkdir -p "$ROOT/exp/parts" && cp "$EXP_PARTS"/* "$ROOT/exp/parts/"; fi
  python legged_tendon/scripts/experiments.py --device cuda:0 --num_envs 4096 --seeds 1 2 3 4 5 \
    --iterations ${EXP_ITERS:-200} --jobs ${EXP_JOBS:-5} --eval_envs 64 --eval_seconds 10 \
    $([ "${EXP_CL:-1}" = 1 ] && echo --close_loop --close_loop_iterations ${EXP_CL_ITERS:-150}) --out "$ROOT/exp" --resume ${EXP_ARGS:-$(graph_set | sed 's/env\.//')}
  echo "exp rc=$?"
}
p_wait_bg() {  # wait for the phases started with start_bg (e.g. before timing anything)
  for f in "$ROOT"/bg_*.pid; do [ -f "$f" ] || continue; while kill -0 "$(cat "$f")" 2>/dev/null; do sleep 5; done; done
  echo "background phases finished"
}
pack() {
  tar czf "$OUT/out.tgz" -C "$ROOT" out 2>/dev/null
  cat "$ROOT"/visit*.log 2>/dev/null | gzip -c > "$OUT/visit_log.gz"
  [ -d "$ROOT/ttj" ] && tar czf "$OUT/ttj.tgz" --exclude='*.pt' -C "$ROOT" ttj
  # results, finished units' parts (carry them back with EXP_PARTS to resume), logs; no checkpoints or exports
  [ -d "$ROOT/exp" ] && (cd "$ROOT" && find exp \( -name '*.pt' -o -name '*.onnx' -o -name '*.usd*' -o -name '*.npz' \
    -o -name '*.mp4' \) -prune -o -type f -size -8M -print | tar czf "$OUT/exp.tgz" -T -)
  ls -la "$OUT"
}
alive() { for f in "$ROOT"/visit.pid "$ROOT"/bg_*.pid; do [ -f "$f" ] && kill -0 "$(cat "$f")" 2>/dev/null && return 0; done; return 1; }

case "$phase" in
  start)
    setsid nohup bash "$0" _run "$@" > "$ROOT/visit.log" 2>&1 < /dev/null &
    echo $! > "$ROOT/visit.pid"; sleep 1; echo "[visit] started phases: $* (pid $(cat "$ROOT/visit.pid"))" ;;
  start_bg)  # one phase in its own background process, beside the sequence started by 'start'
    p=${1:?phase}
    setsid nohup bash "$0" _run "$p" > "$ROOT/visit_$p.log" 2>&1 < /dev/null &
    echo $! > "$ROOT/bg_$p.pid"; echo "[visit] started $p in the background (pid $!)" ;;
  _run)
    for p in "$@"; do
      echo "[visit] phase $p start t=$(el)s"
      "p_$p" > "$ROOT/out/$p.txt" 2>&1
      echo "[visit] phase $p done t=$(el)s"; grep -E "rc=|MISMATCH|OK -|Error|error:" "$ROOT/out/$p.txt" | tail -4
    done
    echo "[visit] all phases done t=$(el)s" ;;
  watch)
    secs=${1:?seconds}
    while [ "$(el)" -lt "$secs" ] && alive; do sleep 5; done
    cat "$ROOT"/visit*.log 2>/dev/null | grep "^\[visit\]\|rc=\|MISMATCH\|OK -" | tail -20
    for f in "$ROOT"/out/*.txt; do [ -f "$f" ] && { echo "--- $(basename "$f") (tail)"; grep -v "linesearch\|To disable\|Module \|^Warp\|CUDA Toolkit\|Devices:\|\"cpu\"\|\"cuda:0\"\|Kernel cache\|warp cache" "$f" | tail -n ${TAIL:-12}; }; done
    grep -E "^\[experiments\]" "$ROOT/exp.log" 2>/dev/null | tail -4
    alive && echo "[visit] still running after $(el) s" || echo "[visit] background phases finished"
    pack ;;
  pack) pack ;;
  *) echo "unknown phase $phase"; exit 2 ;;
esac
