#!/usr/bin/env bash
# One GPU visit: env throughput and kernel benchmarks into $OUT (after the bundle is staged).
set -u
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384 --graph > "$OUT/bench_kernels.txt" 2>&1
echo "kernels rc=$?"; tail -n 30 "$OUT/bench_kernels.txt"
python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs ${BENCH_ENVS:-1024 4096 16384} --steps 50 \
  --ppo_iters 2 --json "$OUT/bench_env.json" > "$OUT/bench_env.txt" 2>&1
echo "env rc=$?"; grep -v "^\s*(\|MLP\|Linear\|ReLU\|Normal\|Distribution\|Actor\|Critic\|^)" "$OUT/bench_env.txt" | tail -n 12
