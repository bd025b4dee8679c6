"""Physical and numerical parameters of the DABLib v1.22 actuator.

Every value here is read from the DABLib Simulink model (see
``shared/spec/damadics-actuator.md`` §2.8). Module-level floats are frozen
into the compiled kernel as constants by numba, so changing one needs a
fresh compilation (delete numba's cache or touch ``_kernels.py``).
"""

import math

# --- solver -----------------------------------------------------------------
STEP_S = 0.0025  # fixed RK4 step h [s]; the mechanics are stiff, do not increase it
STEPS_PER_SECOND = 400  # 1 / STEP_S, benchmark outputs are sampled at 1 s
CVI_HOLD_STEPS = 14  # P-controller ZOH of 0.035 s

# --- geometry and positioner ---------------------------------------------------
STROKE_M = 0.0381  # nominal rod stroke L [m]; X = 0 open, X = L closed
LEVER_OFFSET_M = 0.01905  # lever offset X0/2 [m]
SETPOINT_TAU_S = 0.30  # each of the two cascaded set-point lags [s]
P_GAIN = 100.0  # positioner proportional gain
EP_CVI = (-1.00, -0.94, -0.54, 0.46, 0.86, 1.00)  # E/P table input
EP_CVP = (-0.55, -0.55, -0.02, 0.02, 1.00, 1.00)  # E/P table output

# --- pneumatics ----------------------------------------------------------------
SUPPLY_PA = 600000.0  # positioner supply Pz (gauge) [Pa]
SUPPLY_MIN_PA = 120000.0  # below this the positioner delivers no air
P_ATM_PA = 101325.0
GAS_R = 287.0  # [J/(kg K)]
GAS_T0_K = 293.0
DEAD_VOLUME_M3 = 0.0055
POLYTROPIC = 1.0
DIAPHRAGM_AREA_M2 = 0.0290
FLOW_CONSTANT = 2.5e-6  # [kg s^-1 Pa^-1/2] per unit CVP
LEAK_CONSTANT = 2e-6  # f9/f10 leak, [kg s^-1 Pa^-1/2]
P_MAX_PA = 700000.0  # absolute chamber pressure limit
M_MAX_KG = 0.1
M_INIT_KG = P_ATM_PA * DEAD_VOLUME_M3 / (GAS_R * GAS_T0_K)
# Guards for a chamber that DABLib lets empty (spec §5 item 9): the air mass
# and the absolute pressure are kept at these floors so the multiplicative
# pressure law can neither divide by zero nor get stuck at p = 0.
M_FLOOR_KG = 1e-7
P_FLOOR_PA = 1.0

# --- servomotor ----------------------------------------------------------------
MOVING_MASS_KG = 2.0
GRAVITY = 9.81
VISCOUS_NS_M = 1500.0
SPRING_N_M = 60892.0
SPRING_PRELOAD_M = 0.009525
FRICTION_BAND = 0.01  # nominal backlash band, fraction of the stroke
XI_MIN_M = -0.05 * STROKE_M
XI_MAX_M = 1.25 * STROKE_M
VS_MAX_M_S = 0.02  # velocity saturation in the chamber volume term

# --- control valve and bypass ---------------------------------------------------
VALVE_KV = 120.0  # [m3/h]
EQ_PERCENT_N = 5.0
EQ_PERCENT_END = 0.975
PLUG_AREA_M2 = math.pi * 0.05**2 / 4.0  # plug diameter 50 mm
BYPASS_KV = 19.75
BYPASS_RHO = 1000.0
# Vapour pressure pv = 10^(-a/(T+273.15) + b) [Pa]
VAPOUR_A = 2141.0
VAPOUR_B = 10.7167

# --- transducers and noise --------------------------------------------------------
SPAN_P_PA = 4.0e6
SPAN_T_C = 200.0
SPAN_F_TPH = 40.0
SPAN_PS_PA = 1.0e6  # ExtAct Ps', Pz' (the code's gain 1/1e6)
NOISE_SIGMA = math.sqrt(0.0025 * 2.0 / 1e6 / STEP_S)  # 1.4142e-3 per step
NOISE_SINE_AMPLITUDE = 0.0025
NOISE_SINE_HZ = 50.0

# Seeds of the DABLib noise sources, used as stream labels (spec §2.7).
NOISE_LABELS = {
    "CV": 435435431,
    "P1": 123465,
    "P2": 143534565,
    "T1": 452543,
    "X": 43543513,
    "F": 324125,
    "CVI": 647658748,
    "Ps": 5465462,
    "Pz": 65487986798,
}
# Order of the output-transducer noise columns passed to the kernel.
OUTPUT_NOISE_ORDER = ("P1", "P2", "T1", "X", "F", "CVI", "Ps", "Pz")

N_FAULTS = 19
