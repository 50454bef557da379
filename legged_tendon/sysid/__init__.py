"""Model-validation workbench: compare the actuator model with measurements, diagnose which physical
effect is missing, add it, refit and report.

    compare    replay a log through the model (actuator domain; other backends plug in), fit % per
               channel, joint, phase and split
    diagnose   signature tests per (effect, joint), ranked by the predicted residual reduction, with
               multiple-testing control and a whiteness / cross-correlation alarm
    refit      robust least squares (derivative-free fallback), confidence intervals, warnings, model
               ladder on held-out data, export into a copy of actuators.toml
    generate   measurement logs from the model plus a hidden effect and a sensor pipeline
    report     the whole loop as an HTML report

See docs/workbench.md.
"""

from legged_tendon.actuator.effects import (
           Effect,
           EffectError,
           EffectInstance,
           Param,
           effect_names,
           get_effect,
           register_effect,
)
from legged_tendon.actuator.spec import effects_from_params
from legged_tendon.sysid.compare import CompareResult, compare, compare_prediction
from legged_tendon.sysid.data import ReplayConfig, ReplayData, prepare
from legged_tendon.sysid.diagnose import Diagnosis, diagnose
from legged_tendon.sysid.export import export_params
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.model import Model
from legged_tendon.sysid.refit import FitResult, refit
from legged_tendon.sysid.replay import ActuatorBackend, Backend, Prediction
from legged_tendon.sysid.report import run_report
from legged_tendon.sysid.workflow import fit_effect, run_loop

__all__ = ["ActuatorBackend", "Backend", "CompareResult", "Diagnosis", "Effect", "EffectError", "EffectInstance",
           "FitResult", "GeneratorConfig", "HiddenEffect", "Model", "Param", "Prediction", "ReplayConfig", "ReplayData",
           "compare", "compare_prediction", "diagnose", "effect_names", "export_params", "fit_effect", "generate",
           "get_effect", "effects_from_params", "prepare", "refit", "register_effect", "run_loop", "run_report"]
