#!/usr/bin/env bash
# One GPU visit: train biped_jump with a wall-clock cap, evaluate, pack the run into $OUT.
# Run on the device machine after staging the offline bundle (see README "GPU machine").
set -u
TASK=${TASK:-biped_jump}; ENVS=${ENVS:-4096}; TRAIN_S=${TRAIN_S:-400}; TAG=${TAG:-gpu}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python -c "import warp, newton, rsl_rl, torch; print('warp', warp.__version__, 'newton', newton.__version__, 'torch', torch.__version__)"
T0=$(date +%s)
timeout "$TRAIN_S" python legged_tendon/scripts/train.py --task "$TASK" --num_envs "$ENVS" --max_iterations 5000 \
  --run_name "$TAG" > "$OUT/train_stdout.log" 2>&1
echo "train rc=$? wall=$(( $(date +%s) - T0 ))s"
RUN=$(ls -td logs/"$TASK"/*_"$TAG" | head -1)
grep -E "Learning iteration|Mean reward|Mean episode length|Steps per second|rew_height_tracking|Total steps" \
  "$OUT/train_stdout.log" | tail -18
python legged_tendon/scripts/play.py --task "$TASK" --load_run "$(basename "$RUN")" --num_envs 64 --seconds 10 \
  --no_usd --export_dir "$RUN/exported" > "$OUT/play_stdout.log" 2>&1; echo "play rc=$?"
grep -A14 "^metric" "$OUT/play_stdout.log"
ls -v "$RUN"/model_*.pt | head -n -2 | xargs -r rm
tar czf "$OUT/run_${TASK}_${TAG}.tgz" -C "$(dirname "$RUN")" "$(basename "$RUN")"
gzip -f "$OUT/train_stdout.log"
ls -la "$OUT"
