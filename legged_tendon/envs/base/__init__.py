"""Base legged-robot environment (rsl-rl-lib 5.x VecEnv on Newton) and its config classes."""
