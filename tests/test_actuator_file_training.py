"""Training on another actuator file: ``scripts/train.py --actuators plant_hidden_effects.toml``.

Three 1-iteration CPU runs of biped_jump with 4 envs and the same seed: two on the robot's own
actuators.toml (the control: a seeded run is repeatable, so any difference is the file's doing) and
one on the plant file. The plant run simulates the file's [[effects]], records the file in its
env_cfg.json, and its torques and its first PPO update differ from the control's; the control runs
are identical to each other.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from legged_tendon import ROBOTS_DIR
from legged_tendon.scripts import train as train_script

pytestmark = [pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning")]

PLANT_FILE = "plant_hidden_effects.toml"
# the [[effects]] of resources/robots/tendon_biped/plant_hidden_effects.toml, written out from the file
PLANT_EFFECTS = {"dead_zone", "coulomb_viscous", "tendon_stiffness", "delay"}
ARGV = ["--task", "biped_jump", "--num_envs", "4", "--max_iterations", "1", "--device", "cpu", "--seed", "3"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[Path, object]]:
    """name -> (run folder, the env it trained on)."""
    import legged_tendon.rl.train as train_mod

    envs = []

    class Recording(train_mod.Runner):
        def learn(self, *a, **k):
            super().learn(*a, **k)
            envs.append(self.env)

    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_mod, "Runner", Recording)
        for name, extra in (("base", []), ("base_again", []), ("plant", ["--actuators", PLANT_FILE])):
            root = tmp_path_factory.mktemp(name)
            assert train_script.main(ARGV + ["--run_name", name, "--log_root", str(root)] + extra) == 0
            (run_dir,) = (root / "biped_jump").iterdir()
            out[name] = (run_dir, envs[-1])
    assert len(envs) == 3
    return out


def _actor(run_dir: Path) -> dict:
    return torch.load(run_dir / "model_0.pt", weights_only=False, map_location="cpu")["actor_state_dict"]


def test_env_cfg_records_the_actuator_file(runs):
    for name, want in (("base", None), ("plant", PLANT_FILE)):
        env_cfg = json.loads((runs[name][0] / "env_cfg.json").read_text())
        assert env_cfg["actuator"]["file"] == want, name
    args = json.loads((runs["plant"][0] / "args.json").read_text())
    assert args["env_overrides"]["actuator.file"] == PLANT_FILE


def test_the_plant_run_simulates_the_files_effects(runs):
    base_env, plant_env = runs["base"][1], runs["plant"][1]
    assert plant_env.setup.actuator_file == (ROBOTS_DIR / "tendon_biped" / PLANT_FILE).resolve()
    assert base_env.setup.actuator_file == ROBOTS_DIR / "tendon_biped" / "actuators.toml"
    assert {i.name for i in plant_env.setup.spec.effects} == PLANT_EFFECTS
    assert base_env.setup.spec.effects == ()
    # same robot otherwise: the plant file's base is actuators.toml
    assert plant_env.setup.actuator_params.K == base_env.setup.actuator_params.K


def test_a_seeded_run_is_repeatable(runs):
    """The control: without it, 'the plant run differs' could be run-to-run noise."""
    a, b = runs["base"], runs["base_again"]
    wa, wb = _actor(a[0]), _actor(b[0])
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    for ch in ("tau_m", "tau_j"):
        assert torch.equal(a[1].act[ch], b[1].act[ch]), ch


def test_the_plant_run_differs(runs):
    base, plant = runs["base"], runs["plant"]
    for ch in ("tau_m", "tau_j"):
        assert (base[1].act[ch] - plant[1].act[ch]).abs().max() > 1e-3, ch
    wb, wp_ = _actor(base[0]), _actor(plant[0])
    assert any(not torch.equal(wb[k], wp_[k]) for k in wb), "the first PPO update did not see the plant"
