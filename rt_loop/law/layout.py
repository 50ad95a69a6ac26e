"""Index constants of the packed law and the flat kernel state (numba freezes them at compile time)."""

from __future__ import annotations

from protocol.constants import (
    BOTTOM_TAPS,
    LEFT_TAPS,
    LONG_MOVING_AVERAGE_SAMPLES,
    MORLET_CENTRE_FREQUENCIES_HZ,
    MOVING_AVERAGE_SAMPLES,
    N_SENSORS,
    N_VALVE_LINES,
    RIGHT_TAPS,
    TOP_TAPS,
)

MA = MOVING_AVERAGE_SAMPLES
NS = N_SENSORS
NL = N_VALVE_LINES
LMA = LONG_MOVING_AVERAGE_SAMPLES
# 0-based taps of the group differences (protocol.inputs GROUP_NAMES): left - right, top - bottom.
LEFT = tuple(t - 1 for t in LEFT_TAPS)
RIGHT = tuple(t - 1 for t in RIGHT_TAPS)
TOP = tuple(t - 1 for t in TOP_TAPS)
BOTTOM = tuple(t - 1 for t in BOTTOM_TAPS)
N_GROUP_SIGNALS = 2  # g_lr, g_tb: per-tick raw-Cp group differences, averaged over LMA samples
MAX_REGISTERS = 1024
MAX_MORLET_PAIRS = N_SENSORS * len(MORLET_CENTRE_FREQUENCIES_HZ)

# Binding kinds (protocol.inputs.InputKind), plus "not read by the effective law".
KIND_UNUSED = -1
KIND_FLUCTUATION = 0
KIND_MOVING_AVERAGE = 1
KIND_RAW = 2
KIND_MORLET = 3
KIND_HARMONIC = 4
KIND_GROUP = 5  # index 0 dlr, 1 dtb (0.1 s), 2 dlr1s, 3 dtb1s (1 s)

# Packed law, int32: header then program rows, input bindings, Morlet (sensor, filter) pairs.
L_N_INSTRUCTIONS = 0
L_N_INPUTS = 1
L_N_OUTPUTS = 2
L_N_CONSTANTS = 3
L_N_PAIRS = 4
L_PROGRAM = 5
L_BINDINGS = 6
L_PAIRS = 7
L_HEADER = 8

# Flat float64 state. F_MA_RING holds per sensor MA (sample, suffix) pairs: the last MA Cp values
# and, per slot, the sum of its block from that slot to the block's end (rebuilt from the ring
# when sensor c starts a block, at ring position c * MA // NS: at most one sensor per tick);
# F_PREFIX + c is the sum of the current block so far. Window sum = suffix + prefix.
F_CP = 0
F_MEAN = F_CP + NS
F_FLUCT = F_MEAN + NS
F_PREFIX = F_FLUCT + NS
F_SCALE = F_PREFIX + NS
F_BIAS = F_SCALE + NS
F_VMIN = F_BIAS + NS
F_VMAX = F_VMIN + NS
F_ACC_MEAN = F_VMAX + NS
F_ACC_TAP = F_ACC_MEAN + 1
F_ACC_PITOT = F_ACC_TAP + NS  # sum of the Pitot channel's finite volts over the window
F_PITOT_GAIN = F_ACC_PITOT + 1  # q = gain * (volts - zero)
F_PITOT_ZERO = F_PITOT_GAIN + 1
F_Q_CAL = F_PITOT_ZERO + 1  # the q the current Cp calibration divides by (0: not given)
F_ACC_END = F_Q_CAL + 1  # [F_ACC_MEAN, F_ACC_END): what window_stats reads (the loop ships it per window)
F_LONG_MEAN = F_Q_CAL + 1  # 1 s means of g_lr, g_tb (inputs dlr1s, dtb1s)
F_LONG_PREFIX = F_LONG_MEAN + N_GROUP_SIGNALS
F_MORLET_OUT = F_LONG_PREFIX + N_GROUP_SIGNALS
F_REGS = F_MORLET_OUT + MAX_MORLET_PAIRS
F_MA_RING = F_REGS + MAX_REGISTERS
F_FLUCT_RING = F_MA_RING + NS * 2 * MA
F_LONG_RING = F_FLUCT_RING + NS * 2 * MA  # (sample, suffix) pairs of g_lr then g_tb, LMA each
F_SIZE = F_LONG_RING + N_GROUP_SIGNALS * 2 * LMA

# Flat int64 state.
I_POS = 0
I_COUNT = 1
I_REQUEST = 2
I_LINE = I_REQUEST + NL
I_TICKS_IN_STATE = I_LINE + NL
I_WINDOW_TICKS = I_TICKS_IN_STATE + NL
I_ON_TICKS = I_WINDOW_TICKS + 1
I_SWITCHES = I_ON_TICKS + NL
I_NAN_HOLDS = I_SWITCHES + NL
I_DEFERRALS = I_NAN_HOLDS + 1
I_NONFINITE = I_DEFERRALS + 1
I_SATURATED = I_NONFINITE + 1
I_TICKS = I_SATURATED + 1
I_PITOT_TICKS = I_TICKS + 1  # window ticks with a finite Pitot reading
I_PITOT_CHANNEL = I_PITOT_TICKS + 1  # index of the Pitot channel in the volts buffer, -1 if none
I_ACC_END = I_PITOT_CHANNEL + 1  # [I_WINDOW_TICKS, I_ACC_END): the integer side of what window_stats reads
I_LONG_POS = I_PITOT_CHANNEL + 1  # ring position of the 1 s windows
I_LONG_COUNT = I_LONG_POS + 1
I_SIZE = I_LONG_COUNT + 1
