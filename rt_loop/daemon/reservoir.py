"""The reservoir pressure while the valves blow: ``diagnostics["reservoir_pressure_open_pa"]``.

The mean of the rig's ``reservoir_pressure`` auxiliary channel over the window's samples with
any valve line ON, in pascal: the working pressure a P0-to-jet-velocity calibration needs for
C_mu on the rig (docs/campaign.md, energy). Absent when the rig has no such channel, no window
sample had a valve ON, or the channel's ``unit`` is not a pressure unit listed here.
"""

from __future__ import annotations

from protocol.rig import RigConfig
from rt_loop.daemon.collector import JobSamples

PA_PER_UNIT = {
    "Pa": 1.0,
    "hPa": 100.0,
    "kPa": 1e3,
    "MPa": 1e6,
    "mbar": 100.0,
    "bar": 1e5,
    "psi": 6894.757293168,
}
"""Pascal per unit of the pressure units a ``reservoir_pressure`` channel may be given in."""


def open_reservoir_pressure(rig: RigConfig, samples: JobSamples) -> dict[str, float]:
    """``{"reservoir_pressure_open_pa": mean P0 over the ON samples}``, or {} (see the module docstring)."""
    channel = next((i for i, aux in enumerate(rig.auxiliary) if aux.role == "reservoir_pressure"), None)
    if channel is None or samples.open_rows == 0 or samples.aux_open_sum_v is None:
        return {}
    aux = rig.auxiliary[channel]
    pa_per_unit = PA_PER_UNIT.get(aux.unit)
    if pa_per_unit is None:
        return {}
    mean_v = float(samples.aux_open_sum_v[channel]) / samples.open_rows
    return {"reservoir_pressure_open_pa": aux.gain_per_v * (mean_v - aux.offset_v) * pa_per_unit}


__all__ = ["PA_PER_UNIT", "open_reservoir_pressure"]
