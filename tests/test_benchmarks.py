"""The three benchmark scripts run on the CPU at tiny sizes and print their tables (CI smoke; the
numbers themselves are not asserted beyond being finite and positive: timings belong in benchmarks)."""

from __future__ import annotations

import json
import math

import pytest

from legged_tendon.scripts import benchmark_env, benchmark_kernels, benchmark_replay

pytestmark = [pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning")]


def test_benchmark_env_cpu_table_and_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert benchmark_env.main(["--device", "cpu", "--envs", "4", "--steps", "2", "--ppo_iters", "1",
                               "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "raw phys/s" in captured.out and "PPO samp/s" in captured.out
    assert "fell" not in captured.err  # the raw-physics baseline must stand under its own PD
    (row,) = json.loads(out.read_text())
    assert row["envs"] == 4 and row["device"] == "cpu"
    for k in ("raw_s", "step_zero_s", "step_rand_s", "chain_s", "ppo_samples_s"):
        assert math.isfinite(row[k]) and row[k] > 0, k
    assert list(row["phases_s"]) == ["pre", "physics", "post", "outputs"]
    assert all(v > 0 for v in row["phases_s"].values())
    assert math.isnan(row["host_syncs_per_step"]) and math.isnan(row["gpu_mem_per_env_kb"])  # CUDA-only columns


def test_benchmark_env_keeps_partial_rows_and_skips_stages(capsys):
    seen = []
    row = benchmark_env.bench_size("biped_jump", 4, "cpu", 2, 1, effects_file="plant_hidden_effects.toml",
                                   skip=frozenset({"ppo"}), on_update=lambda r: seen.append(dict(r)))
    err = capsys.readouterr().err
    assert "4 envs: env built" in err and "effects of plant_hidden_effects.toml" in err and "PPO" not in err
    assert "raw_s" not in seen[0] and seen[0]["envs"] == 4  # the first update: only the build
    assert math.isfinite(seen[1]["step_rand_s"]) and "step_rand_effects_s" not in seen[1]  # headline before effects
    assert seen[-1] == row and row["effects_count"] > 0 and math.isnan(row["ppo_samples_s"])
    with pytest.raises(SystemExit) as exc:
        benchmark_env.main(["--device", "cpu", "--envs", "4", "--skip", "nope"])
    assert exc.value.code == 2 and "--skip" in capsys.readouterr().err


def test_benchmark_env_rejects_bad_sizes(capsys):
    with pytest.raises(SystemExit) as exc:
        benchmark_env.main(["--device", "cpu", "--envs", "0"])
    assert exc.value.code == 2 and "--envs" in capsys.readouterr().err


def test_benchmark_kernels_cpu(capsys):
    assert benchmark_kernels.main(["--device", "cpu", "--envs", "8", "--repeats", "1", "--min-block", "0.005"]) == 0
    text = capsys.readouterr().out
    for name in ("clip_and_penalty", "bound_metrics", "WarpChain.step"):
        assert name in text, name


def test_benchmark_replay_cpu(capsys):
    assert benchmark_replay.main(["--device", "cpu", "--samples", "150", "--candidates", "2", "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    for method in ("numpy_ref", "sysid_replay", "warp_chain (eager)", "warp_windows (W=6)", "newton (k=20)"):
        assert method in text, method
    rows = [ln.split() for ln in text.splitlines() if ln.startswith("warp_windows")]
    assert len(rows) == 2 and float(rows[0][-1]) < 1e-3  # the windowed replay agrees with numpy_ref


def test_benchmark_replay_rejects_short_logs(capsys):
    with pytest.raises(SystemExit) as exc:
        benchmark_replay.main(["--device", "cpu", "--samples", "60"])
    assert exc.value.code == 2 and "--samples" in capsys.readouterr().err


def test_time_to_jump_flags_checked_before_training(tmp_path, capsys):
    from legged_tendon.scripts import benchmark_time_to_jump as ttj

    with pytest.raises(SystemExit) as e:
        ttj.main(["--evaluate", str(tmp_path), "--no_eval", "--device", "cpu"])
    assert e.value.code == 2 and "--no_eval" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:  # a run without the training's launch time
        ttj.main(["--evaluate", str(tmp_path), "--device", "cpu"])
    assert e.value.code == 2 and "time_to_jump.json" in capsys.readouterr().err


def test_time_to_jump_checkpoints_in_iteration_order(tmp_path):
    from legged_tendon.scripts.benchmark_time_to_jump import checkpoints

    for it in (100, 20, 3):
        (tmp_path / f"model_{it}.pt").write_bytes(b"")
    (tmp_path / "model_best.pt").write_bytes(b"")  # not an iteration
    assert [it for it, _ in checkpoints(tmp_path)] == [3, 20, 100]
