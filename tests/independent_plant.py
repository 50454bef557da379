"""An independent test plant for the model-validation workbench: a second implementation of the tendon
biped's actuators on a fixed-base test stand, written from the physics.

The workbench (``legged_tendon.sysid``) has so far only seen logs from its own generator, which shares
code with the effect library. This module shares none of it: it does NOT import
``legged_tendon.actuator``, ``legged_tendon.kernels`` or ``legged_tendon.sysid``. It reads the robot's
datasheet numbers with ``load_actuator_params`` and writes a schema log with ``legged_tendon.measurements``;
everything else (dynamics, controller, torque bound, effects, sensors) is written here.

Test stand (fixed base, 10 joints, left leg then right; per leg hip_pitch, hip_roll, hip_yaw,
knee_pitch, ankle_pitch). Each joint carries its own rigid link (no inertial coupling between links):

    I_i qdd_i = tau_s,i - c_i qd_i - G_i(q_i)          G_i = m_i g l_i sin(q_i) on the pitch joints, else 0
    tau_s     = A tau_app - tau_f(qd) + tau_x(q, t)    torque delivered through the joint (what the
                                                       joint-torque sensor sits in)
    tau_app   = (1 - lambda) dz(u(t - d))              applied motor torque (driver dead zone dz, delay d)
    theta_m   = A^T q                                  rigid tendons: motor angles
    A         = diag(k) J_full                         per leg, from actuators.toml

c_i is a damper on the link side of the torque sensor (the stand's own damping: not in tau_j);
tau_f (friction) and tau_x (cable routing, drift) act in the joint's transmission, between the pulley
and the sensor, so the sensor sees them. Motors and tendons are massless (no rotor inertia).
Integration: semi-implicit (symplectic) Euler at 2 kHz, v' = v + h a, q' = q + h v', with the
dissipative terms (link damping c, viscous and Coulomb friction) taken at v' (solved exactly for the
piecewise-linear friction law), so a stiff Coulomb linear zone cannot chatter.

Controller, 500 Hz (4 physics steps per tick, zero-order hold):

    targets      q_t(t) = q_home + w(t) sum_i a_i sin(2 pi f_i t + phi_i), 6 tones in 0.3-6 Hz per joint,
                 amplitudes ~ f^-0.8 scaled to a joint peak of 0.15-0.45 rad, w(t) a 0.5 s cosine ramp-in
    PD           motor space: tau_cmd = K_m (A^T q_t - theta_enc) + D_m (A^T qd_t - w_enc),
                 K_m = A^-1 K_j A^-T, D_m = A^-1 D_j A^-T (K_j = I omega^2, D_j = 2 zeta I omega,
                 omega = 2 pi 6 Hz, zeta = 0.8: a joint-diagonal stiffness through the coupled tendons)
    bound        paper mode: tau_j,safe = max(min(P k^2 / (|qd_meas| + eps), k peak) - k |lambda tau_m,prev|, 0)
                 (tau_m,prev: the previous *measured* motor torque), motor box |A^-1| tau_j,safe, min motor peak
    clip         u = clip(tau_cmd, -bound, bound); then the driver (dead zone) and the (1 - lambda) attenuation

Sensors (logged at every controller tick t_k = k / 500 s):

    joint encoder   2^17 counts per joint revolution, rounded; reads (1 + s) q (``encoder_scale``)
    motor encoder   2^14 counts per motor revolution: theta_m = A^T q quantised on the motor side,
                    before the ratio (a joint-side resolution of 2 pi / 2^14 / k)
    velocities      qd, m_vel: first-order low-pass (cutoff 80 Hz, y = a y + (1 - a) x, a = exp(-2 pi fc dt))
                    of the encoder backward difference
    tau_m           current sensing: applied torque + white noise (0.05 N*m) into a 13-bit ADC over +-1.5 peak
    tau_j           joint-torque sensor: torque + AR(1) noise e_k = 0.6 e_{k-1} + sqrt(1 - 0.6^2) 0.1 w_k
                    (stationary sigma 0.1 N*m); noise="white": white noise of the same sigma
    timing          encoders at t_k; the torque channels in the first physics step after t_k, when the
                    command of tick k has reached the motor (current loop >> 500 Hz): row k holds
                    tau_cmd[k] and the torques it produced (meta conventions.command_timing = "start")

Hidden effects (``{"name", "joint", params...}``; formulas written here, not the library's):

    coulomb_viscous  F_c, b      tau_f = F_c sat(qd / 0.02 rad/s) + b qd    (sat = clip to [-1, 1]; a sign with
                                                                         a linear zone, no break-away peak)
    dead_zone        delta       the driver applies u - clip(u, -delta, delta) of motor ``joint``
    joint_periodic   amplitude, period, phase
                                 tau_x += amplitude sin(2 pi q / period + phase)  (cable routing, periodic in the
                                 JOINT angle; period 0.7 rad by default, not a fraction of a revolution)
    drift            rate, offset
                                 tau_x += offset + rate t  (a torque offset growing linearly with time)
    encoder_scale    s           the joint encoder reads (1 + s) q
    delay            d           motor ``joint`` applies the command d seconds late (rounded to 0.5 ms);
                                 ``command_delay`` of make_plant_log delays every motor (default 0)
    cogging          amplitude, n, phase
                                 motor ``joint``'s shaft carries amplitude sin(n theta_m + phase), theta_m = (A^T q)
                                 of that motor: a torque of the magnets, so the current sensor does not see it
    thermal          alpha, tau  motor ``joint``'s torque per ampere falls as its winding heats: the torque is
                                 tau_app (1 - alpha H), dH/dt = (tau_app^2 - H) / tau (exact at 2 kHz, cold start);
                                 the driver keeps the current, so the current sensor does not see it

Command line (writes the log with ``legged_tendon.measurements.write_log``; the format follows the suffix of
``--out``: .csv + its .meta.json sidecar, .npz, .h5, .parquet)::

    python tests/independent_plant.py --effect coulomb_viscous@left_knee_pitch:F_c=2.5,b=0.4 --out plant.csv
    python tests/independent_plant.py --effect drift --joint right_knee_pitch --param rate=0.3 --seed 1 --out drift.csv
    python tests/independent_plant.py --seed 3 --out nominal.csv            # no effect: the nominal stand

``--effect NAME[@JOINT][:k=v,k=v]`` is repeatable; ``--joint`` and ``--param k=v`` (repeatable) apply to the
``--effect`` before them. Bad arguments: one line on stderr and exit status 2.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.measurements import Log, make_meta, validate_log

REPO = Path(__file__).resolve().parents[1]
ACTUATORS_TOML = REPO / "resources" / "robots" / "tendon_biped" / "actuators.toml"

LEGS = ("left", "right")
LEG_JOINTS = ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEGS for j in LEG_JOINTS)
D = len(JOINT_NAMES)
M = len(LEG_JOINTS)

CONTROL_HZ = 500.0
PHYSICS_HZ = 2000.0
SUBSTEPS = round(PHYSICS_HZ / CONTROL_HZ)
G = 9.81

# the stand, per leg joint (both legs identical)
INERTIA = np.array([0.30, 0.20, 0.08, 0.15, 0.05])  # kg m^2
LINK_DAMPING = np.array([0.40, 0.30, 0.20, 0.25, 0.08])  # N*m*s/rad, link side of the torque sensor
MGL = np.array([2.8 * G * 0.33, 0.0, 0.0, 1.2 * G * 0.27, 0.4 * G * 0.11])  # m g l, N*m (pitch joints)
HOME = np.array([-0.30, 0.00, 0.00, 0.60, -0.20])  # rad
PEAK_AMPLITUDE = np.array([0.40, 0.15, 0.20, 0.45, 0.30])  # rad, peak of the target multisine
TONES = 6
BAND_HZ = (0.3, 6.0)
RAMP_S = 0.5
PD_OMEGA = 2.0 * math.pi * 6.0  # rad/s, joint-space closed-loop natural frequency
PD_ZETA = 0.8

# sensors
JOINT_BITS = 17
MOTOR_BITS = 14
VELOCITY_CUTOFF_HZ = 80.0
TAU_M_NOISE = 0.05  # N*m
TAU_M_BITS = 13
TAU_M_FULL_SCALE = 1.5  # ADC range +- this many motor peak torques
TAU_J_SIGMA = 0.1  # N*m, stationary
TAU_J_PHI = 0.6
NOISE = ("coloured", "white", "none")

# effects: name -> (default parameters, units, the library's closest effect or None)
COULOMB_LINEAR_ZONE = 0.02  # rad/s
EFFECTS: dict[str, tuple[dict[str, float], dict[str, str], str | None]] = {
    "coulomb_viscous": ({"F_c": 2.0, "b": 0.3}, {"F_c": "N*m", "b": "N*m*s/rad"}, "coulomb_viscous"),
    "dead_zone": ({"delta": 1.0}, {"delta": "N*m"}, "dead_zone"),
    "joint_periodic": ({"amplitude": 1.0, "period": 0.7, "phase": 0.0},
                       {"amplitude": "N*m", "period": "rad", "phase": "rad"}, None),
    "drift": ({"rate": 0.1, "offset": 0.0}, {"rate": "N*m/s", "offset": "N*m"}, None),
    "encoder_scale": ({"s": 0.02}, {"s": "1"}, "joint_encoder_scale"),
    "delay": ({"d": 0.004}, {"d": "s"}, "delay"),
    "cogging": ({"amplitude": 0.8, "n": 6.0, "phase": 0.0}, {"amplitude": "N*m", "n": "1/rev", "phase": "rad"},
                "cogging"),
    "thermal": ({"alpha": 0.002, "tau": 5.0}, {"alpha": "1/(N*m)^2", "tau": "s"}, "thermal_derating"),
}


def sat(x: np.ndarray) -> np.ndarray:
    """Clip to [-1, 1] (the sign with a linear zone, once scaled)."""
    return np.minimum(np.maximum(x, -1.0), 1.0)


def quantise(x: np.ndarray, step: float | np.ndarray) -> np.ndarray:
    """Round to the nearest multiple of ``step`` (an encoder or ADC count)."""
    return np.round(x / step) * step


def block_diag_legs(a: np.ndarray) -> np.ndarray:
    """(D, D) block diagonal with the per-leg (M, M) matrix on both legs."""
    out = np.zeros((D, D))
    for leg in range(len(LEGS)):
        out[leg * M:(leg + 1) * M, leg * M:(leg + 1) * M] = a
    return out


class Datasheet:
    """The robot's nominal numbers, per column (D,), read from actuators.toml."""

    def __init__(self, path: Path | str = ACTUATORS_TOML):
        p = load_actuator_params(path)
        if p.joints_per_leg != M:
            raise ValueError(f"{path}: expected {M} joints per leg, got {p.joints_per_leg}")
        if p.bound_mode != "paper" or p.box_mapping != "abs":
            raise ValueError(f"{path}: this plant implements bound mode 'paper' with the 'abs' box only, got "
                             f"{p.bound_mode!r}, {p.box_mapping!r}")
        # the torque map from the file's raw numbers: identity with the coupling block at coupled_joints,
        # rows scaled by the ratios (tau_j = diag(k) J_full tau_m)
        J = np.eye(M)
        idx = list(p.coupled_joints)
        for a, i in enumerate(idx):
            for b, j in enumerate(idx):
                J[i, j] = p.coupling_block[a, b]
        self.A_leg = np.diag(np.asarray(p.k, dtype=float)) @ J
        self.A = block_diag_legs(self.A_leg)
        self.A_inv = np.linalg.inv(self.A)
        self.k = np.tile(np.asarray(p.k, dtype=float), 2)
        self.lam = np.tile(np.asarray(p.lam, dtype=float), 2)
        self.peak = np.tile(np.asarray(p.peak_torque, dtype=float), 2)
        self.power = np.tile(np.asarray(p.power_limit, dtype=float), 2)
        self.eps = float(p.epsilon)
        self.path = str(path)


# --------------------------------------------------------------------------------------------- effects
def resolve_effects(effects: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Normalised effect list (the truth): name, joint (name), joint_index, params (defaults filled),
    units, library_name. ValueError on unknown names, joints or parameters."""
    out = []
    for e in effects:
        e = dict(e)
        name = e.pop("name", None)
        if name not in EFFECTS:
            raise ValueError(f"unknown plant effect {name!r} (known: {', '.join(EFFECTS)})")
        joint = e.pop("joint", None)
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool) and 0 <= int(joint) < D:
            j = int(joint)
        elif joint in JOINT_NAMES:
            j = JOINT_NAMES.index(joint)
        else:
            raise ValueError(f"effect {name!r}: unknown joint {joint!r} (joints: {', '.join(JOINT_NAMES)})")
        nested = e.pop("params", None) or {}
        e.update(nested)
        defaults, units, lib = EFFECTS[name]
        bad = set(e) - set(defaults)
        if bad:
            raise ValueError(f"effect {name!r}: unknown parameter(s) {sorted(bad)} (has {sorted(defaults)})")
        params = {k: float(e.get(k, v)) for k, v in defaults.items()}
        if name == "joint_periodic" and not params["period"] > 0:
            raise ValueError(f"joint_periodic: period must be > 0 rad, got {params['period']}")
        if name in ("delay",) and not 0 <= params["d"] < 0.1:
            raise ValueError(f"delay: d must be in [0, 0.1) s, got {params['d']}")
        if name == "cogging" and not (params["n"] >= 1 and params["n"] == round(params["n"])):
            raise ValueError(f"cogging: n must be a whole number >= 1 per revolution, got {params['n']}")
        if name == "thermal" and not (params["alpha"] >= 0 and params["tau"] > 0):
            raise ValueError(f"thermal: need alpha >= 0 and tau > 0 s, got {params}")
        if name in ("coulomb_viscous", "dead_zone") and min(params.values()) < 0:
            raise ValueError(f"{name}: parameters must be >= 0, got {params}")
        out.append({"name": name, "joint": JOINT_NAMES[j], "joint_index": j, "params": params,
                    "units": dict(units), "library_name": lib})
    return out


class Effects:
    """The hidden effects as per-column coefficient arrays (D,), for the vectorised plant."""

    def __init__(self, truth: list[dict[str, Any]], command_delay: float):
        self.F_c = np.zeros(D)
        self.b = np.zeros(D)
        self.delta = np.zeros(D)
        self.periodic: list[tuple[int, float, float, float]] = []
        self.drift_rate = np.zeros(D)
        self.drift_offset = np.zeros(D)
        self.enc_scale = np.zeros(D)
        self.delay_s = np.full(D, float(command_delay))
        self.cogging: list[tuple[int, float, float, float]] = []
        self.th_alpha = np.zeros(D)
        self.th_tau = np.ones(D)
        for e in truth:
            j, p = e["joint_index"], e["params"]
            n = e["name"]
            if n == "coulomb_viscous":
                self.F_c[j] += p["F_c"]
                self.b[j] += p["b"]
            elif n == "dead_zone":
                self.delta[j] += p["delta"]
            elif n == "joint_periodic":
                self.periodic.append((j, p["amplitude"], p["period"], p["phase"]))
            elif n == "drift":
                self.drift_rate[j] += p["rate"]
                self.drift_offset[j] += p["offset"]
            elif n == "encoder_scale":
                self.enc_scale[j] += p["s"]
            elif n == "delay":
                self.delay_s[j] += p["d"]
            elif n == "cogging":
                self.cogging.append((j, p["amplitude"], p["n"], p["phase"]))
            elif n == "thermal":
                self.th_alpha[j], self.th_tau[j] = p["alpha"], p["tau"]
        self.delay_steps = np.round(self.delay_s * PHYSICS_HZ).astype(np.int64)

    def extra_torque(self, q: np.ndarray, t: float) -> np.ndarray:
        """tau_x: cable routing + drift, added to the joint torque (N*m, (D,))."""
        tau = self.drift_offset + self.drift_rate * t  # a new array
        for j, amp, period, phase in self.periodic:
            tau[j] += amp * math.sin(2.0 * math.pi * q[j] / period + phase)
        return tau

    def shaft(self, q: np.ndarray, AT: np.ndarray) -> np.ndarray:
        """Cogging torques at the motor shafts (N*m, (D,)), periodic in the rigid motor angles A^T q."""
        tau = np.zeros(D)
        if self.cogging:
            th = AT @ q
            for j, amp, n, phase in self.cogging:
                tau[j] += amp * math.sin(n * th[j] + phase)
        return tau

    def friction(self, v: np.ndarray) -> np.ndarray:
        """tau_f = F_c sat(v / v0) + b v (N*m)."""
        return self.F_c * sat(v / COULOMB_LINEAR_ZONE) + self.b * v

    def driver(self, u: np.ndarray) -> np.ndarray:
        """The driver's dead zone: u - clip(u, -delta, delta)."""
        return u - np.clip(u, -self.delta, self.delta)


# ------------------------------------------------------------------------------------------- the stand
class TestStand:
    """The rigid links of the stand and their integrator (semi-implicit Euler, dissipation at v')."""

    __test__ = False  # not a pytest class

    def __init__(self, effects: Effects | None = None, h: float = 1.0 / PHYSICS_HZ,
                 damping: np.ndarray | None = None, mgl: np.ndarray | None = None):
        self.I = np.tile(INERTIA, 2)
        self.c = np.tile(LINK_DAMPING, 2) if damping is None else np.broadcast_to(damping, (D,)).astype(float)
        self.mgl = np.tile(MGL, 2) if mgl is None else np.broadcast_to(mgl, (D,)).astype(float)
        self.fx = effects if effects is not None else Effects([], 0.0)
        self.h = float(h)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = m g l sin(q), the torque gravity needs to be held against (N*m)."""
        return self.mgl * np.sin(q)

    def energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Mechanical energy per link, 1/2 I v^2 + m g l (1 - cos q) (J)."""
        return 0.5 * self.I * v**2 + self.mgl * (1.0 - np.cos(q))

    def step(self, q: np.ndarray, v: np.ndarray, tau_drive: np.ndarray, t: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One physics step under the transmission torque ``tau_drive`` = A tau_app (N*m).

        Returns (q', v', tau_s): tau_s = tau_drive + tau_x - tau_f(v'), the torque through the joint
        during the step (what the joint-torque sensor measures)."""
        fx, h = self.fx, self.h
        tau_x = fx.extra_torque(q, t)
        F = tau_drive + tau_x - self.gravity(q)  # everything but the dissipative terms
        alpha = h / self.I
        rhs = v + alpha * F
        # g(v') = v' (1 + alpha (c + b)) + alpha F_c sat(v'/v0) = rhs, g strictly increasing
        k_lin = 1.0 + alpha * (self.c + fx.b + fx.F_c / COULOMB_LINEAR_ZONE)
        v_lin = rhs / k_lin
        inside = np.abs(v_lin) <= COULOMB_LINEAR_ZONE
        s = np.sign(v_lin)
        v_out = (rhs - alpha * fx.F_c * s) / (1.0 + alpha * (self.c + fx.b))
        v_new = np.where(inside, v_lin, v_out)
        tau_s = tau_drive + tau_x - fx.friction(v_new)
        q_new = q + h * v_new
        return q_new, v_new, tau_s


# ------------------------------------------------------------------------------------------ controller
def targets(t: np.ndarray, rng: np.random.Generator, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets q_t and their rates qd_t, (T, D): multisine around the home pose, ramped in."""
    T = t.shape[0]
    q = np.empty((T, D))
    qd = np.empty((T, D))
    ramp = np.clip(t / RAMP_S, 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(math.pi * ramp)
    dw = np.where(t < RAMP_S, 0.5 * math.pi / RAMP_S * np.sin(math.pi * ramp), 0.0)
    home = np.tile(HOME, 2)
    peak = np.tile(PEAK_AMPLITUDE, 2)
    for j in range(D):
        f = np.geomspace(*BAND_HZ, TONES) * rng.uniform(0.92, 1.08, TONES)
        ph = rng.uniform(0.0, 2.0 * math.pi, TONES)
        a = f ** -0.8
        arg = 2.0 * math.pi * f[None, :] * t[:, None] + ph[None, :]
        x = (a * np.sin(arg)).sum(axis=1)
        dx = (a * 2.0 * math.pi * f * np.cos(arg)).sum(axis=1)
        g = scale * peak[j] / max(np.abs(x).max(), 1e-12)
        q[:, j] = home[j] + g * w * x
        qd[:, j] = g * (w * dx + dw * x)
    return q, qd


def paper_bound(ds: Datasheet, qd_meas: np.ndarray, tau_m_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tau_j,safe, motor-space clip bound) of the paper's mode (N*m, (D,))."""
    cap = np.minimum(ds.power * ds.k**2 / (np.abs(qd_meas) + ds.eps), ds.k * ds.peak)
    dtau = ds.lam * tau_m_prev
    safe = np.maximum(cap - ds.k * np.abs(dtau), 0.0)
    b_m = np.minimum(np.abs(ds.A_inv) @ safe, ds.peak)
    return safe, b_m


# ------------------------------------------------------------------------------------------------ log
def make_plant_log(effects: list[dict[str, Any]] | tuple = (), seconds: float = 12.0, seed: int = 0,
                   noise: str = "coloured", *, command_delay: float = 0.0, excitation_scale: float = 1.0,
                   actuators: Path | str = ACTUATORS_TOML) -> tuple[Log, list[dict[str, Any]]]:
    """Run the stand with its controller and sensors and return (log, truth).

    Args:
        effects: hidden effects, each ``{"name", "joint", <params>}`` (see the module doc); any number,
            several on one joint allowed (they add).
        seconds: log length, s (500 Hz samples).
        seed: random seed (target phases and frequencies, sensor noise); the noise draws do not depend
            on the effects, so two plants with the same seed see the same noise sequences.
        noise: "coloured" (AR(1) torque-sensor noise), "white" or "none" (no random noise; the encoder
            and ADC quantisation stay).
        command_delay: delay of every motor's command, s (0: none).
        excitation_scale: factor on the target amplitudes (0: hold the home pose).
        actuators: the datasheet (actuators.toml).

    Returns:
        The validated Log and the truth: one dict per effect (name, joint, joint_index, params, units,
        library_name).
    """
    if noise not in NOISE:
        raise ValueError(f"noise: expected one of {NOISE}, got {noise!r}")
    if not seconds * CONTROL_HZ >= 100:
        raise ValueError(f"seconds: need at least {100 / CONTROL_HZ:g} s, got {seconds}")
    if not 0 <= command_delay < 0.1:
        raise ValueError(f"command_delay must be in [0, 0.1) s, got {command_delay}")
    truth = resolve_effects(list(effects))
    fx = Effects(truth, command_delay)
    ds = Datasheet(actuators)
    stand = TestStand(fx)
    rng = np.random.default_rng(seed)

    dt = 1.0 / CONTROL_HZ
    T = round(seconds * CONTROL_HZ)
    t = np.arange(T) * dt
    q_t, qd_t = targets(t, rng, excitation_scale)
    # noise draws, in a fixed order whatever the effects
    w_m = rng.standard_normal((T, D))
    w_j = rng.standard_normal((T, D))
    if noise == "none":
        n_m = np.zeros((T, D))
        n_j = np.zeros((T, D))
    else:
        n_m = TAU_M_NOISE * w_m
        if noise == "white":
            n_j = TAU_J_SIGMA * w_j
        else:
            n_j = np.empty((T, D))
            e = TAU_J_SIGMA * w_j[0]  # start in the stationary distribution
            n_j[0] = e
            inno = TAU_J_SIGMA * math.sqrt(1.0 - TAU_J_PHI**2)
            for k in range(1, T):
                e = TAU_J_PHI * e + inno * w_j[k]
                n_j[k] = e

    # controller gains (motor space)
    I = np.tile(INERTIA, 2)
    Kj = np.diag(I * PD_OMEGA**2)
    Dj = np.diag(2.0 * PD_ZETA * I * PD_OMEGA)
    K_m = ds.A_inv @ Kj @ ds.A_inv.T
    D_m = ds.A_inv @ Dj @ ds.A_inv.T
    AT = ds.A.T

    lsb_j = 2.0 * math.pi / 2**JOINT_BITS
    lsb_m = 2.0 * math.pi / 2**MOTOR_BITS
    adc = 2.0 * TAU_M_FULL_SCALE * ds.peak / 2**TAU_M_BITS
    a_v = math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt)

    # state: at rest at the home pose (= the targets at t = 0)
    q = q_t[0].copy()
    v = np.zeros(D)
    n_phys = T * SUBSTEPS
    u_phys = np.zeros((n_phys, D))  # the command each physics step's controller output holds
    cols = np.arange(D)
    out = {c: np.empty((T, D)) for c in ("q", "qd", "m_pos", "m_vel", "m_target", "q_target", "tau_cmd", "tau_m",
                                          "tau_j", "tau_j_safe", "tau_m_bound")}
    q_prev_enc = m_prev_enc = None
    qd_f = np.zeros(D)
    mv_f = np.zeros(D)
    tau_m_prev = np.zeros(D)
    heat = np.zeros(D)  # cold motors
    heat_a = np.exp(-stand.h / fx.th_tau)
    for k in range(T):
        tk = t[k]
        # encoders at t_k
        q_enc = quantise((1.0 + fx.enc_scale) * q, lsb_j)
        m_enc = quantise(AT @ q, lsb_m)
        if q_prev_enc is not None:
            qd_f = a_v * qd_f + (1.0 - a_v) * (q_enc - q_prev_enc) / dt
            mv_f = a_v * mv_f + (1.0 - a_v) * (m_enc - m_prev_enc) / dt
        q_prev_enc, m_prev_enc = q_enc, m_enc
        # PD in motor space
        m_tgt = AT @ q_t[k]
        tau_cmd = K_m @ (m_tgt - m_enc) + D_m @ (AT @ qd_t[k] - mv_f)
        safe, b_m = paper_bound(ds, qd_f, tau_m_prev)
        u = np.minimum(np.maximum(tau_cmd, -b_m), b_m)
        s0 = k * SUBSTEPS
        u_phys[s0:s0 + SUBSTEPS] = u
        tau_app0 = tau_s0 = None
        for sub in range(SUBSTEPS):
            n = s0 + sub
            src = np.maximum(n - fx.delay_steps, 0)
            u_app = u_phys[src, cols]
            tau_app = (1.0 - ds.lam) * fx.driver(u_app)  # from the current: what the current sensor measures
            heat = heat_a * heat + (1.0 - heat_a) * tau_app**2  # winding heat, exact first-order step
            tau_shaft = tau_app * np.maximum(1.0 - fx.th_alpha * heat, 0.0) + fx.shaft(q, AT)
            q, v, tau_s = stand.step(q, v, ds.A @ tau_shaft, tk + sub * stand.h)
            if sub == 0:
                tau_app0, tau_s0 = tau_app, tau_s
        tau_m_meas = quantise(tau_app0 + n_m[k], adc)
        tau_j_meas = tau_s0 + n_j[k]
        tau_m_prev = tau_m_meas
        for c, val in (("q", q_enc), ("qd", qd_f), ("m_pos", m_enc), ("m_vel", mv_f), ("m_target", m_tgt),
                       ("q_target", q_t[k]), ("tau_cmd", tau_cmd), ("tau_m", tau_m_meas), ("tau_j", tau_j_meas),
                       ("tau_j_safe", safe), ("tau_m_bound", b_m)):
            out[c][k] = val

    sensor_pipeline = {
        "joint_bits": JOINT_BITS, "motor_bits": MOTOR_BITS, "encoder_noise_lsb": 0.0,
        "tau_m_noise": 0.0 if noise == "none" else TAU_M_NOISE, "tau_m_bits": TAU_M_BITS,
        "tau_j_noise": 0.0 if noise == "none" else TAU_J_SIGMA, "velocity_cutoff_hz": VELOCITY_CUTOFF_HZ,
        "delay_s": 0.0, "joint_lsb_rad": lsb_j, "motor_lsb_rad": lsb_m, "tau_m_lsb": adc.tolist(),
    }
    notes = (
        "independent test plant (tests/independent_plant.py): fixed-base stand, one rigid link per joint "
        "(I qdd = tau_s - c qd - m g l sin q on pitch joints), semi-implicit Euler at 2 kHz, rigid tendons "
        "(theta_m = A^T q); 500 Hz motor-space PD on multisine targets, paper-mode bound from measured qd and "
        "lambda * previous measured tau_m, clip, driver, (1 - lambda). Sensors: joint encoder 2^17/rev at the "
        "joint, motor encoder 2^14/rev at the motor (before the ratio), rounded, no encoder noise; qd, m_vel = "
        "first-order low-pass (80 Hz) of the encoder backward difference; tau_m = applied torque + white noise "
        f"into a {TAU_M_BITS}-bit ADC over +-{TAU_M_FULL_SCALE:g} x motor peak; tau_j noise: "
        + {"coloured": f"AR(1), phi = {TAU_J_PHI:g}, stationary sigma {TAU_J_SIGMA:g} N*m",
           "white": f"white, sigma {TAU_J_SIGMA:g} N*m", "none": "none"}[noise]
        + "; torque channels sampled in the first 0.5 ms physics step after the tick (row k = command k and "
        "the torques it produced). Link damping acts outside the torque sensor; friction, cable routing and "
        "drift inside it."
    )
    hidden = dict(truth[0]) if truth else {"name": "none", "joint": None, "params": {}}
    hidden["effects"] = [dict(e) for e in truth]
    meta = make_meta("tendon_biped", CONTROL_HZ, list(JOINT_NAMES), source="independent_plant",
                     conventions={"tendon_stretch": "none", "command_timing": "start"}, notes=notes,
                     hidden_effect=hidden, sensor_pipeline=sensor_pipeline,
                     plant={"seed": int(seed), "noise": noise, "seconds": float(seconds),
                            "command_delay_s": float(command_delay), "excitation_scale": float(excitation_scale),
                            "physics_hz": PHYSICS_HZ, "datasheet": ds.path})
    log = Log({"time": t, **out}, meta)
    validate_log(log, source="independent_plant")
    return log, truth


def true_motion_rms(log: Log) -> np.ndarray:
    """RMS joint tracking error per joint from the log (q - q_target, rad), after the ramp-in."""
    m = log.time >= RAMP_S
    return np.sqrt(np.mean((log["q"][m] - log["q_target"][m]) ** 2, axis=0))


# --------------------------------------------------------------------------------------- command line
PROG = "independent_plant.py"


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {text!r}")
    return v


def _param_items(text: str, effect: str) -> dict[str, float]:
    """``k=v,k=v`` -> {k: v}; ValueError naming the bad item."""
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise ValueError(f"effect {effect!r}: expected k=v parameters, got {item!r}")
        k, v = (x.strip() for x in item.split("=", 1))
        if not k:
            raise ValueError(f"effect {effect!r}: empty parameter name in {item!r}")
        out[k] = _number(v, f"effect {effect!r} parameter {k}")
    return out


def parse_effect(text: str) -> dict[str, Any]:
    """``NAME[@JOINT][:k=v,...]`` -> ``{"name", ["joint",] params...}`` (checked later by resolve_effects)."""
    head, _, params = text.partition(":")
    name, at, joint = head.partition("@")
    name, joint = name.strip(), joint.strip()
    if not name:
        raise ValueError(f"--effect: expected NAME[@JOINT][:k=v,...], got {text!r}")
    if at and not joint:
        raise ValueError(f"--effect {text!r}: empty joint after '@'")
    e: dict[str, Any] = {"name": name}
    if joint:
        e["joint"] = joint
    e.update(_param_items(params, name))
    return e


def build_parser():
    import argparse

    class Parser(argparse.ArgumentParser):
        def error(self, message):  # one line, exit status 2
            self.exit(2, f"{PROG}: error: {' '.join(message.split())}\n")

    class EffectAction(argparse.Action):
        def __call__(self, parser, ns, value, option=None):
            ns.effects = list(ns.effects or []) + [("effect", value)]

    class AfterEffect(argparse.Action):
        def __call__(self, parser, ns, value, option=None):
            if not ns.effects:
                parser.error(f"{option} {value}: give it after the --effect it belongs to")
            ns.effects = list(ns.effects) + [(self.dest, value)]

    effects = "; ".join(f"{n} ({', '.join(f'{k}={v:g} {u[k]}' for k, v in d.items())})"
                        for n, (d, u, _) in EFFECTS.items())
    ap = Parser(prog=PROG, description="Write a log of the independent test plant (tests/independent_plant.py): "
                "a fixed-base stand of the tendon biped's 10 joints with its own controller and sensors, "
                "optionally with hidden effects.",
                epilog=f"effects (default parameters): {effects}. Joints: {', '.join(JOINT_NAMES)}.")
    ap.add_argument("--effect", action=EffectAction, dest="effects", default=[], metavar="NAME[@JOINT][:k=v,...]",
                    help="hidden effect (repeatable), e.g. drift@right_knee_pitch:rate=0.3")
    ap.add_argument("--joint", action=AfterEffect, dest="joint", metavar="JOINT",
                    help="joint of the --effect before it")
    ap.add_argument("--param", action=AfterEffect, dest="param", metavar="K=V",
                    help="parameter of the --effect before it (repeatable)")
    ap.add_argument("--seconds", type=float, default=12.0, help="log length, s (default 12)")
    ap.add_argument("--seed", type=int, default=0, help="target and noise seed (default 0)")
    ap.add_argument("--noise", choices=NOISE, default="coloured", help="sensor noise (default coloured)")
    ap.add_argument("--command-delay", type=float, default=0.0, help="delay of every motor's command, s (default 0)")
    ap.add_argument("--excitation-scale", type=float, default=1.0, help="factor on the target amplitudes (default 1)")
    ap.add_argument("--out", required=True, help="log file to write (.csv + .meta.json sidecar, .npz, .h5, .parquet)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return ap


def effects_from_args(items: list[tuple[str, str]]) -> list[dict[str, Any]]:
    """The (kind, text) sequence of --effect / --joint / --param -> effect dicts."""
    out: list[dict[str, Any]] = []
    for kind, text in items:
        if kind == "effect":
            out.append(parse_effect(text))
            continue
        e = out[-1]
        if kind == "joint":
            if "joint" in e:
                raise ValueError(f"--joint {text}: effect {e['name']!r} already has joint {e['joint']!r}")
            e["joint"] = text.strip()
        else:
            for k, v in _param_items(text, e["name"]).items():
                if k in e:
                    raise ValueError(f"--param {text}: {k} given twice for effect {e['name']!r}")
                e[k] = v
    for e in out:
        if "joint" not in e:
            raise ValueError(f"effect {e['name']!r}: no joint (use {e['name']}@JOINT or --joint JOINT)")
    return out


def main(argv: list[str] | None = None) -> int:
    import sys

    from legged_tendon.measurements import LogError, write_log
    from legged_tendon.measurements.io import WRITE_SUFFIXES

    args = build_parser().parse_args(argv)
    try:
        for what, v in (("--seconds", args.seconds), ("--command-delay", args.command_delay),
                        ("--excitation-scale", args.excitation_scale)):
            if not math.isfinite(v):
                raise ValueError(f"{what}: expected a finite number, got {v}")
        if args.excitation_scale < 0:
            raise ValueError(f"--excitation-scale: expected >= 0, got {args.excitation_scale:g}")
        effects = effects_from_args(args.effects)
        out = Path(args.out)
        if out.suffix.lower() not in WRITE_SUFFIXES:  # before the simulation, not after it
            raise ValueError(f"--out {out}: cannot write {out.suffix or 'suffix-less'} files "
                             f"(supported: {', '.join(WRITE_SUFFIXES)})")
        if out.exists() and not args.overwrite:
            raise ValueError(f"--out {out}: exists (pass --overwrite to replace it)")
        log, truth = make_plant_log(effects, seconds=args.seconds, seed=args.seed, noise=args.noise,
                                    command_delay=args.command_delay, excitation_scale=args.excitation_scale)
        path = write_log(log, args.out, overwrite=args.overwrite)
    except (ValueError, LogError, OSError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    hidden = "; ".join(f"{e['name']}@{e['joint']} " + ", ".join(f"{k}={v:g}" for k, v in e["params"].items())
                       for e in truth)
    if args.command_delay:
        hidden += ("; " if hidden else "") + f"command delay {args.command_delay:g} s on every motor"
    hidden = hidden or "none"
    side = " (+ metadata sidecar " + path.name + ".meta.json)" if path.suffix.lower() == ".csv" else ""
    print(f"wrote {path}{side}: {log.num_samples} samples at {log.rate_hz:g} Hz, {log.num_joints} joints, "
          f"noise {args.noise}, seed {args.seed}; hidden: {hidden}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
