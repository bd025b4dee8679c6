"""Compiled step loop of the DABLib actuator (main body of ``simulate``).

Kernels take arrays and scalars only and write into arrays owned by the
caller (:mod:`nnfdi.damadics.simulator`): no validation, no I/O, no random
state (noise arrives as pre-drawn arrays). The readable twin used by the
tests is :mod:`nnfdi.damadics._reference`.

Time-stepping follows spec §2.9: per major step the memory blocks (X⁻,
Ps⁻, the two backlash histories) output their values from the previous
major step, the mass flow is computed once and held over the four RK4
stages, the CVI is re-sampled every 14 steps, and the outputs are sampled
before the RK4 update.
"""

import math

import numpy as np
from numba import njit

from nnfdi.damadics._params import (
    BYPASS_KV,
    BYPASS_RHO,
    CVI_HOLD_STEPS,
    DEAD_VOLUME_M3,
    DIAPHRAGM_AREA_M2,
    EQ_PERCENT_END,
    EQ_PERCENT_N,
    FLOW_CONSTANT,
    FRICTION_BAND,
    GRAVITY,
    LEAK_CONSTANT,
    LEVER_OFFSET_M,
    M_FLOOR_KG,
    M_MAX_KG,
    MOVING_MASS_KG,
    NOISE_SINE_AMPLITUDE,
    P_ATM_PA,
    P_FLOOR_PA,
    P_GAIN,
    P_MAX_PA,
    PLUG_AREA_M2,
    POLYTROPIC,
    SETPOINT_TAU_S,
    SPAN_F_TPH,
    SPAN_P_PA,
    SPAN_PS_PA,
    SPAN_T_C,
    SPRING_N_M,
    SPRING_PRELOAD_M,
    STEP_S,
    STEPS_PER_SECOND,
    STROKE_M,
    SUPPLY_MIN_PA,
    SUPPLY_PA,
    VALVE_KV,
    VAPOUR_A,
    VAPOUR_B,
    VISCOUS_NS_M,
    VS_MAX_M_S,
    XI_MAX_M,
    XI_MIN_M,
)

# Look-up tables (numba freezes global arrays as constants).
_EP_X = np.array([-1.00, -0.94, -0.54, 0.46, 0.86, 1.00])
_EP_Y = np.array([-0.55, -0.55, -0.02, 0.02, 1.00, 1.00])
_KM_X = np.array([0.0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 99, 100])
_KM_Y = np.array([1.00, 0.95, 0.90, 0.85, 0.785, 0.725, 0.67, 0.61, 0.555, 0.5, 0.45, 0.40])
_RC_X = np.array([0.0, 1723763, 3447527, 6895055, 13790111, 17237639, 20685166])
_RC_Y = np.array([0.94, 0.87, 0.84, 0.79, 0.75, 0.725, 0.685])
_COMP_X = np.array([0.0, 10, 20, 50, 110])
_COMP_Y = np.array([5.26e-10, 5.02e-10, 4.81e-10, 4.69e-10, 4.42e-10])
_KMB_X = np.arange(0.0, 101.0, 10.0)
_KMB_Y = np.array([0.45, 0.5, 0.555, 0.61, 0.67, 0.725, 0.785, 0.85, 0.90, 0.95, 1.00])
# 0.0025 * sin(2*pi*50*t) at t = (j/2) * h, j = 0..15: the 50 Hz noise sine
# has a period of exactly 8 steps, so stage times need no sin() call.
_SINE50 = NOISE_SINE_AMPLITUDE * np.sin(np.pi / 4.0 * 0.5 * np.arange(16))

_L = STROKE_M
_RAD_TO_PCT = (180.0 / 3.1415926) / 60.0  # DABLib's lever: 60 degrees = 100 %
_KVR_END = math.exp(-EQ_PERCENT_N * EQ_PERCENT_END)

# Layout of the continuous state and of the discrete memory (see simulator).
N_STATE = 6  # s1, s2, p [Pa abs], m [kg], v [m/s], xi [m]
N_MEMORY = 10
MEM_X, MEM_PS, MEM_FB_Y, MEM_FB_U, MEM_FB_D = 0, 1, 2, 3, 4
MEM_PB_Y, MEM_PB_U, MEM_PB_D, MEM_CVI, MEM_CONTACT = 5, 6, 7, 8, 9
N_OUT = 16  # columns of the kernel output, see simulator.KERNEL_COLUMNS


@njit(cache=True, inline="always")
def _sat(u, lo, hi):
    return lo if u < lo else (hi if u > hi else u)


@njit(cache=True, inline="always")
def _sat01(u):
    return 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)


@njit(cache=True)
def _lut(x, xs, ys):
    """Simulink 1-D look-up: linear interpolation, linear extrapolation."""
    n = xs.shape[0]
    i = 0
    while i < n - 2 and x >= xs[i + 1]:
        i += 1
    return ys[i] + (ys[i + 1] - ys[i]) * (x - xs[i]) / (xs[i + 1] - xs[i])


@njit(cache=True, inline="always")
def _backlash(u, band, y_prev, u_prev, d_prev):
    """WUT Backlash: play operator driven by the sign of the increment."""
    inc = u - u_prev
    d = 1.0 if inc > 0.0 else (0.0 if inc < 0.0 else d_prev)
    if d > 0.5:
        y = max(u - 0.5 * band, y_prev)
    else:
        y = min(u + 0.5 * band, y_prev)
    return y, d


@njit(cache=True, inline="always")
def _fault(ft, i, t):
    """FGen law for fault row i of the (19, 5) profile table at time t."""
    mfs = ft[i, 1]
    if mfs == 0.0 or t < ft[i, 2] or t >= ft[i, 4]:
        return 0.0
    return ft[i, 0] * min(mfs, max(0.0, ft[i, 3] * (t - ft[i, 2])))


@njit(cache=True, inline="always")
def _sine(sine_par, j, t):
    """Source j: c + A sin(2 pi f t); constant sources skip the sin()."""
    a = sine_par[j, 1]
    if a == 0.0:
        return sine_par[j, 0]
    return sine_par[j, 0] + a * math.sin(2.0 * math.pi * sine_par[j, 2] * t)


@njit(cache=True, inline="always")
def _km(x):
    """Recovery coefficient Km(100 Xv): the valve's LUT, indexed directly.

    Same numbers as ``_lut(x, _KM_X, _KM_Y)``; the breakpoints are every 10 %
    up to 90 %, then 99 % and 100 %, and this sits in every RK4 stage.
    """
    if x < 90.0:
        i = int(x * 0.1) if x > 0.0 else 0
    elif x < 99.0:
        i = 9
    else:
        i = 10
    return _KM_Y[i] + (_KM_Y[i + 1] - _KM_Y[i]) * (x - _KM_X[i]) / (_KM_X[i + 1] - _KM_X[i])


@njit(cache=True, inline="always")
def _rotate(sn, cs, rot_c, rot_s, offset, amp, val):
    """Advance the sources' (sin, cos) by half a step; write their values to val."""
    for c in range(4):
        s_new = sn[c] * rot_c[c] + cs[c] * rot_s[c]
        cs[c] = cs[c] * rot_c[c] - sn[c] * rot_s[c]
        sn[c] = s_new
        val[c] = offset[c] + amp[c] * s_new


@njit(cache=True)
def _inputs(t, in_mode, sine_par, tab_t, tab_v, cursor):
    """Inputs CV, P1 [Pa], P2 [Pa], T1 [degC] at time t, and the table cursor."""
    if in_mode == 0:
        return (
            _sine(sine_par, 0, t),
            _sine(sine_par, 1, t),
            _sine(sine_par, 2, t),
            _sine(sine_par, 3, t),
            cursor,
        )
    n = tab_t.shape[0]
    if t <= tab_t[0]:
        return tab_v[0, 0], tab_v[0, 1], tab_v[0, 2], tab_v[0, 3], 0
    if t >= tab_t[n - 1]:
        return tab_v[n - 1, 0], tab_v[n - 1, 1], tab_v[n - 1, 2], tab_v[n - 1, 3], n - 2
    i = cursor
    while i > 0 and tab_t[i] > t:
        i -= 1
    while i < n - 2 and tab_t[i + 1] <= t:
        i += 1
    w = (t - tab_t[i]) / (tab_t[i + 1] - tab_t[i])
    cv = tab_v[i, 0] + w * (tab_v[i + 1, 0] - tab_v[i, 0])
    p1 = tab_v[i, 1] + w * (tab_v[i + 1, 1] - tab_v[i, 1])
    p2 = tab_v[i, 2] + w * (tab_v[i + 1, 2] - tab_v[i, 2])
    t1 = tab_v[i, 3] + w * (tab_v[i + 1, 3] - tab_v[i, 3])
    return cv, p1, p2, t1, i


@njit(cache=True, inline="always")
def _external(p1, p2, t1, f17, f7):
    """External faults f17 (pressures) and f7 (evaporation): P1f, P2f, T1f."""
    s = _sat(f17, -1.0, 1.0)
    p2f = _sat(p2 * (1.0 - (abs(s) if s > 0.0 else 0.0)), 0.0, 4e6)
    p1f = _sat(p1 * (1.0 - (abs(s) if s <= 0.0 else 0.0)), 0.0, 4e6)
    s7 = _sat01(f7)
    t1f = _sat(_sat(t1, 0.0, 200.0) + (200.0 if s7 > 0.0 else 0.0) + 100.0 * s7, 0.0, 300.0)
    return p1f, p2f, t1f


@njit(cache=True, inline="always")
def _vapour_pressure(t1f):
    return 10.0 ** (-VAPOUR_A / (t1f + 273.15) + VAPOUR_B)


@njit(cache=True, inline="always")
def _relative_plug(x, f2s, f3s):
    return _sat01(_sat01(x / _L + 0.2 * f2s) - 0.1 * f3s)


@njit(cache=True, inline="always")
def _plug_force(xv, p1f, p2f, pv):
    """Vena-contracta force Fvc [N], from the unchoked pressure drop."""
    p1e = max(p1f, pv)
    return (p1e - p2f) / _km(100.0 * xv) * PLUG_AREA_M2


@njit(cache=True)
def _density(t1f, p1e):
    tc = _sat(t1f, 0.0, 110.0)
    comp = _lut(tc, _COMP_X, _COMP_Y)
    if tc < 30.0:
        rho0 = 1000.0 - ((tc - 4.0) ** 2 / 503570.0) * (tc + 283.0) * 1000.0 / (tc + 67.2)
    else:
        rho0 = 1000.0 - ((tc - 4.0) ** 2 / 466700.0) * (tc + 273.0) * 1000.0 * (350.0 - tc) / (
            (tc + 67.0) * (365.0 - tc)
        )
    return rho0 / (1.0 - comp * p1e)


@njit(cache=True)
def _valve_flows(x, p1f, p2f, t1f, f2s, f3s, f5s, f6s, f18s):
    """Flows through the control valve and the bypass: Fv [t/h], Fv3 [m3/h], Fvc [N]."""
    pv = _vapour_pressure(t1f)
    p1e = max(p1f, pv)
    xv = _relative_plug(x, f2s, f3s)
    km = _km(100.0 * xv)
    rc = _lut(p1e, _RC_X, _RC_Y)
    rho = _density(t1f, p1e)
    dp = p1e - p2f
    dp_allow = max(0.0, km * (p1e - rc * pv))
    dp_eff = dp if dp_allow > dp else dp_allow
    if xv <= EQ_PERCENT_END:
        kvr0 = math.exp(-EQ_PERCENT_N * xv)
    else:
        kvr0 = _KVR_END * (1.0 - xv) / (1.0 - EQ_PERCENT_END)
    kvr = _sat01(_sat01(kvr0 * (1.0 - 0.2 * f2s)) * (1.0 + 0.1 * f3s)) + 0.1 * f6s
    qv = VALVE_KV * kvr * 100.0 * math.sqrt(abs(dp_eff * 1e-6 / rho))
    fv = qv * rho / 1000.0 * (1.0 - 0.05 * f5s)
    fvc = dp / km * PLUG_AREA_M2
    # Bypass V3: its own recovery table, rc of the raw P1f, rho fixed at 1000.
    xb = 1.0 - f18s
    kvb = BYPASS_KV * (1.0 - xb)
    kmb = _lut(100.0 * xb, _KMB_X, _KMB_Y)
    rcb = _lut(p1f, _RC_X, _RC_Y)
    dpb = p1f - p2f
    dpb_allow = max(0.0, kmb * (p1f - rcb * pv))
    dpb_eff = dpb if dpb_allow > dpb else dpb_allow
    fv3 = kvb * 100.0 * math.sqrt(abs(dpb_eff * 1e-6 / BYPASS_RHO))
    return fv, fv3, fvc


@njit(cache=True)
def _derivatives(
    s1,
    s2,
    p,
    m,
    v,
    xi,
    cvn,
    p1f,
    p2f,
    pv,
    mdot,
    x_prev,
    fb_y,
    fb_u,
    fb_d,
    band,
    hb,
    at_lb,
    aef,
    spring,
    f2s,
    f3s,
):
    """Right-hand side of the six continuous states at one RK4 stage."""
    ds1 = (_sat(cvn, 0.0, 1.024) - s1) / SETPOINT_TAU_S
    ds2 = (_sat(s1, -128.0, 127.0) - s2) / SETPOINT_TAU_S

    xbl, _ = _backlash(xi, band, fb_y, fb_u, fb_d)
    xc = max(xbl, 0.0)
    at_hb = hb <= xc
    x = min(xc, hb)
    fvc = _plug_force(_relative_plug(x, f2s, f3s), p1f, p2f, pv)
    ps = p - P_ATM_PA
    force = (
        MOVING_MASS_KG * GRAVITY
        + aef * ps
        - fvc
        - SPRING_N_M * spring * (x_prev + SPRING_PRELOAD_M)
        - VISCOUS_NS_M * v
    )
    if (force <= 0.0 and at_lb) or (force > 0.0 and at_hb):
        force = 0.0
    dv = force / MOVING_MASS_KG
    dxi = v
    if (xi >= XI_MAX_M and dxi > 0.0) or (xi <= XI_MIN_M and dxi < 0.0):
        dxi = 0.0

    # An empty chamber cannot vent any further (guard, spec §5 item 9).
    mflow = 0.0 if (m <= M_FLOOR_KG and mdot < 0.0) else mdot
    dm = mflow
    if m >= M_MAX_KG and dm > 0.0:
        dm = 0.0
    # DABLib's chamber (spec §2.3): the volume follows X (behind the friction
    # backlash), its rate is taken from the integrator velocity v. They differ
    # while xi crosses the band, so p V = m R T0 is not kept: the chamber's
    # gas-law ratio drifts on long runs, in DABLib too (docs/simulator.md, "Long
    # runs"). Kept as DABLib has it.
    volume = DEAD_VOLUME_M3 + aef * x
    vs = _sat(v, -VS_MAX_M_S, VS_MAX_M_S)
    dp = POLYTROPIC * p * (mflow * volume / max(m, M_FLOOR_KG) - aef * vs) / volume
    if (p >= P_MAX_PA and dp > 0.0) or (p <= P_FLOOR_PA and dp < 0.0):
        dp = 0.0
    return ds1, ds2, dp, dm, dv, dxi


@njit(cache=True, nogil=True)
def _run_chunk(
    n_first,
    n_steps,
    steps_per_sample,
    state,
    memory,
    in_mode,
    sine_par,
    tab_t,
    tab_v,
    faults,
    noise_on,
    cv_noise,
    out_noise,
    out,
):
    """Advance the actuator by ``n_steps`` major steps from step ``n_first``.

    Main body of :func:`nnfdi.damadics.simulate`. ``state`` (6,) and
    ``memory`` (10,) are updated in place; a row of ``out`` (and of
    ``out_noise``) is used for every step n with n % steps_per_sample == 0,
    at row n // steps_per_sample. ``cv_noise[j]`` is the CV transducer's
    white noise for step n_first + j.
    """
    h = STEP_S
    s1, s2, p, m, v, xi = state[0], state[1], state[2], state[3], state[4], state[5]
    x_prev = memory[MEM_X]
    ps_prev = memory[MEM_PS]
    fb_y, fb_u, fb_d = memory[MEM_FB_Y], memory[MEM_FB_U], memory[MEM_FB_D]
    pb_y, pb_u, pb_d = memory[MEM_PB_Y], memory[MEM_PB_U], memory[MEM_PB_D]
    cvi = memory[MEM_CVI]
    contact_prev = memory[MEM_CONTACT]

    cursor = np.int64(0)  # not a literal 0, which would compile _inputs a second time
    t = n_first * h
    cv, p1, p2, t1, cursor = _inputs(t, in_mode, sine_par, tab_t, tab_v, cursor)
    # Sinusoidal sources advance by rotation over half steps instead of nine
    # sin() calls per step; re-synchronised exactly every second (the drift
    # between re-syncs is ~1e-13).
    omega = 2.0 * math.pi * sine_par[:, 2]
    amp = sine_par[:, 1]
    offset = sine_par[:, 0]
    rot_c = np.cos(0.5 * h * omega)
    rot_s = np.sin(0.5 * h * omega)
    sn = np.zeros(4)
    cs = np.ones(4)
    val = np.zeros(4)
    t1f_cached = -1.0
    pv_cached = 0.0

    for j in range(n_steps):
        n = n_first + j
        t = n * h
        if in_mode == 0 and (j == 0 or n % STEPS_PER_SECOND == 0):
            for c in range(4):
                sn[c] = math.sin(omega[c] * t)
                cs[c] = math.cos(omega[c] * t)
        # Faults are evaluated at the major step and held over the stages.
        f1 = _fault(faults, 0, t)
        f2 = _fault(faults, 1, t)
        f3 = _fault(faults, 2, t)
        f4 = _fault(faults, 3, t)
        f5 = _fault(faults, 4, t)
        f6 = _fault(faults, 5, t)
        f7 = _fault(faults, 6, t)
        f8 = _fault(faults, 7, t)
        f9 = _fault(faults, 8, t)
        f10 = _fault(faults, 9, t)
        f11 = _fault(faults, 10, t)
        f12 = _fault(faults, 11, t)
        f13 = _fault(faults, 12, t)
        f14 = _fault(faults, 13, t)
        f15 = _fault(faults, 14, t)
        f16 = _fault(faults, 15, t)
        f17 = _fault(faults, 16, t)
        f18 = _fault(faults, 17, t)
        f19 = _fault(faults, 18, t)
        f2s = _sat01(f2)
        f3s = _sat01(f3)

        p1f, p2f, t1f = _external(p1, p2, t1, f17, f7)
        if t1f != t1f_cached:
            t1f_cached = t1f
            pv_cached = _vapour_pressure(t1f)
        pv = pv_cached
        pzf = SUPPLY_PA * (1.0 - _sat01(f16))

        # Upper travel bound (f2, f1, f3 in this order) and friction band (f4, f8).
        h2 = _sat(_L * (1.0 - 0.2 * _sat(f2, -1.0, 1.0)), 0.0, _L)
        h1 = _sat(h2 * (1.0 - _sat01(f1)), 0.0, _L)
        hb = max(0.0, h1 * (1.0 + 0.1 * _sat(f3, -1.0, 1.0)))
        db = _sat(_L * (FRICTION_BAND + _sat(f4, -1.0, 1.0)), 0.0, _L)
        band = _sat(db * (1.0 + 0.5 * _sat01(f8) * (1.0 - x_prev / _L)), 0.0, _L)
        aef = DIAPHRAGM_AREA_M2 * (1.0 - _sat01(f10))
        spring = 1.0 - _sat01(f11)

        # Contact with a travel bound; the velocity integrator resets on change.
        xbl, fb_d_new = _backlash(xi, band, fb_y, fb_u, fb_d)
        xc = max(xbl, 0.0)
        at_lb = x_prev <= 0.0
        contact = 1.0 if (at_lb or hb <= xc) else 0.0
        if contact_prev >= 0.0 and contact != contact_prev:
            v = 0.0
        contact_prev = contact
        x = min(xc, hb)

        # Positioner: rod sensor (f13), feedback lever with backlash (f15).
        g13 = 1.0 + 1.25 * _sat(f13, -1.0, 1.0)
        xs = _sat(x, -0.25 * _L, 1.25 * _L) * g13
        x_feedback = _sat(xs, -0.25 * _L, 1.25 * _L)
        x_measured = _sat(xs, 0.0, _L)
        xb1 = _sat(x_feedback, -0.01, 0.05)
        xp, pb_d_new = _backlash(xb1, _L * _sat01(f15), pb_y, pb_u, pb_d)
        angle = math.asin((xp - LEVER_OFFSET_M) / _L) * _RAD_TO_PCT
        pv_pos = _sat(_sat(0.5 + angle, -2.0, 2.0), -128.0, 127.0)
        sp = _sat(s2, -128.0, 127.0)
        ps = p - P_ATM_PA
        if n % CVI_HOLD_STEPS == 0:
            cvi = _sat(_sat(P_GAIN * (sp - pv_pos), -128.0, 127.0), -1.0, 1.0)
        cvp = _lut(_sat(cvi, -1.0, 1.0), _EP_X, _EP_Y)
        cvp = _sat(_sat(cvp * (1.0 - _sat(f12, -1.0, 1.0)), -1.0, 1.0), -1.0, 1.0)

        # Mass flow into the chamber, from Ps of the previous major step.
        pz_eff = pzf if pzf >= SUPPLY_MIN_PA else 0.0
        p_src = pz_eff if cvp > 0.0 else 0.0
        dpz = p_src - ps_prev
        sgn = 1.0 if dpz > 0.0 else (-1.0 if dpz < 0.0 else 0.0)
        mdot_in = FLOW_CONSTANT * abs(cvp) * sgn * math.sqrt(abs(dpz))
        mdot_leak = LEAK_CONSTANT * (0.1 * _sat01(f9) + 0.1 * _sat01(f10)) * math.sqrt(abs(ps_prev))
        mdot = mdot_in - mdot_leak

        k_phase = (n % 8) * 2
        if n % steps_per_sample == 0:
            k = n // steps_per_sample
            fv, fv3, fvc = _valve_flows(
                x, p1f, p2f, t1f, f2s, f3s, _sat01(f5), _sat01(f6), _sat01(f18)
            )
            flow = fv + fv3
            sine = _SINE50[k_phase] if noise_on else 0.0
            nz = out_noise[k]
            out[k, 0] = t
            out[k, 1] = cv
            out[k, 2] = _sat01(_sat01(p1f / SPAN_P_PA) + nz[0] + sine)
            out[k, 3] = _sat01(_sat01(p2f / SPAN_P_PA) + nz[1] + sine)
            out[k, 4] = _sat01(_sat01(t1f / SPAN_T_C) + nz[2] + sine)
            out[k, 5] = _sat01(_sat01(x_measured / _L) + nz[3] + sine)
            f_meas = _sat01(_sat01(flow / SPAN_F_TPH) * (1.0 - _sat(f19, -1.0, 1.0)))
            out[k, 6] = _sat01(f_meas + nz[4] + sine)
            out[k, 7] = ps
            ps_meas = _sat01(_sat01(ps / SPAN_PS_PA) * (1.0 - _sat(f14, -1.0, 1.0)))
            out[k, 8] = _sat01(ps_meas + nz[6] + sine)
            out[k, 9] = _sat01(_sat01(pzf / SPAN_PS_PA) + nz[7] + sine)
            out[k, 10] = _sat01(0.5 * (cvi + 1.0) + nz[5] + sine)
            out[k, 11] = x
            out[k, 12] = fv
            out[k, 13] = fv3
            out[k, 14] = flow
            out[k, 15] = fvc

        # --- RK4 over [s1, s2, p, m, v, xi]; memories and mdot held ---
        w = cv_noise[j] if noise_on else 0.0
        cvn1 = _sat01(_sat01(cv) + w + (_SINE50[k_phase] if noise_on else 0.0))
        k1 = _derivatives(
            s1, s2, p, m, v, xi, cvn1, p1f, p2f, pv, mdot, x_prev, fb_y, fb_u, fb_d,
            band, hb, at_lb, aef, spring, f2s, f3s,
        )  # fmt: skip

        th = t + 0.5 * h
        if in_mode == 0:
            _rotate(sn, cs, rot_c, rot_s, offset, amp, val)
            cvh, p1h, p2h, t1h = val[0], val[1], val[2], val[3]
        else:
            cvh, p1h, p2h, t1h, cursor = _inputs(th, in_mode, sine_par, tab_t, tab_v, cursor)
        p1fh, p2fh, t1fh = _external(p1h, p2h, t1h, f17, f7)
        if t1fh != t1f_cached:
            t1f_cached = t1fh
            pv_cached = _vapour_pressure(t1fh)
        pvh = pv_cached
        cvnh = _sat01(_sat01(cvh) + w + (_SINE50[k_phase + 1] if noise_on else 0.0))
        hh = 0.5 * h
        k2 = _derivatives(
            s1 + hh * k1[0], s2 + hh * k1[1], p + hh * k1[2], m + hh * k1[3],
            v + hh * k1[4], xi + hh * k1[5], cvnh, p1fh, p2fh, pvh, mdot, x_prev,
            fb_y, fb_u, fb_d, band, hb, at_lb, aef, spring, f2s, f3s,
        )  # fmt: skip
        k3 = _derivatives(
            s1 + hh * k2[0], s2 + hh * k2[1], p + hh * k2[2], m + hh * k2[3],
            v + hh * k2[4], xi + hh * k2[5], cvnh, p1fh, p2fh, pvh, mdot, x_prev,
            fb_y, fb_u, fb_d, band, hb, at_lb, aef, spring, f2s, f3s,
        )  # fmt: skip

        tn = (n + 1) * h
        if in_mode == 0:
            _rotate(sn, cs, rot_c, rot_s, offset, amp, val)
            cv, p1, p2, t1 = val[0], val[1], val[2], val[3]
        else:
            cv, p1, p2, t1, cursor = _inputs(tn, in_mode, sine_par, tab_t, tab_v, cursor)
        p1fn, p2fn, t1fn = _external(p1, p2, t1, f17, f7)
        if t1fn != t1f_cached:
            t1f_cached = t1fn
            pv_cached = _vapour_pressure(t1fn)
        pvn = pv_cached
        cvnn = _sat01(_sat01(cv) + w + (_SINE50[(k_phase + 2) % 16] if noise_on else 0.0))
        k4 = _derivatives(
            s1 + h * k3[0], s2 + h * k3[1], p + h * k3[2], m + h * k3[3],
            v + h * k3[4], xi + h * k3[5], cvnn, p1fn, p2fn, pvn, mdot, x_prev,
            fb_y, fb_u, fb_d, band, hb, at_lb, aef, spring, f2s, f3s,
        )  # fmt: skip

        h6 = h / 6.0
        xi_major = xi
        s1 = s1 + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        s2 = s2 + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        p = _sat(p + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), P_FLOOR_PA, P_MAX_PA)
        m = _sat(m + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]), M_FLOOR_KG, M_MAX_KG)
        v = v + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        xi = _sat(xi + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]), XI_MIN_M, XI_MAX_M)

        # Memory blocks take the major-step values for the next step.
        x_prev = x
        ps_prev = ps
        fb_y, fb_u, fb_d = xbl, xi_major, fb_d_new
        pb_y, pb_u, pb_d = xp, xb1, pb_d_new

    state[0], state[1], state[2], state[3], state[4], state[5] = s1, s2, p, m, v, xi
    memory[MEM_X] = x_prev
    memory[MEM_PS] = ps_prev
    memory[MEM_FB_Y], memory[MEM_FB_U], memory[MEM_FB_D] = fb_y, fb_u, fb_d
    memory[MEM_PB_Y], memory[MEM_PB_U], memory[MEM_PB_D] = pb_y, pb_u, pb_d
    memory[MEM_CVI] = cvi
    memory[MEM_CONTACT] = contact_prev
