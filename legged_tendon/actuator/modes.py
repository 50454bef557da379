"""Names and integer codes of the actuator chain's modes, written once for every backend.

The parameter file, the configs and the NumPy backend use the names; the Warp backend receives the
codes (``*_IDS``) as kernel arguments.
"""

from __future__ import annotations

# velocity-dependent joint torque bound (paper Sec. 2.3-2.4; see docs/model.md)
BOUND_MODES = ("paper", "power_conserving", "dc_motor", "static")
BOUND_MODE_IDS = {name: i for i, name in enumerate(BOUND_MODES)}
# joint bound box -> motor-space bound
BOX_MAPPINGS = ("abs", "inscribed")
MAPPING_IDS = {name: i for i, name in enumerate(BOX_MAPPINGS)}
# how the torque error enters the bound: subtract k|dtau| ("abs") or k*dtau ("signed", paper literal)
DELTA_SIGNS = ("abs", "signed")
# what the policy's actions are: motor-space PD targets ("P") or motor torques ("T")
CONTROL_TYPES = ("P", "T")
CONTROL_TYPE_IDS = {name: i for i, name in enumerate(CONTROL_TYPES)}
# "coupled": the tendon transmission A = diag(k) J_m2j with the error model; "direct": joint torques
ACTUATOR_MODELS = ("coupled", "direct")
# simulated tendon stretch in the motor encoders: none, the full stretch, or only the part the nominal
# stiffness does not predict (non-zero under stiffness randomisation)
ELASTIC_MODES = ("none", "stretch", "residual")
ELASTIC_IDS = {name: i for i, name in enumerate(ELASTIC_MODES)}

# Regularised sign of a velocity, tanh(v / SIGN_VELOCITY), rad/s: friction-like effects switch over a
# pre-sliding range of ~3 deg/s (a real joint does not switch its friction instantly, a velocity
# estimate's sign is unreliable there, and the explicit joint torque gets a gentler feedback).
SIGN_VELOCITY = 0.05


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``, else ValueError naming the setting."""
    if value not in choices:
        raise ValueError(f"{name}: expected one of {choices}, got {value!r}")
    return value
