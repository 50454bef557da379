#!/usr/bin/env bash
# Short GPU visit: env throughput benchmark then kernel benchmark, hard time caps.
set -u
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
T0=$(date +%s)
timeout ${BENCH_S:-170} python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs ${BENCH_ENVS:-4096 1024 16384} \
  --steps 30 --ppo_iters 1 --json "$OUT/bench_env.json" > "$OUT/bench_env.txt" 2>&1; echo "bench rc=$? t=$(( $(date +%s) - T0 ))s"
grep -A8 "^device" "$OUT/bench_env.txt"; grep "^\[bench\]\|Error\|error" "$OUT/bench_env.txt" | tail -5
timeout ${KERNEL_S:-40} python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384 > "$OUT/bench_kernels.txt" 2>&1
echo "kernels rc=$? total=$(( $(date +%s) - T0 ))s"; tail -n 16 "$OUT/bench_kernels.txt"
timeout ${REPLAY_S:-60} python legged_tendon/scripts/benchmark_replay.py --device cuda:0 > "$OUT/bench_replay.txt" 2>&1
echo "replay rc=$?"; tail -n 12 "$OUT/bench_replay.txt"
