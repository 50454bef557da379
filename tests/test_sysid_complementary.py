"""Equal candidates on disjoint columns are complementary, not a tie: two motor encoders with the same zero
offset are both found one round after the other (before, the loop stopped with 'ambiguous')."""

from __future__ import annotations

from types import SimpleNamespace

from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.workflow import _competing, run_loop


def test_overlap_decides_whether_two_candidates_compete():
    a = [SimpleNamespace(columns=[("enc_err", 0)])]
    b = [SimpleNamespace(columns=[("enc_err", 6)])]
    c = [SimpleNamespace(columns=[("enc_err", 6), ("tau_j", 0)]), SimpleNamespace(columns=[("enc_err", 0)])]
    assert not _competing(a, b) and _competing(a, c) and _competing(b, c)


def test_two_equal_encoder_offsets_are_both_added(params):
    # the same offset in units of each encoder's noise (their noise scales differ by 1.0306 on this log):
    # with either one fitted, the other leaves the same held-out RSS, so a rule without the overlap test
    # calls them a tie and adds neither
    truth = {"left_hip_roll": 0.1, "right_hip_roll": 0.10306}
    hidden = [HiddenEffect("encoder_offset", j, {"o": o}) for j, o in truth.items()]
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=6.0, rate_hz=250.0), seed=4)
    log = generate(params, load_robot_params(ROBOT_TOML), hidden, cfg)
    res = run_loop(ActuatorBackend(params).model(log), strategy="single")
    added = sorted(i.label(log.joint_names) for i in res.fit.instances) if res.fit else []
    assert added == ["encoder_offset@left_hip_roll", "encoder_offset@right_hip_roll"], (added, res.verdict.text)
    assert res.verdict.status == "done", res.verdict.text
    for est in res.fit.estimates:
        assert est.contains(truth[est.label.split("@")[1]]), (est.label, est.value, est.ci)
