#!/usr/bin/env bash
# One GPU call doing everything with hard time caps: train -> play -> env benchmark -> kernel benchmark.
set -u
TRAIN_S=${TRAIN_S:-270}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
T0=$(date +%s)
timeout "$TRAIN_S" python legged_tendon/scripts/train.py --task biped_jump --num_envs 4096 --max_iterations 5000 \
  --run_name gpu > "$OUT/train_stdout.log" 2>&1
echo "train rc=$? wall=$(( $(date +%s) - T0 ))s"
RUN=$(ls -td logs/biped_jump/*_gpu | head -1)
grep -E "Learning iteration|Mean reward|Mean episode length|Steps per second|Total steps" "$OUT/train_stdout.log" | tail -8
timeout 90 python legged_tendon/scripts/play.py --task biped_jump --load_run "$(basename "$RUN")" --num_envs 64 \
  --seconds 10 --no_usd --export_dir "$RUN/exported" > "$OUT/play_stdout.log" 2>&1; echo "play rc=$?"
grep -A13 "^metric" "$OUT/play_stdout.log"
ls -v "$RUN"/model_*.pt | head -n -2 | xargs -r rm
tar czf "$OUT/run_gpu.tgz" -C "$(dirname "$RUN")" "$(basename "$RUN")"
gzip -f "$OUT/train_stdout.log"
timeout ${BENCH_S:-110} python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs ${BENCH_ENVS:-1024 4096} \
  --steps 30 --ppo_iters 1 --json "$OUT/bench_env.json" > "$OUT/bench_env.txt" 2>&1; echo "bench rc=$?"
grep -A6 "^device" "$OUT/bench_env.txt"
timeout 40 python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384 > "$OUT/bench_kernels.txt" 2>&1
echo "kernels rc=$? total=$(( $(date +%s) - T0 ))s"; tail -n 14 "$OUT/bench_kernels.txt"
