"""Training glue around rsl-rl-lib 5.x: runner with atomic checkpoints, run folders, exports."""
