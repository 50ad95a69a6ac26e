"""Fixed numbers of the rig and of the law semantics, shared by every package."""

from __future__ import annotations

SAMPLE_RATE_HZ: int = 2000
"""F_RT: the loop's sample rate; one tick is 0.5 ms."""

N_SENSORS: int = 16
"""Base-pressure taps on the rear face; J uses all of them."""

N_FEEDBACK_SENSORS: int = 12
"""Taps 1..12 are the feedback candidates of the paper's SIMO class."""

N_VALVE_LINES: int = 4
"""Actuator edges: 0 top, 1 bottom, 2 left, 3 right."""

MOVING_AVERAGE_SAMPLES: int = 200
"""tau = 0.1 s moving average, the current sample included."""

LEFT_TAPS: tuple[int, ...] = (5, 6, 7, 8)
"""1-based taps on the left half (y = +0.3) among the feedback candidates 1..12."""
RIGHT_TAPS: tuple[int, ...] = (9, 10, 11, 12)
"""1-based taps on the right half (y = -0.3)."""
TOP_TAPS: tuple[int, ...] = (1, 2, 5, 6, 9, 10)
"""1-based taps on the upper half (z = 0.90, 0.63) among 1..12."""
BOTTOM_TAPS: tuple[int, ...] = (3, 4, 7, 8, 11, 12)
"""1-based taps on the lower half (z = 0.37, 0.10)."""

LONG_MOVING_AVERAGE_SAMPLES: int = 2000
"""1 s moving average of the tap-group differences (inputs dlr1s, dtb1s), the current sample included."""

MORLET_TAPS: int = 200
MORLET_SIGMA_S: float = 0.010
MORLET_CENTRE_FREQUENCIES_HZ: tuple[float, ...] = (100.0, 200.0, 250.0, 320.0, 400.0)

HARMONIC_FREQUENCIES_HZ: tuple[float, ...] = (
    10.0,
    20.0,
    50.0,
    100.0,
    200.0,
    250.0,
    1000.0 / 3.0,
    400.0,
    500.0,
)
"""f_j of h_j = sin(2 pi f_j k / F_RT); h7 is the 6-sample period (St_H 6.6)."""

GUARD_MIN_TICKS: int = 2
"""1 ms minimum ON and OFF time of a valve line, in ticks."""

U_INF_M_S: float = 15.0
BODY_HEIGHT_M: float = 0.297
BODY_WIDTH_M: float = 0.350


def strouhal(frequency_hz: float) -> float:
    """St_H = f H / U_inf, the paper's frequency scale (333 Hz is 6.6)."""
    return frequency_hz * BODY_HEIGHT_M / U_INF_M_S
