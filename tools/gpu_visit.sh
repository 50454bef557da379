#!/usr/bin/env bash
# GPU visit helper: phases that survive across device calls on one warm machine.
#   bash tools/gpu_visit.sh bench                    env / kernel / replay benchmarks -> $OUT
#   bash tools/gpu_visit.sh start_train SECONDS ...  biped_jump, 4096 envs, in the background (setsid), time-boxed
#   bash tools/gpu_visit.sh watch SECONDS            follow the background job(s) for up to SECONDS, then pack
#   bash tools/gpu_visit.sh play                     play the newest biped_jump run -> $OUT/play.tgz
#   bash tools/gpu_visit.sh start_exp SECONDS ...    experiments.py in the background, per-run time budget
# Runs live under $ROOT (default /root/lt) so that repository syncs never touch them.
set -u
ROOT=${ROOT:-/root/lt}; mkdir -p "$ROOT"
export PYTHONUNBUFFERED=1
phase=${1:?phase}; shift || true
t0=$(date +%s)
el() { echo $(( $(date +%s) - t0 )); }
newest_run() { ls -td "$ROOT"/biped_jump/*_gpu* 2>/dev/null | head -1; }
pack() {
  local run; run=$(newest_run)
  if [ -n "$run" ]; then
    local tmp; tmp=$(mktemp -d); cp -r "$ROOT"/biped_jump "$tmp/"
    for d in "$tmp"/biped_jump/*/; do ls -v "$d"model_*.pt 2>/dev/null | head -n -1 | xargs -r rm; done
    tar czf "$OUT/runs.tgz" -C "$tmp" biped_jump; rm -rf "$tmp"
  fi
  [ -f "$ROOT/train.log" ] && gzip -c "$ROOT/train.log" > "$OUT/train_log.gz"
  if [ -d "$ROOT/exp" ]; then
    tar czf "$OUT/exp.tgz" --exclude='*.pt' -C "$ROOT" exp
    ls "$ROOT"/exp/logs/*/*/model_*.pt 2>/dev/null | wc -l | sed 's/^/[pack] exp checkpoints: /'
  fi
  [ -f "$ROOT/exp.log" ] && gzip -c "$ROOT/exp.log" > "$OUT/exp_log.gz"
  ls -la "$OUT"
}
progress() {
  [ -f "$ROOT/train.log" ] && grep -E "Learning iteration|Mean reward|Mean episode length|Steps per second|stopping|done in|Error" \
    "$ROOT/train.log" | tail -5
  [ -f "$ROOT/exp.log" ] && grep -E "^\[experiments\]|stopping|Error|Traceback" "$ROOT/exp.log" | tail -6
}
alive() { for f in "$ROOT"/*.pid; do [ -f "$f" ] && kill -0 "$(cat "$f")" 2>/dev/null && return 0; done; return 1; }
case "$phase" in
  bench)
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
    timeout ${BENCH_S:-200} python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs ${BENCH_ENVS:-4096 1024 16384} \
      --steps 30 --ppo_iters 1 --json "$OUT/bench_env.json" > "$OUT/bench_env.txt" 2>&1; echo "bench_env rc=$? t=$(el)s"
    grep -A8 "^device" "$OUT/bench_env.txt"; grep -E "Error|error" "$OUT/bench_env.txt" | tail -3
    timeout ${KERNEL_S:-40} python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384 \
      > "$OUT/bench_kernels.txt" 2>&1; echo "kernels rc=$? t=$(el)s"
    timeout ${REPLAY_S:-60} python legged_tendon/scripts/benchmark_replay.py --device cuda:0 > "$OUT/bench_replay.txt" 2>&1
    echo "replay rc=$? t=$(el)s"; tail -n 8 "$OUT/bench_replay.txt" ;;
  start_train)
    secs=${1:?seconds}; shift
    setsid nohup python legged_tendon/scripts/train.py --task biped_jump --num_envs ${TRAIN_ENVS:-4096} \
      --max_iterations 20000 --max_time_s "$secs" --run_name gpu --log_root "$ROOT" "$@" \
      > "$ROOT/train.log" 2>&1 < /dev/null &
    echo $! > "$ROOT/train.pid"; sleep 2; echo "[visit] training started (pid $(cat "$ROOT/train.pid"), ${secs} s)" ;;
  watch)
    secs=${1:?seconds}
    while [ "$(el)" -lt "$secs" ] && alive; do sleep 10; done
    progress; alive && echo "[visit] still running after $(el) s" || echo "[visit] background jobs finished"
    pack ;;
  play)
    run=$(newest_run)
    timeout ${PLAY_S:-120} python legged_tendon/scripts/play.py --task biped_jump --load_run "$(basename "$run")" --log_root "$ROOT" --num_envs 64 \
      --seconds 10 --no_usd --nominal --export_dir "$ROOT/exported" > "$OUT/play_stdout.txt" 2>&1; echo "play rc=$?"
    if [ "${PLAY_DR:-0}" = 1 ]; then
      timeout 120 python legged_tendon/scripts/play.py --task biped_jump --load_run "$(basename "$run")" --log_root "$ROOT" --num_envs 64 \
        --seconds 10 --no_usd --export_dir "$ROOT/exported_dr" > "$OUT/play_dr_stdout.txt" 2>&1; echo "play (DR) rc=$?"
    fi
    tar czf "$OUT/play.tgz" -C "$ROOT" $(cd "$ROOT" && ls -d exported*)
    grep -A14 "^metric" "$OUT/play_stdout.txt" ;;
  start_exp)
    secs=${1:?seconds}; shift
    setsid nohup python legged_tendon/scripts/experiments.py --device cuda:0 --out "$ROOT/exp" --max_time_s "$secs" "$@" \
      > "$ROOT/exp.log" 2>&1 < /dev/null &
    echo $! > "$ROOT/exp.pid"; sleep 2; echo "[visit] experiments started (pid $(cat "$ROOT/exp.pid"))" ;;
  pack) pack ;;
  *) echo "unknown phase $phase"; exit 2 ;;
esac
