#!/usr/bin/env python
"""Mutation check: do the tests catch plausible bugs in the code they guard?

Each entry of ``MUTATIONS`` is one small, deliberate bug: a file, an exact snippet of its source, the
replacement, and the pytest node ids that must catch it (fast tests first: pytest runs with ``-x``,
so a mutant killed by the first test costs only that test). The script

1. snapshots the working tree (``git ls-files -co --exclude-standard``: tracked and untracked, not
   ignored) into a temporary folder and gives every worker its own copy of the snapshot; the
   repository itself is only read, never written, so an interrupted run (Ctrl-C, SIGTERM, a crash)
   cannot leave it mutated;
2. checks every snippet against the snapshot: it must occur exactly once in its file (a snippet not
   found means the code moved: the entry names the file and the snippet so the list can be updated),
   and every listed test function must exist;
3. runs a baseline (all listed tests on the unmutated copy; a mutant whose test already fails without
   the mutation is reported INVALID, not killed);
4. applies the mutations one at a time in the worker copies (restore in ``finally``, checked
   byte-identical to the snapshot before the next one), each running only its tests with
   ``python -m pytest -q -x -p no:cacheprovider <ids>`` (``PYTHONPATH`` = the copy), ``--jobs``
   mutants in parallel (default: 2, one per core);
5. prints a table (mutation, file, tests, killed/SURVIVED, the test that failed, seconds) and exits 1
   if a mutant survived, a snippet or test was not found, a run errored or timed out, or the baseline
   failed; 0 if every mutant was killed.

Usage::

    python tools/mutation_check.py                 # the whole list (a few minutes on 2 cores)
    python tools/mutation_check.py -k rewards      # entries whose name or group contains "rewards"
    python tools/mutation_check.py --check         # only check snippets and test ids (seconds)
    python tools/mutation_check.py --list          # print the list
    python tools/mutation_check.py --no-baseline   # skip the unmutated run (CI ran the tests just before)

Keep the list current: when code moves, ``--check`` names the entries whose snippet is gone.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutation:
    name: str
    group: str
    file: str  # relative to the repository root
    old: str  # exact snippet, must occur once in the file
    new: str
    tests: tuple[str, ...]  # pytest node ids (relative to the root), fastest first
    extended: bool = False  # run only with --all (its snippet is checked on every run)


# node-id prefixes
RH = "tests/test_rewards_by_hand.py::"
G = "tests/test_guards.py::"
ES = "tests/test_env_step.py::"
CH = "tests/test_chain.py::"
EP = "tests/test_env_actuator_path.py::"
TB = "tests/test_torque_bound.py::"
TR = "tests/test_transmission.py::"
EM = "tests/test_error_model.py::"
MV = "tests/test_measurements_validate.py::"

LR = "legged_tendon/envs/base/legged_robot.py"
RW = "legged_tendon/envs/base/rewards.py"
BJ = "legged_tendon/envs/biped_jump/biped_jump.py"
SETUP = "legged_tendon/envs/base/setup.py"
SPEC = "legged_tendon/actuator/spec.py"
WC = "legged_tendon/actuator/warp_chain.py"
CK = "legged_tendon/actuator/chain_kernel.py"
FN = "legged_tendon/kernels/funcs.py"
TBK = "legged_tendon/kernels/torque_bound.py"
TRK = "legged_tendon/kernels/transmission.py"
LEG = "legged_tendon/kernels/leg.py"
VAL = "legged_tendon/measurements/validate.py"


def m(name: str, group: str, file: str, old: str, new: str, *tests: str) -> Mutation:
    return Mutation(name, group, file, old, new, tuple(tests))


def mx(name: str, group: str, file: str, old: str, new: str, *tests: str) -> Mutation:
    """An extended entry: each costs an env build (~13 s on an idle core), so the default run leaves them
    out to stay within a few minutes; ``--all`` runs them too."""
    return Mutation(name, group, file, old, new, tuple(tests), extended=True)


MUTATIONS: list[Mutation] = [
    # ------------------------------------------------------------------ the audit's nine
    m("total_reward_sign", "audit rewards", LR,
      "self.rew_buf += r", "self.rew_buf -= r",
      RH + "test_total_reward_is_the_sum_of_scaled_terms"),
    m("jump_height_phase_mask_inverted", "audit rewards", BJ,
      "return gain * (~self.stance_mask).float()", "return gain * self.stance_mask.float()",
      RH + "test_jump_height_counts_only_in_flight"),
    m("feet_stance_contact_mask_inverted", "audit rewards", BJ,
      "return (~self.foot_contact).float().sum(1) * self.stance_mask.float()",
      "return self.foot_contact.float().sum(1) * self.stance_mask.float()",
      RH + "test_feet_stance_penalises_feet_off_the_ground_in_stance"),
    m("torque_limits_penalty_sign", "audit rewards", RW,
      "return self.act_penalty.sum(1)", "return -self.act_penalty.sum(1)",
      RH + "test_torque_limits_is_a_penalty", RH + "test_commands_over_the_soft_bound_reach_the_reward_as_a_penalty"),
    m("obs_nan_scrub_removed", "audit observations", LR,
      "out = torch.nan_to_num(torch.cat(terms, dim=1), nan=0.0, posinf=o.clip, neginf=-o.clip)",
      "out = torch.cat(terms, dim=1)",
      G + "test_observations_scrub_nan_and_clip_inf"),
    m("bad_state_counter_counts_every_termination", "audit resets", LR,
      "self.bad_state_count += self.bad_state_buf.sum()", "self.bad_state_count += self.terminated_buf.sum()",
      G + "test_bad_state_counter_counts_bad_states_only"),
    m("box_mapping_mode_ignored", "audit actuator", SPEC,
      'setv("mapping", p.box_mapping)', 'setv("mapping", "abs")',
      CH + "test_box_mapping_changes_the_motor_bound", EP + "test_inscribed_box_mapping_reaches_the_chain"),
    m("ankle_error_uses_knee_pulley_radius", "audit kernels", LEG,
      "de = K * (eu * r_m[u] * r_m[u] + ei * r_m[i] * r_m[i])",
      "de = K * (eu * r_m[u] * r_m[u] + ei * r_m[u] * r_m[u])",
      CH + "test_ankle_error_uses_its_own_pulley_radius", EP + "test_ankle_pulley_radius_comes_from_the_file"),
    m("bound_mode_override_ignored", "audit actuator", SETUP,
      "params = params.replace(bound_mode=cfg.actuator.bound_mode)", "params = params",
      EP + "test_bound_mode_override_reaches_the_chain"),
    # ------------------------------------------------------------------ rewards
    m("reward_scales_not_times_dt", "rewards", LR,
      "self.reward_scales[name] = float(scale) * self.control_dt", "self.reward_scales[name] = float(scale)",
      RH + "test_total_reward_is_the_sum_of_scaled_terms"),
    m("reward_nan_scrub_removed", "rewards", LR,
      'r = torch.nan_to_num(getattr(self, f"_reward_{name}")(), nan=0.0, posinf=0.0, neginf=0.0) * scale',
      'r = getattr(self, f"_reward_{name}")() * scale',
      RH + "test_non_finite_terms_are_scrubbed"),
    mx("only_positive_rewards_inverted", "rewards", LR,
      "if self.cfg.rewards.only_positive_rewards:", "if not self.cfg.rewards.only_positive_rewards:",
      RH + "test_total_reward_is_the_sum_of_scaled_terms"),
    m("episode_mean_over_all_envs", "rewards", LR,
      "count = self.finished_once.sum().clamp(min=1)", "count = self.num_envs",
      RH + "test_episode_sums_and_extras"),
    mx("episode_sums_not_cleared_at_reset", "rewards", LR,
      "self.episode_sums[name].masked_fill_(done, 0.0)", "self.episode_sums[name].masked_fill_(done & False, 0.0)",
      RH + "test_episode_sums_and_extras"),
    m("termination_reward_counts_time_outs", "rewards", RW,
      "return (self.terminated_buf & ~self.time_out_buf).float()", "return self.reset_buf.float()",
      RH + "test_term_by_hand", G + "test_time_out_at_the_rounded_up_episode_length"),
    mx("dof_pos_limits_lower_side_unclamped", "rewards", RW,
      "lo = (self.soft_dof_pos_limits[:, 0] - self.dof_pos).clamp(min=0.0)",
      "lo = (self.soft_dof_pos_limits[:, 0] - self.dof_pos)",
      RH + "test_term_by_hand"),
    mx("soft_dof_pos_limit_factor_ignored", "rewards", LR,
      "* 0.5 * self.cfg.rewards.soft_dof_pos_limit", "* 0.5",
      RH + "test_term_by_hand"),
    mx("dof_acc_not_divided_by_dt", "rewards", RW,
      "(((self.dof_vel - self.last_dof_vel) / self.dt) ** 2).sum(1)",
      "((self.dof_vel - self.last_dof_vel) ** 2).sum(1)",
      RH + "test_term_by_hand"),
    m("base_height_ignores_phase_target", "rewards", BJ,
      "return (self.base_pos[:, 2] - self.height_target) ** 2",
      "return (self.base_pos[:, 2] - self.base_init_height) ** 2",
      RH + "test_term_by_hand"),
    mx("jump_height_uncapped", "rewards", BJ,
      ".clamp(0.0, float(self.cfg.jump.apex_gain))", ".clamp(min=0.0)",
      RH + "test_term_by_hand"),
    mx("stance_phase_comparison_flipped", "rewards", BJ,
      "return self.phase < float(self.cfg.jump.stance_fraction)",
      "return self.phase > float(self.cfg.jump.stance_fraction)",
      RH + "test_scales_and_state_are_the_hand_worked_ones", RH + "test_term_by_hand"),
    mx("landing_impact_unclamped", "rewards", BJ,
      "(self.foot_force - float(self.cfg.jump.impact_force)).clamp(min=0.0).sum(1)",
      "(self.foot_force - float(self.cfg.jump.impact_force)).sum(1)",
      RH + "test_term_by_hand"),
    mx("torques_term_reads_the_command", "rewards", RW,
      'return (self.act["tau_j"] ** 2).sum(1)', 'return (self.act["tau_cmd"] ** 2).sum(1)',
      RH + "test_term_by_hand"),
    # ------------------------------------------------------------------ resets, terminations
    m("time_out_one_step_late", "resets", LR,
      "self.time_out_buf.copy_(self.episode_length_buf >= self.max_episode_length)",
      "self.time_out_buf.copy_(self.episode_length_buf > self.max_episode_length)",
      G + "test_time_out_at_the_rounded_up_episode_length"),
    mx("episode_length_rounded_down", "resets", LR,
      "int(math.ceil(cfg.env.episode_length_s / self.control_dt))", "int(cfg.env.episode_length_s / self.control_dt)",
      G + "test_time_out_at_the_rounded_up_episode_length"),
    mx("time_outs_do_not_reset", "resets", LR,
      "self.reset_buf.copy_(self.terminated_buf | self.time_out_buf)", "self.reset_buf.copy_(self.terminated_buf)",
      G + "test_time_out_at_the_rounded_up_episode_length"),
    m("negative_pitch_never_terminates", "resets", LR,
      "(self.pitch.abs() > a.terminate_tilt)", "(self.pitch > a.terminate_tilt)",
      G + "test_falls_terminate_for_either_sign_of_tilt_and_a_low_base"),
    mx("low_base_never_terminates", "resets", LR,
      "fell = (self.base_pos[:, 2] < a.terminate_base_height)", "fell = (self.base_pos[:, 2] < -1.0)",
      G + "test_falls_terminate_for_either_sign_of_tilt_and_a_low_base"),
    m("negative_joint_velocity_never_explodes", "resets", LR,
      "self.dof_vel.abs().amax(1) > a.max_joint_vel", "self.dof_vel.amax(1) > a.max_joint_vel",
      G + "test_bad_states_terminate"),
    mx("non_finite_qd_unchecked", "resets", LR,
      "finite = torch.isfinite(self.joint_q).all(1) & torch.isfinite(self.joint_qd).all(1)",
      "finite = torch.isfinite(self.joint_q).all(1)",
      G + "test_bad_states_terminate"),
    m("reset_writes_every_env", "resets", LR,
      "self.joint_q.copy_(torch.where(m, new_q, self.joint_q))", "self.joint_q.copy_(new_q)",
      G + "test_reset_writes_the_masked_envs_only"),
    # ------------------------------------------------------------------ observations
    m("obs_clip_removed", "observations", LR,
      "self._obs_out[group].copy_(out.clamp(-o.clip, o.clip))", "self._obs_out[group].copy_(out)",
      G + "test_observations_are_clipped"),
    m("obs_noise_on_the_critic_too", "observations", LR,
      'if group == "policy" and noisy and o.noise[name] > 0.0:', "if noisy and o.noise[name] > 0.0:",
      ES + "test_policy_observation_noise"),
    mx("obs_noise_level_ignored", "observations", LR,
      't = t + (o.noise[name] * o.noise_level) * self.pool.sym(f"noise_{name}")',
      't = t + o.noise[name] * self.pool.sym(f"noise_{name}")',
      ES + "test_observation_scale_and_noise_overrides_are_applied_by_term_name"),
    # ------------------------------------------------------------------ non-finite action guards
    m("env_nonfinite_actions_kept", "guards", LR,
      "torch.clamp(torch.where(bad, 0.0, self._actions_in), -clip, clip, out=self.actions)",
      "torch.clamp(self._actions_in, -clip, clip, out=self.actions)",
      G + "test_env_replaces_nonfinite_actions_by_zero_and_counts_env_steps"),
    mx("env_nonfinite_counted_per_entry", "guards", LR,
      "self.nonfinite_action_steps += bad_env.sum()", "self.nonfinite_action_steps += bad.sum()",
      G + "test_env_replaces_nonfinite_actions_by_zero_and_counts_env_steps"),
    m("action_stage_keeps_nonfinite", "guards", WC,
      "        if not wp.isfinite(a):\n            a = 0.0\n            bad += 1\n",
      "        if not wp.isfinite(a):\n            bad += 1\n",
      CH + "test_action_stage_zeroes_nonfinite_and_delays_per_env"),
    m("chain_p_target_keeps_nonfinite_action", "guards", CK,
      "            if not wp.isfinite(a):\n                a = 0.0\n            qt[i] = q_default",
      "            qt[i] = q_default",
      G + "test_chain_step_treats_nonfinite_actions_as_zero"),
    m("chain_t_command_keeps_nonfinite_action", "guards", CK,
      "                if not wp.isfinite(a):\n                    a = 0.0\n                t = a * action_scale[base + j]",
      "                t = a * action_scale[base + j]",
      G + "test_chain_step_treats_nonfinite_actions_as_zero"),
    m("nonfinite_motor_torque_applied", "guards", CK,
      "            x = u[j] * strength[env, base + j] * att\n            if not wp.isfinite(x):\n                x = 0.0\n",
      "            x = u[j] * strength[env, base + j] * att\n",
      G + "test_nonfinite_applied_motor_torque_is_zeroed"),
    m("nonfinite_joint_torque_applied", "guards", CK,
      "            x = tj[i]\n            if not wp.isfinite(x):\n                x = 0.0\n", "            x = tj[i]\n",
      G + "test_nonfinite_joint_torque_never_reaches_the_simulator"),
    # ------------------------------------------------------------------ kernels (others are editing these:
    # the bound / clip / penalty snippets are the likeliest to move, see docs/architecture.md)
    m("transmission_A_T_is_A", "kernels", TRK,
      "self.A_T = f32(np.swapaxes(stack, -1, -2))", "self.A_T = f32(stack)",
      TR + "test_kernel_matches_reference_random_batch"),
    m("error_e2_sign", "kernels", LEG,
      "e2[env, c] = qt - qc", "e2[env, c] = qc - qt",
      EM + "test_hand_computed_numbers", EM + "test_kernel_matches_reference_coupled"),
    m("error_motor_attenuation_dropped", "kernels", LEG,
      "d = de + lam[env, c] * tau_m[i]", "d = de",
      EM + "test_hand_computed_numbers", EM + "test_kernel_matches_reference_coupled"),
    mx("error_cascade_upstream_dropped", "kernels", LEG,
      "                ei = ei + eu\n", "",
      EM + "test_hand_computed_numbers", EM + "test_kernel_matches_reference_coupled"),
    m("bound_paper_k_not_squared", "kernels", FN,
      "hi = wp.min(p_limit * k * k / (wp.abs(qd) + eps), cap)", "hi = wp.min(p_limit * k / (wp.abs(qd) + eps), cap)",
      TB + "test_joint_bound_hand_computed", TB + "test_joint_bound_matches_reference"),
    m("bound_delta_always_signed", "kernels", FN,
      "    d = wp.abs(dtau)\n", "    d = dtau\n",
      TB + "test_joint_bound_hand_computed", TB + "test_joint_bound_matches_reference"),
    m("bound_empty_interval_not_collapsed", "kernels", FN,
      "    lo = lo + k * d\n    if lo > hi:\n        mid = 0.5 * (lo + hi)\n        lo = mid\n        hi = mid\n",
      "    lo = lo + k * d\n",
      TB + "test_bound_saturates_at_zero", TB + "test_joint_bound_matches_reference"),
    mx("static_bound_subtracts_error", "kernels", FN,
      "    if mode == BOUND_STATIC:\n        d = 0.0\n", "",
      TB + "test_joint_bound_hand_computed", TB + "test_joint_bound_matches_reference",
      CH + "test_static_clip_mode_uses_peak_only"),
    m("dc_motor_bound_symmetric", "kernels", FN,
      "lo = -cap * wp.min(1.0, 1.0 + r)", "lo = -hi",
      TB + "test_dc_motor_four_quadrant_audit_cases", CH + "test_dc_motor_clip_is_the_four_quadrant_line"),
    mx("motor_bound_peak_cap_dropped", "kernels", LEG,
      "    return wp.clamp(lo, -peak_m, peak_m), wp.clamp(hi, -peak_m, peak_m)", "    return lo, hi",
      TB + "test_motor_bound_hand_computed", TB + "test_motor_bound_matches_reference"),
    m("motor_bound_abs_ignores_the_lower_end", "kernels", LEG,
      "                hi += wp.max(x, y)\n                lo += wp.min(x, y)",
      "                hi += wp.abs(x)\n                lo -= wp.abs(x)",
      TB + "test_motor_bound_hand_computed", TB + "test_the_mappings_differ_on_intervals",
      TB + "test_motor_bound_matches_reference"),
    m("clip_one_sided", "kernels", FN,
      "return wp.clamp(finite_or_zero(t), lo, hi)", "return wp.min(finite_or_zero(t), hi)",
      TB + "test_clip_and_penalty_hand_computed", CH + "test_direct_model_clips_at_joint_peak_and_penalty_is_linear"),
    m("clip_nonfinite_command_not_zeroed", "kernels", FN,
      "return wp.clamp(finite_or_zero(t), lo, hi)", "return wp.clamp(t, lo, hi)",
      TB + "test_nonfinite_command_clips_to_zero_and_costs_the_width", CH + "test_nonfinite_inputs"),
    m("penalty_ignores_soft_factor", "kernels", FN,
      "return wp.max(wp.abs(t - c) - soft * h, 0.0)", "return wp.max(wp.abs(t - c) - h, 0.0)",
      TB + "test_clip_and_penalty_hand_computed", CH + "test_direct_model_clips_at_joint_peak_and_penalty_is_linear",
      RH + "test_commands_over_the_soft_bound_reach_the_reward_as_a_penalty"),
    mx("penalty_misses_commands_below_the_interval", "kernels", FN,
      "return wp.max(wp.abs(t - c) - soft * h, 0.0)", "return wp.max((t - c) - soft * h, 0.0)",
      TB + "test_clip_and_penalty_hand_computed", TB + "test_penalty_zero_inside_linear_outside"),
    m("chain_penalty_sign", "kernels", CK,
      "pen += soft_excess(tc[j], lo_m, hi_m, soft)", "pen -= soft_excess(tc[j], lo_m, hi_m, soft)",
      CH + "test_direct_model_clips_at_joint_peak_and_penalty_is_linear",
      RH + "test_commands_over_the_soft_bound_reach_the_reward_as_a_penalty"),
    mx("chain_clip_ignores_the_upper_end", "kernels", CK,
      "u[j] = clip_command(u[j], lo_m, hi_m)", "u[j] = clip_command(u[j], lo_m, 1.0e30)",
      CH + "test_direct_model_clips_at_joint_peak_and_penalty_is_linear", CH + "test_fused_chain_matches_reference"),
    m("chain_attenuation_sign", "kernels", CK,
      "att = 1.0 - lam[env, base + j]", "att = 1.0 + lam[env, base + j]",
      CH + "test_t_mode_applies_attenuated_motor_torques", CH + "test_fused_chain_matches_reference"),
    m("chain_reset_ignores_mask", "kernels", WC,
      "    if mask[env] == 0:\n        return\n", "",
      CH + "test_reset_zeroes_only_masked_rows"),
    mx("clip_kernel_ignores_the_lower_end", "kernels", TBK,
      "lo, hi = ordered(lower_end(bound_lo, bound, env, c, symmetric), bound[env, c])",
      "lo, hi = ordered(-bound[env, c], bound[env, c])",
      TB + "test_clip_and_penalty_hand_computed", TB + "test_clip_and_penalty_matches_reference"),
    mx("metrics_ignore_the_lower_end", "kernels", TBK,
      "over[env, c] = wp.where(bad or t > hi or t < lo, 1.0, 0.0)", "over[env, c] = wp.where(bad or t > hi, 1.0, 0.0)",
      TB + "test_bound_metrics"),
    # ------------------------------------------------------------------ log validation
    m("validate_duplicated_time_accepted", "validation", VAL,
      "bad = np.flatnonzero(dt <= 0)", "bad = np.flatnonzero(dt < 0)",
      MV + "test_duplicated_time"),
    m("validate_rate_tolerance_widened", "validation", VAL,
      "if off > RATE_TOL:", "if off > 4 * RATE_TOL:",
      MV + "test_rate_consistent_with_median_step"),
    m("validate_finite_check_skipped", "validation", VAL,
      "    _check_finite(log, src)\n", "",
      MV + "test_non_finite_first_index", MV + "test_non_finite_time_reported_before_other_channels"),
    m("validate_short_quaternions_accepted", "validation", VAL,
      "bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_NORM_TOL)", "bad = np.flatnonzero(norm - 1.0 > QUAT_NORM_TOL)",
      MV + "test_quaternion_norm"),
    m("validate_contact_in_between_accepted", "validation", VAL,
      "bad2 = (contact != 0.0) & (contact != 1.0)", "bad2 = (contact < 0.0) | (contact > 1.0)",
      MV + "test_contact_must_be_binary"),
    m("validate_negative_implausible_accepted", "validation", VAL,
      "over = np.abs(arr) > spec.max_abs", "over = arr > spec.max_abs",
      MV + "test_degrees_instead_of_radians", MV + "test_velocity_too_large"),
    # ------------------------------------------------------------------ this round: GPU check, workbench on real logs
    m("check_step_not_deterministic", "gpu check", "legged_tendon/scripts/check_step.py",
      '"sim.deterministic": deterministic,', '"sim.deterministic": False,',
      "tests/test_determinism.py::test_check_step_runs_both_envs_deterministic_by_default"),
    m("deterministic_not_passed_to_solver", "gpu check", "legged_tendon/sim/world.py",
      "deterministic=wp.DeterministicMode.RUN_TO_RUN if s.deterministic else None)", "deterministic=None)",
      "tests/test_determinism.py::test_sim_deterministic_reaches_the_mujoco_warp_model"),
    m("bounds_not_clipped_after_scaling", "workbench", "legged_tendon/sysid/problem.py",
      "return np.clip(self.null + np.asarray(x) * self.scale, self.theta_lo, self.theta_hi)",
      "return self.null + np.asarray(x) * self.scale",
      "tests/test_sysid_bounds.py::test_the_bounds_survive_the_scaling"),
    m("tie_without_overlap_test", "workbench", "legged_tendon/sysid/workflow.py",
      "if not _variants(p[2], best[2]) and _competing(p[2], best[2])\n",
      "if not _variants(p[2], best[2])\n",
      "tests/test_sysid_complementary.py::test_two_equal_encoder_offsets_are_both_added"),
    m("gap_samples_kept", "workbench", "legged_tendon/sysid/data.py",
      "cut = _around(gaps, gaps, before, after, T)", "cut = np.zeros(T, dtype=bool)",
      "tests/test_gaps.py::test_samples_around_a_gap_are_left_out_and_the_log_says_so"),
    m("gap_after_newton_window_kept", "workbench", "legged_tendon/sysid/newton/backend.py",
      "gap_count = gaps_before(log.time, log.rate_hz) + np.cumsum(dropped)", "gap_count = np.cumsum(dropped)",
      "tests/test_sysid_newton.py::test_predictions_after_a_gap_inside_their_window_are_dropped"),
    m("dropout_after_newton_window_kept", "workbench", "legged_tendon/sysid/newton/backend.py",
      "gap_count = gaps_before(log.time, log.rate_hz) + np.cumsum(dropped)",
      "gap_count = gaps_before(log.time, log.rate_hz)",
      "tests/test_sysid_newton.py::test_predictions_across_a_dropout_are_dropped"),
    m("dropout_samples_kept", "workbench", "legged_tendon/sysid/data.py",
      "cut = _around(rows, rows + 1, before, after, T)", "cut = np.zeros(T, dtype=bool)",
      "tests/test_dropouts.py::test_samples_around_a_dropout_are_left_out_and_the_rest_replays_as_before"),
    m("dropout_filled_with_zero", "workbench", "legged_tendon/measurements/dropouts.py",
      "arr[~good, j] = np.interp(t[~good], t[good], arr[good, j])", "arr[~good, j] = 0.0",
      "tests/test_dropouts.py::test_non_finite_values_are_interpolated_in_time_per_column"),
    m("joint_columns_by_position", "workbench", "legged_tendon/measurements/joint_order.py",
      "chans[name] = arr[:, idx] if per_joint else arr", "chans[name] = arr",
      "tests/test_joint_order.py::test_columns_are_permuted_by_name_into_the_robot_order",
      "tests/test_joint_order.py::test_the_replay_of_a_reordered_log_is_the_replay_of_the_original"),
    m("repeated_sample_kept", "workbench", "legged_tendon/measurements/repeats.py",
      "keep = np.r_[True, ~same]", "keep = np.r_[True, ~same | True]",
      "tests/test_dropouts.py::test_a_sample_written_twice_is_left_out_once_and_said"),
    m("spike_kept", "workbench", "legged_tendon/measurements/spikes.py",
      "return np.where(mask, np.nan, x), (float(x[i]), when, int(mask.sum()))",
      "return x, (float(x[i]), when, int(mask.sum()))",
      "tests/test_spikes.py::test_blank_spikes_sets_nan_only_there_and_says_where"),
    m("decaying_jump_taken_for_a_spike", "workbench", "legged_tendon/measurements/spikes.py",
      "if b - a > h or abs(after - before) > RETURN_SHARE * dev or dev < STEEP * slope:", "if False:",
      "tests/test_spikes.py::test_a_jump_that_decays_is_signal_not_a_glitch"),
    m("encoder_wrap_kept", "workbench", "legged_tendon/measurements/spikes.py",
      "out[good] = un", "out[good] = fin",
      "tests/test_spikes.py::test_a_single_turn_encoder_is_unwrapped_and_a_multi_turn_one_is_not"),
    m("namespaced_typo_taken_by_position", "workbench", "legged_tendon/measurements/joint_order.py",
      "if len(set(matched)) < len(matched) or (unmatched and (strict or not _whole_legs(matched, index, joints_per_leg))):",
      "if False:",
      "tests/test_joint_order.py::test_a_namespace_in_front_of_the_names_is_matched_by_the_ending"),
    m("dead_torque_channel_fitted", "workbench", "legged_tendon/sysid/log_checks.py",
      "return name in log and bool(np.all(dead_columns(log, name)))", "return False",
      "tests/test_log_checks.py::test_dead_channels_are_named_and_a_dead_torque_channel_is_left_out"),
    m("one_dead_torque_column_fitted", "workbench", "legged_tendon/sysid/model.py",
      "(s > 1e-9 * scale) & ~out_", "(s > 1e-9 * scale)",
      "tests/test_log_checks.py::test_one_dead_torque_column_is_left_out_of_the_fit_and_of_the_all_row"),
    m("joint_torque_sign_flip_not_warned", "workbench", "legged_tendon/sysid/log_checks.py",
      "flipped = [(j, v) for j, v, _ in ratios if v < -0.5]", "flipped = [(j, v) for j, v, _ in ratios if v < -5.0]",
      "tests/test_log_checks.py::test_a_joint_torque_sensor_mounted_the_other_way_round_is_named"),
    m("flipped_torque_column_fitted", "workbench", "legged_tendon/sysid/log_checks.py",
      "if row[1] < -0.5]] = True", "if row[1] < -5.0]] = True",
      "tests/test_log_checks.py::test_a_joint_torque_sensor_mounted_the_other_way_round_is_named"),
    m("flipped_motor_blamed_on_the_joint_sensor", "workbench", "legged_tendon/sysid/log_checks.py",
      "tm[:, j] = cmd[:, j]", "pass",
      "tests/test_log_checks.py::test_a_joint_torque_sensor_mounted_the_other_way_round_is_named"),
    m("robust_fit_intervals_from_the_rss", "workbench", "legged_tendon/sysid/refit.py",
      "    psi, w = loss_weights(r, loss)\n    H = J.T @ (J * w[:, None])", "    psi, w = r, np.ones_like(r)\n    H = J.T @ J",
      "tests/test_sysid_refit.py::test_robust_loss_resists_outliers"),
    m("extra_log_columns_refused", "workbench", "legged_tendon/sysid/report.py",
      "    log, unknown = drop_unknown_channels(log)\n", "    unknown = []\n",
      "tests/test_column_map.py::test_a_schema_csv_with_the_robots_own_extra_columns_is_read_without_them"),
    m("findings_below_the_rounding_noise_counted", "workbench", "legged_tendon/sysid/residual_analysis.py",
      "(findings if rows[0].amplitude >= floor else below).append(rows[0])", "findings.append(rows[0])",
      "tests/test_residual_analysis.py::test_structure_below_the_sensors_rounding_noise_is_not_counted"),
    m("quantum_from_the_smallest_gap", "workbench", "legged_tendon/sysid/resolution.py",
      "    for g in gaps[::-1]:", "    for g in gaps[:1]:",
      "tests/test_resolution.py::test_the_step_of_a_lattice_is_found"),
    m("device_cost_counts_burn_in", "workbench", "legged_tendon/sysid/warp_replay.py",
      "    if k >= 0 and k < owned[w]:", "    if k < owned[w]:",
      "tests/test_warp_replay.py::test_the_device_cost_is_the_weighted_error_of_the_replay"),
    m("tie_judged_on_the_whole_log", "workbench", "legged_tendon/sysid/workflow.py",
      "\n                    and _equal_on_their_columns(best, p)), None)", "), None)",
      "tests/test_workbench_verdicts.py::test_candidates_are_told_apart_on_their_own_columns"),
    m("tied_columns_tried_again", "workbench", "legged_tendon/sysid/workflow.py",
      "sig = [c for c in diag.significant if not set_aside.intersection(c.columns)]", "sig = list(diag.significant)",
      "tests/test_workbench_verdicts.py::test_a_tie_on_one_joint_is_set_aside_and_the_loop_goes_on"),
    m("tie_stops_the_loop", "workbench", "legged_tendon/sysid/workflow.py",
      "            if not rest:\n                continue", "            break",
      "tests/test_workbench_verdicts.py::test_a_tie_on_one_joint_is_set_aside_and_the_loop_goes_on"),
    m("runs_joined_without_a_pause", "workbench", "legged_tendon/measurements/concat.py",
      "t_next = float(times[-1][-1]) + float(pause_s)", "t_next = float(times[-1][-1]) + 1.0 / r.rate_hz",
      "tests/test_concat.py::test_the_step_between_runs_is_left_out_like_a_gap"),
    m("column_map_scale_ignored", "workbench", "legged_tendon/measurements/column_map.py",
      "chans[name] = arr * scale[None, :] + offset[None, :]", "chans[name] = arr",
      "tests/test_column_map.py::test_the_mapped_csv_reads_back_the_log"),
    m("windowed_replay_without_burn_in", "workbench", "legged_tendon/sysid/warp_replay.py",
      "start = np.maximum(own - burn_in, 0)", "start = own",
      "tests/test_warp_replay.py::test_burn_in_rebuilds_an_effects_memory"),
    mx("delay_fitted_from_its_gradient", "workbench", "legged_tendon/actuator/effects/command.py",
       'screen = "profile"\n    profile_param = "d"', 'screen = "score"',
       "tests/test_workbench_verdicts.py::test_a_command_delay_is_a_delay_not_a_motor_lag"),
    mx("no_every_motor_candidate", "workbench", "legged_tendon/sysid/workflow.py",
       "if every is not None:", "if False:",
       "tests/test_workbench_verdicts.py::test_a_latency_of_every_motor_is_fitted_on_every_motor"),
    m("cogging_seen_by_the_current_sensor", "workbench", "legged_tendon/actuator/effects/motor.py",
      "current_sensed = False  # a torque of the magnets at the shaft, not a current", "current_sensed = True",
      "tests/test_actuator_backends.py::test_an_effect_the_current_does_not_carry_is_not_in_the_current_sensor_output"),
    m("shaft_effects_before_the_current_output", "workbench", "legged_tendon/actuator/numpy_chain.py",
      "sig.tau_m_meas = sig.u * gain", "sig.tau_m_meas = None",
      "tests/test_actuator_backends.py::test_an_effect_the_current_does_not_carry_is_not_in_the_current_sensor_output"),
    m("unit_warning_on_a_poor_fit", "workbench", "legged_tendon/sysid/log_checks.py",
      "and r2 >= UNIT_FIT_R2", "",
      "tests/test_log_checks.py::test_a_coupled_motors_cogging_is_no_unit_slip"),
    mx("every_motor_members_not_pruned", "workbench", "legged_tendon/sysid/workflow.py",
       "at_null(fit, i, names) or not _beyond_null(fit, i, names, len(group))", "at_null(fit, i, names)",
       "tests/test_workbench_verdicts.py::test_every_motor_keeps_only_the_motors_that_have_the_effect"),
    m("drift_rival_not_named", "workbench", "legged_tendon/sysid/residual_analysis.py",
      "rows[0] = replace(rows[0], rivals=_rivals(rows))", "pass",
      "tests/test_residual_analysis.py::test_a_drift_under_steady_excitation_names_time_and_heat_with_what_separates_them"),
    m("torque_sign_flip_not_warned", "workbench", "legged_tendon/sysid/log_checks.py",
      "flipped = [(j, v) for j, v, _ in slopes if v < -0.5]", "flipped = [(j, v) for j, v, _ in slopes if v < -5.0]",
      "tests/test_log_warnings.py::test_a_flipped_torque_sign_is_named"),
    m("current_in_amps_not_warned", "workbench", "legged_tendon/sysid/log_checks.py",
      "(r2 >= UNIT_FIT_R2 and slope > 1.5)", "False",
      "tests/test_log_warnings.py::test_a_current_in_amps_is_named"),
    m("unmodelled_joint_columns_not_left_out", "workbench", "legged_tendon/measurements/joint_order.py",
      "if strict or not _whole_legs([names[k] for k in kept], index, joints_per_leg):", "if True:",
      "tests/test_joint_order.py::test_columns_of_joints_the_robot_does_not_model_are_left_out"),
    m("velocity_unit_factor_not_named", "workbench", "legged_tendon/sysid/velocity_checks.py",
      "if abs(slope - factor) < 0.2 * factor and r2 >= UNIT_R2:", "if False:",
      "tests/test_velocity_checks.py::test_qd_in_another_unit_is_named_for_every_joint"),
    m("pd_joint_space_without_the_transmission", "workbench", "legged_tendon/sysid/pd_command.py",
      "tau = joint_to_motor_torque(tau, A, num_legs)", "tau = tau",
      "tests/test_pd_command.py::test_the_pd_law_gives_the_logged_command_back"),
    m("pd_damping_sign", "workbench", "legged_tendon/sysid/pd_command.py",
      "tau = kp * (log[target] - log[pos]) - kd * rate", "tau = kp * (log[target] - log[pos]) + kd * rate",
      "tests/test_pd_command.py::test_the_pd_law_gives_the_logged_command_back"),
    m("motor_only_q_through_the_forward_map", "workbench", "legged_tendon/sysid/one_side.py",
      'fill["q"] = motor_to_joint_pos(log["m_pos"], A, num_legs)', 'fill["q"] = joint_to_motor_pos(log["m_pos"], A, num_legs)',
      "tests/test_one_side.py::test_motor_only_log_gets_q_and_qd_through_the_transmission"),
    m("enc_err_compared_on_a_derived_side", "workbench", "legged_tendon/sysid/data.py",
      'and not derived & {"q", "m_pos"} else []', "else []",
      "tests/test_one_side.py::test_one_side_replay_drops_enc_err_and_warns"),
]


# ---------------------------------------------------------------------------------------- checks
def snippet_problem(mut: Mutation, root: Path) -> str | None:
    """Why ``mut`` cannot be applied to the tree at ``root`` (None: it can)."""
    path = root / mut.file
    if not path.is_file():
        return f"file {mut.file} not found"
    if mut.old == mut.new:
        return "replacement equals the snippet"
    n = path.read_text().count(mut.old)
    first = mut.old.strip().splitlines()[0] if mut.old.strip() else mut.old
    if n == 0:
        return f"snippet not found in {mut.file} (the code moved: update the entry): {first!r}"
    if n > 1:
        return f"snippet occurs {n} times in {mut.file} (make it unique): {first!r}"
    return None


def test_problem(node: str, root: Path) -> str | None:
    """Why the node id ``path::function[...]`` does not name a test function at ``root`` (None: it does)."""
    path, _, rest = node.partition("::")
    if not (root / path).is_file():
        return f"test file {path} not found"
    func = re.split(r"[\[:]", rest)[0] if rest else ""
    if func and not re.search(rf"^\s*def {re.escape(func)}\(", (root / path).read_text(), re.MULTILINE):
        return f"test {func} not found in {path}"
    return None


# ---------------------------------------------------------------------------------------- tree copies
def tree_files(root: Path) -> list[str]:
    """Tracked and untracked (not ignored) files of the working tree, relative paths."""
    try:
        out = subprocess.run(["git", "-C", str(root), "ls-files", "-co", "--exclude-standard", "-z"],
                             check=True, capture_output=True).stdout.decode()
        return [p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", ".venv", "logs", "__pycache__", ".pytest_cache", "build"}
        files = []
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = [d for d in dirnames if d not in skip and not d.endswith(".egg-info")]
            files += [os.path.relpath(os.path.join(dirpath, f), root) for f in filenames]
        return files


def snapshot(root: Path, dest: Path) -> None:
    """Copy the working tree's files (symlinks as symlinks) into ``dest``."""
    for rel in tree_files(root):
        src, dst = root / rel, dest / rel
        if not src.is_symlink() and not src.is_file():
            continue  # deleted but still tracked
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)


def drop_pyc(path: Path) -> None:
    try:
        os.remove(importlib.util.cache_from_source(str(path)))
    except OSError:
        pass


# ---------------------------------------------------------------------------------------- runs
@dataclass
class Result:
    index: int
    status: str  # killed | SURVIVED | ERROR | TIMEOUT | INVALID | NOT FOUND | baseline ok | BASELINE FAILED
    seconds: float = 0.0
    failed: str = ""  # the test that failed (killed), or a reason
    output: str = ""


class Runner:
    def __init__(self, jobs: int, timeout: float):
        self.jobs, self.timeout = jobs, timeout
        self.procs: set[subprocess.Popen] = set()
        self.lock = threading.Lock()
        self.stop = threading.Event()

    def env(self, copy: Path) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env.setdefault("GIT_PYTHON_REFRESH", "quiet")
        env.setdefault("MUJOCO_GL", "disable")
        if self.jobs > 1:  # one thread per pytest process: the workers share the cores
            for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
                env.setdefault(k, "1")
        return env

    def pytest(self, copy: Path, tests: tuple[str, ...], stop_first: bool = True) -> tuple[int | None, str, float]:
        """(exit code or None on time-out, output, seconds)."""
        cmd = [sys.executable, "-m", "pytest", "-q", *(["-x"] if stop_first else []), "-p", "no:cacheprovider", *tests]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=copy, env=self.env(copy), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)
        with self.lock:
            self.procs.add(proc)
        try:
            out, _ = proc.communicate(timeout=self.timeout)
            return proc.returncode, out, time.monotonic() - t0
        except subprocess.TimeoutExpired:
            self.kill(proc)
            out, _ = proc.communicate()
            return None, out, time.monotonic() - t0
        finally:
            with self.lock:
                self.procs.discard(proc)

    @staticmethod
    def kill(proc: subprocess.Popen) -> None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the pytest process and anything it started
        except (ProcessLookupError, PermissionError):
            pass

    def kill_all(self) -> None:
        self.stop.set()
        with self.lock:
            for p in list(self.procs):
                self.kill(p)


def first_failure(out: str) -> str:
    for line in out.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            return line.split(" ", 1)[1].split(" - ")[0].strip()
    return ""


def failing_nodes(out: str) -> set[str]:
    return {line.split(" ", 1)[1].split(" - ")[0].strip() for line in out.splitlines()
            if line.startswith(("FAILED ", "ERROR "))}


def run_mutant(runner: Runner, copy: Path, index: int, mut: Mutation) -> Result:
    """Apply ``mut`` in ``copy``, run its tests, restore the file (checked byte-identical)."""
    path = copy / mut.file
    original = path.read_bytes()
    st = path.stat()
    try:
        path.write_bytes(original.replace(mut.old.encode(), mut.new.encode(), 1))
        # a distinct mtime per mutant and no stale bytecode: the mutant is what gets imported
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + (index + 1) * 1_000_000_000))
        drop_pyc(path)
        rc, out, secs = runner.pytest(copy, mut.tests)
    finally:
        path.write_bytes(original)
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
        drop_pyc(path)
        if path.read_bytes() != original:
            raise RuntimeError(f"{path}: not restored byte-identical after mutation {mut.name}")
    if rc is None:
        return Result(index, "TIMEOUT", secs, f"> {runner.timeout:g} s", out)
    if rc == 0:
        return Result(index, "SURVIVED", secs, "", out)
    if rc == 1:
        return Result(index, "killed", secs, first_failure(out), out)
    if rc < 0:  # a signal: the mutant crashed the interpreter (e.g. a Warp kernel out of bounds)
        return Result(index, "killed", secs, f"crashed (signal {-rc})", out)
    why = {2: "interrupted / collection error", 3: "pytest internal error", 4: "usage error / node id not found",
           5: "no tests collected"}.get(rc, f"exit {rc}")
    return Result(index, "ERROR", secs, why, out)


# ---------------------------------------------------------------------------------------- main
def short(node: str) -> str:
    path, _, func = node.partition("::")
    return f"{Path(path).stem.removeprefix('test_')}::{func}"


def print_table(muts: list[Mutation], results: dict[int, Result]) -> None:
    w = max(len(mu.name) for mu in muts)
    fw = max(len(mu.file.removeprefix("legged_tendon/")) for mu in muts)
    print(f"\n{'#':>3}  {'mutation':<{w}}  {'file':<{fw}}  {'tests':>5}  {'result':<9}  {'s':>6}  caught by / why")
    print("-" * (w + fw + 60))
    for i, mu in enumerate(muts):
        r = results.get(i)
        status, secs, why = (r.status, f"{r.seconds:6.1f}", short(r.failed) if "::" in r.failed else r.failed) \
            if r else ("not run", "", "")
        print(f"{i + 1:>3}  {mu.name:<{w}}  {mu.file.removeprefix('legged_tendon/'):<{fw}}  {len(mu.tests):>5}  "
              f"{status:<9}  {secs:>6}  {why}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-j", "--jobs", type=int, default=min(2, os.cpu_count() or 1), help="mutants run in parallel")
    ap.add_argument("-k", dest="pattern", default="", help="only entries whose name or group contains this")
    ap.add_argument("--all", action="store_true", help="also the extended entries (about twice as long)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per pytest run (default 600)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the run of the listed tests without mutation")
    ap.add_argument("--check", action="store_true", help="only check that every snippet and test exists")
    ap.add_argument("--list", action="store_true", help="print the mutations and exit")
    ap.add_argument("-v", "--verbose", action="store_true", help="print the pytest output of every run")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    selected = [mu for mu in MUTATIONS if args.pattern in mu.name or args.pattern in mu.group]
    if not selected:
        ap.error(f"no mutation matches -k {args.pattern!r}")
    muts = [mu for mu in selected if args.all or args.check or args.list or not mu.extended]
    skipped = [mu for mu in selected if mu not in muts]  # extended entries: snippets checked, not run
    names = [mu.name for mu in MUTATIONS]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        print(f"mutation_check: duplicate names {sorted(dup)}", file=sys.stderr)
        return 1
    if args.list:
        for i, mu in enumerate(muts):
            ext = ", extended" if mu.extended else ""
            print(f"{i + 1:>3} {mu.name} [{mu.group}{ext}] {mu.file}\n      - {mu.old!r}\n      + {mu.new!r}")
            for t in mu.tests:
                print(f"      test {t}")
        return 0

    t_start = time.monotonic()
    tmp = Path(tempfile.mkdtemp(prefix="mutation_check_"))
    runner = Runner(args.jobs, args.timeout)
    results: dict[int, Result] = {}
    baseline: Result | None = None
    interrupted = False
    stale: list[tuple[Mutation, str]] = []
    old_term = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        base = tmp / "snapshot"
        snapshot(ROOT, base)
        problems: dict[int, str] = {}
        for i, mu in enumerate(muts):
            why = snippet_problem(mu, base) or next(filter(None, (test_problem(t, base) for t in mu.tests)), None)
            if why:
                problems[i] = why
                results[i] = Result(i, "NOT FOUND", 0.0, why)
        stale = [(mu, why) for mu in skipped
                 if (why := snippet_problem(mu, base) or next(filter(None, (test_problem(t, base) for t in mu.tests)),
                                                              None))]
        print(f"mutation_check: {len(muts)} mutations to run ({len(skipped)} extended ones left out: --all), "
              f"{len(problems) + len(stale)} not applicable; snapshot of {ROOT} in {tmp}")
        for i, why in problems.items():
            print(f"  NOT FOUND  {muts[i].name}: {why}")
        for mu, why in stale:
            print(f"  NOT FOUND  {mu.name} (extended): {why}")
        if args.check:
            print("mutation_check: snippets and tests " + ("all found" if not problems else "NOT all found"))
            return 1 if problems or stale else 0

        # the copy is what the runs import
        probe = subprocess.run([sys.executable, "-c", "import legged_tendon; print(legged_tendon.__file__)"],
                               cwd=base, env=runner.env(base), capture_output=True, text=True, check=False)
        if not probe.stdout.strip().startswith(str(base)):
            print(f"mutation_check: legged_tendon is not imported from the copy ({probe.stdout.strip()!r} "
                  f"{probe.stderr.strip()[-300:]})", file=sys.stderr)
            return 1

        jobs: queue.Queue = queue.Queue()
        if not args.no_baseline:
            jobs.put(("baseline", -1))
        for i in range(len(muts)):
            if i not in problems:
                jobs.put(("mutant", i))
        done: queue.Queue = queue.Queue()
        union = tuple(dict.fromkeys(t for i, mu in enumerate(muts) if i not in problems for t in mu.tests))

        def worker(k: int) -> None:
            copy = tmp / f"worker{k}"
            shutil.copytree(base, copy, symlinks=True)
            while not runner.stop.is_set():
                try:
                    kind, i = jobs.get_nowait()
                except queue.Empty:
                    return
                try:
                    if kind == "baseline":
                        rc, out, secs = runner.pytest(copy, union, stop_first=False)
                        status = "baseline ok" if rc == 0 else "BASELINE FAILED"
                        done.put(("baseline", Result(-1, status, secs, "" if rc == 0 else f"exit {rc}", out)))
                    else:
                        done.put(("mutant", run_mutant(runner, copy, i, muts[i])))
                except Exception as exc:  # noqa: BLE001 - reported, and the run fails
                    done.put(("mutant" if kind == "mutant" else "baseline",
                              Result(i, "ERROR", 0.0, f"{type(exc).__name__}: {exc}")))

        threads = [threading.Thread(target=worker, args=(k,), daemon=True) for k in range(args.jobs)]
        for th in threads:
            th.start()
        n_jobs = jobs.qsize()
        print(f"mutation_check: {n_jobs} runs ({'baseline + ' if not args.no_baseline else ''}"
              f"{n_jobs - (0 if args.no_baseline else 1)} mutants) on {args.jobs} workers")
        got = 0
        while got < n_jobs:
            try:
                kind, r = done.get(timeout=1.0)
            except queue.Empty:
                if not any(th.is_alive() for th in threads):
                    break
                continue
            got += 1
            if kind == "baseline":
                baseline = r
                print(f"  [{got}/{n_jobs}] baseline ({len(union)} tests): {r.status} ({r.seconds:.1f} s)", flush=True)
            else:
                results[r.index] = r
                extra = f" - {short(r.failed) if '::' in r.failed else r.failed}" if r.failed else ""
                print(f"  [{got}/{n_jobs}] {muts[r.index].name}: {r.status} ({r.seconds:.1f} s){extra}", flush=True)
            if args.verbose or r.status in ("ERROR", "TIMEOUT", "BASELINE FAILED"):
                print("\n".join("      | " + ln for ln in r.output.strip().splitlines()[-25:]), flush=True)
        for th in threads:
            th.join()
    except KeyboardInterrupt:
        interrupted = True
        runner.kill_all()
        print("\nmutation_check: interrupted; the repository was never modified (mutants live in copies)",
              file=sys.stderr)
    finally:
        runner.kill_all()
        signal.signal(signal.SIGTERM, old_term)
        shutil.rmtree(tmp, ignore_errors=True)
    if interrupted:
        print_table(muts, results)
        return 130

    # mutants whose tests already fail unmutated are not "killed"
    if baseline is not None and baseline.status != "baseline ok":
        bad = failing_nodes(baseline.output)
        for i, r in results.items():
            hit = [t for t in muts[i].tests for b in bad if b == t or b.startswith(t + "[")]
            if r.status == "killed" and (hit or not bad):
                r.status, r.failed = "INVALID", f"fails unmutated: {short(hit[0]) if hit else 'baseline error'}"
    print_table(muts, results)
    wall = time.monotonic() - t_start
    counts: dict[str, int] = {}
    for r in results.values():
        counts[r.status] = counts.get(r.status, 0) + 1
    print(f"\nmutation_check: {len(muts)} mutations: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
          + (f"; baseline: {baseline.status} ({baseline.seconds:.0f} s)" if baseline else "; no baseline")
          + f"; wall {wall:.0f} s on {args.jobs} workers")
    failures = [(i, r) for i, r in sorted(results.items()) if r.status != "killed"]
    for i, r in failures:
        mu = muts[i]
        print(f"  {r.status}: {mu.name} ({mu.file}) {r.failed}".rstrip())
        if r.status == "SURVIVED":
            print(f"      {mu.old.strip()!r} -> {mu.new.strip()!r} passes {', '.join(short(t) for t in mu.tests)}")
    for mu, why in stale:
        print(f"  NOT FOUND: {mu.name} ({mu.file}, extended) {why}")
    ok = not failures and not stale and (baseline is None or baseline.status == "baseline ok") \
        and len(results) == len(muts)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
