"""Environment and training configs: resolution of every registered task, frozen namespaces, unknown
keys (in subclasses, overrides, reward/observation/noise term names), the baseline tasks as exact
diffs of biped_jump, and the PPO settings of the paper (Zhu et al. 2025, Sec. 2.4.3) in the
rsl-rl-lib 5.x runner layout.

Reward term names are checked before Newton is built; observation term names (groups,
``observations.scales``, ``observations.noise``) are checked once the env's buffers exist (a term's
width is measured by calling it), so those failing constructions build a small CPU world first."""

from __future__ import annotations

from typing import Any

import pytest

from legged_tendon.envs.base.config import Cfg, ConfigError, resolve
from legged_tendon.envs.base.legged_robot_config import LeggedRobotCfg, runner_dict
from legged_tendon.envs.biped_jump.config import BipedJumpCfg, BipedJumpCfgPPO
from legged_tendon.envs.registry import get_task, make_train_cfg, task_names

TASKS = ("biped_jump", "biped_jump_static", "biped_jump_direct")


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dict -> {"a.b.c": leaf}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def diff_keys(a: dict[str, Any], b: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    fa, fb = flatten(a), flatten(b)
    return {k: (fa.get(k), fb.get(k)) for k in sorted(set(fa) | set(fb)) if fa.get(k, "<missing>") != fb.get(k, "<missing>")}


# ---------------------------------------------------------------------------------------- registry
def test_registered_tasks():
    assert task_names() == sorted(TASKS)
    with pytest.raises(ConfigError, match="unknown task 'biped_jmp'"):
        get_task("biped_jmp")


@pytest.mark.parametrize("name", TASKS)
def test_every_task_resolves(name):
    task = get_task(name)
    cfg = resolve(task.env_cfg)
    assert isinstance(cfg, Cfg)
    assert cfg.env.num_envs == 4096
    assert cfg.sim.physics_dt == 0.005 and cfg.control.decimation == 4
    assert "dt" not in cfg.sim  # renamed: one name per time step
    assert cfg.jump.period == 0.9  # the task's extra section survives resolution
    train = make_train_cfg(name)
    assert train.runner.experiment_name == name


def test_overrides_are_applied_and_class_untouched():
    cfg = resolve(BipedJumpCfg, {"env.num_envs": 3, "rewards.scales.alive": 2.5, "jump.period": 0.7})
    assert (cfg.env.num_envs, cfg.rewards.scales.alive, cfg.jump.period) == (3, 2.5, 0.7)
    assert BipedJumpCfg.env.num_envs == 4096
    assert BipedJumpCfg.rewards.scales.alive == 1.0
    assert resolve(BipedJumpCfg).env.num_envs == 4096


# ---------------------------------------------------------------------------------------- frozen
def test_cfg_is_frozen():
    cfg = resolve(BipedJumpCfg)
    with pytest.raises(ConfigError, match="frozen.*env.num_envs"):
        cfg.env.num_envs = 3
    with pytest.raises(ConfigError, match="frozen"):
        cfg.new_section = 1
    assert cfg.env.num_envs == 4096
    # to_dict() is a mutable deep copy
    d = cfg.to_dict()
    d["env"]["num_envs"] = 1
    d["rewards"]["scales"]["alive"] = -1.0
    assert cfg.env.num_envs == 4096 and cfg.rewards.scales.alive == 1.0
    with pytest.raises(AttributeError, match="env.num_env"):
        _ = cfg.env.num_env


def test_train_cfg_lists_frozen_and_thawed():
    train = make_train_cfg("biped_jump")
    assert train.actor.hidden_dims == (256, 256, 128)
    d = train.to_dict()
    assert d["actor"]["hidden_dims"] == [256, 256, 128]
    d["actor"]["hidden_dims"].append(1)
    assert train.actor.hidden_dims == (256, 256, 128)


# ---------------------------------------------------------------------------------------- unknown keys
def test_unknown_key_in_subclass_is_named():
    class Typo(BipedJumpCfg):
        class env(BipedJumpCfg.env):
            num_env = 3

    with pytest.raises(ConfigError, match=r"'env\.num_env'"):
        resolve(Typo)

    class BaseTypo(LeggedRobotCfg):
        class env(LeggedRobotCfg.env):
            num_env = 3

    with pytest.raises(ConfigError, match=r"BaseTypo.*'env\.num_env'"):
        resolve(BaseTypo)


def test_unknown_nested_key_in_subclass_is_named():
    """A typo in a nested (closed) section is named with its full path. The env config's nested sections
    are all open (term names, checked at construction), so this uses the PPO config's distribution_cfg."""
    class Typo(BipedJumpCfgPPO):
        class actor(BipedJumpCfgPPO.actor):
            class distribution_cfg(BipedJumpCfgPPO.actor.distribution_cfg):
                init_stdd = 1.0

    with pytest.raises(ConfigError, match=r"'actor\.distribution_cfg\.init_stdd'"):
        resolve(Typo)


def test_removed_sections_are_unknown_in_subclasses():
    """The old ``normalization`` / ``noise`` sections are gone: a subclass still setting them fails."""
    class OldNorm(BipedJumpCfg):
        class normalization:
            clip_observations = 100.0

    with pytest.raises(ConfigError, match="'normalization'"):
        resolve(OldNorm)


def test_new_top_level_section_needs_extra_sections():
    class NoDecl(BipedJumpCfg):
        class terrain:
            roughness = 0.1

    with pytest.raises(ConfigError, match="'terrain'"):
        resolve(NoDecl)

    class Decl(BipedJumpCfg):
        extra_sections = ("jump", "terrain")

        class terrain:
            roughness = 0.1

    assert resolve(Decl).terrain.roughness == 0.1


def test_open_sections_accept_new_names():
    class More(BipedJumpCfg):
        class rewards(BipedJumpCfg.rewards):
            class scales(BipedJumpCfg.rewards.scales):
                dof_vel = -1e-4

    assert resolve(More).rewards.scales.dof_vel == -1e-4


@pytest.mark.parametrize("key, named", [("env.num_env", "'env.num_env'"), ("envs.num_envs", "'envs'"),
                                        ("rewards.base_height_targ", "'rewards.base_height_targ'"),
                                        ("seed_", "'seed_'"), ("sim.dt", "'sim.dt'"),
                                        ("normalization.clip_observations", "'normalization'"),
                                        ("noise.noise_scales.dof_pos", "'noise'"), ("plant.enabled", "'plant'")])
def test_unknown_override_key_raises(key, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        resolve(BipedJumpCfg, {key: 1})


def test_override_into_leaf_as_section_raises():
    with pytest.raises(ConfigError, match="env.num_envs"):
        resolve(BipedJumpCfg, {"env.num_envs.x": 1})


# ---------------------------------------------------------------------------------------- term names
def construct(overrides: dict[str, Any]):
    """Construct a 2-env biped_jump on the CPU (expected to fail in a term check)."""
    task = get_task("biped_jump")
    return task.env_class(resolve(task.env_cfg, {"env.num_envs": 2, **overrides}), device="cpu")


def test_reward_scale_without_method_fails_at_construction():
    with pytest.raises(ConfigError, match=r"_reward_air_time.*'air_time'"):
        construct({"rewards.scales.air_time": 1.0})


def test_reward_scale_without_method_fails_even_when_zero():
    with pytest.raises(ConfigError, match="'air_time'"):
        construct({"rewards.scales.air_time": 0.0})


@pytest.mark.parametrize("group", ["policy", "critic"])
def test_unknown_observation_term_fails(group):
    terms = tuple(resolve(BipedJumpCfg).observations[group]) + ("base_heigth",)
    with pytest.raises(ConfigError, match=rf"observations\.{group}.*'base_heigth'"):
        construct({f"observations.{group}": terms})


def test_observation_scales_and_noise_are_open_at_resolution():
    """Term names in observations.scales / observations.noise are not checked by resolve (open
    sections): the env checks them against its _obs_<name> methods at construction (below)."""
    cfg = resolve(BipedJumpCfg, {"observations.scales.dof_pos": 2.0, "observations.noise.base_heigth": 0.1})
    assert cfg.observations.scales.dof_pos == 2.0 and cfg.observations.noise.base_heigth == 0.1
    assert cfg.observations.scales.base_ang_vel == 0.25 and cfg.observations.noise.dof_vel == 1.5


@pytest.mark.parametrize("section, term", [("scales", "base_heigth"), ("noise", "dof_position")])
def test_unknown_term_in_scales_or_noise_fails_at_construction(section, term):
    with pytest.raises(ConfigError, match=rf"observations\.{section}.*'{term}'"):
        construct({f"observations.{section}.{term}": 0.01})


# ---------------------------------------------------------------------------------------- baselines
def test_static_task_differs_only_in_clip_mode():
    base = resolve(get_task("biped_jump").env_cfg).to_dict()
    static = resolve(get_task("biped_jump_static").env_cfg).to_dict()
    assert diff_keys(base, static) == {"actuator.clip_mode": (None, "static")}


def test_direct_task_differs_in_actuator_model_and_dr_flags():
    base = resolve(get_task("biped_jump").env_cfg).to_dict()
    direct = resolve(get_task("biped_jump_direct").env_cfg).to_dict()
    assert diff_keys(base, direct) == {
        "actuator.apply_motor_error": (True, False),
        "actuator.elastic": ("residual", "none"),
        "actuator.model": ("coupled", "direct"),
        "domain_rand.randomize_lambda": (True, False),
        "domain_rand.randomize_stiffness": (True, False),
    }


@pytest.mark.parametrize("name", ["biped_jump_static", "biped_jump_direct"])
def test_baseline_train_cfgs_differ_only_in_experiment_name(name):
    base = make_train_cfg("biped_jump").to_dict()
    other = make_train_cfg(name).to_dict()
    assert diff_keys(base, other) == {"runner.experiment_name": ("biped_jump", name)}


# ---------------------------------------------------------------------------------------- PPO
@pytest.mark.parametrize("name", TASKS)
def test_ppo_matches_paper(name):
    t = make_train_cfg(name)
    for net in (t.actor, t.critic):
        assert net.hidden_dims == (256, 256, 128)
        assert net.activation == "relu"
    assert t.algorithm.class_name == "PPO"
    assert t.algorithm.learning_rate == 3.0e-4
    assert t.algorithm.gamma == 0.99
    assert t.runner.max_iterations == 3000


def test_runner_dict_layout():
    t = make_train_cfg("biped_jump", {"seed": 7, "runner.run_name": "x"})
    d = runner_dict(t)
    assert d["obs_groups"] == {"actor": ["policy"], "critic": ["critic"]}
    assert d["actor"]["class_name"] == "MLPModel"
    assert d["actor"]["hidden_dims"] == [256, 256, 128]
    assert d["actor"]["distribution_cfg"] == {"class_name": "GaussianDistribution", "init_std": 0.5}
    assert d["critic"]["class_name"] == "MLPModel" and "distribution_cfg" not in d["critic"]
    assert d["algorithm"]["class_name"] == "PPO" and d["algorithm"]["learning_rate"] == 3.0e-4
    assert d["num_steps_per_env"] == 24 and d["save_interval"] == 50
    assert d["seed"] == 7 and d["run_name"] == "x"
    assert "max_iterations" not in d and "experiment_name" not in d  # the runner's learn() args, not cfg
    assert "runner" not in d
    # a fresh dict every call (rsl_rl mutates its cfg)
    d["actor"]["hidden_dims"].append(1)
    assert runner_dict(t)["actor"]["hidden_dims"] == [256, 256, 128]


# ----------------------------------------------------------------------------- value types and finiteness
@pytest.mark.parametrize("key, value, named", [
    ("control.decimation", 2.5, "expected an integer"),
    ("control.decimation", True, "expected an integer"),
    ("sim.physics_dt", "abc", "expected a number"),
    ("sim.physics_dt", float("nan"), "finite"),
    ("rewards.scales.jump_height", float("nan"), "finite"),
    ("rewards.scales.jump_height", None, "finite number"),
    ("rewards.scales.jump_height", "high", "finite number"),
    ("observations.add_noise", 1, "expected a bool"),
    ("observations.policy", "dof_pos", "expected a list"),
])
def test_bad_value_types_are_named(key, value, named):
    with pytest.raises(ConfigError, match=f"{key.replace('.', '[.]')}.*{named}"):
        resolve(LeggedRobotCfg, {key: value})


def test_tri_state_auto_option_takes_bools_and_strings():
    for v in (True, False, "auto"):
        assert resolve(LeggedRobotCfg, {"sim.compile_post_physics": v}).sim.compile_post_physics == v
    with pytest.raises(ConfigError, match="sim[.]compile_post_physics.*expected a string"):
        resolve(LeggedRobotCfg, {"sim.compile_post_physics": 1.5})


def test_integers_stay_integers_and_ints_become_floats():
    cfg = resolve(LeggedRobotCfg, {"control.decimation": 2.0, "sim.physics_dt": 1})
    assert cfg.control.decimation == 2 and type(cfg.control.decimation) is int
    assert cfg.sim.physics_dt == 1.0 and type(cfg.sim.physics_dt) is float


def test_bad_values_in_a_config_class_fail_at_resolution():
    class NanScale(LeggedRobotCfg):
        class rewards(LeggedRobotCfg.rewards):
            class scales(LeggedRobotCfg.rewards.scales):
                jump_height = float("nan")

    class NoneScale(LeggedRobotCfg):
        class rewards(LeggedRobotCfg.rewards):
            class scales(LeggedRobotCfg.rewards.scales):
                alive = None

    class FloatDecimation(LeggedRobotCfg):
        class control(LeggedRobotCfg.control):
            decimation = 2.5

    for cls, named in ((NanScale, "jump_height"), (NoneScale, "alive"), (FloatDecimation, "decimation")):
        with pytest.raises(ConfigError, match=named):
            resolve(cls)
