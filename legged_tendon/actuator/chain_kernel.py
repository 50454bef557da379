"""The fused chain kernel of ``warp_chain``: one launch per chain step, one thread per (env, leg).

The kernel is generated per (effect layout, joints per leg M). A leg's signals live in registers as
length-M vectors (``kernels.leg``: the per-leg functions it shares with the single-stage kernels), the
loops over the leg's joints are unrolled (M is a compile-time constant), and a
signal goes through global memory only where it is an output buffer or where an effect of the layout
reads it: before a stage that has effects, the signals an effect may read are stored to the context
arrays (``ChainCtx``) and the stage's own signal is loaded back after it. A thread's work is a long
chain of dependent steps on few threads (2 per env), so the time per launch is latency, and keeping
the chain in registers is what shortens it.

Stage order and equations: ``warp_chain`` (module doc) and ``numpy_chain.chain_step`` (the reference).
No ``from __future__ import annotations`` here: the generated functions annotate with the closure's
vector type, which Warp must see as an object.
"""

from typing import Any

import warp as wp

from legged_tendon.actuator.effects.base import STAGES
from legged_tendon.actuator.effects.context import ChainCtx
from legged_tendon.kernels.funcs import clip_command, joint_bound, ordered, soft_excess
from legged_tendon.kernels.leg import leg_funcs

SHAFT = "shaft"  # the layout's key for the motor effects the current does not carry (after the others)
Layout = dict[str, tuple[tuple[Any, int, int], ...]]


@wp.func
def compliance_wp(elastic: int, stage: int, K: float, K0: float, r: float) -> float:
    """Motor-side tendon compliance of the simulated encoders, rad/(N*m) (NumPy: ActuatorSpec.compliance)."""
    if elastic == 0 or stage == 0:
        return 0.0
    c = 1.0 / (K * r * r)
    if elastic == 2:
        c = c - 1.0 / (K0 * r * r)
    return c


_KERNELS: dict[tuple, Any] = {}


def chain_kernel(layout: Layout, M: int) -> Any:
    """The fused chain kernel for an effect layout and M joints per leg (cached)."""
    keys = (*STAGES, SHAFT)
    key = (int(M),) + tuple((s, tuple((f.key, c, k) for f, c, k in layout.get(s, ()))) for s in keys)
    if key not in _KERNELS:
        _KERNELS[key] = _build(layout, int(M))
    return _KERNELS[key]


def _build(layout: Layout, M: int) -> Any:
    keys = (*STAGES, SHAFT)
    fns = {s: tuple(f for f, _, _ in layout.get(s, ())) for s in keys}
    cols = {s: tuple(c for _, c, _ in layout.get(s, ())) for s in keys}
    slots = {s: tuple(k for _, _, k in layout.get(s, ())) for s in keys}
    n_cmd, f_cmd, c_cmd, s_cmd = len(fns["command"]), fns["command"], cols["command"], slots["command"]
    n_mot, f_mot, c_mot, s_mot = len(fns["motor"]), fns["motor"], cols["motor"], slots["motor"]
    n_sh, f_sh, c_sh, s_sh = len(fns[SHAFT]), fns[SHAFT], cols[SHAFT], slots[SHAFT]
    n_tr, f_tr, c_tr, s_tr = len(fns["transmission"]), fns["transmission"], cols["transmission"], slots["transmission"]
    n_jt, f_jt, c_jt, s_jt = len(fns["joint"]), fns["joint"], cols["joint"], slots["joint"]
    n_se, f_se, c_se, s_se = len(fns["sensor"]), fns["sensor"], cols["sensor"], slots["sensor"]
    n_en, f_en, c_en, s_en = len(fns["encoder"]), fns["encoder"], cols["encoder"], slots["encoder"]
    n_tj = n_tr + n_jt
    vec = wp.types.vector(length=M, dtype=float)

    lf = leg_funcs(M)
    vec, row, get, put = lf.vec, lf.row, lf.get, lf.put
    error_leg, motor_box = lf.error_leg, lf.motor_box

    @wp.kernel(enable_backward=False, module="unique")  # one module per variant: a new one compiles alone
    def actuator_chain_kernel(
        ctx: ChainCtx, actions: wp.array2d(dtype=float), m_meas: wp.array2d(dtype=float), use_meas: int,
        a_inv: wp.array3d(dtype=float), a_T: wp.array3d(dtype=float), a_invT: wp.array3d(dtype=float),
        row_abs_sum: wp.array2d(dtype=float),
        control_type: int, action_scale: wp.array(dtype=float), q_default: wp.array(dtype=float),
        kp: wp.array(dtype=float), kd: wp.array(dtype=float), K: wp.array(dtype=float), lam: wp.array2d(dtype=float),
        stage: wp.array(dtype=int), upstream: wp.array(dtype=int), elastic: int,
        k: wp.array(dtype=float), p_limit: wp.array(dtype=float), peak: wp.array(dtype=float),
        w_max: wp.array(dtype=float), eps: wp.array(dtype=float), safe_mode: int, clip_mode: int,
        signed_delta: int, mapping: int, soft: float, strength: wp.array2d(dtype=float), apply_err: int,
        qd_meas: wp.array2d(dtype=float), q_target: wp.array2d(dtype=float), tau_pd: wp.array2d(dtype=float),
        m_pos: wp.array2d(dtype=float),
        m_target: wp.array2d(dtype=float), e1: wp.array2d(dtype=float), e2: wp.array2d(dtype=float),
        dtau_e: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float), tau_cmd: wp.array2d(dtype=float),
        tau_j_safe: wp.array2d(dtype=float), tau_j_safe_lo: wp.array2d(dtype=float), b_j_clip: wp.array2d(dtype=float),
        b_j_clip_lo: wp.array2d(dtype=float), tau_m_bound: wp.array2d(dtype=float),
        tau_m_bound_lo: wp.array2d(dtype=float), joint_f: wp.array2d(dtype=float), penalty: wp.array2d(dtype=float), tau_m_enc: wp.array2d(dtype=float),
    ):
        env, leg = wp.tid()
        base = leg * wp.static(M)
        Ke = K[env]
        q = get(ctx.q, env, base)
        qd = get(ctx.qd, env, base)
        tp = get(ctx.tau_prev, env, base)
        # 1. encoders: motor velocity, tendon stretch of the previous torque, encoder effects; the measured
        #    encoder error is reported against the joint encoders' reading
        w = vec()
        enc = vec()
        for i in range(wp.static(M)):
            w[i] = row(a_T, leg, i, qd)
            enc[i] = compliance_wp(elastic, stage[i], Ke, ctx.K0, ctx.r_m[base + i]) * tp[i]
        qm = vec(q)
        if wp.static(n_en > 0):
            put(ctx.q_meas, env, base, q)
            put(ctx.w_m, env, base, w)
            put(ctx.enc, env, base, enc)
            for e in range(wp.static(n_en)):
                if wp.static(c_en[e]) // wp.static(M) == leg:
                    wp.static(f_en[e])(ctx, env, leg, wp.static(c_en[e]), wp.static(s_en[e]))
            enc = get(ctx.enc, env, base)
            qm = get(ctx.q_meas, env, base)
        mp = vec()
        qt = vec()
        for i in range(wp.static(M)):
            v = float(0.0)
            if use_meas != 0:
                v = m_meas[env, base + i]
            else:
                v = row(a_T, leg, i, q) + enc[i]
            mp[i] = v
        for i in range(wp.static(M)):
            enc[i] = mp[i] - row(a_T, leg, i, qm)
            a = actions[env, base + i]
            if not wp.isfinite(a):
                a = 0.0
            qt[i] = q_default[base + i] + a * action_scale[base + i]
        put(ctx.q_meas, env, base, qm)
        put(qd_meas, env, base, qd)
        put(ctx.w_m, env, base, w)
        put(ctx.enc, env, base, enc)
        put(m_pos, env, base, mp)
        put(q_target, env, base, qt)
        put(tau_m_enc, env, base, tp)  # the torque this encoder reading reflects (for logs)
        # 2. motor command
        mt = vec()
        tpd = vec()
        for i in range(wp.static(M)):
            m_t = mp[i]
            t_pd = float(0.0)
            if control_type == 0:
                m_t = row(a_T, leg, i, qt)
                q_hat = row(a_invT, leg, i, mp)
                qd_hat = row(a_invT, leg, i, w)
                t_pd = kp[base + i] * (qt[i] - q_hat) - kd[base + i] * qd_hat
            mt[i] = m_t
            tpd[i] = t_pd
        tc = vec()
        for j in range(wp.static(M)):
            t = float(0.0)
            if control_type == 0:
                t = row(a_inv, leg, j, tpd)
            else:
                a = actions[env, base + j]
                if not wp.isfinite(a):
                    a = 0.0
                t = a * action_scale[base + j]
            tc[j] = t
        put(m_target, env, base, mt)
        put(tau_pd, env, base, tpd)
        put(tau_cmd, env, base, tc)
        u = vec(tc)
        if wp.static(n_cmd > 0):
            put(ctx.u, env, base, u)
            for e in range(wp.static(n_cmd)):
                if wp.static(c_cmd[e]) // wp.static(M) == leg:
                    wp.static(f_cmd[e])(ctx, env, leg, wp.static(c_cmd[e]), wp.static(s_cmd[e]))
            u = get(ctx.u, env, base)
        # 3. error model (motor error from the previously applied torque: no algebraic loop); upstream joints
        #    precede cascaded ones
        dtv = error_leg(env, leg, a_invT, mp, mt, qm, tp, lam, Ke, ctx.r_m, stage, upstream, e1, e2, dtau_e, dtau)
        # 4. joint-space bounds: intervals [lo, hi] (a non-finite qd or dtau gives [0, 0])
        lc = vec()
        hc = vec()
        for i in range(wp.static(M)):
            c = base + i
            lo_s, hi_s = joint_bound(qd[i], dtv[i], k[c], p_limit[c], peak[c], w_max[c], eps[env], safe_mode,
                                     signed_delta)
            tau_j_safe[env, c] = hi_s
            tau_j_safe_lo[env, c] = lo_s
            lo_c, hi_c = joint_bound(qd[i], dtv[i], k[c], p_limit[c], peak[c], w_max[c], eps[env], clip_mode,
                                     signed_delta)
            lo_o, hi_o = ordered(lo_c, hi_c)  # what the motor box reads (the stored ends stay as computed)
            b_j_clip[env, c] = hi_c
            b_j_clip_lo[env, c] = lo_c
            lc[i] = lo_o
            hc[i] = hi_o
        # 5. motor-space interval, penalty (unclipped command), clip (a non-finite command clips as 0), motor effects
        pen = float(0.0)
        for j in range(wp.static(M)):
            c = base + j
            lo_m, hi_m = motor_box(lc, hc, leg, j, a_inv, ctx.A, row_abs_sum, ctx.peak_m[c], mapping)
            tau_m_bound[env, c] = hi_m
            tau_m_bound_lo[env, c] = lo_m
            pen += soft_excess(tc[j], lo_m, hi_m, soft)
            u[j] = clip_command(u[j], lo_m, hi_m)
        penalty[env, leg] = pen
        if wp.static(n_mot > 0):
            put(ctx.u, env, base, u)
            for e in range(wp.static(n_mot)):
                if wp.static(c_mot[e]) // wp.static(M) == leg:
                    wp.static(f_mot[e])(ctx, env, leg, wp.static(c_mot[e]), wp.static(s_mot[e]))
            u = get(ctx.u, env, base)
        # 6. the torque the current sensor sees, the motor effects the current does not carry (cogging, thermal
        #    derating), the applied motor torque (a non-finite value never reaches the joints)
        tm = vec()
        for j in range(wp.static(M)):
            att = float(1.0)
            if apply_err != 0:
                att = 1.0 - lam[env, base + j]
            x = u[j] * strength[env, base + j] * att
            if not wp.isfinite(x):
                x = 0.0
            tm[j] = x
        put(ctx.tau_m_meas, env, base, tm)
        if wp.static(n_sh > 0):
            put(ctx.u, env, base, tm)
            put(ctx.tau_m, env, base, u)  # the command, kept here while the shaft effects act on the torque
            for e in range(wp.static(n_sh)):
                if wp.static(c_sh[e]) // wp.static(M) == leg:
                    wp.static(f_sh[e])(ctx, env, leg, wp.static(c_sh[e]), wp.static(s_sh[e]))
            tm = get(ctx.u, env, base)
            for j in range(wp.static(M)):
                x = tm[j]
                if not wp.isfinite(x):
                    x = 0.0
                tm[j] = x
        put(ctx.u, env, base, u)
        put(ctx.tau_m, env, base, tm)
        # 7. joint torques, transmission and joint effects, into the simulator
        tj = vec()
        for i in range(wp.static(M)):
            tj[i] = row(ctx.A, leg, i, tm)
        if wp.static(n_tj > 0):
            put(ctx.tau_j, env, base, tj)
            for e in range(wp.static(n_tr)):
                if wp.static(c_tr[e]) // wp.static(M) == leg:
                    wp.static(f_tr[e])(ctx, env, leg, wp.static(c_tr[e]), wp.static(s_tr[e]))
            for e in range(wp.static(n_jt)):
                if wp.static(c_jt[e]) // wp.static(M) == leg:
                    wp.static(f_jt[e])(ctx, env, leg, wp.static(c_jt[e]), wp.static(s_jt[e]))
            tj = get(ctx.tau_j, env, base)
        for i in range(wp.static(M)):
            x = tj[i]
            if not wp.isfinite(x):
                x = 0.0
            tj[i] = x
        put(ctx.tau_j, env, base, tj)
        put(joint_f, env, base, tj)
        put(ctx.tau_j_meas, env, base, tj)
        # 8. joint-torque sensor
        for e in range(wp.static(n_se)):
            if wp.static(c_se[e]) // wp.static(M) == leg:
                wp.static(f_se[e])(ctx, env, leg, wp.static(c_se[e]), wp.static(s_se[e]))
        # 9. memory of the applied torque (encoders and error model of the next step)
        put(ctx.tau_prev, env, base, tm)

    return actuator_chain_kernel
