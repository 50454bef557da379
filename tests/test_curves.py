"""Training-curve PNGs from tensorboard events, for rsl-rl-lib 5.x and 6.x tag names."""

from __future__ import annotations

from pathlib import Path

import pytest

from legged_tendon.rl import curves


def _write_events(run_dir: Path, tags: dict[str, list[float]]) -> None:
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(log_dir=str(run_dir))
    for tag, values in tags.items():
        for it, v in enumerate(values):
            w.add_scalar(tag, v, it)
    w.close()


@pytest.mark.parametrize("reward_tag,fps_tag", [("Training/mean_reward", "Performance/steps_per_second"),
                                               ("Train/mean_reward", "Perf/total_fps")])
def test_both_rsl_rl_tag_namings_are_read(tmp_path: Path, reward_tag: str, fps_tag: str) -> None:
    _write_events(tmp_path, {reward_tag: [-5.0, 1.0, 7.5], fps_tag: [100.0, 120.0, 130.0]})
    data = curves.read_scalars(tmp_path)
    assert curves.resolve_tag("Training/mean_reward", data) == reward_tag
    assert curves.resolve_tag("Performance/steps_per_second", data) == fps_tag
    assert curves.resolve_tag("Episode/rew_jump_height", data) is None
    assert data[reward_tag] == ([0, 1, 2], [-5.0, 1.0, 7.5])
    out = curves.plot_curves(tmp_path, tmp_path / "c.png")
    assert out.stat().st_size > 1000 and out.read_bytes()[:4] == b"\x89PNG"


def test_no_events_and_no_known_tags_fail_clearly(tmp_path: Path, capsys) -> None:
    assert curves.main([str(tmp_path)]) == 2
    assert "no tensorboard event files" in capsys.readouterr().err
    _write_events(tmp_path, {"Other/thing": [1.0]})
    with pytest.raises(ValueError, match="none of the tags"):
        curves.plot_curves(tmp_path, tmp_path / "c.png")


def test_several_runs_overlaid_and_a_missing_one_named(tmp_path: Path, capsys) -> None:
    a, b = tmp_path / "run_a", tmp_path / "run_b"
    _write_events(a, {"Training/mean_reward": [1.0, 2.0]})
    _write_events(b, {"Train/mean_reward": [0.5, 3.0], "Episode/rew_jump_height": [0.1, 0.2]})
    out = tmp_path / "both.png"
    assert curves.main([str(a), str(b), "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert curves.main([str(a), "--tags", "Episode/rew_jump_height", "--out", str(out)]) == 2
    assert "none of the tags Episode/rew_jump_height" in capsys.readouterr().err
    assert curves.main([str(a), str(tmp_path / "nope"), "--out", str(out)]) == 2
    assert "nope: no tensorboard event files" in capsys.readouterr().err


def test_runs_of_different_experiments_get_colours_and_labels(tmp_path: Path) -> None:
    runs = [tmp_path / "task_a" / "r1", tmp_path / "task_a" / "r2", tmp_path / "task_b" / "r1"]
    assert curves._styles(runs) == [("task_a/r1", "C0", "-"), ("task_a/r2", "C0", "--"), ("task_b/r1", "C1", "-")]
    assert curves._styles(runs[:2]) == [("r1", "C0", "-"), ("r2", "C0", "--")]
